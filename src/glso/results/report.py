"""Reports over a results database: curves, a best-reward table and the best design per task.

``build_report(store, out_dir)`` writes, for each (task, fidelity) found in the database:

* ``<task>-<fidelity>.png`` -- best-so-far reward against evaluations, one line per series (method,
  plus model and changed options) = the mean over its seeds, with a min-max band (GLSO Fig. 4/5),
  drawn up to the shortest seed of the series;
* a table of the best reward per series at the evaluation counts ``budgets`` (None: a quarter, half
  and all of each task's largest budget, what ``glso report`` uses by default; mean [min, max] over
  the seeds that reached that many; "-" when none did), also as ``summary.csv``;
* ``evaluations.csv`` -- the data behind the curves: every counted evaluation of every run (series,
  seed, run, evaluation number, reward, validity, best so far, design hash);
* the anytime score of each series: the mean of its best-so-far curve over evaluations 1..B (the
  area under the curve divided by B, B = the most evaluations a run of the group reached), which
  rewards finding good designs early as well as finding them at all;
* a head-to-head table: a reference series (by default glso with the shipped model) against every
  other series, seed by seed at equal evaluation counts (wins, ties, losses, mean difference), on
  the best reward and on the anytime score;
* ``best/<task>-<fidelity>/`` -- the best design over all its runs: ``best.json``, ``best.xml``
  (MJCF), ``best.png`` (a still at rest) and ``best.mp4`` (its gait, replaying the stored inputs);
* ``best/<task>-<fidelity>/series/<series>/`` -- the best design each series found (JSON, MJCF and a
  still), shown side by side in a table, to see what each method ends up building;

and ``report.md`` tying them together (and listing every run).

The x-axis counts evaluations as the budget does (repeats and resampled invalid designs excluded);
the y-axis is the reward the method saw (GLSO's invalid scores included for ``glso``).
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .plots import best_so_far, plot_best_so_far

DEFAULT_BUDGETS = (50, 100, 250, 500)
#: Columns of ``rescore.csv`` (``--rescore``): each run's best design, recorded and scored again.
RESCORE_COLUMNS = (
    "task",
    "fidelity",
    "series",
    "seed",
    "run",
    "design_hash",
    "recorded",
    "again_mean",
    "again_std",
    "again_valid",
    "again_seeds",
)
#: Columns of ``evaluations.csv``: every counted evaluation behind the curves, one row each.
EVALUATION_COLUMNS = (
    "task",
    "fidelity",
    "series",
    "seed",
    "run",
    "evaluation",
    "reward",
    "valid",
    "best_so_far",
    "design_hash",
)


@dataclass
class RunCurve:
    run: Any  # RunInfo
    curve: np.ndarray  # best-so-far after each counted evaluation
    best: Any  # Record or None
    counted: list[Any] = field(default_factory=list)  # the counted records, in order


@dataclass
class Group:
    task: str
    fidelity: str
    series: dict[str, list[RunCurve]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.task}-{self.fidelity}"


@dataclass
class ReportResult:
    out_dir: Path
    markdown: Path
    figures: dict[str, Path]
    summary_csv: Path
    best_files: dict[str, dict[str, Any]]
    groups: list[Group]
    warnings: list[str]
    head_to_head: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    series_best: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)


def _fmt(x: float | None, digits: int = 4) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def collect(store: Any) -> list[Group]:
    """Runs with at least one evaluation, grouped by (task, fidelity) and series."""
    from glso.search.runner import best_record

    groups: dict[tuple[str, str], Group] = {}
    for run in store.list_runs():
        if run.n_counted == 0:
            continue
        records = store.records(run.id)
        counted = [r for r in records if r.counted]
        curve = best_so_far([r.reward for r in counted])
        group = groups.setdefault((run.task, run.fidelity), Group(run.task, run.fidelity))
        group.series.setdefault(run.series, []).append(RunCurve(run, curve, best_record(records), counted))
    return [groups[k] for k in sorted(groups)]


def anytime_score(curve: np.ndarray, n: int) -> float:
    """The mean best-so-far reward over evaluations 1..n of ``curve`` (its area divided by n).

    NaN when the curve is shorter than ``n`` or has no reward yet somewhere in 1..n (evaluations
    without a reward before the first one: the area is not defined there)."""
    if n <= 0 or len(curve) < n:
        return float("nan")
    head = np.asarray(curve[:n], dtype=float)
    return float(head.mean()) if np.all(np.isfinite(head)) else float("nan")


def anytime_budget(group: Group) -> int | None:
    """The evaluation count of a group's anytime column: the most evaluations a run of it reached."""
    longest = max((len(rc.curve) for runs in group.series.values() for rc in runs), default=0)
    return longest or None


#: The series whose result the others are timed against (``random_level``).
RANDOM_SERIES = "random"


def random_level(group: Group) -> tuple[float, int] | None:
    """(level, n): random search's best reward after n evaluations, averaged over its seeds, n being
    the most evaluations every random seed reached; None without a ``random`` series."""
    runs = [rc for rc in group.series.get(RANDOM_SERIES, []) if len(rc.curve)]
    if not runs:
        return None
    n = min(len(rc.curve) for rc in runs)
    values = [float(rc.curve[n - 1]) for rc in runs if np.isfinite(rc.curve[n - 1])]
    return (float(np.mean(values)), n) if values else None


def evaluations_to_reach(curve: np.ndarray, level: float) -> int | None:
    """The first evaluation count at which ``curve`` reaches ``level`` (None: it never does)."""
    hit = np.flatnonzero(np.asarray(curve, dtype=float) >= level)
    return int(hit[0]) + 1 if len(hit) else None


def auto_budgets(group: Group) -> tuple[int, ...]:
    """Table columns for a group: a quarter, half and all of the largest budget of its runs."""
    top = max((rc.run.budget for runs in group.series.values() for rc in runs), default=1)
    return tuple(sorted({max(1, top // 4), max(1, top // 2), top}))


def table_rows(group: Group, budgets: tuple[int, ...] = DEFAULT_BUDGETS) -> list[dict[str, Any]]:
    """One row per series: best reward at each budget over the seeds that reached it, the anytime
    score over evaluations 1..``anytime_budget`` of the seeds that reached that many, and how many
    evaluations each seed needed to match random search (``random_level``; None: not within its run)."""
    rows = []
    horizon = anytime_budget(group)
    target = random_level(group)
    for name, runs in group.series.items():
        row: dict[str, Any] = {
            "task": group.task,
            "fidelity": group.fidelity,
            "series": name,
            "seeds": len(runs),
        }
        for b in budgets:
            values = [
                float(rc.curve[b - 1]) for rc in runs if len(rc.curve) >= b and np.isfinite(rc.curve[b - 1])
            ]
            row[f"at_{b}"] = values
        finals = [float(rc.curve[-1]) for rc in runs if len(rc.curve) and np.isfinite(rc.curve[-1])]
        row["final"] = finals
        row["evaluations"] = [len(rc.curve) for rc in runs]
        row["anytime_at"] = horizon
        scores = [anytime_score(rc.curve, horizon) for rc in runs] if horizon else []
        row["anytime"] = [v for v in scores if np.isfinite(v)]
        row["random_level"] = target
        row["to_random"] = [evaluations_to_reach(rc.curve, target[0]) for rc in runs] if target else []
        rows.append(row)
    return rows


#: Best rewards closer than this count as a tie in the head-to-head table.
TIE_TOLERANCE = 1e-9


def default_reference(group: Group) -> str | None:
    """The series the others are compared with: glso with the shipped model, else the first glso
    series, else none."""
    names = sorted(group.series)
    for name in names:
        if name.startswith("glso[default_vae"):
            return name
    return next((n for n in names if n.split("[")[0].split("(")[0] == "glso"), None)


def head_to_head(group: Group, reference: str) -> list[dict[str, Any]]:
    """``reference`` against every other series of the group, paired by seed.

    Each pair of runs with the same seed is compared at the evaluation count both reached (the
    smaller of the two), so an unfinished run is never compared with a longer one. Per series:
    the seeds paired, the smallest count compared at, wins / ties / losses of the reference, and the
    mean of (reference best - other best); the same on the anytime score over that count
    (``anytime_wins`` ... ``anytime_mean_difference``)."""
    if reference not in group.series:
        return []
    ref_by_seed = {rc.run.seed: rc for rc in group.series[reference]}
    rows = []
    for name in sorted(group.series):
        if name == reference:
            continue
        diffs, anytime, counts = [], [], []
        for rc in group.series[name]:
            mine = ref_by_seed.get(rc.run.seed)
            if mine is None:
                continue
            n = min(len(mine.curve), len(rc.curve))
            if n == 0 or not (np.isfinite(mine.curve[n - 1]) and np.isfinite(rc.curve[n - 1])):
                continue
            diffs.append(float(mine.curve[n - 1] - rc.curve[n - 1]))
            area = anytime_score(mine.curve, n) - anytime_score(rc.curve, n)
            if np.isfinite(area):  # (undefined where a run has evaluations before its first reward)
                anytime.append(area)
            counts.append(n)
        row: dict[str, Any] = {
            "task": group.task,
            "fidelity": group.fidelity,
            "reference": reference,
            "series": name,
            "seeds": len(diffs),
            "at": min(counts) if counts else None,
        }
        for prefix, values in (("", diffs), ("anytime_", anytime)):
            row[f"{prefix}wins"] = sum(d > TIE_TOLERANCE for d in values)
            row[f"{prefix}ties"] = sum(abs(d) <= TIE_TOLERANCE for d in values)
            row[f"{prefix}losses"] = sum(d < -TIE_TOLERANCE for d in values)
            row[f"{prefix}mean_difference"] = float(np.mean(values)) if values else None
        rows.append(row)
    return rows


def rescore_rows(group: Group, rescored: list[Any], reference: str | None) -> list[dict[str, Any]]:
    """One row per series of ``group``: its runs' recorded best rewards and the means of their best
    designs scored again (``glso.results.rescore``; runs none of whose new episodes was valid are
    counted apart, in ``no_valid``); against ``reference``, the differences (reference - other) of
    the re-scored means of runs paired by seed at the same evaluation count."""
    by_run = {r.run.id: r for r in rescored}
    rows = []
    mine: dict[str, dict[tuple[int, int], float]] = {}
    for name, runs in sorted(group.series.items()):
        hits = [by_run[rc.run.id] for rc in runs if rc.run.id in by_run]
        scored = [h for h in hits if h.mean is not None]
        pairs: dict[tuple[int, int], list[float]] = {}
        for h in scored:
            pairs.setdefault((h.run.seed, h.run.n_counted), []).append(float(h.mean))
        mine[name] = {k: v[0] for k, v in pairs.items() if len(v) == 1}  # a seed run twice: unpaired
        rows.append(
            {
                "series": name,
                "runs": len(scored),
                "no_valid": len(hits) - len(scored),
                "episodes": sum(len(h.rewards) for h in hits),
                "invalid": sum(len(h.rewards) - len(h.valid) for h in hits),
                "recorded": [h.recorded for h in scored],
                "again": [float(h.mean) for h in scored],
                "spread": [h.std for h in scored if h.std is not None],
            }
        )
    for row in rows:
        row["reference"] = reference
        row["paired"], row["wins"], row["ties"], row["losses"], row["difference"] = 0, 0, 0, 0, None
        if reference is None or row["series"] == reference or reference not in mine:
            continue
        ref, other = mine[reference], mine[row["series"]]
        diffs = [ref[k] - other[k] for k in sorted(set(ref) & set(other))]
        row["paired"] = len(diffs)
        row["wins"] = sum(d > TIE_TOLERANCE for d in diffs)
        row["losses"] = sum(d < -TIE_TOLERANCE for d in diffs)
        row["ties"] = len(diffs) - row["wins"] - row["losses"]
        row["difference"] = float(np.mean(diffs)) if diffs else None
    return rows


def _cell(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return _fmt(values[0])
    return f"{np.mean(values):.4f} [{min(values):.4f}, {max(values):.4f}]"


def series_slug(name: str) -> str:
    """A file-system name for a series (``glso[nopred.pt](init=2)`` -> ``glso_nopred.pt__init_2_``)."""
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)


def build_report(
    store: Any,
    out_dir: str | Path,
    *,
    video: bool = True,
    image: bool = True,
    budgets: tuple[int, ...] | None = DEFAULT_BUDGETS,
    reference: str | None = None,
    series_designs: bool = True,
    rescore: list[int] | None = None,
    threads: int | None = None,
    evaluator: Any = None,
    progress: Any = None,
) -> ReportResult:
    """Write the report (module docstring) into ``out_dir``; ``reference`` names the series of the
    head-to-head tables (default: ``default_reference``); ``budgets`` None chooses each task's table
    columns from its runs' budgets (``auto_budgets``). ``rescore`` (MPPI seeds) scores every run's
    best design again with those seeds (``glso.results.rescore``; ``threads`` MPPI threads,
    ``evaluator`` for tests, ``progress`` called with a line per new episode) and adds the table and
    ``rescore.csv``."""
    from glso.search.runner import best_design_files

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups = collect(store)
    if reference is not None:
        known = sorted({name for g in groups for name in g.series})
        if reference not in known:
            from glso.errors import GlsoError

            raise GlsoError(
                f"--reference {reference!r}: no such series in {store.path} (known: {', '.join(known)})"
            )
    figures: dict[str, Path] = {}
    best_files: dict[str, dict[str, Any]] = {}
    warnings: list[str] = []
    all_rows: list[dict[str, Any]] = []
    duels: dict[str, list[dict[str, Any]]] = {}
    series_best: dict[str, dict[str, dict[str, Any]]] = {}
    rescored: dict[str, list[Any]] = {}
    again_rows: dict[str, list[dict[str, Any]]] = {}
    columns = {g.name: budgets if budgets is not None else auto_budgets(g) for g in groups}
    every = tuple(sorted({b for cols in columns.values() for b in cols}))  # summary.csv: all, everywhere
    for group in groups:
        ref = reference if reference is not None else default_reference(group)
        if ref is not None:
            duels[group.name] = head_to_head(group, ref)
        if rescore:
            from .rescore import CACHE_NAME, rescore_runs

            # finished runs only: a running run's best design is still moving
            pairs = [
                (rc.run, rc.best)
                for runs in group.series.values()
                for rc in runs
                if rc.run.status != "running"
            ]
            done = rescore_runs(
                pairs,
                rescore,
                out / CACHE_NAME,
                threads=1 if threads is None else threads,
                evaluator=evaluator,
                progress=progress,
                warnings=warnings,
            )
            rescored[group.name] = done
            again_rows[group.name] = rescore_rows(group, done, ref)
        series = {name: [rc.curve for rc in runs] for name, runs in group.series.items()}
        figures[group.name] = plot_best_so_far(
            series, out / f"{group.name}.png", title=f"{group.task} ({group.fidelity} fidelity)"
        )
        all_rows.extend(table_rows(group, every))
        candidates = [rc for runs in group.series.values() for rc in runs if rc.best is not None]
        if candidates:
            top = max(candidates, key=lambda rc: (rc.best.valid, rc.best.reward))
            files = best_design_files(
                store, top.run, out / "best" / group.name, video=video, image=image, record=top.best
            )
            files["run"] = top.run
            best_files[group.name] = files
            warnings.extend(f"{group.name}: {w}" for w in files.get("warnings", []))
        if series_designs:
            slugs: set[str] = set()
            for name, runs in sorted(group.series.items()):
                found = [rc for rc in runs if rc.best is not None]
                if not found:
                    continue
                pick = max(found, key=lambda rc: (rc.best.valid, rc.best.reward))
                slug = series_slug(name)
                while slug in slugs:  # two names that differ only in replaced characters
                    slug += "_"
                slugs.add(slug)
                files = best_design_files(
                    store,
                    pick.run,
                    out / "best" / group.name / "series" / slug,
                    video=False,
                    image=image,
                    record=pick.best,
                )
                files["run"] = pick.run
                series_best.setdefault(group.name, {})[name] = files
    evaluations_csv = out / "evaluations.csv"
    with evaluations_csv.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(EVALUATION_COLUMNS)
        for group in groups:
            for name, runs in sorted(group.series.items()):
                for rc in runs:
                    for i, rec in enumerate(rc.counted):
                        where = (group.task, group.fidelity, name, rc.run.seed, rc.run.id, i + 1)
                        what = (_csv(rec.reward), int(bool(rec.valid)), _csv(float(rc.curve[i])))
                        writer.writerow([*where, *what, rec.design_hash])
    summary_csv = out / "summary.csv"
    with summary_csv.open("w", newline="") as fh:
        writer = csv.writer(fh)
        at_columns = [f"best_at_{b}_mean" for b in every]
        writer.writerow(
            [
                "task",
                "fidelity",
                "series",
                "seeds",
                *at_columns,
                "final_mean",
                "anytime_evals",
                "anytime_mean",
                "evals_to_random_median",
                "seeds_reaching_random",
            ]
        )
        for row in all_rows:
            writer.writerow(
                [row["task"], row["fidelity"], row["series"], row["seeds"]]
                + [_fmt(float(np.mean(row[f"at_{b}"])), 6) if row.get(f"at_{b}") else "" for b in every]
                + [_fmt(float(np.mean(row["final"])), 6) if row["final"] else ""]
                + [row["anytime_at"] or "", _fmt(float(np.mean(row["anytime"])), 6) if row["anytime"] else ""]
                + _reach_csv(row)
            )
    if rescore:
        with (out / "rescore.csv").open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(RESCORE_COLUMNS)
            for group in groups:
                for r in rescored.get(group.name, []):
                    cells = [_csv(r.recorded), _csv(r.mean), _csv(r.std), len(r.valid), len(r.rewards)]
                    writer.writerow(
                        [
                            group.task,
                            group.fidelity,
                            r.run.series,
                            r.run.seed,
                            r.run.id,
                            r.design_hash,
                            *cells,
                        ]
                    )
    markdown = out / "report.md"
    text = _markdown(store, out, groups, all_rows, figures, best_files, columns, warnings, duels, series_best)
    if rescore:
        text = _with_rescore(text, groups, again_rows, rescore)
    markdown.write_text(text)
    return ReportResult(out, markdown, figures, summary_csv, best_files, groups, warnings, duels, series_best)


def _reached(row: dict[str, Any]) -> list[int]:
    return [v for v in row["to_random"] if v is not None]


def _reach_csv(row: dict[str, Any]) -> list[Any]:
    if not row["to_random"]:
        return ["", ""]
    hits = _reached(row)
    return [f"{np.median(hits):g}" if hits else "", len(hits)]


def _reach_cell(row: dict[str, Any]) -> str:
    hits = _reached(row)
    median = f"{np.median(hits):g}" if hits else "-"
    return f"{median} ({len(hits)}/{len(row['to_random'])})"


def _csv(x: float | None) -> str:
    """A number for a CSV cell; empty when missing (as in summary.csv)."""
    return "" if x is None or not np.isfinite(x) else f"{x:.6f}"


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def _with_rescore(
    text: str, groups: list[Group], again_rows: dict[str, list[dict[str, Any]]], seeds: list[int]
) -> str:
    """``text`` with each task's re-scored table inserted before that task's head-to-head table
    (or at the end of the task's section)."""
    sections = text.split("\n## ")
    for group in groups:
        rows = [r for r in again_rows.get(group.name, []) if r["runs"] or r["no_valid"]]
        if not rows:  # no finished run on this task yet
            continue
        ref = rows[0]["reference"]
        if ref is not None and not any(r["series"] == ref for r in rows):
            ref = None  # the reference has no run on this task
        table = [
            "Best designs scored again: each finished run's best design evaluated with "
            f"{len(seeds)} other MPPI seeds ({', '.join(map(str, seeds))}); recorded = the run's best "
            "reward (one episode, the maximum of the search), again = the mean of the new valid "
            "episodes; cells: mean [min, max] over the runs with a valid new episode (runs with none: "
            "counted under invalid). "
            + (
                f"Against {ref}: the re-scored means of runs paired by seed at the same evaluation count "
                f"(wins / ties / losses of {ref}; difference = {ref} - other)."
                if ref
                else ""
            ),
            "",
            "| series | runs | recorded best | again | recorded - again | seed sd of again "
            "| invalid episodes |" + (" paired | wins | ties | losses | mean difference |" if ref else ""),
            "|---|---|---|---|---|---|---|" + ("---|---|---|---|---|" if ref else ""),
        ]
        for row in sorted(rows, key=lambda r: -np.mean(r["again"]) if r["again"] else np.inf):
            gap = [a - b for a, b in zip(row["recorded"], row["again"], strict=True)]
            sd = _fmt(float(np.mean(row["spread"]))) if row["spread"] else "-"
            invalid = f"{row['invalid']}/{row['episodes']}"
            if row["no_valid"]:
                invalid += f" ({row['no_valid']} run(s) with none valid)"
            line = (
                f"| {row['series']} | {row['runs']} | {_cell(row['recorded'])} | {_cell(row['again'])} "
                f"| {_cell(gap)} | {sd} | {invalid} |"
            )
            if ref:
                if row["series"] == ref:
                    line += " - | - | - | - | - |"
                else:
                    line += (
                        f" {row['paired']} | {row['wins']} | {row['ties']} | {row['losses']} "
                        f"| {_fmt(row['difference'])} |"
                    )
            table.append(line)
        block = "\n".join(table) + "\n\n"
        head = f"{group.task} ({group.fidelity} fidelity)"
        for i, sec in enumerate(sections):
            if sec.startswith(head + "\n"):
                marker = "Head to head: "
                at = sec.find(marker)
                if at < 0:
                    at = sec.find("Best design: ")
                sections[i] = sec + "\n" + block if at < 0 else sec[:at] + block + sec[at:]
    return "\n## ".join(sections)


def curve_table_markdown(rows: list[dict[str, Any]], budgets: tuple[int, ...]) -> list[str]:
    """The lines of a group's best-reward table (``table_rows``' rows of one group, columns at
    ``budgets``), with the note on its evals-to-random column; ends with a blank line."""
    horizon = rows[0]["anytime_at"] if rows else None
    target = rows[0]["random_level"] if rows else None
    header = "| series | seeds | " + " | ".join(f"{b} evals" for b in budgets) + " | final (evals) |"
    header += f" anytime, 1-{horizon} |" if horizon else ""
    header += " evals to random's best |" if target else ""
    extra = (1 if horizon else 0) + (1 if target else 0)
    lines = [header, "|" + "---|" * (len(budgets) + 3 + extra)]
    for row in rows:
        evals = "/".join(str(e) for e in row["evaluations"])
        cells = " | ".join(_cell(row[f"at_{b}"]) for b in budgets)
        line = f"| {row['series']} | {row['seeds']} | {cells} | {_cell(row['final'])} ({evals}) |"
        line += f" {_cell(row['anytime'])} |" if horizon else ""
        line += f" {_reach_cell(row)} |" if target else ""
        lines.append(line)
    if target:
        lines += [
            "",
            f"Evals to random's best: the evaluations each seed needed to reach {target[0]:.4f}, random "
            f"search's best after {target[1]} evaluations (mean over its seeds; it moves while a random "
            "run is unfinished): the median over the seeds that reached it (seeds that did / all seeds).",
        ]
    return [*lines, ""]


def head_to_head_markdown(duels: list[dict[str, Any]]) -> list[str]:
    """The lines of a group's head-to-head table (``head_to_head``'s rows); none without rows."""
    if not duels:
        return []
    lines = [
        f"Head to head: {duels[0]['reference']} against each series, seed by seed at the evaluation "
        "count both runs reached (wins / ties / losses of the reference; difference = reference best - "
        "other best), on the best reward and on the anytime score over that count.",
        "",
        "| series | paired seeds | at evals | wins | ties | losses | mean difference "
        "| anytime w/t/l | anytime mean difference |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d in duels:
        at = "-" if d["at"] is None else str(d["at"])
        wtl = f"{d['anytime_wins']}/{d['anytime_ties']}/{d['anytime_losses']}"
        lines.append(
            f"| {d['series']} | {d['seeds']} | {at} | {d['wins']} | {d['ties']} | {d['losses']} "
            f"| {_fmt(d['mean_difference'])} | {wtl} | {_fmt(d['anytime_mean_difference'])} |"
        )
    return [*lines, ""]


def _markdown(
    store: Any,
    out: Path,
    groups: list[Group],
    rows: list[dict[str, Any]],
    figures: dict[str, Path],
    best_files: dict[str, dict[str, Any]],
    columns: dict[str, tuple[int, ...]],
    warnings: list[str],
    duels: dict[str, list[dict[str, Any]]],
    series_best: dict[str, dict[str, dict[str, Any]]],
) -> str:
    lines = [
        "# glso search report",
        "",
        f"Database: `{store.path}`; generated {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}.",
        "",
        "Curves: best reward so far against evaluations (the budget's count: repeats of an already "
        "evaluated design and resampled invalid designs excluded), the mean over seeds as a line and the "
        "min-max over seeds as a band. Table cells: mean [min, max] of the best reward after that many "
        "evaluations over the seeds that reached it; '-' where no seed did. Anytime: the best reward so "
        "far averaged over evaluations 1 to N (the area under the curve over N), over the seeds that "
        "reached N; it rewards finding good designs early as well as finding them.",
        "",
    ]
    if not groups:
        lines += ["No run has any evaluation yet.", ""]
    for group in groups:
        lines += [f"## {group.task} ({group.fidelity} fidelity)", ""]
        lines += [f"![best so far on {group.task}]({_rel(figures[group.name], out)})", ""]
        mine = [r for r in rows if r["task"] == group.task and r["fidelity"] == group.fidelity]
        lines += curve_table_markdown(mine, columns[group.name])
        lines += head_to_head_markdown(duels.get(group.name, []))
        files = best_files.get(group.name)
        if files and files.get("record") is not None:
            rec, run = files["record"], files["run"]
            validity = "valid" if rec.valid else f"invalid: {rec.reason}"
            lines += [
                f"Best design: reward {_fmt(rec.reward)} ({validity}), run {run.id} ({run.series}, seed "
                f"{run.seed}), evaluation {rec.eval_index}, canonical hash `{rec.design_hash}`.",
                "",
            ]
            links = []
            for key, what in (("json", "design JSON"), ("mjcf", "MJCF"), ("video", "gait video")):
                if key in files:
                    links.append(f"[{what}]({_rel(files[key], out)})")
            if links:
                lines += ["Files: " + ", ".join(links) + ".", ""]
            if "image" in files:
                lines += [f"![best design on {group.task}]({_rel(files['image'], out)})", ""]
        if series_best.get(group.name):
            lines += [
                "Best design of each series:",
                "",
                "| series | reward | run (seed), evaluation | links | design |",
                "|---|---|---|---|---|",
            ]
            for name, files in series_best[group.name].items():
                rec, run = files.get("record"), files["run"]
                if rec is None:
                    continue
                try:
                    links = str(len(json.loads(rec.design_json).get("nodes", [])))
                except (ValueError, AttributeError):
                    links = "-"
                shown = (
                    " ".join(
                        f"[{what}]({_rel(files[key], out)})"
                        for key, what in (("json", "JSON"), ("mjcf", "MJCF"))
                        if key in files
                    )
                    or "-"
                )
                if "image" in files:
                    shown = f'<img src="{_rel(files["image"], out)}" width="160"> ' + shown
                validity = "" if rec.valid else f" ({rec.reason})"
                lines.append(
                    f"| {name} | {_fmt(rec.reward)}{validity} | {run.id} ({run.seed}), {rec.eval_index} "
                    f"| {links} | {shown} |"
                )
            lines.append("")
    lines += [
        "## Runs",
        "",
        "| id | series | task | fidelity | seed | evaluations | records | best | status |",
    ]
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for run in store.list_runs():
        lines.append(
            f"| {run.id} | {run.series} | {run.task} | {run.fidelity} | {run.seed} "
            f"| {run.n_counted}/{run.budget} "
            f"| {run.n_records} | {_fmt(run.best_reward)} | {run.status} |"
        )
    lines.append("")
    if warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in warnings] + [""]
    return "\n".join(lines)


__all__ = [
    "DEFAULT_BUDGETS",
    "RESCORE_COLUMNS",
    "Group",
    "ReportResult",
    "RunCurve",
    "anytime_budget",
    "anytime_score",
    "auto_budgets",
    "build_report",
    "collect",
    "curve_table_markdown",
    "default_reference",
    "evaluations_to_reach",
    "head_to_head",
    "head_to_head_markdown",
    "random_level",
    "rescore_rows",
    "series_slug",
    "table_rows",
]
