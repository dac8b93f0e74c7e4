"""Design evaluation: presimulation, one MPPI episode on a task, and the invalid-design policies.

``evaluate`` follows RoboGrammar's ``simulate`` + ``RobotDesignEnv.get_result`` (RoboGrammar's
``design_search.py``; docs/simulation.md):

1. presimulate: place the robot (front-most point at x = 0, lowest point on the ground) and test the
   rest pose for self-collision; a self-colliding design is invalid (reason ``"self_collision"``);
2. run one MPPI episode from that placement on the task's terrain; the score is the mean per-step
   reward of the executed episode;
3. a simulation that blows up (MuJoCo detects a non-finite/huge state and resets it, or a reward is
   not finite) or whose score exceeds the task's ``result_bound`` (10) is invalid (``"unstable"``).

Invalid designs never raise. Two policies decide their reported reward:

* ``REJECT_INVALID`` (``"reject"``, RoboGrammar's search code): ``reward`` is ``None``;
* ``SCORE_INVALID`` (GLSO's Bayesian optimisation): ``reward`` is 3.8 for self-collision and 4.0 for
  a blow-up, still marked ``valid = False`` with the reason. Its value is ``"glso"``, the paper's
  name, kept because stored runs record it and ``--invalid-policy`` takes it.

``engine`` picks where MPPI's sample rollouts run (``glso.sim.engines``: ``mujoco``, the default, or
``warp``/``mjx`` on a GPU); the result states the engine and the device it ran on.

``replay`` re-runs a saved ``dof x n`` input sequence open-loop on the same model and returns its
mean per-step reward; for the inputs an evaluation saved it equals that evaluation's score exactly.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from glso.design.design_file import load_design
from glso.design.mjcf import MotorModel, install_mujoco_warning_handler
from glso.design.robot import Robot, build_robot
from glso.errors import SimulationError
from glso.limits import check_seed, check_threads
from glso.sim.engines import EngineSpec, engine_device, parse_engine
from glso.sim.model import N_BASE_SENSORDATA, build_model, presimulate, reward_weights

from .fidelity import Fidelity, get_fidelity
from .mppi import (
    Episode,
    RewardFn,
    default_threads,
    linear_sensor_reward,
    replay_episode,
    run_episode,
    run_episodes,
)
from .task import Task, get_task

#: Rewards GLSO's Bayesian optimisation assigns to invalid designs.
GLSO_INVALID_REWARD = {"self_collision": 3.8, "unstable": 4.0}
#: The invalid policy that reports no reward for an invalid design (RoboGrammar's searches).
REJECT_INVALID = "reject"
#: The invalid policy that scores invalid designs with ``GLSO_INVALID_REWARD`` (GLSO's BO). The value
#: is the paper's name; stored runs record it and ``--invalid-policy`` takes it, so it stays.
SCORE_INVALID = "glso"
INVALID_POLICIES = (REJECT_INVALID, SCORE_INVALID)

#: A hook that may modify the compiled model before simulation (tests, calibration).
ModelHook = Callable[[mujoco.MjModel], None]

#: The logger ``glso.design.mjcf`` routes MuJoCo's warnings to.
MUJOCO_LOGGER = "glso.mujoco"


class _WarningCounter(logging.Filter):
    """Counts and drops MuJoCo warnings (sampled rollouts of bad gaits blow up routinely)."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        self.count += 1
        return False


@contextlib.contextmanager
def quiet_mujoco_warnings():
    """Drop MuJoCo warnings inside the block; yields the counter (``.count``)."""
    install_mujoco_warning_handler()
    logger = logging.getLogger(MUJOCO_LOGGER)
    counter = _WarningCounter()
    logger.addFilter(counter)
    try:
        yield counter
    finally:
        logger.removeFilter(counter)


@dataclass
class EvalResult:
    """The outcome of one design evaluation."""

    task: str
    fidelity: str
    reward: float | None  # the reported reward (see the invalid policy)
    valid: bool
    reason: str | None  # None, "self_collision" or "unstable"
    seconds: float
    physics_steps: int
    inputs: np.ndarray | None  # executed inputs, dof x control steps (None: not simulated)
    score: float | None = None  # the raw episode mean, even when invalid
    seed: int = 0
    threads: int = 1
    terrain_seed: int = 0
    invalid_policy: str = "reject"
    n_dofs: int = 0
    control_steps: int = 0
    mujoco_warnings: int = 0  # MuJoCo instability warnings seen (rollouts included)
    engine: str = "mujoco"  # the rollout engine (glso.sim.engines)
    device: str = "cpu"  # where the rollouts ran
    rewards: np.ndarray | None = field(default=None, repr=False)  # per physics step

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (no arrays)."""

        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "task": self.task,
            "fidelity": self.fidelity,
            "reward": num(self.reward),
            "valid": self.valid,
            "reason": self.reason,
            "seconds": round(self.seconds, 4),
            "physics_steps": int(self.physics_steps),
            "score": num(self.score),
            "seed": self.seed,
            "threads": self.threads,
            "terrain_seed": self.terrain_seed,
            "invalid_policy": self.invalid_policy,
            "n_dofs": self.n_dofs,
            "control_steps": self.control_steps,
            "mujoco_warnings": self.mujoco_warnings,
            "engine": self.engine,
            "device": self.device,
        }


# -- building -------------------------------------------------------------------------------------


def as_robot(design: Any) -> Robot:
    """A ``Robot`` from a Robot, a ``Design`` (anything with ``.graph``), a graph or a design path."""
    if isinstance(design, Robot):
        return design
    if isinstance(design, str | os.PathLike):
        design = load_design(Path(design))
    graph = getattr(design, "graph", design)
    return build_robot(graph)


@dataclass
class Prepared:
    """A robot placed on a task: the compiled model (None for a self-colliding design)."""

    robot: Robot
    task: Task
    self_collision: bool
    sim: Any = None  # glso.sim.model.SimModel
    reward_fn: RewardFn | None = None

    @property
    def model(self) -> mujoco.MjModel:
        return self.sim.model

    def make_data(self) -> mujoco.MjData:
        return self.sim.make_data()


def task_reward(task: Task, n_dofs: int = 0) -> RewardFn:
    """The task's dot-product objective as a vectorised function of sensor data.

    With a ``power_weight`` or an ``energy_weight`` the model carries the power sensors
    (``glso.sim.model.add_power_sensors`` of ``n_dofs`` motors) and the reward adds
    ``power_weight * sum(force * velocity) - energy_weight * sum(|force * velocity|)``."""
    linear = linear_sensor_reward(
        reward_weights(task.base_dir_weight, task.base_up_weight, task.base_vel_weight)
    )
    if not task.uses_power or n_dofs == 0:
        return linear
    signed, charge = float(task.power_weight), float(task.energy_weight)
    frc = slice(N_BASE_SENSORDATA, N_BASE_SENSORDATA + n_dofs)
    vel = slice(N_BASE_SENSORDATA + n_dofs, N_BASE_SENSORDATA + 2 * n_dofs)

    def reward(sensordata: np.ndarray) -> np.ndarray:
        power = sensordata[..., frc] * sensordata[..., vel]
        out = linear(sensordata)
        if signed:
            out = out + signed * np.sum(power, axis=-1)
        if charge:
            out = out - charge * np.sum(np.abs(power), axis=-1)
        return out

    return reward


def prepare(
    design: Any,
    task: Task | str,
    *,
    motor: MotorModel | None = None,
    options: Any = None,
    model_hook: ModelHook | None = None,
    build_self_colliding: bool = False,
) -> Prepared:
    """Presimulate ``design`` and compile it on the task's terrain.

    A self-colliding design is not compiled unless ``build_self_colliding`` (rendering) is set.
    """
    install_mujoco_warning_handler()
    robot = as_robot(design)
    task = get_task(task)
    presim = presimulate(robot, motor=motor, options=options)
    prepared = Prepared(robot=robot, task=task, self_collision=presim.self_collision)
    if presim.self_collision and not build_self_colliding:
        return prepared
    sim = build_model(
        robot,
        task.build_terrain(),
        init_pos=presim.init_pos,
        motor=motor,
        options=options,
        power_sensors=task.uses_power,
    )
    if model_hook is not None:
        model_hook(sim.model)
    prepared.sim = sim
    prepared.reward_fn = task_reward(task, robot.n_dofs)
    return prepared


# -- evaluation -----------------------------------------------------------------------------------


def _invalid(reason: str, policy: str) -> float | None:
    return GLSO_INVALID_REWARD[reason] if policy == SCORE_INVALID else None


def evaluate(
    design: Any,
    task: Task | str,
    fidelity: str | Fidelity = "paper",
    seed: int = 0,
    threads: int | None = None,
    invalid_policy: str = "reject",
    *,
    terrain_seed: int | None = None,
    motor: MotorModel | None = None,
    options: Any = None,
    model_hook: ModelHook | None = None,
    progress: Callable[[int, int], None] | None = None,
    reproduce: bool = False,
    engine: str | EngineSpec = "mujoco",
) -> EvalResult:
    """Evaluate a design (``Robot``, ``Design``, graph or design path) on a task with MPPI.

    ``seed`` seeds the optimiser (RoboGrammar's ``opt_seed``); the same seed and thread count give
    bit-identical results. ``threads`` defaults to the CPUs available; ``reproduce``: the evaluation
    repeats a stored one with its thread count, which may then exceed this machine's CPUs (a warning,
    ``glso.limits.check_threads``). ``progress(done, total)`` is called after every control step.
    ``engine`` runs the MPPI sample rollouts (``mujoco``, ``warp``, ``mjx``, ``warp:cpu``,
    ``mjx:cpu``; see ``glso.sim.engines``); a missing engine or device raises ``EngineError`` before
    anything is simulated.
    """
    if invalid_policy not in INVALID_POLICIES:
        raise SimulationError(
            f"unknown invalid policy {invalid_policy!r}; valid: {', '.join(INVALID_POLICIES)}"
        )
    seed = check_seed(seed, "seed")
    threads = None if threads is None else check_threads(threads, "threads", reproduce=reproduce)
    task = get_task(task, terrain_seed)
    fid = get_fidelity(fidelity)
    spec = parse_engine(engine)
    engine_device(spec)  # refuses a missing engine or device before anything is simulated
    with quiet_mujoco_warnings() as warnings:
        result = _evaluate(
            design, task, fid, seed, threads, invalid_policy, motor, options, model_hook, progress, spec
        )
    result.engine = spec.name  # result.device: the episode's (cpu where no rollout ran)
    result.mujoco_warnings = warnings.count
    return result


def _evaluate(
    design: Any,
    task: Task,
    fid: Fidelity,
    seed: int,
    threads: int | None,
    invalid_policy: str,
    motor: MotorModel | None,
    options: Any,
    model_hook: ModelHook | None,
    progress: Callable[[int, int], None] | None,
    engine: EngineSpec,
) -> EvalResult:
    start = time.perf_counter()
    params = fid.params(task)
    nthread = default_threads() if threads is None else max(1, int(threads))
    prepared = prepare(design, task, motor=motor, options=options, model_hook=model_hook)
    common = _common(task, fid, seed, nthread, invalid_policy, prepared.robot.n_dofs)
    if prepared.self_collision:
        return EvalResult(
            reward=_invalid("self_collision", invalid_policy),
            valid=False,
            reason="self_collision",
            seconds=time.perf_counter() - start,
            physics_steps=1,
            inputs=None,
            **common,
        )
    model = prepared.model
    data = prepared.make_data()
    if model.nu == 0:
        # Nothing to optimise: every sample is the same (empty) input; just run the episode.
        zero = np.zeros((0, params.episode_len))
        episode = replay_episode(model, data, prepared.reward_fn, zero, params.interval)
        if progress is not None:
            progress(params.episode_len, params.episode_len)
    else:
        episode = run_episode(
            model,
            data,
            prepared.reward_fn,
            params,
            seed=int(seed),
            nthread=nthread,
            progress=progress,
            engine=engine,
        )
    return _result(episode, task, invalid_policy, time.perf_counter() - start, common)


def _common(task: Task, fid: Fidelity, seed: int, nthread: int, policy: str, n_dofs: int) -> dict[str, Any]:
    """The fields every ``EvalResult`` of one evaluation setting shares."""
    return dict(
        task=task.name,
        fidelity=fid.name,
        seed=int(seed),
        threads=nthread,
        terrain_seed=task.terrain_seed,
        invalid_policy=policy,
        n_dofs=n_dofs,
    )


def evaluate_seeds(
    design: Any,
    task: Task | str,
    fidelity: str | Fidelity = "paper",
    seeds: list[int] | tuple[int, ...] = (0,),
    threads: int | None = None,
    invalid_policy: str = "reject",
    *,
    terrain_seed: int | None = None,
    engine: str | EngineSpec = "mujoco",
    progress: Callable[[int, int], None] | None = None,
) -> list[EvalResult]:
    """``evaluate`` of one design with several MPPI seeds, the episodes in lockstep: each update's
    samples of every seed as one batch of rollouts (``glso.control.mppi.run_episodes``), so a GPU
    engine gets ``len(seeds)`` times the worlds. Each result equals ``evaluate`` with its seed on the
    same engine (rollouts are independent); ``seconds`` is the batch's time divided by the seeds."""
    if invalid_policy not in INVALID_POLICIES:
        raise SimulationError(
            f"unknown invalid policy {invalid_policy!r}; valid: {', '.join(INVALID_POLICIES)}"
        )
    seeds = [check_seed(s, "seed") for s in seeds]
    if not seeds:
        raise SimulationError("evaluate_seeds needs at least one seed")
    threads = None if threads is None else check_threads(threads, "threads")
    task = get_task(task, terrain_seed)
    fid = get_fidelity(fidelity)
    spec = parse_engine(engine)
    engine_device(spec)
    start = time.perf_counter()
    with quiet_mujoco_warnings() as warnings:
        params = fid.params(task)
        nthread = default_threads() if threads is None else max(1, int(threads))
        prepared = prepare(design, task)
        if prepared.self_collision or prepared.model.nu == 0:
            results = [
                _evaluate(design, task, fid, s, threads, invalid_policy, None, None, None, None, spec)
                for s in seeds
            ]
        else:
            datas = [prepared.make_data() for _ in seeds]
            episodes = run_episodes(
                prepared.model, datas, prepared.reward_fn, params, seeds, nthread, spec, progress
            )
            seconds = (time.perf_counter() - start) / len(seeds)
            results = [
                _result(
                    episode,
                    task,
                    invalid_policy,
                    seconds,
                    _common(task, fid, seed, nthread, invalid_policy, prepared.robot.n_dofs),
                )
                for seed, episode in zip(seeds, episodes, strict=True)
            ]
    for result in results:
        result.engine = spec.name
        result.mujoco_warnings = warnings.count
    return results


def _result(episode: Episode, task: Task, policy: str, seconds: float, common: dict[str, Any]) -> EvalResult:
    score = episode.score
    stable = episode.stable and math.isfinite(score) and score <= task.result_bound
    reason = None if stable else "unstable"
    return EvalResult(
        reward=score if stable else _invalid("unstable", policy),
        valid=stable,
        reason=reason,
        seconds=seconds,
        physics_steps=episode.physics_steps,
        inputs=episode.inputs,
        score=score if math.isfinite(score) else None,
        control_steps=episode.inputs.shape[1],
        rewards=episode.rewards,
        device=episode.device,
        **common,
    )


def check_inputs(inputs: Any, n_dofs: int) -> np.ndarray:
    """Validate a saved input sequence: a finite ``dof x n`` array of floats, ``n >= 1``."""
    try:
        arr = np.asarray(inputs, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"inputs are not a numeric array ({exc})") from None
    if arr.ndim != 2 or arr.shape[0] != n_dofs:
        raise SimulationError(f"inputs have shape {arr.shape}; this design needs ({n_dofs}, control steps)")
    if arr.shape[1] == 0:
        raise SimulationError("inputs have no control steps")
    if not np.isfinite(arr).all():
        raise SimulationError("inputs contain non-finite values")
    return arr


def replay_episode_of(
    design: Any,
    task: Task | str,
    inputs: Any,
    *,
    terrain_seed: int | None = None,
    motor: MotorModel | None = None,
    options: Any = None,
    model_hook: ModelHook | None = None,
    on_step: Callable[[mujoco.MjModel, mujoco.MjData, int], None] | None = None,
) -> tuple[Episode, Prepared]:
    """Replay ``inputs`` open-loop; ``on_step(model, data, j)`` runs after each control step."""
    task = get_task(task, terrain_seed)
    prepared = prepare(design, task, motor=motor, options=options, model_hook=model_hook)
    if prepared.self_collision:
        raise SimulationError("the design self-collides at rest; it has no episode to replay")
    arr = check_inputs(inputs, prepared.robot.n_dofs)
    data = prepared.make_data()
    if on_step is None:
        episode = replay_episode(prepared.model, data, prepared.reward_fn, arr, task.interval)
        return episode, prepared
    # Step column by column so the caller can look at every control step (e.g. video frames).
    parts = []
    rewards = []
    stable = True
    on_step(prepared.model, data, -1)
    for j in range(arr.shape[1]):
        ep = replay_episode(prepared.model, data, prepared.reward_fn, arr[:, j : j + 1], task.interval)
        parts.append(ep.inputs)
        rewards.append(ep.rewards)
        on_step(prepared.model, data, j)
        if not ep.stable:
            stable = False
            break
    done = np.concatenate(parts, axis=1) if parts else arr[:, :0]
    rew = np.concatenate(rewards) if rewards else np.zeros(0)
    episode = Episode(done, rew, stable, rew.size, 0)
    return episode, prepared


def replay(design: Any, task: Task | str, inputs: Any, **kwargs: Any) -> float:
    """Mean per-step reward of ``inputs`` run open-loop (equals the saving evaluation's score)."""
    with quiet_mujoco_warnings():
        episode, _ = replay_episode_of(design, task, inputs, **kwargs)
    return episode.score


__all__ = [
    "GLSO_INVALID_REWARD",
    "INVALID_POLICIES",
    "REJECT_INVALID",
    "SCORE_INVALID",
    "EvalResult",
    "Prepared",
    "as_robot",
    "check_inputs",
    "evaluate",
    "evaluate_seeds",
    "prepare",
    "quiet_mujoco_warnings",
    "replay",
    "replay_episode_of",
    "task_reward",
]
