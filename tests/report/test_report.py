"""Reports: curves, the best-reward table at fixed budgets and the best design files."""

from __future__ import annotations

import csv
import os
from types import SimpleNamespace

import numpy as np
import pytest

from glso.design.canonical import design_hash
from glso.records.store import Store
from glso.report.plots import band, best_so_far
from glso.report.report import build_report
from glso.search.runner import RunConfig, Runner


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    v = int(design_hash(graph)[:6], 16)
    return SimpleNamespace(reward=4.0 + (v % 89) / 89, valid=True, reason=None, physics_steps=3, inputs=None)


def test_best_so_far_and_band():
    assert best_so_far([None, 4.0, 3.9, None, 4.5, 4.1]) == pytest.approx(
        [np.nan, 4.0, 4.0, 4.0, 4.5, 4.5], nan_ok=True
    )
    x, mean, lo, hi, n = band([np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0])])
    assert list(x) == [1, 2, 3] and list(n) == [2, 2, 1]
    assert mean == pytest.approx([2.0, 3.0, 3.0]) and lo == pytest.approx([1.0, 2.0, 3.0])
    assert hi == pytest.approx([3.0, 4.0, 3.0])


def test_report_files(tmp_path):
    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for seed, budget in ((0, 52), (1, 55)):  # reaches the 50-evaluation column
            Runner(
                store,
                RunConfig("random", "flat", budget, seed=seed, fidelity="smoke", threads=1),
                evaluator=fake_evaluator,
            ).run()
        Runner(store, RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1)).run()  # real sims
        result = build_report(store, tmp_path / "report", video=True)
    out = tmp_path / "report"
    assert result.markdown == out / "report.md" and (out / "flat-smoke.png").stat().st_size > 1000
    md = result.markdown.read_text()
    assert "## flat (smoke fidelity)" in md and "![best so far on flat](flat-smoke.png)" in md
    # seed 0 ran twice (52 and 4 evaluations): the table counts seeds, with each seed's longest run
    assert "| random | 2 |" in md and "## Runs" in md and "anytime, 1-55 |" in md
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert rows[0]["anytime_evals"] == "55" and float(rows[0]["anytime_mean"]) > 4.0
    assert "evals to random's best |" in md and rows[0]["seeds_reaching_random"] != ""
    assert (
        rows[0]["series"] == "random"
        and rows[0]["best_at_50_mean"] != ""
        and rows[0]["best_at_100_mean"] == ""
    )
    best = out / "best" / "flat-smoke"
    assert (best / "best.json").is_file() and (best / "best.xml").is_file()
    assert "Best design of each series:" in md and "| random | " in md.split("Best design of each series:")[1]
    mine = best / "series" / "random"
    assert (mine / "best.json").is_file() and (mine / "best.xml").is_file()
    files = result.best_files["flat-smoke"]
    if files.get("video") is None:  # no headless OpenGL, or the best design came from the fake evaluator
        assert files["warnings"]
    else:
        assert (best / "best.mp4").stat().st_size > 0 and (best / "best.png").is_file()


def test_report_cli_columns(tmp_path, capsys):
    """``glso report --at`` picks the table's evaluation counts; a bad list is a one-line error."""
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        Runner(
            store,
            RunConfig("random", "flat", 12, seed=0, fidelity="smoke", threads=1),
            evaluator=fake_evaluator,
        ).run()
    main(["report", "--db", str(db), "-o", str(tmp_path / "r"), "--no-video", "--at", "5,10"])
    md = (tmp_path / "r" / "report.md").read_text()
    assert "| series | seeds | 5 evals | 10 evals | final (evals) |" in md
    rows = list(csv.DictReader((tmp_path / "r" / "summary.csv").open()))
    assert rows[0]["best_at_10_mean"] != "" and "best_at_50_mean" not in rows[0]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--db", str(db), "-o", str(tmp_path / "r2"), "--at", "10,5"])
    assert exit_info.value.code != 0
    err = capsys.readouterr().err
    assert "--at" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_head_to_head_pairs_seeds_at_equal_evaluation_counts():
    from glso.report.report import Group, RunCurve, default_reference, head_to_head

    def rc(seed, curve):
        return RunCurve(SimpleNamespace(seed=seed), np.asarray(curve, dtype=float), None)

    group = Group("flat", "fast")
    group.series["glso[default_vae.pt]"] = [rc(0, [4.0, 4.5, 4.9]), rc(1, [4.0, 4.2]), rc(2, [4.1])]
    group.series["random"] = [rc(0, [4.0, 4.6, 4.6, 4.7]), rc(1, [4.2, 4.2, 5.0])]  # no seed 2
    group.series["glso[nopred.pt]"] = [rc(1, [4.2])]
    assert default_reference(group) == "glso[default_vae.pt]"
    rows = {r["series"]: r for r in head_to_head(group, "glso[default_vae.pt]")}
    # seed 0 at 3 evaluations: 4.9 vs 4.6 (win); seed 1 at 2: 4.2 vs 4.2 (tie, its later 5.0 unseen)
    assert rows["random"]["seeds"] == 2 and rows["random"]["at"] == 2
    assert (rows["random"]["wins"], rows["random"]["ties"], rows["random"]["losses"]) == (1, 1, 0)
    assert rows["random"]["mean_difference"] == pytest.approx((0.3 + 0.0) / 2)
    # seed 1 at 1 evaluation: 4.0 vs 4.2 (loss)
    assert (rows["glso[nopred.pt]"]["losses"], rows["glso[nopred.pt]"]["at"]) == (1, 1)
    assert rows["glso[nopred.pt]"]["mean_difference"] == pytest.approx(-0.2)
    # anytime over the same counts: seed 0 mean(4.0, 4.5, 4.9) - mean(4.0, 4.6, 4.6) = 0.2 / 3 (win),
    # seed 1 mean(4.0, 4.2) - mean(4.2, 4.2) = -0.1 (loss): equal best rewards, found later
    r = rows["random"]
    assert (r["anytime_wins"], r["anytime_ties"], r["anytime_losses"]) == (1, 0, 1)
    assert r["anytime_mean_difference"] == pytest.approx((0.2 / 3 - 0.1) / 2)
    assert rows["glso[nopred.pt]"]["anytime_losses"] == 1
    assert head_to_head(group, "ga") == []
    plain = Group("flat", "fast", {"random": group.series["random"]})
    assert default_reference(plain) is None


def test_anytime_score_and_budget():
    from glso.report.report import Group, RunCurve, anytime_budget, anytime_score, table_rows

    curve = np.array([4.0, 4.0, 4.6, 4.6, 5.0])
    assert anytime_score(curve, 5) == pytest.approx((4.0 + 4.0 + 4.6 + 4.6 + 5.0) / 5)
    assert anytime_score(curve, 2) == pytest.approx(4.0)
    assert np.isnan(anytime_score(curve, 6))  # shorter than the window
    assert np.isnan(anytime_score(np.array([np.nan, 4.0, 5.0]), 3))  # no reward at first: undefined
    group = Group("flat", "fast")
    assert anytime_budget(group) is None
    group.series["a"] = [RunCurve(SimpleNamespace(seed=0), np.full(7, 4.5), None)]
    group.series["b"] = [RunCurve(SimpleNamespace(seed=0), np.array([4.0, 4.0, 5.0]), None)]
    assert anytime_budget(group) == 7
    rows = {r["series"]: r for r in table_rows(group, (2, 5))}
    assert rows["a"]["anytime_at"] == 7 and rows["a"]["anytime"] == pytest.approx([4.5])
    assert rows["b"]["anytime"] == []  # b stopped before 7 evaluations


def test_evaluations_to_reach_random_search():
    from glso.report.report import Group, RunCurve, evaluations_to_reach, random_level, table_rows

    assert evaluations_to_reach(np.array([4.0, 4.1, 4.3, 4.3]), 4.2) == 3
    assert evaluations_to_reach(np.array([4.0, 4.1]), 4.2) is None
    group = Group("flat", "fast")
    assert random_level(group) is None
    group.series["random"] = [
        RunCurve(SimpleNamespace(seed=0), np.array([4.0, 4.1, 4.2, 4.2]), None),
        RunCurve(SimpleNamespace(seed=1), np.array([4.0, 4.0, 4.4]), None),
    ]
    group.series["glso"] = [
        RunCurve(SimpleNamespace(seed=0), np.array([4.1, 4.5]), None),
        RunCurve(SimpleNamespace(seed=1), np.array([4.0, 4.2, 4.25]), None),
    ]
    level, n = random_level(group)
    assert n == 3 and level == pytest.approx((4.2 + 4.4) / 2)  # both random seeds at 3 evaluations
    rows = {r["series"]: r for r in table_rows(group, (2,))}
    assert rows["glso"]["to_random"] == [2, None] and rows["random"]["to_random"] == [None, 3]
    assert rows["glso"]["to_reference"] == [] and rows["glso"]["reference_level"] is None


def test_evaluations_to_reach_the_reference_series():
    from glso.report.report import Group, RunCurve, curve_table_markdown, series_level, table_rows

    group = Group("flat", "fast")
    group.series["glso"] = [
        RunCurve(SimpleNamespace(seed=0), np.array([4.0, 4.2, 4.6, 4.8]), None),
        RunCurve(SimpleNamespace(seed=1), np.array([4.0, 4.4, 4.4, 4.4, 4.9]), None),
    ]
    group.series["glso-turbo"] = [
        RunCurve(SimpleNamespace(seed=0), np.array([4.7, 4.7, 4.9]), None),
        RunCurve(SimpleNamespace(seed=1), np.array([4.1, 4.3, 4.5, 4.55]), None),
    ]
    assert series_level(group, "nothing") is None and series_level(group, None) is None
    level, n = series_level(group, "glso")
    assert n == 4 and level == pytest.approx((4.8 + 4.4) / 2)  # both glso seeds at 4 evaluations
    rows = {r["series"]: r for r in table_rows(group, (2,), reference="glso")}
    assert rows["glso-turbo"]["to_reference"] == [1, None]  # 4.7 >= 4.6 at once; 4.55 never reaches it
    assert rows["glso"]["to_reference"] == [] and rows["glso"]["reference"] == "glso"
    lines = curve_table_markdown(list(rows.values()), (2,))
    assert lines[0].endswith("| evals to glso's best |")
    assert lines[2].endswith("| - |") and lines[3].endswith("| 1 (1/2) |")
    assert any("4.6000, that series' best after 4 evaluations" in line for line in lines)


def test_report_reference_option(tmp_path, capsys):
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for options in ({}, {"max_depth": 20}):
            for seed in (0, 1):
                config = RunConfig(
                    "random", "flat", 6, seed=seed, fidelity="smoke", threads=1, options=options
                )
                Runner(store, config, evaluator=fake_evaluator).run()
    main(["report", "--db", str(db), "-o", str(tmp_path / "r"), "--no-video", "--at", "5",
          "--reference", "random"])  # fmt: skip
    md = (tmp_path / "r" / "report.md").read_text()
    assert "Head to head: random against each series" in md
    assert "| random(max_depth=20) | 2 | 6 |" in md
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--db", str(db), "-o", str(tmp_path / "r2"), "--reference", "mcts"])
    assert exit_info.value.code != 0
    err = capsys.readouterr().err
    assert (
        "--reference 'mcts'" in err and "random(max_depth=20)" in err and len(err.strip().splitlines()) == 1
    )


def test_report_columns_default_to_fractions_of_the_budget(tmp_path, capsys):
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        Runner(
            store,
            RunConfig("random", "flat", 8, seed=0, fidelity="smoke", threads=1),
            evaluator=fake_evaluator,
        ).run()
    main(["report", "--db", str(db), "-o", str(tmp_path / "r"), "--no-video", "--no-series-designs"])
    md = (tmp_path / "r" / "report.md").read_text()
    assert "| series | seeds | 2 evals | 4 evals | 8 evals | final (evals) |" in md
    header = (tmp_path / "r" / "summary.csv").read_text().splitlines()[0]
    assert "best_at_2_mean,best_at_4_mean,best_at_8_mean" in header


def luck(digest, seed):
    """A design's re-scored episode: its fake reward plus luck that differs by design and seed, or
    None (invalid) for some (design, seed) pairs."""
    v = int(digest[:6], 16)
    if (v + seed) % 5 == 0:
        return None
    return 4.0 + (v % 89) / 89 + 0.05 * ((v * 7 + seed * 13) % 11) / 11 - 0.02


def seeded_evaluator(calls):
    def evaluate(graph, task, fidelity, seed, threads, policy):
        calls.append(seed)
        reward = luck(design_hash(graph), seed)
        return SimpleNamespace(
            reward=reward, valid=reward is not None, reason=None, physics_steps=3, inputs=None
        )

    return evaluate


def test_rescore_scores_each_runs_best_design_again_and_caches_it(tmp_path):
    from glso.report.rescore import load_cache

    db, out, seeds = tmp_path / "g.sqlite", tmp_path / "r", [0, 1, 2, 3]
    with Store(db) as store:
        for method, task, seed in [(m, "flat", s) for m in ("random", "mcts") for s in (0, 1, 2)] + [
            ("random", "frozen", 0)
        ]:
            config = RunConfig(method, task, 6, seed=seed, fidelity="smoke", threads=1)
            Runner(store, config, evaluator=fake_evaluator).run()
        unfinished = RunConfig("random", "flat", 50, seed=7, fidelity="smoke", threads=1)
        Runner(store, unfinished, evaluator=fake_evaluator).run(max_new=3)  # still running: not re-scored
        calls: list[int] = []
        result = build_report(
            store,
            out,
            video=False,
            image=False,
            reference="mcts",
            rescore=seeds,
            evaluator=seeded_evaluator(calls),
        )
        runs = {r.id: r for r in store.list_runs()}
    rows = list(csv.DictReader((out / "rescore.csv").open()))
    designs = {(r["task"], r["design_hash"]) for r in rows}  # a design best in two runs of a task: once
    assert len(rows) == 7 and len(calls) == len(seeds) * len(designs)
    again = {}
    for row in rows:
        run = runs[int(row["run"])]
        assert float(row["recorded"]) == pytest.approx(run.best_reward)
        episodes = [luck(row["design_hash"], s) for s in seeds]
        valid = [e for e in episodes if e is not None]
        assert row["again_valid"] == str(len(valid)) and row["again_seeds"] == "4"
        assert float(row["again_mean"]) == pytest.approx(np.mean(valid), abs=1e-6)
        assert float(row["again_std"]) == pytest.approx(np.std(valid, ddof=1), abs=1e-6)
        again[(row["task"], row["series"], run.seed)] = np.mean(valid)
    md = result.markdown.read_text()
    flat, frozen = md.split("## flat (smoke fidelity)")[1], md.split("## frozen (smoke fidelity)")[1]
    flat = flat.split("\n## ")[0]
    assert flat.index("Best designs scored again") < flat.index("Head to head")
    table = flat.split("Best designs scored again")[1].split("\n\n")[1].splitlines()
    assert table[0].startswith("| series | runs | recorded best | again | recorded - again |")
    diffs = [again[("flat", "mcts", s)] - again[("flat", "random", s)] for s in (0, 1, 2)]
    (random_row,) = [line for line in table if line.startswith("| random |")]
    cells = [c.strip() for c in random_row.strip("|").split("|")]
    assert cells[1] == "3" and cells[7:10] == ["3", str(sum(d > 0 for d in diffs)), "0"]
    assert cells[10] == str(sum(d < 0 for d in diffs)) and float(cells[11]) == pytest.approx(
        np.mean(diffs), abs=1e-4
    )
    recorded = [
        runs[int(r["run"])].best_reward for r in rows if r["task"] == "flat" and r["series"] == "random"
    ]
    assert cells[2].startswith(f"{np.mean(recorded):.4f}")
    # frozen has no mcts run: its table has no paired columns
    frozen_table = frozen.split("Best designs scored again")[1].split("\n\n")[1].splitlines()
    assert "paired" not in frozen_table[0] and frozen_table[2].startswith("| random | 1 |")
    unfinished_only = tmp_path / "u.sqlite"
    with Store(unfinished_only) as store:  # no finished run: no table at all
        Runner(
            store,
            RunConfig("random", "flat", 50, seed=7, fidelity="smoke", threads=1),
            evaluator=fake_evaluator,
        ).run(max_new=3)
        md_u = build_report(
            store, tmp_path / "u", video=False, image=False, rescore=seeds, evaluator=seeded_evaluator([])
        )
    assert "Best designs scored again" not in md_u.markdown.read_text()
    # a second report evaluates nothing new, even after a killed writer left half a line
    (out / "rescore.jsonl").open("a").write('{"task": "flat", "fid')
    more: list[int] = []
    with Store(db) as store:
        build_report(store, out, video=False, image=False, rescore=seeds, evaluator=seeded_evaluator(more))
        assert more == []
        build_report(
            store, out, video=False, image=False, rescore=[*seeds, 9], evaluator=seeded_evaluator(more)
        )
        assert more and set(more) == {9}  # only the new seed
        build_report(
            store, out, video=False, image=False, rescore=seeds, threads=2, evaluator=seeded_evaluator(more)
        )
        assert more.count(0) == len(designs)  # other threads: other episodes
    assert len(load_cache(out / "rescore.jsonl")) == len(calls) + len(more)


def test_rescore_leaves_out_a_design_that_fails_with_a_warning(tmp_path):
    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for seed in (0, 1):
            Runner(
                store,
                RunConfig("random", "flat", 4, seed=seed, fidelity="smoke", threads=1),
                evaluator=fake_evaluator,
            ).run()
        runs = store.list_runs()
        bad = store.records(runs[0].id)
        doomed = max((r for r in bad if r.counted), key=lambda r: r.reward).design_hash

        def evaluator(graph, task, fidelity, seed, threads, policy):
            if design_hash(graph) == doomed:
                raise RuntimeError("the simulator fell over")
            return seeded_evaluator([])(graph, task, fidelity, seed, threads, policy)

        result = build_report(
            store, tmp_path / "r", video=False, image=False, rescore=[0, 1], evaluator=evaluator
        )
    assert any("rescore: " in w and "the simulator fell over" in w for w in result.warnings)
    rows = list(csv.DictReader((tmp_path / "r" / "rescore.csv").open()))
    assert [r["run"] for r in rows] == [str(runs[1].id)]


def test_report_rescore_cli_runs_real_episodes(tmp_path, capsys):
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        Runner(store, RunConfig("random", "flat", 2, seed=0, fidelity="smoke", threads=1)).run()
    main(
        [
            "report",
            "--db",
            str(db),
            "-o",
            str(tmp_path / "r"),
            "--no-video",
            "--rescore",
            "2",
            "--threads",
            "1",
        ]
    )
    (row,) = list(csv.DictReader((tmp_path / "r" / "rescore.csv").open()))
    assert row["again_seeds"] == "2" and "rescore:" in capsys.readouterr().err


def _study(db, methods=("random", "mcts"), seeds=(0, 1, 2), budget=8):
    with Store(db) as store:
        for method in methods:
            for seed in seeds:
                config = RunConfig(method, "flat", budget, seed=seed, fidelity="smoke", threads=1)
                Runner(store, config, evaluator=fake_evaluator).run()
        return {r.id: r for r in store.list_runs()}


class Calls(list):
    """A seeded evaluator that records (design hash, fidelity, seed) of each episode."""

    def __call__(self, graph, task, fidelity, seed, threads, policy):
        self.append((design_hash(graph), fidelity, seed))
        reward = luck(design_hash(graph), seed)
        if reward is None:
            return SimpleNamespace(reward=None, valid=False, reason="unstable", physics_steps=3, inputs=None)
        reward += 0.5 if fidelity == "fast" else 0.0
        return SimpleNamespace(reward=reward, valid=True, reason=None, physics_steps=3, inputs=None)


def test_rescore_top_designs_per_method_write_one_row_per_episode(tmp_path):
    from glso.report.report import RESCORE_COLUMNS
    from glso.report.rescore import EPISODE_COLUMNS

    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    runs = _study(db)
    calls = Calls()
    with Store(db) as store:
        records = {rid: store.records(rid) for rid in runs}
        build_report(store, out, video=False, image=False, series_designs=False, rescore=[0, 1],
                     rescore_top="mcts=3,default=1", evaluator=calls)  # fmt: skip
    with (out / "rescore.csv").open() as fh:
        assert tuple(next(csv.reader(fh))) == RESCORE_COLUMNS  # today's per-run file, unchanged
    rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    assert tuple(rows[0]) == EPISODE_COLUMNS
    for rid, run in runs.items():
        mine = [r for r in rows if r["run"] == str(rid)]
        ranks = sorted({int(r["rank"]) for r in mine})
        assert ranks == ([1, 2, 3] if run.method == "mcts" else [1])
        ordered = sorted({(int(r["rank"]), r["design_hash"], float(r["recorded"])) for r in mine})
        assert len({h for _, h, _ in ordered}) == len(ordered)  # distinct designs
        assert [rec for _, _, rec in ordered] == sorted((rec for _, _, rec in ordered), reverse=True)
        best = max((r for r in records[rid] if r.counted), key=lambda r: r.reward)
        assert ordered[0][1] == best.design_hash and ordered[0][2] == pytest.approx(best.reward, abs=1e-6)
        for r in mine:
            assert (r["task"], r["series"], r["seed"]) == ("flat", run.series, str(run.seed))
            assert r["run_fidelity"] == r["fidelity"] == "smoke"
            expected = luck(r["design_hash"], int(r["mppi_seed"]))
            if expected is None:  # an invalid episode: no reward, and why
                assert (r["valid"], r["reward"], r["reason"]) == ("0", "", "unstable")
            else:
                assert r["valid"] == "1" and float(r["reward"]) == pytest.approx(expected, abs=1e-6)
        assert len(mine) == 2 * len(ordered)
    distinct = {(r["design_hash"], r["mppi_seed"]) for r in rows}
    assert len(calls) == len(distinct)  # a design shared by two runs is evaluated once per seed
    md = (out / "report.md").read_text()
    assert "--rescore-top mcts=3,default=1" in md and "best of top [95% CI]" in md
    summary = list(csv.DictReader((out / "rescore-summary.csv").open()))
    assert {r["series"]: r["top"] for r in summary} == {"mcts": "3", "random": "1"}
    assert (out / "flat-smoke-rescore.png").is_file()


def test_rescore_fidelity_is_part_of_the_cache_key_and_old_cache_lines_still_count(tmp_path):
    import json

    from glso.report.rescore import KEY_FIELDS, load_cache, mujoco_version, run_sim_version

    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    runs = _study(db, methods=("random",), seeds=(0,))
    (run,) = runs.values()
    # a line as reports before --rescore-fidelity wrote them (no reason field)
    with Store(db) as store:
        best = max((r for r in store.records(run.id) if r.counted), key=lambda r: r.reward)
    version = mujoco_version(run_sim_version(run))  # the run's simulator version's key
    key = ("flat", "smoke", run.invalid_policy, best.design_hash, 0, 1, version)
    (out).mkdir()
    (out / "rescore.jsonl").write_text(
        json.dumps({**dict(zip(KEY_FIELDS, key, strict=True)), "reward": 4.25}) + "\n"
    )
    calls = Calls()
    with Store(db) as store:
        build_report(store, out, video=False, image=False, rescore=[0, 1], evaluator=calls)
        assert [(c[1], c[2]) for c in calls] == [("smoke", 1)]  # seed 0 came from the old line
        calls.clear()
        build_report(
            store, out, video=False, image=False, rescore=[0, 1], rescore_fidelity="fast", evaluator=calls
        )
        assert sorted((c[1], c[2]) for c in calls) == [("fast", 0), ("fast", 1)]  # another fidelity
        calls.clear()
        build_report(
            store, out, video=False, image=False, rescore=[0, 1], rescore_fidelity="fast", evaluator=calls
        )
        assert calls == []
    rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    assert {(r["run_fidelity"], r["fidelity"]) for r in rows} == {("smoke", "fast")}
    assert float(rows[0]["reward"]) == pytest.approx(luck(best.design_hash, 0) + 0.5, abs=1e-6)
    assert len(load_cache(out / "rescore.jsonl")) == 4
    md = (out / "report.md").read_text()
    assert "at fast fidelity" in md and "re-scored at fast" in (out / "report.md").read_text().lower()


def test_a_killed_rescore_resumes_without_redoing_episodes(tmp_path):
    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    _study(db, methods=("random",))
    seen: list = []

    def dies(graph, task, fidelity, seed, threads, policy):
        if len(seen) == 4:
            raise KeyboardInterrupt  # the report is stopped mid-way
        seen.append((design_hash(graph), seed))
        return Calls()(graph, task, fidelity, seed, threads, policy)

    with Store(db) as store:
        with pytest.raises(KeyboardInterrupt):
            build_report(store, out, video=False, image=False, rescore=[0, 1, 2], evaluator=dies)
        assert len((out / "rescore.jsonl").read_text().splitlines()) == 4  # written as they came
        more = Calls()
        build_report(store, out, video=False, image=False, rescore=[0, 1, 2], evaluator=more)
    assert not {(h, s) for h, _, s in more} & set(seen) and more
    rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    assert len(rows) == 3 * 3 and len(seen) + len(more) == len(
        {(r["design_hash"], r["mppi_seed"]) for r in rows}
    )


def test_rescore_runs_restricts_the_rescoring(tmp_path, capsys):
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    runs = _study(db, methods=("random",), seeds=(0, 1, 2))
    ids = sorted(runs)
    calls = Calls()
    with Store(db) as store:
        build_report(store, tmp_path / "r", video=False, image=False, rescore=[0],
                     rescore_runs=f"{ids[0]},{ids[2]}", evaluator=calls)  # fmt: skip
    rows = list(csv.DictReader((tmp_path / "r" / "rescore.csv").open()))
    assert sorted(int(r["run"]) for r in rows) == [ids[0], ids[2]]
    base = ["report", "--db", str(db), "--no-video", "--no-series-designs"]
    for args, words in (
        (["--rescore", "1", "--rescore-runs", "99"], "no run 99"),
        (["--rescore", "1", "--rescore-runs", "3-1"], "--rescore-runs"),
        (["--rescore-top", "3"], "apply only with --rescore"),
        (["--rescore", "1", "--rescore-top", "glso=0"], "positive"),
        (["--rescore", "1", "--rescore-top", "nosuch=2"], "unknown method 'nosuch'"),
        (["--rescore", "1", "--rescore-top", "glso=2,glso=3"], "named twice"),
        (["--rescore", "1", "--rescore-fidelity", "ultra"], "--rescore-fidelity"),
        (["--rescore", "1", "--workers", "0"], "--workers"),
    ):
        capsys.readouterr()
        target = tmp_path / f"bad{len(words)}"
        with pytest.raises(SystemExit) as exit_info:
            main([*base, "-o", str(target), *args])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and words in err, (args, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert not target.exists()  # nothing left behind


def test_rescore_workers_give_the_same_episodes_as_one_process(tmp_path, capsys):
    """Real smoke episodes, in 2 worker processes and in this one: the same rewards."""
    from glso.cli import main

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for seed in (0, 1):
            Runner(store, RunConfig("random", "flat", 2, seed=seed, fidelity="smoke", threads=1)).run()
    got = {}
    for workers in ("1", "2"):
        out = tmp_path / f"r{workers}"
        main(["report", "--db", str(db), "-o", str(out), "--no-video", "--no-series-designs",
              "--rescore", "2", "--rescore-top", "random=2", "--rescore-fidelity", "smoke",
              "--workers", workers])  # fmt: skip
        rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
        got[workers] = sorted((r["run"], r["rank"], r["mppi_seed"], r["reward"], r["valid"]) for r in rows)
        distinct = {(r["design_hash"], r["mppi_seed"]) for r in rows}  # a design two runs share: once
    assert got["1"] == got["2"] and len(got["1"]) == 2 * 2 * 2
    assert capsys.readouterr().err.count("rescore:") == 2 * len(distinct)


def test_statistics_under_both_accountings(tmp_path):
    from glso.report.report import Group, RunCurve, statistics_rows, uses_original_budget

    rec = SimpleNamespace
    assert uses_original_budget(rec(counted=True, repeat=False, valid=False), False)
    assert uses_original_budget(rec(counted=False, repeat=True, valid=True), False)
    assert uses_original_budget(rec(counted=False, repeat=True, valid=False), True)
    assert not uses_original_budget(rec(counted=False, repeat=True, valid=False), False)  # resampled
    assert not uses_original_budget(rec(counted=False, repeat=False, valid=False), False)

    def rc(seed, curve, proposals, run_id=0):
        run = SimpleNamespace(seed=seed, id=run_id)
        return RunCurve(run, np.asarray(curve, float), None, proposals=np.asarray(proposals, float))

    group = Group("flat", "fast")
    group.series["glso"] = [
        rc(s, [4.0, 4.5 + s / 10, 5.0 + s / 10], [4.0, 4.0, 4.5 + s / 10, 4.5]) for s in (0, 1, 2)
    ]
    group.series["random"] = [rc(0, [4.0, 4.1, 4.2], [4.0, 4.1, 4.2]), rc(1, [4.0, 4.3], [4.0, 4.3]),
                              rc(2, [4.0, 4.0, 4.4], [4.0, 4.0, 4.4])]  # fmt: skip
    means, pairs = statistics_rows(group, (2, 3), "glso", seed=0)
    cell = {(r["accounting"], r["series"], r["at"]): r for r in means}
    assert (
        cell[("evaluations", "glso", 3)]["mean"] == pytest.approx(5.1)
        and cell[("evaluations", "glso", 3)]["n"] == 3
    )
    assert cell[("proposals", "glso", 3)]["mean"] == pytest.approx(4.6)  # repeats used budget
    assert cell[("evaluations", "random", 3)]["n"] == 2  # seed 1 stopped at 2: it drops out
    lo, hi = cell[("evaluations", "glso", 3)]["ci_low"], cell[("evaluations", "glso", 3)]["ci_high"]
    assert 5.0 <= lo <= 5.1 <= hi <= 5.2
    duel = {(r["accounting"], r["at"]): r for r in pairs}
    assert duel[("evaluations", 3)]["pairs"] == 2 and duel[("evaluations", 2)]["pairs"] == 3
    assert duel[("evaluations", 3)]["wins"] == 2 and duel[("evaluations", 3)]["sign_p"] == pytest.approx(0.25)
    assert duel[("evaluations", 3)]["permutation_p"] == pytest.approx(0.25)
    assert {r["reference"] for r in pairs} == {"glso"}


def test_report_statistics_files_figures_and_escaped_series(tmp_path):
    import json

    from glso.grammar.loader import load_grammar
    from tests.search.conftest import FAST, FakeEvaluator, ProjectionDecoder

    grammar = load_grammar(None)
    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for seed, budget in ((0, 12), (1, 8)):  # seed 1 ends earlier
            for options, label in (({"init": 4, **FAST}, "proj"), ({"init": 4, **FAST}, "other.pt")):
                config = RunConfig(
                    "glso", "flat", budget, seed=seed, fidelity="smoke", options=options, threads=1
                )
                Runner(store, config, decoder=ProjectionDecoder(grammar), model_label=label,
                       evaluator=FakeEvaluator(), grammar=grammar).run()  # fmt: skip
            Runner(store, RunConfig("random", "flat", budget, seed=seed, fidelity="smoke", threads=1),
                   evaluator=fake_evaluator).run()  # fmt: skip
        reference = "glso[proj](gp_restarts=1,init=4,n_starts=2,n_warmup=300)"
        result = build_report(
            store, tmp_path / "r", video=False, image=False, budgets=(4, 8, 12), reference=reference
        )
        runs = store.list_runs()
    out = tmp_path / "r"
    md = result.markdown.read_text()
    assert "](init" not in md and "glso\\[proj\\](gp_restarts=1" in md  # no broken links
    assert "glso\\[other.pt\\]" in md and "| random |" in md
    data = json.loads((out / "statistics.json").read_text())
    assert {r["accounting"] for r in data["means"]} == {"evaluations", "proposals"}
    stats = list(csv.DictReader((out / "statistics.csv").open()))
    at12 = [
        r for r in stats if r["accounting"] == "evaluations" and r["at"] == "12" and r["series"] == "random"
    ]
    assert at12[0]["n"] == "1" and at12[0]["seeds"] == "2"
    paired_rows = list(csv.DictReader((out / "paired.csv").open()))
    assert {r["series"] for r in paired_rows} == {
        "glso[other.pt](gp_restarts=1,init=4,n_starts=2,n_warmup=300)",
        "random",
    }
    glso = [r for r in runs if r.series.startswith("glso[proj]")]
    with Store(db, create=False) as store:
        records = store.records(glso[0].id)
    proposals = [r for r in records if r.counted or r.repeat]
    assert len(result.groups[0].series[glso[0].series][0].proposals) == len(proposals)
    assert "Statistics: the mean best reward" in md and "Paired by seed" in md
    # an ablation (another model) in its own figure; the main figure keeps the plain series
    assert (out / "flat-smoke-ablations.png").is_file() and (out / "flat-smoke-proposals.png").is_file()
    assert "![ablations on flat](flat-smoke-ablations.png)" in md


def test_curves_run_over_each_series_longest_seed_with_fixed_colours():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from glso.report.plots import METHOD_COLORS, draw_best_so_far, series_colors

    colors = series_colors([("glso[v.pt]", "glso"), ("random", "random"), ("glso[nopred.pt]", None)])
    assert colors["glso[v.pt]"] == METHOD_COLORS["glso"] and colors["random"] == METHOD_COLORS["random"]
    assert colors["glso[nopred.pt]"] not in METHOD_COLORS.values()
    assert series_colors([("glso[nopred.pt]", None)]) == {"glso[nopred.pt]": colors["glso[nopred.pt]"]}
    fig, ax = plt.subplots()
    series = {"random": [np.arange(11.0), np.arange(200.0)], "glso[v.pt]": [np.full(150, 5.0)]}
    again = {"random": [np.r_[np.full(100, np.nan), np.full(100, 4.5)]]}
    draw_best_so_far(ax, series, colors=colors, dashed=again)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert len(lines["random (2 seeds; ends 11/200)"].get_xdata()) == 200  # not cut at 11
    assert lines["random (2 seeds; ends 11/200)"].get_color() == METHOD_COLORS["random"]
    assert len(lines["glso[v.pt] (1 seed)"].get_xdata()) == 150
    still = lines["4.0: standing still"]
    assert still.get_linestyle() == "--" and list(still.get_ydata()) == [4.0, 4.0]
    dashed = lines["random, re-scored"]
    assert dashed.get_linestyle() == "--" and np.isnan(dashed.get_ydata()[:100]).all()
    plt.close(fig)


def test_series_kinds_pick_each_figure():
    from glso.report.report import Group, RunCurve, series_kinds

    def series(method, model="", options=None):
        run = SimpleNamespace(method=method, model=model, options=options or {}, seed=0, id=0)
        return [RunCurve(run, np.zeros(1), None)]

    group = Group("flat", "fast")
    group.series["glso[default_vae.pt]"] = series("glso", "default_vae.pt@abc")
    group.series["glso[nopred.pt]"] = series("glso", "nopred.pt@def")
    group.series["glso[default_vae.pt](novel_tries=30)"] = series(
        "glso", "default_vae.pt@abc", {"novel_tries": 30}
    )
    group.series["ghs(num_iterations=200)"] = series(
        "ghs", options={"num_iterations": 200}
    )  # as the study runs it
    group.series["latent-random[default_vae.pt]"] = series("latent-random", "default_vae.pt@abc")
    kinds = series_kinds([group], "default_vae.pt")
    assert kinds == {
        "glso[default_vae.pt]": "main",
        "glso[nopred.pt]": "ablation",
        "glso[default_vae.pt](novel_tries=30)": "variant",
        "ghs(num_iterations=200)": "main",
        "latent-random[default_vae.pt]": "main",
    }


@pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals")
def test_report_killed_with_sigkill_resumes_its_rescoring(tmp_path):
    """`glso report --rescore` killed -9 mid-way and run again: every episode is in the cache once
    (none evaluated twice), and the episode file has them all."""
    import json
    import signal
    import subprocess
    import sys
    import time

    db = tmp_path / "g.sqlite"
    with Store(db) as store:
        for seed in (0, 1):
            Runner(store, RunConfig("random", "flat", 3, seed=seed, fidelity="smoke", threads=1)).run()
    out = tmp_path / "r"
    args = [sys.executable, "-m", "glso", "report", "--db", str(db), "-o", str(out), "--no-video",
            "--no-series-designs", "--rescore", "6", "--rescore-top", "3"]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cache = out / "rescore.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if cache.exists() and len(cache.read_text().splitlines()) >= 3:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.01)
    proc.wait(timeout=60)
    if proc.returncode != -signal.SIGKILL:
        pytest.skip("the report finished before it could be killed")

    def keys() -> list[str]:
        out = []
        for line in cache.read_text().splitlines():
            try:
                entry = json.loads(line)
            except ValueError:
                continue  # a line the kill tore
            out.append(json.dumps({k: v for k, v in entry.items() if k not in ("reward", "reason")}))
        return out

    before = keys()
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    after = keys()
    assert len(after) == len(set(after)) and after[: len(before)] == before  # nothing evaluated twice
    rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    distinct = {(r["design_hash"], r["mppi_seed"]) for r in rows}
    assert len(after) == len(distinct) > len(before)
    assert done.stderr.count("rescore:") == len(distinct) - len(before)  # only the missing episodes


def test_tables_count_one_run_per_seed():
    # a seed run twice (a short and a full run) counts once, with its longest run, in every table
    from glso.report.report import Group, RunCurve, head_to_head, series_level, statistics_rows, table_rows

    def rc(seed, run_id, curve):
        return RunCurve(SimpleNamespace(seed=seed, id=run_id), np.array(curve), None)

    group = Group("flat", "fast")
    group.series["glso"] = [rc(0, 1, [4.0, 5.0, 5.0, 5.0]), rc(1, 2, [4.0, 4.5, 4.6, 4.6]), rc(1, 9, [3.0])]
    group.series["ga"] = [
        rc(0, 3, [4.0, 4.2, 4.2, 4.4]),
        rc(0, 4, [4.0, 4.0]),
        rc(1, 5, [4.0, 4.1, 4.1, 4.2]),
    ]
    level, n = series_level(group, "glso")
    assert n == 4 and level == pytest.approx(4.8)  # not cut to the 1-evaluation duplicate of seed 1
    rows = {r["series"]: r for r in table_rows(group, (4,), reference="glso")}
    assert rows["ga"]["seeds"] == 2 and rows["ga"]["at_4"] == pytest.approx([4.4, 4.2])
    assert rows["glso"]["seeds"] == 2 and rows["glso"]["final"] == pytest.approx([5.0, 4.6])
    (duel,) = head_to_head(group, "glso")
    assert duel["seeds"] == 2 and (duel["wins"], duel["losses"]) == (2, 0)
    assert duel["mean_difference"] == pytest.approx(((5.0 - 4.4) + (4.6 - 4.2)) / 2)
    _, pairs = statistics_rows(group, (4,), "glso")
    stats = next(p for p in pairs if p["accounting"] == "evaluations")
    assert stats["pairs"] == 2 and stats["mean_difference"] == pytest.approx(duel["mean_difference"])


def test_rescore_summary_pairs_runs_of_equal_length_only():
    from glso.report.report import Group, RunCurve, rescore_summary
    from glso.report.rescore import Rescored

    def run(run_id, seed, n):
        return SimpleNamespace(id=run_id, seed=seed, n_counted=n)

    runs = {
        "glso": [run(1, 0, 200), run(2, 1, 200), run(3, 2, 200)],
        "ga": [run(4, 0, 200), run(5, 1, 100), run(6, 2, 200)],  # seed 1 stopped at 100 evaluations
    }
    group = Group("flat", "fast")
    for name, mine in runs.items():
        group.series[name] = [RunCurve(r, np.full(r.n_counted, 5.0), None) for r in mine]
    again = {1: 5.0, 2: 5.2, 3: 5.4, 4: 4.5, 5: 4.0, 6: 4.9}
    rescored = [
        Rescored(r, f"h{r.id}", recorded=again[r.id] + 0.1, rewards=[again[r.id]] * 2)
        for mine in runs.values()
        for r in mine
    ]
    rows = {r["series"]: r for r in rescore_summary(group, rescored, "glso")}
    ga = rows["ga"]
    assert ga["runs"] == 3 and ga["pairs"] == 2  # seeds 0 and 2; seed 1's runs differ in length
    assert ga["mean_difference"] == pytest.approx(((5.0 - 4.5) + (5.4 - 4.9)) / 2)
    assert ga["sign_p"] == pytest.approx(0.25) and ga["sign_p_other"] == pytest.approx(1.0)
