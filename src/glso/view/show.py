"""``glso view`` as one library call: ``show(ViewConfig(...))`` loads and checks everything, computes
or replays the gait (``glso.view.gait``) and serves it (``glso.view.web``).

Defaults and checks live here, once: the gait is computed with MPPI at ``fast`` fidelity unless
``inputs`` names a ``.npy`` file saved by ``glso evaluate --save-inputs`` (or written by ``glso
report`` beside each best design), which is replayed exactly as ``glso replay`` does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from glso.control.evaluate import as_robot, check_inputs
from glso.control.fidelity import get_fidelity
from glso.control.recording import load_inputs
from glso.control.task import get_task
from glso.design.mjcf import check_simulable
from glso.errors import GlsoError, SimulationError
from glso.limits import check_seed, check_threads

from .gait import gait_of
from .web import require_studio, serve

#: MPPI fidelity of a computed gait: about a quarter of ``paper``'s cost, for looking, not scoring.
DEFAULT_FIDELITY = "fast"
#: The first bytes of every .npy file.


@dataclass(frozen=True)
class ViewConfig:
    """What ``glso view`` shows and where (``port`` 0: the first free port from 8080)."""

    design: Path
    task: str = "flat"
    inputs: Path | None = None
    fidelity: str = DEFAULT_FIDELITY
    seed: int = 0
    threads: int | None = None
    terrain_seed: int | None = None
    port: int = 0
    stop_after: float | None = None  # minutes; None: until Ctrl+C


def check_config(config: ViewConfig) -> ViewConfig:
    """Raise ``GlsoError`` for a bad option (before any work); returns ``config``."""

    if not 0 <= int(config.port) <= 65535:
        raise GlsoError(f"--port {config.port}: expected 0 (the first free port from 8080) to 65535")
    if config.stop_after is not None and not config.stop_after > 0:
        raise GlsoError(f"--stop-after {config.stop_after}: expected a positive number of minutes")
    check_seed(config.seed, "--seed")
    if config.threads is not None:
        check_threads(config.threads, "--threads")
    get_fidelity(config.fidelity)
    return config


def show(
    config: ViewConfig,
    *,
    progress: Callable[[int, int], None] | None = None,
    on_gait: Callable[[Any], None] | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> Any:
    """Serve ``config.design``'s gait in the browser until stopped; returns ``glso.view.web.Served``.

    ``progress(done, total)`` follows the MPPI episode, ``on_gait(gait)`` is called once the gait is
    ready and ``on_ready(url)`` once the viewer listens. Everything is checked, and MuJoCo's web
    viewer found, before the gait is computed.
    """

    check_config(config)
    require_studio()
    task = get_task(config.task, config.terrain_seed)
    inputs = load_inputs(config.inputs) if config.inputs is not None else None
    robot = as_robot(config.design)
    try:
        check_simulable(robot)
    except SimulationError as exc:
        raise SimulationError(f"{config.design}: {exc}") from None
    if inputs is not None:
        try:
            inputs = check_inputs(inputs, robot.n_dofs)
        except SimulationError as exc:
            raise SimulationError(f"{config.inputs}: {exc}") from None
    source = f"inputs {config.inputs.name}" if config.inputs is not None else None
    gait = gait_of(
        robot,
        task,
        inputs,
        fidelity=config.fidelity,
        seed=config.seed,
        threads=config.threads,
        progress=progress,
        source=source,
    )
    if on_gait is not None:
        on_gait(gait)
    reward = "unstable" if not gait.stable else f"reward {gait.reward:.4f}"
    label = f"{config.design.name} on {gait.task}: {gait.source}, {reward}"
    stop = None if config.stop_after is None else 60.0 * config.stop_after
    return serve(gait, port=config.port, label=label, stop_after=stop, on_ready=on_ready)


__all__ = ["DEFAULT_FIDELITY", "ViewConfig", "check_config", "show"]
