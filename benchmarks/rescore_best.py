"""The best designs of a report, scored again with other MPPI seeds: how much of each method's best
reward is the design, and how much the one MPPI episode that found it (issue 7).

A search keeps the maximum over its evaluations, and every evaluation is one seeded MPPI episode, so
the best reward a run reports is biased upwards by the episode's luck (the winner's curse). This
script takes every best design that ``glso report`` wrote (``DIR/best/<task>-<fidelity>/series/*/
best.json``), evaluates it with each of ``--seeds`` (MPPI seeds other than the search's, which come
from a hash of the run seed and step), and prints, per task and series, the reward the search
recorded against the mean, spread and range of the new episodes. Each episode is appended to a
JSON-lines log as soon as it is known; rerunning with the same log skips the episodes done.

Usage: python benchmarks/rescore_best.py --report DIR [--seeds 0-3] [--threads 1] [--log FILE]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from glso.cli.evaluate import seed_spread
from glso.cli.study import parse_seeds
from glso.control.evaluate import as_robot, evaluate
from glso.control.fidelity import get_fidelity
from glso.control.task import get_task
from glso.results.report import series_slug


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", type=Path, required=True, help="a glso report directory")
    parser.add_argument("--seeds", default="0-3", help="MPPI seeds: a count, list or range")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--log", type=Path, default=None, help="JSON lines (default: REPORT/rescore-best.jsonl)"
    )
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    log = args.log or args.report / "rescore-best.jsonl"  # not glso report's rescore.jsonl: other keys
    done: dict[tuple[str, str, int], dict] = {}
    if log.exists():
        for line in log.read_text().splitlines():
            if line.strip():
                entry = json.loads(line)
                key = (
                    entry["task"],
                    entry.get("fidelity", "fast"),
                    entry["hash"],
                    entry["seed"],
                    entry.get("threads", 1),
                )
                done[key] = entry
    designs = best_designs(args.report)
    for d in designs:
        robot, task, fid = as_robot(d["design"]), get_task(d["task"]), get_fidelity(d["fidelity"])
        for seed in seeds:
            key = (d["task"], d["fidelity"], d["hash"], seed, args.threads)
            if key in done:
                continue
            result = evaluate(robot, task, fid, seed, args.threads, "reject")
            entry = {k: d[k] for k in ("task", "fidelity", "series", "hash")}
            entry.update(seed=seed, threads=args.threads, seconds=result.seconds)
            entry["reward"] = result.reward if result.valid else None
            with open(log, "a") as f:
                f.write(json.dumps(entry) + "\n")
            done[key] = entry
            print(
                f"{d['task']} {d['series']} seed {seed}: {entry['reward']} ({result.seconds:.0f} s)",
                flush=True,
            )
    print(f"\nseeds {seeds}; recorded = the search's best reward (one MPPI episode)\n")
    print("| task | series | recorded | again: mean +- sd | min | max | recorded - mean |")
    print("|---|---|---|---|---|---|---|")
    for d in designs:
        rewards = [done[(d["task"], d["fidelity"], d["hash"], s, args.threads)]["reward"] for s in seeds]
        spread = seed_spread(rewards)
        if not spread["n_valid"]:
            print(f"| {d['task']} | {d['series']} | {d['recorded']:.4f} | invalid | | | |")
            continue
        print(f"| {d['task']} | {d['series']} | {d['recorded']:.4f} | {spread['mean']:.4f} +- "
              f"{spread['std']:.4f} | {spread['min']:.4f} | {spread['max']:.4f} | "
              f"{d['recorded'] - spread['mean']:+.4f} |")  # fmt: skip


if __name__ == "__main__":
    main()
