"""RoboGrammar's MPPI trajectory optimiser (``optim.cpp``) on a batch rollout engine.

One ``update`` draws ``n`` input sequences (``dof x H``) from the :class:`DefaultInputSampler`,
rolls each one out from the main simulation's full physics state for ``H`` control steps of
``interval`` physics steps (every plan column is held for ``interval`` steps), scores it with
``R_k = sum_j gamma^j sum_i r(state after step i of control step j)`` and replaces the plan by the
weighted mean of the sequences with weights ``exp(kappa (R_k - max R))``. The seed then advances by
``n``. ``advance`` shifts the history left (taking in the applied column) and the plan left (filling
the exposed column with zeros).

Implementation notes.

* Rollouts run on a rollout engine (``glso.sim.engines``) with preallocated initial-state,
  warm-start, control and sensor buffers: by default (``engine="mujoco"``) in C threads through a
  persistent ``mujoco.rollout.Rollout`` pool, no Python per physics step; with ``warp`` or ``mjx``
  all samples of an update as one batch of worlds on an accelerator. The algorithm is the same for
  every engine; the main simulation always runs on C MuJoCo (``step_main``).
* Rewards are a vectorised function of the recorded sensor data. MuJoCo evaluates sensors inside
  ``mj_step`` *before* integrating, so the sensor row recorded after step ``i`` describes the state
  before it. Every rollout therefore runs one extra physics step (its control is irrelevant: the
  objective's sensors are position and velocity stage sensors) and the reward of step ``i`` is read
  from row ``i + 1``. The main simulation calls ``mj_forward`` after each ``mj_step`` instead, which
  computes the same sensors without changing the trajectory.
* Rollouts start from ``mj_getState(mjSTATE_FULLPHYSICS)`` of the main simulation plus its
  ``qacc_warmstart``, so a rollout of the applied column reproduces the main trajectory exactly.
* A sample whose return is not finite gets weight 0; if no sample is finite the plan is kept.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from glso.sim.engines import EngineSpec, Rollouts, open_rollouts

from .sampler import DefaultInputSampler

#: A reward function maps sensor data ``(..., nsensordata)`` to per-step rewards ``(...)``.
RewardFn = Callable[[np.ndarray], np.ndarray]

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS.value,
    mujoco.mjtWarning.mjWARN_BADQVEL.value,
    mujoco.mjtWarning.mjWARN_BADQACC.value,
)


def linear_sensor_reward(weights: np.ndarray | list[float]) -> RewardFn:
    """Reward ``w . sensordata[:len(w)]``: RoboGrammar's dot-product objective on frame sensors."""
    w = np.ascontiguousarray(weights, dtype=np.float64)
    n = w.size

    def reward(sensordata: np.ndarray) -> np.ndarray:
        return sensordata[..., :n] @ w

    return reward


def default_threads() -> int:
    """Rollout threads when none are requested: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True, slots=True)
class MPPIParams:
    """The optimiser's schedule; the defaults are RoboGrammar's (``design_search.py``)."""

    horizon: int = 16
    interval: int = 16
    episode_len: int = 128
    first_samples: int = 512
    samples: int = 64
    kappa: float = 1.0
    discount: float = 0.99
    history_std: float = 0.05
    warm_start_std: float = 0.25

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ValueError("the MPPI horizon must be at least 2 control steps")
        if min(self.interval, self.episode_len, self.first_samples, self.samples) < 1:
            raise ValueError("interval, episode length and sample counts must be positive")

    @property
    def rollout_steps(self) -> int:
        """Physics steps recorded per rollout: the horizon plus the one extra sensor step."""
        return self.horizon * self.interval + 1

    def physics_steps(self, episode_len: int | None = None) -> int:
        """Physics steps of a complete episode, rollouts and main simulation together."""
        n = self.episode_len if episode_len is None else episode_len
        rollouts = self.first_samples + n * self.samples
        return rollouts * self.rollout_steps + n * self.interval


class MPPI:
    """Plan, input history and seed of one MPPI optimiser, with its rollout pool and buffers."""

    def __init__(
        self,
        model: mujoco.MjModel,
        reward_fn: RewardFn,
        params: MPPIParams | None = None,
        seed: int = 0,
        nthread: int | None = None,
        sampler: DefaultInputSampler | None = None,
        engine: str | EngineSpec = "mujoco",
        rollouts: Rollouts | None = None,
    ) -> None:
        self.model = model
        self.reward_fn = reward_fn
        self.params = p = params or MPPIParams()
        self.sampler = sampler or DefaultInputSampler(p.history_std, p.warm_start_std)
        self.dof = model.nu
        self.seed = int(seed)
        self.plan = np.zeros((self.dof, p.horizon))
        self.history = np.zeros((self.dof, p.horizon))
        self.nthread = default_threads() if nthread is None else max(1, int(nthread))
        cap = max(p.first_samples, p.samples)
        # A shared engine (``rollouts``, see ``run_episodes``) belongs to the caller, who closes it.
        self._owns_pool = rollouts is None
        self._pool: Rollouts | None = rollouts or open_rollouts(engine, model, self.nthread, cap)
        #: Where the rollouts run (``cpu`` for C MuJoCo, e.g. ``cuda:0`` for Warp on a GPU).
        self.device = self._pool.device
        steps = p.rollout_steps
        nstate = mujoco.mj_stateSize(model, FULLPHYSICS)
        self._state0 = np.empty((cap, nstate))
        self._warm0 = np.empty((cap, model.nv))
        self._ctrl = np.empty((cap, steps, model.nu))
        self._sensor = np.empty((cap, steps, model.nsensordata))
        self._seqs = np.empty((cap, self.dof, p.horizon))
        self._gammas = p.discount ** np.arange(p.horizon, dtype=np.float64)
        self.rollouts = 0  # rollouts run so far
        self.last_returns: np.ndarray = np.empty(0)

    # -- context management ---------------------------------------------------------------------
    def close(self) -> None:
        if self._pool is not None and self._owns_pool:
            self._pool.close()
        self._pool = None

    def __enter__(self) -> MPPI:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the algorithm ----------------------------------------------------------------------------
    def rollout_returns(self, state: np.ndarray, warmstart: np.ndarray, seqs: np.ndarray) -> np.ndarray:
        """Discounted returns ``R_k`` of input sequences ``(n, dof, H)`` rolled out from ``state``."""
        n = seqs.shape[0]
        if n > self._ctrl.shape[0]:
            raise ValueError(f"at most {self._ctrl.shape[0]} samples per update")
        if self._pool is None:
            raise RuntimeError("the MPPI optimiser is closed")
        ctrl = self.controls(seqs, self._ctrl[:n])
        self._state0[:n] = state
        self._warm0[:n] = warmstart
        sensor = self._sensor[:n]
        self._pool.rollout(self._state0[:n], self._warm0[:n], ctrl, sensor)
        return self.returns(sensor)

    def controls(self, seqs: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
        """Fill ``ctrl (n, rollout_steps, dof)`` from sequences ``(n, dof, H)``: every plan column is
        held for ``interval`` physics steps; the extra sensor step repeats the last."""
        p = self.params
        n = seqs.shape[0]
        nmain = p.horizon * p.interval
        cols = seqs.transpose(0, 2, 1)  # (n, H, dof)
        ctrl[:, :nmain].reshape(n, p.horizon, p.interval, self.dof)[:] = cols[:, :, None, :]
        ctrl[:, nmain] = cols[:, -1]
        return ctrl

    def returns(self, sensor: np.ndarray) -> np.ndarray:
        """Discounted returns of ``n`` rollouts from their recorded sensors ``(n, rollout_steps, .)``."""
        p = self.params
        n = sensor.shape[0]
        self.rollouts += n
        rewards = self.reward_fn(sensor[:, 1:])  # (n, H * interval): reward after each step
        per_control = rewards.reshape(n, p.horizon, p.interval).sum(axis=2)
        return per_control @ self._gammas

    def draw(self, nsamples: int) -> np.ndarray:
        """The update's ``nsamples`` input sequences ``(n, dof, H)`` from the current seed."""
        return self.sampler.sample(self.seed, nsamples, self.plan, self.history, out=self._seqs[:nsamples])

    def accept(self, seqs: np.ndarray, returns: np.ndarray) -> np.ndarray:
        """Finish an update: the weighted-mean plan, the seed advanced by the samples drawn."""
        self.plan = weighted_mean(seqs, returns, self.params.kappa, fallback=self.plan)
        self.seed += seqs.shape[0]
        self.last_returns = returns
        return returns

    def update(self, state: np.ndarray, warmstart: np.ndarray, nsamples: int) -> np.ndarray:
        """One MPPI update from the given full physics state; returns the sample returns."""
        seqs = self.draw(nsamples)
        return self.accept(seqs, self.rollout_returns(state, warmstart, seqs))

    def advance(self) -> np.ndarray:
        """Apply plan column 0: shift history and plan left; returns the applied column."""
        column = self.plan[:, 0].copy()
        self.history = shift_left(self.history, column)
        self.plan = shift_left(self.plan, np.zeros(self.dof))
        return column


def weights(returns: np.ndarray, kappa: float = 1.0) -> np.ndarray:
    """Sample weights ``exp(kappa (R - max R))``; non-finite returns get weight 0."""
    returns = np.asarray(returns, dtype=np.float64)
    finite = np.isfinite(returns)
    w = np.zeros_like(returns)
    if finite.any():
        best = returns[finite].max()
        w[finite] = np.exp(kappa * (returns[finite] - best))
    return w


def weighted_mean(
    seqs: np.ndarray, returns: np.ndarray, kappa: float = 1.0, fallback: np.ndarray | None = None
) -> np.ndarray:
    """The new plan: the ``exp(kappa (R - max R))``-weighted mean of the sequences."""
    w = weights(returns, kappa)
    total = w.sum()
    if not total > 0.0:
        return (np.zeros(seqs.shape[1:]) if fallback is None else fallback).copy()
    return np.tensordot(w, seqs, axes=1) / total


def shift_left(buffer: np.ndarray, column: np.ndarray) -> np.ndarray:
    """Shift a ``dof x H`` buffer one column left and put ``column`` into the last column."""
    out = np.empty_like(buffer)
    out[:, :-1] = buffer[:, 1:]
    out[:, -1] = column
    return out


# -- the main simulation ----------------------------------------------------------------------------


def full_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, FULLPHYSICS))
    mujoco.mj_getState(model, data, state, FULLPHYSICS)
    return state


def bad_state_count(data: mujoco.MjData) -> int:
    """How often MuJoCo detected a non-finite/huge position, velocity or acceleration."""
    return sum(int(data.warning[w].number) for w in _BAD_WARNINGS)


def step_main(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    column: np.ndarray,
    interval: int,
    reward_fn: RewardFn,
    sensor_buffer: np.ndarray,
) -> np.ndarray:
    """Hold ``column`` for ``interval`` physics steps of the main simulation; per-step rewards.

    The evaluation and the open-loop replay both step through this function, so they give
    bit-identical rewards for the same inputs.
    """
    data.ctrl[:] = column
    for i in range(interval):
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # sensors of the state after the step
        sensor_buffer[i] = data.sensordata
    return reward_fn(sensor_buffer[:interval])


def main_state_ok(data: mujoco.MjData, bad_before: int) -> bool:
    """True while the main simulation is finite and MuJoCo has not reset it."""
    return (
        bad_state_count(data) == bad_before
        and bool(np.isfinite(data.qpos).all())
        and bool(np.isfinite(data.qvel).all())
    )


@dataclass
class Episode:
    """The outcome of one MPPI episode on the main simulation."""

    inputs: np.ndarray  # (dof, control steps executed)
    rewards: np.ndarray  # (physics steps executed,)
    stable: bool
    physics_steps: int
    rollouts: int
    returns_first: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    device: str = "cpu"  # where the sample rollouts ran

    @property
    def score(self) -> float:
        """Mean per-step reward (RoboGrammar's design score); NaN if nothing ran."""
        return float(self.rewards.mean()) if self.rewards.size else math.nan


def run_episode(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    reward_fn: RewardFn,
    params: MPPIParams | None = None,
    seed: int = 0,
    nthread: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    engine: str | EngineSpec = "mujoco",
) -> Episode:
    """RoboGrammar's ``simulate`` episode (``design_search.py``) from the current state of ``data``.

    First update with ``first_samples`` samples, then per control step: update with ``samples``,
    take plan column 0, advance, and step the main simulation ``interval`` times, recording the
    reward after every step. Stops early (``stable=False``) if the main simulation blows up.
    ``engine`` runs the sample rollouts (``glso.sim.engines``); the main simulation is C MuJoCo's.
    """
    p = params or MPPIParams()
    dof = model.nu
    inputs = np.zeros((dof, p.episode_len))
    rewards = np.zeros(p.episode_len * p.interval)
    sensor_buffer = np.empty((p.interval, model.nsensordata))
    bad_before = bad_state_count(data)
    stable = True
    done = 0
    with MPPI(model, reward_fn, p, seed=seed, nthread=nthread, engine=engine) as opt:
        first = opt.update(full_state(model, data), data.qacc_warmstart, p.first_samples)
        for j in range(p.episode_len):
            opt.update(full_state(model, data), data.qacc_warmstart, p.samples)
            column = opt.advance()
            inputs[:, j] = column
            r = step_main(model, data, column, p.interval, reward_fn, sensor_buffer)
            rewards[j * p.interval : (j + 1) * p.interval] = r
            done = j + 1
            if progress is not None:
                progress(done, p.episode_len)
            if not main_state_ok(data, bad_before) or not np.isfinite(r).all():
                stable = False
                break
        rollouts = opt.rollouts
        device = opt.device
    steps = rollouts * p.rollout_steps + done * p.interval
    return Episode(
        inputs=inputs[:, :done],
        rewards=rewards[: done * p.interval],
        stable=stable,
        physics_steps=steps,
        rollouts=rollouts,
        returns_first=first,
        device=device,
    )


def run_episodes(
    model: mujoco.MjModel,
    datas: list[mujoco.MjData],
    reward_fn: RewardFn,
    params: MPPIParams | None = None,
    seeds: list[int] | tuple[int, ...] = (0,),
    nthread: int | None = None,
    engine: str | EngineSpec = "mujoco",
    progress: Callable[[int, int], None] | None = None,
) -> list[Episode]:
    """Several ``run_episode`` episodes of one model in lockstep, one per seed (from ``datas[k]``).

    Each episode keeps its own optimiser (plan, history, seed) and its own main simulation; every
    update's samples of all the episodes still running go to the engine as one batch of rollouts
    (``len(seeds) x samples`` worlds), which is what fills a GPU. Rollouts are independent of one
    another, so each episode is the one ``run_episode`` gives for its seed. An episode whose main
    simulation blows up leaves the batch; the others go on.
    """
    p = params or MPPIParams()
    k = len(seeds)
    if k < 1 or len(datas) != k:
        raise ValueError("run_episodes needs one MjData per seed")
    cap = max(p.first_samples, p.samples)
    nthread = default_threads() if nthread is None else max(1, int(nthread))
    pool = open_rollouts(engine, model, nthread, k * cap)
    steps = p.rollout_steps
    state0 = np.empty((k * cap, mujoco.mj_stateSize(model, FULLPHYSICS)))
    warm0 = np.empty((k * cap, model.nv))
    ctrl = np.empty((k * cap, steps, model.nu))
    sensor = np.empty((k * cap, steps, model.nsensordata))
    opts = [MPPI(model, reward_fn, p, seed=s, nthread=nthread, rollouts=pool) for s in seeds]

    def update(active: list[int], n: int) -> list[np.ndarray]:
        drawn = []
        for row, j in enumerate(active):
            rows = slice(row * n, (row + 1) * n)
            seqs = opts[j].draw(n)
            opts[j].controls(seqs, ctrl[rows])
            state0[rows] = full_state(model, datas[j])
            warm0[rows] = datas[j].qacc_warmstart
            drawn.append(seqs)
        total = len(active) * n
        pool.rollout(state0[:total], warm0[:total], ctrl[:total], sensor[:total])
        return [
            opts[j].accept(drawn[row], opts[j].returns(sensor[row * n : (row + 1) * n]))
            for row, j in enumerate(active)
        ]

    inputs = np.zeros((k, model.nu, p.episode_len))
    rewards = np.zeros((k, p.episode_len * p.interval))
    sensor_buffer = np.empty((p.interval, model.nsensordata))
    bad_before = [bad_state_count(d) for d in datas]
    stable = [True] * k
    done = [0] * k
    active = list(range(k))
    try:
        first = update(active, p.first_samples)
        for step in range(p.episode_len):
            update(active, p.samples)
            for j in list(active):
                column = opts[j].advance()
                inputs[j, :, step] = column
                r = step_main(model, datas[j], column, p.interval, reward_fn, sensor_buffer)
                rewards[j, step * p.interval : (step + 1) * p.interval] = r
                done[j] = step + 1
                if not main_state_ok(datas[j], bad_before[j]) or not np.isfinite(r).all():
                    stable[j] = False
                    active.remove(j)
            if progress is not None:
                progress(step + 1, p.episode_len)
            if not active:
                break
    finally:
        for opt in opts:
            opt.close()
        pool.close()
    return [
        Episode(
            inputs=inputs[j, :, : done[j]],
            rewards=rewards[j, : done[j] * p.interval],
            stable=stable[j],
            physics_steps=opts[j].rollouts * p.rollout_steps + done[j] * p.interval,
            rollouts=opts[j].rollouts,
            returns_first=first[j],
            device=pool.device,
        )
        for j in range(k)
    ]


def replay_episode(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    reward_fn: RewardFn,
    inputs: np.ndarray,
    interval: int = 16,
) -> Episode:
    """Run a saved ``dof x n`` input sequence open-loop from the current state of ``data``."""
    inputs = np.asarray(inputs, dtype=np.float64)
    n = inputs.shape[1]
    rewards = np.zeros(n * interval)
    sensor_buffer = np.empty((interval, model.nsensordata))
    bad_before = bad_state_count(data)
    stable = True
    done = 0
    for j in range(n):
        r = step_main(model, data, inputs[:, j], interval, reward_fn, sensor_buffer)
        rewards[j * interval : (j + 1) * interval] = r
        done = j + 1
        if not main_state_ok(data, bad_before) or not np.isfinite(r).all():
            stable = False
            break
    return Episode(
        inputs=inputs[:, :done],
        rewards=rewards[: done * interval],
        stable=stable,
        physics_steps=done * interval,
        rollouts=0,
    )


__all__ = [
    "MPPI",
    "Episode",
    "MPPIParams",
    "RewardFn",
    "bad_state_count",
    "default_threads",
    "full_state",
    "linear_sensor_reward",
    "replay_episode",
    "run_episode",
    "run_episodes",
    "shift_left",
    "step_main",
    "weighted_mean",
    "weights",
]
