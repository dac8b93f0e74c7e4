"""Design evaluation on real grammar designs: rest reward, determinism, replay, invalid designs."""

from __future__ import annotations

import numpy as np
import pytest

from glso.control.evaluate import (
    GLSO_INVALID_REWARD,
    as_robot,
    check_inputs,
    evaluate,
    prepare,
    replay,
)
from glso.control.mppi import step_main
from glso.design.robot import Robot, build_robot
from glso.errors import SimulationError
from glso.grammar.graph import (
    Edge,
    EdgeAttrs,
    Graph,
    JointType,
    Node,
    NodeAttrs,
    Shape,
    axis_angle_to_quat,
)

#: RoboGrammar's README "ridged" design (grammar_apr30 / the default grammar): 17 links, 12 DOFs.
RIDGED = [0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8]


@pytest.fixture(scope="module")
def robot() -> Robot:
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar

    return build_robot(derive(load_grammar(None), RIDGED))


def _chain(nodes: list[NodeAttrs], edges: list[EdgeAttrs]) -> Robot:
    graph = Graph([Node(f"n{i}", a) for i, a in enumerate(nodes)])
    graph.edges = [Edge(i, i + 1, e) for i, e in enumerate(edges)]
    return build_robot(graph, normalize=False)


def folded_back() -> Robot:
    """A body whose two-link tail is hinged at its end and turned back along it: the second tail
    link lies inside the body (its grandparent), so the rest pose self-collides."""
    body = NodeAttrs(shape=Shape.CAPSULE, length=0.15, radius=0.045, density=3.0)
    limb = NodeAttrs(shape=Shape.CAPSULE, length=0.1, radius=0.025, density=1.0)
    back = EdgeAttrs(type=JointType.HINGE, offset=1.0, joint_rot=axis_angle_to_quat(0, 0, 1, 180))
    on = EdgeAttrs(type=JointType.HINGE, offset=1.0)
    return _chain([body, limb, limb], [back, on])


def single_link() -> Robot:
    body = NodeAttrs(shape=Shape.CAPSULE, length=0.15, radius=0.045, density=3.0)
    return _chain([body], [])


def test_upright_rest_pose_scores_four(robot):
    prepared = prepare(robot, "flat")
    data = prepared.make_data()
    # At the initial state the robot is upright, faces +x and is at rest: exactly 4.0.
    assert prepared.reward_fn(data.sensordata) == 4.0
    buf = np.empty((16, prepared.model.nsensordata))
    rewards = step_main(prepared.model, data, np.zeros(robot.n_dofs), 16, prepared.reward_fn, buf)
    assert rewards == pytest.approx(4.0, abs=0.1)


def test_smoke_evaluation_is_deterministic(robot):
    a = evaluate(robot, "flat", "smoke", seed=3, threads=2)
    b = evaluate(robot, "flat", "smoke", seed=3, threads=2)
    c = evaluate(robot, "flat", "smoke", seed=4, threads=2)
    assert a.valid and a.reason is None and a.reward == a.score
    assert a.inputs.shape == (robot.n_dofs, 8) and a.control_steps == 8
    assert a.reward == b.reward
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    assert not np.array_equal(a.inputs, c.inputs)
    assert a.physics_steps == (8 + 8 * 8) * (4 * 16 + 1) + 8 * 16
    keys = {"task", "fidelity", "reward", "valid", "reason", "seconds", "physics_steps"}
    assert keys <= set(a.to_dict())


def test_replay_equals_evaluation(robot):
    result = evaluate(robot, "ridged", "smoke", seed=1, threads=2)
    assert replay(robot, "ridged", result.inputs) == result.reward
    # A prefix replays the prefix of the episode.
    half = replay(robot, "ridged", result.inputs[:, :4])
    assert half == pytest.approx(result.rewards[: 4 * 16].mean(), rel=1e-12)


@pytest.mark.parametrize("task", ["frozen", "wall", "gap", "stepped", "hill"])
def test_every_task_evaluates(robot, task):
    result = evaluate(robot, task, "smoke", seed=0, threads=1)
    assert result.task == task and result.valid
    assert 0.0 < result.reward < 10.0


def test_self_colliding_design_is_invalid():
    robot = folded_back()
    rejected = evaluate(robot, "flat", "smoke", threads=1)
    assert not rejected.valid and rejected.reason == "self_collision"
    assert rejected.reward is None and rejected.inputs is None
    scored = evaluate(robot, "flat", "smoke", threads=1, invalid_policy="glso")
    assert not scored.valid and scored.reward == GLSO_INVALID_REWARD["self_collision"] == 3.8


def _huge_gains(model) -> None:
    model.actuator_forcelimited[:] = 0
    model.actuator_gainprm[:, 0] *= 1e8
    model.actuator_biasprm[:, 1] *= 1e8


def _push_forward(model) -> None:
    model.opt.gravity[:] = (300.0, 0.0, -9.81)  # finite, but the score leaves the result bound


@pytest.mark.parametrize("hook", [_huge_gains, _push_forward])
def test_blow_up_is_invalid(robot, hook):
    rejected = evaluate(robot, "flat", "smoke", threads=2, model_hook=hook)
    assert not rejected.valid and rejected.reason == "unstable" and rejected.reward is None
    scored = evaluate(robot, "flat", "smoke", threads=2, model_hook=hook, invalid_policy="glso")
    assert not scored.valid and scored.reason == "unstable" and scored.reward == 4.0


def test_design_without_dofs_is_simulated():
    result = evaluate(single_link(), "flat", "smoke")
    assert result.valid and result.inputs.shape == (0, 8)
    assert result.reward == pytest.approx(4.0, abs=1e-3)


def test_bad_arguments(robot):
    with pytest.raises(SimulationError, match="valid tasks"):
        evaluate(robot, "moon", "smoke")
    with pytest.raises(SimulationError, match="valid fidelities"):
        evaluate(robot, "flat", "ultra")
    with pytest.raises(SimulationError, match="invalid policy"):
        evaluate(robot, "flat", "smoke", invalid_policy="maybe")
    with pytest.raises(SimulationError, match="shape"):
        check_inputs(np.zeros((3, 8)), robot.n_dofs)
    with pytest.raises(SimulationError, match="non-finite"):
        check_inputs(np.full((robot.n_dofs, 2), np.nan), robot.n_dofs)
    with pytest.raises(SimulationError, match="no control steps"):
        check_inputs(np.zeros((robot.n_dofs, 0)), robot.n_dofs)
    with pytest.raises(SimulationError, match="shape"):
        replay(robot, "flat", np.zeros(5))


def test_as_robot_accepts_designs_and_paths(robot, tmp_path):
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    design = design_from_graph(derive(grammar, RIDGED), grammar, RIDGED)
    path = save_design(design, tmp_path / "ridged.json")
    assert as_robot(design) == robot
    assert as_robot(path) == robot
    assert as_robot(str(path)) == robot
