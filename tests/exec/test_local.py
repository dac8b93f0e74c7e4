"""The local executor: outcomes of a stand-in evaluator, and an evaluation whose worker process was
killed mid-evaluation runs again (the pool is rebuilt)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest

from glso.control.task import get_task
from glso.exec import EvalRequest, ExecutorConfig, ExecutorError, make_executor
from glso.exec.standin import StandInEvaluator
from glso.grammar.derive import random_derivation


@dataclass(frozen=True)
class DieOnce:
    """Kills its worker process the first time it is called (a marker file remembers), then answers
    as the stand-in does."""

    marker: str

    def __call__(self, *args):
        if not os.path.exists(self.marker):
            Path(self.marker).write_text(str(os.getpid()))
            os._exit(9)  # the worker dies mid-evaluation
        return StandInEvaluator()(*args)


def requests(grammar, n: int, evaluator) -> list[EvalRequest]:
    import random

    task = get_task("flat")
    out = []
    for k in range(n):
        graph = random_derivation(grammar, random.Random(k)).graph
        out.append(EvalRequest(k, graph, task, "smoke", 100 + k, 1, "glso", 2, evaluator))
    return out


def drain(executor, submissions) -> dict[int, object]:
    outcomes = {}
    left = list(submissions)
    while left:
        for s in executor.wait(left):
            outcomes[s.key] = executor.outcome(s)
        left = [s for s in left if s.key not in outcomes]
    return outcomes


def test_a_killed_worker_s_evaluation_runs_again(tmp_path: Path, grammar) -> None:
    marker = tmp_path / "died"
    with make_executor(ExecutorConfig(workers=2)) as executor:
        items = requests(grammar, 4, DieOnce(str(marker)))
        outcomes = drain(executor, [executor.submit(r) for r in items])
    assert marker.exists()
    assert sorted(outcomes) == [0, 1, 2, 3]
    expected = [StandInEvaluator()(r.graph, r.task, "smoke", r.seed, 1, "glso").reward for r in items]
    assert [outcomes[k].reward for k in range(4)] == expected
    assert int(marker.read_text()) not in {int(o.worker.split(":")[1]) for o in outcomes.values()}


def test_backend_and_address_are_checked() -> None:
    with pytest.raises(ExecutorError, match="--address goes with --backend ray"):
        ExecutorConfig(backend="local", address="10.0.0.1:6379")
    with pytest.raises(ExecutorError, match="--backend dask: expected one of local, ray"):
        ExecutorConfig(backend="dask")
    with pytest.raises(ExecutorError, match="workers must be at least 1"):
        ExecutorConfig(workers=0)
