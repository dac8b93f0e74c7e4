"""glso.search.step: the one record of a step, for the sequential and the parallel runner."""

from __future__ import annotations

import random
from types import SimpleNamespace

import numpy as np

from glso.grammar.derive import random_derivation
from glso.search.base import Candidate
from glso.search.registry import get_method
from glso.search.step import BUILD_ERROR_REWARD, describe_candidate, step_record


def test_a_step_is_an_evaluation_a_build_error_or_a_repeat(grammar):
    graph = random_derivation(grammar, random.Random(4)).graph
    candidate = Candidate(graph, latent=[0.5, -1.0])
    described = describe_candidate(candidate, grammar)
    glso, ga = get_method("glso"), get_method("ga")
    where = {"seed": 11, "threads": 2}
    outcome = SimpleNamespace(reward=4.5, valid=True, reason=None, physics_steps=7, inputs=np.ones((1, 2)))
    first = step_record(3, candidate, described, **where, info={}, spec=ga, n_counted=2, outcome=outcome,
                        seconds=1.5)  # fmt: skip
    assert (first.eval_index, first.reward, first.physics_steps, first.seconds) == (3, 4.5, 7, 1.5)
    assert first.counted and not first.repeat and first.inputs is not None
    assert first.latent.dtype == float and list(first.latent) == [0.5, -1.0]
    again = step_record(4, candidate, described, **where, info={}, spec=ga, n_counted=3, first=first)
    assert again.repeat and again.repeat_of == 3 and not again.counted and again.eval_index is None
    assert (again.reward, again.physics_steps, again.seconds, again.inputs) == (4.5, 0, 0.0, None)
    broken = (described[0], described[1], "no joint")
    for spec, reward, counted in ((glso, BUILD_ERROR_REWARD, True), (ga, None, False)):
        info: dict = {}
        record = step_record(5, candidate, broken, **where, info=info, spec=spec, n_counted=3)
        assert (record.reward, record.reason, record.valid) == (reward, "build_error", False)
        assert record.counted == counted
        assert info == {"error": "no joint"} and record.eval_index == (4 if counted else None)
