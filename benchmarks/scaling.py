"""Scaling of parallel runs and studies (issue 23): parallel efficiency and dispatch overhead of
``--parallel Q`` and of a study on a local Ray cluster, and the BO proposal time with Q points pending.

(a) At Q = 1, 2, 4, 8, 16 workers, with a stand-in evaluator that sleeps (``--sleep``, 5 s) and uses
    no CPU (``glso.exec.standin``), ``--per-worker`` evaluations per worker, method ``latent-random``
    (toy decoder: proposals cost milliseconds, so what is measured is dispatch: the runner, the store
    and Ray):
    * ``parallel``: one ``--parallel Q`` run of Q x per-worker evaluations; ideal = ceil(n / Q) x sleep,
      timed from the first ask to the last record (``Runner.wall_seconds``);
    * ``study``: a study of Q runs of per-worker evaluations each, Q at once
      (``run_study(..., backend="ray")``, what ``glso study --backend ray`` calls); ideal = per-worker
      x sleep, timed around the whole call (the runs' rows, locks and searchers included).
    Efficiency = ideal / wall; overhead per evaluation = (wall - ideal) / n; the driver's CPU time
    per evaluation beside it. Ray starts worker processes on demand, as many at once as the machine
    has cores, so a warm-up first runs rounds of Q stand-in evaluations until one round ran on Q
    processes (``warm_up_s``: what a fresh instance takes to have them; a fixed cost of the instance,
    not of an evaluation). With several ``--per-worker`` values (``4,8``), the overhead of each
    (kind, Q) is also fitted as fixed + n x per-evaluation (``split``).
(c) glso's proposal (one ``ask`` of an EI step: the GP fit, the kriging-believer conditioning on the
    pending points, EI maximisation, decoding) at 100/300/500 told points with 0..16 points pending,
    glso's default options, the toy decoder (a VAE's decode adds its own ~10 ms).
(b) sample efficiency (``--sample-efficiency``: flat, fast fidelity, 3 seeds, 100 evaluations,
    ``--parallel`` 1, 4, 8, real MPPI): hours on a small machine, run separately.

    python benchmarks/scaling.py                          # (a) and (c)
    python benchmarks/scaling.py --per-worker 4,8         # (a) with the fixed / per-evaluation split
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


class ProposalClock:
    """CPU seconds (of the thread that asks: a study's runs are threads) spent proposing: the
    searcher's ``ask`` and describing its candidate (design record, canonical hash), patched in
    around ``LatentRandom.ask`` and the parallel runner's ``describe_candidate``."""

    def __init__(self) -> None:
        import threading

        import glso.search.parallel as parallel
        from glso.search.latent_random import LatentRandom

        self.seconds = 0.0
        self.asks = 0
        self._lock = threading.Lock()
        ask, describe = LatentRandom.ask, parallel.describe_candidate

        def timed_ask(searcher):
            start = time.thread_time()
            try:
                return ask(searcher)
            finally:
                self._add(time.thread_time() - start, 1)

        def timed_describe(candidate, grammar):
            start = time.thread_time()
            try:
                return describe(candidate, grammar)
            finally:
                self._add(time.thread_time() - start, 0)

        LatentRandom.ask = timed_ask
        parallel.describe_candidate = timed_describe

    def _add(self, seconds: float, asks: int) -> None:
        with self._lock:
            self.seconds += seconds
            self.asks += asks

    def take(self) -> tuple[float, int]:
        """The seconds and asks since the last ``take``."""
        with self._lock:
            out = (self.seconds, self.asks)
            self.seconds, self.asks = 0.0, 0
        return out


def efficiency(workers: list[int], sleep: float, per_worker: list[int]) -> list[dict]:
    """(a): each Q of ``workers`` at each ``per_worker``, a ``--parallel Q`` run and a study of Q runs
    on one local Ray instance (its worker processes started by a warm-up first); with two or more
    ``per_worker`` values, the overhead split into a fixed and a per-evaluation part (``split``)."""
    import ray

    from glso.exec import ExecutorConfig, make_executor
    from glso.exec.ray_backend import start_local_ray
    from glso.exec.standin import StandInEvaluator
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    start_local_ray(max(workers))  # localhost only, no dashboard
    clock = ProposalClock()
    out = []
    try:
        executor = make_executor(ExecutorConfig(backend="ray", workers=max(workers)))
        with tempfile.TemporaryDirectory() as tmp:
            # warm-up: Ray starts worker processes on demand, at most as many at once as the machine
            # has cores (2 here); until max(workers) run, some evaluations wait for one to start
            started = warm_up(executor, max(workers))
            out.append({"warm_up_s": round(started, 2), "workers": max(workers)})
            print(json.dumps(out[-1]), flush=True)
            for p in per_worker:
                for q in workers:
                    warm_up(executor, max(workers))  # one round if no worker process was ended since
                    n = q * p
                    # Q = 1: one evaluation in flight, the sequential run's records, on Ray
                    config = RunConfig(
                        "latent-random", "flat", n, q, "smoke", "toy:4", threads=1, parallel=q, backend="ray"
                    )
                    with Store(Path(tmp) / f"q{q}-p{p}.sqlite") as store:
                        runner = Runner(store, config, evaluator=StandInEvaluator(sleep), executor=executor)
                        clock.take()
                        cpu = time.process_time()
                        result = runner.run()
                        cpu = time.process_time() - cpu
                    counted = sum(r.counted for r in result.records)
                    ideal = math.ceil(counted / q) * sleep
                    row = _row("parallel", q, p, counted, runner.wall_seconds, ideal, cpu, clock.take())
                    out.append(row)
                    clock.take()
                    out.append(study_efficiency(Path(tmp) / f"study-q{q}-p{p}.sqlite", q, p, sleep, clock))
    finally:
        ray.shutdown()
    if len(set(per_worker)) > 1:
        out += split(out)
    return out


def warm_up(executor, workers: int, sleep: float = 2.0, rounds: int = 30) -> float:
    """Rounds of ``workers`` stand-in evaluations at once (``sleep`` s each) until one round ran on
    ``workers`` different processes: the seconds a fresh Ray instance took to have them all."""
    import random

    from glso.control.task import get_task
    from glso.exec import EvalRequest
    from glso.exec.standin import StandInEvaluator
    from glso.grammar.derive import random_derivation
    from glso.grammar.loader import load_grammar
    from glso.sim.version import sim_version

    graph = random_derivation(load_grammar(None), random.Random(0)).graph
    task, evaluator = get_task("flat"), StandInEvaluator(sleep)
    start = time.perf_counter()
    for _ in range(rounds):
        left = [
            executor.submit(EvalRequest(k, graph, task, "smoke", k, 1, "reject", sim_version(), evaluator))
            for k in range(workers)
        ]
        processes = set()
        while left:
            done = executor.wait(left)
            processes |= {executor.outcome(s).worker for s in done}
            left = [s for s in left if s not in done]
        if len(processes) == workers:
            return time.perf_counter() - start
    raise SystemExit(f"Ray did not run {workers} evaluations at once in {rounds} rounds")


def study_efficiency(db: Path, workers: int, per_worker: int, sleep: float, clock: ProposalClock) -> dict:
    """A study of ``workers`` runs of ``per_worker`` evaluations each, ``workers`` at once on Ray
    (``run_study(..., backend="ray")``, what ``glso study --backend ray`` calls): ideal wall =
    ``per_worker * sleep``, every run's evaluations one at a time. Timed around the whole call: the
    runs' store rows and locks, their searchers and the study's threads are in it."""
    from glso.exec.standin import StandInEvaluator
    from glso.study import build_jobs
    from glso.study.execute import run_study

    jobs = build_jobs(["flat"], ["latent-random"], list(range(workers)), per_worker, "smoke", db, "toy:4", 1)
    start, cpu = time.perf_counter(), time.process_time()
    outcomes = run_study(jobs, workers, backend="ray", evaluator=StandInEvaluator(sleep))
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    if {o["status"] for o in outcomes} != {"done"}:
        raise SystemExit(f"study at {workers} workers: {[o.get('error') for o in outcomes]}")
    n = sum(o["evaluations"] for o in outcomes)
    return _row("study", workers, per_worker, n, wall, per_worker * sleep, cpu, clock.take())


def _row(
    kind: str, q: int, per_worker: int, n: int, wall: float, ideal: float, cpu: float, proposals: tuple
) -> dict:
    """One (kind, Q, per-worker) result; ``cpu``: the driver process's CPU seconds (its threads,
    Ray's included); ``proposals``: (CPU seconds, asks) of ``ProposalClock``."""
    proposing, asks = proposals
    row = {
        "kind": kind,
        "workers": q,
        "per_worker": per_worker,
        "evaluations": n,
        "wall_s": round(wall, 2),
        "ideal_s": ideal,
        "efficiency": round(ideal / wall, 3),
        "overhead_ms_per_eval": round(1000 * (wall - ideal) / n, 1),
        "driver_cpu_ms_per_eval": round(1000 * cpu / n, 1),
        "proposal_cpu_ms_per_eval": round(1000 * proposing / n, 1),
        "dispatch_cpu_ms_per_eval": round(1000 * (cpu - proposing) / n, 1),
        "asks_per_eval": round(asks / n, 2),  # repeats: asked and recorded, not evaluated
    }
    print(json.dumps(row), flush=True)
    return row


def split(rows: list[dict]) -> list[dict]:
    """The overhead (wall - ideal) of each (kind, Q) fitted as ``fixed + n * per_eval`` over its
    ``per_worker`` values (least squares; exact with two): what does not grow with the evaluations
    (starting the run, its first dispatch) apart from what each evaluation costs."""
    out = []
    for kind, q in sorted({(r["kind"], r["workers"]) for r in rows if "kind" in r}):
        points = [
            (r["evaluations"], r["wall_s"] - r["ideal_s"])
            for r in rows
            if (r.get("kind"), r.get("workers")) == (kind, q)
        ]
        if len({n for n, _ in points}) < 2:
            continue
        mean_n = sum(n for n, _ in points) / len(points)
        mean_o = sum(o for _, o in points) / len(points)
        slope = sum((n - mean_n) * (o - mean_o) for n, o in points) / sum(
            (n - mean_n) ** 2 for n, _ in points
        )
        row = {
            "split": kind,
            "workers": q,
            "fixed_s": round(mean_o - slope * mean_n, 3),
            "per_eval_ms": round(1000 * slope, 2),
        }
        print(json.dumps(row), flush=True)
        out.append(row)
    return out


def proposal_times(points: list[int], pending: list[int], repeats: int) -> list[dict]:
    import numpy as np

    from glso.control.task import get_task
    from glso.grammar.loader import load_grammar
    from glso.search.base import Record, SearchContext
    from glso.search.latent_bo import ToyDecoder
    from glso.search.registry import get_method
    from glso.search.runner import describe_candidate
    from glso.search.threads import single_threaded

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
                with single_threaded():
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
    parser.add_argument(
        "--per-worker", default="4", help="(a)'s evaluations per worker; several (4,8): overhead split"
    )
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
        efficiency(
            [int(w) for w in args.workers.split(",")],
            args.sleep,
            [int(p) for p in args.per_worker.split(",")],
        )
    proposal_times(
        [int(n) for n in args.gp_points.split(",")], [int(q) for q in args.pending.split(",")], args.repeats
    )


if __name__ == "__main__":
    main()
