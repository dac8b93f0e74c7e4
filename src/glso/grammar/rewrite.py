"""Rule matching and application with RoboGrammar's exact semantics.

Matching (``find_matches``): injective maps from the rule's L nodes to target nodes, assigned in L order,
each tried against target nodes in ascending index order, so matches come out in lexicographic order of
the target-index tuple. A pattern node with ``require_label`` needs a target node with that ``label``; a
pattern edge needs at least one target edge in the same direction between the mapped nodes (with the
required label, if any). Matches are not induced. Each pattern edge maps to the list of *all* target
edges that pass its test.

Applicability (``is_applicable``) is the dangling condition: every target edge touching a node the rule
deletes must itself be matched by an L edge.

Application (``apply_rule``) builds the result in this order, which later first-match choices, link
order and DOF order depend on: unmatched target nodes; common nodes (target copies, updated with the
rule node's non-default attributes); new R nodes; unmatched target edges; matched target edges of common
edges, moved to the R endpoints with their own attributes; new R edges.

The candidate pruning below (label index, adjacency) only skips target nodes that the plain scan would
reject, so the result and its order are exactly those of the exhaustive backtracking search.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from glso.grammar.graph import DEFAULT_NODE_ATTRS, NODE_ATTR_NAMES, Edge, Graph, Node, NodeAttrs
from glso.grammar.rules import Rule


@dataclass(frozen=True, slots=True)
class Match:
    """A match of a rule's L graph: ``nodes[i]`` is the target node of L node ``i``; ``edges[m]`` the
    target edge indices matched by L edge ``m``."""

    nodes: tuple[int, ...]
    edges: tuple[tuple[int, ...], ...]


class TargetIndex:
    """Lookup tables over a target graph, shared by all rules matched against it."""

    __slots__ = ("_by_edge_label", "by_label", "edge_labels", "graph", "in_edges", "out_edges")

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        n = len(graph.nodes)
        by_label: dict[str, list[int]] = {}
        for i, node in enumerate(graph.nodes):
            label = node.attrs.label
            if label in by_label:
                by_label[label].append(i)
            else:
                by_label[label] = [i]
        self.by_label = by_label
        out_edges: list[list[int]] = [[] for _ in range(n)]
        in_edges: list[list[int]] = [[] for _ in range(n)]
        labels = set()
        for m, (tail, head, attrs) in enumerate(graph.edges):
            out_edges[tail].append(m)
            in_edges[head].append(m)
            labels.add(attrs.label)
        self.out_edges = out_edges
        self.in_edges = in_edges
        self.edge_labels = labels
        self._by_edge_label: dict[tuple[str, str], list[int]] | None = None

    def edge_label_ends(self, kind: str, label: str) -> list[int]:
        """Sorted tails (``kind == "tail"``) or heads of the edges labelled ``label`` (built lazily)."""
        if self._by_edge_label is None:
            ends: dict[tuple[str, str], set[int]] = {}
            for tail, head, attrs in self.graph.edges:
                ends.setdefault(("tail", attrs.label), set()).add(tail)
                ends.setdefault(("head", attrs.label), set()).add(head)
            self._by_edge_label = {k: sorted(v) for k, v in ends.items()}
        return self._by_edge_label.get((kind, label), [])


@dataclass(frozen=True, slots=True)
class _EdgeCheck:
    """A pattern edge to test when its later endpoint is assigned."""

    edge: int  # pattern edge index
    other: int  # the already-assigned (or same) pattern node
    outgoing: bool  # True: the node being assigned is the tail
    label: str  # required target edge label ("" = any)


class CompiledPattern:
    """A rule's L graph prepared for fast matching."""

    __slots__ = (
        "checks",
        "edge_ends",
        "edge_labels",
        "hints",
        "key",
        "labels",
        "needed_edge_labels",
        "needed_node_labels",
        "removed",
        "size",
    )

    def __init__(self, lhs: Graph, removed: tuple[int, ...] = ()) -> None:
        self.size = len(lhs.nodes)
        self.removed = removed  # L nodes whose targets the rule deletes
        self.labels = [node.attrs.require_label for node in lhs.nodes]
        self.checks: list[list[_EdgeCheck]] = [[] for _ in range(self.size)]
        self.edge_ends = [(e.tail, e.head) for e in lhs.edges]
        self.edge_labels = [e.attrs.require_label for e in lhs.edges]
        # Everything matching depends on: rules with equal keys have the same matches, in the same order.
        self.key = (tuple(self.labels), tuple(self.edge_ends), tuple(self.edge_labels), tuple(removed))
        # Labels that must be present in the target at all: a cheap test that rejects most rules.
        self.needed_node_labels = frozenset(x for x in self.labels if x)
        self.needed_edge_labels = frozenset(x for x in self.edge_labels if x)
        # Candidate hints: (kind, label) used to restrict target nodes for an unlabelled node.
        self.hints: list[tuple[str, str] | None] = [None] * self.size
        for m, edge in enumerate(lhs.edges):
            label = edge.attrs.require_label
            # RoboGrammar tests an edge at node i when i is its head and tail <= i, or its tail and
            # head <= i (the head test first, so a self-loop is tested once, as incoming).
            i = max(edge.tail, edge.head)
            if edge.head == i:
                self.checks[i].append(_EdgeCheck(m, edge.tail, False, label))
            else:
                self.checks[i].append(_EdgeCheck(m, edge.head, True, label))
        for i in range(self.size):
            if self.labels[i] or any(c.other < i for c in self.checks[i]):
                continue
            for m, (tail, head) in enumerate(self.edge_ends):
                label = self.edge_labels[m]
                if label and tail == i:
                    self.hints[i] = ("tail", label)
                    break
                if label and head == i:
                    self.hints[i] = ("head", label)
                    break

    def may_match(self, index: TargetIndex) -> bool:
        """False when a required node or edge label is absent from the target (so no match exists)."""
        return index.by_label.keys() >= self.needed_node_labels and (
            index.edge_labels >= self.needed_edge_labels
        )

    def first_applicable(self, index: TargetIndex) -> Match | None:
        """The first match (lexicographic order) that satisfies the dangling condition."""
        nodes = self.first_applicable_nodes(index)
        return None if nodes is None else Match(nodes, self.edge_mapping(nodes, index))

    def first_applicable_nodes(self, index: TargetIndex) -> tuple[int, ...] | None:
        """Node mapping of ``first_applicable`` (cheaper: edges are mapped only when needed)."""
        if not self.may_match(index):
            return None
        return self._search(0, [], index)

    def _search(self, i: int, assigned: list[int], index: TargetIndex) -> tuple[int, ...] | None:
        # Plain recursion (no generators): this is the innermost loop of every derivation.
        last = i + 1 == self.size
        for j in self._candidates(i, assigned, index):
            if j in assigned or not self._edges_ok(i, j, assigned, index):
                continue
            assigned.append(j)
            if last:
                nodes = tuple(assigned)
                if not self.removed or _no_dangling(
                    self.removed, Match(nodes, self.edge_mapping(nodes, index)), index
                ):
                    return nodes
            else:
                found = self._search(i + 1, assigned, index)
                if found is not None:
                    return found
            assigned.pop()
        return None

    def _candidates(self, i: int, assigned: list[int], index: TargetIndex) -> list[int] | range:
        label = self.labels[i]
        if label:
            return index.by_label.get(label, ())  # type: ignore[return-value]
        for check in self.checks[i]:
            if check.other < i:
                j = assigned[check.other]
                graph = index.graph
                if check.outgoing:  # i is the tail; candidates are tails of edges into j
                    return sorted({graph.edges[m].tail for m in index.in_edges[j]})
                return sorted({graph.edges[m].head for m in index.out_edges[j]})
        hint = self.hints[i]
        if hint is not None:
            return index.edge_label_ends(*hint)
        return range(len(index.graph.nodes))

    def _edges_ok(self, i: int, j: int, assigned: list[int], index: TargetIndex) -> bool:
        graph = index.graph
        for check in self.checks[i]:
            k = j if check.other == i else assigned[check.other]
            if check.outgoing:
                candidates, end = index.out_edges[j], k
                if not any(
                    graph.edges[m].head == end
                    and (not check.label or graph.edges[m].attrs.label == check.label)
                    for m in candidates
                ):
                    return False
            else:
                candidates, end = index.in_edges[j], k
                if not any(
                    graph.edges[m].tail == end
                    and (not check.label or graph.edges[m].attrs.label == check.label)
                    for m in candidates
                ):
                    return False
        return True

    def node_matches(self, index: TargetIndex) -> Iterator[tuple[int, ...]]:
        """Yield node mappings in lexicographic order of the target-index tuple."""
        assigned: list[int] = []
        size = self.size

        def extend(i: int) -> Iterator[tuple[int, ...]]:
            for j in self._candidates(i, assigned, index):
                if j in assigned:
                    continue
                if not self._edges_ok(i, j, assigned, index):
                    continue
                assigned.append(j)
                if i + 1 == size:
                    yield tuple(assigned)
                else:
                    yield from extend(i + 1)
                assigned.pop()

        yield from extend(0)

    def edge_mapping(self, nodes: tuple[int, ...], index: TargetIndex) -> tuple[tuple[int, ...], ...]:
        graph = index.graph
        result = []
        for (tail, head), label in zip(self.edge_ends, self.edge_labels, strict=True):
            jt, jh = nodes[tail], nodes[head]
            result.append(
                tuple(
                    m
                    for m in index.out_edges[jt]
                    if graph.edges[m].head == jh and (not label or graph.edges[m].attrs.label == label)
                )
            )
        return tuple(result)


_compiled: dict[int, tuple[Rule, CompiledPattern]] = {}


def compiled_pattern(rule: Rule) -> CompiledPattern:
    """The cached compiled L pattern of a rule."""
    entry = _compiled.get(id(rule))
    if entry is None or entry[0] is not rule:
        entry = (rule, CompiledPattern(rule.lhs, rule.lhs_only_nodes))
        _compiled[id(rule)] = entry
    return entry[1]


def find_matches(rule: Rule, target: Graph, index: TargetIndex | None = None) -> Iterator[Match]:
    """All matches of the rule's L graph in ``target``, in lexicographic order (not only applicable)."""
    pattern = compiled_pattern(rule)
    index = index or TargetIndex(target)
    for nodes in pattern.node_matches(index):
        yield Match(nodes, pattern.edge_mapping(nodes, index))


def is_applicable(rule: Rule, match: Match, index: TargetIndex) -> bool:
    """The dangling condition: no unmatched target edge may touch a node the rule deletes."""
    return _no_dangling(compiled_pattern(rule).removed, match, index)


def _no_dangling(removed_lhs: tuple[int, ...], match: Match, index: TargetIndex) -> bool:
    removed = {match.nodes[i] for i in removed_lhs}
    if not removed:
        return True
    matched = {m for edges in match.edges for m in edges}
    for j in removed:
        for m in index.in_edges[j]:
            if m not in matched:
                return False
        for m in index.out_edges[j]:
            if m not in matched:
                return False
    return True


def first_applicable_match(rule: Rule, target: Graph, index: TargetIndex | None = None) -> Match | None:
    """The match every search applies a rule at, or None if the rule is not applicable."""
    return compiled_pattern(rule).first_applicable(index or TargetIndex(target))


def compiled_patterns(rules: tuple[Rule, ...] | list[Rule]) -> list[CompiledPattern]:
    return [compiled_pattern(rule) for rule in rules]


class RuleSet:
    """A rule list's compiled patterns, grouped so that rules with the same L pattern (the same
    ``CompiledPattern.key``) are matched once per target: the default grammar's 20 rules have 10
    distinct patterns (its four body-joint rules share one, its six limb-joint rules another)."""

    __slots__ = ("groups", "n_rules", "patterns")

    def __init__(self, rules: tuple[Rule, ...] | list[Rule]) -> None:
        self.patterns = compiled_patterns(rules)
        self.n_rules = len(self.patterns)
        members: dict[tuple, list[int]] = {}
        for i, pattern in enumerate(self.patterns):
            members.setdefault(pattern.key, []).append(i)
        self.groups = [(self.patterns[group[0]], tuple(group)) for group in members.values()]

    def first_applicable_nodes(self, index: TargetIndex) -> list[tuple[int, tuple[int, ...]]]:
        """(rule index, node mapping of its first applicable match) of every applicable rule, in rule
        order."""
        found: list[tuple[int, ...] | None] = [None] * self.n_rules
        for pattern, group in self.groups:
            nodes = pattern.first_applicable_nodes(index)
            if nodes is not None:
                for i in group:
                    found[i] = nodes
        return [(i, nodes) for i, nodes in enumerate(found) if nodes is not None]

    def first_applicable_matches(self, index: TargetIndex) -> list[tuple[int, Match]]:
        """(rule index, first applicable match) of every applicable rule, in rule order."""
        return [
            (i, Match(nodes, self.patterns[i].edge_mapping(nodes, index)))
            for i, nodes in self.first_applicable_nodes(index)
        ]


_rule_sets: dict[tuple[int, ...], tuple[tuple[Rule, ...], RuleSet]] = {}


def rule_set(rules: tuple[Rule, ...] | list[Rule]) -> RuleSet:
    """The cached ``RuleSet`` of a rule list (keyed by rule identity; the entry keeps the rules alive)."""
    rules = tuple(rules)
    key = tuple(id(rule) for rule in rules)
    entry = _rule_sets.get(key)
    if entry is None:
        entry = (rules, RuleSet(rules))
        _rule_sets[key] = entry
    return entry[1]


def available_rules(rules: tuple[Rule, ...] | list[Rule], target: Graph) -> list[int]:
    """Indices of the rules that have at least one applicable match in ``target``."""
    index = TargetIndex(target)
    return [i for i, rule in enumerate(rules) if first_applicable_match(rule, target, index)]


_common_updates: dict[tuple[NodeAttrs, NodeAttrs], NodeAttrs] = {}


def _updated_common_node(target_node: Node, rule_attrs: NodeAttrs) -> Node:
    key = (target_node.attrs, rule_attrs)
    updated = _common_updates.get(key)
    if updated is None:
        updated = _common_update(target_node.attrs, rule_attrs)
        if len(_common_updates) < 100_000:  # attribute sets are few; bound the memo anyway
            _common_updates[key] = updated
    return Node(target_node.name, updated)


def _common_update(attrs: NodeAttrs, rule_attrs: NodeAttrs) -> NodeAttrs:
    changes = {
        name: value
        for name in NODE_ATTR_NAMES
        if (value := getattr(rule_attrs, name)) != getattr(DEFAULT_NODE_ATTRS, name)
    }
    if rule_attrs.require_label:
        changes["label"] = rule_attrs.label
    changes["require_label"] = ""
    return attrs.replace(**changes)


def apply_rule(rule: Rule, target: Graph, match: Match) -> Graph:
    """Rewrite ``target`` with ``rule`` at ``match`` (which must be applicable)."""
    n_target = len(target.nodes)
    target_to_result = [-1] * n_target
    rhs_to_result = [-1] * len(rule.rhs.nodes)
    nodes: list[Node] = []

    in_lhs = set(match.nodes)
    for i, node in enumerate(target.nodes):
        if i not in in_lhs:
            target_to_result[i] = len(nodes)
            nodes.append(node)
    for lhs_i, rhs_i in rule.common_nodes:
        j = match.nodes[lhs_i]
        target_to_result[j] = len(nodes)
        rhs_to_result[rhs_i] = len(nodes)
        nodes.append(_updated_common_node(target.nodes[j], rule.rhs.nodes[rhs_i].attrs))
    common_rhs = {rhs_i for _, rhs_i in rule.common_nodes}
    for i, node in enumerate(rule.rhs.nodes):
        if i not in common_rhs:
            rhs_to_result[i] = len(nodes)
            nodes.append(node)

    edges: list[Edge] = []
    matched = {m for group in match.edges for m in group}
    for m, edge in enumerate(target.edges):
        if m not in matched:
            tail, head = target_to_result[edge.tail], target_to_result[edge.head]
            if tail < 0 or head < 0:
                raise ValueError(f"rule {rule.name!r}: the match leaves a dangling edge")
            edges.append(Edge(tail, head, edge.attrs))
    for lhs_m, rhs_m in rule.common_edges:
        r_edge = rule.rhs.edges[rhs_m]
        tail, head = rhs_to_result[r_edge.tail], rhs_to_result[r_edge.head]
        for m in match.edges[lhs_m]:
            edges.append(Edge(tail, head, target.edges[m].attrs))
    common_rhs_edges = {rhs_m for _, rhs_m in rule.common_edges}
    for m, edge in enumerate(rule.rhs.edges):
        if m not in common_rhs_edges:
            edges.append(Edge(rhs_to_result[edge.tail], rhs_to_result[edge.head], edge.attrs))
    return Graph(nodes, edges, target.name)
