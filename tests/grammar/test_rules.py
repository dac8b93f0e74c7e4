"""Tests of glso.grammar.rules: ``make_rule`` sharing equal nodes and index pairs."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from glso.grammar.graph import EdgeAttrs, JointType, NodeAttrs, Shape
from glso.grammar.rules import RuleEdge, RuleNode, make_rule

_NODE_ATTRS = [NodeAttrs(), NodeAttrs(shape=Shape.CAPSULE), NodeAttrs(label="x")]
_EDGE_ATTRS = [EdgeAttrs(), EdgeAttrs(type=JointType.HINGE), EdgeAttrs(id="e"), EdgeAttrs(id="f")]


@st.composite
def _rule_parts(draw) -> tuple[list[RuleNode], list[RuleEdge]]:
    """The nodes and edges of a valid rule, their attribute sets drawn from a few shared objects
    (and now and then an equal copy, which is another object)."""
    sides = draw(st.lists(st.sampled_from(["L", "R", "both"]), min_size=1, max_size=4))
    sides[0] = "L" if sides[0] == "R" else sides[0]  # L is never empty
    nodes = []
    for i, side in enumerate(sides):
        attrs = draw(st.sampled_from(_NODE_ATTRS))
        attrs = attrs.replace() if draw(st.booleans()) else attrs  # an equal copy
        nodes.append(RuleNode(draw(st.sampled_from(["a", "b"])) + str(i), attrs, side != "R", side != "L"))
    edges, ids = [], {True: set(), False: set()}
    for _ in range(draw(st.integers(0, 4))):
        in_lhs = draw(st.booleans())
        ends = [n.name for n in nodes if (n.in_lhs if in_lhs else n.in_rhs)]
        attrs = draw(st.sampled_from(_EDGE_ATTRS))
        if ends and attrs.id not in ids[in_lhs]:
            ids[in_lhs].add(attrs.id or None)
            tail, head = draw(st.sampled_from(ends)), draw(st.sampled_from(ends))
            edges.append(RuleEdge(tail, head, attrs, in_lhs, not in_lhs))
    return nodes, edges


@settings(max_examples=200, deadline=None)
@given(parts=st.lists(_rule_parts(), min_size=1, max_size=4))
def test_rules_made_with_a_shared_dict_are_the_rules_made_alone(parts):
    shared: dict = {}
    together = [make_rule(f"r{k}", nodes, edges, shared) for k, (nodes, edges) in enumerate(parts)]
    alone = [make_rule(f"r{k}", nodes, edges) for k, (nodes, edges) in enumerate(parts)]
    assert together == alone and repr(together) == repr(alone)
    assert [hash(n) for r in together for n in r.lhs.nodes] == [hash(n) for r in alone for n in r.lhs.nodes]
    # equal values made from the same attribute set object are one object, in every rule
    made: dict = {}
    for rule in together:
        for graph in (rule.lhs, rule.rhs):
            for node in graph.nodes:
                assert made.setdefault((node.name, id(node.attrs)), node) is node
        assert made.setdefault(rule.common_nodes, rule.common_nodes) is rule.common_nodes


def test_a_common_node_is_one_object_on_both_sides():
    attrs = NodeAttrs(label="x")
    rule = make_rule("r", [RuleNode("a", attrs, True, True), RuleNode("b", attrs, False, True)], [])
    assert rule.lhs.nodes[0] is rule.rhs.nodes[0] and rule.common_nodes == ((0, 0),)
    assert rule.rhs.nodes[1].name == "b" and rule.rhs.nodes[1].attrs is attrs
