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
