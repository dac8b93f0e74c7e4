"""A study on a real local Ray instance (``run_study(..., backend="ray")``, ``glso study --backend
ray``): the runs' records are those of the local study, a stop ends every run after its next record
and a rerun resumes them, and ``--address`` without ``--backend ray`` is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from glso.cli import main  # noqa: E402
from glso.records.store import Store  # noqa: E402
from glso.study import build_jobs  # noqa: E402
from glso.study.execute import StudyStop, run_study  # noqa: E402

SETS = {"glso": {"init": 2, "n_warmup": 200, "n_starts": 2, "gp_restarts": 1, "gp_scan": 8}}


def records_of(db: Path) -> dict[str, list[tuple]]:
    # Keyed by the label without its "run<id>-" prefix: run ids are given in the order runs start,
    # which on two workers is the order the scheduler happens to pick, not the job order.
    with Store(db) as store:
        return {
            run.label.split("-", 1)[1]: [
                (r.step, r.design_hash, r.reward, r.mppi_seed, r.threads, r.repeat, r.counted)
                for r in store.records(run.id)
            ]
            for run in store.list_runs()
        }


def test_a_study_on_ray_stops_resumes_and_equals_the_local_study(tmp_path: Path, local_ray) -> None:
    grid = {"tasks": ["flat"], "methods": ["random", "glso"], "seeds": [0, 1], "budget": 3}

    def jobs(db: Path):
        return build_jobs(**grid, fidelity="smoke", db=db, model="toy", threads=1, sets=SETS)

    local = tmp_path / "local.sqlite"
    run_study(jobs(local), 1)
    on_ray = tmp_path / "ray.sqlite"
    stop = StudyStop()

    def on_event(index, kind, *values) -> None:
        if kind == "record":
            stop.request("test")  # as SIGTERM or --stop-after do

    stopped = run_study(jobs(on_ray), 2, on_event, stop=stop, backend="ray")
    assert stopped and {o["status"] for o in stopped} <= {"stopped", "done"}
    assert "stopped" in {o["status"] for o in stopped}
    finished = run_study(jobs(on_ray), 2, backend="ray")
    assert {o["status"] for o in finished} == {"done"}
    assert records_of(on_ray) == records_of(local)


def test_address_without_ray_is_refused(tmp_path: Path, capsys) -> None:
    db = tmp_path / "s.sqlite"
    with pytest.raises(SystemExit) as exit_info:
        main(["study", "--tasks", "flat", "--methods", "random", "--seeds", "1", "--budget", "1",
              "--db", str(db), "--address", "127.0.0.1:6379"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and err == [
        "error: --address goes with --backend ray (a Ray cluster's address)"
    ]
    assert not db.exists()


def test_a_study_takes_a_stand_in_evaluator_locally_and_on_ray(tmp_path: Path, local_ray) -> None:
    """``run_study(..., evaluator=...)`` (what benchmarks/scaling.py times): every run evaluates with
    it, in this process, in worker processes and on Ray, and all three give the same records."""
    from glso.exec.standin import StandInEvaluator

    grid = {"tasks": ["flat"], "methods": ["random"], "seeds": [0, 1], "budget": 3}
    evaluator = StandInEvaluator()
    dbs = {}
    for name, workers, backend in [("here", 1, "local"), ("processes", 2, "local"), ("ray", 2, "ray")]:
        dbs[name] = tmp_path / f"{name}.sqlite"
        jobs = build_jobs(**grid, fidelity="smoke", db=dbs[name], threads=1)
        outcomes = run_study(jobs, workers, backend=backend, evaluator=evaluator)
        assert {o["status"] for o in outcomes} == {"done"}, (name, [o.get("error") for o in outcomes])
    assert records_of(dbs["here"]) == records_of(dbs["processes"]) == records_of(dbs["ray"])
    with Store(dbs["ray"]) as store:
        records = [r for run in store.list_runs() for r in store.records(run.id)]
    assert all(r.physics_steps == 0 and 3.0 <= r.reward <= 6.001 for r in records)  # the stand-in's
