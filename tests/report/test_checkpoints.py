"""Re-scored bests at evaluation checkpoints (glso report --rescore-at): glso.report.checkpoints."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from glso.errors import GlsoError
from glso.records.store import Store
from glso.report.checkpoints import AtSpec, RunScores, best_at, checkpoint_rows, parse_at
from glso.report.report import build_report, incumbent_hashes
from tests.report.test_report import Calls, _study, luck

METHODS = ("glso", "glso-turbo", "mcts", "random")


def test_parse_at_reads_one_count_or_counts_per_method():
    assert parse_at(None) == AtSpec() and not parse_at(None)
    assert parse_at("100") == AtSpec(100) and parse_at(" 100 ").of("mcts") == 100
    spec = parse_at("glso-turbo=100, glso=50", METHODS)
    assert (spec.of("glso"), spec.of("glso-turbo"), spec.of("mcts")) == (50, 100, None)
    assert str(spec) == "glso=50,glso-turbo=100" and parse_at(str(spec), METHODS) == spec
    spec = parse_at("glso=100,default=20", METHODS)
    assert (spec.of("glso"), spec.of("random")) == (100, 20) and parse_at(str(spec), METHODS) == spec
    for text, words in (
        ("0", "positive number of evaluations"),
        ("50,100", "got '50,100'"),
        ("glso=100,50", "got '50'"),
        ("glso=x", "got 'x'"),
        ("nosuch=3", "unknown method 'nosuch'"),
        ("glso=1,glso=2", "glso is named twice"),
        ("default=1,default=2", "default is named twice"),
    ):
        with pytest.raises(GlsoError, match=words) as info:
            parse_at(text, METHODS)
        assert info.value.fields == ("rescore_at",)


def test_best_at_is_the_curve_s_best_design_at_k(tmp_path):
    db = tmp_path / "g.sqlite"
    runs = _study(db, methods=("random", "mcts"), seeds=(0, 1), budget=8)
    with Store(db) as store:
        for rid in runs:
            records = store.records(rid)
            hashes = incumbent_hashes(records)
            assert len(hashes) == 8
            for k in range(1, 9):
                best = best_at(records, k)
                assert (None if best is None else best.design_hash) == hashes[k - 1]
                if best is not None:  # among the first k counted records, the highest reward
                    first = [r for r in records if r.counted][:k]
                    assert best.reward == max(r.reward for r in first if r.valid)
            assert best_at(records, 9) is None  # the run made only 8


def test_checkpoint_rows_pair_by_seed_against_the_reference_after_k_and_final():
    ref = {
        s: RunScores(200, final, {100: at})
        for s, (final, at) in enumerate([(5.0, 4.8), (5.2, 5.0), (4.9, 4.7)])
    }
    other = {
        0: RunScores(200, 5.4, {100: 5.1}),
        1: RunScores(200, 5.5, {100: 5.3}),
        2: RunScores(200, 5.0, {100: 4.95}),
    }
    other[3] = RunScores(150, 4.0, {100: 4.2})  # a seed the reference lacks: in the mean, in no pair
    where = {"task": "flat", "run_fidelity": "fast", "fidelity": "paper"}
    rows = checkpoint_rows(where, {"glso": ref, "glso-turbo": other}, "glso", seed=0)
    mine = {r["series"]: r for r in rows}
    assert set(mine) == {"glso", "glso-turbo"} and all(r["at"] == 100 for r in rows)
    assert mine["glso"]["mean"] == pytest.approx(np.mean([4.8, 5.0, 4.7])) and mine["glso"]["runs"] == 3
    assert mine["glso"].get("same_pairs") is None  # the reference is not paired with itself
    t = mine["glso-turbo"]
    assert t["runs"] == 4 and t["mean"] == pytest.approx(np.mean([5.1, 5.3, 4.95, 4.2]))
    assert t["same_pairs"] == 3 and t["same_mean_difference"] == pytest.approx(np.mean([-0.3, -0.3, -0.25]))
    assert t["final_pairs"] == 3 and t["final_mean_difference"] == pytest.approx(np.mean([-0.1, -0.1, -0.05]))
    assert (t["final_wins"], t["final_ties"], t["final_losses"]) == (0, 0, 3)
    assert t["final_sign_p_other"] == pytest.approx(0.125) and t["final_sign_p"] == pytest.approx(1.0)
    assert t["ci_low"] <= t["mean"] <= t["ci_high"]
    # a seed whose runs made different numbers of evaluations is not a pair
    other[2] = RunScores(199, 5.0, {100: 4.95})
    assert checkpoint_rows(where, {"glso": ref, "glso-turbo": other}, "glso")[1]["final_pairs"] == 2
    assert checkpoint_rows(where, {"glso": ref, "glso-turbo": other}, None)[1].get("final_pairs") is None


def test_report_scores_the_best_design_after_k_and_tables_it(tmp_path, capsys):
    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    runs = _study(db, methods=("random", "mcts"), seeds=(0, 1, 2), budget=8)
    calls = Calls()
    with Store(db) as store:
        records = {rid: store.records(rid) for rid in runs}
        build_report(store, out, video=False, image=False, series_designs=False, rescore=[0, 1],
                     rescore_at="mcts=3,default=4", reference="random", evaluator=calls)  # fmt: skip
    expected = {}
    for rid, run in runs.items():
        k = 3 if run.method == "mcts" else 4
        then = best_at(records[rid], k)
        scored = {h for h, _, _ in calls}
        assert then.design_hash in scored  # scored whether or not it is the run's best
        rewards = [v for v in (luck(then.design_hash, s) for s in (0, 1)) if v is not None]
        expected.setdefault(run.series, {})[run.seed] = (k, np.mean(rewards) if rewards else None)
    episodes = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    tags = {(int(r["run"]), r["design_hash"]): r["selected"] for r in episodes}
    for rid, run in runs.items():
        k = 3 if run.method == "mcts" else 4
        assert f"at{k}" in tags[(rid, best_at(records[rid], k).design_hash)].split("+")
    rows = list(csv.DictReader((out / "rescore-at.csv").open()))
    assert {(r["series"], r["at"]) for r in rows} == {("mcts", "3"), ("random", "4")}
    for r in rows:
        values = [v for _, v in expected[r["series"]].values() if v is not None]
        assert float(r["mean"]) == pytest.approx(np.mean(values), abs=1e-6) and int(r["runs"]) == len(values)
    mcts = next(r for r in rows if r["series"] == "mcts")
    assert mcts["reference"] == "random" and mcts["same_pairs"] == "0"  # random has no checkpoint at 3
    assert int(mcts["final_pairs"]) >= 1
    text = (out / "report.md").read_text()
    assert "Best designs after K evaluations, scored again (--rescore-at mcts=3,default=4)" in text
    assert text.index("Best designs after K evaluations") < text.index("Head to head: ")
    # without --rescore-at, no such file or table; without --rescore, the option is refused
    with Store(db) as store:
        build_report(store, tmp_path / "plain", video=False, image=False, series_designs=False,
                     rescore=[0, 1], evaluator=calls)  # fmt: skip
        assert not (tmp_path / "plain" / "rescore-at.csv").exists()
        with pytest.raises(GlsoError, match="apply only with rescore"):
            build_report(store, tmp_path / "no", video=False, image=False, rescore_at="4")
    from glso.cli import main

    base = ["report", "--db", str(db), "--no-video", "--no-series-designs", "--rescore", "1"]
    for args, words in ((["--rescore-at", "0"], "--rescore-at"), (["--rescore-at", "nosuch=2"], "nosuch")):
        target = tmp_path / f"bad-{args[1]}"
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            main([*base, "-o", str(target), *args])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and words in err and len(err.strip().splitlines()) == 1, err
        assert not target.exists()
