"""The genetic algorithm: mutations always give well-formed canonical trees (hypothesis), the
surrogate ensemble, and end-to-end runs at smoke fidelity with exact resume."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.design.encoding import vocabulary_for_grammar
from glso.design.robot import build_robot
from glso.grammar.derive import random_derivation
from glso.grammar.loader import load_grammar
from glso.records.store import Store
from glso.search.ga import (
    MUTATIONS,
    RidgeEnsemble,
    Tree,
    canonical_tree,
    is_well_formed,
    mutate,
    tree_features,
    tree_graph,
    tree_of_robot,
)
from glso.search.registry import get_method
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import size_evaluator

GRAMMAR = load_grammar(None)
VOCAB = vocabulary_for_grammar(GRAMMAR)


def grammar_tree(seed: int) -> Tree:
    derivation = random_derivation(GRAMMAR, random.Random(seed))
    return tree_of_robot(build_robot(derivation.graph), VOCAB)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10_000), mutation_seed=st.integers(0, 2**32 - 1), steps=st.integers(1, 12))
def test_mutations_give_well_formed_canonical_trees(seed, mutation_seed, steps):
    tree = grammar_tree(seed)
    rng = np.random.default_rng(mutation_seed)
    for _ in range(steps):
        out = mutate(tree, VOCAB, rng, max_links=40)
        if out is None:
            continue
        child, op = out
        assert op in MUTATIONS
        assert is_well_formed(child, VOCAB, max_links=40)
        # canonical: re-encoding the built child gives the same genome
        again, robot = canonical_tree(child.parents, child.labels, VOCAB)
        assert again == child and len(robot.links) == len(child)
        assert tree_features(child, VOCAB).shape == tree_features(tree, VOCAB).shape
        tree = child


@pytest.mark.parametrize("op", MUTATIONS)
def test_each_mutation_does_what_it_says(op):
    tree = grammar_tree(4)
    while len(tree) < 6:
        tree = grammar_tree(len(tree) + 100)
    rng = np.random.default_rng(0)
    out = mutate(tree, VOCAB, rng, max_links=40, op=op)
    assert out is not None
    child, _ = out
    if op == "add_leaf":
        assert len(child) == len(tree) + 1
    elif op == "remove_leaf":
        assert len(child) == len(tree) - 1
    elif op in ("change_link", "change_joint"):
        assert len(child) == len(tree) and child != tree
    else:
        assert len(child) > len(tree)


def test_mutations_respect_the_size_limit_and_single_links():
    single = Tree((-1,), (VOCAB.label(1, 0),))
    rng = np.random.default_rng(1)
    assert mutate(single, VOCAB, rng, op="remove_leaf") is None
    assert mutate(single, VOCAB, rng, op="change_joint") is None
    assert mutate(single, VOCAB, rng, op="duplicate_limb") is None
    assert mutate(single, VOCAB, rng, max_links=1, op="add_leaf") is None
    child, _ = mutate(single, VOCAB, rng, op="change_link")
    assert VOCAB.split(child.labels[0])[1] == 0  # the root keeps the root joint
    graph = tree_graph(child, VOCAB)
    assert graph.is_terminal()


def test_ridge_ensemble_fits_and_reports_uncertainty():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 5))
    y = x @ np.array([1.0, -2.0, 0.5, 0.0, 0.0]) + 0.01 * rng.normal(size=60)
    model = RidgeEnsemble(8, 1e-3).fit(x, y, rng)
    mean, std = model.predict(x[:5])
    assert np.allclose(mean, y[:5], atol=0.1)
    _, far_std = model.predict(10 * rng.normal(size=(5, 5)))
    assert far_std.mean() > std.mean()  # more uncertain away from the data


def test_ga_end_to_end_smoke(tmp_path):
    spec = get_method("ga")
    assert spec.counts_invalid is False
    store = Store(tmp_path / "runs.sqlite")
    options = {"pop_size": 3, "n_children": 2, "n_candidates": 12}
    result = Runner(
        store, RunConfig("ga", "flat", 6, seed=0, fidelity="smoke", threads=1, options=options)
    ).run()
    assert result.status == "done" and result.n_counted == 6
    generations = [r.info["generation"] for r in result.records]
    assert generations[0] == 0 and max(generations) >= 1
    assert any(r.info["origin"] in MUTATIONS for r in result.records)


def test_ga_resume_replays_the_same_run(tmp_path):
    options = {"pop_size": 8, "n_children": 4, "n_candidates": 40}
    config = RunConfig("ga", "flat", 30, seed=2, fidelity="smoke", threads=1, options=options)
    whole = Runner(Store(tmp_path / "a.sqlite"), config, evaluator=size_evaluator).run()
    store = Store(tmp_path / "b.sqlite")
    Runner(store, config, evaluator=size_evaluator).run(max_new=13)
    resumed = Runner(store, config, evaluator=size_evaluator).run()
    assert [r.design_hash for r in resumed.records] == [r.design_hash for r in whole.records]
    last = whole.records[-1].info
    assert last["generation"] >= 3 and "discarded_self_collision" in last
    assert all(r.info.get("pred_std") is not None for r in whole.records if r.info["generation"] >= 2)
