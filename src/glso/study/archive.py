"""Archiving a results database as one compressed file per run, to keep a study beside its code.

A study that outlives the machine it runs on (a session whose disk is not kept, a cluster's scratch
space) must leave its records somewhere that is. ``glso runs archive --db DB -o DIR`` writes every run
of ``DB`` into ``DIR`` as a file of its own: a results database holding that run alone,
gzip-compressed (``<method>-<task>-s<seed>-<fidelity>-<id>.sqlite.gz``, where ``<id>`` is a digest of
the run's key, so a run keeps its file name in every database). ``glso runs merge DIR/*.sqlite.gz
--db DB`` restores them, and a study resumes the runs that were not finished.

Archiving again rewrites only the runs that moved: a file that already holds a run's records and
status is left untouched, so a finished run's file never changes and a version-control history holds
each finished run once. A file holding records the database lacks, or other records, is an error
(merge it first, or it is another study); nothing is written then. Files are written atomically.

Archives are compact by default: a record's MPPI inputs (the bulk of a database: a ``dof x 128`` array
of floats per simulated record) are kept only for the run's best simulated record, whose gait the
best-design files film; every other record's inputs are left out, since evaluating its design again
with the record's MPPI seed and thread count regenerates them exactly (``glso runs verify``).
``keep_inputs=True`` (``glso runs archive --with-inputs``) keeps them all. Which records hold inputs
is not part of what makes two copies of a run the same run (``glso.study.runcopy``), so compact and
full archives of a run restore and merge alike.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import secrets
import shutil
import sqlite3
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from glso.records.store import RunInfo, Store, StoreError, open_readonly

from .runcopy import compared_records, copy_run, first_difference, run_settings

#: Suffix of an archived run's file.
SUFFIX = ".sqlite.gz"
#: Prefix of a file being written (left behind only by a killed process; never restored).
TEMP_PREFIX = ".archive-"


@dataclass
class ArchiveAction:
    """What archiving one run did: ``written`` (a new or a longer file) or ``up to date``."""

    path: Path
    label: str
    action: str
    records: int
    status: str


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._" else "_" for c in text)


def archive_name(run: RunInfo) -> str:
    """The run's file name: readable, and the same in every database that holds the run."""
    digest = hashlib.sha256(run.key.encode()).hexdigest()[:10]
    method = _slug(run.method)
    if run.model:
        method += "_" + _slug(run.model.split("@")[0].removesuffix(".pt")).replace(".", "_")
    return f"{method}-{_slug(run.task)}-s{run.seed}-{_slug(run.fidelity)}-{digest}{SUFFIX}"


def _archived_state(path: Path, run: RunInfo, db: Store) -> tuple[int, str] | None:
    """(records, status) of ``run`` in its archive file, or None when there is none; raises when the
    file does not hold a prefix of the database's copy of the run under the same settings."""
    if not path.exists():
        return None
    with open_readonly(path) as archived:
        try:
            runs = archived.list_runs()
            if len(runs) != 1 or runs[0].key != run.key:
                raise StoreError(f"{path}: holds other runs than {run.label}; not an archive of it")
            theirs = compared_records(archived, runs[0].id)
            settings = run_settings(archived, runs[0])
        except sqlite3.Error as exc:
            raise StoreError(f"{path}: not a usable results database ({exc})") from None
    mine = compared_records(db, run.id)
    if settings != run_settings(db, run):
        raise StoreError(f"{path}: holds {run.label} started under other settings than {db.path}'s")
    if len(theirs) > len(mine):
        raise StoreError(
            f"{path}: holds {len(theirs)} records of {run.label}, the database {len(mine)}; "
            f"merge the archive into the database first (glso runs merge)"
        )
    step = first_difference(theirs, mine)
    if step is not None:
        raise StoreError(
            f"{path}: disagrees with {db.path}: {run.label} at step {step} "
            f"(if that run was deleted and run again, delete the file)"
        )
    return len(theirs), runs[0].status


def drop_inputs_but_best(store: Store) -> None:
    """Clear the stored MPPI inputs of every record of ``store`` but each run's best simulated one
    (the valid record with inputs and the highest reward; the earliest of equals)."""
    with store.transaction() as conn:
        conn.execute(
            "UPDATE evaluations SET inputs = NULL WHERE inputs IS NOT NULL AND rowid NOT IN ("
            " SELECT (SELECT e.rowid FROM evaluations e WHERE e.run_id = r.id AND e.inputs IS NOT NULL"
            "  AND e.valid = 1 AND e.reward IS NOT NULL ORDER BY e.reward DESC, e.step LIMIT 1)"
            " FROM runs r)"
        )


def _write(db: Store, run: RunInfo, path: Path, keep_inputs: bool = False) -> None:
    """Write ``run`` (as ``db``'s current read transaction sees it) into ``path``, atomically and
    durably: a temporary file beside it, flushed to disk, renamed over it."""
    with tempfile.TemporaryDirectory(prefix="glso-archive-") as tmp:
        plain = Path(tmp) / "run.sqlite"
        with Store(plain) as single:
            copy_run(single, db, run, None, run.status)
            if not keep_inputs:
                drop_inputs_but_best(single)
            single.conn.execute("PRAGMA journal_mode=DELETE")
            single.conn.execute("VACUUM")
        partial = path.parent / f"{TEMP_PREFIX}{secrets.token_hex(6)}"
        # created as an ordinary file (0666 less the umask), not with mkstemp's 0600
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            with os.fdopen(fd, "wb") as raw:
                with gzip.GzipFile("", "wb", 9, raw, mtime=0) as out, open(plain, "rb") as src:
                    shutil.copyfileobj(src, out)
                raw.flush()
                os.fsync(raw.fileno())
            os.replace(partial, path)
        except BaseException:
            partial.unlink(missing_ok=True)
            raise
    try:
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:  # a platform without directory descriptors
        return
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def orphans(directory: Path, runs: list[RunInfo]) -> list[Path]:
    """Archive files in ``directory`` that none of ``runs`` is archived as (a run deleted from the
    database, or one of another study): a restore would bring them back."""
    names = {archive_name(r) for r in runs}
    return sorted(p for p in directory.glob(f"*{SUFFIX}") if p.name not in names)


def archive_runs(
    db: Store, directory: Path, *, finished_only: bool = False, keep_inputs: bool = False
) -> list[ArchiveAction]:
    """Archive every run of ``db`` (with ``finished_only``, the runs no longer running) into
    ``directory`` (module docstring; ``keep_inputs``: every record's MPPI inputs, not only the best
    record's); the actions taken, in run order. The pass reads one snapshot of
    the database (one read transaction), and every file is checked before any is written."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"{directory}: cannot be made a directory ({exc.strerror})") from None
    db.conn.execute("BEGIN")  # deferred: a snapshot from the first read on, with no write lock
    try:
        runs = [r for r in db.list_runs() if not (finished_only and r.status == "running")]
        names = [archive_name(r) for r in runs]
        if len(set(names)) != len(names):  # a digest collision: never in practice, never silently
            raise StoreError(f"{db.path}: two runs share an archive name; archive them one database each")
        states = [_archived_state(directory / n, run, db) for run, n in zip(runs, names, strict=True)]
        actions = []
        for run, name, state in zip(runs, names, states, strict=True):
            path = directory / name
            if state == (run.n_records, run.status):
                actions.append(ArchiveAction(path, run.label, "up to date", run.n_records, run.status))
                continue
            _write(db, run, path, keep_inputs)
            actions.append(ArchiveAction(path, run.label, "written", run.n_records, run.status))
        return actions
    except sqlite3.Error as exc:
        raise StoreError(f"{db.path}: cannot be read ({exc})") from None
    finally:
        db.conn.execute("ROLLBACK")


class PeriodicArchive:
    """Archive a database into a directory every ``every_s`` seconds from a background thread, and
    once more on ``stop`` (what ``glso study --archive`` runs beside a study). The thread reads with a
    connection of its own; a failed archive is reported on stderr and tried again next time."""

    def __init__(self, db: Path, directory: Path, every_s: float, *, keep_inputs: bool = False) -> None:
        self.db, self.directory, self.every_s = Path(db), Path(directory), float(every_s)
        self.keep_inputs = keep_inputs
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.passes = 0

    def archive(self) -> list[ArchiveAction]:
        with Store(self.db, readonly=True) as store:
            actions = archive_runs(store, self.directory, keep_inputs=self.keep_inputs)
        self.passes += 1
        return actions

    def _loop(self) -> None:
        while not self._stop.wait(self.every_s):
            try:
                self.archive()
            except Exception as exc:  # the study goes on; the next pass tries again
                print(f"warning: archive into {self.directory} failed: {exc}", file=sys.stderr)

    def start(self) -> PeriodicArchive:
        self._thread = threading.Thread(target=self._loop, name="glso-archive", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> list[ArchiveAction]:
        """Stop the thread and archive a last time; the last pass's actions."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return self.archive()


__all__ = [
    "SUFFIX",
    "ArchiveAction",
    "PeriodicArchive",
    "archive_name",
    "archive_runs",
    "drop_inputs_but_best",
    "orphans",
]
