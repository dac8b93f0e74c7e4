"""The results store: schema, WAL, run identity, records round trip, export."""

from __future__ import annotations

import csv
import io
import json
import sqlite3

import numpy as np
import pytest

from glso.records.record import Record
from glso.records.store import EXPORT_COLUMNS, SCHEMA_VERSION, RunSpec, Store, StoreError


def spec(**kw):
    base = dict(method="random", task="flat", seed=0, fidelity="smoke", model="", budget=5, options={})
    base.update(kw)
    return RunSpec(**base)


def record(step, **kw):
    base = dict(
        step=step,
        eval_index=step + 1,
        latent=np.array([0.1, -2.0 / 3.0, 1e-17]),
        design_json=json.dumps({"format": "glso-design", "version": 1, "nodes": [], "edges": []}),
        design_hash=f"h{step}",
        reward=4.0 + step / 7,
        valid=True,
        reason=None,
        seconds=0.5,
        physics_steps=100,
        repeat=False,
        repeat_of=None,
        counted=True,
        mppi_seed=123 + step,
        threads=1,
        info={"phase": "init"},
        inputs=np.arange(6, dtype=float).reshape(2, 3),
    )
    base.update(kw)
    return Record(**base)


def open_run(store, s):
    return store.open_run(s, resolved_options={}, invalid_policy="reject", counts_invalid=False)


def test_schema_wal_and_version(tmp_path):
    db = tmp_path / "g.sqlite"
    Store(db).close()
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert dict(conn.execute("SELECT key, value FROM meta"))["schema_version"] == str(SCHEMA_VERSION)
    conn.execute("PRAGMA user_version = 99")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="newer"):
        Store(db)


class _LockedAtFirst:
    """A connection whose first ``fails`` statements SQLite answers with "database is locked"."""

    def __init__(self, fails: int, message: str = "database is locked") -> None:
        self.fails, self.message, self.calls = fails, message, []

    def execute(self, sql: str) -> None:
        self.calls.append(sql)
        if len(self.calls) <= self.fails:
            raise sqlite3.OperationalError(self.message)


def test_the_switch_to_wal_waits_out_another_connections_lock():
    """SQLite answers the switch to WAL "database is locked" at once, without its busy timeout, when
    another connection is setting up the same new file (two study workers opening a fresh database):
    the store retries it (``_use_wal``) until its own busy timeout; other errors are not retried."""
    from glso.records.store import _use_wal

    conn = _LockedAtFirst(3)
    _use_wal(conn)  # type: ignore[arg-type]
    assert conn.calls == ["PRAGMA journal_mode=WAL"] * 4
    with pytest.raises(sqlite3.OperationalError, match="locked"):
        _use_wal(_LockedAtFirst(10**6), seconds=0.05)  # type: ignore[arg-type]
    other = _LockedAtFirst(1, "disk I/O error")
    with pytest.raises(sqlite3.OperationalError, match="disk I/O"):
        _use_wal(other)  # type: ignore[arg-type]
    assert len(other.calls) == 1


def _open_fresh_databases(folder: str, rounds: int, barrier) -> list[str]:
    from glso.records.store import Store

    errors = []
    for k in range(rounds):
        barrier.wait()  # every process opens database k at the same moment
        try:
            with Store(f"{folder}/{k}.sqlite") as store:
                store.list_runs()
        except Exception as exc:  # what the test reports
            errors.append(f"{type(exc).__name__}: {exc}")
    return errors


def test_processes_opening_one_new_database_at_once_all_succeed(tmp_path):
    """Four processes open each of 40 new databases at the same moment (a study's workers starting on
    a fresh file): every open succeeds. (Before ``_use_wal``, a few rounds in a few hundred failed with
    "database is locked".)"""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        barrier = manager.Barrier(4, timeout=120)
        with ProcessPoolExecutor(4, mp_context=ctx) as pool:
            futures = [pool.submit(_open_fresh_databases, str(tmp_path), 40, barrier) for _ in range(4)]
            errors = [e for f in futures for e in f.result(timeout=300)]
    assert errors == []


def test_rejects_foreign_databases(tmp_path):
    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE stuff (x)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="not a glso results database"):
        Store(other)
    junk = tmp_path / "junk.sqlite"
    junk.write_text("not sqlite at all, just some text " * 100)
    with pytest.raises(StoreError):
        Store(junk)
    with pytest.raises(StoreError, match="no such"):
        Store(tmp_path / "missing.sqlite", create=False)


def test_run_identity(tmp_path):
    with Store(tmp_path / "g.sqlite") as store:
        a, created = open_run(store, spec())
        assert created
        again, created = open_run(store, spec())
        assert not created and again.id == a.id
        others = [spec(seed=1), spec(budget=6), spec(fidelity="fast"), spec(options={"max_depth": 20})]
        ids = {open_run(store, s)[0].id for s in others}
        assert len(ids) == 4 and a.id not in ids
        assert store.get_run(a.id).label == a.label == "run1-random-flat-s0-smoke-n5"
        assert store.get_run(a.label).id == a.id
        with pytest.raises(StoreError, match="no run"):
            store.get_run("run99")
        with pytest.raises(StoreError, match="no run"):
            store.get_run("run1-glso-flat")


def test_records_round_trip_exactly(tmp_path):
    with Store(tmp_path / "g.sqlite") as store:
        run, _ = open_run(store, spec())
        written = [
            record(0),
            record(
                1,
                reward=None,
                valid=False,
                reason="self_collision",
                counted=False,
                eval_index=None,
                inputs=None,
            ),
        ]
        for r in written:
            store.append(run, r)
        back = store.records(run.id, with_inputs=True)
    for w, b in zip(written, back, strict=True):
        assert np.array_equal(w.latent, b.latent)  # float64 exact through JSON
        assert (w.reward, w.valid, w.reason, w.counted, w.eval_index, w.info) == (
            b.reward,
            b.valid,
            b.reason,
            b.counted,
            b.eval_index,
            b.info,
        )
    assert np.array_equal(back[0].inputs, np.arange(6, dtype=float).reshape(2, 3))
    assert back[1].inputs is None


def test_append_refuses_out_of_order_steps(tmp_path):
    with Store(tmp_path / "g.sqlite") as store:
        run, _ = open_run(store, spec())
        store.append(run, record(0))
        with pytest.raises(StoreError, match="another process"):
            store.append(run, record(0))
        with pytest.raises(StoreError, match="another process"):
            store.append(run, record(2))
        assert len(store.records(run.id)) == 1


def test_list_and_export(tmp_path):
    with Store(tmp_path / "g.sqlite") as store:
        run, _ = open_run(store, spec())
        store.append(run, record(0))
        store.append(run, record(1, repeat=True, repeat_of=0, counted=False, eval_index=None))
        (info,) = store.list_runs()
        assert (info.n_records, info.n_counted, info.n_repeats) == (2, 1, 1)
        assert info.best_reward == pytest.approx(4.0)
        text = store.export(run.id, "csv")
        rows = list(csv.DictReader(io.StringIO(text)))
        assert tuple(rows[0]) == EXPORT_COLUMNS
        assert rows[1]["repeat"] == "1" and rows[1]["repeat_of"] == "0" and rows[1]["eval_index"] == ""
        assert json.loads(rows[0]["latent"])[1] == -2.0 / 3.0
        data = json.loads(store.export(run.label, "json"))
        assert data["run"]["evaluations"] == 1 and len(data["evaluations"]) == 2
        assert data["evaluations"][0]["design"]["format"] == "glso-design"
        with pytest.raises(StoreError, match="format"):
            store.export(run.id, "xml")
        x, y = store.latent_rewards(run.id)
        assert x.shape == (2, 3) and y.shape == (2,)


def test_the_default_engine_keeps_every_run_key(tmp_path):
    """Runs on the default rollout engine keep the keys glso wrote before engines existed; another
    engine is a run of its own, and its name comes back from the key."""
    before = (
        '{"budget":5,"fidelity":"smoke","method":"random","model":"","options":{},"seed":0,"task":"flat"}'
    )
    assert spec().key == spec(engine="mujoco").key == before
    assert json.loads(spec(engine="warp").key) == {**json.loads(before), "engine": "warp"}
    with Store(tmp_path / "g.sqlite") as store:
        c_run, _ = open_run(store, spec())
        w_run, created = open_run(store, spec(engine="warp"))
        assert created and w_run.id != c_run.id
        assert c_run.engine == "mujoco" and w_run.engine == "warp"
        assert w_run.spec == spec(engine="warp") and store.find_run(spec(engine="warp")).id == w_run.id
        assert "engine" not in c_run.to_dict() and w_run.to_dict()["engine"] == "warp"
