"""A searcher's step with numpy's and scipy's BLAS pools at their default thread count against one thread.

numpy and scipy each load their own OpenBLAS, whose pools start with a thread per core.
``glso.search.threads.single_threaded``, what every searcher's step runs under, also limits those
pools to one thread (torch was on one thread before and stays so). This script replays a stored run
of a results database: for each ``--at`` K it restores the run's searcher from its first K records and
times ``ask()``, the whole step a study's worker takes between two evaluations (for ``glso``: the GP
fit over every point so far, the EI maximisation and the decoding of the point; for ``glso-turbo``:
its GP fit, incumbent, log-NEI maximisation and decoding), both ways alternated in one process:

* ``default``: the previous code's context (one torch thread; the BLAS pools as the process has them);
* ``one``: ``single_threaded`` (one thread in every BLAS pool too).

It prints CPU seconds of the process (all its threads: what the step takes away from the study's
other workers) and wall seconds, medians over ``--repeats``, and checks that both ways propose the
same latent point and design, bit for bit, and that they equal the step the run recorded.

Usage (a database with a ``glso`` or ``glso-turbo`` run; the run's model file must be where its
record says, or be the shipped model)::

    python benchmarks/blas_threads.py --db benchmarks/results/study-v2/study.sqlite --run 8 --at 200,400
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import time
from collections.abc import Iterator

import numpy as np
import torch


@contextlib.contextmanager
def torch_only() -> Iterator[None]:
    """The previous searcher context: one torch thread, the BLAS pools untouched."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def main() -> None:
    import glso.search.latent_bo as latent_bo
    import glso.search.threads as threads_module
    from glso.control.task import get_task
    from glso.grammar.loader import load_grammar
    from glso.records.store import open_readonly
    from glso.search.base import SearchContext
    from glso.search.registry import get_method
    from glso.search.threads import blas_controller, single_threaded

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True)
    ap.add_argument("--run", type=int, required=True, help="a glso or glso-turbo run (glso runs list)")
    ap.add_argument("--at", default="200,400", help="records restored before the timed step")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    with open_readonly(args.db) as store:
        run = store.get_run(args.run)
        records = store.records(run.id)
    if run.method not in ("glso", "glso-turbo"):
        raise SystemExit(f"run {run.id} is a {run.method} run; this replays glso and glso-turbo runs")
    grammar = load_grammar(None)
    decoder, _, _ = latent_bo.resolve_decoder(run.model_path or run.model.partition("@")[0], grammar)
    blas = [p for p in blas_controller().info() if p["user_api"] == "blas"]
    pools = ", ".join(f"{p['internal_api']} {p['version']}: {p['num_threads']} threads" for p in blas)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f}; torch {torch.__version__}; BLAS pools: {pools}"
    )
    print(f"run {run.id}: {run.method} {run.task} seed {run.seed}, {len(records)} records")
    print("| records before the step | phase | default: CPU s (wall s) | one thread: CPU s (wall s) "
          "| CPU ratio | same point, = recorded |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    ways = {"default": torch_only, "one": single_threaded}
    task, options = get_task(run.task), run.resolved_options
    for k in [int(s) for s in args.at.split(",")]:
        if not 0 < k < len(records):
            raise SystemExit(f"--at {k}: the run has {len(records)} records")
        times: dict[str, list[tuple[float, float]]] = {w: [] for w in ways}
        same = True
        for _ in range(args.repeats):
            latents = {}
            for way, threads in ways.items():
                # what LatentBO.ask enters (bound at import), and what TurboBO.ask imports
                latent_bo.single_threaded = threads_module.single_threaded = threads
                context = SearchContext(run.method, task, run.seed, run.budget, grammar, options, decoder)
                searcher = get_method(run.method).build(context)
                searcher.restore(records[:k])
                c0, w0 = time.process_time(), time.perf_counter()
                candidate = searcher.ask()
                times[way].append((time.process_time() - c0, time.perf_counter() - w0))
                latents[way] = candidate.latent
            same = same and all(np.array_equal(z, records[k].latent) for z in latents.values())
        latent_bo.single_threaded = threads_module.single_threaded = single_threaded
        d, o = (tuple(float(v) for v in np.median(times[w], axis=0)) for w in ways)
        phase = records[k].info.get("phase")
        cells = f"{d[0]:.2f} ({d[1]:.2f}) | {o[0]:.2f} ({o[1]:.2f}) | {d[0] / o[0]:.2f}"
        print(f"| {k} | {phase} | {cells} | {same} |")


if __name__ == "__main__":
    main()
