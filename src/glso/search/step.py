"""One step of a run: the MPPI seed of step k, the default evaluator, a candidate described as a
design record (compact JSON, canonical hash, build error), the step's record, and what a run
returns. Shared by the sequential runner (``glso.search.runner``) and the parallel one
(``glso.search.parallel``), so that the two write the same records.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from glso.control.evaluate import SCORE_INVALID, EvalResult, evaluate
from glso.control.task import Task
from glso.design.design_file import Design, design_record, design_to_dict
from glso.grammar.grammar import Grammar
from glso.grammar.graph import Graph
from glso.records.record import Record
from glso.records.store import RunInfo

from .base import Candidate
from .registry import MethodSpec

#: Reward given under the ``SCORE_INVALID`` policy to a decoded graph that cannot be built into a robot.
BUILD_ERROR_REWARD = 3.8

#: Evaluator signature: (graph, task, fidelity, seed, threads, invalid_policy) -> EvalResult.
Evaluator = Callable[[Graph, Task, str, int, int | None, str], EvalResult]


def mppi_seed(seed: int, step: int) -> int:
    """The MPPI seed of a run's step k: 31 bits from (run seed, k)."""
    state = np.random.SeedSequence([int(seed), int(step), 0x0E7A1]).generate_state(1)[0]
    return int(state) & 0x7FFFFFFF


def default_evaluator(
    graph: Graph,
    task: Task,
    fidelity: str,
    seed: int,
    threads: int | None,
    policy: str,
    engine: str = "mujoco",
) -> EvalResult:
    return evaluate(graph, task, fidelity, seed=seed, threads=threads, invalid_policy=policy, engine=engine)


@dataclass
class RunResult:
    run: RunInfo
    records: list[Record]
    status: str
    resumed_from: int  # records that were already stored when this call started
    best: Record | None

    @property
    def n_counted(self) -> int:
        return sum(r.counted for r in self.records)


class _Unbuildable:
    """Design-file helpers for a graph that does not build into a robot."""

    @staticmethod
    def to_json(graph: Graph, rules: tuple[int, ...] | None, digest: str) -> str:
        class _Fixed(Design):
            @property
            def hash(self) -> str:  # type: ignore[override]
                return digest

        design = _Fixed(graph, tuple(rules) if rules is not None else None)
        return json.dumps(design_to_dict(design), separators=(",", ":"))


def describe_candidate(candidate: Candidate, grammar: Grammar) -> tuple[str, str, str | None]:
    """(compact design JSON, canonical hash, build error or None) of a candidate."""
    if candidate.graph is None:  # the searcher could not produce a graph (e.g. a failed decode)
        message = str(candidate.info.get("error") or "no design graph")
        key = str(candidate.info.get("decoded") or message)
        digest = "x" + hashlib.sha256(key.encode()).hexdigest()[:15]
        data = {
            "format": "glso-design",
            "version": 1,
            "hash": digest,
            "error": message,
            "nodes": [],
            "edges": [],
        }
        return json.dumps(data, separators=(",", ":")), digest, message
    data, digest, error = design_record(candidate.graph, grammar, candidate.rules)
    if data is not None:
        return json.dumps(data, separators=(",", ":")), digest, None
    return _Unbuildable.to_json(candidate.graph, candidate.rules, digest), digest, error


def step_record(
    step: int,
    candidate: Candidate,
    described: tuple[str, str, str | None],
    *,
    seed: int,
    threads: int,
    info: dict[str, Any],
    spec: MethodSpec,
    n_counted: int,
    first: Record | None = None,
    outcome: Any = None,
    seconds: float = 0.0,
) -> Record:
    """The record of a run's step ``step``: ``candidate`` as ``describe_candidate`` ``described`` it,
    the MPPI ``seed`` and ``threads`` of its step, its ``info``, and one of

    * ``first``, the run's record of the same design: a repeat, answered from the cache (not
      evaluated, never counted);
    * the described build error: GLSO's 3.8 under the ``glso`` invalid policy, else no reward (the
      error goes into ``info``);
    * ``outcome``, the evaluator's result (reward, valid, reason, physics_steps, inputs), which took
      ``seconds``.

    A record that counts (valid, or invalid under a method whose invalid designs use budget) is the
    run's counted record ``n_counted + 1``."""
    design_json, digest, build_error = described
    latent = None if candidate.latent is None else np.asarray(candidate.latent, dtype=float)
    inputs = None
    if first is not None:
        reward, valid, reason, steps, seconds = first.reward, first.valid, first.reason, 0, 0.0
    elif build_error is not None:
        reward = BUILD_ERROR_REWARD if spec.invalid_policy == SCORE_INVALID else None
        valid, reason, steps = False, "build_error", 0
        info["error"] = build_error
    else:
        reward, valid, reason, steps = outcome.reward, outcome.valid, outcome.reason, outcome.physics_steps
        inputs = outcome.inputs
    counted = first is None and (bool(valid) or spec.counts_invalid)
    return Record(
        step=step,
        eval_index=n_counted + 1 if counted else None,
        latent=latent,
        design_json=design_json,
        design_hash=digest,
        reward=None if reward is None else float(reward),
        valid=bool(valid),
        reason=reason,
        seconds=float(seconds),
        physics_steps=int(steps),
        repeat=first is not None,
        repeat_of=None if first is None else first.step,
        counted=counted,
        mppi_seed=seed,
        threads=threads,
        info=info,
        inputs=inputs,
    )


__all__ = [
    "BUILD_ERROR_REWARD",
    "Evaluator",
    "RunResult",
    "default_evaluator",
    "describe_candidate",
    "mppi_seed",
    "step_record",
]
