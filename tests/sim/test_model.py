"""Robot + terrain -> MjModel: options, the sensors contract, reward, friction product, DOF mapping."""

from __future__ import annotations

import logging
import math
import random

import mujoco
import numpy as np
import pytest

from glso.design.robot import build_robot
from glso.grammar.derive import derive, random_derivation
from glso.grammar.graph import EdgeAttrs, JointType, axis_angle_to_quat
from glso.grammar.loader import load_grammar
from glso.sim.model import (
    BASE_SENSORS,
    REWARD_WEIGHTS,
    SimOptions,
    build_model,
    dot_product_reward,
    geom_aabb,
    presimulate,
    reward_weights,
)
from glso.sim.terrain import TERRAINS, make_terrain
from tests.conftest import README_SEQUENCES
from tests.design.test_mjcf import BODY, LIMB, chain_robot, folded_robot, hinge, legged_robot

INIT = (-0.12, 0.0, 0.2)


def contact_frictions(model, data) -> dict[tuple[str, str], float]:
    out = {}
    for c in data.contact[: data.ncon]:
        names = tuple(sorted(model.geom(int(g)).name for g in c.geom))
        out[names] = float(c.friction[0])
    return out


def test_options_follow_the_measured_recipe():
    model = build_model(legged_robot(), "flat", init_pos=INIT).model
    opt = model.opt
    assert opt.timestep == 1 / 240
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert opt.iterations >= 20 and opt.ls_iterations >= 10 and opt.tolerance == 1e-6
    assert opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert opt.gravity.tolist() == [0.0, 0.0, -9.81]
    assert np.all(model.geom_condim == 3)


def test_sensors_contract():
    sim = build_model(legged_robot(), "flat", init_pos=INIT)
    model = sim.model
    assert model.nsensordata == 9
    names = [model.sensor(k).name for k in range(model.nsensor)]
    assert tuple(names[:3]) == BASE_SENSORS
    assert [int(model.sensor_adr[k]) for k in range(3)] == [0, 3, 6]
    kinds = [mujoco.mjtSensor(int(t)) for t in model.sensor_type[:3]]
    assert kinds == [
        mujoco.mjtSensor.mjSENS_FRAMEXAXIS,
        mujoco.mjtSensor.mjSENS_FRAMEYAXIS,
        mujoco.mjtSensor.mjSENS_FRAMELINVEL,
    ]
    assert model.sensor_objid[0] == model.sensor_objid[1] == sim.root_body
    site = model.sensor_objid[2]
    assert model.site_bodyid[site] == sim.root_body
    assert np.allclose(model.site_pos[site], [sim.robot.links[0].length / 2, 0, 0])


def test_reward_weights_map_robogrammar_weights():
    assert REWARD_WEIGHTS.tolist() == [-2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0]
    assert reward_weights((1, 0, 0), (0, 0, 1), (0, 1, 0)).tolist() == [1, 0, 0, 0, -1, 0, 0, 0, 1]


@pytest.mark.parametrize("terrain", TERRAINS)
def test_rest_pose_scores_exactly_four(terrain):
    sim = build_model(legged_robot(), terrain)
    data = sim.make_data()
    assert dot_product_reward(data.sensordata) == 4.0
    assert data.sensordata[:3].tolist() == [-1.0, 0.0, 0.0]


def test_reward_tracks_speed_and_orientation():
    sim = build_model(legged_robot(), None, init_pos=(0.0, 0.0, 1.0))
    data = mujoco.MjData(sim.model)
    data.qvel[0] = 1.0  # world-frame linear velocity of the root along +x
    mujoco.mj_forward(sim.model, data)
    assert dot_product_reward(data.sensordata) == pytest.approx(6.0)
    assert data.sensordata[6:9] == pytest.approx([1.0, 0.0, 0.0])
    data.qvel[:] = 0.0
    flip = np.zeros(4)
    mujoco.mju_axisAngle2Quat(flip, np.array([1.0, 0.0, 0.0]), math.pi)
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, flip, data.qpos[3:7].copy())
    data.qpos[3:7] = quat  # upside down: still pointing forward, up axis reversed
    mujoco.mj_forward(sim.model, data)
    assert dot_product_reward(data.sensordata) == pytest.approx(0.0, abs=1e-12)
    batch = np.tile(data.sensordata, (4, 5, 1))
    assert dot_product_reward(batch).shape == (4, 5)


def test_init_pos_is_the_root_com():
    sim = build_model(legged_robot(), "flat", init_pos=(0.3, -0.2, 0.5))
    data = sim.make_data()
    assert data.xipos[sim.root_body] == pytest.approx([0.3, -0.2, 0.5])
    site = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_SITE, sim.parts.com_site)
    assert data.site_xpos[site] == pytest.approx([0.3, -0.2, 0.5])


def test_default_placement_is_the_presimulated_one():
    sim = build_model(legged_robot(), "flat")
    data = sim.make_data()
    lowest = min(data.geom_xpos[g][2] for g in sim.link_geom)
    assert lowest < 0.2  # standing, not floating
    assert sim.init_pos[1] == 0.0 and sim.init_pos[0] < 0.0


def test_actuators_drive_dofs_in_dof_order():
    sim = build_model(legged_robot(), None, init_pos=(0.0, 0.0, 1.0))
    assert sim.n_dofs == sim.model.nu == sim.robot.n_dofs == len(sim.dof_qpos)
    model = sim.model
    for k, link in enumerate(sim.robot.dof_links):
        joint = int(model.actuator_trnid[k, 0])
        assert model.joint(joint).name == f"hinge{link}"
        assert model.jnt_qposadr[joint] == sim.dof_qpos[k]
        assert model.body(int(model.jnt_bodyid[joint])).name == f"link{link}"
    assert sorted(sim.dof_qpos) != list(sim.dof_qpos)  # MuJoCo's tree order differs from DOF order
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    data.ctrl[2] = 0.5
    for _ in range(240):
        mujoco.mj_step(model, data)
    angles = sim.joint_positions(data)
    assert angles[2] == pytest.approx(0.5, abs=0.05)
    assert np.abs(np.delete(angles, 2)).max() < 0.05


def test_ground_contact_friction_is_the_product():
    cases = (("flat", 0.45, 0.19), ("frozen", 0.045, 0.19), ("ridged", 0.45, 0.19), ("hill", 0.45, -0.1))
    for terrain, expected, height in cases:
        sim = build_model(legged_robot(), terrain, init_pos=(-0.12, 0.0, height))
        data = sim.make_data()
        frictions = contact_frictions(sim.model, data)
        assert frictions, terrain
        assert all(f == pytest.approx(expected) for f in frictions.values()), terrain
        assert sim.model.npair == 0


def test_self_and_ground_contacts_together():
    robot = folded_robot()
    sim = build_model(robot, "flat", init_pos=(0.0, 0.0, 0.04))
    frictions = contact_frictions(sim.model, sim.make_data())
    assert frictions[("link0_geom", "link2_geom")] == pytest.approx(0.81)
    assert frictions[("link0_geom", "terrain0")] == pytest.approx(0.45)


def test_mixed_link_friction_uses_pairs_with_the_product():
    slippery = LIMB.replace(friction=0.2)
    robot = chain_robot(hinge(), nodes=[LIMB, slippery])
    sim = build_model(robot, "ridged", init_pos=(-1.0, 0.0, 0.02))
    n_terrain = len(make_terrain("ridged").boxes)
    assert sim.model.npair == 2 * n_terrain  # no robot-robot pair: the links are parent and child
    frictions = contact_frictions(sim.model, sim.make_data())
    assert frictions[("link0_geom", "terrain0")] == pytest.approx(0.45)
    assert frictions[("link1_geom", "terrain0")] == pytest.approx(0.1)


def test_heightfield_surface_matches_the_terrain():
    sim = build_model(legged_robot(), "hill", init_pos=INIT)
    model = sim.model
    field = make_terrain("hill").heightfield
    data, size, pos = field.mj_layout()
    nrow, ncol = int(model.hfield_nrow[0]), int(model.hfield_ncol[0])
    stored = model.hfield_data.reshape(nrow, ncol)
    assert np.allclose(stored, data, atol=1e-6)
    assert np.allclose(model.hfield_size[0], size)
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain_hfield")
    assert np.allclose(model.geom_pos[geom], pos)
    # world z of a grid point equals RoboGrammar's surface y there
    i, j = 12, 3
    z = model.geom_pos[geom][2] + model.hfield_size[0][2] * stored[32 - j, i]
    assert z == pytest.approx(field.surface(field.heights[i, j]), abs=1e-6)


def test_custom_options_are_applied():
    sim = build_model(legged_robot(), "flat", init_pos=INIT, options=SimOptions(iterations=20))
    assert sim.model.opt.iterations == 20


def test_warnings_go_to_the_logger_not_a_log_file(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    sim = build_model(legged_robot(), "flat", init_pos=INIT)
    data = sim.make_data()
    data.qvel[:] = 1e30
    with caplog.at_level(logging.WARNING, logger="glso.mujoco"):
        mujoco.mj_step(sim.model, data)
    assert not list(tmp_path.iterdir())
    assert any("unstable" in r.getMessage() or "Nan" in r.getMessage() for r in caplog.records)


def test_a_standing_robot_keeps_scoring_about_four():
    sim = build_model(legged_robot(), "flat")
    data = sim.make_data()
    rewards = []
    for _ in range(480):
        mujoco.mj_step(sim.model, data)
        rewards.append(dot_product_reward(data.sensordata))
    assert min(rewards) > 3.99


def test_readme_designs_and_random_designs_build_and_rest_at_four():
    grammar = load_grammar()
    graphs = [derive(grammar, seq) for seq in README_SEQUENCES.values()]
    rng = random.Random(1)
    graphs += [random_derivation(grammar, rng).graph for _ in range(8)]
    for graph in graphs:
        robot = build_robot(graph)
        sim = build_model(robot, "flat")
        assert sim.model.nu == robot.n_dofs and sim.model.nbody == len(robot.links) + 1
        assert sim.model.body_mass.sum() == pytest.approx(robot.mass)
        assert dot_product_reward(sim.make_data().sensordata) == 4.0


# -- presimulation: placement (front at x = 0, lowest point on the ground) and rest self-collision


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
