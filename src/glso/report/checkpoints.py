"""Re-scored bests at evaluation checkpoints: how good a run's design was after K evaluations.

A run's best design after K evaluations (``best_at``: its best valid design by recorded reward among
its first K counted evaluations, earliest on ties, as the report's curves count them) is what the
run would have returned had its budget been K. ``glso report --rescore N --rescore-at SPEC`` scores
that design again with the re-scoring's seeds and fidelity, beside the run's K best designs, so that
"how many evaluations does a method need to reach another's result" can be read on re-scored values
rather than on lucky recorded episodes (issue 24's second criterion: ``glso-turbo`` reaching
``glso``'s 200-evaluation mean within 100 evaluations). ``SPEC`` is ``K`` for every run, or
``METHOD=K,...`` for the methods named (``default=K`` for the others; without it they get none):
``parse_at``. One checkpoint per run; a run with fewer than K counted evaluations gets none.

``checkpoint_rows`` summarises, per series and checkpoint K (one run per seed): the mean over runs of
the re-scored best-after-K with its bootstrap 95% interval, and against a reference series, paired
by seed (``glso.report.statistics.paired``; a pair needs both runs to have made the same number of
counted evaluations): the reference's re-scored best after K minus the series' (``same_*``), and
the reference's re-scored final best (its best design's re-scored mean, as in
``rescore-summary.csv``) minus the series' best after K (``final_*``): a series reaches the
reference's final result within K evaluations where that difference is at or below zero.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from glso.errors import GlsoError
from glso.records.record import Record
from glso.search import method_names

from .rescore import DEFAULT_TOP_KEY
from .statistics import PAIRED_FIELDS, paired, rng_for, summarise

#: ``Rescored.selected``'s tag of a design scored as a run's best after K evaluations: ``atK``.
AT_TAG = "at"


@dataclass(frozen=True)
class AtSpec:
    """The checkpoint K of each method (``per_method``; ``default`` for the others, None: none)."""

    default: int | None = None
    per_method: tuple[tuple[str, int], ...] = ()

    def of(self, method: str) -> int | None:
        return dict(self.per_method).get(method, self.default)

    def __bool__(self) -> bool:
        return self.default is not None or bool(self.per_method)

    def __str__(self) -> str:
        parts = [f"{m}={k}" for m, k in self.per_method]
        if self.default is not None:
            parts.append(str(self.default) if not parts else f"{DEFAULT_TOP_KEY}={self.default}")
        return ",".join(parts)


def _bad(raw: str, part: str) -> GlsoError:
    return GlsoError(
        f"rescore_at {raw!r}: expected K or METHOD=K,...,default=K with K a positive number of "
        f"evaluations (e.g. glso=100,glso-turbo=100), got {part.strip()!r}",
        field="rescore_at",
    )


def _count(raw: str, part: str) -> int:
    if not re.fullmatch(r"\s*\d+\s*", part) or int(part) < 1:
        raise _bad(raw, part)
    return int(part)


def parse_at(text: str | int | None, methods: Iterable[str] | None = None) -> AtSpec:
    """``rescore_at`` (module docstring); ``methods`` (default: the registered ones) are the names a
    key may take. None: no checkpoint."""
    if text is None:
        return AtSpec()
    raw = str(text).strip()
    if "=" not in raw:
        return AtSpec(_count(raw, raw))
    known = set(method_names() if methods is None else methods)
    default, per = None, {}
    for part in raw.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep or not key:
            raise _bad(raw, part)
        if key != DEFAULT_TOP_KEY and key not in known:
            raise GlsoError(
                f"rescore_at {raw!r}: unknown method {key!r} (methods: {', '.join(sorted(known))}; "
                f"{DEFAULT_TOP_KEY} for the others)",
                field="rescore_at",
            )
        if key in per or (key == DEFAULT_TOP_KEY and default is not None):
            raise GlsoError(f"rescore_at {raw!r}: {key} is named twice", field="rescore_at")
        if key == DEFAULT_TOP_KEY:
            default = _count(raw, value)
        else:
            per[key] = _count(raw, value)
    return AtSpec(default, tuple(sorted(per.items())))


def best_at(records: list[Record], k: int) -> Record | None:
    """A run's best valid design after its first ``k`` counted evaluations (highest recorded reward,
    earliest on ties: the report's best-so-far curve at ``k``); None when the run made fewer than
    ``k`` or none of them was valid."""
    best: Record | None = None
    n = 0
    for r in records:
        if not r.counted:
            continue
        n += 1
        if r.valid and r.reward is not None and (best is None or r.reward > best.reward):
            best = r
        if n == k:
            return best
    return None


@dataclass(frozen=True)
class RunScores:
    """One finished run's re-scored values: its counted evaluations, its best design's re-scored
    mean (``final``; None when not scored or no episode was valid) and its checkpoint's, K -> mean."""

    counted: int
    final: float | None
    at: Mapping[int, float]


#: Columns of ``rescore-at.csv``: per task, series and checkpoint, the re-scored bests after K.
CHECKPOINT_COLUMNS = (
    "task",
    "run_fidelity",
    "series",
    "fidelity",
    "at",
    "runs",
    "mean",
    "ci_low",
    "ci_high",
    "reference",
    *(f"{kind}_{c}" for kind in ("same", "final") for c in PAIRED_FIELDS),
)


def checkpoint_rows(
    where: Mapping[str, Any],
    scores: Mapping[str, Mapping[int, RunScores]],
    reference: str | None,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Per series (``scores``: series -> seed -> ``RunScores``, one run per seed) and checkpoint,
    the module docstring's summary and paired comparisons, each row starting with ``where`` (task,
    run fidelity, fidelity); the bootstrap seeded by ``seed`` and the cell (``rng_for``)."""
    rows: list[dict[str, Any]] = []
    ref = scores.get(reference) if reference is not None else None
    cell = f"{where.get('task')}-{where.get('run_fidelity')}/rescore-at"
    for name in sorted(scores):
        runs = scores[name]
        for k in sorted({k for r in runs.values() for k in r.at}):
            values = {s: r.at[k] for s, r in runs.items() if k in r.at}
            summary = summarise(list(values.values()), rng_for(seed, f"{cell}/{name}/{k}"))
            row: dict[str, Any] = {**where, "series": name, "at": k, "runs": summary.n, "mean": summary.mean}
            row["ci_low"], row["ci_high"] = summary.interval or (None, None)
            row["reference"] = reference
            if ref is not None and name != reference:
                same = {s for s in values if s in ref and ref[s].counted == runs[s].counted}
                comparisons = (
                    ("same", {s: ref[s].at[k] for s in same if k in ref[s].at}),
                    ("final", {s: ref[s].final for s in same if ref[s].final is not None}),
                )
                for kind, theirs in comparisons:
                    result = paired(theirs, values, rng_for(seed, f"{cell}/{reference}-{name}/{k}/{kind}"))
                    got = result.to_dict()
                    row.update({f"{kind}_{key}": got[key] for key in PAIRED_FIELDS})
            rows.append(row)
    return rows


__all__ = [
    "AT_TAG",
    "CHECKPOINT_COLUMNS",
    "AtSpec",
    "RunScores",
    "best_at",
    "checkpoint_rows",
    "parse_at",
]
