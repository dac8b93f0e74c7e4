"""The VAE tree encoding: vocabulary derivation, GLSO numbering, encode/decode round trips."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.design.canonical import design_hash, robot_hash
from glso.design.design_file import design_from_graph, load_design, save_design
from glso.design.encoding import (
    Vocabulary,
    decode_tree,
    derive_vocabulary,
    encode_robot,
    reachable_joints,
    vocabulary_for_grammar,
)
from glso.design.robot import build_robot
from glso.errors import DesignError
from glso.grammar.derive import derive, random_derivation
from glso.grammar.grammar import Grammar
from glso.grammar.graph import EdgeAttrs, JointType, NodeAttrs, Shape, axis_angle_to_quat
from glso.grammar.rules import RuleEdge, RuleNode, make_rule

# GLSO's example from graph_io.py (labels), with its tree in DFS preorder (root's children: leg mount,
# mirrored leg mount, next body segment), and a rule sequence of the default grammar that derives it.
GLSO_EXAMPLE_LABELS = [14, 28, 12, 29, 6, 17, 17, 17, 28, 40, 29, 34]
GLSO_EXAMPLE_PARENTS = [-1, 0, 1, 0, 3, 0, 5, 6, 7, 8, 7, 10]
GLSO_EXAMPLE_RULES = [0, 7, 1, 1, 1, 6, 12, 12, 12, 2, 18, 9, 5, 2, 18, 8, 5, 3, 3]


@pytest.fixture(scope="module")
def vocab(grammar):
    return vocabulary_for_grammar(grammar)


def test_default_vocabulary_is_glso_3_by_14(vocab):
    assert vocab.numbering == "glso"
    assert (vocab.n_links, vocab.n_joints, vocab.size) == (3, 14, 42)
    assert [(a.length, a.radius) for a in vocab.links] == [(0.15, 0.025), (0.15, 0.045), (0.1, 0.025)]
    assert all(a.shape is Shape.CAPSULE for a in vocab.links)
    j = vocab.joints
    assert j[0].type is JointType.FIXED and j[0].offset == 0.5 and j[0].joint_axis == (0, 0, 1)
    assert j[1].type is JointType.FIXED and j[1].joint_axis == (0, 0, -1)
    assert j[1].joint_rot == pytest.approx(axis_angle_to_quat(0, 1, 0, -90))
    assert j[3].joint_axis == (0, 1, 0) and j[4].joint_axis == (1, 0, 0)
    assert j[7].joint_axis == (0, 0, -1) and j[7].joint_rot == pytest.approx(axis_angle_to_quat(0, 0, 1, 120))
    assert j[8].joint_rot == pytest.approx(axis_angle_to_quat(0, 1, 0, 90))
    assert j[10].type is JointType.FIXED and j[10].offset == 1.0
    assert all(not a.mirror for a in j)
    assert vocab.joint_names[8] == "make_right_roll_limb_joint"


def test_grammar_numbering_has_the_same_sets(grammar, vocab):
    plain = vocabulary_for_grammar(grammar, numbering="grammar")
    assert plain.numbering == "grammar" and plain.size == 42
    assert set(plain.links) == set(vocab.links) and set(plain.joints) == set(vocab.joints)
    assert plain.link_names[0] == "make_body_with_legs/body|make_body_without_legs/body"
    # plain variants first, in rule order
    assert plain.joint_names[:3] == ("make_body_with_legs", "make_fixed_body_joint", "make_roll_body_joint")
    assert all(name.endswith("(mirrored)") for name in plain.joint_names[10:])


def test_body_joints_are_never_mirrored(grammar):
    """Mirroring every component would give 16 joints; only limb joints can sit in a mirrored leg."""
    result = reachable_joints(grammar)
    assert result.exact
    by_rule = {}
    for attrs, parities in result.joints:
        by_rule.setdefault(attrs, parities)
    lift_body = EdgeAttrs(type=JointType.HINGE, joint_axis=(0.0, 0.0, 1.0))
    assert by_rule[lift_body] == frozenset({False})
    assert by_rule[EdgeAttrs(type=JointType.FIXED)] == frozenset({False})
    swing = EdgeAttrs(type=JointType.HINGE, joint_axis=(0.0, 1.0, 0.0), color=(0.0, 0.5, 0.0))
    assert by_rule[swing] == frozenset({False, True})  # body and limb swing share attributes


def test_dot_grammars_give_the_same_vocabulary(apr30, vocab):
    assert vocabulary_for_grammar(apr30) == vocab


def test_glso_example_labels(grammar, vocab):
    """GLSO's example tree decodes to the robot the grammar derives, which encodes to its labels."""
    robot = build_robot(derive(grammar, GLSO_EXAMPLE_RULES))
    _, labels = encode_robot(robot, vocab)
    assert labels[0] == 14
    assert sorted(labels.tolist()) == sorted(GLSO_EXAMPLE_LABELS)
    decoded = build_robot(decode_tree(GLSO_EXAMPLE_PARENTS, GLSO_EXAMPLE_LABELS, vocab))
    assert robot_hash(decoded) == robot_hash(robot)
    assert vocab.describe(12) == "make_long_limb_link/limb_link x make_obtuse_lift_limb_joint"


def test_roundtrip_random_grammar_designs(grammar, vocab, tmp_path):
    rng = random.Random(7)
    for k in range(60):
        derivation = random_derivation(grammar, rng)
        robot = build_robot(derivation.graph)
        parents, labels = encode_robot(robot, vocab)
        assert labels[0] == 14  # root: body x joint 0
        assert parents[0] == -1 and all(0 <= parents[i] < i for i in range(1, len(parents)))
        graph = decode_tree(parents, labels, vocab)
        assert graph.is_terminal()
        if k < 5:  # through a design file
            path = save_design(design_from_graph(graph, grammar), tmp_path / f"d{k}.json")
            graph = load_design(path).graph
        rebuilt = build_robot(graph)
        assert robot_hash(rebuilt) == robot_hash(robot) == design_hash(derivation.graph)
        p2, l2 = encode_robot(rebuilt, vocab)
        assert p2.tolist() == parents.tolist() and l2.tolist() == labels.tolist()
        assert [link.mass for link in rebuilt.links] == pytest.approx([link.mass for link in robot.links])


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_any_tree_decodes_and_reencodes(vocab, data):
    n = data.draw(st.integers(1, 24))
    parents = [-1] + [data.draw(st.integers(0, i - 1)) for i in range(1, n)]
    labels = data.draw(st.lists(st.integers(0, vocab.size - 1), min_size=n, max_size=n))
    robot = build_robot(decode_tree(parents, labels, vocab))
    assert len(robot.links) == n
    p2, l2 = encode_robot(robot, vocab)
    # BFS reorders links; the tree is the same
    assert robot_hash(build_robot(decode_tree(p2, l2, vocab))) == robot_hash(robot)
    assert sorted(l2[1:].tolist()) == sorted(labels[1:])
    assert l2[0] == labels[0] - labels[0] % vocab.n_joints


def test_vocabulary_dict_roundtrip(vocab):
    again = Vocabulary.from_dict(vocab.to_dict())
    assert again == vocab and again.numbering == "glso"
    with pytest.raises(DesignError):
        Vocabulary.from_dict({"links": [{"shape": "blob"}], "joints": []})


def test_bad_trees_and_labels(vocab):
    with pytest.raises(DesignError, match="root"):
        decode_tree([0, 0], [14, 14], vocab)
    with pytest.raises(DesignError, match="earlier"):
        decode_tree([-1, 1], [14, 14], vocab)
    with pytest.raises(DesignError, match="out of range"):
        decode_tree([-1], [42], vocab)
    with pytest.raises(DesignError):
        vocab.split(-1)


def test_generic_grammar_mirror_only_joint():
    """A grammar whose only hinge sits under a mirror edge: only the mirrored variant is a word."""
    link = NodeAttrs(shape=Shape.CAPSULE, length=0.2, radius=0.03)
    rule = make_rule(
        "make",
        [
            RuleNode("robot", NodeAttrs(require_label="robot"), True, False),
            RuleNode("a", link, False, True),
            RuleNode("b", link, False, True),
        ],
        [RuleEdge("a", "b", EdgeAttrs(type=JointType.HINGE, joint_axis=(0, 0, 1), mirror=True), False, True)],
    )
    grammar = Grammar("tiny", (rule,))
    vocab = vocabulary_for_grammar(grammar)
    assert vocab.numbering == "grammar" and vocab.size == 1
    assert vocab.joints[0].joint_axis == (0, 0, -1) and not vocab.joints[0].mirror
    robot = build_robot(derive(grammar, [0]))
    parents, labels = encode_robot(robot, vocab)
    assert robot_hash(build_robot(decode_tree(parents, labels, vocab))) == robot_hash(robot)
    assert derive_vocabulary(grammar) == vocab
    with pytest.raises(DesignError, match="GLSO"):
        vocabulary_for_grammar(grammar, numbering="glso")
