"""The parallel runner (``glso.search.parallel``): ``--parallel 1`` is the sequential run bit for bit,
batches are reproducible whatever the workers, asynchronous runs end with exactly their budget, every
method proposes something else with evaluations pending, and a killed driver re-issues what was out."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from glso.exec import Executor, ExecutorConfig, Submission, run_request
from glso.exec.local import LocalExecutor
from glso.exec.standin import StandInEvaluator
from glso.records.store import Store
from glso.search.base import SearchContext, ask_index
from glso.search.registry import get_method
from glso.search.runner import RunConfig, Runner, SearchError

REFERENCE = Path(__file__).with_name("parallel1_reference.json")
#: a small glso (toy decoder): few initial points, cheap acquisition maximisation
GLSO_OPTIONS = {"init": 3, "explore_every": 4, "n_warmup": 300, "n_starts": 2, "gp_restarts": 1, "gp_scan": 8}
FIELDS = "step eval_index design_hash reward valid reason repeat repeat_of counted mppi_seed threads info"


def rows(records) -> list[dict]:
    out = []
    for r in records:
        row = {f: getattr(r, f) for f in FIELDS.split()}
        row["latent"] = None if r.latent is None else [float(v) for v in r.latent]
        out.append(row)
    return out


def stand_in_run(db: Path, executor=None, **config) -> list:
    settings = {
        "method": "glso",
        "task": "flat",
        "budget": 10,
        "seed": 5,
        "fidelity": "smoke",
        "model": "toy:4",
        "options": dict(GLSO_OPTIONS),
        "threads": 1,
    } | config
    with Store(db) as store:
        runner = Runner(store, RunConfig(**settings), evaluator=StandInEvaluator(), executor=executor)
        return runner.run().records


def test_parallel_1_is_the_sequential_run_of_main(tmp_path: Path) -> None:
    """The reference was made by glso before the parallel runner existed (its ``made_with``)."""
    reference = json.loads(REFERENCE.read_text())
    options = {"init": 4, "explore_every": 4}
    config = RunConfig("glso", "flat", 14, 3, "smoke", "toy", options, threads=1, parallel=1)
    with Store(tmp_path / "p1.sqlite") as store:
        runner = Runner(store, config)
        assert runner.run_spec.key == reference["key"]
        runner.run()
        exported = json.loads(store.export(1, "json"))["evaluations"]
    keep = sorted(reference["records"][0])
    assert [{k: e[k] for k in keep} for e in exported] == reference["records"]


def test_synchronous_batches_do_not_depend_on_the_workers(tmp_path: Path) -> None:
    one = LocalExecutor(ExecutorConfig(workers=1))
    three = LocalExecutor(ExecutorConfig(workers=3))
    try:
        a = stand_in_run(tmp_path / "a.sqlite", one, parallel=3, synchronous=True)
        b = stand_in_run(tmp_path / "b.sqlite", three, parallel=3, synchronous=True)
    finally:
        one.shutdown()
        three.shutdown()
    assert rows(a) == rows(b)
    assert sum(r.counted for r in a) == 10
    assert [ask_index(r) for r in a] == [r.step for r in a]  # batches are written in ask order
    assert [r.info["told"] for r in a[:3]] == [0, 0, 0]  # the first batch was asked for at once


def test_asynchronous_run_uses_exactly_its_budget(tmp_path: Path) -> None:
    with LocalExecutor(ExecutorConfig(workers=4)) as executor:
        records = stand_in_run(tmp_path / "async.sqlite", executor, parallel=4, budget=12)
    assert sum(r.counted for r in records) == 12
    assert [r.step for r in records] == list(range(len(records)))
    asks = sorted(ask_index(r) for r in records)
    assert asks == list(range(len(records)))  # every ask recorded once
    evaluated = [r.design_hash for r in records if not r.repeat]
    assert len(evaluated) == len(set(evaluated))  # no design simulated twice
    with sqlite3.connect(tmp_path / "async.sqlite") as conn:
        assert conn.execute("SELECT COUNT(*) FROM pending").fetchone()[0] == 0
        key = json.loads(conn.execute("SELECT key FROM runs").fetchone()[0])
    assert key["options"]["parallel"] == 4


def test_random_search_in_parallel_resamples_to_its_budget(tmp_path: Path) -> None:
    with LocalExecutor(ExecutorConfig(workers=2)) as executor:
        records = stand_in_run(
            tmp_path / "r.sqlite", executor, method="random", model=None, options={}, parallel=3, budget=6
        )
    assert sum(r.counted for r in records) == 6
    assert len({r.mppi_seed for r in records}) == len(records)


class InOrder(Executor):
    """Evaluates each request when it is submitted, in this process; ``wait`` hands back the oldest
    submission only, so completion is in ask order whatever the machine's speed or load. Keeps the
    number of evaluations in flight at every ``wait``."""

    backend = "in-order"

    def __init__(self) -> None:
        self.in_flight: list[int] = []

    def submit(self, request) -> Submission:
        return Submission(request, run_request(request))

    def wait(self, submissions, timeout=None) -> list[Submission]:
        self.in_flight.append(len(submissions))
        return [min(submissions, key=lambda s: s.key)]

    def outcome(self, submission):
        return submission.handle

    def cancel(self, submission) -> None:
        pass


def test_a_repeat_waiting_for_a_pending_evaluation_leaves_no_worker_idle(tmp_path: Path) -> None:
    """latent-random on the toy decoder proposes one design often, so repeats of a design whose
    evaluation is still out come up: each waits for that evaluation without taking a slot, so Q
    evaluations stay in flight until the budget's last ones (what made benchmarks/scaling.py's
    Q >= 4 runs take one extra round)."""
    executor = InOrder()
    q, budget = 4, 24
    records = stand_in_run(
        tmp_path / "w.sqlite", executor, method="latent-random", options={}, parallel=q, budget=budget, seed=0
    )
    assert sum(r.counted for r in records) == budget
    by_step = {r.step: r for r in records}
    waited = [r for r in records if r.repeat and by_step[r.repeat_of].step >= r.info["told"]]
    assert waited  # asked while the evaluation of its design was out
    assert executor.in_flight[: budget - q] == [q] * (budget - q)  # every wait but the last ones: Q out
    assert max(executor.in_flight) == q
    evaluated = [r.design_hash for r in records if not r.repeat]
    assert len(evaluated) == len(set(evaluated))  # none simulated twice


PENDING_OPTIONS = {
    "random": {},
    "ga": {},
    "mcts": {},
    "ghs": {"num_iterations": 40, "num_samples": 4, "opt_iter": 5},
    "latent-random": {},
    "glso": GLSO_OPTIONS,
    "glso-turbo": {"init": 3, "raw_samples": 48, "n_starts": 2, "mc_samples": 32},
}


@pytest.mark.parametrize("method", sorted(PENDING_OPTIONS))
def test_two_asks_before_a_tell_propose_different_designs(method: str, grammar, one_torch_thread) -> None:
    from glso.control.task import get_task
    from glso.search.latent_bo import ToyDecoder
    from glso.search.runner import describe_candidate

    spec = get_method(method)
    decoder = ToyDecoder(grammar, latent_dim=4) if spec.uses_model else None
    context = SearchContext(
        method, get_task("flat"), 7, 20, grammar, spec.resolve_options(PENDING_OPTIONS[method]), decoder, 2
    )
    searcher = spec.build(context)
    first = searcher.ask()
    searcher.add_pending(first, describe_candidate(first, grammar)[1])
    second = searcher.ask()
    assert searcher.n_asked == 1 and len(searcher.in_flight) == 1
    if spec.uses_model:
        assert not np.array_equal(first.latent, second.latent)
    else:
        assert describe_candidate(first, grammar)[1] != describe_candidate(second, grammar)[1]


def test_glso_conditions_on_pending_points_and_excludes_their_designs(grammar, one_torch_thread) -> None:
    """An EI step with a point pending: the GP believes it at its mean (no EI left there), and the
    design proposed is neither evaluated nor pending."""
    from glso.control.task import get_task
    from glso.search.base import Record
    from glso.search.latent_bo import ToyDecoder
    from glso.search.runner import describe_candidate

    spec = get_method("glso")
    options = spec.resolve_options(GLSO_OPTIONS | {"explore_every": 0})
    decoder = ToyDecoder(grammar, latent_dim=4)
    context = SearchContext("glso", get_task("flat"), 2, 30, grammar, options, decoder, 3)
    searcher = spec.build(context)
    rng = np.random.default_rng(0)
    for step in range(6):  # six evaluated points: the initial three, then EI steps
        z = rng.uniform(-3, 3, size=4)
        digest = describe_candidate(decode(decoder, z), grammar)[1]
        record = Record(
            step, step + 1, z, "{}", digest, float(4 + z[0]), True, None, 0.0, 0, False, None, True, 0, 1
        )
        searcher.tell(record)
    first = searcher.ask()
    assert first.info["phase"] == "ei" and "pending" not in first.info
    first_hash = describe_candidate(first, grammar)[1]
    searcher.add_pending(first, first_hash)
    second = searcher.ask()
    assert second.info["pending"] == 1
    second_hash = describe_candidate(second, grammar)[1]
    assert second_hash != first_hash and second_hash not in searcher.seen
    assert not np.allclose(first.latent, second.latent)


def decode(decoder, z):
    from glso.search.base import Candidate

    return Candidate(decoder.decode(z), latent=z)


def test_parallel_options_are_checked(tmp_path: Path) -> None:
    with pytest.raises(SearchError, match="synchronous goes with parallel"):
        Runner(None, RunConfig("random", "flat", 3, synchronous=True))
    with pytest.raises(SearchError, match="parallel must be a positive integer"):
        Runner(None, RunConfig("random", "flat", 3, parallel=0))
    from glso.exec import ExecutorError

    with pytest.raises(ExecutorError, match="--address goes with --backend ray"):
        Runner(None, RunConfig("random", "flat", 3, parallel=2, address="127.0.0.1:6379"))
    with pytest.raises(ExecutorError, match="--backend slurm"):
        Runner(None, RunConfig("random", "flat", 3, parallel=2, backend="slurm"))


# -- a driver killed with SIGKILL while evaluations are out --------------------------------------------

KILL_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    from glso.exec.standin import StandInEvaluator
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    db, kill_after, synchronous = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "sync"
    options = {options}
    config = RunConfig("glso", "flat", 12, seed=4, fidelity="smoke", model="toy:4", options=options,
                       threads=1, parallel=3, synchronous=synchronous)

    def on_record(record, n_counted, best):
        if kill_after and n_counted >= kill_after:
            os.kill(os.getpid(), signal.SIGKILL)  # the driver dies with evaluations in flight

    if __name__ == "__main__":  # (the local executor's spawned workers import this file too)
        with Store(db) as store:
            Runner(store, config, evaluator=StandInEvaluator(0.2), on_record=on_record).run()
    """
).replace("{options}", repr(GLSO_OPTIONS))


def run_script(tmp_path: Path, db: Path, kill_after: int, mode: str) -> int:
    script = tmp_path / "driver.py"
    script.write_text(KILL_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2] / "src"))
    proc = subprocess.run(
        [sys.executable, str(script), str(db), str(kill_after), mode],
        env=env,
        capture_output=True,
        timeout=300,
    )
    return proc.returncode


@pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals")
@pytest.mark.parametrize("mode", ["async", "sync"])
def test_killed_driver_resumes_and_reissues_what_was_in_flight(tmp_path: Path, mode: str) -> None:
    db = tmp_path / "kill.sqlite"
    assert run_script(tmp_path, db, 5, mode) == -signal.SIGKILL
    with sqlite3.connect(db) as conn:
        pending = {ask: json.loads(text) for ask, text in conn.execute("SELECT ask, candidate FROM pending")}
        before = conn.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    assert pending  # evaluations were out when it died
    start = time.monotonic()
    assert run_script(tmp_path, db, 0, mode) == 0
    assert time.monotonic() - start < 300
    with Store(db) as store:
        records = store.records(1)
        assert store.pending(1) == {}
    assert len(records) > before
    assert sum(r.counted for r in records) == 12
    assert sorted(ask_index(r) for r in records) == list(range(len(records)))
    by_ask = {ask_index(r): r for r in records}
    for ask, payload in pending.items():  # re-issued as they were asked, not asked anew
        record = by_ask[ask]
        assert record.design_json == payload["design"]
        assert [float(v) for v in record.latent] == payload["latent"]
    if mode == "sync":  # and the batches are those of a run that was never killed
        uninterrupted = tmp_path / "whole.sqlite"
        assert run_script(tmp_path, uninterrupted, 0, mode) == 0
        with Store(uninterrupted) as store:
            assert rows(store.records(1)) == rows(records)
