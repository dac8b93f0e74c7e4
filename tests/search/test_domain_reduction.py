"""Sequential domain reduction on hand-worked examples (Stander & Craig; bayes_opt's defaults)."""

from __future__ import annotations

import numpy as np
import pytest

from glso.search.domain_reduction import SequentialDomainReduction


def test_initial_contraction_is_eta():
    sdr = SequentialDomainReduction(np.array([[-3.0, 3.0]]))
    assert sdr.r == pytest.approx([5.4])  # 0.9 * 6: d = 0 at the start
    assert np.array_equal(sdr.bounds, [[-3.0, 3.0]])


def test_hand_example_pan_and_oscillation():
    sdr = SequentialDomainReduction(np.array([[-3.0, 3.0]]))
    # Move 0 -> 1: d = 2 * 1 / 5.4 = 0.37037; no previous move, so c = 0 and gamma = (1 + 0.7) / 2 = 0.85;
    # contraction = 0.9 + 0.37037 * (0.85 - 0.9) = 0.881481; r = 5.4 * 0.881481 = 4.76.
    b = sdr.update(np.array([1.0]))
    assert sdr.d == pytest.approx([0.370370], abs=1e-6)
    assert sdr.r == pytest.approx([4.76])
    assert b == pytest.approx(np.array([[1.0 - 2.38, 3.0]]))  # 3.38 trimmed to the global bound
    # No move: d = 0, contraction = eta = 0.9; r = 4.284.
    b = sdr.update(np.array([1.0]))
    assert sdr.r == pytest.approx([4.284])
    assert b == pytest.approx(np.array([[1.0 - 2.142, 3.0]]))
    # Move 1 -> 2: d = 2 / 4.284 = 0.466853, previous d = 0: contraction 0.876657; r = 3.7556.
    b = sdr.update(np.array([2.0]))
    assert sdr.r == pytest.approx([3.7556], abs=1e-4)
    assert b == pytest.approx(np.array([[2.0 - 1.8778, 3.0]]), abs=1e-4)
    # Move back 2 -> 1: d = -2 / 3.7556 = -0.532545, c = -0.248621 (oscillation), c_hat = -0.498619,
    # gamma = (0.501381 + 0.7 * 1.498619) / 2 = 0.775207, contraction = 0.9 - 0.532545 * 0.124793
    # = 0.833543; r = 3.130455, window 1 +- 1.565228.
    b = sdr.update(np.array([1.0]))
    assert sdr.d == pytest.approx([-0.532538], abs=1e-5)
    assert sdr.r == pytest.approx([3.130455], abs=1e-5)
    assert b == pytest.approx(np.array([[1.0 - 1.565228, 1.0 + 1.565228]]), abs=1e-5)


def test_minimum_window_stays_inside_the_bounds():
    sdr = SequentialDomainReduction(np.array([[-3.0, 3.0], [-3.0, 3.0], [-3.0, 3.0]]), minimum_window=0.5)
    assert sdr.trim(np.array([[2.75, 3.05], [-0.1, 0.1], [-3.2, -2.9]])) == pytest.approx(
        np.array([[2.5, 3.0], [-0.25, 0.25], [-3.0, -2.5]])
    )
    # Repeated updates at one incumbent: 5.4 * 0.9^k falls below 0.5 after 23 iterations.
    for _ in range(22):
        sdr.update(np.array([2.9, 0.0, -1.0]))
    width = sdr.bounds[:, 1] - sdr.bounds[:, 0]
    assert width[0] == pytest.approx(0.5) and np.all(width[1:] > 0.5)  # dim 0 is trimmed at 3
    sdr.update(np.array([2.9, 0.0, -1.0]))
    assert sdr.bounds == pytest.approx(np.array([[2.5, 3.0], [-0.25, 0.25], [-1.25, -0.75]]))
    # r itself is not widened; in dimension 1 the incumbent never moved, so r = 5.4 * 0.9^23 there.
    assert sdr.r[1] == pytest.approx(5.4 * 0.9**23) and np.all(sdr.r < 0.5)
