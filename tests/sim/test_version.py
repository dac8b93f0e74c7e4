"""Simulator versions: selection, labels, and runs that keep the physics they started with."""

from __future__ import annotations

import sqlite3
from types import SimpleNamespace

import numpy as np
import pytest

from glso.design.mjcf import MotorModel
from glso.errors import SimulationError
from glso.sim.version import (
    ENV_VAR,
    SIM_VERSION,
    check_sim_version,
    motor_for,
    sim_version,
    sim_version_of,
    use_sim_version,
    version_label,
)


def test_default_env_and_context_select_the_version(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    assert sim_version() == SIM_VERSION == 2
    monkeypatch.setenv(ENV_VAR, "1")
    assert sim_version() == 1
    with use_sim_version(2):
        assert sim_version() == 2
    assert sim_version() == 1
    monkeypatch.setenv(ENV_VAR, "7")
    with pytest.raises(SimulationError, match=f"{ENV_VAR}: must be one of 1, 2, got '7'"):
        sim_version()
    with pytest.raises(SimulationError, match="must be one of"):
        check_sim_version("two")


def test_motors_and_labels_of_each_version(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    assert motor_for(1) == MotorModel.v1() == MotorModel()
    assert motor_for(2) == MotorModel.literal() == motor_for()
    from glso import __version__

    assert version_label() == __version__ and version_label(1) == f"{__version__}+sim1"
    assert sim_version_of("0.1.0") == 1  # every run written before version 2 existed
    assert sim_version_of("0.2.0") == 2 and sim_version_of("0.2.0+sim1") == 1
    assert sim_version_of(version_label(1)) == 1 and sim_version_of(version_label(2)) == 2


def test_the_model_takes_the_motor_of_the_version_in_force():
    from glso.sim.model import build_model
    from tests.design.test_mjcf import legged_robot

    robot = legged_robot()
    with use_sim_version(1):
        v1 = build_model(robot, "flat").model
    with use_sim_version(2):
        v2 = build_model(robot, "flat").model
    assert np.allclose(v1.actuator_gainprm[:, 0], 1.2) and np.allclose(v1.actuator_biasprm[:, 2], -0.25)
    assert np.allclose(v2.actuator_gainprm[:, 0], 2.4) and np.allclose(v2.actuator_biasprm[:, 2], -0.5)


def test_a_run_keeps_the_version_it_started_with(tmp_path, monkeypatch):
    """A run records its version in glso_version; resumed under another default, it keeps it."""
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    seen: list[int] = []

    def evaluator(graph, task, fidelity, seed, threads, policy):
        seen.append(sim_version())
        return SimpleNamespace(reward=4.0, valid=True, reason=None, physics_steps=1, inputs=None)

    db = tmp_path / "s.sqlite"
    config = RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1)
    monkeypatch.setenv(ENV_VAR, "1")
    with Store(db) as store:
        Runner(store, config, evaluator=evaluator).run(max_new=2)
    monkeypatch.delenv(ENV_VAR)
    with Store(db) as store:
        result = Runner(store, config, evaluator=evaluator).run()
    assert result.status == "done" and seen and set(seen) == {1}
    with sqlite3.connect(db) as conn:
        (label,) = conn.execute("SELECT glso_version FROM runs").fetchone()
    assert label.endswith("+sim1")
    # a new run under the default (version 2) is refused in this database of version-1 runs ...
    from glso.records.store import StoreError

    other = RunConfig("random", "flat", 3, seed=1, fidelity="smoke", threads=1)
    with Store(db) as store, pytest.raises(StoreError, match=r"simulator version 1.*new database"):
        Runner(store, other, evaluator=evaluator).run(max_new=1)
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1  # nothing left behind
    # ... and in a database of its own it records the plain release and runs as version 2
    seen.clear()
    fresh = tmp_path / "v2.sqlite"
    with Store(fresh) as store:
        Runner(store, other, evaluator=evaluator).run(max_new=1)
    assert seen == [2]
    with sqlite3.connect(fresh) as conn:
        assert [row[0] for row in conn.execute("SELECT glso_version FROM runs")] == [version_label(2)]
        # a run stored by glso 0.1.x (simulator version 1) resumes as version 1
        conn.execute("UPDATE runs SET glso_version = '0.1.0'")
    seen.clear()
    with Store(fresh) as store:
        Runner(store, other, evaluator=evaluator).run()
    assert seen and set(seen) == {1}


def test_rescoring_uses_each_runs_version_and_keys_the_cache_by_it(tmp_path, monkeypatch):
    import json

    import mujoco

    from glso.records.record import best_record
    from glso.records.store import Store
    from glso.report.rescore import rescore_runs
    from glso.search.runner import RunConfig, Runner

    def evaluator(graph, task, fidelity, seed, threads, policy):
        return SimpleNamespace(
            reward=4.0 + sim_version() / 10, valid=True, reason=None, physics_steps=1, inputs=None
        )

    cache = tmp_path / "rescore.jsonl"
    runs = []
    for seed, version in ((0, "1"), (1, None)):  # one database per simulator version
        if version is None:
            monkeypatch.delenv(ENV_VAR)
        else:
            monkeypatch.setenv(ENV_VAR, version)
        with Store(tmp_path / f"s{seed}.sqlite") as store:
            config = RunConfig("random", "flat", 2, seed=seed, fidelity="smoke")
            Runner(store, config, evaluator=evaluator).run()
            runs += [(run, best_record(store.records(run.id))) for run in store.list_runs()]
    rescored = rescore_runs(runs, [0], cache, evaluator=evaluator)
    assert [r.rewards for r in rescored] == [[4.1], [4.2]]
    keys = [json.loads(line)["mujoco"] for line in cache.read_text().splitlines()]
    assert keys == [mujoco.__version__, f"{mujoco.__version__}+sim2"]  # version 1 keeps the old key
