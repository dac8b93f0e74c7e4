"""Merging results databases: the runs of a study split across machines, joined into one.

``glso study --shard K/N`` runs every N-th run of a grid, so N machines (or N array jobs of a cluster)
can each run a share into a database of their own; ``glso runs merge`` then copies their runs into one
database, where ``glso report`` sees the whole grid.

A run is identified by its key (method, task, seed, fidelity, model, budget, changed options), as in
the store. For each run of a source database:

* the destination has no run with that key: the run and all its records are copied (``new``);
* the destination has it with fewer records and the same records up to there: the missing records
  are appended and the longer run's status is taken (``extended``);
* the destination has it with at least as many records, the same up to the source's last: nothing to
  do (``up to date``);
* the two disagree (a record differs at some step, or the run was started under other settings):
  the merge stops with an error naming the run and the step, before anything is written.

Records are compared on what the search saw (design, reward, validity, counting, repeats, latent
point), not on timings. The sources are opened read-only. All of them are checked, against the
destination and against each other, before anything is written; every run is copied in one
transaction, and merging again changes nothing, so an interrupted merge is simply rerun. Do not merge
into runs that a study is still running.
"""

from __future__ import annotations

import contextlib
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .store import RunInfo, Store, StoreError, canonical_json, open_readonly

#: Columns of a record that must agree for two databases to hold the same run.
_COMPARED = (
    "step",
    "eval_index",
    "design_hash",
    "reward",
    "valid",
    "repeat",
    "repeat_of",
    "counted",
    "latent",
)


@dataclass
class MergeAction:
    """What merging one source run does: ``new``, ``extended`` or ``up to date``."""

    source: Path
    key: str
    label: str  # the run's label in the source database
    action: str
    records: int  # records copied
    status: str  # the run's status in the destination afterwards


def _columns(store: Store, table: str) -> list[str]:
    return [row[1] for row in store.conn.execute(f"PRAGMA table_info({table})")]


def _compared(store: Store, run_id: int) -> list[tuple[Any, ...]]:
    cols = ", ".join(_COMPARED)
    return [
        tuple(row)
        for row in store.conn.execute(
            f"SELECT {cols} FROM evaluations WHERE run_id = ? ORDER BY step", (run_id,)
        )
    ]


def _settings(store: Store, run: RunInfo) -> tuple[Any, ...]:
    """What the run was started under; options it predates count at their compatible values."""
    from glso.search.base import SearchError, get_method

    try:
        options = get_method(run.method).stored_options(run.resolved_options)
    except SearchError:  # a method of a plugin that is not installed here: compare as stored
        options = run.resolved_options
    return canonical_json(options), run.invalid_policy, run.counts_invalid


def _first_difference(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> int | None:
    for step, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return step
    return None


def plan_merge(dest: Store, source: Store) -> list[tuple[RunInfo, RunInfo | None, MergeAction]]:
    """What merging ``source`` into ``dest`` does, run by run (after ``check_sources`` passed)."""
    plan = []
    for run in source.list_runs():
        target = dest.conn.execute("SELECT id FROM runs WHERE key = ?", (run.key,)).fetchone()
        if target is None:
            plan.append(
                (run, None, MergeAction(source.path, run.key, run.label, "new", run.n_records, run.status))
            )
            continue
        mine = dest.get_run(int(target[0]))
        if run.n_records > mine.n_records:
            extra = run.n_records - mine.n_records
            action = MergeAction(source.path, run.key, run.label, "extended", extra, run.status)
        else:
            status = mine.status
            if run.n_records == mine.n_records and mine.status == "running":
                status = run.status  # a finished status is worth keeping
            action = MergeAction(source.path, run.key, run.label, "up to date", 0, status)
        plan.append((run, mine, action))
    return plan


def _copy_run(dest: Store, source: Store, run: RunInfo, mine: RunInfo | None, action: MergeAction) -> None:
    run_cols = [c for c in _columns(source, "runs") if c != "id"]
    eval_cols = _columns(source, "evaluations")
    if run_cols != [c for c in _columns(dest, "runs") if c != "id"] or eval_cols != _columns(
        dest, "evaluations"
    ):
        raise StoreError(f"{source.path} and {dest.path} have different table layouts")
    with dest.transaction() as conn:
        if mine is None:
            row = source.conn.execute(
                f"SELECT {', '.join(run_cols)} FROM runs WHERE id = ?", (run.id,)
            ).fetchone()
            marks = ", ".join("?" for _ in run_cols)
            cursor = conn.execute(f"INSERT INTO runs ({', '.join(run_cols)}) VALUES ({marks})", tuple(row))
            run_id, start = int(cursor.lastrowid), 0
        else:
            run_id, start = mine.id, mine.n_records
            if (
                conn.execute("SELECT COUNT(*) FROM evaluations WHERE run_id = ?", (run_id,)).fetchone()[0]
                != start
            ):
                raise StoreError(
                    f"{dest.path}: {mine.label} changed during the merge; is a study running it?"
                )
        rows = source.conn.execute(
            f"SELECT {', '.join(eval_cols)} FROM evaluations WHERE run_id = ? AND step >= ? ORDER BY step",
            (run.id, start),
        ).fetchall()
        at = eval_cols.index("run_id")
        marks = ", ".join("?" for _ in eval_cols)
        conn.executemany(
            f"INSERT INTO evaluations ({', '.join(eval_cols)}) VALUES ({marks})",
            [(*row[:at], run_id, *row[at + 1 :]) for row in rows],
        )
        conn.execute(
            "UPDATE runs SET status = ?, updated_at = MAX(updated_at, ?) WHERE id = ?",
            (action.status, run.updated_at, run_id),
        )


def check_sources(dest: Store, sources: list[Store]) -> None:
    """Raise ``StoreError`` on the first conflict among ``dest`` and the sources, before any write:
    a run of a source checked against the longest copy of it seen so far (in ``dest`` or in an
    earlier source)."""
    seen: dict[str, tuple[tuple[Any, ...], list[tuple[Any, ...]], str]] = {}
    for source in sources:
        if dest.path.resolve() == source.path.resolve():
            raise StoreError(f"{source.path}: cannot merge a database into itself")
        for run in source.list_runs():
            if run.key not in seen:
                target = dest.conn.execute("SELECT id FROM runs WHERE key = ?", (run.key,)).fetchone()
                if target is not None:
                    mine = dest.get_run(int(target[0]))
                    seen[run.key] = (
                        _settings(dest, mine),
                        _compared(dest, mine.id),
                        f"{dest.path}: {mine.label}",
                    )
            theirs = (_settings(source, run), _compared(source, run.id), f"{source.path}: {run.label}")
            if run.key in seen:
                settings, rows, where = seen[run.key]
                if settings != theirs[0]:
                    raise StoreError(f"{theirs[2]} and {where} have the same identity but other settings")
                step = _first_difference(theirs[1], rows)
                if step is not None:
                    raise StoreError(
                        f"{theirs[2]} and {where} disagree at step {step}; they are not the same run"
                    )
                if len(theirs[1]) <= len(rows):
                    continue
            seen[run.key] = theirs


def merge_databases(dest: Store, sources: list[Path]) -> list[MergeAction]:
    """Merge every run of each source database into ``dest`` (module docstring); the actions taken.

    A source may be gzip-compressed (``.gz``, e.g. a file of ``glso runs archive``). The sources are
    opened read-only and all checked (``check_sources``) before anything is written;
    then each is planned against ``dest`` as the earlier ones left it and copied run by run, one
    transaction per run."""
    with contextlib.ExitStack() as stack:
        opened = [stack.enter_context(open_readonly(path)) for path in sources]
        return _merge_opened(dest, opened)


def _merge_opened(dest: Store, opened: list[Store]) -> list[MergeAction]:
    try:
        check_sources(dest, opened)
        actions: list[MergeAction] = []
        for source in opened:
            for run, mine, action in plan_merge(dest, source):
                if action.action != "up to date" or (mine is not None and action.status != mine.status):
                    _copy_run(dest, source, run, mine, action)
                actions.append(action)
        return actions
    except sqlite3.Error as exc:  # e.g. the destination locked by a running study
        raise StoreError(f"{dest.path}: merge failed ({exc}); is a study writing to it?") from None


__all__ = ["MergeAction", "check_sources", "merge_databases", "plan_merge"]
