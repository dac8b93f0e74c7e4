"""Properties over random derivations: every design builds, exports to MJCF that MuJoCo compiles,
and keeps its DOF count through export."""

from __future__ import annotations

import random

import mujoco
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.design.mjcf import robot_to_mjcf
from glso.design.robot import build_robot
from glso.grammar.derive import random_derivation
from glso.grammar.loader import load_grammar

DEFAULT = load_grammar(None)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 1_000_000))
def test_random_designs_export_to_compiling_mjcf(seed):
    d = random_derivation(DEFAULT, random.Random(seed))
    robot = build_robot(d.graph)
    assert robot.is_complete()
    model = mujoco.MjModel.from_xml_string(robot_to_mjcf(robot))
    assert model.nu == robot.n_dofs
    assert model.njnt == robot.n_dofs + 1  # hinges plus the free root joint
    assert abs(sum(model.body_mass) - robot.mass) < 1e-9


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 1_000_000))
def test_link_count_equals_built_links(seed):
    """``link_count`` (the collector's cheap size filter) counts exactly the links ``build_robot`` makes,
    for complete and partial derivations, and stops at its limit."""
    from glso.design.robot import link_count
    from glso.grammar.derive import random_walk

    d = random_walk(DEFAULT, random.Random(seed))
    n = len(build_robot(d.graph).links)
    assert link_count(d.graph) == n
    assert link_count(d.graph, limit=5) == min(n, 6)


def test_link_count_counts_parallel_edges_twice():
    """A node reached by two parallel edges is instantiated twice, so its subtree counts twice."""
    from glso.design.robot import link_count
    from glso.grammar.graph import Edge, EdgeAttrs, Graph, Node, NodeAttrs

    nodes = [Node(f"n{i}", NodeAttrs(label="x")) for i in range(3)]
    edges = [Edge(0, 1, EdgeAttrs()), Edge(0, 1, EdgeAttrs()), Edge(1, 2, EdgeAttrs())]
    graph = Graph(nodes, edges)
    assert link_count(graph) == len(build_robot(graph).links) == 5
