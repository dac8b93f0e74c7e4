"""The rest-settle model's MJCF text written straight from a robot, without an ElementTree.

``RestSim.model_xml`` builds its lean model (robot, terrain, no scenery) as an ElementTree through
``glso.design.mjcf.add_robot`` and ``glso.sim.model.add_terrain`` and serialises it; for the ~6 models
per accepted design of a collection that costs about as much CPU as MuJoCo's own compile.
``LeanModelText`` writes the same characters directly: the robot-independent sections (compiler,
option, asset, the terrain geoms) are serialised once per link friction value from the ElementTree
path itself, and each link's body, inertial, collider and motor text is cached per link kind (the
grammar has a handful), so a model is a join of cached strings and its link indices.

It covers what grammar designs are (every link of one friction, so no explicit contact pairs) with
uniform motor gains; ``text`` returns None for anything else (non-uniform friction, inertia-scaled
gains) and the caller uses the ElementTree path. ``tests/data/test_model_text.py`` checks the text
against that path character for character.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable

from glso.design.mjcf import (
    _SPIN_ROLL,
    PLACEMENT_QUAT,
    FrictionPlan,
    MjcfDocument,
    MotorModel,
    RobotParts,
    check_simulable,
    fmt,
    link_inertia,
    quat_conj,
    root_origin_for_com,
)
from glso.design.robot import Link, Robot
from glso.grammar.graph import ControlMode, JointType, Shape

__all__ = ["LeanModelText"]

#: Where the robot goes in the serialised frame (not an MJCF element; never written).
_MARKER = "glso-robot"
_ROOT_QUAT = fmt(*PLACEMENT_QUAT)
#: Cache keys: the exact bits of a link's floats (joint_pos, rot 4, axis 3, length, radius, density,
#: collider friction, colour 3, parent length) and of a motor's (kp, kd, torque).
_BODY_FLOATS = struct.Struct("<16d")
_MOTOR_FLOATS = struct.Struct("<3d")
_FRICTION = struct.Struct("<d")
#: Bound on each fragment cache (a grammar has a handful of link kinds; this only guards memory).
_CACHE_LIMIT = 10_000


class LeanModelText:
    """MJCF text of ``RestSim``'s model for one configuration (``frame`` builds the fixed sections).

    ``frame(parts)`` must return the document ``RestSim.model_xml`` builds around a robot whose
    ``RobotParts`` are ``parts``, with the robot left out (the terrain geoms already in
    ``worldbody``), and ``serialise`` the text that path writes of a document.
    """

    def __init__(
        self,
        motor: MotorModel,
        frame: Callable[[RobotParts], MjcfDocument],
        serialise: Callable[[MjcfDocument], str],
    ) -> None:
        self.motor = motor
        self._frame = frame
        self._serialise = serialise  # the ElementTree path's serialiser (``contacts._compact_xml``)
        self._frames: dict[bytes, tuple[str, str]] = {}  # by the friction's bits
        self._bodies: dict[tuple, tuple[str, str]] = {}
        self._motors: dict[tuple, str] = {}

    def text(self, robot: Robot) -> tuple[str, tuple[str, ...]] | None:
        """(MJCF text, link geom names) as ``RestSim.model_xml`` writes them, or None when this
        writer does not cover the robot (then the ElementTree path must be used)."""
        if self.motor.inertia_scaled:
            return None
        links = robot.links
        check_simulable(robot)  # the same refusal, before anything is written
        friction = links[0].friction
        for link in links:
            if link.friction != friction:
                return None  # explicit contact pairs: left to the ElementTree path
        head_tail = self._frames.get(_FRICTION.pack(friction))
        if head_tail is None:
            head_tail = self._frame_text(friction, len(links))
            if head_tail is None:
                return None
        head, tail = head_tail
        n = len(links)
        children: list[list[int]] = [[] for _ in range(n)]
        for i in range(1, n):
            children[links[i].parent].append(i)
        out = [head]
        ff = friction * friction
        root = links[0]
        pos = root_origin_for_com(robot, (0.0, 0.0, 0.0), PLACEMENT_QUAT)
        out.append(f'<body name="link0" pos="{fmt(*pos)}" quat="{_ROOT_QUAT}"><freejoint name="root" />')
        out.append(self._body(root, 0.0, ff)[1].replace("@", "0"))
        # Depth-first over the tree, children in link order (ElementTree appends them in link order).
        stack: list[tuple[int, int]] = [(0, 0)]  # (link, next child position)
        while stack:
            i, k = stack[-1]
            kids = children[i]
            if k < len(kids):
                stack[-1] = (i, k + 1)
                j = kids[k]
                link = links[j]
                head_j, inner = self._body(link, links[link.parent].length, ff)
                name = str(j)
                out.append(head_j.replace("@", name))
                out.append(inner.replace("@", name))
                stack.append((j, 0))
                continue
            stack.pop()
            if i == 0:
                out.append(f'<site name="base_com" pos="{fmt(root.length / 2.0, 0, 0)}" />')
            out.append("</body>")
        out.append(tail)
        excludes = [
            f'<exclude body1="link{link.parent}" body2="link{i}" />'
            for i, link in enumerate(links)
            if link.joint_type is JointType.HINGE
        ]
        if excludes:
            out.append("<contact>")
            out.extend(excludes)
            out.append("</contact>")
            out.append("<actuator>")
            for i, link in enumerate(links):
                if link.joint_type is JointType.HINGE:
                    out.append(self._motor(link).replace("@", str(i)))
            out.append("</actuator>")
        out.append("</mujoco>")
        return "".join(out), tuple(f"link{i}_geom" for i in range(n))

    # -- cached pieces ---------------------------------------------------------------------------

    def _frame_text(self, friction: float, n_links: int) -> tuple[str, str] | None:
        """(text before the root body, text from after it to ``</worldbody>``) for one friction: the
        frame document serialised with a marker element where the robot's root body goes."""
        parts = RobotParts(
            prefix="",
            bodies=tuple(f"link{i}" for i in range(n_links)),
            geoms=tuple(f"link{i}_geom" for i in range(n_links)),
            hinges=(),
            actuators=(),
            free_joint="root",
            com_site="base_com",
            friction=FrictionPlan((friction,)),
        )
        doc = self._frame(parts)
        doc.section("worldbody").insert(0, ET.Element(_MARKER))
        text = self._serialise(doc)
        end = "</worldbody></mujoco>"
        if text.count(f"<{_MARKER} />") != 1 or not text.endswith(end):
            return None  # the frame has contact, actuator or sensor elements of its own: not covered
        head, tail = text.split(f"<{_MARKER} />")
        entry = (head, tail[: -len("</mujoco>")])
        if len(self._frames) < _CACHE_LIMIT:
            self._frames[_FRICTION.pack(friction)] = entry
        return entry

    def _body(self, link: Link, parent_length: float, ff: float) -> tuple[str, str]:
        """(body start tag with its joint, inertial and collider) of a non-root link, ``@`` standing for
        its index; the root's entry is only used for its inertial and collider."""
        # The floats' bits, not their values: 0.0 == -0.0, but their texts differ.
        key = (
            link.joint_type,
            link.shape,
            _BODY_FLOATS.pack(
                link.joint_pos,
                *link.joint_rot,
                *link.joint_axis,
                link.length,
                link.radius,
                link.density,
                ff,
                *link.color,
                parent_length,
            ),
        )
        found = self._bodies.get(key)
        if found is not None:
            return found
        pos = fmt(link.joint_pos * parent_length, 0.0, 0.0)
        start = f'<body name="link@" pos="{pos}" quat="{fmt(*quat_conj(link.joint_rot))}">'
        if link.joint_type is JointType.HINGE:
            start += f'<joint name="hinge@" type="hinge" axis="{fmt(*link.joint_axis)}" />'
        mass, inertia = link_inertia(link)
        shape = "cylinder" if link.shape is Shape.CYLINDER else "capsule"
        inner = (
            f'<inertial pos="{fmt(link.length / 2.0, 0.0, 0.0)}" mass="{fmt(mass)}" '
            f'diaginertia="{fmt(*inertia)}" />'
            f'<geom name="link@_geom" type="{shape}" fromto="{fmt(0.0, 0.0, 0.0, link.length, 0.0, 0.0)}" '
            f'size="{fmt(link.radius)}" friction="{fmt(ff, *_SPIN_ROLL)}" condim="3" '
            f'rgba="{fmt(*link.color, 1.0)}" />'
        )
        found = (start, inner)
        if len(self._bodies) < _CACHE_LIMIT:
            self._bodies[key] = found
        return found

    def _motor(self, link: Link) -> str:
        """The hinge's actuator element, ``@`` standing for its link index."""
        key = (link.joint_control_mode, _MOTOR_FLOATS.pack(link.joint_kp, link.joint_kd, link.joint_torque))
        found = self._motors.get(key)
        if found is not None:
            return found
        motor = self.motor
        limit = motor.force_limit(link)
        common = (
            'name="motor@" joint="hinge@" ctrllimited="false" forcelimited="true" '
            f'forcerange="{fmt(-limit, limit)}"'
        )
        if link.joint_control_mode is ControlMode.VELOCITY:
            gain, damping = motor.velocity_gains(link, None)
            found = (
                f'<general {common} gaintype="fixed" gainprm="{fmt(gain)}" biastype="affine" '
                f'biasprm="{fmt(0.0, 0.0, -damping)}" />'
            )
        else:
            kp, kv = motor.position_gains(link, None)
            found = f'<position {common} kp="{fmt(kp)}" kv="{fmt(kv)}" />'
        if len(self._motors) < _CACHE_LIMIT:
            self._motors[key] = found
        return found
