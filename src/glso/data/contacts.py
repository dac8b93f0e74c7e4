"""Rest-pose physics filters and contact features for grammar-guided data (GLSO's ``presimulate_contact``).

For one built robot, ``RestSim.evaluate`` runs, in order:

1. **Self-collision at rest** (RoboGrammar's ``presimulate``, as ``glso.sim.model``): the robot at the
   origin, joints at 0, one step under gravity with no terrain; rejected if any robot-robot contact
   penetrates. A closed-form pre-check (capsule segment distances in the zero pose, over the pairs that
   may collide, ``glso.design.mjcf.allowed_collision_pairs``) rejects designs that penetrate by more
   than ``PRECHECK_MARGIN`` before any model is compiled; everything else is decided by MuJoCo.
2. **Settling**: the same model, the robot placed as ``presimulate`` places it (front-most point at
   x = 0, lowest point on the ground), on glso's ``flat`` terrain, stepped for ``settle_time`` with all
   joint targets 0.
3. **Ground contacts**: for every link touching the terrain, its deepest contact point; points higher
   than ``ground_tol`` above the ground are dropped. In RoboGrammar's frame (y up) a point is (x, z) =
   (x_mj, -y_mj).
4. **Validity** (GLSO): at least ``min_contacts`` points, and none on the sagittal mid-line
   (|z| < ``midline_tol`` while |x| > ``midline_tol``: a body or tail dragging on the ground).
5. **Features**: the points sorted by x (ascending), at most ``max_contacts``, times ``scale``, unused
   slots padded with ``pad``: a 2 x ``max_contacts`` = 16-vector (x0, z0, x1, z1, ...).

One compiled model serves steps 1 and 2: for the presimulation step the terrain is moved 1 km down (so no
robot-terrain contact exists), and the settle starts from the zero pose translated to the placement, which
is exactly the model ``glso.sim.model.build_model`` compiles with ``init_pos`` (a free body's placement is
its qpos). Scenery (lights, textures) is left out: it does not change the physics.
"""

from __future__ import annotations

import math
import re
import struct
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from glso.data.model_text import LeanModelText
from glso.design.mjcf import (
    PLACEMENT_QUAT,
    SECTIONS,
    MjcfDocument,
    MotorModel,
    RobotParts,
    add_robot,
    compile_xml,
    new_robot_document,
    quat_conj,
    quat_to_mat,
    rigid_clusters,
)
from glso.design.robot import Robot
from glso.grammar.graph import Shape
from glso.sim.model import TERRAIN_MATERIAL, SimOptions, add_terrain, geom_aabb
from glso.sim.terrain import Terrain, make_terrain

#: Designs penetrating by more than this (m) in the zero pose are rejected without simulation.
PRECHECK_MARGIN = 1e-6
#: MuJoCo's capsule geom type as a plain integer (an array compared with the enum object is ~5x slower).
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
#: How far the terrain is moved away for the presimulation step (m).
_AWAY = 1000.0
#: GLSO settles for 10 Bullet steps of 1/24 s.
GLSO_SETTLE_TIME = 10.0 / 24.0

REJECT_REASONS: tuple[str, ...] = (
    "nonterminal",
    "too_few_links",
    "self_collision",
    "unstable",
    "too_few_contacts",
    "midline_contact",
)


@dataclass(frozen=True, slots=True)
class ContactConfig:
    """Settling and contact-feature settings (defaults: GLSO's, see the module docstring)."""

    terrain: str = "flat"
    settle_time: float = GLSO_SETTLE_TIME
    timestep: float = 1.0 / 120.0  # 50 steps; see docs/datasets.md for the choice
    ground_tol: float = 0.01
    midline_tol: float = 0.01
    min_contacts: int = 4
    max_contacts: int = 8
    scale: float = 10.0
    pad: tuple[float, float] = (2.0, 0.0)

    @property
    def steps(self) -> int:
        return max(1, round(self.settle_time / self.timestep))

    @property
    def size(self) -> int:
        return 2 * self.max_contacts

    def to_dict(self) -> dict:
        out = asdict(self)
        out["pad"] = list(self.pad)
        out["steps"] = self.steps
        out["simulated_time"] = self.steps * self.timestep
        return out


@dataclass(frozen=True, slots=True)
class RestResult:
    """Outcome of ``RestSim.evaluate``: ``reason`` is None for an accepted design."""

    reason: str | None
    points: np.ndarray  # (k, 2) ground contact points (x, z), RoboGrammar frame, unscaled, sorted by x
    features: np.ndarray | None  # (16,) float32 when accepted


# ----------------------------------------------------------------------------------------------
# Closed-form zero-pose self-collision pre-check


#: quat_to_mat(quat_conj(joint_rot)) by the joint rotation's repr (read-only arrays).
_JOINT_MATS: dict[str, np.ndarray] = {}
#: Zero-pose frames of link chains, shared between designs: a chain is its parent chain, the joint
#: rotation and the joint's offset along the parent (the exact bits of the four rotation components,
#: the offset and the parent's length), and its frame is (rotation, origin) in the root frame, computed
#: once with the same arithmetic as for a single design. Chain 0 is the root.
_CHAINS: dict[tuple[int, bytes], int] = {}
_CHAIN_FRAMES: list[tuple[np.ndarray, np.ndarray]] = [(np.eye(3), np.zeros(3))]
_CHAIN_LIMIT = 200_000
_CHAIN_KEY = struct.Struct("<6d")


def _joint_mat(rot: tuple[float, float, float, float]) -> np.ndarray:
    key = repr(rot)  # repr keeps the sign of zeros apart
    joint = _JOINT_MATS.get(key)
    if joint is None:
        joint = quat_to_mat(quat_conj(rot))
        joint.flags.writeable = False
        if len(_JOINT_MATS) < 10_000:  # a grammar has a handful of joint rotations
            _JOINT_MATS[key] = joint
    return joint


def zero_pose_segments(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (n, 3) of every link's axis in the root frame, all joints at 0."""
    links = robot.links
    n = len(links)
    chains = [0] * n
    frames = [_CHAIN_FRAMES[0]] * n
    for i in range(1, n):
        link = links[i]
        parent = links[link.parent]
        up = chains[link.parent]
        key = (up, _CHAIN_KEY.pack(*link.joint_rot, link.joint_pos, parent.length))
        chain = _CHAINS.get(key) if up >= 0 else None
        if chain is None:
            rot_p, pos_p = frames[link.parent]
            offset = link.joint_pos * parent.length
            frame = (rot_p @ _joint_mat(link.joint_rot), pos_p + rot_p[:, 0] * offset)
            frames[i] = frame
            if up >= 0 and len(_CHAIN_FRAMES) < _CHAIN_LIMIT:
                chain = _CHAINS[key] = len(_CHAIN_FRAMES)
                _CHAIN_FRAMES.append(frame)
            else:
                chain = -1  # not cached: its descendants are computed, not looked up
        else:
            frames[i] = _CHAIN_FRAMES[chain]
        chains[i] = chain
    rot = np.array([f[0] for f in frames])
    pos = np.array([f[1] for f in frames])
    lengths = np.array([link.length for link in links])
    return pos, pos + rot[:, :, 0] * lengths[:, None]


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Closest distances between segments p1-q1 and p2-q2 (arrays (m, 3)), vectorised."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    tiny = 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > tiny, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        # t outside [0, 1]: clamp it and recompute s
        t_clamped = np.clip(t, 0.0, 1.0)
        s = np.where(t != t_clamped, np.where(a > tiny, np.clip((b * t_clamped - c) / a, 0.0, 1.0), 0.0), s)
    t = t_clamped
    diff = (p1 + d1 * s[:, None]) - (p2 + d2 * t[:, None])
    return np.sqrt(np.einsum("ij,ij->i", diff, diff))


#: (j, i) of every link pair i < j, ordered by j then i, by link count (``np.tril_indices``).
_LOWER: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _collision_pairs(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """``glso.design.mjcf.allowed_collision_pairs`` as index arrays (i, j), the same pairs in the same
    order, selected in one vectorised pass."""
    n = len(robot.links)
    lower = _LOWER.get(n)
    if lower is None:
        lower = np.tril_indices(n, -1)
        if len(_LOWER) < 10_000:
            _LOWER[n] = lower
    jj, ii = lower
    cluster = np.array(rigid_clusters(robot))
    parent = np.array([link.parent for link in robot.links])
    keep = (cluster[ii] != cluster[jj]) & (parent[jj] != ii)
    return ii[keep], jj[keep]


def clearly_self_colliding(robot: Robot, margin: float = PRECHECK_MARGIN) -> bool:
    """True when two links that may collide interpenetrate by more than ``margin`` in the zero pose.

    Only capsule robots are pre-checked (a False answer just means: ask the simulator).
    """
    if any(link.shape is not Shape.CAPSULE for link in robot.links):
        return False
    i, j = _collision_pairs(robot)
    if not len(i):
        return False
    start, end = zero_pose_segments(robot)
    radii = np.array([link.radius for link in robot.links])
    dist = segment_distances(start[i], end[i], start[j], end[j])
    return bool(np.any(dist < radii[i] + radii[j] - margin))


# ----------------------------------------------------------------------------------------------
# The MuJoCo part


def _compact_xml(doc: MjcfDocument) -> str:
    """``MjcfDocument.to_string`` without the pretty-printing (a third of the XML time)."""
    root = ET.Element(doc.root.tag, doc.root.attrib)
    for name in SECTIONS:
        element = doc.section(name)
        if len(element) or element.attrib:
            root.append(element)
    parts: list[str] = []
    try:
        _write_plain(root, parts)
    except _NotPlain:
        return ET.tostring(root, encoding="unicode")
    return "".join(parts)


class _NotPlain(Exception):
    """An element that ``_write_plain`` leaves to ElementTree."""


#: ElementTree's attribute escapes, in its order.
_ESCAPES = (
    ("&", "&amp;"),
    ("<", "&lt;"),
    (">", "&gt;"),
    ('"', "&quot;"),
    ("\r", "&#13;"),
    ("\n", "&#10;"),
    ("\t", "&#09;"),
)
_SPECIAL = re.compile('[&<>"\r\n\t]')


def _write_plain(element: ET.Element, out: list[str]) -> None:
    """``ET.tostring(element, encoding="unicode")`` for plain trees, ~4x faster: string tags and
    attributes without namespaces, no text, tails, comments or processing instructions (raises
    ``_NotPlain`` otherwise). Attributes keep their insertion order and ElementTree's escaping; an
    element without children is written ``<tag ... />``; tested against ElementTree."""
    tag = element.tag
    if type(tag) is not str or "{" in tag or element.text or element.tail:
        raise _NotPlain
    out.append("<" + tag)
    for key, value in element.items():
        if type(key) is not str or type(value) is not str or "{" in key:
            raise _NotPlain
        if _SPECIAL.search(value):
            for char, entity in _ESCAPES:
                value = value.replace(char, entity)
        out.append(f' {key}="{value}"')
    if len(element):
        out.append(">")
        for child in element:
            _write_plain(child, out)
        out.append(f"</{tag}>")
    else:
        out.append(" />")


class RestSim:
    """Evaluates robots with one reusable configuration (terrain and options built once)."""

    def __init__(self, config: ContactConfig | None = None) -> None:
        self.config = config or ContactConfig()
        self.terrain: Terrain = make_terrain(self.config.terrain)
        self.options = SimOptions(timestep=self.config.timestep)
        # Rest contacts are defined with simulator version 1's motor (uniform gains), so that datasets
        # collected before version 2 stay reproducible; the robot starts at rest with zero targets.
        self.motor = MotorModel.v1(timestep=self.config.timestep)
        self.presim_timestep = SimOptions().timestep  # presimulate's own step
        self._terrain_names: tuple[str, ...] | None = None  # the terrain's geoms (robot-independent)
        self._text = LeanModelText(self.motor, self._frame, _compact_xml)

    def model_xml(self, robot: Robot) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
        """Lean MJCF (no scenery): robot with root COM at the origin, facing +x, on the terrain.

        Written by ``glso.data.model_text`` where it covers the robot (grammar designs), else through
        the ElementTree (``model_xml_tree``); both give the same text."""
        written = self._text.text(robot)
        if written is None:
            return self.model_xml_tree(robot)
        if self._terrain_names is None:
            self.model_xml_tree(robot)
        return written[0], written[1], self._terrain_names  # type: ignore[return-value]

    def model_xml_tree(self, robot: Robot) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
        """``model_xml`` built as an ElementTree (the reference ``glso.data.model_text`` is tested
        against)."""
        doc = self._frame_document()
        parts = add_robot(doc, robot, com=(0.0, 0.0, 0.0), quat=PLACEMENT_QUAT, motor=self.motor)
        terrain_geoms = self._add_terrain(doc, parts)
        return _compact_xml(doc), parts.geoms, terrain_geoms

    def _frame_document(self) -> MjcfDocument:
        doc = new_robot_document("collect", self.motor)
        self.options.apply(doc.section("option"))
        ET.SubElement(doc.section("asset"), "material", name=TERRAIN_MATERIAL)
        return doc

    def _add_terrain(self, doc: MjcfDocument, parts: RobotParts) -> tuple[str, ...]:
        # Keep the floor a box: the presimulation step below moves the terrain out of reach through
        # geom_pos, which MuJoCo ignores for world planes at run time.
        names = tuple(add_terrain(doc, self.terrain, parts, floor_planes=False))
        self._terrain_names = names
        return names

    def _frame(self, parts: RobotParts) -> MjcfDocument:
        """The model's document without the robot (``LeanModelText``'s frame)."""
        doc = self._frame_document()
        self._add_terrain(doc, parts)
        return doc

    def evaluate(self, robot: Robot) -> RestResult:
        cfg = self.config
        empty = np.zeros((0, 2))
        if clearly_self_colliding(robot):
            return RestResult("self_collision", empty, None)
        xml, link_geom_names, terrain_names = self.model_xml(robot)
        model = compile_xml(xml)
        data = mujoco.MjData(model)

        def gid(name: str) -> int:
            return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))

        link_geoms = np.array([gid(g) for g in link_geom_names])
        terrain_geoms = np.array([gid(g) for g in terrain_names])
        # 1. presimulation: one step with the terrain out of reach
        saved_pos = model.geom_pos[terrain_geoms].copy()
        model.geom_pos[terrain_geoms, 2] -= _AWAY
        model.opt.timestep = self.presim_timestep
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        if data.ncon and bool(np.any(data.contact.dist[: data.ncon] < 0.0)):
            return RestResult("self_collision", empty, None)
        front, bottom = _front_and_bottom(model, data, link_geoms)
        shift = np.array([-front, 0.0, -bottom])
        # 2. settle from the zero pose at the placement; terrain contacts are reported (without any
        # force: margin = gap) up to ground_tol above the ground, like Bullet's manifold points
        model.geom_pos[terrain_geoms] = saved_pos
        model.geom_margin[terrain_geoms] = cfg.ground_tol
        model.geom_gap[terrain_geoms] = cfg.ground_tol
        model.opt.timestep = cfg.timestep
        mujoco.mj_resetData(model, data)
        data.qpos[0:3] += shift
        data.ctrl[:] = 0.0
        mujoco.mj_step(model, data, cfg.steps)  # the settle's steps in one call (the same steps)
        mujoco.mj_forward(model, data)
        if not np.all(np.isfinite(data.qpos)):
            return RestResult("unstable", empty, None)
        points = self._ground_points(data, link_geoms, terrain_geoms)
        # 4. validity
        if len(points) < cfg.min_contacts:
            return RestResult("too_few_contacts", points, None)
        x, z = points[:, 0], points[:, 1]
        if np.any((np.abs(z) < cfg.midline_tol) & (np.abs(x) > cfg.midline_tol)):
            return RestResult("midline_contact", points, None)
        return RestResult(None, points, self.features(points))

    def _ground_points(
        self, data: mujoco.MjData, link_geoms: np.ndarray, terrain_geoms: np.ndarray
    ) -> np.ndarray:
        """Deepest terrain contact per link, as RoboGrammar (x, z), sorted by x (then z)."""
        ncon = data.ncon
        if not ncon:
            return np.zeros((0, 2))
        geom = data.contact.geom[:ncon]
        dist = data.contact.dist[:ncon]
        pos = data.contact.pos[:ncon]
        # Membership through lookup tables (np.isin's sorting costs more than the whole read-out).
        ngeom = int(data.model.ngeom)
        terrain_mask = np.zeros(ngeom, dtype=bool)
        terrain_mask[terrain_geoms] = True
        link_mask = np.zeros(ngeom, dtype=bool)
        link_mask[link_geoms] = True
        is_terrain = terrain_mask[geom]
        robot_side = np.where(is_terrain[:, 0], geom[:, 1], geom[:, 0])
        keep = is_terrain[:, 0] ^ is_terrain[:, 1]
        keep &= link_mask[robot_side]
        keep &= np.abs(pos[:, 2]) <= self.config.ground_tol
        best: dict[int, int] = {}
        for k in np.flatnonzero(keep):
            g = int(robot_side[k])
            if g not in best or dist[k] < dist[best[g]]:
                best[g] = int(k)
        if not best:
            return np.zeros((0, 2))
        chosen = pos[sorted(best.values())]
        points = np.stack([chosen[:, 0], -chosen[:, 1]], axis=1) + 0.0
        order = np.lexsort((points[:, 1], points[:, 0]))
        return points[order]

    def features(self, points: np.ndarray) -> np.ndarray:
        """Sorted points -> the padded, scaled feature vector."""
        cfg = self.config
        out = np.empty((cfg.max_contacts, 2), dtype=np.float64)
        out[:] = cfg.pad
        k = min(len(points), cfg.max_contacts)
        out[:k] = points[:k] * cfg.scale
        return out.reshape(-1).astype(np.float32)


def _front_and_bottom(
    model: mujoco.MjModel, data: mujoco.MjData, link_geoms: np.ndarray
) -> tuple[float, float]:
    """The robot's bounding box's largest x and smallest z: ``glso.sim.model.geom_aabb`` over the
    link geoms, in one vectorised pass when they are all capsules (the same arithmetic per geom)."""
    if np.all(model.geom_type[link_geoms] == _CAPSULE):
        centre = data.geom_xpos[link_geoms]
        axis = data.geom_xmat[link_geoms][:, 2::3]  # column 2 of each row-major 3x3 matrix
        size = model.geom_size[link_geoms]
        half = np.abs(axis) * size[:, 1:2] + size[:, 0:1]
        return float(np.max(centre[:, 0] + half[:, 0])), float(np.min(centre[:, 2] - half[:, 2]))
    lower = np.full(3, np.inf)
    upper = np.full(3, -np.inf)
    for g in link_geoms:
        lo, hi = geom_aabb(model, data, int(g))
        np.minimum(lower, lo, out=lower)
        np.maximum(upper, hi, out=upper)
    return float(upper[0]), float(lower[2])


def features_are_sorted(features: np.ndarray, config: ContactConfig | None = None) -> bool:
    """Check a feature vector: real points sorted by x, then only padding."""
    cfg = config or ContactConfig()
    pts = np.asarray(features, dtype=np.float64).reshape(-1, 2)
    pad = np.array(cfg.pad)
    is_pad = np.all(np.isclose(pts, pad), axis=1)
    k = int(np.argmax(is_pad)) if is_pad.any() else len(pts)
    return bool(np.all(is_pad[k:]) and np.all(np.diff(pts[:k, 0]) >= 0) and math.isfinite(float(pts.sum())))


__all__ = [
    "GLSO_SETTLE_TIME",
    "PRECHECK_MARGIN",
    "REJECT_REASONS",
    "ContactConfig",
    "RestResult",
    "RestSim",
    "clearly_self_colliding",
    "features_are_sorted",
    "segment_distances",
    "zero_pose_segments",
]
