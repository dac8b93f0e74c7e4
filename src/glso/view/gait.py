"""A design's gait as a sequence of poses: what ``glso view`` plays.

``record_gait`` replays a ``dof x steps`` input sequence open-loop on the task's model (the exact
replay of ``glso replay``, so the poses are those of the evaluated episode) and keeps the pose
(``qpos``) after every control step: one pose per 16 physics steps, 1/15 s of simulated time for the
built-in tasks. ``gait_of`` first computes the inputs with MPPI (``glso.control.evaluate``) when none
are given. ``Gait.pose_at(t)`` interpolates between the recorded poses (positions linearly, the free
joint's orientation along the shortest rotation, through MuJoCo's ``mj_differentiatePos`` and
``mj_integratePos``), so a viewer can draw it at any frame rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from glso.control.evaluate import (
    as_robot,
    check_inputs,
    evaluate,
    quiet_mujoco_warnings,
    replay_episode_of,
)
from glso.control.fidelity import get_fidelity
from glso.control.task import Task, get_task
from glso.errors import SimulationError
from glso.sim.render import subject_size


@dataclass(frozen=True)
class Gait:
    """Poses of one episode on one compiled model.

    ``poses`` is ``(frames, nq)``: the rest pose, then the pose after each executed control step;
    ``frame_time`` the simulated seconds between two poses; ``reward`` the episode's score (the
    task's mean per-step reward, NaN when the simulation blew up); ``source`` says where the inputs
    came from (an inputs file, or MPPI at a fidelity and seed).
    """

    model: mujoco.MjModel
    poses: np.ndarray
    frame_time: float
    reward: float
    stable: bool
    source: str
    task: str
    root_body: int = 1
    size: float = 1.0  # diagonal of the robot's bounding box at rest (m)

    @property
    def duration(self) -> float:
        """Simulated seconds from the rest pose to the last pose."""
        return (len(self.poses) - 1) * self.frame_time

    def pose_at(self, t: float) -> np.ndarray:
        """The pose at simulated time ``t`` (clamped to the episode), interpolated between frames."""
        if len(self.poses) == 1 or t <= 0:
            return self.poses[0].copy()
        x = min(t / self.frame_time, len(self.poses) - 1)
        i = min(math.floor(x), len(self.poses) - 2)
        alpha = x - i
        velocity = np.zeros(self.model.nv)
        mujoco.mj_differentiatePos(self.model, velocity, 1.0, self.poses[i], self.poses[i + 1])
        pose = self.poses[i].copy()
        mujoco.mj_integratePos(self.model, pose, velocity, alpha)
        return pose


def record_gait(design: Any, task: Task | str, inputs: Any, *, source: str = "inputs") -> Gait:
    """Replay ``inputs`` (``dof x steps``) open-loop on ``task`` and keep the pose after each step.

    Raises ``SimulationError`` for inputs of the wrong shape or a design that self-collides at rest.
    """
    task = get_task(task)
    robot = as_robot(design)
    arr = check_inputs(inputs, robot.n_dofs)
    poses: list[np.ndarray] = []

    def keep(model: mujoco.MjModel, data: mujoco.MjData, j: int) -> None:
        if j < 0:  # the rest pose, as placed by the presimulation
            mujoco.mj_forward(model, data)
        poses.append(data.qpos.copy())

    with quiet_mujoco_warnings():
        episode, prepared = replay_episode_of(robot, task, arr, on_step=keep)
    rest = mujoco.MjData(prepared.model)
    rest.qpos[:] = poses[0]
    mujoco.mj_forward(prepared.model, rest)
    root = prepared.sim.root_body
    reward = float(episode.score) if episode.physics_steps else float("nan")
    return Gait(
        model=prepared.model,
        poses=np.array(poses),
        frame_time=task.interval * task.time_step,
        reward=reward,
        stable=bool(episode.stable),
        source=source,
        task=task.name,
        root_body=root,
        size=subject_size(prepared.model, rest, root),
    )


def gait_of(
    design: Any,
    task: Task | str,
    inputs: Any = None,
    *,
    fidelity: str = "fast",
    seed: int = 0,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    source: str | None = None,
) -> Gait:
    """The gait to show: ``inputs`` replayed, or, when None, the inputs of one MPPI episode at
    ``fidelity`` with ``seed`` (``progress(done, total)`` after each control step)."""
    task = get_task(task)
    robot = as_robot(design)
    if inputs is not None:
        return record_gait(robot, task, inputs, source=source or "inputs")
    fid = get_fidelity(fidelity)
    result = evaluate(robot, task, fid, seed, threads, "reject", progress=progress)
    if result.inputs is None:
        raise SimulationError(f"the design is invalid ({result.reason}): it has no gait to show")
    label = source or f"MPPI at {fid.name} fidelity, seed {seed}"
    return record_gait(robot, task, result.inputs, source=label)


__all__ = ["Gait", "gait_of", "record_gait"]
