"""Rollout engines (glso.sim.engines): names, refusals, the C pool, and Warp/MJX against C MuJoCo.

The Warp and MJX tests run on the engines' CPU devices (``warp:cpu``, ``mjx:cpu``) and are marked
``engine``: they run where the ``gpu`` extra is installed and are skipped elsewhere (CI installs
``.[dev]`` only). Warp's first use compiles its kernels (~35-110 s on two cores, cached in
``~/.cache/warp`` afterwards); MJX compiles each scan for minutes on a CPU, so its test also needs
``GLSO_MJX_TESTS=1``. Float32 engines and chaotic contact trajectories do not agree bit for bit, so
the open-loop comparisons measure C MuJoCo's own sensitivity (the same start state rounded to
float32 and moved by 1e-9) and require the engine to stay within a small multiple of it.
"""

from __future__ import annotations

import importlib.util
import os

import mujoco
import mujoco.rollout
import numpy as np
import pytest

from glso.control.mppi import full_state, run_episode, run_episodes
from glso.sim.engines import (
    EngineError,
    EngineSpec,
    check_installed,
    engine_device,
    model_digest,
    open_rollouts,
    parse_engine,
    split_states,
)
from tests.control.test_mppi import _ACT, _LEG, _XML, REWARD, SMOKE, fresh


def _installed(*modules: str) -> bool:
    try:
        return all(importlib.util.find_spec(m) is not None for m in modules)
    except (ImportError, ValueError):
        return False


HAS_WARP = _installed("warp", "mujoco_warp")
HAS_MJX = _installed("jax", "mujoco.mjx")
needs_warp = pytest.mark.skipif(
    not HAS_WARP, reason="the gpu extra (mujoco-warp, warp-lang) is not installed"
)
needs_mjx = pytest.mark.skipif(
    not HAS_MJX or os.environ.get("GLSO_MJX_TESTS") != "1",
    reason="MJX tests need the gpu extra and GLSO_MJX_TESTS=1 (minutes of XLA compilation on a CPU)",
)


def _xml() -> str:
    """The small two-legged test model of tests/control/test_mppi.py."""
    legs = _LEG.format(x=0.0, n="f") + _LEG.format(x=0.15, n="b")
    acts = "".join(_ACT.format(j=j) for j in ("fa", "fb", "ba", "bb"))
    return _XML.format(legs=legs, actuators=acts)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(_xml())


def test_engine_names():
    assert parse_engine(None) == parse_engine("mujoco") == EngineSpec("mujoco", None)
    assert parse_engine(" Warp ") == EngineSpec("warp", None)
    assert parse_engine("warp:cpu") == EngineSpec("warp", "cpu")
    assert parse_engine("mjx:gpu") == parse_engine("mjx:cuda") == EngineSpec("mjx", None)
    assert parse_engine("mujoco:cpu").is_default and parse_engine("warp:cpu").label == "warp:cpu"
    for bad, says in (("bullet", "unknown engine"), ("warp:tpu", "unknown device"), ("mujoco:gpu", "CPU")):
        with pytest.raises(EngineError, match=says) as info:
            parse_engine(bad)
        assert "\n" not in str(info.value)


def test_missing_packages_are_refused(monkeypatch):
    real = importlib.util.find_spec
    gone = ("warp", "mujoco_warp")
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n in gone else real(n, *a))
    with pytest.raises(EngineError, match=r"needs the warp-lang package.*\.\[gpu\]"):
        check_installed(parse_engine("warp"))
    with pytest.raises(EngineError, match="needs the warp-lang package"):
        engine_device("warp:cpu")
    assert engine_device("mujoco") == "cpu"


@needs_warp
def test_warp_without_a_gpu_is_refused_not_run_on_the_cpu():
    import warp as wp

    if wp.get_cuda_device_count() > 0:
        pytest.skip("a CUDA device is present")
    with pytest.raises(EngineError, match="needs a CUDA GPU") as info:
        engine_device("warp")
    assert "warp:cpu" in str(info.value) and "\n" not in str(info.value)
    assert engine_device("warp:cpu") == "cpu"


def test_model_digest_identifies_a_compiled_model(model):
    again = mujoco.MjModel.from_xml_string(_xml())
    assert model_digest(model) == model_digest(again)
    other = _xml().replace('kp="2.4"', 'kp="2.5"')
    assert model_digest(mujoco.MjModel.from_xml_string(other)) != model_digest(model)


def _workload(model: mujoco.MjModel, n: int, nstep: int, seed: int = 0):
    """``n`` start states (after 20 settling steps) and held random controls (a column per 16)."""
    d = fresh(model)
    for _ in range(20):
        mujoco.mj_step(model, d)
    state = np.tile(full_state(model, d), (n, 1))
    warm = np.tile(d.qacc_warmstart, (n, 1))
    cols = np.random.default_rng(seed).uniform(-1, 1, (n, -(-nstep // 16), model.nu))
    ctrl = np.repeat(cols, 16, axis=1)[:, :nstep]
    return state, warm, np.ascontiguousarray(ctrl)


def _c_sensors(model, state, warm, ctrl) -> np.ndarray:
    out = np.empty((*ctrl.shape[:2], model.nsensordata))
    pool = open_rollouts("mujoco", model, 1, ctrl.shape[0])
    pool.rollout(state, warm, ctrl, out)
    pool.close()
    return out


def test_the_default_engine_is_the_c_rollout_pool(model):
    state, warm, ctrl = _workload(model, 3, 40)
    got = _c_sensors(model, state, warm, ctrl)
    _, direct = mujoco.rollout.rollout(
        model, mujoco.MjData(model), state, ctrl, control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
        nstep=40, initial_warmstart=warm,
    )  # fmt: skip
    np.testing.assert_array_equal(got, direct)


def test_split_states_reads_every_row(model):
    state, _, _ = _workload(model, 2, 16)
    state[1, 0] += 0.5  # time comes first in a full physics state
    parts = split_states(model, state)
    assert parts["qpos"].shape == (2, model.nq) and parts["time"][1] == pytest.approx(parts["time"][0] + 0.5)


def test_lockstep_episodes_are_the_single_episodes(model):
    """Several seeds as one batch of rollouts give each seed's own episode, bit for bit."""
    seeds = [7, 8, 11]
    batched = run_episodes(model, [fresh(model) for _ in seeds], REWARD, SMOKE, seeds, nthread=2)
    for seed, ep in zip(seeds, batched, strict=True):
        alone = run_episode(model, fresh(model), REWARD, SMOKE, seed=seed, nthread=1)
        np.testing.assert_array_equal(ep.inputs, alone.inputs)
        np.testing.assert_array_equal(ep.rewards, alone.rewards)
        assert ep.physics_steps == alone.physics_steps and ep.device == "cpu"


def _c_sensitivity(model, state, warm, ctrl) -> np.ndarray:
    """Per world, the largest sensor difference of C MuJoCo from itself when the start state is
    rounded to float32 and moved by 1e-9: how far a float32 engine may fairly drift."""
    ref = _c_sensors(model, state, warm, ctrl)
    moved = state.astype(np.float32).astype(np.float64)
    nq = model.nq
    moved[:, 1 : 1 + nq] += np.random.default_rng(5).normal(0, 1e-9, (state.shape[0], nq))
    return np.abs(_c_sensors(model, moved, warm, ctrl) - ref).max(axis=(1, 2)), ref


def _engine_drift(engine: str, model, n: int = 4, nstep: int = 96):
    state, warm, ctrl = _workload(model, n, nstep)
    sensitivity, ref = _c_sensitivity(model, state, warm, ctrl)
    pool = open_rollouts(engine, model, 1, n)
    got = np.empty_like(ref)
    pool.rollout(state, warm, ctrl, got)
    pool.close()
    return np.abs(got - ref).max(axis=(1, 2)), sensitivity, pool.device


@pytest.mark.engine
@needs_warp
def test_warp_open_loop_rollouts_follow_c_mujoco(model):
    drift, sensitivity, device = _engine_drift("warp:cpu", model)
    assert device == "cpu"
    # Float32 rounding only (measured: 1.3e-6 to 3.4e-6 after 96 steps; C's own sensitivity ~1e-7).
    assert (drift <= 3 * sensitivity + 5e-5).all(), (drift, sensitivity)


@pytest.mark.engine
@needs_warp
def test_warp_mppi_scores_within_the_c_seed_spread(model):
    seeds = [0, 1, 2, 3]
    c = [run_episode(model, fresh(model), REWARD, SMOKE, seed=s, nthread=1).score for s in seeds]
    w = run_episodes(model, [fresh(model) for _ in seeds], REWARD, SMOKE, seeds, engine="warp:cpu")
    assert all(ep.stable and ep.device == "cpu" for ep in w)
    scores = [ep.score for ep in w]
    assert abs(np.mean(scores) - np.mean(c)) <= max(np.std(c, ddof=1), 0.01), (scores, c)


@pytest.mark.engine
@needs_mjx
def test_mjx_open_loop_rollouts_follow_c_mujoco(model):
    """Motors that never reach their force limit: MJX follows C MuJoCo to float32 rounding. At the
    limits (MPPI's samples reach them all the time) MJX 4.1 kept the clamped actuators' velocity
    derivative in implicitfast, 0.13 from C within 48 steps; with glso's correction (mjx_engine)
    the drift stays below 0.02 (measured 7.5e-6 and 8.4e-3 in the two worlds)."""
    unclamped = mujoco.MjModel.from_xml_string(_xml().replace('forcerange="-1 1"', 'forcerange="-100 100"'))
    drift, sensitivity, device = _engine_drift("mjx:cpu", unclamped, n=2, nstep=48)
    assert device.startswith("cpu") and (drift <= 3 * sensitivity + 5e-5).all(), (drift, sensitivity)
    drift, sensitivity, _ = _engine_drift("mjx:cpu", model, n=2, nstep=48)
    assert (drift < 0.02).all(), (drift, sensitivity)
