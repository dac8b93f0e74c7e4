"""Reader for RoboGrammar's ``.dot`` grammar files.

A grammar file is a sequence of Graphviz graphs; each ``digraph NAME { ... }`` is one rewrite rule whose
subgraphs ``L`` and ``R`` hold the left- and right-hand sides. This module is a small hand-written
tokenizer plus a recursive-descent parser for the Graphviz subset RoboGrammar understands, with
RoboGrammar's semantics:

* several graphs per file, in order; keywords (``graph digraph strict subgraph node edge``) are
  case-insensitive; ``strict`` is accepted and ignored;
* ids are bare identifiers, numerals or double-quoted strings. Inside a quoted string ``\\"`` does not
  end the string, but escapes are **not** processed: the value keeps the backslash (as RoboGrammar);
* comments ``// ...``, ``# ...`` and ``/* ... */``;
* ``->`` and ``--`` are the same operator; the left operand is always the tail (parent);
* ``node [...]`` / ``edge [...]`` set defaults for the current (sub)graph scope; a subgraph copies its
  parent's defaults when it opens; graph attributes are parsed and discarded;
* nodes are identified by name: every mention starts from the node's current attributes and applies
  the new attribute list on top, so a node's L and R mentions merge into one attribute set; every
  mention adds the node to every subgraph currently open (so nodes inside a subgraph nested in ``L``
  are in ``L``);
* edge chains ``a -> b -> c [attrs]`` and subgraph operands (``{a b} -> c``: an edge from every node
  mentioned in the block); every edge is added to every subgraph currently open;
* node order is the order of first mention, edge order is file order.

Unlike RoboGrammar, which silently drops a graph that fails to parse (and every graph after it), any
syntax error or bad attribute value raises :class:`~glso.errors.GrammarError` with a one-line message
``path:line:col: what is wrong``. Unknown attribute keys are ignored, as in the original, but one
:class:`GrammarWarning` per file lists them. Ports (``a:p``) and HTML strings (``<...>``) are rejected
with a clear error.

``write_dot`` writes any grammar that the format can express as ``.dot`` text that this reader reads
back to the same ``content_hash``: every node is declared once with its attributes, in rule order,
at the top of its rule's graph, and the ``L`` and ``R`` subgraphs then mention it by name (the
semantics above, RoboGrammar's, make those mentions add it to a side without changing it).
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from glso.errors import GrammarError, GrammarWarning, located
from glso.grammar.grammar import Grammar, read_grammar_text
from glso.grammar.graph import (
    ControlMode,
    EdgeAttrs,
    JointType,
    NodeAttrs,
    Shape,
    attr_value_error,
    axis_angle_to_quat,
)
from glso.grammar.native import _axis_angle_for, _degrees_for, _rule_nodes, _same
from glso.grammar.rules import Rule, RuleEdge, RuleNode, make_rule

__all__ = ["GrammarWarning", "parse_dot", "read_dot", "write_dot"]


KEYWORDS = frozenset({"graph", "digraph", "strict", "subgraph", "node", "edge"})


def read_dot(path: str | Path) -> Grammar:
    """Read a RoboGrammar ``.dot`` grammar file. The grammar is named after the file stem."""
    return parse_dot(read_grammar_text(path), path=str(path))


def parse_dot(text: str, path: str = "<string>") -> Grammar:
    """Parse the text of a ``.dot`` grammar; ``path`` is used in messages and for the grammar name."""
    parser = _Parser(text, path)
    rules = parser.parse_file()
    if parser.unknown:
        listed = ", ".join(f"{key!r} (line {line})" for key, line in parser.unknown.items())
        warnings.warn(f"{path}: ignored unknown attribute key(s): {listed}", GrammarWarning, stacklevel=2)
    name = Path(path).stem if path and not path.startswith("<") else path.strip("<>")
    return Grammar(name, tuple(rules), source=path)


# --------------------------------------------------------------------------------------------------
# Tokenizer

_NUMERAL = re.compile(r"-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)")


class _Tok(NamedTuple):
    kind: str  # "id", "num", "str", "op" (punctuation and edge operators), "attrs" (a list), "eof"
    text: str  # for "str": the content between the quotes, escapes kept as written
    pos: int  # offset of the token's first character in ``src``
    src: str  # the whole text (shared): line and column are computed from it only when asked
    is_id: bool  # an id (identifier, numeral or quoted string) and not a keyword
    tag: str  # what the parser compares: an operator's text, a keyword in lower case, else ``kind``

    @property
    def line(self) -> int:
        return self.src.count("\n", 0, self.pos) + 1

    @property
    def col(self) -> int:
        return self.pos - self.src.rfind("\n", 0, self.pos)

    def is_kw(self, word: str) -> bool:
        return self.tag == word

    def describe(self) -> str:
        if self.kind == "eof":
            return "end of file"
        if self.kind == "str":
            return f'string "{self.text}"'
        if self.kind == "attrs":
            return "'['"
        return f"'{self.text}'"


def _is_id_start(ch: str) -> bool:
    return ch == "_" or ("a" <= ch <= "z") or ("A" <= ch <= "Z") or ord(ch) >= 0x80


def _is_id_char(ch: str) -> bool:
    return _is_id_start(ch) or "0" <= ch <= "9"


_ID = r"[A-Za-z_\u0080-\U0010ffff][A-Za-z0-9_\u0080-\U0010ffff]*"
_STR = r'"(?:\\"|[^"])*+"'
#: A numeral not followed by what would make it a bad one (``_tokenize`` reports those).
_NUM_ALONE = r"-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?![A-Za-z0-9_.\u0080-\U0010ffff])"
_WS = r"[ \t\r\f\v\n]*+"
_VALUE = rf"{_ID}|{_NUM_ALONE}"
#: One ``key = value`` of a well-formed attribute list, with its optional separator; groups: the key,
#: an unquoted value or a quoted one (with its quotes).
_ITEMS = re.compile(rf"({_ID}){_WS}={_WS}(?:({_VALUE})|({_STR})){_WS}(?:[;,]{_WS})?")
_ITEM_PLAIN = rf"{_ID}{_WS}={_WS}(?:{_VALUE}|{_STR}){_WS}(?:[;,]{_WS})?"
_LAYOUT = r"(?:[ \t\r\f\v\n]++|(?:#|//)[^\n]*+|/\*(?s:.*?)\*/)*+"
_TOKEN = (
    rf"(?P<id>{_ID})"
    r"|(?P<op>[{}\[\]=;,:]|->|--)"
    r"|(?P<num>-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?))"
    rf"|(?P<str>{_STR})"
    r"|(?P<open_block>/\*)"
    r'|(?P<open_str>")'
    r"|(?P<end>\Z)"
    r"|(?P<other>(?s:.))"
)

# One scanner for the whole file: each match skips layout and comments, then takes one token: a whole
# attribute list when it is well-formed and has no comment inside (most of a grammar's tokens, kept
# as one ``attrs`` token and converted once per distinct text, see ``_Parser.apply_list``), an
# identifier, punctuation or edge operator, numeral, quoted string, what is malformed (an
# unterminated comment or string, any other character), or the end of the text. An attribute list
# that is not well-formed fails its alternative and is scanned token by token. Repetitions are
# possessive, so nothing is scanned twice (an unterminated string never backtracks onto an escaped
# quote) and the scan is one linear pass over the text.
_SCAN = re.compile(rf"{_LAYOUT}(?:(?P<attrs>\[{_WS}(?:{_ITEM_PLAIN})*+\])|{_TOKEN})")
#: The same scanner without the ``attrs`` alternative: an attribute list token by token.
_SCAN_TOKENS = re.compile(rf"{_LAYOUT}(?:{_TOKEN})")


def _tokenize(text: str, path: str, span: tuple[int, int] | None = None) -> list[_Tok]:
    """The tokens of ``text``, in time linear in its length, then two end-of-file tokens; with
    ``span`` (start, end), the tokens of that part of it, without attribute-list tokens or end."""
    toks: list[_Tok] = []
    append = toks.append
    n = len(text)

    def fail(i: int, message: str) -> GrammarError:
        line = text.count("\n", 0, i) + 1
        return GrammarError(located(path, line, i - text.rfind("\n", 0, i), message))

    def scan(matches: Iterator[re.Match[str]]) -> None:
        for m in matches:
            kind = m.lastgroup
            if kind == "attrs":
                append(_Tok("attrs", m.group(kind), m.start(kind), text, False, "attrs"))
            elif kind == "id":
                word = m.group(kind)
                lower = word.lower()
                if lower in KEYWORDS:
                    append(_Tok("id", word, m.start(kind), text, False, lower))
                else:
                    append(_Tok("id", word, m.start(kind), text, True, "id"))
            elif kind == "op":
                word = m.group(kind)
                append(_Tok("op", word, m.start(kind), text, False, word))
            elif kind == "str":
                i = m.start(kind)
                append(_Tok("str", text[i + 1 : m.end() - 1], i, text, True, "str"))
            elif kind == "num":
                i, j = m.start(kind), m.end()
                if j < n and (_is_id_char(text[j]) or text[j] == "."):
                    raise fail(i, f"bad numeral {text[i : j + 1]!r}")
                append(_Tok("num", m.group(kind), i, text, True, "num"))
            elif kind == "end":
                return
            elif kind == "open_block":
                raise fail(m.start(kind), "unterminated /* comment")
            elif kind == "open_str":
                raise fail(m.start(kind), "unterminated quoted string")
            else:
                ch = m.group(kind)
                if ch == "<":
                    raise fail(m.start(kind), "HTML strings (<...>) are not supported")
                raise fail(m.start(kind), f"unexpected character {ch!r}")

    if span is not None:
        scan(_SCAN_TOKENS.finditer(text, *span))
        return toks
    scan(_SCAN.finditer(text))
    eof = _Tok("eof", "", n, text, False, "eof")
    toks += [eof, eof, eof]  # looking two tokens ahead at the end needs no bounds check
    return toks


# --------------------------------------------------------------------------------------------------
# Attribute conversion


class _Item(NamedTuple):
    """One ``key = value`` of an attribute list, with the positions of both."""

    key: str
    value: str
    key_tok: _Tok
    value_tok: _Tok


_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NODE_FLOATS = frozenset({"length", "radius", "density", "friction"})
_EDGE_FLOATS = frozenset({"offset", "kp", "kd", "torque", "scale"})
_SHAPES = {"capsule": Shape.CAPSULE, "cylinder": Shape.CYLINDER}
_JOINT_TYPES = {t.value: t for t in JointType}
_CONTROL_MODES = {m.value: m for m in ControlMode}
_TRUE = frozenset({"true", "yes", "1"})
_FALSE = frozenset({"false", "no", "0"})

NODE_KEYS = frozenset({"label", "require_label", "shape", "base", "color"} | _NODE_FLOATS)
EDGE_KEYS = frozenset(
    {"id", "label", "require_label", "type", "axis_angle", "joint_axis", "limits"}
    | {"control_mode", "mirror", "color"}
    | _EDGE_FLOATS
)


class _BadValue(Exception):
    pass


def _floats(value: str, count: int, what: str) -> tuple[float, ...]:
    parts = value.split()
    if len(parts) != count:
        raise _BadValue(f"expected {count} numbers ({what}), got {value!r}")
    return tuple(_float(p) for p in parts)


def _float(value: str) -> float:
    # Like a C++ stream read: leading whitespace skipped, a decimal number with optional exponent.
    # Unlike a stream read, trailing garbage is an error rather than ignored.
    s = value.strip()
    if not _FLOAT.fullmatch(s):
        raise _BadValue(f"expected a number, got {value!r}")
    return float(s)


def _bool(value: str) -> bool:
    s = value.strip()
    if s in _TRUE:
        return True
    if s in _FALSE:
        return False
    raise _BadValue(f"expected a boolean (true/yes/1 or false/no/0), got {value!r}")


def _choice(value: str, table: dict, what: str):
    try:
        return table[value]
    except KeyError:
        expected = ", ".join(table)
        raise _BadValue(f"unknown {what} {value!r} (expected one of: {expected})") from None


def _in_range(key: str, value: Any) -> Any:
    """``value`` if attribute ``key`` may take it (the ranges design files are checked against)."""
    problem = attr_value_error(key, value)
    if problem is not None:
        raise _BadValue(problem)
    return value


def _node_change(key: str, value: str) -> dict[str, object]:
    if key in ("label", "require_label"):
        return {key: value}
    if key in _NODE_FLOATS:
        return {key: _in_range(key, _float(value))}
    if key == "shape":
        return {"shape": _choice(value, _SHAPES, "shape")}
    if key == "base":
        return {"base": _bool(value)}
    if key == "color":
        return {"color": _in_range(key, _floats(value, 3, "r g b"))}
    raise AssertionError(key)


def _edge_change(key: str, value: str) -> dict[str, object]:
    if key in ("id", "label", "require_label"):
        return {key: value}
    if key in _EDGE_FLOATS:
        return {key: _in_range(key, _float(value))}
    if key == "type":
        return {"type": _choice(value, _JOINT_TYPES, "joint type")}
    if key == "control_mode":
        return {"control_mode": _choice(value, _CONTROL_MODES, "control mode")}
    if key == "mirror":
        return {"mirror": _bool(value)}
    if key == "axis_angle":
        ax, ay, az, deg = _floats(value, 4, "axis x y z and angle in degrees")
        if not (ax or ay or az):
            raise _BadValue(f"the rotation axis (x y z) must not be zero, got {value!r}")
        return {"joint_rot": axis_angle_to_quat(ax, ay, az, deg)}
    if key == "joint_axis":
        return {"joint_axis": _in_range(key, _floats(value, 3, "x y z"))}
    if key == "color":
        return {"color": _in_range(key, _floats(value, 3, "r g b"))}
    if key == "limits":
        lo, hi = _in_range(key, _floats(value, 2, "lower and upper limit in degrees"))
        return {"limits": (math.radians(lo), math.radians(hi))}
    raise AssertionError(key)


# --------------------------------------------------------------------------------------------------
# Parser


_Attrs = TypeVar("_Attrs", NodeAttrs, EdgeAttrs)
_NODE_DEFAULTS = NodeAttrs()
_EDGE_DEFAULTS = EdgeAttrs()


@dataclass(slots=True)
class _Scope:
    name: str | None  # None for the root graph and anonymous subgraphs
    node_defaults: NodeAttrs
    edge_defaults: EdgeAttrs
    members: dict[str, None] = field(default_factory=dict)  # nodes mentioned in this block, ordered


@dataclass(slots=True)
class _NodeState:
    attrs: NodeAttrs
    in_lhs: bool = False
    in_rhs: bool = False


@dataclass(slots=True)
class _EdgeState:
    tail: str
    head: str
    attrs: EdgeAttrs
    in_lhs: bool
    in_rhs: bool


class _Parser:
    def __init__(self, text: str, path: str) -> None:
        self.path = path
        self.toks = _tokenize(text, path)
        self.pos = 0
        self.unknown: dict[str, int] = {}  # unknown attribute key -> first line
        # (node?, id(attrs), list text) -> (attrs, attrs with the list applied): see apply_list
        self.converted: dict[tuple[bool, int, str], tuple[Any, Any]] = {}
        # per-graph state
        self.nodes: dict[str, _NodeState] = {}
        self.edges: list[_EdgeState] = []
        self.scopes: list[_Scope] = []
        self.subgraph_names: set[str] = set()
        self.in_lhs = self.in_rhs = False

    # -- token helpers ---------------------------------------------------------------------------

    def peek(self, ahead: int = 0) -> _Tok:
        return self.toks[self.pos + ahead]  # ahead is 0 or 1; the list ends in three eof tokens

    def next(self) -> _Tok:
        tok = self.toks[self.pos]
        if tok.kind != "eof":
            self.pos += 1
        return tok

    def error(self, tok: _Tok, msg: str) -> GrammarError:
        return GrammarError(located(self.path, tok.line, tok.col, msg))

    def at_op(self, text: str) -> bool:
        return self.toks[self.pos].tag == text

    def expect_op(self, text: str, context: str) -> _Tok:
        tok = self.next()
        if tok.kind != "op" or tok.text != text:
            raise self.error(tok, f"expected '{text}' {context}, found {tok.describe()}")
        return tok

    def expect_id(self, context: str) -> _Tok:
        tok = self.next()
        if not tok.is_id:
            raise self.error(tok, f"expected {context}, found {tok.describe()}")
        return tok

    # -- file and graphs -------------------------------------------------------------------------

    def parse_file(self) -> list[Rule]:
        rules: list[Rule] = []
        while self.peek().kind != "eof":
            rules.append(self.parse_graph())
        if not rules:
            raise GrammarError(located(self.path, None, None, "no graphs (rules) found"))
        return rules

    def parse_graph(self) -> Rule:
        first = self.next()
        kw = first
        if kw.is_kw("strict"):
            kw = self.next()
        if not (kw.is_kw("digraph") or kw.is_kw("graph")):
            raise self.error(kw, f"expected 'digraph', found {kw.describe()}")
        name_tok = self.peek()
        if not name_tok.is_id:
            raise self.error(name_tok, f"expected a rule name after '{kw.text}'")
        self.next()
        self.nodes, self.edges, self.subgraph_names = {}, [], set()
        self.scopes = [_Scope(None, _NODE_DEFAULTS, _EDGE_DEFAULTS)]  # shared: see apply_list
        self.in_lhs = self.in_rhs = False  # inside a subgraph named L (R), at any depth
        self.expect_op("{", f"after graph name {name_tok.text!r}")
        self.parse_stmt_list()
        self.expect_op("}", "to close the graph")  # parse_stmt_list stops only at '}' or errors
        return self.build_rule(name_tok.text, first)

    def build_rule(self, name: str, at: _Tok) -> Rule:
        for side in ("L", "R"):
            if side not in self.subgraph_names:
                raise self.error(at, f"rule {name!r} has no subgraph {side}")
        nodes = [RuleNode(n, s.attrs, s.in_lhs, s.in_rhs) for n, s in self.nodes.items()]
        edges = [RuleEdge(e.tail, e.head, e.attrs, e.in_lhs, e.in_rhs) for e in self.edges]
        try:
            return make_rule(name, nodes, edges)
        except GrammarError as exc:
            raise self.error(at, str(exc)) from None

    # -- statements ------------------------------------------------------------------------------

    def parse_stmt_list(self) -> None:
        toks = self.toks
        while True:
            tag = toks[self.pos].tag
            if tag == "}":
                return
            if tag == "eof":
                raise self.error(toks[self.pos], "unexpected end of file, expected '}'")
            self.parse_stmt()
            if toks[self.pos].tag == ";":
                self.pos += 1

    def parse_stmt(self) -> None:
        tok = self.toks[self.pos]
        kind = tok.tag
        if kind in ("graph", "node", "edge"):
            self.next()
            if not self.at_attrs():
                raise self.error(self.peek(), f"expected '[' after '{tok.text}'")
            scope = self.scopes[-1]
            if kind == "node":
                scope.node_defaults = self.parse_attrs(scope.node_defaults, True)
            elif kind == "edge":
                scope.edge_defaults = self.parse_attrs(scope.edge_defaults, False)
            else:
                self.parse_attrs(NodeAttrs(), None)  # graph attributes are discarded
            return
        if kind in ("subgraph", "{"):
            operand = self.parse_subgraph()
            if self.at_edge_op():
                self.parse_edge_rest(operand)
            return
        if tok.is_id:
            if self.toks[self.pos + 1].tag == "=":
                self.next()
                self.next()
                self.expect_id("a value after '='")
                return  # a graph attribute: discarded
            name = self.parse_node_id()
            if self.at_edge_op():
                self.parse_edge_rest([name])
                return
            state = self.nodes[name]
            state.attrs = self.parse_attrs(state.attrs, True)
            return
        raise self.error(tok, f"expected a statement, found {tok.describe()}")

    def at_attrs(self) -> bool:
        return self.toks[self.pos].tag in ("attrs", "[")

    def at_edge_op(self) -> bool:
        return self.toks[self.pos].tag in ("->", "--")

    def parse_node_id(self) -> str:
        """A node mention: the node (made with the scope's defaults if new) joins every open
        subgraph, and L or R when one of them is L or R."""
        name = self.toks[self.pos].text  # an id: the callers checked
        self.pos += 1
        if self.toks[self.pos].tag == ":":
            raise self.error(self.peek(), "ports (node:port) are not supported")
        state = self.nodes.get(name)
        scopes = self.scopes
        if state is None:
            state = self.nodes[name] = _NodeState(scopes[-1].node_defaults)
        for k in range(1, len(scopes)):
            scopes[k].members.setdefault(name, None)
        if self.in_lhs:
            state.in_lhs = True
        if self.in_rhs:
            state.in_rhs = True
        return name

    def parse_subgraph(self) -> list[str]:
        """Parse ``[subgraph [ID]] { stmts }``; returns the nodes mentioned inside, in order."""
        name: str | None = None
        if self.peek().is_kw("subgraph"):
            self.next()
            if self.peek().is_id:
                name = self.next().text
                self.subgraph_names.add(name)
        parent = self.scopes[-1]
        self.expect_op("{", "to open the subgraph")
        scope = _Scope(name, parent.node_defaults, parent.edge_defaults)
        self.scopes.append(scope)
        outer = self.in_lhs, self.in_rhs
        self.in_lhs = self.in_lhs or name == "L"
        self.in_rhs = self.in_rhs or name == "R"
        self.parse_stmt_list()
        self.expect_op("}", "to close the subgraph")
        self.scopes.pop()
        self.in_lhs, self.in_rhs = outer
        return list(scope.members)

    def parse_edge_rest(self, first: list[str]) -> None:
        operands = [first]
        while self.at_edge_op():
            self.next()
            tok = self.peek()
            if tok.tag in ("subgraph", "{"):
                operands.append(self.parse_subgraph())
            elif tok.is_id:
                operands.append([self.parse_node_id()])
            else:
                raise self.error(tok, f"expected a node or subgraph after '->', found {tok.describe()}")
        attrs = self.parse_attrs(self.scopes[-1].edge_defaults, False)
        in_lhs, in_rhs = self.in_lhs, self.in_rhs
        for tails, heads in itertools.pairwise(operands):
            for tail in tails:
                for head in heads:
                    self.edges.append(_EdgeState(tail, head, attrs, in_lhs, in_rhs))

    # -- attributes ------------------------------------------------------------------------------

    def parse_attrs(self, attrs: _Attrs, node: bool | None) -> _Attrs:
        """``attrs`` with every attribute list that follows applied in order (none: ``attrs``), as
        node attributes, edge attributes, or (``node`` None) only checked, for graph attributes."""
        while True:
            tok = self.toks[self.pos]
            if tok.tag == "attrs":
                self.pos += 1
                attrs = self.apply_list(attrs, tok, node)
            elif tok.tag == "[":
                items = self.parse_attr_list()
                if node is not None:
                    attrs = self.apply_node(attrs, items) if node else self.apply_edge(attrs, items)
            else:
                return attrs

    def apply_list(self, attrs: _Attrs, tok: _Tok, node: bool | None) -> _Attrs:
        """``attrs`` with the well-formed attribute list ``tok`` applied. A grammar repeats its lists
        (the same link or joint, the same defaults), so each distinct (``attrs``, list text) pair is
        converted once per file; the first conversion also records unknown keys and raises on bad
        values, with the positions of the key and value."""
        if node is None:
            return attrs
        key = (node, id(attrs), tok.text)
        found = self.converted.get(key)
        if found is not None:
            return found[1]
        src, items = tok.src, []
        for m in _ITEMS.finditer(src, tok.pos + 1, tok.pos + len(tok.text) - 1):
            name = _Tok("id", m.group(1), m.start(1), src, True, "id")
            if m.group(3) is None:
                value = _Tok("id", m.group(2), m.start(2), src, True, "id")
                if value.text.lower() in KEYWORDS:
                    name = value  # a keyword value: not an id
            else:
                value = _Tok("str", m.group(3)[1:-1], m.start(3), src, True, "str")
            if name.text.lower() in KEYWORDS:
                # A keyword where an id must be: the list is read token by token (which reports it).
                self.pos -= 1
                self.toks[self.pos : self.pos + 1] = _tokenize(
                    src, self.path, (tok.pos, tok.pos + len(tok.text))
                )
                items = self.parse_attr_list()
                break
            items.append(_Item(name.text, value.text, name, value))
        result = self.apply_node(attrs, items) if node else self.apply_edge(attrs, items)  # type: ignore[arg-type]
        self.converted[key] = (attrs, result)  # (attrs kept alive: its id stays unique)
        return result

    def parse_attr_list(self) -> list[_Item]:
        """The items of one attribute list ``[ ... ]`` read token by token."""
        items: list[_Item] = []
        if self.at_op("["):
            opened = self.next()
            last: _Tok | None = None  # the last token of the previous item
            toks = self.toks
            while not self.at_op("]"):
                pos = self.pos
                key_tok, after, value_tok = toks[pos], toks[pos + 1], toks[pos + 2]
                starts_item = key_tok.is_id and after.kind == "op" and after.text == "="
                if starts_item and value_tok.is_id:  # the common case, without the checks below
                    items.append(_Item(key_tok.text, value_tok.text, key_tok, value_tok))
                    self.pos = pos + 3
                    last = value_tok
                    if self.at_op(";") or self.at_op(","):
                        last = self.next()
                    continue
                if last is not None and not starts_item:
                    # After an item only ']' or another item may follow: what does not is reported
                    # where the list should have been closed, not where the next statement begins.
                    end = last.col + len(last.text) + (2 if last.kind == "str" else 0)
                    raise GrammarError(
                        located(
                            self.path,
                            last.line,
                            end,
                            f"missing ']' to close the attribute list opened at line {opened.line} "
                            f"(found {key_tok.describe()} next)",
                        )
                    )
                if key_tok.kind == "eof":
                    raise self.error(key_tok, "unexpected end of file, expected ']'")
                key_tok = self.expect_id("an attribute name or ']'")
                self.expect_op("=", f"after attribute name {key_tok.text!r}")
                value_tok = self.expect_id(f"a value for attribute {key_tok.text!r}")
                items.append(_Item(key_tok.text, value_tok.text, key_tok, value_tok))
                last = value_tok
                if self.at_op(";") or self.at_op(","):
                    last = self.next()
            self.next()
        return items

    def apply_node(self, attrs: NodeAttrs, items: list[_Item]) -> NodeAttrs:
        changes: dict[str, object] = {}  # later items win, as if applied one by one
        for item in items:
            if item.key not in NODE_KEYS:
                if item.key not in self.unknown:  # (a token's line is counted when asked for)
                    self.unknown[item.key] = item.key_tok.line
                continue
            try:
                changes.update(_node_change(item.key, item.value))
            except _BadValue as exc:
                raise self.error(item.value_tok, f"node attribute {item.key!r}: {exc}") from None
        return replace(attrs, **changes) if changes else attrs

    def apply_edge(self, attrs: EdgeAttrs, items: list[_Item]) -> EdgeAttrs:
        changes: dict[str, object] = {}  # later items win, as if applied one by one
        for item in items:
            if item.key not in EDGE_KEYS:
                if item.key not in self.unknown:  # (a token's line is counted when asked for)
                    self.unknown[item.key] = item.key_tok.line
                continue
            try:
                changes.update(_edge_change(item.key, item.value))
            except _BadValue as exc:
                raise self.error(item.value_tok, f"edge attribute {item.key!r}: {exc}") from None
        return replace(attrs, **changes) if changes else attrs


# --------------------------------------------------------------------------------------------------
# Writer


def write_dot(grammar: Grammar) -> str:
    """``grammar`` as RoboGrammar ``.dot`` text; ``parse_dot`` of it has the same ``content_hash``.

    The file's name gives the grammar's name when it is read. What ``.dot`` cannot say raises
    ``GrammarError`` naming the rule and the attribute: a start label other than ``robot``, a joint
    rotation that no ``axis_angle`` reproduces exactly, limits that no degree values reproduce, or a
    string with a double quote that is not preceded by a backslash or ending in one (the format keeps
    backslashes and has no other escape).
    """

    if grammar.start_label != DEFAULT_START:
        raise GrammarError(
            f"grammar {grammar.name!r}: start label {grammar.start_label!r}; a .dot grammar always starts "
            f"from {DEFAULT_START!r} (write it as a native .toml grammar instead)"
        )
    out = [f"// {grammar.name}: written by glso.grammar.dot.write_dot"]
    for rule in grammar.rules:
        where = f"rule {rule.name!r}"
        try:
            nodes = _rule_nodes(rule)
        except ValueError as exc:
            raise GrammarError(str(exc)) from None
        out += ["", f"digraph {_dot_str(rule.name, where)} {{"]
        for name, _side, attrs in nodes:
            items = _dot_node_items(attrs, f"{where}, node {name!r}")
            out.append(f"  {_dot_str(name, where)}{_dot_attrs(items)};")
        for side, graph in (("L", rule.lhs), ("R", rule.rhs)):
            out.append(f"  subgraph {side} {{")
            for node in graph.nodes:
                out.append(f"    {_dot_str(node.name, where)};")
            for edge in graph.edges:
                tail, head = graph.nodes[edge.tail].name, graph.nodes[edge.head].name
                items = _dot_edge_items(edge.attrs, f"{where}, edge {tail} -> {head}")
                out.append(f"    {_dot_str(tail, where)} -> {_dot_str(head, where)}{_dot_attrs(items)};")
            out.append("  }")
        out.append("}")
    return "\n".join(out) + "\n"


#: The label RoboGrammar's ``.dot`` grammars start from (``Grammar.start_label``'s default).
DEFAULT_START = "robot"


def _dot_str(value: str, where: str) -> str:
    """``value`` as a quoted ``.dot`` id that reads back as exactly ``value``."""
    unquoted = any(ch == '"' and (i == 0 or value[i - 1] != "\\") for i, ch in enumerate(value))
    if unquoted or value.endswith("\\") or "\n" in value:
        raise GrammarError(
            f"{where}: {value!r} cannot be written in .dot (a double quote not preceded by a backslash, "
            "a trailing backslash or a line break); write the grammar as a native .toml grammar instead"
        )
    return f'"{value}"'


def _dot_attrs(items: list[tuple[str, str]]) -> str:
    if not items:
        return ""
    return " [" + ", ".join(f'{key}="{value}"' for key, value in items) + "]"


def _dot_float(x: float) -> str:
    return repr(float(x))


def _dot_floats(xs: Any) -> str:
    return " ".join(_dot_float(x) for x in xs)


def _dot_node_items(attrs: NodeAttrs, where: str) -> list[tuple[str, str]]:

    d = NodeAttrs()
    items: list[tuple[str, str]] = []
    for key in ("label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append((key, _dot_str(getattr(attrs, key), where)[1:-1]))
    if attrs.shape is not d.shape:
        if attrs.shape not in _SHAPES.values():
            raise GrammarError(f"{where}: shape {attrs.shape.value!r} cannot be written in .dot")
        items.append(("shape", attrs.shape.value))
    for key in ("length", "radius", "density", "friction"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append((key, _dot_float(getattr(attrs, key))))
    if attrs.base:
        items.append(("base", "true"))
    if not _same(attrs.color, d.color):
        items.append(("color", _dot_floats(attrs.color)))
    return items


def _dot_edge_items(attrs: EdgeAttrs, where: str) -> list[tuple[str, str]]:

    d = EdgeAttrs()
    items: list[tuple[str, str]] = []
    for key in ("id", "label", "require_label"):
        if getattr(attrs, key) != getattr(d, key):
            items.append((key, _dot_str(getattr(attrs, key), where)[1:-1]))
    if attrs.type is not d.type:
        items.append(("type", attrs.type.value))
    if not _same(attrs.offset, d.offset):
        items.append(("offset", _dot_float(attrs.offset)))
    if not _same(attrs.joint_rot, d.joint_rot):
        axis_angle = _axis_angle_for(attrs.joint_rot)
        if axis_angle is None:
            raise GrammarError(
                f"{where}: joint rotation {attrs.joint_rot} has no exact axis_angle; "
                "write the grammar as a native .toml grammar (quaternion) instead"
            )
        items.append(("axis_angle", _dot_floats(axis_angle)))
    if not _same(attrs.joint_axis, d.joint_axis):
        items.append(("joint_axis", _dot_floats(attrs.joint_axis)))
    for key in ("kp", "kd", "torque"):
        if not _same(getattr(attrs, key), getattr(d, key)):
            items.append((key, _dot_float(getattr(attrs, key))))
    if not _same(attrs.limits, d.limits):
        degrees = [_degrees_for(r) for r in attrs.limits]
        if None in degrees:
            raise GrammarError(
                f"{where}: limits {attrs.limits} (radians) have no exact degree values; "
                "write the grammar as a native .toml grammar (limits_rad) instead"
            )
        items.append(("limits", _dot_floats(degrees)))
    if attrs.control_mode is not d.control_mode:
        items.append(("control_mode", attrs.control_mode.value))
    if not _same(attrs.scale, d.scale):
        items.append(("scale", _dot_float(attrs.scale)))
    if attrs.mirror:
        items.append(("mirror", "true"))
    if not _same(attrs.color, d.color):
        items.append(("color", _dot_floats(attrs.color)))
    return items
