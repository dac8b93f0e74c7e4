"""Scaling of parallel runs (issue 23): parallel efficiency and dispatch overhead of ``--parallel Q``
on a local Ray cluster, and the BO proposal time with Q points pending.

(a) ``--parallel Q`` at Q = 1, 2, 4, 8, 16 workers with a stand-in evaluator that sleeps (``--sleep``,
    5 s) and uses no CPU (``glso.exec.standin``), ``--per-worker`` evaluations per worker, method
    ``latent-random`` (proposals cost microseconds, so what is measured is dispatch: the runner, the
    store and Ray). Efficiency = ideal / wall, ideal = ceil(n / Q) * sleep; overhead per evaluation
    = (wall - ideal) / n, the driver's serial cost per evaluation.
(c) glso's proposal (one ``ask`` of an EI step: the GP fit, the kriging-believer conditioning on the
    pending points, EI maximisation, decoding) at 100/300/500 told points with 0..16 points pending,
    glso's default options, the toy decoder (a VAE's decode adds its own ~10 ms).
(b) sample efficiency (``--sample-efficiency``: flat, fast fidelity, 3 seeds, 100 evaluations,
    ``--parallel`` 1, 4, 8, real MPPI): hours on a small machine, run separately.

    python benchmarks/scaling.py                          # (a) and (c)
    python benchmarks/scaling.py --proposals-only         # (c)
    python benchmarks/scaling.py --sample-efficiency      # (b)
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from pathlib import Path


def efficiency(workers: list[int], sleep: float, per_worker: int) -> list[dict]:
    import ray

    from glso.exec import ExecutorConfig, make_executor
    from glso.exec.ray_backend import start_local_ray
    from glso.exec.standin import StandInEvaluator
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    start_local_ray(max(workers))  # localhost only, no dashboard
    out = []
    try:
        executor = make_executor(ExecutorConfig(backend="ray", workers=max(workers)))
        with tempfile.TemporaryDirectory() as tmp:
            # warm-up: start Ray's worker processes (and their imports) before timing
            warm = RunConfig(
                "latent-random", "flat", max(workers), 99, "smoke", "toy:4", threads=1, parallel=max(workers)
            )
            with Store(Path(tmp) / "warm.sqlite") as store:
                Runner(store, warm, evaluator=StandInEvaluator(1.0), executor=executor).run()
            for q in workers:
                n = q * per_worker
                # Q = 1: one evaluation in flight, the sequential run's records, on Ray
                config = RunConfig(
                    "latent-random", "flat", n, q, "smoke", "toy:4", threads=1, parallel=q, backend="ray"
                )
                with Store(Path(tmp) / f"q{q}.sqlite") as store:
                    runner = Runner(store, config, evaluator=StandInEvaluator(sleep), executor=executor)
                    result = runner.run()
                wall = runner.wall_seconds
                counted = sum(r.counted for r in result.records)
                ideal = math.ceil(counted / q) * sleep
                row = {
                    "workers": q,
                    "evaluations": counted,
                    "wall_s": round(wall, 2),
                    "ideal_s": ideal,
                    "efficiency": round(ideal / wall, 3),
                    "overhead_ms_per_eval": round(1000 * (wall - ideal) / counted, 1),
                }
                print(json.dumps(row), flush=True)
                out.append(row)
    finally:
        ray.shutdown()
    return out


def proposal_times(points: list[int], pending: list[int], repeats: int) -> list[dict]:
    import numpy as np

    from glso.control.task import get_task
    from glso.grammar.loader import load_grammar
    from glso.search.base import Record, SearchContext
    from glso.search.latent_bo import ToyDecoder, torch_threads
    from glso.search.registry import get_method
    from glso.search.runner import describe_candidate

    grammar = load_grammar(None)
    spec = get_method("glso")
    options = spec.resolve_options({"explore_every": 0})
    decoder = ToyDecoder(grammar, latent_dim=8)
    out = []
    for n in points:
        for q in pending:
            context = SearchContext("glso", get_task("flat"), 1, 10_000, grammar, options, decoder, max(2, q))
            searcher = spec.build(context)
            rng = np.random.default_rng(n)
            z = rng.uniform(-3, 3, size=(n, 8))
            y = 4 + np.sin(z[:, 0]) + 0.1 * rng.standard_normal(n)
            for k in range(n):  # told records (the domain reduction runs on them as in a run)
                searcher.tell(
                    Record(
                        k,
                        k + 1,
                        z[k],
                        "{}",
                        f"h{k}",
                        float(y[k]),
                        True,
                        None,
                        0.0,
                        0,
                        False,
                        None,
                        True,
                        0,
                        1,
                    )
                )
            for _ in range(q):  # q asks out
                c = searcher.ask()
                searcher.add_pending(c, describe_candidate(c, grammar)[1])
            times, cpu = [], []
            for _ in range(repeats):
                with torch_threads(1):
                    start, start_cpu = time.perf_counter(), time.process_time()
                    searcher.ask()
                    times.append(time.perf_counter() - start)
                    cpu.append(time.process_time() - start_cpu)
            row = {
                "gp_points": n,
                "pending": q,
                "ask_s": round(float(np.median(times)), 3),
                "ask_cpu_s": round(float(np.median(cpu)), 3),
            }
            print(json.dumps(row), flush=True)
            out.append(row)
    return out


def sample_efficiency(seeds: list[int], budget: int, qs: list[int], db: Path) -> list[dict]:
    """Each (Q, seed) run to its budget (resumable: a rerun continues the run of the same key), then
    the best recorded reward at ``budget`` counted evaluations. Several processes may share ``db``
    (one per Q, say), as a study's workers do."""
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    out = []
    with Store(db) as store:
        for q in qs:
            for seed in seeds:
                config = RunConfig("glso", "flat", budget, seed, "fast", None, threads=1, parallel=q)
                result = Runner(store, config).run()
                best = max(r.reward for r in result.records if r.counted and r.reward is not None)
                row = {"parallel": q, "seed": seed, "best": round(best, 4)}
                print(json.dumps(row), flush=True)
                out.append(row)
    for q in qs:
        bests = [r["best"] for r in out if r["parallel"] == q]
        mean = sum(bests) / len(bests)
        sd = (sum((b - mean) ** 2 for b in bests) / max(1, len(bests) - 1)) ** 0.5
        print(
            json.dumps({"parallel": q, "seeds": len(bests), "mean_best": round(mean, 4), "sd": round(sd, 4)})
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", default="1,2,4,8,16")
    parser.add_argument("--sleep", type=float, default=5.0)
    parser.add_argument("--per-worker", type=int, default=4)
    parser.add_argument("--gp-points", default="100,300,500")
    parser.add_argument("--pending", default="0,4,8,16")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sample-efficiency", action="store_true")
    parser.add_argument("--parallel", default="1,4,8", help="(b)'s values of --parallel")
    parser.add_argument("--seeds", default="0,1,2", help="(b)'s run seeds")
    parser.add_argument("--budget", type=int, default=100, help="(b)'s evaluations per run")
    parser.add_argument("--proposals-only", action="store_true", help="(c) only")
    parser.add_argument("--db", default="scaling.sqlite", help="(b)'s database (resumable)")
    args = parser.parse_args()
    import ray

    print(
        f"# {platform.processor() or platform.machine()}, "
        f"Python {sys.version.split()[0]}, Ray {ray.__version__}"
    )
    if args.sample_efficiency:
        sample_efficiency(
            [int(s) for s in args.seeds.split(",")],
            args.budget,
            [int(q) for q in args.parallel.split(",")],
            Path(args.db),
        )
        return
    if not args.proposals_only:
        efficiency([int(w) for w in args.workers.split(",")], args.sleep, args.per_worker)
    proposal_times(
        [int(n) for n in args.gp_points.split(",")], [int(q) for q in args.pending.split(",")], args.repeats
    )


if __name__ == "__main__":
    main()
