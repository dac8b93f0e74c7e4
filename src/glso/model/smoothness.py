"""How well a latent space groups designs that perform alike (GLSO's Fig. 3 claim, as numbers).

GLSO argues that the property predictor makes nearby latent points physically similar designs, so
that the reward, a function of the design, is smooth in the latent space, which is what a GP with
one isotropic length scale needs. Fig. 3 shows it as two PCA scatter plots coloured by reward. This
module measures it instead: every design's reward is predicted from its ``k`` nearest neighbours
in the latent space (Euclidean distance between encoder means, the GP's own metric; the design
itself left out; designs tied at the k-th distance all count, so designs the encoder maps to one
point, as it does every legless body chain, are averaged rather than picked in database order), and
the agreement between prediction and reward is scored:

* ``spearman`` -- rank correlation between the neighbours' mean reward and the design's reward;
* ``r2`` -- 1 - mean squared prediction error / variance of the rewards (0: no better than the mean);
* ``null`` -- the Spearman correlation with the rewards shuffled over the designs (chance level);
* paired bootstrap intervals (the designs resampled, neighbours kept) for each score and for the
  difference between two latent spaces over the same designs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist
from scipy.stats import rankdata

from glso.design.design_file import loads_design
from glso.design.encoding import encode_robot
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.limits import check_seed


def neighbour_weights(z: np.ndarray, k: int) -> np.ndarray:
    """Row-stochastic (n, n) weights of each point's ``k`` nearest other points (Euclidean).

    Points tied with the k-th nearest (at the same distance, e.g. designs the encoder maps to the same
    latent mean) all count, with equal weight, so the prediction does not depend on the order of the
    designs; a point never counts as its own neighbour."""
    z = np.asarray(z, dtype=np.float64)
    n = len(z)
    if not 1 <= k < n:
        raise ValueError(f"k must be between 1 and the number of points - 1 ({n - 1}), got {k}")
    d = cdist(z, z)
    np.fill_diagonal(d, np.inf)
    kth = np.partition(d, k - 1, axis=1)[:, k - 1 : k]
    near = d <= kth * (1 + 1e-12)
    return near / near.sum(1, keepdims=True)


def duplicate_points(z: np.ndarray) -> int:
    """How many points share their exact coordinates with an earlier one."""
    return len(z) - len(np.unique(np.asarray(z), axis=0))


def spearman(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman's rho along the last axis (NaN where either side is constant)."""
    # scipy's rankdata gives ties average ranks, as Spearman's rho uses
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
    duplicates: int = 0  # designs whose latent mean equals an earlier design's

    def to_dict(self) -> dict[str, float | int | list[float | None] | None]:
        def num(x: float) -> float | None:  # NaN (e.g. constant rewards) is null in JSON
            return float(x) if np.isfinite(x) else None

        return {
            "designs": self.n,
            "duplicate_latents": self.duplicates,
            "k": self.k,
            "spearman": num(self.spearman),
            "spearman_ci": [num(v) for v in self.spearman_ci],
            "r2": num(self.r2),
            "r2_ci": [num(v) for v in self.r2_ci],
            "null_spearman_mean": num(self.null_mean),
            "null_spearman_sd": num(self.null_sd),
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
    z = np.asarray(z, dtype=np.float64)
    if len(y) != len(z) or not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
        raise ValueError("latent points and rewards must be finite and as many")
    weights = neighbour_weights(z, k)
    pred = weights @ y
    perms = np.stack([rng.permutation(len(y)) for _ in range(int(permutations))]) if permutations else None
    null = spearman(y[perms] @ weights.T, y[perms]) if perms is not None else np.array([np.nan])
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
        duplicates=duplicate_points(z),
    )


def paired_difference(
    a: Smoothness, b: Smoothness, rewards: np.ndarray, resamples: np.ndarray
) -> tuple[float, tuple[float, float]]:
    """Spearman of ``a`` minus that of ``b`` on the same designs, with its paired bootstrap interval."""
    y = np.asarray(rewards, dtype=np.float64)
    if not len(a.predictions) == len(b.predictions) == len(y):
        raise ValueError("both scores must cover the same designs")
    diff = spearman(a.predictions[resamples], y[resamples]) - spearman(b.predictions[resamples], y[resamples])
    return a.spearman - b.spearman, _interval(diff)


def compare_models(
    models: list[Any],
    names: list[str],
    designs: list[str],
    rewards: np.ndarray,
    k: int,
    boot: int,
    seed: int,
    source: str = "the designs",
) -> tuple[list[dict[str, Any]], int]:
    """Score each loaded model's latent smoothness on the same designs (design JSON texts) and
        rewards: (one row per model, ``Smoothness.to_dict`` with the model's name, and for every model
        after the first its Spearman difference to the first with a bootstrap interval; the number of
        designs every model encodes). Designs outside a model's vocabulary are left out for all of them;
        the bootstrap resamples are shared, so the differences are paired. ``source`` names the designs
    in an error."""
    from glso.model.batching import tree_info  # loads torch (seconds); only this path needs it
    from glso.model.metrics import encode_means  # loads torch (seconds); only this path needs it

    check_seed(seed)
    if k < 1:
        raise GlsoError(f"k {k}: must be at least 1", field="k")
    if boot < 10:
        raise GlsoError(f"boot {boot}: must be at least 10", field="boot")
    trees: list[dict[int, Any]] = []
    for model in models:
        encoded = {}
        for i, text in enumerate(designs):
            try:
                parents, labels = encode_robot(build_robot(loads_design(text).graph), model.vocabulary)
            except GlsoError:  # a design outside this model's vocabulary
                continue
            encoded[i] = tree_info(parents, labels)
        trees.append(encoded)
    common = sorted(set.intersection(*(set(t) for t in trees)))
    if len(common) <= k:
        raise GlsoError(
            f"{source}: only {len(common)} designs that every model encodes; need more than k={k}"
        )
    y = rewards[common]
    rng = np.random.default_rng(seed)
    resamples = bootstrap_indices(len(common), boot, rng)
    scores = []
    for model, encoded in zip(models, trees, strict=True):
        z = encode_means(model, [encoded[i] for i in common])
        scores.append(latent_smoothness(z, y, k, resamples=resamples, rng=rng))
    out = []
    for name, score in zip(names, scores, strict=True):
        row = {"model": name, **score.to_dict()}
        if score is not scores[0]:
            diff, ci = paired_difference(score, scores[0], y, resamples)
            finite = [float(v) if np.isfinite(v) else None for v in (diff, *ci)]
            row["spearman_minus_first"] = finite[0]
            row["spearman_minus_first_ci"] = finite[1:]
        out.append(row)
    return out, len(common)


__all__ = [
    "Smoothness",
    "bootstrap_indices",
    "compare_models",
    "duplicate_points",
    "latent_smoothness",
    "neighbour_weights",
    "paired_difference",
    "r_squared",
    "spearman",
]
