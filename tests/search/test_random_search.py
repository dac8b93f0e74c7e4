"""Random search end to end, budget accounting, the repeat cache and determinism."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from glso.design.canonical import design_hash
from glso.records.store import Store
from glso.search.runner import RunConfig, Runner


class FakeEvaluator:
    """Deterministic stand-in for glso.control.evaluate: a quarter of the designs self-collide."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def __call__(self, graph, task, fidelity, seed, threads, policy):
        h = design_hash(graph)
        self.calls.append(h)
        v = int(h[:6], 16)
        if v % 4 == 0:
            reward = 3.8 if policy == "glso" else None
            return SimpleNamespace(
                reward=reward, valid=False, reason="self_collision", physics_steps=1, inputs=None
            )
        return SimpleNamespace(
            reward=4.0 + (v % 997) / 997, valid=True, reason=None, physics_steps=7, inputs=None
        )


def run_random(db, budget, seed=0, evaluator=None, fidelity="smoke", **kw):
    with Store(db) as store:
        config = RunConfig("random", "flat", budget, seed=seed, fidelity=fidelity, threads=1)
        return Runner(store, config, evaluator=evaluator, **kw).run()


def test_random_end_to_end_smoke(tmp_path):
    result = run_random(tmp_path / "r.sqlite", budget=5)
    assert result.status == "done"
    counted = [r for r in result.records if r.counted]
    assert [r.eval_index for r in counted] == [1, 2, 3, 4, 5]
    assert all(r.valid and r.reward is not None for r in counted)
    for r in result.records:
        if not r.counted and not r.repeat:  # resampled invalid designs: recorded, not counted
            assert not r.valid and r.reward is None and r.eval_index is None
    assert result.best is not None and result.best.reward == max(r.reward for r in counted)
    evaluated = [r for r in result.records if not r.repeat]
    assert all(r.physics_steps > 0 for r in evaluated)
    assert result.records[0].rules is not None  # random designs keep their rule sequence


def test_random_accounting_and_repeat_cache(tmp_path):
    fake = FakeEvaluator()
    result = run_random(tmp_path / "r.sqlite", budget=25, evaluator=fake)
    records = result.records
    assert sum(r.counted for r in records) == 25
    assert [r.eval_index for r in records if r.counted] == list(range(1, 26))
    assert all(r.step == i for i, r in enumerate(records))
    # Every distinct design was simulated exactly once; repeats were answered from the cache.
    assert len(fake.calls) == len(set(fake.calls)) == sum(not r.repeat for r in records)
    repeats = [r for r in records if r.repeat]
    assert repeats, "uniform random derivations repeat small designs often"
    for r in repeats:
        first = records[r.repeat_of]
        assert not first.repeat and first.design_hash == r.design_hash and first.step < r.step
        assert (r.reward, r.valid, r.reason) == (first.reward, first.valid, first.reason)
        assert not r.counted and r.eval_index is None and r.physics_steps == 0
    invalid = [r for r in records if not r.valid and not r.repeat]
    assert invalid and all(not r.counted and r.reward is None for r in invalid)
    assert all(r.valid for r in records if r.counted)


def test_random_is_deterministic_per_seed(tmp_path):
    a = run_random(tmp_path / "a.sqlite", budget=10, evaluator=FakeEvaluator())
    b = run_random(tmp_path / "b.sqlite", budget=10, evaluator=FakeEvaluator())
    c = run_random(tmp_path / "c.sqlite", budget=10, seed=1, evaluator=FakeEvaluator())
    assert [r.design_hash for r in a.records] == [r.design_hash for r in b.records]
    assert [r.mppi_seed for r in a.records] == [r.mppi_seed for r in b.records]
    assert [r.design_hash for r in a.records] != [r.design_hash for r in c.records]


def test_partial_runs_continue_the_same_sequence(tmp_path):
    full = run_random(tmp_path / "full.sqlite", budget=12, evaluator=FakeEvaluator())
    db = tmp_path / "parts.sqlite"
    for _ in range(4):
        with Store(db) as store:
            Runner(
                store, RunConfig("random", "flat", 12, fidelity="smoke", threads=1), evaluator=FakeEvaluator()
            ).run(max_new=4)
    with Store(db) as store:
        run = store.list_runs()[0]
        parts = store.records(run.id)
        assert store.get_run(run.id).n_counted <= 12
    done = run_random(db, budget=12, evaluator=FakeEvaluator())
    assert done.resumed_from == len(parts)
    key = lambda r: (r.step, r.eval_index, r.design_hash, r.reward, r.counted, r.repeat, r.mppi_seed)  # noqa: E731
    assert [key(r) for r in done.records] == [key(r) for r in full.records]


def test_stall_guard(tmp_path):
    class AlwaysInvalid(FakeEvaluator):
        def __call__(self, graph, task, fidelity, seed, threads, policy):
            return SimpleNamespace(reward=None, valid=False, reason="unstable", physics_steps=1, inputs=None)

    with pytest.warns(UserWarning, match="stalled"):
        result = run_random(tmp_path / "s.sqlite", budget=3, evaluator=AlwaysInvalid(), max_stall=6)
    assert result.status == "stalled" and len(result.records) == 6 and result.n_counted == 0


def test_a_run_started_under_other_defaults_refuses_to_resume(tmp_path):
    import sqlite3

    from glso.search.base import SearchError

    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        Runner(
            store, RunConfig("random", "flat", 6, fidelity="smoke", threads=1), evaluator=FakeEvaluator()
        ).run(max_new=2)
    # As if a later glso had changed a default of the method since the run started.
    conn = sqlite3.connect(db)
    with conn:
        conn.execute("UPDATE runs SET resolved_options = ?", ('{"max_depth":7}',))
    conn.close()
    with pytest.raises(SearchError, match=r"max_depth 7 -> 40.*glso runs delete 1"):
        run_random(db, budget=6, evaluator=FakeEvaluator())
    with Store(db) as store:  # nothing was appended
        assert len(store.records(store.list_runs()[0].id)) == 2
