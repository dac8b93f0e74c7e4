"""Tests of the RoboGrammar ``.dot`` reader (glso.grammar.dot)."""

from __future__ import annotations

import contextlib
import math
import re
import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.errors import GrammarError
from glso.grammar import dot
from glso.grammar.dot import GrammarWarning, parse_dot, read_dot, write_dot
from glso.grammar.graph import ControlMode, EdgeAttrs, JointType, NodeAttrs, Shape
from tests.conftest import APR24, ORIGINALS_MARK

originals = getattr(pytest.mark, ORIGINALS_MARK)

C45 = math.cos(math.pi / 4)
S45 = math.sin(math.pi / 4)


def rule_text(body: str, name: str = "r") -> str:
    return f"digraph {name} {{\n{body}\n}}\n"


def one_rule(body: str):
    return parse_dot(rule_text(body)).rules[0]


def error_at(text: str) -> str:
    with pytest.raises(GrammarError) as info:
        parse_dot(text, path="g.dot")
    message = str(info.value)
    assert "\n" not in message
    return message


# --------------------------------------------------------------------------------------------------
# The shared grammars


def test_apr30_rules_and_order(apr30):
    g = apr30
    assert g.name == "grammar_apr30"
    assert len(g) == 20
    names = [r.name for r in g.rules]
    assert names[:5] == [
        "make_robot",
        "append_body",
        "make_body_with_legs",
        "make_body_without_legs",
        "append_limb_link",
    ]
    assert names[-1] == "make_backwards_lift_limb_joint"


def test_apr30_make_body_with_legs(apr30):
    rule = apr30.rules[2]
    assert rule.name == "make_body_with_legs"
    assert [n.name for n in rule.lhs.nodes] == ["body"]
    assert [n.name for n in rule.rhs.nodes] == ["body", "limb_mount", "limb_link", "limb"]
    body = rule.rhs.nodes[0].attrs
    # L mention (require_label) and R mention (shape, ...) merge into one attribute set
    assert body == NodeAttrs(
        shape=Shape.CAPSULE, length=0.15, radius=0.045, density=3.0, require_label="body"
    )
    assert rule.lhs.nodes[0].attrs == body
    assert rule.common_nodes == ((0, 0),)
    first, second, joint, plain = rule.rhs.edges
    assert (first.tail, first.head) == (0, 1) and (second.tail, second.head) == (0, 1)
    assert not first.attrs.mirror and second.attrs.mirror
    for e in (first, second):
        assert e.attrs.type is JointType.FIXED
        assert e.attrs.offset == 0.5
        assert e.attrs.joint_rot == pytest.approx((C45, 0.0, S45, 0.0))
    assert joint.attrs.label == "limb_joint" and joint.attrs.type is JointType.NONE
    assert plain.attrs == EdgeAttrs()


def test_apr30_common_edges_and_joint_rules(apr30):
    g = apr30
    append_body = g.rules[1]
    assert [n.name for n in append_body.lhs.nodes] == ["tail", "parent"]
    assert [n.name for n in append_body.rhs.nodes] == ["tail", "parent", "body"]
    assert append_body.common_edges == ((0, 0),)
    assert append_body.lhs.nodes[0].attrs.label == "tail"
    assert append_body.lhs.nodes[0].attrs.require_label == "tail"
    left_roll = g.rules[14].rhs.edges[0].attrs
    assert left_roll.type is JointType.HINGE
    assert left_roll.joint_axis == (1.0, 0.0, 0.0)
    assert left_roll.joint_rot == pytest.approx((C45, 0.0, -S45, 0.0))
    swing = g.rules[12].rhs.edges[0].attrs
    assert swing.color == (0.0, 0.5, 0.0)
    end_head = g.rules[7]
    assert [n.name for n in end_head.lhs.nodes] == ["head", "child"]
    assert [n.name for n in end_head.rhs.nodes] == ["child"]


@originals
def test_apr24_node_replacement_rules():
    g = read_dot(APR24)
    assert len(g) == 20
    for index in (2, 3, 8, 9):
        rule = g.rules[index]
        assert len(rule.common_edges) == 2, rule.name
        lhs_ids = [rule.lhs.edges[i].attrs.id for i, _ in rule.common_edges]
        assert lhs_ids == ["parent_edges", "child_edges"]
    rule = g.rules[2]
    assert [n.name for n in rule.rhs.nodes] == [
        "parent",
        "child",
        "body_link",
        "limb_mount",
        "limb_link",
        "limb",
    ]
    assert rule.lhs_only_nodes == (0,)


# --------------------------------------------------------------------------------------------------
# Syntax


def test_several_graphs_in_file_order():
    text = "".join(rule_text("subgraph L { a } subgraph R { a }", f"rule{i}") for i in range(3))
    g = parse_dot(text, path="dir/my_grammar.dot")
    assert [r.name for r in g.rules] == ["rule0", "rule1", "rule2"]
    assert g.name == "my_grammar"
    assert g.source == "dir/my_grammar.dot"


def test_keywords_case_insensitive_and_strict():
    text = "STRICT DiGraph r { SubGraph L { Node [label=x]; a } subgraph R { a; EDGE [kp=2] } }"
    rule = parse_dot(text).rules[0]
    assert rule.lhs.nodes[0].attrs.label == "x"
    text = "graph r { subgraph L { a -- b } subgraph R { a b } }"
    rule = parse_dot(text).rules[0]
    assert [(e.tail, e.head) for e in rule.lhs.edges] == [(0, 1)]


def test_comments_and_quoted_ids():
    text = """
    // line comment
    # hash comment
    /* block
       comment */ digraph "quoted name" {
      subgraph "L" { "node one" [require_label="a \\"b\\" c"]; 12; -3.5 /* inline */ }
      subgraph R { "node one" -> 12 [label="x//y#z"] }
    }
    """
    rule = parse_dot(text).rules[0]
    assert rule.name == "quoted name"
    assert [n.name for n in rule.lhs.nodes] == ["node one", "12", "-3.5"]
    # \" does not end the string and is not unescaped
    assert rule.lhs.nodes[0].attrs.require_label == 'a \\"b\\" c'
    assert rule.rhs.edges[0].attrs.label == "x//y#z"


def test_dash_dash_keeps_written_direction():
    rule = one_rule("subgraph L { b } subgraph R { b -- a; a -> b }")
    assert [n.name for n in rule.rhs.nodes] == ["b", "a"]
    assert [(e.tail, e.head) for e in rule.rhs.edges] == [(0, 1), (1, 0)]


def test_attribute_lists_separators_and_blocks():
    rule = one_rule(
        "subgraph L { a } subgraph R { a [shape=capsule; length=2, radius=0.1 density=4][base=yes] }"
    )
    attrs = rule.rhs.nodes[0].attrs
    assert attrs.shape is Shape.CAPSULE
    assert (attrs.length, attrs.radius, attrs.density, attrs.base) == (2.0, 0.1, 4.0, True)


def test_graph_attributes_discarded():
    rule = one_rule('rankdir=LR; graph [size="7"]; subgraph L { color=red; a } subgraph R { a }')
    assert rule.lhs.nodes[0].attrs == NodeAttrs()


def test_defaults_scoping():
    rule = one_rule(
        """
        node [radius=0.2]
        edge [kp=3]
        subgraph L { node [length=5]; a -> b }
        subgraph R { a; c; a -> c; edge [kd=7]; c -> a }
        d2 [label=top]
        subgraph R { d2 }
        """
    )
    by_name = {n.name: n.attrs for n in rule.rhs.nodes}
    lhs = {n.name: n.attrs for n in rule.lhs.nodes}
    # inner defaults apply only inside L; the nested scope copied the parent's radius default
    assert lhs["a"].length == 5.0 and lhs["a"].radius == 0.2
    assert by_name["c"].length == 1.0 and by_name["c"].radius == 0.2
    assert by_name["d2"].radius == 0.2 and by_name["d2"].label == "top"
    assert rule.lhs.edges[0].attrs.kp == 3.0
    ac, ca = rule.rhs.edges
    assert (ac.attrs.kp, ac.attrs.kd) == (3.0, 0.5)
    assert (ca.attrs.kp, ca.attrs.kd) == (3.0, 7.0)


def test_defaults_apply_only_to_new_nodes():
    rule = one_rule("subgraph L { a [length=2] } subgraph R { node [length=9]; a; b }")
    assert rule.rhs.nodes[0].attrs.length == 2.0
    assert rule.rhs.nodes[1].attrs.length == 9.0


def test_attribute_accumulation_across_mentions():
    rule = one_rule(
        """
        subgraph L { a [require_label=x, length=2] }
        subgraph R { a [shape=cylinder]; a [length=3] }
        a [label=y]
        """
    )
    attrs = rule.lhs.nodes[0].attrs
    assert attrs == NodeAttrs(label="y", require_label="x", shape=Shape.CYLINDER, length=3.0)
    assert rule.rhs.nodes[0].attrs == attrs
    assert rule.common_nodes == ((0, 0),)


def test_edge_chain_shares_attributes():
    rule = one_rule("subgraph L { x } subgraph R { x; a -> b -> c [type=hinge, kp=2] }")
    assert [n.name for n in rule.rhs.nodes] == ["x", "a", "b", "c"]
    assert [(e.tail, e.head) for e in rule.rhs.edges] == [(1, 2), (2, 3)]
    assert all(e.attrs.type is JointType.HINGE and e.attrs.kp == 2.0 for e in rule.rhs.edges)


def test_subgraph_operands():
    rule = one_rule("subgraph L { x } subgraph R { x -> { a b } -> subgraph s { c -> d } }")
    names = [n.name for n in rule.rhs.nodes]
    assert names == ["x", "a", "b", "c", "d"]
    pairs = [(names[e.tail], names[e.head]) for e in rule.rhs.edges]
    # the edge inside the operand is created first (it is a complete statement)
    assert pairs == [
        ("c", "d"),
        ("x", "a"),
        ("x", "b"),
        ("a", "c"),
        ("a", "d"),
        ("b", "c"),
        ("b", "d"),
    ]


def test_nested_subgraphs_count_as_their_side():
    rule = one_rule("subgraph L { subgraph inner { a -> b } } subgraph R { { a } b }")
    assert [n.name for n in rule.lhs.nodes] == ["a", "b"]
    assert [n.name for n in rule.rhs.nodes] == ["a", "b"]
    assert len(rule.lhs.edges) == 1 and not rule.rhs.edges


def test_node_order_first_appearance_and_edge_file_order():
    rule = one_rule("subgraph L { c -> a } subgraph R { b -> a; c; a -> c }")
    assert [n.name for n in rule.rhs.nodes] == ["c", "a", "b"]
    assert [(e.tail, e.head) for e in rule.rhs.edges] == [(2, 1), (1, 0)]


def test_all_attribute_conversions():
    rule = one_rule(
        """
        subgraph L { a [require_label=r] }
        subgraph R {
          a [label=l, shape=cylinder, length="1e-1", radius=.5, density="+2.", friction=0.25,
             base=1, color="0.1 0.2 0.3"]
          a -> b [id=i, label=el, type=free, offset=0, axis_angle="1 0 0 180",
                  joint_axis="0 1 0", kp=1, kd=2, torque=3, limits="-90 45",
                  control_mode=velocity, scale=2.5, mirror=no, color="1 1 1", require_label=q]
        }
        """
    )
    n = rule.rhs.nodes[0].attrs
    assert n == NodeAttrs(
        label="l",
        shape=Shape.CYLINDER,
        length=0.1,
        radius=0.5,
        density=2.0,
        friction=0.25,
        base=True,
        color=(0.1, 0.2, 0.3),
        require_label="r",
    )
    e = rule.rhs.edges[0].attrs
    assert e.joint_rot == pytest.approx((0.0, 1.0, 0.0, 0.0), abs=1e-15)
    assert e.limits == (math.radians(-90), math.radians(45))
    assert e.replace(joint_rot=(1.0, 0.0, 0.0, 0.0), limits=(0.0, 0.0)) == EdgeAttrs(
        id="i",
        label="el",
        type=JointType.FREE,
        offset=0.0,
        joint_axis=(0.0, 1.0, 0.0),
        kp=1.0,
        kd=2.0,
        torque=3.0,
        control_mode=ControlMode.VELOCITY,
        scale=2.5,
        mirror=False,
        color=(1.0, 1.0, 1.0),
        require_label="q",
    )


@pytest.mark.parametrize(
    ("text", "value"),
    [("true", True), ("yes", True), ("1", True), ("false", False), ("no", False), ("0", False)],
)
def test_booleans(text, value):
    rule = one_rule(f"subgraph L {{ a }} subgraph R {{ a -> b [mirror={text}] }}")
    assert rule.rhs.edges[0].attrs.mirror is value


def test_unknown_keys_warn_once_per_file():
    text = rule_text("subgraph L { a [foo=1] }\nsubgraph R { a -> b [bar=2, foo=3] }") * 2
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = parse_dot(text, path="w.dot")
    assert len(g) == 2
    ours = [w for w in caught if issubclass(w.category, GrammarWarning)]
    assert len(ours) == 1
    message = str(ours[0].message)
    assert message.startswith("w.dot: ")
    assert "'foo' (line 2)" in message and "'bar' (line 3)" in message


def test_no_warning_for_known_keys():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one_rule("subgraph L { a [label=x] } subgraph R { a }")


def test_shape_is_a_node_key_only():
    with pytest.warns(GrammarWarning, match="'shape'"):
        one_rule("subgraph L { a } subgraph R { a -> b [shape=capsule] }")


# --------------------------------------------------------------------------------------------------
# Errors: one line, path:line:col


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        ("digraph r {\n  subgraph L { a [shape=box] }\n}", "2:25", "unknown shape 'box'"),
        ("digraph r {\n  subgraph L { a [length=abc] }\n}", "2:26", "expected a number"),
        ('digraph r {\n  subgraph L { a [length="1 2"] }\n}', "2:26", "expected a number"),
        ('digraph r {\n subgraph L { a -> b [joint_axis="1 0"] }}', "2:34", "expected 3 numbers"),
        ('digraph r {\n subgraph L { a -> b [axis_angle="1 0 0"] }}', "2:34", "expected 4"),
        ('digraph r {\n subgraph L { a -> b [limits="1 2 3"] }}', "2:30", "expected 2 numbers"),
        ("digraph r {\n subgraph L { a -> b [type=ball] }}", "2:28", "unknown joint type"),
        ("digraph r {\n subgraph L { a -> b [mirror=maybe] }}", "2:30", "expected a boolean"),
        ("digraph r {\n subgraph L { a -> b [control_mode=torque] }}", "2:36", "control mode"),
        ("digraph r {\n node [base=2] }", "2:13", "expected a boolean"),
        ("digraph r {\n subgraph L { a:p -> b } }", "2:16", "ports"),
        ("digraph r {\n subgraph L { a [label=<b>] } }", "2:24", "HTML strings"),
        ('digraph r {\n subgraph L { a [label="oops] } }', "2:24", "unterminated quoted"),
        ("digraph r {\n /* never closed", "2:2", "unterminated /* comment"),
        ("digraph r {\n subgraph L { a -> } }", "2:20", "expected a node or subgraph"),
        ("digraph r {\n subgraph L { a [label] } }", "2:23", "expected '='"),
        ("digraph r {\n subgraph L { a [label=] } }", "2:24", "expected a value"),
        ("digraph r {\n subgraph L { a }\n", "3:1", "unexpected end of file"),
        ("digraph r {\n subgraph L { a [x=1 } }", "2:21", "missing ']' to close the attribute list"),
        ("digraph r {\n subgraph L { a [x=1\n b [y=2] } }", "2:21", "missing ']' to close the attribute"),
        ("digraph r {\n subgraph L { = } }", "2:15", "expected a statement"),
        ("digraph r {\n subgraph L { 1abc } }", "2:15", "bad numeral"),
        ("digraph r {\n subgraph L { a @ } }", "2:17", "unexpected character '@'"),
        ("digraph r {\n subgraph L { a } subgraph R { a } }\nnode r { }", "3:1", "expected 'digraph'"),
        ("digraph {\n}", "1:9", "expected a rule name"),
        ("digraph r ;", "1:11", "expected '{'"),
        # out-of-range values (the ranges design files are checked against)
        ("digraph r {\n subgraph L { a [length=-1] }}", "2:25", "'length': must be positive, got -1.0"),
        ("digraph r {\n subgraph L { a [radius=0] }}", "2:25", "'radius': must be positive"),
        ("digraph r {\n subgraph L { a [density=-3.0] }}", "2:26", "'density': must be positive"),
        ("digraph r {\n subgraph L { a [friction=-1] }}", "2:27", "'friction': must not be negative"),
        ('digraph r {\n subgraph L { a [color="0 5 0"] }}', "2:24", "'color': components must be in 0..1"),
        ("digraph r {\n subgraph L { a -> b [offset=5] }}", "2:30", "'offset': must be in 0..1"),
        ("digraph r {\n subgraph L { a -> b [kd=-0.5] }}", "2:26", "'kd': must not be negative"),
        ('digraph r {\n subgraph L { a -> b [axis_angle="0 0 0 90"] }}', "2:34", "axis (x y z) must not"),
        ('digraph r {\n subgraph L { a -> b [joint_axis="0 0 0"] }}', "2:34", "must be a non-zero axis"),
        ('digraph r {\n subgraph L { a -> b [limits="1 -1"] }}', "2:30", "lower limit must not be above"),
        ("digraph r {\n edge [torque=-1] }", "2:15", "'torque': must not be negative"),
    ],
)
def test_syntax_and_value_errors(text, where, what):
    message = error_at(text)
    assert message.startswith(f"g.dot:{where}: "), message
    assert what in message, message


def test_error_in_later_graph_is_not_silently_dropped():
    good = rule_text("subgraph L { a } subgraph R { a }")
    message = error_at(good + "digraph bad {\n subgraph L { a [radius=x] } }")
    assert re.match(r"g\.dot:5:25: ", message), message


@pytest.mark.parametrize(
    ("body", "what"),
    [
        ("subgraph L { a } subgraph R { a } b", "'b' is in neither L nor R"),
        ("subgraph L { a -> b } subgraph R { a b } subgraph L { subgraph R { a -> b } }", "both"),
        ("subgraph L { a -> b [id=x]; a -> b [id=x] } subgraph R { a b }", "used twice"),
        ("subgraph L { } subgraph R { a }", "L has no nodes"),
        ("subgraph L { a } a -> a", "no subgraph R"),
        ("subgraph R { a }", "no subgraph L"),
        ("subgraph L { a } subgraph R { a } a -> a", "neither L nor R"),
    ],
)
def test_rule_errors_located_at_digraph(body, what):
    message = error_at("\n\n  " + rule_text(body, "bad"))
    assert message.startswith("g.dot:3:3: "), message
    assert what in message, message


def test_empty_file_is_an_error():
    assert error_at("// nothing here\n") == "g.dot: no graphs (rules) found"


def test_missing_file(tmp_path):
    with pytest.raises(GrammarError, match="no such file"):
        read_dot(tmp_path / "absent.dot")


def test_read_dot_from_file(tmp_path):
    path = tmp_path / "tiny.dot"
    path.write_text(rule_text("subgraph L { a [require_label=robot] } subgraph R { a [shape=capsule] }"))
    g = read_dot(path)
    assert g.name == "tiny" and g.source == str(path)
    assert g.rules[0].rhs.nodes[0].attrs.shape is Shape.CAPSULE


# --------------------------------------------------------------------------------------------------
# Attribute lists read whole and token by token


@contextlib.contextmanager
def _token_by_token():
    """The reader with the scanner that never takes a whole attribute list as one token."""
    saved = dot._SCAN
    dot._SCAN = dot._SCAN_TOKENS
    try:
        yield
    finally:
        dot._SCAN = saved


def _outcome(text: str) -> tuple:
    """What parsing ``text`` gives: the rules or the error message, and the warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result: tuple = ("rules", repr(parse_dot(text, path="g.dot").rules))
        except GrammarError as exc:
            result = ("error", str(exc))
    return (*result, [str(w.message) for w in caught])


_KEYS = ["label", "require_label", "length", "radius", "shape", "type", "joint_axis", "id", "color", "foo"]
_VALUES = ["0.1", "-2", ".5", '"0 0 1"', '"a b"', "hinge", "capsule", "x1", '"q\\"r"', "true", "1.0abc",
           "edge", "Node", '""', "3."]  # fmt: skip
_item = st.tuples(
    st.sampled_from([*_KEYS, "node", '"label"', "1"]),
    st.sampled_from(["=", " = ", "\n=", ""]),
    st.sampled_from(_VALUES),
    st.sampled_from([",", ";", "", " ", ",,", " ;\n"]),
)
_attr_list = st.builds(
    lambda items, close: "[" + "".join(k + eq + v + sep for k, eq, v, sep in items) + close,
    st.lists(_item, max_size=4),
    st.sampled_from(["]", "] ", "", "]["]),
)


@settings(max_examples=300, deadline=None)
@given(node=_attr_list, edge=_attr_list, defaults=_attr_list, more=st.sampled_from(["", "[label=z]"]))
def test_attribute_lists_read_whole_as_token_by_token(node, edge, defaults, more):
    """A well-formed list is one token, converted once per distinct text (``dot.apply_list``); read
    token by token (the scanner without that alternative) every file gives the same rules, the same
    error at the same place and the same warnings."""
    text = (
        f"digraph r {{\n subgraph L {{ node {defaults} a {node}{more} }}\n"
        f" subgraph R {{ a -> b {edge}; b {node} }}\n}}\n"
    )
    whole = _outcome(text)
    with _token_by_token():
        by_token = _outcome(text)
    assert whole == by_token


# --------------------------------------------------------------------------------------------------
# Statements read whole (one token each) as token by token: a differential test of the fast path

# Mostly what reads (so that most files give rules), now and then what does not or what is odd.
_IDS = ["a", "b", "c", "x_1", '"q r"', '"node"', '""', "1", "-2.5", "é", '"a\\"b"', "dİgraph"] * 8 + [
    ".5", "Node", "1abc", "a:p"]  # fmt: skip
_LISTS = ["", "[label=x]", "[length=0.1, radius=0.02]", '[type=hinge; joint_axis="0 0 1"]', "[id=e1]",
          "[require_label=robot]", "[shape=capsule]", '[label="a\\"b"]', "[ /* c */ label=y ]",
          "[id=e1][label=z]", "[]"] * 8 + ["[label=edge]",
          "[foo=1]", "[length=abc]", "[node=1]", "[x=1", "[label=<b>]"]  # fmt: skip
_SEPS = ["", ";", " ", "\n", " // c\n", " /* c */ ", "#c\n"] * 8 + [";;", ",", "\n/* open", '"']
_ids = st.sampled_from(_IDS)
_lists = st.sampled_from(_LISTS)
_seps = st.sampled_from(_SEPS)


@st.composite
def _statement(draw, depth: int = 0) -> str:
    a, b, c = draw(_ids), draw(_ids), draw(_ids)
    common = [f"{a} {draw(_lists)}", f"{a} -> {b} {draw(_lists)}", f"{a}--{b}{draw(_lists)}"]
    forms = common * 4 + [
        f"{a}",
        f"{a} -> {b} -> {c} {draw(_lists)}",
        f"{a} -> {{ {b} {c} }} {draw(_lists)}",
        f"{{ {a} }} -> {b}",
        f"node {draw(_lists)}",
        f"edge {draw(_lists)}",
        f"graph {draw(_lists)}",
        f"{a} = {b}",
        f"{a} {draw(_lists)} {draw(_lists)}",
        f"{a} -> subgraph {b} {{ {c} }}",
        f"{a} -> subgraph {{ {c} }}",
        f"digraph {a} {{",
        f"subgraph {a}",
    ]
    if depth < 2:
        inner = "".join(draw(_statement(depth + 1)) + draw(_seps) for _ in range(draw(st.integers(0, 3))))
        name = draw(st.sampled_from(["L", "R", "S", "", '"L"', "1"]))
        forms.append(f"subgraph {name} {{ {inner} }}")
    return draw(st.sampled_from(forms))


def _statements(draw, least: int, most: int) -> str:
    return "".join(draw(_statement()) + draw(_seps) for _ in range(draw(st.integers(least, most))))


@st.composite
def _dot_file(draw) -> str:
    rules = []
    top = st.sampled_from(["", "", "node [shape=capsule]\n", "edge [type=hinge] ", "graph [r=1]", "x = y;"])
    for k in range(draw(st.integers(1, 2))):
        head = draw(st.sampled_from(["digraph", "digraph", "digraph", "strict digraph", "graph", "DiGraph"]))
        lhs, rhs = _statements(draw, 1, 3), _statements(draw, 0, 4)
        body = draw(top) if draw(st.booleans()) else _statements(draw, 0, 2)
        lhs = f"{draw(top)}subgraph L {{ {lhs} }}"
        rules.append(f"{head} r{k} {{\n {lhs}\n subgraph R {{ {rhs} }}\n {body}\n}}\n")
    return "".join(rules)


@settings(max_examples=300, deadline=None)
@given(text=_dot_file())
def test_statements_read_whole_as_token_by_token(text):
    """The scanner takes a common node or edge statement as one token and ``subgraph ID {`` or
    ``digraph ID {`` as one (``dot._STMT``, ``dot._OPEN``); read token by token, every file gives the
    same rules, the same error at the same place and the same warnings."""
    whole = _outcome(text)
    with _token_by_token():
        by_token = _outcome(text)
    assert whole == by_token


# The scanner's patterns written for speed, against their plain forms: the same match at every place
_PLAIN_STR = r'"(?:\\"|[^"])*+"'
_PLAIN_LAYOUT = r"[ \t\r\f\v\n]*+(?:(?:(?:#|//)[^\n]*+|/\*(?s:.*?)\*/)[ \t\r\f\v\n]*+)*+"
_PLAIN_NAME = "(?!(?:" + "|".join(dot._keyword(word) for word in sorted(dot.KEYWORDS)) + "))" + dot._ID


@settings(max_examples=300, deadline=None)
@given(
    strings=st.text('"\\a *\n', max_size=12),
    layout=st.text(" \n*/#a\t", max_size=12),
    names=st.text("dDiIgGrRaApPhHeEnNoOsStTuUbBcC_1é -", max_size=12),
)
def test_scanner_patterns_match_as_their_plain_forms(strings, layout, names):
    """Quoted strings and comments are written as runs of plain characters, and the keyword check
    at an id begins with a check of its first letter (``dot._STR``, ``dot._LAYOUT``, ``dot._NAME``):
    each matches what its plain form matches, from every place in the text."""
    for fast, plain, text in (
        (dot._STR, _PLAIN_STR, strings),
        (dot._LAYOUT, _PLAIN_LAYOUT, layout),
        (dot._NAME, _PLAIN_NAME, names),
    ):
        fast_re, plain_re = re.compile(fast), re.compile(plain)
        for i in range(len(text) + 1):
            got, want = fast_re.match(text, i), plain_re.match(text, i)
            assert (got and got.span()) == (want and want.span()), (fast, text, i)


_EDITS = ["", "[", "]", "{", "}", ";", "-", ">", '"', "=", ":", "#", "/", "*", " ", "a", "1", "\n", "node ",
          "subgraph ", "->", "[x=1]", "<"]  # fmt: skip


def _fixture_texts() -> list[str]:
    """The committed grammars as ``.dot`` text (written by the project's writer), and RoboGrammar's
    originals where they lie beside the project."""
    from glso.grammar.loader import load_grammar
    from glso.grammar.native import read_native
    from tests.conftest import APR30

    segments = read_native(Path(__file__).parent / "data" / "segments.toml")
    texts = [write_dot(load_grammar(None)), write_dot(segments)]
    return texts + [p.read_text() for p in (APR30, APR24) if p.exists()]


def test_fixture_grammars_read_whole_as_token_by_token():
    for text in _fixture_texts():
        whole = _outcome(text)
        with _token_by_token():
            by_token = _outcome(text)
        assert whole == by_token and whole[0] == "rules"


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_edited_fixture_grammars_read_whole_as_token_by_token(data):
    """A committed grammar with a few characters deleted, inserted or replaced (most edits are
    errors): the same outcome, read whole or token by token."""
    text = data.draw(st.sampled_from(_fixture_texts()[:2]))
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(text)))
        cut = data.draw(st.integers(0, 2))
        text = text[:i] + data.draw(st.sampled_from(_EDITS)) + text[i + cut :]
    whole = _outcome(text)
    with _token_by_token():
        by_token = _outcome(text)
    assert whole == by_token


# The writer


def test_written_default_grammar_reads_back_as_apr30(tmp_path):
    from glso.grammar.loader import load_grammar

    default = load_grammar(None)
    path = tmp_path / "grammar_apr30.dot"
    path.write_text(write_dot(default))
    back = read_dot(path)
    assert back.name == "grammar_apr30" and back.rules == default.rules
    assert back.content_hash == default.content_hash
    # a fixed point: the same text again, the comment line with the name aside
    assert write_dot(back).split("\n")[1:] == write_dot(default).split("\n")[1:]


def test_written_grammars_keep_node_order_across_sides():
    # R lists a new node before a kept one (a native grammar can): declaring every node up front in
    # rule order, before L mentions the kept one, keeps both sides' orders
    from glso.grammar.grammar import Grammar
    from glso.grammar.rules import RuleEdge, RuleNode, make_rule

    new = RuleNode("new", NodeAttrs(shape=Shape.CAPSULE, length=0.2), False, True)
    keep = RuleNode("keep", NodeAttrs(require_label="x"), True, True)
    joint = EdgeAttrs(type=JointType.HINGE, limits=(math.radians(-30), math.radians(45)))
    rule = make_rule("r", [new, keep], [RuleEdge("new", "keep", joint, False, True)])
    assert [n.name for n in rule.rhs.nodes] == ["new", "keep"]
    g = Grammar("g", (rule,))
    back = parse_dot(write_dot(g))
    assert back.rules == g.rules and back.content_hash == g.content_hash


unit = st.floats(0.0, 1.0, allow_nan=False)
size = st.floats(1e-3, 9.0, allow_nan=False)
label = st.text(st.characters(blacklist_characters='"\\\n\r', blacklist_categories=("Cs",)), max_size=6)


@st.composite
def node_attrs(draw) -> NodeAttrs:
    return NodeAttrs(
        label=draw(label),
        shape=draw(st.sampled_from(list(Shape))),
        length=draw(size),
        radius=draw(st.floats(1e-3, 0.9)),
        density=draw(size),
        friction=draw(st.floats(0.0, 9.0)),
        base=draw(st.booleans()),
        color=tuple(draw(unit) for _ in range(3)),
        require_label=draw(label),
    )


@st.composite
def edge_attrs(draw, id_: str = "") -> EdgeAttrs:
    from glso.grammar.graph import axis_angle_to_quat

    axis = draw(st.sampled_from([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0.5, -1, 2)]))
    lo, hi = sorted(draw(st.integers(-180, 180)) for _ in range(2))
    return EdgeAttrs(
        id=id_,
        label=draw(label),
        type=draw(st.sampled_from(list(JointType))),
        offset=draw(unit),
        joint_rot=axis_angle_to_quat(*axis, draw(st.integers(-360, 360))),
        joint_axis=draw(st.sampled_from([(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.4, 0.5)])),
        kp=draw(st.floats(0.0, 9.0)),
        kd=draw(st.floats(0.0, 0.99)),
        torque=draw(st.floats(0.0, 9.0)),
        limits=(math.radians(lo), math.radians(hi)),
        control_mode=draw(st.sampled_from(list(ControlMode))),
        scale=draw(st.floats(-5.0, 5.0)),
        mirror=draw(st.booleans()),
        color=tuple(draw(unit) for _ in range(3)),
        require_label=draw(label),
    )


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_write_then_read_gives_the_same_grammar(data):
    from glso.grammar.grammar import Grammar
    from glso.grammar.rules import RuleEdge, RuleNode, make_rule

    rules = []
    for r in range(data.draw(st.integers(1, 3))):
        sides = data.draw(st.lists(st.sampled_from(["L", "R", "both"]), min_size=1, max_size=4))
        sides[0] = "L" if sides[0] == "R" else sides[0]  # L is never empty
        nodes = [
            RuleNode(f"n{i} {r}", data.draw(node_attrs()), side != "R", side != "L")
            for i, side in enumerate(sides)
        ]
        edges = []
        for k in range(data.draw(st.integers(0, 4))):
            in_lhs = data.draw(st.booleans())
            ends = [n.name for n in nodes if (n.in_lhs if in_lhs else n.in_rhs)]
            if ends:
                tail, head = data.draw(st.sampled_from(ends)), data.draw(st.sampled_from(ends))
                attrs = data.draw(edge_attrs(f"e{k}" if data.draw(st.booleans()) else ""))
                edges.append(RuleEdge(tail, head, attrs, in_lhs, not in_lhs))
        rules.append(make_rule(f"rule-{r}", nodes, edges))
    grammar = Grammar("random", tuple(rules))
    back = parse_dot(write_dot(grammar))
    assert back.rules == grammar.rules and back.content_hash == grammar.content_hash


def test_what_dot_cannot_say_is_refused_by_name():
    from dataclasses import replace

    from glso.grammar.grammar import Grammar
    from glso.grammar.graph import Edge, Graph
    from glso.grammar.loader import load_grammar

    default = load_grammar(None)
    with pytest.raises(GrammarError, match=r"start label 'worm'.*native \.toml"):
        write_dot(Grammar("worms", default.rules, start_label="worm"))
    quoted = parse_dot(rule_text('subgraph L { a [require_label="say \\"hi\\""] } subgraph R { a }'))
    assert quoted.rules[0].lhs.nodes[0].attrs.require_label == 'say \\"hi\\"'  # the backslashes stay
    assert parse_dot(write_dot(quoted)).content_hash == quoted.content_hash
    bad = Grammar("bad", (replace(quoted.rules[0], name='a "b"'),))
    with pytest.raises(GrammarError, match=r"rule 'a \"b\"'.*cannot be written in \.dot"):
        write_dot(bad)
    rule = default.rules[2]
    edge = rule.rhs.edges[0]
    tilted = Edge(edge.tail, edge.head, replace(edge.attrs, joint_rot=(0.6, 0.1, 0.7, 0.2)))
    odd = replace(rule, rhs=Graph(list(rule.rhs.nodes), [tilted, *rule.rhs.edges[1:]], rule.rhs.name))
    with pytest.raises(GrammarError, match=r"make_body_with_legs.*no exact axis_angle"):
        write_dot(Grammar("odd", (odd,)))


def test_a_zero_rotation_keeps_the_signs_of_its_zeros():
    # axis_angle "0.5 -1 2 0" is the quaternion (1, 0, -0, 0), which the grammar hash tells from (1, 0, 0, 0)
    g = parse_dot(rule_text('subgraph L { a; b; a -> b [axis_angle="0.5 -1 2 0"] } subgraph R { a; b }'))
    assert repr(g.rules[0].lhs.edges[0].attrs.joint_rot) == "(1.0, 0.0, -0.0, 0.0)"
    assert parse_dot(write_dot(g)).content_hash == g.content_hash
