"""One run between two results databases: is it the same run, and copy it (or its missing records).

``glso runs merge`` (``glso.study.merge``) and ``glso runs archive`` (``glso.study.archive``) both
decide whether two databases hold the same run, and both copy a run's rows from one into the other;
this module is what they share. Two copies of a run are the same run when they were started under the
same settings (``run_settings``) and their records agree, step by step, on what the search saw
(``compared_records``: design, reward, validity, counting, repeats, latent point; not timings).
"""

from __future__ import annotations

from typing import Any

from glso.errors import SearchError
from glso.records.store import RunInfo, Store, StoreError, canonical_json
from glso.search.registry import get_method

#: Columns of a record that must agree for two databases to hold the same run.
COMPARED_COLUMNS = (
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


def _columns(store: Store, table: str) -> list[str]:
    return [row[1] for row in store.conn.execute(f"PRAGMA table_info({table})")]


def compared_records(store: Store, run_id: int) -> list[tuple[Any, ...]]:
    """The ``COMPARED_COLUMNS`` of every record of a run, in step order."""
    cols = ", ".join(COMPARED_COLUMNS)
    return [
        tuple(row)
        for row in store.conn.execute(
            f"SELECT {cols} FROM evaluations WHERE run_id = ? ORDER BY step", (run_id,)
        )
    ]


def run_settings(store: Store, run: RunInfo) -> tuple[Any, ...]:
    """What the run was started under; options it predates count at their compatible values."""
    try:
        options = get_method(run.method).stored_options(run.resolved_options)
    except SearchError:  # a method of a plugin that is not installed here: compare as stored
        options = run.resolved_options
    return canonical_json(options), run.invalid_policy, run.counts_invalid


def first_difference(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> int | None:
    """The first step at which two record lists differ, over the shorter one's length; None if none."""
    for step, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return step
    return None


def free_run_id(conn: Any, wanted: int) -> int:
    """The id a run copied into a database gets: ``wanted`` (its id where it comes from) when no run
    there has it, else the lowest id no run there has. So a run keeps its id through an archive file
    and back (``glso runs archive``, then ``glso runs merge`` into a new database), and a study restored
    from its archives numbers its runs as the database they came from did: the ids a report, a note or
    ``--rescore-runs`` names stay valid. Runs merged from shards whose ids collide are numbered after."""
    taken = {int(r[0]) for r in conn.execute("SELECT id FROM runs")}
    if wanted not in taken:
        return int(wanted)
    return next(i for i in range(1, len(taken) + 2) if i not in taken)


def copy_run(dest: Store, source: Store, run: RunInfo, into: RunInfo | None, status: str) -> None:
    """Copy ``run`` of ``source`` into ``dest`` in one transaction: the whole run when ``into`` is
    None (under its own id where ``dest`` has no run with it: ``free_run_id``), else the records
    ``into`` (``dest``'s copy of it, a prefix) lacks; ``dest``'s copy then has ``status``. Raises
    ``StoreError`` when the table layouts differ or ``into`` changed meanwhile."""
    run_cols = [c for c in _columns(source, "runs") if c != "id"]
    eval_cols = _columns(source, "evaluations")
    if run_cols != [c for c in _columns(dest, "runs") if c != "id"] or eval_cols != _columns(
        dest, "evaluations"
    ):
        raise StoreError(f"{source.path} and {dest.path} have different table layouts")
    with dest.transaction() as conn:
        if into is None:
            row = source.conn.execute(
                f"SELECT {', '.join(run_cols)} FROM runs WHERE id = ?", (run.id,)
            ).fetchone()
            run_id, start = free_run_id(conn, run.id), 0
            cols = ["id", *run_cols]
            marks = ", ".join("?" for _ in cols)
            conn.execute(f"INSERT INTO runs ({', '.join(cols)}) VALUES ({marks})", (run_id, *row))
        else:
            run_id, start = into.id, into.n_records
            if (
                conn.execute("SELECT COUNT(*) FROM evaluations WHERE run_id = ?", (run_id,)).fetchone()[0]
                != start
            ):
                raise StoreError(f"{dest.path}: {into.label} changed during the copy; is a study running it?")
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
            (status, run.updated_at, run_id),
        )


__all__ = [
    "COMPARED_COLUMNS",
    "compared_records",
    "copy_run",
    "first_difference",
    "free_run_id",
    "run_settings",
]
