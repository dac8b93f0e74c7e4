"""Simulator versions: which physics a reward was computed with, recorded with every run.

A change to the simulation that changes rewards (not a bug fix in bookkeeping) gets a new version, so
that runs and scores of different physics are never compared unknowingly. Versions:

* **1** (glso 0.1.x): every hinge motor a MuJoCo position servo with kp 1.2 and kv 0.25
  (``MotorModel.v1()``), half the literal reading of Bullet's motor coefficients, from a fit to
  pybullet on inputs that MPPI had tuned to the literal gains.
* **2** (glso 0.2.0, the default): the literal reading, kp = joint_kp / dt = 2.4 and kv = joint_kd =
  0.5 (``MotorModel.literal()``), which tracks pybullet's joints closest on inputs tuned to neither
  simulator and on inputs tuned to either (``benchmarks/RESULTS.md``, ``docs/simulation.md``).

The version in force is ``SIM_VERSION`` unless the environment variable ``GLSO_SIM_VERSION`` names
another, or code runs inside ``use_sim_version(v)`` (the search runner does that for a stored run, so
a run resumes with the physics it started with). Runs record it in ``glso_version``: ``0.2.0`` for
version 2, ``0.2.0+sim1`` for version 1 under this release; a run written by glso 0.1.x is version 1.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from contextvars import ContextVar

from glso import __version__
from glso.design.mjcf import DEFAULT_TIMESTEP, MotorModel
from glso.errors import SimulationError

#: Simulator versions and what distinguishes them.
SIM_VERSIONS: dict[int, str] = {
    1: "motor gains kp 1.2, kv 0.25 (glso 0.1.x)",
    2: "motor gains kp 2.4, kv 0.5: the literal reading of Bullet's motor (glso 0.2.0)",
}
#: The version new runs use.
SIM_VERSION = 2
#: The environment variable that selects another version for a whole process.
ENV_VAR = "GLSO_SIM_VERSION"

_override: ContextVar[int | None] = ContextVar("glso_sim_version", default=None)


def check_sim_version(version: object, where: str = "simulator version") -> int:
    """``version`` as a known simulator version, or a one-line ``SimulationError``."""
    try:
        value = int(str(version).strip())
    except ValueError:
        value = -1
    if value not in SIM_VERSIONS:
        known = ", ".join(str(v) for v in SIM_VERSIONS)
        raise SimulationError(f"{where}: must be one of {known}, got {version!r}")
    return value


def sim_version() -> int:
    """The simulator version in force (``use_sim_version``, else ``GLSO_SIM_VERSION``, else the default)."""
    override = _override.get()
    if override is not None:
        return override
    env = os.environ.get(ENV_VAR)
    if env is not None and env.strip():
        return check_sim_version(env, ENV_VAR)
    return SIM_VERSION


@contextlib.contextmanager
def use_sim_version(version: int) -> Iterator[int]:
    """Run the block with simulator ``version`` in force."""
    token = _override.set(check_sim_version(version))
    try:
        yield version
    finally:
        _override.reset(token)


def motor_for(version: int | None = None, timestep: float = DEFAULT_TIMESTEP) -> MotorModel:
    """The motor model of a simulator version (the one in force by default)."""
    version = sim_version() if version is None else check_sim_version(version)
    return MotorModel.v1(timestep) if version == 1 else MotorModel.literal(timestep)


def version_label(version: int | None = None) -> str:
    """What a run records as ``glso_version``: the release, plus ``+simN`` off the default version."""
    version = sim_version() if version is None else check_sim_version(version)
    return __version__ if version == SIM_VERSION else f"{__version__}+sim{version}"


def sim_version_of(glso_version: str) -> int:
    """The simulator version a run recorded as ``glso_version`` used (0.1.x: version 1)."""
    text = str(glso_version).strip()
    tagged = re.search(r"\+sim(\d+)$", text)
    if tagged:
        return check_sim_version(tagged.group(1), f"glso_version {text!r}")
    release = re.match(r"(\d+)\.(\d+)", text)
    if release and (int(release.group(1)), int(release.group(2))) < (0, 2):
        return 1
    return SIM_VERSION


__all__ = [
    "ENV_VAR",
    "SIM_VERSION",
    "SIM_VERSIONS",
    "check_sim_version",
    "motor_for",
    "sim_version",
    "sim_version_of",
    "use_sim_version",
    "version_label",
]
