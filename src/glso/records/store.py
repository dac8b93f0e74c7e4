"""The results store: one SQLite database per study, every evaluation of every run.

Schema version 1 (``PRAGMA user_version`` and ``meta.schema_version``), documented in
``docs/search.md``:

* ``runs`` -- one row per run, unique on its identity ``key``: the canonical JSON of (method, task,
  seed, fidelity, model, budget, options), where ``options`` holds only the options changed from the
  method's defaults. ``status`` is ``running``, ``done`` or ``stalled``.
* ``evaluations`` -- one row per record (``glso.records.record.Record``), primary key (run_id, step):
  designs sent to the evaluator and repeats answered from the run's cache.

The database runs in WAL mode; every record is written in its own transaction together with the
run's ``updated_at``, so a process killed at any point (even ``kill -9``) leaves a prefix of whole
records behind. Latent points are stored as JSON lists of floats, which round-trip float64 exactly.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import hashlib
import io
import json
import math
import os
import shutil
import sqlite3
import tempfile
import time
import warnings
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glso.errors import GlsoError
from glso.sim.version import sim_version, sim_version_of, version_label

from .record import Record

SCHEMA_VERSION = 1
DEFAULT_DB = Path("runs") / "glso.sqlite"
STATUSES = ("running", "done", "stalled")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    key TEXT NOT NULL UNIQUE,
    method TEXT NOT NULL,
    task TEXT NOT NULL,
    seed INTEGER NOT NULL,
    fidelity TEXT NOT NULL,
    model TEXT NOT NULL,
    budget INTEGER NOT NULL,
    options TEXT NOT NULL,
    resolved_options TEXT NOT NULL,
    model_path TEXT,
    invalid_policy TEXT NOT NULL,
    counts_invalid INTEGER NOT NULL,
    status TEXT NOT NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    glso_version TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    step INTEGER NOT NULL,
    eval_index INTEGER,
    method TEXT NOT NULL,
    task TEXT NOT NULL,
    seed INTEGER NOT NULL,
    fidelity TEXT NOT NULL,
    latent TEXT,
    design TEXT NOT NULL,
    design_hash TEXT NOT NULL,
    reward REAL,
    valid INTEGER NOT NULL,
    reason TEXT,
    seconds REAL NOT NULL,
    physics_steps INTEGER NOT NULL,
    repeat INTEGER NOT NULL,
    repeat_of INTEGER,
    counted INTEGER NOT NULL,
    mppi_seed INTEGER NOT NULL,
    threads INTEGER NOT NULL,
    info TEXT NOT NULL,
    inputs BLOB,
    created_at TEXT NOT NULL,
    PRIMARY KEY (run_id, step)
);
CREATE INDEX IF NOT EXISTS evaluations_by_hash ON evaluations (run_id, design_hash);
"""

#: Columns of ``glso runs export`` (CSV order; JSON objects use the same names).
EXPORT_COLUMNS = (
    "run_id",
    "step",
    "eval_index",
    "method",
    "task",
    "seed",
    "fidelity",
    "model",
    "reward",
    "valid",
    "reason",
    "design_hash",
    "repeat",
    "repeat_of",
    "counted",
    "seconds",
    "physics_steps",
    "mppi_seed",
    "threads",
    "latent",
    "info",
    "design",
)


_RECORD_COLUMNS = (
    "step, eval_index, latent, design, design_hash, reward, valid, reason, seconds, physics_steps, "
    "repeat, repeat_of, counted, mppi_seed, threads, info"
)


class StoreError(GlsoError):
    """The results database cannot be opened or used."""


#: Words of SQLite's messages that say a file's content is damaged (rather than a constraint failed or
#: the file is locked): a malformed page, text that is not UTF-8, a schema that lost a table or column.
_DAMAGE_WORDS = ("malformed", "not a database", "corrupt", "decode", "no such table", "no such column")


def _is_damage(exc: sqlite3.DatabaseError) -> bool:
    """Whether SQLite's error says the file itself is damaged (not a constraint, not a lock)."""
    if type(exc) is sqlite3.DatabaseError:
        return True
    return isinstance(exc, sqlite3.OperationalError) and any(w in str(exc) for w in _DAMAGE_WORDS)


def _damaged(path: Path, exc: Exception) -> StoreError:
    return StoreError(f"{path}: a damaged results database ({exc}); restore it from a copy or an archive")


def _loads(path: Path, text: Any) -> Any:
    """A JSON column's value; text that does not parse (a damaged page) is a damaged database."""
    try:
        return json.loads(text)
    except (ValueError, TypeError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise _damaged(path, exc) from None


class _Cursor(sqlite3.Cursor):
    """A cursor whose damaged-file errors are ``StoreError`` naming the database: a file whose header
    is intact but whose pages are not fails only when a query reaches those pages, anywhere."""

    def _fail(self, exc: Exception) -> Exception:
        # text that is not UTF-8 (a damaged page read as a string) is damage too
        damaged = isinstance(exc, UnicodeDecodeError) or _is_damage(exc)  # type: ignore[arg-type]
        return _damaged(self.connection.glso_path, exc) if damaged else exc

    def _guarded(self, call: Callable[..., Any], *args: Any) -> Any:
        """``call(*args)``, a damaged file's error raised as ``StoreError`` (``_fail``)."""
        try:
            return call(*args)
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
            raise self._fail(exc) from None

    def execute(self, *args: Any) -> _Cursor:
        return self._guarded(super().execute, *args)

    def executemany(self, *args: Any) -> _Cursor:
        return self._guarded(super().executemany, *args)

    def fetchone(self) -> Any:
        return self._guarded(super().fetchone)

    def fetchmany(self, *args: Any) -> list[Any]:
        return self._guarded(super().fetchmany, *args)

    def fetchall(self) -> list[Any]:
        return self._guarded(super().fetchall)

    def __next__(self) -> Any:
        return self._guarded(super().__next__)


class _Connection(sqlite3.Connection):
    """The one way the store reaches SQLite: every query goes through a ``_Cursor``."""

    glso_path: Path = Path("<results database>")

    def cursor(self, factory: Any = _Cursor) -> Any:
        return super().cursor(factory)

    def execute(self, sql: str, parameters: Any = ()) -> Any:
        return self.cursor().execute(sql, parameters)

    def executemany(self, sql: str, parameters: Any) -> Any:
        return self.cursor().executemany(sql, parameters)

    def executescript(self, script: str) -> Any:
        try:
            return super().executescript(script)
        except sqlite3.DatabaseError as exc:
            raise (_damaged(self.glso_path, exc) if _is_damage(exc) else exc) from None


#: How long a connection waits for another's lock on the database (SQLite's busy timeout, and the
#: retries of ``_use_wal``).
BUSY_SECONDS = 30.0


def _connect(path: Path, target: str, **kwargs: Any) -> _Connection:
    conn = sqlite3.connect(target, timeout=BUSY_SECONDS, isolation_level=None, factory=_Connection, **kwargs)
    conn.glso_path = path
    conn.row_factory = sqlite3.Row
    return conn


def _use_wal(conn: sqlite3.Connection, seconds: float = BUSY_SECONDS) -> None:
    """``PRAGMA journal_mode=WAL``, retried for up to ``seconds`` while SQLite answers "database is
    locked". Where two connections set up the same new database at once (a study's workers, or its
    runs on Ray, opening one fresh file), one may hold a read lock it must promote while the other
    holds the lock it waits for: SQLite then answers "locked" at once instead of waiting out its
    busy timeout (waiting could deadlock), so the wait is here."""
    deadline = time.monotonic() + seconds
    pause = 0.005
    while True:
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or time.monotonic() >= deadline:
                raise
        time.sleep(pause)
        pause = min(2 * pause, 0.1)


class LockWaitStopped(Exception):
    """Raised by ``Store.run_lock`` when its ``should_stop`` ended the wait for a run's lock."""


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime()) + "Z"


def canonical_json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class RunSpec:
    """What identifies a run. ``options`` are the options changed from the method's defaults."""

    method: str
    task: str
    seed: int
    fidelity: str
    model: str
    budget: int
    options: dict[str, Any]
    engine: str = "mujoco"  # the MPPI rollout engine (glso.sim.engines)

    @property
    def key(self) -> str:
        fields = {
            "method": self.method,
            "task": self.task,
            "seed": int(self.seed),
            "fidelity": self.fidelity,
            "model": self.model,
            "budget": int(self.budget),
            "options": self.options,
        }
        if self.engine != "mujoco":  # the default engine keeps every key made before engines existed
            fields["engine"] = self.engine
        return canonical_json(fields)


@dataclass
class RunInfo:
    """A row of ``runs`` plus progress counts."""

    id: int
    key: str
    method: str
    task: str
    seed: int
    fidelity: str
    model: str
    budget: int
    options: dict[str, Any]
    resolved_options: dict[str, Any]
    model_path: str | None
    invalid_policy: str
    counts_invalid: bool
    status: str
    created_at: str
    updated_at: str
    glso_version: str
    n_records: int = 0
    n_counted: int = 0
    n_repeats: int = 0
    best_reward: float | None = None

    @property
    def engine(self) -> str:
        """The run's rollout engine: part of its key where it is not the default ``mujoco``."""
        try:
            value = json.loads(self.key).get("engine", "mujoco")
        except (ValueError, AttributeError):
            return "mujoco"
        return value if isinstance(value, str) else "mujoco"

    @property
    def spec(self) -> RunSpec:
        return RunSpec(
            self.method,
            self.task,
            self.seed,
            self.fidelity,
            self.model,
            self.budget,
            self.options,
            self.engine,
        )

    @property
    def label(self) -> str:
        """A readable file-system name for the run, unique in its database."""
        model = ""
        if self.model:
            model = "-" + "".join(c if c.isalnum() or c in "._" else "_" for c in self.model.split("@")[0])
        opts = "-opts" if self.options else ""
        return (
            f"run{self.id}-{self.method}{model}-{self.task}-s{self.seed}-{self.fidelity}-n{self.budget}{opts}"
        )

    @property
    def series(self) -> str:
        """The curve this run belongs to in reports: method, plus model and changed options."""
        name = self.method
        if self.model:
            name += f"[{self.model.split('@')[0]}]"
        if self.options:
            name += "(" + ",".join(f"{k}={v}" for k, v in sorted(self.options.items())) + ")"
        return name

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "label": self.label,
            "method": self.method,
            "task": self.task,
            "seed": self.seed,
            "fidelity": self.fidelity,
            "model": self.model,
            "model_path": self.model_path,
            "budget": self.budget,
            "options": self.options,
            "resolved_options": self.resolved_options,
            "invalid_policy": self.invalid_policy,
            "counts_invalid": self.counts_invalid,
            "status": self.status,
            "created_at": self.created_at,
            "updated_at": self.updated_at,
            "glso_version": self.glso_version,
            "evaluations": self.n_counted,
            "records": self.n_records,
            "repeats": self.n_repeats,
            "best_reward": self.best_reward,
        } | ({} if self.engine == "mujoco" else {"engine": self.engine})


def _inputs_blob(inputs: np.ndarray | None) -> bytes | None:
    if inputs is None:
        return None
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(inputs, dtype=np.float64), allow_pickle=False)
    return buffer.getvalue()


def _inputs_array(blob: bytes | None) -> np.ndarray | None:
    if blob is None:
        return None
    return np.load(io.BytesIO(blob), allow_pickle=False)


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


class Store:
    """A results database. Use as a context manager or call ``close``."""

    def __init__(self, path: str | Path, *, create: bool = True, readonly: bool = False) -> None:
        """Open (or with ``create``, create) a results database; ``readonly`` opens an existing one
        for reading only, without touching the file (no schema set-up, no journal-mode change)."""
        self.path = Path(path)
        if (readonly or not create) and not self.path.exists():
            raise StoreError(f"{self.path}: no such results database")
        if self.path.exists() and self.path.is_dir():
            raise StoreError(f"{self.path}: is a directory, not a results database")
        if (readonly or not create) and self.path.stat().st_size == 0:  # sqlite would make it one
            raise StoreError(f"{self.path}: an empty file, not a results database")
        try:
            if readonly:
                uri = f"{self.path.resolve().as_uri()}?mode=ro"
                self.conn = _connect(self.path, uri, uri=True)
                version = self.conn.execute("PRAGMA user_version").fetchone()[0]
                tables = {
                    r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
                }
                if version != SCHEMA_VERSION or not {"meta", "runs", "evaluations"} <= tables:
                    self.conn.close()
                    raise StoreError(
                        f"{self.path}: not a glso results database of schema version {SCHEMA_VERSION} "
                        f"(it has version {version})"
                    )
                return
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.conn = _connect(self.path, str(self.path))
            _use_wal(self.conn)
            self.conn.execute("PRAGMA synchronous=NORMAL")
            self.conn.execute("PRAGMA foreign_keys=ON")
            self._init_schema()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a usable results database ({exc})") from None
        except StoreError:
            if hasattr(self, "conn"):
                self.conn.close()
            raise

    # -- schema ------------------------------------------------------------------------------

    def _init_schema(self) -> None:
        version = self.conn.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{self.path}: schema version {version} is newer than this glso supports ({SCHEMA_VERSION})"
            )
        if version == 0:
            tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if tables - {"meta", "runs", "evaluations", "sqlite_sequence"}:
                raise StoreError(f"{self.path}: an SQLite database, but not a glso results database")
            with self.transaction():
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        self.conn.execute(statement)
                self.conn.execute(
                    "INSERT OR REPLACE INTO meta (key, value) VALUES ('schema_version', ?)",
                    (str(SCHEMA_VERSION),),
                )
                self.conn.execute(
                    "INSERT OR IGNORE INTO meta (key, value) VALUES ('created_at', ?)", (_now(),)
                )
                self.conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @contextlib.contextmanager
    def run_lock(
        self,
        key: str,
        *,
        poll_s: float = 0.5,
        on_wait: Callable[[], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> Iterator[None]:
        """Hold the lock of one run (by its key) of this database while the block runs. A process
        asking for a run's lock that another holds waits (``on_wait`` called once) until that one
        releases it or ends, so two processes never append to one run: e.g. a study restarted while
        the workers of the one before still finish their evaluations. ``should_stop``, asked at every
        poll, ends the wait with ``LockWaitStopped``. The lock is ``flock`` on
        ``<database>-locks/<digest>.lock`` (beside the database's real path), released by the
        system when its process dies. Where the platform has no ``flock`` (Windows), or the lock
        file cannot be made (a read-only folder), there is none (with a warning in the latter case);
        two processes running one run then fail at the second one's first write instead."""
        try:
            import fcntl  # POSIX only
        except ImportError:  # pragma: no cover - not POSIX
            yield
            return
        real = self.path.resolve()
        folder = real.with_name(real.name + "-locks")
        digest = hashlib.sha256(key.encode()).hexdigest()[:20]
        try:
            folder.mkdir(exist_ok=True)
            fd = os.open(folder / f"{digest}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
        except OSError as exc:
            warnings.warn(f"{folder}: no run lock ({exc.strerror}); running without one", stacklevel=3)
            yield
            return
        try:
            told = False
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if should_stop is not None and should_stop():
                        raise LockWaitStopped(
                            f"{self.path}: stopped while waiting for a run's lock"
                        ) from None
                    if on_wait is not None and not told:
                        on_wait()
                        told = True
                    time.sleep(poll_s)
            yield
        finally:
            os.close(fd)  # releases the lock

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def check_intact(self) -> None:
        """``StoreError`` naming the file if SQLite finds it damaged (``PRAGMA quick_check``, which
        reads every page): run before writing, so that damage is found before a run's row is made."""
        _check_intact(self)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- runs --------------------------------------------------------------------------------

    def _run_from_row(self, row: sqlite3.Row) -> RunInfo:
        stats = self.conn.execute(
            "SELECT COUNT(*), COALESCE(SUM(counted), 0), COALESCE(SUM(repeat), 0), "
            "MAX(CASE WHEN counted = 1 AND valid = 1 THEN reward END) FROM evaluations WHERE run_id = ?",
            (row["id"],),
        ).fetchone()
        return RunInfo(
            id=row["id"],
            key=row["key"],
            method=row["method"],
            task=row["task"],
            seed=row["seed"],
            fidelity=row["fidelity"],
            model=row["model"],
            budget=row["budget"],
            options=_loads(self.path, row["options"]),
            resolved_options=_loads(self.path, row["resolved_options"]),
            model_path=row["model_path"],
            invalid_policy=row["invalid_policy"],
            counts_invalid=bool(row["counts_invalid"]),
            status=row["status"],
            created_at=row["created_at"],
            updated_at=row["updated_at"],
            glso_version=row["glso_version"],
            n_records=int(stats[0]),
            n_counted=int(stats[1]),
            n_repeats=int(stats[2]),
            best_reward=stats[3],
        )

    def find_run(self, spec: RunSpec) -> RunInfo | None:
        row = self.conn.execute("SELECT * FROM runs WHERE key = ?", (spec.key,)).fetchone()
        return None if row is None else self._run_from_row(row)

    def open_run(
        self,
        spec: RunSpec,
        *,
        resolved_options: dict[str, Any],
        invalid_policy: str,
        counts_invalid: bool,
        model_path: str | None = None,
    ) -> tuple[RunInfo, bool]:
        """The run with this identity, created if new; returns (run, created)."""
        existing = self.find_run(spec)
        if existing is not None:
            return existing, False
        current = sim_version()
        for (label,) in self.conn.execute("SELECT DISTINCT glso_version FROM runs"):
            if sim_version_of(label) != current:  # one study, one physics: never mix their rewards
                raise StoreError(
                    f"{self.path}: holds runs of simulator version {sim_version_of(label)}, and a new run "
                    f"would use version {current}; start a new database for it, or set "
                    f"GLSO_SIM_VERSION={sim_version_of(label)} to add to this study"
                )
        now = _now()
        with self.transaction() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO runs (key, method, task, seed, fidelity, model, budget, options, "
                "resolved_options, model_path, invalid_policy, counts_invalid, status, created_at, "
                "updated_at, glso_version) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?)",
                (
                    spec.key,
                    spec.method,
                    spec.task,
                    int(spec.seed),
                    spec.fidelity,
                    spec.model,
                    int(spec.budget),
                    canonical_json(spec.options),
                    canonical_json(resolved_options),
                    model_path,
                    invalid_policy,
                    int(counts_invalid),
                    now,
                    now,
                    version_label(),
                ),
            )
        run = self.find_run(spec)
        assert run is not None
        return run, True

    def get_run(self, ref: str | int) -> RunInfo:
        """A run by id (``3``) or label (``run3-random-flat-s0-fast-n100``)."""
        text = str(ref).strip()
        run_id: int | None = None
        if text.isdigit():
            run_id = int(text)
        elif text.startswith("run") and text[3:].split("-", 1)[0].isdigit():
            run_id = int(text[3:].split("-", 1)[0])
        row = None
        if run_id is not None:
            row = self.conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run {text!r} (see `glso runs list`)")
        run = self._run_from_row(row)
        if not text.isdigit() and run.label != text:
            raise StoreError(f"{self.path}: no run {text!r} (run {run_id} is {run.label})")
        return run

    def delete_run(self, ref: str | int) -> RunInfo:
        """Remove a run and all its records (by id or label); returns what was removed."""
        run = self.get_run(ref)
        with self.transaction() as conn:
            conn.execute("DELETE FROM evaluations WHERE run_id = ?", (run.id,))
            if self._has_pending_table():
                conn.execute("DELETE FROM pending WHERE run_id = ?", (run.id,))
            conn.execute("DELETE FROM runs WHERE id = ?", (run.id,))
        return run

    def list_runs(self) -> list[RunInfo]:
        rows = self.conn.execute("SELECT * FROM runs ORDER BY id").fetchall()
        return [self._run_from_row(r) for r in rows]

    def set_status(self, run_id: int, status: str) -> None:
        if status not in STATUSES:
            raise ValueError(status)
        with self.transaction() as conn:
            conn.execute("UPDATE runs SET status = ?, updated_at = ? WHERE id = ?", (status, _now(), run_id))

    # -- evaluations -------------------------------------------------------------------------

    # -- evaluations in flight (a parallel run) ----------------------------------------------
    #
    # A run with several evaluations in flight (``glso optimize --parallel``) keeps each candidate it
    # has sent out in the ``pending`` table until its record is written, so that a killed driver
    # re-issues exactly those evaluations. The table is made on first use (schema version 1 is
    # unchanged; a database without it has nothing pending).

    def _has_pending_table(self) -> bool:
        row = self.conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'pending'")
        return row.fetchone() is not None

    def add_pending(self, run_id: int, ask: int, candidate: dict[str, Any]) -> None:
        """Note that the candidate of ask ``ask`` (JSON-ready) is out for evaluation."""
        with self.transaction() as conn:
            conn.execute(
                "CREATE TABLE IF NOT EXISTS pending (run_id INTEGER NOT NULL, ask INTEGER NOT NULL, "
                "candidate TEXT NOT NULL, PRIMARY KEY (run_id, ask))"
            )
            conn.execute(
                "INSERT OR REPLACE INTO pending (run_id, ask, candidate) VALUES (?, ?, ?)",
                (run_id, int(ask), canonical_json(candidate)),
            )

    def pending(self, run_id: int) -> dict[int, dict[str, Any]]:
        """The run's candidates out for evaluation, by ask index (empty for a sequential run)."""
        if not self._has_pending_table():
            return {}
        rows = self.conn.execute(
            "SELECT ask, candidate FROM pending WHERE run_id = ? ORDER BY ask", (run_id,)
        ).fetchall()
        return {int(ask): _loads(self.path, text) for ask, text in rows}

    def drop_pending(self, run_id: int, asks: list[int]) -> None:
        """Forget pending candidates (their records exist, or they are no longer wanted)."""
        if asks and self._has_pending_table():
            with self.transaction() as conn:
                conn.executemany(
                    "DELETE FROM pending WHERE run_id = ? AND ask = ?", [(run_id, int(a)) for a in asks]
                )

    def append(self, run: RunInfo, record: Record, *, pending_ask: int | None = None) -> None:
        """Write one record (a ``Record``) in its own transaction; ``pending_ask``:
        the pending candidate it answers, forgotten in the same transaction."""
        latent = None if record.latent is None else json.dumps([float(x) for x in record.latent])
        now = _now()
        try:
            with self.transaction() as conn:
                n = conn.execute("SELECT COUNT(*) FROM evaluations WHERE run_id = ?", (run.id,)).fetchone()[0]
                if n != record.step:
                    raise StoreError(
                        f"{self.path}: run {run.id} has {n} records, cannot write step {record.step}; "
                        "is another process running it?"
                    )
                conn.execute(
                    "INSERT INTO evaluations (run_id, step, eval_index, method, task, seed, fidelity, "
                    "latent, design, design_hash, reward, valid, reason, seconds, physics_steps, repeat, "
                    "repeat_of, counted, mppi_seed, threads, info, inputs, created_at) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        run.id,
                        record.step,
                        record.eval_index,
                        run.method,
                        run.task,
                        run.seed,
                        run.fidelity,
                        latent,
                        record.design_json,
                        record.design_hash,
                        _num(record.reward),
                        int(bool(record.valid)),
                        record.reason,
                        float(record.seconds),
                        int(record.physics_steps),
                        int(bool(record.repeat)),
                        record.repeat_of,
                        int(bool(record.counted)),
                        int(record.mppi_seed),
                        int(record.threads),
                        canonical_json(record.info),
                        _inputs_blob(record.inputs),
                        now,
                    ),
                )
                conn.execute("UPDATE runs SET updated_at = ? WHERE id = ?", (now, run.id))
                if pending_ask is not None and self._has_pending_table():
                    conn.execute("DELETE FROM pending WHERE run_id = ? AND ask = ?", (run.id, pending_ask))
        except sqlite3.IntegrityError as exc:
            raise StoreError(
                f"{self.path}: cannot write step {record.step} of run {run.id} ({exc}); "
                "is another process running it?"
            ) from None

    def records(self, run_id: int, *, with_inputs: bool = False) -> list[Record]:
        """The run's records in step order, as ``Record`` objects."""
        cols = _RECORD_COLUMNS + (", inputs" if with_inputs else "")
        rows = self.conn.execute(
            f"SELECT {cols} FROM evaluations WHERE run_id = ? ORDER BY step", (run_id,)
        ).fetchall()
        out = []
        for row in rows:
            out.append(
                Record(
                    step=row["step"],
                    eval_index=row["eval_index"],
                    latent=None
                    if row["latent"] is None
                    else np.asarray(_loads(self.path, row["latent"]), float),
                    design_json=row["design"],
                    design_hash=row["design_hash"],
                    reward=row["reward"],
                    valid=bool(row["valid"]),
                    reason=row["reason"],
                    seconds=row["seconds"],
                    physics_steps=row["physics_steps"],
                    repeat=bool(row["repeat"]),
                    repeat_of=row["repeat_of"],
                    counted=bool(row["counted"]),
                    mppi_seed=row["mppi_seed"],
                    threads=row["threads"],
                    info=_loads(self.path, row["info"]),
                    inputs=_inputs_array(row["inputs"]) if with_inputs else None,
                )
            )
        return out

    def inputs(self, run_id: int, step: int) -> np.ndarray | None:
        row = self.conn.execute(
            "SELECT inputs FROM evaluations WHERE run_id = ? AND step = ?", (run_id, step)
        ).fetchone()
        return None if row is None else _inputs_array(row[0])

    def latent_rewards(self, run_id: int) -> tuple[np.ndarray, np.ndarray]:
        """Latent points and rewards of a run's evaluations that have both (for latent plots)."""
        rows = self.conn.execute(
            "SELECT latent, reward FROM evaluations WHERE run_id = ? AND latent IS NOT NULL "
            "AND reward IS NOT NULL ORDER BY step",
            (run_id,),
        ).fetchall()
        if not rows:
            return np.zeros((0, 0)), np.zeros(0)
        latents = [_loads(self.path, r[0]) for r in rows]
        return np.asarray(latents, float), np.asarray([r[1] for r in rows], float)

    # -- export ------------------------------------------------------------------------------

    def export_rows(self, run_id: int) -> list[dict[str, Any]]:
        run = self.get_run(run_id)
        rows = []
        for rec in self.records(run_id):
            rows.append(
                {
                    "run_id": run.id,
                    "step": rec.step,
                    "eval_index": rec.eval_index,
                    "method": run.method,
                    "task": run.task,
                    "seed": run.seed,
                    "fidelity": run.fidelity,
                    "model": run.model,
                    "reward": rec.reward,
                    "valid": rec.valid,
                    "reason": rec.reason,
                    "design_hash": rec.design_hash,
                    "repeat": rec.repeat,
                    "repeat_of": rec.repeat_of,
                    "counted": rec.counted,
                    "seconds": rec.seconds,
                    "physics_steps": rec.physics_steps,
                    "mppi_seed": rec.mppi_seed,
                    "threads": rec.threads,
                    "latent": None if rec.latent is None else [float(x) for x in rec.latent],
                    "info": rec.info,
                    "design": _loads(self.path, rec.design_json),
                }
            )
        return rows

    def export(self, ref: str | int, fmt: str) -> str:
        """A run's records as CSV (one row per record, JSON-encoded nested fields) or JSON."""
        run = self.get_run(ref)
        rows = self.export_rows(run.id)
        if fmt == "json":
            return json.dumps({"run": run.to_dict(), "evaluations": rows}, indent=1) + "\n"
        if fmt != "csv":
            raise StoreError(f"unknown export format {fmt!r}; valid: csv, json")
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(EXPORT_COLUMNS)
        for row in rows:
            out = []
            for col in EXPORT_COLUMNS:
                value = row[col]
                if col in ("latent", "info", "design") and value is not None:
                    value = canonical_json(value)
                elif isinstance(value, bool):
                    value = int(value)
                out.append("" if value is None else value)
            writer.writerow(out)
        return buffer.getvalue()


@contextlib.contextmanager
def open_readonly(path: str | Path) -> Iterator[Store]:
    """A results database opened read-only; a gzip-compressed one (``.gz``, as ``glso runs archive``
    writes them) is read from a temporary copy, and the store still names ``path`` in messages."""
    path = Path(path)
    if path.suffix != ".gz":
        with Store(path, readonly=True) as store:
            _check_intact(store)
            yield store
        return
    if path.is_dir():
        raise StoreError(f"{path}: is a directory, not a results database")
    if not path.is_file():
        raise StoreError(f"{path}: no such results database")
    with tempfile.TemporaryDirectory(prefix="glso-db-") as tmp:
        plain = Path(tmp) / path.name.removesuffix(".gz")
        try:
            with gzip.open(path, "rb") as src, open(plain, "wb") as dst:
                try:
                    shutil.copyfileobj(src, dst)
                except OSError as exc:
                    if exc.errno is not None:  # writing the copy failed (e.g. disk full), not reading
                        raise StoreError(f"{path}: cannot decompress into {tmp} ({exc.strerror})") from None
                    raise
        except (OSError, EOFError, zlib.error) as exc:
            raise StoreError(f"{path}: not a gzip-compressed results database ({exc})") from None
        try:
            store = Store(plain, readonly=True)
        except StoreError as exc:
            raise StoreError(str(exc).replace(str(plain), str(path))) from None
        store.path = path
        store.conn.glso_path = path
        with store:
            _check_intact(store)
            yield store


def _check_intact(store: Store) -> None:
    """Raise ``StoreError`` naming the store's file when SQLite finds it damaged."""
    try:
        verdict = store.conn.execute("PRAGMA quick_check").fetchone()[0]
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{store.path}: a damaged results database ({exc})") from None
    if verdict != "ok":
        raise StoreError(f"{store.path}: a damaged results database ({verdict})")


__all__ = [
    "DEFAULT_DB",
    "EXPORT_COLUMNS",
    "SCHEMA_VERSION",
    "LockWaitStopped",
    "RunInfo",
    "RunSpec",
    "Store",
    "StoreError",
    "canonical_json",
    "open_readonly",
]
