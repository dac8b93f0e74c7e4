"""The VAE encoding of a design: its link tree with one vocabulary label per link.

A robot (``glso.design.robot.build_robot``) is a list of links in breadth-first order. Its encoding is two
integer arrays of the same length:

* ``parents[i]``: the index of link ``i``'s parent (``-1`` for the root, always ``parents[i] < i``);
* ``labels[i] = link_type * n_joints + joint_type``: the link's physical attributes and the joint that
  attaches it to its parent, both as indices into a ``Vocabulary``. The root hangs from a FREE joint,
  which is written as joint type 0 (GLSO does the same) and ignored when decoding.

Vocabulary
----------
Derived from a grammar's terminal components:

* **link types**: the distinct physical attribute sets (shape, length, radius, density, friction) of the
  terminal nodes on the rules' right-hand sides, in order of first appearance (rule order, then node
  order). For the default grammar: body segment, limb mount = normal limb link (identical attributes),
  long limb link.
* **joint types**: the distinct joints as they appear in *built* robots, i.e. after mirroring. A joint
  component (a terminal right-hand edge) appears plain where the edge's child is unmirrored and reflected
  (``glso.design.robot`` negates x and y of ``joint_rot`` and z of ``joint_axis``) where it is mirrored.
  Which of the two can happen is found by ``reachable_joints``, an abstract interpretation of the grammar
  that runs every rule on a finite summary of all derivable graphs (node kinds = label x mirror parity,
  edge kinds = endpoint kinds x edge attributes) until nothing new appears. Order: joint components in
  order of first appearance (rule order), first every plain variant, then the mirrored variants that
  differ from all earlier joints (a mirrored swing joint is a swing joint; a mirrored left roll is a
  right roll).
  For the default grammar this gives the 14 joints of GLSO's table (10 plain, 4 mirrored-only).

For the default grammar (and any grammar whose derived sets equal GLSO's), ``vocabulary_for_grammar``
numbers links and joints exactly as GLSO does (``PAPER_NUMBERING``, stored as ``"glso"``): links 0 long
limb, 1 body, 2 normal limb/mount; joints 0..13 as GLSO's ``get_link_edge_type``. So the root is always
label 1 x 14 + 0 = 14. ``GRAMMAR_NUMBERING`` (``"grammar"``) keeps the derivation order above.

Matching a built link to a link type compares shape, length, radius and friction; density only breaks
ties, because mass normalisation rewrites the body segments' density (``normalize_body_mass``).
Matching a joint compares type, offset, rotation, axis, gains, torque and control mode. Floats are
compared rounded to 9 significant digits, like the canonical hash.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from glso.design.robot import Link, Robot
from glso.errors import DesignError
from glso.grammar.grammar import Grammar
from glso.grammar.graph import (
    ControlMode,
    Edge,
    EdgeAttrs,
    Graph,
    JointType,
    Node,
    NodeAttrs,
    Shape,
    axis_angle_to_quat,
)

#: Joint type written for the root link (its joint is FREE), as GLSO does.
ROOT_JOINT_TYPE = 0


def _r(x: float) -> float:
    """Round to 9 significant digits (and turn -0.0 into 0.0) for attribute comparison."""
    x = float(x) + 0.0
    return float(f"{x:.9g}") + 0.0


def _link_key(shape: Shape, length: float, radius: float, friction: float) -> tuple:
    return (shape.value, _r(length), _r(radius), _r(friction))


def _joint_key_parts(
    type_: JointType,
    offset: float,
    rot: Sequence[float],
    axis: Sequence[float],
    kp: float,
    kd: float,
    torque: float,
    mode: ControlMode,
) -> tuple:
    return (
        type_.value,
        _r(offset),
        tuple(_r(v) for v in rot),
        tuple(_r(v) for v in axis),
        _r(kp),
        _r(kd),
        _r(torque),
        mode.value,
    )


def joint_key(attrs: EdgeAttrs) -> tuple:
    """The physical identity of a joint as built (edge attributes; ``mirror`` must already be applied)."""
    return _joint_key_parts(
        attrs.type,
        attrs.offset,
        attrs.joint_rot,
        attrs.joint_axis,
        attrs.kp,
        attrs.kd,
        attrs.torque,
        attrs.control_mode,
    )


def link_joint_key(link: Link) -> tuple:
    return _joint_key_parts(
        link.joint_type,
        link.joint_pos,
        link.joint_rot,
        link.joint_axis,
        link.joint_kp,
        link.joint_kd,
        link.joint_torque,
        link.joint_control_mode,
    )


def mirrored_edge(attrs: EdgeAttrs) -> EdgeAttrs:
    """The joint as a mirrored child sees it: x, y of the rotation and z of the axis negated."""
    w, x, y, z = attrs.joint_rot
    ax, ay, az = attrs.joint_axis
    return attrs.replace(joint_rot=(w, -x + 0.0, -y + 0.0, z), joint_axis=(ax, ay, -az + 0.0))


def _terminal_link(attrs: NodeAttrs) -> NodeAttrs:
    return attrs.replace(require_label="", base=False)


def _terminal_joint(attrs: EdgeAttrs) -> EdgeAttrs:
    """A joint as a decoded design stores it: explicit (already mirrored), ``mirror = false``, no id."""
    return attrs.replace(mirror=False, id="", require_label="", label="")


# ----------------------------------------------------------------------------------------------
# Reachability of mirrored joints: abstract interpretation of the grammar


@dataclass(frozen=True, slots=True)
class ReachableJoints:
    """Joint components with the mirror parities their child link can have in derivable designs.

    ``exact`` is False when the analysis met a rule it cannot follow (one that changes the mirror
    parity of an existing node); every component then counts as possibly mirrored and plain.
    """

    joints: tuple[tuple[EdgeAttrs, frozenset[bool]], ...]  # (R-side attributes, parities), grammar order
    exact: bool


def _rule_edge_components(grammar: Grammar) -> list[EdgeAttrs]:
    """Terminal R-side edges that are not common (carried) edges, in rule order, first of each."""
    seen: dict[EdgeAttrs, None] = {}
    for rule in grammar.rules:
        common_rhs = {rhs for _, rhs in rule.common_edges}
        for m, edge in enumerate(rule.rhs.edges):
            if m not in common_rhs and edge.attrs.type in (JointType.HINGE, JointType.FIXED):
                seen.setdefault(edge.attrs, None)
    return list(seen)


def reachable_joints(grammar: Grammar, max_rounds: int = 1000) -> ReachableJoints:
    """Which terminal joints can appear with a mirrored or an unmirrored child (see module docstring).

    The summary holds node kinds ``(label, parity)`` and edge kinds ``(tail kind, head kind, attrs)``.
    A rule fires on every assignment of kinds to its L nodes (honouring ``require_label``) for which
    each L edge has a matching edge kind (honouring ``require_label`` on edges); its R side then adds
    kinds: parities follow R edges (child = parent XOR mirror; a carried common edge keeps the matched
    edge's attributes), R nodes without an incoming R edge keep their matched parity (new ones take the
    first L node's). The summary only grows, over finite sets, so this terminates. It over-approximates
    (kinds are combined independently), which can only add joints, never miss one.
    """
    start = (grammar.start_label, False)
    node_kinds: set[tuple[str, bool]] = {start}
    edge_kinds: set[tuple[tuple[str, bool], tuple[str, bool], EdgeAttrs]] = set()
    exact = True
    for _ in range(max_rounds):
        new_nodes: set[tuple[str, bool]] = set()
        new_edges: set[tuple[tuple[str, bool], tuple[str, bool], EdgeAttrs]] = set()
        nodes_sorted = sorted(node_kinds)
        for rule in grammar.rules:
            lhs, rhs = rule.lhs, rule.rhs
            candidates = []
            for node in lhs.nodes:
                want = node.attrs.require_label
                candidates.append([k for k in nodes_sorted if not want or k[0] == want])
            for assignment in itertools.product(*candidates):
                # every L edge needs at least one edge kind between the assigned kinds
                matched_edges: list[list[EdgeAttrs]] = []
                for edge in lhs.edges:
                    want = edge.attrs.require_label
                    tail_k, head_k = assignment[edge.tail], assignment[edge.head]
                    options = [
                        attrs
                        for (t, h, attrs) in edge_kinds
                        if t == tail_k and h == head_k and (not want or attrs.label == want)
                    ]
                    matched_edges.append(sorted(options, key=repr))
                if any(not options for options in matched_edges):
                    continue
                carried = {rhs_m: lhs_m for lhs_m, rhs_m in rule.common_edges}
                carried_lists = [
                    matched_edges[carried[m]] if m in carried else [None] for m in range(len(rhs.edges))
                ]
                for carried_choice in itertools.product(*carried_lists):
                    ok = _fire(rule, assignment, carried_choice, new_nodes, new_edges)
                    exact = exact and ok
        new_nodes -= node_kinds
        new_edges -= edge_kinds
        if not new_nodes and not new_edges:
            break
        node_kinds |= new_nodes
        edge_kinds |= new_edges
    parities: dict[EdgeAttrs, set[bool]] = {}
    for _, (_, head_parity), attrs in edge_kinds:
        if attrs.type in (JointType.HINGE, JointType.FIXED):
            parities.setdefault(attrs, set()).add(head_parity)
    out = []
    for attrs in _rule_edge_components(grammar):
        found = parities.get(attrs, set())
        if not exact:
            found = {False, True}
        if found:
            out.append((attrs, frozenset(found)))
    return ReachableJoints(tuple(out), exact)


def _fire(
    rule: Any,
    assignment: tuple[tuple[str, bool], ...],
    carried_choice: tuple[EdgeAttrs | None, ...],
    new_nodes: set,
    new_edges: set,
) -> bool:
    """Add the R-side kinds of one abstract rule application. False if a node's parity would change."""
    rhs = rule.rhs
    common = {rhs_i: lhs_i for lhs_i, rhs_i in rule.common_nodes}
    edge_attrs = [
        carried_choice[m] if carried_choice[m] is not None else edge.attrs for m, edge in enumerate(rhs.edges)
    ]
    incoming: list[list[int]] = [[] for _ in rhs.nodes]
    for m, edge in enumerate(rhs.edges):
        incoming[edge.head].append(m)
    default_parity = assignment[0][1] if assignment else False
    labels: list[str] = []
    for i, node in enumerate(rhs.nodes):
        if i in common:
            matched_label = assignment[common[i]][0]
            labels.append(node.attrs.label if node.attrs.require_label else matched_label)
        else:
            labels.append(node.attrs.label)
    # parities, propagated along R edges from nodes without an incoming R edge
    parity: list[set[bool] | None] = [None] * len(rhs.nodes)
    for i in range(len(rhs.nodes)):
        if not incoming[i]:
            parity[i] = {assignment[common[i]][1]} if i in common else {default_parity}
    exact = True
    for _ in range(len(rhs.nodes) + 1):
        changed = False
        for i in range(len(rhs.nodes)):
            if not incoming[i]:
                continue
            values: set[bool] = set()
            for m in incoming[i]:
                tail = parity[rhs.edges[m].tail]
                if tail is not None:
                    values |= {p != edge_attrs[m].mirror for p in tail}
            if values and values != parity[i]:
                parity[i] = values
                changed = True
        if not changed:
            break
    for i in range(len(rhs.nodes)):
        if parity[i] is None:  # an R cycle without entry: treat as unknown
            parity[i] = {False, True}
            exact = False
        if i in common and parity[i] != {assignment[common[i]][1]}:
            exact = False
        for p in parity[i]:
            new_nodes.add((labels[i], p))
    for m, edge in enumerate(rhs.edges):
        for pt in parity[edge.tail]:  # type: ignore[union-attr]
            ph = pt != edge_attrs[m].mirror
            new_edges.add(((labels[edge.tail], pt), (labels[edge.head], ph), edge_attrs[m]))
    return exact


# ----------------------------------------------------------------------------------------------
# GLSO's numbering (``get_link_edge_type`` in GLSO's ``collect_data.py``)

#: The numbering of GLSO's table. The value is the paper's name; model files and datasets record it,
#: so it stays.
PAPER_NUMBERING = "glso"
#: The numbering in derivation order (any grammar).
GRAMMAR_NUMBERING = "grammar"

#: GLSO link types: (length, radius), all capsules.
GLSO_LINKS: tuple[tuple[float, float], ...] = ((0.15, 0.025), (0.15, 0.045), (0.10, 0.025))
#: GLSO joint types: (kind, offset, axis, rotation as (axis x, y, z, degrees) or None).
GLSO_JOINTS: tuple[tuple[JointType, float, tuple[float, float, float], tuple | None], ...] = (
    (JointType.FIXED, 0.5, (0, 0, 1), (0, 1, 0, 90)),
    (JointType.FIXED, 0.5, (0, 0, -1), (0, 1, 0, -90)),
    (JointType.HINGE, 1.0, (0, 0, 1), None),
    (JointType.HINGE, 1.0, (0, 1, 0), None),
    (JointType.HINGE, 1.0, (1, 0, 0), None),
    (JointType.HINGE, 1.0, (0, 0, -1), (0, 0, 1, -60)),
    (JointType.HINGE, 1.0, (0, 0, -1), (0, 0, 1, 60)),
    (JointType.HINGE, 1.0, (0, 0, -1), (0, 0, 1, 120)),
    (JointType.HINGE, 1.0, (1, 0, 0), (0, 1, 0, 90)),
    (JointType.HINGE, 1.0, (1, 0, 0), (0, 1, 0, -90)),
    (JointType.FIXED, 1.0, (0, 0, 1), None),
    (JointType.HINGE, 1.0, (0, 0, 1), (0, 0, 1, -60)),
    (JointType.HINGE, 1.0, (0, 0, 1), (0, 0, 1, 60)),
    (JointType.HINGE, 1.0, (0, 0, 1), (0, 0, 1, 120)),
)


def _paper_joint_key(entry: tuple) -> tuple:
    kind, offset, axis, rotation = entry
    quat = (1.0, 0.0, 0.0, 0.0) if rotation is None else axis_angle_to_quat(*rotation)
    defaults = EdgeAttrs()
    return _joint_key_parts(
        kind, offset, quat, axis, defaults.kp, defaults.kd, defaults.torque, ControlMode.POSITION
    )


# ----------------------------------------------------------------------------------------------
# The vocabulary


@dataclass(frozen=True)
class Vocabulary:
    """Link types x joint types. ``label = link_type * n_joints + joint_type``.

    ``links[k]`` are the node attributes a decoded link of type k gets; ``joints[j]`` the edge attributes
    (explicit, already mirrored, ``mirror = false``) of joint type j. ``link_names`` / ``joint_names``
    say where each came from in the grammar (``rule/node``, ``rule`` or ``rule (mirrored)``; several
    producers of the same attributes are joined with ``|``).
    """

    links: tuple[NodeAttrs, ...]
    joints: tuple[EdgeAttrs, ...]
    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    numbering: str = GRAMMAR_NUMBERING  # or PAPER_NUMBERING (GLSO's table)

    def __post_init__(self) -> None:
        if not self.links or not self.joints:
            raise DesignError("a vocabulary needs at least one link type and one joint type")
        link_index: dict[tuple, list[int]] = {}
        for k, attrs in enumerate(self.links):
            link_index.setdefault(
                _link_key(attrs.shape, attrs.length, attrs.radius, attrs.friction), []
            ).append(k)
        joint_index: dict[tuple, int] = {}
        for j, attrs in enumerate(self.joints):
            key = joint_key(attrs)
            if key in joint_index:
                raise DesignError(f"joint types {joint_index[key]} and {j} are the same joint")
            joint_index[key] = j
        object.__setattr__(self, "_link_index", link_index)
        object.__setattr__(self, "_joint_index", joint_index)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def size(self) -> int:
        return self.n_links * self.n_joints

    def __len__(self) -> int:
        return self.size

    def label(self, link_type: int, joint_type: int) -> int:
        if not (0 <= link_type < self.n_links and 0 <= joint_type < self.n_joints):
            raise DesignError(f"link type {link_type} / joint type {joint_type} out of range")
        return link_type * self.n_joints + joint_type

    def split(self, label: int) -> tuple[int, int]:
        """(link type, joint type) of a label."""
        label = int(label)
        if not 0 <= label < self.size:
            raise DesignError(f"label {label} is out of range (vocabulary size {self.size})")
        return divmod(label, self.n_joints)

    def link_type(self, link: Link) -> int:
        """Index of a built link's physical attributes (density only breaks ties, see module docstring)."""
        candidates = self._link_index.get(_link_key(link.shape, link.length, link.radius, link.friction))  # type: ignore[attr-defined]
        if not candidates:
            raise DesignError(
                f"link ({link.shape.value}, length {link.length}, radius {link.radius}) "
                "is not in the vocabulary"
            )
        if len(candidates) == 1:
            return candidates[0]
        for k in candidates:
            if math.isclose(self.links[k].density, link.density, rel_tol=1e-9):
                return k
        raise DesignError(f"link density {link.density} matches none of link types {candidates}")

    def joint_type(self, link: Link) -> int:
        """Index of the joint attaching a built (non-root) link to its parent."""
        j = self._joint_index.get(link_joint_key(link))  # type: ignore[attr-defined]
        if j is None:
            raise DesignError(
                f"joint ({link.joint_type.value}, offset {link.joint_pos}, rotation {link.joint_rot}, "
                f"axis {link.joint_axis}) is not in the vocabulary"
            )
        return j

    def encode_link(self, link: Link, is_root: bool = False) -> int:
        """The label of one built link (the root's joint is written as joint type 0)."""
        joint = ROOT_JOINT_TYPE if is_root else self.joint_type(link)
        return self.label(self.link_type(link), joint)

    def decode_label(self, label: int) -> tuple[NodeAttrs, EdgeAttrs]:
        """Node and edge attributes of a label (the edge is explicit: ``mirror = false``)."""
        k, j = self.split(label)
        return self.links[k], self.joints[j]

    def describe(self, label: int) -> str:
        k, j = self.split(label)
        return f"{self.link_names[k]} x {self.joint_names[j]}"

    # serialisation (dataset metadata) ----------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "numbering": self.numbering,
            "size": self.size,
            "links": [
                {
                    "name": name,
                    "shape": a.shape.value,
                    "length": a.length,
                    "radius": a.radius,
                    "density": a.density,
                    "friction": a.friction,
                    "label": a.label,
                    "color": list(a.color),
                }
                for name, a in zip(self.link_names, self.links, strict=True)
            ],
            "joints": [
                {
                    "name": name,
                    "type": a.type.value,
                    "offset": a.offset,
                    "joint_rot": list(a.joint_rot),
                    "joint_axis": list(a.joint_axis),
                    "kp": a.kp,
                    "kd": a.kd,
                    "torque": a.torque,
                    "control_mode": a.control_mode.value,
                    "limits": list(a.limits),
                    "scale": a.scale,
                    "color": list(a.color),
                }
                for name, a in zip(self.joint_names, self.joints, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Vocabulary:
        try:
            links = tuple(
                NodeAttrs(
                    label=str(d.get("label", "")),
                    shape=Shape(d["shape"]),
                    length=float(d["length"]),
                    radius=float(d["radius"]),
                    density=float(d["density"]),
                    friction=float(d["friction"]),
                    color=tuple(float(c) for c in d.get("color", NodeAttrs().color)),  # type: ignore[arg-type]
                )
                for d in data["links"]
            )
            joints = tuple(
                EdgeAttrs(
                    type=JointType(d["type"]),
                    offset=float(d["offset"]),
                    joint_rot=tuple(float(c) for c in d["joint_rot"]),  # type: ignore[arg-type]
                    joint_axis=tuple(float(c) for c in d["joint_axis"]),  # type: ignore[arg-type]
                    kp=float(d["kp"]),
                    kd=float(d["kd"]),
                    torque=float(d["torque"]),
                    control_mode=ControlMode(d["control_mode"]),
                    limits=tuple(float(c) for c in d.get("limits", (0.0, 0.0))),  # type: ignore[arg-type]
                    scale=float(d.get("scale", 1.0)),
                    color=tuple(float(c) for c in d.get("color", EdgeAttrs().color)),  # type: ignore[arg-type]
                )
                for d in data["joints"]
            )
            return cls(
                links,
                joints,
                tuple(str(d.get("name", "")) for d in data["links"]),
                tuple(str(d.get("name", "")) for d in data["joints"]),
                str(data.get("numbering", "grammar")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DesignError(f"malformed vocabulary: {exc}") from None


def derive_vocabulary(grammar: Grammar) -> Vocabulary:
    """The vocabulary in the grammar's own order (``numbering = "grammar"``, see module docstring)."""
    links: dict[tuple, tuple[NodeAttrs, list[str]]] = {}
    for rule in grammar.rules:
        for node in rule.rhs.nodes:
            a = node.attrs
            if a.shape is not Shape.NONE:
                key = (*_link_key(a.shape, a.length, a.radius, a.friction), _r(a.density))
                entry = links.setdefault(key, (_terminal_link(a), []))
                name = f"{rule.name}/{node.name}"
                if name not in entry[1]:
                    entry[1].append(name)
    names = _edge_component_names(grammar)
    joints: dict[tuple, tuple[EdgeAttrs, str]] = {}
    reachable = reachable_joints(grammar).joints
    for mirrored in (False, True):  # all plain variants first, then the new mirrored ones
        for attrs, parities in reachable:
            if mirrored not in parities:
                continue
            built = mirrored_edge(attrs) if mirrored else attrs
            name = names[attrs] + (" (mirrored)" if mirrored else "")
            joints.setdefault(joint_key(built), (_terminal_joint(built), name))
    if not links or not joints:
        raise DesignError(f"grammar {grammar.name!r} has no terminal links or joints")
    return Vocabulary(
        tuple(a for a, _ in links.values()),
        tuple(a for a, _ in joints.values()),
        tuple("|".join(n) for _, n in links.values()),
        tuple(n for _, n in joints.values()),
        "grammar",
    )


def _edge_component_names(grammar: Grammar) -> dict[EdgeAttrs, str]:
    """Every rule that writes an attribute set, joined with ``|`` (e.g. both swing-joint rules)."""
    names: dict[EdgeAttrs, list[str]] = {}
    for rule in grammar.rules:
        for edge in rule.rhs.edges:
            entry = names.setdefault(edge.attrs, [])
            if rule.name not in entry:
                entry.append(rule.name)
    return {attrs: "|".join(n) for attrs, n in names.items()}


def paper_order(vocab: Vocabulary) -> Vocabulary | None:
    """``vocab`` renumbered as GLSO's table, or None when its links/joints are not exactly GLSO's."""
    if vocab.n_links != len(GLSO_LINKS) or vocab.n_joints != len(GLSO_JOINTS):
        return None
    link_perm = []
    for length, radius in GLSO_LINKS:
        found = [
            k
            for k, a in enumerate(vocab.links)
            if a.shape is Shape.CAPSULE and _r(a.length) == _r(length) and _r(a.radius) == _r(radius)
        ]
        if len(found) != 1:
            return None
        link_perm.append(found[0])
    by_key = {joint_key(a): j for j, a in enumerate(vocab.joints)}
    joint_perm = []
    for entry in GLSO_JOINTS:
        j = by_key.get(_paper_joint_key(entry))
        if j is None:
            return None
        joint_perm.append(j)
    if len(set(link_perm)) != len(link_perm) or len(set(joint_perm)) != len(joint_perm):
        return None
    return Vocabulary(
        tuple(vocab.links[k] for k in link_perm),
        tuple(vocab.joints[j] for j in joint_perm),
        tuple(vocab.link_names[k] for k in link_perm),
        tuple(vocab.joint_names[j] for j in joint_perm),
        PAPER_NUMBERING,
    )


@functools.lru_cache(maxsize=16)
def _cached_vocabulary(grammar: Grammar, numbering: str) -> Vocabulary:
    vocab = derive_vocabulary(grammar)
    if numbering == GRAMMAR_NUMBERING:
        return vocab
    paper = paper_order(vocab)
    if paper is not None:
        return paper
    if numbering == PAPER_NUMBERING:
        raise DesignError(f"grammar {grammar.name!r} does not have GLSO's link and joint types")
    return vocab


def vocabulary_for_grammar(grammar: Grammar, numbering: str = "auto") -> Vocabulary:
    """The grammar's vocabulary. ``numbering``: ``"auto"`` (GLSO's table when it applies, e.g. for the
    default grammar; else the grammar order), ``"glso"`` (required) or ``"grammar"``."""
    if numbering not in ("auto", PAPER_NUMBERING, GRAMMAR_NUMBERING):
        raise DesignError(f"unknown vocabulary numbering {numbering!r} (auto, glso or grammar)")
    return _cached_vocabulary(_GrammarKey(grammar), numbering)  # type: ignore[arg-type]


class _GrammarKey:
    """Hashes a grammar by content so the vocabulary cache survives reloading the same grammar."""

    __slots__ = ("grammar",)

    def __init__(self, grammar: Grammar) -> None:
        self.grammar = grammar

    def __hash__(self) -> int:
        return hash(self.grammar.content_hash)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _GrammarKey) and other.grammar.content_hash == self.grammar.content_hash

    def __getattr__(self, name: str) -> Any:
        return getattr(self.grammar, name)


# ----------------------------------------------------------------------------------------------
# Encoding and decoding


def encode_robot(robot: Robot, vocab: Vocabulary) -> tuple[np.ndarray, np.ndarray]:
    """(parents, labels) of a built robot, both int arrays in its breadth-first link order."""
    n = len(robot.links)
    parents = np.empty(n, dtype=np.int32)
    labels = np.empty(n, dtype=np.int32)
    for i, link in enumerate(robot.links):
        parents[i] = link.parent
        labels[i] = vocab.encode_link(link, is_root=i == 0)
    return parents, labels


def check_tree(
    parents: Sequence[int] | np.ndarray, labels: Sequence[int] | np.ndarray, vocab_size: int
) -> None:
    """Raise DesignError unless ``parents``/``labels`` form a rooted tree with labels in range."""
    n = len(parents)
    if n == 0:
        raise DesignError("an encoded tree needs at least one link")
    if len(labels) != n:
        raise DesignError(f"{n} parents but {len(labels)} labels")
    if int(parents[0]) != -1:
        raise DesignError(f"link 0 must be the root (parent -1), got parent {int(parents[0])}")
    for i in range(1, n):
        p = int(parents[i])
        if not 0 <= p < i:
            raise DesignError(f"link {i}: parent {p} must be an earlier link")
    for i in range(n):
        if not 0 <= int(labels[i]) < vocab_size:
            raise DesignError(
                f"link {i}: label {int(labels[i])} is out of range (vocabulary size {vocab_size})"
            )


def decode_tree(
    parents: Sequence[int] | np.ndarray, labels: Sequence[int] | np.ndarray, vocab: Vocabulary
) -> Graph:
    """A terminal design graph for an encoded tree: one node per link, one explicit joint per non-root
    link (``mirror = false``), edges in child order, so a breadth-first ``parents`` array is rebuilt in
    the same order. The root's joint type is ignored."""
    check_tree(parents, labels, vocab.size)
    nodes = []
    edges = []
    for i, label in enumerate(labels):
        node_attrs, edge_attrs = vocab.decode_label(int(label))
        nodes.append(Node(f"link{i}", node_attrs))
        if i:
            edges.append(Edge(int(parents[i]), i, edge_attrs))
    return Graph(nodes, edges, "decoded")


__all__ = [
    "GLSO_JOINTS",
    "GLSO_LINKS",
    "GRAMMAR_NUMBERING",
    "PAPER_NUMBERING",
    "ROOT_JOINT_TYPE",
    "ReachableJoints",
    "Vocabulary",
    "check_tree",
    "decode_tree",
    "derive_vocabulary",
    "encode_robot",
    "paper_order",
    "reachable_joints",
    "vocabulary_for_grammar",
]
