"""The ``mujoco`` engine: C MuJoCo's threaded ``mujoco.rollout`` pool (float64, the default).

A persistent ``mujoco.rollout.Rollout`` pool with one ``MjData`` per thread; no Python runs per
physics step. With one thread the rollouts run on the calling thread (no pool hand-off). This is
the rollout path every stored result of the project was computed with, unchanged.
"""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np

CTRL_SPEC = mujoco.mjtState.mjSTATE_CTRL.value


class CRollouts:
    """Threaded C MuJoCo rollouts of one model."""

    device = "cpu"

    def __init__(self, model: mujoco.MjModel, nthread: int) -> None:
        self.model = model
        self.nthread = max(1, int(nthread))
        self._pool: mujoco.rollout.Rollout | None = mujoco.rollout.Rollout(
            nthread=self.nthread if self.nthread > 1 else 0
        )
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._models: list[mujoco.MjModel] = []

    def rollout(
        self, state: np.ndarray, warmstart: np.ndarray, ctrl: np.ndarray, sensordata: np.ndarray
    ) -> None:
        if self._pool is None:
            raise RuntimeError("the rollout pool is closed")
        n = state.shape[0]
        if len(self._models) < n:
            self._models = [self.model] * n
        self._pool.rollout(
            self._models[:n],
            self._datas,
            state,
            ctrl,
            control_spec=CTRL_SPEC,
            skip_checks=True,
            nstep=ctrl.shape[1],
            initial_warmstart=warmstart,
            state=None,
            sensordata=sensordata,
        )

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None


__all__ = ["CRollouts"]
