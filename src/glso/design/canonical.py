"""Canonical design hash: identical for any two graphs that build the same robot.

The hash is computed on the built (mass-normalised) link tree, bottom-up: a link's signature combines
its own physical attributes, the joint attaching it to its parent, and the *sorted* signatures of its
children. It therefore ignores node names, node and edge order in the graph, and sibling order in the
tree. Floats are rounded to 9 significant digits so round-off in mass normalisation does not matter.
Colours are excluded (rendering only); labels are included so partial designs stay distinct.
"""

from __future__ import annotations

import hashlib

from glso.design.robot import Link, Robot, build_robot
from glso.grammar.graph import Graph


def _f(x: float) -> str:
    return f"{x + 0.0:.9g}"


def _link_signature(link: Link, is_root: bool) -> str:
    body = (
        f"{link.shape.value}|{_f(link.length)}|{_f(link.radius)}|{_f(link.density)}|"
        f"{_f(link.friction)}|{link.label}"
    )
    if is_root:
        return body
    joint = "|".join(
        [
            link.joint_type.value,
            _f(link.joint_pos),
            ",".join(_f(v) for v in link.joint_rot),
            ",".join(_f(v) for v in link.joint_axis),
            _f(link.joint_kp),
            _f(link.joint_kd),
            _f(link.joint_torque),
            link.joint_control_mode.value,
            link.joint_label,
        ]
    )
    return f"{body}#{joint}"


def robot_hash(robot: Robot) -> str:
    """Hex SHA-256 prefix (16 digits) of the canonical form of a robot's link tree."""
    n = len(robot.links)
    children: list[list[str]] = [[] for _ in range(n)]
    signature = ""
    # Links are in BFS order, so every child comes after its parent: sweep backwards.
    for i in range(n - 1, -1, -1):
        link = robot.links[i]
        inner = ";".join(sorted(children[i]))
        signature = hashlib.sha256(f"{_link_signature(link, i == 0)}({inner})".encode()).hexdigest()
        if link.parent >= 0:
            children[link.parent].append(signature)
    return signature[:16]


def design_hash(graph: Graph) -> str:
    """Canonical hash of the robot a design graph builds (see module docstring)."""
    return robot_hash(build_robot(graph))
