"""``search_into``: one run against a database file, as glso optimize runs it."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from glso.errors import GlsoError
from glso.search.runner import RunConfig
from glso.search.session import search_into


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    return SimpleNamespace(reward=4.5, valid=True, reason=None, physics_steps=3, inputs=None)


def test_search_into_starts_resumes_and_writes_the_best_design(tmp_path, monkeypatch):
    import glso.search.runner as runner

    monkeypatch.setattr(runner, "default_evaluator", fake_evaluator)
    db = tmp_path / "runs" / "r.sqlite"
    opened = []
    config = RunConfig("random", "flat", 3, seed=0, fidelity="smoke", threads=1)
    outcome = search_into(db, config, video=False, on_open=lambda run, done, new: opened.append((done, new)))
    assert opened == [(0, True)] and outcome.run.n_counted == 3 and outcome.result.status == "done"
    assert outcome.out_dir == db.parent / outcome.run.label and (outcome.out_dir / "best.json").exists()
    again = search_into(db, config, video=False, on_open=lambda run, done, new: opened.append((done, new)))
    assert opened[-1] == (3, False) and again.run.id == outcome.run.id


def test_search_into_checks_the_settings_before_the_database(tmp_path):
    db = tmp_path / "r.sqlite"
    with pytest.raises(GlsoError, match=r"^budget must be at least 1") as exc:
        search_into(db, RunConfig("random", "flat", 0, fidelity="smoke"))
    assert exc.value.fields == ("budget",) and not db.exists()
    with pytest.raises(GlsoError, match=r"^max_stall must be at least 1"):
        search_into(db, RunConfig("random", "flat", 2, fidelity="smoke"), max_stall=0)
    assert not db.exists()
