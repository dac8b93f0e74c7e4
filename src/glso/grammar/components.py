"""Terminal components of a grammar: the link and joint attribute sets its rules can produce.

A component is named after the rule (and, for links, the rule node) that introduces it, e.g.
``make_long_limb_link/limb_link`` or ``make_swing_limb_joint``. Design files use the names so a reader
sees which grammar element each link and joint came from.
"""

from __future__ import annotations

from dataclasses import dataclass

from glso.grammar.grammar import Grammar
from glso.grammar.graph import EdgeAttrs, JointType, NodeAttrs, Shape


def _link_key(attrs: NodeAttrs) -> tuple:
    return (attrs.shape, attrs.length, attrs.radius, attrs.density, attrs.friction)


def _joint_key(attrs: EdgeAttrs) -> tuple:
    return (
        attrs.type,
        attrs.offset,
        attrs.joint_rot,
        attrs.joint_axis,
        attrs.kp,
        attrs.kd,
        attrs.torque,
        attrs.control_mode,
        attrs.mirror,
    )


@dataclass(frozen=True)
class Components:
    links: dict[tuple, str]
    joints: dict[tuple, str]

    def link_name(self, attrs: NodeAttrs) -> str:
        return self.links.get(_link_key(attrs), "")

    def joint_name(self, attrs: EdgeAttrs) -> str:
        return self.joints.get(_joint_key(attrs), "")


def grammar_components(grammar: Grammar) -> Components:
    """Every terminal link and joint attribute set on a rule's R side, first occurrence named."""
    links: dict[tuple, str] = {}
    joints: dict[tuple, str] = {}
    for rule in grammar.rules:
        for node in rule.rhs.nodes:
            if node.attrs.shape is not Shape.NONE:
                links.setdefault(_link_key(node.attrs), f"{rule.name}/{node.name}")
        common_rhs_edges = {rhs for _, rhs in rule.common_edges}
        for m, edge in enumerate(rule.rhs.edges):
            if m not in common_rhs_edges and edge.attrs.type not in (JointType.NONE, JointType.FREE):
                joints.setdefault(_joint_key(edge.attrs), rule.name)
    return Components(links, joints)
