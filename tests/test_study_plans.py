"""The committed study plans (benchmarks/results/*/plan.toml): they load, and they say what their
READMEs say they run."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from glso.study.plan import load_plan

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def plan_jobs(name: str, tmp_path: Path):
    return load_plan(RESULTS / name / "plan.toml", tmp_path / "study.sqlite", 1)


@pytest.mark.parametrize("name", sorted(p.parent.name for p in RESULTS.glob("*/plan.toml")))
def test_plan_loads_with_distinct_runs(name, tmp_path):
    jobs = plan_jobs(name, tmp_path)
    assert jobs
    labels = [job.label for job in jobs]
    assert len(set(labels)) == len(labels)
    assert [job.index for job in jobs] == list(range(len(jobs)))
    for job in jobs:  # a model a plan names is a committed file
        if job.model is not None:
            assert (ROOT / job.model).is_file(), job.model


def test_study_v2_runs_what_its_readme_says(tmp_path):
    jobs = plan_jobs("study-v2", tmp_path)
    assert len(jobs) == 138
    assert {job.fidelity for job in jobs} == {"fast"}
    assert {job.budget for job in jobs} == {200}
    main = ["glso", "latent-random", "glso-turbo", "mcts", "random", "ghs", "ga"]

    def kind(job) -> str:
        if job.model is not None:
            return "paper ablation"
        if job.method in ("glso", "glso-turbo") and set(job.options) & {
            "noise_model",
            "trust_region",
            "novel_tries",
        }:
            return "turbo ablation"
        if job.method == "latent-random" and job.task in ("ridged", "wall"):
            return "control elsewhere"
        return "extra seed" if job.seed >= 3 else "comparison"

    kinds = [kind(job) for job in jobs]
    # the comparison on all four terrains first, then glso-turbo's ablations, the extra seeds, the
    # paper's ablations, and the prior-only control on ridged and wall last (the README's order)
    order = [k for i, k in enumerate(kinds) if i == 0 or kinds[i - 1] != k]
    assert order == ["comparison", "turbo ablation", "extra seed", "paper ablation", "control elsewhere"]
    comparison = [job for job, k in zip(jobs, kinds, strict=True) if k == "comparison"]
    expected = {(task, method): 3 for task in ("flat", "frozen") for method in main}
    expected |= {(task, m): 3 for task in ("ridged", "wall") for m in main if m != "latent-random"}
    assert Counter((job.task, job.method) for job in comparison) == expected
    assert {job.task for job in comparison[:42]} == {"flat", "frozen"}
    control = [job for job, k in zip(jobs, kinds, strict=True) if k == "control elsewhere"]
    assert Counter(job.task for job in control) == {"ridged": 3, "wall": 3}
    turbo = [job for job, k in zip(jobs, kinds, strict=True) if k == "turbo ablation"]
    assert {job.task for job in turbo} == {"flat"}
    assert Counter(next(iter(job.options)) for job in turbo if job.method == "glso-turbo") == {
        "noise_model": 3,
        "trust_region": 3,
        "novel_tries": 3,
    }
    assert [job.options for job in turbo if job.method == "glso"] == [{"novel_tries": 30}] * 3
    extra = [job for job, k in zip(jobs, kinds, strict=True) if k == "extra seed"]
    assert Counter(job.method for job in extra) == {"glso": 6, "mcts": 6, "glso-turbo": 6}
    ablation = [job for job, k in zip(jobs, kinds, strict=True) if k == "paper ablation"]
    assert Counter(Path(job.model).name for job in ablation) == {"nopred.pt": 12, "nogram.pt": 12}
