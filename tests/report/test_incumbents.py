"""Reports show both estimates of noise-aware runs: the recorded best and the posterior-mean incumbent."""

from __future__ import annotations

import csv
import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from glso.design.canonical import design_hash
from glso.records.store import RunSpec, Store
from glso.report.incumbents import INCUMBENT_COLUMNS, INCUMBENT_KEYS, RESCORED_COLUMNS
from glso.report.report import build_report, md
from glso.report.rescore import EPISODE_COLUMNS, KEY_FIELDS, top_records
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import ProjectionDecoder

#: Small glso-turbo settings (as the turbo tests'): 4 initial points, cheap acquisition.
TURBO = {"init": 4, "raw_samples": 48, "n_starts": 2, "mc_samples": 32, "novel_tries": 16}


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    """Every design valid, its reward a function of its hash plus MPPI-seed noise."""
    v = int(design_hash(graph)[:6], 16)
    noise = np.random.default_rng(seed).normal(0, 0.05)
    return SimpleNamespace(
        reward=4.0 + (v % 89) / 89 + noise, valid=True, reason=None, physics_steps=3, inputs=None
    )


def luck(digest, seed):
    """A re-scored episode: a function of design and MPPI seed; invalid (None) for some pairs."""
    v = int(digest[:6], 16)
    return None if (v + seed) % 7 == 0 else 4.0 + (v % 53) / 53 + 0.01 * seed


class Calls(list):
    """The re-scoring's stand-in evaluator (``luck``), noting (design hash, seed) of each episode."""

    def __call__(self, graph, task, fidelity, seed, threads, policy):
        digest = design_hash(graph)
        self.append((digest, seed))
        reward = luck(digest, seed)
        return SimpleNamespace(
            reward=reward, valid=reward is not None, reason=None if reward is not None else "unstable",
            physics_steps=3,
            inputs=None,
        )  # fmt: skip


def _section(text, task="flat", fidelity="smoke"):
    return text.split(f"## {task} ({fidelity} fidelity)")[1].split("\n## ")[0]


def _mean(values):
    valid = [v for v in values if v is not None]
    return float(np.mean(valid)) if valid else None


@pytest.mark.usefixtures("one_torch_thread")
def test_report_writes_each_turbo_runs_incumbent_beside_its_recorded_best(tmp_path, grammar, capsys):
    from glso.cli import main

    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    with Store(db) as store:
        config = RunConfig("glso-turbo", "flat", 7, seed=2, fidelity="smoke", options=TURBO, threads=1)
        turbo = Runner(
            store,
            config,
            decoder=ProjectionDecoder(grammar, levels=6, rows=3),
            model_label="proj",
            grammar=grammar,
            evaluator=fake_evaluator,
        ).run()
        plain = RunConfig("random", "flat", 5, seed=0, fidelity="smoke", threads=1)
        Runner(store, plain, evaluator=fake_evaluator).run()
        run = store.get_run(turbo.run.id)
        records = store.records(run.id)
    main(["report", "--db", str(db), "-o", str(out), "--no-video", "--no-series-designs"])
    capsys.readouterr()
    with (out / "incumbents.csv").open() as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == INCUMBENT_COLUMNS  # no re-scored columns without --rescore
    (row,) = list(csv.DictReader((out / "incumbents.csv").open()))  # the random run has none
    carrying = [r for r in records if all(k in r.info for k in INCUMBENT_KEYS)]
    assert carrying, "the tiny glso-turbo run made no BO step"
    last = carrying[-1]
    assert row["run"] == str(run.id) and row["as_of_step"] == str(last.step)
    assert (row["task"], row["fidelity"], row["series"], row["seed"]) == ("flat", "smoke", run.series, "2")
    assert row["method"] == "glso-turbo" and row["evaluations"] == str(sum(r.counted for r in records))
    assert row["incumbent_hash"] == last.info["incumbent_hash"]
    assert float(row["incumbent_mean"]) == pytest.approx(last.info["incumbent_mean"], abs=1e-6)
    assert float(row["incumbent_sd"]) == pytest.approx(last.info["incumbent_sd"], abs=1e-6)
    assert row["incumbent_step"] == str(last.info["incumbent_step"])
    best = max((r for r in records if r.counted and r.valid), key=lambda r: r.reward)
    assert row["best_observed_hash"] == best.design_hash
    assert float(row["best_observed_reward"]) == pytest.approx(best.reward, abs=1e-6)
    section = _section((out / "report.md").read_text())
    assert "Incumbents by posterior mean" in section and "Also in incumbents.csv." in section
    assert section.index("Incumbents by posterior mean") < section.index("Best design: ")
    assert "| best observed | its design | incumbent mean | sd | its design (step) |" in section
    assert "again |" not in section.split("Incumbents by posterior mean")[1].split("\n\n")[1]
    line = next(x for x in section.splitlines() if x.startswith(f"| {md(run.series)} | {run.id} (2) |"))
    assert "\\[proj\\]" in line  # the series' brackets escaped, as in every table
    assert f"| {float(row['incumbent_mean']):.4f} | {float(row['incumbent_sd']):.4f} |" in line
    assert f"`{last.info['incumbent_hash']}` ({last.info['incumbent_step']})" in line
    assert f"| {best.reward:.4f} | `{best.design_hash}` |" in line


def test_without_incumbents_the_file_has_its_header_and_the_report_no_table(tmp_path):
    db, out = tmp_path / "g.sqlite", tmp_path / "r"
    with Store(db) as store:
        Runner(store, RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1),
               evaluator=fake_evaluator).run()  # fmt: skip
        result = build_report(store, out, video=False, image=False, series_designs=False)
    assert result.incumbents_csv == out / "incumbents.csv"
    assert (out / "incumbents.csv").read_text().splitlines() == [",".join(INCUMBENT_COLUMNS)]
    assert "Incumbents by posterior mean" not in (out / "report.md").read_text()


def _turbo_like(store, source, seed, incumbents, status="done"):
    """A run of method glso-turbo whose records are ``source``'s with incumbent keys in ``info``:
    ``incumbents`` maps step -> (design hash, mean, sd, step); other steps carry none."""
    src = store.get_run(source)
    spec = RunSpec("glso-turbo", "flat", seed, "smoke", "proj", src.budget, {})
    run, _ = store.open_run(
        spec, resolved_options={}, invalid_policy=src.invalid_policy, counts_invalid=src.counts_invalid
    )
    for rec in store.records(src.id):
        info = {"phase": "init"}
        if rec.step in incumbents:
            h, mean, sd, step = incumbents[rec.step]
            info = {"phase": "bo", "incumbent_hash": h, "incumbent_mean": mean, "incumbent_sd": sd,
                    "incumbent_step": step, "best_observed": 0.0, "best_observed_hash": "x"}  # fmt: skip
        store.append(run, dataclasses.replace(rec, info=info))
    store.set_status(run.id, status)
    return store.get_run(run.id)


def test_rescore_scores_the_incumbent_design_outside_the_top_k(tmp_path):
    db, out, seeds = tmp_path / "g.sqlite", tmp_path / "r", [0, 1, 2]
    with Store(db) as store:
        source = Runner(store, RunConfig("random", "flat", 8, seed=0, fidelity="smoke", threads=1),
                        evaluator=fake_evaluator).run()  # fmt: skip
        records = store.records(source.run.id)
        ranked = top_records(records, len(records))
        assert len(ranked) >= 4
        third, second, first = ranked[2], ranked[1], ranked[0]
        n = len(records)
        # run A: the incumbent moves from the second-best design to the third-best one; its last
        # record carries none, so the third-best, as of step n - 2, is the run's incumbent
        a = _turbo_like(store, source.run.id, 1, {
            n - 3: (second.design_hash, 4.1, 0.2, second.step),
            n - 2: (third.design_hash, 4.3, 0.1, third.step),
        })  # fmt: skip
        # run B: its incumbent is its best design (rank 1), scored once as both
        b = _turbo_like(store, source.run.id, 2, {n - 1: (first.design_hash, 4.4, 0.05, first.step)})
        # run C: still running: a row, not re-scored
        late = {n - 1: (third.design_hash, 4.2, 0.1, third.step)}
        c = _turbo_like(store, source.run.id, 3, late, status="running")
        calls = Calls()
        build_report(store, out, video=False, image=False, series_designs=False, rescore=seeds,
                     rescore_top=1, evaluator=calls)  # fmt: skip
    rows = list(csv.DictReader((out / "rescore-episodes.csv").open()))
    assert tuple(rows[0]) == EPISODE_COLUMNS
    by_run = {}
    for r in rows:
        by_run.setdefault(int(r["run"]), set()).add((int(r["rank"]), r["design_hash"], r["selected"]))
    assert by_run[source.run.id] == {(1, first.design_hash, "top")}  # no incumbent: its top K only
    assert by_run[a.id] == {(1, first.design_hash, "top"), (3, third.design_hash, "incumbent")}
    assert by_run[b.id] == {(1, first.design_hash, "top+incumbent")}
    assert c.id not in by_run
    for r in rows:
        expected = luck(r["design_hash"], int(r["mppi_seed"]))
        assert r["valid"] == str(int(expected is not None))
        if expected is not None:
            assert float(r["reward"]) == pytest.approx(expected, abs=1e-6)
        if r["design_hash"] == third.design_hash:  # the incumbent's own recorded reward and evaluation
            assert float(r["recorded"]) == pytest.approx(third.reward, abs=1e-6)
            assert r["eval_index"] == str(third.eval_index)
    # each design once per seed, whatever its runs; the cache keys are today's
    assert sorted(calls) == sorted({(h, s) for h in (first.design_hash, third.design_hash) for s in seeds})
    for line in (out / "rescore.jsonl").read_text().splitlines():
        assert set(json.loads(line)) == {*KEY_FIELDS, "reward", "reason"}
    # rescore.csv keeps one row per run's best design; the summary counts the top designs only
    assert sorted(int(r["run"]) for r in csv.DictReader((out / "rescore.csv").open())) == sorted(
        [source.run.id, a.id, b.id]
    )
    summary = list(csv.DictReader((out / "rescore-summary.csv").open()))
    assert {r["top"] for r in summary} == {"1"}
    best_of = {r["series"]: float(r["best_of_top_mean"]) for r in summary}
    assert best_of["glso-turbo[proj]"] == pytest.approx(_mean([luck(first.design_hash, s) for s in seeds]))
    # incumbents.csv: both estimates, re-scored
    with (out / "incumbents.csv").open() as fh:
        assert tuple(next(csv.reader(fh))) == INCUMBENT_COLUMNS + RESCORED_COLUMNS
    got = {int(r["run"]): r for r in csv.DictReader((out / "incumbents.csv").open())}
    assert sorted(got) == [a.id, b.id, c.id]
    inc_a = got[a.id]
    assert (inc_a["incumbent_hash"], inc_a["incumbent_step"], inc_a["as_of_step"]) == (
        third.design_hash, str(third.step), str(n - 2),
    )  # fmt: skip
    assert (float(inc_a["incumbent_mean"]), float(inc_a["incumbent_sd"])) == (4.3, 0.1)
    assert inc_a["best_observed_hash"] == first.design_hash
    for rid, design in ((a.id, third), (b.id, first)):
        row = got[rid]
        best_episodes = [luck(first.design_hash, s) for s in seeds]
        inc_episodes = [luck(design.design_hash, s) for s in seeds]
        assert float(row["rescored_best_observed"]) == pytest.approx(_mean(best_episodes), abs=1e-6)
        assert float(row["rescored_incumbent"]) == pytest.approx(_mean(inc_episodes), abs=1e-6)
        assert row["rescored_n"] == "3"
        assert row["rescored_incumbent_valid"] == str(sum(v is not None for v in inc_episodes))
    assert [got[c.id][k] for k in RESCORED_COLUMNS] == [""] * len(RESCORED_COLUMNS)
    # the markdown table, re-scored where scored
    section = _section((out / "report.md").read_text())
    assert "| best observed again | incumbent again |" in section
    line = next(x for x in section.splitlines() if x.startswith(f"| glso-turbo\\[proj\\] | {a.id} (1) |"))
    inc_episodes = [luck(third.design_hash, s) for s in seeds]
    valid = sum(v is not None for v in inc_episodes)
    assert line.endswith(f"| {_mean(inc_episodes):.4f} ({valid}/3) |")
    running = next(x for x in section.splitlines() if x.startswith(f"| glso-turbo\\[proj\\] | {c.id} (3) |"))
    assert running.endswith("| - | - |")
