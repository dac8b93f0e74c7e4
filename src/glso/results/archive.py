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
"""

from __future__ import annotations

import gzip
import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .merge import MergeAction, _compared, _copy_run, _first_difference
from .store import RunInfo, Store, StoreError, open_readonly

#: Suffix of an archived run's file.
SUFFIX = ".sqlite.gz"


@dataclass
class ArchiveAction:
    """What archiving one run did: ``written`` (a new or a longer file) or ``up to date``."""

    path: Path
    label: str
    action: str
    records: int
    status: str


def archive_name(run: RunInfo) -> str:
    """The run's file name: readable, and the same in every database that holds the run."""
    digest = hashlib.sha256(run.key.encode()).hexdigest()[:10]
    method = run.method
    if run.model:
        stem = run.model.split("@")[0].removesuffix(".pt")
        method += "_" + "".join(c if c.isalnum() else "_" for c in stem)
    return f"{method}-{run.task}-s{run.seed}-{run.fidelity}-{digest}{SUFFIX}"


def _archived_state(path: Path, run: RunInfo, db: Store) -> tuple[int, str] | None:
    """(records, status) of ``run`` in its archive file, or None when there is none; raises when the
    file does not hold a prefix of the database's copy of the run."""
    if not path.exists():
        return None
    with open_readonly(path) as archived:
        runs = archived.list_runs()
        if len(runs) != 1 or runs[0].key != run.key:
            raise StoreError(f"{path}: holds other runs than {run.label}; not an archive of it")
        theirs = _compared(archived, runs[0].id)
        mine = _compared(db, run.id)
        if len(theirs) > len(mine):
            raise StoreError(
                f"{path}: holds {len(theirs)} records of {run.label}, the database {len(mine)}; "
                f"merge the archive into the database first (glso runs merge)"
            )
        step = _first_difference(theirs, mine)
        if step is not None:
            raise StoreError(f"{path}: disagrees with {db.path}: {run.label} at step {step}")
        return len(theirs), runs[0].status


def _write(db: Store, run: RunInfo, path: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="glso-archive-") as tmp:
        plain = Path(tmp) / "run.sqlite"
        with Store(plain) as single:
            action = MergeAction(db.path, run.key, run.label, "new", run.n_records, run.status)
            _copy_run(single, db, run, None, action)
            single.conn.execute("PRAGMA journal_mode=DELETE")
            single.conn.execute("VACUUM")
        fd, partial = tempfile.mkstemp(prefix=".archive-", dir=path.parent)
        try:
            with (
                os.fdopen(fd, "wb") as raw,
                gzip.GzipFile("", "wb", 9, raw, mtime=0) as out,
                open(plain, "rb") as src,
            ):
                shutil.copyfileobj(src, out)
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(partial, 0o666 & ~mask)  # as an ordinary file, not mkstemp's 0600
            os.replace(partial, path)
        except BaseException:
            Path(partial).unlink(missing_ok=True)
            raise


def archive_runs(db: Store, directory: Path, *, finished_only: bool = False) -> list[ArchiveAction]:
    """Archive every run of ``db`` (with ``finished_only``, the runs no longer running) into
    ``directory`` (module docstring); the actions taken, in run order. Every file is checked before
    any is written."""
    directory.mkdir(parents=True, exist_ok=True)
    runs = [r for r in db.list_runs() if not (finished_only and r.status == "running")]
    names = [archive_name(r) for r in runs]
    if len(set(names)) != len(names):  # a digest collision: never in practice, but never silently
        raise StoreError(f"{db.path}: two runs share an archive name; archive them one database each")
    states = [_archived_state(directory / name, run, db) for run, name in zip(runs, names, strict=True)]
    actions = []
    for run, name, state in zip(runs, names, states, strict=True):
        path = directory / name
        if state == (run.n_records, run.status):
            actions.append(ArchiveAction(path, run.label, "up to date", run.n_records, run.status))
            continue
        _write(db, run, path)
        actions.append(ArchiveAction(path, run.label, "written", run.n_records, run.status))
    return actions


__all__ = ["SUFFIX", "ArchiveAction", "archive_name", "archive_runs"]
