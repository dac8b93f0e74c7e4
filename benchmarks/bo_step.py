"""Cost of one latent-BO step (GP fit + EI maximisation) against GP size, on one thread.

A glso run registers every proposal, repeats included, so a 200-evaluation run on `flat` ends with
~500 GP points. The data mimic a run: the 50 initial points uniform in the 28-d box, then points
clustered around a few incumbents (as domain reduction makes them), rewards at the rest score 4.0
with bumps near the incumbents. For each size the script times

* ``fit``: ``fit_gp`` as the searcher calls it (scikit-learn's starts + the 32-point scan), analytic
  likelihood gradient;
* ``fit (autograd)``: the same fit (same starts and scan) with the gradient from autograd through
  the Cholesky (the previous implementation), for the ratio;
* ``ei``: ``maximize_acquisition`` with the default 10,000 warm-up points and 10 L-BFGS-B starts.

Usage::

    python benchmarks/bo_step.py [--sizes 100,300,500] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np
import torch


def run_like_data(n: int, dim: int = 28, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    init = rng.uniform(-3, 3, (min(n, 50), dim))
    centres = rng.uniform(-2, 2, (4, dim))
    rest = n - len(init)
    near = centres[rng.integers(0, 4, rest)] + 0.25 * rng.normal(size=(rest, dim))
    x = np.vstack([init, near])
    y = 4.0 + 0.02 * rng.normal(size=n)
    y[len(init) :] += 0.4 * np.exp(-np.sum((near - centres[0]) ** 2, axis=1))
    return x, y


def autograd_fit(x: np.ndarray, y: np.ndarray, seed: int) -> float:
    """The likelihood fit with autograd gradients (same starts as fit_gp); returns the length scale."""
    from scipy.optimize import minimize

    from glso.search.latent_bo import DEFAULT_GP_SCAN, LENGTHSCALE_BOUNDS, _standardise, matern52

    ys, _, _ = _standardise(y)
    t = torch.as_tensor(ys)
    dist = torch.cdist(torch.as_tensor(x), torch.as_tensor(x))
    eye = torch.eye(len(x), dtype=torch.float64)

    def objective(theta):
        log_ls = torch.tensor(float(theta[0]), dtype=torch.float64, requires_grad=True)
        chol = torch.linalg.cholesky(matern52(dist / torch.exp(log_ls)) + 1e-3 * eye)
        alpha = torch.cholesky_solve(t.unsqueeze(-1), chol).squeeze(-1)
        loss = 0.5 * (t @ alpha) + torch.log(torch.diagonal(chol)).sum()
        loss.backward()
        return float(loss.detach()), np.array([float(log_ls.grad)])

    bounds = (math.log(LENGTHSCALE_BOUNDS[0]), math.log(LENGTHSCALE_BOUNDS[1]))
    rng = np.random.default_rng(seed)
    starts = [0.0, *rng.uniform(bounds[0], bounds[1], size=5)]
    best = (math.inf, 0.0)
    for theta in np.linspace(bounds[0], bounds[1], DEFAULT_GP_SCAN):  # the scan, as fit_gp
        try:
            best = min(best, (objective(np.array([theta]))[0], float(theta)))
        except RuntimeError:
            continue
    starts.append(best[1])
    for s in starts:
        try:
            res = minimize(objective, np.array([s]), jac=True, method="L-BFGS-B", bounds=[bounds])
        except RuntimeError:
            continue
        best = min(best, (float(res.fun), float(res.x[0])))
    return math.exp(best[1])


def main() -> None:
    from glso.search.latent_bo import DEFAULT_GP_SCAN, expected_improvement, fit_gp, maximize_acquisition

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,300,500")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread")
    print("| GP points | fit s | fit (autograd) s | autograd / analytic | EI max s |")
    print("|---|---|---|---|---|")
    bounds = np.tile([-3.0, 3.0], (28, 1))
    for n in [int(s) for s in args.sizes.split(",")]:
        x, y = run_like_data(n)
        fit_t, auto_t, ei_t = [], [], []
        fit_gp(x, y, scan=DEFAULT_GP_SCAN)  # warm-up (first calls pay torch's set-up)
        autograd_fit(x, y, 0)
        for k in range(args.repeats):
            t0 = time.perf_counter()
            gp = fit_gp(x, y, rng=np.random.default_rng(k), scan=DEFAULT_GP_SCAN)
            fit_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            autograd_fit(x, y, k)
            auto_t.append(time.perf_counter() - t0)
            y_max = float(np.max(y))
            t0 = time.perf_counter()
            maximize_acquisition(
                lambda z, gp=gp, y_max=y_max: expected_improvement(*gp.predict(z), y_max), bounds,
                np.random.default_rng(k),
            )  # fmt: skip
            ei_t.append(time.perf_counter() - t0)
        fit_s, auto_s, ei_s = (float(np.median(v)) for v in (fit_t, auto_t, ei_t))
        print(f"| {n} | {fit_s:.3f} | {auto_s:.3f} | {auto_s / fit_s:.2f} | {ei_s:.3f} |")


if __name__ == "__main__":
    main()
