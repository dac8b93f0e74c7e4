"""Presimulation: placement (front at x = 0, lowest point on the ground) and rest self-collision."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from glso.design.robot import build_robot
from glso.grammar.derive import derive
from glso.grammar.graph import EdgeAttrs, JointType, axis_angle_to_quat
from glso.grammar.loader import load_grammar
from glso.sim.model import build_model
from glso.sim.presim import geom_aabb, presimulate
from tests.design.test_mjcf import BODY, LIMB, chain_robot, folded_robot, hinge, legged_robot


def placed_extent(robot, init_pos):
    sim = build_model(robot, None, init_pos=init_pos)
    data = sim.make_data()
    boxes = [geom_aabb(sim.model, data, g) for g in sim.link_geom]
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


def test_single_capsule_placement_is_exact():
    result = presimulate(chain_robot(nodes=[BODY]))
    # the body lies along -x from its start point; its COM starts at the origin
    (lx, ly, lz), (ux, uy, uz) = result.aabb
    assert (ux, uy) == pytest.approx((0.075 + 0.045, 0.045))
    assert lx == pytest.approx(-0.12) and ly == pytest.approx(-0.045)
    assert uz - lz == pytest.approx(0.09)  # fell a little during the step, shape unchanged
    assert lz < -0.045
    assert result.init_pos == (pytest.approx(-0.12), 0.0, -lz)
    assert not result.self_collision


def test_placement_puts_front_at_zero_and_feet_on_the_ground():
    robot = legged_robot()
    result = presimulate(robot)
    lower, upper = placed_extent(robot, result.init_pos)
    # measured after one step under gravity, as in RoboGrammar: the robot had fallen g dt^2
    fall = 9.81 / 240**2
    assert upper[0] == pytest.approx(0.0, abs=1e-9)
    assert lower[2] == pytest.approx(fall, rel=1e-6)
    assert result.init_pos[1] == 0.0
    assert not result.self_collision


def test_aabb_is_exact_for_tilted_capsules_and_cylinders():
    tilt = EdgeAttrs(type=JointType.FIXED, joint_rot=axis_angle_to_quat(0, 0, 1, 45))
    robot = chain_robot(tilt, nodes=[LIMB, LIMB])
    sim = build_model(robot, None, init_pos=(0.0, 0.0, 0.0))
    data = sim.make_data()
    lo, hi = geom_aabb(sim.model, data, sim.link_geom[1])
    ends = [data.xpos[sim.link_body[1]]]
    ends.append(ends[0] + data.xmat[sim.link_body[1]].reshape(3, 3)[:, 0] * 0.1)
    assert lo == pytest.approx(np.minimum(*ends) - 0.025)
    assert hi == pytest.approx(np.maximum(*ends) + 0.025)
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="cylinder" size="0.1 0.05" euler="0 0.5 0"/></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lo, hi = geom_aabb(model, data, 0)
    # sample the rim circles: the box is tight
    rot = data.geom_xmat[0].reshape(3, 3)
    angles = np.linspace(0, 2 * np.pi, 721)
    rim = [rot @ np.array([0.1 * np.cos(a), 0.1 * np.sin(a), s * 0.05]) for a in angles for s in (-1, 1)]
    assert np.min(rim, axis=0) == pytest.approx(lo, abs=1e-6)
    assert np.max(rim, axis=0) == pytest.approx(hi, abs=1e-6)


def test_rest_self_collision_is_detected():
    assert presimulate(folded_robot()).self_collision


def test_parent_overlap_is_not_a_self_collision():
    # a child folded back over its direct parent overlaps it, but that pair never collides
    back = hinge(rot=axis_angle_to_quat(0, 0, 1, 180), offset=1.0)
    assert not presimulate(chain_robot(back)).self_collision


def test_readme_designs_are_valid():
    grammar = load_grammar()
    from tests.conftest import README_SEQUENCES

    for task, sequence in README_SEQUENCES.items():
        result = presimulate(build_robot(derive(grammar, sequence)))
        assert not result.self_collision, task
        assert result.init_pos[2] > 0.0
