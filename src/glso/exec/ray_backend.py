"""The Ray executor: each evaluation is a Ray task (``pip install "glso[ray]"``).

Without an address it starts a private Ray instance on this machine with one CPU per thread of every
worker, bound to 127.0.0.1 and without the dashboard; with ``--address`` (``HOST:PORT`` of a head
started by ``ray start --head``, or ``auto``) it joins that cluster (docs/cluster.md). Each task asks
for as many CPUs as its MPPI threads, so Ray places it where they are free; a task whose worker
process or node dies is run again by Ray itself (``max_retries``), elsewhere if need be. The driver
alone writes the results store: workers only return outcomes.

A lost cluster (the head gone, or a cluster that cannot run a task at all) is an ``ExecutorError``
with one line, found ``LOST_SECONDS`` to ``LOST_SECONDS + HEALTH_SECONDS`` after the loss, never a hang.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Callable, Sequence
from typing import Any

from .base import EvalOutcome, EvalRequest, Executor, ExecutorConfig, ExecutorError, Submission, run_request

#: Ray's switch of its cluster mode (``start_local_ray``).
LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: While waiting, the cluster is checked this often (seconds).
HEALTH_SECONDS = 5.0
#: A head that accepts no connection for this long is lost (seconds); each try waits CONNECT_SECONDS.
LOST_SECONDS = 15.0
CONNECT_SECONDS = 2.0


def start_local_ray(num_cpus: int) -> None:
    """Start a private Ray instance on this machine bound to 127.0.0.1, without the dashboard.

    Ray on Linux replaces a loopback node address by the machine's network address
    (``ray._private.services.resolve_ip_for_localhost``) unless its cluster mode is off, which is
    what ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` does (it is the default on macOS and Windows); it is
    set here while Ray starts, for this process and the ones Ray starts (its GCS, raylet, workers).
    ``address="local"``: a new instance even where a cluster was started (or left behind by a killed
    one) on this machine, which a bare ``ray.init()`` would try to join."""
    ray = _ray()
    from ray._private import ray_constants  # optional: glso[ray]

    before_env = os.environ.get(LOCAL_ONLY_ENV)
    before = ray_constants.ENABLE_RAY_CLUSTER
    os.environ[LOCAL_ONLY_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(address="local", num_cpus=int(num_cpus), include_dashboard=False, log_to_driver=False)
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        if before_env is None:
            os.environ.pop(LOCAL_ONLY_ENV, None)
        else:
            os.environ[LOCAL_ONLY_ENV] = before_env


def _ray() -> Any:
    try:
        import ray  # optional: glso[ray]
    except ImportError:
        raise ExecutorError('--backend ray needs Ray: pip install "glso[ray]"') from None
    return ray


class RayExecutor(Executor):
    """Evaluations as Ray tasks of ``config.threads`` CPUs each (module docstring)."""

    backend = "ray"

    def __init__(self, config: ExecutorConfig) -> None:
        ray = _ray()
        self.config = config
        self.workers = int(config.workers)
        self._owned = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            try:
                if config.address is None:
                    start_local_ray(self.workers * int(config.threads))
                else:
                    ray.init(address=config.address, **kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = config.address or "a local Ray instance"
                message = " ".join(str(exc).split())[:300]
                raise ExecutorError(f"--backend ray: cannot start or join {where} ({message})") from None
            self._owned = True
        largest = max(
            (float(node.get("Resources", {}).get("CPU", 0)) for node in ray.nodes() if node.get("Alive")),
            default=0.0,
        )
        if largest < int(config.threads):
            self.shutdown()
            raise ExecutorError(
                f"--threads {config.threads}: no node of the Ray cluster has that many CPUs "
                f"(the largest has {largest:g}); an evaluation could never start"
            )
        self._gcs = str(ray.get_runtime_context().gcs_address)
        self._unreachable_since: float | None = None
        self._remote = ray.remote(num_cpus=int(config.threads), max_retries=int(config.max_retries))(
            run_request
        )
        self._calls: dict[Callable[[Any], Any], Any] = {}

    def submit(self, request: EvalRequest) -> Submission:
        return Submission(request, self._remote.remote(request))

    def submit_call(self, function: Callable[[Any], Any], request: Any) -> Submission:
        """``function(request)`` as a Ray task with this executor's CPUs and retries (another kind of
        stateless work than an evaluation: a dataset chunk, ``glso.exec.ray_collect``); ``request.key``
        names it. ``wait``, ``outcome`` and ``cancel`` take its submission as any other."""
        remote = self._calls.get(function)
        if remote is None:
            ray = _ray()
            remote = ray.remote(num_cpus=int(self.config.threads), max_retries=int(self.config.max_retries))
            remote = self._calls[function] = remote(function)
        return Submission(request, remote.remote(request))

    def _check_cluster(self) -> None:
        """``ExecutorError`` when the head's GCS has not accepted a connection for ``LOST_SECONDS``
        (a plain TCP connect with a timeout: Ray's own calls block while they try to reconnect)."""
        host, _, port = self._gcs.rpartition(":")
        try:
            socket.create_connection((host, int(port)), timeout=CONNECT_SECONDS).close()
        except OSError as exc:
            now = time.monotonic()
            self._unreachable_since = self._unreachable_since or now
            if now - self._unreachable_since >= LOST_SECONDS:
                raise ExecutorError(
                    f"the Ray cluster was lost: its head ({self._gcs}) has not answered for "
                    f"{now - self._unreachable_since:.0f} s ({exc.__class__.__name__}); rerun the same "
                    "command once the cluster is back to resume"
                ) from None
            return
        self._unreachable_since = None

    def wait(self, submissions: Sequence[Submission], timeout: float | None = None) -> list[Submission]:
        ray = _ray()
        by_ref = {s.handle: s for s in submissions}
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = HEALTH_SECONDS if deadline is None else min(HEALTH_SECONDS, deadline - time.monotonic())
            ready, _ = ray.wait(list(by_ref), num_returns=1, timeout=max(0.0, left))
            if ready:
                return [by_ref[r] for r in ready]
            if deadline is not None and time.monotonic() >= deadline:
                return []
            self._check_cluster()

    def outcome(self, submission: Submission) -> EvalOutcome:
        ray = _ray()
        from ray import exceptions as rex  # optional: glso[ray]

        try:
            return ray.get(submission.handle)
        except rex.RayTaskError as exc:  # the evaluator raised: the same error as in a sequential run
            cause = getattr(exc, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from None
            raise
        except (rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError) as exc:
            message = " ".join(str(exc).split())[:200]
            what = "evaluation" if isinstance(submission.request, EvalRequest) else "task"
            raise ExecutorError(
                f"{what} {submission.key}: its worker died {self.config.max_retries + 1} times ({message})"
            ) from None

    def cancel(self, submission: Submission) -> None:
        with contextlib.suppress(Exception):  # already finished, or the cluster is gone
            _ray().cancel(submission.handle, force=True)

    def shutdown(self) -> None:
        if self._owned:
            _ray().shutdown()
            self._owned = False


__all__ = ["HEALTH_SECONDS", "RayExecutor", "start_local_ray"]
