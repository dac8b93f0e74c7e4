"""Robots: the tree of links that a design graph instantiates (RoboGrammar's ``buildRobot``).

A robot is a list of links in breadth-first order from the root. Link ``i`` hangs from link
``links[i].parent`` (``-1`` for the root) by a joint described in the parent's link frame. A link lies
along its local +x axis, from its joint pivot (x = 0) to x = length; see ``docs/designs.md``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from glso.errors import DesignError
from glso.grammar.graph import (
    IDENTITY_QUAT,
    ControlMode,
    Graph,
    JointType,
    Quat,
    Shape,
    Vec3,
)

#: Links whose radius is close to this count as body segments for mass normalisation.
BODY_RADIUS = 0.045
#: Guard against graphs whose breadth-first expansion explodes (cycles, huge parallel fan-outs).
MAX_LINKS = 4096


@dataclass(frozen=True, slots=True)
class Link:
    """One rigid link and the joint that attaches it to its parent."""

    parent: int
    joint_type: JointType
    joint_pos: float
    joint_rot: Quat
    joint_axis: Vec3
    shape: Shape
    length: float
    radius: float
    density: float
    friction: float
    joint_kp: float
    joint_kd: float
    joint_torque: float
    joint_control_mode: ControlMode
    color: Vec3
    joint_color: Vec3
    label: str
    joint_label: str
    node: int  # index of the graph node this link instantiates
    mirror: bool  # whether this link lies in a mirrored subtree

    @property
    def mass(self) -> float:
        return self.length * self.density


@dataclass(frozen=True, slots=True)
class Robot:
    """A built robot. ``links`` are in breadth-first order; DOFs are the hinge links in that order."""

    links: tuple[Link, ...]

    @property
    def dof_links(self) -> tuple[int, ...]:
        return tuple(i for i, link in enumerate(self.links) if link.joint_type is JointType.HINGE)

    @property
    def n_dofs(self) -> int:
        return sum(1 for link in self.links if link.joint_type is JointType.HINGE)

    @property
    def mass(self) -> float:
        return sum(link.mass for link in self.links if link.shape is not Shape.NONE)

    def children(self, index: int) -> list[int]:
        return [i for i, link in enumerate(self.links) if link.parent == index]

    def is_complete(self) -> bool:
        """True when every link has a shape and every non-root joint is fixed or a hinge."""
        return all(link.shape is not Shape.NONE for link in self.links) and all(
            link.joint_type in (JointType.HINGE, JointType.FIXED) for link in self.links[1:]
        )


def find_root(graph: Graph) -> int:
    """The root node: the first node with ``base``; else walk first incoming edges up from node 0."""
    if not graph.nodes:
        raise DesignError("the design graph has no nodes")
    for i, node in enumerate(graph.nodes):
        if node.attrs.base:
            return i
    first_in: dict[int, int] = {}
    for edge in graph.edges:
        first_in.setdefault(edge.head, edge.tail)
    root = 0
    for _ in range(len(graph.edges)):
        if root not in first_in:
            break
        root = first_in[root]
    return root


def link_count(graph: Graph, limit: int = MAX_LINKS) -> int:
    """How many links ``build_robot(graph)`` makes, without building them (a node reached through k
    paths of edges is instantiated k times). Counts at most ``limit + 1``, so a cycle stops."""
    root = find_root(graph)
    out_heads: list[list[int]] = [[] for _ in graph.nodes]
    for edge in graph.edges:
        out_heads[edge.tail].append(edge.head)
    count = 0
    stack = [root]
    while stack and count <= limit:
        count += 1
        stack.extend(out_heads[stack.pop()])
    return count


def _mirrored(rot: Quat, axis: Vec3) -> tuple[Quat, Vec3]:
    """Reflect a joint across its parent link's xy plane."""
    w, x, y, z = rot
    return (w, -x, -y, z), (axis[0], axis[1], -axis[2])


def build_robot(graph: Graph, normalize: bool = True) -> Robot:
    """Instantiate the link tree of a (possibly partial) design graph.

    Breadth-first from the root; each dequeued node emits one link, then every edge leaving it (in
    edge order) queues its head, so parallel edges instantiate a subtree several times. Mirror flags
    are inherited down the tree (parent XOR edge). With ``normalize`` the body segments share a total
    mass as in RoboGrammar's ``build_normalized_robot`` (see ``normalize_body_mass``).
    """
    root = find_root(graph)
    out_edges: list[list[int]] = [[] for _ in graph.nodes]
    for m, edge in enumerate(graph.edges):
        out_edges[edge.tail].append(m)

    links: list[Link] = []
    # (node index, parent link index, incoming edge index or -1, mirror flag)
    queue: deque[tuple[int, int, int, bool]] = deque([(root, -1, -1, False)])
    while queue:
        node_index, parent, edge_index, mirror = queue.popleft()
        if len(links) >= MAX_LINKS:
            raise DesignError(f"the design expands to more than {MAX_LINKS} links (a cycle?)")
        node = graph.nodes[node_index].attrs
        if edge_index < 0:
            joint = dict(
                joint_type=JointType.FREE,
                joint_pos=0.0,
                joint_rot=IDENTITY_QUAT,
                joint_axis=(0.0, 0.0, 0.0),
                joint_kp=0.0,
                joint_kd=0.0,
                joint_torque=1.0,
                joint_control_mode=ControlMode.POSITION,
                joint_color=(1.0, 0.5, 0.3),
                joint_label="",
            )
        else:
            e = graph.edges[edge_index].attrs
            rot, axis = e.joint_rot, e.joint_axis
            if mirror:
                rot, axis = _mirrored(rot, axis)
            joint = dict(
                joint_type=e.type,
                joint_pos=e.offset,
                joint_rot=rot,
                joint_axis=axis,
                joint_kp=e.kp,
                joint_kd=e.kd,
                joint_torque=e.torque,
                joint_control_mode=e.control_mode,
                joint_color=e.color,
                joint_label=e.label,
            )
        links.append(
            Link(
                parent=parent,
                shape=node.shape,
                length=node.length,
                radius=node.radius,
                density=node.density,
                friction=node.friction,
                color=node.color,
                label=node.label,
                node=node_index,
                mirror=mirror,
                **joint,  # type: ignore[arg-type]
            )
        )
        me = len(links) - 1
        for m in out_edges[node_index]:
            edge = graph.edges[m]
            queue.append((edge.head, me, m, mirror != edge.attrs.mirror))
    robot = Robot(tuple(links))
    return normalize_body_mass(robot) if normalize else robot


def normalize_body_mass(robot: Robot, body_radius: float = BODY_RADIUS) -> Robot:
    """Give the body segments (radius close to ``body_radius``) one shared total mass.

    The total is the mass (length x density) of the last body link, spread over the segments in
    proportion to their length: for the default grammar always 0.45 kg. Limb links are unchanged. A
    robot without body links is returned as is.
    """
    body = [
        i
        for i, link in enumerate(robot.links)
        if math.isclose(link.radius, body_radius, rel_tol=1e-5, abs_tol=1e-8)
    ]
    if not body:
        return robot
    total_length = sum(robot.links[i].length for i in body)
    if total_length <= 0.0:
        return robot
    target_mass = robot.links[body[-1]].mass
    density = target_mass / total_length
    links = list(robot.links)
    for i in body:
        links[i] = replace(links[i], density=density)
    return Robot(tuple(links))
