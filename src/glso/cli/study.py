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
share a grid, each into its own database; ``glso runs merge`` joins them (``glso.results.merge``).

``--plan FILE`` reads the study from a TOML file instead: one or more ``[[grid]]`` tables (tasks,
methods, seeds, and optionally budget, fidelity, model, set, max_stall, with top-level defaults), run
as one study, seed-major across the grids (``load_plan``), e.g. a main comparison and its ablations
with one progress view and no idle worker between them. A top-level ``order = "grid"`` runs the grids
in the order written instead (each seed-major), to put some runs first.

``--archive DIR`` keeps the study's runs in DIR as well, one compressed file per run
(``glso.results.archive``): once before the first run (a conflict stops the study there), every
``--archive-every`` minutes while it runs, and when it ends; ``glso runs merge DIR/*.sqlite.gz``
restores them on another machine.

SIGTERM (``kill``, ``timeout``, a batch system's time limit; to the study process or its process
group), or ``--stop-after MINUTES``, stops a study gracefully: each running run stops right after its
next record, runs not started are not, the last archive pass is written, and with runs unfinished
the study exits with status 143; a rerun resumes every stopped run where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError
from glso.limits import check_threads
from glso.study import (
    RECENT_EVALUATIONS,
    STOPPED_EXIT,
    Job,
    StudyStop,
    build_jobs,
    check_jobs,
    job_progress,
    load_plan,
    no_repeats,
    parse_method_sets,
    parse_seeds,
    parse_shard,
    run_study,
    select_shard,
    split_list,
)

from .app import app
from .engine_option import EngineOpt

#: The same default database as ``glso optimize``, ``glso runs`` and ``glso report`` read.
DEFAULT_STUDY_DB = Path("runs") / "glso.sqlite"
DEFAULT_TASKS = "flat,frozen,ridged,wall"
DEFAULT_METHODS = "glso,random,mcts,ghs,ga"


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


@app.command("study")
def study_cmd(
    ctx: typer.Context,
    tasks: Annotated[
        str, typer.Option("--tasks", help="Comma-separated tasks: names or task files (.toml).")
    ] = DEFAULT_TASKS,
    methods: Annotated[
        str, typer.Option("--methods", help="Comma-separated methods; glso:MODEL uses another VAE.")
    ] = DEFAULT_METHODS,
    seeds: Annotated[str, typer.Option("--seeds", help="Seed count (3 = 0,1,2), list or range.")] = "3",
    budget: Annotated[int, typer.Option("--budget", "-n", help="Evaluations per run.")] = 500,
    fidelity: Annotated[str, typer.Option("--fidelity", "-f", help="paper, fast or smoke.")] = "paper",
    db: Annotated[Path, typer.Option("--db", help="Results database (SQLite).")] = DEFAULT_STUDY_DB,
    workers: Annotated[int, typer.Option("--workers", "-w", help="Runs in parallel (processes).")] = 1,
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="MPPI threads per run (default: CPUs / workers).")
    ] = None,
    model: Annotated[str | None, typer.Option("--model", help="VAE for glso (default: shipped).")] = None,
    sets: Annotated[list[str] | None, typer.Option("--set", help="METHOD.KEY=VALUE option.")] = None,
    max_stall: Annotated[
        int, typer.Option("--max-stall", help="Stop a run after this many uncounted records in a row.")
    ] = 1000,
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
    ] = 10.0,
    stop_after: Annotated[
        float | None,
        typer.Option(
            "--stop-after",
            help="Stop gracefully after this many minutes, as SIGTERM does (runs resume on a rerun).",
        ),
    ] = None,
    engine: EngineOpt = "mujoco",
) -> None:
    """Run a grid of searches (tasks x methods x seeds) into one database; rerun to resume."""
    from glso.control.fidelity import get_fidelity
    from glso.control.task import task_argument

    if plan is not None:
        grid_options = ("tasks", "methods", "seeds", "budget", "fidelity", "model", "sets", "max_stall")
        given = [
            "--" + ("set" if name == "sets" else name.replace("_", "-"))
            for name in grid_options
            if getattr(ctx.get_parameter_source(name), "name", "DEFAULT") != "DEFAULT"
        ]
        if given:
            raise GlsoError(f"--plan {plan}: the plan file defines the grid; drop {', '.join(given)}")
    else:
        task_list = [task_argument(t) for t in split_list(tasks, "tasks")]
        method_list = split_list(methods, "methods")
        seed_list = parse_seeds(seeds)
        for items, what in ((task_list, "tasks"), (method_list, "methods"), (seed_list, "seeds")):
            no_repeats(items, what)
        get_fidelity(fidelity)
    if budget < 1:
        raise GlsoError("--budget must be at least 1")
    if workers < 1:
        raise GlsoError("--workers must be at least 1")
    if threads is not None:
        check_threads(threads)
    if threads is None:
        threads = max(1, (os.cpu_count() or 1) // workers)
    if max_stall < 1:
        raise GlsoError("--max-stall must be at least 1")
    if not (math.isfinite(archive_every) and archive_every > 0):
        raise GlsoError("--archive-every must be a positive number of minutes")
    if stop_after is not None and not (math.isfinite(stop_after) and stop_after > 0):
        raise GlsoError("--stop-after must be a positive number of minutes")
    if archive is not None and archive.exists() and not archive.is_dir():
        raise GlsoError(f"--archive {archive}: not a directory")
    part = parse_shard(shard) if shard is not None else None
    if plan is not None:
        jobs = load_plan(plan, db, threads)
    else:
        method_sets = parse_method_sets(sets, [m.partition(":")[0] for m in method_list] + method_list)
        jobs = build_jobs(
            task_list, method_list, seed_list, budget, fidelity, db, model, threads, method_sets, max_stall
        )
    if engine != "mujoco":  # every run of the study on this rollout engine (part of each run's key)
        jobs = [dataclasses.replace(job, engine=engine) for job in jobs]
    grid = len(jobs)
    if part is not None:
        jobs = select_shard(jobs, *part)
    if status:
        print_status(jobs, db, as_json, workers)
        return
    check_jobs(jobs)  # bad option values and models fail here, before any run starts
    if dry_run:
        for job in jobs:
            opts = "" if not job.options else " " + json.dumps(job.options, sort_keys=True)
            print(f"{job.index:3d} {job.label} budget {job.budget} {job.fidelity}{opts}")
        return
    old_default = Path("runs") / "study.sqlite"
    if getattr(ctx.get_parameter_source("db"), "name", "") == "DEFAULT" and old_default.exists():
        print(
            f"note: {old_default} exists (glso study's default database before it became {db}); "
            f"pass --db {old_default} to continue the study in it",
            file=sys.stderr,
        )
    db.parent.mkdir(parents=True, exist_ok=True)
    archiver = None
    if archive is not None:
        from glso.results.archive import PeriodicArchive
        from glso.results.store import Store

        Store(db).close()  # a new study's database exists before the first pass reads it
        archiver = PeriodicArchive(db, archive, archive_every * 60.0)
        archiver.archive()  # a conflict with the archive stops the study before it runs anything
        archiver.start()
    live = sys.stdout.isatty() and not as_json
    if not as_json:
        share = "" if part is None else f" (shard {part[0]}/{part[1]} of a {grid}-run grid)"
        print(
            f"study: {len(jobs)} runs{share} into {db} ({workers} worker(s), {threads} MPPI thread(s) each)"
        )
    stop = StudyStop()
    timer = None
    if stop_after is not None:
        timer = threading.Timer(stop_after * 60.0, stop.request, args=(f"--stop-after {stop_after:g}",))
        timer.daemon = True
        timer.start()
    with stop.on_sigterm():  # through the last archive pass, which a second SIGTERM must not cut
        try:
            view = StudyView(jobs, live and not as_json, quiet=as_json)
            try:
                outcomes = run_study(jobs, workers, view.event, stop=stop)
            finally:
                view.stop()
        finally:
            if timer is not None:
                timer.cancel()
            if archiver is not None:
                actions = archiver.stop()
                if not as_json:
                    written = sum(a.action == "written" for a in actions)
                    print(f"archived {len(actions)} run(s) into {archive} ({written} rewritten)")
    if as_json:
        print(json.dumps(outcomes, indent=1))
    else:
        _summary(outcomes)
    errors = [] if as_json else [o for o in outcomes if o["status"] == "error"]  # JSON carries them
    for o in errors:
        print(f"error: {o['label']}: {o['error']}", file=sys.stderr)
    if stop.is_set():
        left = [r for r in job_progress(jobs, db) if r["status"] not in ("done", "stalled")]
        if left:
            print(
                f"study stopped ({stop.reason}): {len(left)} of {len(jobs)} run(s) unfinished "
                f"(first: {left[0]['label']}); rerun to resume",
                file=sys.stderr,
            )
            raise typer.Exit(STOPPED_EXIT)
    if errors:
        raise typer.Exit(1)


__all__ = ["StudyView", "study_cmd"]
