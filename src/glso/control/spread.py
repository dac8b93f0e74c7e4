"""The spread of a design's score over several MPPI seeds (``glso evaluate --seeds``): one episode
per seed (on an accelerator engine, every seed's samples as one batch, ``evaluate.evaluate_seeds``),
then the mean, standard deviation, minimum and maximum of the valid scores."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from glso.errors import GlsoError

from .evaluate import EvalResult, evaluate
from .evaluate import evaluate_seeds as evaluate_lockstep


def seed_spread(rewards: Sequence[float | None]) -> dict[str, Any]:
    """Mean, standard deviation (n - 1), min and max of the valid rewards (None: invalid)."""

    valid = np.array([r for r in rewards if r is not None], dtype=float)
    out: dict[str, Any] = {"n": len(rewards), "n_valid": int(valid.size)}
    if valid.size:
        out.update(
            mean=float(valid.mean()),
            std=float(valid.std(ddof=1)) if valid.size > 1 else 0.0,
            min=float(valid.min()),
            max=float(valid.max()),
        )
    return out


def seed_results(
    design: Any,
    task: Any,
    fidelity: Any,
    seeds: Sequence[int],
    threads: int | None = None,
    invalid_policy: str = "reject",
    on_result: Callable[[int, EvalResult], None] | None = None,
    engine: str = "mujoco",
) -> tuple[list[EvalResult], dict[str, Any]]:
    """One episode per seed (``on_result(seed, result)`` after each) and their ``seed_spread``. A
    seed named twice would give the same episode twice, and is refused."""

    if len(set(seeds)) != len(seeds):
        raise GlsoError("seeds: a seed twice gives the same episode twice; name each once", field="seeds")
    if engine != "mujoco":  # an accelerator engine: every seed's samples as one batch of worlds
        results = evaluate_lockstep(
            design, task, fidelity, list(seeds), threads, invalid_policy, engine=engine
        )
        for seed, result in zip(seeds, results, strict=True):
            if on_result is not None:
                on_result(seed, result)
        return results, seed_spread([r.reward if r.valid else None for r in results])
    results = []
    for seed in seeds:
        result = evaluate(design, task, fidelity, seed, threads, invalid_policy)
        results.append(result)
        if on_result is not None:
            on_result(seed, result)
    return results, seed_spread([r.reward if r.valid else None for r in results])


__all__ = ["seed_results", "seed_spread"]
