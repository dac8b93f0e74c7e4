"""The ``--engine`` option of the commands that evaluate designs (``glso.sim.engines``)."""

from __future__ import annotations

from typing import Annotated

import typer

ENGINE_HELP = (
    "Physics engine of MPPI's sample rollouts: mujoco (C MuJoCo, the default), warp (MuJoCo Warp) or "
    "mjx (MJX) on a GPU; warp:cpu, mjx:cpu run them on the CPU, for checks only. Needs the gpu extra."
)
EngineOpt = Annotated[str, typer.Option("--engine", help=ENGINE_HELP)]
