"""Gaits as poses: the exact replay of the evaluated episode, interpolated between control steps."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from glso.control.evaluate import evaluate, replay
from glso.control.task import get_task
from glso.errors import SimulationError
from glso.view.gait import gait_of, record_gait
from tests.design.test_mjcf import legged_robot


@pytest.fixture(scope="module")
def episode():
    robot = legged_robot()
    result = evaluate(robot, "flat", "smoke", seed=0, threads=1)
    assert result.valid and result.inputs is not None
    return robot, result


def test_recorded_gait_is_the_evaluated_episode(episode):
    robot, result = episode
    gait = record_gait(robot, "flat", result.inputs)
    task = get_task("flat")
    assert gait.poses.shape == (result.inputs.shape[1] + 1, gait.model.nq)
    assert gait.frame_time == pytest.approx(task.interval * task.time_step)
    assert gait.reward == pytest.approx(result.score) and gait.stable
    assert gait.reward == pytest.approx(replay(robot, "flat", result.inputs))
    assert gait.duration == pytest.approx((len(gait.poses) - 1) * gait.frame_time)
    assert not np.allclose(gait.poses[0], gait.poses[-1])  # the robot moved
    assert gait.size > 0.1 and gait.root_body >= 1


def test_pose_at_interpolates_between_frames_and_clamps(episode):
    robot, result = episode
    gait = record_gait(robot, "flat", result.inputs)
    np.testing.assert_allclose(gait.pose_at(0.0), gait.poses[0])
    np.testing.assert_allclose(gait.pose_at(-1.0), gait.poses[0])
    np.testing.assert_allclose(gait.pose_at(2 * gait.frame_time), gait.poses[2], atol=1e-9)
    np.testing.assert_allclose(gait.pose_at(gait.duration + 5.0), gait.poses[-1], atol=1e-9)
    half = gait.pose_at(1.5 * gait.frame_time)
    # a pose half-way: the same velocity carries poses[1] to it and it on to poses[2]
    first, second = np.zeros(gait.model.nv), np.zeros(gait.model.nv)
    mujoco.mj_differentiatePos(gait.model, first, 1.0, gait.poses[1], half)
    mujoco.mj_differentiatePos(gait.model, second, 1.0, half, gait.poses[2])
    np.testing.assert_allclose(first, second, atol=1e-6)
    quat = half[3:7]  # the root's free joint: still a unit quaternion
    assert np.linalg.norm(quat) == pytest.approx(1.0)


def test_gait_of_computes_mppi_inputs_or_replays_the_given_ones(episode):
    robot, result = episode
    computed = gait_of(robot, "flat", fidelity="smoke", seed=0, threads=1)
    assert computed.reward == pytest.approx(result.score) and "smoke fidelity, seed 0" in computed.source
    replayed = gait_of(robot, "flat", result.inputs, source="inputs x.npy")
    np.testing.assert_allclose(replayed.poses, computed.poses)
    assert replayed.source == "inputs x.npy"


def test_bad_inputs_are_refused(episode):
    robot, result = episode
    with pytest.raises(SimulationError):
        record_gait(robot, "flat", result.inputs[:-1])
