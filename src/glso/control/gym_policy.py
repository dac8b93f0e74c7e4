"""RoboGrammar's MPPI controller as a policy on ``glso/Locomotion-v0``.

MPPI is a model-based planner: it rolls sampled input sequences out on a copy of the simulator from
its full physics state (``glso.control.mppi``). ``MppiPolicy`` therefore reads that state from the
environment it was made for (``env.unwrapped``) when it is called; the observation it is handed is
not needed. Called once per step, from the first step of an episode on, it does exactly what an
evaluation does (``glso.control.mppi.run_episode``): the first call of an episode runs the fidelity's
first update (e.g. 512 samples at ``paper``), every call one update and returns plan column 0. With
the same fidelity, seed and thread count, an episode driven by the policy is therefore the episode
``glso.evaluate`` runs, and its mean reward is the evaluation's score, bit for bit.

Every episode starts a fresh planner with the policy's seed, as every evaluation does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from glso.errors import SimulationError
from glso.limits import check_seed, check_threads

from .fidelity import Fidelity, get_fidelity
from .gym_env import LocomotionEnv
from .mppi import MPPI, default_threads, full_state


class MppiPolicy:
    """``action = policy(observation)`` on a ``glso/Locomotion-v0`` environment (or a wrapper of one)."""

    def __init__(
        self,
        env: Any,
        fidelity: str | Fidelity = "paper",
        seed: int = 0,
        threads: int | None = None,
    ) -> None:
        base = getattr(env, "unwrapped", env)
        if not isinstance(base, LocomotionEnv):
            raise SimulationError(
                f"MppiPolicy plans on a glso/Locomotion-v0 environment, got {type(base).__name__}"
            )
        self.env = base
        self.fidelity = get_fidelity(fidelity)
        self.params = self.fidelity.params(base.task)
        self.seed = check_seed(seed, "seed")
        self.threads = default_threads() if threads is None else check_threads(threads, "threads")
        self._opt: MPPI | None = None
        self._episode = -1

    def __call__(self, observation: Any = None) -> np.ndarray:
        """The next action: one MPPI update from the environment's current state, plan column 0."""
        env = self.env
        if self._opt is None or self._episode != env.episodes or env.steps == 0:
            self._restart()
        opt = self._opt
        assert opt is not None
        opt.update(full_state(env.model, env.data), env.data.qacc_warmstart, self.params.samples)
        return opt.advance()

    def _restart(self) -> None:
        self.close()
        env = self.env
        self._opt = MPPI(env.model, env.reward_fn, self.params, seed=self.seed, nthread=self.threads)
        self._opt.update(full_state(env.model, env.data), env.data.qacc_warmstart, self.params.first_samples)
        self._episode = env.episodes

    def close(self) -> None:
        """Stop the rollout threads (a later call starts a new planner)."""
        if self._opt is not None:
            self._opt.close()
            self._opt = None

    def __enter__(self) -> MppiPolicy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["MppiPolicy"]
