"""A robot on a task terrain as a compiled MuJoCo model, with the sensors the optimiser reads.

Sensors contract
----------------
The first 9 entries of ``sensordata`` are, in order (MuJoCo world frame, see ``glso.design.mjcf`` for
the frame mapping):

====  ==============  ======================================================================
0:3   ``base_xaxis``  ``framexaxis`` of the root link body: RoboGrammar's base local x axis
3:6   ``base_yaxis``  ``frameyaxis`` of the root link body: RoboGrammar's base local y axis
6:9   ``base_vel``    ``framelinvel`` of the ``base_com`` site at the root link's centre of mass
====  ==============  ======================================================================

RoboGrammar's per-step objective ``r = -2 R00 + 2 R11 + 2 vx`` (in its y-up frame) is then
``-2 base_xaxis[0] + 2 base_yaxis[2] + 2 base_vel[0]``: ``dot_product_reward``. A robot at rest,
upright and facing +x scores exactly 4.0.

Actuators are in DOF order (the robot's hinge links in breadth-first link order); MuJoCo's joint and
qpos order is its own depth-first body order, so use ``SimModel.dof_qpos`` / ``dof_qvel`` to read joint
states in DOF order.

Presimulation (RoboGrammar's ``presimulate``, below) places a robot and tests its rest pose for
self-collision; ``build_model`` places a robot that way unless it is given ``init_pos``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

from glso.design.mjcf import (
    PLACEMENT_QUAT,
    RG_TO_MJ,
    TERRAIN_PRIORITY,
    MjcfDocument,
    MotorModel,
    RobotParts,
    add_contact_pair,
    add_robot,
    compile_xml,
    fmt,
    new_robot_document,
    rg_to_mj,
)
from glso.design.robot import Robot
from glso.grammar.graph import Vec3
from glso.sim.terrain import Terrain, make_terrain
from glso.sim.version import motor_for

#: Names of the leading sensors, in sensordata order (3 values each).
BASE_SENSORS: tuple[str, ...] = ("base_xaxis", "base_yaxis", "base_vel")
N_BASE_SENSORDATA = 9
TERRAIN_MATERIAL = "terrain"


@dataclass(frozen=True, slots=True)
class SimOptions:
    """Physics options (measured on this project's machines; docs/simulation.md)."""

    timestep: float = 1.0 / 240.0
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 50
    ls_iterations: int = 10
    tolerance: float = 1e-6
    cone: str = "pyramidal"
    gravity: float = 9.81
    offscreen_size: tuple[int, int] = (1280, 720)  # largest offscreen render (width, height)

    def apply(self, option: ET.Element) -> None:
        option.set("timestep", fmt(self.timestep))
        option.set("integrator", self.integrator)
        option.set("solver", self.solver)
        option.set("iterations", str(self.iterations))
        option.set("ls_iterations", str(self.ls_iterations))
        option.set("tolerance", fmt(self.tolerance))
        option.set("cone", self.cone)
        option.set("gravity", fmt(0.0, 0.0, -self.gravity))


def reward_weights(
    base_dir: Vec3 = (-2.0, 0.0, 0.0),
    base_up: Vec3 = (0.0, 2.0, 0.0),
    base_vel: Vec3 = (2.0, 0.0, 0.0),
) -> np.ndarray:
    """Weights ``w`` (9,) with ``sensordata[..., :9] @ w`` = RoboGrammar's DotProductObjective.

    The arguments are RoboGrammar's weights in its own y-up frame (the ForwardSpeedTask defaults);
    a world-frame weight vector maps like any vector, ``w_mj = RG_TO_MJ @ w_rg``.
    """
    parts = [RG_TO_MJ @ np.asarray(w, dtype=float) for w in (base_dir, base_up, base_vel)]
    return np.concatenate(parts)


#: RoboGrammar's forward-speed objective on the leading sensors: -2 R00 + 2 R11 + 2 vx.
REWARD_WEIGHTS = reward_weights()


def dot_product_reward(sensordata: np.ndarray, weights: np.ndarray = REWARD_WEIGHTS) -> np.ndarray:
    """Per-step reward(s) from sensor data of shape (..., nsensordata): ``sensordata[..., :9] @ w``."""
    return np.asarray(sensordata)[..., :N_BASE_SENSORDATA] @ weights


@dataclass(frozen=True, slots=True, eq=False)
class SimModel:
    """A compiled model and how its parts map to the robot.

    ``init_pos`` is the root link's centre of mass at the initial state (MuJoCo world frame).
    ``link_body[i]`` / ``link_geom[i]`` are the MuJoCo ids of link i; ``dof_qpos[k]`` /
    ``dof_qvel[k]`` the addresses of DOF k (actuator k) in qpos / qvel.
    """

    model: mujoco.MjModel
    robot: Robot
    terrain: Terrain | None
    parts: RobotParts
    init_pos: Vec3
    xml: str
    link_body: tuple[int, ...] = field(default=())
    link_geom: tuple[int, ...] = field(default=())
    dof_qpos: tuple[int, ...] = field(default=())
    dof_qvel: tuple[int, ...] = field(default=())

    @property
    def n_dofs(self) -> int:
        return len(self.parts.actuators)

    @property
    def root_body(self) -> int:
        return self.link_body[0]

    def make_data(self) -> mujoco.MjData:
        """Fresh data at the initial state (zero joint angles), with ``mj_forward`` applied."""
        data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, data)
        return data

    def joint_positions(self, data: mujoco.MjData) -> np.ndarray:
        """Hinge angles in DOF order."""
        return data.qpos[list(self.dof_qpos)].copy()


def add_base_sensors(doc: MjcfDocument, parts: RobotParts) -> None:
    """The three leading frame sensors of the sensors contract; call before any other sensor."""
    sensor = doc.section("sensor")
    if len(sensor):
        raise ValueError("the base sensors must come first in sensordata")
    root = parts.root_body
    ET.SubElement(sensor, "framexaxis", name="base_xaxis", objtype="xbody", objname=root)
    ET.SubElement(sensor, "frameyaxis", name="base_yaxis", objtype="xbody", objname=root)
    ET.SubElement(sensor, "framelinvel", name="base_vel", objtype="site", objname=parts.com_site)


def add_power_sensors(doc: MjcfDocument, parts: RobotParts) -> None:
    """After the base sensors: ``actuatorfrc`` of every actuator, then ``actuatorvel`` of every
    actuator (DOF order), so that ``sensordata[9:9+n] . sensordata[9+n:9+2n]`` is the motors' power."""
    sensor = doc.section("sensor")
    for kind in ("actuatorfrc", "actuatorvel"):
        for name in parts.actuators:
            ET.SubElement(sensor, kind, name=f"{kind}_{name}", actuator=name)


def add_terrain(
    doc: MjcfDocument, terrain: Terrain, parts: RobotParts, floor_planes: bool = True
) -> list[str]:
    """Static terrain geoms with Bullet's friction product against the robot; returns geom names.

    Floor slabs become planes at their top face unless ``floor_planes`` is False (then every prop is
    the original's box)."""
    names = []
    for k, box in enumerate(terrain.boxes):
        names.append(f"terrain{k}")
        if box.floor and floor_planes and not box.rotated:
            # A plane at the slab's top face: the same contacts wherever the robot can be (within
            # the slab's extents), and cheaper capsule-plane collision tests than capsule-box.
            cx, _, cz = box.centre
            hx, _, hz = box.half_extents
            geom = ET.SubElement(
                doc.section("worldbody"),
                "geom",
                name=names[-1],
                type="plane",
                pos=fmt(*rg_to_mj((cx, box.top, cz))),
                size=fmt(hx, hz, 0.5),
                material=TERRAIN_MATERIAL,
            )
        else:
            geom = ET.SubElement(
                doc.section("worldbody"),
                "geom",
                name=names[-1],
                type="box",
                pos=fmt(*box.mj_centre),
                size=fmt(*box.mj_half_extents),
                material=TERRAIN_MATERIAL,
            )
            if box.rotated:
                geom.set("quat", fmt(*box.quat))
        _set_terrain_friction(geom, box.friction, parts)
    if terrain.heightfield is not None:
        field_ = terrain.heightfield
        data, size, pos = field_.mj_layout()
        nrow, ncol = data.shape
        ET.SubElement(
            doc.section("asset"),
            "hfield",
            name="terrain_hfield",
            nrow=str(nrow),
            ncol=str(ncol),
            size=fmt(*size),
            # MJCF lists elevation rows from +y to -y
            elevation=fmt(*data[::-1].ravel()),
        )
        names.append("terrain_hfield")
        geom = ET.SubElement(
            doc.section("worldbody"),
            "geom",
            name=names[-1],
            type="hfield",
            hfield="terrain_hfield",
            pos=fmt(*pos),
            material=TERRAIN_MATERIAL,
        )
        _set_terrain_friction(geom, field_.friction, parts)
    if parts.friction.uniform is None:
        for name, friction in zip(names, _terrain_frictions(terrain), strict=True):
            for link, geom_name in enumerate(parts.geoms):
                add_contact_pair(doc, geom_name, name, parts.friction.link_friction[link] * friction)
    return names


def _terrain_frictions(terrain: Terrain) -> list[float]:
    values = [box.friction for box in terrain.boxes]
    if terrain.heightfield is not None:
        values.append(terrain.heightfield.friction)
    return values


def _set_terrain_friction(geom: ET.Element, friction: float, parts: RobotParts) -> None:
    geom.set("condim", "3")
    if parts.friction.uniform is None:
        geom.set("friction", fmt(friction, 0.005, 0.0001))  # contacts come from explicit pairs
    else:
        combined = parts.friction.terrain_geom_friction(friction)
        geom.set("friction", fmt(combined, 0.005, 0.0001))
        geom.set("priority", str(TERRAIN_PRIORITY))


def _add_scenery(doc: MjcfDocument, options: SimOptions) -> None:
    """Rendering-only assets: offscreen buffer size, light, sky and a checker texture on the terrain."""
    width, height = options.offscreen_size
    visual = doc.section("visual")
    ET.SubElement(visual, "global", offwidth=str(width), offheight=str(height))
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.5 0.5 0.5")
    asset = doc.section("asset")
    ET.SubElement(
        asset,
        "texture",
        name="sky",
        type="skybox",
        builtin="gradient",
        rgb1="0.55 0.7 0.9",
        rgb2="0.95 0.97 1",
        width="64",
        height="64",
    )
    ET.SubElement(
        asset,
        "texture",
        name="checker",
        type="2d",
        builtin="checker",
        rgb1="0.62 0.6 0.55",
        rgb2="0.5 0.48 0.44",
        width="64",
        height="64",
    )
    ET.SubElement(
        asset, "material", name=TERRAIN_MATERIAL, texture="checker", texrepeat="4 4", texuniform="true"
    )
    ET.SubElement(
        doc.section("worldbody"),
        "light",
        name="sun",
        directional="true",
        pos="0 0 5",
        dir="0.3 0.2 -1",
        castshadow="false",
    )


def model_xml(
    robot: Robot,
    terrain: Terrain | None,
    *,
    init_pos: Vec3,
    motor: MotorModel | None = None,
    options: SimOptions | None = None,
    name: str = "glso",
    power_sensors: bool = False,
) -> tuple[str, RobotParts]:
    """The MJCF of ``robot`` (root COM at ``init_pos``, facing +x) on ``terrain``; with
    ``power_sensors`` the sensors of ``add_power_sensors`` follow the base sensors.

    ``motor`` defaults to the motor of the simulator version in force (``glso.sim.version``)."""
    options = options or SimOptions()
    motor = motor or motor_for(timestep=options.timestep)
    doc = new_robot_document(name, motor)
    options.apply(doc.section("option"))
    _add_scenery(doc, options)
    parts = add_robot(doc, robot, com=init_pos, quat=PLACEMENT_QUAT, motor=motor)
    add_base_sensors(doc, parts)
    if power_sensors:
        add_power_sensors(doc, parts)
    if terrain is not None:
        add_terrain(doc, terrain, parts)
    return doc.to_string(), parts


def build_model(
    robot: Robot,
    terrain: Terrain | str | None = "flat",
    *,
    init_pos: Vec3 | None = None,
    seed: int = 0,
    motor: MotorModel | None = None,
    options: SimOptions | None = None,
    name: str = "glso",
    power_sensors: bool = False,
) -> SimModel:
    """Compile ``robot`` on ``terrain`` (a ``Terrain``, a terrain name drawn with ``seed``, or None).

    ``init_pos`` is the root link's COM in MuJoCo's world frame; by default the presimulated placement
    (front-most point at x = 0, lowest point on z = 0), as RoboGrammar places robots.
    """
    if isinstance(terrain, str):
        terrain = make_terrain(terrain, seed)
    if init_pos is None:
        init_pos = presimulate(robot, motor=motor, options=options).init_pos
    xml, parts = model_xml(
        robot,
        terrain,
        init_pos=init_pos,
        motor=motor,
        options=options,
        name=name,
        power_sensors=power_sensors,
    )
    model = compile_xml(xml)
    return _index(model, robot, terrain, parts, init_pos, xml)


def _index(
    model: mujoco.MjModel,
    robot: Robot,
    terrain: Terrain | None,
    parts: RobotParts,
    init_pos: Vec3,
    xml: str,
) -> SimModel:
    def ident(kind: mujoco.mjtObj, name: str) -> int:
        return int(mujoco.mj_name2id(model, kind, name))

    joints = [ident(mujoco.mjtObj.mjOBJ_JOINT, j) for j in parts.hinges]
    return SimModel(
        model=model,
        robot=robot,
        terrain=terrain,
        parts=parts,
        init_pos=tuple(float(c) for c in init_pos),
        xml=xml,
        link_body=tuple(ident(mujoco.mjtObj.mjOBJ_BODY, b) for b in parts.bodies),
        link_geom=tuple(ident(mujoco.mjtObj.mjOBJ_GEOM, g) for g in parts.geoms),
        dof_qpos=tuple(int(model.jnt_qposadr[j]) for j in joints),
        dof_qvel=tuple(int(model.jnt_dofadr[j]) for j in joints),
    )


# -- presimulation ------------------------------------------------------------------------------
#
# Presimulation (RoboGrammar's ``presimulate``): initial placement and the rest-pose self-collision test.
#
# The robot is put in an empty world (no terrain) with its root COM at the origin, facing +x, all joints
# at 0, and stepped once under gravity. Then:
#
# * ``aabb`` is the robot's world bounding box: the union of the exact per-geom boxes (a capsule's box
#   is its segment's box grown by the radius; a cylinder's is exact too). Bullet instead rotates each
#   link's local box (L/2 + r, r, r), which is looser for tilted links, so the original sometimes drops a
#   robot from a few millimetres higher; here the lowest point starts exactly on the ground.
# * ``init_pos`` (MuJoCo world, root COM) moves the front-most point to x = 0 and the lowest point to
#   z = 0: ``(-upper_x, 0, -lower_z)``, RoboGrammar's ``(-upper_x, -lower_y, 0)`` under the mapping.
# * ``self_collision`` is true when any contact (all are between robot links that may collide, see
#   ``glso.design.mjcf.allowed_collision_pairs``) penetrates, i.e. has distance < 0, after the step.


@dataclass(frozen=True, slots=True)
class Presim:
    """Placement and rest-pose check of a robot (MuJoCo world frame)."""

    init_pos: Vec3
    self_collision: bool
    aabb: tuple[Vec3, Vec3]  # (lower, upper) after one step from the origin


def geom_aabb(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact world bounding box of a capsule, cylinder, sphere or box geom."""
    centre = data.geom_xpos[geom]
    rot = data.geom_xmat[geom].reshape(3, 3)
    size = model.geom_size[geom]
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        half = np.abs(rot[:, 2]) * size[1] + size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        axis = rot[:, 2]
        half = np.abs(axis) * size[1] + size[0] * np.sqrt(np.clip(1.0 - axis * axis, 0.0, 1.0))
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        half = np.full(3, size[0])
    else:  # box and anything else: its oriented box
        half = np.abs(rot) @ size
    return centre - half, centre + half


def robot_aabb(sim: SimModel, data: mujoco.MjData) -> tuple[Vec3, Vec3]:
    boxes = [geom_aabb(sim.model, data, g) for g in sim.link_geom]
    lower = np.min([b[0] for b in boxes], axis=0)
    upper = np.max([b[1] for b in boxes], axis=0)
    return tuple(float(c) for c in lower), tuple(float(c) for c in upper)


def has_penetration(data: mujoco.MjData) -> bool:
    return any(data.contact[k].dist < 0.0 for k in range(data.ncon))


def presimulate(
    robot: Robot, *, motor: MotorModel | None = None, options: SimOptions | None = None
) -> Presim:
    """Place ``robot`` as RoboGrammar does and test its rest pose for self-collision."""
    sim = build_model(robot, None, init_pos=(0.0, 0.0, 0.0), motor=motor, options=options)
    data = mujoco.MjData(sim.model)
    mujoco.mj_step(sim.model, data)
    mujoco.mj_forward(sim.model, data)  # positions, geoms and contacts of the state after the step
    lower, upper = robot_aabb(sim, data)
    init_pos = (-upper[0], 0.0, -lower[2])
    return Presim(init_pos=init_pos, self_collision=has_penetration(data), aabb=(lower, upper))
