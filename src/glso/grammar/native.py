"""glso's native grammar format: a TOML file (see ``docs/grammar-format.md``).

A native grammar has the same meaning as a RoboGrammar ``.dot`` grammar, written so that a person can
read it: reusable link and joint attribute sets (``[components.links]``, ``[components.joints]``) and one
``[[rule]]`` table per rule, whose ``nodes`` and ``edges`` say which side (``L``, ``R`` or ``both``) they
belong to. A node on both sides has one attribute set, exactly as a ``.dot`` node after its L and R
mentions have been merged. Node and edge order inside a rule is the order written, which is what
matching and rule application depend on.

The schema is strict: unknown keys, wrong types, unknown component or node names and duplicate rule
names are errors. ``tomllib`` reports no positions for values, so this module scans the text once to
find the line of every key, table and array element, and every error is one line
``path:line: field: what is wrong``.

``write_native`` serialises any :class:`~glso.grammar.grammar.Grammar`; ``parse_native(write_native(g))``
has the same ``content_hash`` as ``g``.
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import math
import re
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from glso.errors import GrammarError, GrammarWarning, located
from glso.grammar.grammar import Grammar, collection_paused, read_grammar_text
from glso.grammar.graph import (
    DEFAULT_EDGE_ATTRS,
    DEFAULT_NODE_ATTRS,
    ControlMode,
    EdgeAttrs,
    JointType,
    NodeAttrs,
    Shape,
    attr_value_error,
    axis_angle_to_quat,
)
from glso.grammar.rules import Rule, RuleEdge, RuleNode, make_rule

__all__ = [
    "FORMAT_VERSION",
    "TomlPositions",
    "field_name",
    "load_toml",
    "parse_native",
    "read_native",
    "write_native",
]

FORMAT_VERSION = 1

Path_ = tuple[str | int, ...]


def read_native(path: str | Path) -> Grammar:
    """Read a native (TOML) grammar file."""
    return parse_native(read_grammar_text(path), path=str(path))


def parse_native(text: str, path: str = "<string>") -> Grammar:
    """Parse the text of a native grammar; ``path`` is used in messages and as the default name."""
    with collection_paused():
        data = load_toml(text, path)
        grammar = _Reader(text, path).grammar(data)
        del data  # freed before the collector is back (it would scan it)
    return grammar


def load_toml(text: str, path: str, error: type[Exception] = GrammarError) -> dict[str, Any]:
    """``tomllib.loads(text)``; invalid TOML raises ``error`` with one line ``path:line:column: ...``.

    Shared with glso's other strict TOML readers (task files), as is ``TomlPositions``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib's message ends with "(at line L, column C)"; put the position in front.
        msg = str(exc)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
        if m:
            raise error(located(path, int(m[1]), int(m[2]), f"invalid TOML: {msg[: m.start()]}")) from None
        m = re.search(r"\s*\(at end of document\)$", msg)
        if m:
            raise error(
                located(path, text.count("\n") + 1, None, f"invalid TOML: {msg[: m.start()]}")
            ) from None
        raise error(located(path, None, None, f"invalid TOML: {msg}")) from None


# --------------------------------------------------------------------------------------------------
# Positions: the line of every key / table / array element, found by scanning the (valid) TOML text.


class _Positions:
    """Maps a value's path (keys and array indices, as in the ``tomllib`` result) to its line."""

    _BARE = re.compile(r"[A-Za-z0-9_-]+")

    def __init__(self, text: str, top_only: bool = False) -> None:
        """Scan ``text``; with ``top_only``, only its top-level keys (those before the first table)."""
        self.text = text
        self.top_only = top_only
        self.starts = [0] + [m.end() for m in re.finditer("\n", text)]
        self.lines: dict[Path_, int] = {}
        self.aot: dict[Path_, int] = {}  # array-of-tables path -> number of tables so far
        self.i = 0
        # The text is valid TOML (tomllib read it); a scanning failure only loses positions.
        with contextlib.suppress(IndexError, ValueError):
            self._scan()

    def line(self, path: Path_) -> int | None:
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return None

    # -- scanning --------------------------------------------------------------------------------

    def _line_at(self, i: int) -> int:
        return bisect.bisect_right(self.starts, i)

    def _peek(self, k: int = 0) -> str:
        j = self.i + k
        return self.text[j] if j < len(self.text) else ""

    def _skip_ws(self) -> None:
        while self._peek() in (" ", "\t"):
            self.i += 1

    def _skip_blank(self) -> None:
        while True:
            c = self._peek()
            if c in (" ", "\t", "\r", "\n"):
                self.i += 1
            elif c == "#":
                j = self.text.find("\n", self.i)
                self.i = len(self.text) if j < 0 else j
            else:
                return

    def _record(self, path: Path_, at: int) -> None:
        self.lines.setdefault(path, self._line_at(at))

    def _string(self) -> str:
        t, i = self.text, self.i
        for quote in ('"""', "'''"):
            if t.startswith(quote, i):
                j = i + 3
                while True:
                    if quote == '"""' and t[j] == "\\":
                        j += 2
                        continue
                    if t.startswith(quote, j):
                        while t.startswith(quote[0], j + 3):  # up to two quotes may end the content
                            j += 1
                        self.i = j + 3
                        return t[i + 3 : j]
                    j += 1
        quote = t[i]
        j = i + 1
        while t[j] != quote:
            j += 2 if (quote == '"' and t[j] == "\\") else 1
        self.i = j + 1
        raw = t[i : j + 1]
        return tomllib.loads(f"k = {raw}")["k"] if quote == '"' else raw[1:-1]

    def _key(self) -> list[str]:
        parts: list[str] = []
        while True:
            self._skip_ws()
            if self._peek() in ('"', "'"):
                parts.append(self._string())
            else:
                m = self._BARE.match(self.text, self.i)
                if m is None:
                    raise ValueError("bad key")
                parts.append(m.group())
                self.i = m.end()
            self._skip_ws()
            if self._peek() != ".":
                return parts
            self.i += 1

    def _keyval(self, table: Path_) -> None:
        start = self.i
        key = self._key()
        for k in range(1, len(key) + 1):
            self._record(table + tuple(key[:k]), start)
        self._skip_ws()
        if self._peek() != "=":
            raise ValueError("expected =")
        self.i += 1
        self._skip_ws()
        self._value(table + tuple(key))

    def _value(self, path: Path_) -> None:
        self._record(path, self.i)
        c = self._peek()
        if c == "[":
            self.i += 1
            index = 0
            while True:
                self._skip_blank()
                if self._peek() == "]":
                    self.i += 1
                    return
                self._value((*path, index))
                index += 1
                self._skip_blank()
                if self._peek() == ",":
                    self.i += 1
        elif c == "{":
            self.i += 1
            while True:
                self._skip_ws()
                if self._peek() == "}":
                    self.i += 1
                    return
                self._keyval(path)
                self._skip_ws()
                if self._peek() == ",":
                    self.i += 1
        elif c in ('"', "'"):
            self._string()
        else:
            m = re.compile(r"[^,\]}\n#]*").match(self.text, self.i)
            assert m is not None
            self.i = m.end()

    def _header(self) -> Path_:
        is_aot = self.text.startswith("[[", self.i)
        start = self.i
        self.i += 2 if is_aot else 1
        keys = self._key()
        self.i += 2 if is_aot else 1
        concrete: Path_ = ()
        for n, k in enumerate(keys):
            concrete = (*concrete, k)
            self._record(concrete, start)
            if is_aot and n == len(keys) - 1:
                count = self.aot.get(concrete, 0)
                self.aot[concrete] = count + 1
                concrete = (*concrete, count)
            elif concrete in self.aot:
                concrete = (*concrete, self.aot[concrete] - 1)
            self._record(concrete, start)
        return concrete

    def _scan(self) -> None:
        table: Path_ = ()
        while True:
            self._skip_blank()
            if self.i >= len(self.text):
                return
            if self._peek() == "[":
                if self.top_only:
                    return
                table = self._header()
            else:
                self._keyval(table)


#: The line scanner, for glso's other strict TOML readers (task files): ``TomlPositions(text).line(path)``.
TomlPositions = _Positions


# --------------------------------------------------------------------------------------------------
# Reading


_SIDES_NODE = {"L": (True, False), "R": (False, True), "both": (True, True)}
_SIDES_EDGE = {"L": (True, False), "R": (False, True)}
_SHAPES = {s.value: s for s in Shape}
_JOINT_TYPES = {t.value: t for t in JointType}
_CONTROL_MODES = {m.value: m for m in ControlMode}

_TOP_KEYS = ("name", "version", "start", "description", "components", "rule")
_RULE_KEYS = ("name", "description", "nodes", "edges")
_NODE_ATTR_KEYS = (
    "label",
    "require_label",
    "shape",
    "length",
    "radius",
    "density",
    "friction",
    "base",
    "color",
)
_EDGE_ATTR_KEYS = (
    "id",
    "label",
    "require_label",
    "type",
    "offset",
    "axis_angle",
    "quaternion",
    "joint_axis",
    "kp",
    "kd",
    "torque",
    "limits",
    "limits_rad",
    "control_mode",
    "scale",
    "mirror",
    "color",
)
_NODE_KEYS = ("name", "side", "component", *_NODE_ATTR_KEYS)
_EDGE_KEYS = ("tail", "head", "side", "component", *_EDGE_ATTR_KEYS)


class _Fail(Exception):
    def __init__(self, path: Path_, message: str) -> None:
        super().__init__(message)
        self.path = path
        self.message = message


def field_name(path: Path_) -> str:
    """A value's path as a field name: ``rule[2].nodes``."""
    return _field(path)


def _field(path: Path_) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def _type_name(value: object) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def _str(value: object, path: Path_) -> str:
    if not isinstance(value, str):
        raise _Fail(path, f"expected a string, got {_type_name(value)}")
    return value


def _num(value: object, path: Path_) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Fail(path, f"expected a number, got {_type_name(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise _Fail(path, f"expected a finite number, got {value!r}")
    return x


def _nums(value: object, path: Path_, count: int, what: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != count:
        got = f"{len(value)} items" if isinstance(value, list) else _type_name(value)
        raise _Fail(path, f"expected an array of {count} numbers ({what}), got {got}")
    return tuple(_num(v, (*path, i)) for i, v in enumerate(value))


def _bool(value: object, path: Path_) -> bool:
    if not isinstance(value, bool):
        raise _Fail(path, f"expected true or false, got {_type_name(value)}")
    return value


def _choice(value: object, path: Path_, table: dict[str, Any], what: str) -> Any:
    s = _str(value, path)
    if s not in table:
        raise _Fail(path, f"unknown {what} {s!r} (expected one of: {', '.join(table)})")
    return table[s]


def _table(value: object, path: Path_, what: str = "a table") -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Fail(path, f"expected {what}, got {_type_name(value)}")
    return value


def _check_keys(table: dict[str, Any], path: Path_, allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise _Fail((*path, key), f"unknown key {key!r} (allowed: {', '.join(allowed)})")


def _node_changes(table: dict[str, Any], path: Path_) -> dict[str, Any]:
    changes: dict[str, Any] = {}
    for key in _NODE_ATTR_KEYS:
        if key not in table:
            continue
        v, p = table[key], (*path, key)
        if key in ("label", "require_label"):
            changes[key] = _str(v, p)
        elif key == "shape":
            changes[key] = _choice(v, p, _SHAPES, "shape")
        elif key == "base":
            changes[key] = _bool(v, p)
        elif key == "color":
            changes[key] = _in_range(key, _nums(v, p, 3, "r, g, b"), p)
        else:
            changes[key] = _in_range(key, _num(v, p), p)
    return changes


def _in_range(key: str, value: Any, path: Path_) -> Any:
    """``value`` if attribute ``key`` may take it (the ranges design files are checked against)."""
    problem = attr_value_error(key, value)
    if problem is not None:
        raise _Fail(path, problem)
    return value


def _edge_changes(table: dict[str, Any], path: Path_) -> dict[str, Any]:
    changes: dict[str, Any] = {}
    if "axis_angle" in table and "quaternion" in table:
        raise _Fail((*path, "quaternion"), "give either axis_angle or quaternion, not both")
    if "limits" in table and "limits_rad" in table:
        raise _Fail((*path, "limits_rad"), "give either limits or limits_rad, not both")
    for key in _EDGE_ATTR_KEYS:
        if key not in table:
            continue
        v, p = table[key], (*path, key)
        if key in ("id", "label", "require_label"):
            changes[key] = _str(v, p)
        elif key == "type":
            changes[key] = _choice(v, p, _JOINT_TYPES, "joint type")
        elif key == "control_mode":
            changes[key] = _choice(v, p, _CONTROL_MODES, "control mode")
        elif key == "mirror":
            changes[key] = _bool(v, p)
        elif key == "axis_angle":
            ax, ay, az, deg = _nums(v, p, 4, "x, y, z, degrees")
            if not (ax or ay or az):
                raise _Fail(p, "the rotation axis (x, y, z) must not be zero")
            changes["joint_rot"] = axis_angle_to_quat(ax, ay, az, deg)
        elif key == "quaternion":
            changes["joint_rot"] = _in_range("joint_rot", _nums(v, p, 4, "w, x, y, z"), p)
        elif key == "joint_axis":
            changes[key] = _in_range(key, _nums(v, p, 3, "x, y, z"), p)
        elif key == "color":
            changes[key] = _in_range(key, _nums(v, p, 3, "r, g, b"), p)
        elif key == "limits":
            lo, hi = _in_range(key, _nums(v, p, 2, "lower, upper in degrees"), p)
            changes["limits"] = (math.radians(lo), math.radians(hi))
        elif key == "limits_rad":
            changes["limits"] = _in_range("limits", _nums(v, p, 2, "lower, upper in radians"), p)
        else:
            changes[key] = _in_range(key, _num(v, p), p)
    return changes


class _Reader:
    def __init__(self, text: str, path: str) -> None:
        self.text = text
        self.path = path
        self._positions: _Positions | None = None

    @property
    def positions(self) -> _Positions:
        if self._positions is None:
            self._positions = _Positions(self.text)
        return self._positions

    def error(self, path: Path_, message: str, context: str = "") -> GrammarError:
        line = self.positions.line(path)
        return GrammarError(located(self.path, line, None, f"{_field(path)}{context}: {message}"))

    def grammar(self, data: dict[str, Any]) -> Grammar:
        rule_names: list[str] = []
        try:
            _check_keys(data, (), _TOP_KEYS)
            if "version" not in data:
                raise _Fail((), f"missing key 'version' (this reader reads version = {FORMAT_VERSION})")
            version = data["version"]
            if isinstance(version, bool) or version != FORMAT_VERSION:
                raise _Fail(("version",), f"unsupported version {version!r} (expected 1)")
            default_name = Path(self.path).stem if not self.path.startswith("<") else "grammar"
            name = _str(data.get("name", default_name), ("name",))
            start = _str(data.get("start", "robot"), ("start",))
            if not start:
                raise _Fail(("start",), "the start label must not be empty")
            _str(data.get("description", ""), ("description",))
            links, joints = self.components(data.get("components", {}))
            if "rule" not in data:
                raise _Fail((), "no rules: add at least one [[rule]] table")
            rule_list = data["rule"]
            if not isinstance(rule_list, list) or not rule_list:
                raise _Fail(("rule",), "expected one or more [[rule]] tables")
            rules: list[Rule] = []
            seen: dict[str, int] = {}
            for index, rule_data in enumerate(rule_list):
                rpath: Path_ = ("rule", index)
                rule_data = _table(rule_data, rpath, "a [[rule]] table")
                if "name" not in rule_data:
                    raise _Fail(rpath, "missing key 'name'")
                rule_name = _str(rule_data["name"], (*rpath, "name"))
                if rule_name in seen:
                    raise _Fail(
                        (*rpath, "name"),
                        f"duplicate rule name {rule_name!r} (already used by rule[{seen[rule_name]}])",
                    )
                seen[rule_name] = index
                rule_names.append(rule_name)
                rules.append(self.rule(rule_data, rpath, rule_name, links, joints))
                rule_names.pop()
        except _Fail as fail:
            context = ""
            if rule_names and len(fail.path) > 2 and fail.path[0] == "rule":
                context = f" (rule {rule_names[-1]!r})"
            raise self.error(fail.path, fail.message, context) from None
        if not any(
            len(r.lhs.nodes) == 1 and not r.lhs.edges and r.lhs.nodes[0].attrs.require_label in ("", start)
            for r in rules
        ):
            # (the top-level keys' lines are enough: a scan of the whole text would cost as much as
            # reading it, for one line number)
            line = _Positions(self.text, top_only=True).line(("start",)) if "start" in data else None
            where = located(self.path, line, None, "")
            warnings.warn(
                f"{where}start: no rule applies to the start graph (no rule's left-hand side is one node "
                f"labelled {start!r}); nothing can be derived from this grammar",
                GrammarWarning,
                stacklevel=3,
            )
        return Grammar(name, tuple(rules), start_label=start, source=self.path)

    def components(self, value: object) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        table = _table(value, ("components",))
        _check_keys(table, ("components",), ("links", "joints"))
        links: dict[str, dict[str, Any]] = {}
        joints: dict[str, dict[str, Any]] = {}
        for kind, out, keys, convert in (
            ("links", links, _NODE_ATTR_KEYS, _node_changes),
            ("joints", joints, _EDGE_ATTR_KEYS, _edge_changes),
        ):
            group = _table(table.get(kind, {}), ("components", kind))
            for name, attrs in group.items():
                path: Path_ = ("components", kind, name)
                attrs = _table(attrs, path)
                _check_keys(attrs, path, keys)
                out[name] = convert(attrs, path)
        return links, joints

    def rule(
        self,
        data: dict[str, Any],
        path: Path_,
        name: str,
        links: dict[str, dict[str, Any]],
        joints: dict[str, dict[str, Any]],
    ) -> Rule:
        _check_keys(data, path, _RULE_KEYS)
        _str(data.get("description", ""), (*path, "description"))
        if "nodes" not in data:
            raise _Fail(path, "missing key 'nodes'")
        node_list = data["nodes"]
        if not isinstance(node_list, list):
            raise _Fail((*path, "nodes"), f"expected an array of tables, got {_type_name(node_list)}")
        nodes: list[RuleNode] = []
        sides: dict[str, tuple[bool, bool]] = {}
        for i, node in enumerate(node_list):
            npath: Path_ = (*path, "nodes", i)
            node = _table(node, npath, "a node table")
            _check_keys(node, npath, _NODE_KEYS)
            node_name, (in_lhs, in_rhs) = self.named_side(node, npath, "name", _SIDES_NODE)
            if node_name in sides:
                raise _Fail((*npath, "name"), f"duplicate node name {node_name!r}")
            sides[node_name] = (in_lhs, in_rhs)
            attrs = self.attrs(node, npath, links, _node_changes, DEFAULT_NODE_ATTRS, "link")
            nodes.append(RuleNode(node_name, attrs, in_lhs, in_rhs))
        edge_list = data.get("edges", [])
        if not isinstance(edge_list, list):
            raise _Fail((*path, "edges"), f"expected an array of tables, got {_type_name(edge_list)}")
        edges: list[RuleEdge] = []
        for i, edge in enumerate(edge_list):
            epath: Path_ = (*path, "edges", i)
            edge = _table(edge, epath, "an edge table")
            _check_keys(edge, epath, _EDGE_KEYS)
            tail, (in_lhs, in_rhs) = self.named_side(edge, epath, "tail", _SIDES_EDGE)
            if "head" not in edge:
                raise _Fail(epath, "missing key 'head'")
            head = _str(edge["head"], (*epath, "head"))
            side = "L" if in_lhs else "R"
            for key, end in (("tail", tail), ("head", head)):
                if end not in sides:
                    raise _Fail((*epath, key), f"unknown node {end!r} (not in this rule's nodes)")
                if not sides[end][0 if in_lhs else 1]:
                    raise _Fail((*epath, key), f"node {end!r} is not on side {side}")
            attrs = self.attrs(edge, epath, joints, _edge_changes, DEFAULT_EDGE_ATTRS, "joint")
            edges.append(RuleEdge(tail, head, attrs, in_lhs, in_rhs))
        try:
            return make_rule(name, nodes, edges)
        except GrammarError as exc:
            raise _Fail((*path, "name"), str(exc)) from None

    @staticmethod
    def named_side(
        table: dict[str, Any], path: Path_, name_key: str, sides: dict[str, tuple[bool, bool]]
    ) -> tuple[str, tuple[bool, bool]]:
        if name_key not in table:
            raise _Fail(path, f"missing key {name_key!r}")
        name = _str(table[name_key], (*path, name_key))
        if "side" not in table:
            raise _Fail(path, f"missing key 'side' (one of: {', '.join(sides)})")
        side = _choice(table["side"], (*path, "side"), sides, "side")
        return name, side

    @staticmethod
    def attrs(
        table: dict[str, Any],
        path: Path_,
        components: dict[str, dict[str, Any]],
        convert: Callable[[dict[str, Any], Path_], dict[str, Any]],
        default: Any,
        kind: str,
    ) -> Any:
        attrs = default
        if "component" in table:
            cname = _str(table["component"], (*path, "component"))
            if cname not in components:
                known = ", ".join(components) or "none defined"
                raise _Fail(
                    (*path, "component"),
                    f"unknown {kind} component {cname!r} (components.{kind}s: {known})",
                )
            return attrs.replace(**{**components[cname], **convert(table, path)})  # the table's win
        return attrs.replace(**convert(table, path))


# --------------------------------------------------------------------------------------------------
# Writing


def write_native(grammar: Grammar) -> str:
    """Serialise ``grammar`` as native TOML text; reading it back gives the same ``content_hash``.

    Rotations are written as ``axis_angle`` and limits in degrees when those convert back to exactly
    the stored values, otherwise as ``quaternion`` / ``limits_rad``.
    """
    out = [
        "# glso native grammar (written by glso.grammar.native.write_native)",
        f"name = {_toml_str(grammar.name)}",
        f"version = {FORMAT_VERSION}",
        f"start = {_toml_str(grammar.start_label)}",
    ]
    for rule in grammar.rules:
        out += ["", "[[rule]]", f"name = {_toml_str(rule.name)}", "nodes = ["]
        for name, side, attrs in _rule_nodes(rule):
            items = [f"name = {_toml_str(name)}", f'side = "{side}"', *_node_items(attrs)]
            out.append(f"  {{ {', '.join(items)} }},")
        out.append("]")
        edges = [("L", rule.lhs, e) for e in rule.lhs.edges]
        edges += [("R", rule.rhs, e) for e in rule.rhs.edges]
        if edges:
            out.append("edges = [")
            for side, graph, edge in edges:
                items = [
                    f"tail = {_toml_str(graph.nodes[edge.tail].name)}",
                    f"head = {_toml_str(graph.nodes[edge.head].name)}",
                    f'side = "{side}"',
                    *_edge_items(edge.attrs),
                ]
                out.append(f"  {{ {', '.join(items)} }},")
            out.append("]")
    return "\n".join(out) + "\n"


def _rule_nodes(rule: Rule) -> list[tuple[str, str, NodeAttrs]]:
    """Merge the L and R node lists back into one rule node list (each side's order kept)."""
    lhs, rhs = rule.lhs.nodes, rule.rhs.nodes
    l_to_r = dict(rule.common_nodes)
    r_common = set(l_to_r.values())
    merged: list[tuple[str, str, NodeAttrs]] = []
    i = j = 0
    while i < len(lhs) or j < len(rhs):
        if i < len(lhs) and i not in l_to_r:
            merged.append((lhs[i].name, "L", lhs[i].attrs))
            i += 1
        elif j < len(rhs) and j not in r_common:
            merged.append((rhs[j].name, "R", rhs[j].attrs))
            j += 1
        elif i < len(lhs) and j < len(rhs) and l_to_r[i] == j:
            if lhs[i].name != rhs[j].name or lhs[i].attrs != rhs[j].attrs:
                raise ValueError(f"rule {rule.name!r}: common node {lhs[i].name!r} differs in R")
            merged.append((lhs[i].name, "both", lhs[i].attrs))
            i += 1
            j += 1
        else:
            raise ValueError(f"rule {rule.name!r}: common nodes are not in the same order in L and R")
    return merged


def _node_items(attrs: NodeAttrs) -> list[str]:
    d = DEFAULT_NODE_ATTRS
    items: list[str] = []
    for key in ("label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append(f"{key} = {_toml_str(getattr(attrs, key))}")
    if attrs.shape is not d.shape:
        items.append(f'shape = "{attrs.shape.value}"')
    for key in ("length", "radius", "density", "friction"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append(f"{key} = {_toml_float(getattr(attrs, key))}")
    if attrs.base:
        items.append("base = true")
    if not _same(attrs.color, d.color):
        items.append(f"color = {_toml_floats(attrs.color)}")
    return items


def _edge_items(attrs: EdgeAttrs) -> list[str]:
    d = DEFAULT_EDGE_ATTRS
    items: list[str] = []
    for key in ("id", "label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append(f"{key} = {_toml_str(getattr(attrs, key))}")
    if attrs.type is not d.type:
        items.append(f'type = "{attrs.type.value}"')
    if not _same(attrs.offset, d.offset):
        items.append(f"offset = {_toml_float(attrs.offset)}")
    if not _same(attrs.joint_rot, d.joint_rot):
        axis_angle = _axis_angle_for(attrs.joint_rot)
        if axis_angle is not None:
            items.append(f"axis_angle = {_toml_floats(axis_angle)}")
        else:
            items.append(f"quaternion = {_toml_floats(attrs.joint_rot)}")
    if not _same(attrs.joint_axis, d.joint_axis):
        items.append(f"joint_axis = {_toml_floats(attrs.joint_axis)}")
    for key in ("kp", "kd", "torque"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append(f"{key} = {_toml_float(getattr(attrs, key))}")
    if not _same(attrs.limits, d.limits):
        degrees = [_degrees_for(r) for r in attrs.limits]
        if None not in degrees:
            items.append(f"limits = {_toml_floats(degrees)}")
        else:
            items.append(f"limits_rad = {_toml_floats(attrs.limits)}")
    if attrs.control_mode is not d.control_mode:
        items.append(f'control_mode = "{attrs.control_mode.value}"')
    if not _same(attrs.scale, d.scale):
        items.append(f"scale = {_toml_float(attrs.scale)}")
    if attrs.mirror:
        items.append("mirror = true")
    if not _same(attrs.color, d.color):
        items.append(f"color = {_toml_floats(attrs.color)}")
    return items


def _same(a: object, b: object) -> bool:
    """Equal including the sign of zero (the grammar hash distinguishes 0.0 from -0.0)."""
    return repr(a) == repr(b)


def _axis_angle_for(q: tuple[float, ...]) -> list[float] | None:
    """An (x, y, z, degrees) that ``axis_angle_to_quat`` turns into exactly ``q``, if one is found."""
    w, x, y, z = q
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        # no rotation: 0 degrees about an axis whose signs give the zeros' signs (-0.0 included)
        candidate = [math.copysign(1.0, v) for v in (x, y, z)] + [0.0]
        return candidate if _same(axis_angle_to_quat(*candidate), tuple(q)) else None
    # the angle from the vector part's length (exact for a unit axis) or, as RoboGrammar does not
    # normalise its axes, from w = cos(angle / 2) alone
    bases = (math.degrees(2.0 * math.atan2(s, w)), math.degrees(2.0 * math.acos(max(-1.0, min(1.0, w)))))
    for base, sign, digits in itertools.product(bases, (1.0, -1.0), (9, 12, None)):
        deg = sign * base if digits is None else round(sign * base, digits)
        half_sin = math.sin(math.radians(deg) / 2.0)
        if half_sin == 0.0:
            continue
        raw = [v / half_sin for v in (x, y, z)]
        for adigits in (9, 12, None):
            for axis in (
                [(v if adigits is None else round(v, adigits)) + 0.0 for v in raw],
                [v if adigits is None else round(v, adigits) for v in raw],
            ):
                candidate = [*axis, deg]
                if _same(axis_angle_to_quat(*candidate), tuple(q)):
                    return candidate
    return None


def _degrees_for(radians: float) -> float | None:
    """A degree value that ``math.radians`` turns into exactly ``radians``, if one is found."""
    exact = math.degrees(radians)
    candidates = [round(exact, k) for k in (6, 9, 12)] + [exact]
    up = down = exact
    for _ in range(8):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        candidates += [up, down]
    for c in candidates:
        if _same(math.radians(c), radians):
            return c
    return None


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x.is_integer() and abs(x) < 1e15 and math.copysign(1.0, x) > 0:
        return str(int(x))  # read back as an integer, then converted to exactly this float
    return repr(float(x))


def _toml_floats(xs: object) -> str:
    return "[" + ", ".join(_toml_float(x) for x in xs) + "]"  # type: ignore[attr-defined]


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'
