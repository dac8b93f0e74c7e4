"""Merging results databases: the runs of a study split across machines, joined into one.

``glso study --shard K/N`` runs every N-th run of a grid, so N machines (or N array jobs of a cluster)
can each run a share into a database of their own; ``glso runs merge`` then copies their runs into one
database, where ``glso report`` sees the whole grid.

A run is identified by its key (method, task, seed, fidelity, model, budget, changed options), as in
the store. For each run of a source database:

* the destination has no run with that key: the run and all its records are copied (``new``), under
  its own id where the destination has no run with that id, else the lowest free one (``free_run_id``);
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

from glso.records.store import RunInfo, Store, StoreError, open_readonly

from .runcopy import compared_records, copy_run, first_difference, run_settings


@dataclass
class MergeAction:
    """What merging one source run does: ``new``, ``extended`` or ``up to date``."""

    source: Path
    key: str
    label: str  # the run's label in the source database
    action: str
    records: int  # records copied
    status: str  # the run's status in the destination afterwards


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
                        run_settings(dest, mine),
                        compared_records(dest, mine.id),
                        f"{dest.path}: {mine.label}",
                    )
            where_theirs = f"{source.path}: {run.label}"
            theirs = (run_settings(source, run), compared_records(source, run.id), where_theirs)
            if run.key in seen:
                settings, rows, where = seen[run.key]
                if settings != theirs[0]:
                    raise StoreError(f"{theirs[2]} and {where} have the same identity but other settings")
                step = first_difference(theirs[1], rows)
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
                    copy_run(dest, source, run, mine, action.status)
                actions.append(action)
        return actions
    except sqlite3.Error as exc:  # e.g. the destination locked by a running study
        raise StoreError(f"{dest.path}: merge failed ({exc}); is a study writing to it?") from None


__all__ = ["MergeAction", "check_sources", "merge_databases", "plan_merge"]
