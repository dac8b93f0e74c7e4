"""Rewrite rules: a left-hand pattern ``L`` and a right-hand replacement ``R``.

A rule is written as one graph whose nodes and edges are tagged with the side(s) they belong to. A node
on both sides is *common* (preserved by the rewrite); an L edge and an R edge that share an ``id`` form a
*common edge* (the matched target edge survives, re-attached). The construction rules and error cases
follow RoboGrammar's ``createRuleFromGraph``.
"""

from __future__ import annotations

from dataclasses import dataclass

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


class _EdgeWhere:
    """``rule 'NAME': edge TAIL -> HEAD`` for messages, formatted when one is written."""

    __slots__ = ("edge", "name")

    def __init__(self, name: str, edge: RuleEdge) -> None:
        self.name, self.edge = name, edge

    def __format__(self, spec: str) -> str:
        return f"rule {self.name!r}: edge {self.edge.tail} -> {self.edge.head}"


def make_rule(name: str, nodes: list[RuleNode], edges: list[RuleEdge]) -> Rule:
    """Build a rule from its tagged nodes and edges (in file order).

    Raises GrammarError for the invalid cases: a node on neither side, an edge on both or neither
    side, an edge naming an unknown node, an edge id used twice on one side, or an empty LHS.
    """
    lhs_index: dict[str, int] = {}
    rhs_index: dict[str, int] = {}
    lhs = Graph(name=name)
    rhs = Graph(name=name)
    common_nodes: list[tuple[int, int]] = []
    seen: set[str] = set()
    for node in nodes:
        if node.name in seen:
            raise GrammarError(f"rule {name!r}: node {node.name!r} is declared twice")
        seen.add(node.name)
        if not node.in_lhs and not node.in_rhs:
            raise GrammarError(f"rule {name!r}: node {node.name!r} is in neither L nor R")
        if node.in_lhs:
            lhs_index[node.name] = len(lhs.nodes)
            lhs.nodes.append(Node(node.name, node.attrs))
        if node.in_rhs:
            rhs_index[node.name] = len(rhs.nodes)
            rhs.nodes.append(Node(node.name, node.attrs))
        if node.in_lhs and node.in_rhs:
            common_nodes.append((lhs_index[node.name], rhs_index[node.name]))
    if not lhs.nodes:
        raise GrammarError(f"rule {name!r}: L has no nodes")

    lhs_ids: dict[str, int] = {}
    rhs_ids: dict[str, int] = {}
    for edge in edges:
        where = _EdgeWhere(name, edge)  # formatted only in a message
        if edge.in_lhs and edge.in_rhs:
            raise GrammarError(f"{where} is in both L and R; use two edges with the same id instead")
        if not edge.in_lhs and not edge.in_rhs:
            raise GrammarError(f"{where} is in neither L nor R")
        side, index, ids, label = (
            (lhs, lhs_index, lhs_ids, "L") if edge.in_lhs else (rhs, rhs_index, rhs_ids, "R")
        )
        for end in (edge.tail, edge.head):
            if end not in index:
                raise GrammarError(f"{where}: node {end!r} is not in {label}")
        if edge.attrs.id:
            if edge.attrs.id in ids:
                raise GrammarError(f"{where}: edge id {edge.attrs.id!r} is used twice in {label}")
            ids[edge.attrs.id] = len(side.edges)
        side.edges.append(Edge(index[edge.tail], index[edge.head], edge.attrs))

    common_edges = tuple(
        (lhs_edge, rhs_ids[edge_id]) for edge_id, lhs_edge in lhs_ids.items() if edge_id in rhs_ids
    )
    return Rule(name, lhs, rhs, tuple(common_nodes), common_edges)
