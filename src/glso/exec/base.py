"""The executor interface: evaluation requests in, evaluation outcomes out, on some pool of workers.

An ``Executor`` runs ``run_request`` on its workers: ``submit`` a request (a ``Submission`` comes
back), ``wait`` for any of several submissions to finish, take its ``outcome``, ``cancel`` one that is
no longer wanted, and ``shutdown``. Workers keep no state between requests: everything an evaluation
depends on (the design graph, the task, the fidelity, the MPPI seed and thread count, the invalid
policy and the simulator version) travels in the request, and the MuJoCo model is built on the worker,
so the same request gives the same outcome on any worker (MPPI's result depends on its thread count,
which is part of the request). An evaluation whose worker dies is run again (``max_retries`` times)
by the executor; an evaluator's own error (a ``GlsoError``) is raised by ``outcome``, as it would be
in a sequential run.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from glso.control.evaluate import evaluate
from glso.errors import GlsoError
from glso.sim.version import use_sim_version

#: The executor backends (``--backend``).
BACKENDS = ("local", "ray")
#: Times an evaluation is run again after its worker died (a killed process, a removed node).
DEFAULT_MAX_RETRIES = 3


class ExecutorError(GlsoError):
    """An executor cannot be set up or has failed (a bad backend, Ray missing, a lost cluster)."""


@dataclass(frozen=True)
class EvalRequest:
    """One evaluation. ``key`` is the caller's name for it (the runner uses the ask index);
    ``evaluator``, when given, replaces glso's MPPI evaluation (a picklable callable with
    ``glso.search.runner.Evaluator``'s signature: a stand-in for tests and benchmarks)."""

    key: int
    graph: Any  # glso.grammar.graph.Graph
    task: Any  # glso.control.task.Task
    fidelity: str
    seed: int
    threads: int
    invalid_policy: str
    sim_version: int
    evaluator: Callable[..., Any] | None = None


@dataclass(frozen=True)
class EvalOutcome:
    """What came back from a worker: the evaluation's result and where and how long it ran."""

    key: int
    reward: float | None
    valid: bool
    reason: str | None
    physics_steps: int
    inputs: np.ndarray | None
    seconds: float
    worker: str  # host:pid of the process that ran it


def run_request(request: EvalRequest) -> EvalOutcome:
    """Evaluate one request in this process (what every worker runs)."""

    evaluator = request.evaluator or _mppi_evaluator
    start = time.perf_counter()
    with use_sim_version(request.sim_version):
        result = evaluator(
            request.graph,
            request.task,
            request.fidelity,
            request.seed,
            request.threads,
            request.invalid_policy,
        )
    return EvalOutcome(
        key=request.key,
        reward=None if result.reward is None else float(result.reward),
        valid=bool(result.valid),
        reason=result.reason,
        physics_steps=int(result.physics_steps),
        inputs=result.inputs,
        seconds=time.perf_counter() - start,
        worker=f"{socket.gethostname()}:{os.getpid()}",
    )


def _mppi_evaluator(graph: Any, task: Any, fidelity: str, seed: int, threads: int, policy: str) -> Any:

    return evaluate(graph, task, fidelity, seed=seed, threads=threads, invalid_policy=policy)


class Submission:
    """A request handed to an executor; ``handle`` is the backend's future (replaced on a retry)."""

    def __init__(self, request: EvalRequest, handle: Any, generation: int = 0) -> None:
        self.request = request
        self.handle = handle
        self.generation = generation  # the local pool it was submitted to
        self.attempts = 1

    @property
    def key(self) -> int:
        return self.request.key


class Executor:
    """Runs ``run_request`` on a pool of workers (module docstring). ``workers``: evaluations that
    can run at once."""

    workers: int = 1
    backend: str = ""

    def submit(self, request: EvalRequest) -> Submission:
        raise NotImplementedError

    def wait(self, submissions: Sequence[Submission], timeout: float | None = None) -> list[Submission]:
        """The submissions among ``submissions`` that have finished (at least one, unless ``timeout``
        seconds passed first: then possibly none)."""
        raise NotImplementedError

    def outcome(self, submission: Submission) -> EvalOutcome:
        """The outcome of a finished submission (raises the evaluator's error, if it failed)."""
        raise NotImplementedError

    def cancel(self, submission: Submission) -> None:
        """Drop a submission whose outcome is no longer wanted (it may still run to its end)."""
        raise NotImplementedError

    def shutdown(self) -> None:
        """Stop the workers this executor started (evaluations still running are abandoned)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


@dataclass(frozen=True)
class ExecutorConfig:
    """Which executor to build. ``workers``: evaluations at once; ``threads``: MPPI threads of each
    (the CPUs each asks for on Ray); ``address``: a Ray cluster to join (``ray``), None to start a
    private one on this machine, bound to localhost."""

    backend: str = "local"
    workers: int = 1
    threads: int = 1
    address: str | None = None
    max_retries: int = DEFAULT_MAX_RETRIES

    def __post_init__(self) -> None:
        check_backend(self.backend, self.address)
        if int(self.workers) < 1:
            raise ExecutorError(f"executor workers must be at least 1, got {self.workers}")
        if int(self.threads) < 1:
            raise ExecutorError(f"executor threads must be at least 1, got {self.threads}")


def check_backend(backend: str, address: str | None = None) -> str:
    """``--backend`` checked (``local`` or ``ray``); ``--address`` goes with ``--backend ray`` only."""
    if backend not in BACKENDS:
        raise ExecutorError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ExecutorError("--address goes with --backend ray (a Ray cluster's address)")
    if address is not None and not str(address).strip():
        raise ExecutorError("--address: empty (a Ray cluster's HOST:PORT, or auto)")
    return backend


__all__ = [
    "BACKENDS",
    "DEFAULT_MAX_RETRIES",
    "EvalOutcome",
    "EvalRequest",
    "Executor",
    "ExecutorConfig",
    "ExecutorError",
    "Submission",
    "check_backend",
    "run_request",
]
