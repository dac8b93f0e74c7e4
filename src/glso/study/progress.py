"""How far a study has come: each job's run in the database and an estimate of the time it has left,
from the time runs of the same kind took per evaluation there (``glso study --status``)."""

from __future__ import annotations

import calendar
import itertools
import json
import time
from pathlib import Path
from typing import Any

from glso.grammar.loader import load_grammar
from glso.records.store import RunInfo, Store
from glso.search.runner import RunConfig, Runner

from .plan import Job

#: A gap between a run's records longer than the evaluation plus this is the study stopped.
PAUSE_S = 900.0


def _working_seconds(store: Store, run_id: int, since_counted: int = 0) -> float:
    """The time a run has been working: between consecutive records (one-second stamps) the gap, unless
    it is longer than the later record's evaluation plus ``PAUSE_S`` (the study stopped in between),
    then only that evaluation; plus the first record's evaluation. Never less than the evaluator's
    own time (whole-second stamps can make quick runs look instant). With ``since_counted`` N > 0,
    only the time since the run's N-th counted evaluation was recorded."""
    rows, counted = [], 0
    for stamp, seconds, is_counted in store.conn.execute(
        "SELECT created_at, seconds, counted FROM evaluations WHERE run_id = ? ORDER BY step", (run_id,)
    ):
        counted += int(is_counted)
        if counted >= since_counted:  # from the N-th counted record on: it only marks the start
            rows.append((calendar.timegm(time.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ")), float(seconds)))
    if since_counted > 0 and rows:
        rows[0] = (rows[0][0], 0.0)
    if not rows:
        return 0.0
    work = rows[0][1]
    for (a, _), (b, seconds) in itertools.pairwise(rows):
        gap = b - a
        work += gap if gap <= seconds + PAUSE_S else seconds
    return max(work, sum(seconds for _, seconds in rows))


#: A running run's estimate uses its own pace over its latest this many counted evaluations, once it
#: has twice as many (a glso run slows down as its GP grows and its records repeat designs).
RECENT_EVALUATIONS = 20


def recent_seconds_per_evaluation(store: Store, run: RunInfo, last: int = RECENT_EVALUATIONS) -> float | None:
    """Working seconds per counted evaluation over ``run``'s latest ``last`` counted evaluations (and
    the uncounted records among them); None while it has fewer than ``2 * last``."""
    if last < 1:
        raise ValueError(f"last must be at least 1, got {last}")
    if run.n_counted < 2 * last:
        return None
    work = _working_seconds(store, run.id, since_counted=run.n_counted - last)
    return work / last if work > 0 else None


def _cost_key(method: str, model: str, options: dict[str, Any], task: str, fidelity: str) -> tuple:
    return (method, model.split("@")[0], json.dumps(options, sort_keys=True), task, fidelity)


def seconds_per_evaluation(store: Store) -> dict[tuple, float]:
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
                    job.method, job.task, job.budget, job.seed, job.fidelity, job.model, job.options,
                    engine=job.engine,
                )  # fmt: skip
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
            recent = (
                None
                if run is None or finished
                else recent_seconds_per_evaluation(store, run, RECENT_EVALUATIONS)
            )
            if recent is not None:  # a run under way: its own latest pace
                rate, guessed = recent, False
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


__all__ = [
    "PAUSE_S",
    "RECENT_EVALUATIONS",
    "job_progress",
    "recent_seconds_per_evaluation",
    "seconds_per_evaluation",
]
