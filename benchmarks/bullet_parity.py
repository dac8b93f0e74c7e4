"""Bullet parity: the same design and open-loop inputs in pybullet (RoboGrammar's motor) and in glso.

For each design (RoboGrammar's four README designs by default) an MPPI episode is optimised in glso
(``fast`` fidelity, on ``--task``, flat by default) and its executed inputs (dof x 128) are then run
open-loop

* in pybullet, set up as RoboGrammar's ``BulletSimulation``: y-up world, gravity (0, -9.81, 0), time
  step 1/240 s, 10 solver iterations, no damping, the task's props as RoboGrammar adds them (static
  Bullet boxes with the half extents and centres of ``glso.sim.terrain``, in RoboGrammar's y-up frame,
  friction 0.5 against 0.9 links, multiplied by Bullet; on flat one ground box (40, 1, 10) at
  (0, -1, 0)), robot from
  ``glso.design.urdf`` (RoboGrammar link frames and inertia), rotated 180 degrees about y and placed
  where glso's presimulation puts it; self-collision as RoboGrammar filters it. Each DOF is driven
  through ``setJointMotorControl2(POSITION_CONTROL, targetPosition=input, positionGain=kp,
  velocityGain=kd, force=torque)`` before every physics step (RoboGrammar's velocity-level
  ``btMultiBodyJointMotor``; velocity-mode joints use q* = q + 5 input dt, qd* = 5 input);
* in glso's MuJoCo model, for a grid of ``MotorModel`` gain scales (kp_scale x kv_scale), with
  uniform gains (simulator version 1's motor reading) and with gains scaled by each joint's
  effective inertia (version 2's, marked ``i``).

It reports, per gain setting and averaged over designs, the distance between the two base (root
COM) trajectories sampled after every control step (metres, MuJoCo frame) and the RMS joint-angle
difference, over the first ``--short`` control steps (default 16, about 1 s) and over the whole
episode, and both simulators' scores of the same inputs. Open-loop walking is chaotic (contacts),
so whole-episode distances are dominated by divergence; the motor calibration is read from the
short-horizon joint tracking.

On a terrain with obstacles (``--task ridged``) it also reports each simulator's base COM when it
first passes the leading edge of each of the first ridges, which separates a difference in crossing
the terrain from one in walking.

Usage: python benchmarks/bullet_parity.py [--designs ridged,flat,gap,frozen] [--task flat]
       [--gains 0.5x0.5,1x1] [--json out.json]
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
from types import SimpleNamespace

import mujoco
import numpy as np

from glso.control.evaluate import evaluate, prepare, quiet_mujoco_warnings
from glso.control.fidelity import get_fidelity
from glso.control.mppi import MPPIParams, replay_episode, shift_left, weighted_mean
from glso.control.sampler import DefaultInputSampler
from glso.control.task import get_task
from glso.design.mjcf import RG_TO_MJ, MotorModel, allowed_collision_pairs
from glso.design.robot import Robot, build_robot
from glso.design.urdf import robot_to_urdf
from glso.grammar.derive import derive
from glso.grammar.graph import ControlMode
from glso.grammar.loader import load_grammar
from glso.sim.terrain import Terrain, make_terrain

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


class BulletWorld:
    """pybullet set up as RoboGrammar's ``BulletSimulation`` with one robot on ``terrain``'s props."""

    def __init__(self, robot: Robot, init_pos_mj, terrain: Terrain) -> None:
        import pybullet as pb

        if terrain.heightfield is not None:
            raise SystemExit(f"bullet_parity: terrain {terrain.name!r} has a heightfield; boxes only")
        self.pb = pb
        self.robot = robot
        self.client = client = pb.connect(pb.DIRECT)
        pb.setGravity(0.0, -9.81, 0.0, physicsClientId=client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=DT,
            numSolverIterations=10,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=client,
        )
        for box in terrain.boxes:  # static boxes (mass 0), RoboGrammar's y-up frame, Bullet's margin
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=list(box.half_extents), physicsClientId=client
            )
            prop = pb.createMultiBody(0.0, shape, basePosition=list(box.centre), physicsClientId=client)
            pb.changeDynamics(prop, -1, lateralFriction=box.friction, restitution=0.0, physicsClientId=client)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(robot_to_urdf(robot))
            urdf = fh.name
        flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_SELF_COLLISION
        self.body = body = pb.loadURDF(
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
        self.dofs = robot.dof_links
        self.joints = [index[i] for i in self.dofs]
        for j in self.joints:  # pybullet's default velocity motors off; ours are set every step
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=client)

    def step(self, col: np.ndarray) -> tuple[float, np.ndarray]:
        """One physics step with joint targets ``col`` (DOF order); (reward, base COM in MuJoCo frame)."""
        pb, body, client = self.pb, self.body, self.client
        for k, (i, j) in enumerate(zip(self.dofs, self.joints, strict=True)):
            link = self.robot.links[i]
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
        rot = pb.getMatrixFromQuaternion(orn)  # row-major
        return -2.0 * rot[0] + 2.0 * rot[4] + 2.0 * vel[0], RG_TO_MJ @ np.asarray(pos)

    def joint_angles(self) -> list[float]:
        states = self.pb.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return [s[0] for s in states]

    def save(self) -> int:
        return self.pb.saveState(physicsClientId=self.client)

    def restore(self, state: int) -> None:
        self.pb.restoreState(stateId=state, physicsClientId=self.client)

    def close(self) -> None:
        self.pb.disconnect(self.client)


def bullet_run(robot: Robot, init_pos_mj, inputs: np.ndarray, terrain: Terrain):
    """Run ``inputs`` open-loop in pybullet on ``terrain``'s props.

    Returns, per control step, the base COM (MuJoCo frame) and the joint angles, and the per-step
    DotProductObjective rewards and base COMs (MuJoCo frame)."""
    world = BulletWorld(robot, init_pos_mj, terrain)
    try:
        com, angles, rewards, steps = [], [], [], []
        for col in inputs.T:
            for _ in range(INTERVAL):
                reward, pos = world.step(col)
                rewards.append(reward)
                steps.append(pos)
            com.append(pos)
            angles.append(world.joint_angles())
        return np.array(com), np.array(angles), np.array(rewards), np.array(steps)
    finally:
        world.close()


def bullet_mppi(
    robot: Robot, init_pos_mj, terrain: Terrain, params: MPPIParams, seed: int
) -> tuple[float, np.ndarray]:
    """glso's MPPI (its sampler, weights and schedule ``params``) with pybullet rollouts.

    Each sample is rolled out from a ``saveState`` of the main simulation and the state restored, as
    RoboGrammar's optimiser does; returns the episode score (mean per-step reward) and the executed
    inputs. A diagnostic: one thread, Python in the loop (minutes per episode)."""
    world = BulletWorld(robot, init_pos_mj, terrain)
    sampler = DefaultInputSampler(params.history_std, params.warm_start_std)
    dof, horizon = robot.n_dofs, params.horizon
    plan, history = np.zeros((dof, horizon)), np.zeros((dof, horizon))
    gammas = params.discount ** np.arange(horizon)
    rewards, inputs = [], np.zeros((dof, params.episode_len))
    try:

        def update(nsamples: int) -> None:
            nonlocal plan, seed
            seqs = sampler.sample(seed, nsamples, plan, history)
            start = world.save()
            returns = np.empty(nsamples)
            for k in range(nsamples):
                world.restore(start)
                per_control = np.zeros(horizon)
                for h in range(horizon):
                    per_control[h] = sum(world.step(seqs[k, :, h])[0] for _ in range(params.interval))
                returns[k] = per_control @ gammas if np.isfinite(per_control).all() else np.nan
            world.restore(start)
            plan = weighted_mean(seqs, returns, params.kappa, fallback=plan)
            seed += nsamples

        update(params.first_samples)
        for j in range(params.episode_len):
            update(params.samples)
            column = plan[:, 0].copy()
            history, plan = shift_left(history, column), shift_left(plan, np.zeros(dof))
            inputs[:, j] = column
            rewards.extend(world.step(column)[0] for _ in range(params.interval))
        return float(np.mean(rewards)), inputs
    finally:
        world.close()


def glso_run(robot: Robot, inputs: np.ndarray, motor: MotorModel, task: str = "flat"):
    """Replay ``inputs`` in glso with ``motor`` on ``task``.

    Returns per control step the root COM and joint angles, the score, the initial position and the
    root COM after every physics step."""
    prepared = prepare(robot, task, motor=motor)
    sim = prepared.sim
    model, data = sim.model, sim.make_data()
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, sim.parts.com_site)
    com, angles, rewards, steps = [], [], [], []
    for j in range(inputs.shape[1]):
        for _ in range(INTERVAL):
            ep = replay_episode(model, data, prepared.reward_fn, inputs[:, j : j + 1], 1)
            rewards.append(ep.rewards)
            steps.append(data.site_xpos[site].copy())
        com.append(data.site_xpos[site].copy())
        angles.append(sim.joint_positions(data))
    score = float(np.concatenate(rewards).mean())
    return np.array(com), np.array(angles), score, sim.init_pos, np.array(steps)


def smooth_random_inputs(dof: int, steps: int, seed: int, amplitude: float = 0.5) -> np.ndarray:
    """Joint targets (dof x steps, one per control step) as sums of three sinusoids of 0.3-2 Hz with
    random phases and total amplitude ``amplitude`` rad: gait-like inputs no optimiser has tuned to
    either simulator."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * INTERVAL * DT
    freq = rng.uniform(0.3, 2.0, (dof, 3, 1))
    phase = rng.uniform(0.0, 2.0 * np.pi, (dof, 3, 1))
    return amplitude / 3.0 * np.sin(2.0 * np.pi * freq * t + phase).sum(axis=1)


def ridge_crossings(steps: np.ndarray, terrain: Terrain, n: int = 5) -> list[float | None]:
    """Time (s) at which the base COM first passes the leading edge of each of the first ``n``
    obstacle boxes (non-floor props, in x order); None where it never does."""
    edges = sorted(b.centre[0] - b.half_extents[0] for b in terrain.boxes if not b.floor)[:n]
    times: list[float | None] = []
    for edge in edges:
        past = np.nonzero(steps[:, 0] >= edge)[0]
        times.append(float((past[0] + 1) * DT) if len(past) else None)
    return times


def _fmt_times(times: list[float | None]) -> str:
    return " ".join("  -  " if t is None else f"{t:5.2f}" for t in times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", default=",".join(README), help="README designs to use")
    ap.add_argument("--fidelity", default="fast", help="fidelity of the episode giving the inputs")
    ap.add_argument("--task", default="flat", help="task (terrain of boxes) to compare on")
    ap.add_argument("--seed", type=int, default=0, help="MPPI seed of the episode giving the inputs")
    ap.add_argument(
        "--inputs",
        help="replay these inputs (a dof x steps .npy, one design) instead of optimising an episode; "
        "'random': smooth random inputs (--seed), optimised by neither simulator",
    )
    ap.add_argument(
        "--bullet-mppi",
        action="store_true",
        help="instead: run glso's MPPI (--fidelity schedule, --seed) with pybullet rollouts and print "
        "the pybullet score beside glso's with each --gains setting",
    )
    ap.add_argument(
        "--gains",
        help="motor settings KPxKV (uniform gains) or iKPxKV (inertia-scaled), e.g. 0.5x0.5,i1x1 "
        "(default: a 6 x 4 uniform grid and i1x1)",
    )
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
    task = get_task(args.task)
    terrain = make_terrain(task.terrain, task.terrain_seed)
    grid = [(False, kp, kv) for kp, kv in itertools.product(KP_SCALES, KV_SCALES)] + [(True, 1.0, 1.0)]
    if args.gains:
        try:
            grid = [
                (g.startswith("i"), *(float(x) for x in g.removeprefix("i").split("x")))
                for g in args.gains.split(",")
            ]
        except ValueError:
            grid = []
        if not grid or any(len(g) != 3 for g in grid):
            raise SystemExit(f"bullet_parity: --gains: expected KPxKV[,KPxKV...], got {args.gains!r}")
    table: dict[tuple[bool, float, float], list[tuple[float, ...]]] = {g: [] for g in grid}
    short = args.short
    bullet_scores = {}
    start = time.perf_counter()
    if args.bullet_mppi:
        params = get_fidelity(args.fidelity).params(task)
        with quiet_mujoco_warnings():
            for name in args.designs.split(","):
                robot = build_robot(derive(grammar, README[name]))
                _, _, _, init_pos, _ = glso_run(robot, np.zeros((robot.n_dofs, 1)), MotorModel(), task)
                t0 = time.perf_counter()
                score, _ = bullet_mppi(robot, init_pos, terrain, params, args.seed)
                print(
                    f"{name} on {task.name}: pybullet MPPI ({args.fidelity}, seed {args.seed}) "
                    f"{score:.3f} ({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
                for inertia, kp, kv in grid:
                    motor = MotorModel(kp_scale=kp, kv_scale=kv, inertia_scaled=inertia)
                    res = evaluate(robot, task, args.fidelity, seed=args.seed, threads=1, motor=motor)
                    kind = "inertia-scaled " if inertia else ""
                    print(f"  glso MPPI {kind}kp_scale {kp} kv_scale {kv}: {res.score:.3f}", flush=True)
        return
    with quiet_mujoco_warnings():
        for name in args.designs.split(","):
            robot = build_robot(derive(grammar, README[name]))
            if args.inputs == "random":
                inputs = smooth_random_inputs(robot.n_dofs, 128, args.seed)
                result = SimpleNamespace(score=math.nan)
            elif args.inputs:
                inputs = np.load(args.inputs)
                if inputs.ndim != 2 or inputs.shape[0] != robot.n_dofs:
                    raise SystemExit(f"bullet_parity: {args.inputs}: expected {robot.n_dofs} x steps inputs")
                result = SimpleNamespace(score=math.nan)
            else:
                result = evaluate(robot, task, args.fidelity, seed=args.seed, threads=None)
                inputs = result.inputs
            _, _, _, init_pos, _ = glso_run(robot, inputs[:, :1], MotorModel(), task)
            b_com, b_ang, b_rew, b_steps = bullet_run(robot, init_pos, inputs, terrain)
            bullet_scores[name] = float(b_rew.mean())
            print(
                f"{name} on {task.name}: {len(robot.links)} links, {robot.n_dofs} DOFs; "
                + (
                    f"inputs {args.inputs}"
                    if args.inputs
                    else f"glso MPPI score {result.score:.3f} ({args.fidelity}, seed {args.seed})"
                )
                + f"; same inputs in pybullet: {b_rew.mean():.3f}; pybullet base travel "
                f"{b_com[-1, 0] - b_com[0, 0]:+.3f} m"
            )
            obstacles = any(not b.floor for b in terrain.boxes)
            if obstacles:
                passed = _fmt_times(ridge_crossings(b_steps, terrain))
                print(f"  first obstacle edges passed at [s]: pybullet {passed}")
            for inertia, kp, kv in grid:
                motor = MotorModel(kp_scale=kp, kv_scale=kv, inertia_scaled=inertia)
                g_com, g_ang, g_score, _, g_steps = glso_run(robot, inputs, motor, task)
                print(
                    f"  glso {'inertia-scaled ' if inertia else ''}kp_scale {kp} kv_scale {kv}: "
                    f"score {g_score:.3f}, base travel "
                    f"{g_com[-1, 0] - g_com[0, 0]:+.3f} m"
                    + (
                        f"; edges passed at [s] {_fmt_times(ridge_crossings(g_steps, terrain))}"
                        if obstacles
                        else ""
                    )
                )
                dist = np.linalg.norm(g_com - b_com, axis=1)
                err = (g_ang - b_ang) ** 2
                rms = float(np.sqrt(np.mean(err)))
                table[(inertia, kp, kv)].append(
                    (
                        float(dist[:short].mean()),
                        float(np.sqrt(np.mean(err[:short]))),
                        float(dist.mean()),
                        float(dist[-1]),
                        rms,
                        g_score,
                    )
                )
    source = f"glso {args.fidelity} MPPI, seed {args.seed}"
    if args.inputs:
        source = f"smooth random, seed {args.seed}" if args.inputs == "random" else args.inputs
    print(f"\n(averaged over {len(bullet_scores)} designs on {task.name}, inputs: {source})")
    print(
        f" kp_scale kv_scale | first {short} control steps: dist [m] joint RMS [rad] |"
        " whole episode: mean dist, final dist [m], joint RMS [rad] | glso score"
    )
    rows = []
    names = ("short_dist", "short_joint_rms", "mean_dist", "final_dist", "joint_rms", "glso_score")
    for (inertia, kp, kv), values in table.items():
        mean = np.mean(values, axis=0)
        settings = {"inertia_scaled": inertia, "kp_scale": kp, "kv_scale": kv}
        rows.append({**settings, **dict(zip(names, mean, strict=True))})
        print(
            f" {'i' if inertia else ' '}{kp:7.2f} {kv:8.2f} | {mean[0]:8.4f} {mean[1]:8.4f} | "
            f"{mean[2]:8.4f} {mean[3]:8.4f} {mean[4]:8.4f} | {mean[5]:6.3f}"
        )
    print(" (i: gains scaled by each joint's effective inertia)")

    def label(r: dict) -> str:
        return f"{'inertia-scaled ' if r['inertia_scaled'] else ''}kp_scale {r['kp_scale']}, kv_scale"

    best = min(rows, key=lambda r: r["short_joint_rms"])
    best_dist = min(rows, key=lambda r: r["short_dist"])
    best_long = min(rows, key=lambda r: r["mean_dist"])
    print(
        f"\nbest by short-horizon joint RMS: {label(best)} "
        f"{best['kv_scale']} ({best['short_joint_rms']:.4f} rad, {best['short_dist']:.4f} m); "
        f"by short-horizon distance: {label(best_dist)} "
        f"{best_dist['kv_scale']} ({best_dist['short_dist']:.4f} m); by whole-episode distance: "
        f"{label(best_long)} {best_long['kv_scale']} "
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
