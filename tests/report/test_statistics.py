"""Statistics of the report: bootstrap intervals, exact sign and permutation tests, paired comparisons."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.report.statistics import (
    bootstrap_interval,
    paired,
    permutation_test,
    rng_for,
    sign_test,
    summarise,
)


def test_sign_test_is_the_binomial_tail():
    assert sign_test([0.1, 0.2, 0.3]) == pytest.approx(1 / 8)  # 3 of 3 positive
    assert sign_test([0.1, -0.2, 0.3]) == pytest.approx(4 / 8)  # P(X >= 2), X ~ B(3, 1/2)
    assert sign_test([0.1, 0.0, 0.3]) == pytest.approx(1 / 4)  # the tie is left out
    assert sign_test([-1.0] * 6) == pytest.approx(1.0)
    assert sign_test([0.0, 0.0]) is None and sign_test([]) is None


def test_permutation_test_enumerates_every_sign_assignment():
    d = [0.5, 0.2, -0.1, 0.4]
    result = permutation_test(d)
    sums = [
        sum(s * abs(x) for s, x in zip(signs, d, strict=True))
        for signs in itertools.product((-1, 1), repeat=4)
    ]
    assert result.exact and result.p == pytest.approx(np.mean([t >= sum(d) - 1e-9 for t in sums]))
    assert permutation_test([1.0, 2.0, 3.0]).p == pytest.approx(1 / 8)  # the smallest p with 3 pairs
    assert permutation_test([]) is None
    many = permutation_test(np.linspace(0.1, 1.0, 22), np.random.default_rng(0))
    assert not many.exact and 0 < many.p < 1e-3


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2, 2, allow_nan=False), min_size=1, max_size=8))
def test_p_values_are_probabilities_and_flip_with_the_sign(d):
    for p in (sign_test(d), None if permutation_test(d) is None else permutation_test(d).p):
        assert p is None or 0 < p <= 1
    flipped = permutation_test([-x for x in d]).p
    mine = permutation_test(d).p
    assert mine + flipped >= 1 - 1e-12  # the two one-sided tails cover every assignment


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    x = [4.2, 4.9, 5.3, 4.6]
    a = bootstrap_interval(x, rng_for(0, "cell"))
    assert a == bootstrap_interval(x, rng_for(0, "cell"))  # reproducible
    few = [bootstrap_interval(x, rng_for(seed, "cell"), resamples=20) for seed in range(5)]
    assert len(set(few)) > 1  # the report's --seed draws other resamples
    assert min(x) <= a[0] <= np.mean(x) <= a[1] <= max(x)
    assert bootstrap_interval([4.0], rng_for(0, "c")) is None
    assert bootstrap_interval([4.0, 4.0, 4.0], rng_for(0, "c")) == (4.0, 4.0)
    s = summarise([4.0, None, float("nan"), 5.0], rng_for(0, "c"))
    assert s.n == 2 and s.mean == pytest.approx(4.5) and s.interval is not None


def test_paired_uses_the_seeds_both_have():
    ref = {0: 5.0, 1: 4.8, 2: 5.5, 3: 4.1}
    other = {0: 4.5, 1: 4.9, 2: 4.5, 5: 3.0}
    result = paired(ref, other, rng_for(0, "p"))
    assert result.seeds == (0, 1, 2) and result.differences == pytest.approx((0.5, -0.1, 1.0))
    assert (result.wins, result.ties, result.losses) == (2, 0, 1)
    assert result.mean == pytest.approx(1.4 / 3)
    assert result.sign_p == pytest.approx(0.5) and result.permutation_p == pytest.approx(2 / 8)
    lo, hi = result.interval
    assert lo <= result.mean <= hi
    d = result.to_dict()
    assert d["pairs"] == 3 and d["permutation_exact"] is True and math.isclose(d["mean_difference"], 1.4 / 3)
    empty = paired(ref, {9: 1.0}, rng_for(0, "p"))
    assert empty.n == 0 and empty.mean is None and empty.sign_p is None and empty.permutation_p is None


def test_paired_reports_both_directions():
    ref = {0: 4.0, 1: 4.1, 2: 4.2}
    other = {0: 5.0, 1: 5.1, 2: 5.2}  # the other series is higher on every seed
    result = paired(ref, other, rng_for(0, "p"))
    assert result.sign_p == pytest.approx(1.0) and result.permutation_p == pytest.approx(1.0)
    assert result.sign_p_other == pytest.approx(0.125) and result.permutation_p_other == pytest.approx(0.125)
    d = result.to_dict()
    assert d["sign_p_other"] == pytest.approx(0.125) and d["permutation_p_other"] == pytest.approx(0.125)
    # the interval is drawn as before the second direction was added: same seed, same interval
    assert result.interval == bootstrap_interval(result.differences, rng_for(0, "p"))
