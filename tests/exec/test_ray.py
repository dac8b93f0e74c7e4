"""The Ray executor on a real local Ray instance (2 CPUs, localhost, no dashboard), shared by this
module's tests: a batch run gives the records of the local executor's, a worker killed mid-evaluation
has its evaluation run again by Ray, and a glso run on Ray uses exactly its budget."""

from __future__ import annotations

from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from glso.exec import ExecutorConfig, ExecutorError, make_executor  # noqa: E402
from glso.exec.local import LocalExecutor  # noqa: E402
from tests.exec.test_local import DieOnce, drain, requests  # noqa: E402
from tests.search.test_parallel import rows, stand_in_run  # noqa: E402


def test_batches_on_ray_equal_local_ones(tmp_path: Path, local_ray) -> None:
    executor = make_executor(ExecutorConfig(backend="ray", workers=2))
    assert executor.backend == "ray"
    on_ray = stand_in_run(tmp_path / "ray.sqlite", executor, parallel=2, synchronous=True, budget=8)
    with LocalExecutor(ExecutorConfig(workers=1)) as local:
        here = stand_in_run(tmp_path / "local.sqlite", local, parallel=2, synchronous=True, budget=8)
    assert rows(on_ray) == rows(here)
    assert sum(r.counted for r in on_ray) == 8


def test_a_killed_ray_worker_s_evaluation_runs_again(tmp_path: Path, local_ray, grammar) -> None:
    marker = tmp_path / "died"
    executor = make_executor(ExecutorConfig(backend="ray", workers=2))
    outcomes = drain(executor, [executor.submit(r) for r in requests(grammar, 3, DieOnce(str(marker)))])
    assert marker.exists() and sorted(outcomes) == [0, 1, 2]


def test_asynchronous_glso_on_ray_uses_exactly_its_budget(tmp_path: Path, local_ray) -> None:
    records = stand_in_run(tmp_path / "a.sqlite", None, parallel=3, budget=9, backend="ray")
    assert sum(r.counted for r in records) == 9
    assert len({r.info["ask"] for r in records}) == len(records)


def test_a_task_larger_than_every_node_is_refused(local_ray) -> None:
    with pytest.raises(ExecutorError, match="no node of the Ray cluster has that many CPUs"):
        make_executor(ExecutorConfig(backend="ray", workers=1, threads=8))
