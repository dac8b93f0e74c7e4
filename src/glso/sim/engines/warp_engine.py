"""The ``warp`` engine: MuJoCo Warp (``mujoco-warp``) batched rollouts, one world per sample.

One device model per compiled ``MjModel`` (cached by ``model_digest``) and, per batch size, one
``mujoco_warp.Data`` of ``n`` worlds with device buffers for the controls ``(n, nstep, nu)`` and the
recorded sensors ``(n, nstep, nsensordata)``. A rollout copies the start states in, runs ``nstep``
times [control column ``i`` -> ``mujoco_warp.step`` -> sensor row ``i``] and copies the sensors
out. On a CUDA device that loop is captured once as a CUDA graph and replayed (no Python per
step); on Warp's CPU device (``warp:cpu``, for checks) it is launched step by step.

Capacity: Warp preallocates contacts (``nconmax``) and constraint rows (``njmax``) per world. A
rollout in which any world overflowed them (``Data.overflow``) is run again with both doubled, so
no world's contacts are silently dropped; non-capacity flags (solver iteration limits) are normal.
Warp computes in float32; C MuJoCo in float64.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from . import EngineError, EngineSpec, ModelCache, model_digest, split_states

#: Warp's native start-up note on a machine without a CUDA driver; glso says it once, in its error.
_NO_DRIVER_NOTE = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


@contextlib.contextmanager
def _without_no_driver_note():
    """Run Warp's initialisation with the C-level stderr captured, passing on all but the no-driver
    note (``warp_device`` refuses a GPU engine without a GPU in one line of its own)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            for line in capture.read().decode(errors="replace").splitlines(keepends=True):
                if not line.startswith(_NO_DRIVER_NOTE):
                    sys.stderr.write(line)


with _without_no_driver_note():
    import warp as wp

    # No banner and no line per module Warp loads (log_level from Warp 1.20, quiet before it).
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    wp.init()
    import mujoco_warp as mjw

#: Overflow flags that mean a world's contacts or constraints did not fit its buffers.
_CAPACITY = int(
    mjw.OverflowType.NEFC
    | mjw.OverflowType.NJMAX_NNZ
    | mjw.OverflowType.BROADPHASE
    | mjw.OverflowType.NARROWPHASE
    | mjw.OverflowType.CCD
    | mjw.OverflowType.HFIELD
)
#: Times a rollout is re-run with doubled contact and constraint buffers before giving up.
_MAX_GROWTH = 4


@wp.kernel
def _set_ctrl(src: wp.array3d(dtype=float), step: int, dst: wp.array2d(dtype=float)):  # type: ignore[valid-type]
    world, u = wp.tid()
    dst[world, u] = src[world, step, u]


@wp.kernel
def _get_sensor(src: wp.array2d(dtype=float), step: int, dst: wp.array3d(dtype=float)):  # type: ignore[valid-type]
    world, s = wp.tid()
    dst[world, step, s] = src[world, s]


def warp_device(spec: EngineSpec) -> str:
    """Warp's device for ``spec``: ``cpu`` for ``warp:cpu``, else a CUDA device or ``EngineError``."""
    if spec.device == "cpu":
        return "cpu"
    if wp.get_cuda_device_count() < 1:
        raise EngineError(
            "engine 'warp' needs a CUDA GPU and Warp finds none here (--engine warp:cpu runs Warp on "
            "the CPU, for correctness checks only: ~50x slower than --engine mujoco)"
        )
    return str(wp.get_cuda_device())


@dataclass
class _Batch:
    """The device data and buffers of ``n`` worlds of ``nstep`` steps."""

    data: Any
    ctrl: Any
    sensor: Any
    nconmax: int
    njmax: int
    graph: Any = None


@dataclass
class _DeviceModel:
    """One compiled model on one device, with its batches by (n, nstep)."""

    model: Any
    device: str
    batches: dict[tuple[int, int], _Batch] = field(default_factory=dict)


_MODELS = ModelCache()


def _default_sizes(model: mujoco.MjModel) -> tuple[int, int]:
    # A generous first guess; an overflow doubles both (see the module docstring).
    nconmax = max(64, 4 * model.ngeom)
    njmax = 4 * nconmax + 2 * model.njnt + 2 * model.nu
    return nconmax, njmax


class WarpRollouts:
    """Batched MuJoCo Warp rollouts of one model."""

    def __init__(self, model: mujoco.MjModel, spec: EngineSpec, capacity: int) -> None:
        self.model = model
        self.device = warp_device(spec)
        self.capacity = int(capacity)
        self.regrowths = 0  # rollouts run again with larger buffers
        key = f"{self.device}/{model_digest(model)}"
        with wp.ScopedDevice(self.device):
            self._dm: _DeviceModel = _MODELS.get(key, lambda: _DeviceModel(mjw.put_model(model), self.device))
        self._scratch = mujoco.MjData(model)

    def _batch(self, n: int, nstep: int, sizes: tuple[int, int] | None = None) -> _Batch:
        key = (n, nstep)
        batch = self._dm.batches.get(key)
        if batch is not None and sizes is None:
            return batch
        nconmax, njmax = sizes or _default_sizes(self.model)
        with wp.ScopedDevice(self.device):
            data = mjw.put_data(self.model, self._scratch, nworld=n, nconmax=nconmax, njmax=njmax)
            batch = _Batch(
                data=data,
                ctrl=wp.zeros((n, nstep, self.model.nu), dtype=float),
                sensor=wp.zeros((n, nstep, self.model.nsensordata), dtype=float),
                nconmax=nconmax,
                njmax=njmax,
            )
            if self.device != "cpu":
                mjw.step(self._dm.model, data)  # load every kernel before the capture
                with wp.ScopedCapture() as capture:
                    self._steps(batch, n, nstep)
                batch.graph = capture.graph
        self._dm.batches[key] = batch
        return batch

    def _steps(self, batch: _Batch, n: int, nstep: int) -> None:
        nu, nsens = self.model.nu, self.model.nsensordata
        for i in range(nstep):
            if nu:
                wp.launch(_set_ctrl, dim=(n, nu), inputs=[batch.ctrl, i], outputs=[batch.data.ctrl])
            mjw.step(self._dm.model, batch.data)
            wp.launch(_get_sensor, dim=(n, nsens), inputs=[batch.data.sensordata, i], outputs=[batch.sensor])

    def rollout(
        self, state: np.ndarray, warmstart: np.ndarray, ctrl: np.ndarray, sensordata: np.ndarray
    ) -> None:
        n, nstep = ctrl.shape[0], ctrl.shape[1]
        parts = split_states(self.model, state)
        f32 = np.float32
        batch = self._batch(n, nstep)
        for _ in range(_MAX_GROWTH + 1):
            d = batch.data
            with wp.ScopedDevice(self.device):
                d.qpos.assign(parts["qpos"].astype(f32))
                d.qvel.assign(parts["qvel"].astype(f32))
                if self.model.na:
                    d.act.assign(parts["act"].astype(f32))
                d.time.assign(parts["time"].astype(f32))
                d.qacc_warmstart.assign(np.asarray(warmstart, dtype=f32))
                d.overflow.zero_()
                batch.ctrl.assign(np.ascontiguousarray(ctrl, dtype=f32))
                if batch.graph is not None:
                    wp.capture_launch(batch.graph)
                else:
                    self._steps(batch, n, nstep)
                overflow = d.overflow.numpy()
            if not (overflow.astype(np.int64) & _CAPACITY).any():
                sensordata[:] = batch.sensor.numpy()
                return
            self.regrowths += 1
            batch = self._batch(n, nstep, (2 * batch.nconmax, 2 * batch.njmax))
        raise EngineError(
            f"warp: contacts still overflow {batch.nconmax} per world after {_MAX_GROWTH} enlargements"
        )

    def close(self) -> None:
        self._scratch = None  # the device model and its batches stay cached for the next episode


__all__ = ["WarpRollouts", "warp_device"]
