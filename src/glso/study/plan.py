"""A study's plan: the runs of a grid (tasks x methods x seeds) or of a TOML plan file, as jobs.

``build_jobs`` orders a grid seed-major, so that a partial study covers every method and task evenly;
a method token ``glso:MODEL`` runs GLSO with another VAE checkpoint (the ablations:
``glso:nopred.pt``), and ``parse_method_sets`` reads ``METHOD.KEY=VALUE`` options for one method.
``select_shard`` takes every N-th run, so that N machines can share a grid, each into its own database
(``glso runs merge`` joins them).

``load_plan`` reads one or more ``[[grid]]`` tables (tasks, methods, seeds, and optionally budget,
fidelity, model, set, max_stall, with top-level defaults) as one study, seed-major across the grids,
e.g. a main comparison and its ablations with no idle worker between them; a top-level
``order = "grid"`` keeps the grids in the order written instead (each seed-major), to put some runs
first. A run that two grids name is run once.

Errors name the option (``--seeds``) or the plan file and its grid.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glso.control.fidelity import get_fidelity
from glso.control.task import task_argument
from glso.errors import GlsoError
from glso.limits import check_seed, check_threads
from glso.search.options import DEFAULT_MAX_STALL, parse_value
from glso.search.registry import get_method


@dataclass
class Job:
    """One run of the grid."""

    index: int
    method: str
    task: str
    seed: int
    budget: int
    fidelity: str
    db: str
    model: str | None = None
    threads: int | None = None
    options: dict[str, Any] = field(default_factory=dict)
    max_stall: int = DEFAULT_MAX_STALL
    engine: str = "mujoco"  # the MPPI rollout engine (glso.sim.engines)

    @property
    def label(self) -> str:
        """``method[model](option=value,...)/task/sSEED``, as the reports name a series."""
        return f"{self.series}/{self.task}/s{self.seed}"

    @property
    def series(self) -> str:
        model = f"[{Path(self.model).name}]" if self.model else ""
        options = ",".join(f"{k}={v}" for k, v in sorted(self.options.items()))
        return f"{self.method}{model}" + (f"({options})" if options else "")


def split_list(text: str, what: str) -> list[str]:
    """``a, b,c`` -> [a, b, c]; an empty list or an empty item (``a,,b``) is an error naming the
    setting ``what``."""
    items = [x.strip() for x in text.split(",")]
    if not any(items):
        raise GlsoError(f"{what}: expected a comma-separated list", field=what)
    if not all(items):
        raise GlsoError(f"{what} {text!r}: an empty item", field=what)
    return items


def no_repeats(items: list[Any], what: str) -> None:
    """An error naming the setting ``what`` and the first item that ``items`` has twice (the command line's
    grid; a plan file runs a run it names twice once)."""
    seen: set[Any] = set()
    for item in items:
        if item in seen:
            raise GlsoError(f"{what}: {item!r} twice", field=what)
        seen.add(item)


#: Most seeds one ``--seeds`` may name (a count or range is refused before it is made into a list).
MAX_SEEDS = 10_000


def parse_seeds(text: str) -> list[int]:
    """``3`` -> seeds 0, 1, 2; ``0,4,7`` -> those seeds; ``2-4`` -> 2, 3, 4."""
    text = text.strip()
    try:
        if "," in text:
            seeds = [int(x) for x in split_list(text, "seeds")]
        elif "-" in text[1:]:
            lo, _, hi = text.partition("-")
            first, last = int(lo), int(hi)
            if last - first + 1 > MAX_SEEDS:
                raise GlsoError(f"seeds {text!r}: more than {MAX_SEEDS} seeds", field="seeds")
            seeds = list(range(first, last + 1))
        else:
            count = int(text)
            if count > MAX_SEEDS:
                raise GlsoError(f"seeds {text!r}: more than {MAX_SEEDS} seeds", field="seeds")
            seeds = list(range(count))
    except ValueError:
        raise GlsoError(
            f"seeds {text!r}: expected a count (3), a list (0,1,2) or a range (0-2)", field="seeds"
        ) from None
    if not seeds:
        raise GlsoError(f"seeds {text!r}: expected at least one seed", field="seeds")
    for s in seeds:
        check_seed(s, f"seeds {text!r}: seed", field="seeds")
    return seeds


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` -> (K, N) with 0 <= K < N: the share of a grid that one of N machines runs."""
    k, sep, n = text.strip().partition("/")
    try:
        shard, count = int(k), int(n)
    except ValueError:
        shard, count = -1, 0
    if not sep or count < 1 or not 0 <= shard < count:
        raise GlsoError(f"shard {text!r}: expected K/N with 0 <= K < N (e.g. 0/4 ... 3/4)", field="shard")
    return shard, count


def select_shard(jobs: list[Job], shard: int, count: int) -> list[Job]:
    """Every ``count``-th job from ``shard`` on, keeping the grid's indices (round robin over the
    seed-major order, so each shard gets a mix of methods and tasks)."""
    return [job for job in jobs if job.index % count == shard]


def split_set_key(key: str, methods: list[str] | set[str]) -> tuple[str, str]:
    """``METHOD.KEY`` -> (METHOD, KEY): the longest of ``methods`` that ``key`` starts with (a
    ``glso:MODEL`` token may hold dots, ``glso:models/x.pt.novel_tries``), else split at the first dot."""
    for method in sorted(methods, key=len, reverse=True):
        if key.startswith(method + ".") and len(key) > len(method) + 1:
            return method, key[len(method) + 1 :]
    method, _, name = key.partition(".")
    return method, name


def parse_method_sets(values: list[str] | None, methods: list[str]) -> dict[str, dict[str, Any]]:
    """``set`` items ``METHOD.KEY=VALUE`` -> {method: {key: value}} (values parsed as JSON when they are)."""
    out: dict[str, dict[str, Any]] = {}
    for item in values or []:
        key, sep, text = item.partition("=")
        method, name = split_set_key(key.strip(), methods)
        if not sep or not method or not name:
            raise GlsoError(
                f"set {item!r}: expected METHOD.KEY=VALUE (e.g. ghs.num_iterations=200)", field="set"
            )
        if method not in methods:
            raise GlsoError(f"set {item!r}: method {method!r} is not in methods", field=("set", "methods"))
        out.setdefault(method, {})[name] = parse_value(text)
    return out


def build_jobs(
    tasks: list[str],
    methods: list[str],
    seeds: list[int],
    budget: int,
    fidelity: str,
    db: Path,
    model: str | None = None,
    threads: int | None = None,
    sets: dict[str, dict[str, Any]] | None = None,
    max_stall: int = DEFAULT_MAX_STALL,
) -> list[Job]:
    """The grid, ordered seed-major so that a partial study covers every method and task evenly:
    ``db`` the results database, ``model`` the VAE for ``glso`` (a token ``glso:MODEL`` names its
    own), ``threads`` the MPPI threads per run, ``sets`` each method's options ({method: {key:
    value}}, ``parse_method_sets``), ``max_stall`` the runner's limit of uncounted records in a row."""
    sets = sets or {}
    for seed in seeds:
        check_seed(seed, "seeds: seed", field="seeds")
    if threads is not None:
        check_threads(threads)
    for token in methods:  # unknown methods, misplaced models and options fail before anything runs
        name, colon, token_model = token.partition(":")
        spec = get_method(name)
        if colon and not spec.uses_model:
            raise GlsoError(f"methods {token!r}: {spec.name} uses no model", field="methods")
        if colon and not token_model.strip():
            raise GlsoError(f"methods {token!r}: expected {name}:MODEL (a VAE checkpoint)", field="methods")
        spec.parse({**sets.get(name, {}), **sets.get(token, {})})  # names, types and ranges
    jobs: list[Job] = []
    for seed in seeds:
        for task in tasks:
            for token in methods:
                name, _, token_model = token.partition(":")
                spec = get_method(name)
                run_model = (token_model or model) if spec.uses_model else None
                jobs.append(
                    Job(
                        index=len(jobs),
                        method=spec.name,
                        task=task,
                        seed=seed,
                        budget=budget,
                        fidelity=fidelity,
                        db=str(db),
                        model=run_model,
                        threads=threads,
                        options=dict(sets.get(token, sets.get(name, {}))),
                        max_stall=max_stall,
                    )
                )
    return jobs


#: Keys of a plan's ``[[grid]]`` tables (and, as defaults for every grid, of its top level).
PLAN_KEYS = ("tasks", "methods", "seeds", "budget", "fidelity", "model", "set", "max_stall")


def _flat_sets(value: Any, where: str, prefix: str = "") -> dict[str, Any]:
    """A plan's ``set`` table as {"METHOD.KEY": value}; TOML's dotted keys (``ghs.lr = 1e-3``) nest."""
    if not isinstance(value, dict):
        raise GlsoError(f"{where}: set must be a table of METHOD.KEY = VALUE")
    out: dict[str, Any] = {}
    for key, item in value.items():
        name = f"{prefix}{key}"
        if isinstance(item, dict):
            out.update(_flat_sets(item, where, name + "."))
        elif "." not in name:
            raise GlsoError(f"{where}: set {name}: expected METHOD.KEY = VALUE (e.g. ghs.num_iterations)")
        elif isinstance(item, bool | int | float | str):
            out[name] = item
        else:
            raise GlsoError(f"{where}: set {name}: expected a number, string or boolean, got {item!r}")
    return out


#: Orders of a plan's runs: by seed, then grid, task and method; or grid by grid as written.
PLAN_ORDERS = ("seed", "grid")


def load_plan(path: Path, db: Path, threads: int | None) -> list[Job]:
    """The jobs of a study plan (module docstring), ordered by seed, then grid, task and method (or,
    with ``order = "grid"``, grid by grid, each seed-major); a run that two grids (or one grid twice)
    name is run once, where it is named first."""
    try:
        plan = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise GlsoError(f"{path}: no such plan file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise GlsoError(f"{path}: not a TOML plan ({exc})") from None
    grids = plan.pop("grid", None)
    order = plan.pop("order", "seed")
    if order not in PLAN_ORDERS:
        raise GlsoError(f"{path}: order {order!r}: expected one of {', '.join(map(repr, PLAN_ORDERS))}")
    if not isinstance(grids, list) or not grids or not all(isinstance(g, dict) for g in grids):
        raise GlsoError(f"{path}: expected one or more [[grid]] tables")
    unknown = sorted(set(plan) - set(PLAN_KEYS))
    if unknown:
        raise GlsoError(f"{path}: unknown key {unknown[0]!r} (keys: grid, order, {', '.join(PLAN_KEYS)})")
    default_sets = _flat_sets(plan.pop("set", {}), f"{path}: set")

    def text(value: Any, where: str) -> str:
        if isinstance(value, list) and value and all(isinstance(v, str | int) for v in value):
            return ",".join(str(v) for v in value)
        if isinstance(value, str | int) and not isinstance(value, bool):
            return str(value)
        raise GlsoError(f"{where}: expected a non-empty list or a comma-separated string")

    keyed: dict[tuple, tuple[tuple[int, int, int], Job]] = {}
    used: set[str] = set()
    for i, raw in enumerate(grids):
        where = f"{path}: grid {i + 1}"
        unknown = sorted(set(raw) - set(PLAN_KEYS))
        if unknown:
            raise GlsoError(f"{where}: unknown key {unknown[0]!r} (keys: {', '.join(PLAN_KEYS)})")
        g = {**plan, **raw}
        for key in ("tasks", "methods"):
            if key not in g:
                raise GlsoError(f"{where}: {key} is required")
        budget, max_stall = g.get("budget", 500), g.get("max_stall", DEFAULT_MAX_STALL)
        for key, value in (("budget", budget), ("max_stall", max_stall)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise GlsoError(f"{where}: {key} must be a positive integer, got {value!r}")
        model = g.get("model")
        if model is not None and not isinstance(model, str):
            raise GlsoError(f"{where}: model must be a file name")
        try:
            fidelity = get_fidelity(str(g.get("fidelity", "paper"))).name
            task_list = [task_argument(t) for t in split_list(text(g["tasks"], "tasks"), "tasks")]
            method_list = split_list(text(g["methods"], "methods"), "methods")
            tokens = [m.partition(":")[0] for m in method_list] + method_list
            used.update(tokens)  # the methods the plan's top-level set may name
            sets = {k: v for k, v in default_sets.items() if split_set_key(k, tokens)[0] in tokens}
            sets.update(_flat_sets(raw.get("set", {}), "set"))
            method_sets = parse_method_sets([f"{k}={json.dumps(v)}" for k, v in sets.items()], tokens)
            raw_seeds = g.get("seeds", 3)
            if isinstance(raw_seeds, list):  # the seeds themselves (a count is an integer)
                if not raw_seeds or not all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in raw_seeds
                ):
                    raise GlsoError("seeds: expected a count, a list of non-negative seeds or a range")
                seeds = [int(v) for v in raw_seeds]
            else:
                seeds = parse_seeds(text(raw_seeds, "seeds"))
            jobs = build_jobs(
                task_list, method_list, seeds, budget, fidelity, db, model, threads, method_sets, max_stall
            )
        except GlsoError as exc:  # name the file and the grid
            raise GlsoError(f"{where}: {exc}") from None
        for job in jobs:
            identity = (job.method, job.task, job.seed, job.budget, job.fidelity, job.model)
            identity += (json.dumps(job.options, sort_keys=True),)
            rank = (job.seed, i, job.index) if order == "seed" else (i, job.index, 0)
            keyed.setdefault(identity, (rank, job))
    for key in default_sets:
        method = split_set_key(key, used)[0]
        if method not in used:
            raise GlsoError(f"{path}: set {key}: no grid runs {method!r}")
    ordered = [job for _, job in sorted(keyed.values(), key=lambda kv: kv[0])]
    for index, job in enumerate(ordered):
        job.index = index
    return ordered


__all__ = [
    "PLAN_KEYS",
    "PLAN_ORDERS",
    "Job",
    "build_jobs",
    "load_plan",
    "no_repeats",
    "parse_method_sets",
    "parse_seeds",
    "parse_shard",
    "select_shard",
    "split_list",
]
