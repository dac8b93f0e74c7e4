"""Robot -> MJCF: frames, placement, inertia, motors, friction product and the self-collision filter.

The hand-built graphs here (``legged_graph`` etc.) are reused by the other simulation test files.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from glso.design.mjcf import (
    PLACEMENT_QUAT,
    RG_TO_MJ,
    FrictionPlan,
    MotorModel,
    allowed_collision_pairs,
    compile_xml,
    effective_inertia,
    link_inertia,
    parent_exclusions,
    quat_to_mat,
    rg_to_mj,
    rigid_clusters,
    robot_to_mjcf,
)
from glso.design.robot import Robot, build_robot
from glso.errors import SimulationError
from glso.grammar.graph import (
    ControlMode,
    EdgeAttrs,
    Graph,
    JointType,
    Node,
    NodeAttrs,
    Shape,
    axis_angle_to_quat,
)

BODY = NodeAttrs(shape=Shape.CAPSULE, length=0.15, radius=0.045, density=3.0)
LIMB = NodeAttrs(shape=Shape.CAPSULE, length=0.1, radius=0.025, density=1.0)
MOUNT_EDGE = EdgeAttrs(type=JointType.FIXED, offset=0.5, joint_rot=axis_angle_to_quat(0, 1, 0, 90))


def hinge(axis=(0.0, 0.0, 1.0), rot=(1.0, 0.0, 0.0, 0.0), **kw) -> EdgeAttrs:
    return EdgeAttrs(type=JointType.HINGE, joint_axis=axis, joint_rot=rot, **kw)


def legged_graph(segments: int = 3, legged: tuple[int, ...] = (0, 2)) -> Graph:
    """A body of capsule segments; each legged segment carries a mirrored pair of two-link legs.

    Like apr30's make_body_with_legs: one mount node reached by two parallel fixed edges (the second
    mirrored), then mount -> hinge -> upper limb -> hinge -> lower limb.
    """
    g = Graph(name="legged")
    for s in range(segments):
        g.nodes.append(Node(f"body{s}", BODY))
        if s > 0:
            g.edges.append((s - 1, s, hinge(axis=(0.0, 1.0, 0.0))))
    for s in legged:
        mount, upper, lower = len(g.nodes), len(g.nodes) + 1, len(g.nodes) + 2
        g.nodes += [Node(f"mount{s}", LIMB), Node(f"upper{s}", LIMB), Node(f"lower{s}", LIMB)]
        g.edges.append((s, mount, MOUNT_EDGE))
        g.edges.append((s, mount, MOUNT_EDGE.replace(mirror=True)))
        g.edges.append((mount, upper, hinge(rot=axis_angle_to_quat(0, 0, 1, 60))))
        g.edges.append((upper, lower, hinge(rot=axis_angle_to_quat(0, 0, 1, 60))))
    from glso.grammar.graph import Edge

    g.edges = [Edge(*e) for e in g.edges]
    return g


def legged_robot(**kw) -> Robot:
    return build_robot(legged_graph(**kw))


def chain_robot(*edges: EdgeAttrs, nodes: list[NodeAttrs] | None = None) -> Robot:
    """A chain of links joined by ``edges`` (node i -> node i+1)."""
    from glso.grammar.graph import Edge

    nodes = nodes or [LIMB] * (len(edges) + 1)
    g = Graph([Node(f"n{i}", a) for i, a in enumerate(nodes)])
    g.edges = [Edge(i, i + 1, e) for i, e in enumerate(edges)]
    return build_robot(g, normalize=False)


def compiled(robot: Robot, **kw) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = compile_xml(robot_to_mjcf(robot, **kw))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def body_frame(model, data, link: int) -> tuple[np.ndarray, np.ndarray]:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"link{link}")
    return data.xpos[bid].copy(), data.xmat[bid].reshape(3, 3).copy()


def relative(model, data, parent: int, child: int) -> tuple[np.ndarray, np.ndarray]:
    """Child origin and orientation in the parent link's frame."""
    pp, pr = body_frame(model, data, parent)
    cp, cr = body_frame(model, data, child)
    return pr.T @ (cp - pp), pr.T @ cr


# --- frame mapping and placement ------------------------------------------------------------------


def test_mapping_is_a_proper_rotation_sending_up_to_z():
    assert np.allclose(RG_TO_MJ @ RG_TO_MJ.T, np.eye(3))
    assert np.linalg.det(RG_TO_MJ) == pytest.approx(1.0)
    assert rg_to_mj((0, 1, 0)) == (0, 0, 1)
    assert rg_to_mj((1, 2, 3)) == (1, -3, 2)


def test_placement_quat_is_exact_for_the_base_axes():
    mat = quat_to_mat(PLACEMENT_QUAT)
    assert mat[:, 0].tolist() == [-1.0, 0.0, 0.0]  # local x (toward the tail) -> world -x
    assert mat[0, 1] == 0.0 and mat[2, 1] == 1.0  # local y (RoboGrammar up) -> world +z
    assert np.allclose(mat[:, 2], [0, 1, 0])
    ideal = RG_TO_MJ @ np.diag([-1.0, 1.0, -1.0])  # mapping o R_y(180)
    assert np.allclose(mat, ideal, atol=1e-15)


def test_root_com_is_at_origin_and_robot_faces_plus_x():
    robot = chain_robot(hinge())
    model, data = compiled(robot)
    pos, _ = body_frame(model, data, 0)
    assert np.allclose(pos, [0.05, 0, 0])  # start point in front of the COM
    com = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "base_com")]
    assert np.allclose(com, 0.0, atol=1e-15)
    assert np.allclose(data.xipos[1], 0.0, atol=1e-15)


# --- joints -------------------------------------------------------------------------------------


def test_offset_one_child_starts_at_parent_end():
    robot = chain_robot(hinge(offset=1.0), hinge(offset=0.25))
    model, data = compiled(robot)
    pos, rot = relative(model, data, 0, 1)
    assert np.allclose(pos, [0.1, 0, 0]) and np.allclose(rot, np.eye(3))
    pos, _ = relative(model, data, 1, 2)
    assert np.allclose(pos, [0.025, 0, 0])


def test_axis_angle_y90_points_child_x_along_parent_z():
    robot = chain_robot(EdgeAttrs(type=JointType.FIXED, joint_rot=axis_angle_to_quat(0, 1, 0, 90)))
    model, data = compiled(robot)
    _, rot = relative(model, data, 0, 1)
    assert np.allclose(rot[:, 0], [0, 0, 1])


def test_mirrored_legs_are_reflected_across_the_body_xy_plane():
    robot = legged_robot(segments=1, legged=(0,))
    model, data = compiled(robot)
    # links: 0 body, 1 mount, 2 mirrored mount, 3/4 upper, 5/6 lower
    assert [link.mirror for link in robot.links[1:3]] == [False, True]
    _, left = relative(model, data, 0, 1)
    _, right = relative(model, data, 0, 2)
    assert np.allclose(left[:, 0], [0, 0, 1]) and np.allclose(right[:, 0], [0, 0, -1])
    flip = np.diag([1.0, 1.0, -1.0])
    for a, b in ((3, 4), (5, 6)):
        pa, _ = relative(model, data, 0, a)
        pb, _ = relative(model, data, 0, b)
        assert np.allclose(flip @ pa, pb)
    # hinge axes: the mirrored copy's axis z component is negated (in the child frame)
    up = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "hinge3")]
    um = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "hinge4")]
    assert np.allclose(up, [0, 0, 1]) and np.allclose(um, [0, 0, -1])


def test_hinge_turns_the_child_about_its_axis():
    robot = chain_robot(hinge(axis=(0.0, 0.0, 1.0)))
    model = compile_xml(robot_to_mjcf(robot))
    data = mujoco.MjData(model)
    data.qpos[7] = math.pi / 2
    mujoco.mj_forward(model, data)
    _, rot = relative(model, data, 0, 1)
    assert np.allclose(rot[:, 0], [0, 1, 0])  # +90 deg about local z turns x into y


def test_fixed_joint_adds_no_dof_and_hinges_are_in_dof_order():
    robot = legged_robot()
    model, _ = compiled(robot)
    assert model.nq == 7 + robot.n_dofs and model.nv == 6 + robot.n_dofs
    assert robot.dof_links != tuple(sorted(robot.dof_links, key=lambda i: model.body(f"link{i}").id))
    acts = [model.actuator(a).name for a in range(model.nu)]
    assert acts == [f"motor{i}" for i in robot.dof_links]  # DOF (BFS) order, not MuJoCo's tree order
    joints = [model.joint(int(model.actuator_trnid[a, 0])).name for a in range(model.nu)]
    assert joints == [f"hinge{i}" for i in robot.dof_links]


# --- mass and inertia ----------------------------------------------------------------------------


def test_capsule_inertia_matches_bullets_box_approximation():
    body = build_robot(legged_graph(segments=1, legged=()), normalize=False).links[0]
    mass, (ixx, iyy, izz) = link_inertia(body)
    assert mass == pytest.approx(0.45)
    assert ixx == pytest.approx(6.075e-4) and iyy == pytest.approx(2.4638e-3, rel=1e-4)
    assert izz == iyy
    mass, (ixx, iyy, _) = link_inertia(chain_robot().links[0])
    assert mass == pytest.approx(0.1)
    assert ixx == pytest.approx(4.1667e-5, rel=1e-4) and iyy == pytest.approx(2.0833e-4, rel=1e-4)


def test_cylinder_inertia_is_the_solid_cylinder():
    wheel = NodeAttrs(shape=Shape.CYLINDER, length=0.05, radius=0.1)
    link = chain_robot(nodes=[wheel]).links[0]
    mass, (ixx, iyy, izz) = link_inertia(link)
    assert mass == pytest.approx(0.05)
    assert ixx == pytest.approx(0.05 * 0.01 / 2)
    assert iyy == izz == pytest.approx(0.05 * 0.05**2 / 12 + 0.05 * 0.01 / 4)


def test_compiled_masses_and_inertials():
    robot = legged_robot()
    model, _ = compiled(robot)
    assert model.body_mass[1:].sum() == pytest.approx(robot.mass)
    assert sum(link.mass for link in robot.links if link.radius == 0.045) == pytest.approx(0.45)
    for i, link in enumerate(robot.links):
        b = model.body(f"link{i}").id
        mass, inertia = link_inertia(link)
        assert model.body_mass[b] == pytest.approx(mass)
        assert np.allclose(model.body_inertia[b], inertia)
        assert np.allclose(model.body_ipos[b], [link.length / 2, 0, 0])
        assert np.allclose(model.body_iquat[b], [1, 0, 0, 0])


def test_geometry_spans_the_link():
    wheel = NodeAttrs(shape=Shape.CYLINDER, length=0.05, radius=0.1)
    robot = chain_robot(hinge(axis=(1.0, 0.0, 0.0)), nodes=[LIMB, wheel])
    model, _ = compiled(robot)
    assert model.geom_type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
    assert np.allclose(model.geom_size[0][:2], [0.025, 0.05]) and np.allclose(model.geom_pos[0], [0.05, 0, 0])
    assert model.geom_type[1] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert np.allclose(model.geom_size[1][:2], [0.1, 0.025]) and np.allclose(model.geom_pos[1], [0.025, 0, 0])


# --- motors --------------------------------------------------------------------------------------


def test_position_motor_gains_and_force_range():
    # default (simulator version 1): fitted to pybullet (benchmarks/bullet_parity.py), half the literal gains
    model, _ = compiled(legged_robot())
    assert MotorModel() == MotorModel.v1()
    assert np.allclose(model.actuator_gainprm[:, 0], 1.2)
    assert np.allclose(model.actuator_biasprm[:, :3], [0.0, -1.2, -0.25])
    literal, _ = compiled(legged_robot(), motor=MotorModel.literal())
    assert np.allclose(literal.actuator_gainprm[:, 0], 2.4)
    assert np.allclose(literal.actuator_biasprm[:, :3], [0.0, -2.4, -0.5])
    assert np.all(model.actuator_forcelimited == 1)
    assert np.allclose(model.actuator_forcerange, [-1.0, 1.0])
    assert not model.actuator_ctrllimited.any()


def test_motor_model_is_overridable():
    motor = MotorModel(kp_scale=2.0, kv_scale=0.5, torque_scale=3.0, inertia_scaled=False)
    model, _ = compiled(legged_robot(), motor=motor)
    assert np.allclose(model.actuator_gainprm[:, 0], 4.8)
    assert np.allclose(model.actuator_biasprm[:, 2], -0.25)
    assert np.allclose(model.actuator_forcerange, [-3.0, 3.0])


def _zero_gravity(robot: Robot, motor: MotorModel | None = None) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model, data = compiled(robot, motor=motor)
    model.opt.gravity[:] = 0.0
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # as SimOptions sets it
    mujoco.mj_forward(model, data)
    return model, data


def test_effective_inertia_is_what_a_lone_joint_torque_accelerates_against():
    robot = legged_robot()
    inertia = effective_inertia(robot)
    assert len(inertia) == robot.n_dofs and all(m > 0.0 for m in inertia)
    model, data = _zero_gravity(robot)
    for k, name in enumerate(f"hinge{i}" for i in robot.dof_links):
        dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[dof] = 1e-3  # everything else (base included) floats free
        mujoco.mj_forward(model, data)  # motors exert nothing at rest on their zero targets
        assert 1e-3 / data.qacc[dof] == pytest.approx(inertia[k], rel=1e-9)


def test_inertia_scaled_motor_steps_like_bullets_velocity_motor():
    # Bullet's motor sets the velocity after a step to kp/dt (q* - q) + (1 - kd) qd = 2.4 e + 0.5 qd for
    # the grammar's gains; the inertia-matched servo does exactly that for a lone joint (until the torque
    # limit), the uniform gains only for a joint of effective inertia 2.08e-3 kg m^2.
    robot = chain_robot(hinge())
    (m,) = effective_inertia(robot)
    model, data = _zero_gravity(robot, MotorModel.inertia_matched())
    dt = model.opt.timestep
    assert model.actuator_gainprm[0, 0] == pytest.approx(0.01 * m / (dt * dt * 0.5))
    assert model.actuator_biasprm[0, 2] == pytest.approx(-0.5 * m / (dt * 0.5))
    dof, adr = model.jnt_dofadr[1], model.jnt_qposadr[1]  # joint 0 is the free joint
    target = 0.05
    data.ctrl[0] = target
    qd = 0.0
    for _ in range(3):
        e = target - data.qpos[adr]
        mujoco.mj_step(model, data)
        expect = 0.01 / dt * e + 0.5 * qd
        assert data.qvel[dof] == pytest.approx(expect, rel=1e-6, abs=1e-9)
        qd = data.qvel[dof]
    v1, _ = compiled(robot, motor=MotorModel.v1())
    assert v1.actuator_gainprm[0, 0] == pytest.approx(1.2)


def test_inertia_scaled_gains_follow_each_joints_inertia_and_refuse_kd_of_one():
    robot = legged_robot()
    inertia = np.array(effective_inertia(robot))
    model, _ = compiled(robot, motor=MotorModel.inertia_matched())
    dt = model.opt.timestep
    assert np.allclose(model.actuator_gainprm[:, 0], 0.01 * inertia / (dt * dt * 0.5))
    assert np.allclose(model.actuator_biasprm[:, 2], -0.5 * inertia / (dt * 0.5))
    link = robot.links[robot.dof_links[0]]
    with pytest.raises(SimulationError, match="kd must be in"):
        MotorModel.inertia_matched().position_gains(replace(link, joint_kd=1.0), 1e-3)
    with pytest.raises(ValueError, match="effective inertia"):
        MotorModel.inertia_matched().position_gains(link)


def test_velocity_mode_wheel_servo_targets_five_times_the_input():
    wheel = NodeAttrs(shape=Shape.CYLINDER, length=0.05, radius=0.1)
    edge = hinge(axis=(1.0, 0.0, 0.0), control_mode=ControlMode.VELOCITY)
    model, _ = compiled(chain_robot(edge, nodes=[LIMB, wheel]), motor=MotorModel.literal())
    gain, bias = model.actuator_gainprm[0, 0], model.actuator_biasprm[0, :3]
    assert gain == pytest.approx(5 * (0.01 + 0.5)) and np.allclose(bias, [0, 0, -0.5])
    # force = gain*ctrl + bias[2]*qd vanishes at qd = 5 * 1.02 * ctrl (Bullet's steady state)
    assert gain * 1.0 + bias[2] * (5 * 1.02) == pytest.approx(0.0)


# --- friction ------------------------------------------------------------------------------------


def test_uniform_friction_plan_squares_robot_geoms():
    plan = FrictionPlan((0.9, 0.9))
    assert plan.uniform == 0.9
    assert plan.robot_geom_friction(0) == pytest.approx(0.81)
    assert plan.terrain_geom_friction(0.5) == pytest.approx(0.45)
    assert plan.terrain_geom_friction(0.05) == pytest.approx(0.045)
    assert FrictionPlan((0.9, 0.5)).uniform is None


def folded_robot(friction: float = 0.9) -> Robot:
    """body -(fixed, sideways)-> mount -(hinge, folded back 180 deg)-> limb lying across the body."""
    body = BODY.replace(friction=friction)
    mount = LIMB.replace(length=0.05)
    back = hinge(rot=axis_angle_to_quat(0, 1, 0, -90))
    return chain_robot(MOUNT_EDGE, back, nodes=[body, mount, LIMB])


def test_self_contact_friction_is_the_product():
    _, data = compiled(folded_robot())
    assert data.ncon >= 1
    assert all(c.friction[0] == pytest.approx(0.81) for c in data.contact[: data.ncon])


def test_non_uniform_friction_uses_explicit_pairs_with_the_product():
    robot = folded_robot(friction=0.5)
    model, data = compiled(robot)
    assert model.npair == len(allowed_collision_pairs(robot)) == 1
    assert not model.geom_contype.any() and not model.geom_conaffinity.any()
    assert model.pair_friction[0, 0] == pytest.approx(0.45)
    assert data.ncon >= 1 and data.contact[0].friction[0] == pytest.approx(0.45)


# --- self-collision filter -----------------------------------------------------------------------


def test_rigid_clusters_and_allowed_pairs():
    robot = folded_robot()
    assert rigid_clusters(robot) == (0, 0, 2)
    assert allowed_collision_pairs(robot) == [(0, 2)]  # limb vs body: not its parent (the mount)
    assert parent_exclusions(robot) == [(1, 2)]
    legged = legged_robot()
    clusters = rigid_clusters(legged)
    for i, link in enumerate(legged.links):
        if link.joint_type is JointType.FIXED:
            assert clusters[i] == clusters[link.parent]
    for i, j in allowed_collision_pairs(legged):
        assert clusters[i] != clusters[j] and legged.links[j].parent != i


def test_compiled_filter_matches_the_rule():
    robot = legged_robot()
    model, _ = compiled(robot)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    signatures = {(int(s) >> 16, int(s) & 0xFFFF) for s in model.exclude_signature}
    body = [model.body(f"link{i}").id for i in range(len(robot.links))]
    expected = {tuple(sorted((body[p], body[c]))) for p, c in parent_exclusions(robot)}
    assert {tuple(sorted(s)) for s in signatures} == expected
    assert model.nexclude == robot.n_dofs
    link_of_body = {model.body(f"link{i}").id: i for i in range(len(robot.links))}
    weld = [link_of_body[int(model.body_weldid[model.body(f"link{i}").id])] for i in range(len(robot.links))]
    assert tuple(weld) == rigid_clusters(robot)
    assert model.npair == 0


def test_direct_parent_and_cluster_contacts_are_filtered_but_others_collide():
    # at the zero pose the limb overlaps its parent mount (excluded) and the body (allowed)
    model, data = compiled(folded_robot())
    pairs = {tuple(sorted(int(model.geom_bodyid[g]) - 1 for g in c.geom)) for c in data.contact[: data.ncon]}
    assert pairs == {(0, 2)}


def test_mujoco_parent_filter_would_drop_the_body_limb_contact():
    xml = robot_to_mjcf(folded_robot())
    model = compile_xml(xml.replace('filterparent="disable"', 'filterparent="enable"'))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


# --- documents -----------------------------------------------------------------------------------


def test_mjcf_round_trips_through_a_file(tmp_path: Path):
    robot = legged_robot()
    xml = robot_to_mjcf(robot, name="legged")
    path = tmp_path / "legged.xml"
    path.write_text(xml)
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nbody == len(robot.links) + 1 and model.nu == robot.n_dofs
    assert model.ngeom == len(robot.links)  # no floor
    assert model.body_mass[1:].sum() == pytest.approx(robot.mass)
    assert model.opt.timestep == 1 / 240  # exact: floats are written in full precision
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    assert model.nexclude == robot.n_dofs
    assert model.body_quat[1].tolist() == list(PLACEMENT_QUAT)


def test_unfinished_designs_are_rejected():
    partial = chain_robot(nodes=[NodeAttrs()])
    with pytest.raises(SimulationError, match="no shape"):
        robot_to_mjcf(partial)
    with pytest.raises(SimulationError, match="zero hinge axis"):
        robot_to_mjcf(chain_robot(hinge(axis=(0.0, 0.0, 0.0))))


# --- URDF ----------------------------------------------------------------------------------------


def test_urdf_is_well_formed_with_one_link_per_link():
    import xml.etree.ElementTree as ET

    from glso.design.urdf import robot_to_urdf

    robot = legged_robot()
    root = ET.fromstring(robot_to_urdf(robot, "legged"))
    assert root.tag == "robot" and root.get("name") == "legged"
    links, joints = root.findall("link"), root.findall("joint")
    assert len(links) == len(robot.links) and len(joints) == len(robot.links) - 1
    kinds = [j.get("type") for j in joints]
    assert kinds.count("continuous") == robot.n_dofs
    assert kinds.count("fixed") == len(robot.links) - 1 - robot.n_dofs
    body = links[0]
    assert float(body.find("inertial/mass").get("value")) == pytest.approx(robot.links[0].mass)
    assert body.find("inertial/origin").get("xyz") == "0.075 0.0 0.0"
    shapes = [g[0].tag for g in body.findall("collision/geometry")]
    assert shapes == ["cylinder", "sphere", "sphere"]  # capsule = cylinder + two end spheres
    for joint in joints:
        child = int(joint.find("child").get("link")[4:])
        assert joint.find("parent").get("link") == f"link{robot.links[child].parent}"


def test_rpy_round_trip():
    from glso.design.urdf import matrix_to_rpy, rpy_to_matrix

    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        mat = quat_to_mat(tuple(q / np.linalg.norm(q)))
        assert np.allclose(rpy_to_matrix(matrix_to_rpy(mat)), mat)
    lock = quat_to_mat(axis_angle_to_quat(0, 1, 0, 90))
    assert np.allclose(rpy_to_matrix(matrix_to_rpy(lock)), lock)


def test_urdf_frames_match_the_mjcf_in_pybullet(tmp_path: Path):
    pybullet = pytest.importorskip("pybullet")
    from glso.design.urdf import robot_to_urdf

    robot = legged_robot()
    path = tmp_path / "legged.urdf"
    path.write_text(robot_to_urdf(robot))
    model, data = compiled(robot)
    origin, base = body_frame(model, data, 0)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        uid = pybullet.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        assert pybullet.getNumJoints(uid, physicsClientId=client) == len(robot.links) - 1
        for j in range(len(robot.links) - 1):
            link = int(pybullet.getJointInfo(uid, j, physicsClientId=client)[12].decode()[4:])
            state = pybullet.getLinkState(uid, j, physicsClientId=client)
            pos, rot = body_frame(model, data, link)
            assert np.allclose(state[4], base.T @ (pos - origin), atol=1e-6)  # pybullet reports float32
            x, y, z, w = state[5]
            assert np.allclose(quat_to_mat((w, x, y, z)), base.T @ rot, atol=1e-6)  # pybullet reports float32
            mass = pybullet.getDynamicsInfo(uid, j, physicsClientId=client)[0]
            assert mass == pytest.approx(robot.links[link].mass)
    finally:
        pybullet.disconnect(client)
