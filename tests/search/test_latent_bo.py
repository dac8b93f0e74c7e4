"""GLSO's BO as a searcher: schedule, bounds, accounting under the GLSO invalid policy, restore."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from glso.control.task import get_task
from glso.design.canonical import design_hash
from glso.records.store import Store
from glso.search.base import LatentDecoder, SearchContext
from glso.search.latent_bo import LatentBO, ToyDecoder, resolve_decoder
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import FAST, FakeEvaluator, ProjectionDecoder


def run_bo(db, grammar, budget, options, evaluator=None, decoder=None, **kw):
    with Store(db) as store:
        config = RunConfig("glso", "flat", budget, seed=2, fidelity="smoke", options=options, threads=1)
        runner = Runner(
            store,
            config,
            decoder=decoder or ProjectionDecoder(grammar),
            model_label="proj",
            evaluator=evaluator,
            grammar=grammar,
            **kw,
        )
        return runner.run()


def test_fake_decoder_satisfies_the_protocol(grammar):
    assert isinstance(ProjectionDecoder(grammar), LatentDecoder)
    assert isinstance(ToyDecoder(grammar), LatentDecoder)


def test_glso_end_to_end_smoke(tmp_path, grammar):
    result = run_bo(tmp_path / "g.sqlite", grammar, budget=7, options={"init": 4, **FAST})
    assert result.status == "done" and result.n_counted == 7
    assert result.run.invalid_policy == "glso" and result.run.model == "proj"
    phases = [r.info["phase"] for r in result.records]
    assert phases[:4] == ["init"] * 4 and set(phases[4:]) <= {"ei", "explore"}
    for r in result.records:
        assert r.latent.shape == (3,) and np.all(np.abs(r.latent) <= 3.0)
        assert r.reward is not None
        if not r.valid and not r.repeat:  # GLSO scores invalid designs and counts them
            assert r.counted and r.reward == {"self_collision": 3.8, "unstable": 4.0}[r.reason]


def test_glso_accounting_counts_invalid_not_repeats(tmp_path, grammar):
    fake = FakeEvaluator()
    result = run_bo(tmp_path / "g.sqlite", grammar, budget=12, options={"init": 6, **FAST}, evaluator=fake)
    records = result.records
    assert sum(r.counted for r in records) == 12 and fake.calls == 12
    assert [r.eval_index for r in records if r.counted] == list(range(1, 13))
    assert all(r.counted for r in records if not r.repeat)
    assert any(not r.valid for r in records if r.counted)
    for r in records:
        if r.repeat:
            assert not r.counted and records[r.repeat_of].design_hash == r.design_hash
            assert r.reward == records[r.repeat_of].reward


def test_schedule_and_domain_reduction(grammar):
    context = SearchContext(
        "glso",
        get_task("flat"),
        0,
        100,
        grammar,
        {"init": 5, "explore_every": 10},
        ProjectionDecoder(grammar),
    )
    bo = LatentBO(context)
    phases = [bo.phase(s) for s in range(40)]
    assert phases[:5] == ["init"] * 5
    explore = [s for s, p in enumerate(phases) if p == "explore"]
    assert explore == [14, 24, 34]  # (i + 1) % 10 == 0 for iteration i = step - init
    # Bounds stay at +-3 during the initial points and shrink after each later iteration.
    rng = np.random.default_rng(0)
    for step in range(12):
        r_before = bo.reduction.r.copy()
        z = rng.uniform(-3, 3, 3) if step < 5 else rng.uniform(bo.bounds[:, 0], bo.bounds[:, 1])
        bo.tell(
            SimpleNamespace(step=step, latent=z, reward=float(rng.uniform(3.8, 4.5)), repeat=False, info={})
        )
        if step < 5:
            assert np.array_equal(bo.bounds, np.tile([-3.0, 3.0], (3, 1)))
            assert np.array_equal(bo.reduction.r, r_before)
        else:
            assert np.all(bo.reduction.r < r_before)
            assert np.all(bo.bounds >= -3) and np.all(bo.bounds <= 3)
    incumbent = bo.x[int(np.argmax(bo.y))]
    assert np.all((bo.bounds[:, 0] <= incumbent) & (incumbent <= bo.bounds[:, 1]))
    off = LatentBO(
        SearchContext(
            "glso",
            get_task("flat"),
            0,
            100,
            grammar,
            {"init": 1, "domain_reduction": False},
            ProjectionDecoder(grammar),
        )
    )
    for step in range(4):
        off.tell(SimpleNamespace(step=step, latent=np.zeros(3), reward=4.0, repeat=False, info={}))
    assert off.reduction is None and np.array_equal(off.bounds, np.tile([-3.0, 3.0], (3, 1)))


@pytest.mark.parametrize("restart", [0, 4])
def test_window_restarts_after_consecutive_repeats(grammar, restart):
    context = SearchContext(
        "glso",
        get_task("flat"),
        0,
        100,
        grammar,
        {"init": 2, "repeat_restart": restart},
        ProjectionDecoder(grammar),
    )
    bo = LatentBO(context)
    rng = np.random.default_rng(1)
    widths = []
    for step in range(40):
        repeat = step >= 20  # a window that has collapsed: every proposal is a repeat
        bo.tell(
            SimpleNamespace(step=step, latent=rng.uniform(-0.1, 0.1, 3), reward=4.0, repeat=repeat, info={})
        )
        widths.append(float(np.mean(bo.bounds[:, 1] - bo.bounds[:, 0])))
    if restart == 0:  # GLSO: the window only ever shrinks
        assert all(b <= a + 1e-12 for a, b in itertools.pairwise(widths))
        assert bo.restarts == 0
    else:  # restarted after every 4 repeats in a row: 20 repeats, 5 restarts
        assert bo.restarts == 5
        assert widths[23] > widths[22] and widths[23] > 4.0
        assert widths[19] < 1.0


def test_restore_equals_incremental_state(tmp_path, grammar):
    result = run_bo(
        tmp_path / "g.sqlite", grammar, budget=9, options={"init": 3, **FAST}, evaluator=FakeEvaluator()
    )
    context = SearchContext(
        "glso", get_task("flat"), 2, 9, grammar, {"init": 3, **FAST}, ProjectionDecoder(grammar)
    )
    fresh = LatentBO(context)
    fresh.restore(result.records[:-1])
    again = fresh.ask()  # re-asks the last step exactly
    assert np.array_equal(again.latent, result.records[-1].latent)


def test_no_domain_reduction_option_changes_identity(tmp_path, grammar):
    a = run_bo(
        tmp_path / "g.sqlite", grammar, budget=3, options={"init": 3, **FAST}, evaluator=FakeEvaluator()
    )
    b = run_bo(
        tmp_path / "g.sqlite",
        grammar,
        budget=3,
        options={"init": 3, "domain_reduction": False, **FAST},
        evaluator=FakeEvaluator(),
    )
    assert a.run.id != b.run.id and b.run.options["domain_reduction"] is False


def test_resolve_decoder(grammar):
    decoder, label, path = resolve_decoder("toy:5", grammar)
    assert decoder.latent_dim == 5 and label == "toy:5" and path is None
    z = np.full(5, 0.3)
    assert design_hash(decoder.decode(z)) == design_hash(decoder.decode(z + 1e-6))
    with pytest.raises(Exception, match="no such model"):
        resolve_decoder("missing-model.pt", grammar)
    with pytest.raises(Exception, match="toy:DIM"):
        resolve_decoder("toy:x", grammar)


def test_failed_decodes_are_counted_build_errors(tmp_path, grammar):
    from glso.search.latent_bo import DecodeError

    class Flaky(ProjectionDecoder):
        def decode(self, z):
            if z[0] > 0:
                raise DecodeError("link 3: parent 7 must be an earlier link", key=f"bad{int(z[1] > 0)}")
            return super().decode(z)

    result = run_bo(
        tmp_path / "g.sqlite",
        grammar,
        budget=8,
        options={"init": 8},
        evaluator=FakeEvaluator(),
        decoder=Flaky(grammar),
    )
    errors = [r for r in result.records if r.reason == "build_error"]
    assert errors and all(r.reward == 3.8 and not r.valid for r in errors)
    assert all(r.counted for r in errors if not r.repeat)
    assert len({r.design_hash for r in errors}) <= 2  # keyed on the decoded tree: repeats are cached
    assert "parent 7" in errors[0].info["error"]


def test_repeat_restart_is_a_glso_option():
    from glso.search import get_method
    from glso.search.latent_bo import DEFAULT_REPEAT_RESTART

    spec = get_method("glso")
    assert spec.defaults["repeat_restart"] == DEFAULT_REPEAT_RESTART == 25
    assert spec.resolve_options({"repeat_restart": 0})["repeat_restart"] == 0
    assert spec.changed_options(spec.resolve_options({})) == {}  # default runs keep their identity


def test_gp_warm_fits_in_full_every_kth_iteration_and_resumes_exactly(tmp_path, grammar):
    options = {"init": 3, "gp_warm": 3, "explore_every": 0, **FAST}
    result = run_bo(tmp_path / "g.sqlite", grammar, budget=10, options=options, evaluator=FakeEvaluator())
    fits = {r.step: r.info["gp_fit"] for r in result.records if r.info["phase"] == "ei"}
    # every 3rd iteration fits in full; the others warm-start (or fall back to a full fit when the
    # optimum has left the warm range, as it can with a handful of points)
    assert all(fit == "full" for step, fit in fits.items() if (step - 3) % 3 == 0)
    assert "warm" in fits.values() and set(fits.values()) == {"full", "warm"}
    assert all("lengthscale" in r.info for r in result.records if r.info["phase"] == "ei")
    # a searcher rebuilt from the stored records warm-starts from the same length scale
    context = SearchContext("glso", get_task("flat"), 2, 10, grammar, options, ProjectionDecoder(grammar))
    fresh = LatentBO(context)
    fresh.restore(result.records[:-1])
    assert np.array_equal(fresh.ask().latent, result.records[-1].latent)


def test_runs_stored_before_an_option_existed_resume_with_its_compatible_value(tmp_path, grammar):
    import json

    db = tmp_path / "g.sqlite"
    first = run_bo(db, grammar, budget=4, options={"init": 3, **FAST}, evaluator=FakeEvaluator())
    with Store(db) as store:  # as a run stored by a glso without gp_warm, unfinished
        resolved = dict(first.run.resolved_options)
        del resolved["gp_warm"]
        store.conn.execute(
            "UPDATE runs SET resolved_options = ?, status = 'running'", (json.dumps(resolved),)
        )
        store.conn.execute("DELETE FROM evaluations WHERE step >= 3")
    again = run_bo(db, grammar, budget=4, options={"init": 3, **FAST}, evaluator=FakeEvaluator())
    assert again.run.id == first.run.id and again.status == "done"
    assert [r.latent.tolist() for r in again.records] == [r.latent.tolist() for r in first.records]
    with Store(db) as store:  # a value that does not reproduce the old behaviour still refuses
        resolved["gp_scan"] = 0
        store.conn.execute(
            "UPDATE runs SET resolved_options = ?, status = 'running'", (json.dumps(resolved),)
        )
    with pytest.raises(Exception, match="gp_scan 0 -> 32"):
        run_bo(db, grammar, budget=4, options={"init": 3, **FAST}, evaluator=FakeEvaluator())


def test_ranked_acquisition_points_leave_the_maximum_unchanged():
    import torch

    from glso.search.latent_bo import maximize_acquisition

    def acq(x):  # one bump at 0.3 in every dimension
        return -((x - 0.3) ** 2).sum(dim=-1)

    bounds = np.tile([-1.0, 1.0], (3, 1))
    plain = maximize_acquisition(acq, bounds, np.random.default_rng(4), 200, 3)
    ranked: list = []
    again = maximize_acquisition(acq, bounds, np.random.default_rng(4), 200, 3, ranked=ranked)
    assert np.array_equal(plain[0], again[0]) and plain[1] == again[1]
    assert np.array_equal(ranked[0][0], plain[0]) and len(ranked) >= 200
    values = [v for _, v in ranked]
    assert values == sorted(values, reverse=True)
    best = acq(torch.as_tensor(np.stack([x for x, _ in ranked[:5]]))).numpy()
    assert np.allclose(best, values[:5])


@pytest.mark.parametrize("limit", [1, 5, 30])
def test_a_rank_limit_keeps_the_same_first_points(limit):
    from glso.search.latent_bo import maximize_acquisition

    def acq(x):  # flat (tied at 0) outside a bump at 0.3, so the cut falls among ties
        return (0.4 - ((x - 0.3) ** 2).sum(dim=-1)).clamp_min(0.0)

    bounds = np.tile([-1.0, 1.0], (3, 1))
    full: list = []
    maximize_acquisition(acq, bounds, np.random.default_rng(5), 300, 3, ranked=full)
    assert sum(v == 0.0 for _, v in full) > limit  # ties at the cut for every limit
    short: list = []
    maximize_acquisition(acq, bounds, np.random.default_rng(5), 300, 3, ranked=short, rank_limit=limit)
    assert len(short) == limit
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(short, full[:limit], strict=True))
    nonzero = sum(v > 0.0 for _, v in full)
    tied: list = []  # a limit that cuts into the zeros: the zeros come in the same (index) order
    rng = np.random.default_rng(5)
    maximize_acquisition(acq, bounds, rng, 300, 3, ranked=tied, rank_limit=nonzero + limit)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(tied, full[: nonzero + limit], strict=True))


def test_novel_tries_takes_the_best_new_design_and_resumes_exactly(tmp_path, grammar):
    base = {"init": 3, "explore_every": 0, **FAST}
    decoder = ProjectionDecoder(grammar, levels=3)  # few designs: EI maxima often decode to a seen one
    plain = run_bo(tmp_path / "a.sqlite", grammar, 12, base, FakeEvaluator(), decoder=decoder, max_stall=200)
    novel_options = {**base, "novel_tries": 30}
    novel = run_bo(
        tmp_path / "b.sqlite", grammar, 12, novel_options, FakeEvaluator(), decoder=decoder, max_stall=200
    )
    assert novel.run.options["novel_tries"] == 30  # a changed option: its own run
    ei = [r for r in novel.records if r.info.get("phase") == "ei"]
    assert ei and all("novel" in r.info for r in ei)
    assert all(not r.repeat for r in ei if r.info["novel"] >= 0)  # a new design whenever one was found
    assert any(r.info["novel"] > 0 for r in ei)  # ... below the EI maximum at least once
    assert sum(r.repeat for r in novel.records) < sum(r.repeat for r in plain.records)
    assert all("novel" not in r.info for r in plain.records)  # off by default: GLSO's EI maximum
    context = SearchContext("glso", get_task("flat"), 2, 12, grammar, novel_options, decoder)
    fresh = LatentBO(context)
    fresh.restore(novel.records[:-1])
    assert np.array_equal(fresh.ask().latent, novel.records[-1].latent)
    with pytest.raises(Exception, match=r"option 'glso.novel_tries': must be an integer >= 0, got -1"):
        LatentBO(SearchContext("glso", get_task("flat"), 2, 12, grammar, {"novel_tries": -1}, decoder))
