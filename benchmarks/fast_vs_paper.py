"""Rank agreement of cheap fidelities with ``paper`` on random designs (issue 3).

Draws random terminal designs from the default grammar (``random_derivation`` with
``random.Random(base_seed + i)``), skips repeated robots (canonical design hash) and designs that
self-collide at rest (invalid at every fidelity) and evaluates the rest on ``flat`` with MPPI
seed 0 at ``paper``, ``fast`` and a cheaper candidate ``fast8x`` (64 samples first, then 16; half
horizon). Each design's result is appended to
a JSON-lines log as soon as it is known (``--resume`` continues a log). At the end it prints the
Spearman rank correlation of each cheap fidelity's scores with ``paper``'s over the designs valid at
both (and over the designs that move, paper score more than 0.02 from the rest score 4.0), and the
mean time of each fidelity. ``--resume`` on a complete log only prints the summary.

Usage: python benchmarks/fast_vs_paper.py [--designs 30] [--log fast_vs_paper.jsonl] [--resume]
This takes long (about 30 x 45 s on 2 cores): run it in the background with nohup.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import time
from pathlib import Path

import numpy as np

from glso.control.evaluate import evaluate
from glso.control.fidelity import Fidelity, get_fidelity
from glso.design.canonical import design_hash
from glso.design.robot import build_robot
from glso.grammar.derive import derive, random_derivation
from glso.grammar.loader import load_grammar
from glso.sim.presim import presimulate

#: Designs whose paper score is within this of 4.0 barely move (rest scores exactly 4.0).
MOVING = 0.02

CANDIDATES = {
    "fast": get_fidelity("fast"),
    "fast8x": Fidelity("fast8x", 64, 16, 0.5, None, "64 then 16 samples, half horizon"),
}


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
    if len(a) < 3:
        return float("nan")
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=30, help="designs to evaluate")
    ap.add_argument("--base-seed", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--log", default="fast_vs_paper.jsonl")
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args()
    grammar = load_grammar(None)
    log = Path(args.log)
    rows = []
    if args.resume and log.exists():
        rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    elif log.exists():
        log.unlink()
    for r in rows:  # logs from before hashes were recorded
        r.setdefault("hash", design_hash(derive(grammar, r["rules"])))
    draw = max((r["draw"] + 1 for r in rows), default=0)
    rows = list({r["hash"]: r for r in reversed(rows)}.values())[::-1]  # first of each robot
    done = {r["hash"] for r in rows}
    skipped = 0
    while len(rows) < args.designs:
        derivation = random_derivation(grammar, random.Random(args.base_seed + draw))
        draw += 1
        key = design_hash(derivation.graph)
        if key in done:  # the same robot from another rule sequence
            continue
        robot = build_robot(derivation.graph)
        if robot.n_dofs == 0 or presimulate(robot).self_collision:
            skipped += 1
            continue
        done.add(key)
        row = {
            "draw": draw - 1,
            "hash": key,
            "rules": list(derivation.rules),
            "links": len(robot.links),
            "dofs": robot.n_dofs,
        }
        for name, fid in [("paper", get_fidelity("paper")), *CANDIDATES.items()]:
            result = evaluate(robot, "flat", fid, seed=0, threads=args.threads)
            row[name] = result.reward if result.valid else None
            row[f"{name}_s"] = round(result.seconds, 3)
        rows.append(row)
        with log.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(
            f"[{len(rows):2d}/{args.designs}] {row['links']:2d} links {row['dofs']:2d} dofs: "
            + ", ".join(f"{n} {row[n]} ({row[n + '_s']:.1f} s)" for n in ("paper", *CANDIDATES)),
            flush=True,
        )
    print(f"\n{len(rows)} designs ({skipped} self-colliding or DOF-less draws skipped), flat, seed 0")
    paper_s = np.mean([r["paper_s"] for r in rows])
    print(f"paper: mean {paper_s:.1f} s per design")
    for name in CANDIDATES:
        pairs = [(r[name], r["paper"]) for r in rows if r[name] is not None and r["paper"] is not None]
        rho = spearman([p[0] for p in pairs], [p[1] for p in pairs])
        secs = np.mean([r[f"{name}_s"] for r in rows])
        pearson = float(np.corrcoef(*zip(*pairs, strict=True))[0, 1]) if len(pairs) > 2 else math.nan
        moving = [(a, b) for a, b in pairs if abs(b - 4.0) > MOVING]
        rho_moving = spearman([p[0] for p in moving], [p[1] for p in moving])
        print(
            f"{name}: Spearman rho vs paper {rho:.3f} over {len(pairs)} designs valid at both "
            f"(Pearson {pearson:.3f}); rho {rho_moving:.3f} over the {len(moving)} designs whose paper "
            f"score is more than {MOVING} from 4.0 (the rest stand still); "
            f"mean {secs:.1f} s per design ({paper_s / secs:.1f}x cheaper)"
        )
    stamp = time.strftime("%Y-%m-%d %H:%M")
    print(f"finished {stamp}")


if __name__ == "__main__":
    main()
