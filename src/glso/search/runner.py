"""The experiment runner: ask, evaluate (or answer from the repeat cache), record, tell; resumable.

Accounting (issue 6):

* every design sent to the evaluator is a record; it is *counted* (uses one unit of budget) unless the
  method resamples invalid designs (``counts_invalid=False``, random search) and it was invalid;
* a design whose canonical hash was already evaluated in this run is not evaluated again: the record
  copies the stored result, is flagged ``repeat`` (with ``repeat_of``) and is not counted;
* unless the searcher asks for a *replicate* (``Candidate.replicate``, a design that builds): it is
  evaluated again with the step's MPPI seed and counted like any evaluation; the record is not a
  repeat and its ``info["replicate_of"]`` is the step of the design's first evaluation (the repeat
  cache keeps answering with that first evaluation);
* the run stops when ``budget`` records are counted (status ``done``), or when ``max_stall``
  consecutive records were not counted (status ``stalled``: a searcher that only proposes repeats or
  invalid designs).

Resume: the run's identity (method, task, seed, fidelity, model, budget, changed options, and the
rollout engine where it is not the default ``mujoco``) finds its
row in the store; its records are loaded, a fresh searcher is rebuilt from them (``restore``) and the
loop continues at the next step. The MPPI seed of step k is a function of (run seed, k), so a resumed
run evaluates exactly what an uninterrupted run would have.
"""

from __future__ import annotations

import functools
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from glso.control.fidelity import get_fidelity
from glso.control.mppi import default_threads
from glso.control.task import Task, get_task
from glso.exec import check_backend
from glso.grammar.grammar import Grammar
from glso.grammar.loader import load_grammar
from glso.limits import check_seed, check_threads
from glso.records.record import Record, best_record
from glso.records.store import LockWaitStopped, RunInfo, RunSpec, Store, canonical_json
from glso.sim.engines import engine_device, parse_engine
from glso.sim.version import sim_version_of, use_sim_version

from .base import Candidate, LatentDecoder, SearchContext, Searcher, SearchError
from .options import DEFAULT_MAX_STALL
from .parallel import run_parallel
from .registry import MethodSpec, get_method
from .step import (
    BUILD_ERROR_REWARD,
    Evaluator,
    RunResult,
    default_evaluator,
    describe_candidate,
    mppi_seed,
    step_record,
)


class RunStopped(Exception):
    """``Runner.run`` ended by its ``should_stop`` before it evaluated anything."""


@dataclass
class RunConfig:
    """A run to start or resume. ``model`` is the ``--model`` argument (methods that use one)."""

    method: str
    task: str | Task  # a task name, a task file's path or a Task
    budget: int
    seed: int = 0
    fidelity: str = "paper"
    model: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    threads: int | None = None
    #: Evaluations in flight at once (``--parallel``; 1: the sequential run, ``glso.search.parallel``).
    parallel: int = 1
    #: Batches of ``parallel``, each asked for after the previous one returned (``--synchronous``).
    synchronous: bool = False
    #: Where evaluations run when ``parallel`` > 1 or ``backend`` is ``ray`` (``glso.exec``).
    backend: str = "local"
    address: str | None = None  # a Ray cluster's address (``backend`` ray only)
    engine: str = "mujoco"  # the MPPI rollout engine (glso.sim.engines): mujoco, warp, mjx, warp:cpu, ...


class Runner:
    """Runs (or resumes) one search run against a results store (``store`` None: a runner that only
    checks its configuration, as ``glso study`` does before it starts any run)."""

    def __init__(
        self,
        store: Store | None,
        config: RunConfig,
        *,
        decoder: LatentDecoder | None = None,
        model_label: str | None = None,
        evaluator: Evaluator | None = None,
        on_record: Callable[[Record, int, Record | None], None] | None = None,
        max_stall: int = DEFAULT_MAX_STALL,
        grammar: Grammar | None = None,
        executor: Any = None,
    ) -> None:
        if config.budget < 1:
            raise SearchError("budget must be at least 1", field="budget")
        check_seed(config.seed)  # before anything (the run's row) is made
        if config.threads is not None:
            check_threads(config.threads)
        if max_stall < 1:
            raise SearchError("max_stall must be at least 1", field="max_stall")

        check_backend(config.backend, config.address)
        if isinstance(config.parallel, bool) or not isinstance(config.parallel, int) or config.parallel < 1:
            raise SearchError(
                f"parallel must be a positive integer, got {config.parallel!r}", field="parallel"
            )
        if config.synchronous and config.parallel < 2:
            raise SearchError(
                "synchronous goes with parallel Q, Q of 2 or more (batches of Q)",
                field=("synchronous", "parallel"),
            )
        #: An executor to run evaluations on (None: one is made for each parallel run and shut down).
        self.executor = executor
        self.wall_seconds: float | None = None  # of the latest parallel run() call
        self.engine = parse_engine(config.engine)
        if not self.engine.is_default:
            engine_device(self.engine)  # a missing engine or device: refused before the run's row exists
        self.store = store
        self.config = config
        self.spec: MethodSpec = get_method(config.method)
        self.task = get_task(config.task)
        self.fidelity = get_fidelity(config.fidelity).name
        self.grammar = grammar if grammar is not None else load_grammar(None)
        self.options = self.spec.resolve_options(config.options)  # checked (glso.search.options)
        if evaluator is None and not self.engine.is_default:
            evaluator = functools.partial(default_evaluator, engine=self.engine.label)
        self.evaluator = evaluator or default_evaluator
        self.on_record = on_record
        #: Called once when the run's lock is held by another process (``run``); asked while waiting.
        self.on_wait: Callable[[], None] = self._note_waiting
        self.should_stop: Callable[[], bool] | None = None
        self.max_stall = int(max_stall)
        self.decoder = decoder
        self.model_label = model_label or ""
        self.model_path: str | None = None
        if self.spec.uses_model and decoder is None:
            from .latent_bo import resolve_decoder  # loads torch: only the latent methods need it

            self.decoder, self.model_label, self.model_path = resolve_decoder(config.model, self.grammar)
        elif not self.spec.uses_model and config.model:
            raise SearchError(
                f"method {self.spec.name!r} does not use a model; leave model out", field="model"
            )
        self.run_spec = RunSpec(
            method=self.spec.name,
            task=self.task.key,  # a built-in task's name; name@digest for any other task
            seed=int(config.seed),
            fidelity=self.fidelity,
            model=self.model_label if self.spec.uses_model else "",
            budget=int(config.budget),
            options=self.spec.changed_options(self.options) | self.parallel_identity(),
            engine=self.engine.name,
        )
        # Built now so that bad option values fail before the run's row exists; the first run() uses it.
        self._fresh: Searcher | None = self.spec.build(self.context())

    def parallel_identity(self) -> dict[str, Any]:
        """What a parallel run adds to its identity (``RunSpec.options``): ``parallel`` Q and, for
        batches, ``synchronous``; nothing for ``--parallel 1``, whose run is the sequential one."""
        if self.config.parallel < 2:
            return {}
        return {"parallel": int(self.config.parallel)} | (
            {"synchronous": True} if self.config.synchronous else {}
        )

    @property
    def uses_executor(self) -> bool:
        """Whether evaluations go to an executor (``glso.search.parallel``) rather than run here."""
        return self.config.parallel > 1 or self.config.backend != "local" or self.executor is not None

    def context(self) -> SearchContext:
        context = SearchContext(
            method=self.spec.name,
            task=self.task,
            seed=int(self.config.seed),
            budget=int(self.config.budget),
            grammar=self.grammar,
            options=dict(self.options),
            decoder=self.decoder,
        )
        context.parallel = int(self.config.parallel)
        return context

    def _store(self) -> Store:
        if self.store is None:
            raise SearchError(f"{self.label}: this runner has no results store (it only checks its settings)")
        return self.store

    def open(self) -> tuple[RunInfo, list[Record]]:
        """The run's store row (created if new) and its stored records."""
        store = self._store()
        run, created = store.open_run(
            self.run_spec,
            resolved_options=self.options,
            invalid_policy=self.spec.invalid_policy,
            counts_invalid=self.spec.counts_invalid,
            model_path=self.model_path,
        )
        stored = self.spec.stored_options(run.resolved_options)
        if not created and canonical_json(stored) != canonical_json(self.options):
            # A method default changed since the run started (a newer glso): resuming would continue
            # it with other settings than its first records were made with.
            now = self.options
            changed = ", ".join(
                f"{key} {stored.get(key, '(unset)')!r} -> {now.get(key, '(unset)')!r}"
                for key in sorted(set(stored) | set(now))
                if canonical_json(stored.get(key)) != canonical_json(now.get(key))
            )
            raise SearchError(
                f"run {run.label} was started with other {self.spec.name} settings than this glso's "
                f"defaults ({changed}) and cannot resume exactly; delete it (glso runs delete "
                f"{run.id} --yes) to start it again"
            )
        return run, store.records(run.id)

    def _evaluate(self, candidate: Candidate, step: int, n_counted: int, cache: dict[str, Record]) -> Record:
        described = describe_candidate(candidate, self.grammar)
        _, digest, build_error = described
        seed = mppi_seed(self.config.seed, step)
        threads = self.config.threads
        nthreads = default_threads() if threads is None else int(threads)
        info = dict(candidate.info)
        where = {"seed": seed, "threads": nthreads, "info": info, "spec": self.spec, "n_counted": n_counted}
        if digest in cache and candidate.replicate and build_error is None:
            info["replicate_of"] = cache[digest].step  # evaluated again, below: a replicate
        elif digest in cache:
            return step_record(step, candidate, described, **where, first=cache[digest])
        start = time.perf_counter()
        result = None
        if build_error is None:
            policy = self.spec.invalid_policy
            result = self.evaluator(candidate.graph, self.task, self.fidelity, seed, nthreads, policy)
            if not self.engine.is_default:  # where the rollouts ran (the default engine: C MuJoCo's CPU)
                info["engine"] = self.engine.label
                info["device"] = getattr(result, "device", "")
        seconds = time.perf_counter() - start
        return step_record(step, candidate, described, **where, outcome=result, seconds=seconds)

    def run(self, max_new: int | None = None) -> RunResult:
        """Run until the budget is used (or ``max_new`` new records were written). The run's lock in
        the store (``Store.run_lock``) is held throughout: another process running the same run is
        waited for (``on_wait`` is called, by default a note on stderr), and this one then resumes
        from where that one stopped. ``should_stop``, when set, is asked while waiting and once more
        when the lock is taken; a true answer raises ``RunStopped`` before anything is evaluated."""
        store = self._store()
        try:
            with store.run_lock(self.run_spec.key, on_wait=self.on_wait, should_stop=self.should_stop):
                if self.should_stop is not None and self.should_stop():
                    raise RunStopped(f"{self.label}: stopped before it began")
                return self._run(max_new)
        except LockWaitStopped:
            raise RunStopped(f"{self.label}: stopped while waiting for another process running it") from None

    @property
    def label(self) -> str:
        spec = self.run_spec
        model = f"[{spec.model.split('@')[0]}]" if spec.model else ""
        engine = "" if spec.engine == "mujoco" else f", engine {spec.engine}"
        return (
            f"{spec.method}{model}/{spec.task}/s{spec.seed} ({spec.fidelity}, budget {spec.budget}{engine})"
        )

    def _note_waiting(self) -> None:
        waiting = f"waiting for another process running {self.label}"
        print(f"note: {self._store().path}: {waiting}", file=sys.stderr)

    def _run(self, max_new: int | None) -> RunResult:
        run, records = self.open()
        # A run keeps the simulator version it started with (recorded in glso_version).
        with use_sim_version(sim_version_of(run.glso_version)):
            return self._run_records(run, records, max_new)

    def _run_records(self, run: RunInfo, records: list[Record], max_new: int | None) -> RunResult:
        searcher = self._fresh if self._fresh is not None else self.spec.build(self.context())
        self._fresh = None
        if self.uses_executor:
            return run_parallel(self, searcher, run, records, max_new)
        store = self._store()
        resumed_from = len(records)
        searcher.restore(records)
        cache: dict[str, Record] = {}
        for r in records:
            if not r.repeat:
                cache.setdefault(r.design_hash, r)
        n_counted = sum(r.counted for r in records)
        stall = 0
        for r in reversed(records):
            if r.counted:
                break
            stall += 1
        best = best_record(records)
        status = run.status
        written = 0
        while n_counted < run.budget and stall < self.max_stall:
            if max_new is not None and written >= max_new:
                break
            step = len(records)
            candidate = searcher.ask()
            record = self._evaluate(candidate, step, n_counted, cache)
            searcher.add_pending(candidate, record.design_hash)
            store.append(run, record)
            written += 1
            record.inputs = None  # kept in the store only
            records.append(record)
            if not record.repeat:
                cache.setdefault(record.design_hash, record)
            searcher.tell(record)
            if record.counted:
                n_counted += 1
                stall = 0
            else:
                stall += 1
            best = best_record(records)
            if self.on_record is not None:
                self.on_record(record, n_counted, best)
        if n_counted >= run.budget:
            status = "done"
        elif stall >= self.max_stall:
            status = "stalled"
            warnings.warn(
                f"run {run.id} stalled: {stall} consecutive records did not count "
                "(repeats or resampled invalid designs)",
                stacklevel=2,
            )
        if status != run.status:
            store.set_status(run.id, status)
        run = store.get_run(run.id)
        return RunResult(run, records, status, resumed_from, best)


__all__ = [
    "BUILD_ERROR_REWARD",
    "DEFAULT_MAX_STALL",
    "RunConfig",
    "RunResult",
    "RunStopped",
    "Runner",
    "default_evaluator",
    "describe_candidate",
    "mppi_seed",
]
