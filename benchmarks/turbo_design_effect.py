"""Does a design-level random effect describe a ``glso-turbo`` run's scores better than its GP does?

``glso-turbo``'s GP (``glso.search.turbo``) models a score as f(z) + noise over the latent point z:
every departure of a design's score from the smooth f counts as MPPI noise. But many latent points
decode to one design, and the map from latent point to design is a step function, so a design may
sit above or below f by an amount of its own, the same at each of its evaluations. This script
refits a stored run's points (``TurboBO.restore``: the same unit-cube points and scores the run's GP
saw) under two models, by maximum marginal likelihood (ARD Matern-5/2, constant mean, on the
standardised scores; three starts each):

* ``gp``: K = s^2 k(z, z') + sigma^2 I, the run's model class;
* ``gp + design``: K + tau^2 [same design], a random effect per design (tau, the design sd).

It prints each model's negative log marginal likelihood (lower is better; the second has one more
parameter), the fitted noise, signal and design sds in reward units, the pooled within-design sd of
the run's replicated designs (an estimate of the MPPI noise that needs no model), and a
leave-one-design-out error: each distinct design's mean score predicted from the other designs'
points. It also names each model's incumbent: the evaluated valid design with the highest posterior
mean of its score (f, or f plus its design's effect), as ``glso-turbo`` picks one. Nothing is
simulated unless ``--rescore N`` asks for those incumbents to be scored with MPPI seeds 0..N-1 at
``--fidelity`` (default ``paper``), through the report's episode cache ``--cache`` (episodes already
there are not run again; new ones are added to it).

Usage::

    python benchmarks/turbo_design_effect.py --db benchmarks/results/study-v2/study.sqlite --runs 5,6 \
        --rescore 4 --cache benchmarks/results/study-v2/report/rescore.jsonl
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict

import numpy as np
import scipy.optimize
import torch


def matern52(x1: torch.Tensor, x2: torch.Tensor, ls: torch.Tensor) -> torch.Tensor:
    s5 = math.sqrt(5.0) * torch.cdist(x1 / ls, x2 / ls)
    return (1.0 + s5 + s5 * s5 / 3.0) * torch.exp(-s5)


def covariance(theta: torch.Tensor, x: torch.Tensor, same: torch.Tensor, design: bool) -> torch.Tensor:
    d = x.shape[1]
    k = torch.exp(theta[d]) * matern52(x, x, torch.exp(theta[:d]))
    if design:
        k = k + torch.exp(theta[d + 2]) * same
    return k + (torch.exp(theta[d + 1]) + 1e-8) * torch.eye(len(x), dtype=torch.float64)


def neg_lml(
    theta: torch.Tensor, x: torch.Tensor, y: torch.Tensor, same: torch.Tensor, design: bool
) -> torch.Tensor:
    chol = torch.linalg.cholesky(covariance(theta, x, same, design))
    r = (y - theta[-1]).unsqueeze(-1)
    alpha = torch.cholesky_solve(r, chol)
    return (
        0.5 * (r * alpha).sum() + torch.log(torch.diagonal(chol)).sum() + 0.5 * len(x) * math.log(2 * math.pi)
    )


def fit(x: torch.Tensor, y: torch.Tensor, same: torch.Tensor, design: bool) -> scipy.optimize.OptimizeResult:
    """[log length scales (d), log s^2, log sigma^2, log tau^2, mean] by L-BFGS-B from three starts."""
    d = x.shape[1]
    best = None
    for start in range(3):
        rng = np.random.default_rng(start)
        theta0 = np.concatenate(
            [np.full(d, math.log(0.5 + rng.uniform())), [0.0, math.log(0.3), math.log(0.1), 0.0]]
        )

        def objective(t: np.ndarray) -> tuple[float, np.ndarray]:
            tt = torch.tensor(t, dtype=torch.float64, requires_grad=True)
            try:
                value = neg_lml(tt, x, y, same, design)
            except RuntimeError:  # a Cholesky failure at an extreme point
                return 1e10, np.zeros_like(t)
            (grad,) = torch.autograd.grad(value, tt)
            return float(value.detach()), grad.numpy()

        bounds = [(math.log(0.01), math.log(20.0))] * d + [(-6, 3), (-12, 2), (-12, 2), (-5, 5)]
        res = scipy.optimize.minimize(objective, theta0, jac=True, method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    return best


def predict_design(theta: torch.Tensor, x: torch.Tensor, y: torch.Tensor, hashes: list[str], design: bool,
                   held: str) -> float:  # fmt: skip
    """The posterior mean at one point of design ``held`` from the points of every other design."""
    keep = [i for i, h in enumerate(hashes) if h != held]
    query = next(i for i, h in enumerate(hashes) if h == held)
    d = x.shape[1]
    xk, yk = x[keep], y[keep]
    same = torch.tensor([[float(hashes[i] == hashes[j]) for j in keep] for i in keep], dtype=torch.float64)
    k = covariance(theta, xk, same, design)
    cross = torch.exp(theta[d]) * matern52(x[query : query + 1], xk, torch.exp(theta[:d]))
    alpha = torch.linalg.solve(k, (yk - theta[-1]).unsqueeze(-1))
    return float(theta[-1] + (cross @ alpha).squeeze())


def incumbent(theta: torch.Tensor, x: torch.Tensor, y: torch.Tensor, same: torch.Tensor, design: bool,
              points: list) -> int:  # fmt: skip
    """The index of the point of the valid design with the highest posterior mean at its own points
    (y - noise alpha: f, plus the design's effect with ``design``), the last point of that design."""
    d = x.shape[1]
    k = covariance(theta, x, same, design)
    alpha = torch.linalg.solve(k, (y - theta[-1]).unsqueeze(-1)).squeeze(-1)
    means = y - (torch.exp(theta[d + 1]) + 1e-8) * alpha
    valid = [i for i, p in enumerate(points) if p.valid] or list(range(len(points)))
    return max(valid, key=lambda i: float(means[i]))


def main() -> None:
    import glso.search.latent_bo as latent_bo
    from glso.control.task import get_task
    from glso.grammar.loader import load_grammar
    from glso.records.store import open_readonly
    from glso.search.base import SearchContext
    from glso.search.registry import get_method

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True)
    ap.add_argument("--runs", required=True, help="glso-turbo run ids, comma-separated (glso runs list)")
    ap.add_argument("--rescore", type=int, default=0, help="score each model's incumbent with N MPPI seeds")
    ap.add_argument("--fidelity", default="paper")
    ap.add_argument("--cache", default="rescore.jsonl", help="episode cache (glso report's rescore.jsonl)")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    from pathlib import Path

    from glso.report.rescore import rescore_designs

    torch.set_num_threads(1)
    grammar = load_grammar(None)
    print("| run | model | -log ML | noise sd | signal sd | design sd | replicates' within-design sd "
          "| leave-one-design-out RMSE | incumbent: design, evaluations, mean recorded score "
          f"| incumbent at {args.fidelity} |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for rid in (int(r) for r in args.runs.split(",")):
        with open_readonly(args.db) as store:
            run = store.get_run(rid)
            records = store.records(run.id)
        if run.method != "glso-turbo":
            raise SystemExit(f"run {rid} is a {run.method} run; this refits glso-turbo runs")
        decoder, _, _ = latent_bo.resolve_decoder(run.model_path or run.model.partition("@")[0], grammar)
        context = SearchContext(run.method, get_task(run.task), run.seed, run.budget, grammar,
                                run.resolved_options, decoder)  # fmt: skip
        searcher = get_method(run.method).build(context)
        searcher.restore(records)
        points = searcher.points
        raw = np.array([p.y for p in points])
        mean, sd = float(raw.mean()), float(raw.std())
        x = torch.tensor(np.stack([p.u for p in points]), dtype=torch.float64)
        y = torch.tensor((raw - mean) / sd, dtype=torch.float64)
        hashes = [p.design_hash for p in points]
        same = torch.tensor([[float(a == b) for b in hashes] for a in hashes], dtype=torch.float64)
        groups: dict[str, list[float]] = defaultdict(list)
        for h, v in zip(hashes, raw, strict=True):
            groups[h].append(float(v))
        reps = [v for v in groups.values() if len(v) > 1]
        dof = sum(len(v) - 1 for v in reps)
        within = math.sqrt(sum(((np.array(v) - np.mean(v)) ** 2).sum() for v in reps) / dof) if dof else None
        d = x.shape[1]
        for design in (False, True):
            res = fit(x, y, same, design)
            theta = torch.tensor(res.x, dtype=torch.float64)
            with torch.no_grad():
                errors = [predict_design(theta, x, y, hashes, design, h) * sd + mean - np.mean(v)
                          for h, v in groups.items()]  # fmt: skip
            tau = f"{math.sqrt(math.exp(res.x[d + 2])) * sd:.3f}" if design else "-"
            with torch.no_grad():
                pick = points[incumbent(theta, x, y, same, design, points)].design_hash
            scored = "-"
            if args.rescore:
                record = max((r for r in records if r.design_hash == pick and r.counted and r.valid),
                             key=lambda r: r.reward)  # fmt: skip
                (done,) = rescore_designs([(run, 1, record)], list(range(args.rescore)), Path(args.cache),
                                          fidelity=args.fidelity, workers=args.workers)  # fmt: skip
                scored = f"{done.mean:.3f} (sd {done.std:.3f})" if done.mean is not None else "invalid"
            print(
                f"| {rid} ({run.task}, seed {run.seed}, {len(points)} points, {len(groups)} designs, "
                f"{len(reps)} replicated) | {'gp + design' if design else 'gp'} | {res.fun:.2f} "
                f"| {math.sqrt(math.exp(res.x[d + 1])) * sd:.3f} | {math.sqrt(math.exp(res.x[d])) * sd:.3f} "
                f"| {tau} | {'-' if within is None else f'{within:.3f}'} "
                f"| {math.sqrt(np.mean(np.square(errors))):.3f} "
                f"| {pick}, {len(groups[pick])}, {np.mean(groups[pick]):.3f} | {scored} |"
            )


if __name__ == "__main__":
    main()
