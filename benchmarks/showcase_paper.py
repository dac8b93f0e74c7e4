"""RoboGrammar's showcase designs on their own terrains at ``paper`` fidelity (issue 20, item 3).

The four designs of RoboGrammar's README (rule sequences of its ``grammar_apr30``, which glso's default
grammar reproduces rule for rule) are derived, each evaluated on the terrain it was found for with
MPPI seeds ``--seeds`` (default 0-3) at ``--fidelity`` (default ``paper``), one episode a line
appended to a JSON-lines log as soon as it is known (``--resume`` continues; ``--shard K/N`` takes
every N-th episode, so N processes can share the work). Each line records the simulator version it
ran with (``glso.sim.version``; lines without one are version 1), and ``--resume`` skips only the
episodes of the version in force. ``--summary`` prints, per simulator version and design, the mean
with a t-based 95% interval and the seed-to-seed standard deviation, beside RoboGrammar's own
figures (its Bullet simulator with the same MPPI schedule, MPPI seeds 0 and 1; Zhao et al., 2020, as
quoted in docs/paper.md) where there are any.

Usage: python benchmarks/showcase_paper.py [--log showcase.jsonl] [--resume] [--shard 0/1]
       python benchmarks/showcase_paper.py --summary [--log ...] [--json summary.json]
A ``paper`` episode of these 17-26-link designs takes 50-110 s on one core.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

from glso.grammar.showcase import SHOWCASE, showcase_graph

#: RoboGrammar's scores of its showcase designs on their terrains (Bullet, paper schedule), seeds 0, 1.
ROBOGRAMMAR = {"flat": (5.79, 5.83), "ridged": (5.07, 5.17)}
#: t quantiles (two-sided 95%) by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def episodes(seeds: list[int]) -> list[tuple[str, int]]:
    return [(name, s) for s in seeds for name in SHOWCASE]


def run(args) -> None:
    from glso.control.evaluate import evaluate
    from glso.sim.version import sim_version

    log = Path(args.log)
    version = sim_version()
    done = set()
    if args.resume and log.exists():
        rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        done = {(r["design"], r["seed"]) for r in rows if r.get("sim_version", 1) == version}
    elif log.exists() and args.shard == "0/1":
        log.unlink()
    k, n = (int(x) for x in args.shard.split("/"))
    seeds = [int(s) for s in args.seeds.split(",")]
    for i, (name, seed) in enumerate(episodes(seeds)):
        if i % n != k or (name, seed) in done:
            continue
        graph = showcase_graph(name)
        res = evaluate(graph, name, args.fidelity, seed=seed, threads=args.threads)
        row = {
            "design": name,
            "task": name,
            "fidelity": args.fidelity,
            "seed": seed,
            "threads": args.threads,
            "reward": res.reward,
            "valid": res.valid,
            "seconds": round(res.seconds, 2),
            "sim_version": version,
        }
        with log.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(f"{name} on {name}, seed {seed}: {res.reward} ({res.seconds:.0f} s)", flush=True)
    print(f"finished {time.strftime('%Y-%m-%d %H:%M')}")


def summary(args) -> dict:
    rows = [json.loads(line) for line in Path(args.log).read_text().splitlines() if line.strip()]
    out = {}
    fidelity = rows[0]["fidelity"] if rows else ""
    print(f"| simulator | design (terrain) | glso {fidelity}: mean (95% CI) | sd | seeds | "
          "RoboGrammar (Bullet) mean | difference |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for version, name in itertools.product(sorted({r.get("sim_version", 1) for r in rows}), SHOWCASE):
        x = np.array([r["reward"] for r in rows if r["design"] == name and r["reward"] is not None
                      and r.get("sim_version", 1) == version], float)  # fmt: skip
        if len(x) == 0:
            continue
        mean = float(x.mean())
        sd = float(x.std(ddof=1)) if len(x) > 1 else math.nan
        half = T95.get(len(x) - 1, 1.96) * sd / math.sqrt(len(x)) if len(x) > 1 else math.nan
        ref = ROBOGRAMMAR.get(name)
        ref_mean = float(np.mean(ref)) if ref else None
        out[f"v{version}/{name}"] = {"sim_version": version, "mean": mean, "lo": mean - half,
                                     "hi": mean + half, "sd": sd, "n": len(x),
                     "robogrammar": ref_mean}  # fmt: skip
        diff = f"{mean - ref_mean:+.2f}" if ref_mean is not None else "-"
        refs = f"{ref_mean:.2f} ({', '.join(map(str, ref))})" if ref else "-"
        print(f"| v{version} | {name} ({name}) | {mean:.2f} ({mean - half:.2f}-{mean + half:.2f}) | "
              f"{sd:.3f} | {len(x)} | {refs} | {diff} |")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default="showcase.jsonl")
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--fidelity", default="paper")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--shard", default="0/1")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--summary", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    summary(args) if args.summary else run(args)


if __name__ == "__main__":
    main()
