"""Matching, the dangling condition and rule application (reference semantics of RoboGrammar)."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from glso.grammar.derive import derive, random_walk
from glso.grammar.graph import Edge, EdgeAttrs, Graph, JointType, Node, NodeAttrs, Shape
from glso.grammar.rewrite import (
    TargetIndex,
    apply_rule,
    available_rules,
    find_matches,
    first_applicable_match,
    is_applicable,
    rule_set,
)

# ----------------------------------------------------------------------------------------------
# An independent, deliberately naive matcher written straight from the reference description: try
# every target node for every pattern node in order, check all edges each time. The fast matcher
# must agree with it exactly (same matches, same order, same edge lists).


def naive_matches(rule, target):
    pattern = rule.lhs
    out = []

    def edge_exists(tail, head, label):
        return any(
            e.tail == tail and e.head == head and (not label or e.attrs.label == label) for e in target.edges
        )

    def extend(assigned):
        i = len(assigned)
        if i == len(pattern.nodes):
            edges = []
            for pe in pattern.edges:
                jt, jh, label = assigned[pe.tail], assigned[pe.head], pe.attrs.require_label
                edges.append(
                    tuple(
                        m
                        for m, e in enumerate(target.edges)
                        if e.tail == jt and e.head == jh and (not label or e.attrs.label == label)
                    )
                )
            out.append((tuple(assigned), tuple(edges)))
            return
        for j in range(len(target.nodes)):
            if j in assigned:
                continue
            req = pattern.nodes[i].attrs.require_label
            if req and target.nodes[j].attrs.label != req:
                continue
            trial = [*assigned, j]
            ok = True
            for pe in pattern.edges:
                if max(pe.tail, pe.head) == i and not edge_exists(
                    trial[pe.tail], trial[pe.head], pe.attrs.require_label
                ):
                    ok = False
                    break
            if ok:
                extend(trial)

    extend([])
    return out


def naive_applicable(rule, target, nodes, edges):
    common = {lhs for lhs, _ in rule.common_nodes}
    removed = {nodes[i] for i in range(len(nodes)) if i not in common}
    matched = {m for group in edges for m in group}
    return all(
        m in matched or (e.tail not in removed and e.head not in removed) for m, e in enumerate(target.edges)
    )


def random_states(grammar, seed, count=8):
    rng = random.Random(seed)
    states = []
    for _ in range(count):
        d = random_walk(grammar, rng)
        # every intermediate state of the walk
        g = grammar.start_graph()
        states.append(g)
        for r in d.rules:
            g = apply_rule(grammar.rules[r], g, first_applicable_match(grammar.rules[r], g))
            states.append(g)
    return states


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_fast_matcher_equals_naive_matcher(apr30, node_replacement, seed):
    for grammar in (apr30, node_replacement):
        for state in random_states(grammar, seed, count=2):
            index = TargetIndex(state)
            for rule in grammar.rules:
                fast = [(m.nodes, m.edges) for m in find_matches(rule, state, index)]
                assert fast == naive_matches(rule, state)
                first = next(
                    ((n, e) for n, e in fast if naive_applicable(rule, state, n, e)),
                    None,
                )
                got = first_applicable_match(rule, state, index)
                assert (None if got is None else (got.nodes, got.edges)) == first
            # the grouped rule set (rules with one L pattern matched once) gives the same answers
            expected = [
                (i, (m.nodes, m.edges))
                for i, rule in enumerate(grammar.rules)
                if (m := first_applicable_match(rule, state, index)) is not None
            ]
            grouped = rule_set(grammar.rules).first_applicable_matches(index)
            assert [(i, (m.nodes, m.edges)) for i, m in grouped] == expected


def labelled(name, label="", **kw):
    return Node(name, NodeAttrs(label=label, **kw))


def test_matches_come_in_lexicographic_order(apr30):
    # Three labelled "limb" nodes hanging from one parent: end_limb (L: limb, parent->limb)
    # matches each of them, in ascending target index order.
    g = Graph(
        [labelled("p"), labelled("a", "limb"), labelled("x"), labelled("b", "limb"), labelled("c", "limb")],
        [Edge(0, 4, EdgeAttrs()), Edge(0, 1, EdgeAttrs()), Edge(2, 3, EdgeAttrs())],
    )
    rule = apr30.rules[apr30.rule_index("end_limb")]
    matches = [m.nodes for m in find_matches(rule, g)]
    assert matches == [(1, 0), (3, 2), (4, 0)]


def test_dangling_condition_blocks_deleting_a_connected_node(apr30):
    rule = apr30.rules[apr30.rule_index("end_limb")]
    # limb has a child: deleting it would leave limb->x dangling.
    g = Graph(
        [labelled("p"), labelled("limb", "limb"), labelled("x")],
        [Edge(0, 1, EdgeAttrs()), Edge(1, 2, EdgeAttrs())],
    )
    (match,) = list(find_matches(rule, g))
    assert not is_applicable(rule, match, TargetIndex(g))
    assert first_applicable_match(rule, g) is None
    # without the child edge it applies and deletes the node and its edge
    g2 = Graph([labelled("p"), labelled("limb", "limb"), labelled("x")], [Edge(0, 1, EdgeAttrs())])
    out = apply_rule(rule, g2, first_applicable_match(rule, g2))
    assert [n.name for n in out.nodes] == ["x", "p"]  # unmatched first, then common
    assert out.edges == []


def test_make_robot_then_append_body_order_and_reattachment(apr30):
    g = derive(apr30, [0])
    assert [(n.name, n.attrs.label) for n in g.nodes] == [
        ("head", "head"),
        ("body", "body"),
        ("tail", "tail"),
    ]
    assert [(e.tail, e.head, e.attrs.label) for e in g.edges] == [(0, 1, "body_joint"), (1, 2, "body_joint")]
    # type the body->tail joint first, so the re-attached edge is recognisable
    g = derive(apr30, [11], start=derive(apr30, [0, 11]))  # roll, roll: both body joints typed
    assert all(e.attrs.type is JointType.HINGE for e in g.edges)
    rule = apr30.rules[1]  # append_body
    out = apply_rule(rule, g, first_applicable_match(rule, g))
    # unmatched (head), common in rule order (tail, parent=old body), new (body)
    assert [n.name for n in out.nodes] == ["head", "tail", "body", "body"]
    assert [n.attrs.label for n in out.nodes] == ["head", "tail", "body", "body"]
    tails_heads = [(e.tail, e.head) for e in out.edges]
    assert tails_heads == [(0, 2), (2, 3), (3, 1)]
    # the old (typed) edge moved to the new body with its own attributes; a fresh nonterminal edge
    assert out.edges[1].attrs == g.edges[1].attrs and out.edges[1].attrs.type is JointType.HINGE
    assert out.edges[2].attrs.label == "body_joint" and out.edges[2].attrs.type is JointType.NONE


def test_terminalised_nodes_lose_their_label_and_typed_edges_are_fresh(apr30):
    g = derive(apr30, [0, 3, 10])
    body = g.nodes[[n.name for n in g.nodes].index("body")]
    assert body.attrs.label == "" and body.attrs.shape is Shape.CAPSULE
    assert (body.attrs.length, body.attrs.radius, body.attrs.density) == (0.15, 0.045, 3.0)
    assert body.attrs.require_label == ""
    fixed = [e for e in g.edges if e.attrs.type is JointType.FIXED]
    assert len(fixed) == 1 and fixed[0].attrs.label == "" and fixed[0].attrs.id == ""


def test_end_head_makes_the_first_body_the_root(apr30):
    from glso.design.robot import find_root

    g = derive(apr30, [0, 7])
    assert [n.name for n in g.nodes] == ["tail", "body"]
    assert g.nodes[find_root(g)].name == "body"


def test_legs_are_two_parallel_edges_one_mirrored(apr30):
    g = derive(apr30, [0, 2])
    mounts = [m for m, e in enumerate(g.edges) if g.nodes[e.head].name == "limb_mount"]
    assert len(mounts) == 2
    assert g.edges[mounts[0]].head == g.edges[mounts[1]].head
    assert [g.edges[m].attrs.mirror for m in mounts] == [False, True]


def test_node_replacement_moves_both_edges(node_replacement):
    grammar = node_replacement  # a segment placeholder in mid-chain becomes a link with two fins
    rule = grammar.rules[grammar.rule_index("make_finned_segment")]
    assert len(rule.common_edges) == 2
    g = derive(grammar, [0])
    out = apply_rule(rule, g, first_applicable_match(rule, g))
    old_names = {n.name for n in g.nodes}
    new = [n for n in out.nodes if n.name not in old_names]
    assert new and all(n.attrs.label == "" for n in new if n.attrs.shape is Shape.CAPSULE)
    assert "segment" not in [n.attrs.label for n in out.nodes]
    link = next(k for k, n in enumerate(out.nodes) if n.attrs.radius == 0.04)
    assert any(e.head == link and e.attrs.label == "link" for e in out.edges)
    assert any(e.tail == link and e.attrs.label == "link" for e in out.edges)


def test_node_replacement_needs_parent_and_child(node_replacement):
    # after end_head the segment has no parent: the segment rules cannot apply to it
    grammar = node_replacement
    g = derive(grammar, [0, grammar.rule_index("end_head")])
    available = available_rules(grammar.rules, g)
    assert grammar.rule_index("make_finned_segment") not in available
    assert grammar.rule_index("make_plain_segment") not in available
    assert grammar.rule_index("make_finned_segment") in available_rules(grammar.rules, derive(grammar, [0]))


def test_parallel_edges_map_together():
    from glso.grammar.rules import RuleEdge, RuleNode, make_rule

    rule = make_rule(
        "retarget",
        [
            RuleNode("a", NodeAttrs(require_label="a", label="a"), True, True),
            RuleNode("b", NodeAttrs(require_label="b"), True, False),
            RuleNode("c", NodeAttrs(label="c"), False, True),
        ],
        [
            RuleEdge("a", "b", EdgeAttrs(id="e"), True, False),
            RuleEdge("a", "c", EdgeAttrs(id="e"), False, True),
        ],
    )
    g = Graph(
        [labelled("A", "a"), labelled("B", "b")],
        [Edge(0, 1, EdgeAttrs(offset=0.25)), Edge(0, 1, EdgeAttrs(offset=0.75, mirror=True))],
    )
    match = first_applicable_match(rule, g)
    assert match.edges == ((0, 1),)
    out = apply_rule(rule, g, match)
    assert [n.name for n in out.nodes] == ["A", "c"]
    assert [(e.tail, e.head, e.attrs.offset, e.attrs.mirror) for e in out.edges] == [
        (0, 1, 0.25, False),
        (0, 1, 0.75, True),
    ]


def test_rule_set_groups_rules_with_one_pattern(apr30):
    groups = rule_set(apr30.rules).groups
    assert len(groups) == 10  # 20 rules, 10 distinct left-hand sides (with their deleted nodes)
    assert sorted(i for _, members in groups for i in members) == list(range(20))
    assert (10, 11, 12, 13) in [members for _, members in groups]
    assert rule_set(apr30.rules) is rule_set(list(apr30.rules))  # cached by rule identity
