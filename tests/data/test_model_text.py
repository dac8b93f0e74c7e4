"""The settle's shortcuts change nothing: the model text written directly (``glso.data.model_text``) is
the ElementTree path's, and the pre-check's shared zero-pose frames are the per-design ones."""

from __future__ import annotations

import random
from dataclasses import replace
from unittest import mock

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.data import contacts
from glso.data.contacts import ContactConfig, RestSim
from glso.design.mjcf import MotorModel, allowed_collision_pairs, quat_conj, quat_to_mat
from glso.design.robot import Robot, build_robot
from glso.grammar.derive import random_walk
from glso.grammar.graph import ControlMode
from glso.grammar.loader import load_grammar

_DEFAULT = load_grammar(None)


def _robots(grammar, seed: int, count: int) -> list[Robot]:
    rng = random.Random(seed)
    out: list[Robot] = []
    while len(out) < count:
        graph = random_walk(grammar, rng).graph
        if graph.is_terminal():
            out.append(build_robot(graph))
    return out


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_direct_text_is_the_element_tree_text(seed):
    sim = RestSim()
    for robot in _robots(_DEFAULT, seed, 30):
        assert sim._text.text(robot) is not None  # grammar designs are covered
        assert sim.model_xml(robot) == sim.model_xml_tree(robot)


def test_other_grammars_terrains_and_motors(node_replacement):
    robots = _robots(node_replacement, 1, 20) + _robots(_DEFAULT, 2, 20)
    for config in (ContactConfig(), ContactConfig(terrain="ridged", timestep=1 / 240)):
        sim = RestSim(config)
        for robot in robots:
            assert sim.model_xml(robot) == sim.model_xml_tree(robot)
    # velocity-mode hinges (wheels) and other gains, on a mirrored design (signed zeros in its text)
    robot = max(_robots(_DEFAULT, 3, 40), key=lambda r: len(r.links))
    velocity = ControlMode.VELOCITY
    wheels = Robot(tuple(replace(link, joint_control_mode=velocity, joint_kd=0.25) for link in robot.links))
    assert any(link.mirror for link in robot.links)
    sim = RestSim()
    for r in (robot, wheels):
        assert sim.model_xml(r) == sim.model_xml_tree(r)
    assert "<general " in sim.model_xml(wheels)[0]


def test_uncovered_robots_take_the_element_tree_path():
    robot = max(_robots(_DEFAULT, 4, 40), key=lambda r: len(r.links))
    sim = RestSim()
    mixed = Robot((replace(robot.links[0], friction=0.5), *robot.links[1:]))  # explicit contact pairs
    assert sim._text.text(mixed) is None
    assert sim.model_xml(mixed) == sim.model_xml_tree(mixed)
    assert "<pair " in sim.model_xml(mixed)[0]
    sim.motor = MotorModel.inertia_matched(timestep=sim.config.timestep)
    sim._text.motor = sim.motor
    assert sim._text.text(robot) is None
    assert sim.model_xml(robot) == sim.model_xml_tree(robot)


def _zero_pose_direct(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The zero pose computed link by link, nothing shared between designs (the oracle)."""
    n = len(robot.links)
    rot, pos = np.empty((n, 3, 3)), np.empty((n, 3))
    rot[0], pos[0] = np.eye(3), 0.0
    for i in range(1, n):
        link, parent = robot.links[i], robot.links[robot.links[i].parent]
        rot[i] = rot[link.parent] @ quat_to_mat(quat_conj(link.joint_rot))
        pos[i] = pos[link.parent] + rot[link.parent][:, 0] * (link.joint_pos * parent.length)
    lengths = np.array([link.length for link in robot.links])
    return pos, pos + rot[:, :, 0] * lengths[:, None]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), limit=st.sampled_from([3, 200_000]))
def test_the_shared_zero_pose_and_pairs_are_the_direct_ones(seed, limit):
    """``zero_pose_segments`` shares link-chain frames between designs (up to a cache limit) and the
    pre-check selects its pairs in one vectorised pass: the same bits and pairs as computed alone."""
    with mock.patch.object(contacts, "_CHAIN_LIMIT", limit):
        for robot in _robots(_DEFAULT, seed, 25):
            start, end = contacts.zero_pose_segments(robot)
            direct = _zero_pose_direct(robot)
            assert start.tobytes() == direct[0].tobytes() and end.tobytes() == direct[1].tobytes()
            i, j = contacts._collision_pairs(robot)
            assert list(zip(i.tolist(), j.tolist(), strict=True)) == allowed_collision_pairs(robot)
