"""The ``glso view`` command: a design's gait in 3D in the browser (``glso.view.show``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import app
from .evaluate import TASK_HELP, TerrainSeedOpt


@app.command("view")
def view_cmd(
    design: Annotated[Path, typer.Argument(help="Design file (JSON, see `glso derive`).")],
    task: Annotated[str, typer.Option("--task", "-t", help=TASK_HELP)] = "flat",
    inputs: Annotated[
        Path | None,
        typer.Option(
            "--inputs",
            "-i",
            help="Replay these inputs (.npy from `glso evaluate --save-inputs` or `glso report`) "
            "instead of computing a gait.",
        ),
    ] = None,
    port: Annotated[
        int, typer.Option("--port", "-p", help="Port on 127.0.0.1 (default 0: the first free one from 8080).")
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", "-s", help="MPPI seed of a computed gait.")] = 0,
    fidelity: Annotated[
        str,
        typer.Option(
            "--fidelity",
            "-f",
            help="MPPI fidelity of a computed gait; fast by default: a quarter of paper's cost, "
            "enough to look at a gait (score designs with `glso evaluate`).",
        ),
    ] = "fast",
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="MPPI threads, 1..CPUs (default: all CPUs).")
    ] = None,
    terrain_seed: TerrainSeedOpt = None,
    stop_after: Annotated[
        float | None,
        typer.Option("--stop-after", help="Stop serving after this many minutes (default: at Ctrl+C)."),
    ] = None,
) -> None:
    """Show a design on its terrain in 3D in the browser and play its gait (MuJoCo's web viewer)."""
    import sys

    from glso.view.show import ViewConfig, show

    config = ViewConfig(
        design=design,
        task=task,
        inputs=inputs,
        fidelity=fidelity,
        seed=seed,
        threads=threads,
        terrain_seed=terrain_seed,
        port=port,
        stop_after=stop_after,
    )

    def progress(done: int, total: int) -> None:
        if done == total or done % 10 == 0:
            print(f"\rMPPI gait: {done}/{total} control steps", end="", file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)

    def on_gait(gait) -> None:
        state = "unstable" if not gait.stable else f"reward {gait.reward:.4f}"
        print(f"{design.name} on {gait.task}: {gait.source}, {state}, {gait.duration:.1f} s of gait")

    def on_ready(url: str) -> None:
        print(f"serving on {url} (this machine only); open it in a browser, Ctrl+C to stop", flush=True)

    served = show(config, progress=progress, on_gait=on_gait, on_ready=on_ready)
    print(f"stopped after {served.seconds:.0f} s ({served.loops} loops of the gait)")
