"""Design graphs: labelled multigraphs of link nodes and joint edges.

The attribute sets, their defaults and their meaning follow RoboGrammar (see the project's grammar
documentation, ``docs/grammar-format.md``). A graph is an ordered list of nodes and an ordered list of edges;
the order is part of the semantics because rule matching, robot building and DOF order all depend on
it. Nodes and edges are immutable values so graphs can share them after a rewrite.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any, NamedTuple

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z)


class Shape(Enum):
    """Collision shape of a link. ``NONE`` marks a nonterminal node."""

    NONE = "none"
    CAPSULE = "capsule"
    CYLINDER = "cylinder"


class JointType(Enum):
    """Joint joining a child link to its parent. ``NONE`` marks a nonterminal edge."""

    NONE = "none"
    FREE = "free"
    HINGE = "hinge"
    FIXED = "fixed"


class ControlMode(Enum):
    """How a hinge's motor interprets its input: a position target or a velocity target."""

    POSITION = "position"
    VELOCITY = "velocity"


IDENTITY_QUAT: Quat = (1.0, 0.0, 0.0, 0.0)


def axis_angle_to_quat(ax: float, ay: float, az: float, degrees: float) -> Quat:
    """Quaternion (w, x, y, z) of a rotation by ``degrees`` about the axis, as RoboGrammar builds it.

    Like the original (Eigen's AngleAxis) the axis is *not* normalised.
    """
    half = math.radians(degrees) / 2.0
    s = math.sin(half)
    return (math.cos(half), ax * s, ay * s, az * s)


@dataclass(frozen=True, slots=True)
class NodeAttrs:
    """Attributes of a node (a link, or a nonterminal placeholder while ``shape`` is NONE)."""

    label: str = ""
    shape: Shape = Shape.NONE
    length: float = 1.0
    radius: float = 0.05
    density: float = 1.0  # mass per unit length, kg/m
    friction: float = 0.9
    base: bool = False
    color: Vec3 = (0.45, 0.5, 0.55)
    require_label: str = ""

    def replace(self, **changes: object) -> NodeAttrs:
        """A copy with ``changes`` (field name -> value), as ``dataclasses.replace`` makes it."""
        return _replaced(self, changes)


@dataclass(frozen=True, slots=True)
class EdgeAttrs:
    """Attributes of an edge (a joint, or a nonterminal placeholder while ``type`` is NONE)."""

    id: str = ""
    label: str = ""
    type: JointType = JointType.NONE
    offset: float = 1.0  # joint position along the parent link, 0 = start, 1 = end
    joint_rot: Quat = IDENTITY_QUAT  # rotation parent -> child frame, as RoboGrammar's joint_rot
    joint_axis: Vec3 = (0.0, 0.0, 1.0)  # hinge axis in the child frame
    kp: float = 0.01
    kd: float = 0.5
    torque: float = 1.0
    limits: tuple[float, float] = (0.0, 0.0)  # radians; parsed, unused (as in the original)
    control_mode: ControlMode = ControlMode.POSITION
    scale: float = 1.0  # parsed, unused (as in the original)
    mirror: bool = False
    color: Vec3 = (1.0, 0.5, 0.3)
    require_label: str = ""

    def replace(self, **changes: object) -> EdgeAttrs:
        """A copy with ``changes`` (field name -> value), as ``dataclasses.replace`` makes it."""
        return _replaced(self, changes)


#: Attributes that must be positive, and those that must not be negative (nodes and edges).
POSITIVE_ATTRS: tuple[str, ...] = ("length", "radius", "density")
NONNEGATIVE_ATTRS: tuple[str, ...] = ("friction", "kp", "kd", "torque")

#: Largest physically sensible value of each sized attribute, with its unit (docs/designs.md): a link
#: at most 10 m long and 1 m in radius, at most 1000 kg per metre (a solid steel bar 0.2 m in radius
#: is about 990 kg/m), friction at most 10; motor gains and torque at most 1000. RoboGrammar's
#: grammars use 0.1-0.15 m, 0.025-0.045 m, 3 kg/m, 0.9, 0.01, 0.5 and 1.
ATTR_MAX: dict[str, tuple[float, str]] = {
    "length": (10.0, " m"),
    "radius": (1.0, " m"),
    "density": (1000.0, " kg/m"),
    "friction": (10.0, ""),
    "kp": (1000.0, ""),
    "kd": (1000.0, ""),
    "torque": (1000.0, " N m"),
}


def attr_value_error(key: str, value: Any) -> str | None:
    """What is wrong with the value of node or edge attribute ``key``, or None if it is in range.

    The one set of ranges that grammar files and design files are checked against: sizes and
    densities positive; friction, gains and torque not negative; each of those at most ``ATTR_MAX``;
    ``offset`` and colour components in 0..1; rotations (quaternions) and axes not zero; joint limits
    (lower, upper) not reversed. Keys without a range (labels, ``scale``, enums) are never wrong here.
    """
    if key in ATTR_MAX:
        top, unit = ATTR_MAX[key]
        if key in POSITIVE_ATTRS and not value > 0.0:
            return f"must be positive, got {value}"
        if key in NONNEGATIVE_ATTRS and value < 0.0:
            return f"must not be negative, got {value}"
        if value > top:
            return f"out of range: at most {top:g}{unit}, got {value:g}{unit}"
    elif key == "offset":
        if not 0.0 <= value <= 1.0:
            return f"must be in 0..1 (0 = start, 1 = end of the parent link), got {value}"
    elif key == "color":
        if not all(0.0 <= c <= 1.0 for c in value):
            return f"components must be in 0..1, got {list(value)}"
    elif key == "joint_rot":
        if math.fsum(q * q for q in value) < 1e-12:
            return "must be a non-zero quaternion"
    elif key == "joint_axis":
        if math.fsum(a * a for a in value) < 1e-12:
            return "must be a non-zero axis"
    elif key == "limits":
        lo, hi = value
        if lo > hi:
            return f"the lower limit must not be above the upper, got {list(value)}"
    return None


DEFAULT_NODE_ATTRS = NodeAttrs()
DEFAULT_EDGE_ATTRS = EdgeAttrs()
NODE_ATTR_NAMES: tuple[str, ...] = tuple(f.name for f in fields(NodeAttrs))
EDGE_ATTR_NAMES: tuple[str, ...] = tuple(f.name for f in fields(EdgeAttrs))
#: Each attribute class's field names, a getter of all their values at once, each field's place, and
#: the setters of its slots in field order (for ``_replaced``).
_FIELDS = {
    cls: (
        names,
        operator.attrgetter(*names),
        {name: i for i, name in enumerate(names)},
        tuple(cls.__dict__[name].__set__ for name in names),
    )
    for cls, names in ((NodeAttrs, NODE_ATTR_NAMES), (EdgeAttrs, EDGE_ATTR_NAMES))
}
_new_object = object.__new__


def _replaced(attrs: Any, changes: dict[str, object]) -> Any:
    """``dataclasses.replace(attrs, **changes)`` for the attribute classes, with the field values read
    in one call and the copy's slots set directly (a grammar reader makes many; ``dataclasses.replace``
    visits each field in Python and the frozen ``__init__`` sets each through ``object.__setattr__``).
    The classes have no ``__post_init__``: their ``__init__`` only sets the fields."""
    cls = type(attrs)
    names, values, place, setters = _FIELDS[cls]
    new = list(values(attrs))
    for key, value in changes.items():
        i = place.get(key)
        if i is None:  # no field: the error ``dataclasses.replace`` raises
            return cls(**{**dict(zip(names, new, strict=True)), **changes})
        new[i] = value
    copy = _new_object(cls)
    for setter, value in zip(setters, new, strict=True):
        setter(copy, value)
    return copy


class Node(NamedTuple):
    name: str
    attrs: NodeAttrs


class Edge(NamedTuple):
    """A directed edge: ``tail`` is the parent node index, ``head`` the child node index."""

    tail: int
    head: int
    attrs: EdgeAttrs


@dataclass(slots=True)
class Graph:
    """An ordered multigraph. ``name`` is the rule name for rule graphs, free-form otherwise."""

    nodes: list[Node] = field(default_factory=list)
    edges: list[Edge] = field(default_factory=list)
    name: str = ""

    def is_terminal(self) -> bool:
        """True when no node has shape NONE and no edge has joint type NONE (labels do not count)."""
        return not any(n.attrs.shape is Shape.NONE for n in self.nodes) and not any(
            e.attrs.type is JointType.NONE for e in self.edges
        )

    def node_index(self, name: str) -> int:
        for i, node in enumerate(self.nodes):
            if node.name == name:
                return i
        raise KeyError(name)

    def copy(self) -> Graph:
        return Graph(list(self.nodes), list(self.edges), self.name)


def start_graph() -> Graph:
    """The derivation start graph: one nonterminal node ``robot`` labelled ``robot``."""
    return Graph([Node("robot", NodeAttrs(label="robot"))], [], "")
