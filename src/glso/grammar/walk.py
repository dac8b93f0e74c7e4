"""Random walks on a compact state, for grammars whose rule patterns are one node or one edge.

``glso.grammar.derive.random_walk`` builds a new ``Graph`` (node and edge tuples, attribute objects, a
``TargetIndex``) for every rule application; that object churn is most of a walk's cost. A
``CompactWalker`` runs the same walk on a state of small integers: a node is an id standing for a
(name, ``NodeAttrs``) pair, an edge a (tail position, head position, attribute id) triple, and a graph
is two position-ordered lists of them. Only the finished walk is turned into a ``Graph``.

It reproduces ``random_walk_reference`` exactly (the same rule sequence, the same graph with the same
node and edge order, the same random numbers drawn in the same order) for every grammar whose rules'
left-hand sides all have one of two shapes, which covers RoboGrammar's grammars:

* one node and no edge (``S``): the first target node (lowest position) carrying the required label,
  if any; when the rule deletes the node it must have no edge at all (the dangling condition);
* two nodes joined by one edge (``E``): the lexicographically first pair of target positions
  ``(j0, j1)``, ``j0 != j1``, with the required node labels and an edge in the pattern's direction with
  the required edge label, whose deleted nodes touch only the matched edges (all target edges in that
  direction between the pair that carry the label).

That is the first applicable match of ``glso.grammar.rewrite`` (injective, non-induced, lexicographic
in the target-index tuple, dangling condition), specialised to these shapes. Application follows
``rewrite.apply_rule``'s order: unmatched nodes, common nodes (updated as there), new right-hand
nodes; unmatched edges, moved common edges, new right-hand edges. ``compact_walker`` returns None for
any other grammar, and ``random_walk`` then falls back to the reference implementation.
"""

from __future__ import annotations

import random

from glso.grammar.grammar import Grammar
from glso.grammar.graph import Edge, EdgeAttrs, Graph, JointType, Node, NodeAttrs, Shape
from glso.grammar.rewrite import _common_update
from glso.grammar.rules import Rule

__all__ = ["CompactWalker", "compact_walker"]


class _Pattern:
    """One distinct left-hand side: its shape and what its first applicable match depends on."""

    __slots__ = (
        "backward",
        "edge_label",
        "label0",
        "label1",
        "members",
        "needs",
        "remove0",
        "remove1",
        "single",
    )

    def __init__(self, rule: Rule) -> None:
        lhs = rule.lhs
        removed = set(rule.lhs_only_nodes)
        self.single = len(lhs.nodes) == 1
        self.label0 = lhs.nodes[0].attrs.require_label
        self.remove0 = 0 in removed
        self.members: list[int] = []
        if self.single:
            self.label1 = ""
            self.edge_label = ""
            self.backward = False
            self.remove1 = False
        else:
            edge = lhs.edges[0]
            self.label1 = lhs.nodes[1].attrs.require_label
            self.edge_label = edge.attrs.require_label
            self.backward = edge.tail == 1  # the pattern edge runs p1 -> p0
            self.remove1 = 1 in removed
        # Node and edge labels that a target must carry for a match to exist.
        self.needs = frozenset(x for x in (self.label0, self.label1, self.edge_label) if x)

    @staticmethod
    def supports(rule: Rule) -> bool:
        lhs = rule.lhs
        if len(lhs.nodes) == 1:
            return not lhs.edges
        if len(lhs.nodes) == 2 and len(lhs.edges) == 1:
            edge = lhs.edges[0]
            return {edge.tail, edge.head} == {0, 1}
        return False

    def key(self) -> tuple:
        return (
            self.single,
            self.label0,
            self.label1,
            self.edge_label,
            self.backward,
            self.remove0,
            self.remove1,
        )


class _RuleOps:
    """A rule's right-hand side in compact terms."""

    __slots__ = ("common_edges", "common_nodes", "edge", "index", "new_edges", "new_nodes", "rhs_size")

    def __init__(self, index: int, rule: Rule, walker: CompactWalker) -> None:
        self.index = index
        self.rhs_size = len(rule.rhs.nodes)
        self.common_nodes = rule.common_nodes
        common_rhs = {rhs_i for _, rhs_i in rule.common_nodes}
        self.new_nodes = tuple(
            (i, walker.node_id(node.name, node.attrs))
            for i, node in enumerate(rule.rhs.nodes)
            if i not in common_rhs
        )
        # The L edge of an edge pattern: (L tail, L head, required label).
        self.edge = None
        if rule.lhs.edges:
            edge = rule.lhs.edges[0]
            self.edge = (edge.tail, edge.head, edge.attrs.require_label)
        self.common_edges = tuple(
            (rule.rhs.edges[rhs_m].tail, rule.rhs.edges[rhs_m].head) for _, rhs_m in rule.common_edges
        )
        common_rhs_edges = {rhs_m for _, rhs_m in rule.common_edges}
        self.new_edges = tuple(
            (edge.tail, edge.head, edge.attrs.label, walker.edge_id(edge.attrs))
            for m, edge in enumerate(rule.rhs.edges)
            if m not in common_rhs_edges
        )


class CompactWalker:
    """The compact random walk of one grammar (build it with ``compact_walker``)."""

    def __init__(self, grammar: Grammar) -> None:
        self.grammar = grammar
        # Node ids: (name, attrs) pairs; edge ids: EdgeAttrs values.
        self._node_ids: dict[tuple[str, NodeAttrs], int] = {}
        self.node_name: list[str] = []
        self.node_attrs: list[NodeAttrs] = []
        self.node_label: list[str] = []
        self.open_nodes: set[int] = set()  # nonterminal nodes (shape NONE)
        self._edge_ids: dict[EdgeAttrs, int] = {}
        self.edge_attrs: list[EdgeAttrs] = []
        self.edge_label: list[str] = []
        self.open_edges: set[int] = set()  # nonterminal edges (joint type NONE)
        self._updates: dict[tuple[int, int, int], int] = {}  # (node id, rule, rhs node) -> node id
        self.rules = grammar.rules
        self.ops = [_RuleOps(i, rule, self) for i, rule in enumerate(grammar.rules)]
        patterns: dict[tuple, _Pattern] = {}
        for i, rule in enumerate(grammar.rules):
            pattern = _Pattern(rule)
            pattern = patterns.setdefault(pattern.key(), pattern)
            pattern.members.append(i)
        self.patterns = list(patterns.values())
        self.pattern_of = [0] * len(grammar.rules)
        for k, pattern in enumerate(self.patterns):
            for i in pattern.members:
                self.pattern_of[i] = k
        start = grammar.start_graph()
        self.start_nodes = [self.node_id(node.name, node.attrs) for node in start.nodes]
        self.start_edges = [(e.tail, e.head, e.attrs.label, self.edge_id(e.attrs)) for e in start.edges]
        self.start_name = start.name

    # -- interning ---------------------------------------------------------------------------

    def node_id(self, name: str, attrs: NodeAttrs) -> int:
        key = (name, attrs)
        found = self._node_ids.get(key)
        if found is None:
            found = self._node_ids[key] = len(self.node_name)
            self.node_name.append(name)
            self.node_attrs.append(attrs)
            self.node_label.append(attrs.label)
            if attrs.shape is Shape.NONE:
                self.open_nodes.add(found)
        return found

    def edge_id(self, attrs: EdgeAttrs) -> int:
        found = self._edge_ids.get(attrs)
        if found is None:
            found = self._edge_ids[attrs] = len(self.edge_attrs)
            self.edge_attrs.append(attrs)
            self.edge_label.append(attrs.label)
            if attrs.type is JointType.NONE:
                self.open_edges.add(found)
        return found

    def _updated(self, node: int, rule: int, rhs_i: int) -> int:
        key = (node, rule, rhs_i)
        found = self._updates.get(key)
        if found is None:
            attrs = _common_update(self.node_attrs[node], self.rules[rule].rhs.nodes[rhs_i].attrs)
            found = self._updates[key] = self.node_id(self.node_name[node], attrs)
        return found

    # -- the walk ----------------------------------------------------------------------------

    def walk(self, rng: random.Random, max_depth: int) -> tuple[tuple[int, ...], Graph]:
        """One random derivation attempt, exactly as ``derive.random_walk_reference``."""
        nodes = list(self.start_nodes)
        edges = list(self.start_edges)
        rules: list[int] = []
        open_nodes, open_edges = self.open_nodes, self.open_edges
        node_label = self.node_label
        patterns, pattern_of = self.patterns, self.pattern_of
        rule_range = range(len(self.rules))
        apply = self._apply
        randrange = rng.randrange
        while len(rules) < max_depth:
            if open_nodes.isdisjoint(nodes) and open_edges.isdisjoint([e[3] for e in edges]):
                break
            labels = [node_label[x] for x in nodes]
            present = set(labels)
            present.update([e[2] for e in edges])
            matches = [_first_match(p, labels, edges) if p.needs <= present else None for p in patterns]
            options = [i for i in rule_range if matches[pattern_of[i]] is not None]
            if not options:
                break
            i = options[randrange(len(options))]
            nodes, edges = apply(i, matches[pattern_of[i]], nodes, edges)  # type: ignore[arg-type]
            rules.append(i)
        graph = Graph(
            [Node(self.node_name[x], self.node_attrs[x]) for x in nodes],
            [Edge(t, h, self.edge_attrs[a]) for t, h, _, a in edges],
            self.start_name,
        )
        return tuple(rules), graph

    def _apply(
        self, rule: int, match: tuple[int, ...], nodes: list[int], edges: list[tuple[int, int, str, int]]
    ) -> tuple[list[int], list[tuple[int, int, str, int]]]:
        ops = self.ops[rule]
        n = len(nodes)
        to_result = [-1] * n
        rhs_to_result = [-1] * ops.rhs_size
        out: list[int] = []
        for j in range(n):
            if j not in match:
                to_result[j] = len(out)
                out.append(nodes[j])
        for lhs_i, rhs_i in ops.common_nodes:
            j = match[lhs_i]
            to_result[j] = rhs_to_result[rhs_i] = len(out)
            out.append(self._updated(nodes[j], rule, rhs_i))
        for rhs_i, node in ops.new_nodes:
            rhs_to_result[rhs_i] = len(out)
            out.append(node)
        out_edges: list[tuple[int, int, str, int]] = []
        if ops.edge is not None:
            # The matched target edges: every edge jt -> jh carrying the pattern edge's label.
            lt, lh, elabel = ops.edge
            jt, jh = match[lt], match[lh]
            moved: list[tuple[int, int, str, int]] = []
            for e in edges:
                t, h, label, _ = e
                if t == jt and h == jh and (not elabel or label == elabel):
                    moved.append(e)
                else:
                    out_edges.append((to_result[t], to_result[h], label, e[3]))
            for rt, rh in ops.common_edges:  # an edge pattern has one L edge, so lhs_m == 0
                tail, head = rhs_to_result[rt], rhs_to_result[rh]
                for _, _, label, a in moved:
                    out_edges.append((tail, head, label, a))
        else:
            for t, h, label, a in edges:
                out_edges.append((to_result[t], to_result[h], label, a))
        for rt, rh, label, a in ops.new_edges:
            out_edges.append((rhs_to_result[rt], rhs_to_result[rh], label, a))
        return out, out_edges


def _first_match(
    p: _Pattern, labels: list[str], edges: list[tuple[int, int, str, int]]
) -> tuple[int, ...] | None:
    """The first applicable match of pattern ``p`` (target positions), or None."""
    label0 = p.label0
    if p.single:
        if not p.remove0:
            if not label0:
                return (0,) if labels else None
            return (labels.index(label0),) if label0 in labels else None
        touched = {e[0] for e in edges}
        touched.update([e[1] for e in edges])
        for j, x in enumerate(labels):
            if (not label0 or x == label0) and j not in touched:
                return (j,)
        return None
    label1, elabel, backward = p.label1, p.edge_label, p.backward
    pairs = []
    for t, h, label, _ in edges:
        if t == h or (elabel and label != elabel):
            continue
        if backward:
            t, h = h, t
        if (label0 and labels[t] != label0) or (label1 and labels[h] != label1):
            continue
        pairs.append((t, h))
    if not pairs:
        return None
    if not (p.remove0 or p.remove1):
        return min(pairs)
    for j0, j1 in sorted(set(pairs)):
        if _no_dangling(p, j0, j1, edges):
            return (j0, j1)
    return None


def _no_dangling(p: _Pattern, j0: int, j1: int, edges: list[tuple[int, int, str, int]]) -> bool:
    """Every edge touching a deleted node is a matched edge (tail -> head as the pattern edge, with its
    label)."""
    removed = []
    if p.remove0:
        removed.append(j0)
    if p.remove1:
        removed.append(j1)
    jt, jh = (j1, j0) if p.backward else (j0, j1)
    elabel = p.edge_label
    for t, h, label, _ in edges:
        if (t in removed or h in removed) and not (t == jt and h == jh and (not elabel or label == elabel)):
            return False
    return True


_walkers: dict[tuple, tuple[Grammar, CompactWalker | None]] = {}


def compact_walker(grammar: Grammar) -> CompactWalker | None:
    """The cached compact walker of ``grammar``, or None when a rule's left-hand side is neither one
    node nor one edge between two nodes (keyed by rule identity; the entry keeps the grammar alive)."""
    key = (grammar.start_label, *(id(rule) for rule in grammar.rules))
    entry = _walkers.get(key)
    if entry is None:
        supported = all(_Pattern.supports(rule) for rule in grammar.rules)
        entry = (grammar, CompactWalker(grammar) if supported else None)
        _walkers[key] = entry
    return entry[1]
