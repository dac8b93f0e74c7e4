"""Runs' best designs scored again with other MPPI seeds: the winner's curse, measured.

A search reports the maximum over its evaluations, and each evaluation is one seeded MPPI episode,
so a run's best reward is biased upwards by that episode's luck, and more so for a design whose score
varies much from seed to seed. ``glso report --rescore N`` evaluates every finished run's best design
again with MPPI seeds 0 .. N-1 (the search's own seeds are hashes of the run seed and step, so these
are other episodes) under the run's task and invalid policy, at the run's fidelity or at
``--rescore-fidelity`` (e.g. ``paper`` for runs made at ``fast``), and reports the mean of those
episodes beside the recorded best. Comparing methods on the re-scored value compares their designs
rather than their luck. ``--rescore-top K`` scores each run's K best distinct designs (by recorded
reward; rank 1 = the run's best), per method if asked (``glso=3,mcts=3,default=1``, ``parse_top``);
``--rescore-runs`` restricts the re-scoring to some runs (``parse_run_ids``), to split the work. A
run with a posterior-mean incumbent (``glso.report.incumbents``, e.g. ``glso-turbo``'s) has that design
scored too when it is not among its K (``Rescored.selected``: why a design was scored; its ``rank``
stays its rank among the run's distinct designs by recorded reward).

Episodes are cached in ``rescore.jsonl`` in the report directory, one line per episode, keyed by
design, task, episode fidelity, invalid policy, seed, thread count and MuJoCo version (``KEY_FIELDS``;
the lines written before ``--rescore-fidelity`` existed were at their run's fidelity, which is the
same key), each line appended in one write as soon as its episode is known, so a report drawn again,
after more runs finished or after it was killed, evaluates only what is new (a killed report loses
at most the episodes under way), and cache files of reports drawn elsewhere can be concatenated.
The rollout engine (``--engine``, ``glso.sim.engines``) is part of the key through the version
field: ``4.1.0+sim2+warp`` for a Warp episode, while the default ``mujoco`` engine keeps the plain
field, so every existing cache line stays valid. One MPPI thread per episode by default, as the
study's runs use; ``workers`` > 1 runs that many episodes at once in worker processes (``spawn``),
their results the same as in one process.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import re
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from glso.control.evaluate import evaluate_seeds
from glso.design.design_file import loads_design
from glso.errors import GlsoError
from glso.records.record import Record
from glso.records.store import RunInfo
from glso.search import method_names
from glso.search.runner import Evaluator, default_evaluator
from glso.sim.version import sim_version_of, use_sim_version

#: The cache file of a report directory.
CACHE_NAME = "rescore.jsonl"
#: ``--rescore-top``'s key for the methods it does not name.
DEFAULT_TOP_KEY = "default"


@dataclass
class Rescored:
    """One of a run's best designs (``rank`` 1: the best), recorded and scored again."""

    run: RunInfo
    design_hash: str
    recorded: float
    rewards: list[float | None]  # one per seed; None where the episode was invalid
    rank: int = 1
    fidelity: str = ""  # the episodes' fidelity ("" : the run's)
    seeds: tuple[int, ...] = ()
    reasons: tuple[str | None, ...] = ()  # why each invalid episode was (None: valid or not known)
    eval_index: int | None = None
    step: int | None = None
    #: why the design was scored: ``top`` (among the run's K best), ``incumbent`` (the run's
    #: posterior-mean incumbent, ``glso.report.incumbents``, outside them) or ``top+incumbent``
    selected: str = "top"

    @property
    def in_top(self) -> bool:
        """Whether the design is one of its run's ``--rescore-top`` K best."""
        return "top" in self.selected.split("+")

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
#: ``fidelity`` is the episode's fidelity.
KEY_FIELDS = ("task", "fidelity", "policy", "design_hash", "seed", "threads", "mujoco")


def mujoco_version(sim: int = 1, engine: str = "mujoco") -> str:
    """The cache's version field for simulator version ``sim`` and rollout engine ``engine``."""
    version = str(mujoco.__version__) if sim == 1 else f"{mujoco.__version__}+sim{sim}"
    name = str(engine).partition(":")[0]
    return version if name == "mujoco" else f"{version}+{name}"


def run_sim_version(run: RunInfo) -> int:
    """The simulator version a stored run used (``glso.sim.version``)."""
    return sim_version_of(getattr(run, "glso_version", ""))


_mujoco_version = mujoco_version  # (the name earlier callers used)


def load_cache(path: Path) -> dict[tuple, float | None]:
    """The episodes of a cache file, key -> reward (None: invalid); torn or blank lines (a killed
    report, two caches concatenated) are ignored."""
    return {key: reward for key, (reward, _) in load_episodes(path).items()}


def load_episodes(path: Path) -> dict[tuple, tuple[float | None, str | None]]:
    """The episodes of a cache file, key -> (reward or None, reason or None); lines written before
    reasons were kept have none."""
    cache: dict[tuple, tuple[float | None, str | None]] = {}
    if not path.exists():
        return cache
    for line in path.read_text().splitlines():
        try:
            e = json.loads(line)
            reward = e["reward"]
            if reward is not None:
                reward = float(reward)
            cache[tuple(e[k] for k in KEY_FIELDS)] = (reward, e.get("reason"))
        except (ValueError, KeyError, TypeError, AttributeError):
            continue
    return cache


def _append(path: Path, line: str) -> None:
    """Append one line in one write (so reports sharing a cache do not interleave lines), after a
    newline if a killed writer left the last line unfinished."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = line.encode() + b"\n"
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        size = os.fstat(fd).st_size
        if size > 0:
            with path.open("rb") as tail:
                tail.seek(size - 1)
                if tail.read(1) != b"\n":
                    data = b"\n" + data
        os.write(fd, data)
    finally:
        os.close(fd)


# -- which designs --------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopSpec:
    """How many best designs of each run to score again: ``per_method`` overrides ``default``."""

    default: int = 1
    per_method: tuple[tuple[str, int], ...] = ()

    def of(self, method: str) -> int:
        return dict(self.per_method).get(method, self.default)

    def __str__(self) -> str:
        if not self.per_method:
            return str(self.default)
        return ",".join([f"{m}={k}" for m, k in self.per_method] + [f"{DEFAULT_TOP_KEY}={self.default}"])


def parse_top(text: str | int | None, methods: Iterable[str] | None = None) -> TopSpec:
    """``rescore_top``: ``K`` for every run, or ``METHOD=K,...`` with ``default=K`` for the other
    methods (1 when not given), e.g. ``glso=3,mcts=3,default=1``; K a positive integer. ``methods``
    (default: the registered ones) are the names a key may take."""
    if text is None:
        return TopSpec()
    if isinstance(text, int):
        if text < 1:
            raise GlsoError(f"rescore_top {text}: expected a positive number of designs", field="rescore_top")
        return TopSpec(text)
    raw = str(text).strip()
    if re.fullmatch(r"\d+", raw):
        return parse_top(int(raw))
    if methods is None:
        methods = method_names()
    known = set(methods)
    default, per, seen = 1, {}, set()
    for part in raw.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep or not key or not re.fullmatch(r"\s*\d+\s*", value) or int(value) < 1:
            raise GlsoError(
                f"rescore_top {raw!r}: expected K or METHOD=K,...,default=K with K a positive "
                f"integer (e.g. glso=3,mcts=3,default=1), got {part.strip()!r}",
                field="rescore_top",
            )
        if key != DEFAULT_TOP_KEY and key not in known:
            raise GlsoError(
                f"rescore_top {raw!r}: unknown method {key!r} (methods: {', '.join(sorted(known))}; "
                f"{DEFAULT_TOP_KEY} for the others)",
                field="rescore_top",
            )
        if key in seen:
            raise GlsoError(f"rescore_top {raw!r}: {key} is named twice", field="rescore_top")
        seen.add(key)
        if key == DEFAULT_TOP_KEY:
            default = int(value)
        else:
            per[key] = int(value)
    return TopSpec(default, tuple(sorted(per.items())))


def parse_run_ids(text: str | None) -> frozenset[int] | None:
    """``rescore_runs``: run ids, comma-separated, with ranges (``3,5,7-12``); None: every run."""
    if text is None:
        return None
    ids: set[int] = set()
    for part in str(text).split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None or (m.group(2) is not None and int(m.group(2)) < int(m.group(1))):
            raise GlsoError(
                f"rescore_runs {text!r}: expected run ids, comma-separated, with ranges A-B "
                f"(e.g. 3,5,7-12), got {part.strip()!r}",
                field="rescore_runs",
            )
        first = int(m.group(1))
        ids.update(range(first, int(m.group(2) or first) + 1))
    return frozenset(ids)


def top_records(records: list[Record], k: int) -> list[Record]:
    """A run's ``k`` best distinct valid designs: its counted valid records by reward (earliest on
    ties), each design (canonical hash) once, best first; the first is ``best_record``'s pick when
    the run has a valid design."""
    pool = [r for r in records if r.counted and r.valid and r.reward is not None]
    pool.sort(key=lambda r: (-float(r.reward), r.step))
    out, seen = [], set()
    for r in pool:
        if r.design_hash in seen:
            continue
        seen.add(r.design_hash)
        out.append(r)
        if len(out) >= k:
            break
    return out


# -- episodes -------------------------------------------------------------------------------------


def episode_key(
    run: RunInfo, design_hash: str, seed: int, fidelity: str, threads: int, version: str
) -> tuple:
    return (run.task, fidelity, run.invalid_policy, design_hash, int(seed), int(threads), version)


def _episode(
    design_json: str, label: str, task: str, fidelity: str, seed: int, threads: int, policy: str,
    sim: int = 1, engine: str = "mujoco",
):  # fmt: skip
    """One episode of a stored design with simulator version ``sim``: (reward or None when invalid,
    reason or None); runs in a worker process with ``workers`` > 1."""
    graph = loads_design(design_json, label).graph
    with use_sim_version(sim):
        return _outcome(default_evaluator(graph, task, fidelity, seed, threads, policy, engine))


def _episodes(
    design_json: str, label: str, task: str, fidelity: str, seeds: list[int], threads: int, policy: str,
    sim: int, engine: str,
) -> list[tuple[float | None, str | None]]:  # fmt: skip
    """A stored design's episodes for several seeds at once: on an accelerator engine, every seed's
    samples as one batch of worlds (``glso.control.evaluate.evaluate_seeds``)."""

    graph = loads_design(design_json, label).graph
    with use_sim_version(sim):
        results = evaluate_seeds(graph, task, fidelity, seeds, threads, policy, engine=engine)
    return [_outcome(result) for result in results]


def _outcome(result: Any) -> tuple[float | None, str | None]:
    if result.valid and result.reward is not None and math.isfinite(float(result.reward)):
        return float(result.reward), None
    return None, getattr(result, "reason", None) or "invalid"


def rescore_designs(
    items: list[tuple[RunInfo, int, Record | None]],
    seeds: list[int],
    cache_path: Path,
    *,
    fidelity: str | None = None,
    threads: int = 1,
    workers: int = 1,
    evaluator: Evaluator | None = None,
    progress: Callable[[str], None] | None = None,
    warnings: list[str] | None = None,
    engine: str = "mujoco",
) -> list[Rescored]:
    """Score each (run, rank, record) of ``items`` again with every seed of ``seeds``, ``threads``
    MPPI threads per episode, at ``fidelity`` (None: each run's own), ``workers`` episodes at a time
    (module docstring; ``evaluator``, for tests, runs in this process). Records without a valid
    reward are left out, and so is a design that does not load or whose evaluation fails, with a
    line in ``warnings``. A design shared by several items is evaluated once per seed."""
    if workers < 1:
        raise GlsoError(f"workers {workers}: expected at least 1", field="workers")

    cache = load_episodes(cache_path)
    todo: dict[tuple, tuple[Any, Any, int, str]] = {}  # key -> (run, record, seed, fidelity)
    keep: list[tuple[Any, int, Any, str]] = []
    for run, rank, record in items:
        if record is None or not record.valid or record.reward is None:
            continue
        fid = fidelity or run.fidelity
        keep.append((run, rank, record, fid))
        version = mujoco_version(run_sim_version(run), engine)  # a run is scored again with its own physics
        for seed in seeds:
            key = episode_key(run, record.design_hash, seed, fid, threads, version)
            if key not in cache and key not in todo:
                todo[key] = (run, record, int(seed), fid)
    failed: dict[str, str] = {}  # design hash -> why

    def done(key: tuple, outcome: tuple[float | None, str | None]) -> None:
        run, record, seed, fid = todo[key]
        cache[key] = outcome
        entry = dict(zip(KEY_FIELDS, key, strict=True))
        entry["reward"], entry["reason"] = outcome
        _append(cache_path, json.dumps(entry))
        if progress is not None:
            progress(f"{run.label}: design {record.design_hash} ({fid}), MPPI seed {seed}: {outcome[0]}")

    def fail(key: tuple, exc: BaseException) -> None:
        failed.setdefault(todo[key][1].design_hash, f"{type(exc).__name__}: {exc}")

    if evaluator is None and workers == 1 and str(engine).partition(":")[0] != "mujoco":
        # an accelerator engine: a design's seeds as one batch (same task, fidelity, policy, physics)
        batches: dict[tuple, list[tuple]] = {}
        for key, (run, record, _seed, fid) in todo.items():
            what = (record.design_hash, run.task, fid, run.invalid_policy, run_sim_version(run))
            batches.setdefault(what, []).append(key)
        for (_, task, fid, policy, sim), keys in batches.items():
            run, record = todo[keys[0]][0], todo[keys[0]][1]
            try:
                outcomes = _episodes(
                    record.design_json, f"<run {run.id} step {record.step}>", task, fid,
                    [todo[k][2] for k in keys], threads, policy, sim, engine,
                )  # fmt: skip
            except Exception as exc:  # one bad design must not cost the whole report
                for key in keys:
                    fail(key, exc)
                continue
            for key, outcome in zip(keys, outcomes, strict=True):
                done(key, outcome)
    elif evaluator is not None or workers == 1:
        graphs: dict[str, Any] = {}
        for key, (run, record, seed, fid) in todo.items():
            if record.design_hash in failed:
                continue
            try:
                sim = run_sim_version(run)
                if evaluator is None:
                    outcome = _episode(
                        record.design_json, f"<run {run.id} step {record.step}>", run.task, fid, seed,
                        threads, run.invalid_policy, sim, engine,
                    )  # fmt: skip
                else:
                    if record.design_hash not in graphs:
                        label = f"<run {run.id} step {record.step}>"
                        graphs[record.design_hash] = loads_design(record.design_json, label).graph
                    graph = graphs[record.design_hash]
                    with use_sim_version(sim):
                        result = evaluator(graph, run.task, fid, seed, threads, run.invalid_policy)
                    outcome = _outcome(result)
            except Exception as exc:  # one bad design must not cost the whole report
                fail(key, exc)
                continue
            done(key, outcome)
    elif todo:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = {
                pool.submit(
                    _episode, record.design_json, f"<run {run.id} step {record.step}>", run.task, fid, seed,
                    threads, run.invalid_policy, run_sim_version(run), engine,
                ): key
                for key, (run, record, seed, fid) in todo.items()
            }  # fmt: skip
            for future in as_completed(futures):
                key = futures[future]
                try:
                    outcome = future.result()
                except Exception as exc:
                    fail(key, exc)
                    continue
                done(key, outcome)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    out = []
    for run, rank, record, fid in keep:
        if record.design_hash in failed:
            if warnings is not None:
                what = "best design" if rank == 1 else f"design of rank {rank}"
                warnings.append(f"rescore: {run.label}: {what} left out ({failed[record.design_hash]})")
            continue
        version = mujoco_version(run_sim_version(run), engine)
        outcomes = [cache[episode_key(run, record.design_hash, s, fid, threads, version)] for s in seeds]
        out.append(
            Rescored(
                run,
                record.design_hash,
                float(record.reward),
                [o[0] for o in outcomes],
                rank=rank,
                fidelity=fid,
                seeds=tuple(int(s) for s in seeds),
                reasons=tuple(o[1] for o in outcomes),
                eval_index=record.eval_index,
                step=record.step,
            )
        )
    return out


def rescore_runs(
    runs: list[tuple[RunInfo, Record | None]],
    seeds: list[int],
    cache_path: Path,
    *,
    threads: int = 1,
    evaluator: Evaluator | None = None,
    progress: Callable[[str], None] | None = None,
    warnings: list[str] | None = None,
) -> list[Rescored]:
    """Score each (run, best record) of ``runs`` again at its run's fidelity (``rescore_designs``
    with rank 1 for every record)."""
    items = [(run, 1, best) for run, best in runs]
    return rescore_designs(
        items, seeds, cache_path, threads=threads, evaluator=evaluator, progress=progress, warnings=warnings
    )


def cached_rewards(
    cache: dict[tuple, Any], run: RunInfo, design_hash: str, seeds: list[int], fidelity: str, threads: int,
    version: str,
) -> list[float | None] | None:  # fmt: skip
    """The cached episodes of a design for every seed of ``seeds`` (``load_cache``'s dict, or
    ``load_episodes``'), None when one of them is not cached."""
    out = []
    for seed in seeds:
        key = episode_key(run, design_hash, seed, fidelity, threads, version)
        if key not in cache:
            return None
        value = cache[key]
        out.append(value[0] if isinstance(value, tuple) else value)
    return out


#: Columns of ``rescore-episodes.csv``: one row per episode of a re-scored design.
EPISODE_COLUMNS = (
    "run",
    "task",
    "series",
    "method",
    "seed",
    "run_fidelity",
    "design_hash",
    "rank",
    "recorded",
    "eval_index",
    "fidelity",
    "mppi_seed",
    "threads",
    "reward",
    "valid",
    "reason",
    "selected",
)


def episode_rows(items: list[Rescored], threads: int) -> list[list[Any]]:
    """The rows of ``rescore-episodes.csv`` (``EPISODE_COLUMNS``) for re-scored designs."""
    rows = []
    for r in items:
        for seed, reward, reason in zip(r.seeds, r.rewards, r.reasons or (None,) * len(r.seeds), strict=True):
            rows.append(
                [
                    r.run.id,
                    r.run.task,
                    r.run.series,
                    r.run.method,
                    r.run.seed,
                    r.run.fidelity,
                    r.design_hash,
                    r.rank,
                    f"{r.recorded:.6f}",
                    "" if r.eval_index is None else r.eval_index,
                    r.fidelity or r.run.fidelity,
                    seed,
                    threads,
                    "" if reward is None else f"{reward:.6f}",
                    int(reward is not None),
                    "" if reward is not None else (reason or ""),
                    r.selected,
                ]
            )
    return rows


__all__ = [
    "CACHE_NAME",
    "EPISODE_COLUMNS",
    "KEY_FIELDS",
    "Rescored",
    "TopSpec",
    "cached_rewards",
    "episode_key",
    "episode_rows",
    "load_cache",
    "load_episodes",
    "mujoco_version",
    "parse_run_ids",
    "parse_top",
    "rescore_designs",
    "rescore_runs",
    "top_records",
]
