"""The README's pictures: a run's best design walking (GIF) and the run's reward curve (PNG).

    glso demo --init 20 --budget 40      # the README's run (the default demo: 25 evaluations)
    python benchmarks/readme_media.py [--db runs/glso.sqlite] [--run RUN] [-o docs/images]

RUN defaults to the database's latest run on ``flat`` (what ``glso demo`` leaves there). The gait is
the best record's stored MPPI inputs replayed, step by step, in the Gymnasium environment
``glso/Locomotion-v0`` and filmed by its ``rgb_array`` renderer (a camera that follows the robot, a
red line where it started and, top left, how far it has come), one
frame every ``--every`` control steps (default 2: 7.5 frames per second, played in real time), small
enough for a README (``--width``, ``--height``, default 320 x 240; under 2 MB). The script checks
that the replay scores what the run recorded.
The curve is the run's best reward so far against evaluations. Writes ``demo-walk.gif`` and
``demo-curve.png`` into the output folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def pick_run(store, wanted: str | None):
    if wanted is not None:
        return store.get_run(wanted)
    runs = [r for r in store.list_runs() if r.task == "flat" and r.n_counted > 0]
    if not runs:
        raise SystemExit(f"{store.path}: no run on flat with evaluations (run `glso demo` first)")
    return runs[-1]


def film(store, run, path: Path, width: int, height: int, every: int) -> tuple[float, float, int]:
    """The best record's gait as a GIF; (recorded reward, replayed score, frames)."""
    import gymnasium
    import imageio.v2 as imageio

    import glso  # registers glso/Locomotion-v0
    from glso.records.record import best_record
    from glso.sim.version import sim_version_of, use_sim_version

    assert glso.__version__
    records = store.records(run.id)
    best = best_record(records)
    if best is None:
        raise SystemExit(f"run {run.label}: no evaluated design")
    source = records[best.repeat_of] if best.repeat else best
    inputs = store.inputs(run.id, source.step)
    if inputs is None or inputs.size == 0:
        raise SystemExit(f"run {run.label}: the best design has no stored gait")
    with use_sim_version(sim_version_of(run.glso_version)):  # the physics the run was scored with
        env = gymnasium.make(
            "glso/Locomotion-v0",
            design=best.design(),
            task=run.task,
            episode_steps=inputs.shape[1],
            render_mode="rgb_array",
            width=width,
            height=height,
        )
        env.reset(seed=0)
        frames = [env.render()]
        info: dict = {}
        for j, column in enumerate(inputs.T):
            _, _, terminated, truncated, info = env.step(column)
            if (j + 1) % every == 0:
                frames.append(env.render())
            if terminated or truncated:
                break
        env.close()
    fps = env.metadata["render_fps"] / every
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, [np.asarray(f) for f in frames], duration=1000.0 / fps, loop=0)
    return float(best.reward), float(info.get("score", np.nan)), len(frames)


def curve(store, run, path: Path) -> Path:
    from glso.report.plots import best_so_far, plot_best_so_far

    rewards = [r.reward for r in store.records(run.id) if r.counted]
    return plot_best_so_far(
        {run.series: [best_so_far(rewards)]}, path, title=f"{run.task} ({run.fidelity} fidelity)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--db", type=Path, default=Path("runs") / "glso.sqlite")
    parser.add_argument("--run", default=None, help="run id or label (default: the latest on flat)")
    parser.add_argument("-o", "--output", type=Path, default=ROOT / "docs" / "images")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--every", type=int, default=2, help="a frame every N control steps")
    args = parser.parse_args(argv)
    from glso.errors import GlsoError
    from glso.records.store import Store

    try:
        with Store(args.db, readonly=True) as store:
            run = pick_run(store, args.run)
            gif = args.output / "demo-walk.gif"
            recorded, replayed, frames = film(store, run, gif, args.width, args.height, max(1, args.every))
            png = curve(store, run, args.output / "demo-curve.png")
    except GlsoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not abs(recorded - replayed) <= 1e-9:
        print(f"error: the replay scores {replayed}, the run recorded {recorded}", file=sys.stderr)
        return 1
    print(f"run {run.label}: best reward {recorded:.4f}, replayed to the same score")
    print(f"wrote {gif} ({frames} frames, {gif.stat().st_size / 1e6:.2f} MB) and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
