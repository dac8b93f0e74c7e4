"""Design files: a design graph as readable, versioned JSON, with its provenance.

Format ``glso-design`` version 1 (documented in ``docs/designs.md``)::

    {
      "format": "glso-design", "version": 1,
      "grammar": {"name": "default", "hash": "3f2a..."},      # provenance, optional
      "rules": [0, 12, 7, ...],                                 # rule sequence, optional
      "hash": "9c1e...",                                        # canonical design hash (informational)
      "nodes": [{"name": "body", "component": "make_body_with_legs/body",
                 "shape": "capsule", "length": 0.15, "radius": 0.045, "density": 3.0, ...}, ...],
      "edges": [{"tail": 0, "head": 1, "component": "make_swing_body_joint", "type": "hinge",
                 "offset": 1.0, "joint_rot": [1, 0, 0, 0], "joint_axis": [0, 1, 0], ...}, ...]
    }

Nodes and edges keep graph order (it decides link and DOF order). Node fields not written take
RoboGrammar's defaults. ``component`` names the grammar rule that produced a terminal link or joint, for
readers; it is not needed to load the design.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import warnings
from dataclasses import dataclass, field, fields
from enum import Enum
from pathlib import Path
from typing import Any

from glso.design.canonical import design_hash
from glso.design.robot import find_root
from glso.errors import DesignError, GlsoError
from glso.grammar.components import grammar_components
from glso.grammar.graph import (
    DEFAULT_EDGE_ATTRS,
    DEFAULT_NODE_ATTRS,
    ControlMode,
    Edge,
    EdgeAttrs,
    Graph,
    JointType,
    Node,
    NodeAttrs,
    Shape,
    attr_value_error,
)
from glso.grammar.loader import default_grammar
from glso.output import atomic_write

FORMAT = "glso-design"
VERSION = 1

# Fields always written (the physics a reader wants to see); others only when not default.
_NODE_ALWAYS = ("shape", "length", "radius", "density", "friction")
_EDGE_ALWAYS = ("type", "offset", "joint_rot", "joint_axis", "kp", "kd", "torque", "control_mode", "mirror")


@dataclass
class Design:
    """A design graph plus provenance."""

    graph: Graph
    rules: tuple[int, ...] | None = None
    grammar_name: str | None = None
    grammar_hash: str | None = None
    components: dict[str, list[str]] = field(default_factory=dict)  # "nodes"/"edges" -> names

    @property
    def hash(self) -> str:
        return design_hash(self.graph)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    return value


def _attrs_to_dict(attrs: NodeAttrs | EdgeAttrs, defaults: Any, always: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(attrs):
        value = getattr(attrs, f.name)
        if f.name in always or value != getattr(defaults, f.name):
            out[f.name] = _jsonable(value)
    return out


def design_to_dict(design: Design) -> dict[str, Any]:
    graph = design.graph
    node_components = design.components.get("nodes", [])
    edge_components = design.components.get("edges", [])
    nodes = []
    for i, node in enumerate(graph.nodes):
        entry: dict[str, Any] = {"name": node.name}
        if i < len(node_components) and node_components[i]:
            entry["component"] = node_components[i]
        entry.update(_attrs_to_dict(node.attrs, DEFAULT_NODE_ATTRS, _NODE_ALWAYS))
        nodes.append(entry)
    edges = []
    for m, edge in enumerate(graph.edges):
        entry = {"tail": edge.tail, "head": edge.head}
        if m < len(edge_components) and edge_components[m]:
            entry["component"] = edge_components[m]
        entry.update(_attrs_to_dict(edge.attrs, DEFAULT_EDGE_ATTRS, _EDGE_ALWAYS))
        edges.append(entry)
    out: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    if design.grammar_name is not None or design.grammar_hash is not None:
        out["grammar"] = {"name": design.grammar_name, "hash": design.grammar_hash}
    if design.rules is not None:
        out["rules"] = list(design.rules)
    out["hash"] = design.hash
    out["terminal"] = graph.is_terminal()
    out["nodes"] = nodes
    out["edges"] = edges
    return out


def dumps_design(design: Design) -> str:
    """The design as pretty JSON; short lists (vectors) stay on one line."""
    text = json.dumps(design_to_dict(design), indent=2)
    # Collapse numeric vectors such as "joint_rot": [1.0, 0.0, 0.0, 0.0] onto one line.
    return (
        re.sub(
            r"\[\s*((?:-?[\d.eE+-]+,\s*)*-?[\d.eE+-]+)\s*\]",
            lambda m: "[" + ", ".join(part.strip() for part in m.group(1).split(",")) + "]",
            text,
        )
        + "\n"
    )


def save_design(design: Design, path: str | os.PathLike[str]) -> Path:
    """Write atomically (temporary file + rename, ``glso.output.atomic_write``)."""
    path = Path(path)
    if path.is_dir():
        raise DesignError(f"{path}: is a directory, expected a design file name")
    text = dumps_design(design)
    with atomic_write(path, fsync=False) as tmp:
        tmp.write_text(text)
    return path


# ----------------------------------------------------------------------------------------------
# Loading with field-level validation


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> DesignError:
        return DesignError(f"{self.source}: {where}: {message}")

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"expected a number, got {json.dumps(value)}")
        if not math.isfinite(value):
            raise self.fail(where, "must be finite")
        return float(value)

    def vector(self, value: Any, size: int, where: str) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(where, f"expected a list of {size} numbers, got {json.dumps(value)}")
        return tuple(self.number(v, f"{where}[{k}]") for k, v in enumerate(value))

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"expected a string, got {json.dumps(value)}")
        return value

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"expected true or false, got {json.dumps(value)}")
        return value

    def enum(self, cls: type[Enum], value: Any, where: str) -> Any:
        try:
            return cls(value)
        except ValueError:
            options = ", ".join(m.value for m in cls)
            raise self.fail(where, f"expected one of {options}, got {json.dumps(value)}") from None

    def attrs(self, cls: type, entry: dict[str, Any], where: str, skip: set[str]) -> Any:
        kinds = {f.name: f for f in fields(cls)}
        values: dict[str, Any] = {}
        for key, value in entry.items():
            if key in skip:
                continue
            at = f"{where}.{key}"
            if key not in kinds:
                raise self.fail(at, "unknown field")
            default = getattr(cls(), key)
            if isinstance(default, Enum):
                values[key] = self.enum(type(default), value, at)
            elif isinstance(default, bool):
                values[key] = self.boolean(value, at)
            elif isinstance(default, float):
                values[key] = self.number(value, at)
            elif isinstance(default, str):
                values[key] = self.string(value, at)
            elif isinstance(default, tuple):
                values[key] = self.vector(value, len(default), at)
            else:  # pragma: no cover - every attribute kind is handled above
                raise self.fail(at, "unsupported field")
        return cls(**values)


def design_from_dict(data: Any, source: str = "<design>") -> Design:
    r = _Reader(source)
    if not isinstance(data, dict):
        raise r.fail("top level", "expected a JSON object")
    if data.get("format") != FORMAT:
        raise r.fail("format", f"expected {FORMAT!r}, got {json.dumps(data.get('format'))}")
    version = data.get("version")
    if isinstance(version, bool) or version != VERSION:  # true == 1 in Python, not in the format
        raise r.fail("version", f"unsupported version {json.dumps(version)} (this glso reads {VERSION})")
    known = {"format", "version", "grammar", "rules", "hash", "terminal", "nodes", "edges"}
    for key in data:
        if key not in known:
            raise r.fail(key, "unknown field")
    raw_nodes = data.get("nodes")
    if not isinstance(raw_nodes, list) or not raw_nodes:
        raise r.fail("nodes", "expected a non-empty list")
    raw_edges = data.get("edges", [])
    if not isinstance(raw_edges, list):
        raise r.fail("edges", "expected a list")

    nodes: list[Node] = []
    node_components: list[str] = []
    for i, entry in enumerate(raw_nodes):
        where = f"nodes[{i}]"
        if not isinstance(entry, dict):
            raise r.fail(where, "expected an object")
        name = r.string(entry.get("name", f"n{i}"), f"{where}.name")
        node_components.append(r.string(entry.get("component", ""), f"{where}.component"))
        nodes.append(Node(name, r.attrs(NodeAttrs, entry, where, {"name", "component"})))
    edges: list[Edge] = []
    edge_components: list[str] = []
    for m, entry in enumerate(raw_edges):
        where = f"edges[{m}]"
        if not isinstance(entry, dict):
            raise r.fail(where, "expected an object")
        ends = []
        for key in ("tail", "head"):
            value = entry.get(key)
            if isinstance(value, bool) or not isinstance(value, int):
                raise r.fail(f"{where}.{key}", f"expected a node index, got {json.dumps(value)}")
            if not 0 <= value < len(nodes):
                raise r.fail(f"{where}.{key}", f"node index {value} out of range 0..{len(nodes) - 1}")
            ends.append(value)
        edge_components.append(r.string(entry.get("component", ""), f"{where}.component"))
        attrs = r.attrs(EdgeAttrs, entry, where, {"tail", "head", "component"})
        edges.append(Edge(ends[0], ends[1], attrs))

    rules = data.get("rules")
    if rules is not None:
        if not isinstance(rules, list) or any(isinstance(x, bool) or not isinstance(x, int) for x in rules):
            raise r.fail("rules", "expected a list of rule indices")
        for k, x in enumerate(rules):
            if x < 0:
                raise r.fail(f"rules[{k}]", f"a rule index must not be negative, got {x}")
        rules = tuple(rules)
    grammar = data.get("grammar") or {}
    if not isinstance(grammar, dict):
        raise r.fail("grammar", "expected an object with name and hash")
    for key in ("name", "hash"):
        if grammar.get(key) is not None:
            r.string(grammar[key], f"grammar.{key}")
    graph = Graph(nodes, edges)
    _check_tree(graph, r)
    _check_values(graph, r)
    _check_labels(graph, r, grammar.get("name"), grammar.get("hash"))
    design = Design(
        graph,
        rules,
        grammar.get("name"),
        grammar.get("hash"),
        {"nodes": node_components, "edges": edge_components},
    )
    stored = data.get("hash")
    if stored is not None and stored != design.hash:
        warnings.warn(
            f"{source}: stored hash {stored} differs from the design's hash {design.hash} "
            "(was the file edited?)",
            stacklevel=2,
        )
    return design


_NODE_RANGED = ("length", "radius", "density", "friction", "color")
_EDGE_RANGED = ("offset", "joint_rot", "kp", "kd", "torque", "limits", "color")


def _check_values(graph: Graph, r: _Reader) -> None:
    """Physical sanity, with the ranges grammar files are checked against (``attr_value_error``):
    sizes and densities positive, gains non-negative, offsets and colours in 0..1, rotations non-zero,
    limits not reversed."""
    for i, node in enumerate(graph.nodes):
        for key in _NODE_RANGED:
            problem = attr_value_error(key, getattr(node.attrs, key))
            if problem is not None:
                raise r.fail(f"nodes[{i}].{key}", problem)
    for m, edge in enumerate(graph.edges):
        for key in _EDGE_RANGED:
            problem = attr_value_error(key, getattr(edge.attrs, key))
            if problem is not None:
                raise r.fail(f"edges[{m}].{key}", problem)
        if edge.attrs.type is JointType.HINGE and math.fsum(a * a for a in edge.attrs.joint_axis) < 1e-12:
            raise r.fail(f"edges[{m}].joint_axis", "a hinge needs a non-zero axis")


def grammar_labels(grammar: Any) -> frozenset[str]:
    """Every label a design of ``grammar`` can carry: the start label, the labels its rules give and
    the labels they require (``""``, no label, included)."""
    labels = {"", grammar.start_label}
    for rule in grammar.rules:
        for side in (rule.lhs, rule.rhs):
            for item in (*side.nodes, *side.edges):
                labels.update((item.attrs.label, item.attrs.require_label))
    return frozenset(labels)


def _check_labels(graph: Graph, r: _Reader, grammar_name: Any, grammar_hash: Any) -> None:
    """Labels name a grammar's nonterminals; one the grammar does not know is a typo or a design of
    another grammar. Checked against the shipped default grammar for a design that names it (or names
    no grammar); a design that names another grammar is checked by the grammar it is used with."""
    default = default_grammar()
    if grammar_name not in (None, default.name) and grammar_hash != default.content_hash:
        return
    known = grammar_labels(default)
    for kind, items in (("nodes", graph.nodes), ("edges", graph.edges)):
        for i, item in enumerate(items):
            for key in ("label", "require_label"):
                value = getattr(item.attrs, key)
                if value not in known:
                    raise r.fail(
                        f"{kind}[{i}].{key}",
                        f"unknown label {value!r} (the default grammar's labels: "
                        f"{', '.join(sorted(x for x in known if x))})",
                    )


def _check_tree(graph: Graph, r: _Reader) -> None:
    """Reject graphs that cannot form one robot: self-loops, directed cycles and nodes the root does
    not reach (``build_robot`` would leave them out). A node may have several incoming edges (from
    one parent, as RoboGrammar's mirrored limbs, or from several): ``build_robot`` builds it once per
    path from the root."""
    children: list[list[int]] = [[] for _ in graph.nodes]
    for m, edge in enumerate(graph.edges):
        if edge.tail == edge.head:
            raise r.fail(f"edges[{m}]", "an edge may not join a node to itself")
        children[edge.tail].append(edge.head)
    state = [0] * len(graph.nodes)  # 0 new, 1 on stack, 2 done
    for start in range(len(graph.nodes)):
        if state[start]:
            continue
        stack = [(start, iter(children[start]))]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state[nxt] == 1:
                raise r.fail("edges", f"the graph has a directed cycle through node {nxt}")
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(children[nxt])))
    root = find_root(graph)
    reached = {root}
    todo = [root]
    while todo:
        for child in children[todo.pop()]:
            if child not in reached:
                reached.add(child)
                todo.append(child)
    for i in range(len(graph.nodes)):
        if i not in reached:
            raise r.fail("edges", f"node {i} is not connected to the root (node {root})")


def loads_design(text: str, source: str = "<design>") -> Design:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DesignError(f"{source}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    return design_from_dict(data, source)


def load_design(path: str | os.PathLike[str]) -> Design:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DesignError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise DesignError(f"{path}: is a directory, expected a design JSON file") from None
    except UnicodeDecodeError:
        raise DesignError(f"{path}: not a text file") from None
    return loads_design(text, str(path))


__all__ = [
    "ControlMode",
    "Design",
    "JointType",
    "Shape",
    "design_from_dict",
    "design_from_graph",
    "design_record",
    "design_to_dict",
    "dumps_design",
    "load_design",
    "loads_design",
    "record_key",
    "save_design",
]


def design_from_graph(graph: Graph, grammar: Any = None, rules: Any = None) -> Design:
    """A Design with provenance and component names taken from ``grammar`` (a Grammar) if given."""
    if grammar is None:
        return Design(graph, tuple(rules) if rules is not None else None)

    components = grammar_components(grammar)
    return Design(
        graph,
        tuple(rules) if rules is not None else None,
        grammar.name,
        grammar.content_hash,
        {
            "nodes": [components.link_name(n.attrs) for n in graph.nodes],
            "edges": [components.joint_name(e.attrs) for e in graph.edges],
        },
    )


# What a graph that does not make a design file raises on its way (decoded graphs can be malformed).
BUILD_ERRORS = (GlsoError, ValueError, KeyError, IndexError, AssertionError)


def design_record(
    graph: Graph, grammar: Any = None, rules: Any = None
) -> tuple[dict[str, Any] | None, str, str | None]:
    """How a results store keys a design graph: ``(design dict, canonical hash, None)``, or, for a
    graph that does not make a design file, ``(None, "x" + a digest of the graph, the error)``.

    Two graphs get the same key exactly when they are the same design, so a searcher can tell
    whether a graph was evaluated before by the keys of its run's records."""
    try:
        data = design_to_dict(design_from_graph(graph, grammar, rules))
        return data, data["hash"], None
    except BUILD_ERRORS as exc:
        digest = "x" + hashlib.sha256(repr(graph).encode()).hexdigest()[:15]
        return None, digest, " ".join(str(exc).split()) or type(exc).__name__


def record_key(graph: Graph, grammar: Any = None) -> str:
    """The key a results store gives ``graph`` (``design_record``'s hash)."""
    return design_record(graph, grammar)[1]
