"""Locomotion tasks: a terrain, the MPPI schedule and RoboGrammar's dot-product objective.

Every task is a ``ForwardSpeedTask`` in RoboGrammar's terms (reference §6): time step 1/240 s,
16 physics steps per control step, 128 control steps, discount 0.99 per control step and horizon 16
(32 on ``wall``). The objective weights are given in RoboGrammar's y-up world frame; the MuJoCo port
maps them into its own frame (``glso.sim``), so a robot at rest, upright and facing +x scores 4.0
per physics step and each m/s of forward speed adds 2. Results above ``result_bound`` are treated as
simulation blow-ups.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from glso.errors import SimulationError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Task:
    """One forward-locomotion task.

    ``horizon`` is the MPPI planning horizon in control steps at ``paper`` fidelity (the fidelity
    presets scale it); ``interval`` is the number of physics steps per control step and
    ``episode_len`` the number of control steps in an episode.
    """

    name: str
    terrain: str
    horizon: int = 16
    episode_len: int = 128
    interval: int = 16
    discount: float = 0.99
    time_step: float = 1.0 / 240.0
    base_dir_weight: Vec3 = (-2.0, 0.0, 0.0)
    base_up_weight: Vec3 = (0.0, 2.0, 0.0)
    base_vel_weight: Vec3 = (2.0, 0.0, 0.0)
    result_bound: float = 10.0
    terrain_seed: int = 0
    description: str = ""

    @property
    def episode_steps(self) -> int:
        """Physics steps in one episode (2048 for every task)."""
        return self.episode_len * self.interval

    def with_seed(self, terrain_seed: int) -> Task:
        """The same task on a terrain drawn with another seed."""
        return replace(self, terrain_seed=int(terrain_seed))


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        Task("flat", "flat", description="flat ground, friction 0.5 (0.45 effective)"),
        Task("frozen", "frozen", description="flat ice, friction 0.05 (0.045 effective)"),
        Task("ridged", "ridged", description="20 low ridges rising from 0.02 m to 0.40 m"),
        Task("wall", "wall", horizon=32, description="a corridor of 10 staggered walls"),
        Task("gap", "gap", description="21 platforms separated by 0.1-0.5 m gaps"),
        Task("stepped", "stepped", description="41 platforms, a random walk of step heights"),
        Task("hill", "hill", description="a random heightfield, 0.5 m relief"),
    )
}


def task_names() -> list[str]:
    return list(TASKS)


def get_task(name: str | Task, terrain_seed: int | None = None) -> Task:
    """Look a task up by name (``Task`` objects pass through); ``terrain_seed`` overrides the seed."""
    if isinstance(name, Task):
        task = name
    else:
        key = str(name).strip().lower()
        if key not in TASKS:
            raise SimulationError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
        task = TASKS[key]
    if terrain_seed is not None and terrain_seed != task.terrain_seed:
        task = task.with_seed(terrain_seed)
    return task


__all__ = ["TASKS", "Task", "get_task", "task_names"]
