"""``glso study``: a grid of search runs (tasks x methods x seeds) into one results database.

Every run of the grid is an ordinary run of the runner (``glso.search.runner``), so the study is
resumable at every level: a finished run is skipped, an interrupted one resumes where it stopped, and
``glso report`` draws the figures from the same database. ``--workers W`` runs W different runs at once
in separate processes (each with ``--threads`` MPPI threads, by default the CPUs divided by W); one
rich progress view shows the whole grid.

A method token ``glso:MODEL`` runs GLSO with another VAE checkpoint (the ablations: ``glso:nopred.pt``);
``--set METHOD.KEY=VALUE`` changes one method's option (``--set ghs.num_iterations=200``).

``--shard K/N`` runs only every N-th run of the grid, from run K on (K = 0 .. N-1), so N machines can
share a grid, each into its own database; ``glso runs merge`` joins them (``glso.results.merge``).

``--plan FILE`` reads the study from a TOML file instead: one or more ``[[grid]]`` tables (tasks,
methods, seeds, and optionally budget, fidelity, model, set, max_stall, with top-level defaults), run
as one study, seed-major across the grids (``load_plan``), e.g. a main comparison and its ablations
with one progress view and no idle worker between them. A top-level ``order = "grid"`` runs the grids
in the order written instead (each seed-major), to put some runs first.

``--archive DIR`` keeps the study's runs in DIR as well, one compressed file per run
(``glso.results.archive``): once before the first run (a conflict stops the study there), every
``--archive-every`` minutes while it runs, and when it ends; ``glso runs merge DIR/*.sqlite.gz``
restores them on another machine.

SIGTERM (``kill``, ``timeout``, a batch system's time limit; to the study process or its process
group), or ``--stop-after MINUTES``, stops a study gracefully: each running run stops right after its
next record, runs not started are not, the last archive pass is written, and with runs unfinished
the study exits with status 143; a rerun resumes every stopped run where it stopped.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError

from .app import app

#: The same default database as ``glso optimize``, ``glso runs`` and ``glso report`` read.
DEFAULT_STUDY_DB = Path("runs") / "glso.sqlite"
DEFAULT_TASKS = "flat,frozen,ridged,wall"
DEFAULT_METHODS = "glso,random,mcts,ghs,ga"


@dataclass
class Job:
    """One run of the grid."""

    index: int
    method: str
    task: str
    seed: int
    budget: int
    fidelity: str
    db: str
    model: str | None = None
    threads: int | None = None
    options: dict[str, Any] = field(default_factory=dict)
    max_stall: int = 1000

    @property
    def label(self) -> str:
        model = f"[{Path(self.model).name}]" if self.model else ""
        return f"{self.method}{model}/{self.task}/s{self.seed}"


def _split(text: str, what: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise GlsoError(f"--{what}: expected a comma-separated list")
    return items


def parse_seeds(text: str) -> list[int]:
    """``3`` -> seeds 0, 1, 2; ``0,4,7`` -> those seeds; ``2-4`` -> 2, 3, 4."""
    text = text.strip()
    try:
        if "," in text:
            seeds = [int(x) for x in _split(text, "seeds")]
        elif "-" in text[1:]:
            lo, _, hi = text.partition("-")
            seeds = list(range(int(lo), int(hi) + 1))
        else:
            seeds = list(range(int(text)))
    except ValueError:
        raise GlsoError(f"--seeds {text!r}: expected a count (3), a list (0,1,2) or a range (0-2)") from None
    if not seeds or any(s < 0 for s in seeds):
        raise GlsoError(f"--seeds {text!r}: expected at least one non-negative seed")
    return seeds


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` -> (K, N) with 0 <= K < N: the share of a grid that one of N machines runs."""
    k, sep, n = text.strip().partition("/")
    try:
        shard, count = int(k), int(n)
    except ValueError:
        shard, count = -1, 0
    if not sep or count < 1 or not 0 <= shard < count:
        raise GlsoError(f"--shard {text!r}: expected K/N with 0 <= K < N (e.g. 0/4 ... 3/4)")
    return shard, count


def select_shard(jobs: list[Job], shard: int, count: int) -> list[Job]:
    """Every ``count``-th job from ``shard`` on, keeping the grid's indices (round robin over the
    seed-major order, so each shard gets a mix of methods and tasks)."""
    return [job for job in jobs if job.index % count == shard]


def parse_method_sets(values: list[str] | None, methods: list[str]) -> dict[str, dict[str, Any]]:
    """``--set METHOD.KEY=VALUE`` -> {method: {key: value}} (values parsed as JSON when they are)."""
    out: dict[str, dict[str, Any]] = {}
    for item in values or []:
        key, sep, text = item.partition("=")
        method, dot, name = key.strip().partition(".")
        if not sep or not dot or not method or not name:
            raise GlsoError(f"--set {item!r}: expected METHOD.KEY=VALUE (e.g. ghs.num_iterations=200)")
        if method not in methods:
            raise GlsoError(f"--set {item!r}: method {method!r} is not in --methods")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        out.setdefault(method, {})[name] = value
    return out


def build_jobs(
    tasks: list[str],
    methods: list[str],
    seeds: list[int],
    budget: int,
    fidelity: str,
    db: Path,
    model: str | None,
    threads: int | None,
    sets: dict[str, dict[str, Any]],
    max_stall: int,
) -> list[Job]:
    """The grid, ordered seed-major so that a partial study covers every method and task evenly."""
    from glso.search import get_method

    for token in methods:
        get_method(token.partition(":")[0])  # unknown methods fail before anything runs
    jobs: list[Job] = []
    for seed in seeds:
        for task in tasks:
            for token in methods:
                name, _, token_model = token.partition(":")
                spec = get_method(name)
                run_model = (token_model or model) if spec.uses_model else None
                jobs.append(
                    Job(
                        index=len(jobs),
                        method=spec.name,
                        task=task,
                        seed=seed,
                        budget=budget,
                        fidelity=fidelity,
                        db=str(db),
                        model=run_model,
                        threads=threads,
                        options=dict(sets.get(token, sets.get(name, {}))),
                        max_stall=max_stall,
                    )
                )
    return jobs


#: Keys of a plan's ``[[grid]]`` tables (and, as defaults for every grid, of its top level).
PLAN_KEYS = ("tasks", "methods", "seeds", "budget", "fidelity", "model", "set", "max_stall")


def _flat_sets(value: Any, where: str, prefix: str = "") -> dict[str, Any]:
    """A plan's ``set`` table as {"METHOD.KEY": value}; TOML's dotted keys (``ghs.lr = 1e-3``) nest."""
    if not isinstance(value, dict):
        raise GlsoError(f"{where}: set must be a table of METHOD.KEY = VALUE")
    out: dict[str, Any] = {}
    for key, item in value.items():
        name = f"{prefix}{key}"
        if isinstance(item, dict):
            out.update(_flat_sets(item, where, name + "."))
        elif isinstance(item, bool | int | float | str):
            out[name] = item
        else:
            raise GlsoError(f"{where}: set {name}: expected a number, string or boolean, got {item!r}")
    return out


#: Orders of a plan's runs: by seed, then grid, task and method; or grid by grid as written.
PLAN_ORDERS = ("seed", "grid")


def load_plan(path: Path, db: Path, threads: int | None) -> list[Job]:
    """The jobs of a study plan (module docstring), ordered by seed, then grid, task and method (or,
    with ``order = "grid"``, grid by grid, each seed-major); a run that two grids (or one grid twice)
    name is run once, where it is named first."""
    from glso.control.fidelity import get_fidelity
    from glso.control.task import get_task

    try:
        plan = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise GlsoError(f"{path}: no such plan file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise GlsoError(f"{path}: not a TOML plan ({exc})") from None
    grids = plan.pop("grid", None)
    order = plan.pop("order", "seed")
    if order not in PLAN_ORDERS:
        raise GlsoError(f"{path}: order {order!r}: expected one of {', '.join(map(repr, PLAN_ORDERS))}")
    if not isinstance(grids, list) or not grids or not all(isinstance(g, dict) for g in grids):
        raise GlsoError(f"{path}: expected one or more [[grid]] tables")
    unknown = sorted(set(plan) - set(PLAN_KEYS))
    if unknown:
        raise GlsoError(f"{path}: unknown key {unknown[0]!r} (keys: grid, order, {', '.join(PLAN_KEYS)})")
    default_sets = _flat_sets(plan.pop("set", {}), f"{path}: set")

    def text(value: Any, where: str) -> str:
        if isinstance(value, list) and value and all(isinstance(v, str | int) for v in value):
            return ",".join(str(v) for v in value)
        if isinstance(value, str | int) and not isinstance(value, bool):
            return str(value)
        raise GlsoError(f"{where}: expected a non-empty list or a comma-separated string")

    keyed: dict[tuple, tuple[tuple[int, int, int], Job]] = {}
    for i, raw in enumerate(grids):
        where = f"{path}: grid {i + 1}"
        unknown = sorted(set(raw) - set(PLAN_KEYS))
        if unknown:
            raise GlsoError(f"{where}: unknown key {unknown[0]!r} (keys: {', '.join(PLAN_KEYS)})")
        g = {**plan, **raw}
        for key in ("tasks", "methods"):
            if key not in g:
                raise GlsoError(f"{where}: {key} is required")
        budget, max_stall = g.get("budget", 500), g.get("max_stall", 1000)
        for key, value in (("budget", budget), ("max_stall", max_stall)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise GlsoError(f"{where}: {key} must be a positive integer, got {value!r}")
        model = g.get("model")
        if model is not None and not isinstance(model, str):
            raise GlsoError(f"{where}: model must be a file name")
        try:
            fidelity = get_fidelity(str(g.get("fidelity", "paper"))).name
            task_list = [get_task(t).name for t in _split(text(g["tasks"], "tasks"), "tasks")]
            method_list = _split(text(g["methods"], "methods"), "methods")
            tokens = [m.partition(":")[0] for m in method_list] + method_list
            sets = {k: v for k, v in default_sets.items() if k.partition(".")[0] in tokens}
            sets.update(_flat_sets(raw.get("set", {}), "set"))
            method_sets = parse_method_sets([f"{k}={json.dumps(v)}" for k, v in sets.items()], tokens)
            raw_seeds = g.get("seeds", 3)
            if isinstance(raw_seeds, list):  # the seeds themselves (a count is an integer)
                if not raw_seeds or not all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in raw_seeds
                ):
                    raise GlsoError("seeds: expected a count, a list of non-negative seeds or a range")
                seeds = [int(v) for v in raw_seeds]
            else:
                seeds = parse_seeds(text(raw_seeds, "seeds"))
            jobs = build_jobs(
                task_list, method_list, seeds, budget, fidelity, db, model, threads, method_sets, max_stall
            )
        except GlsoError as exc:  # name the file and the grid
            message = str(exc).replace("--", "", 1) if str(exc).startswith("--") else str(exc)
            raise GlsoError(f"{where}: {message}") from None
        for job in jobs:
            identity = (job.method, job.task, job.seed, job.budget, job.fidelity, job.model)
            identity += (json.dumps(job.options, sort_keys=True),)
            rank = (job.seed, i, job.index) if order == "seed" else (i, job.index, 0)
            keyed.setdefault(identity, (rank, job))
    ordered = [job for _, job in sorted(keyed.values(), key=lambda kv: kv[0])]
    for index, job in enumerate(ordered):
        job.index = index
    return ordered


# ----------------------------------------------------------------------------------------------
# Running one job (in this process or a worker)


#: Exit status of a worker that found its study process gone.
ORPHAN_EXIT = 3
#: Exit status of a study stopped by SIGTERM (128 + the signal's number, as a shell reports it).
STOPPED_EXIT = 128 + int(signal.SIGTERM)


#: The outcome status of a job the study was stopped before (``run_study`` leaves these out).
NOT_STARTED = "not started"


class _Stopped(Exception):
    """Raised from a run's record callback when the study was asked to stop."""


def run_job(job: Job, events: Any = None, parent_pid: int | None = None, stop: Any = None) -> dict[str, Any]:
    """Run (or resume, or skip) one job; ``events`` (a queue) receives progress tuples.

    With ``parent_pid`` (set for worker processes) the job stops, right after writing its latest
    record, once its parent is no longer that process: a killed study leaves no worker running on
    (a rerun of the study resumes the run where the worker stopped). With ``stop`` (an event), the
    job ends right after the record during which it was set, with status ``stopped``."""
    from glso.results.store import Store
    from glso.search.runner import RunConfig, Runner, RunStopped

    if job.threads is not None:
        import torch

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
    )
    start = time.perf_counter()
    if stop is not None and stop.is_set():  # a job a worker took up after the study was stopped
        return _outcome(job, NOT_STARTED, 0, None, 0.0, True)
    try:
        with Store(job.db) as store:
            runner = Runner(store, config, max_stall=job.max_stall)
            existing = store.find_run(runner.run_spec)
            if existing is not None and existing.status != "running":
                emit("skip", existing.n_counted, existing.best_reward, existing.status)
                return _outcome(job, existing.status, existing.n_counted, existing.best_reward, 0.0, True)
            done = 0 if existing is None else existing.n_counted
            emit("start", done, None if existing is None else existing.best_reward)
            latest: list[Any] = [done, None if existing is None else existing.best_reward]

            def orphaned() -> bool:  # the study process that started this worker is gone
                return parent_pid is not None and os.getppid() != parent_pid

            def on_record(record: Any, n_counted: int, best: Any) -> None:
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


# ----------------------------------------------------------------------------------------------
# The progress view


class StudyView:
    """One rich view of the whole grid: an overall bar and one line per active run (or plain lines)."""

    def __init__(self, jobs: list[Job], live: bool, quiet: bool = False) -> None:
        self.jobs = jobs
        self.by_index = {j.index: j for j in jobs}  # a shard keeps the grid's indices
        self.quiet = quiet
        self.total = sum(j.budget for j in jobs)
        self.done = {j.index: 0 for j in jobs}
        self.live = live
        self.progress = None
        self.rows: dict[int, Any] = {}
        self.started: dict[int, float] = {}
        self.logged: dict[int, int] = {}
        if live:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[note]}"),
                TimeElapsedColumn(),
            )
            self.overall = self.progress.add_task(
                f"[bold]study ({len(jobs)} runs)[/]", total=self.total, note=""
            )
            self.progress.start()

    def _refresh_overall(self) -> None:
        if self.progress is not None:
            finished = sum(1 for j in self.jobs if self.done[j.index] >= j.budget)
            self.progress.update(
                self.overall, completed=sum(self.done.values()), note=f"{finished}/{len(self.jobs)} runs done"
            )

    def event(self, index: int, kind: str, *args: Any) -> None:
        from rich.markup import escape  # labels like glso[nopred.pt] are not markup

        job = self.by_index[index]
        if kind == "waiting":  # the run's lock is held by another process (Runner.run)
            line = f"{job.label}: waiting for another process running it"
            if self.progress is not None:
                self.progress.console.print(escape(line))
            elif not self.quiet:
                print(line, flush=True)
            return
        if kind in ("start", "record", "end", "skip"):
            self.done[index] = min(job.budget, int(args[0]))
        best = args[1] if kind in ("start", "record", "end", "skip") and len(args) > 1 else None
        note = "" if best is None else f"best {best:.4f}"
        if self.progress is not None:
            if kind in ("start", "record") and index not in self.rows:
                self.rows[index] = self.progress.add_task(escape(job.label), total=job.budget, note=note)
            if index in self.rows:
                self.progress.update(self.rows[index], completed=self.done[index], note=note)
                if kind in ("end", "error"):
                    self.progress.remove_task(self.rows.pop(index))
            if kind in ("skip", "end", "error"):
                status = args[-1] if kind != "error" else f"error: {args[0]}"
                line = f"{job.label}: {status} ({self.done[index]}/{job.budget}) {note}"
                self.progress.console.print(escape(line))
            self._refresh_overall()
        elif not self.quiet and kind in ("skip", "end", "error", "start"):
            status = {"start": "started", "skip": f"already {args[-1]}", "end": args[-1]}.get(kind)
            if kind == "error":
                status = f"error: {args[0]}"
            print(f"{job.label}: {status} ({self.done[index]}/{job.budget}) {note}".rstrip(), flush=True)
            self.started[index] = time.perf_counter()
            self.logged[index] = self.done[index]
        elif not self.quiet and kind == "record":
            # plain logs: a line per tenth of the budget, so a long grid can be followed with tail -f
            step = max(1, job.budget // 10)
            if self.done[index] // step > self.logged.get(index, 0) // step:
                minutes = (time.perf_counter() - self.started.get(index, time.perf_counter())) / 60
                print(f"{job.label}: {self.done[index]}/{job.budget} {note} ({minutes:.0f} min)", flush=True)
            self.logged[index] = self.done[index]

    def stop(self) -> None:
        if self.progress is not None:
            self.progress.stop()


_worker_events: Any = None
_worker_stop: Any = None


def _worker_init(events: Any, stop: Any = None) -> None:
    """Pool initializer: keep the study's event queue and stop event for the jobs this worker runs.
    A worker ignores SIGTERM: a signal to the whole process group (a batch system's time limit,
    ``timeout``) reaches the study process, which stops the workers through ``stop``."""
    global _worker_events, _worker_stop
    _worker_events, _worker_stop = events, stop
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _worker_run_job(job: Job, parent_pid: int) -> dict[str, Any]:
    return run_job(job, _worker_events, parent_pid, _worker_stop)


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


def run_study(
    jobs: list[Job], workers: int, live: bool, quiet: bool = False, stop: StudyStop | None = None
) -> list[dict[str, Any]]:
    """Run every job (``workers`` at a time) and return their outcomes in grid order. Once ``stop``
    is requested (e.g. by SIGTERM, ``StudyStop.on_sigterm``), running jobs end after their current
    record and jobs not started are left out of the outcomes. A worker process that dies gives its
    job an ``error`` outcome."""
    view = StudyView(jobs, live and not quiet, quiet)
    outcomes: dict[int, dict[str, Any]] = {}
    stop = stop if stop is not None else StudyStop()
    try:
        if workers <= 1:

            class _Direct:
                def put(self, item: tuple) -> None:
                    view.event(*item)

            for job in jobs:
                if stop.is_set():
                    break
                outcomes[job.index] = run_job(job, _Direct(), stop=stop.event)
                if outcomes[job.index]["status"] == NOT_STARTED:
                    del outcomes[job.index]
        else:
            import multiprocessing as mp
            import queue as queue_mod
            from concurrent.futures import ProcessPoolExecutor

            ctx = mp.get_context("spawn")
            # The event queue reaches the workers when they start (pool initializer), not through a
            # Manager: a Manager is a server process of its own, which outlived a killed study.
            events = ctx.Queue()
            from concurrent.futures.process import BrokenProcessPool

            worker_stop = stop.shared(ctx)
            cancelled = False
            with ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(events, worker_stop)
            ) as pool:
                me = os.getpid()
                futures = {pool.submit(_worker_run_job, job, me): job for job in jobs}
                pending = set(futures)
                while pending:
                    until = time.monotonic() + 0.2  # a busy queue must not delay a stop or a result
                    try:
                        while time.monotonic() < until:
                            view.event(*events.get(timeout=0.2))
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
                            view.event(job.index, "error", message)
                            outcome = {**_outcome(job, "error", 0, None, 0.0, False), "error": message}
                        if outcome["status"] != NOT_STARTED:
                            outcomes[job.index] = outcome
            try:  # the last events of the jobs (a worker flushes its queue before it exits)
                while True:
                    view.event(*events.get(timeout=0.05))
            except queue_mod.Empty:
                pass
            events.close()
    finally:
        view.stop()
    return [outcomes[j.index] for j in jobs if j.index in outcomes]


#: A gap between a run's records longer than the evaluation plus this is the study stopped.
PAUSE_S = 900.0


def _working_seconds(store: Any, run_id: int) -> float:
    """The time a run has been working: between consecutive records (one-second stamps) the gap, unless
    it is longer than the later record's evaluation plus ``PAUSE_S`` (the study stopped in between),
    then only that evaluation; plus the first record's evaluation. Never less than the evaluator's
    own time (whole-second stamps can make quick runs look instant)."""
    import calendar

    rows = [
        (calendar.timegm(time.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ")), float(seconds))
        for stamp, seconds in store.conn.execute(
            "SELECT created_at, seconds FROM evaluations WHERE run_id = ? ORDER BY step", (run_id,)
        )
    ]
    if not rows:
        return 0.0
    work = rows[0][1]
    for (a, _), (b, seconds) in itertools.pairwise(rows):
        gap = b - a
        work += gap if gap <= seconds + PAUSE_S else seconds
    return max(work, sum(seconds for _, seconds in rows))


def _cost_key(method: str, model: str, options: dict[str, Any], task: str, fidelity: str) -> tuple:
    return (method, model.split("@")[0], json.dumps(options, sort_keys=True), task, fidelity)


def seconds_per_evaluation(store: Any) -> dict[tuple, float]:
    """Measured wall seconds per counted evaluation of each kind of run (series, task, fidelity) in
    ``store``, from runs with at least 5 evaluations: what ``--status`` estimates the rest from."""
    totals: dict[tuple, list[float]] = {}
    for run in store.list_runs():
        if run.n_counted >= 5:
            key = _cost_key(run.method, run.model, run.options, run.task, run.fidelity)
            t = totals.setdefault(key, [0.0, 0.0])
            t[0] += _working_seconds(store, run.id)
            t[1] += run.n_counted
    return {k: w / n for k, (w, n) in totals.items() if w > 0 and n > 0}


def _other_tasks_rates(rates: dict[tuple, float]) -> dict[tuple, float]:
    """Seconds per evaluation of each kind of run without its task (the mean over the tasks it was
    measured on): the guess ``--status`` makes for a task the kind has not run on yet."""
    pooled: dict[tuple, list[float]] = {}
    for (method, model, options, _task, fidelity), rate in rates.items():
        pooled.setdefault((method, model, options, fidelity), []).append(rate)
    return {k: sum(v) / len(v) for k, v in pooled.items()}


def job_progress(jobs: list[Job], db: Path) -> list[dict[str, Any]]:
    """Each job's run in ``db`` as it stands: status (``not started`` when absent), evaluations, best,
    and the estimated seconds left (``seconds_per_evaluation`` of its kind; a kind not timed on its
    task yet is guessed from its other tasks, with ``"guessed": true``; None when unmeasured)."""
    from glso.grammar.loader import load_grammar
    from glso.results.store import Store
    from glso.search.runner import RunConfig, Runner

    grammar = load_grammar(None)
    decoders: dict[str | None, Any] = {}
    rows = []
    store = Store(db, readonly=True) if db.is_file() else None
    try:
        rates = seconds_per_evaluation(store) if store is not None else {}
        elsewhere = _other_tasks_rates(rates)
        for job in jobs:
            run, rate, guessed = None, None, False
            if store is not None:
                config = RunConfig(
                    job.method, job.task, job.budget, job.seed, job.fidelity, job.model, job.options
                )
                runner = Runner(store, config, grammar=grammar, **decoders.get(job.model, {}))
                if runner.decoder is not None:  # load each VAE once
                    decoders[job.model] = {"decoder": runner.decoder, "model_label": runner.model_label}
                run = store.find_run(runner.run_spec)
                spec = runner.run_spec
                key = _cost_key(spec.method, spec.model, spec.options, spec.task, spec.fidelity)
                rate = rates.get(key)
                if rate is None and (key[:3] + key[4:]) in elsewhere:
                    rate, guessed = elsewhere[key[:3] + key[4:]], True
            done = 0 if run is None else run.n_counted
            finished = run is not None and run.status in ("done", "stalled")
            left = 0.0 if finished else (None if rate is None else rate * max(0, job.budget - done))
            rows.append(
                {
                    "index": job.index,
                    "label": job.label,
                    "status": "not started" if run is None else run.status,
                    "evaluations": 0 if run is None else run.n_counted,
                    "budget": job.budget,
                    "best": None if run is None else run.best_reward,
                    "run": None if run is None else run.id,
                    "seconds_left": left,
                    "guessed": guessed and not finished,
                }
            )
    finally:
        if store is not None:
            store.close()
    return rows


def print_status(jobs: list[Job], db: Path, as_json: bool, workers: int = 1) -> None:
    rows = job_progress(jobs, db)
    if as_json:
        print(json.dumps(rows, indent=1))
        return
    for row in rows:
        best = "" if row["best"] is None else f" best {row['best']:.4f}"
        run = "" if row["run"] is None else f" (run {row['run']})"
        progress = f"{row['evaluations']}/{row['budget']}"
        left = "" if not row["seconds_left"] else f", about {row['seconds_left'] / 3600:.1f} h left"
        left += " (guessed from its other tasks)" if left and row["guessed"] else ""
        print(f"{row['index']:3d} {row['label']}: {row['status']} {progress}{best}{run}{left}")
    done = sum(r["status"] in ("done", "stalled") for r in rows)
    evaluations = sum(min(r["evaluations"], r["budget"]) for r in rows)
    total = sum(r["budget"] for r in rows)
    print(f"{done}/{len(rows)} runs finished, {evaluations}/{total} evaluations in {db}")
    unmeasured = sum(1 for r in rows if r["seconds_left"] is None)
    hours = sum(r["seconds_left"] or 0.0 for r in rows if not r["guessed"]) / 3600
    guessed = sum(r["seconds_left"] or 0.0 for r in rows if r["guessed"]) / 3600
    if hours or guessed or unmeasured:
        more = f" + about {guessed:.1f} guessed from other tasks" if guessed else ""
        rest = f" and {unmeasured} run(s) of a kind not timed yet" if unmeasured else ""
        wall = (
            f"; about {(hours + guessed) / workers:.1f} h of wall time with {workers} workers"
            if workers > 1
            else "; divide by the workers for wall time"
        )
        print(
            f"left: about {hours:.1f} run-hours{more}{rest} (the time runs of the same kind took per "
            f"evaluation in this database{wall})"
        )


def _summary(outcomes: list[dict[str, Any]]) -> None:
    from collections import defaultdict

    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for o in outcomes:
        job = o["job"]
        model = f"[{Path(job['model']).name}]" if job["model"] else ""
        groups[(job["task"], job["method"] + model)].append(o)
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="study: best reward per run (mean over seeds, min-max)")
    for col in ("task", "method", "runs done", "mean best", "min", "max"):
        table.add_column(col, justify="left" if col in ("task", "method") else "right")
    for (task, method), items in groups.items():
        bests = [o["best"] for o in items if o["best"] is not None]
        done = sum(1 for o in items if o["status"] == "done")
        row = [task, method, f"{done}/{len(items)}"]
        if bests:
            row += [f"{sum(bests) / len(bests):.4f}", f"{min(bests):.4f}", f"{max(bests):.4f}"]
        else:
            row += ["-", "-", "-"]
        table.add_row(*(escape(cell) for cell in row))  # labels like glso[nopred.pt] are not markup
    Console(width=max(100, Console().width)).print(table)


@app.command("study")
def study_cmd(
    ctx: typer.Context,
    tasks: Annotated[str, typer.Option("--tasks", help="Comma-separated tasks.")] = DEFAULT_TASKS,
    methods: Annotated[
        str, typer.Option("--methods", help="Comma-separated methods; glso:MODEL uses another VAE.")
    ] = DEFAULT_METHODS,
    seeds: Annotated[str, typer.Option("--seeds", help="Seed count (3 = 0,1,2), list or range.")] = "3",
    budget: Annotated[int, typer.Option("--budget", "-n", help="Evaluations per run.")] = 500,
    fidelity: Annotated[str, typer.Option("--fidelity", "-f", help="paper, fast or smoke.")] = "paper",
    db: Annotated[Path, typer.Option("--db", help="Results database (SQLite).")] = DEFAULT_STUDY_DB,
    workers: Annotated[int, typer.Option("--workers", "-w", help="Runs in parallel (processes).")] = 1,
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="MPPI threads per run (default: CPUs / workers).")
    ] = None,
    model: Annotated[str | None, typer.Option("--model", help="VAE for glso (default: shipped).")] = None,
    sets: Annotated[list[str] | None, typer.Option("--set", help="METHOD.KEY=VALUE option.")] = None,
    max_stall: Annotated[
        int, typer.Option("--max-stall", help="Stop a run after this many uncounted records in a row.")
    ] = 1000,
    plan: Annotated[
        Path | None,
        typer.Option("--plan", help="TOML study plan (\\[\\[grid]] tables) instead of the grid options."),
    ] = None,
    shard: Annotated[
        str | None, typer.Option("--shard", help="K/N: run only every N-th run of the grid, from run K.")
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the runs and exit.")] = False,
    status: Annotated[
        bool, typer.Option("--status", help="Show each run's progress in --db and exit (runs nothing).")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the outcomes as JSON.")] = False,
    archive: Annotated[
        Path | None,
        typer.Option("--archive", help="Also keep the runs in DIR, one file each (glso runs archive)."),
    ] = None,
    archive_every: Annotated[
        float, typer.Option("--archive-every", help="Minutes between archive passes.")
    ] = 10.0,
    stop_after: Annotated[
        float | None,
        typer.Option(
            "--stop-after",
            help="Stop gracefully after this many minutes, as SIGTERM does (runs resume on a rerun).",
        ),
    ] = None,
) -> None:
    """Run a grid of searches (tasks x methods x seeds) into one database; rerun to resume."""
    from glso.control.fidelity import get_fidelity
    from glso.control.task import get_task

    if plan is not None:
        grid_options = ("tasks", "methods", "seeds", "budget", "fidelity", "model", "sets", "max_stall")
        given = [
            "--" + ("set" if name == "sets" else name.replace("_", "-"))
            for name in grid_options
            if getattr(ctx.get_parameter_source(name), "name", "DEFAULT") != "DEFAULT"
        ]
        if given:
            raise GlsoError(f"--plan {plan}: the plan file defines the grid; drop {', '.join(given)}")
    else:
        task_list = [get_task(t).name for t in _split(tasks, "tasks")]
        method_list = _split(methods, "methods")
        seed_list = parse_seeds(seeds)
        get_fidelity(fidelity)
    if budget < 1:
        raise GlsoError("--budget must be at least 1")
    if workers < 1:
        raise GlsoError("--workers must be at least 1")
    if threads is not None and threads < 1:
        raise GlsoError("--threads must be at least 1")
    if threads is None:
        threads = max(1, (os.cpu_count() or 1) // workers)
    part = parse_shard(shard) if shard is not None else None
    if plan is not None:
        jobs = load_plan(plan, db, threads)
    else:
        method_sets = parse_method_sets(sets, [m.partition(":")[0] for m in method_list] + method_list)
        jobs = build_jobs(
            task_list, method_list, seed_list, budget, fidelity, db, model, threads, method_sets, max_stall
        )
    grid = len(jobs)
    if part is not None:
        jobs = select_shard(jobs, *part)
    if status:
        print_status(jobs, db, as_json, workers)
        return
    if dry_run:
        for job in jobs:
            opts = "" if not job.options else " " + json.dumps(job.options, sort_keys=True)
            print(f"{job.index:3d} {job.label} budget {job.budget} {job.fidelity}{opts}")
        return
    old_default = Path("runs") / "study.sqlite"
    if getattr(ctx.get_parameter_source("db"), "name", "") == "DEFAULT" and old_default.exists():
        print(
            f"note: {old_default} exists (glso study's default database before it became {db}); "
            f"pass --db {old_default} to continue the study in it",
            file=sys.stderr,
        )
    if archive_every <= 0:
        raise GlsoError("--archive-every must be a positive number of minutes")
    if stop_after is not None and not stop_after > 0:
        raise GlsoError("--stop-after must be a positive number of minutes")
    if archive is not None and archive.exists() and not archive.is_dir():
        raise GlsoError(f"--archive {archive}: not a directory")
    db.parent.mkdir(parents=True, exist_ok=True)
    archiver = None
    if archive is not None:
        from glso.results.archive import PeriodicArchive
        from glso.results.store import Store

        Store(db).close()  # a new study's database exists before the first pass reads it
        archiver = PeriodicArchive(db, archive, archive_every * 60.0)
        archiver.archive()  # a conflict with the archive stops the study before it runs anything
        archiver.start()
    live = sys.stdout.isatty() and not as_json
    if not as_json:
        share = "" if part is None else f" (shard {part[0]}/{part[1]} of a {grid}-run grid)"
        print(
            f"study: {len(jobs)} runs{share} into {db} ({workers} worker(s), {threads} MPPI thread(s) each)"
        )
    stop = StudyStop()
    timer = None
    if stop_after is not None:
        timer = threading.Timer(stop_after * 60.0, stop.request, args=(f"--stop-after {stop_after:g}",))
        timer.daemon = True
        timer.start()
    with stop.on_sigterm():  # through the last archive pass, which a second SIGTERM must not cut
        try:
            outcomes = run_study(jobs, workers, live, quiet=as_json, stop=stop)
        finally:
            if timer is not None:
                timer.cancel()
            if archiver is not None:
                actions = archiver.stop()
                if not as_json:
                    written = sum(a.action == "written" for a in actions)
                    print(f"archived {len(actions)} run(s) into {archive} ({written} rewritten)")
    if as_json:
        print(json.dumps(outcomes, indent=1))
    else:
        _summary(outcomes)
    errors = [] if as_json else [o for o in outcomes if o["status"] == "error"]  # JSON carries them
    for o in errors:
        print(f"error: {o['label']}: {o['error']}", file=sys.stderr)
    if stop.is_set():
        left = [r for r in job_progress(jobs, db) if r["status"] not in ("done", "stalled")]
        if left:
            print(
                f"study stopped ({stop.reason}): {len(left)} of {len(jobs)} run(s) unfinished "
                f"(first: {left[0]['label']}); rerun to resume",
                file=sys.stderr,
            )
            raise typer.Exit(STOPPED_EXIT)
    if errors:
        raise typer.Exit(1)


__all__ = [
    "STOPPED_EXIT",
    "Job",
    "StudyStop",
    "build_jobs",
    "load_plan",
    "parse_method_sets",
    "parse_seeds",
    "parse_shard",
    "run_job",
    "run_study",
    "select_shard",
]
