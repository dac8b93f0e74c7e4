"""Each run's best design scored again with other MPPI seeds: the winner's curse, measured.

A search reports the maximum over its evaluations, and each evaluation is one seeded MPPI episode,
so a run's best reward is biased upwards by that episode's luck, and more so for a design whose score
varies much from seed to seed. ``glso report --rescore N`` evaluates every run's best design again
with MPPI seeds 0 .. N-1 (the search's own seeds are hashes of the run seed and step, so these are
other episodes) under the run's task, fidelity and invalid policy, and reports the mean of those
episodes beside the recorded best. Comparing methods on the re-scored value compares their designs
rather than their luck.

Episodes are cached in ``rescore.jsonl`` in the report directory (one line per design, task,
fidelity, policy, seed, thread count and MuJoCo version, appended as soon as it is known), so a
report drawn again, or after more runs finished, evaluates only what is new, and a killed report
loses at most one episode. One MPPI thread by default, as the study's runs use.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The cache file of a report directory.
CACHE_NAME = "rescore.jsonl"


@dataclass
class Rescored:
    """A run's best design, recorded and scored again."""

    run: Any  # RunInfo
    design_hash: str
    recorded: float
    rewards: list[float | None]  # one per seed; None where the episode was invalid

    @property
    def valid(self) -> list[float]:
        return [r for r in self.rewards if r is not None]

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.valid)) if self.valid else None

    @property
    def std(self) -> float | None:
        return float(np.std(self.valid, ddof=1)) if len(self.valid) > 1 else None


#: What an episode depends on besides the design: the cache's key (the MuJoCo version included, so
#: episodes of another build are not reused, as they would not reproduce; from simulator version 2
#: on it carries the version too, ``3.x.y+sim2``, while version 1's entries keep their plain key).
KEY_FIELDS = ("task", "fidelity", "policy", "design_hash", "seed", "threads", "mujoco")


def _mujoco_version(sim: int = 1) -> str:
    import mujoco

    return str(mujoco.__version__) if sim == 1 else f"{mujoco.__version__}+sim{sim}"


def load_cache(path: Path) -> dict[tuple, float | None]:
    """The episodes of a cache file (a torn last line, from a killed report, is ignored)."""
    cache: dict[tuple, float | None] = {}
    if not path.exists():
        return cache
    for line in path.read_text().splitlines():
        try:
            e = json.loads(line)
            cache[tuple(e[k] for k in KEY_FIELDS)] = e["reward"]
        except (ValueError, KeyError, TypeError):
            continue
    return cache


def _append(path: Path, line: str) -> None:
    """Append one line, after a newline if a killed writer left the last line unfinished."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("ab") as fh:
        if fh.tell() > 0:
            with path.open("rb") as tail:
                tail.seek(-1, 2)
                if tail.read(1) != b"\n":
                    fh.write(b"\n")
        fh.write(line.encode() + b"\n")


def rescore_runs(
    runs: list[tuple[Any, Any]],
    seeds: list[int],
    cache_path: Path,
    *,
    threads: int = 1,
    evaluator: Callable[..., Any] | None = None,
    progress: Callable[[str], None] | None = None,
    warnings: list[str] | None = None,
) -> list[Rescored]:
    """Score each (run, best record) of ``runs`` again with every seed of ``seeds`` and ``threads``
    MPPI threads (module docstring). Runs without a valid best record are left out, and so is a run
    whose design does not load or whose evaluation fails, with a line in ``warnings``."""
    from glso.design.design_file import loads_design
    from glso.search.runner import default_evaluator

    evaluate = evaluator or default_evaluator
    from glso.sim.version import sim_version_of, use_sim_version

    cache = load_cache(cache_path)
    out = []
    for run, best in runs:
        if best is None or not best.valid or best.reward is None:
            continue
        rewards: list[float | None] = []
        graph = None
        # A run's design is scored again with the simulator version the run used.
        sim = sim_version_of(getattr(run, "glso_version", ""))
        version = _mujoco_version(sim)
        try:
            for seed in seeds:
                values = (run.task, run.fidelity, run.invalid_policy, best.design_hash, int(seed))
                key = (*values, int(threads), version)
                if key not in cache:
                    if graph is None:
                        graph = loads_design(best.design_json, f"<run {run.id} step {best.step}>").graph
                    with use_sim_version(sim):
                        result = evaluate(graph, run.task, run.fidelity, seed, threads, run.invalid_policy)
                    reward = None
                    if result.valid and result.reward is not None and math.isfinite(float(result.reward)):
                        reward = float(result.reward)
                    cache[key] = reward
                    entry = dict(zip(KEY_FIELDS, key, strict=True))
                    entry["reward"] = reward
                    _append(cache_path, json.dumps(entry))
                    if progress is not None:
                        progress(f"{run.label}: best design, MPPI seed {seed}: {reward}")
                rewards.append(cache[key])
        except Exception as exc:  # one bad design must not cost the whole report
            if warnings is not None:
                warnings.append(f"rescore: {run.label}: left out ({type(exc).__name__}: {exc})")
            continue
        out.append(Rescored(run, best.design_hash, float(best.reward), rewards))
    return out


__all__ = ["CACHE_NAME", "KEY_FIELDS", "Rescored", "load_cache", "rescore_runs"]
