"""``glso study``: a grid of search runs (tasks x methods x seeds) into one results database.

Every run of the grid is an ordinary run of the runner (``glso.search.runner``), so the study is
resumable at every level: a finished run is skipped, an interrupted one resumes where it stopped, and
``glso report`` draws the figures from the same database; this module is the command line over
``glso.study`` (plan, execution, progress). ``--workers W`` runs W different runs at once in separate
processes (each with ``--threads`` MPPI threads, by default the CPUs divided by W); one
rich progress view shows the whole grid.

A method token ``glso:MODEL`` runs GLSO with another VAE checkpoint (the ablations: ``glso:nopred.pt``);
``--set METHOD.KEY=VALUE`` changes one method's option (``--set ghs.num_iterations=200``).

``--shard K/N`` runs only every N-th run of the grid, from run K on (K = 0 .. N-1), so N machines can
share a grid, each into its own database; ``glso runs merge`` joins them (``glso.study.merge``).

``--plan FILE`` reads the study from a TOML file instead: one or more ``[[grid]]`` tables (tasks,
methods, seeds, and optionally budget, fidelity, model, set, max_stall, with top-level defaults), run
as one study, seed-major across the grids (``load_plan``), e.g. a main comparison and its ablations
with one progress view and no idle worker between them. A top-level ``order = "grid"`` runs the grids
in the order written instead (each seed-major), to put some runs first.

``--archive DIR`` keeps the study's runs in DIR as well, one compressed file per run
(``glso.study.archive``): once before the first run (a conflict stops the study there), every
``--archive-every`` minutes while it runs, and when it ends; ``glso runs merge DIR/*.sqlite.gz``
restores them on another machine.

SIGTERM (``kill``, ``timeout``, a batch system's time limit; to the study process or its process
group), or ``--stop-after MINUTES``, stops a study gracefully: each running run stops right after its
next record, runs not started are not, the last archive pass is written, and with runs unfinished
the study exits with status 143; a rerun resumes every stopped run where it stopped.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.study import (
    RECENT_EVALUATIONS,
    STOPPED_EXIT,
    Job,
    check_jobs,
    job_progress,
    parse_seeds,
    parse_shard,
    split_list,
)
from glso.study.conduct import (
    GRID_SETTINGS,
    OLD_DEFAULT_DB,
    StudyConfig,
    check_plan_alone,
    conduct_study,
    study_jobs,
)

from .address_option import AddressOpt
from .app import app
from .engine_option import EngineOpt
from .evaluate import FIDELITY_REASON
from .flags import flag


class StudyView:
    """One rich view of the whole grid: an overall bar and one line per active run (or plain lines)."""

    def __init__(self, jobs: list[Job], live: bool, quiet: bool = False) -> None:
        self.jobs = jobs
        self.by_index = {j.index: j for j in jobs}  # a shard keeps the grid's indices
        self.quiet = quiet
        self.total = sum(j.budget for j in jobs)
        self.done = {j.index: 0 for j in jobs}
        self.live = live
        self.progress = None
        self.rows: dict[int, Any] = {}
        self.started: dict[int, float] = {}
        self.logged: dict[int, int] = {}
        if live:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[note]}"),
                TimeElapsedColumn(),
            )
            self.overall = self.progress.add_task(
                f"[bold]study ({len(jobs)} runs)[/]", total=self.total, note=""
            )
            self.progress.start()

    def _refresh_overall(self) -> None:
        if self.progress is not None:
            finished = sum(1 for j in self.jobs if self.done[j.index] >= j.budget)
            self.progress.update(
                self.overall, completed=sum(self.done.values()), note=f"{finished}/{len(self.jobs)} runs done"
            )

    def event(self, index: int, kind: str, *args: Any) -> None:
        from rich.markup import escape  # labels like glso[nopred.pt] are not markup

        job = self.by_index[index]
        if kind == "waiting":  # the run's lock is held by another process (Runner.run)
            line = f"{job.label}: waiting for another process running it"
            if self.progress is not None:
                self.progress.console.print(escape(line))
            elif not self.quiet:
                print(line, flush=True)
            return
        if kind in ("start", "record", "end", "skip"):
            self.done[index] = min(job.budget, int(args[0]))
        best = args[1] if kind in ("start", "record", "end", "skip") and len(args) > 1 else None
        note = "" if best is None else f"best {best:.4f}"
        if self.progress is not None:
            if kind in ("start", "record") and index not in self.rows:
                self.rows[index] = self.progress.add_task(escape(job.label), total=job.budget, note=note)
            if index in self.rows:
                self.progress.update(self.rows[index], completed=self.done[index], note=note)
                if kind in ("end", "error"):
                    self.progress.remove_task(self.rows.pop(index))
            if kind in ("skip", "end", "error"):
                status = args[-1] if kind != "error" else f"error: {args[0]}"
                line = f"{job.label}: {status} ({self.done[index]}/{job.budget}) {note}"
                self.progress.console.print(escape(line))
            self._refresh_overall()
        elif not self.quiet and kind in ("skip", "end", "error", "start"):
            status = {"start": "started", "skip": f"already {args[-1]}", "end": args[-1]}.get(kind)
            if kind == "error":
                status = f"error: {args[0]}"
            print(f"{job.label}: {status} ({self.done[index]}/{job.budget}) {note}".rstrip(), flush=True)
            self.started[index] = time.perf_counter()
            self.logged[index] = self.done[index]
        elif not self.quiet and kind == "record":
            # plain logs: a line per tenth of the budget, so a long grid can be followed with tail -f
            step = max(1, job.budget // 10)
            if self.done[index] // step > self.logged.get(index, 0) // step:
                minutes = (time.perf_counter() - self.started.get(index, time.perf_counter())) / 60
                print(f"{job.label}: {self.done[index]}/{job.budget} {note} ({minutes:.0f} min)", flush=True)
            self.logged[index] = self.done[index]

    def stop(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def print_status(jobs: list[Job], db: Path, as_json: bool, workers: int = 1) -> None:
    rows = job_progress(jobs, db)
    if as_json:
        print(json.dumps(rows, indent=1))
        return
    for row in rows:
        best = "" if row["best"] is None else f" best {row['best']:.4f}"
        run = "" if row["run"] is None else f" (run {row['run']})"
        progress = f"{row['evaluations']}/{row['budget']}"
        left = "" if not row["seconds_left"] else f", about {row['seconds_left'] / 3600:.1f} h left"
        left += " (guessed from its other tasks)" if left and row["guessed"] else ""
        print(f"{row['index']:3d} {row['label']}: {row['status']} {progress}{best}{run}{left}")
    done = sum(r["status"] in ("done", "stalled") for r in rows)
    evaluations = sum(min(r["evaluations"], r["budget"]) for r in rows)
    total = sum(r["budget"] for r in rows)
    print(f"{done}/{len(rows)} runs finished, {evaluations}/{total} evaluations in {db}")
    unmeasured = sum(1 for r in rows if r["seconds_left"] is None)
    hours = sum(r["seconds_left"] or 0.0 for r in rows if not r["guessed"]) / 3600
    guessed = sum(r["seconds_left"] or 0.0 for r in rows if r["guessed"]) / 3600
    if hours or guessed or unmeasured:
        more = f" + about {guessed:.1f} guessed from other tasks" if guessed else ""
        rest = f" and {unmeasured} run(s) of a kind not timed yet" if unmeasured else ""
        wall = (
            f"; about {(hours + guessed) / workers:.1f} h of wall time with {workers} workers"
            if workers > 1
            else "; divide by the workers for wall time"
        )
        print(
            f"left: about {hours:.1f} run-hours{more}{rest} (the time runs of the same kind took per "
            f"evaluation in this database; a run under way: its own pace over its latest "
            f"{RECENT_EVALUATIONS} evaluations{wall})"
        )


def _summary(outcomes: list[dict[str, Any]]) -> None:
    from collections import defaultdict

    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for o in outcomes:
        job = Job(**o["job"])
        groups[(job.task, job.series)].append(o)
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="study: best reward per run (mean over seeds, min-max)")
    for col in ("task", "method", "runs done", "mean best", "min", "max"):
        table.add_column(col, justify="left" if col in ("task", "method") else "right")
    for (task, method), items in groups.items():
        bests = [o["best"] for o in items if o["best"] is not None]
        done = sum(1 for o in items if o["status"] == "done")
        row = [task, method, f"{done}/{len(items)}"]
        if bests:
            row += [f"{sum(bests) / len(bests):.4f}", f"{min(bests):.4f}", f"{max(bests):.4f}"]
        else:
            row += ["-", "-", "-"]
        table.add_row(*(escape(cell) for cell in row))  # labels like glso[nopred.pt] are not markup
    Console(width=max(100, Console().width)).print(table)


_S = StudyConfig  # the defaults shown are the config dataclass's own


@app.command("study")
def study_cmd(
    ctx: typer.Context,
    tasks: Annotated[
        str, typer.Option("--tasks", help="Comma-separated tasks: names or task files (.toml).")
    ] = ",".join(_S.tasks),
    methods: Annotated[
        str, typer.Option("--methods", help="Comma-separated methods; glso:MODEL uses another VAE.")
    ] = ",".join(_S.methods),
    seeds: Annotated[str, typer.Option("--seeds", help="Seed count (3 = 0,1,2), list or range.")] = str(
        len(_S.seeds)
    ),
    budget: Annotated[int, typer.Option("--budget", "-n", help="Evaluations per run.")] = _S.budget,
    fidelity: Annotated[
        str, typer.Option("--fidelity", "-f", help=f"paper, fast or smoke. {FIDELITY_REASON}")
    ] = _S.fidelity,
    db: Annotated[Path, typer.Option("--db", help="Results database (SQLite).")] = _S.db,
    workers: Annotated[
        int, typer.Option("--workers", "-w", help="Runs in parallel (processes).")
    ] = _S.workers,
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="MPPI threads per run (default: CPUs / workers).")
    ] = _S.threads,
    model: Annotated[str | None, typer.Option("--model", help="VAE for glso (default: shipped).")] = _S.model,
    sets: Annotated[list[str] | None, typer.Option("--set", help="METHOD.KEY=VALUE option.")] = None,
    max_stall: Annotated[
        int, typer.Option("--max-stall", help="Stop a run after this many uncounted records in a row.")
    ] = _S.max_stall,
    plan: Annotated[
        Path | None,
        typer.Option("--plan", help="TOML study plan (\\[\\[grid]] tables) instead of the grid options."),
    ] = None,
    shard: Annotated[
        str | None, typer.Option("--shard", help="K/N: run only every N-th run of the grid, from run K.")
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the runs and exit.")] = False,
    status: Annotated[
        bool, typer.Option("--status", help="Show each run's progress in --db and exit (runs nothing).")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the outcomes as JSON.")] = False,
    archive: Annotated[
        Path | None,
        typer.Option("--archive", help="Also keep the runs in DIR, one file each (glso runs archive)."),
    ] = None,
    archive_every: Annotated[
        float, typer.Option("--archive-every", help="Minutes between archive passes.")
    ] = _S.archive_every,
    stop_after: Annotated[
        float | None,
        typer.Option(
            "--stop-after",
            help="Stop gracefully after this many minutes, as SIGTERM does (runs resume on a rerun).",
        ),
    ] = None,
    backend: Annotated[
        str,
        typer.Option("--backend", help="local (worker processes) or ray (evaluations as Ray tasks)."),
    ] = "local",
    address: AddressOpt = None,
    engine: EngineOpt = "mujoco",
) -> None:
    """Run a grid of searches (tasks x methods x seeds) into one database; rerun to resume."""
    from glso.study.archive import PeriodicArchive

    if plan is not None:
        given = [flag(name) for name in GRID_SETTINGS if _given(ctx, name)]
        check_plan_alone(plan, given)
    config = StudyConfig(
        tasks=tuple(split_list(tasks, "tasks")), methods=tuple(split_list(methods, "methods")),
        seeds=tuple(parse_seeds(seeds)), budget=budget, fidelity=fidelity, model=model,
        sets=tuple(sets or ()), max_stall=max_stall, plan=plan, db=db, workers=workers, threads=threads,
        shard=parse_shard(shard) if shard is not None else None, archive=archive,
        archive_every=archive_every, stop_after=stop_after, backend=backend, address=address,
        engine=engine,
    )  # fmt: skip
    jobs, grid = study_jobs(config)
    if status:
        print_status(jobs, db, as_json, workers)
        return
    if dry_run:
        check_jobs(jobs)
        for job in jobs:
            opts = "" if not job.options else " " + json.dumps(job.options, sort_keys=True)
            print(f"{job.index:3d} {job.label} budget {job.budget} {job.fidelity}{opts}")
        return
    if not _given(ctx, "db") and OLD_DEFAULT_DB.exists():
        print(
            f"note: {OLD_DEFAULT_DB} exists (glso study's default database before it became {db}); "
            f"pass --db {OLD_DEFAULT_DB} to continue the study in it",
            file=sys.stderr,
        )
    views: list[StudyView] = []

    def start() -> None:
        if not as_json:
            part = config.shard
            share = "" if part is None else f" (shard {part[0]}/{part[1]} of a {grid}-run grid)"
            print(
                f"study: {len(jobs)} runs{share} into {db} ({workers} worker(s), "
                f"{config.run_threads} MPPI thread(s) each)"
            )
        views.append(StudyView(jobs, sys.stdout.isatty() and not as_json, quiet=as_json))

    try:
        result = conduct_study(
            config, jobs, lambda *event: views[0].event(*event), archiver=PeriodicArchive, on_start=start
        )
    finally:
        for view in views:
            view.stop()
    if result.archived is not None and not as_json:
        written = sum(a.action == "written" for a in result.archived)
        print(f"archived {len(result.archived)} run(s) into {archive} ({written} rewritten)")
    if as_json:
        print(json.dumps(result.outcomes, indent=1))
    else:
        _summary(result.outcomes)
    errors = [] if as_json else result.errors  # JSON carries them
    for o in errors:
        print(f"error: {o['label']}: {o['error']}", file=sys.stderr)
    if result.unfinished:
        left = result.unfinished
        print(
            f"study stopped ({result.stop_reason}): {len(left)} of {len(jobs)} run(s) unfinished "
            f"(first: {left[0]['label']}); rerun to resume",
            file=sys.stderr,
        )
        raise typer.Exit(STOPPED_EXIT)
    if errors:
        raise typer.Exit(1)


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether the command line set parameter ``name`` (rather than leaving its default)."""
    return getattr(ctx.get_parameter_source(name), "name", "DEFAULT") not in ("DEFAULT", "DEFAULT_MAP")


__all__ = ["StudyView", "study_cmd"]
