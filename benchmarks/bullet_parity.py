"""Bullet parity: the same design and open-loop inputs in pybullet (RoboGrammar's motor) and in glso.

For each design (RoboGrammar's four README designs by default) an MPPI episode is optimised in glso
(``fast`` fidelity, flat task) and its executed inputs (dof x 128) are then run open-loop

* in pybullet, set up as RoboGrammar's ``BulletSimulation``: y-up world, gravity (0, -9.81, 0), time
  step 1/240 s, 10 solver iterations, no damping, the flat task's ground box (half extents
  (40, 1, 10) at (0, -1, 0), friction 0.5 against 0.9 links, multiplied by Bullet), robot from
  ``glso.design.urdf`` (RoboGrammar link frames and inertia), rotated 180 degrees about y and placed
  where glso's presimulation puts it; self-collision as RoboGrammar filters it. Each DOF is driven
  through ``setJointMotorControl2(POSITION_CONTROL, targetPosition=input, positionGain=kp,
  velocityGain=kd, force=torque)`` before every physics step (RoboGrammar's velocity-level
  ``btMultiBodyJointMotor``; velocity-mode joints use q* = q + 5 input dt, qd* = 5 input);
* in glso's MuJoCo model, for a grid of ``MotorModel`` gain scales (kp_scale x kv_scale).

It reports, per gain setting and averaged over designs, the distance between the two base (root
COM) trajectories sampled after every control step (metres, MuJoCo frame) and the RMS joint-angle
difference, over the first ``--short`` control steps (default 16, about 1 s) and over the whole
episode, and both simulators' scores of the same inputs. Open-loop walking is chaotic (contacts),
so whole-episode distances are dominated by divergence; the motor calibration is read from the
short-horizon joint tracking.

Usage: python benchmarks/bullet_parity.py [--designs ridged,flat,gap,frozen] [--json out.json]
Needs ``pybullet`` (``pip install glso[bullet]``); exits with a message when it is missing.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from glso.control.evaluate import evaluate, prepare, quiet_mujoco_warnings
from glso.control.mppi import replay_episode
from glso.design.mjcf import RG_TO_MJ, MotorModel, allowed_collision_pairs
from glso.design.robot import Robot, build_robot
from glso.design.urdf import robot_to_urdf
from glso.grammar.derive import derive
from glso.grammar.graph import ControlMode
from glso.grammar.loader import load_grammar

README = {
    name: [int(r) for r in seq.split()]
    for name, seq in {
        "ridged": "0 7 1 13 1 2 16 12 13 6 4 19 4 17 5 3 2 16 4 5 18 9 8 9 9 8",
        "flat": "0 12 7 1 12 3 10 1 3 1 12 12 1 3 10 2 16 8 1 3 12 4 1 3 2 12 18 9 18 8 5 5 1 12 6 3",
        "gap": "0 1 1 7 1 6 10 3 2 4 10 10 3 16 4 16 18 2 5 16 8 4 8 8 18 4 5 15 9 8 8",
        "frozen": "0 1 1 1 6 7 10 11 13 2 4 3 4 16 8 14 4 8 3 15 15 5 3 9 8",
    }.items()
}
DT = 1.0 / 240.0
INTERVAL = 16
#: RoboGrammar's placement: 180 degrees about y, as a pybullet (x, y, z, w) quaternion.
PLACEMENT_XYZW = (0.0, 1.0, 0.0, 0.0)
KP_SCALES = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
KV_SCALES = (0.5, 1.0, 2.0, 4.0)


def rg_from_mj(v) -> np.ndarray:
    return RG_TO_MJ.T @ np.asarray(v, dtype=float)


def bullet_run(robot: Robot, init_pos_mj, inputs: np.ndarray):
    """Run ``inputs`` open-loop in pybullet.

    Returns, per control step, the base COM (MuJoCo frame) and the joint angles, and the per-step
    DotProductObjective rewards."""
    import pybullet as pb

    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, -9.81, 0.0, physicsClientId=client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=DT,
            numSolverIterations=10,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=client,
        )
        ground_shape = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[40.0, 1.0, 10.0], physicsClientId=client
        )
        ground = pb.createMultiBody(0.0, ground_shape, basePosition=[0.0, -1.0, 0.0], physicsClientId=client)
        pb.changeDynamics(ground, -1, lateralFriction=0.5, restitution=0.0, physicsClientId=client)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(robot_to_urdf(robot))
            urdf = fh.name
        flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_SELF_COLLISION
        body = pb.loadURDF(
            urdf,
            basePosition=rg_from_mj(init_pos_mj).tolist(),
            baseOrientation=PLACEMENT_XYZW,
            useFixedBase=False,
            flags=flags,
            physicsClientId=client,
        )
        Path(urdf).unlink()
        # loadURDF places the root link frame; RoboGrammar places the root COM.
        pb.resetBasePositionAndOrientation(
            body, rg_from_mj(init_pos_mj).tolist(), PLACEMENT_XYZW, physicsClientId=client
        )
        start_com = RG_TO_MJ @ np.asarray(pb.getBasePositionAndOrientation(body, physicsClientId=client)[0])
        if np.linalg.norm(start_com - np.asarray(init_pos_mj)) > 1e-9:
            raise RuntimeError("pybullet did not put the root COM at the presimulated position")
        # pybullet link index of robot link i (joint names are joint{i}); the base is -1.
        index = {0: -1}
        for j in range(pb.getNumJoints(body, physicsClientId=client)):
            name = pb.getJointInfo(body, j, physicsClientId=client)[1].decode()
            index[int(name[len("joint") :])] = j
        for i, link in enumerate(robot.links):
            pb.changeDynamics(
                body,
                index[i],
                lateralFriction=link.friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                restitution=0.0,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=client,
            )
        # RoboGrammar's filter: only allowed pairs collide (no rigid-cluster or parent-child pairs).
        allowed = set(allowed_collision_pairs(robot))
        for a, b in itertools.combinations(range(len(robot.links)), 2):
            enable = 1 if (a, b) in allowed else 0
            pb.setCollisionFilterPair(body, body, index[a], index[b], enable, physicsClientId=client)
        dofs = robot.dof_links
        joints = [index[i] for i in dofs]
        for j in joints:  # pybullet's default velocity motors off; ours are set every step
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=client)
        com, angles, rewards = [], [], []
        for col in inputs.T:
            for _ in range(INTERVAL):
                for k, (i, j) in enumerate(zip(dofs, joints, strict=True)):
                    link = robot.links[i]
                    target, velocity = float(col[k]), 0.0
                    if link.joint_control_mode is ControlMode.VELOCITY:
                        q = pb.getJointState(body, j, physicsClientId=client)[0]
                        velocity = 5.0 * float(col[k])
                        target = q + velocity * DT
                    pb.setJointMotorControl2(
                        body,
                        j,
                        pb.POSITION_CONTROL,
                        targetPosition=target,
                        targetVelocity=velocity,
                        positionGain=link.joint_kp,
                        velocityGain=link.joint_kd,
                        force=link.joint_torque,
                        physicsClientId=client,
                    )
                pb.stepSimulation(physicsClientId=client)
                pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
                vel, _ = pb.getBaseVelocity(body, physicsClientId=client)
                rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
                rewards.append(-2.0 * rot[0, 0] + 2.0 * rot[1, 1] + 2.0 * vel[0])
            com.append(RG_TO_MJ @ np.asarray(pos))
            states = pb.getJointStates(body, joints, physicsClientId=client)
            angles.append([s[0] for s in states])
        return np.array(com), np.array(angles), np.array(rewards)
    finally:
        pb.disconnect(client)


def glso_run(robot: Robot, inputs: np.ndarray, motor: MotorModel):
    """Replay ``inputs`` in glso with ``motor``; per control step: root COM, joint angles; score."""
    prepared = prepare(robot, "flat", motor=motor)
    sim = prepared.sim
    model, data = sim.model, sim.make_data()
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, sim.parts.com_site)
    com, angles, rewards = [], [], []
    for j in range(inputs.shape[1]):
        ep = replay_episode(model, data, prepared.reward_fn, inputs[:, j : j + 1], INTERVAL)
        rewards.append(ep.rewards)
        com.append(data.site_xpos[site].copy())
        angles.append(sim.joint_positions(data))
    return np.array(com), np.array(angles), float(np.concatenate(rewards).mean()), sim.init_pos


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", default=",".join(README), help="README designs to use")
    ap.add_argument("--fidelity", default="fast", help="fidelity of the episode giving the inputs")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument(
        "--short", type=int, default=16, help="control steps of the short-horizon metrics (1.07 s)"
    )
    args = ap.parse_args()
    try:
        import pybullet  # noqa: F401
    except ImportError:
        print("pybullet is not installed (pip install 'glso[bullet]'); nothing to compare")
        sys.exit(0)
    grammar = load_grammar(None)
    grid = list(itertools.product(KP_SCALES, KV_SCALES))
    table: dict[tuple[float, float], list[tuple[float, ...]]] = {g: [] for g in grid}
    short = args.short
    bullet_scores = {}
    start = time.perf_counter()
    with quiet_mujoco_warnings():
        for name in args.designs.split(","):
            robot = build_robot(derive(grammar, README[name]))
            result = evaluate(robot, "flat", args.fidelity, seed=0, threads=None)
            inputs = result.inputs
            _, _, _, init_pos = glso_run(robot, inputs[:, :1], MotorModel())
            b_com, b_ang, b_rew = bullet_run(robot, init_pos, inputs)
            bullet_scores[name] = float(b_rew.mean())
            print(
                f"{name}: {len(robot.links)} links, {robot.n_dofs} DOFs; glso MPPI score "
                f"{result.score:.3f} ({args.fidelity}); same inputs in pybullet: {b_rew.mean():.3f}; "
                f"pybullet base travel {b_com[-1, 0] - b_com[0, 0]:+.3f} m"
            )
            for kp, kv in grid:
                g_com, g_ang, g_score, _ = glso_run(robot, inputs, MotorModel(kp_scale=kp, kv_scale=kv))
                dist = np.linalg.norm(g_com - b_com, axis=1)
                err = (g_ang - b_ang) ** 2
                rms = float(np.sqrt(np.mean(err)))
                table[(kp, kv)].append(
                    (
                        float(dist[:short].mean()),
                        float(np.sqrt(np.mean(err[:short]))),
                        float(dist.mean()),
                        float(dist[-1]),
                        rms,
                        g_score,
                    )
                )
    print(f"\n(averaged over {len(bullet_scores)} designs, inputs from glso {args.fidelity} MPPI)")
    print(
        f" kp_scale kv_scale | first {short} control steps: dist [m] joint RMS [rad] |"
        " whole episode: mean dist, final dist [m], joint RMS [rad] | glso score"
    )
    rows = []
    names = ("short_dist", "short_joint_rms", "mean_dist", "final_dist", "joint_rms", "glso_score")
    for (kp, kv), values in table.items():
        mean = np.mean(values, axis=0)
        rows.append({"kp_scale": kp, "kv_scale": kv, **dict(zip(names, mean, strict=True))})
        print(
            f" {kp:8.2f} {kv:8.2f} | {mean[0]:8.4f} {mean[1]:8.4f} | "
            f"{mean[2]:8.4f} {mean[3]:8.4f} {mean[4]:8.4f} | {mean[5]:6.3f}"
        )
    best = min(rows, key=lambda r: r["short_joint_rms"])
    best_dist = min(rows, key=lambda r: r["short_dist"])
    best_long = min(rows, key=lambda r: r["mean_dist"])
    print(
        f"\nbest by short-horizon joint RMS: kp_scale {best['kp_scale']}, kv_scale "
        f"{best['kv_scale']} ({best['short_joint_rms']:.4f} rad, {best['short_dist']:.4f} m); "
        f"by short-horizon distance: kp_scale {best_dist['kp_scale']}, kv_scale "
        f"{best_dist['kv_scale']} ({best_dist['short_dist']:.4f} m); by whole-episode distance: "
        f"kp_scale {best_long['kp_scale']}, kv_scale {best_long['kv_scale']} "
        f"({best_long['mean_dist']:.4f} m); pybullet mean score "
        f"{np.mean(list(bullet_scores.values())):.3f}; {time.perf_counter() - start:.0f} s"
    )
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"rows": rows, "bullet_scores": bullet_scores, "best": best, "best_dist": best_dist},
                indent=2,
                default=float,
            )
        )
    if not math.isfinite(best["mean_dist"]):
        sys.exit(1)


if __name__ == "__main__":
    main()
