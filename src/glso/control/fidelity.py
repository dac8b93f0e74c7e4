"""Fidelity presets: how much MPPI work one design evaluation does.

* ``paper`` -- RoboGrammar's schedule exactly (``design_search.py``): 512 samples for the first update,
  then 64 per control step, the task's horizon (16, or 32 on ``wall``), 128 control steps of 16
  physics steps. About 2.24 M physics steps per evaluation.
* ``fast`` -- a cheaper schedule for experiments on a small machine: 128 samples first, then 32, and
  half the task's horizon (8, or 16 on ``wall``); the episode itself (128 x 16 steps, so the score's
  definition) is unchanged. About 0.55 M physics steps, 4x cheaper. Its scores track ``paper``'s
  ranking of designs; the measured Spearman rank correlation is in ``benchmarks/RESULTS.md``.
* ``smoke`` -- tiny, for tests: 8 samples, a quarter of the horizon (4), 8 control steps.
"""

from __future__ import annotations

from dataclasses import dataclass

from glso.errors import SimulationError

from .mppi import MPPIParams
from .task import Task


@dataclass(frozen=True, slots=True)
class Fidelity:
    """An MPPI schedule relative to a task: sample counts, horizon scale, episode length."""

    name: str
    first_samples: int
    samples: int
    horizon_scale: float = 1.0
    episode_len: int | None = None  # None: the task's
    description: str = ""

    def horizon(self, task: Task) -> int:
        return max(2, round(task.horizon * self.horizon_scale))

    def params(self, task: Task) -> MPPIParams:
        """The MPPI parameters of this fidelity on ``task``."""
        return MPPIParams(
            horizon=self.horizon(task),
            interval=task.interval,
            episode_len=task.episode_len if self.episode_len is None else self.episode_len,
            first_samples=self.first_samples,
            samples=self.samples,
            kappa=1.0,
            discount=task.discount,
        )


FIDELITIES: dict[str, Fidelity] = {
    f.name: f
    for f in (
        Fidelity("paper", 512, 64, 1.0, None, "RoboGrammar's schedule (512 then 64 samples)"),
        Fidelity("fast", 128, 32, 0.5, None, "128 then 32 samples, half horizon"),
        Fidelity("smoke", 8, 8, 0.25, 8, "tiny schedule for tests (8 control steps)"),
    )
}


def get_fidelity(name: str | Fidelity) -> Fidelity:
    """Look a preset up by name (``Fidelity`` objects pass through)."""
    if isinstance(name, Fidelity):
        return name
    key = str(name).strip().lower()
    if key not in FIDELITIES:
        raise SimulationError(f"unknown fidelity {name!r}; valid fidelities: {', '.join(FIDELITIES)}")
    return FIDELITIES[key]


__all__ = ["FIDELITIES", "Fidelity", "get_fidelity"]
