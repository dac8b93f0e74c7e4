"""Evaluation speed on a fixed 17-link design (issue 3).

The design is RoboGrammar's README "ridged" showcase design (default grammar = grammar_apr30): 17
links, 12 hinges. In one run this prints

* seconds per ``paper`` evaluation on flat, frozen and wall with 2 threads, and on flat with 1;
* the achieved physics steps/s against a raw single-thread ``mj_step`` Python loop on the same
  model and the same work (the sampled input sequences of every 16th MPPI update of the flat paper
  evaluation, run from the states they were sampled at): the per-thread ratio with 1 thread and the
  2-thread speed-up, for the bare rollouts and end to end;
* the ``fast`` preset's time on flat.

Usage: python benchmarks/eval_speed.py [--threads 2] [--seed 0] [--json out.json] [--quick]
(``--quick`` skips the slow paper evaluations on frozen/wall and with 1 thread).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import time

import mujoco
import numpy as np

from glso.control import mppi as mppi_module
from glso.control.evaluate import evaluate, prepare, quiet_mujoco_warnings
from glso.design.robot import build_robot
from glso.grammar.showcase import showcase_graph

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


def design():
    robot = build_robot(showcase_graph("ridged"))
    assert len(robot.links) == 17, len(robot.links)
    return robot


class Capture:
    """Records (state, warm start, controls) of every ``every``-th MPPI update while active."""

    def __init__(self, every: int = 16) -> None:
        self.every = every
        self.workload: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._calls = 0
        self._original = mppi_module.MPPI.rollout_returns

    def __enter__(self) -> Capture:
        capture, original = self, self._original

        def spy(opt, state, warmstart, seqs):
            if capture._calls % capture.every == 1:
                p = opt.params
                cols = seqs.transpose(0, 2, 1)
                ctrl = np.concatenate([np.repeat(cols, p.interval, axis=1), cols[:, -1:]], axis=1)
                capture.workload.append((state.copy(), np.array(warmstart), ctrl))
            capture._calls += 1
            return original(opt, state, warmstart, seqs)

        mppi_module.MPPI.rollout_returns = spy
        return self

    def __exit__(self, *exc: object) -> None:
        mppi_module.MPPI.rollout_returns = self._original


def raw_loop(model, workload) -> tuple[float, int]:
    """Seconds and steps of a single-thread Python ``mj_step`` loop over the captured rollouts."""
    data = mujoco.MjData(model)
    steps = 0
    start = time.perf_counter()
    for state, warm, ctrl in workload:
        for k in range(ctrl.shape[0]):
            mujoco.mj_setState(model, data, state, FULLPHYSICS)
            data.qacc_warmstart[:] = warm
            for row in ctrl[k]:
                data.ctrl[:] = row
                mujoco.mj_step(model, data)
            steps += ctrl.shape[1]
    return time.perf_counter() - start, steps


def pooled(model, workload, nthread: int) -> tuple[float, int]:
    """Seconds and steps of the same rollouts through a persistent ``mujoco.rollout`` pool."""
    pool = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    steps = 0
    elapsed = 0.0
    try:
        for state, warm, ctrl in workload:
            n, t, _ = ctrl.shape
            s0 = np.repeat(state[None], n, axis=0)
            w0 = np.repeat(warm[None], n, axis=0)
            sensor = np.empty((n, t, model.nsensordata))
            ctrl = np.ascontiguousarray(ctrl)
            start = time.perf_counter()
            pool.rollout(
                [model] * n, datas, s0, ctrl, skip_checks=True, nstep=t,
                initial_warmstart=w0, state=None, sensordata=sensor,
                control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
            )  # fmt: skip
            elapsed += time.perf_counter() - start
            steps += n * t
    finally:
        pool.close()
    return elapsed, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--quick", action="store_true", help="skip the slow paper runs")
    args = ap.parse_args()
    out: dict = {"machine": f"{platform.machine()}, {len(os.sched_getaffinity(0))} CPUs"}
    robot = design()
    print(f"design: README ridged, {len(robot.links)} links, {robot.n_dofs} DOFs")
    print(
        f"machine: {out['machine']}, mujoco {mujoco.__version__}; "
        f"load average at start {os.getloadavg()[0]:.2f} (other processes share these CPUs)"
    )

    model = prepare(robot, "flat").model
    raw = {}

    def timed(task: str, fidelity: str, threads: int, capture: Capture | None = None):
        cpu = time.process_time()
        with capture or contextlib.nullcontext():
            result = evaluate(robot, task, fidelity, seed=args.seed, threads=threads)
        cpu = time.process_time() - cpu
        rate = result.physics_steps / result.seconds
        print(
            f"{fidelity:5s} {task:6s} {threads} thread(s): {result.seconds:6.2f} s wall, "
            f"{cpu:6.2f} s CPU, {result.physics_steps:,} steps, {rate:,.0f} steps/s wall, "
            f"{result.physics_steps / cpu:,.0f} steps per CPU-s, score {result.score:.4f}  "
            f"[load {os.getloadavg()[0]:.2f}]",
            flush=True,
        )
        key = f"{fidelity}_{task}_{threads}t"
        out[key] = {
            "seconds": result.seconds,
            "cpu_seconds": cpu,
            "steps": result.physics_steps,
            "score": result.score,
            "load": os.getloadavg()[0],
        }
        return result

    capture = Capture()
    flat2 = timed("flat", "paper", args.threads, capture)
    with quiet_mujoco_warnings():
        raw_s, raw_n = raw_loop(model, capture.workload)
        one_s, one_n = pooled(model, capture.workload, 1)
        two_s, two_n = pooled(model, capture.workload, args.threads)
    raw_rate = raw["flat"] = raw_n / raw_s
    out["raw_steps_per_s"] = raw_rate
    out["rollout_1t_ratio"] = (one_n / one_s) / raw_rate
    out["rollout_speedup"] = one_s / two_s
    print(
        f"  same work as {len(capture.workload)} of those updates ({raw_n:,} steps): raw "
        f"single-thread mj_step loop {raw_rate:,.0f} steps/s; rollout pool 1 thread "
        f"{one_n / one_s:,.0f} steps/s (ratio {out['rollout_1t_ratio']:.3f}), {args.threads} "
        f"threads {two_n / two_s:,.0f} steps/s (speed-up {out['rollout_speedup']:.2f}x)"
    )
    rate2 = flat2.physics_steps / flat2.seconds
    cpu2 = out[f"paper_flat_{args.threads}t"]["cpu_seconds"]
    print(
        f"  end to end: {rate2 / args.threads / raw_rate:.3f} of raw per thread (wall); "
        f"{flat2.physics_steps / cpu2 / raw_rate:.3f} of raw per CPU-second"
    )
    if not args.quick:
        timed("frozen", "paper", args.threads)
        timed("wall", "paper", args.threads)
        flat1 = timed("flat", "paper", 1)
        rate1 = flat1.physics_steps / flat1.seconds
        out["eval_1t_ratio"] = rate1 / raw_rate
        out["eval_speedup"] = flat1.seconds / flat2.seconds
        print(
            f"  end to end, flat: 1 thread {out['eval_1t_ratio']:.3f} of raw; "
            f"{args.threads} threads {out['eval_speedup']:.2f}x faster than 1"
        )
    timed("flat", "fast", args.threads)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
