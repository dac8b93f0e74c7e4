"""Search commands: optimize (run or resume a search), runs (list, export), report, demo."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError
from glso.search.options import DEFAULT_MAX_STALL, parse_value
from glso.search.pace import phase_of

from .address_option import AddressOpt
from .app import app
from .engine_option import EngineOpt
from .evaluate import FIDELITY_REASON

DEFAULT_DB = Path("runs") / "glso.sqlite"

DbOpt = Annotated[Path, typer.Option("--db", help="Results database (SQLite).")]

runs_app = typer.Typer(
    help="Inspect, export, delete and merge the runs of a results database.", no_args_is_help=True
)
app.add_typer(runs_app, name="runs")


def _parse_sets(values: list[str] | None) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for item in values or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise GlsoError(f"--set {item!r}: expected KEY=VALUE")
        options[key.strip()] = parse_value(text)
    return options


#: Runs of at most this many evaluations print a progress line after every one (plain lines).
EVERY_LINE_UP_TO = 50
#: How a progress line names a BO searcher's phases (``info["phase"]`` of glso's and glso-turbo's records).
PHASES = {
    "init": " (random initial point)",
    "ei": " (BO: EI maximum)",
    "explore": " (BO: uniform in the window)",
    "bo": " (BO)",
    "random": " (random point)",
    "replicate": " (BO: the incumbent again)",
}


class _Progress:
    """Live progress of a run from its first evaluation: evaluations, best reward and the time left
    at the recent pace (``glso.search.pace``), as a rich bar or as plain lines."""

    def __init__(self, run: Any, done: int, budget: int, live: bool) -> None:
        from glso.search.pace import Pace

        self.run_id = run.id
        self.budget = budget
        init = (getattr(run, "resolved_options", None) or {}).get("init", 0)  # a BO run's initial points
        self.pace = Pace(budget, done, init=init if isinstance(init, int) else 0)
        self.best: float | None = run.best_reward
        self.records = 0
        self.live = live
        self.bar = None
        # plain lines: every evaluation of a short run (the demo's), about 20 lines of a long one
        self.every = 1 if budget <= EVERY_LINE_UP_TO else budget // 20
        if live:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            self.bar = Progress(
                TextColumn(f"[bold]{run.label}[/]"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("evaluations  best reward {task.fields[best]}  {task.fields[eta]}"),
                transient=False,
            )
            eta = "time left: after the first evaluation"
            self.job = self.bar.add_task("search", total=budget, completed=done, best=self._best(), eta=eta)
            self.bar.start()

    def _best(self) -> str:
        return "-" if self.best is None else f"{self.best:.4f}"

    def __call__(self, record: Any, done: int, best: Any) -> None:
        self.records += 1
        if best is not None and best.reward is not None:
            self.best = best.reward
        if not record.counted:
            return
        self.pace.add(done, phase_of(record.info))
        estimate = self.pace.estimate()
        eta = "" if estimate is None else estimate.describe()
        if self.bar is not None:
            self.bar.update(self.job, completed=done, best=self._best(), eta=eta)
        elif done <= 3 or done % self.every == 0 or done == self.budget:
            reward = "-" if record.reward is None else f"{record.reward:.4f}"
            if not record.valid:
                reward += f" (invalid: {record.reason})"
            what = PHASES.get((record.info or {}).get("phase"), "")
            so_far = self._best()
            print(
                f"  evaluation {done}/{self.budget}{what}: reward {reward}, best so far {so_far}; {eta}",
                flush=True,
            )

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def run_search(
    *,
    method: str,
    task: str,
    budget: int,
    seed: int,
    fidelity: str,
    model: str | None,
    db: Path,
    threads: int | None,
    options: dict[str, Any],
    video: bool = True,
    quiet: bool = False,
    max_stall: int | None = None,
    parallel: int = 1,
    synchronous: bool = False,
    backend: str = "local",
    address: str | None = None,
    engine: str = "mujoco",
) -> Any:
    """Run or resume a search with progress lines (``glso.search.session``); optimize's and demo's."""
    from glso.search.runner import RunConfig
    from glso.search.session import search_into

    config = RunConfig(
        method, task, budget, seed, fidelity, model, options, threads,
        parallel=parallel, synchronous=synchronous, backend=backend, address=address, engine=engine,
    )  # fmt: skip
    shown: list[_Progress] = []

    def opened(run: Any, done: int, new: bool) -> None:
        if new:
            print(f"run {run.id} ({run.label}) started in {db}")
        elif done >= run.budget or run.status != "running":
            print(f"run {run.id} ({run.label}) is already {run.status}: {done}/{run.budget} evaluations")
        else:
            print(f"run {run.id} ({run.label}): resuming after {done}/{run.budget} evaluations")
        shown.append(_Progress(run, done, run.budget, live=sys.stdout.isatty()))

    extra = {} if max_stall is None else {"max_stall": max_stall}
    try:
        return search_into(
            db, config, video=video, on_open=None if quiet else opened,
            on_record=None if quiet else (lambda *args: shown[0](*args)), **extra,
        )  # fmt: skip
    except KeyboardInterrupt:
        if shown:
            shown[0].stop()
            print(f"interrupted; rerun the same command to resume run {shown[0].run_id}", file=sys.stderr)
        raise typer.Exit(130) from None
    finally:
        for progress in shown:
            progress.stop()


def _print_outcome(outcome: Any) -> None:
    result, run, files = outcome.result, outcome.run, outcome.files
    seconds = sum(r.seconds for r in result.records)
    repeats = sum(r.repeat for r in result.records)
    uncounted = sum((not r.counted) and (not r.repeat) for r in result.records)
    print(
        f"run {run.id} {result.status}: {run.n_counted}/{run.budget} evaluations (designs simulated and "
        f"counted against the budget), {seconds:.0f} s simulating"
    )
    if repeats or uncounted:
        print(
            f"  the searcher proposed {len(result.records)} designs: {repeats} it had already evaluated "
            f"(repeats: answered from the run's records, not simulated, not counted) and {uncounted} "
            "invalid ones it replaced (not counted)"
        )
    best = files.get("record")
    if best is not None:
        validity = "" if best.valid else f" (invalid: {best.reason})"
        phases = _phase_rewards(result.records)
        where = ""
        if phases:
            where = ", a random initial point" if phase_of(best.info) == "init" else ", in the BO phase"
        print(
            f"best reward {best.reward:.4f}{validity}, found at evaluation {best.eval_index} of "
            f"{run.n_counted} (proposal {best.step + 1} of {len(result.records)}){where}"
        )
        if phases:
            (n0, mean0, best0), (n1, mean1, best1) = phases
            print(
                f"  the {n0} random initial points scored {mean0:.4f} on average (best {best0:.4f}), "
                f"the BO's {n1} evaluations {mean1:.4f} (best {best1:.4f})"
            )
        if _builtin_task(run.task):
            print(
                "  the reward is RoboGrammar's score, the episode's mean per-step reward: 4.0 is standing "
                "still upright, and every 1.0 above it takes at least 0.5 m/s of mean forward speed"
            )
    for key, what in (("json", "design"), ("mjcf", "MJCF"), ("video", "video")):
        if key in files:
            print(f"  {what}: {files[key]}")
    for warning in files.get("warnings", []):
        print(f"warning: {warning}")


def _phase_rewards(records: list[Any]) -> tuple[tuple[int, float, float], ...] | None:
    """(count, mean, best) of the rewards of a BO run's counted random initial points and of its BO
    evaluations (``glso.search.pace.phase_of``); None unless the run has both."""
    groups: dict[str, list[float]] = {"init": [], "search": []}
    for r in records:
        if r.counted and r.reward is not None:
            groups[phase_of(r.info)].append(float(r.reward))
    if not all(groups.values()):
        return None
    return tuple((len(v), sum(v) / len(v), max(v)) for v in groups.values())


def _builtin_task(name: str) -> bool:
    """Whether ``name`` is a shipped task (RoboGrammar's objective, whose scale the closing lines explain)."""
    from glso.control.task import get_task

    try:
        return get_task(name).builtin
    except GlsoError:
        return False


TaskFilesOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--task",
        "-t",
        help="Task file (.toml) of runs on a file task (name@hash), to render or re-check them; repeatable.",
    ),
]


def _load_task_files(paths: list[Path] | None) -> None:
    """Read task files so that the runs on their tasks (``name@digest``) resolve in this process."""
    from glso.control.task import load_task_file

    for path in paths or []:
        load_task_file(path)


@app.command("optimize")
def optimize_cmd(
    method: Annotated[str, typer.Option("--method", "-m", help="Search method: glso, random, ...")],
    task: Annotated[
        str,
        typer.Option(
            "--task",
            "-t",
            help="flat, frozen, ridged, wall, gap, stepped, hill, a registered task or a .toml file.",
        ),
    ],
    budget: Annotated[int, typer.Option("--budget", "-n", help="Evaluations (designs simulated) to spend.")],
    seed: Annotated[int, typer.Option("--seed", "-s", help="Run seed.")] = 0,
    fidelity: Annotated[
        str, typer.Option("--fidelity", "-f", help=f"paper, fast or smoke. {FIDELITY_REASON}")
    ] = "paper",
    model: Annotated[
        str | None,
        typer.Option(
            "--model", help="VAE checkpoint for glso (default: the shipped model; toy: a stand-in)."
        ),
    ] = None,
    db: DbOpt = DEFAULT_DB,
    threads: Annotated[
        int | None, typer.Option("--threads", "-j", help="MPPI rollout threads (default: all CPUs).")
    ] = None,
    domain_reduction: Annotated[
        bool,
        typer.Option("--domain-reduction/--no-domain-reduction", help="glso: sequential domain reduction."),
    ] = True,
    init: Annotated[
        int | None,
        typer.Option(
            "--init",
            help="glso, glso-turbo: random initial points before the BO (default 50, GLSO's; the demo "
            "uses 10 so that most of its short run is the BO's).",
        ),
    ] = None,
    sets: Annotated[
        list[str] | None, typer.Option("--set", help="Method option KEY=VALUE (see docs/search.md).")
    ] = None,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Film the best design's gait.")] = True,
    max_stall: Annotated[
        int,
        typer.Option("--max-stall", help="Stop after this many consecutive records that do not count."),
    ] = DEFAULT_MAX_STALL,
    parallel: Annotated[
        int,
        typer.Option(
            "--parallel", help="Evaluations in flight at once (1: the sequential search; docs/search.md)."
        ),
    ] = 1,
    synchronous: Annotated[
        bool,
        typer.Option(
            "--synchronous", help="With --parallel Q: batches of Q, reproducible whatever the workers."
        ),
    ] = False,
    backend: Annotated[
        str, typer.Option("--backend", help="Where evaluations run: local (processes) or ray.")
    ] = "local",
    address: AddressOpt = None,
    engine: EngineOpt = "mujoco",
) -> None:
    """Search for a high-scoring design; rerun the same command to resume an interrupted run."""
    from glso.search import get_method, method_names

    spec = get_method(method)
    options = _parse_sets(sets)
    for flag, given, key, value in (
        ("--no-domain-reduction", not domain_reduction, "domain_reduction", False),
        ("--init", init is not None, "init", init),
    ):
        if given and key not in spec.defaults:
            users = ", ".join(n for n in method_names() if key in get_method(n).defaults)
            raise GlsoError(f"{flag} applies to {users}, not {spec.name}")
        if given:
            options[key] = value
    outcome = run_search(
        method=spec.name,
        task=task,
        budget=budget,
        seed=seed,
        fidelity=fidelity,
        model=model,
        db=db,
        threads=threads,
        options=options,
        video=video,
        max_stall=max_stall,
        parallel=parallel,
        synchronous=synchronous,
        backend=backend,
        address=address,
        engine=engine,
    )
    _print_outcome(outcome)


@runs_app.command("list")
def runs_list_cmd(
    db: DbOpt = DEFAULT_DB,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False,
) -> None:
    """List the runs in a database with their progress and best reward."""
    from glso.records.store import Store

    with Store(db, create=False) as store:
        runs = store.list_runs()
    if as_json:
        print(json.dumps([r.to_dict() for r in runs], indent=1))
        return
    if not runs:
        print(f"{db}: no runs")
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=str(db))
    for col in ("id", "method", "task", "seed", "fidelity", "model", "evals", "records", "best", "status"):
        table.add_column(
            col, justify="right" if col in ("id", "seed", "evals", "records", "best") else "left"
        )
    for r in runs:
        best = "-" if r.best_reward is None else f"{r.best_reward:.4f}"
        model = r.model.split("@")[0] if r.model else "-"
        method = r.method + ("*" if r.options else "")
        table.add_row(
            str(r.id),
            method,
            r.task,
            str(r.seed),
            r.fidelity,
            model,
            f"{r.n_counted}/{r.budget}",
            str(r.n_records),
            best,
            r.status,
        )
    Console(width=max(100, Console().width)).print(table)
    if any(r.options for r in runs):
        print("* non-default options (glso runs export RUN --format json shows them)")


@runs_app.command("export")
def runs_export_cmd(
    run: Annotated[str, typer.Argument(help="Run id or label (see `glso runs list`).")],
    fmt: Annotated[str, typer.Option("--format", help="csv or json.")] = "csv",
    db: DbOpt = DEFAULT_DB,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="File (default: stdout).")] = None,
) -> None:
    """Export a run's evaluations (every record, in order) as CSV or JSON."""
    from glso.records.store import Store

    if fmt not in ("csv", "json"):
        raise GlsoError(f"--format {fmt!r}: expected csv or json")
    with Store(db, create=False) as store:
        text = store.export(run, fmt)
    if output is None:
        sys.stdout.write(text)
    else:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text)
        print(f"wrote {output}")


@runs_app.command("delete")
def runs_delete_cmd(
    run: Annotated[str, typer.Argument(help="Run id or label (see `glso runs list`).")],
    db: DbOpt = DEFAULT_DB,
    yes: Annotated[bool, typer.Option("--yes", help="Really delete (required).")] = False,
) -> None:
    """Delete a run and every record of it (e.g. one started with the wrong model)."""
    from glso.records.store import Store

    with Store(db, create=False) as store:
        info = store.get_run(run)
        if not yes:
            raise GlsoError(
                f"run {info.label} has {info.n_records} records; pass --yes to delete it from {db}"
            )
        store.delete_run(info.id)
    print(f"deleted run {info.label} ({info.n_records} records) from {db}")


@runs_app.command("merge")
def runs_merge_cmd(
    sources: Annotated[list[Path], typer.Argument(help="Results databases to copy runs from.")],
    db: Annotated[
        Path, typer.Option("--db", help="Results database to merge into (created if new).")
    ] = DEFAULT_DB,
) -> None:
    """Copy the runs of other databases (e.g. the shards of a study) into one; rerun to update."""
    from glso.records.store import Store
    from glso.study.merge import merge_databases

    for path in sources:
        if path.is_dir():
            raise GlsoError(f"{path}: is a directory, not a results database")
        if not path.is_file():
            raise GlsoError(f"{path}: no such results database")
    with Store(db) as store:
        actions = merge_databases(store, list(sources))
    for a in actions:
        extra = f", {a.records} records" if a.records else ""
        print(f"{a.source}: {a.label}: {a.action}{extra} ({a.status})")
    new = sum(a.action == "new" for a in actions)
    extended = sum(a.action == "extended" for a in actions)
    records = sum(a.records for a in actions)
    print(f"merged into {db}: {new} new run(s), {extended} extended, {records} record(s) copied")


@runs_app.command("archive")
def runs_archive_cmd(
    output: Annotated[Path, typer.Option("--output", "-o", help="Directory of the archive files.")],
    db: DbOpt = DEFAULT_DB,
    finished_only: Annotated[
        bool, typer.Option("--finished-only", help="Leave out the runs still running.")
    ] = False,
    with_inputs: Annotated[
        bool,
        typer.Option(
            "--with-inputs",
            help="Keep every record's MPPI inputs (default: only each run's best record's; the rest "
            "are regenerated by evaluating again with the record's seed).",
        ),
    ] = False,
) -> None:
    """Write each run into a compressed file of its own (DIR/*.sqlite.gz), to commit or copy; only
    runs that moved are rewritten. `glso runs merge DIR/*.sqlite.gz --db DB` restores them."""
    from glso.records.store import Store
    from glso.study.archive import archive_runs, orphans

    if output.exists() and not output.is_dir():
        raise GlsoError(f"--output {output}: not a directory")
    with Store(db, readonly=True) as store:
        actions = archive_runs(store, output, finished_only=finished_only, keep_inputs=with_inputs)
        stray = orphans(output, store.list_runs())
    for a in actions:
        print(f"{a.path.name}: {a.label}: {a.action} ({a.records} records, {a.status})")
    written = sum(a.action == "written" for a in actions)
    size = sum(a.path.stat().st_size for a in actions) / 1e6
    print(f"archived {len(actions)} run(s) of {db} into {output}: {written} written, "
          f"{len(actions) - written} up to date, {size:.1f} MB in all")  # fmt: skip
    if stray:
        note = (
            f"note: {len(stray)} file(s) in {output} hold runs that {db} lacks ({stray[0].name}, ...); "
            f"a restore brings them back: delete them if those runs were deleted"
        )
        print(note, file=sys.stderr)


@runs_app.command("verify")
def runs_verify_cmd(
    run: Annotated[str, typer.Argument(help="Run id or label (see `glso runs list`).")],
    db: DbOpt = DEFAULT_DB,
    n: Annotated[
        int, typer.Option("--n", "-n", min=1, help="Records to check: the best and n-1 at random.")
    ] = 3,
    steps: Annotated[
        str | None, typer.Option("--steps", help="Comma-separated steps to check instead.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the random choice of records.")] = 0,
    task_files: TaskFilesOpt = None,
) -> None:
    """Evaluate stored records of a run again and check that reward and MPPI inputs reproduce exactly."""
    from glso.records.store import Store
    from glso.search.verify import pick_records, verify_records

    _load_task_files(task_files)

    wanted = None
    if steps is not None:
        try:
            wanted = [int(x) for x in steps.split(",")]
        except ValueError:
            wanted = []
        if not wanted or any(w < 0 for w in wanted):
            raise GlsoError(f"--steps {steps!r}: expected comma-separated step numbers")
        twice = next((w for k, w in enumerate(wanted) if w in wanted[:k]), None)
        if twice is not None:
            raise GlsoError(f"--steps {steps!r}: step {twice} is named twice")
    with Store(db, readonly=True) as store:
        info = store.get_run(run)
        records = pick_records(store.records(info.id), n, seed, wanted)
        checks = verify_records(store, info, records)
    for c in checks:
        inputs = (
            "no inputs stored" if c.inputs_max_diff is None else f"inputs max diff {c.inputs_max_diff:.3g}"
        )
        print(f"step {c.step}: stored {c.stored!r}, again {c.recomputed!r}, {inputs}: "
              f"{'same' if c.matches else 'DIFFERENT'}")  # fmt: skip
    bad = [c.step for c in checks if not c.matches]
    if bad:
        raise GlsoError(
            f"run {info.label}: {len(bad)} of {len(checks)} records do not reproduce here "
            f"(steps {', '.join(map(str, bad))})"
        )
    print(f"run {info.label}: all {len(checks)} records reproduce exactly")


@app.command("report")
def report_cmd(
    output: Annotated[Path, typer.Option("--output", "-o", help="Report directory.")],
    db: DbOpt = DEFAULT_DB,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Film each task's best design.")] = True,
    at: Annotated[
        str,
        typer.Option(
            "--at",
            help="Evaluation counts of the table columns (comma-separated), or auto: 1/4, 1/2, all of it.",
        ),
    ] = "auto",
    reference: Annotated[
        str | None,
        typer.Option("--reference", help="Series of the head-to-head tables (default: glso, shipped model)."),
    ] = None,
    series_designs: Annotated[
        bool,
        typer.Option("--series-designs/--no-series-designs", help="Also show each series' best design."),
    ] = True,
    rescore: Annotated[
        int,
        typer.Option(
            "--rescore", min=0, help="Score each run's best design again with N other MPPI seeds (cached)."
        ),
    ] = 0,
    threads: Annotated[
        int | None,
        typer.Option("--threads", "-j", help="MPPI threads per --rescore episode, 1..CPUs (default 1)."),
    ] = None,
    rescore_fidelity: Annotated[
        str | None,
        typer.Option(
            "--rescore-fidelity", help="Fidelity of the --rescore episodes (default: each run's own)."
        ),
    ] = None,
    rescore_top: Annotated[
        str | None,
        typer.Option(
            "--rescore-top",
            help="Best distinct designs per run to score again: K, or METHOD=K,...,default=K "
            "(e.g. glso=3,mcts=3,default=1). Default 1.",
        ),
    ] = None,
    rescore_runs: Annotated[
        str | None,
        typer.Option("--rescore-runs", help="Score again only these runs: ids, e.g. 3,5,7-12."),
    ] = None,
    rescore_at: Annotated[
        str | None,
        typer.Option(
            "--rescore-at",
            help="Also score each run's best design after K evaluations: K, or METHOD=K,... "
            "(e.g. glso=100,glso-turbo=100; default=K for the other methods).",
        ),
    ] = None,
    workers: Annotated[
        int,
        typer.Option("--workers", "-w", help="--rescore episodes at a time (processes, each --threads)."),
    ] = 1,
    seed: Annotated[int, typer.Option("--seed", "-s", help="Seed of the bootstrap intervals.")] = 0,
    task_files: TaskFilesOpt = None,
    engine: EngineOpt = "mujoco",
) -> None:
    """Curves, tables, statistics, head-to-head comparisons and the best design per task, in report.md."""
    from glso.records.store import Store
    from glso.report.report import build_report

    _load_task_files(task_files)
    budgets = None if at.strip() == "auto" else _evaluation_counts(at)
    if output.exists() and not output.is_dir():
        raise GlsoError(f"--output {output}: exists and is not a directory")

    def progress(line: str) -> None:
        print(f"  rescore: {line}", file=sys.stderr, flush=True)

    made = not output.exists()
    try:
        with Store(db, create=False) as store:
            result = build_report(
                store,
                output,
                video=video,
                budgets=budgets,
                reference=reference,
                series_designs=series_designs,
                rescore=list(range(rescore)) if rescore else None,
                threads=threads,
                progress=progress,
                rescore_fidelity=rescore_fidelity,
                rescore_top=rescore_top,
                rescore_runs=rescore_runs,
                rescore_at=rescore_at,
                workers=workers,
                seed=seed,
                engine=engine,
            )
    except GlsoError:
        # a refusal leaves no half-written report behind, but never episodes it already paid for
        if made and output.is_dir() and not (output / "rescore.jsonl").exists():
            shutil.rmtree(output, ignore_errors=True)
        raise
    print(f"wrote {result.markdown}")
    for name, path in result.figures.items():
        print(f"  {name}: {path}")
    for warning in result.warnings:
        print(f"warning: {warning}")


def _evaluation_counts(text: str) -> tuple[int, ...]:
    """``--at``: positive integers, comma-separated, increasing."""
    try:
        counts = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise GlsoError(f"--at: expected comma-separated integers, got {text!r}") from None
    if not counts or any(c < 1 for c in counts) or list(counts) != sorted(set(counts)):
        raise GlsoError(f"--at: expected increasing positive integers, got {text!r}")
    return counts


#: Demo budgets at fast fidelity: glso's 10 random initial points and 10 BO evaluations took 211 s
#: wall on two idle cores (docs/search.md, "Demo", has the measurement); random search's (without a
#: shipped model) is sized alike, not measured.
DEMO_BUDGET = {"glso": 20, "random": 20}
DEMO_GLSO_INIT = 10
#: What the demo's default budget takes on two idle cores (docs/search.md, "Demo"): said before it starts.
DEMO_MINUTES = "about 3.5 minutes"


@app.command("demo")
def demo_cmd(
    db: DbOpt = DEFAULT_DB,
    budget: Annotated[
        int | None,
        typer.Option(
            "--budget",
            "-n",
            help=f"Evaluations (default {DEMO_BUDGET['glso']}: {DEMO_MINUTES} on two idle cores).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", "-s", help="Run seed.")] = 0,
    threads: Annotated[int | None, typer.Option("--threads", "-j", help="MPPI threads.")] = None,
    init: Annotated[
        int,
        typer.Option(
            "--init",
            help="Random initial points before the BO: fewer than GLSO's 50 (glso optimize's "
            "default), so that half of the demo's short run is the BO's.",
        ),
    ] = DEMO_GLSO_INIT,
    fidelity: Annotated[str, typer.Option("--fidelity", hidden=True)] = "fast",
) -> None:
    """Optimise a design for flat ground with the shipped model (fast fidelity, a few minutes).

    fast, not paper as glso optimize: a quarter of the cost, so that the demo ends in minutes."""
    from glso.report.plots import best_so_far, plot_best_so_far
    from glso.search.latent_bo import shipped_model_path

    options: dict[str, Any] = {}
    if shipped_model_path() is not None:
        method = "glso"
        options = {"init": init}
        print(
            "demo: GLSO (Bayesian optimisation in the shipped VAE's latent space) on flat, "
            f"{fidelity} fidelity; {init} initial random points instead of GLSO's 50, "
            "so that the run reaches the BO phase"
        )
    else:
        method = "random"
        print(
            "demo: no VAE model is shipped with this glso yet, so the demo falls back to random search "
            f"(random grammar derivations) on flat, {fidelity} fidelity"
        )
    n = budget if budget is not None else DEMO_BUDGET[method]
    if budget is None and fidelity == "fast":
        print(
            f"demo: {n} evaluations (each one simulates a design with MPPI): {DEMO_MINUTES} on two idle "
            "cores, longer on a busy machine; a progress line follows every evaluation"
        )
    outcome = run_search(
        method=method,
        task="flat",
        budget=n,
        seed=seed,
        fidelity=fidelity,
        model=None,
        db=db,
        threads=threads,
        options=options,
    )
    _print_outcome(outcome)
    records = [r for r in outcome.result.records if r.counted]
    curve = plot_best_so_far(
        {outcome.run.series: [best_so_far([r.reward for r in records])]},
        outcome.out_dir / "curve.png",
        title=f"flat ({fidelity} fidelity)",
    )
    files = outcome.files
    print("where to look:")
    print(f"  best design: {files.get('json', '-')}")
    print(f"  its gait:    {files.get('video', '- (no video)')}")
    print(f"  the curve:   {curve}")
    where = "" if db == DEFAULT_DB else f" --db {db}"
    print(f"  the run:     glso runs list{where}    (its database: {db})")
    print(f"  a report:    glso report -o report{where}")
