"""Presimulation (RoboGrammar's ``presimulate``): initial placement and the rest-pose self-collision test.

The robot is put in an empty world (no terrain) with its root COM at the origin, facing +x, all joints
at 0, and stepped once under gravity. Then:

* ``aabb`` is the robot's world bounding box: the union of the exact per-geom boxes (a capsule's box
  is its segment's box grown by the radius; a cylinder's is exact too). Bullet instead rotates each
  link's local box (L/2 + r, r, r), which is looser for tilted links, so the original sometimes drops a
  robot from a few millimetres higher; here the lowest point starts exactly on the ground.
* ``init_pos`` (MuJoCo world, root COM) moves the front-most point to x = 0 and the lowest point to
  z = 0: ``(-upper_x, 0, -lower_z)``, RoboGrammar's ``(-upper_x, -lower_y, 0)`` under the mapping.
* ``self_collision`` is true when any contact (all are between robot links that may collide, see
  ``glso.design.mjcf.allowed_collision_pairs``) penetrates, i.e. has distance < 0, after the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from glso.design.mjcf import MotorModel
from glso.design.robot import Robot
from glso.grammar.graph import Vec3
from glso.sim.model import SimModel, SimOptions, build_model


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
