"""Running a study's jobs: one in this process (``run_job``) or several at once in worker processes
(``run_study``), each an ordinary resumable run of ``glso.search.runner`` into the study's database.
On Ray (``backend="ray"``) the jobs run as threads of this process, the database's only writer, and
each run's evaluations are Ray tasks (``glso.exec``; docs/cluster.md).

A finished run is skipped, an interrupted one resumes where it stopped. Progress reaches the caller as
events ``(job index, kind, *values)``: ``start``/``record``/``end``/``skip`` with (evaluations, best
reward[, status]), ``error`` with its message, and ``waiting`` while another process holds the run.

A stop (``StudyStop``: SIGTERM to the study or its process group, or a timer) is graceful: each
running run stops right after its next record, runs not begun are not begun, and a rerun resumes every
stopped run where it stopped. Workers ignore SIGTERM and take the study's word; a worker whose study
process is gone exits after its next record (``ORPHAN_EXIT``), and a worker that dies gives its job an
``error`` outcome.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import os
import queue as queue_mod
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict
from typing import Any

from glso.errors import GlsoError
from glso.exec import ExecutorConfig, check_backend, make_executor
from glso.grammar.loader import load_grammar
from glso.records.record import Record
from glso.records.store import Store
from glso.search.runner import RunConfig, Runner, RunStopped

from .plan import Job

#: Exit status of a worker that found its study process gone.
ORPHAN_EXIT = 3
#: Exit status of a study stopped by SIGTERM (128 + the signal's number, as a shell reports it).
STOPPED_EXIT = 128 + int(signal.SIGTERM)


#: The outcome status of a job the study was stopped before (``run_study`` leaves these out).
NOT_STARTED = "not started"


class _Stopped(Exception):
    """Raised from a run's record callback when the study was asked to stop."""


def check_jobs(jobs: list[Job]) -> None:
    """Set up each distinct series of ``jobs`` once (its model loaded, its searcher built, nothing
    stored), so that a bad option value fails, naming the run, before any run starts."""
    grammar = load_grammar(None)
    decoders: dict[str | None, dict[str, Any]] = {}
    checked: set[tuple[Any, ...]] = set()
    for job in jobs:
        key = (
            job.method,
            job.model,
            json.dumps(job.options, sort_keys=True),
            job.budget,
            job.max_stall,
            job.engine,
        )
        if key in checked:
            continue
        checked.add(key)
        config = RunConfig(
            job.method, job.task, job.budget, job.seed, job.fidelity, job.model, dict(job.options),
            engine=job.engine,
        )  # fmt: skip
        loaded = decoders.get(job.model, {})
        try:
            runner = Runner(None, config, grammar=grammar, max_stall=job.max_stall, **loaded)
        except GlsoError as exc:
            raise GlsoError(f"{job.label}: {exc}") from None
        if runner.decoder is not None:  # each VAE loaded once
            decoders[job.model] = {"decoder": runner.decoder, "model_label": runner.model_label}


def run_job(
    job: Job,
    events: Any = None,
    parent_pid: int | None = None,
    stop: Any = None,
    executor: Any = None,
    evaluator: Any = None,
) -> dict[str, Any]:
    """Run (or resume, or skip) one job; ``events`` (a queue) receives progress tuples; ``executor``
    (``glso.exec``, a study on Ray): where the run's evaluations go, one at a time, as in a local run;
    ``evaluator``: replaces MPPI's evaluation (a picklable stand-in, ``glso.exec.standin``, for tests
    and benchmarks; ``Runner``'s argument of that name).

    With ``parent_pid`` (set for worker processes) the job stops, right after writing its latest
    record, once its parent is no longer that process: a killed study leaves no worker running on
    (a rerun of the study resumes the run where the worker stopped). With ``stop`` (an event), the
    job ends right after the record during which it was set, with status ``stopped``."""

    if job.threads is not None and executor is None:  # (on Ray, MPPI's threads are the tasks')
        import torch  # torch: seconds to load; only this path needs it

        torch.set_num_threads(job.threads)

    def emit(*event: Any) -> None:
        if events is not None:
            events.put((job.index, *event))

    config = RunConfig(
        method=job.method,
        task=job.task,
        budget=job.budget,
        seed=job.seed,
        fidelity=job.fidelity,
        model=job.model,
        options=dict(job.options),
        threads=job.threads,
        engine=job.engine,
    )
    start = time.perf_counter()
    if stop is not None and stop.is_set():  # a job a worker took up after the study was stopped
        return _outcome(job, NOT_STARTED, 0, None, 0.0, True)
    try:
        with Store(job.db) as store:
            runner = Runner(store, config, max_stall=job.max_stall, executor=executor, evaluator=evaluator)
            existing = store.find_run(runner.run_spec)
            if existing is not None and existing.status != "running":
                emit("skip", existing.n_counted, existing.best_reward, existing.status)
                return _outcome(job, existing.status, existing.n_counted, existing.best_reward, 0.0, True)
            done = 0 if existing is None else existing.n_counted
            emit("start", done, None if existing is None else existing.best_reward)
            latest: list[Any] = [done, None if existing is None else existing.best_reward]

            def orphaned() -> bool:  # the study process that started this worker is gone
                return parent_pid is not None and os.getppid() != parent_pid

            def on_record(record: Record, n_counted: int, best: Record | None) -> None:
                if orphaned():
                    os._exit(ORPHAN_EXIT)  # the record is committed; nobody is waiting for the result
                latest[:] = [n_counted, None if best is None else best.reward]
                emit("record", *latest)
                if stop is not None and stop.is_set() and n_counted < job.budget:
                    # the record is committed; the run resumes from the next one (a run whose budget
                    # this record completed goes on to be marked done instead)
                    raise _Stopped

            def should_stop() -> bool:  # asked while the run waits for another process to let go of it
                if orphaned():
                    os._exit(ORPHAN_EXIT)  # nothing of this run was written by this process
                return stop is not None and stop.is_set()

            runner.on_record = on_record
            runner.on_wait = lambda: emit("waiting")
            runner.should_stop = should_stop
            try:
                result = runner.run()
            except (_Stopped, RunStopped):
                emit("end", *latest, "stopped")
                return _outcome(job, "stopped", latest[0], latest[1], time.perf_counter() - start, False)
            best = None if result.best is None else result.best.reward
            emit("end", result.n_counted, best, result.status)
            return _outcome(job, result.status, result.n_counted, best, time.perf_counter() - start, False)
    except (GlsoError, ValueError, RuntimeError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        emit("error", message)
        return {**_outcome(job, "error", 0, None, time.perf_counter() - start, False), "error": message}


def _outcome(
    job: Job, status: str, n: int, best: float | None, seconds: float, skipped: bool
) -> dict[str, Any]:
    return {
        "job": asdict(job),
        "label": job.label,
        "status": status,
        "evaluations": n,
        "best": best,
        "seconds": seconds,
        "skipped": skipped,
    }


_worker_events: Any = None
_worker_stop: Any = None


def _worker_init(events: Any, stop: Any = None) -> None:
    """Pool initializer: keep the study's event queue and stop event for the jobs this worker runs.
    A worker ignores SIGTERM: a signal to the whole process group (a batch system's time limit,
    ``timeout``) reaches the study process, which stops the workers through ``stop``."""
    global _worker_events, _worker_stop
    _worker_events, _worker_stop = events, stop
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _worker_run_job(job: Job, parent_pid: int, evaluator: Any = None) -> dict[str, Any]:
    return run_job(job, _worker_events, parent_pid, _worker_stop, evaluator=evaluator)


class StudyStop:
    """A request to stop a study gracefully (module docstring): ``request()`` sets it, here and in
    every copy ``shared`` handed to worker processes; ``on_sigterm()`` makes SIGTERM request it while
    its block runs (in the main thread only; elsewhere, and where there is no SIGTERM, it does
    nothing). The main thread only ever sets the workers' copies, from ``request``, so a signal
    arriving at any moment cannot deadlock on their locks."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason = ""
        self._copies: list[Any] = []

    def is_set(self) -> bool:
        return self.event.is_set()

    def request(self, reason: str = "asked to") -> None:
        if self.event.is_set():
            return
        self.reason = reason
        self.event.set()
        for copy in self._copies:
            copy.set()

    def shared(self, ctx: Any) -> Any:
        """An event of the multiprocessing context ``ctx`` that ``request`` sets too."""
        copy = ctx.Event()
        self._copies.append(copy)
        if self.event.is_set():  # requested before the copy existed
            copy.set()
        return copy

    @contextlib.contextmanager
    def on_sigterm(self) -> Iterator[StudyStop]:
        if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGTERM"):
            yield self
            return
        previous = signal.signal(signal.SIGTERM, lambda signum, frame: self.request("SIGTERM"))
        try:
            yield self
        finally:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _run_on_ray(
    jobs: list[Job],
    workers: int,
    notify: Callable[..., None],
    stop: StudyStop,
    address: str | None,
    evaluator: Any = None,
) -> dict[int, dict[str, Any]]:
    """``run_study`` with ``backend="ray"``: ``workers`` runs at once, each a thread of this process
    (the driver, the only writer of the database) whose evaluations are Ray tasks of ``threads``
    CPUs, placed by Ray wherever they are free on the cluster."""

    import torch  # torch: seconds to load; only this path needs it

    torch.set_num_threads(1)  # the driver only proposes; the GP runs on one thread (latent_bo)
    threads = next((j.threads for j in jobs if j.threads is not None), None) or 1
    executor = make_executor(ExecutorConfig("ray", workers=workers, threads=threads, address=address))
    events: queue_mod.Queue = queue_mod.Queue()
    outcomes: dict[int, dict[str, Any]] = {}
    try:
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="glso-run") as pool:
            futures = {
                pool.submit(run_job, job, events, None, stop.event, executor, evaluator): job for job in jobs
            }
            pending = set(futures)
            while pending:
                try:
                    while True:
                        notify(*events.get(timeout=0.2))
                except queue_mod.Empty:
                    pass
                if stop.is_set():
                    for fut in pending:
                        fut.cancel()  # runs not begun are not begun; running ones stop themselves
                for fut in [f for f in pending if f.done()]:
                    pending.discard(fut)
                    if not fut.cancelled() and fut.result()["status"] != NOT_STARTED:
                        outcomes[futures[fut].index] = fut.result()
        while not events.empty():
            notify(*events.get_nowait())
    finally:
        executor.shutdown()
    return outcomes


def run_study(
    jobs: list[Job],
    workers: int,
    on_event: Callable[..., None] | None = None,
    stop: StudyStop | None = None,
    backend: str = "local",
    address: str | None = None,
    evaluator: Any = None,
) -> list[dict[str, Any]]:
    """Run every job (``workers`` at a time; 1: in this process) and return their outcomes in grid
    order; ``on_event(index, kind, *values)`` receives every job's progress events (module
    docstring), in this process. Once ``stop`` is requested (e.g. by SIGTERM,
    ``StudyStop.on_sigterm``), running jobs end after their current record and jobs not started are
    left out of the outcomes. A worker process that dies gives its job an ``error`` outcome.
    ``backend="ray"`` (``address``: a cluster to join): the runs are threads of this process and
    their evaluations Ray tasks (``_run_on_ray``); the records are those of a local study.
    ``evaluator``: a picklable stand-in for MPPI's evaluation (``run_job``), for tests and benchmarks."""

    check_backend(backend, address)
    notify = on_event if on_event is not None else (lambda *event: None)
    outcomes: dict[int, dict[str, Any]] = {}
    stop = stop if stop is not None else StudyStop()
    if backend == "ray":
        outcomes = _run_on_ray(jobs, workers, notify, stop, address, evaluator)
    elif workers <= 1:

        class _Direct:
            def put(self, item: tuple) -> None:
                notify(*item)

        for job in jobs:
            if stop.is_set():
                break
            outcomes[job.index] = run_job(job, _Direct(), stop=stop.event, evaluator=evaluator)
            if outcomes[job.index]["status"] == NOT_STARTED:
                del outcomes[job.index]
    else:
        ctx = mp.get_context("spawn")
        # The event queue reaches the workers when they start (pool initializer), not through a
        # Manager: a Manager is a server process of its own, which outlived a killed study.
        events = ctx.Queue()

        worker_stop = stop.shared(ctx)
        cancelled = False
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(events, worker_stop)
        ) as pool:
            me = os.getpid()
            futures = {pool.submit(_worker_run_job, job, me, evaluator): job for job in jobs}
            pending = set(futures)
            while pending:
                until = time.monotonic() + 0.2  # a busy queue must not delay a stop or a result
                try:
                    while time.monotonic() < until:
                        notify(*events.get(timeout=0.2))
                except queue_mod.Empty:
                    pass
                if stop.is_set() and not cancelled:
                    cancelled = True
                    for fut in pending:
                        fut.cancel()  # only jobs no worker has begun; running ones stop themselves
                for fut in [f for f in pending if f.done()]:
                    pending.discard(fut)
                    if fut.cancelled():
                        continue
                    job = futures[fut]
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool as exc:  # a worker killed (signal, out of memory)
                        message = f"worker process died ({exc})"
                        notify(job.index, "error", message)
                        outcome = {**_outcome(job, "error", 0, None, 0.0, False), "error": message}
                    if outcome["status"] != NOT_STARTED:
                        outcomes[job.index] = outcome
        try:  # the last events of the jobs (a worker flushes its queue before it exits)
            while True:
                notify(*events.get(timeout=0.05))
        except queue_mod.Empty:
            pass
        events.close()
    return [outcomes[j.index] for j in jobs if j.index in outcomes]


__all__ = [
    "NOT_STARTED",
    "ORPHAN_EXIT",
    "STOPPED_EXIT",
    "StudyStop",
    "check_jobs",
    "run_job",
    "run_study",
]
