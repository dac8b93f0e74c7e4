"""Cost of one ``glso-turbo`` BO step (GP fit, incumbent, log-NEI maximisation) against GP size, one thread.

Synthetic latent data like ``benchmarks/bo_step.py``: 50 uniform points of the 28-d box [-3, 3]^28,
the rest clustered around a few incumbents, scores 4.0 plus a bump near one of them plus noise
(sd 0.05). A ``TurboBO`` searcher is given the points (as told records would) and the script times,
per size, what its ``ask`` does besides decoding:

* the GP fit: ``warm`` (at most 50 L-BFGS-B iterations from the hyperparameters of a full fit to the
  first n - 1 points, what 9 steps in 10 do with ``gp_warm`` 10) and ``full`` (both starts, at most
  200 iterations each, every 10th step); above 300 points the hyperparameters are fitted on the 300
  nearest the incumbent (``gp_fit_max``), the posterior conditions on all;
* the incumbent and the acquisition (log NEI set-up, 512 perturbed candidates, L-BFGS-B from the 8
  best).

Each figure is the CPU time of the process (one torch thread: the one-core cost, whatever else the
machine runs), wall time in brackets. Decoding (greedy VAE decodes of the ranked candidates until one
is new) comes on top and depends on the model.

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
    from glso.search.turbo import TurboBO, _Point

    class Box:
        latent_dim = x.shape[1]

        def decode(self, z):  # never called: the step is timed without decoding
            raise AssertionError

    searcher = TurboBO(SearchContext("glso-turbo", None, 0, 1000, None, {}, Box()))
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
    print("|---|---|---|---|---|---|")  # CPU seconds of the one thread (wall seconds)
    for n in [int(s) for s in args.sizes.split(",")]:
        x, y = run_like_data(n)
        # the previous step: a full fit to the first n - 1 points (also a warm-up), whose state and
        # incumbent the timed step continues from, as in a run
        previous = searcher_with(x[:-1], y[:-1])
        previous.last_incumbent_step = previous.incumbent(previous.fit(full=True)).step
        gp = previous.fit(full=True)
        searcher = searcher_with(x, y)
        searcher.gp_state = gp.state
        searcher.last_incumbent_step = previous.incumbent(gp).step
        times: dict[str, list[tuple[float, float]]] = {"warm": [], "full": [], "acq": []}

        def clock() -> tuple[float, float]:
            return time.process_time(), time.perf_counter()

        for k in range(args.repeats):
            t0 = clock()
            gp = searcher.fit(full=False)
            t1 = clock()
            searcher.fit(full=True)
            t2 = clock()
            inc = searcher.incumbent(gp)
            searcher.rank_candidates(n + k, gp, inc)
            t3 = clock()
            for key, (a, b) in (("warm", (t0, t1)), ("full", (t1, t2)), ("acq", (t2, t3))):
                times[key].append((b[0] - a[0], b[1] - a[1]))
        cpu = {key: float(np.median([c for c, _ in v])) for key, v in times.items()}
        wall = {key: float(np.median([w for _, w in v])) for key, v in times.items()}

        def cell(key: str, cpu: dict = cpu, wall: dict = wall) -> str:
            return f"{cpu[key]:.3f} ({wall[key]:.2f})"

        warm_step = f"{cpu['warm'] + cpu['acq']:.3f} ({wall['warm'] + wall['acq']:.2f})"
        full_step = f"{cpu['full'] + cpu['acq']:.3f} ({wall['full'] + wall['acq']:.2f})"
        print(f"| {n} | {cell('warm')} | {cell('full')} | {cell('acq')} | {warm_step} | {full_step} |")


if __name__ == "__main__":
    main()
