"""Noise-aware runs' best estimate beside their recorded best: ``incumbents.csv``.

A run's recorded best is the maximum of its noisy scores (each one seeded MPPI episode), biased upwards
by that episode's luck. A noise-aware searcher reports another estimate: ``glso-turbo``
(``glso.search.turbo``) stores in each BO step's record (``Record.info``) its *incumbent*, the
evaluated design with the highest GP posterior mean (``INCUMBENT_KEYS``: ``incumbent_hash``,
``incumbent_mean`` and ``incumbent_sd`` of its score in reward units, ``incumbent_step``, the step of
the design's first evaluation), each describing the state before that record's evaluation. Any method
whose records carry these keys is read the same way.

``run_incumbent`` takes a run's incumbent as of its last record that carries one, beside the run's
recorded best (``best_record``: over all its counted records, so it may be later than that record);
runs whose records carry none have no incumbent (and no row). ``incumbent_pick`` is the incumbent's
design as the re-scoring selects it (``glso report --rescore``: its best record, ranked among the
run's distinct designs by recorded reward as ``top_records`` ranks them), so that both estimates can
be compared on new episodes; ``incumbent_rows`` are the rows of ``incumbents.csv``
(``INCUMBENT_COLUMNS``, plus ``RESCORED_COLUMNS`` when the report re-scores).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from glso.records.record import Record, best_record
from glso.records.store import RunInfo

from .rescore import Rescored, top_records

#: The ``info`` keys of a record that carries a posterior-mean incumbent.
INCUMBENT_KEYS = ("incumbent_hash", "incumbent_mean", "incumbent_sd", "incumbent_step")
#: Columns of ``incumbents.csv``: one row per run with a posterior-mean incumbent.
INCUMBENT_COLUMNS = (
    "run",
    "task",
    "series",
    "seed",
    "evaluations",
    "best_observed_reward",
    "best_observed_hash",
    "incumbent_hash",
    "incumbent_mean",
    "incumbent_sd",
    "incumbent_step",
    "fidelity",
    "method",
    "as_of_step",
)
#: Columns ``incumbents.csv`` adds when the report re-scores: each design's mean over its valid new
#: episodes (empty when not scored), the episodes per design and how many of each were valid.
RESCORED_COLUMNS = (
    "rescored_best_observed",
    "rescored_incumbent",
    "rescored_n",
    "rescored_best_observed_valid",
    "rescored_incumbent_valid",
)


@dataclass(frozen=True)
class RunIncumbent:
    """A run's posterior-mean incumbent as of record ``as_of_step`` (its last record carrying one),
    and the run's recorded best (``best_observed``; None without a counted record with a reward)."""

    run: RunInfo
    evaluations: int
    as_of_step: int
    design_hash: str
    mean: float | None
    sd: float | None
    step: int | None
    best_observed: Record | None


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def run_incumbent(run: RunInfo, records: Sequence[Record]) -> RunIncumbent | None:
    """The run's incumbent as of its last record whose ``info`` has every ``INCUMBENT_KEYS`` key
    with a design hash; None when no record has."""
    for record in reversed(records):
        info = record.info or {}
        if not all(k in info for k in INCUMBENT_KEYS) or not info["incumbent_hash"]:
            continue
        step = _number(info["incumbent_step"])
        return RunIncumbent(
            run,
            sum(1 for r in records if r.counted),
            record.step,
            str(info["incumbent_hash"]),
            _number(info["incumbent_mean"]),
            _number(info["incumbent_sd"]),
            None if step is None else int(step),
            best_record(list(records)),
        )
    return None


def incumbent_pick(records: list[Record], design_hash: str) -> tuple[int, Record] | None:
    """(rank, record) of a design among the run's distinct valid designs by recorded reward
    (``top_records``: rank 1 = the run's best; the record is the design's best-scored one); None when
    the run has no counted valid record of it."""
    for rank, record in enumerate(top_records(records, len(records)), 1):
        if record.design_hash == design_hash:
            return rank, record
    return None


def _mean_cells(item: Rescored | None) -> tuple[str, str]:
    if item is None:
        return "", ""
    return _csv(item.mean), str(len(item.valid))


def rescored_of(found: RunIncumbent, rescored: Sequence[Rescored]) -> tuple[Rescored | None, Rescored | None]:
    """The re-scored designs of ``found``'s run: (its recorded best's, its incumbent's), None where
    that design was not re-scored."""
    mine = [r for r in rescored if r.run.id == found.run.id]
    best = found.best_observed
    observed = None
    if best is not None:
        observed = next((r for r in mine if r.design_hash == best.design_hash), None)
    incumbent = next((r for r in mine if r.design_hash == found.design_hash), None)
    return observed, incumbent


def incumbent_rows(
    found: Sequence[RunIncumbent], rescored: Sequence[Rescored] | None = None
) -> list[list[Any]]:
    """The rows of ``incumbents.csv`` (``INCUMBENT_COLUMNS``, then ``RESCORED_COLUMNS`` when
    ``rescored`` is given, the report's re-scored designs)."""
    rows = []
    for f in found:
        best = f.best_observed
        row: list[Any] = [
            f.run.id,
            f.run.task,
            f.run.series,
            f.run.seed,
            f.evaluations,
            "" if best is None else _csv(best.reward),
            "" if best is None else best.design_hash,
            f.design_hash,
            _csv(f.mean),
            _csv(f.sd),
            "" if f.step is None else f.step,
            f.run.fidelity,
            f.run.method,
            f.as_of_step,
        ]
        if rescored is not None:
            observed, incumbent = rescored_of(f, rescored)
            scored = observed or incumbent
            n = "" if scored is None else len(scored.rewards)
            (obs_mean, obs_valid), (inc_mean, inc_valid) = _mean_cells(observed), _mean_cells(incumbent)
            row += [obs_mean, inc_mean, n, obs_valid, inc_valid]
        rows.append(row)
    return rows


def write_incumbents(
    path: Path, found: Sequence[RunIncumbent], rescored: Sequence[Rescored] | None = None
) -> Path:
    """``incumbents.csv``: a header, then ``incumbent_rows`` (the header alone when no run has an
    incumbent)."""
    columns = INCUMBENT_COLUMNS + (RESCORED_COLUMNS if rescored is not None else ())
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(incumbent_rows(found, rescored))
    return path


def _csv(x: float | None) -> str:
    """A number for a CSV cell as the report writes them; empty when missing."""
    return "" if x is None or not math.isfinite(x) else f"{x:.6f}"


__all__ = [
    "INCUMBENT_COLUMNS",
    "INCUMBENT_KEYS",
    "RESCORED_COLUMNS",
    "RunIncumbent",
    "incumbent_pick",
    "incumbent_rows",
    "rescored_of",
    "run_incumbent",
    "write_incumbents",
]
