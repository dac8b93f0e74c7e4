"""Graph VAE commands: train, vae-eval, encode, decode, plot-latent, interpolate."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError
from glso.limits import check_seed, check_threads

from .app import app

ModelOpt = Annotated[
    Path | None,
    typer.Option("--model", "-m", help="Model file; default: the model shipped with glso."),
]
DataOpt = Annotated[Path, typer.Option("--data", "-d", help="Dataset file (glso collect / glso dataset).")]


def _load_data(path: Path):
    from glso.model.train import load_training_data

    return load_training_data(path)


def _load_model(path: Path | None):
    from glso.model.checkpoint import load_model

    return load_model(path)


def _finite(low: float, high: float | None = None) -> Callable[[str], float]:
    """Parser of a float option: a finite number in [low, high] (typer's ranges let nan and inf through)."""
    what = f"a finite number >= {low:g}" if high is None else f"a finite number from {low:g} to {high:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise typer.BadParameter(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(value) and value >= low and (high is None or value <= high)):
            raise typer.BadParameter(f"must be {what}, got {text}")
        return value

    return parse


#: train options that fix the model or the training; a resumed run keeps its checkpoint's (see docs/model.md)
_RESUME_FIXED = (
    "no_ppn",
    "hidden",
    "latent",
    "batch",
    "seed",
    "lr",
    "lr_every",
    "beta_warmup",
    "beta_every",
    "beta_step",
    "beta_max",
    "gamma",
    "readout",
    "holdout",
    "bf16",
    "sibling_order",
)


def _check_resume(ctx: typer.Context, output: Path, ckpt: dict[str, Any], given: dict[str, Any]) -> None:
    """Refuse an option given on the command line that disagrees with the checkpoint being resumed."""
    from glso.model.checkpoint import ModelError
    from glso.model.train_config import TrainConfig
    from glso.model.vae import VAEConfig

    try:
        mc = VAEConfig.from_dict(ckpt["config"])
        # checkpoints written before sibling_order existed were trained in the robot's order (as train())
        tc = TrainConfig.from_dict({"sibling_order": "robot", **ckpt["train"]})
    except (KeyError, TypeError, ValueError, AttributeError, GlsoError) as exc:
        raise ModelError(f"{output}: malformed model file: {' '.join(str(exc).split())}") from None
    trained = {name: getattr(tc, name, None) for name in _RESUME_FIXED}
    trained.update(hidden=mc.hidden, latent=mc.latent, readout=mc.readout, no_ppn=not mc.ppn)
    for name in _RESUME_FIXED:
        source = ctx.get_parameter_source(name)
        if source is None or source.name in ("DEFAULT", "DEFAULT_MAP"):
            continue
        if name == "gamma" and given["no_ppn"]:
            continue  # --no-ppn trains with gamma 0 whatever --gamma says
        value, then = given[name], trained[name]
        if value == then:
            continue
        option = "--" + name.replace("_", "-")
        if name == "no_ppn":
            raise GlsoError(
                f"--no-ppn: {output} was trained with the property predictor; leave it out to resume"
            )
        if name == "bf16":
            raise GlsoError(f"--bf16: {output} was trained without --bf16; leave it out to resume")
        shown = f"{value:g}" if isinstance(value, float) else str(value)
        was = f"{then:g}" if isinstance(then, float) else str(then)
        raise GlsoError(f"{option} {shown}: {output} was trained with {was}; leave it out to resume")


@app.command("train")
def train_cmd(
    ctx: typer.Context,
    data: DataOpt,
    output: Annotated[Path, typer.Option("--output", "-o", help="Model/checkpoint file to write.")],
    no_ppn: Annotated[bool, typer.Option("--no-ppn", help="No property predictor (nopred/nogram).")] = False,
    hidden: Annotated[int, typer.Option("--hidden", min=1, help="Hidden size (GLSO: 450).")] = 450,
    latent: Annotated[int, typer.Option("--latent", min=1, help="Latent size (GLSO: 28).")] = 28,
    batch: Annotated[int, typer.Option("--batch", min=1, help="Designs per step (GLSO: 32).")] = 32,
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="Total training steps.")] = None,
    minutes: Annotated[
        float | None,
        typer.Option("--minutes", min=0.0, parser=_finite(0.0), help="Wall-clock budget of this run."),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed (init, split, data order, noise).")] = 0,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the checkpoint at -o.")] = False,
    lr: Annotated[
        float, typer.Option("--lr", min=0.0, parser=_finite(0.0), help="Adam learning rate.")
    ] = 1e-3,
    lr_every: Annotated[
        int, typer.Option("--lr-every", min=1, help="LR x0.9 every this many steps.")
    ] = 40_000,
    beta_warmup: Annotated[int, typer.Option("--beta-warmup", min=0, help="KL ramp start step.")] = 40_000,
    beta_every: Annotated[int, typer.Option("--beta-every", min=1, help="KL ramp period (steps).")] = 2_000,
    beta_step: Annotated[
        float, typer.Option("--beta-step", min=0.0, parser=_finite(0.0), help="KL weight increment.")
    ] = 0.002,
    beta_max: Annotated[
        float, typer.Option("--beta-max", min=0.0, parser=_finite(0.0), help="KL weight cap.")
    ] = 1.0,
    gamma: Annotated[
        float, typer.Option("--gamma", min=0.0, parser=_finite(0.0), help="PPN loss weight.")
    ] = 20.0,
    readout: Annotated[str, typer.Option("--readout", help="Graph readout: sum, average or root.")] = "sum",
    holdout: Annotated[
        float,
        typer.Option(
            "--holdout", min=0.0, max=0.5, parser=_finite(0.0, 0.5), help="Held-out fraction (at most 2000)."
        ),
    ] = 0.05,
    bf16: Annotated[bool, typer.Option("--bf16", help="bfloat16 autocast on CPU.")] = False,
    sibling_order: Annotated[
        str,
        typer.Option(
            "--sibling-order",
            help="Children order taught to the decoder: canonical (sorted) or robot (GLSO's).",
        ),
    ] = "canonical",
    log: Annotated[
        Path | None, typer.Option("--log", help="Metrics JSONL (default: OUTPUT.metrics.jsonl).")
    ] = None,
    threads: Annotated[
        int | None, typer.Option("--threads", help="Torch CPU threads, 1..CPUs (default: torch's).")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    workers: Annotated[
        int,
        typer.Option(
            "--workers", "-w", min=1, help="Processes sharing each batch (data-parallel; same updates)."
        ),
    ] = 1,
) -> None:
    """Train the graph VAE (GLSO's model and schedules; every size and schedule is an option)."""
    from glso.model.encoder import READOUTS
    from glso.model.train import train
    from glso.model.train_config import TrainConfig
    from glso.model.vae import VAEConfig

    if steps is None and minutes is None:
        raise GlsoError("give --steps N or --minutes M")
    if steps is not None and minutes is not None:
        raise GlsoError("give either --steps or --minutes, not both")
    if readout not in READOUTS:
        raise GlsoError(f"--readout: expected one of {', '.join(READOUTS)}, got {readout!r}")
    if output.exists() and not resume:
        raise GlsoError(f"{output}: exists; pass --resume to continue it, or remove it")
    if resume and output.exists():
        from glso.model.checkpoint import read_model_file

        ckpt = read_model_file(output)
        given = {
            "no_ppn": no_ppn,
            "hidden": hidden,
            "latent": latent,
            "batch": batch,
            "seed": seed,
            "lr": lr,
            "lr_every": lr_every,
            "beta_warmup": beta_warmup,
            "beta_every": beta_every,
            "beta_step": beta_step,
            "beta_max": beta_max,
            "gamma": gamma,
            "readout": readout,
            "holdout": holdout,
            "bf16": bf16,
            "sibling_order": sibling_order,
        }
        _check_resume(ctx, output, ckpt, given)
        done = int(ckpt.get("step", 0))
        if steps is not None and done >= steps:
            print(f"{output} is already at step {done} (--steps {steps}); nothing to do, left it as it is")
            return
    if threads is not None:
        import torch

        torch.set_num_threads(check_threads(threads))
    cfg = TrainConfig(
        batch=batch,
        lr=lr,
        lr_every=lr_every,
        beta_warmup=beta_warmup,
        beta_every=beta_every,
        beta_step=beta_step,
        beta_max=beta_max,
        gamma=0.0 if no_ppn else gamma,
        seed=seed,
        holdout=holdout,
        bf16=bf16,
        sibling_order=sibling_order,
    )
    mc = VAEConfig(hidden=hidden, latent=latent, readout=readout, ppn=not no_ppn)
    ds = _load_data(data)
    ckpt = train(
        ds,
        output,
        model_config=mc,
        cfg=cfg,
        steps=steps,
        minutes=minutes,
        resume=resume,
        log_path=log,
        progress=not quiet,
        workers=workers,
    )
    last = ckpt.get("last", {})
    summary = ", ".join(f"{k} {last[k]:.3f}" for k in ("loss", "label_acc", "stop_acc") if k in last)
    tail = f", {summary}" if summary else ""
    print(f"wrote {output} (step {ckpt['step']}, {ckpt['elapsed_s'] / 60:.1f} min{tail})")


@app.command("vae-eval")
def vae_eval_cmd(
    data: DataOpt,
    model: ModelOpt = None,
    n: Annotated[int, typer.Option("--n", "-n", min=1, help="Designs measured and prior samples.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the prior samples / subsample.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    split: Annotated[
        str | None,
        typer.Option(
            "--split",
            help="held-out | train | all: which designs of the model's own training file to measure "
            "(default held-out; another file is always measured whole).",
        ),
    ] = None,
) -> None:
    """Reconstruction (held-out split of the model's own training file, else every design), prior
    validity, uniqueness and novelty, PPN error."""
    import numpy as np

    from glso.model.checkpoint import check_vocabulary
    from glso.model.metrics import evaluate

    check_seed(seed)
    if split not in (None, "held-out", "train", "all"):
        raise GlsoError(f"--split: expected held-out, train or all, got {split!r}")
    loaded = _load_model(model)
    ds = _load_data(data)
    check_vocabulary(loaded, ds.vocabulary, ds.grammar_hash, f"the data {data}")
    own = loaded.meta.get("data", {}).get("fingerprint") == ds.fingerprint
    if not own and split in ("held-out", "train"):
        raise GlsoError(f"--split {split}: {data} is not the file the model was trained on")
    held = np.asarray(loaded.meta.get("holdout", []), dtype=np.int64) if own else np.zeros(0, np.int64)
    split = split or ("held-out" if own else "all")
    if split == "held-out":
        idx = held
        if len(idx) == 0:
            raise GlsoError(f"{data}: the model was trained on every design of this file (no held-out split)")
    elif split == "train":
        keep = np.ones(len(ds), dtype=bool)
        keep[held] = False
        idx = np.flatnonzero(keep)
    else:
        idx = np.arange(len(ds))
    if len(idx) > n:
        idx = np.sort(np.random.default_rng(seed).choice(idx, n, replace=False))
    train_hashes = _train_hashes(loaded, ds, own)
    res = evaluate(
        loaded,
        [ds.trees[i] for i in idx],
        hashes=[ds.hashes[i] for i in idx] if ds.hashes is not None else None,
        contacts=ds.contacts[idx] if ds.contacts is not None else None,
        train_hashes=train_hashes,
        n_prior=n,
        seed=seed,
        split=split,
    )
    out = res.to_dict()
    if as_json:
        print(json.dumps(out, indent=2))
        return
    print(f"model {loaded.path}  data {data} ({split}, {res.n_designs} designs)")
    print(f"  reconstruction  {res.reconstruction:.3f}")
    for size, (hits, total) in res.reconstruction_by_links.items():
        print(f"    {size:>5} links  {hits / total:.3f}  ({hits}/{total})")
    print(f"  prior valid     {res.prior_valid:.3f}  ({res.n_prior} samples)")
    print(f"  prior mean size {res.mean_nodes_prior:.1f} links")
    print(f"  prior unique    {res.prior_unique:.3f}")
    print(f"  prior novel     {res.prior_novel:.3f}")
    if res.ppn_mse is not None:
        print(f"  PPN MSE         {res.ppn_mse:.4f}")


def _train_hashes(loaded: Any, ds: Any, own: bool) -> set[str]:
    stored = loaded.meta.get("train_hashes")
    if stored is not None:
        return {f"{int(h) & 0xFFFFFFFFFFFFFFFF:016x}" for h in stored.tolist()}
    if own and ds.hashes is not None:
        held = set(int(i) for i in loaded.meta.get("holdout", []))
        return {h for i, h in enumerate(ds.hashes) if i not in held}
    return set()


def _design_tree(loaded: Any, path: Path):
    from glso.design.design_file import load_design
    from glso.design.encoding import encode_robot
    from glso.design.robot import build_robot
    from glso.model.batching import tree_info
    from glso.model.checkpoint import ModelError

    design = load_design(path)
    if design.grammar_hash and loaded.grammar_hash and design.grammar_hash != loaded.grammar_hash:
        raise ModelError(
            f"{path}: the design comes from grammar {design.grammar_hash}; "
            f"the model was trained for grammar {loaded.grammar_hash}"
        )
    try:
        parents, labels = encode_robot(build_robot(design.graph), loaded.vocabulary)
    except GlsoError as exc:
        raise ModelError(f"{path}: not in the model's vocabulary: {exc}") from None
    return tree_info(parents, labels)


@app.command("encode")
def encode_cmd(
    design: Annotated[Path, typer.Argument(help="Design JSON file.")],
    model: ModelOpt = None,
) -> None:
    """Print a design's latent mean (space-separated, one line)."""
    from glso.model.metrics import encode_means

    loaded = _load_model(model)
    mu = encode_means(loaded, [_design_tree(loaded, design)])[0]
    print(" ".join(f"{v:.6g}" for v in mu))


def _parse_z(text: str, latent: int):
    import numpy as np

    parts = text.replace(",", " ").split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise GlsoError("--z: expected space-separated numbers") from None
    if len(values) != latent:
        raise GlsoError(f"--z: the model's latent space has {latent} dimensions, got {len(values)} numbers")
    top = float(np.finfo(np.float32).max)
    for text, value in zip(parts, values, strict=True):
        if not math.isfinite(value):
            raise GlsoError(f"--z: {text} is not a finite number")
        if abs(value) > top:  # finite, but the model computes in float32
            raise GlsoError(f"--z: {text} is out of range (a latent coordinate must be within +-{top:.3g})")
    return np.array(values, dtype=np.float32)


def _save_decoded(loaded: Any, parents: Any, labels: Any, output: Path) -> Any:
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.loader import default_grammar
    from glso.model.metrics import tree_graph

    graph = tree_graph(loaded, parents, labels)
    g = default_grammar()
    design = design_from_graph(graph, g if g.content_hash == loaded.grammar_hash else None)
    save_design(design, output)
    return design


@app.command("decode")
def decode_cmd(
    z: Annotated[str, typer.Option("--z", help="Latent vector, space-separated.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Design JSON file to write.")],
    model: ModelOpt = None,
) -> None:
    """Greedily decode a latent vector into a design file."""
    loaded = _load_model(model)
    vec = _parse_z(z, loaded.config.latent)
    parents, labels = loaded.model.decode(vec[None, :])[0]
    design = _save_decoded(loaded, parents, labels, output)
    print(f"wrote {output} ({len(parents)} links, hash {design.hash})")


def _limb_count(t: Any, body: set[int]) -> int:
    return sum(
        1 for i in range(1, t.size) if int(t.labels[i]) not in body and int(t.labels[t.parents[i]]) in body
    )


def _contact_count(row: Any) -> int:
    pts = row.reshape(-1, 2)
    return int(sum(1 for x, zz in pts if not (abs(x - 2.0) < 1e-6 and abs(zz) < 1e-6)))


def _check_png(output: Path) -> None:
    if output.is_dir():
        raise GlsoError(f"-o: {output}: is a directory, expected a .png file name")
    if output.suffix.lower() != ".png":
        raise GlsoError(f"-o: {output}: expected a .png file name")


@app.command("plot-latent")
def plot_latent_cmd(
    data: DataOpt,
    output: Annotated[Path, typer.Option("--output", "-o", help="Image file (.png).")],
    model: ModelOpt = None,
    color: Annotated[
        str,
        typer.Option("--color", help="legs, links, contacts, or a run (id or label) to colour by reward."),
    ] = "legs",
    db: Annotated[Path, typer.Option("--db", help="Results database of --color RUN.")] = Path("runs")
    / "glso.sqlite",
    n: Annotated[int, typer.Option("--n", "-n", min=2, help="Designs plotted (random subset).")] = 5000,
    seed: Annotated[int, typer.Option("--seed", help="Subset seed.")] = 0,
) -> None:
    """Latent means projected on their first two principal components, coloured by a property.

    With ``--color RUN`` the designs are drawn in grey and the latent points a glso run evaluated are
    projected on the same components, coloured by their rewards.
    """
    import numpy as np

    from glso.model.checkpoint import check_vocabulary
    from glso.model.metrics import encode_means

    check_seed(seed)
    _check_png(output)
    run_points = None
    if color not in PROPERTY_COLORS:
        run_points = _run_latents(db, color, model)
    loaded = _load_model(model)
    ds = _load_data(data)
    check_vocabulary(loaded, ds.vocabulary, ds.grammar_hash, f"the data {data}")
    if color == "contacts" and ds.contacts is None:
        raise GlsoError(f"{data}: has no contact features (--color contacts)")
    if run_points is not None and run_points[0].shape[1] != loaded.config.latent:
        raise GlsoError(
            f"--color {color}: the run's latent points have {run_points[0].shape[1]} dimensions, "
            f"the model {loaded.config.latent}"
        )
    idx = np.arange(len(ds))
    if len(idx) > n:
        idx = np.sort(np.random.default_rng(seed).choice(idx, n, replace=False))
    trees = [ds.trees[i] for i in idx]
    mu = encode_means(loaded, trees)
    mean = mu.mean(0)
    centred = mu - mean
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    xy = centred @ vt[:2].T
    explained = (s[:2] ** 2) / max(1e-12, float((s**2).sum()))
    if run_points is not None:
        z, rewards, label = run_points
        _scatter(xy, None, "", explained, output, overlay=((z - mean) @ vt[:2].T, rewards, label))
        print(f"wrote {output} ({len(idx)} designs, {len(z)} points of {label})")
        return
    body = set(loaded.config.body_labels)
    if color == "legs":
        values = np.array([_limb_count(t, body) for t in trees])
    elif color == "links":
        values = np.array([t.size for t in trees])
    else:
        values = np.array([_contact_count(ds.contacts[i]) for i in idx])
    _scatter(xy, values, color, explained, output)
    print(f"wrote {output} ({len(idx)} designs)")


PROPERTY_COLORS = ("legs", "links", "contacts")


def _run_latents(db: Path, ref: str, model: Path | None) -> tuple[Any, Any, str]:
    """(latent points, rewards, run label) of run ``ref`` in ``db``, checked against the model."""
    from glso.model.checkpoint import resolve_model_path
    from glso.records.store import Store
    from glso.search.latent_bo import model_digest

    if not (ref.isdigit() or ref.startswith("run")):
        raise GlsoError(f"--color: expected legs, links, contacts or a run id/label, got {ref!r}")
    if not db.exists():
        raise GlsoError(f"{db}: no such results database (--color {ref} needs --db)")
    with Store(db) as store:
        run = store.get_run(ref)
        z, rewards = store.latent_rewards(run.id)
    if len(z) == 0:
        raise GlsoError(f"--color {ref}: run {run.label} has no latent points (only glso runs have them)")
    path = resolve_model_path(model)
    digest = model_digest(path)
    if run.model and not run.model.endswith("@" + digest):
        raise GlsoError(
            f"--color {ref}: run {run.label} searched the latent space of {run.model}, "
            f"not of {path.name}@{digest}; pass that model with --model"
        )
    return z, rewards, run.label


def _scatter(xy: Any, values: Any, label: str, explained: Any, output: Path, overlay: Any = None) -> None:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    if overlay is None:
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, s=6, cmap="viridis", alpha=0.8, linewidths=0)
        fig.colorbar(sc, ax=ax, label=label)
    else:
        pts, rewards, run_label = overlay
        ax.scatter(xy[:, 0], xy[:, 1], c="0.8", s=4, alpha=0.6, linewidths=0, label="designs")
        order = np.argsort(rewards)  # best points on top
        sc = ax.scatter(pts[order, 0], pts[order, 1], c=rewards[order], s=14, cmap="viridis", linewidths=0)
        fig.colorbar(sc, ax=ax, label=f"reward ({run_label})")
    ax.set_xlabel(f"PC 1 ({100 * explained[0]:.0f}% var.)")
    ax.set_ylabel(f"PC 2 ({100 * explained[1]:.0f}% var.)")
    ax.set_title("latent means")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(output)
    plt.close(fig)


@app.command("interpolate")
def interpolate_cmd(
    a: Annotated[Path, typer.Argument(help="First design JSON file.")],
    b: Annotated[Path, typer.Argument(help="Second design JSON file.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Image strip (.png).")],
    model: ModelOpt = None,
    k: Annotated[int, typer.Option("--steps", "-k", min=2, help="Designs in the strip.")] = 7,
    schematic: Annotated[bool, typer.Option("--schematic", help="Draw trees instead of rendering.")] = False,
) -> None:
    """Decode the straight line between two designs' latent means into a strip of images."""
    import numpy as np

    from glso.model.metrics import encode_means

    _check_png(output)
    loaded = _load_model(model)
    mu = encode_means(loaded, [_design_tree(loaded, a), _design_tree(loaded, b)])
    ts = np.linspace(0.0, 1.0, k, dtype=np.float32)
    z = (1 - ts)[:, None] * mu[0] + ts[:, None] * mu[1]
    trees = loaded.model.decode(z)
    images = None if schematic else _render_trees(loaded, trees)
    if images is None:
        _draw_schematic(loaded, trees, ts, output)
    else:
        import imageio.v2 as imageio

        output.parent.mkdir(parents=True, exist_ok=True)
        imageio.imwrite(output, np.concatenate(images, axis=1))
    print(f"wrote {output} ({k} designs)")


def _render_trees(loaded: Any, trees: Any) -> list | None:
    try:
        import mujoco

        from glso.control.evaluate import prepare
        from glso.design.robot import build_robot
        from glso.model.metrics import tree_graph
        from glso.sim import render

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
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def _evaluated_designs(
    db: Path, task: str, methods: list[str] | None, fidelity: str | None, max_run: int | None
) -> tuple[list[str], Any]:
    """(design JSONs, rewards) of a task's distinct valid evaluated designs in ``db``, from the runs of
    ``methods`` (None: all) at one fidelity, up to run id ``max_run``."""
    import numpy as np

    from glso.records.store import Store

    with Store(db, readonly=True) as store:
        runs = [
            r
            for r in store.list_runs()
            if r.task == task
            and (methods is None or r.method in methods)
            and (max_run is None or r.id <= max_run)
            and (fidelity is None or r.fidelity == fidelity)
        ]
        fidelities = sorted({r.fidelity for r in runs})
        if len(fidelities) > 1:
            raise GlsoError(
                f"{db}: runs on {task} at fidelities {', '.join(fidelities)}; choose one with --fidelity"
            )
        seen: dict[str, tuple[str, float]] = {}
        for run in runs:
            for rec in store.records(run.id):
                if rec.counted and rec.valid and rec.reward is not None and rec.design_hash not in seen:
                    seen[rec.design_hash] = (rec.design_json, float(rec.reward))
    if not seen:
        what = "" if methods is None else f" of {', '.join(methods)}"
        raise GlsoError(f"{db}: no valid evaluated designs on {task}{what}")
    return [d for d, _ in seen.values()], np.array([r for _, r in seen.values()])


@app.command("latent-smoothness")
def latent_smoothness_cmd(
    db: Annotated[Path, typer.Option("--db", help="Results database with evaluated designs.")],
    models: Annotated[
        list[Path] | None,
        typer.Option("--model", "-m", help="Model file (repeat to compare; default: shipped)."),
    ] = None,
    task: Annotated[str, typer.Option("--task", help="Task whose rewards are compared.")] = "flat",
    methods: Annotated[
        str,
        typer.Option("--methods", help="Runs whose designs are used: a comma list, or 'all'."),
    ] = "random,mcts,ghs,ga",
    k: Annotated[int, typer.Option("--k", min=1, help="Neighbours per design.")] = 5,
    boot: Annotated[int, typer.Option("--boot", min=10, help="Bootstrap resamples.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the bootstrap and permutations.")] = 0,
    fidelity: Annotated[
        str | None, typer.Option("--fidelity", help="Only runs at this fidelity (needed when runs mix them).")
    ] = None,
    max_run: Annotated[
        int | None, typer.Option("--max-run", min=1, help="Only runs up to this id (a fixed snapshot).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """How well each model's latent space groups designs of similar reward (k-NN agreement).

    Every distinct valid design evaluated on the task is encoded (its latent mean); its reward is
    predicted by the mean reward of its k nearest designs in the latent space, and the agreement is
    scored (Spearman rho, R^2, the shuffled-reward null, bootstrap intervals; glso.model.smoothness).
    By default the designs come from the runs that do not search a latent space (random, mcts, ghs,
    ga), so that no model is favoured by where its own search went."""
    import numpy as np

    from glso.control.fidelity import get_fidelity
    from glso.control.task import get_task
    from glso.design.design_file import loads_design
    from glso.design.encoding import encode_robot
    from glso.design.robot import build_robot
    from glso.model.batching import tree_info
    from glso.model.metrics import encode_means
    from glso.model.smoothness import bootstrap_indices, latent_smoothness, paired_difference
    from glso.search.base import get_method

    check_seed(seed)
    if not db.is_file():
        raise GlsoError(f"{db}: no such results database")
    from glso.study.plan import split_list

    wanted = None if methods.strip() == "all" else split_list(methods, "methods")
    # unknown names are errors, as in the other commands (not an empty selection)
    task = get_task(task).key
    fidelity = get_fidelity(fidelity).name if fidelity is not None else None
    wanted = [get_method(m).name for m in wanted] if wanted is not None else None
    designs, rewards = _evaluated_designs(db, task, wanted, fidelity, max_run)
    paths = list(models) if models else [None]
    loaded = [_load_model(p) for p in paths]
    names = [p.name if p is not None else "shipped" for p in paths]
    trees: list[dict[int, Any]] = []
    for model in loaded:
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
            f"{db}: only {len(common)} designs on {task} that every model encodes; need more than k={k}"
        )
    y = rewards[common]
    rng = np.random.default_rng(seed)
    resamples = bootstrap_indices(len(common), boot, rng)
    scores = []
    for model, encoded in zip(loaded, trees, strict=True):
        z = encode_means(model, [encoded[i] for i in common])
        scores.append(latent_smoothness(z, y, k, resamples=resamples, rng=rng))
    out = []
    for name, path, score in zip(names, paths, scores, strict=True):
        row = {"model": name, "path": None if path is None else str(path), **score.to_dict()}
        if score is not scores[0]:
            diff, ci = paired_difference(score, scores[0], y, resamples)
            finite = [float(v) if np.isfinite(v) else None for v in (diff, *ci)]
            row["spearman_minus_first"] = finite[0]
            row["spearman_minus_first_ci"] = finite[1:]
        out.append(row)
    skipped = len(designs) - len(common)
    if as_json:
        print(
            json.dumps(
                {"task": task, "methods": wanted or "all", "skipped": skipped, "models": out}, indent=1
            )
        )
        return
    source = "all methods" if wanted is None else ", ".join(wanted)
    outside = f"; {skipped} outside a model's vocabulary" if skipped else ""
    print(f"{task}: {len(common)} distinct valid designs ({source}{outside}), k = {k}, {boot} resamples")
    for row in out:

        def f(x: float | None, sign: str = "") -> str:
            return "nan" if x is None else format(x, f"{sign}.3f")

        line = (
            f"  {row['model']}: Spearman {f(row['spearman'])} [{f(row['spearman_ci'][0])}, "
            f"{f(row['spearman_ci'][1])}], R^2 {f(row['r2'])} [{f(row['r2_ci'][0])}, {f(row['r2_ci'][1])}], "
            f"shuffled {f(row['null_spearman_mean'])} +- {f(row['null_spearman_sd'])}; "
            f"{row['duplicate_latents']} designs share a latent mean with another"
        )
        if "spearman_minus_first" in row:
            lo, hi = row["spearman_minus_first_ci"]
            diff = row["spearman_minus_first"]
            line += f"; minus {out[0]['model']}: {f(diff, '+')} [{f(lo, '+')}, {f(hi, '+')}]"
        print(line)
