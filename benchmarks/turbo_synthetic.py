"""``glso`` vs ``glso-turbo`` on a noisy synthetic objective in a latent box (no MuJoCo, no VAE).

A stand-in decoder cuts the latent box [-3, 3]^d into axis-aligned cells of width ``--cell``; each
cell seeds a random grammar derivation (so nearby points decode to the same design, as a VAE's greedy
decoder does). A design's true score is a smooth two-bump function of its cell's centre,
4 + 1.5 exp(-|c - a|^2 / 4.5) + 0.8 exp(-|c - b|^2 / 2) with a, b fixed random points of [-2, 2]^d;
each evaluation adds Gaussian noise of sd ``--noise`` drawn from the evaluation's MPPI seed (so a
replicate scores differently, as MPPI does). Both methods run through the real runner (accounting,
repeat cache, replicates) with the same seeds, ``init`` and budget; every other option is the
method's default (``glso``: GLSO's faithful BO with full GP fits).

Per run it reports the true score of the design with the best noisy score (what a report shows), of
``glso-turbo``'s final incumbent by posterior mean (``final_incumbent``), and the best true score
among the designs evaluated; means over seeds, and the records each run needed. This is a synthetic
check of the mechanics, not evidence about robot design: the judging study is MuJoCo's.

    python benchmarks/turbo_synthetic.py --dim 8 --budget 80 --init 20 --seeds 0,1,2,3 --log out.jsonl
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


class CellDecoder:
    """Latent point -> the design of its cell (a random derivation seeded by the cell); remembers
    which cell each design hash came from first."""

    def __init__(self, grammar, dim: int, cell: float) -> None:
        self.grammar, self._dim, self.cell = grammar, dim, cell
        self.cache: dict = {}
        self.cell_of: dict[str, tuple[int, ...]] = {}

    @property
    def latent_dim(self) -> int:
        return self._dim

    def decode(self, z):
        from glso.design.canonical import design_hash
        from glso.grammar.derive import random_derivation

        key = tuple(int(c) for c in np.floor(np.asarray(z) / self.cell))
        if key not in self.cache:
            graph = random_derivation(self.grammar, random.Random(f"cell:{key}")).graph
            self.cache[key] = graph
            self.cell_of.setdefault(design_hash(graph), key)
        return self.cache[key].copy()


class Objective:
    def __init__(self, dim: int, cell: float, noise: float, seed: int = 12345) -> None:
        rng = np.random.default_rng(seed)
        self.a, self.b = rng.uniform(-2, 2, dim), rng.uniform(-2, 2, dim)
        self.cell, self.noise = cell, noise

    def true(self, key: tuple[int, ...]) -> float:
        c = (np.asarray(key) + 0.5) * self.cell
        return float(
            4 + 1.5 * np.exp(-np.sum((c - self.a) ** 2) / 4.5) + 0.8 * np.exp(-np.sum((c - self.b) ** 2) / 2)
        )


def run_one(method: str, seed: int, args, grammar) -> dict:
    from glso.design.canonical import design_hash
    from glso.records.record import best_record
    from glso.records.store import Store
    from glso.search.base import SearchContext
    from glso.search.runner import RunConfig, Runner
    from glso.search.turbo import final_incumbent

    decoder = CellDecoder(grammar, args.dim, args.cell)
    objective = Objective(args.dim, args.cell, args.noise)

    def evaluator(graph, task, fidelity, mppi_seed, threads, policy):
        value = objective.true(decoder.cell_of[design_hash(graph)])
        noise = np.random.default_rng(mppi_seed).normal(0, objective.noise)
        return SimpleNamespace(reward=value + noise, valid=True, reason=None, physics_steps=1, inputs=None)

    with tempfile.TemporaryDirectory() as tmp, Store(Path(tmp) / "s.sqlite") as store:
        config = RunConfig(
            method, "flat", args.budget, seed=seed, fidelity="smoke", options={"init": args.init}
        )
        runner = Runner(
            store, config, decoder=decoder, model_label="cells", evaluator=evaluator, grammar=grammar
        )
        start = time.perf_counter()
        result = runner.run()
        seconds = time.perf_counter() - start
        records = result.records
    true_of = {r.design_hash: objective.true(decoder.cell_of[r.design_hash]) for r in records}
    best = best_record(records)
    out = {
        "method": method,
        "seed": seed,
        "records": len(records),
        "repeats": sum(r.repeat for r in records),
        "replicates": sum(r.replicate_of is not None for r in records),
        "seconds": round(seconds, 1),
        "best_noisy_score": best.reward,
        "true_of_best_noisy": true_of[best.design_hash],
        "best_true_evaluated": max(true_of.values()),
    }
    if method == "glso-turbo":
        context = SearchContext(method, runner.task, seed, args.budget, grammar, runner.options, decoder)
        inc = final_incumbent(context, records)
        out["true_of_incumbent"] = true_of[inc.design_hash]
        out["incumbent_mean"] = inc.mean
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=8)
    ap.add_argument("--cell", type=float, default=0.5)
    ap.add_argument("--noise", type=float, default=0.15)
    ap.add_argument("--budget", type=int, default=80)
    ap.add_argument("--init", type=int, default=20)
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--methods", default="glso,glso-turbo")
    ap.add_argument("--log", default=None, help="append one JSON line per run")
    args = ap.parse_args()
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    rows = []
    for seed in [int(s) for s in args.seeds.split(",")]:
        for method in args.methods.split(","):
            row = run_one(method, seed, args, grammar)
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.log:
                with open(args.log, "a") as fh:
                    fh.write(json.dumps({**row, "args": vars(args)}) + "\n")
    print(
        "| method | runs | true score of best noisy | of incumbent (posterior mean) | best true evaluated |"
    )
    print("|---|---|---|---|---|")
    for method in args.methods.split(","):
        mine = [r for r in rows if r["method"] == method]
        inc = [r["true_of_incumbent"] for r in mine if "true_of_incumbent" in r]
        inc_text = f"{np.mean(inc):.3f}" if inc else "-"
        noisy = np.mean([r["true_of_best_noisy"] for r in mine])
        found = np.mean([r["best_true_evaluated"] for r in mine])
        print(f"| {method} | {len(mine)} | {noisy:.3f} | {inc_text} | {found:.3f} |")


if __name__ == "__main__":
    main()
