"""Rank agreement of cheap fidelities with ``paper`` on designs a search found, against the noise ceiling.

Designs are drawn from a results database (a study's ``records/`` restored with ``glso runs merge``)
so that they span the reward range where methods are compared: the distinct valid designs of the
chosen tasks' runs, with a recorded reward at or above ``--min-reward`` (default 4.0, standing
still), are sorted by recorded reward, and for each of ``--designs`` target values spaced evenly from
``--min-reward`` to the best recorded reward the nearest design not yet taken is chosen (tasks
alternate, so each task gets half). Each design is evaluated on the task it was found on, with MPPI
seeds ``--mppi-seeds`` (default 100 and 101, not the seeds the search recorded, so the winner's curse
of the recorded score plays no part) at every fidelity of ``--fidelities`` (default ``paper``,
``fast`` and the candidate ``fullh``: ``fast``'s samples at the task's full horizon).

Each design's results are appended to a JSON-lines log as soon as they are known; ``--shard K/N``
evaluates every N-th design (N processes in parallel, one log each) and ``--resume`` continues a
log. ``--summary LOG [LOG ...]`` reads the logs (no evaluation) and prints, over all designs and over
those whose ``paper`` mean is at or above ``--high`` (4.3):

* the noise ceiling of each fidelity: Spearman's rho between its two MPPI seeds;
* the cross-fidelity agreement: rho between one episode of a cheap fidelity and one of ``paper``,
  averaged over the seed pairings (the same quantity as the ceiling, so directly comparable), and
  rho between the two-seed means;
* the difference cross minus ``paper``'s ceiling;

each with a percentile bootstrap 95% interval over designs (``--boot`` resamples, ``--seed``), and the
mean cost per episode of each fidelity. ``--json`` writes the summary as JSON.

Usage:
  python benchmarks/fast_vs_paper.py --db study.sqlite --log L0.jsonl --shard 0/2 &
  python benchmarks/fast_vs_paper.py --db study.sqlite --log L1.jsonl --shard 1/2 &
  python benchmarks/fast_vs_paper.py --summary L0.jsonl L1.jsonl [--json summary.json]
A ``paper`` episode takes 30-110 s on one core: 40 designs x 2 seeds x 3 fidelities is about 2 CPU-hours.
"""

from __future__ import annotations

import argparse
import json
import math
import sqlite3
import time
from pathlib import Path

import numpy as np

FIDELITY_DEFS = {
    # name: (first_samples, samples, horizon_scale); paper and fast are glso's presets
    "fullh": (128, 32, 1.0),
}


def get_fid(name: str):
    from glso.control.fidelity import FIDELITIES, Fidelity

    if name in FIDELITIES:
        return FIDELITIES[name]
    first, samples, scale = FIDELITY_DEFS[name]
    return Fidelity(name, first, samples, scale, None, "candidate preset")


def ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties given their average rank."""
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    for value in np.unique(x):
        tied = x == value
        if tied.sum() > 1:
            r[tied] = r[tied].mean()
    return r


def spearman(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) < 3 or np.all(a == a[0]) or np.all(b == b[0]):
        return float("nan")
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def pick_designs(db: Path, tasks: list[str], n: int, min_reward: float) -> list[dict]:
    """Distinct valid designs spanning [min_reward, best] of each task's recorded rewards."""
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    picked: list[dict] = []
    per_task = [n // len(tasks) + (1 if i < n % len(tasks) else 0) for i in range(len(tasks))]
    for task, k in zip(tasks, per_task, strict=True):
        rows = conn.execute(
            "SELECT e.design_hash, MAX(e.reward), e.design, r.method, r.id FROM evaluations e "
            "JOIN runs r ON r.id = e.run_id WHERE e.task = ? AND e.valid = 1 AND e.reward >= ? "
            "GROUP BY e.design_hash ORDER BY MAX(e.reward)",
            (task, min_reward),
        ).fetchall()
        if len(rows) < k:
            raise SystemExit(f"{db}: only {len(rows)} distinct designs on {task} at or above {min_reward}")
        rewards = np.array([r[1] for r in rows])
        targets = np.linspace(min_reward, rewards.max(), k)
        free = np.ones(len(rows), bool)
        for t in targets:
            idx = np.flatnonzero(free)
            j = idx[np.argmin(np.abs(rewards[idx] - t))]
            free[j] = False
            h, rew, design, method, run_id = rows[j]
            picked.append(
                {"hash": h, "task": task, "recorded": rew, "method": method, "run": run_id, "design": design}
            )
    conn.close()
    return picked


def evaluate_all(args) -> None:
    from glso.control.evaluate import evaluate
    from glso.design.design_file import loads_design
    from glso.sim.version import sim_version

    designs = pick_designs(Path(args.db), args.tasks.split(","), args.designs, args.min_reward)
    k, n = (int(x) for x in args.shard.split("/"))
    mine = [d | {"index": i} for i, d in enumerate(designs) if i % n == k]
    log = Path(args.log)
    done: set[str] = set()
    if args.resume and log.exists():
        done = {json.loads(line)["hash"] for line in log.read_text().splitlines() if line.strip()}
    elif log.exists():
        log.unlink()
    seeds = [int(s) for s in args.mppi_seeds.split(",")]
    fids = args.fidelities.split(",")
    for d in mine:
        if d["hash"] in done:
            continue
        design = loads_design(d["design"], f"design {d['hash'][:10]}")
        row = {key: d[key] for key in ("index", "hash", "task", "recorded", "method", "run", "design")}
        row["sim"] = sim_version()  # the simulator version (glso.sim.version) of every episode below
        for fid in fids:
            for s in seeds:
                res = evaluate(design, d["task"], get_fid(fid), seed=s, threads=args.threads)
                row[f"{fid}_s{s}"] = res.reward if res.valid else None
                row[f"{fid}_s{s}_sec"] = round(res.seconds, 2)
        with log.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(
            f"[{d['index']:2d}] {d['task']} recorded {d['recorded']:.3f}: "
            + ", ".join(
                f"{f} "
                + "/".join(
                    f"{row[f'{f}_s{s}']:.3f}" if row[f"{f}_s{s}"] is not None else "invalid" for s in seeds
                )
                for f in fids
            ),
            flush=True,
        )
    print(f"shard {args.shard} finished {time.strftime('%Y-%m-%d %H:%M')}")


def summarize(args) -> dict:
    rows = []
    for path in args.summary:
        rows += [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    rows = list({r["hash"]: r for r in rows}.values())
    sims = {r.get("sim", 1) for r in rows}  # logs from before versions were recorded are version 1
    if len(sims) > 1:
        raise SystemExit(f"the logs mix simulator versions {sorted(sims)}; summarise each on its own")
    seeds = sorted(
        {int(k.split("_s")[1]) for r in rows for k in r if k.startswith("paper_s") and not k.endswith("_sec")}
    )
    fids = sorted(
        {
            k.split("_s")[0]
            for r in rows
            for k in r
            if "_s" in k
            and not k.endswith("_sec")
            and k.split("_s")[0] not in ("design", "index", "hash", "task", "recorded", "method", "run")
        },
        key=lambda f: (f != "paper", f),
    )
    keys = [f"{f}_s{s}" for f in fids for s in seeds]
    rows = [r for r in rows if all(r.get(k) is not None for k in keys)]  # valid at every fidelity/seed
    a, b = seeds[0], seeds[1]
    rng = np.random.default_rng(args.seed)
    out: dict = {"designs": len(rows), "sim": sims.pop(), "seeds": seeds, "fidelities": fids, "subsets": {}}
    cost = {f: float(np.mean([r[f"{f}_s{s}_sec"] for r in rows for s in seeds])) for f in fids}
    out["seconds_per_episode"] = cost

    def stats(sub: list[dict]) -> dict:
        m = {k: np.array([r[k] for r in sub]) for k in keys}

        def measures(ix: np.ndarray) -> dict[str, float]:
            res = {}
            for f in fids:
                res[f"ceiling[{f}]"] = spearman(m[f"{f}_s{a}"][ix], m[f"{f}_s{b}"][ix])
            for f in fids:
                if f == "paper":
                    continue
                cross = [spearman(m[f"{f}_s{s}"][ix], m[f"paper_s{t}"][ix]) for s in seeds for t in seeds]
                res[f"cross[{f}]"] = float(np.mean(cross))
                res[f"means[{f}]"] = spearman(
                    (m[f"{f}_s{a}"][ix] + m[f"{f}_s{b}"][ix]) / 2,
                    (m[f"paper_s{a}"][ix] + m[f"paper_s{b}"][ix]) / 2,
                )
                res[f"cross-ceiling[{f}]"] = res[f"cross[{f}]"] - res["ceiling[paper]"]
            return res

        point = measures(np.arange(len(sub)))
        boots: dict[str, list[float]] = {k: [] for k in point}
        for _ in range(args.boot):
            ix = rng.integers(0, len(sub), len(sub))
            for k, v in measures(ix).items():
                if math.isfinite(v):
                    boots[k].append(v)
        return {
            k: {
                "rho": point[k],
                "lo": float(np.percentile(boots[k], 2.5)),
                "hi": float(np.percentile(boots[k], 97.5)),
            }
            for k in point
        } | {"n": len(sub)}

    paper_mean = {r["hash"]: (r[f"paper_s{a}"] + r[f"paper_s{b}"]) / 2 for r in rows}
    out["subsets"]["all"] = stats(rows)
    high = [r for r in rows if paper_mean[r["hash"]] >= args.high]
    out["subsets"][f"paper mean >= {args.high}"] = stats(high)
    for name, sub in out["subsets"].items():
        print(f"\n{name}: {sub['n']} designs")
        for k, v in sub.items():
            if k != "n":
                print(f"  {k:24s} {v['rho']:+.3f}  (95% {v['lo']:+.3f} to {v['hi']:+.3f})")
    print("\nseconds per episode (one core): " + ", ".join(f"{f} {c:.1f}" for f, c in cost.items()))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", help="results database to draw designs from")
    ap.add_argument("--tasks", default="flat,frozen")
    ap.add_argument("--designs", type=int, default=40)
    ap.add_argument("--min-reward", type=float, default=4.0)
    ap.add_argument("--fidelities", default="paper,fast,fullh")
    ap.add_argument("--mppi-seeds", default="100,101")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--shard", default="0/1")
    ap.add_argument("--log", default="fast_vs_paper.jsonl")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--summary", nargs="+", help="summarise these logs instead of evaluating")
    ap.add_argument("--high", type=float, default=4.3)
    ap.add_argument("--boot", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.summary:
        summarize(args)
    elif args.db:
        evaluate_all(args)
    else:
        ap.error("give --db (evaluate) or --summary (summarise logs)")


if __name__ == "__main__":
    main()
