"""Rollout engines: where MPPI's batches of sample rollouts are simulated.

An engine takes ``n`` start states of one compiled ``mujoco.MjModel`` (full physics states plus
warm starts) and ``n`` control sequences of ``nstep`` physics steps, and fills the ``(n, nstep,
nsensordata)`` sensor rows that MuJoCo records after every step (``mujoco.rollout`` semantics: the
row after step ``i`` holds the sensors of the state before step ``i``'s integration). MPPI (one
implementation, ``glso.control.mppi``) reads its rewards from those rows whatever the engine.

* ``mujoco`` (the default): C MuJoCo's threaded ``mujoco.rollout`` pool, float64. Every stored
  result of this project was made with it.
* ``warp``: MuJoCo Warp (``mujoco-warp``, NVIDIA Warp kernels), all samples of an update as one
  batch of worlds, float32; on a CUDA device the horizon loop is captured once as a CUDA graph.
* ``mjx``: MJX (``mujoco-mjx``, MuJoCo's JAX port), one ``jax.jit``-compiled ``lax.scan`` over the
  horizon of ``vmap``-ed worlds, float32 unless JAX runs with ``jax_enable_x64``.

An engine is named ``NAME`` or ``NAME:DEVICE``. ``warp`` and ``mjx`` without a device require an
accelerator (a CUDA GPU) and refuse to start without one (``EngineError``: never a silent crawl on
the CPU); ``warp:cpu`` and ``mjx:cpu`` select the CPU device explicitly, which is for checking
correctness (Warp's CPU device runs ~1,200 world-steps/s, C MuJoCo ~44,000 per thread). The
engine's name is part of a run's identity; the device an evaluation ran on is reported with it
(``Rollouts.device``). Compiled device models are cached per model (``model_digest``), so a design
evaluated with several MPPI seeds compiles once.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from glso.errors import SimulationError

from .c_engine import CRollouts

#: The engines, the default first.
ENGINES = ("mujoco", "mjx", "warp")
DEFAULT_ENGINE = "mujoco"
#: Devices an engine name may carry after a colon.
DEVICES = ("cpu", "gpu", "cuda")
#: The Python packages each accelerated engine needs (module name, distribution name).
REQUIREMENTS = {
    "warp": (("warp", "warp-lang"), ("mujoco_warp", "mujoco-warp")),
    "mjx": (("jax", "jax"), ("mujoco.mjx", "mujoco-mjx")),
}

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


class EngineError(SimulationError):
    """An engine that is unknown, not installed, or without the device it needs."""


@dataclass(frozen=True, slots=True)
class EngineSpec:
    """An engine and the device it must run on (``None``: an accelerator; ``"cpu"``: the CPU)."""

    name: str = DEFAULT_ENGINE
    device: str | None = None

    @property
    def is_default(self) -> bool:
        return self.name == DEFAULT_ENGINE

    @property
    def label(self) -> str:
        return self.name if self.device is None else f"{self.name}:{self.device}"


def parse_engine(value: str | EngineSpec | None) -> EngineSpec:
    """``mujoco``, ``warp``, ``mjx``, ``warp:cpu``, ``mjx:cpu`` (``:gpu``/``:cuda``: the default)."""
    if isinstance(value, EngineSpec):
        return value
    text = DEFAULT_ENGINE if value is None else str(value).strip().lower()
    name, _, device = text.partition(":")
    if name not in ENGINES:
        valid = ", ".join(ENGINES)
        raise EngineError(f"unknown engine {value!r}; valid engines: {valid} (and warp:cpu, mjx:cpu)")
    if not device:
        return EngineSpec(name)
    if device not in DEVICES:
        raise EngineError(f"engine {value!r}: unknown device {device!r}; valid devices: cpu, gpu")
    if name == DEFAULT_ENGINE:
        if device != "cpu":
            raise EngineError(f"engine {value!r}: the mujoco engine runs on the CPU only")
        return EngineSpec(name)
    return EngineSpec(name, "cpu" if device == "cpu" else None)


def check_installed(spec: EngineSpec) -> None:
    """Raise ``EngineError`` (one line, with the install command) if the engine's packages are absent."""
    for module, dist in REQUIREMENTS.get(spec.name, ()):
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise EngineError(
                f"engine {spec.name!r} needs the {dist} package, which is not installed "
                f'(pip install -c constraints.txt -e ".[gpu]")'
            )


class Rollouts(Protocol):
    """A batch rollout engine bound to one model (see the module docstring)."""

    #: Where the rollouts run, e.g. ``"cpu"`` (C MuJoCo), ``"cuda:0"``, ``"cpu (warp)"``.
    device: str

    def rollout(
        self, state: np.ndarray, warmstart: np.ndarray, ctrl: np.ndarray, sensordata: np.ndarray
    ) -> None:
        """Fill ``sensordata (n, nstep, nsensordata)`` from ``state (n, nstate)``, ``warmstart (n, nv)``
        and ``ctrl (n, nstep, nu)``; a world whose simulation could not be trusted (a capacity
        overflow, a non-finite state) gets NaN rows."""

    def close(self) -> None: ...


def open_rollouts(spec: EngineSpec | str, model: mujoco.MjModel, nthread: int, capacity: int) -> Rollouts:
    """The engine's rollouts for ``model``, at most ``capacity`` samples per call."""
    spec = parse_engine(spec)
    if spec.name == "mujoco":
        return CRollouts(model, nthread)
    check_installed(spec)
    if spec.name == "warp":
        from .warp_engine import WarpRollouts  # imports warp: optional, glso[gpu]

        return WarpRollouts(model, spec, capacity)
    from .mjx_engine import MjxRollouts  # imports jax: optional, glso[gpu]

    return MjxRollouts(model, spec, capacity)


def engine_device(spec: EngineSpec | str) -> str:
    """The device an engine would run on here (raises ``EngineError`` where it cannot run)."""
    spec = parse_engine(spec)
    if spec.name == "mujoco":
        return "cpu"
    check_installed(spec)
    if spec.name == "warp":
        from .warp_engine import warp_device  # imports warp: optional, glso[gpu]

        return warp_device(spec)
    from .mjx_engine import jax_device  # imports jax: optional, glso[gpu]

    return str(jax_device(spec))


def model_digest(model: mujoco.MjModel) -> str:
    """A digest of a compiled model's binary form: the key of the compiled-model caches."""
    buffer = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return hashlib.sha256(buffer.tobytes()).hexdigest()


class ModelCache:
    """The last few compiled device models, by ``model_digest`` (one compile per design)."""

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._items: OrderedDict[str, Any] = OrderedDict()

    def get(self, key: str, build: Any) -> Any:
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = build()
        self._items[key] = value
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return value


def split_states(model: mujoco.MjModel, state: np.ndarray) -> dict[str, np.ndarray]:
    """``qpos``, ``qvel``, ``act``, ``time`` of each row of ``(n, nstate)`` full physics states."""
    data = mujoco.MjData(model)
    n = state.shape[0]
    out = {
        "qpos": np.empty((n, model.nq)),
        "qvel": np.empty((n, model.nv)),
        "act": np.empty((n, model.na)),
        "time": np.empty(n),
    }
    first = None
    for k in range(n):
        if first is not None and np.array_equal(state[k], state[0]):
            for name, value in first.items():
                out[name][k] = value
            continue
        mujoco.mj_setState(model, data, state[k], FULLPHYSICS)
        row = {"qpos": data.qpos, "qvel": data.qvel, "act": data.act, "time": data.time}
        for name, value in row.items():
            out[name][k] = value
        if k == 0:
            first = {name: np.copy(value) for name, value in row.items()}
    return out


__all__ = [
    "DEFAULT_ENGINE",
    "ENGINES",
    "EngineError",
    "EngineSpec",
    "ModelCache",
    "Rollouts",
    "check_installed",
    "engine_device",
    "model_digest",
    "open_rollouts",
    "parse_engine",
    "split_states",
]
