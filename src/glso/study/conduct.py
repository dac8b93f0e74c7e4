"""A whole study from its settings: the grid (or plan file), its shard, the runs, and around them the
periodic archive, the ``stop_after`` timer and graceful stops on SIGTERM (``glso study`` is the
command line over ``conduct_study``).

``StudyConfig`` declares every setting with its default once; ``study_jobs`` turns it into the runs
(the checks of every value come first, before a database is touched); ``conduct_study`` runs them:

* ``archive``: the study's runs are kept in that folder too, one compressed file per run
  (``glso runs archive``): once before the first run (a conflict stops the study there), every
  ``archive_every`` minutes while it runs, and when it ends. The archiver is handed in
  (``glso.study.archive.PeriodicArchive``), as the archive files are a results-layer format;
* SIGTERM to the process, or ``stop_after`` minutes, stops the study gracefully: each running run
  stops right after its next record, runs not started are not, the last archive pass is written, and
  ``StudyResult.unfinished`` lists the runs a rerun resumes.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from glso.control.fidelity import get_fidelity
from glso.control.task import task_argument
from glso.errors import GlsoError
from glso.exec import check_backend
from glso.limits import check_threads
from glso.records.store import Store
from glso.search.options import DEFAULT_MAX_STALL

from .execute import StudyStop, check_jobs, run_study
from .plan import Job, build_jobs, load_plan, no_repeats, parse_method_sets, select_shard
from .progress import job_progress

#: The database every results command reads by default (``glso optimize``, ``runs``, ``report``).
DEFAULT_DB = Path("runs") / "glso.sqlite"
#: ``glso study``'s default database before it became ``DEFAULT_DB``.
OLD_DEFAULT_DB = Path("runs") / "study.sqlite"
#: The settings of a grid, which a plan file defines instead.
GRID_SETTINGS = ("tasks", "methods", "seeds", "budget", "fidelity", "model", "sets", "max_stall")


class Archiver(Protocol):
    """Keeps a database's runs in a folder (``glso.study.archive.PeriodicArchive``)."""

    def archive(self) -> list[Any]: ...

    def start(self) -> Any: ...

    def stop(self) -> list[Any]: ...


@dataclass(frozen=True)
class StudyConfig:
    """A study: a grid (tasks x methods x seeds) or a ``plan`` file, run into ``db``.

    ``threads`` are the MPPI threads of each run (None: the CPUs divided by ``workers``);
    ``sets`` are ``METHOD.KEY=VALUE`` items (a method's option; values read as JSON where they
    are); ``shard`` ``(K, N)`` runs every N-th run of the grid from run K on; ``archive_every`` and
    ``stop_after`` are minutes."""

    tasks: tuple[str, ...] = ("flat", "frozen", "ridged", "wall")
    methods: tuple[str, ...] = ("glso", "random", "mcts", "ghs", "ga")
    seeds: tuple[int, ...] = (0, 1, 2)
    budget: int = 500
    fidelity: str = "paper"
    model: str | None = None
    sets: tuple[str, ...] = ()
    max_stall: int = DEFAULT_MAX_STALL
    plan: Path | None = None
    db: Path = DEFAULT_DB
    workers: int = 1
    threads: int | None = None
    shard: tuple[int, int] | None = None
    archive: Path | None = None
    archive_every: float = 10.0
    stop_after: float | None = None
    backend: str = "local"
    address: str | None = None
    engine: str = "mujoco"  # the MPPI rollout engine of every run (glso.sim.engines; part of run keys)

    def __post_init__(self) -> None:
        check_backend(self.backend, self.address)
        if self.budget < 1:
            raise GlsoError("budget must be at least 1", field="budget")
        if self.workers < 1:
            raise GlsoError("workers must be at least 1", field="workers")
        if self.threads is not None:
            check_threads(self.threads)
        if self.max_stall < 1:
            raise GlsoError("max_stall must be at least 1", field="max_stall")
        if not (math.isfinite(self.archive_every) and self.archive_every > 0):
            raise GlsoError("archive_every must be a positive number of minutes", field="archive_every")
        if self.stop_after is not None and not (math.isfinite(self.stop_after) and self.stop_after > 0):
            raise GlsoError("stop_after must be a positive number of minutes", field="stop_after")
        if self.archive is not None and self.archive.exists() and not self.archive.is_dir():
            raise GlsoError(f"archive {self.archive}: not a directory", field="archive")
        if self.plan is None:
            for items, what in ((self.tasks, "tasks"), (self.methods, "methods"), (self.seeds, "seeds")):
                no_repeats(list(items), what)

    @property
    def run_threads(self) -> int:
        """MPPI threads per run (on Ray: one CPU per evaluation, wherever it runs)."""
        if self.threads is not None:
            return self.threads
        return 1 if self.backend == "ray" else max(1, (os.cpu_count() or 1) // self.workers)


def check_plan_alone(plan: Path, given: list[str]) -> None:
    """A plan file defines the grid: grid settings ``given`` beside it are refused."""
    if given:
        raise GlsoError(f"plan {plan}: the plan file defines the grid; drop {', '.join(given)}", field="plan")


def study_jobs(config: StudyConfig) -> tuple[list[Job], int]:
    """(the runs of this shard of the study, the size of the whole grid), every value checked."""

    if config.plan is not None:
        jobs = load_plan(config.plan, config.db, config.run_threads)
    else:
        get_fidelity(config.fidelity)
        tasks = [task_argument(t) for t in config.tasks]
        methods = list(config.methods)
        sets = parse_method_sets(list(config.sets), [m.partition(":")[0] for m in methods] + methods)
        jobs = build_jobs(
            tasks, methods, list(config.seeds), config.budget, config.fidelity, config.db,
            config.model, config.run_threads, sets, config.max_stall,
        )  # fmt: skip
    if config.engine != "mujoco":  # every run of the study on this rollout engine (part of each run's key)
        jobs = [dataclasses.replace(job, engine=config.engine) for job in jobs]
    grid = len(jobs)
    if config.shard is not None:
        jobs = select_shard(jobs, *config.shard)
    return jobs, grid


@dataclass(frozen=True)
class StudyResult:
    """What ``conduct_study`` did: the outcomes in grid order, the archive's last pass (None without
    an archive), why it stopped early (empty if it did not) and the progress rows of the runs left
    unfinished by that stop."""

    outcomes: list[dict[str, Any]]
    archived: list[Any] | None = None
    stop_reason: str = ""
    unfinished: list[dict[str, Any]] = field(default_factory=list)

    @property
    def errors(self) -> list[dict[str, Any]]:
        return [o for o in self.outcomes if o["status"] == "error"]


def conduct_study(
    config: StudyConfig,
    jobs: list[Job],
    on_event: Callable[..., None] | None = None,
    archiver: Callable[[Path, Path, float], Archiver] | None = None,
    on_start: Callable[[], None] | None = None,
) -> StudyResult:
    """Run ``jobs`` (``study_jobs(config)``) with the archive, the timer and SIGTERM around them.

    ``archiver(db, folder, every_s)`` makes the archiver of ``config.archive`` (required with it);
    ``on_start()`` is called once every job is checked and the first archive pass is written, before
    the first run; ``on_event`` receives the runs' progress events (``run_study``)."""

    check_jobs(jobs)  # bad option values and models fail here, before any run starts
    config.db.parent.mkdir(parents=True, exist_ok=True)
    keeper = None
    if config.archive is not None:
        if archiver is None:
            raise GlsoError("archive: conduct_study needs an archiver to keep the runs", field="archive")
        Store(config.db).close()  # a new study's database exists before the first pass reads it
        keeper = archiver(config.db, config.archive, config.archive_every * 60.0)
        keeper.archive()  # a conflict with the archive stops the study before it runs anything
        keeper.start()
    if on_start is not None:
        on_start()
    stop = StudyStop()
    timer = None
    if config.stop_after is not None:
        reason = f"after {config.stop_after:g} minutes"
        timer = threading.Timer(config.stop_after * 60.0, stop.request, args=(reason,))
        timer.daemon = True
        timer.start()
    archived = None
    with stop.on_sigterm():  # through the last archive pass, which a second SIGTERM must not cut
        try:
            outcomes = run_study(
                jobs, config.workers, on_event, stop=stop, backend=config.backend, address=config.address
            )
        finally:
            if timer is not None:
                timer.cancel()
            if keeper is not None:
                archived = keeper.stop()
    unfinished: list[dict[str, Any]] = []
    if stop.is_set():
        unfinished = [r for r in job_progress(jobs, config.db) if r["status"] not in ("done", "stalled")]
    return StudyResult(outcomes, archived, stop.reason if stop.is_set() else "", unfinished)


__all__ = [
    "DEFAULT_DB",
    "GRID_SETTINGS",
    "OLD_DEFAULT_DB",
    "Archiver",
    "StudyConfig",
    "StudyResult",
    "check_plan_alone",
    "conduct_study",
    "study_jobs",
]
