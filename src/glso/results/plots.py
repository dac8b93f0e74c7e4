"""Figures: best-so-far reward against evaluations, mean over seeds with a min-max band (GLSO Fig. 4/5)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np


def best_so_far(rewards: Sequence[float | None]) -> np.ndarray:
    """Running maximum of a reward sequence (None entries keep the previous best; NaN before any)."""
    out = np.full(len(rewards), np.nan)
    best = -np.inf
    for i, r in enumerate(rewards):
        if r is not None and np.isfinite(r):
            best = max(best, float(r))
        out[i] = best if np.isfinite(best) else np.nan
    return out


def band(curves: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, min, max, n) over curves of possibly different lengths; at each evaluation count x the
    statistics use the curves that reached it."""
    length = max((len(c) for c in curves), default=0)
    stack = np.full((len(curves), length), np.nan)
    for i, c in enumerate(curves):
        stack[i, : len(c)] = c
    n = np.sum(np.isfinite(stack), axis=0)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(stack, axis=0) if length else np.zeros(0)
        lo = np.nanmin(stack, axis=0) if length else np.zeros(0)
        hi = np.nanmax(stack, axis=0) if length else np.zeros(0)
    return np.arange(1, length + 1), mean, lo, hi, n


def plot_best_so_far(
    series: Mapping[str, Sequence[np.ndarray]],
    path: str | Path,
    *,
    title: str = "",
    xlabel: str = "evaluations",
    ylabel: str = "best reward so far",
) -> Path:
    """One line per series (mean over its seeds' best-so-far curves) with a min-max band; PNG.

    A series whose seeds have different lengths (unfinished runs) is drawn up to its shortest seed."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    colors = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2", "C3"])
    for i, (name, curves) in enumerate(series.items()):
        curves = [np.asarray(c, float) for c in curves if len(c)]
        if not curves:
            continue
        # Statistics over a changing set of seeds would jump where a seed ends: stop at the shortest.
        common = min(len(c) for c in curves)
        truncated = any(len(c) > common for c in curves)
        x, mean, lo, hi, _ = band([c[:common] for c in curves])
        color = colors[i % len(colors)]
        label = f"{name} ({len(curves)} seed{'s' if len(curves) != 1 else ''}"
        label += f", to {common} evals)" if truncated else ")"
        ax.plot(x, mean, color=color, lw=1.8, label=label)
        if len(curves) > 1:
            ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["band", "best_so_far", "plot_best_so_far"]
