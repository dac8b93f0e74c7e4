"""Cost of one ``glso-turbo`` BO step (GP fit, incumbent, log-NEI maximisation) against GP size, one thread.

Synthetic latent data like ``benchmarks/bo_step.py``: 50 uniform points of the 28-d box [-3, 3]^28,
the rest clustered around a few incumbents, scores 4.0 plus a bump near one of them plus noise
(sd 0.05). A ``TurboBO`` searcher is given the points (as told records would) and the script times,
per size, what its ``ask`` does besides decoding: the GP fit (``warm``: 50 L-BFGS-B iterations from the
previous fit's hyperparameters, what 9 steps in 10 do with ``gp_warm`` 10; ``full``: both starts,
200 iterations each, every 10th step), the incumbent, and the acquisition (log NEI set-up, 512
perturbed candidates, L-BFGS-B from the 8 best). Decoding (VAE greedy decodes of the ranked
candidates until one is new) comes on top and depends on the model.

Usage::

    python benchmarks/turbo_step.py [--sizes 100,300,1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np


def run_like_data(n: int, dim: int = 28, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    init = rng.uniform(-3, 3, (min(n, 50), dim))
    centres = rng.uniform(-2, 2, (4, dim))
    rest = n - len(init)
    near = centres[rng.integers(0, 4, rest)] + 0.25 * rng.normal(size=(rest, dim))
    x = np.clip(np.vstack([init, near]), -3, 3)
    y = 4.0 + 0.05 * rng.normal(size=n)
    y[len(init) :] += 0.4 * np.exp(-np.sum((near - centres[0]) ** 2, axis=1))
    return x, y


def searcher_with(x: np.ndarray, y: np.ndarray):
    from glso.search.base import SearchContext
    from glso.search.turbo import TURBO_DEFAULTS, TurboBO, _Point

    class Box:
        latent_dim = x.shape[1]

        def decode(self, z):  # never called: the step is timed without decoding
            raise AssertionError

    searcher = TurboBO(SearchContext("glso-turbo", None, 0, 1000, None, dict(TURBO_DEFAULTS), Box()))
    for i, (z, v) in enumerate(zip(x, y, strict=True)):
        searcher.points.append(_Point(searcher.to_unit(z), float(v), f"d{i}", True, i))
        searcher.n_told += 1
    return searcher


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,300,1000")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import botorch
    import torch

    torch.set_num_threads(1)
    print(
        f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
        f"botorch {botorch.__version__}, 1 thread"
    )
    print(
        "| GP points | warm fit s | full fit s | incumbent + acquisition s | step s (warm) | step s (full) |"
    )
    print("|---|---|---|---|---|---|")
    for n in [int(s) for s in args.sizes.split(",")]:
        x, y = run_like_data(n)
        searcher = searcher_with(x, y)
        previous = searcher.fit(full=True)  # the state a warm fit continues from, and a warm-up
        searcher.gp_state = previous.state
        searcher.last_incumbent_step = searcher.incumbent(previous).step
        warm_t, full_t, acq_t = [], [], []
        for k in range(args.repeats):
            t0 = time.perf_counter()
            gp = searcher.fit(full=False)
            t1 = time.perf_counter()
            searcher.fit(full=True)
            t2 = time.perf_counter()
            inc = searcher.incumbent(gp)
            searcher.rank_candidates(n + k, gp, inc)
            t3 = time.perf_counter()
            warm_t.append(t1 - t0)
            full_t.append(t2 - t1)
            acq_t.append(t3 - t2)
        warm, full, acq = (float(np.median(v)) for v in (warm_t, full_t, acq_t))
        print(f"| {n} | {warm:.3f} | {full:.3f} | {acq:.3f} | {warm + acq:.3f} | {full + acq:.3f} |")


if __name__ == "__main__":
    main()
