"""Robots as MuJoCo models: the one RoboGrammar -> MuJoCo frame mapping and the MJCF builder.

Frame mapping
-------------
RoboGrammar (Bullet) is y-up; MuJoCo is z-up. Every world-frame vector goes through one proper rotation,
a +90 degree turn about x::

    x_mj = x_rg,    y_mj = -z_rg,    z_mj = y_rg          (v_mj = RG_TO_MJ @ v_rg)

Link-local frames are *not* remapped: a MuJoCo link body has exactly RoboGrammar's link frame (the link
lies along local +x, ``joint_axis`` and ``joint_rot`` are used as they are). Only world placement changes.
RoboGrammar adds every robot rotated 180 degrees about its up axis (y), so the base's local +x (towards
the tail) points to world -x and the robot faces +x. In MuJoCo this placement is the rotation
``RG_TO_MJ @ R_y(180)``: local x -> (-1, 0, 0), local y -> (0, 0, 1), local z -> (0, 1, 0), whose exact
quaternion is (0, 0, 1/sqrt2, 1/sqrt2). ``PLACEMENT_QUAT`` stores it with the two components one ulp
apart, so that MuJoCo's quaternion-to-matrix conversion gives that matrix's x and y columns *exactly*
(the rest-pose reward is then exactly 4.0; the rotation differs from the ideal one by ~1e-16 rad).

Model recipe (RoboGrammar's buildRobot frames, see ``docs/simulation.md``)
-----------------------------------------------------------------------
One body per link with its origin at the link's joint pivot (start point). A child body sits at
``(joint_pos * L_parent, 0, 0)`` in its parent's frame with ``quat = conj(joint_rot)``; a hinge at the
body origin turns about ``joint_axis`` (child frame); fixed joints are jointless (welded) bodies. The
collider spans x in [0, L] (capsule: hemisphere centres at 0 and L; cylinder: flat ends at 0 and L). The
inertial is explicit at (L/2, 0, 0) with mass = length x density and Bullet's inertia (capsules: the
bounding-box approximation; cylinders: the exact solid cylinder).

Motors: one actuator per hinge in DOF order, see ``MotorModel``. Friction and the self-collision filter:
see ``FrictionPlan`` and ``allowed_collision_pairs``.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from glso.design.robot import Link, Robot
from glso.errors import SimulationError
from glso.grammar.graph import ControlMode, JointType, Quat, Shape, Vec3

#: v_mj = RG_TO_MJ @ v_rg: a proper rotation (+90 degrees about x) from RoboGrammar's y-up world.
RG_TO_MJ = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: The same rotation as a quaternion (w, x, y, z).
RG_TO_MJ_QUAT: Quat = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
#: MuJoCo-world orientation of the root link as RoboGrammar places robots (180 degrees about up).
#: The components differ by one ulp on purpose: see the module docstring.
PLACEMENT_QUAT: Quat = (0.0, 0.0, 0.7071067811865475, 0.7071067811865476)
#: RoboGrammar's time step; the position gain is kp / timestep.
DEFAULT_TIMESTEP = 1.0 / 240.0
#: Priority of terrain geoms, above robot geoms, so a robot-terrain contact takes the terrain's friction.
TERRAIN_PRIORITY = 1
#: Torsional and rolling friction of every geom (unused with condim 3, kept at MuJoCo's defaults).
_SPIN_ROLL = (0.005, 0.0001)

_log = logging.getLogger("glso.mujoco")
_handler_installed = False


def install_mujoco_warning_handler() -> None:
    """Send MuJoCo's warnings to the ``glso.mujoco`` logger instead of ``MUJOCO_LOG.TXT``.

    Without a handler MuJoCo appends every warning to ``MUJOCO_LOG.TXT`` in the current folder. The
    handler is process-wide; installing it again is a no-op.
    """
    global _handler_installed
    if not _handler_installed:
        mujoco.set_mju_user_warning(_log.warning)
        _handler_installed = True


def rg_to_mj(v: Vec3 | np.ndarray) -> Vec3:
    """A RoboGrammar world-frame point or vector in MuJoCo's world frame."""
    x, y, z = (float(c) for c in v)
    return (x, -z, y)


def rg_extents_to_mj(half_extents: Vec3) -> Vec3:
    """Half extents of a world-axis-aligned RoboGrammar box along MuJoCo's world axes."""
    hx, hy, hz = (float(c) for c in half_extents)
    return (hx, hz, hy)


def quat_conj(q: Quat) -> Quat:
    w, x, y, z = q
    return (w, -x, -y, -z)


def quat_to_mat(q: Quat) -> np.ndarray:
    """3x3 rotation matrix of a (w, x, y, z) quaternion, computed as MuJoCo computes it."""
    quat = np.asarray(q, dtype=float)
    norm = float(np.linalg.norm(quat))
    if norm == 0.0:
        raise SimulationError("a joint rotation is the zero quaternion")
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat / norm if abs(norm - 1.0) > 1e-14 else quat)
    return mat.reshape(3, 3)


@dataclass(frozen=True, slots=True)
class MotorModel:
    """How RoboGrammar's velocity-level Bullet motor maps onto MuJoCo actuators.

    Bullet sets a hinge's velocity after the step to ``v' = kp (q* - q) / dt + kd (qd* - qd) + qd``
    with the impulse clamped to ``torque * dt`` (``docs/simulation.md``); for the grammar's gains
    (kp 0.01, kd 0.5, qd* = 0) that is ``v' = 2.4 (q* - q) + 0.5 qd`` per step. The impulse that takes
    is the velocity change times the inertia behind the joint, so no fixed torque law is exact.

    * Uniform gains (``inertia_scaled=False``, the default): a ``position`` actuator per hinge with
      ``kp_mj = kp_scale * joint_kp / dt`` and ``kv_mj = kv_scale * joint_kd``, force range
      +-torque_scale*torque. The defaults ``kp_scale = kv_scale = 0.5`` (kp 1.2, kv 0.25) were fitted to
      pybullet over RoboGrammar's four README designs; ``MotorModel.literal()`` gives the unscaled
      reading (2.4 / 0.5).
    * ``inertia_scaled=True`` (an alternative ``benchmarks/bullet_parity.py`` compares; not used by
      evaluations): ``kp_mj = kp_scale * joint_kp * m / (dt**2 (1 - joint_kd))`` and ``kv_mj = kv_scale *
      joint_kd * m / (dt (1 - joint_kd))`` with ``m`` the joint's effective inertia ``1 / (M^-1)_jj`` in
      the design pose (``effective_inertia``). With the scales at 1 (``MotorModel.inertia_matched()``)
      and MuJoCo's implicit damping, one step of a joint *alone* is Bullet's step exactly; Bullet,
      though, solves all motors (and contacts) together, which the per-joint servo does not.
    * VELOCITY mode (wheels): Bullet sets qd* = velocity_input_scale * input and q* = q + qd* dt, so its
      target becomes ``kp qd* + kd (qd* - qd)``. The same reading gives a velocity-servo actuator with
      force ``(kp_mj dt + kv_mj) * velocity_input_scale * ctrl - kv_mj * qd``, clamped the same way.

    Calibration: ``benchmarks/bullet_parity.py`` drives the same designs with the same open-loop inputs
    in pybullet (RoboGrammar's motor) and in MuJoCo and reports joint-angle and base-trajectory
    differences (``benchmarks/RESULTS.md``).
    """

    timestep: float = DEFAULT_TIMESTEP
    kp_scale: float = 0.5
    kv_scale: float = 0.5
    torque_scale: float = 1.0
    velocity_input_scale: float = 5.0
    inertia_scaled: bool = False

    @classmethod
    def v1(cls, timestep: float = DEFAULT_TIMESTEP) -> MotorModel:
        """Simulator version 1's motor: uniform gains kp 1.2, kv 0.25 (half the literal reading)."""
        return cls(timestep=timestep, kp_scale=0.5, kv_scale=0.5, inertia_scaled=False)

    @classmethod
    def literal(cls, timestep: float = DEFAULT_TIMESTEP) -> MotorModel:
        """The uncalibrated first approximation: kp = joint_kp / dt, kv = joint_kd for every joint."""
        return cls(timestep=timestep, kp_scale=1.0, kv_scale=1.0, inertia_scaled=False)

    @classmethod
    def inertia_matched(cls, timestep: float = DEFAULT_TIMESTEP) -> MotorModel:
        """Per-joint gains that give a lone joint Bullet's motor step exactly (see the class doc)."""
        return cls(timestep=timestep, kp_scale=1.0, kv_scale=1.0, inertia_scaled=True)

    def position_gains(self, link: Link, inertia: float | None = None) -> tuple[float, float]:
        """(kp, kv) of the MuJoCo position servo for a hinge link of effective inertia ``inertia``."""
        if self.inertia_scaled:
            if inertia is None:
                raise ValueError("inertia-scaled motor gains need the joint's effective inertia")
            if not 0.0 <= link.joint_kd < 1.0:
                raise SimulationError(
                    f"inertia-scaled motor: joint kd must be in [0, 1), got {link.joint_kd}"
                )
            dt, keep = self.timestep, 1.0 - link.joint_kd
            return (
                self.kp_scale * link.joint_kp * inertia / (dt * dt * keep),
                self.kv_scale * link.joint_kd * inertia / (dt * keep),
            )
        return self.kp_scale * link.joint_kp / self.timestep, self.kv_scale * link.joint_kd

    def velocity_gains(self, link: Link, inertia: float | None = None) -> tuple[float, float]:
        """(gain on ctrl, damping on qd) of the MuJoCo velocity servo for a velocity-mode hinge."""
        kp, kv = self.position_gains(link, inertia)
        return (kp * self.timestep + kv) * self.velocity_input_scale, kv

    def force_limit(self, link: Link) -> float:
        return self.torque_scale * link.joint_torque


def link_inertia(link: Link) -> tuple[float, Vec3]:
    """(mass, principal inertia about the COM along the link axes) as Bullet computes them."""
    m, length, r = link.mass, link.length, link.radius
    if link.shape is Shape.CYLINDER:
        axial = m * r * r / 2.0
        transverse = m * length * length / 12.0 + m * r * r / 4.0
        return m, (axial, transverse, transverse)
    # Bullet's capsule: the inertia of the bounding box (L + 2r) x 2r x 2r.
    lx, ly = length + 2.0 * r, 2.0 * r
    axial = m * (ly * ly + ly * ly) / 12.0
    transverse = m * (lx * lx + ly * ly) / 12.0
    return m, (axial, transverse, transverse)


def rigid_clusters(robot: Robot) -> tuple[int, ...]:
    """For each link, the index of the top link of its rigid cluster (reached through FIXED joints)."""
    cluster: list[int] = []
    for i, link in enumerate(robot.links):
        fixed = link.parent >= 0 and link.joint_type is JointType.FIXED
        cluster.append(cluster[link.parent] if fixed else i)
    return tuple(cluster)


def allowed_collision_pairs(robot: Robot) -> list[tuple[int, int]]:
    """Link pairs (i < j) that may collide: not in one rigid cluster and not child and direct parent."""
    cluster = rigid_clusters(robot)
    links = robot.links
    pairs = []
    for j in range(len(links)):
        for i in range(j):
            if cluster[i] != cluster[j] and links[j].parent != i:
                pairs.append((i, j))
    return pairs


def parent_exclusions(robot: Robot) -> list[tuple[int, int]]:
    """(parent, child) link pairs MuJoCo must exclude explicitly: every hinge child and its parent.

    Fixed children share their parent's rigid cluster (a welded MuJoCo body), which MuJoCo never
    collides with itself; so only hinges need an ``<exclude>``.
    """
    return [(link.parent, i) for i, link in enumerate(robot.links) if link.joint_type is JointType.HINGE]


@dataclass(frozen=True, slots=True)
class FrictionPlan:
    """How contacts get Bullet's *product* of friction coefficients although MuJoCo takes the maximum.

    * ``uniform`` (all links share one coefficient f, true for every grammar design): robot geoms get
      friction f*f, so robot-robot contacts use f*f; terrain geoms get priority 1 and friction f*f_terrain,
      so robot-terrain contacts use the terrain geom's value. No explicit contact pairs are needed and
      MuJoCo's broadphase does the filtering (self-collision via rigid clusters + ``<exclude>``).
    * otherwise robot geoms do not collide implicitly (contype = conaffinity = 0) and every allowed
      robot-robot pair and robot-terrain pair is an explicit ``<pair>`` with the product.
    """

    link_friction: tuple[float, ...]

    @property
    def uniform(self) -> float | None:
        values = set(self.link_friction)
        return next(iter(values)) if len(values) == 1 else None

    def robot_geom_friction(self, link_index: int) -> float:
        f = self.link_friction[link_index]
        return f * f

    def terrain_geom_friction(self, terrain_friction: float) -> float:
        """Friction to give a terrain geom in the uniform case (priority makes it the contact's)."""
        f = self.uniform
        if f is None:
            raise ValueError("non-uniform link friction needs explicit pairs")
        return f * terrain_friction


def fmt(*values: float) -> str:
    """MJCF number list with shortest round-trip float text (MuJoCo's own writer keeps 6 digits)."""
    return " ".join(map(repr, map(float, values)))


#: Top-level MJCF sections, in the order they are written.
SECTIONS = ("compiler", "option", "size", "visual", "asset", "worldbody", "contact", "actuator", "sensor")


class MjcfDocument:
    """An MJCF document under construction; ``section(name)`` returns (creating) a top-level element."""

    def __init__(self, model_name: str) -> None:
        self.root = ET.Element("mujoco", model=model_name)
        self._sections: dict[str, ET.Element] = {}

    def section(self, name: str) -> ET.Element:
        if name not in SECTIONS:
            raise ValueError(f"unknown MJCF section {name!r}")
        if name not in self._sections:
            self._sections[name] = ET.Element(name)
        return self._sections[name]

    def to_string(self) -> str:
        root = ET.Element(self.root.tag, self.root.attrib)
        for name in SECTIONS:
            element = self._sections.get(name)
            if element is not None and (len(element) or element.attrib):
                root.append(element)
        ET.indent(root)
        return ET.tostring(root, encoding="unicode") + "\n"


@dataclass(frozen=True, slots=True)
class RobotParts:
    """Names of what ``add_robot`` put into a document (all carry the given prefix)."""

    prefix: str
    bodies: tuple[str, ...]  # one per link, link order
    geoms: tuple[str, ...]  # one per link, link order
    hinges: tuple[str, ...]  # hinge joints, DOF order
    actuators: tuple[str, ...]  # one per hinge, DOF order
    free_joint: str
    com_site: str  # at the root link's centre of mass
    friction: FrictionPlan

    @property
    def root_body(self) -> str:
        return self.bodies[0]


def check_simulable(robot: Robot) -> None:
    """Raise ``SimulationError`` unless every link can become a MuJoCo body."""
    if not robot.links:
        raise SimulationError("the robot has no links")
    for i, link in enumerate(robot.links):
        if link.shape is Shape.NONE:
            raise SimulationError(f"link {i} has no shape (the design is not terminal)")
        if i > 0 and link.joint_type not in (JointType.HINGE, JointType.FIXED):
            raise SimulationError(f"link {i} has joint type {link.joint_type.value}")
        if not (link.length > 0.0 and link.radius > 0.0 and link.mass > 0.0):
            raise SimulationError(f"link {i} needs positive length, radius and mass")
        if link.joint_type is JointType.HINGE and not any(link.joint_axis):
            raise SimulationError(f"link {i} has a zero hinge axis")


def root_origin_for_com(robot: Robot, com: Vec3, quat: Quat) -> Vec3:
    """World position of the root body origin (its start point) that puts the root COM at ``com``."""
    half = np.array([robot.links[0].length / 2.0, 0.0, 0.0])
    origin = np.asarray(com, dtype=float) - quat_to_mat(quat) @ half
    return (float(origin[0]), float(origin[1]), float(origin[2]))


def effective_inertia(robot: Robot) -> tuple[float, ...]:
    """Effective inertia ``1 / (M^-1)_jj`` of each hinge (DOF order) in the design pose, kg m^2.

    The robot floats free with zero joint angles and no contacts; the value is what a unit torque
    at the joint alone accelerates against, the diagonal Bullet's joint motor row is scaled by, and
    does not depend on where the robot is placed.
    """
    doc = new_robot_document("inertia", MotorModel.literal())
    parts = add_robot(doc, robot, motor=MotorModel.literal())
    model = compile_xml(doc.to_string())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    unit, out = np.zeros((1, model.nv)), np.zeros((1, model.nv))
    values = []
    for name in parts.hinges:
        dof = int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)])
        unit[:] = 0.0
        unit[0, dof] = 1.0
        mujoco.mj_solveM(model, data, out, unit)
        values.append(1.0 / float(out[0, dof]))
    return tuple(values)


def add_robot(
    doc: MjcfDocument,
    robot: Robot,
    *,
    com: Vec3 = (0.0, 0.0, 0.0),
    quat: Quat = PLACEMENT_QUAT,
    motor: MotorModel | None = None,
    prefix: str = "",
) -> RobotParts:
    """Add ``robot`` with its root COM at ``com`` (MuJoCo world) and root orientation ``quat``.

    Writes the body tree, one actuator per hinge (DOF order), the parent-child ``<exclude>``s and, for
    non-uniform link friction, the robot-robot ``<pair>``s. The document's options must disable
    MuJoCo's parent filter (``set_collision_options``).
    """
    check_simulable(robot)
    motor = motor or MotorModel()
    inertia = effective_inertia(robot) if motor.inertia_scaled else (None,) * robot.n_dofs
    plan = FrictionPlan(tuple(link.friction for link in robot.links))
    explicit = plan.uniform is None
    bodies = [f"{prefix}link{i}" for i in range(len(robot.links))]
    geoms = [f"{name}_geom" for name in bodies]
    hinges = {i: f"{prefix}hinge{i}" for i in robot.dof_links}
    elements: list[ET.Element] = []
    for i, link in enumerate(robot.links):
        if i == 0:
            parent = doc.section("worldbody")
            pos = root_origin_for_com(robot, com, quat)
            body = ET.SubElement(parent, "body", name=bodies[i], pos=fmt(*pos), quat=fmt(*quat))
            ET.SubElement(body, "freejoint", name=f"{prefix}root")
        else:
            pos = (link.joint_pos * robot.links[link.parent].length, 0.0, 0.0)
            body = ET.SubElement(
                elements[link.parent],
                "body",
                name=bodies[i],
                pos=fmt(*pos),
                quat=fmt(*quat_conj(link.joint_rot)),
            )
            if i in hinges:
                ET.SubElement(body, "joint", name=hinges[i], type="hinge", axis=fmt(*link.joint_axis))
        _add_inertial(body, link)
        _add_collider(body, link, geoms[i], plan.robot_geom_friction(i), explicit)
        elements.append(body)
    com_site = f"{prefix}base_com"
    ET.SubElement(elements[0], "site", name=com_site, pos=fmt(robot.links[0].length / 2.0, 0, 0))
    contact = doc.section("contact")
    if explicit:
        for i, j in allowed_collision_pairs(robot):
            add_contact_pair(doc, geoms[i], geoms[j], plan.link_friction[i] * plan.link_friction[j])
    for parent, child in parent_exclusions(robot):
        ET.SubElement(contact, "exclude", body1=bodies[parent], body2=bodies[child])
    actuators = [
        _add_motor(doc, robot.links[i], hinges[i], f"{prefix}motor{i}", motor, m)
        for i, m in zip(robot.dof_links, inertia, strict=True)
    ]
    return RobotParts(
        prefix=prefix,
        bodies=tuple(bodies),
        geoms=tuple(geoms),
        hinges=tuple(hinges[i] for i in robot.dof_links),
        actuators=tuple(actuators),
        free_joint=f"{prefix}root",
        com_site=com_site,
        friction=plan,
    )


def add_contact_pair(doc: MjcfDocument, geom1: str, geom2: str, friction: float) -> None:
    """An explicit condim-3 contact pair with the given (already combined) sliding friction."""
    ET.SubElement(
        doc.section("contact"),
        "pair",
        geom1=geom1,
        geom2=geom2,
        condim="3",
        friction=fmt(friction, friction, _SPIN_ROLL[0], _SPIN_ROLL[1], _SPIN_ROLL[1]),
    )


def set_collision_options(doc: MjcfDocument) -> ET.Element:
    """Disable MuJoCo's parent filter and return the ``<option>`` element.

    MuJoCo's parent filter would also drop a hinge child against its parent's whole rigid cluster
    (e.g. an upper leg against the body its mount is fixed to), where RoboGrammar drops only the direct
    parent link; that is what the ``<exclude>``s do. Links of one rigid cluster are one welded MuJoCo
    body group, which MuJoCo never collides with itself, matching RoboGrammar's cluster filter.
    """
    option = doc.section("option")
    flag = option.find("flag")
    if flag is None:
        flag = ET.SubElement(option, "flag")
    flag.set("filterparent", "disable")
    return option


def set_compiler(doc: MjcfDocument) -> None:
    """Radians, explicit inertials only, free bodies not realigned to their inertia."""
    compiler = doc.section("compiler")
    compiler.set("angle", "radian")
    compiler.set("inertiafromgeom", "false")
    compiler.set("alignfree", "false")
    compiler.set("autolimits", "true")


def _add_inertial(body: ET.Element, link: Link) -> None:
    mass, inertia = link_inertia(link)
    ET.SubElement(
        body,
        "inertial",
        pos=fmt(link.length / 2.0, 0.0, 0.0),
        mass=fmt(mass),
        diaginertia=fmt(*inertia),
    )


def _add_collider(body: ET.Element, link: Link, name: str, friction: float, explicit: bool) -> None:
    attrs = {
        "name": name,
        "type": "cylinder" if link.shape is Shape.CYLINDER else "capsule",
        "fromto": fmt(0.0, 0.0, 0.0, link.length, 0.0, 0.0),
        "size": fmt(link.radius),
        "friction": fmt(friction, *_SPIN_ROLL),
        "condim": "3",
        "rgba": fmt(*link.color, 1.0),
    }
    if explicit:
        attrs.update(contype="0", conaffinity="0")
    ET.SubElement(body, "geom", attrs)


def _add_motor(
    doc: MjcfDocument, link: Link, joint: str, name: str, motor: MotorModel, inertia: float | None
) -> str:
    limit = motor.force_limit(link)
    common = {
        "name": name,
        "joint": joint,
        "ctrllimited": "false",
        "forcelimited": "true",
        "forcerange": fmt(-limit, limit),
    }
    actuator = doc.section("actuator")
    if link.joint_control_mode is ControlMode.VELOCITY:
        gain, damping = motor.velocity_gains(link, inertia)
        ET.SubElement(
            actuator,
            "general",
            common,
            gaintype="fixed",
            gainprm=fmt(gain),
            biastype="affine",
            biasprm=fmt(0.0, 0.0, -damping),
        )
    else:
        kp, kv = motor.position_gains(link, inertia)
        ET.SubElement(actuator, "position", common, kp=fmt(kp), kv=fmt(kv))
    return name


def new_robot_document(name: str, motor: MotorModel | None = None) -> MjcfDocument:
    """A document with glso's compiler settings, the time step, z-up gravity and the collision flag."""
    doc = MjcfDocument(name)
    set_compiler(doc)
    option = set_collision_options(doc)
    option.set("timestep", fmt((motor or MotorModel()).timestep))
    option.set("gravity", fmt(0.0, 0.0, -9.81))
    return doc


def robot_to_mjcf(robot: Robot, name: str = "robot", motor: MotorModel | None = None) -> str:
    """The robot as a standalone MJCF document (floor-less worldbody), checked by compiling it.

    The robot faces +x with its root COM at the origin, as RoboGrammar places it before presimulation.
    """
    doc = new_robot_document(name, motor)
    add_robot(doc, robot, motor=motor)
    xml = doc.to_string()
    compile_xml(xml)
    return xml


def compile_xml(xml: str) -> mujoco.MjModel:
    """Compile an MJCF string; compile errors become one-line ``SimulationError``s."""
    install_mujoco_warning_handler()
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # mujoco reports compile errors as ValueError
        message = " ".join(str(exc).split())
        raise SimulationError(f"MuJoCo cannot compile the model: {message}") from exc
