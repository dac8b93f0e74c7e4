"""Executors: where design evaluations run (local processes, or a Ray cluster).

An evaluation is stateless: an ``EvalRequest`` (design graph, task, fidelity, MPPI seed, threads,
invalid policy, simulator version) goes in, an ``EvalOutcome`` (reward, validity, physics steps,
executed inputs) comes out; the MuJoCo model is built where it runs. The driver (``glso.search.runner``)
proposes designs, submits them and is the only process that writes the results store.

* ``LocalExecutor`` (``glso.exec.local``): a pool of local processes (``concurrent.futures``);
* ``RayExecutor`` (``glso.exec.ray_backend``): Ray tasks on a local or remote Ray cluster
  (``pip install "glso[ray]"``).

``make_executor(ExecutorConfig(...))`` builds one; both retry an evaluation whose worker died.
"""

from __future__ import annotations

from .base import (
    BACKENDS,
    EvalOutcome,
    EvalRequest,
    Executor,
    ExecutorConfig,
    ExecutorError,
    Submission,
    check_backend,
    run_request,
)
from .local import LocalExecutor
from .ray_backend import RayExecutor


def make_executor(config: ExecutorConfig) -> Executor:
    """The executor ``config`` describes (a Ray one connects to, or starts, its cluster now)."""
    if config.backend == "ray":
        return RayExecutor(config)
    return LocalExecutor(config)


__all__ = [
    "BACKENDS",
    "EvalOutcome",
    "EvalRequest",
    "Executor",
    "ExecutorConfig",
    "ExecutorError",
    "Submission",
    "check_backend",
    "make_executor",
    "run_request",
]
