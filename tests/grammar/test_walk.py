"""The compact random walk equals the reference walk: same rules, same graph, same random numbers.

And a collection made with it (and with the compiled walk, where numba is installed) is
byte-identical to one made through the reference paths (the walk on ``Graph`` objects and the settle
model built as an ElementTree), for RoboGrammar's grammar, with one or two workers (in process and as
processes), and in random-topology mode.
"""

from __future__ import annotations

import random
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glso.data import collect as collect_module
from glso.data.collect import CollectSpec, collect
from glso.data.contacts import RestSim
from glso.grammar.derive import random_derivation, random_walk, random_walk_reference
from glso.grammar.grammar import Grammar
from glso.grammar.graph import EdgeAttrs, JointType, NodeAttrs, Shape
from glso.grammar.loader import load_grammar
from glso.grammar.rules import RuleEdge, RuleNode, make_rule
from glso.grammar.walk import compact_walker

NODE_LABELS = ["", "a", "b", "c"]
EDGE_LABELS = ["", "x", "y"]


def _same_walks(grammar: Grammar, seed: int, walks: int, max_depth: int) -> None:
    ref_rng, new_rng = random.Random(seed), random.Random(seed)
    for k in range(walks):
        ref = random_walk_reference(grammar, ref_rng, max_depth)
        new = random_walk(grammar, new_rng, max_depth)
        assert new.rules == ref.rules, f"walk {k}"
        assert new.graph == ref.graph, f"walk {k}: rules {ref.rules}"
    assert new_rng.getstate() == ref_rng.getstate()


@pytest.fixture(scope="module")
def default():
    return load_grammar(None)


def test_the_default_grammar_has_a_compact_walker(default, apr30):
    assert compact_walker(default) is not None
    assert compact_walker(apr30) is not None


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32), depth=st.sampled_from([1, 3, 10, 40]))
def test_compact_walk_equals_the_reference_on_robogrammars_grammar(seed, depth):
    _same_walks(load_grammar(None), seed, 60, depth)


def test_compact_walk_equals_the_reference_on_apr30_and_falls_back_on_node_replacement(
    apr30, node_replacement
):
    _same_walks(apr30, 3, 300, 40)
    # the segment rules match three-node paths: the reference walk runs them.
    assert compact_walker(node_replacement) is None
    _same_walks(node_replacement, 3, 50, 40)


def test_the_walk_falls_back_on_apr24(apr24):
    # apr24's body and limb-link rules match three-node paths, as the segment rules above do
    assert compact_walker(apr24) is None
    _same_walks(apr24, 3, 50, 40)


def test_random_derivations_are_unchanged(default):
    ref_rng, new_rng = random.Random(9), random.Random(9)
    for _ in range(100):
        new = random_derivation(default, new_rng)
        while True:  # random_derivation over the reference walk
            ref = random_walk_reference(default, ref_rng)
            if ref.graph.is_terminal():
                break
        assert new == ref


# ----------------------------------------------------------------------------------------------
# Random grammars of one-node and one-edge patterns


@st.composite
def _node_attrs(draw, require: bool) -> NodeAttrs:
    return NodeAttrs(
        label=draw(st.sampled_from(NODE_LABELS)),
        shape=draw(st.sampled_from([Shape.NONE, Shape.CAPSULE])),
        length=draw(st.sampled_from([1.0, 0.15])),
        require_label=draw(st.sampled_from(NODE_LABELS)) if require else "",
    )


@st.composite
def _edge_attrs(draw, edge_id: str, require: bool) -> EdgeAttrs:
    return EdgeAttrs(
        id=edge_id,
        label=draw(st.sampled_from(EDGE_LABELS)),
        type=draw(st.sampled_from([JointType.NONE, JointType.HINGE, JointType.FIXED])),
        require_label=draw(st.sampled_from(EDGE_LABELS)) if require else "",
    )


@st.composite
def _rule(draw, name: str):
    nodes: list[RuleNode] = []
    edges: list[RuleEdge] = []
    two = draw(st.booleans())
    lhs_names = ["p0", "p1"] if two else ["p0"]
    for node_name in lhs_names:
        common = draw(st.booleans())
        nodes.append(RuleNode(node_name, draw(_node_attrs(True)), True, common))
    lhs_id = ""
    if two:
        lhs_id = draw(st.sampled_from(["", "e"]))
        tail, head = draw(st.sampled_from([("p0", "p1"), ("p1", "p0")]))
        edges.append(RuleEdge(tail, head, draw(_edge_attrs(lhs_id, True)), True, False))
    for k in range(draw(st.integers(0, 2))):
        nodes.append(RuleNode(f"n{k}", draw(_node_attrs(False)), False, True))
    rhs_names = [n.name for n in nodes if n.in_rhs]
    if rhs_names:
        used_common_id = False
        for _ in range(draw(st.integers(0, 3))):
            tail = draw(st.sampled_from(rhs_names))
            head = draw(st.sampled_from(rhs_names))
            edge_id = ""
            if lhs_id and not used_common_id and draw(st.booleans()):
                edge_id, used_common_id = lhs_id, True
            edges.append(RuleEdge(tail, head, draw(_edge_attrs(edge_id, False)), False, True))
    return make_rule(name, nodes, edges)


@st.composite
def _grammars(draw) -> Grammar:
    rules = tuple(draw(_rule(f"r{i}")) for i in range(draw(st.integers(1, 7))))
    start = draw(st.sampled_from(["a", "b"]))
    return Grammar("random", rules, start_label=start, source="test")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grammar=_grammars(), seed=st.integers(0, 2**16), depth=st.integers(1, 12))
def test_compact_walk_equals_the_reference_on_random_grammars(grammar, seed, depth):
    assert compact_walker(grammar) is not None
    _same_walks(grammar, seed, 8, depth)


def test_parallel_matched_edges_move_in_target_order():
    # r0 hangs two parallel x-edges of different types under an "a" node; r1 matches them (one L edge,
    # both target edges) and moves them, in their target order, onto a new node.
    a, b = NodeAttrs(label="a", require_label="a"), NodeAttrs(label="b", require_label="b")
    hinge = EdgeAttrs(label="x", type=JointType.HINGE)
    fixed = EdgeAttrs(label="x", type=JointType.FIXED)
    r0 = make_rule(
        "fork",
        [RuleNode("p0", a, True, True), RuleNode("n", NodeAttrs(label="b"), False, True)],
        [RuleEdge("p0", "n", hinge, False, True), RuleEdge("p0", "n", fixed, False, True)],
    )
    r1 = make_rule(
        "move",
        [RuleNode("p0", a, True, True), RuleNode("p1", b, True, True), RuleNode("m", a, False, True)],
        [
            RuleEdge("p0", "p1", EdgeAttrs(id="e", require_label="x"), True, False),
            RuleEdge("p1", "m", EdgeAttrs(id="e"), False, True),
        ],
    )
    grammar = Grammar("parallel", (r0, r1), start_label="a")
    assert compact_walker(grammar) is not None
    for seed in range(20):
        _same_walks(grammar, seed, 5, 8)


def test_grammars_with_other_patterns_use_the_reference():
    a = NodeAttrs(label="a", require_label="a")
    rule = make_rule("two_nodes_no_edge", [RuleNode("p0", a, True, True), RuleNode("p1", a, True, True)], [])
    grammar = Grammar("g", (rule,), start_label="a")
    assert compact_walker(grammar) is None
    _same_walks(grammar, 1, 5, 5)


# ----------------------------------------------------------------------------------------------
# Whole collections, byte for byte


def _reference_collection(path, spec: CollectSpec) -> bytes:
    """The collection through the reference paths: the walk on ``Graph`` objects and the settle model
    built as an ElementTree."""
    with (
        mock.patch.object(collect_module, "random_walk", random_walk_reference),
        mock.patch.object(collect_module, "compiled_walker", lambda grammar: None),
        mock.patch.object(RestSim, "model_xml", RestSim.model_xml_tree),
    ):
        collect(path, spec, chunk_size=2, in_process=True)
    return path.read_bytes()


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), workers=st.integers(1, 2), n=st.integers(1, 4))
def test_collections_are_byte_identical_to_the_reference(tmp_path, seed, workers, n):
    spec = CollectSpec(n=n, seed=seed, workers=workers)
    folder = tmp_path / f"s{seed}-w{workers}-n{n}"
    folder.mkdir()
    reference = _reference_collection(folder / "ref.npz", spec)
    collect(folder / "new.npz", spec, chunk_size=2, in_process=True)
    assert (folder / "new.npz").read_bytes() == reference


@pytest.mark.parametrize("random_topology", [False, True])
def test_two_worker_processes_give_the_reference_file(tmp_path, random_topology):
    spec = CollectSpec(n=5, seed=4, workers=2, random_topology=random_topology)
    reference = _reference_collection(tmp_path / "ref.npz", spec)
    collect(tmp_path / "new.npz", spec, chunk_size=2)  # worker processes
    assert (tmp_path / "new.npz").read_bytes() == reference
