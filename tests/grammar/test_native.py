"""Tests of glso's native TOML grammar format, the default grammar and the grammar loader."""

from __future__ import annotations

import math
import textwrap

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glso.errors import GrammarError
from glso.grammar.dot import read_dot
from glso.grammar.grammar import Grammar
from glso.grammar.graph import (
    ATTR_MAX,
    ControlMode,
    EdgeAttrs,
    JointType,
    NodeAttrs,
    Shape,
    attr_value_error,
    axis_angle_to_quat,
)
from glso.grammar.loader import default_grammar, load_grammar
from glso.grammar.native import parse_native, read_native, write_native
from glso.grammar.rules import RuleEdge, RuleNode, make_rule
from tests.conftest import APR30, ORIGINALS_MARK

originals = getattr(pytest.mark, ORIGINALS_MARK)

HEADER = 'name = "t"\nversion = 1\n'
# Most grammars here are rule fixtures with no rule for the start graph; that warning is tested below.
pytestmark = pytest.mark.filterwarnings("ignore:.*no rule applies to the start graph:UserWarning")


def native(body: str) -> Grammar:
    return parse_native(HEADER + textwrap.dedent(body), path="g.toml")


def error_of(body: str, header: str = HEADER) -> str:
    with pytest.raises(GrammarError) as info:
        parse_native(header + textwrap.dedent(body), path="g.toml")
    message = str(info.value)
    assert "\n" not in message
    return message


SIMPLE_RULE = """
[[rule]]
name = "r"
nodes = [
  { name = "a", side = "both", require_label = "x" },
  { name = "b", side = "R" },
]
edges = [
  { tail = "a", head = "b", side = "R", type = "hinge" },
]
"""


# --------------------------------------------------------------------------------------------------
# Default grammar and equivalence with grammar_apr30.dot


@originals
def test_default_grammar_is_apr30():
    default = default_grammar()
    apr30 = read_dot(APR30)
    assert len(default) == 20
    assert [r.name for r in default.rules] == [r.name for r in apr30.rules]
    for mine, theirs in zip(default.rules, apr30.rules, strict=True):
        assert mine == theirs, mine.name
    assert default.content_hash == apr30.content_hash


def test_default_grammar_loads_without_shared_files():
    g = load_grammar(None)
    assert g is load_grammar()  # cached
    assert g.source == "default" and g.name == "default" and g.start_label == "robot"
    rule = g.rules[g.rule_index("make_body_with_legs")]
    assert [n.name for n in rule.rhs.nodes] == ["body", "limb_mount", "limb_link", "limb"]
    body = rule.rhs.nodes[0].attrs
    assert body == NodeAttrs(
        shape=Shape.CAPSULE, length=0.15, radius=0.045, density=3.0, require_label="body"
    )
    assert rule.rhs.edges[1].attrs.mirror
    assert rule.rhs.edges[1].attrs.joint_rot == axis_angle_to_quat(0, 1, 0, 90)


# --------------------------------------------------------------------------------------------------
# Semantics


def test_simple_rule():
    g = native(SIMPLE_RULE)
    assert g.name == "t" and g.source == "g.toml"
    rule = g.rules[0]
    assert [n.name for n in rule.lhs.nodes] == ["a"]
    assert [n.name for n in rule.rhs.nodes] == ["a", "b"]
    assert rule.common_nodes == ((0, 0),)
    assert rule.rhs.edges[0].attrs.type is JointType.HINGE


def test_components_and_overrides():
    g = native(
        """
        [components.links]
        seg = { shape = "cylinder", length = 2, radius = 0.5 }
        [components.joints]
        j = { type = "hinge", axis_angle = [0, 0, 1, 90], kp = 3, limits = [-45, 45] }

        [[rule]]
        name = "r"
        nodes = [
          { name = "a", side = "both", component = "seg", radius = 0.25, label = "q" },
          { name = "b", side = "R", component = "seg" },
        ]
        edges = [{ tail = "a", head = "b", side = "R", component = "j", kp = 4 }]
        """
    )
    rule = g.rules[0]
    a, b = (n.attrs for n in rule.rhs.nodes)
    assert a == NodeAttrs(label="q", shape=Shape.CYLINDER, length=2.0, radius=0.25)
    assert b == NodeAttrs(shape=Shape.CYLINDER, length=2.0, radius=0.5)
    e = rule.rhs.edges[0].attrs
    assert e.kp == 4.0 and e.type is JointType.HINGE
    assert e.joint_rot == axis_angle_to_quat(0.0, 0.0, 1.0, 90.0)
    assert e.limits == (math.radians(-45), math.radians(45))


def test_every_attribute():
    g = native(
        """
        [[rule]]
        name = "r"

        [[rule.nodes]]
        name = "a"
        side = "L"
        label = "l"
        require_label = "rl"
        shape = "capsule"
        length = 1.5
        radius = 0.1
        density = 2
        friction = 0.5
        base = true
        color = [0.1, 0.2, 0.3]

        [[rule.nodes]]
        name = "b"
        side = "L"

        [[rule.edges]]
        tail = "a"
        head = "b"
        side = "L"
        id = "i"
        label = "el"
        require_label = "q"
        type = "free"
        offset = 0.0
        quaternion = [0.5, 0.5, 0.5, 0.5]
        joint_axis = [1, 0, 0]
        kp = 1
        kd = 2
        torque = 3
        limits_rad = [-1, 1]
        control_mode = "velocity"
        scale = 2.5
        mirror = true
        color = [1, 1, 1]
        """
    )
    rule = g.rules[0]
    assert rule.lhs.nodes[0].attrs == NodeAttrs(
        label="l",
        require_label="rl",
        shape=Shape.CAPSULE,
        length=1.5,
        radius=0.1,
        density=2.0,
        friction=0.5,
        base=True,
        color=(0.1, 0.2, 0.3),
    )
    assert rule.lhs.edges[0].attrs == EdgeAttrs(
        id="i",
        label="el",
        require_label="q",
        type=JointType.FREE,
        offset=0.0,
        joint_rot=(0.5, 0.5, 0.5, 0.5),
        joint_axis=(1.0, 0.0, 0.0),
        kp=1.0,
        kd=2.0,
        torque=3.0,
        limits=(-1.0, 1.0),
        control_mode=ControlMode.VELOCITY,
        scale=2.5,
        mirror=True,
        color=(1.0, 1.0, 1.0),
    )


def test_array_of_tables_layout_is_equivalent():
    inline = native(SIMPLE_RULE)
    tables = native(
        """
        [[rule]]
        name = "r"
        [[rule.nodes]]
        name = "a"
        side = "both"
        require_label = "x"
        [[rule.nodes]]
        name = "b"
        side = "R"
        [[rule.edges]]
        tail = "a"
        head = "b"
        side = "R"
        type = "hinge"
        """
    )
    assert tables.content_hash == inline.content_hash


def test_name_defaults_to_file_stem(tmp_path):
    path = tmp_path / "my_rules.toml"
    path.write_text("version = 1\n" + SIMPLE_RULE)
    g = read_native(path)
    assert g.name == "my_rules" and g.source == str(path)


# --------------------------------------------------------------------------------------------------
# Round trips


@pytest.mark.parametrize("name", ["apr30", "apr24", "node_replacement"])
def test_write_parse_round_trip_dot_grammars(request, name):
    g = request.getfixturevalue(name)
    text = write_native(g)
    again = parse_native(text)
    assert again.content_hash == g.content_hash
    assert again.rules == g.rules
    assert again.name == g.name


def test_write_parse_round_trip_default():
    g = default_grammar()
    assert parse_native(write_native(g)).content_hash == g.content_hash


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
small = st.floats(-1e6, 1e6, allow_nan=False)
text = st.text(st.characters(exclude_categories=("Cs",)), max_size=8)


# Values within the ranges the readers check (glso.grammar.graph.attr_value_error).
def positive(key: str) -> st.SearchStrategy[float]:
    return st.floats(min_value=0.0, max_value=ATTR_MAX[key][0], exclude_min=True)


def nonnegative(key: str) -> st.SearchStrategy[float]:
    return st.floats(min_value=0.0, max_value=ATTR_MAX[key][0])


unit = st.floats(0.0, 1.0)
color = st.tuples(unit, unit, unit)
vec3 = st.tuples(finite, finite, finite).filter(lambda v: attr_value_error("joint_axis", v) is None)
quat = st.one_of(
    st.tuples(small, small, small, small).filter(lambda a: any(a[:3])).map(lambda a: axis_angle_to_quat(*a)),
    st.tuples(finite, finite, finite, finite),
).filter(lambda q: attr_value_error("joint_rot", q) is None)
limits = st.one_of(
    st.tuples(small, small).map(sorted).map(lambda t: (math.radians(t[0]), math.radians(t[1]))),
    st.tuples(finite, finite).map(lambda t: tuple(sorted(t))),
)
node_attrs = st.builds(
    NodeAttrs,
    label=text,
    shape=st.sampled_from(Shape),
    length=positive("length"),
    radius=positive("radius"),
    density=positive("density"),
    friction=nonnegative("friction"),
    base=st.booleans(),
    color=color,
    require_label=text,
)
edge_attrs = st.builds(
    EdgeAttrs,
    id=st.just(""),
    label=text,
    type=st.sampled_from(JointType),
    offset=unit,
    joint_rot=quat,
    joint_axis=vec3,
    kp=nonnegative("kp"),
    kd=nonnegative("kd"),
    torque=nonnegative("torque"),
    limits=limits,
    control_mode=st.sampled_from(ControlMode),
    scale=finite,
    mirror=st.booleans(),
    color=color,
    require_label=text,
)


@st.composite
def rules(draw, index: int):
    count = draw(st.integers(1, 4))
    names = draw(st.lists(text, min_size=count, max_size=count, unique=True))
    sides = draw(st.lists(st.sampled_from(["L", "R", "both"]), min_size=count, max_size=count))
    sides[0] = "both"  # L is never empty
    nodes = [RuleNode(n, draw(node_attrs), s != "R", s != "L") for n, s in zip(names, sides, strict=True)]
    edges = []
    for _ in range(draw(st.integers(0, 4))):
        side = draw(st.sampled_from(["L", "R"]))
        usable = [n.name for n in nodes if (n.in_lhs if side == "L" else n.in_rhs)]
        tail, head = draw(st.sampled_from(usable)), draw(st.sampled_from(usable))
        attrs = draw(edge_attrs)
        edges.append(RuleEdge(tail, head, attrs, side == "L", side == "R"))
    return make_rule(f"rule {index} {draw(text)}", nodes, edges)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_grammars_round_trip(data):
    count = data.draw(st.integers(1, 3))
    g = Grammar(
        data.draw(text),
        tuple(data.draw(rules(i)) for i in range(count)),
        start_label=data.draw(text.filter(bool)),
    )
    again = parse_native(write_native(g))
    assert again.content_hash == g.content_hash
    assert again.rules == g.rules
    assert again.start_label == g.start_label and again.name == g.name


# --------------------------------------------------------------------------------------------------
# Schema errors: one line, file:line: field: message


@pytest.mark.parametrize(
    ("body", "line", "what"),
    [
        # line numbers count the two HEADER lines and the leading newline of the body
        ('colour = "red"\n' + SIMPLE_RULE, 3, "(top level) / colour: unknown key 'colour'"),
        (
            SIMPLE_RULE.replace('name = "r"', 'name = "r"\nnote = 1'),
            6,
            "rule[0].note (rule 'r'): unknown key",
        ),
        (
            SIMPLE_RULE.replace('require_label = "x"', 'shap = "capsule"'),
            7,
            "rule[0].nodes[0].shap (rule 'r'): unknown key 'shap'",
        ),
        (
            SIMPLE_RULE.replace('side = "R" }', 'side = "R", length = "long" }'),
            8,
            "rule[0].nodes[1].length (rule 'r'): expected a number, got a string",
        ),
        (
            SIMPLE_RULE.replace('side = "R" }', 'side = "R", base = 1 }'),
            8,
            "expected true or false, got an integer",
        ),
        (
            SIMPLE_RULE.replace('side = "R" }', 'side = "R", color = [1, 2] }'),
            8,
            "nodes[1].color (rule 'r'): expected an array of 3 numbers",
        ),
        (
            SIMPLE_RULE.replace('side = "R" }', 'side = "R", shape = "box" }'),
            8,
            "unknown shape 'box'",
        ),
        (SIMPLE_RULE.replace('side = "R" }', 'side = "X" }'), 8, "nodes[1].side (rule 'r'): unknown"),
        (SIMPLE_RULE.replace('{ name = "b", side = "R" }', '{ name = "b" }'), 8, "missing key 'side'"),
        (
            SIMPLE_RULE.replace('{ name = "b", side = "R" }', '{ name = "a", side = "R" }'),
            8,
            "nodes[1].name (rule 'r'): duplicate node name 'a'",
        ),
        (
            SIMPLE_RULE.replace('tail = "a", head = "b"', 'tail = "a", head = "c"'),
            11,
            "edges[0].head (rule 'r'): unknown node 'c'",
        ),
        (
            SIMPLE_RULE.replace('side = "R", type', 'side = "L", type'),
            11,
            "edges[0].head (rule 'r'): node 'b' is not on side L",
        ),
        (
            SIMPLE_RULE.replace('side = "R", type', 'side = "both", type'),
            11,
            "edges[0].side (rule 'r'): unknown side 'both'",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', 'type = "ball"'),
            11,
            "edges[0].type (rule 'r'): unknown joint type 'ball'",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', "axis_angle = [0, 1, 0]"),
            11,
            "expected an array of 4 numbers",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', 'component = "nope"'),
            11,
            "edges[0].component (rule 'r'): unknown joint component 'nope'",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', "kp = nan"),
            11,
            "expected a finite number",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', "axis_angle = [0, 0, 1, 9], quaternion = [1, 0, 0, 0]"),
            11,
            "not both",
        ),
        (SIMPLE_RULE + SIMPLE_RULE, 15, "rule[1].name: duplicate rule name 'r' (already used by rule[0])"),
        (SIMPLE_RULE.replace('name = "r"\n', ""), 4, "rule[0]: missing key 'name'"),
        ("[components.links]\nseg = { shape = 1 }\n" + SIMPLE_RULE, 4, "components.links.seg.shape"),
        ("[components.joints]\nj = { offset = true }\n" + SIMPLE_RULE, 4, "expected a number"),
        ("[components.links]\nseg = { kp = 1 }\n" + SIMPLE_RULE, 4, "unknown key 'kp'"),
        ("[components]\nmotors = {}\n" + SIMPLE_RULE, 4, "components.motors: unknown key"),
        ("", None, "no rules"),
        # out-of-range values (the ranges design files are checked against)
        ("[components.links]\nseg = { length = -0.15 }\n" + SIMPLE_RULE, 4, "seg.length: must be positive"),
        ("[components.links]\nseg = { radius = 0 }\n" + SIMPLE_RULE, 4, "seg.radius: must be positive"),
        ("[components.links]\nseg = { density = -3.0 }\n" + SIMPLE_RULE, 4, "density: must be positive"),
        ("[components.links]\nseg = { friction = -1 }\n" + SIMPLE_RULE, 4, "must not be negative"),
        ("[components.links]\nseg = { color = [0, 5, 0] }\n" + SIMPLE_RULE, 4, "color: components must"),
        ("[components.joints]\nj = { offset = 5 }\n" + SIMPLE_RULE, 4, "j.offset: must be in 0..1"),
        ("[components.joints]\nj = { kp = -1 }\n" + SIMPLE_RULE, 4, "j.kp: must not be negative"),
        ("[components.joints]\nj = { axis_angle = [0, 0, 0, 90] }\n" + SIMPLE_RULE, 4, "axis (x, y, z)"),
        ("[components.joints]\nj = { quaternion = [0, 0, 0, 0] }\n" + SIMPLE_RULE, 4, "non-zero quaternion"),
        ("[components.joints]\nj = { joint_axis = [0, 0, 0] }\n" + SIMPLE_RULE, 4, "must be a non-zero axis"),
        ("[components.joints]\nj = { limits = [1, -1] }\n" + SIMPLE_RULE, 4, "j.limits: the lower limit"),
        ("[components.joints]\nj = { limits_rad = [1, -1] }\n" + SIMPLE_RULE, 4, "limits_rad: the lower"),
        (
            SIMPLE_RULE.replace('side = "R" }', 'side = "R", length = -1 }'),
            8,
            "rule[0].nodes[1].length (rule 'r'): must be positive, got -1.0",
        ),
        (
            SIMPLE_RULE.replace('type = "hinge"', "offset = 1.5"),
            11,
            "rule[0].edges[0].offset (rule 'r'): must be in 0..1",
        ),
    ],
)
def test_schema_errors(body, line, what):
    message = error_of(body)
    prefix = "g.toml: " if line is None else f"g.toml:{line}: "
    assert message.startswith(prefix), message
    assert what.replace("(top level) / ", "") in message, message


def test_rule_construction_errors_point_at_rule_name():
    body = SIMPLE_RULE.replace(
        'type = "hinge" },',
        'id = "e" },\n  { tail = "a", head = "b", side = "R", id = "e" },',
    )
    message = error_of(body)
    assert message.startswith("g.toml:5: rule[0].name (rule 'r'): "), message
    assert "used twice in R" in message


def test_edge_error_in_array_of_tables_layout():
    message = error_of(
        """
        [[rule]]
        name = "r"
        [[rule.nodes]]
        name = "a"
        side = "L"
        [[rule.edges]]
        tail = "a"
        head = "a"
        side = "L"
        torque = "big"
        """
    )
    assert message.startswith("g.toml:13: rule[0].edges[0].torque (rule 'r'): "), message


def test_version_errors():
    assert error_of(SIMPLE_RULE, header="").startswith("g.toml: (top level): missing key 'version'")
    message = error_of(SIMPLE_RULE, header="version = 2\n")
    assert message.startswith("g.toml:1: version: unsupported version 2")


def test_invalid_toml_has_line_and_column():
    message = error_of('[[rule]]\nname = "r\n', header="version = 1\n")
    assert message.startswith("g.toml:3:"), message
    assert "invalid TOML" in message


# --------------------------------------------------------------------------------------------------
# Loader


def test_loader_dispatches_on_suffix(apr30, node_replacement, tmp_path):
    assert load_grammar(apr30.source).content_hash == read_dot(apr30.source).content_hash
    path = tmp_path / "g.toml"
    path.write_text(write_native(node_replacement))
    assert load_grammar(str(path)).content_hash == node_replacement.content_hash


def test_loader_errors(tmp_path):
    with pytest.raises(GrammarError, match=r"absent\.toml: no such file$"):
        load_grammar(tmp_path / "absent.toml")
    other = tmp_path / "g.yaml"
    other.write_text("x")
    with pytest.raises(GrammarError, match=r"unknown grammar format '\.yaml'"):
        load_grammar(other)
    with pytest.raises(GrammarError, match="is a directory"):
        load_grammar(tmp_path)


def test_unusable_start_label_is_warned_about():
    from glso.errors import GrammarWarning

    with pytest.warns(GrammarWarning, match=r"g.toml:3: start: no rule applies to the start graph .*'robt'"):
        parse_native(HEADER + 'start = "robt"\n' + textwrap.dedent(SIMPLE_RULE), path="g.toml")
    usable = SIMPLE_RULE.replace('require_label = "x"', 'require_label = "robot"')
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", GrammarWarning)
        native(usable)  # a one-node "robot" left-hand side: no warning
