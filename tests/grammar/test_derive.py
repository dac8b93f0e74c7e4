"""Rule sequences, random derivation, and both shared grammars."""

from __future__ import annotations

import random

import pytest

from glso.design.robot import build_robot
from glso.errors import DerivationError
from glso.grammar.derive import MAX_DEPTH, derive, random_derivation, random_walk
from tests.conftest import README_SEQUENCES


@pytest.mark.parametrize("task", sorted(README_SEQUENCES))
def test_readme_sequences_rebuild_terminal_designs(apr30, task):
    graph = derive(apr30, README_SEQUENCES[task])
    assert graph.is_terminal()
    robot = build_robot(graph)
    assert robot.is_complete()


def test_readme_ridged_design_has_the_documented_size(apr30):
    # RoboGrammar's mirrored legs: 10 graph nodes instantiate 17 links.
    graph = derive(apr30, README_SEQUENCES["ridged"])
    assert len(graph.nodes) == 10
    assert len(build_robot(graph).links) == 17


def test_inapplicable_rule_names_step_and_rule(apr30):
    with pytest.raises(DerivationError, match=r"step 1: rule 5 \(end_limb\) has no applicable match"):
        derive(apr30, [0, 5])
    with pytest.raises(DerivationError, match="step 0: rule index 99 is out of range"):
        derive(apr30, [99])


def test_random_derivation_is_seeded(apr30):
    a = [random_derivation(apr30, random.Random(7)).rules for _ in range(3)]
    b = [random_derivation(apr30, random.Random(7)).rules for _ in range(3)]
    assert a == b
    rng = random.Random(1)
    seqs = {random_derivation(apr30, rng).rules for _ in range(20)}
    assert len(seqs) > 10


def test_random_walk_respects_depth_and_derivations_replay(apr30):
    rng = random.Random(3)
    for _ in range(50):
        walk = random_walk(apr30, rng, max_depth=10)
        assert len(walk.rules) <= 10
        d = random_derivation(apr30, rng)
        assert len(d.rules) <= MAX_DEPTH and d.graph.is_terminal()
        assert derive(apr30, d.rules).nodes == d.graph.nodes


@pytest.mark.parametrize("name", ["apr30", "apr24"])
def test_both_shared_grammars_derive_1000_designs(request, name):
    grammar = request.getfixturevalue(name)
    assert len(grammar.rules) == 20
    rng = random.Random(0)
    links = []
    for _ in range(1000):
        d = random_derivation(grammar, rng)
        assert d.graph.is_terminal()
        robot = build_robot(d.graph)
        assert robot.is_complete()
        links.append(len(robot.links))
    assert max(links) > 10  # the grammar reaches legged designs


def test_default_grammar_builds_the_same_robots_as_apr30(apr30):
    from glso.design.canonical import robot_hash
    from glso.grammar.loader import load_grammar

    default = load_grammar(None)
    assert [r.name for r in default.rules] == [r.name for r in apr30.rules]
    rng = random.Random(2024)
    for _ in range(300):
        d = random_derivation(apr30, rng)
        ours = derive(default, d.rules)
        assert [n.attrs for n in ours.nodes] == [n.attrs for n in d.graph.nodes]
        assert [(e.tail, e.head, e.attrs) for e in ours.edges] == [
            (e.tail, e.head, e.attrs) for e in d.graph.edges
        ]
        assert robot_hash(build_robot(ours)) == robot_hash(build_robot(d.graph))
        assert build_robot(ours).links == build_robot(d.graph).links
