"""glso-turbo: trust region, noisy GP, log NEI, incumbent by posterior mean, replicates, accounting."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.cli import main
from glso.control.task import get_task
from glso.design.canonical import design_hash
from glso.records.store import Store
from glso.search import get_method
from glso.search.base import SearchContext, SearchError
from glso.search.runner import RunConfig, Runner, mppi_seed
from glso.search.turbo import (
    LogNEI,
    TrustRegion,
    TurboBO,
    TurboOptions,
    final_incumbent,
    fit_noisy_gp,
)
from tests.search.conftest import ProjectionDecoder

#: Small settings for fast tests (everything else at its default).
FAST = {"init": 4, "raw_samples": 48, "n_starts": 2, "mc_samples": 32, "novel_tries": 16}


def turbo_decoder(grammar, levels: int = 6) -> ProjectionDecoder:
    """The turbo tests' stand-in decoder (3 projection rows, 6 levels): their expected values depend on it."""
    return ProjectionDecoder(grammar, levels=levels, rows=3)


class NoisyEvaluator:
    """A design's score is a function of its hash plus noise drawn from the MPPI seed; a third of the
    designs self-collide (GLSO's 3.8)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def __call__(self, graph, task, fidelity, seed, threads, policy):
        h = design_hash(graph)
        self.calls.append((h, seed))
        v = int(h[:6], 16)
        if v % 3 == 0:
            return SimpleNamespace(
                reward=3.8, valid=False, reason="self_collision", physics_steps=1, inputs=None
            )
        noise = np.random.default_rng(seed).normal(0, 0.05)
        return SimpleNamespace(
            reward=4.0 + (v % 101) / 101 + noise, valid=True, reason=None, physics_steps=5, inputs=None
        )


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def run(db, grammar, method, budget, options, decoder, evaluator=None, seed=2, **kw):
    with Store(db) as store:
        config = RunConfig(method, "flat", budget, seed=seed, fidelity="smoke", options=options, threads=1)
        runner = Runner(
            store,
            config,
            decoder=decoder,
            model_label="proj",
            grammar=grammar,
            evaluator=evaluator or NoisyEvaluator(),
            **kw,
        )
        return runner.run()


# -- options ---------------------------------------------------------------------------------


def test_the_registered_defaults_are_the_options_dataclass():
    spec = get_method("glso-turbo")
    assert spec.options is TurboOptions and spec.defaults == TurboOptions().to_dict()
    assert spec.invalid_policy == "glso" and spec.counts_invalid and spec.uses_model
    assert spec.resolve_options({"tr_max": 2})["tr_max"] == 2.0


@pytest.mark.parametrize(
    "options, needle",
    [
        (
            {"replicate_share": 1.0},
            "option 'glso-turbo.replicate_share': must be a finite number in [0, 1), got 1.0",
        ),
        ({"tr_fail": 0}, "option 'glso-turbo.tr_fail': must be an integer >= 1, got 0"),
        (
            {"tr_length": 2.0},
            "option 'glso-turbo.tr_length': must be a finite number from tr_min to tr_max, got 2.0",
        ),
        ({"bound": float("nan")}, "option 'glso-turbo.bound': must be a finite number > 0, got nan"),
        (
            {"n_starts": 600},
            "option 'glso-turbo.n_starts': must be an integer from 1 to raw_samples, got 600",
        ),
        ({"novel_tries": -1}, "option 'glso-turbo.novel_tries': must be an integer >= 0, got -1"),
        ({"tr_margin": -0.5}, "option 'glso-turbo.tr_margin': must be a finite number >= 0, got -0.5"),
        ({"init": 5.0}, "option 'glso-turbo.init': must be an integer >= 0, got 5.0"),
        ({"noise_model": 1}, "option 'glso-turbo.noise_model': must be true or false, got 1"),
        ({"tr_lenght": 1}, "option 'glso-turbo.tr_lenght': no such option (glso-turbo's options: bound,"),
    ],
)
def test_bad_options_are_one_line_errors(options, needle):
    with pytest.raises(SearchError) as exc:
        TurboOptions.from_dict(options)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_cli_runs_glso_turbo_and_refuses_bad_values(tmp_path, capsys):
    db = tmp_path / "t.sqlite"
    argv = [
        "optimize",
        "--method",
        "glso-turbo",
        "--model",
        "toy:3",
        "--budget",
        "6",
        "--init",
        "3",
        "--task",
        "flat",
        "--fidelity",
        "smoke",
        "--threads",
        "1",
        "--no-video",
        "--db",
        str(db),
    ]
    main([*argv, "--set", "raw_samples=32", "--set", "n_starts=2"])
    out = capsys.readouterr().out
    assert "glso-turbo" in out and "done: 6/6 evaluations" in out
    with pytest.raises(SystemExit) as exc:
        main([*argv[:-2], "--db", str(tmp_path / "u.sqlite"), "--set", "replicate_share=1.5"])
    err = capsys.readouterr().err
    assert (
        exc.value.code == 2
        and err.count("\n") == 1
        and "option 'glso-turbo.replicate_share': must be a finite number in [0, 1)" in err
    )
    with pytest.raises(SystemExit):
        main([*argv, "--no-domain-reduction"])
    assert "--no-domain-reduction applies to glso, not glso-turbo" in capsys.readouterr().err


def test_study_plans_accept_glso_turbo(tmp_path):
    from glso.study.plan import build_jobs

    jobs = build_jobs(
        ["flat"],
        ["glso", "glso-turbo"],
        [0],
        20,
        "smoke",
        tmp_path / "s.sqlite",
        model="toy",
        sets={"glso-turbo": {"replicate_share": 0.2}},
    )
    assert [j.method for j in jobs] == ["glso", "glso-turbo"]
    assert jobs[1].model == "toy" and jobs[1].options == {"replicate_share": 0.2}


# -- the trust region ------------------------------------------------------------------------


def test_trust_region_grows_shrinks_and_restarts():
    opts = TurboOptions(tr_succ=2, tr_fail=3, tr_length=0.8, tr_max=1.6, tr_min=0.15)
    tr = TrustRegion(0.8)
    tr = tr.after(True, opts)
    assert (tr.length, tr.successes, tr.failures) == (0.8, 1, 0)
    tr = tr.after(True, opts)
    assert (tr.length, tr.successes) == (1.6, 0)
    assert tr.after(True, opts).after(True, opts).length == 1.6  # capped at tr_max
    tr = tr.after(True, opts).after(False, opts)  # a failure ends the run of successes
    assert (tr.successes, tr.failures) == (0, 1)
    for _ in range(2):
        tr = tr.after(False, opts)
    assert (tr.length, tr.failures) == (0.8, 0)
    lengths = []
    for _ in range(9):
        tr = tr.after(False, opts)
        lengths.append(tr.length)
    assert lengths == [0.8, 0.8, 0.4, 0.4, 0.4, 0.2, 0.2, 0.2, 0.8]  # 0.1 is below tr_min: restart
    assert tr.restarts == 1 and tr.restarted(opts).restarts == 2


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(0, 1), min_size=3, max_size=3),
    st.lists(st.floats(0.05, 5), min_size=3, max_size=3),
    st.floats(0.01, 1.6),
)
def test_trust_region_box_is_centred_scaled_and_inside_the_cube(centre, ls, length):
    box = TrustRegion(length).box(np.array(centre), np.array(ls))
    assert np.all(box[:, 0] >= 0) and np.all(box[:, 1] <= 1) and np.all(box[:, 0] <= centre)
    assert np.all(centre <= box[:, 1])
    unclipped = TrustRegion(length).box(np.full(3, 0.5), np.array(ls))
    sides = unclipped[:, 1] - unclipped[:, 0]
    inside = sides < 1 - 1e-12
    if inside.all():  # volume length^d, sides proportional to the length scales
        assert math.isclose(float(np.prod(sides)), length**3, rel_tol=1e-9)
        assert np.allclose(sides / sides.sum(), np.array(ls) / sum(ls))


# -- the GP and the acquisition --------------------------------------------------------------


def noisy_data(n=60, d=2, sd=0.3, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n, d))
    f = np.sin(5 * x[:, 0]) + np.cos(4 * x[:, 1])
    return x, f, f + sd * rng.normal(size=n)


def test_the_gp_is_botorchs_single_task_gp_with_the_same_hyperparameters():
    from botorch.models import SingleTaskGP
    from gpytorch.kernels import MaternKernel
    from gpytorch.likelihoods import GaussianLikelihood

    x, _, y = noisy_data()
    gp = fit_noisy_gp(x, y)
    tx, ty = torch.as_tensor(x), gp.y.unsqueeze(-1)
    model = SingleTaskGP(
        tx,
        ty,
        likelihood=GaussianLikelihood(),
        covar_module=MaternKernel(nu=2.5, ard_num_dims=2),
        outcome_transform=None,
    ).double()
    model.covar_module.lengthscale = gp.lengthscales.unsqueeze(0)
    model.likelihood.noise = torch.tensor([gp.noise], dtype=torch.float64)
    model.mean_module.constant = torch.tensor(gp.mean, dtype=torch.float64)
    model.eval()
    xq = torch.rand(7, 2, dtype=torch.float64)
    with torch.no_grad():
        post = model.posterior(xq)
        mean, var, _ = gp.posterior(xq)
    assert torch.allclose(mean, post.mean.squeeze(-1), atol=1e-9)
    assert torch.allclose(var, post.variance.squeeze(-1), atol=1e-9)


@pytest.mark.parametrize("learn_noise", [True, False])
def test_the_map_gradient_is_exact(learn_noise):
    from glso.search.turbo import _lognormal_logpdf, _matern, _sq_dist, map_loss

    x, _, y = noisy_data(n=25, d=3)
    tx, ty = torch.as_tensor(x), torch.as_tensor((y - y.mean()) / y.std())
    theta0 = np.array([-1.0, -0.3, 0.4] + ([-2.5] if learn_noise else []) + [0.2])
    loss, grad = map_loss(theta0, tx, ty, learn_noise)

    def nll(values):
        theta = torch.as_tensor(values)
        ls = torch.exp(theta[:3])
        noise = torch.exp(theta[3]) if learn_noise else torch.tensor(1e-3, dtype=torch.float64)
        k = _matern(_sq_dist(tx, tx, ls)) + noise * torch.eye(25, dtype=torch.float64)
        r = ty - theta[-1]
        value = 0.5 * r @ torch.linalg.solve(k, r) + 0.5 * torch.logdet(k)
        value = value - _lognormal_logpdf(ls, math.sqrt(2) + 0.5 * math.log(3), math.sqrt(3)).sum()
        return value - (_lognormal_logpdf(noise, -4.0, 1.0) if learn_noise else 0.0)

    theta = torch.as_tensor(theta0).requires_grad_(True)
    (auto,) = torch.autograd.grad(nll(theta), theta)
    assert np.allclose(grad, auto.numpy(), rtol=1e-7, atol=1e-8)
    other = theta0 + np.linspace(-0.2, 0.3, len(theta0))  # the loss itself, up to a constant
    with torch.no_grad():
        expected = float(nll(other) - nll(theta0))
    assert math.isclose(map_loss(other, tx, ty, learn_noise)[0] - loss, expected, rel_tol=1e-9, abs_tol=1e-9)


def test_the_learned_noise_level_follows_the_data():
    x, _, y = noisy_data(n=80, sd=0.3)
    noisy = fit_noisy_gp(x, y)
    x, f, _ = noisy_data(n=80, sd=0.0)
    clean = fit_noisy_gp(x, f + 0.01 * np.random.default_rng(1).normal(size=80))
    assert 0.15 < noisy.noise_sd < 0.6  # the true sd is 0.3
    assert clean.noise_sd < 0.5 * noisy.noise_sd
    fixed = fit_noisy_gp(x, y, learn_noise=False)
    assert math.isclose(fixed.noise, 1e-3)


def test_log_nei_agrees_with_botorchs_qlognei():
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement
    from botorch.models import SingleTaskGP
    from botorch.sampling import SobolQMCNormalSampler
    from gpytorch.kernels import MaternKernel
    from gpytorch.likelihoods import GaussianLikelihood

    x, _, y = noisy_data(n=30)
    gp = fit_noisy_gp(x, y)
    baseline = gp.x[:30]
    acq = LogNEI(gp, baseline, samples=1024, seed=0)
    model = SingleTaskGP(
        gp.x,
        gp.y.unsqueeze(-1),
        likelihood=GaussianLikelihood(),
        covar_module=MaternKernel(nu=2.5, ard_num_dims=2),
        outcome_transform=None,
    ).double()
    model.covar_module.lengthscale = gp.lengthscales.unsqueeze(0)
    model.likelihood.noise = torch.tensor([gp.noise], dtype=torch.float64)
    model.mean_module.constant = torch.tensor(gp.mean, dtype=torch.float64)
    model.eval()
    reference = qLogNoisyExpectedImprovement(
        model,
        baseline,
        sampler=SobolQMCNormalSampler(torch.Size([4096]), seed=1),
        prune_baseline=False,
        fat=False,
    )
    xq = torch.rand(40, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        ours, theirs = acq(xq).exp(), reference(xq.unsqueeze(-2)).exp()
    # the same expectation (theirs by MC throughout, ours with f(x) integrated analytically)
    assert torch.all(torch.abs(ours - theirs) < 0.05 * float(theirs.max())), (ours, theirs)
    assert np.corrcoef(ours.numpy(), theirs.numpy())[0, 1] > 0.99
    assert int(torch.argmax(ours)) == int(torch.argmax(theirs))


def test_pending_points_move_the_acquisition_away_from_them():
    x, _, y = noisy_data(n=30)
    gp = fit_noisy_gp(x, y)
    xq = torch.rand(50, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    plain = LogNEI(gp, gp.x, samples=256, seed=0)
    with torch.no_grad():
        best = xq[int(torch.argmax(plain(xq)))].unsqueeze(0)
        pending = LogNEI(gp, gp.x, best, samples=256, seed=0)
        gains = pending(xq) - plain(xq)
        at_pending = float(pending(best) - plain(best))
    # the joint improvement of (x, pending) is never below x's alone, and gains least at the pending
    # point itself (evaluating it again adds nothing), so the proposal moves away from it
    assert torch.all(gains >= -0.05)
    assert abs(at_pending) < 0.05 and at_pending < float(torch.median(gains))


def test_the_incumbent_by_posterior_mean_beats_the_best_noisy_score():
    """On a noisy smooth function, the point of highest posterior mean is truly better, more often
    than the point with the highest noisy score (the winner's curse)."""
    better = worse = hits_mean = hits_max = 0
    regret_mean = regret_max = 0.0
    for trial in range(20):
        x, f, y = noisy_data(n=50, sd=0.4, seed=100 + trial)
        gp = fit_noisy_gp(x, y)
        with torch.no_grad():
            mean, _, _ = gp.posterior(gp.x)
        by_mean, by_max = int(torch.argmax(mean)), int(np.argmax(y))
        hits_mean += by_mean == int(np.argmax(f))
        hits_max += by_max == int(np.argmax(f))
        better += f[by_mean] > f[by_max]
        worse += f[by_mean] < f[by_max]
        regret_mean += f.max() - f[by_mean]
        regret_max += f.max() - f[by_max]
    assert hits_mean > hits_max and better > worse and regret_mean < regret_max  # 8 vs 6, 6 vs 3 here


# -- the searcher in runs --------------------------------------------------------------------


def test_same_initial_design_as_glso(tmp_path, grammar):
    decoder = turbo_decoder(grammar)
    glso = run(
        tmp_path / "g.sqlite",
        grammar,
        "glso",
        6,
        {"init": 4, "n_warmup": 100, "n_starts": 2, "gp_restarts": 1},
        decoder,
    )
    turbo = run(tmp_path / "t.sqlite", grammar, "glso-turbo", 6, FAST, decoder)
    for a, b in zip(glso.records[:4], turbo.records[:4], strict=True):
        assert np.array_equal(a.latent, b.latent) and a.design_hash == b.design_hash
        assert (
            (a.reward, a.mppi_seed, a.info)
            == (b.reward, b.mppi_seed, b.info)
            == (a.reward, a.mppi_seed, {"phase": "init"})
        )


def test_accounting_replicates_and_resume(tmp_path, grammar):
    decoder = turbo_decoder(grammar)
    options = {**FAST, "replicate_share": 0.25}
    fake = NoisyEvaluator()
    result = run(tmp_path / "t.sqlite", grammar, "glso-turbo", 14, options, decoder, fake)
    records = result.records
    assert result.status == "done" and sum(r.counted for r in records) == 14
    assert [r.eval_index for r in records if r.counted] == list(range(1, 15))
    assert len(fake.calls) == 14 == sum(not r.repeat for r in records)  # every non-repeat simulated
    replicates = [r for r in records if r.replicate_of is not None]
    assert replicates and all(r.info["phase"] == "replicate" for r in replicates)
    for r in replicates:  # counted, not a repeat, the same design, a new MPPI seed
        first = records[r.replicate_of]
        assert r.counted and not r.repeat and r.physics_steps > 0
        assert first.design_hash == r.design_hash and first.replicate_of is None and not first.repeat
        assert r.mppi_seed == mppi_seed(2, r.step) != first.mppi_seed
        assert r.info["incumbent_hash"] == r.design_hash
    post = [r for r in records if r.info["phase"] != "init"]
    assert len(replicates) <= math.floor(0.25 * len(post)) + 1
    for r in post:
        assert {"incumbent_mean", "incumbent_hash", "incumbent_step", "best_observed", "noise_sd"} <= set(
            r.info
        )
        assert records[r.info["incumbent_step"]].design_hash == r.info["incumbent_hash"]
    bo = [r for r in post if r.info["phase"] == "bo"]
    assert bo and all(not r.repeat for r in bo if r.info.get("novel", -1) >= 0)
    # the store keeps the replicate flag; the run reads back equal
    with Store(tmp_path / "t.sqlite") as store:
        stored = store.records(result.run.id)
        assert store.get_run(result.run.id).n_repeats == sum(r.repeat for r in records)
    assert [r.replicate_of for r in stored] == [r.replicate_of for r in records]
    # restore == incremental: a fresh searcher rebuilt from all but the last record proposes it again
    context = SearchContext(
        "glso-turbo",
        get_task("flat"),
        2,
        14,
        grammar,
        get_method("glso-turbo").resolve_options(options),
        decoder,
    )
    fresh = TurboBO(context)
    fresh.restore(stored[:-1])
    again = fresh.ask()
    assert np.array_equal(again.latent, stored[-1].latent) and again.info == {
        k: v for k, v in stored[-1].info.items() if k != "replicate_of"
    }
    assert len(fresh.points) == sum(not r.repeat for r in stored[:-1])  # repeats are not GP points
    inc = final_incumbent(context, stored)
    assert inc is not None and records[inc.step].design_hash == inc.design_hash


def test_dedup_off_registers_repeats_as_gp_points(tmp_path, grammar):
    decoder = turbo_decoder(grammar, levels=3)
    options = {**FAST, "novel_tries": 0, "replicate_share": 0.0}
    result = run(tmp_path / "t.sqlite", grammar, "glso-turbo", 6, options, decoder, max_stall=8)
    assert result.run.options == {
        **{k: v for k, v in FAST.items() if k != "novel_tries"},
        "novel_tries": 0,
        "replicate_share": 0.0,
    }
    context = SearchContext("glso-turbo", get_task("flat"), 2, 6, grammar, dict(options), decoder)
    fresh = TurboBO(context)
    fresh.restore(result.records)
    assert len(fresh.points) == len(result.records)
    assert all("novel" not in r.info for r in result.records)
    with_dedup = run(
        tmp_path / "d.sqlite",
        grammar,
        "glso-turbo",
        6,
        {**FAST, "replicate_share": 0.0},
        decoder,
        max_stall=8,
    )
    assert sum(r.repeat for r in with_dedup.records) <= sum(r.repeat for r in result.records)


def test_ablations_run_and_are_their_own_runs(tmp_path, grammar):
    decoder = turbo_decoder(grammar)
    for flag in ("noise_model", "trust_region"):
        result = run(tmp_path / f"{flag}.sqlite", grammar, "glso-turbo", 7, {**FAST, flag: False}, decoder)
        assert result.status == "done" and result.run.options[flag] is False
        bo = [r for r in result.records if r.info["phase"] == "bo"]
        assert bo and all(("tr" in r.info) == (flag != "trust_region") for r in bo)
        if flag == "noise_model":  # fixed noise 1e-3 on the standardised scale
            assert all(r.info["noise_sd"] < 0.05 for r in bo)


def test_the_runner_replicates_only_on_request_and_only_designs_that_build(tmp_path, grammar):
    from glso.search import registry
    from glso.search.base import Candidate, Searcher
    from glso.search.registry import MethodSpec

    graph = turbo_decoder(grammar).decode(np.zeros(3))
    plan = [(graph, False), (graph, False), (None, False), (None, True), (graph, True)]

    class Scripted(Searcher):
        def ask(self):
            g, replicate = plan[self.n_told]
            info = {} if g is not None else {"error": "no graph", "decoded": "k"}
            return Candidate(g, latent=np.zeros(3), info=info, replicate=replicate)

    registry.register_method(
        MethodSpec("test-replicate", Scripted, invalid_policy="glso", counts_invalid=True)
    )
    try:
        with Store(tmp_path / "r.sqlite") as store:
            config = RunConfig("test-replicate", "flat", 3, fidelity="smoke", threads=1)
            records = Runner(store, config, evaluator=NoisyEvaluator(), grammar=grammar).run().records
    finally:
        registry._METHODS.pop("test-replicate")
    kinds = [(r.repeat, r.replicate_of, r.counted) for r in records]
    # a repeat; a build error (counted, GLSO's 3.8); its replicate request answered as a repeat (a
    # build error is deterministic); the replicate of the first design, simulated with a new seed
    assert kinds == [
        (False, None, True),
        (True, None, False),
        (False, None, True),
        (True, None, False),
        (False, 0, True),
    ]
    assert records[3].repeat_of == 2 and records[4].mppi_seed != records[0].mppi_seed
    assert records[4].reward != records[0].reward  # another episode (NoisyEvaluator's noise)
