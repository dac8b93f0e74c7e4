"""The baselines-fast study over both of its databases: every (task, series, seed) once, from whichever
database finished it, in one report (``combined/``).

The first database (sessions 2-6, Intel Xeon; MuJoCo 4.0.1 as far as recorded) is gone, but its
report kept every counted evaluation (``report-first-db/evaluations.csv``) and its runs
(``report-first-db/runs.json``); the second database (session 7 on, AMD EPYC, ``constraints.txt``)
is reported by ``publish.sh`` into ``report/``. The two machines give the same design rewards within
a few thousandths and the same designs through the searches' random phase (README, "Machines,
versions and reproducibility"), so a run of either is a sample of the same distribution, and the
grid is complete once every (task, series, seed) is finished in one of them. For each (task,
fidelity, series, seed) this takes a finished run, the second database's if both finished it (so
that the combined report turns into the second database's alone as that one fills up), and else the
longest run; the report names the database each seed came from.

Tables and head-to-head comparisons are those of ``glso report`` (``glso.report.report``), computed on
the evaluations' best-so-far curves. A run counts as finished when ``runs.json`` says so and the report's
curve has all the evaluations ``runs.json`` counts (the two are written minutes apart). *Scored again*:
the mean over MPPI seeds 0-3 of each finished run's best design, known for the second database's runs
only (``report/rescore.csv``): the first database's runs are gone but for their series' best designs
(``benchmarks/rescore_best.py``), and those, picked as the best, would bias the table.

Usage (from the repository root, after publish.sh): python benchmarks/results/baselines-fast/combine.py
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from glso.report.plots import plot_best_so_far
from glso.report.report import (
    TIE_TOLERANCE,
    Group,
    RunCurve,
    auto_budgets,
    curve_table_markdown,
    default_reference,
    head_to_head,
    head_to_head_markdown,
    table_rows,
)

D = Path("benchmarks/results/baselines-fast")
FINISHED = ("done", "stalled")


@dataclass
class Source:
    """One database, as its report left it."""

    name: str  # "first" or "second"
    machine: str
    report: Path
    runs_json: Path
    runs: dict[int, dict] = field(default_factory=dict)  # runs.json, by run id
    curves: dict[int, list[tuple[float, float, int, str]]] = field(default_factory=dict)
    keys: dict[int, tuple[str, str, str, int]] = field(default_factory=dict)  # (task, fid, series, seed)
    again: dict[int, float] = field(default_factory=dict)  # run id -> mean of its best re-scored

    def load(self) -> Source:
        for run in json.loads(self.runs_json.read_text()):
            self.runs[int(run["id"])] = run
        with open(self.report / "evaluations.csv") as f:
            for row in csv.DictReader(f):
                run_id = int(row["run"])
                self.keys[run_id] = (row["task"], row["fidelity"], row["series"], int(row["seed"]))
                reward = float(row["reward"]) if row["reward"] else float("nan")
                best = float(row["best_so_far"]) if row["best_so_far"] else float("nan")
                self.curves.setdefault(run_id, []).append(
                    (reward, best, int(row["valid"]), row["design_hash"])
                )
        return self

    def status(self, run_id: int) -> str:
        return str(self.runs.get(run_id, {}).get("status", "unknown"))

    def finished(self, run_id: int) -> bool:
        evaluations = int(self.runs.get(run_id, {}).get("evaluations", -1))
        return self.status(run_id) in FINISHED and len(self.curves[run_id]) >= evaluations


def load_again(source: Source) -> None:
    """``source.again`` from its report's ``rescore.csv`` (module docstring)."""
    path = source.report / "rescore.csv"
    if path.exists():
        with open(path) as f:
            for row in csv.DictReader(f):
                if row["again_mean"]:
                    source.again[int(row["run"])] = float(row["again_mean"])


def choose(sources: list[Source]) -> dict[tuple[str, str, str, int], tuple[Source, int]]:
    """Per (task, fidelity, series, seed): the run the combined report takes (module docstring)."""
    candidates: dict[tuple[str, str, str, int], list[tuple[Source, int]]] = defaultdict(list)
    for source in sources:
        for run_id, key in source.keys.items():
            candidates[key].append((source, run_id))

    def rank(item: tuple[Source, int]) -> tuple[bool, int, bool]:
        source, run_id = item
        finished = source.finished(run_id)
        return finished, 0 if finished else len(source.curves[run_id]), source.name == "second"

    return {key: max(items, key=rank) for key, items in candidates.items()}


def groups_of(chosen: dict[tuple[str, str, str, int], tuple[Source, int]]) -> list[Group]:
    groups: dict[tuple[str, str], Group] = {}
    for (task, fidelity, series, seed), (source, run_id) in sorted(chosen.items()):
        run = SimpleNamespace(id=f"{source.name}:{run_id}", seed=seed, series=series, source=source.name,
                              budget=int(source.runs.get(run_id, {}).get("budget", 0)),
                              status=source.status(run_id) if source.finished(run_id) else "running",
                              again=source.again.get(run_id))  # fmt: skip
        curve = np.array([best for _, best, _, _ in source.curves[run_id]], dtype=float)
        group = groups.setdefault((task, fidelity), Group(task, fidelity))
        group.series.setdefault(series, []).append(RunCurve(run, curve, None))
    for group in groups.values():  # baselines first, then glso and its ablations
        group.series = dict(
            sorted(
                group.series.items(),
                key=lambda kv: SERIES_ORDER.index(kv[0]) if kv[0] in SERIES_ORDER else 99,
            )
        )
    return [groups[k] for k in sorted(groups)]


#: The order of the series in the tables (others after these).
SERIES_ORDER = ("random", "mcts", "ghs(num_iterations=200)", "ga", "glso[default_vae.pt]",
                "glso[nopred.pt]", "glso[nogram.pt]")  # fmt: skip


def provenance_lines(group: Group) -> list[str]:
    seeds = sorted({rc.run.seed for runs in group.series.values() for rc in runs})
    lines = ["| series | " + " | ".join(f"seed {s}" for s in seeds) + " |", "|---|" + "---|" * len(seeds)]
    for name, runs in group.series.items():
        by_seed = {rc.run.seed: rc for rc in runs}
        cells = []
        for s in seeds:
            rc = by_seed.get(s)
            if rc is None:
                cells.append("-")
                continue
            mark = "" if rc.run.status in FINISHED else f", {rc.run.status}"
            cells.append(f"{rc.run.source} ({len(rc.curve)}{mark})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def again_lines(group: Group, reference: str | None) -> list[str]:
    """Recorded and scored-again bests per series, and the reference against each, paired by seed and
    evaluation count where both runs' best designs were scored again (as ``glso report`` pairs)."""
    ref = {
        (rc.run.seed, len(rc.curve)): rc.run.again
        for rc in group.series.get(reference or "", [])
        if rc.run.again is not None and rc.run.status in FINISHED
    }
    lines = [
        "| series | finished runs | scored again (second database) | recorded best (those runs) | again "
        "| recorded - again "
        f"| paired with {reference} | wins | ties | losses | mean difference |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in group.series.items():
        finished = [rc for rc in runs if rc.run.status in FINISHED]
        known = [rc for rc in finished if rc.run.again is not None]
        recorded = [float(rc.curve[-1]) for rc in known]
        again = [float(rc.run.again) for rc in known]
        cells = [name, str(len(finished)), str(len(known))]
        if known:
            cells += [
                f"{np.mean(recorded):.4f}",
                f"{np.mean(again):.4f}",
                f"{np.mean(recorded) - np.mean(again):+.4f}",
            ]
        else:
            cells += ["-", "-", "-"]
        diffs = [
            ref[(rc.run.seed, len(rc.curve))] - rc.run.again
            for rc in known
            if (rc.run.seed, len(rc.curve)) in ref
        ]
        if name == reference or not diffs:
            cells += ["-"] * 5
        else:
            wins = sum(d > TIE_TOLERANCE for d in diffs)
            losses = sum(d < -TIE_TOLERANCE for d in diffs)
            cells += [str(len(diffs)), str(wins), str(len(diffs) - wins - losses), str(losses),
                      f"{np.mean(diffs):+.4f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=D / "combined")
    args = parser.parse_args()
    machine = "Intel Xeon, MuJoCo 4.0.1 as far as recorded"
    first = Source("first", machine, D / "report-first-db", D / "report-first-db/runs.json").load()
    second = Source("second", "AMD EPYC, constraints.txt", D / "report", D / "runs.json").load()
    load_again(second)
    chosen = choose([first, second])
    groups = groups_of(chosen)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# baselines-fast over both databases",
        "",
        "Made by `combine.py` (its docstring has the rules) from `report-first-db/` (first database: "
        f"{first.machine}) and `report/` (second database: {second.machine}). Each (task, series, seed) "
        "appears once: a finished run, the second database's if both finished it, else the longest run. "
        "Columns as in `glso report`; curves: mean over seeds, min-max band.",
        "",
    ]
    for group in groups:
        figure = plot_best_so_far(
            {name: [rc.curve for rc in runs] for name, runs in group.series.items()},
            args.out / f"{group.name}.png",
            title=f"{group.task} ({group.fidelity} fidelity), both databases",
        )
        reference = default_reference(group)
        lines += [
            f"## {group.task} ({group.fidelity} fidelity)",
            "",
            f"![best so far on {group.task}]({figure.name})",
            "",
        ]
        lines += ["Where each seed comes from (database, evaluations):", "", *provenance_lines(group)]
        lines += curve_table_markdown(table_rows(group, auto_budgets(group)), auto_budgets(group))
        lines += head_to_head_markdown(head_to_head(group, reference) if reference else [])
        lines += [
            "Best designs scored again (the mean over MPPI seeds 0-3 of each finished run's best design, "
            "where it was scored; see the docstring):",
            "",
            *again_lines(group, reference),
        ]
    (args.out / "report.md").write_text("\n".join(lines))
    print(f"{args.out / 'report.md'}: {sum(len(r) for g in groups for r in g.series.values())} runs")


if __name__ == "__main__":
    main()
