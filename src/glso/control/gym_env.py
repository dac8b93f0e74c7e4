"""``glso/Locomotion-v0``: one design on one task as a Gymnasium environment.

The environment is the simulation an evaluation runs (``glso.control.evaluate``), stepped from the
outside: the same presimulated placement, the same compiled model, the same main-simulation step
(``glso.control.mppi.step_main``), so an episode's rewards are exactly the rewards an evaluation or a
replay of the same inputs records.

* **One step is one control step**: the action (one target per motor, DOF order) is held for the
  task's ``interval`` physics steps (16 for every built-in task, 1/15 s), and the step's reward is the
  mean of the task's per-physics-step rewards over them. The mean reward of an episode is therefore
  the task's score of the executed inputs (RoboGrammar's mean per-step reward), the number
  ``glso.replay`` returns for them.
* **Actions** are RoboGrammar's joint inputs: a position target in radians for a position-controlled
  hinge, a velocity input for a velocity-controlled one (wheels). RoboGrammar neither clips its inputs
  nor limits its joints, and neither does this environment: the action space is the box
  ``[-pi, pi]`` per motor (what ``action_space.sample()`` draws from), and a larger input is applied
  as it is.
* **Observations** (float64, ``13 + 2 * n_dofs``): the root link's position (3, world frame, metres,
  z up, x forward) and orientation quaternion (4, w x y z), the hinge angles (n_dofs, DOF order,
  radians), the root's linear velocity (3, world frame) and angular velocity (3, its own frame:
  MuJoCo's free-joint velocity), the hinge velocities (n_dofs). Unbounded.
* **Episodes** start from the design's rest pose on the task's start (deterministic: ``reset(seed)``
  seeds only ``np_random``, which nothing here draws from) and are truncated after the task's
  ``episode_len`` control steps (128: 2048 physics steps) or ``episode_steps``. An episode terminates
  early when the simulation blows up (MuJoCo resets a non-finite state, or a reward is not finite),
  where an evaluation would mark the design ``unstable``; that step's reward is 0 and
  ``info["unstable"]`` is true.
* ``info``: ``physics_steps`` (of the episode so far) and ``unstable``; after every step also ``score``
  (the mean per-physics-step reward of the episode so far: at the last step, the task's score).

``render_mode="rgb_array"`` films the robot from a camera that follows it (``glso.sim.render``), one
frame per control step (``render_fps`` 15), with a line on the ground where the episode started and
how far the robot has come along x (from the first frame rendered after ``reset``). A self-colliding
design has no simulation (RoboGrammar scores it invalid) and is refused when the environment is made.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from glso.errors import SimulationError
from glso.gymnasium_registration import ENV_ID
from glso.sim.render import Frames

from .evaluate import Prepared, prepare, quiet_mujoco_warnings
from .mppi import bad_state_count, main_state_ok, step_main
from .task import Task, get_task

#: Half-width of the action box in radians (a hint for samplers; actions are not clipped).
ACTION_BOUND = math.pi


class LocomotionEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """A design (path, ``Design``, graph or ``Robot``) on a task (name, task-file path or ``Task``)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        design: Any,
        task: str | Task = "flat",
        *,
        terrain_seed: int | None = None,
        episode_steps: int | None = None,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise SimulationError(
                f"render_mode {render_mode!r} is not supported; valid: "
                + ", ".join(self.metadata["render_modes"])
            )
        self.task = get_task(task, terrain_seed)
        self.episode_steps = self.task.episode_len if episode_steps is None else int(episode_steps)
        if self.episode_steps < 1:
            raise SimulationError(f"episode_steps must be at least 1, got {episode_steps}")
        with quiet_mujoco_warnings():
            self.prepared: Prepared = prepare(design, self.task)
        if self.prepared.self_collision:
            raise SimulationError("the design self-collides at rest; it has no simulation to step")
        self.sim = self.prepared.sim
        self.model: mujoco.MjModel = self.sim.model
        self.reward_fn = self.prepared.reward_fn
        self.n_dofs = int(self.model.nu)
        self.interval = int(self.task.interval)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / (self.task.time_step * self.interval))}
        self.render_mode = render_mode
        self._size = (int(width), int(height))
        free = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, self.sim.parts.free_joint))
        self._root_qpos = int(self.model.jnt_qposadr[free])
        self._root_qvel = int(self.model.jnt_dofadr[free])
        self._dof_qpos = np.array(self.sim.dof_qpos, dtype=int)
        self._dof_qvel = np.array(self.sim.dof_qvel, dtype=int)
        self.action_space = spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(self.n_dofs,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(13 + 2 * self.n_dofs,), dtype=np.float64)
        self._sensor = np.empty((self.interval, self.model.nsensordata))
        self._frames: Any = None
        self.data: mujoco.MjData = self.sim.make_data()
        self._new_episode()

    # -- the episode -------------------------------------------------------------------------------
    def _new_episode(self) -> None:
        self.data = self.sim.make_data()  # fresh, as an evaluation starts: bit-identical trajectories
        self.steps = 0
        self.rewards = np.zeros(self.episode_steps * self.interval)  # per physics step, as evaluations keep
        self.unstable = False
        self._bad_before = bad_state_count(self.data)
        self.episodes = getattr(self, "episodes", -1) + 1
        if self._frames is not None:
            self._frames.restart()  # the film's start line and distance: from this episode's start

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._new_episode()
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.unstable:
            raise SimulationError("the episode has terminated (the simulation blew up); call reset()")
        column = np.asarray(action, dtype=np.float64).reshape(-1)
        if column.shape != (self.n_dofs,):
            raise SimulationError(f"an action has {self.n_dofs} values (one per motor), got {column.size}")
        with quiet_mujoco_warnings():
            rewards = step_main(self.model, self.data, column, self.interval, self.reward_fn, self._sensor)
        self.steps += 1
        finite = bool(np.isfinite(rewards).all())
        if not finite or not main_state_ok(self.data, self._bad_before):
            self.unstable = True
            return self._observation(), 0.0, True, False, self._info()
        if self.steps <= self.episode_steps:  # past the end (a TimeLimit of its own) nothing is kept
            self.rewards[(self.steps - 1) * self.interval : self.steps * self.interval] = rewards
        truncated = self.steps >= self.episode_steps
        return self._observation(), float(rewards.mean()), False, truncated, self._info()

    @property
    def score(self) -> float:
        """The mean per-physics-step reward of the episode so far (NaN before the first step)."""
        n = min(self.steps - self.unstable, self.episode_steps) * self.interval
        return float(self.rewards[:n].mean()) if n else math.nan

    def _observation(self) -> np.ndarray:
        qpos, qvel = self.data.qpos, self.data.qvel
        parts = (
            qpos[self._root_qpos : self._root_qpos + 7],
            qpos[self._dof_qpos],
            qvel[self._root_qvel : self._root_qvel + 6],
            qvel[self._dof_qvel],
        )
        obs = np.concatenate(parts).astype(np.float64)
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0) if self.unstable else obs

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"physics_steps": self.steps * self.interval, "unstable": self.unstable}
        if self.steps:
            info["score"] = self.score
        return info

    # -- rendering ---------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._frames is None:
            self._frames = Frames(self.sim, *self._size, marks=True)
        return self._frames.render(self.data)

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None


__all__ = ["ACTION_BOUND", "ENV_ID", "LocomotionEnv"]
