"""glso.search.pace: the time left at the pace of the recent evaluations of the current phase."""

from __future__ import annotations

import pytest

from glso.search.pace import Pace, duration, phase_of


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_estimate_follows_the_recent_pace_not_the_average():
    clock = Clock()
    pace = Pace(budget=40, clock=clock)
    assert pace.estimate() is None  # nothing timed yet
    for done in range(1, 11):  # ten quick evaluations of the initial phase
        clock.now += 10.0
        pace.add(done, "init")
    first = pace.estimate()
    assert first.seconds_per_evaluation == 10.0 and first.seconds_left == 300.0
    assert first.evaluations == 5 and not first.provisional
    clock.now += 40.0  # the search phase costs more (a GP fit per evaluation)
    pace.add(11, "search")
    switched = pace.estimate()
    assert switched.provisional and switched.seconds_per_evaluation == pytest.approx(16.0)
    assert "of the previous phase" in switched.describe()
    for done in range(12, 17):
        clock.now += 40.0
        pace.add(done, "search")
    late = pace.estimate()
    assert late.seconds_per_evaluation == 40.0 and late.seconds_left == 24 * 40.0
    assert late.describe() == "about 16 min left (40 s per evaluation over the last 5)"
    # the run's average (about 23 s) would have promised about 9 minutes
    assert (clock.now - 100.0) / 16 * 24 < 0.6 * late.seconds_left


def test_a_resumed_run_counts_only_what_is_left():
    clock = Clock()
    pace = Pace(budget=10, done=8, clock=clock)
    clock.now += 5.0
    pace.add(9, "search")
    assert pace.estimate().seconds_left == 5.0
    clock.now += 5.0
    pace.add(10, "search")
    assert pace.estimate().seconds_left == 0.0


def test_durations_and_phases():
    assert [duration(s) for s in (0.4, 45, 89.6, 240, 5399, 5400, 9000)] == [
        "0 s", "45 s", "90 s", "4 min", "90 min", "1.5 h", "2.5 h",
    ]  # fmt: skip
    assert phase_of({"phase": "init"}) == "init"
    assert phase_of({"phase": "ei"}) == phase_of({"phase": "bo"}) == "search"
    assert phase_of({}) == phase_of(None) == "search"


def test_during_the_initial_points_the_bo_ahead_counts_at_its_higher_cost():
    from glso.search.pace import BO_COST

    clock = Clock()
    pace = Pace(budget=25, clock=clock, init=10)
    for done in range(1, 6):
        clock.now += 10.0
        pace.add(done, "init")
    early = pace.estimate()
    assert early.seconds_left == pytest.approx((5 + 15 * BO_COST) * 10.0) and early.bo_cost == BO_COST
    assert early.describe().endswith(f"over the last 5; the BO's at {BO_COST:g}x)")
    for done in range(6, 12):
        clock.now += 10.0
        pace.add(done, "init" if done <= 10 else "search")
    assert pace.estimate().bo_cost is None  # the BO's own pace from its first evaluation on
    plain = Pace(budget=25, clock=clock)  # not a BO run: the pace alone
    clock.now += 10.0
    plain.add(1, "init")
    assert plain.estimate().seconds_left == 240.0 and plain.estimate().bo_cost is None
