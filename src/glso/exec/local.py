"""The local executor: evaluations in a pool of processes on this machine (``concurrent.futures``).

The pool's processes are started with ``spawn`` (a fresh interpreter each: no forked MuJoCo or torch
state) and exit by themselves within ``PARENT_CHECK_SECONDS`` once the driver that started them is
gone (a killed driver leaves no evaluations running on). A process that dies mid-evaluation (killed,
out of memory) breaks the whole pool in ``concurrent.futures``; the executor then starts a new pool
and submits every evaluation that had not finished again, each at most ``max_retries`` times.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool

from .base import EvalOutcome, EvalRequest, Executor, ExecutorConfig, ExecutorError, Submission, run_request

#: How often a worker process checks that its driver is still alive (seconds).
PARENT_CHECK_SECONDS = 1.0
#: Exit status of a worker whose driver is gone.
ORPHAN_EXIT = 3


def _watch_parent(parent: int) -> None:
    """Pool initializer: a daemon thread that ends this worker when its parent process is gone."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_SECONDS)
        os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="glso-parent-watch", daemon=True).start()


class LocalExecutor(Executor):
    """``config.workers`` local processes, each running one evaluation at a time."""

    backend = "local"

    def __init__(self, config: ExecutorConfig) -> None:
        self.config = config
        self.workers = int(config.workers)
        self.generation = 0
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_watch_parent,
            initargs=(os.getpid(),),
        )

    def submit(self, request: EvalRequest) -> Submission:
        return Submission(request, self._pool.submit(run_request, request), self.generation)

    def _restart(self, submissions: Sequence[Submission]) -> None:
        """A worker died: a new pool, and every unfinished submission of the old one sent again."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self.generation += 1
        self._pool = self._new_pool()
        for s in submissions:
            if s.generation == self.generation:
                continue
            failed = s.handle.done() and not s.handle.cancelled() and s.handle.exception() is not None
            if s.handle.done() and not failed:
                continue  # it finished before the pool broke
            if s.attempts > self.config.max_retries:
                raise ExecutorError(
                    f"evaluation {s.key}: its worker process died {s.attempts} times; giving up"
                )
            s.attempts += 1
            s.handle = self._pool.submit(run_request, s.request)
            s.generation = self.generation

    def wait(self, submissions: Sequence[Submission], timeout: float | None = None) -> list[Submission]:
        while True:
            by_future = {s.handle: s for s in submissions}
            done, _ = cf.wait(by_future, timeout=timeout, return_when=cf.FIRST_COMPLETED)
            if not done:
                return []
            broken = [f for f in done if not f.cancelled() and isinstance(f.exception(), BrokenProcessPool)]
            if broken:
                self._restart(submissions)
                continue
            return [by_future[f] for f in done]

    def outcome(self, submission: Submission) -> EvalOutcome:
        return submission.handle.result()

    def cancel(self, submission: Submission) -> None:
        submission.handle.cancel()

    def shutdown(self) -> None:
        processes = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:  # evaluations still running are abandoned, not waited for
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)


__all__ = ["LocalExecutor"]
