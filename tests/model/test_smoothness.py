"""Latent smoothness: k-NN reward agreement in a latent space (glso latent-smoothness)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import spearmanr

from glso.cli import main
from glso.design.canonical import design_hash
from glso.model.smoothness import (
    bootstrap_indices,
    duplicate_points,
    latent_smoothness,
    neighbour_weights,
    paired_difference,
    r_squared,
    spearman,
)
from glso.records.store import Store
from glso.search.runner import RunConfig, Runner


def test_neighbours_exclude_the_point_and_share_ties():
    z = np.array([[0.0], [1.0], [2.0], [10.0]])
    w = neighbour_weights(z, 1)
    assert np.allclose(w.sum(1), 1.0) and np.all(np.diag(w) == 0)
    assert w[0].tolist() == [0, 1, 0, 0] and w[1].tolist() == [0.5, 0, 0.5, 0]  # 0 and 2 tie for 1
    assert w[3].tolist() == [0, 0, 1, 0]
    # points the encoder maps to one place: all of them count, whatever their order
    same = np.array([[0.0], [0.0], [0.0], [0.0], [5.0]])
    assert neighbour_weights(same, 1)[0].tolist() == [0, 1 / 3, 1 / 3, 1 / 3, 0]
    assert duplicate_points(same) == 3
    with pytest.raises(ValueError):
        neighbour_weights(z, 4)


def test_spearman_and_r2_match_their_definitions():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 5, size=(3, 40)).astype(float)  # with ties
    b = a + rng.normal(size=a.shape)
    for i in range(3):
        assert spearman(a[i], b[i]) == pytest.approx(spearmanr(a[i], b[i]).correlation)
    assert spearman(a, b).shape == (3,)
    assert np.isnan(spearman(np.ones(5), np.arange(5.0)))
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert r_squared(y, y) == 1.0 and r_squared(np.full(4, y.mean()), y) == pytest.approx(0.0)


def test_a_space_ordered_by_reward_is_smooth_and_a_random_one_is_not():
    rng = np.random.default_rng(1)
    y = rng.uniform(4.0, 5.0, 300)
    resamples = bootstrap_indices(300, 200, rng)
    ordered = latent_smoothness(
        y[:, None] + 0.01 * rng.normal(size=(300, 1)), y, 5, resamples=resamples, rng=rng
    )
    shuffled = latent_smoothness(rng.normal(size=(300, 4)), y, 5, resamples=resamples, rng=rng)
    assert ordered.spearman > 0.95 and ordered.r2 > 0.9
    assert ordered.spearman_ci[0] <= ordered.spearman <= ordered.spearman_ci[1]
    assert abs(shuffled.spearman) < 0.2 and abs(ordered.null_mean) < 0.05 and ordered.null_sd > 0
    diff, (lo, _) = paired_difference(ordered, shuffled, y, resamples)
    assert diff > 0.7 and lo > 0.5
    same, interval = paired_difference(ordered, ordered, y, resamples)
    assert same == 0.0 and interval == (0.0, 0.0)


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    v = int(design_hash(graph)[:6], 16)
    return SimpleNamespace(reward=4.0 + (v % 89) / 89, valid=True, reason=None, physics_steps=3, inputs=None)


def test_cli_scores_the_designs_of_a_database(tmp_path, capsys):
    db = tmp_path / "s.sqlite"
    with Store(db) as store:
        for seed in (0, 1):
            config = RunConfig("random", "flat", 20, seed=seed, fidelity="smoke", threads=1)
            Runner(store, config, evaluator=fake_evaluator).run()
    main(["model", "smoothness", "--db", str(db), "--k", "3", "--boot", "50", "--json"])
    out = json.loads(capsys.readouterr().out)
    (row,) = out["models"]
    assert row["model"] == "shipped" and row["designs"] >= 20 and row["k"] == 3
    assert -1.0 <= row["spearman"] <= 1.0 and len(row["spearman_ci"]) == 2
    assert row["duplicate_latents"] >= 0
    with Store(db) as store:  # a run at another fidelity: the rewards must not be pooled
        Runner(
            store,
            RunConfig("random", "flat", 20, seed=0, fidelity="fast", threads=1),
            evaluator=fake_evaluator,
        ).run()
    main(
        [
            "model",
            "smoothness",
            "--db",
            str(db),
            "--k",
            "3",
            "--boot",
            "20",
            "--fidelity",
            "smoke",
            "--max-run",
            "1",
        ]
    )
    assert "flat: " in capsys.readouterr().out
    import sqlite3

    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as conn:
        conn.execute("PRAGMA user_version = 1")
        conn.execute("CREATE TABLE other (x)")
    for args, needle in (
        (["--db", str(db)], "choose one with --fidelity"),
        (["--db", str(foreign)], "not a glso results database"),
        (["--db", str(tmp_path / "none.sqlite")], "no such results database"),
        (["--db", str(db), "--task", "frozen"], "no valid evaluated designs on frozen"),
        (["--db", str(db), "--methods", "mcts"], "of mcts"),
        (["--db", str(db), "--task", "nope"], "unknown task 'nope'; valid tasks: flat,"),
        (["--db", str(db), "--fidelity", "nope"], "unknown fidelity 'nope'; valid fidelities: paper,"),
        (["--db", str(db), "--methods", "random,nope"], "unknown search method 'nope'; valid methods:"),
        (["--db", str(db), "--methods", "random,,mcts"], "--methods 'random,,mcts': an empty item"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(["model", "smoothness", *args])
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1
