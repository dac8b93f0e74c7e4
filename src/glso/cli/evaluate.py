"""Evaluation commands: evaluate (MPPI on a task), replay (saved inputs, open-loop), render (a still)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError, SimulationError

from .app import app
from .engine_option import EngineOpt

DesignArg = Annotated[Path, typer.Argument(help="Design file (JSON, see `glso derive`).")]
TASK_HELP = "flat, frozen, ridged, wall, gap, stepped, hill, a registered task or a task file (.toml)."
TaskOpt = Annotated[str, typer.Option("--task", "-t", help=TASK_HELP)]
TerrainSeedOpt = Annotated[
    int | None,
    typer.Option(
        "--terrain-seed",
        min=0,
        max=2**32 - 1,
        help="Seed of the task's random terrain (default: the task's, 0 for the built-in tasks).",
    ),
]
VIDEO_SUFFIXES = (".mp4", ".gif")
#: Why the commands that simulate default to ``paper`` fidelity (issue: the cost against fast's).
FIDELITY_REASON = (
    "Default paper: RoboGrammar's MPPI schedule, the one scores are compared at; fast costs a quarter "
    "and ranks designs nearly as well (docs/simulation.md), which is why the demo and the studies "
    "here use it."
)


def _load(design: Path) -> Any:
    """The design file's robot, checked up front so a design that cannot be simulated names its file."""
    from glso.control.evaluate import as_robot
    from glso.design.mjcf import check_simulable

    robot = as_robot(design)
    try:
        check_simulable(robot)
    except SimulationError as exc:
        raise SimulationError(f"{design}: {exc}") from None
    return robot


def _check_task(task: str, terrain_seed: int | None):
    from glso.control.task import get_task

    return get_task(task, terrain_seed)


def _check_video(path: Path | None) -> None:
    if path is not None and path.suffix.lower() not in VIDEO_SUFFIXES:
        raise GlsoError(f"--video: {path}: expected a .mp4 or .gif file name")


def _check_save_inputs(path: Path | None) -> None:
    # np.save appends ".npy" to any other name, so the file written would not be the one named.
    if path is None:
        return
    if path.is_dir():
        raise GlsoError(f"--save-inputs: {path}: is a directory, expected a .npy file name")
    if path.suffix != ".npy":
        raise GlsoError(f"--save-inputs: {path}: expected a .npy file name")


@app.command("evaluate")
def evaluate_cmd(
    design: DesignArg,
    task: TaskOpt,
    fidelity: Annotated[
        str, typer.Option("--fidelity", "-f", help=f"paper, fast or smoke. {FIDELITY_REASON}")
    ] = "paper",
    seed: Annotated[int, typer.Option("--seed", "-s", help="MPPI seed.")] = 0,
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="Rollout threads, 1..CPUs (default: all CPUs).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    video: Annotated[
        Path | None,
        typer.Option(
            "--video",
            help="Write a video of the episode (.mp4 or .gif): a frame per control step, in real time "
            "(15 frames/s on the built-in tasks), as every glso video.",
        ),
    ] = None,
    save_inputs: Annotated[
        Path | None,
        typer.Option("--save-inputs", help="Save the executed inputs (dof x steps) to this .npy file."),
    ] = None,
    invalid_policy: Annotated[
        str,
        typer.Option(
            "--invalid-policy",
            help="reject (reward null for invalid designs) or glso (3.8 self-collision, 4.0 blow-up).",
        ),
    ] = "reject",
    terrain_seed: TerrainSeedOpt = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            "--seeds", help="Several MPPI seeds (count 5, list 0,4,7 or range 1-4): the score's spread."
        ),
    ] = None,
    engine: EngineOpt = "mujoco",
) -> None:
    """Optimise a design's gait with MPPI on a task and report its score."""
    import numpy as np

    from glso.control.evaluate import evaluate
    from glso.control.fidelity import get_fidelity
    from glso.control.recording import film_inputs
    from glso.sim.engines import engine_device

    fid = get_fidelity(fidelity)
    engine_device(engine)  # an unknown, missing or device-less engine: refused before anything runs
    the_task = _check_task(task, terrain_seed)
    _check_video(video)
    _check_save_inputs(save_inputs)
    if seeds is not None:
        from glso.study import parse_seeds

        if video is not None or save_inputs is not None or seed != 0:
            raise GlsoError("--seeds runs several episodes; --seed, --video and --save-inputs are for one")
        seed_list = parse_seeds(seeds.strip())
        _evaluate_seeds(
            design, _load(design), the_task, fid, seed_list, threads, invalid_policy, as_json, engine
        )
        return
    robot = _load(design)
    if as_json:
        result = evaluate(robot, the_task, fid, seed, threads, invalid_policy, engine=engine)
    else:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(
            TextColumn(f"[bold]{design.name}[/] on {the_task.name} ({fid.name})"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} control steps"),
            TimeElapsedColumn(),
            transient=True,
            console=Console(stderr=True),
        ) as bar:
            job = bar.add_task("mppi", total=fid.params(the_task).episode_len)

            def progress(done: int, total: int) -> None:
                bar.update(job, completed=done, total=total)

            result = evaluate(
                robot, the_task, fid, seed, threads, invalid_policy, progress=progress, engine=engine
            )
    if save_inputs is not None and result.inputs is not None:
        save_inputs.parent.mkdir(parents=True, exist_ok=True)
        np.save(save_inputs, result.inputs)
    if video is not None and result.inputs is not None:
        film_inputs(robot, the_task, result.inputs, video)
    if as_json:
        out = result.to_dict()
        out["design"] = str(design)
        if save_inputs is not None and result.inputs is not None:
            out["inputs"] = str(save_inputs)
        if video is not None and result.inputs is not None:
            out["video"] = str(video)
        print(json.dumps(out))
        return
    if result.valid:
        verdict = f"reward {result.reward:.4f}"
    else:
        shown = "none" if result.reward is None else f"{result.reward:.4f}"
        verdict = f"invalid ({result.reason}), reward {shown}"
    print(
        f"{design.name} on {result.task} [{result.fidelity}, seed {result.seed}]: {verdict}; "
        f"{result.seconds:.1f} s, {result.physics_steps:,} physics steps, "
        f"{result.threads} thread(s)"
        + ("" if result.engine == "mujoco" else f", {result.engine} rollouts on {result.device}")
    )
    if save_inputs is not None and result.inputs is not None:
        print(f"inputs ({result.inputs.shape[0]} x {result.inputs.shape[1]}) saved to {save_inputs}")
    if video is not None and result.inputs is not None:
        print(f"video written to {video}")


def _evaluate_seeds(
    design: Path,
    robot: Any,
    task: Any,
    fid: Any,
    seeds: list[int],
    threads: int | None,
    invalid_policy: str,
    as_json: bool,
    engine: str = "mujoco",
) -> None:
    """``glso evaluate --seeds``: one MPPI episode per seed, then the spread of the scores."""
    from glso.control.spread import seed_results

    def shown(seed: int, result: Any) -> None:
        if not as_json:
            verdict = "invalid" if not result.valid else f"reward {result.reward:.4f}"
            print(f"{design.name} on {result.task} [{result.fidelity}, seed {seed}]: {verdict}; "
                  f"{result.seconds:.1f} s")  # fmt: skip

    results, spread = seed_results(
        robot, task, fid, seeds, threads, invalid_policy, on_result=shown, engine=engine
    )
    if as_json:
        out = {"design": str(design), "task": task.name, "fidelity": fid.name, "seeds": seeds, **spread}
        out["results"] = [r.to_dict() for r in results]
        print(json.dumps(out))
        return
    if not spread["n_valid"]:
        print(f"{design.name}: no valid episode in {len(seeds)} seed(s)")
        return
    print(
        f"{design.name} on {task.name} [{fid.name}]: reward {spread['mean']:.4f} +- {spread['std']:.4f} "
        f"(sd; min {spread['min']:.4f}, max {spread['max']:.4f}) over {spread['n_valid']} of "
        f"{len(seeds)} seed(s)"
    )


@app.command("replay")
def replay_cmd(
    design: DesignArg,
    task: TaskOpt,
    inputs: Annotated[
        Path, typer.Option("--inputs", "-i", help="Inputs saved by `glso evaluate --save-inputs`.")
    ],
    video: Annotated[
        Path | None, typer.Option("--video", help="Write a video of the replay (.mp4 or .gif).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    terrain_seed: TerrainSeedOpt = None,
) -> None:
    """Re-run a saved input sequence open-loop and report its reward."""
    import time

    from glso.control.evaluate import check_inputs, quiet_mujoco_warnings, replay_episode_of
    from glso.control.recording import film_inputs, load_inputs

    the_task = _check_task(task, terrain_seed)
    _check_video(video)
    arr = load_inputs(inputs)
    robot = _load(design)
    try:
        arr = check_inputs(arr, robot.n_dofs)
    except SimulationError as exc:
        raise SimulationError(f"{inputs}: {exc}") from None
    start = time.perf_counter()
    if video is not None:
        episode = film_inputs(robot, the_task, arr, video)
    else:
        with quiet_mujoco_warnings():
            episode, _ = replay_episode_of(robot, the_task, arr)
    reward, steps, stable = episode.score, episode.physics_steps, episode.stable
    seconds = time.perf_counter() - start
    if as_json:
        out = {
            "design": str(design),
            "task": the_task.name,
            "reward": reward if reward == reward else None,
            "stable": bool(stable),
            "control_steps": int(arr.shape[1]),
            "physics_steps": int(steps),
            "seconds": round(seconds, 4),
        }
        if video is not None:
            out["video"] = str(video)
        print(json.dumps(out))
        return
    print(
        f"{design.name} on {the_task.name}: replayed {arr.shape[1]} control steps, "
        f"reward {reward:.4f}{'' if stable else ' (unstable)'}"
    )
    if video is not None:
        print(f"video written to {video}")


@app.command("render")
def render_cmd(
    design: DesignArg,
    output: Annotated[Path, typer.Option("--output", "-o", help="Image file (.png).")],
    task: Annotated[
        str | None,
        typer.Option("--task", "-t", help="Show the design on this task's terrain (a name or a task file)."),
    ] = None,
    terrain_seed: TerrainSeedOpt = None,
) -> None:
    """Render a still image of a design at rest."""
    from glso.control.evaluate import prepare
    from glso.sim import render

    if output.suffix.lower() != ".png":
        raise GlsoError(f"-o: {output}: expected a .png file name")
    robot = _load(design)
    the_task = _check_task(task or "flat", terrain_seed)
    prepared = prepare(robot, the_task, build_self_colliding=True)
    if prepared.sim is None:
        raise SimulationError("the design cannot be built")
    output.parent.mkdir(parents=True, exist_ok=True)
    render.render_still(prepared.sim, None, output)
    print(f"wrote {output}")
