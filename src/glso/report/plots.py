"""Figures: best-so-far reward against evaluations, mean over seeds with a min-max band (GLSO Fig. 4/5).

Every curve runs over its series' longest seed (seeds that end earlier drop out where they end), each
series keeps one colour across a report's figures (``series_colors``), and a dashed line marks the
reward of standing still (4.0)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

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


#: The colour of each method's curves in every figure (its plain series: the shipped model, no
#: changed options); other series get ``EXTRA_COLORS`` in turn (``series_colors``).
METHOD_COLORS = {
    "glso": "#1f77b4",
    "random": "#7f7f7f",
    "mcts": "#ff7f0e",
    "ghs": "#2ca02c",
    "ga": "#d62728",
    "latent-random": "#9467bd",
    "glso-turbo": "#8c564b",
}
EXTRA_COLORS = (
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#393b79",
    "#637939",
    "#8c6d31",
    "#843c39",
    "#7b4173",
    "#3182bd",
    "#e6550d",
    "#31a354",
    "#756bb1",
)
#: The reward of a design that stands still (RoboGrammar's reward, docs/simulation.md): the dashed
#: reference line of every curve figure.
STANDING_STILL = 4.0


def series_colors(series: Sequence[tuple[str, str | None]]) -> dict[str, str]:
    """One colour per series name for a whole report: (name, method) pairs, method None for a series
    that is not its method's plain one. A method's plain series gets ``METHOD_COLORS``; the others
    (and plain series of methods without a colour) get ``EXTRA_COLORS`` in the order of their sorted
    names, so the same report gives every series the same colour in every figure."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for name, method in sorted(set(series), key=lambda item: (item[0], item[1] or "")):
        if method is not None and method in METHOD_COLORS and method not in taken and name not in out:
            out[name] = METHOD_COLORS[method]  # (a method's second plain series: an extra colour)
            taken.add(method)
    rest = sorted({name for name, _ in series} - set(out))
    for i, name in enumerate(rest):
        out[name] = EXTRA_COLORS[i % len(EXTRA_COLORS)]
    return out


def draw_best_so_far(
    ax: Any,
    series: Mapping[str, Sequence[np.ndarray]],
    *,
    colors: Mapping[str, str] | None = None,
    dashed: Mapping[str, Sequence[np.ndarray]] | None = None,
    dashed_label: str = "re-scored",
    reference: float | None = STANDING_STILL,
) -> None:
    """Draw ``plot_best_so_far``'s curves on a matplotlib axis ``ax`` (its docstring)."""
    # matplotlib: seconds to load, and only figures need it
    import matplotlib.pyplot as plt

    cycle = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2", "C3"])
    if reference is not None:
        ax.axhline(
            reference, color="0.35", ls="--", lw=1.0, zorder=1, label=f"{reference:.1f}: standing still"
        )
    for i, (name, curves) in enumerate(series.items()):
        curves = [np.asarray(c, float) for c in curves if len(c)]
        if not curves:
            continue
        lengths = sorted(len(c) for c in curves)
        x, mean, lo, hi, _ = band(curves)
        color = (colors or {}).get(name, cycle[i % len(cycle)])
        label = f"{name} ({len(curves)} seed{'s' if len(curves) != 1 else ''}"
        label += f"; ends {'/'.join(map(str, lengths))})" if lengths[0] != lengths[-1] else ")"
        ax.plot(x, mean, color=color, lw=1.8, label=label)
        if len(curves) > 1:
            ax.fill_between(x, lo, hi, color=color, alpha=0.18, lw=0)
        again = [np.asarray(c, float) for c in (dashed or {}).get(name, []) if len(c)]
        if again and any(np.isfinite(c).any() for c in again):
            xa, mean_a, _, _, n_a = band(again)
            shown = np.where(n_a > 0, mean_a, np.nan)
            ax.plot(xa, shown, color=color, lw=1.4, ls="--", label=f"{name}, {dashed_label}")


def plot_best_so_far(
    series: Mapping[str, Sequence[np.ndarray]],
    path: str | Path,
    *,
    title: str = "",
    xlabel: str = "evaluations",
    ylabel: str = "best reward so far",
    colors: Mapping[str, str] | None = None,
    dashed: Mapping[str, Sequence[np.ndarray]] | None = None,
    dashed_label: str = "re-scored",
    reference: float | None = STANDING_STILL,
) -> Path:
    """One line per series (mean over its seeds' best-so-far curves) with a min-max band; PNG.

    Each series is drawn over its longest seed: at each evaluation count the mean and band are over
    the seeds that reached it, so where a seed ends it drops out (the legend gives each series'
    seed lengths when they differ). ``colors`` fixes each series' colour (default: the colour cycle
    in order); ``dashed`` adds, per series, dashed curves in the same colour (re-scored values, a
    NaN where a seed has none: the mean is over the seeds with a value); ``reference`` draws a
    dashed grey line at that reward (standing still), None for none."""
    # matplotlib: seconds to load, and only figures need it
    import matplotlib

    matplotlib.use("Agg", force=False)
    # matplotlib: seconds to load, and only figures need it
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.8, 4.4), dpi=120)
    draw_best_so_far(ax, series, colors=colors, dashed=dashed, dashed_label=dashed_label, reference=reference)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = [
    "EXTRA_COLORS",
    "METHOD_COLORS",
    "STANDING_STILL",
    "band",
    "best_so_far",
    "draw_best_so_far",
    "plot_best_so_far",
    "series_colors",
]
