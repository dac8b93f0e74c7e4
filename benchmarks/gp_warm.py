"""The GP fit of latent BO, full (GLSO's starts plus glso's scan) against warm-started, on a stored run.

Replays the EI steps of a finished ``glso`` run from a results database: at each chosen step the GP is
fitted to the points the run had then, once in full (what the run did: ``fit_gp`` with the run's
options and the step's generator; checked against the length scale the run recorded) and once
warm-started from the length scale the run's previous EI step fitted (``gp_warm``, with the same
full-fit fallback).
Prints, per step, the number of points, both times, the ratio and how many nats of log marginal
likelihood the warm fit gave up (0 when it found the same optimum), plus EI maximisation's time for
scale. All in one process, one torch thread, in one run, so the ratio is like for like.

    python benchmarks/gp_warm.py --db benchmarks/results/baselines-fast/study.sqlite --run 12 --steps 12
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np


def step_rng(seed: int, step: int) -> np.random.Generator:
    """The generator of the GP fit's restarts at ``step`` (``SearchContext.rng(step, 1)``)."""
    from glso.search.base import SearchContext

    return SearchContext("glso", None, seed, 0, None, {}, None).rng(step, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--db", required=True)
    parser.add_argument("--run", type=int, required=True, help="a finished glso run")
    parser.add_argument("--steps", type=int, default=12, help="EI steps to replay, spread over the run")
    parser.add_argument("--ei", action="store_true", help="also time the EI maximisation at each step")
    args = parser.parse_args()

    import torch

    from glso.records.store import Store
    from glso.search.latent_bo import expected_improvement, fit_gp, maximize_acquisition

    torch.set_num_threads(1)
    with Store(args.db, create=False) as store:
        run = store.get_run(args.run)
        records = store.records(run.id)
    if run.method != "glso":
        raise SystemExit(f"run {run.id} is a {run.method} run, not glso")
    opts = run.resolved_options
    x_all = np.stack([np.asarray(r.latent, float) for r in records])
    y_all = np.asarray([3.8 if r.reward is None else float(r.reward) for r in records])
    ei_steps = [r.step for r in records if r.info.get("phase") == "ei" and "lengthscale" in r.info]
    if len(ei_steps) < 2:
        raise SystemExit(f"run {run.id} has fewer than two EI steps")
    chosen = sorted({ei_steps[int(i)] for i in np.linspace(1, len(ei_steps) - 1, args.steps)})
    previous = {b: a for a, b in itertools.pairwise(ei_steps)}
    print(f"run {run.label}: {len(records)} records, {len(ei_steps)} EI steps; replaying {len(chosen)}")
    print("| step | points | full s | warm s | full / warm | warm fit | warm shortfall (nats) | EI max s |")
    print("|---|---|---|---|---|---|---|---|")
    ratios, shortfalls = [], []
    for step in chosen:
        x, y = x_all[:step], y_all[:step]
        fit = {"noise": opts["noise"], "restarts": opts["gp_restarts"], "scan": opts["gp_scan"]}
        t0 = time.perf_counter()
        full = fit_gp(x, y, rng=step_rng(run.seed, step), **fit)  # the run's own fit of this step
        t1 = time.perf_counter()
        warm = fit_gp(
            x, y, rng=step_rng(run.seed, step), warm_start=records[previous[step]].info["lengthscale"], **fit
        )
        t2 = time.perf_counter()
        if abs(full.lengthscale - records[step].info["lengthscale"]) > 1e-6 * full.lengthscale:
            print(f"(step {step}: the replayed fit differs from the run's: {full.lengthscale} vs "
                  f"{records[step].info['lengthscale']})")  # fmt: skip
        ei_s = "-"
        if args.ei:
            y_max = float(np.max(y))

            def acq(xt, gp=full, y_max=y_max):
                mu, sigma = gp.predict(xt)
                return expected_improvement(mu, sigma, y_max, opts["xi"])

            bounds = np.tile([-opts["bound"], opts["bound"]], (x.shape[1], 1)).astype(float)
            t3 = time.perf_counter()
            maximize_acquisition(acq, bounds, np.random.default_rng(step), opts["n_warmup"], opts["n_starts"])
            ei_s = f"{time.perf_counter() - t3:.3f}"
        short = full.log_marginal_likelihood - warm.log_marginal_likelihood
        ratios.append((t1 - t0) / (t2 - t1))
        shortfalls.append(short)
        cells = f"{t1 - t0:.3f} | {t2 - t1:.3f} | {ratios[-1]:.1f} | {warm.fit} | {short:.2e} | {ei_s}"
        print(f"| {step} | {len(y)} | {cells} |", flush=True)
    print(
        f"full / warm {min(ratios):.1f}-{max(ratios):.1f}x, median {np.median(ratios):.1f}x; warm "
        f"shortfall: max {max(shortfalls):.2e} nats, {sum(s > 1e-6 for s in shortfalls)} of "
        f"{len(shortfalls)} steps above 1e-6"
    )


if __name__ == "__main__":
    main()
