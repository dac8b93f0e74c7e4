"""Stored option JSON and run keys stay what they were: every method's defaults and a few changed
option sets, given as library dicts, ``glso optimize --set`` values, ``glso study --set`` values and a
plan's ``set`` tables, give the stored ``options``, ``resolved_options`` and run key recorded here from
glso 0.2.0 before the options were declared as dataclasses; the runs of the committed studies resolve
to what their databases hold. Existing studies resume unchanged only while this passes."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from glso.cli import main
from glso.records.store import Store, canonical_json
from glso.search.runner import RunConfig, Runner
from glso.study.plan import load_plan, parse_method_sets

ROOT = Path(__file__).resolve().parents[2]
FAST = ["--set", "n_warmup=200", "--set", "n_starts=2", "--set", "gp_restarts=1"]
SMOKE = ["--fidelity", "smoke", "--threads", "1", "--no-video"]

# (method, model, options given, stored options, stored resolved_options, run key); task flat, budget
# 7, seed 2, fidelity smoke. Recorded with the code of commit ad8e0af (the dict defaults).
CASES = [
    (
        "glso",
        "toy:3",
        {},
        "{}",
        '{"bound":3.0,"domain_reduction":true,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":0,"init":50,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.001,"novel_tries":0,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"init": 20},
        '{"init":20}',
        '{"bound":3.0,"domain_reduction":true,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":0,"init":20,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.001,"novel_tries":0,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{"init":20},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"novel_tries": 30},
        '{"novel_tries":30}',
        '{"bound":3.0,"domain_reduction":true,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":0,"init":50,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.001,"novel_tries":30,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{"novel_tries":30},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"domain_reduction": False, "init": 3},
        '{"domain_reduction":false,"init":3}',
        '{"bound":3.0,"domain_reduction":false,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":0,"init":3,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.001,"novel_tries":0,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{"domain_reduction":false,"init":3},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"bound": 3},
        "{}",
        '{"bound":3.0,"domain_reduction":true,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":0,"init":50,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.001,"novel_tries":0,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"xi": 0.05, "gp_warm": 10, "noise": 0.01},
        '{"gp_warm":10,"noise":0.01,"xi":0.05}',
        '{"bound":3.0,"domain_reduction":true,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":5,"gp_scan":32,"gp_warm":10,"init":50,"min_window":0.5,"n_starts":10,"n_warmup":10000,"noise":0.01,"novel_tries":0,"repeat_restart":25,"xi":0.05}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{"gp_warm":10,"noise":0.01,"xi":0.05},"seed":2,"task":"flat"}',
    ),
    (
        "latent-random",
        "toy:3",
        {},
        "{}",
        '{"bound":3.0}',
        '{"budget":7,"fidelity":"smoke","method":"latent-random","model":"toy:3","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "latent-random",
        "toy:3",
        {"bound": 2},
        '{"bound":2.0}',
        '{"bound":2.0}',
        '{"budget":7,"fidelity":"smoke","method":"latent-random","model":"toy:3","options":{"bound":2.0},"seed":2,"task":"flat"}',
    ),
    (
        "glso-turbo",
        "toy:3",
        {},
        "{}",
        '{"bound":3.0,"gp_fit_max":300,"gp_warm":10,"init":50,"mc_samples":128,"n_starts":8,"nei_baseline":32,"noise_model":true,"novel_tries":64,"raw_samples":512,"replicate_max":4,"replicate_share":0.1,"tr_fail":8,"tr_length":0.8,"tr_margin":1.0,"tr_max":1.6,"tr_min":0.0078125,"tr_succ":3,"trust_region":true}',
        '{"budget":7,"fidelity":"smoke","method":"glso-turbo","model":"toy:3","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "glso-turbo",
        "toy:3",
        {"noise_model": False},
        '{"noise_model":false}',
        '{"bound":3.0,"gp_fit_max":300,"gp_warm":10,"init":50,"mc_samples":128,"n_starts":8,"nei_baseline":32,"noise_model":false,"novel_tries":64,"raw_samples":512,"replicate_max":4,"replicate_share":0.1,"tr_fail":8,"tr_length":0.8,"tr_margin":1.0,"tr_max":1.6,"tr_min":0.0078125,"tr_succ":3,"trust_region":true}',
        '{"budget":7,"fidelity":"smoke","method":"glso-turbo","model":"toy:3","options":{"noise_model":false},"seed":2,"task":"flat"}',
    ),
    (
        "glso-turbo",
        "toy:3",
        {"trust_region": False},
        '{"trust_region":false}',
        '{"bound":3.0,"gp_fit_max":300,"gp_warm":10,"init":50,"mc_samples":128,"n_starts":8,"nei_baseline":32,"noise_model":true,"novel_tries":64,"raw_samples":512,"replicate_max":4,"replicate_share":0.1,"tr_fail":8,"tr_length":0.8,"tr_margin":1.0,"tr_max":1.6,"tr_min":0.0078125,"tr_succ":3,"trust_region":false}',
        '{"budget":7,"fidelity":"smoke","method":"glso-turbo","model":"toy:3","options":{"trust_region":false},"seed":2,"task":"flat"}',
    ),
    (
        "glso-turbo",
        "toy:3",
        {"novel_tries": 0},
        '{"novel_tries":0}',
        '{"bound":3.0,"gp_fit_max":300,"gp_warm":10,"init":50,"mc_samples":128,"n_starts":8,"nei_baseline":32,"noise_model":true,"novel_tries":0,"raw_samples":512,"replicate_max":4,"replicate_share":0.1,"tr_fail":8,"tr_length":0.8,"tr_margin":1.0,"tr_max":1.6,"tr_min":0.0078125,"tr_succ":3,"trust_region":true}',
        '{"budget":7,"fidelity":"smoke","method":"glso-turbo","model":"toy:3","options":{"novel_tries":0},"seed":2,"task":"flat"}',
    ),
    (
        "glso-turbo",
        "toy:3",
        {"replicate_share": 0, "init": 5, "tr_max": 2},
        '{"init":5,"replicate_share":0.0,"tr_max":2.0}',
        '{"bound":3.0,"gp_fit_max":300,"gp_warm":10,"init":5,"mc_samples":128,"n_starts":8,"nei_baseline":32,"noise_model":true,"novel_tries":64,"raw_samples":512,"replicate_max":4,"replicate_share":0.0,"tr_fail":8,"tr_length":0.8,"tr_margin":1.0,"tr_max":2.0,"tr_min":0.0078125,"tr_succ":3,"trust_region":true}',
        '{"budget":7,"fidelity":"smoke","method":"glso-turbo","model":"toy:3","options":{"init":5,"replicate_share":0.0,"tr_max":2.0},"seed":2,"task":"flat"}',
    ),
    (
        "mcts",
        None,
        {},
        "{}",
        '{"amaf_threshold":10.0,"max_depth":40,"max_tries":1000}',
        '{"budget":7,"fidelity":"smoke","method":"mcts","model":"","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "mcts",
        None,
        {"max_tries": 10, "amaf_threshold": 5},
        '{"amaf_threshold":5.0,"max_tries":10}',
        '{"amaf_threshold":5.0,"max_depth":40,"max_tries":10}',
        '{"budget":7,"fidelity":"smoke","method":"mcts","model":"","options":{"amaf_threshold":5.0,"max_tries":10},"seed":2,"task":"flat"}',
    ),
    (
        "random",
        None,
        {},
        "{}",
        '{"max_depth":40}',
        '{"budget":7,"fidelity":"smoke","method":"random","model":"","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "random",
        None,
        {"max_depth": 30},
        '{"max_depth":30}',
        '{"max_depth":30}',
        '{"budget":7,"fidelity":"smoke","method":"random","model":"","options":{"max_depth":30},"seed":2,"task":"flat"}',
    ),
    (
        "ghs",
        None,
        {},
        "{}",
        '{"batch_size":32,"depth":40,"eps_decay":0.3,"eps_end":0.1,"eps_start":1.0,"float64":false,"invalid_reward":-2.0,"lr":0.0001,"max_attempts":100000,"max_nodes":80,"num_iterations":2000,"num_samples":16,"opt_iter":25,"pool_capacity":10000000,"prefer_new":true,"redraws":10}',
        '{"budget":7,"fidelity":"smoke","method":"ghs","model":"","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "ghs",
        None,
        {"num_iterations": 200},
        '{"num_iterations":200}',
        '{"batch_size":32,"depth":40,"eps_decay":0.3,"eps_end":0.1,"eps_start":1.0,"float64":false,"invalid_reward":-2.0,"lr":0.0001,"max_attempts":100000,"max_nodes":80,"num_iterations":200,"num_samples":16,"opt_iter":25,"pool_capacity":10000000,"prefer_new":true,"redraws":10}',
        '{"budget":7,"fidelity":"smoke","method":"ghs","model":"","options":{"num_iterations":200},"seed":2,"task":"flat"}',
    ),
    (
        "ghs",
        None,
        {"lr": 0.001, "float64": True, "prefer_new": False},
        '{"float64":true,"lr":0.001,"prefer_new":false}',
        '{"batch_size":32,"depth":40,"eps_decay":0.3,"eps_end":0.1,"eps_start":1.0,"float64":true,"invalid_reward":-2.0,"lr":0.001,"max_attempts":100000,"max_nodes":80,"num_iterations":2000,"num_samples":16,"opt_iter":25,"pool_capacity":10000000,"prefer_new":false,"redraws":10}',
        '{"budget":7,"fidelity":"smoke","method":"ghs","model":"","options":{"float64":true,"lr":0.001,"prefer_new":false},"seed":2,"task":"flat"}',
    ),
    (
        "ga",
        None,
        {},
        "{}",
        '{"ensemble":8,"max_depth":40,"max_links":40,"n_candidates":200,"n_children":10,"pop_size":50,"ridge":1.0,"tournament":3,"ucb_beta":1.0}',
        '{"budget":7,"fidelity":"smoke","method":"ga","model":"","options":{},"seed":2,"task":"flat"}',
    ),
    (
        "ga",
        None,
        {"pop_size": 20, "ridge": 2, "max_depth": 30},
        '{"max_depth":30,"pop_size":20,"ridge":2.0}',
        '{"ensemble":8,"max_depth":30,"max_links":40,"n_candidates":200,"n_children":10,"pop_size":20,"ridge":2.0,"tournament":3,"ucb_beta":1.0}',
        '{"budget":7,"fidelity":"smoke","method":"ga","model":"","options":{"max_depth":30,"pop_size":20,"ridge":2.0},"seed":2,"task":"flat"}',
    ),
    (
        "glso",
        "toy:3",
        {"domain_reduction": False, "init": 3, "n_warmup": 200, "n_starts": 2, "gp_restarts": 1},
        '{"domain_reduction":false,"gp_restarts":1,"init":3,"n_starts":2,"n_warmup":200}',
        '{"bound":3.0,"domain_reduction":false,"eta":0.9,"explore_every":10,"gamma_osc":0.7,"gamma_pan":1.0,"gp_restarts":1,"gp_scan":32,"gp_warm":0,"init":3,"min_window":0.5,"n_starts":2,"n_warmup":200,"noise":0.001,"novel_tries":0,"repeat_restart":25,"xi":0.01}',
        '{"budget":7,"fidelity":"smoke","method":"glso","model":"toy:3","options":{"domain_reduction":false,"gp_restarts":1,"init":3,"n_starts":2,"n_warmup":200},"seed":2,"task":"flat"}',
    ),
]


def stored(method, model, options):
    runner = Runner(
        None, RunConfig(method, "flat", 7, seed=2, fidelity="smoke", model=model, options=options)
    )
    return canonical_json(runner.run_spec.options), canonical_json(runner.options), runner.run_spec.key


@pytest.mark.parametrize("method, model, options, changed, resolved, key", CASES)
def test_library_options_store_what_they_stored(method, model, options, changed, resolved, key):
    assert stored(method, model, dict(options)) == (changed, resolved, key)


@pytest.mark.parametrize("method, model, options, changed, resolved, key", CASES)
def test_study_set_values_store_what_they_stored(method, model, options, changed, resolved, key):
    items = [f"{method}.{name}={json.dumps(value)}" for name, value in options.items()]
    sets = parse_method_sets(items, [method])
    assert stored(method, model, sets.get(method, {})) == (changed, resolved, key)


def test_plan_set_tables_store_what_they_stored(tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text(
        textwrap.dedent(
            """
            budget = 7
            fidelity = "smoke"
            seeds = [2]
            tasks = ["flat"]
            model = "toy:3"
            set = { "ghs.num_iterations" = 200 }

            [[grid]]
            methods = ["glso", "ghs", "mcts", "random", "ga", "latent-random", "glso-turbo"]

            [[grid]]
            methods = ["glso"]
            set = { "glso.novel_tries" = 30 }

            [[grid]]
            methods = ["glso-turbo"]
            set = { "glso-turbo.noise_model" = false }

            [[grid]]
            methods = ["ga"]
            set.ga = { pop_size = 20, ridge = 2, max_depth = 30 }

            [[grid]]
            methods = ["glso-turbo"]
            set = { "glso-turbo.replicate_share" = 0, "glso-turbo.init" = 5, "glso-turbo.tr_max" = 2 }
            """
        )
    )
    expected = {key: (changed, resolved) for _, _, _, changed, resolved, key in CASES}
    jobs = load_plan(plan, tmp_path / "s.sqlite", None)
    assert len(jobs) == 11
    for job in jobs:
        config = RunConfig(job.method, job.task, job.budget, job.seed, job.fidelity, job.model, job.options)
        runner = Runner(None, config)
        key = runner.run_spec.key
        assert key in expected, key
        assert (canonical_json(runner.run_spec.options), canonical_json(runner.options)) == expected[key]


@pytest.mark.parametrize(
    "argv, case",
    [
        (["--method", "random", "--set", "max_depth=30"], 16),
        (
            ["--method", "glso", "--model", "toy:3", "--init", "3", "--no-domain-reduction", *FAST],
            22,
        ),
    ],
)
def test_optimize_stores_what_it_stored(tmp_path, capsys, argv, case):
    db = tmp_path / "o.sqlite"
    main(["optimize", *argv, "--task", "flat", "--budget", "7", "--seed", "2", *SMOKE, "--db", str(db)])
    capsys.readouterr()
    _, _, _, changed, resolved, key = CASES[case]
    with Store(db, create=False) as store:
        (run,) = store.list_runs()
        row = store.conn.execute("SELECT key, options, resolved_options FROM runs").fetchone()
    assert tuple(row) == (key, changed, resolved)
    assert run.status == "done"


#: The options each committed study's runs predate and that changed behaviour, so that they do not
#: resume under today's defaults (the runner refuses them, naming the options): flat-fast's glso runs
#: were made before ``gp_scan`` and ``repeat_restart`` existed.
PREDATES = {"baselines-fast": {}, "flat-fast": {"glso": {"gp_scan", "repeat_restart"}}}


@pytest.mark.parametrize("study", sorted(PREDATES))
def test_the_committed_studies_runs_resolve_to_what_they_stored(study):
    from glso.search import get_method

    runs = json.loads((ROOT / "benchmarks" / "results" / study / "runs.json").read_text())
    assert runs
    for run in runs:
        spec = get_method(run["method"])
        resolved = spec.resolve_options(run["options"])
        assert spec.changed_options(resolved) == run["options"]
        before = spec.stored_options(run["resolved_options"])
        differ = {k for k in set(before) | set(resolved) if before.get(k) != resolved.get(k)}
        assert differ == PREDATES[study].get(run["method"], set()), run["label"]
