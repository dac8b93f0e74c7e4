"""latent-random, glso's prior-only control: glso's initial points continued to the budget, no BO."""

from __future__ import annotations

import numpy as np
import pytest

from glso.control.task import get_task
from glso.records.store import Store
from glso.search import get_method
from glso.search.base import SearchContext
from glso.search.latent_random import LatentRandom
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import FAST, FakeEvaluator, ProjectionDecoder


def run(db, grammar, method, budget, options=None, seed=4, **kw):
    with Store(db) as store:
        config = RunConfig(
            method, "flat", budget, seed=seed, fidelity="smoke", options=options or {}, threads=1
        )
        runner = Runner(
            store, config, decoder=ProjectionDecoder(grammar), model_label="proj", grammar=grammar, **kw
        )
        return runner.run()


def test_registered_like_glso():
    spec, glso = get_method("latent-random"), get_method("glso")
    assert spec.uses_model and spec.invalid_policy == glso.invalid_policy == "glso"
    assert spec.counts_invalid == glso.counts_invalid is True
    assert spec.defaults == {"bound": glso.defaults["bound"]}


def test_first_points_are_glso_initial_points_and_the_stream_continues(tmp_path, grammar):
    init = 6
    ev = FakeEvaluator()
    glso = run(tmp_path / "g.sqlite", grammar, "glso", 10, {"init": init, **FAST}, evaluator=ev)
    mine = run(tmp_path / "g.sqlite", grammar, "latent-random", 10, evaluator=FakeEvaluator())
    assert glso.run.id != mine.run.id and mine.run.series == "latent-random[proj]"
    g_init = [r for r in glso.records if r.info["phase"] == "init"]
    assert len(g_init) == init
    for a, b in zip(g_init, mine.records[:init], strict=True):
        assert np.array_equal(a.latent, b.latent)  # the same points, bit for bit
        assert (a.design_hash, a.reward, a.valid, a.mppi_seed) == (
            b.design_hash,
            b.reward,
            b.valid,
            b.mppi_seed,
        )
        assert (a.repeat, a.counted) == (b.repeat, b.counted)
    # then it goes on drawing uniformly from the whole box, where glso's BO takes over
    context = SearchContext(
        "latent-random", get_task("flat"), 4, 10, grammar, {"bound": 3.0}, ProjectionDecoder(grammar)
    )
    expected = [context.rng(k, 0).uniform(-3.0, 3.0, size=3) for k in range(len(mine.records))]
    assert all(np.array_equal(r.latent, z) for r, z in zip(mine.records, expected, strict=True))
    assert {r.info["phase"] for r in mine.records} == {"random"}
    assert not np.array_equal(mine.records[init + 1].latent, glso.records[init + 1].latent)


def test_glso_scoring_and_repeat_accounting(tmp_path, grammar):
    fake = FakeEvaluator()
    result = run(tmp_path / "g.sqlite", grammar, "latent-random", 15, evaluator=fake)
    records = result.records
    assert result.status == "done" and sum(r.counted for r in records) == 15 == fake.calls
    assert result.run.invalid_policy == "glso" and result.run.counts_invalid
    invalid = [r for r in records if not r.valid and not r.repeat]
    assert invalid and all(r.counted and r.reward == 3.8 for r in invalid)  # scored and counted
    repeats = [r for r in records if r.repeat]
    assert repeats and all(not r.counted and r.reward == records[r.repeat_of].reward for r in repeats)


def test_failed_decodes_are_counted_build_errors(tmp_path, grammar):
    from glso.search.latent_bo import DecodeError

    class Flaky(ProjectionDecoder):
        def decode(self, z):
            if z[0] > 0:
                raise DecodeError("link 2: no parent", key="bad")
            return super().decode(z)

    with Store(tmp_path / "g.sqlite") as store:
        config = RunConfig("latent-random", "flat", 6, seed=0, fidelity="smoke", threads=1)
        result = Runner(
            store,
            config,
            decoder=Flaky(grammar),
            model_label="proj",
            grammar=grammar,
            evaluator=FakeEvaluator(),
        ).run()
    errors = [r for r in result.records if r.reason == "build_error"]
    assert errors and all(r.reward == 3.8 and not r.valid for r in errors)
    assert "no parent" in errors[0].info["error"]


def test_restore_continues_the_same_stream(grammar):
    context = SearchContext(
        "latent-random", get_task("flat"), 1, 5, grammar, {"bound": 2.0}, ProjectionDecoder(grammar)
    )
    a = LatentRandom(context)
    first = [a.ask().latent for _ in range(1)]
    a.n_told = 3
    b = LatentRandom(context)
    b.n_told = 3
    assert np.array_equal(a.ask().latent, b.ask().latent) and np.all(np.abs(first[0]) <= 2.0)


def test_bad_bound_and_missing_decoder(grammar):
    from glso.search.base import SearchError

    spec = get_method("latent-random")
    with pytest.raises(SearchError, match=r"option 'latent-random.bound': must be a finite number > 0"):
        spec.build(
            SearchContext(
                "latent-random", get_task("flat"), 0, 5, grammar, {"bound": 0.0}, ProjectionDecoder(grammar)
            )
        )
    with pytest.raises(SearchError, match="latent decoder"):
        spec.build(SearchContext("latent-random", get_task("flat"), 0, 5, grammar, {"bound": 3.0}, None))


def test_optimize_and_study_command_lines(tmp_path, capsys):
    from glso.cli import main

    db = tmp_path / "s.sqlite"
    main(["optimize", "--method", "latent-random", "--model", "toy:3", "--task", "flat", "--budget", "3",
          "--seed", "0", "--fidelity", "smoke", "--threads", "1", "--no-video", "--db", str(db)])  # fmt: skip
    assert "run 1 done: 3/3 evaluations" in capsys.readouterr().out
    main(["study", "--tasks", "flat", "--methods", "random,latent-random", "--seeds", "2", "--budget", "3",
          "--fidelity", "smoke", "--model", "toy:3", "--threads", "1", "--db", str(db)])  # fmt: skip
    with Store(db, create=False) as store:
        runs = store.list_runs()
    mine = [r for r in runs if r.method == "latent-random"]
    assert len(runs) == 4 and {r.seed for r in mine} == {0, 1} and all(r.status == "done" for r in runs)
    assert all(r.series == "latent-random[toy:3]" for r in mine)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["optimize", "--method", "latent-random", "--model", "toy:3", "--task", "flat", "--budget", "3",
              "--init", "2", "--fidelity", "smoke", "--db", str(db)])  # fmt: skip
    assert (
        exit_info.value.code == 2
        and "--init applies to glso, glso-turbo, not latent-random" in capsys.readouterr().err
    )
