"""Reports over a results database: curves, tables, statistics and the best design per task.

``build_report(store, out_dir)`` writes, for each (task, fidelity) found in the database:

* ``<task>-<fidelity>.png`` -- best-so-far reward against evaluations, one line per series (method,
  plus model and changed options) = the mean over its seeds, with a min-max band (GLSO Fig. 4), each
  series over its longest seed (a seed that ends earlier drops out there), one colour per series in
  every figure and a dashed line at 4.0 (standing still); the methods as they ship (``series_kind``
  ``main``). Beside it ``-ablations.png`` (the reference and the series with another model: GLSO
  Fig. 5), ``-variants.png`` (changed options), ``-proposals.png`` (the main series with every
  proposal counted, the originals' accounting) and, with re-scoring, ``-rescore.png``;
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
* statistics (``statistics_rows``, ``glso.report.statistics``) at the same evaluation counts, under
  both accountings (``ACCOUNTINGS``): each series' mean best with a bootstrap 95% interval over
  seeds, and the reference against each series paired by seed (mean difference, its interval,
  exact one-sided sign and permutation p), in ``statistics.csv``, ``paired.csv`` and
  ``statistics.json``;
* ``best/<task>-<fidelity>/`` -- the best design over all its runs: ``best.json``, ``best.xml``
  (MJCF), ``best-inputs.npy`` (its stored MPPI inputs, for ``glso replay`` and ``glso view``),
  ``best.png`` (a still at rest) and ``best.mp4`` (its gait, replaying the stored inputs);
* ``best/<task>-<fidelity>/series/<series>/`` -- the best design each series found (JSON, MJCF and a
  still), shown side by side in a table, to see what each method ends up building;
* with re-scoring (``glso.report.rescore``): ``rescore.csv`` (each run's best design),
  ``rescore-episodes.csv`` (every episode of every re-scored design), ``rescore-summary.csv`` and
  their tables, and with ``rescore_at`` ``rescore-at.csv`` (each run's best design after K
  evaluations, re-scored: ``glso.report.checkpoints``) and its table;
* ``incumbents.csv`` (``glso.report.incumbents``): each run whose records carry a posterior-mean
  incumbent (``glso-turbo``'s best estimate) with its recorded best beside it, re-scored with
  re-scoring (the header alone when no run has one), and per task with such runs their table;

and ``report.md`` tying them together (and listing every run; series names escaped for Markdown),
also as ``index.html``, a page that opens from disk (``glso.report.html``);

The x-axis counts evaluations as the budget does (repeats and resampled invalid designs excluded)
except in ``-proposals.png``; the y-axis is the reward the method saw (GLSO's invalid scores included
for ``glso``).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glso.control.fidelity import get_fidelity
from glso.errors import GlsoError
from glso.limits import check_threads
from glso.records.record import Record, best_record
from glso.records.store import RunInfo, Store
from glso.search.best import best_design_files
from glso.search.runner import Evaluator
from glso.sim.engines import engine_device, parse_engine

from .checkpoints import AT_TAG, CHECKPOINT_COLUMNS, AtSpec, RunScores, best_at, checkpoint_rows, parse_at
from .html import write_index
from .incumbents import RunIncumbent, incumbent_pick, rescored_of, run_incumbent, write_incumbents
from .plots import best_so_far, plot_best_so_far, series_colors
from .rescore import (
    CACHE_NAME,
    EPISODE_COLUMNS,
    TopSpec,
    cached_rewards,
    episode_rows,
    load_episodes,
    mujoco_version,
    parse_run_ids,
    parse_top,
    rescore_designs,
    run_sim_version,
    top_records,
)
from .statistics import EXACT_LIMIT, PAIRED_FIELDS, RESAMPLES, paired, rng_for, summarise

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
    run: RunInfo
    curve: np.ndarray  # best-so-far after each counted evaluation
    best: Record | None
    counted: list[Record] = field(default_factory=list)  # the counted records, in order
    #: best-so-far after each proposal under the originals' accounting (``uses_original_budget``)
    proposals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    records: list[Record] = field(default_factory=list)  # every record, in step order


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
    index: Path | None = None  # index.html (glso.report.html)
    incumbents_csv: Path | None = None  # incumbents.csv (glso.report.incumbents)


def _fmt(x: float | None, digits: int = 4) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def collect(store: Store) -> list[Group]:
    """Runs with at least one evaluation, grouped by (task, fidelity) and series."""
    groups: dict[tuple[str, str], Group] = {}
    for run in store.list_runs():
        if run.n_counted == 0:
            continue
        records = store.records(run.id)
        counted = [r for r in records if r.counted]
        curve = best_so_far([r.reward for r in counted])
        every = best_so_far([r.reward for r in records if uses_original_budget(r, run.counts_invalid)])
        group = groups.setdefault((run.task, run.fidelity), Group(run.task, run.fidelity))
        group.series.setdefault(run.series, []).append(
            RunCurve(run, curve, best_record(records), counted, every, records)
        )
    return [groups[k] for k in sorted(groups)]


def uses_original_budget(record: Record, counts_invalid: bool) -> bool:
    """Whether a record uses budget under the originals' accounting, where every proposal counts:
    a counted record, or a repeat that would have counted had it been new (a valid design, or any
    design for a method that counts invalid ones). Resampled invalid designs count in neither."""
    return bool(record.counted) or (bool(record.repeat) and (bool(record.valid) or bool(counts_invalid)))


#: The budget accountings of the statistics: (name, RunCurve attribute, what it counts).
ACCOUNTINGS = (
    ("evaluations", "curve", "evaluations, repeats free (the budget of these runs)"),
    ("proposals", "proposals", "proposals, repeats included (the originals' accounting)"),
)


def per_seed(runs: list[RunCurve]) -> dict[int, RunCurve]:
    """One run per seed: the one with the most evaluations (the latest on ties), so a seed run twice
    (e.g. with two budgets) is counted once."""
    out: dict[int, RunCurve] = {}
    for rc in runs:
        mine = out.get(rc.run.seed)
        if mine is None or (len(rc.curve), rc.run.id) >= (len(mine.curve), mine.run.id):
            out[rc.run.seed] = rc
    return out


def value_at(curve: np.ndarray, n: int) -> float | None:
    """A best-so-far curve's value after ``n`` evaluations; None when it is shorter or undefined."""
    if n < 1 or len(curve) < n or not np.isfinite(curve[n - 1]):
        return None
    return float(curve[n - 1])


def statistics_rows(
    group: Group, checkpoints: tuple[int, ...], reference: str | None, seed: int = 0
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The group's statistics (``glso.report.statistics``) under each accounting (``ACCOUNTINGS``):
    per series and checkpoint the mean best over the seeds that reached it with its bootstrap 95%
    interval, and, against ``reference``, the paired comparison by seed (one run per seed,
    ``per_seed``; a pair needs both runs to have reached the checkpoint)."""
    means, pairs = [], []
    for accounting, attr, _ in ACCOUNTINGS:
        values: dict[str, dict[int, dict[int, float]]] = {}
        for name, runs in sorted(group.series.items()):
            chosen = per_seed(runs)
            for n in checkpoints:
                at = {s: value_at(getattr(rc, attr), n) for s, rc in chosen.items()}
                values.setdefault(name, {})[n] = {s: v for s, v in at.items() if v is not None}
                cell = f"{group.name}/{accounting}/{name}/{n}"
                summary = summarise(list(values[name][n].values()), rng_for(seed, cell))
                where = {"task": group.task, "fidelity": group.fidelity, "accounting": accounting, "at": n}
                means.append({**where, "series": name, "seeds": len(chosen), **summary.to_dict()})
        if reference is None or reference not in values:
            continue
        for name in sorted(values):
            if name == reference:
                continue
            for n in checkpoints:
                cell = f"{group.name}/{accounting}/{reference}-{name}/{n}"
                result = paired(values[reference][n], values[name][n], rng_for(seed, cell))
                where = {"task": group.task, "fidelity": group.fidelity, "accounting": accounting, "at": n}
                pairs.append({**where, "reference": reference, "series": name, **result.to_dict()})
    return means, pairs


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
    return series_level(group, RANDOM_SERIES)


def series_level(group: Group, series: str | None) -> tuple[float, int] | None:
    """(level, n): ``series``' best reward after n evaluations, averaged over its seeds, n being the
    most evaluations every seed of it reached (one run per seed, ``per_seed``); None when the group has
    no such series (or no reward)."""
    chosen = per_seed(group.series.get(series, [])) if series is not None else {}
    runs = [rc for rc in chosen.values() if len(rc.curve)]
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


def table_rows(
    group: Group, budgets: tuple[int, ...] = DEFAULT_BUDGETS, reference: str | None = None
) -> list[dict[str, Any]]:
    """One row per series: best reward at each budget over the seeds that reached it, the anytime
    score over evaluations 1..``anytime_budget`` of the seeds that reached that many, and how many
    evaluations each seed needed to match random search (``random_level``; None: not within its run)
    and to match the ``reference`` series' final best (``series_level``: e.g. whether a method reaches
    glso's 200-evaluation result in fewer evaluations; the reference's own row has none). One run per
    seed (``per_seed``), as in the statistics."""
    rows = []
    horizon = anytime_budget(group)
    target = random_level(group)
    bar = series_level(group, reference)
    for name, every_run in group.series.items():
        runs = sorted(per_seed(every_run).values(), key=lambda rc: rc.run.seed)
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
        row["reference"] = reference if bar else None
        row["reference_level"] = bar
        mine = bar is not None and name != reference
        row["to_reference"] = [evaluations_to_reach(rc.curve, bar[0]) for rc in runs] if mine else []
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
    (``anytime_wins`` ... ``anytime_mean_difference``). One run per seed on each side (``per_seed``)."""
    if reference not in group.series:
        return []
    ref_by_seed = per_seed(group.series[reference])
    rows = []
    for name in sorted(group.series):
        if name == reference:
            continue
        diffs, anytime, counts = [], [], []
        for rc in per_seed(group.series[name]).values():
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
    designs scored again (``glso.report.rescore``; runs none of whose new episodes was valid are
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


def series_kind(run: RunInfo, default_model: str | None, plain: bool = True) -> str:
    """Which figure a run's series is drawn in: ``ablation`` (a model other than ``default_model``,
    e.g. glso with the nopred or nogram VAE: the paper's Fig. 5), ``variant`` (changed options, when
    ``plain``: its method also has a series without changed options) or ``main`` (the method as it
    ships, or as the study runs it: the paper's Fig. 4)."""
    model = run.model.split("@")[0] if getattr(run, "model", "") else ""
    if model and model != default_model:
        return "ablation"
    return "variant" if getattr(run, "options", None) and plain else "main"


def series_kinds(groups: list[Group], default_model: str | None) -> dict[str, str]:
    """``series_kind`` of every series of the report: a method whose every series has changed
    options (GHS with the study's ``num_iterations``) keeps them in the main figure."""
    runs = {name: rcs[0].run for g in groups for name, rcs in g.series.items()}
    plain = {
        run.method for run in runs.values() if not run.options and series_kind(run, default_model) == "main"
    }
    return {name: series_kind(run, default_model, run.method in plain) for name, run in runs.items()}


def _default_model(groups: list[Group], reference: str | None) -> str | None:
    """The model of the plain model-using series: the reference's (by default glso with the shipped
    model), else the shipped model's file name."""
    for group in groups:
        ref = reference if reference is not None else default_reference(group)
        for rc in group.series.get(ref or "", []):
            if rc.run.model:
                return rc.run.model.split("@")[0]
    # glso.search.latent_bo loads torch: only to name the shipped model
    from glso.search.latent_bo import shipped_model_path

    path = shipped_model_path()
    return None if path is None else path.name


#: Figures of a group besides the main one: (kind, file suffix, title).
EXTRA_FIGURES = (
    ("ablation", "-ablations", "ablations (the paper's Fig. 5)"),
    ("variant", "-variants", "changed options"),
)


def incumbent_hashes(records: list[Record]) -> list[str | None]:
    """After each counted record, the design hash of the run's best valid design so far (highest
    recorded reward, earliest on ties; None before the first valid one)."""
    out: list[str | None] = []
    best: Record | None = None
    for r in records:
        if not r.counted:
            continue
        if r.valid and r.reward is not None and (best is None or r.reward > best.reward):
            best = r
        out.append(None if best is None else best.design_hash)
    return out


def _check_rescore_options(
    store: Store,
    rescore: list[int] | None,
    fidelity: str | None,
    top: Any,
    runs: Any,
    workers: int,
    at: Any = None,
) -> tuple[str | None, TopSpec, frozenset[int] | None, AtSpec]:
    """The re-scoring options checked before anything is written: (fidelity, TopSpec, run ids,
    checkpoints)."""
    if not rescore:
        named = [
            name
            for name, value in (
                ("rescore_fidelity", fidelity),
                ("rescore_top", top),
                ("rescore_runs", runs),
                ("rescore_at", at),
                ("workers", None if workers == 1 else workers),
            )
            if value is not None
        ]
        if named:
            raise GlsoError(
                f"{', '.join(named)}: apply only with rescore N (N > 0)", field=(*named, "rescore")
            )
        return None, TopSpec(), None, AtSpec()
    if workers < 1:
        raise GlsoError(f"workers {workers}: expected at least 1", field="workers")
    if fidelity is not None:
        try:
            fidelity = get_fidelity(fidelity).name
        except GlsoError as exc:
            raise GlsoError(f"rescore_fidelity: {exc}", field="rescore_fidelity") from None
    spec = top if isinstance(top, TopSpec) else parse_top(top)
    at_spec = at if isinstance(at, AtSpec) else parse_at(at)
    ids = parse_run_ids(runs) if isinstance(runs, str) else (None if runs is None else frozenset(runs))
    if ids is not None:
        known = {r.id for r in store.list_runs()}
        missing = sorted(ids - known)
        if missing:
            raise GlsoError(
                f"rescore_runs: no run {', '.join(map(str, missing[:5]))}"
                f"{' ...' if len(missing) > 5 else ''} in {store.path} (see `glso runs list`)",
                field="rescore_runs",
            )
    return fidelity, spec, ids, at_spec


@dataclass(frozen=True)
class _Rescoring:
    """A report's re-scoring settings, checked (``build_report``): the MPPI ``seeds`` (empty: no
    re-scoring), the episodes' fidelity (None: each run's own), how many designs per run, which runs
    (None: all), threads and workers, the rollout engine's label, the test evaluator and progress."""

    seeds: list[int]
    fidelity: str | None
    top: TopSpec
    run_ids: frozenset[int] | None
    threads: int
    workers: int
    engine: str
    evaluator: Evaluator | None
    progress: Callable[[str], None] | None
    at: AtSpec = field(default_factory=AtSpec)  # checkpoints scored too (glso.report.checkpoints)


def _check_report_options(
    store: Store,
    groups: list[Group],
    reference: str | None,
    threads: int | None,
    rescore: list[int] | None,
    fidelity: str | None,
    top: Any,
    runs: Any,
    workers: int,
    engine: str,
    at: Any = None,
) -> tuple[str, str | None, TopSpec, frozenset[int] | None, AtSpec]:
    """Every option checked before the report directory exists: (engine label, re-scoring
    fidelity, TopSpec, run ids, checkpoints)."""
    if reference is not None:
        known = sorted({name for g in groups for name in g.series})
        if reference not in known:
            raise GlsoError(
                f"reference {reference!r}: no such series in {store.path} (known: {', '.join(known)})",
                field="reference",
            )
    if threads is not None:
        check_threads(threads)
    fidelity, top_spec, run_ids, at_spec = _check_rescore_options(
        store, rescore, fidelity, top, runs, workers, at
    )
    label = parse_engine(engine).label
    if rescore and label != "mujoco":
        engine_device(label)  # a missing engine or device: refused before the report directory exists
    return label, fidelity, top_spec, run_ids, at_spec


def _still_running(groups: list[Group], run_ids: frozenset[int]) -> list[str]:
    """The warning that runs named for re-scoring are still running (and are not re-scored)."""
    running = sorted(
        rc.run.id
        for g in groups
        for runs in g.series.values()
        for rc in runs
        if rc.run.id in run_ids and rc.run.status == "running"
    )
    if not running:
        return []
    return [f"rescore: run(s) {', '.join(map(str, running))} still running: not re-scored"]


def rescore_items(
    rc: RunCurve, k: int, incumbent: RunIncumbent | None = None, at: int | None = None
) -> tuple[list[tuple[RunInfo, int, Record]], dict[int, str]]:
    """What re-scoring scores of a run: its ``k`` best distinct designs (``top_records``), for a run
    with a posterior-mean incumbent that design too (``incumbent_pick``), and with ``at`` K its best
    design after K evaluations (``glso.report.checkpoints.best_at``), each when it is not among the
    others, as (run, rank, record) items (rank: the design's among the run's distinct designs by
    recorded reward); and by rank why each was selected (``Rescored.selected``: ``top``,
    ``incumbent``, ``atK``, joined by ``+``)."""
    items = [(rc.run, rank, record) for rank, record in enumerate(top_records(rc.records, k), 1)]
    why = {rank: "top" for _, rank, _ in items}
    picks = []
    if incumbent is not None:
        picks.append(("incumbent", incumbent_pick(rc.records, incumbent.design_hash)))
    if at is not None and (then := best_at(rc.records, at)) is not None:
        picks.append((f"{AT_TAG}{at}", incumbent_pick(rc.records, then.design_hash)))
    for tag, pick in picks:
        if pick is None:
            continue
        rank, record = pick
        if rank in why:
            why[rank] += f"+{tag}"
        else:
            items.append((rc.run, rank, record))
            why[rank] = tag
    return items, why


def _rescore_group(
    group: Group,
    out: Path,
    ref: str | None,
    how: _Rescoring,
    seed: int,
    warnings: list[str],
    incumbents: dict[int, RunIncumbent] | None = None,
) -> tuple[
    list[Any], list[dict[str, Any]], list[dict[str, Any]], dict[str, list[np.ndarray]], list[dict[str, Any]]
]:
    """Re-score ``group``'s finished runs' best designs (a running run's best design is still
    moving), the posterior-mean incumbents of ``incumbents`` (by run id) and the bests after
    ``how.at``'s checkpoints (``rescore_items``): (the re-scored designs, their table rows, the
    summary rows over the top designs, the re-scored curves, the checkpoints' rows)."""
    items: list[tuple[RunInfo, int, Record]] = []
    why: dict[tuple[int, int], str] = {}
    for runs in group.series.values():
        for rc in runs:
            if rc.run.status == "running" or (how.run_ids is not None and rc.run.id not in how.run_ids):
                continue
            mine, reasons = rescore_items(
                rc, how.top.of(rc.run.method), (incumbents or {}).get(rc.run.id), how.at.of(rc.run.method)
            )
            items += mine
            why.update({(rc.run.id, rank): r for rank, r in reasons.items()})
    done = rescore_designs(
        items,
        how.seeds,
        out / CACHE_NAME,
        fidelity=how.fidelity,
        threads=how.threads,
        workers=how.workers,
        evaluator=how.evaluator,
        progress=how.progress,
        warnings=warnings,
        engine=how.engine,
    )
    for r in done:
        r.selected = why.get((r.run.id, r.rank), "top")
    rows = rescore_rows(group, [r for r in done if r.rank == 1], ref)
    summary = rescore_summary(group, [r for r in done if r.in_top], ref, seed)
    dashed = rescored_curves(
        group, out / CACHE_NAME, how.seeds, how.fidelity, how.threads, how.run_ids, how.engine
    )
    return done, rows, summary, dashed, checkpoint_table(group, done, how, ref, seed)


def checkpoint_table(
    group: Group, done: list[Any], how: _Rescoring, reference: str | None, seed: int = 0
) -> list[dict[str, Any]]:
    """The rows of ``rescore-at.csv`` for ``group`` (``glso.report.checkpoints.checkpoint_rows``):
    from the re-scored designs ``done``, per series and one run per seed, each run's best design's
    re-scored mean and its checkpoint's (the re-scored mean of its best design after K evaluations)."""
    if not how.at:
        return []
    means = {(r.run.id, r.design_hash): r.mean for r in done}
    finals = {r.run.id: r.mean for r in done if r.rank == 1}
    scores: dict[str, dict[int, RunScores]] = {}
    for name, runs in sorted(group.series.items()):
        for s, rc in per_seed([rc for rc in runs if rc.run.id in finals]).items():
            k = how.at.of(rc.run.method)
            then = None if k is None else best_at(rc.records, k)
            value = None if then is None else means.get((rc.run.id, then.design_hash))
            at = {} if value is None else {k: value}
            scores.setdefault(name, {})[s] = RunScores(rc.run.n_counted, finals[rc.run.id], at)
    fid = how.fidelity or group.fidelity
    where = {"task": group.task, "run_fidelity": group.fidelity, "fidelity": fid}
    return checkpoint_rows(where, scores, reference, seed)


def _group_figures(
    group: Group,
    out: Path,
    kinds: dict[str, str],
    ref: str | None,
    colors: Any,
    dashed: dict[str, list[np.ndarray]],
    how: _Rescoring,
) -> dict[str, Path]:
    """``group``'s figures (module docstring), by name: the main one, ablations and variants, every
    proposal counted and, with re-scored curves (``dashed``), recorded against re-scored."""
    figures: dict[str, Path] = {}
    title = f"{group.task} ({group.fidelity} fidelity)"
    main = {n: [rc.curve for rc in runs] for n, runs in group.series.items() if kinds[n] == "main"}
    if not main:  # only variants or ablations: draw them all
        main = {n: [rc.curve for rc in runs] for n, runs in group.series.items()}
    figures[group.name] = plot_best_so_far(main, out / f"{group.name}.png", title=title, colors=colors)
    for kind, suffix, what in EXTRA_FIGURES:
        names = [n for n in sorted(group.series) if kinds[n] == kind]
        if not names or len(names) == len(group.series):
            continue
        shown = ([ref] if ref in group.series and ref not in names else []) + names
        figures[group.name + suffix] = plot_best_so_far(
            {n: [rc.curve for rc in group.series[n]] for n in shown},
            out / f"{group.name}{suffix}.png",
            title=f"{title}: {what}",
            colors=colors,
        )
    figures[group.name + "-proposals"] = plot_best_so_far(
        {n: [rc.proposals for rc in group.series[n]] for n in main},
        out / f"{group.name}-proposals.png",
        title=f"{title}: every proposal counted",
        xlabel="proposals (repeats included, the originals' accounting)",
        colors=colors,
    )
    if any(np.isfinite(c).any() for curves in dashed.values() for c in curves):
        shown = [n for n in sorted(group.series) if n in dashed]
        fid = how.fidelity or group.fidelity
        figures[group.name + "-rescore"] = plot_best_so_far(
            {n: [rc.curve for rc in group.series[n]] for n in shown},
            out / f"{group.name}-rescore.png",
            title=f"{title}: recorded and re-scored at {fid}",
            colors=colors,
            dashed={n: dashed[n] for n in shown},
            dashed_label=f"re-scored ({fid}, {len(how.seeds)} seeds)",
        )
    return figures


def _best_of(runs: list[RunCurve]) -> RunCurve | None:
    """The run whose best design is the best of ``runs`` (valid first, then reward; the first on ties)."""
    found = [rc for rc in runs if rc.best is not None]
    return max(found, key=lambda rc: (rc.best.valid, rc.best.reward)) if found else None


def _best_files(store: Store, group: Group, out: Path, video: bool, image: bool) -> dict[str, Any] | None:
    """The files of ``group``'s best design over all its runs (``best/<group>/``), or None."""
    top = _best_of([rc for runs in group.series.values() for rc in runs])
    if top is None:
        return None
    folder = out / "best" / group.name
    files = best_design_files(store, top.run, folder, video=video, image=image, record=top.best)
    files["run"] = top.run
    return files


def _series_best_files(store: Store, group: Group, out: Path, image: bool) -> dict[str, dict[str, Any]]:
    """The files of each series' best design (``best/<group>/series/<slug>/``), by series."""
    found: dict[str, dict[str, Any]] = {}
    slugs: set[str] = set()
    for name, runs in sorted(group.series.items()):
        pick = _best_of(runs)
        if pick is None:
            continue
        slug = series_slug(name)
        while slug in slugs:  # two names that differ only in replaced characters
            slug += "_"
        slugs.add(slug)
        folder = out / "best" / group.name / "series" / slug
        files = best_design_files(store, pick.run, folder, video=False, image=image, record=pick.best)
        files["run"] = pick.run
        found[name] = files
    return found


def _write_evaluations(path: Path, groups: list[Group]) -> None:
    """``evaluations.csv`` (``EVALUATION_COLUMNS``): every counted evaluation behind the curves."""
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(EVALUATION_COLUMNS)
        for group in groups:
            for name, runs in sorted(group.series.items()):
                for rc in runs:
                    for i, rec in enumerate(rc.counted):
                        where = (group.task, group.fidelity, name, rc.run.seed, rc.run.id, i + 1)
                        what = (_csv(rec.reward), int(bool(rec.valid)), _csv(float(rc.curve[i])))
                        writer.writerow([*where, *what, rec.design_hash])


def _write_summary(path: Path, all_rows: list[dict[str, Any]], every: tuple[int, ...]) -> None:
    """``summary.csv``: the table of every series' best at the evaluation counts ``every``."""
    with path.open("w", newline="") as fh:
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
                "reference",
                "evals_to_reference_median",
                "seeds_reaching_reference",
            ]
        )
        for row in all_rows:
            writer.writerow(
                [row["task"], row["fidelity"], row["series"], row["seeds"]]
                + [_fmt(float(np.mean(row[f"at_{b}"])), 6) if row.get(f"at_{b}") else "" for b in every]
                + [_fmt(float(np.mean(row["final"])), 6) if row["final"] else ""]
                + [row["anytime_at"] or "", _fmt(float(np.mean(row["anytime"])), 6) if row["anytime"] else ""]
                + _reach_csv(row)
                + [row["reference"] or ""]
                + _reach_csv(row, "to_reference")
            )


def _write_rescore_files(
    out: Path,
    groups: list[Group],
    rescored: dict[str, list[Any]],
    again_summary: dict[str, list[dict[str, Any]]],
    threads: int,
) -> None:
    """``rescore.csv`` (each run's best design), ``rescore-episodes.csv`` and ``rescore-summary.csv``."""
    with (out / "rescore.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(RESCORE_COLUMNS)
        for group in groups:
            for r in rescored.get(group.name, []):
                if r.rank != 1:
                    continue
                cells = [_csv(r.recorded), _csv(r.mean), _csv(r.std), len(r.valid), len(r.rewards)]
                where = [group.task, group.fidelity, r.run.series, r.run.seed, r.run.id, r.design_hash]
                writer.writerow([*where, *cells])
    every_item = [r for g in groups for r in rescored.get(g.name, [])]
    every_item.sort(key=lambda r: (r.run.task, r.run.fidelity, r.run.series, r.run.seed, r.run.id, r.rank))
    _write_csv(out / "rescore-episodes.csv", EPISODE_COLUMNS, episode_rows(every_item, threads))
    summary_rows = [row for g in groups for row in again_summary.get(g.name, [])]
    _write_csv(
        out / "rescore-summary.csv",
        RESCORE_SUMMARY_COLUMNS,
        [[_csv_cell(row.get(c)) for c in RESCORE_SUMMARY_COLUMNS] for row in summary_rows],
    )


def build_report(
    store: Store,
    out_dir: str | Path,
    *,
    video: bool = True,
    image: bool = True,
    budgets: tuple[int, ...] | None = DEFAULT_BUDGETS,
    reference: str | None = None,
    series_designs: bool = True,
    rescore: list[int] | None = None,
    threads: int | None = None,
    evaluator: Evaluator | None = None,
    progress: Callable[[str], None] | None = None,
    rescore_fidelity: str | None = None,
    rescore_top: Any = None,
    rescore_runs: Any = None,
    workers: int = 1,
    seed: int = 0,
    engine: str = "mujoco",
    rescore_at: Any = None,
) -> ReportResult:
    """Write the report (module docstring) into ``out_dir``; ``reference`` names the series of the
    head-to-head tables and paired statistics (default: ``default_reference``); ``budgets`` None
    chooses each task's table columns and statistics checkpoints from its runs' budgets
    (``auto_budgets``); ``seed`` seeds the bootstrap. ``rescore`` (MPPI seeds) scores finished runs'
    best designs again with those seeds (``glso.report.rescore``): ``rescore_top`` (K, or a
    ``TopSpec`` / ``METHOD=K,...,default=K`` text) best distinct designs per run, at
    ``rescore_fidelity`` (None: each run's own), only the runs ``rescore_runs`` names (ids or a text
    like ``3,5-9``; None: all), ``workers`` episodes at a time with ``threads`` MPPI threads each
    (default 1) on the rollout engine ``engine`` (``glso.sim.engines``; part of the episodes' cache
    key unless it is the default ``mujoco``), ``evaluator`` for tests, ``progress`` called with a
    line per new episode; adds its
    tables, ``rescore.csv``, ``rescore-episodes.csv``, ``rescore-summary.csv`` and a figure, and
    scores the posterior-mean incumbents of ``incumbents.csv`` too (``rescore_items``); with
    ``rescore_at`` (K, or ``METHOD=K,...``: ``glso.report.checkpoints``) each run's best design after
    K evaluations too, summarised in ``rescore-at.csv`` and its table."""
    out = Path(out_dir)
    groups = collect(store)
    engine, rescore_fidelity, top_spec, run_ids, at_spec = _check_report_options(
        store, groups, reference, threads, rescore, rescore_fidelity, rescore_top, rescore_runs, workers,
        engine, rescore_at,
    )  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    how = _Rescoring(
        list(rescore or []),
        rescore_fidelity,
        top_spec,
        run_ids,
        1 if threads is None else int(threads),
        workers,
        engine,
        evaluator,
        progress,
        at_spec,
    )
    figures: dict[str, Path] = {}
    best_files: dict[str, dict[str, Any]] = {}
    warnings: list[str] = [] if run_ids is None else _still_running(groups, run_ids)
    all_rows: list[dict[str, Any]] = []
    duels: dict[str, list[dict[str, Any]]] = {}
    series_best: dict[str, dict[str, dict[str, Any]]] = {}
    rescored: dict[str, list[Any]] = {}
    again_rows: dict[str, list[dict[str, Any]]] = {}
    again_summary: dict[str, list[dict[str, Any]]] = {}
    at_rows: dict[str, list[dict[str, Any]]] = {}
    stats: dict[str, tuple[list[dict[str, Any]], list[dict[str, Any]]]] = {}
    incumbents = {
        rc.run.id: found
        for g in groups
        for runs in g.series.values()
        for rc in runs
        if (found := run_incumbent(rc.run, rc.records)) is not None
    }
    columns = {g.name: budgets if budgets is not None else auto_budgets(g) for g in groups}
    every = tuple(sorted({b for cols in columns.values() for b in cols}))  # summary.csv: all, everywhere
    kinds = series_kinds(groups, _default_model(groups, reference))
    colors = series_colors(
        [
            (name, runs[0].run.method if kinds[name] == "main" else None)
            for g in groups
            for name, runs in g.series.items()
        ]
    )
    for group in groups:
        ref = reference if reference is not None else default_reference(group)
        if ref is not None:
            duels[group.name] = head_to_head(group, ref)
        stats[group.name] = statistics_rows(group, columns[group.name], ref, seed)
        dashed: dict[str, list[np.ndarray]] = {}
        if rescore:
            done, rows, summary, dashed, at_rows[group.name] = _rescore_group(
                group, out, ref, how, seed, warnings, incumbents
            )
            rescored[group.name], again_rows[group.name], again_summary[group.name] = done, rows, summary
        figures.update(_group_figures(group, out, kinds, ref, colors, dashed, how))
        all_rows.extend(table_rows(group, every, ref))
        files = _best_files(store, group, out, video, image)
        if files is not None:
            best_files[group.name] = files
            warnings.extend(f"{group.name}: {w}" for w in files.get("warnings", []))
        mine = _series_best_files(store, group, out, image) if series_designs else {}
        if mine:
            series_best[group.name] = mine
    _write_evaluations(out / "evaluations.csv", groups)
    summary_csv = out / "summary.csv"
    _write_summary(summary_csv, all_rows, every)
    _write_statistics(out, stats, seed)
    if rescore:
        _write_rescore_files(out, groups, rescored, again_summary, how.threads)
    if rescore and at_spec:
        every_at = [row for g in groups for row in at_rows.get(g.name, [])]
        _write_csv(
            out / "rescore-at.csv",
            CHECKPOINT_COLUMNS,
            [[_csv_cell(row.get(c)) for c in CHECKPOINT_COLUMNS] for row in every_at],
        )
    every_rescored = [r for g in groups for r in rescored.get(g.name, [])] if rescore else None
    found = sorted(incumbents.values(), key=lambda f: (f.run.task, f.run.fidelity, f.run.series, f.run.id))
    incumbents_csv = write_incumbents(out / "incumbents.csv", found, every_rescored)
    markdown = out / "report.md"
    text = _markdown(store, out, groups, all_rows, figures, best_files, columns, warnings, duels, series_best)
    text = _with_statistics(text, groups, stats, seed)
    if rescore:
        text = _with_rescore(text, groups, again_rows, rescore, rescore_fidelity, again_summary, top_spec)
        text = _with_checkpoints(text, groups, at_rows, rescore, at_spec)
    text = _with_incumbents(text, groups, found, every_rescored, list(rescore or []), rescore_fidelity)
    markdown.write_text(text)
    tables = {}
    for group in groups:
        mine_rows = [r for r in all_rows if r["task"] == group.task and r["fidelity"] == group.fidelity]
        tables[group.name] = curve_table_markdown(mine_rows, columns[group.name]) + head_to_head_markdown(
            duels.get(group.name, [])
        )
    index = write_index(store, out, groups, tables, figures, best_files, warnings, series_best)
    return ReportResult(
        out, markdown, figures, summary_csv, best_files, groups, warnings, duels, series_best, index,
        incumbents_csv,
    )  # fmt: skip


#: Columns of ``rescore-summary.csv``: per task and series, the re-scored designs over its runs.
RESCORE_SUMMARY_COLUMNS = (
    "task",
    "run_fidelity",
    "series",
    "fidelity",
    "runs",
    "top",
    "recorded_mean",
    "recorded_ci_low",
    "recorded_ci_high",
    "again_mean",
    "again_ci_low",
    "again_ci_high",
    "best_of_top_mean",
    "best_of_top_ci_low",
    "best_of_top_ci_high",
    "order_recorded",
    "order_again",
    "reference",
    "pairs",
    "mean_difference",
    "difference_ci_low",
    "difference_ci_high",
    "wins",
    "ties",
    "losses",
    "sign_p",
    "permutation_p",
    "sign_p_other",
    "permutation_p_other",
)


def rescore_summary(
    group: Group, rescored: list[Any], reference: str | None, seed: int = 0
) -> list[dict[str, Any]]:
    """Per series of ``group``, over one run per seed (``per_seed``) whose best design has a valid
    re-scored episode: the recorded best, the best design's re-scored mean (``again``) and the best
    re-scored mean among each run's re-scored designs (``best_of_top``; the same as ``again`` when
    one design per run was scored), each with its bootstrap 95% interval over the runs; the series'
    order (1 = highest mean) on the recorded bests and on ``again``; and, against ``reference``,
    ``again`` paired by seed (``glso.report.statistics.paired``; a pair needs both runs to have made
    the same number of counted evaluations, as in ``rescore_rows``)."""
    by_run: dict[int, list[Any]] = {}
    for r in rescored:
        by_run.setdefault(r.run.id, []).append(r)
    rows: list[dict[str, Any]] = []
    values: dict[str, dict[int, float]] = {}
    counted: dict[str, dict[int, int]] = {}
    for name, runs in sorted(group.series.items()):
        recorded, again, best_of = {}, {}, {}
        top = 0
        for s, rc in per_seed([rc for rc in runs if rc.run.id in by_run]).items():
            counted.setdefault(name, {})[s] = rc.run.n_counted
            mine = sorted(by_run[rc.run.id], key=lambda r: r.rank)
            if mine[0].rank != 1 or mine[0].mean is None:
                continue
            top = max(top, len(mine))
            recorded[s], again[s] = mine[0].recorded, mine[0].mean
            best_of[s] = max(r.mean for r in mine if r.mean is not None)
        if not again:
            continue
        values[name] = again
        row: dict[str, Any] = {
            "task": group.task,
            "run_fidelity": group.fidelity,
            "series": name,
            "fidelity": mine[0].fidelity or group.fidelity,
            "runs": len(again),
            "top": top,
        }
        for key, data in (("recorded", recorded), ("again", again), ("best_of_top", best_of)):
            summary = summarise(list(data.values()), rng_for(seed, f"{group.name}/rescore/{key}/{name}"))
            row[f"{key}_mean"] = summary.mean
            row[f"{key}_ci_low"], row[f"{key}_ci_high"] = summary.interval or (None, None)
        rows.append(row)
    for key, column in (("recorded_mean", "order_recorded"), ("again_mean", "order_again")):
        for i, row in enumerate(sorted(rows, key=lambda r: -r[key]), 1):
            row[column] = i
    for row in rows:
        row["reference"] = reference
        if reference is None or reference not in values or row["series"] == reference:
            continue
        name = row["series"]
        same = {s for s, n in counted[name].items() if counted[reference].get(s) == n}
        result = paired(
            {s: v for s, v in values[reference].items() if s in same},
            {s: v for s, v in values[name].items() if s in same},
            rng_for(seed, f"{group.name}/rescore/{name}"),
        ).to_dict()
        row["pairs"] = result["pairs"]
        row["mean_difference"] = result["mean_difference"]
        row["difference_ci_low"], row["difference_ci_high"] = result["ci_low"], result["ci_high"]
        tests = ("sign_p", "permutation_p", "sign_p_other", "permutation_p_other")
        for key in ("wins", "ties", "losses", *tests):
            row[key] = result[key]
    return rows


def rescored_curves(
    group: Group,
    cache_path: Path,
    seeds: list[int],
    fidelity: str | None,
    threads: int,
    run_ids: frozenset[int] | None = None,
    engine: str = "mujoco",
) -> dict[str, list[np.ndarray]]:
    """Per series, each finished run's re-scored curve: after each counted evaluation, the mean of
    the cached episodes (``seeds``, at ``fidelity`` or the run's) of the run's best valid design so
    far (``incumbent_hashes``); NaN where that design has not been scored with every seed (or none
    of its episodes was valid). Series without any value are left out."""
    cache = load_episodes(cache_path)
    out: dict[str, list[np.ndarray]] = {}
    for name, runs in group.series.items():
        curves = []
        for rc in runs:
            if rc.run.status == "running" or (run_ids is not None and rc.run.id not in run_ids):
                continue
            means: dict[str, float] = {}
            curve = np.full(len(rc.curve), np.nan)
            for i, digest in enumerate(incumbent_hashes(rc.records)):
                if digest is None:
                    continue
                if digest not in means:
                    fid = fidelity or rc.run.fidelity
                    version = mujoco_version(run_sim_version(rc.run), engine)
                    got = cached_rewards(cache, rc.run, digest, seeds, fid, threads, version)
                    valid = [v for v in (got or []) if v is not None]
                    means[digest] = float(np.mean(valid)) if got is not None and valid else float("nan")
                curve[i] = means[digest]
            if np.isfinite(curve).any():
                curves.append(curve)
        if curves:
            out[name] = curves
    return out


#: Columns of ``statistics.csv``: each series' mean best at each checkpoint, with its interval.
STATISTICS_COLUMNS = (
    "task",
    "fidelity",
    "accounting",
    "at",
    "series",
    "seeds",
    "n",
    "mean",
    "ci_low",
    "ci_high",
)
#: Columns of ``paired.csv``: the reference against each series at each checkpoint, by seed.
PAIRED_COLUMNS = ("task", "fidelity", "accounting", "at", "reference", "series", *PAIRED_FIELDS)


def _csv_cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return _csv(value)
    if isinstance(value, list):
        return " ".join(map(str, value))
    return value


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[list[Any]]) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(rows)


def _write_statistics(
    out: Path, stats: dict[str, tuple[list[dict[str, Any]], list[dict[str, Any]]]], seed: int
) -> None:
    """``statistics.csv``, ``paired.csv`` and both in ``statistics.json``."""
    means = [row for rows, _ in stats.values() for row in rows]
    pairs = [row for _, rows in stats.values() for row in rows]
    _write_csv(
        out / "statistics.csv",
        STATISTICS_COLUMNS,
        [[_csv_cell(r[c]) for c in STATISTICS_COLUMNS] for r in means],
    )
    _write_csv(out / "paired.csv", PAIRED_COLUMNS, [[_csv_cell(r[c]) for c in PAIRED_COLUMNS] for r in pairs])
    meta = {
        "bootstrap": {"kind": "percentile", "level": 0.95, "resamples": RESAMPLES, "seed": seed},
        "tests": {
            "sign": "exact one-sided binomial tail, zero differences left out",
            "permutation": f"one-sided paired sign-flip, exact up to {EXACT_LIMIT} pairs",
            "differences": "reference - series",
        },
        "accountings": {name: what for name, _, what in ACCOUNTINGS},
    }
    (out / "statistics.json").write_text(
        json.dumps({**meta, "means": means, "paired": pairs}, indent=1) + "\n"
    )


def _reached(row: dict[str, Any], key: str = "to_random") -> list[int]:
    return [v for v in row[key] if v is not None]


def _reach_csv(row: dict[str, Any], key: str = "to_random") -> list[Any]:
    if not row[key]:
        return ["", ""]
    hits = _reached(row, key)
    return [f"{np.median(hits):g}" if hits else "", len(hits)]


def _reach_cell(row: dict[str, Any], key: str = "to_random") -> str:
    if not row[key]:
        return "-"
    hits = _reached(row, key)
    median = f"{np.median(hits):g}" if hits else "-"
    return f"{median} ({len(hits)}/{len(row[key])})"


def _csv(x: float | None) -> str:
    """A number for a CSV cell; empty when missing (as in summary.csv)."""
    return "" if x is None or not np.isfinite(x) else f"{x:.6f}"


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def md(text: Any) -> str:
    """``text`` safe in Markdown prose and table cells: brackets (``glso[default_vae.pt](init=20)``
    would otherwise render as a link), pipes, asterisks, backticks and angle brackets escaped."""
    out = str(text).replace("\\", "\\\\")
    for c in "[]|*`<>":
        out = out.replace(c, "\\" + c)
    return out


def _insert_before(text: str, group: Group, block: str, markers: tuple[str, ...]) -> str:
    """``text`` with ``block`` inserted in ``group``'s section before the first of ``markers`` found
    there (or at the section's end)."""
    sections = text.split("\n## ")
    head = f"{group.task} ({group.fidelity} fidelity)"
    for i, sec in enumerate(sections):
        if sec.startswith(head + "\n"):
            at = next((sec.find(m) for m in markers if sec.find(m) >= 0), -1)
            sections[i] = sec + "\n" + block if at < 0 else sec[:at] + block + sec[at:]
    return "\n## ".join(sections)


def _ci(summary_mean: float | None, lo: float | None, hi: float | None, n: int | None = None) -> str:
    if summary_mean is None:
        return "-"
    text = _fmt(summary_mean)
    if lo is not None and hi is not None:
        text += f" [{lo:.4f}, {hi:.4f}]"
    return text + (f" ({n})" if n is not None else "")


def _p(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def statistics_markdown(
    group: Group, means: list[dict[str, Any]], pairs: list[dict[str, Any]], seed: int
) -> list[str]:
    """The lines of a group's statistics section (``statistics_rows``' rows)."""
    if not means:
        return []
    checkpoints = sorted({r["at"] for r in means})
    lines = [
        "Statistics: the mean best reward after n evaluations over the seeds that reached n (one run "
        f"per seed), with a percentile bootstrap 95% interval ({RESAMPLES} resamples, seed {seed}; "
        "none for one seed; with 2 or 3 seeds it is the range of the seeds, which covers the method's mean "
        "far less often than 95%) and "
        "the seeds counted in (parentheses), under both budget accountings: evaluations with repeats "
        "free (the budget these runs were given) and every proposal counted, repeats included (the "
        "originals' accounting; resampled invalid designs count in neither). Also in statistics.csv, "
        "paired.csv and statistics.json.",
        "",
    ]
    for accounting, _, what in ACCOUNTINGS:
        rows = [r for r in means if r["accounting"] == accounting]
        lines += [
            f"Mean best, {what}:",
            "",
            "| series | seeds | " + " | ".join(f"{n}" for n in checkpoints) + " |",
            "|---|---|" + "---|" * len(checkpoints),
        ]
        for name in sorted({r["series"] for r in rows}):
            cells = {r["at"]: r for r in rows if r["series"] == name}
            seeds = next(iter(cells.values()))["seeds"]
            shown = " | ".join(
                _ci(cells[n]["mean"], cells[n]["ci_low"], cells[n]["ci_high"], cells[n]["n"])
                for n in checkpoints
            )
            lines.append(f"| {md(name)} | {seeds} | {shown} |")
        lines.append("")
        mine = [r for r in pairs if r["accounting"] == accounting]
        if mine:
            ref = mine[0]["reference"]
            lines += [
                f"Paired by seed, {what}: {md(ref)} - series after the evaluations shown, the mean "
                "difference with its bootstrap 95% interval, wins / ties / losses of the reference, and "
                "the exact one-sided sign test p and paired permutation p of each direction (reference "
                "higher / series higher; exact; with n pairs none can be below 2^-n: 0.125 for 3; per "
                "comparison, not corrected for the many in this report).",
                "",
                "| series | at evals | pairs | mean difference [95% CI] | w/t/l "
                "| sign p (ref / series higher) | permutation p (ref / series higher) |",
                "|---|---|---|---|---|---|---|",
            ]
            for r in mine:
                sampled = "" if r["permutation_exact"] else " (sampled)"
                perm = f"{_p(r['permutation_p'])} / {_p(r['permutation_p_other'])}{sampled}"
                lines.append(
                    f"| {md(r['series'])} | {r['at']} | {r['pairs']} "
                    f"| {_ci(r['mean_difference'], r['ci_low'], r['ci_high'])} "
                    f"| {r['wins']}/{r['ties']}/{r['losses']} | {_p(r['sign_p'])} / {_p(r['sign_p_other'])} "
                    f"| {perm} |"
                )
            lines.append("")
    return lines


def _with_statistics(
    text: str,
    groups: list[Group],
    stats: dict[str, tuple[list[dict[str, Any]], list[dict[str, Any]]]],
    seed: int,
) -> str:
    for group in groups:
        means, pairs = stats.get(group.name, ([], []))
        lines = statistics_markdown(group, means, pairs, seed)
        if lines:
            text = _insert_before(
                text, group, "\n".join(lines) + "\n", ("Best design: ", "Best design of each")
            )
    return text


def _with_rescore(
    text: str,
    groups: list[Group],
    again_rows: dict[str, list[dict[str, Any]]],
    seeds: list[int],
    fidelity: str | None = None,
    summary: dict[str, list[dict[str, Any]]] | None = None,
    top: Any = None,
) -> str:
    """``text`` with each task's re-scored tables inserted before that task's head-to-head table
    (or before its statistics, or at the end of the task's section)."""
    for group in groups:
        rows = [r for r in again_rows.get(group.name, []) if r["runs"] or r["no_valid"]]
        if not rows:  # no finished run on this task yet
            continue
        fid = fidelity or group.fidelity
        ref = rows[0]["reference"]
        if ref is not None and not any(r["series"] == ref for r in rows):
            ref = None  # the reference has no run on this task
        table = [
            "Best designs scored again: each finished run's best design evaluated with "
            f"{len(seeds)} other MPPI seeds ({', '.join(map(str, seeds))}) at {fid} fidelity; recorded = "
            f"the run's best reward (one episode at {group.fidelity}, the maximum of the search), again = "
            "the mean of the new valid episodes; cells: mean [min, max] over the runs with a valid new "
            "episode (runs with none: counted under invalid). "
            + (
                f"Against {md(ref)}: the re-scored means of runs paired by seed at the same evaluation "
                f"count (wins / ties / losses of {md(ref)}; difference = {md(ref)} - other)."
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
                f"| {md(row['series'])} | {row['runs']} | {_cell(row['recorded'])} | {_cell(row['again'])} "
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
        table.append("")
        mine = (summary or {}).get(group.name, [])
        if mine:
            order_holds = [r["series"] for r in sorted(mine, key=lambda r: r["order_recorded"])] == [
                r["series"] for r in sorted(mine, key=lambda r: r["order_again"])
            ]
            table += [
                f"Re-scored at {fid}, with intervals (one run per seed; designs per run: "
                f"--rescore-top {top if top is not None else 1}): the recorded best, its design's mean "
                f"over the {len(seeds)} new episodes (again) and the best such mean among each run's "
                "re-scored designs (best of top), each as the mean over the runs with a percentile "
                "bootstrap 95% interval; the series' order on each (1 = highest); against the "
                "reference, again paired by seed at equal evaluation counts (reference - series, exact "
                "one-sided sign and permutation p, reference higher / series higher). Best of top is "
                "the highest of a run's re-scored means, so it grows with the designs scored per run: "
                "compare it only between series with the same --rescore-top. The order of the series "
                "on the recorded bests "
                + ("holds" if order_holds else "does not hold")
                + f" on the re-scored means at {fid}.",
                "",
                "| series | runs | recorded best [95% CI] | again [95% CI] | best of top [95% CI] "
                "| order recorded / again | pairs | difference [95% CI] | w/t/l | sign p | permutation p |",
                "|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for r in sorted(mine, key=lambda r: r["order_again"]):
                paired_cells = "- | - | - | - | -"
                if r.get("pairs"):
                    diff = _ci(r["mean_difference"], r["difference_ci_low"], r["difference_ci_high"])
                    wtl = f"{r['wins']}/{r['ties']}/{r['losses']}"
                    paired_cells = (
                        f"{r['pairs']} | {diff} | {wtl} | {_p(r['sign_p'])} / {_p(r['sign_p_other'])} "
                        f"| {_p(r['permutation_p'])} / {_p(r['permutation_p_other'])}"
                    )
                table.append(
                    f"| {md(r['series'])} | {r['runs']} "
                    f"| {_ci(r['recorded_mean'], r['recorded_ci_low'], r['recorded_ci_high'])} "
                    f"| {_ci(r['again_mean'], r['again_ci_low'], r['again_ci_high'])} "
                    f"| {_ci(r['best_of_top_mean'], r['best_of_top_ci_low'], r['best_of_top_ci_high'])} "
                    f"| {r['order_recorded']} / {r['order_again']} | {paired_cells} |"
                )
            table.append("")
        block = "\n".join(table) + "\n"
        text = _insert_before(text, group, block, ("Head to head: ", "Statistics: ", "Best design: "))
    return text


def _with_checkpoints(
    text: str,
    groups: list[Group],
    at_rows: dict[str, list[dict[str, Any]]],
    seeds: list[int],
    spec: AtSpec,
) -> str:
    """``text`` with each task's table of re-scored bests after K evaluations (``checkpoint_table``)
    inserted before its head-to-head table (or its statistics, or at the end of its section)."""
    for group in groups:
        rows = at_rows.get(group.name, [])
        if not rows:
            continue
        fid, ref = rows[0]["fidelity"], rows[0]["reference"]
        if ref is not None and not any(r.get("same_pairs") is not None for r in rows):
            ref = None  # no series was paired with it
        table = [
            f"Best designs after K evaluations, scored again (--rescore-at {spec}): each finished run's "
            "best design among its first K evaluations (what it would have returned with a budget of K) "
            f"evaluated with the same {len(seeds)} MPPI seeds at {fid}; the mean over the runs (one per "
            "seed) with a percentile bootstrap 95% interval."
            + (
                f" Against {md(ref)}, paired by seed: {md(ref)} after K minus the series after K, and "
                f"{md(ref)}'s final best (its best design, re-scored) minus the series after K; at or "
                f"below 0, the series reached {md(ref)}'s final result within K evaluations (w/t/l of "
                f"{md(ref)}; exact one-sided sign and permutation p, {md(ref)} higher / series higher)."
                if ref
                else ""
            ),
            "",
            "| series | K | runs | re-scored best after K [95% CI] |"
            + (
                f" {md(ref)} after K - series [95% CI] | w/t/l | sign p | permutation p "
                f"| {md(ref)} final - series after K [95% CI] | w/t/l | sign p | permutation p |"
                if ref
                else ""
            ),
            "|---|---|---|---|" + ("---|---|---|---|---|---|---|---|" if ref else ""),
        ]
        for r in sorted(rows, key=lambda r: (r["at"], -(r["mean"] if r["mean"] is not None else -np.inf))):
            mean = _ci(r["mean"], r["ci_low"], r["ci_high"])
            line = f"| {md(r['series'])} | {r['at']} | {r['runs']} | {mean} |"
            if ref:
                for kind in ("same", "final"):
                    if not r.get(f"{kind}_pairs"):
                        line += " - | - | - | - |"
                        continue
                    diff = _ci(r[f"{kind}_mean_difference"], r[f"{kind}_ci_low"], r[f"{kind}_ci_high"])
                    wtl = f"{r[f'{kind}_wins']}/{r[f'{kind}_ties']}/{r[f'{kind}_losses']}"
                    line += (
                        f" {diff} ({r[f'{kind}_pairs']}) | {wtl} "
                        f"| {_p(r[f'{kind}_sign_p'])} / {_p(r[f'{kind}_sign_p_other'])} "
                        f"| {_p(r[f'{kind}_permutation_p'])} / {_p(r[f'{kind}_permutation_p_other'])} |"
                    )
            table.append(line)
        block = "\n".join(table) + "\n\n"
        text = _insert_before(text, group, block, ("Head to head: ", "Statistics: ", "Best design: "))
    return text


def incumbents_markdown(
    found: list[RunIncumbent], rescored: list[Any] | None, seeds: list[int], fidelity: str
) -> list[str]:
    """The lines of a group's incumbents table (``found``: its runs with a posterior-mean incumbent,
    ``glso.report.incumbents``; ``rescored``: the report's re-scored designs, None without
    re-scoring, at ``fidelity``); none without runs."""
    if not found:
        return []
    again = rescored is not None
    lines = [
        "Incumbents by posterior mean: each run whose records carry one (a noise-aware method's best "
        "estimate, e.g. glso-turbo's), its recorded best (the maximum of its noisy scores, one MPPI "
        "episode each) beside its incumbent, the evaluated design with the highest GP posterior mean "
        "as of the run's last record that carries one (mean and sd of its score; step of the design's "
        "first evaluation)"
        + (
            f"; each design scored again with {len(seeds)} other MPPI seeds at {fidelity} (mean of the "
            "valid new episodes (valid / all); '-': not scored, e.g. a running run)"
            if again
            else ""
        )
        + ". Also in incumbents.csv.",
        "",
        "| series | run (seed) | evaluations | best observed | its design | incumbent mean | sd "
        "| its design (step) |" + (" best observed again | incumbent again |" if again else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|---|" if again else ""),
    ]
    for f in found:
        best = f.best_observed
        step = "-" if f.step is None else str(f.step)
        line = (
            f"| {md(f.run.series)} | {f.run.id} ({f.run.seed}) | {f.evaluations} "
            f"| {_fmt(None if best is None else best.reward)} "
            f"| {'-' if best is None else f'`{best.design_hash}`'} | {_fmt(f.mean)} | {_fmt(f.sd)} "
            f"| `{f.design_hash}` ({step}) |"
        )
        if again:
            cells = []
            for item in rescored_of(f, rescored or []):
                if item is None:
                    cells.append("-")
                else:
                    cells.append(f"{_fmt(item.mean)} ({len(item.valid)}/{len(item.rewards)})")
            line += f" {cells[0]} | {cells[1]} |"
        lines.append(line)
    return [*lines, ""]


def _with_incumbents(
    text: str,
    groups: list[Group],
    found: list[RunIncumbent],
    rescored: list[Any] | None,
    seeds: list[int],
    fidelity: str | None,
) -> str:
    """``text`` with each task's incumbents table (``incumbents_markdown``) inserted before its best
    design (after its other tables), for the tasks with such runs."""
    for group in groups:
        mine = [f for f in found if (f.run.task, f.run.fidelity) == (group.task, group.fidelity)]
        lines = incumbents_markdown(mine, rescored, seeds, fidelity or group.fidelity)
        if lines:
            text = _insert_before(
                text, group, "\n".join(lines) + "\n", ("Best design: ", "Best design of each")
            )
    return text


def curve_table_markdown(rows: list[dict[str, Any]], budgets: tuple[int, ...]) -> list[str]:
    """The lines of a group's best-reward table (``table_rows``' rows of one group, columns at
    ``budgets``), with the note on its evals-to-random column; ends with a blank line."""
    horizon = rows[0]["anytime_at"] if rows else None
    target = rows[0]["random_level"] if rows else None
    header = "| series | seeds | " + " | ".join(f"{b} evals" for b in budgets) + " | final (evals) |"
    header += f" anytime, 1-{horizon} |" if horizon else ""
    header += " evals to random's best |" if target else ""
    bar = rows[0]["reference_level"] if rows else None
    header += f" evals to {md(rows[0]['reference'])}'s best |" if bar else ""
    extra = (1 if horizon else 0) + (1 if target else 0) + (1 if bar else 0)
    lines = [header, "|" + "---|" * (len(budgets) + 3 + extra)]
    for row in rows:
        evals = "/".join(str(e) for e in row["evaluations"])
        cells = " | ".join(_cell(row[f"at_{b}"]) for b in budgets)
        line = f"| {md(row['series'])} | {row['seeds']} | {cells} | {_cell(row['final'])} ({evals}) |"
        line += f" {_cell(row['anytime'])} |" if horizon else ""
        line += f" {_reach_cell(row)} |" if target else ""
        line += f" {_reach_cell(row, 'to_reference')} |" if bar else ""
        lines.append(line)
    if target:
        lines += [
            "",
            f"Evals to random's best: the evaluations each seed needed to reach {target[0]:.4f}, random "
            f"search's best after {target[1]} evaluations (mean over its seeds; it moves while a random "
            "run is unfinished): the median over the seeds that reached it (seeds that did / all seeds).",
        ]
    if bar:
        lines += [
            "",
            f"Evals to {md(rows[0]['reference'])}'s best: the same against {bar[0]:.4f}, that series' best "
            f"after {bar[1]} evaluations (recorded rewards, mean over its seeds).",
        ]
    return [*lines, ""]


def head_to_head_markdown(duels: list[dict[str, Any]]) -> list[str]:
    """The lines of a group's head-to-head table (``head_to_head``'s rows); none without rows."""
    if not duels:
        return []
    lines = [
        f"Head to head: {md(duels[0]['reference'])} against each series, seed by seed at the evaluation "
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
            f"| {md(d['series'])} | {d['seeds']} | {at} | {d['wins']} | {d['ties']} | {d['losses']} "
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
        "min-max over seeds as a band, each series over its longest seed: where a seed ends (an "
        "unfinished or stalled run) it drops out, so the mean after that is over fewer seeds (the legend "
        "gives the seeds' lengths where they differ). Each series has one colour in every figure; the "
        "dashed grey line is 4.0, the reward of a design that stands still. The ablations (a method with "
        "another model than the reference's: the paper's Fig. 5) and series with changed options have "
        "figures of their own beside the reference; a second figure counts every proposal, repeats "
        "included (the originals' accounting). Table cells: mean [min, max] of the best reward after "
        "that many evaluations over the seeds that reached it; '-' where no seed did. Anytime: the best "
        "reward so far averaged over evaluations 1 to N (the area under the curve over N), over the "
        "seeds that reached N; it rewards finding good designs early as well as finding them.",
        "",
    ]
    if not groups:
        lines += ["No run has any evaluation yet.", ""]
    for group in groups:
        lines += [f"## {group.task} ({group.fidelity} fidelity)", ""]
        lines += [f"![best so far on {group.task}]({_rel(figures[group.name], out)})", ""]
        for suffix, what in (
            ("-ablations", "ablations"),
            ("-variants", "changed options"),
            ("-proposals", "every proposal counted"),
            ("-rescore", "recorded and re-scored"),
        ):
            if group.name + suffix in figures:
                lines += [f"![{what} on {group.task}]({_rel(figures[group.name + suffix], out)})", ""]
        mine = [r for r in rows if r["task"] == group.task and r["fidelity"] == group.fidelity]
        lines += curve_table_markdown(mine, columns[group.name])
        lines += head_to_head_markdown(duels.get(group.name, []))
        files = best_files.get(group.name)
        if files and files.get("record") is not None:
            rec, run = files["record"], files["run"]
            validity = "valid" if rec.valid else f"invalid: {rec.reason}"
            lines += [
                f"Best design: reward {_fmt(rec.reward)} ({validity}), run {run.id} ({md(run.series)}, seed "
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
                    f"| {md(name)} | {_fmt(rec.reward)}{validity} | {run.id} ({run.seed}), {rec.eval_index} "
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
            f"| {run.id} | {md(run.series)} | {run.task} | {run.fidelity} | {run.seed} "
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
    "incumbents_markdown",
    "random_level",
    "rescore_items",
    "rescore_rows",
    "series_kind",
    "series_kinds",
    "series_level",
    "series_slug",
    "statistics_rows",
    "table_rows",
    "uses_original_budget",
]
