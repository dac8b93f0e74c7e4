"""The best designs of a report, scored again with other MPPI seeds: how much of each method's best
reward is the design, and how much the one MPPI episode that found it (issue 7).

``glso report --rescore N`` does this for the runs of a database. This script does it from a report
directory alone (``evaluations.csv`` and ``best/<task>-<fidelity>/series/*/best.json``), for a report
whose database is gone: it takes every series' best design, evaluates it with each of ``--seeds``
(MPPI seeds other than the search's, which come from a hash of the run seed and step) through the
same code as ``glso report --rescore`` (``glso.report.rescore``, whose cache ``REPORT/rescore.jsonl``
it shares, so a killed run loses at most one episode and a rerun evaluates only what is missing), and
prints, per task and series, the reward the search recorded against the mean, spread and range of
the new episodes.

Usage: python benchmarks/rescore_best.py --report DIR [--seeds 0-3] [--threads 1] [--policy reject]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from types import SimpleNamespace

from glso.report.report import series_slug
from glso.report.rescore import CACHE_NAME, rescore_runs
from glso.study import parse_seeds


def best_designs(report: Path) -> list[dict]:
    """(task, fidelity, series, design file, recorded reward) of every series' best design: the
    series named by its folder (``series_slug``), its reward the best that series recorded for it."""
    recorded: dict[tuple[str, str, str, str], float] = {}
    names: dict[tuple[str, str, str], str] = {}
    with open(report / "evaluations.csv") as f:
        for row in csv.DictReader(f):
            names[(row["task"], row["fidelity"], series_slug(row["series"]))] = row["series"]
            if not row["reward"]:
                continue
            key = (row["task"], row["fidelity"], row["series"], row["design_hash"])
            recorded[key] = max(recorded.get(key, -float("inf")), float(row["reward"]))
    out = []
    for path in sorted(report.glob("best/*/series/*/best.json")):
        task, _, fidelity = path.parent.parent.parent.name.rpartition("-")
        series = names[(task, fidelity, path.parent.name)]
        digest = json.loads(path.read_text())["hash"]
        out.append(dict(task=task, fidelity=fidelity, series=series, design=path, hash=digest,
                        recorded=recorded[(task, fidelity, series, digest)]))  # fmt: skip
    return out


def as_run(d: dict, policy: str) -> tuple[SimpleNamespace, SimpleNamespace]:
    """A series' best design as the (run, best record) pair ``rescore_runs`` takes."""
    run = SimpleNamespace(id=0, label=f"{d['task']} {d['series']}", task=d["task"],
                          fidelity=d["fidelity"], invalid_policy=policy)  # fmt: skip
    best = SimpleNamespace(valid=True, reward=d["recorded"], design_hash=d["hash"], step=0,
                           design_json=d["design"].read_text())  # fmt: skip
    return run, best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", type=Path, required=True, help="a glso report directory")
    parser.add_argument("--seeds", default="0-3", help="MPPI seeds: a count, list or range")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--policy", default="reject", help="invalid-design policy of the episodes")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    designs = best_designs(args.report)
    warnings: list[str] = []
    scored = rescore_runs(
        [as_run(d, args.policy) for d in designs],
        seeds,
        args.report / CACHE_NAME,
        threads=args.threads,
        progress=lambda line: print(line, flush=True),
        warnings=warnings,
    )
    for line in warnings:
        print(line)
    print(f"\nseeds {seeds}; recorded = the search's best reward (one MPPI episode)\n")
    print("| task | series | recorded | again: mean +- sd | min | max | recorded - mean |")
    print("|---|---|---|---|---|---|---|")
    by_label = {r.run.label: r for r in scored}
    for d in designs:
        r = by_label.get(f"{d['task']} {d['series']}")
        if r is None:
            print(f"| {d['task']} | {d['series']} | {d['recorded']:.4f} | not scored | | | |")
            continue
        if r.mean is None:
            print(f"| {d['task']} | {d['series']} | {d['recorded']:.4f} | invalid | | | |")
            continue
        sd = "-" if r.std is None else f"{r.std:.4f}"
        print(f"| {d['task']} | {d['series']} | {d['recorded']:.4f} | {r.mean:.4f} +- {sd} | "
              f"{min(r.valid):.4f} | {max(r.valid):.4f} | {d['recorded'] - r.mean:+.4f} |")  # fmt: skip


if __name__ == "__main__":
    main()
