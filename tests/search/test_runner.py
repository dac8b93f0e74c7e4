"""Resume after a crash: a run killed with SIGKILL mid-evaluation and rerun gives the same database rows
as an uninterrupted run (nothing lost, repeated or double counted)."""

from __future__ import annotations

import contextlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.sim.test_engines import needs_warp

pytestmark = pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals")

# Everything that must match between a resumed and an uninterrupted run (not timings).
COLUMNS = (
    "step, eval_index, method, task, seed, fidelity, latent, design, design_hash, reward, valid, reason, "
    "physics_steps, repeat, repeat_of, counted, mppi_seed, threads, info, inputs"
)

SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner, default_evaluator

    db, method, budget, kill_at = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    calls = 0

    def evaluator(*args):
        global calls
        calls += 1
        result = default_evaluator(*args)
        if calls == kill_at:  # die mid-evaluation: simulated, not yet written
            os.kill(os.getpid(), signal.SIGKILL)
        return result

    options = {}
    model = None
    if method in ("glso", "latent-random"):
        model = "toy:3"
    if method == "glso":
        options = {"init": 4, "n_warmup": 300, "n_starts": 2, "gp_restarts": 1}
    elif method == "glso-turbo":  # replicates every third evaluation, a full GP fit every third
        model = "toy:3"
        options = {"init": 4, "raw_samples": 48, "n_starts": 2, "mc_samples": 32, "replicate_share": 0.34,
                   "gp_warm": 3}
    with Store(db) as store:
        config = RunConfig(method, "flat", budget, seed=3, fidelity="smoke", model=model, options=options,
                           threads=1)
        Runner(store, config, evaluator=evaluator).run()
    """
)


def rows(db: Path) -> list[tuple]:
    conn = sqlite3.connect(db)
    try:
        return conn.execute(f"SELECT {COLUMNS} FROM evaluations ORDER BY run_id, step").fetchall()
    finally:
        conn.close()


def run_script(tmp_path: Path, db: Path, method: str, budget: int, kill_at: int) -> int:
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    proc = subprocess.run(
        [sys.executable, str(script), str(db), method, str(budget), str(kill_at)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if proc.returncode not in (0, -signal.SIGKILL):
        raise AssertionError(proc.stderr)
    return proc.returncode


@pytest.mark.parametrize(
    "method, budget, kills",
    [("random", 8, (3, 6)), ("glso", 8, (6,)), ("latent-random", 8, (3, 6)), ("glso-turbo", 12, (6, 4))],
)
def test_kill9_mid_evaluation_then_resume(tmp_path, method, budget, kills):
    reference = tmp_path / "reference.sqlite"
    assert run_script(tmp_path, reference, method, budget, kill_at=0) == 0
    crashed = tmp_path / "crashed.sqlite"
    for kill_at in kills:  # killed once or twice, at different points
        assert run_script(tmp_path, crashed, method, budget, kill_at) == -signal.SIGKILL
    partial = rows(crashed)
    assert 0 < len(partial) < len(rows(reference))
    assert run_script(tmp_path, crashed, method, budget, kill_at=0) == 0
    assert rows(crashed) == rows(reference)
    conn = sqlite3.connect(crashed)
    assert conn.execute("SELECT SUM(counted) FROM evaluations").fetchone()[0] == budget
    assert conn.execute("SELECT status FROM runs").fetchone()[0] == "done"
    conn.close()


def test_cli_kill9_then_rerun_same_command(tmp_path):
    """`glso optimize` killed at an arbitrary moment, then rerun: same rows as an uninterrupted run."""
    args = ["--method", "random", "--task", "flat", "--budget", "25", "--seed", "5", "--fidelity", "smoke"]
    args += ["--threads", "1", "--no-video"]
    reference = tmp_path / "ref" / "g.sqlite"
    subprocess.run(
        [sys.executable, "-m", "glso", "optimize", *args, "--db", str(reference)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    db = tmp_path / "crash" / "g.sqlite"
    proc = subprocess.Popen(
        [sys.executable, "-m", "glso", "optimize", *args, "--db", str(db)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 240
    killed = False
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                n = len(rows(db))
            except sqlite3.OperationalError:
                n = 0
            if n >= 4:
                proc.send_signal(signal.SIGKILL)
                killed = True
                break
        time.sleep(0.01)
    proc.wait(timeout=60)
    if not killed:
        pytest.skip("the run finished before it could be killed")
    assert len(rows(db)) < len(rows(reference))
    out = subprocess.run(
        [sys.executable, "-m", "glso", "optimize", *args, "--db", str(db)],
        check=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "resuming after" in out.stdout
    assert rows(db) == rows(reference)


def test_a_run_is_run_by_one_process_at_a_time(tmp_path):
    """Two runners of one run (a study restarted while the previous one's worker still finishes its
    evaluation): the second waits for the first's lock, then resumes from its last record, instead
    of both appending the same step."""
    import threading
    from types import SimpleNamespace

    from glso.design.canonical import design_hash
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    def evaluator(graph, task, fidelity, seed, threads, policy):
        v = int(design_hash(graph)[:6], 16)
        return SimpleNamespace(
            reward=4.0 + (v % 89) / 89, valid=True, reason=None, physics_steps=3, inputs=None
        )

    db = tmp_path / "s.sqlite"
    config = RunConfig("random", "flat", 8, seed=0, fidelity="smoke", threads=1)
    first_wrote, second_waits = threading.Event(), threading.Event()

    def on_record(record, n_counted, best):
        first_wrote.set()
        second_waits.wait(timeout=30)  # the first holds the run while the second asks for it

    def first() -> None:
        with Store(db) as store:
            runner = Runner(store, config, evaluator=evaluator, on_record=on_record)
            runner.run(max_new=3)

    thread = threading.Thread(target=first)
    thread.start()
    assert first_wrote.wait(timeout=60)
    with Store(db) as store:
        runner = Runner(store, config, evaluator=evaluator)
        waited = []
        original = store.run_lock

        def run_lock(key, **kw):
            kw["on_wait"] = lambda: (waited.append(True), second_waits.set())
            kw["poll_s"] = 0.01
            return original(key, **kw)

        store.run_lock = run_lock
        result = runner.run()
    thread.join(timeout=60)
    assert waited == [True]
    assert result.resumed_from == 3 and result.status == "done"
    with Store(db, create=False) as store:
        (run,) = store.list_runs()
        assert [r.step for r in store.records(run.id)] == list(range(len(store.records(run.id))))
        assert run.n_counted == 8


@contextlib.contextmanager
def _alarm(seconds: float):
    """Raise TimeoutError in the main thread after ``seconds``."""

    def ring(signum, frame):
        raise TimeoutError

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_run_locks_of_other_runs_do_not_wait(tmp_path):
    from glso.records.store import Store

    def never() -> None:
        pytest.fail("waited for another run's lock")

    with Store(tmp_path / "s.sqlite") as a, Store(tmp_path / "s.sqlite") as b, a.run_lock("run one"):
        with b.run_lock("run two", on_wait=never):
            pass
        with pytest.raises(TimeoutError), _alarm(1.0), b.run_lock("run one", poll_s=0.01):
            pass  # the same run's lock does wait


def test_a_run_waiting_for_its_lock_stops_when_asked(tmp_path):
    """``should_stop`` ends the wait for another process's run (a study asked to stop), before the
    waiting runner evaluates anything; asked once more when the lock is taken."""
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner, RunStopped

    db = tmp_path / "s.sqlite"
    config = RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1)
    with Store(db) as holder, Store(db) as store:
        runner = Runner(store, config)
        waited: list[bool] = []
        runner.on_wait = lambda: waited.append(True)
        runner.should_stop = lambda: bool(waited)  # stop once the wait has begun
        with holder.run_lock(runner.run_spec.key), pytest.raises(RunStopped, match="waiting"):
            runner.run()
        assert waited == [True] and store.list_runs() == []
        runner.should_stop = lambda: True  # the lock is free now: stopped right after taking it
        with pytest.raises(RunStopped, match="before it began"):
            runner.run()
        assert store.list_runs() == []


def test_the_default_engine_keeps_the_run_key():
    import json

    from glso.search.runner import RunConfig, Runner

    config = dict(method="random", task="flat", budget=2, seed=1, fidelity="smoke")
    plain = Runner(None, RunConfig(**config)).run_spec
    assert "engine" not in json.loads(plain.key)
    assert Runner(None, RunConfig(**config, engine="mujoco")).run_spec.key == plain.key


@pytest.mark.engine
@needs_warp
def test_a_run_on_warp_records_its_engine_and_device(tmp_path):
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    with Store(tmp_path / "w.sqlite") as store:
        config = RunConfig("random", "flat", 1, seed=0, fidelity="smoke", threads=1, engine="warp:cpu")
        result = Runner(store, config).run()
        assert result.run.engine == "warp" and '"engine":"warp"' in result.run.key
        stored = store.records(result.run.id)
    assert [r.info.get("engine") for r in stored] == ["warp:cpu"]
    assert stored[0].info["device"] == "cpu" and stored[0].reward is not None
