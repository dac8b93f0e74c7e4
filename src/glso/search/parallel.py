"""The runner's parallel loop: Q evaluations in flight on an executor (``glso optimize --parallel Q``).

The driver (this process) asks the searcher for a candidate whenever fewer than Q are out, sends it
to the executor (``glso.exec``: local processes or Ray) and, as each evaluation returns, writes its
record and tells the searcher. It is the only writer of the results store.

* **Asynchronous** (the default): records are written in the order evaluations complete (their step
  is that order); ``info["ask"]`` is the index of the ask that proposed each, ``info["told"]`` the
  records told before it was asked. The next candidate is asked for as soon as one returns, with the
  others still pending (each method says what it does with them, docs/search.md). A run's result
  depends on the completion order, which the records keep.
* **Synchronous** (``--synchronous``): batches of Q asks (fewer to finish the budget); the next batch
  is asked for only after the whole batch has returned, and its records are written in ask order, so
  the run is a function of its seed and ``--threads`` whatever the number of workers or the backend.

Accounting is the sequential runner's (``glso.search.runner``): a design the run has evaluated is a
repeat, answered from the cache; one that is pending waits for that evaluation and is then recorded as
its repeat (never simulated twice); at most ``budget - counted`` evaluations are out at once, so a run
ends with exactly its budget of counted records. The MPPI seed of ask k is ``mppi_seed(seed, k)``.

Faults: every candidate asked for is kept in the store's ``pending`` table until its record is
written (in the same transaction). A killed driver's rerun re-issues those candidates (the searcher is
restored with them pending) before it asks for new ones; an evaluation whose worker died is run again
by the executor.
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from glso.control.mppi import default_threads
from glso.design.design_file import loads_design
from glso.exec import EvalRequest, ExecutorConfig, make_executor
from glso.records.record import best_record
from glso.sim.version import sim_version

from .base import Candidate, Pending, Record, Searcher, ask_index
from .step import RunResult, default_evaluator, describe_candidate, mppi_seed, step_record

if TYPE_CHECKING:
    from collections.abc import Callable

    from glso.control.task import Task
    from glso.exec import Executor, Submission
    from glso.grammar.grammar import Grammar
    from glso.records.store import Store

    from .registry import MethodSpec


class RunHost(Protocol):
    """What the parallel loop uses of the run it serves (``glso.search.runner.Runner``, which calls
    ``run_parallel``; named by shape here so that this module does not import the runner)."""

    config: Any  # the run's RunConfig: parallel, synchronous, threads, seed, backend, address
    spec: MethodSpec
    task: Task
    fidelity: str
    grammar: Grammar
    store: Store | None
    evaluator: Callable[..., Any]
    executor: Any
    on_record: Callable[..., None] | None
    max_stall: int
    wall_seconds: float | None


@dataclass
class _Out:
    """A candidate asked for and not recorded yet."""

    ask: int
    candidate: Candidate
    design_json: str
    digest: str
    build_error: str | None
    info: dict[str, Any]
    seed: int
    submission: Submission | None = None  # None: recorded without an evaluation (repeat, build error)

    def payload(self) -> dict[str, Any]:
        """What the store keeps while it is out (enough to re-issue it)."""
        latent = self.candidate.latent
        return {
            "latent": None if latent is None else [float(v) for v in np.asarray(latent, dtype=float)],
            "design": self.design_json,
            "rules": None if self.candidate.rules is None else list(self.candidate.rules),
            "info": self.info,
            "replicate": bool(self.candidate.replicate),
            "failed": self.candidate.graph is None,
        }


def candidate_of(payload: dict[str, Any], grammar: Any) -> Candidate:
    """A stored pending candidate, rebuilt (its graph from the stored design)."""

    info = {k: v for k, v in payload["info"].items() if k not in ("ask", "told")}
    latent = None if payload["latent"] is None else np.asarray(payload["latent"], dtype=float)
    graph = None
    if not payload.get("failed"):
        graph = loads_design(payload["design"], "<pending candidate>").graph
    rules = None if payload.get("rules") is None else tuple(payload["rules"])
    return Candidate(graph, latent=latent, rules=rules, info=info, replicate=bool(payload["replicate"]))


class ParallelLoop:
    """One call of ``Runner.run`` with ``parallel`` > 1 or an executor (module docstring)."""

    def __init__(self, runner: RunHost, run: Any, records: list[Record], executor: Executor) -> None:

        self.runner = runner
        self.run = run
        self.records = records
        self.executor = executor
        self.q = max(1, int(runner.config.parallel))
        self.synchronous = bool(runner.config.synchronous)
        self.tag = self.q > 1  # info["ask"]/["told"] only where records can differ from sequential ones
        self.mppi_seed = mppi_seed
        self.cache: dict[str, Record] = {}
        for r in records:
            if not r.repeat:
                self.cache.setdefault(r.design_hash, r)
        self.n_counted = sum(r.counted for r in records)
        self.stall = 0
        for r in reversed(records):
            if r.counted:
                break
            self.stall += 1
        self.out: dict[int, _Out] = {}
        self.written = 0

        threads = runner.config.threads
        self.nthreads = default_threads() if threads is None else int(threads)

    # -- asking ----------------------------------------------------------------------------------

    def _describe(self, searcher: Searcher, candidate: Candidate, ask: int, told: int) -> _Out:

        design_json, digest, build_error = describe_candidate(candidate, self.runner.grammar)
        info = dict(candidate.info)
        if self.tag:
            info["ask"], info["told"] = ask, told
        return _Out(
            ask, candidate, design_json, digest, build_error, info, self.mppi_seed(self.run_seed, ask)
        )

    @property
    def run_seed(self) -> int:
        return int(self.runner.config.seed)

    def _evaluates(self, item: _Out) -> bool:
        """Whether ``item`` is simulated (else it is recorded from the cache, or as a build error)."""
        if item.build_error is not None:
            return False
        return item.digest not in self.cache or item.candidate.replicate

    def _waits_for(self, item: _Out) -> _Out | None:
        """The pending evaluation of the same design, when ``item`` must wait to be its repeat."""
        if not self._evaluates(item) or item.candidate.replicate:
            return None
        for other in self.out.values():
            if other is not item and other.submission is not None and other.digest == item.digest:
                return other
        return None

    def _launch(self, item: _Out) -> None:
        """Send ``item`` out (or not: a repeat of a pending design waits for that one)."""

        self.out[item.ask] = item
        if not self._evaluates(item) or self._waits_for(item) is not None:
            return
        evaluator = self.runner.evaluator

        request = EvalRequest(
            key=item.ask,
            graph=item.candidate.graph,
            task=self.runner.task,
            fidelity=self.runner.fidelity,
            seed=item.seed,
            threads=self.nthreads,
            invalid_policy=self.runner.spec.invalid_policy,
            sim_version=sim_version(),
            evaluator=None if evaluator is default_evaluator else evaluator,
        )
        item.submission = self.executor.submit(request)

    def _ask(self, searcher: Searcher) -> _Out:
        ask, told = searcher.n_asked, searcher.n_told
        candidate = searcher.ask()
        item = self._describe(searcher, candidate, ask, told)
        searcher.add_pending(candidate, item.digest)
        self.runner.store.add_pending(self.run.id, ask, item.payload())
        self._launch(item)
        return item

    def _countable_out(self) -> int:
        """Evaluations out that may count (repeats waiting for a pending one never do)."""
        return sum(
            1
            for item in self.out.values()
            if (item.submission is not None)
            or (item.build_error is not None and self.runner.spec.counts_invalid)
        )

    def _waiting(self) -> int:
        """Repeats out that wait for the pending evaluation of their design (no evaluation of their own)."""
        return sum(1 for item in self.out.values() if item.submission is None)

    def _may_ask(self, max_new: int | None) -> bool:
        """Whether to ask for another candidate now. A synchronous batch is Q asks; an asynchronous
        run keeps Q *evaluations* in flight: a repeat waiting for a pending evaluation of its design
        takes no slot (it would leave a worker idle for a whole evaluation), and at most Q of them,
        and no more than would stall the run, are out at once."""
        waiting = 0 if self.synchronous else self._waiting()
        if self.stall + waiting >= self.runner.max_stall:
            return False
        if max_new is not None and self.written + len(self.out) >= max_new:
            return False
        if self.n_counted + self._countable_out() >= self.run.budget:
            return False
        if self.synchronous:
            return len(self.out) < self.q
        return len(self.out) - waiting < self.q and waiting < self.q

    # -- recording -------------------------------------------------------------------------------

    def _record(self, item: _Out, outcome: Any) -> Record:
        """``item``'s record: from its evaluation's ``outcome``, a build error, or the cache."""
        info = dict(item.info)
        record = functools.partial(
            step_record,
            len(self.records),
            item.candidate,
            (item.design_json, item.digest, item.build_error),
            seed=item.seed,
            threads=self.nthreads,
            info=info,
            spec=self.runner.spec,
            n_counted=self.n_counted,
        )
        if outcome is None and item.build_error is None:  # a repeat, answered from the cache
            return record(first=self.cache[item.digest])
        if item.digest in self.cache and item.candidate.replicate and item.build_error is None:
            info["replicate_of"] = self.cache[item.digest].step
        if outcome is None:  # a build error
            return record()
        return record(outcome=outcome, seconds=outcome.seconds)

    def _write(self, searcher: Searcher, item: _Out, outcome: Any) -> None:
        record = self._record(item, outcome)
        self.runner.store.append(self.run, record, pending_ask=item.ask)
        del self.out[item.ask]
        self.written += 1
        record.inputs = None  # kept in the store only
        self.records.append(record)
        if not record.repeat:
            self.cache.setdefault(record.design_hash, record)
        searcher.tell(record)
        if record.counted:
            self.n_counted += 1
            self.stall = 0
        else:
            self.stall += 1
        if self.runner.on_record is not None:
            self.runner.on_record(record, self.n_counted, best_record(self.records))

    def _write_ready(self, searcher: Searcher) -> None:
        """Write every item that needs no evaluation (build errors, repeats of evaluated designs)."""
        for item in sorted(self.out.values(), key=lambda o: o.ask):
            if item.submission is None and (item.build_error is not None or item.digest in self.cache):
                if self._evaluates(item):  # a replicate of an evaluated design: launch it
                    continue
                self._write(searcher, item, None)

    def _finished(self, item: _Out, searcher: Searcher) -> None:
        """``item``'s evaluation came back: its record, then those of the repeats that waited for it."""
        outcome = self.executor.outcome(item.submission)
        self._write(searcher, item, outcome)
        waiting = [o for o in self.out.values() if o.submission is None and o.digest == item.digest]
        for other in sorted(waiting, key=lambda o: o.ask):
            self._write(searcher, other, None)

    # -- the loops -------------------------------------------------------------------------------

    def restore(self, searcher: Searcher) -> None:
        """Rebuild ``searcher`` from the records and re-issue the candidates that were out."""

        stored = self.runner.store.pending(self.run.id)
        recorded = {ask_index(r) for r in self.records} if self.tag else set(range(len(self.records)))
        stale = [ask for ask in stored if ask in recorded]
        self.runner.store.drop_pending(self.run.id, stale)
        items = []
        for ask, payload in sorted(stored.items()):
            if ask in recorded:
                continue
            candidate = candidate_of(payload, self.runner.grammar)
            item = self._describe(
                searcher, candidate, ask, int(payload["info"].get("told", len(self.records)))
            )
            items.append(item)
        pending = [Pending(i.ask, i.candidate, i.digest, told=int(i.info.get("told", 0))) for i in items]
        if pending:
            searcher.restore(self.records, pending)
        else:
            searcher.restore(self.records)
        for item in items:
            self._launch(item)
        self.reissued = len(items)

    def loop(self, searcher: Searcher, max_new: int | None) -> None:
        if self.synchronous:
            self._loop_synchronous(searcher, max_new)
        else:
            self._loop_asynchronous(searcher, max_new)

    def _loop_asynchronous(self, searcher: Searcher, max_new: int | None) -> None:
        self._write_ready(searcher)
        while True:
            while self._may_ask(max_new):
                self._ask(searcher)
                self._write_ready(searcher)
            live = [o.submission for o in self.out.values() if o.submission is not None]
            if not live:
                break
            done = self.executor.wait(live)
            keys = {s.key for s in done}
            for item in sorted((o for o in self.out.values() if o.ask in keys), key=lambda o: o.ask):
                self._finished(item, searcher)
            self._write_ready(searcher)

    def _loop_synchronous(self, searcher: Searcher, max_new: int | None) -> None:
        # a batch re-issued after a kill: complete it if none of its records was written yet
        complete = bool(self.out) and min(o.info.get("told", 0) for o in self.out.values()) < searcher.n_told
        while True:
            start_counted = self.n_counted
            if not complete:
                while self._may_ask(max_new) and start_counted + self._countable_out() < self.run.budget:
                    self._ask(searcher)
            complete = False
            if not self.out:
                break
            remaining = [o.submission for o in self.out.values() if o.submission is not None]
            while remaining:  # the whole batch, whatever order it comes back in
                keys = {s.key for s in self.executor.wait(remaining)}
                remaining = [s for s in remaining if s.key not in keys]
            outcomes = {o.ask: self.executor.outcome(o.submission) for o in self.out.values() if o.submission}
            for item in sorted(self.out.values(), key=lambda o: o.ask):  # written in ask order
                self._write(searcher, item, outcomes.get(item.ask))


def run_parallel(
    runner: RunHost, searcher: Searcher, run: Any, records: list[Record], max_new: int | None
) -> Any:
    """``Runner._run_records`` for a parallel run (module docstring) with the run's ``searcher``, not
    yet restored: the ``RunResult``."""

    resumed_from = len(records)
    executor = runner.executor
    owned = executor is None
    loop_start = time.perf_counter()
    if executor is None:
        config = runner.config
        executor = make_executor(
            ExecutorConfig(
                backend=config.backend,
                workers=max(1, int(config.parallel)),
                threads=1 if config.threads is None else int(config.threads),
                address=config.address,
            )
        )
    try:
        loop = ParallelLoop(runner, run, records, executor)
        loop.restore(searcher)
        loop.loop(searcher, max_new)
    finally:
        if owned:
            executor.shutdown()
    runner.wall_seconds = time.perf_counter() - loop_start
    status = run.status
    if loop.n_counted >= run.budget:
        status = "done"
    elif loop.stall >= runner.max_stall:
        status = "stalled"
        warnings.warn(
            f"run {run.id} stalled: {loop.stall} consecutive records did not count "
            "(repeats or resampled invalid designs)",
            stacklevel=2,
        )
    if status != run.status:
        runner.store.set_status(run.id, status)
    run = runner.store.get_run(run.id)
    return RunResult(run, records, status, resumed_from, best_record(records))


__all__ = ["ParallelLoop", "candidate_of", "run_parallel"]
