"""Pictures of a model's latent space: the latent means on their first two principal components
(``glso model plot``) and the designs along a straight latent line (``glso model interpolate``),
rendered with MuJoCo or, where rendering is unavailable, drawn as trees."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from glso.control.evaluate import prepare
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.sim import render

#: The properties ``plot_latent`` colours the designs by.
PROPERTY_COLORS = ("legs", "links", "contacts")


def latent_projection(mu: Any) -> tuple[Any, Any, Any, Any]:
    """(2-D points, mean, principal axes, explained variance of the two) of latent means ``mu``."""

    mean = mu.mean(0)
    centred = mu - mean
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    explained = (s[:2] ** 2) / max(1e-12, float((s**2).sum()))
    return centred @ vt[:2].T, mean, vt[:2], explained


def plot_latent(
    loaded: Any,
    trees: list[Any],
    output: Path,
    color: str,
    contacts: Any = None,
    index: Any = None,
    overlay: tuple[Any, Any, str] | None = None,
) -> Path:
    """Scatter the latent means of ``trees`` on their first two principal components into ``output``.

    ``color``: one of ``PROPERTY_COLORS`` (``contacts`` reads rows ``index`` of ``contacts``); with
    ``overlay`` (latent points, values, label), the designs are grey and the points are projected on
    the same components, coloured by their values."""

    from glso.model.metrics import encode_means  # loads torch (seconds); only this path needs it

    xy, mean, axes, explained = latent_projection(encode_means(loaded, trees))
    if overlay is not None:
        z, values, label = overlay
        _scatter(xy, None, "", explained, output, overlay=((z - mean) @ axes.T, values, label))
        return output
    if color not in PROPERTY_COLORS:
        raise GlsoError(f"color {color!r}: expected one of {', '.join(PROPERTY_COLORS)}", field="color")
    body = set(loaded.config.body_labels)
    if color == "legs":
        values = np.array([_limb_count(t, body) for t in trees])
    elif color == "links":
        values = np.array([t.size for t in trees])
    else:
        values = np.array([_contact_count(contacts[i]) for i in index])
    _scatter(xy, values, color, explained, output)
    return output


def interpolation_strip(loaded: Any, a: Any, b: Any, k: int, output: Path, schematic: bool = False) -> Path:
    """Decode ``k`` evenly spaced points from latent ``a`` to ``b`` into one image strip: rendered
    designs, or (``schematic``, or no rendering here) trees drawn top-down."""

    ts = np.linspace(0.0, 1.0, k, dtype=np.float32)
    z = (1 - ts)[:, None] * a + ts[:, None] * b
    trees = loaded.model.decode(z)
    images = None if schematic else _render_trees(loaded, trees)
    if images is None:
        _draw_schematic(loaded, trees, ts, output)
    else:
        import imageio.v2 as imageio  # imageio: only videos need it

        output.parent.mkdir(parents=True, exist_ok=True)
        imageio.imwrite(output, np.concatenate(images, axis=1))
    return output


def _limb_count(t: Any, body: set[int]) -> int:
    return sum(
        1 for i in range(1, t.size) if int(t.labels[i]) not in body and int(t.labels[t.parents[i]]) in body
    )


def _contact_count(row: Any) -> int:
    pts = row.reshape(-1, 2)
    return int(sum(1 for x, zz in pts if not (abs(x - 2.0) < 1e-6 and abs(zz) < 1e-6)))


def _scatter(xy: Any, values: Any, label: str, explained: Any, output: Path, overlay: Any = None) -> None:
    import matplotlib  # matplotlib: slow to load; only figures need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib: slow to load; only figures need it

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    if overlay is None:
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, s=6, cmap="viridis", alpha=0.8, linewidths=0)
        fig.colorbar(sc, ax=ax, label=label)
    else:
        pts, rewards, run_label = overlay
        ax.scatter(xy[:, 0], xy[:, 1], c="0.8", s=4, alpha=0.6, linewidths=0, label="designs")
        order = np.argsort(rewards)  # best points on top
        sc = ax.scatter(pts[order, 0], pts[order, 1], c=rewards[order], s=14, cmap="viridis", linewidths=0)
        fig.colorbar(sc, ax=ax, label=run_label)
    ax.set_xlabel(f"PC 1 ({100 * explained[0]:.0f}% var.)")
    ax.set_ylabel(f"PC 2 ({100 * explained[1]:.0f}% var.)")
    ax.set_title("latent means")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(output)
    plt.close(fig)


def _render_trees(loaded: Any, trees: Any) -> list | None:
    try:
        from glso.model.metrics import tree_graph  # loads torch (seconds); only this path needs it

        if not render.rendering_available():
            return None
        images = []
        for p, lab in trees:
            prepared = prepare(build_robot(tree_graph(loaded, p, lab)), "flat", build_self_colliding=True)
            if prepared.sim is None:
                return None
            data = mujoco.MjData(prepared.sim.model)
            mujoco.mj_forward(prepared.sim.model, data)
            with render.Frames(prepared.sim, 320, 240) as frames:
                images.append(frames.render(data))
        return images
    except (GlsoError, ImportError, RuntimeError):
        return None


def _draw_schematic(loaded: Any, trees: Any, ts: Any, output: Path) -> None:
    """Each tree drawn top-down from the root; body links thick, limbs thin, colour = link type."""
    import matplotlib  # matplotlib: slow to load; only figures need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib: slow to load; only figures need it

    body = set(loaded.config.body_labels)
    n_j = loaded.vocabulary.n_joints if loaded.vocabulary is not None else 1
    fig, axes = plt.subplots(1, len(trees), figsize=(2.2 * len(trees), 2.6), dpi=110)
    for ax, (p, lab), t in zip(np.atleast_1d(axes), trees, ts, strict=True):
        x = _layout(p)
        depth = [0] * len(p)
        for i in range(1, len(p)):
            depth[i] = depth[p[i]] + 1
        for i in range(1, len(p)):
            ax.plot([x[p[i]], x[i]], [-depth[p[i]], -depth[i]], color="0.5", lw=1, zorder=1)
        colors = [plt.cm.tab10(int(lab_) // n_j) for lab_ in lab]
        sizes = [60 if int(lab_) in body else 25 for lab_ in lab]
        ax.scatter(x, [-d for d in depth], c=colors, s=sizes, zorder=2)
        ax.set_title(f"t={t:.2f}, {len(p)} links", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output)
    plt.close(fig)


def _layout(parents: Any) -> list[float]:
    kids: list[list[int]] = [[] for _ in parents]
    for i in range(1, len(parents)):
        kids[int(parents[i])].append(i)
    x = [0.0] * len(parents)
    counter = [0.0]

    def place(v: int) -> None:
        if not kids[v]:
            x[v] = counter[0]
            counter[0] += 1.0
            return
        for c in kids[v]:
            place(c)
        x[v] = sum(x[c] for c in kids[v]) / len(kids[v])

    place(0)
    return x


__all__ = ["PROPERTY_COLORS", "interpolation_strip", "latent_projection", "plot_latent"]
