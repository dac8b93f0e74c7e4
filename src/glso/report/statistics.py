"""Statistics over seeds: bootstrap intervals of a mean and paired tests of one series against another.

A report compares search methods over a handful of seeds (3-6), so it says how sure each number is:

* ``bootstrap_interval`` -- the percentile bootstrap 95% interval of a mean over seeds: the 2.5th and
  97.5th percentiles of the means of ``resamples`` resamples drawn with replacement (Efron and
  Tibshirani, *An Introduction to the Bootstrap*, 1993, ch. 13). With 3 seeds it is narrow for what it
  claims (a resample of 3 values takes at most 10 distinct means), so it describes the seeds rather
  than bounding the method; none for fewer than 2 values;
* ``sign_test`` -- the exact one-sided sign test of paired differences: the probability, under "each
  difference is as likely positive as negative", of at least as many positive differences among the
  non-zero ones (a binomial tail with p = 1/2; zero differences are left out);
* ``permutation_test`` -- the exact one-sided paired permutation (sign-flip) test: the share of the
  2^n assignments of signs to the differences whose sum is at least the observed one (the observed
  assignment included, so p >= 2^-n). Above ``EXACT_LIMIT`` differences it samples
  ``PERMUTATION_SAMPLES`` assignments instead (and says so);
* ``paired`` -- a reference's values against another series' by seed: the mean difference, its
  bootstrap interval, wins / ties / losses, and both p values in each direction (``sign_p`` and
  ``permutation_p`` for "the reference is higher", ``*_other`` for "the other series is higher").

With n pairs neither test can go below 2^-n: 3 seeds give at best p = 0.125, 6 seeds 0.016. With 2 seeds
the percentile interval of a mean is exactly the seeds' range, and with 3 almost always (a resample of
three equal values has probability 1/27 > 2.5%); its coverage is then far below 95% (about 75% for 3
seeds from a normal population), so it says where the seeds lie, not where the method's mean is. The
p values are per comparison, not corrected for the many a report makes. Every
random draw comes from a generator seeded by (``seed``, a name of the cell), so a report is
reproducible with its ``--seed`` and a cell's interval does not depend on which other cells exist.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Bootstrap resamples per interval.
RESAMPLES = 10_000
#: Differences up to which the permutation test enumerates every sign assignment.
EXACT_LIMIT = 20
#: Sign assignments the permutation test samples above ``EXACT_LIMIT`` differences.
PERMUTATION_SAMPLES = 200_000
#: Differences closer to 0 than this are ties.
TIE = 1e-9


def rng_for(seed: int, name: str) -> np.random.Generator:
    """A generator of (report seed, cell name) alone."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


def bootstrap_interval(
    values: Sequence[float], rng: np.random.Generator, resamples: int = RESAMPLES, level: float = 0.95
) -> tuple[float, float] | None:
    """The percentile bootstrap interval of the mean of ``values`` (module docstring); None for
    fewer than 2 values."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return None
    means = x[rng.integers(0, len(x), size=(int(resamples), len(x)))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def sign_test(differences: Sequence[float]) -> float | None:
    """Exact one-sided sign test p of "the differences tend to be positive"; None without a non-zero
    difference."""
    d = [x for x in differences if abs(x) > TIE]
    n = len(d)
    if n == 0:
        return None
    wins = sum(x > 0 for x in d)
    return float(sum(math.comb(n, k) for k in range(wins, n + 1)) / 2**n)


@dataclass(frozen=True)
class PermutationResult:
    p: float
    exact: bool


def permutation_test(
    differences: Sequence[float], rng: np.random.Generator | None = None
) -> PermutationResult | None:
    """One-sided paired permutation (sign-flip) test p of "the mean difference is positive": exact
    up to ``EXACT_LIMIT`` differences, sampled (``rng``) above; None without differences."""
    d = np.asarray(differences, dtype=float)
    n = len(d)
    if n == 0:
        return None
    observed = float(d.sum())
    if n <= EXACT_LIMIT:
        signs = ((np.arange(2**n)[:, None] >> np.arange(n)) & 1) * 2 - 1  # every assignment
        sums = signs @ np.abs(d)
        return PermutationResult(float(np.mean(sums >= observed - TIE)), True)
    rng = rng if rng is not None else np.random.default_rng(0)
    signs = rng.choice((-1.0, 1.0), size=(PERMUTATION_SAMPLES, n))
    sums = signs @ np.abs(d)
    return PermutationResult(float((np.sum(sums >= observed - TIE) + 1) / (PERMUTATION_SAMPLES + 1)), False)


@dataclass(frozen=True)
class Summary:
    """A mean over seeds with its bootstrap interval (None: fewer than 2 seeds)."""

    n: int
    mean: float | None
    interval: tuple[float, float] | None

    def to_dict(self) -> dict[str, object]:
        lo, hi = self.interval if self.interval else (None, None)
        return {"n": self.n, "mean": self.mean, "ci_low": lo, "ci_high": hi}


def summarise(values: Sequence[float], rng: np.random.Generator) -> Summary:
    x = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return Summary(len(x), float(np.mean(x)) if x else None, bootstrap_interval(x, rng))


@dataclass(frozen=True)
class Paired:
    """A reference against another series, paired by seed: differences = reference - other."""

    seeds: tuple[int, ...]
    differences: tuple[float, ...]
    interval: tuple[float, float] | None
    sign_p: float | None
    permutation_p: float | None
    exact: bool = True
    sign_p_other: float | None = None
    permutation_p_other: float | None = None

    @property
    def n(self) -> int:
        return len(self.differences)

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.differences)) if self.differences else None

    @property
    def wins(self) -> int:
        return sum(d > TIE for d in self.differences)

    @property
    def losses(self) -> int:
        return sum(d < -TIE for d in self.differences)

    @property
    def ties(self) -> int:
        return self.n - self.wins - self.losses

    def to_dict(self) -> dict[str, object]:
        lo, hi = self.interval if self.interval else (None, None)
        return {
            "pairs": self.n,
            "seeds": list(self.seeds),
            "mean_difference": self.mean,
            "ci_low": lo,
            "ci_high": hi,
            "wins": self.wins,
            "ties": self.ties,
            "losses": self.losses,
            "sign_p": self.sign_p,
            "permutation_p": self.permutation_p,
            "permutation_exact": self.exact,
            "sign_p_other": self.sign_p_other,
            "permutation_p_other": self.permutation_p_other,
        }


#: The ``Paired.to_dict`` fields a CSV row of a paired comparison carries, in order.
PAIRED_FIELDS = (
    "pairs",
    "mean_difference",
    "ci_low",
    "ci_high",
    "wins",
    "ties",
    "losses",
    "sign_p",
    "permutation_p",
    "permutation_exact",
    "sign_p_other",
    "permutation_p_other",
)


def paired(reference: Mapping[int, float], other: Mapping[int, float], rng: np.random.Generator) -> Paired:
    """``reference`` against ``other`` (values by seed) over the seeds both have (module docstring)."""
    seeds = tuple(sorted(s for s in set(reference) & set(other)
                         if math.isfinite(reference[s]) and math.isfinite(other[s])))  # fmt: skip
    diffs = tuple(float(reference[s] - other[s]) for s in seeds)
    perm = permutation_test(diffs, rng)
    interval = bootstrap_interval(diffs, rng)
    flipped = [-d for d in diffs]
    other_perm = permutation_test(flipped, rng)
    return Paired(
        seeds,
        diffs,
        interval,
        sign_test(diffs),
        None if perm is None else perm.p,
        True if perm is None else perm.exact,
        sign_test(flipped),
        None if other_perm is None else other_perm.p,
    )


__all__ = [
    "EXACT_LIMIT",
    "PAIRED_FIELDS",
    "RESAMPLES",
    "Paired",
    "PermutationResult",
    "Summary",
    "bootstrap_interval",
    "paired",
    "permutation_test",
    "rng_for",
    "sign_test",
    "summarise",
]
