"""RoboGrammar's showcase designs in the library (``glso.grammar.showcase``)."""

from __future__ import annotations

import pytest

from glso.design.canonical import robot_hash
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.grammar.derive import derive
from glso.grammar.showcase import SHOWCASE, showcase_graph
from tests.conftest import README_SEQUENCES


def test_the_sequences_are_robogrammars_readme_ones():
    assert {name: list(rules) for name, rules in SHOWCASE.items()} == README_SEQUENCES


@pytest.mark.parametrize(("name", "links"), [("flat", 18), ("ridged", 17), ("frozen", 14), ("gap", 20)])
def test_each_derives_a_complete_design_of_its_size(name, links):
    graph = showcase_graph(name)
    assert graph.is_terminal()
    robot = build_robot(graph)
    assert robot.is_complete() and len(robot.links) == links


@pytest.mark.parametrize("name", sorted(README_SEQUENCES))
def test_the_default_grammar_derives_the_designs_of_robogrammars_grammar(apr30, name):
    original = build_robot(derive(apr30, README_SEQUENCES[name]))
    assert robot_hash(build_robot(showcase_graph(name))) == robot_hash(original)
    assert robot_hash(build_robot(showcase_graph(name, apr30))) == robot_hash(original)


def test_an_unknown_name_is_a_one_line_error():
    with pytest.raises(GlsoError, match="showcase design 'hill': expected one of flat, ridged, frozen, gap"):
        showcase_graph("hill")
