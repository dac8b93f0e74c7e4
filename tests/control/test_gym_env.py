"""glso/Locomotion-v0: registration on ``import glso``, Gymnasium's checker, rewards equal to glso's
own scores (a fixed input sequence against ``glso.replay``, the MPPI policy against ``glso.evaluate``)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import glso
from glso.errors import GlsoError
from tests.conftest import README_SEQUENCES

#: A random grammar design (default grammar, random.Random(5)) that self-collides at rest.
SELF_COLLIDING = [0, 10, 13, 1, 12, 2, 15, 1, 3, 2, 14, 10, 9, 4, 9, 15, 1, 10, 4, 1, 7, 15, 5, 3, 8, 3]
SELF_COLLIDING += [4, 8, 18, 5, 8, 1, 1, 6, 3, 3, 11, 12]


@pytest.fixture(scope="module")
def flat_design(grammar):
    rules = README_SEQUENCES["flat"]
    return glso.design_from_graph(glso.derive(grammar, rules), grammar, rules)


def make(design, **kw):
    return gymnasium.make("glso/Locomotion-v0", design=design, **kw)


@pytest.mark.parametrize("order", ["import glso, gymnasium", "import gymnasium, glso"])
def test_import_glso_registers_the_environment_in_either_order(order):
    code = (
        "import sys\n"
        f"{order}\n"
        "assert 'glso.control.gym_env' not in sys.modules  # registering loads no simulator\n"
        "print(gymnasium.spec('glso/Locomotion-v0').entry_point)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "glso.control.gym_env:LocomotionEnv"
    lazy = "import sys, glso; assert 'gymnasium' not in sys.modules; print('cheap')"
    out = subprocess.run([sys.executable, "-c", lazy], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "cheap"  # import glso alone does not import Gymnasium (nor numpy)


def test_gymnasiums_checker_passes_with_only_the_documented_space_remarks(flat_design):
    env = make(flat_design, task="flat", episode_steps=4)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    remarks = {str(w.message) for w in caught}
    # the observation box is unbounded; the action box is +-pi (radians), not [-1, 1]
    assert all("infinity" in r or "symmetric and normalized" in r for r in remarks), remarks
    n = flat_design.graph and glso.build_robot(flat_design.graph).n_dofs
    assert env.action_space.shape == (n,) and env.observation_space.shape == (13 + 2 * n,)
    assert env.metadata["render_fps"] == 15  # one step is 16 physics steps of 1/240 s
    env.close()


def test_an_episodes_mean_reward_is_the_tasks_score_of_its_inputs(flat_design, tmp_path):
    glso.save_design(flat_design, tmp_path / "flat.json")
    env = make(str(tmp_path / "flat.json"), task="frozen")  # a design path, the task's 128 steps
    inputs = 0.4 * np.sin(np.arange(128)[None, :] / 3.0 + np.arange(env.action_space.shape[0])[:, None])
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and info == {"physics_steps": 0, "unstable": False}
    rewards = []
    for j, column in enumerate(inputs.T):
        obs, reward, terminated, truncated, info = env.step(column)
        rewards.append(reward)
        assert not terminated and truncated == (j == 127)
    expected = glso.replay(flat_design, "frozen", inputs)
    assert info["score"] == expected  # bit for bit: the same steps, the same rewards, the same mean
    assert np.mean(rewards) == pytest.approx(expected, abs=1e-12)
    assert info["physics_steps"] == 2048
    # the root's position leads the observation: the robot moved from where it started
    start, _ = env.reset()
    assert obs[:3] is not start[:3] and not np.allclose(obs[:3], start[:3])
    assert np.allclose(obs[3:7] @ obs[3:7], 1.0)  # a unit quaternion
    env.close()


def test_the_mppi_policy_runs_the_episode_glso_evaluate_runs(flat_design):
    expected = glso.evaluate(flat_design, "flat", fidelity="smoke", seed=3, threads=1)
    env = make(flat_design, task="flat", episode_steps=8)  # smoke fidelity's 8 control steps
    with glso.MppiPolicy(env, fidelity="smoke", seed=3, threads=1) as policy:
        for _episode in range(2):  # a fresh planner with the same seed for every episode
            obs, _ = env.reset()
            actions, done = [], False
            while not done:
                actions.append(policy(obs))
                obs, _, terminated, truncated, info = env.step(actions[-1])
                done = terminated or truncated
            assert np.array_equal(np.array(actions).T, expected.inputs)
            assert info["score"] == expected.score
    env.close()


def test_task_files_and_bad_input(flat_design, grammar, tmp_path):
    task = tmp_path / "ice.toml"
    task.write_text(
        'version = 1\nname = "ice"\nup = "z"\n[terrain]\nfriction = 0.02\n'
        "[[terrain.box]]\ncentre = [0, 0, -1]\nhalf_size = [20, 10, 1]\nfloor = true\n"
    )
    env = make(flat_design, task=str(task), episode_steps=2)
    assert env.unwrapped.task.name == "ice"
    env.reset()
    with pytest.raises(GlsoError, match="one per motor"):
        env.step(np.zeros(3))
    env.step(env.action_space.sample())
    env.close()
    with pytest.raises(GlsoError, match="unknown task"):
        make(flat_design, task="nope")
    with pytest.raises(GlsoError, match="self-collides"):
        make(glso.derive(grammar, SELF_COLLIDING))
    with pytest.raises(GlsoError, match="render_mode"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium's own remark on the mode, before the refusal
        make(flat_design, render_mode="ansi")
    with pytest.raises(GlsoError, match="Locomotion-v0"):
        glso.MppiPolicy(gymnasium.make("CartPole-v1"))


def test_rgb_array_frames_follow_the_robot(flat_design):
    from glso.sim.render import rendering_available

    if not rendering_available():
        pytest.skip("no headless OpenGL backend here")
    env = make(flat_design, render_mode="rgb_array", width=160, height=120, episode_steps=2)
    env.reset()
    first = env.render()
    env.step(0.5 * np.ones(env.action_space.shape))
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8 and first.std() > 0
    env.close()
