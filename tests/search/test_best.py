"""A run's best design as files: best.json (the record's design) and best.xml (its MuJoCo model)."""

from __future__ import annotations

import json

from glso.design.design_file import load_design
from glso.records.record import best_record
from glso.records.store import Store
from glso.search.best import best_design_files
from glso.search.runner import RunConfig, Runner
from tests.study.test_merge import fake_evaluator


def test_the_best_designs_files_hold_the_runs_best_record(tmp_path):
    with Store(tmp_path / "runs.sqlite") as store:
        config = RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1)
        run = Runner(store, config, evaluator=fake_evaluator).run().run
        files = best_design_files(store, run, tmp_path / "best", video=False)
        best = best_record(store.records(run.id))
    assert files["record"] == best and files["warnings"] == []
    assert load_design(files["json"]).hash == best.design_hash
    assert json.loads(best.design_json)["hash"] == best.design_hash
    assert files["mjcf"].read_text().startswith("<mujoco")
    assert "video" not in files and "image" not in files


def test_a_run_without_evaluations_has_no_best_design_files(tmp_path):
    with Store(tmp_path / "runs.sqlite") as store:
        config = RunConfig("random", "flat", 4, seed=0, fidelity="smoke", threads=1)
        runner = Runner(store, config, evaluator=fake_evaluator)
        run, _ = runner.open()
        files = best_design_files(store, run, tmp_path / "best", video=False)
    assert files == {"warnings": ["no evaluated design to write"]}
    assert not (tmp_path / "best").exists()
