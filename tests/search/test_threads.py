"""A searcher's own numerics run on one torch thread and one thread per BLAS pool (glso.search.threads)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import torch

import glso.search.latent_bo as latent_bo
from glso.records.store import Store
from glso.search.runner import RunConfig, Runner
from glso.search.threads import blas_controller, single_threaded
from tests.search.conftest import FAST, FakeEvaluator, ProjectionDecoder


def blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in blas_controller().info() if pool["user_api"] == "blas"]


def test_the_blas_pools_of_numpy_and_scipy_are_found():
    found = {pool["filepath"] for pool in blas_controller().info() if pool["user_api"] == "blas"}
    assert len(found) >= 1  # numpy's and scipy's OpenBLAS (one library where both share it)


def test_single_threaded_sets_one_thread_everywhere_and_restores():
    before_torch = torch.get_num_threads()
    torch.set_num_threads(2)
    before = blas_threads()
    try:
        with blas_controller().limit(limits=2, user_api="blas"):
            with single_threaded():
                assert torch.get_num_threads() == 1
                assert blas_threads() and set(blas_threads()) == {1}
            assert torch.get_num_threads() == 2
            assert set(blas_threads()) == {2}
            with contextlib.suppress(RuntimeError), single_threaded():
                raise RuntimeError("a failed step")
            assert torch.get_num_threads() == 2 and set(blas_threads()) == {2}
        assert blas_threads() == before
    finally:
        torch.set_num_threads(before_torch)


def run_glso(db, grammar, options):
    with Store(db) as store:
        config = RunConfig("glso", "flat", 10, seed=2, fidelity="smoke", options=options, threads=1)
        runner = Runner(
            store, config, decoder=ProjectionDecoder(grammar), model_label="proj",
            evaluator=FakeEvaluator(), grammar=grammar,
        )  # fmt: skip
        return runner.run()


def test_glso_fits_its_gp_single_threaded_and_the_records_do_not_depend_on_it(tmp_path, grammar, monkeypatch):
    options = {"init": 4, **FAST}
    seen: list[tuple[int, list[int]]] = []
    fit_gp = latent_bo.fit_gp

    def watched(*args, **kwargs):
        seen.append((torch.get_num_threads(), blas_threads()))
        return fit_gp(*args, **kwargs)

    monkeypatch.setattr(latent_bo, "fit_gp", watched)
    one = run_glso(tmp_path / "one.sqlite", grammar, options)
    assert seen and all(t == 1 and set(b) == {1} for t, b in seen)

    @contextlib.contextmanager
    def torch_only():  # the previous behaviour: one torch thread, BLAS pools as the process has them
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with blas_controller().limit(limits=2, user_api="blas"):
                yield
        finally:
            torch.set_num_threads(before)

    seen.clear()
    monkeypatch.setattr(latent_bo, "single_threaded", torch_only)
    two = run_glso(tmp_path / "two.sqlite", grammar, options)
    assert seen and all(set(b) == {2} for _, b in seen)
    assert len(one.records) == len(two.records)
    for a, b in zip(one.records, two.records, strict=True):
        assert np.array_equal(a.latent, b.latent) and a.reward == b.reward and a.info == b.info


@pytest.mark.parametrize("method", ["glso-turbo", "latent-random"])
def test_the_other_latent_searchers_step_single_threaded(tmp_path, grammar, monkeypatch, method):
    import glso.search.latent_random as latent_random
    import glso.search.turbo as turbo
    from glso.search.base import decode_candidate

    seen: list[tuple[int, list[int]]] = []

    def watched(*args, **kwargs):
        seen.append((torch.get_num_threads(), blas_threads()))
        return decode_candidate(*args, **kwargs)

    module = turbo if method == "glso-turbo" else latent_random
    monkeypatch.setattr(module, "decode_candidate", watched)
    options = (
        {"init": 3, "raw_samples": 32, "n_starts": 1, "mc_samples": 16} if method == "glso-turbo" else {}
    )
    with Store(tmp_path / "r.sqlite") as store:
        config = RunConfig(method, "flat", 6, seed=1, fidelity="smoke", options=options, threads=1)
        Runner(
            store, config, decoder=ProjectionDecoder(grammar), model_label="proj",
            evaluator=FakeEvaluator(), grammar=grammar,
        ).run()  # fmt: skip
    assert seen and all(t == 1 and set(b) == {1} for t, b in seen)
