"""A stand-in evaluator for tests and benchmarks: a reward from the design's hash, optionally after
sleeping (a worker that waits without using the CPU, as a cluster's evaluator looks to the driver).

Its reward is a fixed function of the design's canonical hash and the MPPI seed, so runs made with it
are reproducible, and it costs no simulation: what is measured with it is glso's own overhead
(proposals, dispatch, the store), ``benchmarks/scaling.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from glso.control.evaluate import EvalResult
from glso.design.canonical import design_hash


@dataclass(frozen=True)
class StandInEvaluator:
    """``glso.search.runner.Evaluator``-compatible and picklable; ``seconds``: the sleep per call."""

    seconds: float = 0.0

    def __call__(self, graph: Any, task: Any, fidelity: str, seed: int, threads: int, policy: str) -> Any:

        start = time.perf_counter()
        if self.seconds > 0:
            time.sleep(self.seconds)
        digest = design_hash(graph)
        reward = 3.0 + 3.0 * int(digest[:8], 16) / 16**8 + 1e-3 * (int(seed) % 1000) / 1000
        return EvalResult(
            task=getattr(task, "name", str(task)),
            fidelity=fidelity,
            reward=reward,
            valid=True,
            reason=None,
            seconds=time.perf_counter() - start,
            physics_steps=0,
            inputs=None,
            seed=int(seed),
            threads=int(threads),
            invalid_policy=policy,
        )


__all__ = ["StandInEvaluator"]
