"""Rewrite rules: a left-hand pattern ``L`` and a right-hand replacement ``R``.

A rule is written as one graph whose nodes and edges are tagged with the side(s) they belong to. A node
on both sides is *common* (preserved by the rewrite); an L edge and an R edge that share an ``id`` form a
*common edge* (the matched target edge survives, re-attached). The construction rules and error cases
follow RoboGrammar's ``createRuleFromGraph``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from glso.errors import GrammarError
from glso.grammar.graph import Edge, EdgeAttrs, Graph, Node, NodeAttrs


@dataclass(frozen=True, slots=True)
class RuleNode:
    """A node of a rule graph, with the sides it belongs to."""

    name: str
    attrs: NodeAttrs
    in_lhs: bool
    in_rhs: bool


@dataclass(frozen=True, slots=True)
class RuleEdge:
    """An edge of a rule graph (``tail -> head`` by node name), with the side it belongs to."""

    tail: str
    head: str
    attrs: EdgeAttrs
    in_lhs: bool
    in_rhs: bool


@dataclass(frozen=True, slots=True)
class Rule:
    """A compiled rewrite rule.

    ``common_nodes`` pairs (lhs node index, rhs node index) in rule node order; ``common_edges`` pairs
    (lhs edge index, rhs edge index) in LHS edge order.
    """

    name: str
    lhs: Graph
    rhs: Graph
    common_nodes: tuple[tuple[int, int], ...]
    common_edges: tuple[tuple[int, int], ...]

    @property
    def lhs_only_nodes(self) -> tuple[int, ...]:
        """LHS node indices whose matched target nodes the rule deletes."""
        common = {lhs for lhs, _ in self.common_nodes}
        return tuple(i for i in range(len(self.lhs.nodes)) if i not in common)


def _edge_where(name: str, edge: RuleEdge) -> str:
    """``rule 'NAME': edge TAIL -> HEAD``, for messages."""
    return f"rule {name!r}: edge {edge.tail} -> {edge.head}"


#: ``Node(name, attrs)`` and ``Edge(tail, head, attrs)`` without the named tuples' Python-level
#: ``__new__`` (a large grammar has hundreds of thousands).
_new_tuple = tuple.__new__


def make_rule(
    name: str,
    nodes: Iterable[RuleNode],
    edges: Iterable[RuleEdge],
    shared: dict[tuple[Any, ...], Any] | None = None,
) -> Rule:
    """Build a rule from its tagged nodes and edges (in file order).

    Raises GrammarError for the invalid cases: a node on neither side, an edge on both or neither
    side, an edge naming an unknown node, an edge id used twice on one side, or an empty LHS.

    Equal ``Node`` values (the same name and the same attribute set object) and equal tuples of
    common nodes or edges are made once and shared, within the rule and across the rules that pass
    the same ``shared`` dict (a reader's, for one grammar): they are immutable, and a large grammar
    repeats most of them, so sharing saves making them and the garbage collector's scanning them.
    (Edges are not shared: most carry an attribute set of their own, a joint id, and a dict entry
    for each cost more than it saved on a 40 MB grammar.)
    """
    if shared is None:
        shared = {}
    lhs_index: dict[str, int] = {}
    rhs_index: dict[str, int] = {}
    lhs_nodes: list[Node] = []
    rhs_nodes: list[Node] = []
    common_nodes: list[tuple[int, int]] = []
    new = _new_tuple
    for node in nodes:
        node_name, in_lhs, in_rhs = node.name, node.in_lhs, node.in_rhs
        # (every node before this one is on a side, or making the rule has failed)
        if node_name in lhs_index or node_name in rhs_index:
            raise GrammarError(f"rule {name!r}: node {node_name!r} is declared twice")
        key = (node_name, id(node.attrs))  # (the shared Node keeps the attribute set, and its id)
        made = shared.get(key)
        if made is None:
            made = shared[key] = new(Node, (node_name, node.attrs))
        if in_lhs:
            lhs_index[node_name] = len(lhs_nodes)
            lhs_nodes.append(made)
            if in_rhs:
                common_nodes.append((len(lhs_nodes) - 1, len(rhs_nodes)))
        elif not in_rhs:
            raise GrammarError(f"rule {name!r}: node {node_name!r} is in neither L nor R")
        if in_rhs:
            rhs_index[node_name] = len(rhs_nodes)
            rhs_nodes.append(made)
    if not lhs_nodes:
        raise GrammarError(f"rule {name!r}: L has no nodes")

    lhs_edges: list[Edge] = []
    rhs_edges: list[Edge] = []
    lhs_ids: dict[str, int] = {}
    rhs_ids: dict[str, int] = {}
    for edge in edges:
        if edge.in_lhs:
            if edge.in_rhs:
                raise GrammarError(
                    f"{_edge_where(name, edge)} is in both L and R; use two edges with the same id instead"
                )
            side, index, ids, label = lhs_edges, lhs_index, lhs_ids, "L"
        elif edge.in_rhs:
            side, index, ids, label = rhs_edges, rhs_index, rhs_ids, "R"
        else:
            raise GrammarError(f"{_edge_where(name, edge)} is in neither L nor R")
        tail, head, attrs = edge.tail, edge.head, edge.attrs
        if tail not in index or head not in index:
            end = tail if tail not in index else head
            raise GrammarError(f"{_edge_where(name, edge)}: node {end!r} is not in {label}")
        edge_id = attrs.id
        if edge_id:
            if edge_id in ids:
                raise GrammarError(f"{_edge_where(name, edge)}: edge id {edge_id!r} is used twice in {label}")
            ids[edge_id] = len(side)
        side.append(new(Edge, (index[tail], index[head], attrs)))

    common_edges = tuple(
        (lhs_edge, rhs_ids[edge_id]) for edge_id, lhs_edge in lhs_ids.items() if edge_id in rhs_ids
    )
    # The index pairs are shared by value (a key of pairs is never equal to a node's key: that holds
    # a name where these hold a pair).
    common = tuple(common_nodes)
    common = shared.setdefault(common, common)
    common_edges = shared.setdefault(common_edges, common_edges)
    return Rule(
        name,
        Graph(lhs_nodes, lhs_edges, name),
        Graph(rhs_nodes, rhs_edges, name),
        common,
        common_edges,
    )
