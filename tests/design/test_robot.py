"""Robot building: root choice, breadth-first order, mirroring, DOF order, mass normalisation."""

from __future__ import annotations

import math
import random

from glso.design.robot import BODY_RADIUS, build_robot, find_root
from glso.grammar.derive import derive, random_derivation
from glso.grammar.graph import Edge, EdgeAttrs, Graph, JointType, Node, NodeAttrs, Shape, axis_angle_to_quat
from tests.conftest import README_SEQUENCES


def test_bfs_order_parents_first_and_root_is_front_body(apr30):
    graph = derive(apr30, README_SEQUENCES["ridged"])
    robot = build_robot(graph)
    assert robot.links[0].parent == -1 and robot.links[0].joint_type is JointType.FREE
    assert all(link.parent < i for i, link in enumerate(robot.links) if i)
    # BFS: parent indices never decrease along the list
    parents = [link.parent for link in robot.links[1:]]
    assert parents == sorted(parents)
    assert math.isclose(robot.links[0].radius, BODY_RADIUS)


def test_mirrored_limbs_reflect_rotation_and_axis(apr30):
    graph = derive(apr30, [0, 2, 16, 8, 5, 6, 7])  # one body, one mirrored leg pair of one link
    robot = build_robot(graph)
    mounts = [i for i, link in enumerate(robot.links) if link.parent == 0]
    assert len(mounts) == 2
    a, b = (robot.links[i] for i in mounts)
    q = axis_angle_to_quat(0, 1, 0, 90)
    assert a.joint_rot == q and not a.mirror
    assert b.joint_rot == (q[0], -q[1], -q[2], q[3]) and b.mirror
    la, lb = (robot.links[robot.children(i)[0]] for i in mounts)
    assert lb.mirror  # inherited down the subtree
    assert la.joint_axis == (0.0, 1.0, 0.0) and lb.joint_axis == (0.0, 1.0, -0.0)


def test_mirror_flag_is_parent_xor_edge():
    n = NodeAttrs(shape=Shape.CAPSULE, length=0.1, radius=0.02)
    g = Graph(
        [Node("a", n), Node("b", n), Node("c", n)],
        [
            Edge(0, 1, EdgeAttrs(type=JointType.FIXED, mirror=True)),
            Edge(1, 2, EdgeAttrs(type=JointType.HINGE, mirror=True, joint_axis=(0, 0, 1))),
        ],
    )
    robot = build_robot(g)
    assert [link.mirror for link in robot.links] == [False, True, False]
    assert robot.links[2].joint_axis == (0, 0, 1)  # mirrored twice


def test_dof_order_is_hinges_in_bfs_order(apr30):
    robot = build_robot(derive(apr30, README_SEQUENCES["flat"]))
    dofs = robot.dof_links
    assert list(dofs) == sorted(dofs)
    assert all(robot.links[i].joint_type is JointType.HINGE for i in dofs)
    assert robot.n_dofs == len(dofs) == 11


def test_body_mass_is_normalised_to_045(apr30):
    rng = random.Random(5)
    for _ in range(200):
        robot = build_robot(random_derivation(apr30, rng).graph)
        body = [link for link in robot.links if math.isclose(link.radius, BODY_RADIUS)]
        assert math.isclose(sum(link.mass for link in body), 0.45, rel_tol=1e-12)
        limbs = [link for link in robot.links if not math.isclose(link.radius, BODY_RADIUS)]
        assert all(link.density == 1.0 for link in limbs)
    raw = build_robot(derive(apr30, README_SEQUENCES["flat"]), normalize=False)
    segments = [link for link in raw.links if link.radius == BODY_RADIUS]
    assert len(segments) == 8
    assert math.isclose(sum(link.mass for link in segments), 0.45 * 8)  # 0.15 m x 3 kg/m each


def test_partial_graphs_build(apr30):
    robot = build_robot(derive(apr30, [0, 1]))
    assert len(robot.links) == 4
    assert all(link.shape is Shape.NONE for link in robot.links)
    assert not robot.is_complete()
    assert robot.links[1].joint_type is JointType.NONE


def test_root_prefers_base_then_first_incoming_walk():
    n = NodeAttrs()
    g = Graph([Node("c", n), Node("b", n), Node("a", n)], [Edge(2, 1, EdgeAttrs()), Edge(1, 0, EdgeAttrs())])
    assert find_root(g) == 2
    g2 = Graph([Node("c", n), Node("b", NodeAttrs(base=True)), Node("a", n)], g.edges)
    assert find_root(g2) == 1
