"""The ``mjx`` engine: MJX (``mujoco-mjx``, MuJoCo's JAX port) batched rollouts.

One device model per compiled ``MjModel`` (cached by ``model_digest``) and one ``jax.jit``-compiled
function, specialised by JAX per (model shapes, batch size, steps): a ``lax.scan`` over the
``nstep`` physics steps of ``vmap``-ed worlds that records the sensors after every step. JAX
compiles it on the first call of each shape (minutes on two CPU cores; cached for the process
afterwards).

MJX's JAX implementation (``impl="jax"``) is used, which runs wherever JAX does, with one
correction that makes it follow C MuJoCo: no ``implicitfast`` velocity derivative for actuators whose
force is clamped (``_c_actuator_derivative``). It computes in
float32 unless JAX is started with ``jax_enable_x64``. A world that ends with a non-finite state
gets NaN sensor rows (MJX has no contact buffers to overflow: its contacts are fixed per model).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from . import EngineError, EngineSpec, ModelCache, model_digest, split_states


def _c_actuator_derivative(original: Any) -> Any:
    """MJX's ``deriv_smooth_vel`` with C MuJoCo's rule for clamped actuators.

    The ``implicitfast`` integrator folds ``d qfrc_actuator / d qvel`` into its mass matrix. C MuJoCo
    (``mjd_actuator_vel``) and MuJoCo Warp leave out every actuator whose force is clamped by its
    ``forcerange`` (its force does not change with velocity); MJX 4.1's JAX implementation keeps
    them. glso's motors are force-limited position servos with velocity gain ``kv`` that MPPI's
    samples drive into their limits all the time, so that one term made MJX drift from C MuJoCo by
    ~0.1 within 48 steps where C MuJoCo itself moves by 1e-7 (tests/sim/test_engines.py). This
    wrapper subtracts the clamped actuators' terms again: the same expression MJX added, masked.
    """
    from mujoco.mjx._src.types import (  # optional: glso[gpu] (MJX, JAX)
        BiasType,
        DisableBit,
        DynType,
        GainType,
    )

    def deriv_smooth_vel(m: Any, d: Any) -> Any:
        qderiv = original(m, d)
        if qderiv is None or m.opt.disableflags & DisableBit.ACTUATION or not m.nu:
            return qderiv
        bias_vel = m.actuator_biasprm[:, 2] * (m.actuator_biastype == BiasType.AFFINE)
        gain_vel = m.actuator_gainprm[:, 2] * (m.actuator_gaintype == GainType.AFFINE)
        ctrl = d.ctrl.at[m.actuator_dyntype != DynType.NONE].set(d.act)
        vel = bias_vel + gain_vel * ctrl
        lo, hi = m.actuator_forcerange[:, 0], m.actuator_forcerange[:, 1]
        force = d.actuator_force
        clamped = m.actuator_forcelimited & ((force <= lo) | (force >= hi))
        moment = d._impl.actuator_moment
        return qderiv - moment.T @ jax.vmap(jnp.multiply)(moment, jnp.where(clamped, vel, 0.0))

    deriv_smooth_vel.glso_c_rule = True
    return deriv_smooth_vel


def _install_c_actuator_derivative() -> None:
    from mujoco.mjx._src import derivative  # optional: glso[gpu] (MJX, JAX)

    if not getattr(derivative.deriv_smooth_vel, "glso_c_rule", False):
        derivative.deriv_smooth_vel = _c_actuator_derivative(derivative.deriv_smooth_vel)


_install_c_actuator_derivative()


def jax_device(spec: EngineSpec) -> Any:
    """JAX's device for ``spec``: the CPU for ``mjx:cpu``, else a GPU or ``EngineError``."""
    if spec.device == "cpu":
        return jax.devices("cpu")[0]
    try:
        gpus = jax.devices("gpu")
    except RuntimeError:
        gpus = []
    if not gpus:
        raise EngineError(
            "engine 'mjx' needs a GPU and JAX finds none here (install CUDA JAX, or --engine mjx:cpu "
            "runs MJX on the CPU, for correctness checks only)"
        )
    return gpus[0]


@dataclass
class _DeviceModel:
    model: Any
    base: Any  # an mjx.Data of the model's initial state, the template of every world
    device: Any


_MODELS = ModelCache()


def _world(mx, base, qpos, qvel, act, time, warm, ctrls):
    """One world's rollout: the sensors after each of ``len(ctrls)`` steps."""
    d = base.replace(qpos=qpos, qvel=qvel, act=act, time=time, qacc_warmstart=warm)

    def body(d, u):
        new = mjx.step(mx, d.replace(ctrl=u))
        # The carry keeps its dtypes (with jax_enable_x64, MJX 4.1 returns int64 contact indices
        # for int32 ones, which lax.scan refuses).
        new = jax.tree.map(lambda x, old: x.astype(old.dtype), new, d)
        return new, new.sensordata

    _, sensors = jax.lax.scan(body, d, ctrls)
    return sensors


#: All worlds at once; the model and the template data are arguments (not constants folded into
#: the program), which keeps XLA's compile time down. One compile per (model shapes, n, nstep).
_ROLLOUT = jax.jit(jax.vmap(_world, in_axes=(None, None, 0, 0, 0, 0, 0, 0)))


class MjxRollouts:
    """Batched MJX rollouts of one model."""

    def __init__(self, model: mujoco.MjModel, spec: EngineSpec, capacity: int) -> None:
        self.model = model
        self._jax_device = jax_device(spec)
        self.device = f"{self._jax_device.platform}:{self._jax_device.id} (jax)"
        self.capacity = int(capacity)
        key = f"{self.device}/{model_digest(model)}"

        def build() -> _DeviceModel:
            with jax.default_device(self._jax_device):
                mx = mjx.put_model(model, device=self._jax_device, impl="jax")
                base = mjx.put_data(model, mujoco.MjData(model), device=self._jax_device, impl="jax")
            return _DeviceModel(mx, base, self._jax_device)

        try:
            self._dm: _DeviceModel = _MODELS.get(key, build)
        except NotImplementedError as exc:  # a model feature MJX's JAX implementation lacks
            raise EngineError(f"engine 'mjx' cannot simulate this model: {exc}") from None

    def rollout(
        self, state: np.ndarray, warmstart: np.ndarray, ctrl: np.ndarray, sensordata: np.ndarray
    ) -> None:
        parts = split_states(self.model, state)
        dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32

        def put(x: np.ndarray) -> Any:
            return jax.device_put(jnp.asarray(x, dtype=dtype), self._jax_device)

        out = _ROLLOUT(
            self._dm.model,
            self._dm.base,
            put(parts["qpos"]),
            put(parts["qvel"]),
            put(parts["act"]),
            put(parts["time"]),
            put(warmstart),
            put(ctrl),
        )
        sensordata[:] = np.asarray(out, dtype=np.float64)

    def close(self) -> None:
        pass  # the device model and its compiled functions stay cached for the next episode


__all__ = ["MjxRollouts", "jax_device"]
