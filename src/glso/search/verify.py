"""Re-evaluating stored records: do a run's results reproduce on this machine?

Every evaluation is seeded (the record's MPPI seed) and, with the same thread count, bit-identical,
so a record of a run can be evaluated again from what the database holds (design, task, fidelity,
MPPI seed, threads, invalid policy) and compared with what was stored: the reward and the MPPI
inputs that produced it. A mismatch means another glso version, another MuJoCo build or another
processor's floating point: the run cannot be continued or extended here as the same run (for
example after ``glso runs merge`` of a database made elsewhere).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any

import numpy as np

from glso.control.evaluate import evaluate
from glso.design.design_file import loads_design
from glso.limits import check_seed, check_threads
from glso.records.record import Record
from glso.sim.version import sim_version_of, use_sim_version

from .base import SearchError


@dataclass
class Check:
    """One record evaluated again."""

    step: int
    stored: float | None
    recomputed: float | None
    inputs_max_diff: float | None  # largest |difference| of the MPPI inputs (None: none stored)

    @property
    def matches(self) -> bool:
        same_reward = (self.stored is None and self.recomputed is None) or (
            self.stored is not None
            and self.recomputed is not None
            and math.isclose(self.stored, self.recomputed, rel_tol=0.0, abs_tol=0.0)
        )
        return same_reward and (self.inputs_max_diff is None or self.inputs_max_diff == 0.0)


def checkable(records: list[Record]) -> list[Record]:
    """The records that were simulated: not repeats, and decoded into a buildable design."""
    return [r for r in records if not r.repeat and r.reason != "build_error" and r.physics_steps > 0]


def pick_records(records: list[Record], n: int, seed: int, steps: list[int] | None = None) -> list[Record]:
    """The records to check: the given ``steps``, else the best one and ``n - 1`` others at random."""
    check_seed(seed)
    candidates = checkable(records)
    if steps is not None:
        by_step = {r.step: r for r in candidates}
        missing = [s for s in steps if s not in by_step]
        if missing:
            raise SearchError(
                f"steps {', '.join(map(str, missing))}: not simulated records of this run (repeats, "
                "build errors and missing steps cannot be checked)"
            )
        return [by_step[s] for s in steps]
    if not candidates:
        raise SearchError("the run has no simulated record to check")
    valid = [r for r in candidates if r.valid and r.reward is not None]
    best = max(valid, key=lambda r: r.reward) if valid else candidates[0]
    others = [r for r in candidates if r.step != best.step]
    chosen = [best, *random.Random(seed).sample(others, min(len(others), max(0, n - 1)))]
    return sorted(chosen, key=lambda r: r.step)


def _reproduce(graph: Any, task: Any, fidelity: str, seed: int, threads: int, policy: str) -> Any:
    """``runner.default_evaluator`` for a stored record: its thread count may exceed this machine's."""

    return evaluate(graph, task, fidelity, seed=seed, threads=threads, invalid_policy=policy, reproduce=True)


def verify_records(store: Any, run: Any, records: list[Record], evaluator: Any = None) -> list[Check]:
    """Evaluate ``records`` of ``run`` again and compare them with what ``store`` holds."""
    evaluate = evaluator or _reproduce
    version = sim_version_of(getattr(run, "glso_version", ""))  # the physics the run was scored with
    checks = []
    for rec in records:
        graph = loads_design(rec.design_json, f"<run {run.id} step {rec.step}>").graph
        # The record's own thread count (the result depends on it), even above this machine's CPUs.
        threads = check_threads(rec.threads, f"step {rec.step}: threads", reproduce=True)
        args = (graph, run.task, run.fidelity, rec.mppi_seed, threads, run.invalid_policy)
        engine = (rec.info or {}).get("engine") or getattr(run, "engine", "mujoco")  # the engine it ran on
        with use_sim_version(version):
            result = evaluate(*args) if engine == "mujoco" else evaluate(*args, engine=engine)
        stored = store.inputs(run.id, rec.step)
        diff = None
        if stored is not None:
            new = result.inputs
            if new is None or np.shape(new) != np.shape(stored):
                diff = math.inf
            else:
                diff = float(np.max(np.abs(np.asarray(new) - stored))) if np.size(stored) else 0.0
        reward = None if result.reward is None else float(result.reward)
        recomputed = reward if reward is None or math.isfinite(reward) else None  # stored as the store does
        checks.append(Check(rec.step, rec.reward, recomputed, diff))
    return checks


__all__ = ["Check", "checkable", "pick_records", "verify_records"]
