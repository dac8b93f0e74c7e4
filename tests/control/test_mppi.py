"""MPPI: the DefaultInputSampler formulas, plan/history bookkeeping, weights and rollouts.

The optimiser is tested on a small hand-written MJCF (a capsule base with two 2-link legs, the
same 9 leading frame sensors as ``glso.sim`` models), independent of the robot builder.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from glso.control.fidelity import FIDELITIES, get_fidelity
from glso.control.mppi import (
    MPPI,
    MPPIParams,
    full_state,
    linear_sensor_reward,
    replay_episode,
    run_episode,
    shift_left,
    step_main,
    weighted_mean,
    weights,
)
from glso.control.sampler import (
    FIR,
    DefaultInputSampler,
    blend_weights,
    fir_filter,
    period,
    periodic_indices,
    standard_normal,
)
from glso.control.task import TASKS, get_task
from glso.errors import SimulationError

_LEG = """
<body pos="{x} 0 0" quat="0.7071068 0.7071068 0 0">
  <joint name="{n}a" type="hinge" axis="0 0 1"/>
  <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.025" mass="0.1"/>
  <body pos="0.1 0 0" quat="0.7071068 0 0.7071068 0">
    <joint name="{n}b" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.025" mass="0.1"/>
  </body>
</body>"""

_ACT = '<position joint="{j}" kp="2.4" kv="0.5" forcerange="-1 1" forcelimited="true"/>'

_XML = """<mujoco>
  <option timestep="0.004166666666666667" integrator="implicitfast" solver="Newton"
          cone="pyramidal" iterations="50" ls_iterations="10" tolerance="1e-6"/>
  <worldbody>
    <geom type="plane" size="20 5 0.1" friction="0.45"/>
    <body name="base" pos="0.075 0 0.16" quat="0 0 0.7071068 0.7071068">
      <freejoint/>
      <geom type="capsule" fromto="0 0 0 0.15 0 0" size="0.045" mass="0.45"/>
      {legs}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
  <sensor>
    <framexaxis objtype="xbody" objname="base"/>
    <frameyaxis objtype="xbody" objname="base"/>
    <framelinvel objtype="body" objname="base"/>
  </sensor>
</mujoco>"""

#: RoboGrammar's objective on the sensors: -2 R00 + 2 R11 (up = MuJoCo z) + 2 vx.
REWARD = linear_sensor_reward([-2.0, 0, 0, 0, 0, 2.0, 2.0, 0, 0])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    legs = _LEG.format(x=0.0, n="f") + _LEG.format(x=0.15, n="b")
    acts = "".join(_ACT.format(j=j) for j in ("fa", "fb", "ba", "bb"))
    m = mujoco.MjModel.from_xml_string(_XML.format(legs=legs, actuators=acts))
    assert m.nu == 4 and m.nsensordata == 9
    return m


def fresh(model: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    return d


SMOKE = MPPIParams(horizon=4, interval=16, episode_len=6, first_samples=8, samples=6)


# -- tasks and fidelities ------------------------------------------------------------------------


def test_tasks_follow_robogrammar():
    assert set(TASKS) == {"flat", "frozen", "ridged", "wall", "gap", "stepped", "hill"}
    for task in TASKS.values():
        assert task.episode_len == 128 and task.interval == 16 and task.discount == 0.99
        assert task.base_dir_weight == (-2.0, 0.0, 0.0)
        assert task.base_up_weight == (0.0, 2.0, 0.0)
        assert task.base_vel_weight == (2.0, 0.0, 0.0)
        assert task.result_bound == 10.0 and task.terrain_seed == 0
        assert task.horizon == (32 if task.name == "wall" else 16)
    assert get_task("Flat").episode_steps == 2048
    assert get_task("ridged", terrain_seed=3).terrain_seed == 3
    with pytest.raises(SimulationError, match="valid tasks: flat, frozen"):
        get_task("moon")


def test_fidelity_presets():
    paper = FIDELITIES["paper"].params(get_task("flat"))
    assert (paper.first_samples, paper.samples, paper.horizon) == (512, 64, 16)
    assert (paper.episode_len, paper.interval, paper.kappa, paper.discount) == (128, 16, 1.0, 0.99)
    assert FIDELITIES["paper"].params(get_task("wall")).horizon == 32
    fast = get_fidelity("fast")
    assert fast.params(get_task("wall")).horizon == 2 * fast.params(get_task("flat")).horizon
    assert fast.params(get_task("flat")).episode_len == 128
    assert get_fidelity("smoke").params(get_task("flat")).episode_len < 128
    # About 2.23 M steps per paper evaluation (plus one sensor step per rollout).
    assert 2_230_000 < paper.physics_steps() < 2_250_000
    with pytest.raises(SimulationError, match="valid fidelities"):
        get_fidelity("ultra")


# -- the sampler ---------------------------------------------------------------------------------


def test_period_formula():
    # P = ((k/2) mod (H/2)) + H/2 + 1: 9..16 for H = 16, repeating every 16 samples.
    assert [period(k, 16) for k in range(0, 18, 2)] == [9, 10, 11, 12, 13, 14, 15, 16, 9]
    assert period(1, 16) == 9 and period(3, 16) == 10
    assert [period(k, 4) for k in (0, 2, 4)] == [3, 4, 3]
    np.testing.assert_array_equal(period(np.array([0, 2, 30]), 16), [9, 10, 16])


def test_periodic_indices_and_blend():
    # Column j takes history column H - P + (j mod P).
    idx = periodic_indices(0, 16)  # P = 9
    np.testing.assert_array_equal(idx[:9], np.arange(7, 16))
    np.testing.assert_array_equal(idx[9:], np.arange(7, 14))
    np.testing.assert_array_equal(periodic_indices(14, 16), np.arange(16))  # P = 16
    np.testing.assert_array_equal(periodic_indices(np.array([0, 14]), 16)[1], np.arange(16))
    np.testing.assert_allclose(blend_weights(4), [0.25, 0.5, 0.75, 1.0])


def test_fir_filter_is_the_5_tap_convolution():
    assert FIR.shape == (5,)
    noise = np.zeros((2, 12))
    noise[0, 6] = 1.0  # an impulse at column 6 reaches output columns 2..6 as c[4]..c[0]
    out = fir_filter(noise)
    assert out.shape == (2, 8)
    np.testing.assert_allclose(out[0, 2:7], FIR[::-1])
    assert not out[1].any()
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 12))
    manual = np.stack([sum(FIR[m] * x[:, j + m] for m in range(5)) for j in range(8)], axis=1)
    np.testing.assert_allclose(fir_filter(x), manual, rtol=0, atol=1e-15)


def test_standard_normal_streams():
    z = standard_normal(np.arange(200), 501)
    assert z.shape == (200, 501)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    # A stream depends only on its key: rows and prefixes agree.
    np.testing.assert_array_equal(standard_normal([7], 40)[0], z[7, :40])
    assert not np.array_equal(z[0], z[1])


def test_sampler_structure():
    dof, horizon = 3, 8
    rng = np.random.default_rng(1)
    plan, history = rng.normal(size=(dof, horizon)), rng.normal(size=(dof, horizon))
    quiet = DefaultInputSampler(history_std=0.0, warm_start_std=0.0)
    s = quiet.sample(seed=5, count=4, plan=plan, history=history)
    assert s.shape == (4, dof, horizon)
    np.testing.assert_array_equal(s[1], plan)  # odd: the plan itself
    np.testing.assert_array_equal(s[3], plan)
    t = (np.arange(horizon) + 1) / horizon
    for k in (0, 2):
        p = ((k // 2) % (horizon // 2)) + horizon // 2 + 1
        periodic = history[:, [horizon - p + (j % p) for j in range(horizon)]]
        np.testing.assert_allclose(s[k], t * periodic + (1 - t) * plan, rtol=0, atol=1e-15)
    # Noise: filtered N(0, sigma^2) with sigma 0.05 (even) and 0.25 (odd): std ~0.605 sigma.
    sampler = DefaultInputSampler()
    zeros = np.zeros((dof, horizon))
    big = sampler.sample(seed=0, count=4000, plan=zeros, history=zeros)
    gain = np.sqrt((FIR**2).sum())
    assert gain == pytest.approx(0.6046, abs=1e-3)
    assert big[0::2].std() == pytest.approx(0.05 * gain, rel=0.03)
    assert big[1::2].std() == pytest.approx(0.25 * gain, rel=0.03)


def test_sampler_seeding_is_per_sample():
    sampler = DefaultInputSampler()
    plan = np.ones((2, 4))
    a = sampler.sample(seed=10, count=8, plan=plan, history=plan)
    b = sampler.sample(seed=10, count=3, plan=plan, history=plan, start=5)
    np.testing.assert_array_equal(a[5:], b)
    # Sample k of seed s draws the stream s + k: odd sample 1 of seed 11 reuses stream 12,
    # which is sample 2 of seed 10 (only the sigma differs).
    c = sampler.sample(seed=11, count=2, plan=np.zeros((2, 4)), history=np.zeros((2, 4)))
    d = sampler.sample(seed=10, count=3, plan=np.zeros((2, 4)), history=np.zeros((2, 4)))
    np.testing.assert_allclose(c[1] / 0.25, d[2] / 0.05, rtol=1e-12)
    with pytest.raises(ValueError):
        sampler.sample(seed=0, count=1, plan=np.zeros((2, 1)), history=np.zeros((2, 1)))


# -- plan bookkeeping ----------------------------------------------------------------------------


def test_shift_and_weights():
    buf = np.arange(8.0).reshape(2, 4)
    np.testing.assert_array_equal(shift_left(buf, np.array([9.0, 9.0])), [[1, 2, 3, 9], [5, 6, 7, 9]])
    r = np.array([1.0, 3.0, np.nan, 2.0])
    w = weights(r, kappa=1.0)
    np.testing.assert_allclose(w, [np.exp(-2), 1.0, 0.0, np.exp(-1)])
    seqs = np.stack([np.full((2, 3), v) for v in (1.0, 2.0, 7.0, 4.0)])
    mean = weighted_mean(seqs, r)
    expect = (np.exp(-2) * 1 + 2 + np.exp(-1) * 4) / (np.exp(-2) + 1 + np.exp(-1))
    np.testing.assert_allclose(mean, expect)
    fallback = np.full((2, 3), 5.0)
    np.testing.assert_array_equal(weighted_mean(seqs, np.full(4, np.nan), fallback=fallback), fallback)


def test_update_and_advance(model):
    d = fresh(model)
    with MPPI(model, REWARD, SMOKE, seed=100, nthread=1) as opt:
        returns = opt.update(full_state(model, d), d.qacc_warmstart, 8)
        assert returns.shape == (8,) and np.isfinite(returns).all()
        assert opt.seed == 108  # the seed advances by the sample count
        # The plan is the exp(R - max R)-weighted mean of the regenerated samples.
        seqs = DefaultInputSampler().sample(100, 8, np.zeros((4, 4)), np.zeros((4, 4)))
        np.testing.assert_allclose(opt.plan, weighted_mean(seqs, returns), rtol=0, atol=1e-14)
        plan = opt.plan.copy()
        col = opt.advance()
        np.testing.assert_array_equal(col, plan[:, 0])
        np.testing.assert_array_equal(opt.plan[:, :-1], plan[:, 1:])
        assert not opt.plan[:, -1].any()  # zero fill
        np.testing.assert_array_equal(opt.history[:, -1], col)
        assert not opt.history[:, :-1].any()


def test_rollout_returns_match_the_main_simulation(model):
    d = fresh(model)
    for _ in range(20):
        mujoco.mj_step(model, d)
    seq = np.random.default_rng(3).normal(scale=0.4, size=(2, model.nu, 4))
    with MPPI(model, REWARD, SMOKE, nthread=2) as opt:
        returns = opt.rollout_returns(full_state(model, d), d.qacc_warmstart, seq)
    buf = np.empty((16, model.nsensordata))
    expected = 0.0
    for j in range(4):  # rewards summed within a control step, discounted once per control step
        expected += 0.99**j * step_main(model, d, seq[0, :, j], 16, REWARD, buf).sum()
    assert returns[0] == pytest.approx(expected, rel=1e-13, abs=0)


def test_rest_pose_reward_is_four(model):
    d = fresh(model)
    buf = np.empty((16, model.nsensordata))
    r = step_main(model, d, np.zeros(model.nu), 1, REWARD, buf)
    assert r[0] == pytest.approx(4.0, abs=0.05)


def test_episode_is_deterministic_and_replays(model):
    a = run_episode(model, fresh(model), REWARD, SMOKE, seed=7, nthread=2)
    b = run_episode(model, fresh(model), REWARD, SMOKE, seed=7, nthread=2)
    c = run_episode(model, fresh(model), REWARD, SMOKE, seed=7, nthread=1)
    other = run_episode(model, fresh(model), REWARD, SMOKE, seed=8, nthread=2)
    assert a.stable and a.inputs.shape == (4, 6) and a.rewards.shape == (96,)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.rewards, c.rewards)  # and across thread counts
    assert not np.array_equal(a.inputs, other.inputs)
    assert a.score == a.rewards.mean()
    assert a.physics_steps == (8 + 6 * 6) * 65 + 6 * 16 == SMOKE.physics_steps()
    replay = replay_episode(model, fresh(model), REWARD, a.inputs, interval=16)
    np.testing.assert_array_equal(replay.rewards, a.rewards)
