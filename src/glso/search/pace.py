"""How fast a search run is going and about when it ends: the pace of its recent evaluations.

A run's evaluations do not cost the same: designs differ in size, a busy machine slows everything
down, and GLSO's Bayesian optimisation adds a GP fit to every evaluation after its random initial
points. An estimate from the run's average so far is therefore too optimistic once the costlier
phase starts, or once the machine gets busier. ``Pace`` times each counted evaluation from the
previous one (so searcher overhead, repeats and resampled invalid designs are included), and
estimates the time left from the mean of the last ``window`` of them *in the current phase*
(``phase_of``: a BO searcher's random initial points, ``info["phase"] == "init"``, or the rest): it
follows a change of pace within a few evaluations. Before a phase has two evaluations the last ones of the
previous phase stand in, and the estimate says so (``Estimate.provisional``).

During a BO run's initial points (``init`` of them) the BO's evaluations still ahead are counted at
``BO_COST`` times the initial points' pace: the BO's designs cost more to simulate (docs/search.md,
"Demo"), and an estimate at the initial points' pace alone came out about half of the truth.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

#: Evaluations whose mean gives the pace.
WINDOW = 5
#: A BO evaluation's time over an initial point's, on the demo's runs: 1.7 (CPU seconds, 10 initial
#: points and 15 BO evaluations) and 2.0 (wall seconds on idle cores, 20 and 20); docs/search.md.
BO_COST = 1.8


@dataclass(frozen=True, slots=True)
class Estimate:
    """Seconds per evaluation at the recent pace, the seconds left at it, and how it was made."""

    seconds_per_evaluation: float
    seconds_left: float
    evaluations: int  # how many evaluation times the mean is over
    provisional: bool  # the current phase has too few evaluations: the previous phase's stand in
    bo_cost: float | None = None  # the BO's evaluations ahead counted at this many times the pace

    def describe(self) -> str:
        """E.g. ``about 4 min left (24 s per evaluation over the last 5)``."""
        basis = f"{self.seconds_per_evaluation:.0f} s per evaluation over the last {self.evaluations}"
        if self.provisional:
            basis += ", of the previous phase"
        if self.bo_cost is not None:
            basis += f"; the BO's at {self.bo_cost:g}x"
        return f"about {duration(self.seconds_left)} left ({basis})"


def duration(seconds: float) -> str:
    """``45 s``, ``4 min``, ``1.5 h``: rounded as an estimate should be."""
    if seconds < 90:
        return f"{max(0, round(seconds))} s"
    if seconds < 90 * 60:
        return f"{round(seconds / 60)} min"
    return f"{seconds / 3600:.1f} h"


def phase_of(info: dict | None) -> str:
    """``init`` for a BO searcher's random initial points (glso, glso-turbo), else ``search``."""
    return "init" if (info or {}).get("phase") == "init" else "search"


class Pace:
    """Feed it every counted evaluation (``add``); ``estimate()`` is None until one has been timed.
    ``init``: the run's random initial points, if it is a BO run (module docstring)."""

    def __init__(
        self,
        budget: int,
        done: int = 0,
        window: int = WINDOW,
        clock: Callable[[], float] = time.monotonic,
        init: int = 0,
        bo_cost: float = BO_COST,
    ) -> None:
        self.budget = int(budget)
        self.init = int(init)
        self.bo_cost = float(bo_cost)
        self.done = int(done)
        self.window = max(1, int(window))
        self.clock = clock
        self.last = clock()  # the first evaluation is timed from the start
        self.times: list[tuple[float, str]] = []  # (seconds, phase) per counted evaluation

    def add(self, done: int, phase: str = "") -> None:
        """A counted evaluation ended; ``done`` counted so far, ``phase`` the searcher's phase."""
        now = self.clock()
        self.times.append((now - self.last, str(phase)))
        self.last = now
        self.done = int(done)

    def estimate(self) -> Estimate | None:
        if not self.times:
            return None
        phase = self.times[-1][1]
        current = [s for s, p in self.times if p == phase][-self.window :]
        provisional = len(current) < 2 < len(self.times)
        chosen = [s for s, _ in self.times][-self.window :] if provisional else current
        per = sum(chosen) / len(chosen)
        left = max(0, self.budget - self.done) * per
        bo_ahead = self.budget - max(self.done, self.init)
        if phase == "init" and self.init > 0 and bo_ahead > 0:
            left = (max(0, self.init - self.done) + bo_ahead * self.bo_cost) * per
            return Estimate(per, left, len(chosen), provisional, self.bo_cost)
        return Estimate(per, left, len(chosen), provisional)


__all__ = ["BO_COST", "WINDOW", "Estimate", "Pace", "duration", "phase_of"]
