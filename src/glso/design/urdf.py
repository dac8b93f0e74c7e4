"""Robots as URDF documents.

Link frames are RoboGrammar's (the link lies along local +x from its joint pivot), as in
``glso.design.mjcf``; URDF's root link is the robot's root link, with no world placement (a loader
adds its own floating base). Each non-root link gets a joint whose origin is the child frame in the
parent frame: ``xyz = (joint_pos * L_parent, 0, 0)`` and ``rpy`` of ``conj(joint_rot)``. Hinges become
``continuous`` joints about ``joint_axis`` (URDF expresses it in the joint frame, which is the child
frame), with ``effort`` = the motor torque; fixed joints are ``fixed``.

Geometry: classic URDF has no capsule primitive (``<capsule>`` is a parser extension that several tools
reject), so a capsule link is a cylinder of length L along x (rotated from URDF's z) plus two spheres of
radius r at x = 0 and x = L; cylinder links are one cylinder. Visuals repeat the collision shapes. The
inertial sits at the link centre (L/2, 0, 0) with Bullet's mass and inertia (``mjcf.link_inertia``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from glso.design.mjcf import check_simulable, fmt, link_inertia, quat_conj, quat_to_mat
from glso.design.robot import Link, Robot
from glso.grammar.graph import JointType, Shape, Vec3

#: URDF cylinders lie along z; this rpy turns z onto the link's x axis.
_Z_TO_X_RPY = (0.0, math.pi / 2.0, 0.0)


def matrix_to_rpy(rot: np.ndarray) -> Vec3:
    """URDF roll-pitch-yaw (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation."""
    r = np.asarray(rot, dtype=float)
    cos_pitch = math.hypot(r[0, 0], r[1, 0])
    pitch = math.atan2(-r[2, 0], cos_pitch)
    if cos_pitch > 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put the whole rotation about the (now shared) x/z axis into roll
        roll = math.atan2(-r[1, 2], r[1, 1])
        yaw = 0.0
    return (roll, pitch, yaw)


def rpy_to_matrix(rpy: Vec3) -> np.ndarray:
    """Inverse of ``matrix_to_rpy``."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _origin(parent: ET.Element, xyz: Vec3, rpy: Vec3 = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=fmt(*xyz), rpy=fmt(*rpy))


def _shapes(link: Link) -> list[tuple[Vec3, Vec3, str, dict[str, str]]]:
    """(xyz, rpy, primitive, attributes) of the shapes that make up a link's collider."""
    length, radius = link.length, link.radius
    middle = (length / 2.0, 0.0, 0.0)
    cylinder = (middle, _Z_TO_X_RPY, "cylinder", {"radius": fmt(radius), "length": fmt(length)})
    if link.shape is Shape.CYLINDER:
        return [cylinder]
    ends = [((x, 0.0, 0.0), (0.0, 0.0, 0.0), "sphere", {"radius": fmt(radius)}) for x in (0.0, length)]
    return [cylinder, *ends]


def _add_link(root: ET.Element, name: str, link: Link) -> None:
    element = ET.SubElement(root, "link", name=name)
    mass, (ixx, iyy, izz) = link_inertia(link)
    inertial = ET.SubElement(element, "inertial")
    _origin(inertial, (link.length / 2.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=fmt(mass))
    ET.SubElement(inertial, "inertia", ixx=fmt(ixx), ixy="0", ixz="0", iyy=fmt(iyy), iyz="0", izz=fmt(izz))
    for kind in ("collision", "visual"):
        for xyz, rpy, primitive, attrs in _shapes(link):
            shape = ET.SubElement(element, kind)
            _origin(shape, xyz, rpy)
            ET.SubElement(ET.SubElement(shape, "geometry"), primitive, attrs)
            if kind == "visual":
                material = ET.SubElement(shape, "material", name=f"{name}_colour")
                ET.SubElement(material, "color", rgba=fmt(*link.color, 1.0))


def _add_joint(root: ET.Element, index: int, robot: Robot) -> None:
    link = robot.links[index]
    parent = robot.links[link.parent]
    hinge = link.joint_type is JointType.HINGE
    joint = ET.SubElement(root, "joint", name=f"joint{index}", type="continuous" if hinge else "fixed")
    rpy = matrix_to_rpy(quat_to_mat(quat_conj(link.joint_rot)))
    _origin(joint, (link.joint_pos * parent.length, 0.0, 0.0), rpy)
    ET.SubElement(joint, "parent", link=f"link{link.parent}")
    ET.SubElement(joint, "child", link=f"link{index}")
    if hinge:
        axis = np.asarray(link.joint_axis, dtype=float)
        ET.SubElement(joint, "axis", xyz=fmt(*(axis / np.linalg.norm(axis))))
        ET.SubElement(joint, "limit", effort=fmt(link.joint_torque), velocity="100")


def robot_to_urdf(robot: Robot, name: str = "robot") -> str:
    """The robot as a URDF document: links ``link{i}``, joints ``joint{i}`` (i = link index)."""
    check_simulable(robot)
    root = ET.Element("robot", name=name)
    for i, link in enumerate(robot.links):
        _add_link(root, f"link{i}", link)
    for i in range(1, len(robot.links)):
        _add_joint(root, i, robot)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
