"""How well a latent space groups designs that perform alike (GLSO's Fig. 3 claim, as numbers).

GLSO argues that the property predictor makes nearby latent points physically similar designs, so
that the reward, a function of the design, is smooth in the latent space, which is what a GP with
one isotropic length scale needs. Fig. 3 shows it as two PCA scatter plots coloured by reward. This
module measures it instead: every design's reward is predicted from its ``k`` nearest neighbours
in the latent space (Euclidean distance between encoder means, the GP's own metric; the design
itself left out), and the agreement between prediction and reward is scored:

* ``spearman`` -- rank correlation between the neighbours' mean reward and the design's reward;
* ``r2`` -- 1 - mean squared prediction error / variance of the rewards (0: no better than the mean);
* ``null`` -- the Spearman correlation with the rewards shuffled over the designs (chance level);
* paired bootstrap intervals (the designs resampled, neighbours kept) for each score and for the
  difference between two latent spaces over the same designs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def neighbours(z: np.ndarray, k: int) -> np.ndarray:
    """Indices (n, k) of each point's ``k`` nearest other points (Euclidean; ties by index)."""
    z = np.asarray(z, dtype=np.float64)
    n = len(z)
    if not 1 <= k < n:
        raise ValueError(f"k must be between 1 and the number of points - 1 ({n - 1}), got {k}")
    sq = (z * z).sum(1)
    d = sq[:, None] + sq[None, :] - 2.0 * (z @ z.T)
    np.fill_diagonal(d, np.inf)
    return np.argsort(d, axis=1, kind="stable")[:, :k]


def spearman(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman's rho along the last axis (NaN where either side is constant)."""
    from scipy.stats import rankdata  # average ranks for ties, as Spearman's rho uses

    ra = rankdata(np.asarray(a, float), axis=-1)
    rb = rankdata(np.asarray(b, float), axis=-1)
    ra = ra - ra.mean(-1, keepdims=True)
    rb = rb - rb.mean(-1, keepdims=True)
    den = np.sqrt((ra * ra).sum(-1) * (rb * rb).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (ra * rb).sum(-1) / np.where(den > 0, den, 1.0), np.nan)


def r_squared(pred: np.ndarray, y: np.ndarray) -> np.ndarray:
    """1 - MSE / variance along the last axis."""
    var = y.var(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(var > 0, 1.0 - ((pred - y) ** 2).mean(-1) / np.where(var > 0, var, 1.0), np.nan)


@dataclass
class Smoothness:
    """The scores of one latent space over a set of designs (module docstring)."""

    n: int
    k: int
    spearman: float
    spearman_ci: tuple[float, float]
    r2: float
    r2_ci: tuple[float, float]
    null_mean: float
    null_sd: float
    predictions: np.ndarray  # each design's neighbours' mean reward

    def to_dict(self) -> dict[str, float | int | list[float]]:
        return {
            "designs": self.n,
            "k": self.k,
            "spearman": self.spearman,
            "spearman_ci": list(self.spearman_ci),
            "r2": self.r2,
            "r2_ci": list(self.r2_ci),
            "null_spearman_mean": self.null_mean,
            "null_spearman_sd": self.null_sd,
        }


def _interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    lo, hi = np.nanquantile(values, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def bootstrap_indices(n: int, boot: int, rng: np.random.Generator) -> np.ndarray:
    """``boot`` resamples (with replacement) of ``n`` designs, shared by every space compared."""
    return rng.integers(0, n, size=(int(boot), n))


def latent_smoothness(
    z: np.ndarray,
    rewards: np.ndarray,
    k: int = 5,
    *,
    resamples: np.ndarray,
    permutations: int = 200,
    rng: np.random.Generator,
) -> Smoothness:
    """Score a latent space (``z``: the designs' encoder means) against the designs' ``rewards``."""
    y = np.asarray(rewards, dtype=np.float64)
    nn = neighbours(z, k)
    pred = y[nn].mean(1)
    perms = np.stack([rng.permutation(len(y)) for _ in range(int(permutations))]) if permutations else None
    null = spearman(y[perms][:, nn].mean(-1), y[perms]) if perms is not None else np.array([np.nan])
    boot_s = spearman(pred[resamples], y[resamples])
    boot_r = r_squared(pred[resamples], y[resamples])
    return Smoothness(
        n=len(y),
        k=int(k),
        spearman=float(spearman(pred, y)),
        spearman_ci=_interval(boot_s),
        r2=float(r_squared(pred, y)),
        r2_ci=_interval(boot_r),
        null_mean=float(np.nanmean(null)),
        null_sd=float(np.nanstd(null)),
        predictions=pred,
    )


def paired_difference(
    a: Smoothness, b: Smoothness, rewards: np.ndarray, resamples: np.ndarray
) -> tuple[float, tuple[float, float]]:
    """Spearman of ``a`` minus that of ``b`` on the same designs, with its paired bootstrap interval."""
    y = np.asarray(rewards, dtype=np.float64)
    diff = spearman(a.predictions[resamples], y[resamples]) - spearman(b.predictions[resamples], y[resamples])
    return a.spearman - b.spearman, _interval(diff)


__all__ = [
    "Smoothness",
    "bootstrap_indices",
    "latent_smoothness",
    "neighbours",
    "paired_difference",
    "r_squared",
    "spearman",
]
