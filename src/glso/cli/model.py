"""``glso model``: the graph VAE's commands (train, eval, encode, decode, plot, interpolate, smoothness)."""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from glso.errors import GlsoError
from glso.limits import check_seed
from glso.model.config import TrainConfig, VAEConfig
from glso.model.pictures import PROPERTY_COLORS

from .app import app

model_app = typer.Typer(
    help="The graph VAE: train, evaluate, encode, decode, plot, interpolate, smoothness.",
    no_args_is_help=True,
)
app.add_typer(model_app, name="model")


def model_command(
    name: str, old: str, **settings: Any
) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Register a command as ``glso model NAME`` and, for one release, as the hidden top-level
    ``glso OLD`` that it was before, which says so on stderr (``settings``: typer's command settings)."""

    def register(fn: Callable[..., None]) -> Callable[..., None]:
        model_app.command(name, **settings)(fn)

        @functools.wraps(fn)
        def alias(*args: Any, **kwargs: Any) -> None:
            print(
                f"note: `glso {old}` is now `glso model {name}`; the old name goes in the next release",
                file=sys.stderr,
            )
            fn(*args, **kwargs)

        app.command(old, hidden=True, **settings)(alias)
        return fn

    return register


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


def _given(ctx: typer.Context, names: tuple[str, ...]) -> set[str]:
    """The parameters among ``names`` that the command line set (not left at their defaults)."""
    return {
        name
        for name in names
        if getattr(ctx.get_parameter_source(name), "name", "DEFAULT") not in ("DEFAULT", "DEFAULT_MAP")
    }


_T, _V = TrainConfig, VAEConfig  # the defaults shown are the config dataclasses' own


@model_command("train", old="train")
def train_cmd(
    ctx: typer.Context,
    data: DataOpt,
    output: Annotated[Path, typer.Option("--output", "-o", help="Model/checkpoint file to write.")],
    no_ppn: Annotated[bool, typer.Option("--no-ppn", help="No property predictor (nopred/nogram).")] = False,
    hidden: Annotated[int, typer.Option("--hidden", help="Hidden size (GLSO's).")] = _V.hidden,
    latent: Annotated[int, typer.Option("--latent", help="Latent size (GLSO's).")] = _V.latent,
    batch: Annotated[int, typer.Option("--batch", help="Designs per step (GLSO's).")] = _T.batch,
    steps: Annotated[int | None, typer.Option("--steps", help="Total training steps.")] = None,
    minutes: Annotated[float | None, typer.Option("--minutes", help="Wall-clock budget of this run.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed (init, split, data order, noise).")] = _T.seed,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the checkpoint at -o.")] = False,
    lr: Annotated[float, typer.Option("--lr", help="Adam learning rate.")] = _T.lr,
    lr_every: Annotated[int, typer.Option("--lr-every", help="LR x0.9 every this many steps.")] = _T.lr_every,
    beta_warmup: Annotated[int, typer.Option("--beta-warmup", help="KL ramp start step.")] = _T.beta_warmup,
    beta_every: Annotated[int, typer.Option("--beta-every", help="KL ramp period (steps).")] = _T.beta_every,
    beta_step: Annotated[float, typer.Option("--beta-step", help="KL weight increment.")] = _T.beta_step,
    beta_max: Annotated[float, typer.Option("--beta-max", help="KL weight cap.")] = _T.beta_max,
    gamma: Annotated[float, typer.Option("--gamma", help="PPN loss weight.")] = _T.gamma,
    readout: Annotated[
        str, typer.Option("--readout", help="Graph readout: sum, average or root.")
    ] = _V.readout,
    holdout: Annotated[
        float, typer.Option("--holdout", help="Held-out fraction, 0 to 0.5 (at most 2000 designs).")
    ] = _T.holdout,
    bf16: Annotated[bool, typer.Option("--bf16", help="bfloat16 autocast on CPU.")] = _T.bf16,
    sibling_order: Annotated[
        str,
        typer.Option(
            "--sibling-order",
            help="Children order taught to the decoder: canonical (sorted) or robot (GLSO's).",
        ),
    ] = _T.sibling_order,
    log: Annotated[
        Path | None, typer.Option("--log", help="Metrics JSONL (default: OUTPUT.metrics.jsonl).")
    ] = None,
    threads: Annotated[
        int | None, typer.Option("--threads", help="Torch CPU threads, 1..CPUs (default: torch's).")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    workers: Annotated[
        int,
        typer.Option("--workers", "-w", help="Processes sharing each batch (data-parallel; same updates)."),
    ] = 1,
) -> None:
    """Train the graph VAE (GLSO's model and schedules; every size and schedule is an option).

    A resumed run (--resume) keeps its checkpoint's settings; giving one that differs is refused."""
    from glso.model.train import load_training_data, train

    settings = {
        "batch": batch, "lr": lr, "lr_every": lr_every, "beta_warmup": beta_warmup,
        "beta_every": beta_every, "beta_step": beta_step, "beta_max": beta_max, "seed": seed,
        "holdout": holdout, "bf16": bf16, "sibling_order": sibling_order,
        "gamma": 0.0 if no_ppn else gamma,
    }  # fmt: skip
    cfg = TrainConfig(**settings)
    mc = VAEConfig(hidden=hidden, latent=latent, readout=readout, ppn=not no_ppn)
    given = _given(ctx, (*settings, "hidden", "latent", "readout", "no_ppn"))
    given = {"ppn" if name == "no_ppn" else name for name in given}
    ckpt = train(
        load_training_data(data), output, model_config=mc, cfg=cfg, steps=steps, minutes=minutes,
        resume=resume, log_path=log, progress=not quiet, workers=workers, given=given, threads=threads,
    )  # fmt: skip
    if ckpt["updates"] == 0 and resume:
        print(
            f"{output} is already at step {ckpt['step']} (--steps {steps}); nothing to do, left it as it is"
        )
        return
    last = ckpt.get("last", {})
    summary = ", ".join(f"{k} {last[k]:.3f}" for k in ("loss", "label_acc", "stop_acc") if k in last)
    tail = f", {summary}" if summary else ""
    print(f"wrote {output} (step {ckpt['step']}, {ckpt['elapsed_s'] / 60:.1f} min{tail})")


@model_command("eval", old="vae-eval")
def vae_eval_cmd(
    data: DataOpt,
    model: ModelOpt = None,
    n: Annotated[int, typer.Option("--n", "-n", help="Designs measured and prior samples.")] = 1000,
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
    from glso.model.metrics import evaluate_on_data

    loaded = _load_model(model)
    res = evaluate_on_data(loaded, _load_data(data), n=n, seed=seed, split=split)
    out = res.to_dict()
    if as_json:
        print(json.dumps(out, indent=2))
        return
    print(f"model {loaded.path}  data {data} ({res.split}, {res.n_designs} designs)")
    print(f"  reconstruction  {res.reconstruction:.3f}")
    for size, (hits, total) in res.reconstruction_by_links.items():
        print(f"    {size:>5} links  {hits / total:.3f}  ({hits}/{total})")
    m = res.misses
    if m is not None and m["size"] + m["labels"] + m["structure"] > 0:
        print(
            f"    misses        size {m['size']}, labels {m['labels']}, structure {m['structure']}"
            f" (decodes invalid: {m['invalid']})"
        )
    print(f"  prior valid     {res.prior_valid:.3f}  ({res.n_prior} samples)")
    print(f"  prior mean size {res.mean_nodes_prior:.1f} links")
    print(f"  prior unique    {res.prior_unique:.3f}")
    print(f"  prior novel     {res.prior_novel:.3f}")
    if res.ppn_mse is not None:
        print(f"  PPN MSE         {res.ppn_mse:.4f}")
    if res.showcase is not None:
        exact = ", ".join(f"{name} {'yes' if ok else 'no'}" for name, ok in res.showcase.items())
        print(f"  showcase exact  {sum(res.showcase.values())}/{len(res.showcase)}  ({exact})")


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


@model_command("encode", old="encode")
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
        raise GlsoError("the latent vector: expected space-separated numbers") from None
    if len(values) != latent:
        raise GlsoError(
            f"the latent vector: the model's latent space has {latent} dimensions, got {len(values)} numbers"
        )
    top = float(np.finfo(np.float32).max)
    for text, value in zip(parts, values, strict=True):
        if not math.isfinite(value):
            raise GlsoError(f"the latent vector: {text} is not a finite number")
        if abs(value) > top:  # finite, but the model computes in float32
            raise GlsoError(
                f"the latent vector: {text} is out of range (a latent coordinate must be within +-{top:.3g})"
            )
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


#: a vector that starts with a minus sign ("-0.1 2.3 ...") is the argument, not an unknown option
@model_command("decode", old="decode", context_settings={"ignore_unknown_options": True})
def decode_cmd(
    output: Annotated[Path, typer.Option("--output", "-o", help="Design JSON file to write.")],
    vector: Annotated[
        str | None,
        typer.Argument(
            help="Latent vector, space- or comma-separated (what `glso model encode` prints); "
            "- or left out: read it from standard input.",
            show_default=False,
        ),
    ] = None,
    z: Annotated[str | None, typer.Option("--z", help="The latent vector, as an option.")] = None,
    model: ModelOpt = None,
) -> None:
    """Greedily decode a latent vector into a design file.

    The vector composes with encode: glso model decode "$(glso model encode a.json)" -o b.json, or
    glso model encode a.json | glso model decode -o b.json."""
    if vector is not None and z is not None:
        raise GlsoError("give the latent vector once: as the argument or as --z")
    text = z if z is not None else vector
    if text is None or text == "-":
        if text is None and sys.stdin.isatty():
            raise GlsoError("give a latent vector (the argument, --z, or standard input)")
        text = sys.stdin.read()
    loaded = _load_model(model)
    vec = _parse_z(text, loaded.config.latent)
    parents, labels = loaded.model.decode(vec[None, :])[0]
    design = _save_decoded(loaded, parents, labels, output)
    print(f"wrote {output} ({len(parents)} links, hash {design.hash})")


def _check_png(output: Path) -> None:
    if output.is_dir():
        raise GlsoError(f"-o: {output}: is a directory, expected a .png file name")
    if output.suffix.lower() != ".png":
        raise GlsoError(f"-o: {output}: expected a .png file name")


@model_command("plot", old="plot-latent")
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
    from glso.model.pictures import plot_latent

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
    overlay = None if run_points is None else (run_points[0], run_points[1], f"reward ({run_points[2]})")
    plot_latent(loaded, [ds.trees[i] for i in idx], output, color, ds.contacts, idx, overlay)
    if run_points is not None:
        print(f"wrote {output} ({len(idx)} designs, {len(run_points[0])} points of {run_points[2]})")
    else:
        print(f"wrote {output} ({len(idx)} designs)")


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


@model_command("interpolate", old="interpolate")
def interpolate_cmd(
    a: Annotated[Path, typer.Argument(help="First design JSON file.")],
    b: Annotated[Path, typer.Argument(help="Second design JSON file.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Image strip (.png).")],
    model: ModelOpt = None,
    k: Annotated[int, typer.Option("--steps", "-k", min=2, help="Designs in the strip.")] = 7,
    schematic: Annotated[bool, typer.Option("--schematic", help="Draw trees instead of rendering.")] = False,
) -> None:
    """Decode the straight line between two designs' latent means into a strip of images."""
    from glso.model.metrics import encode_means
    from glso.model.pictures import interpolation_strip

    _check_png(output)
    loaded = _load_model(model)
    mu = encode_means(loaded, [_design_tree(loaded, a), _design_tree(loaded, b)])
    interpolation_strip(loaded, mu[0], mu[1], k, output, schematic=schematic)
    print(f"wrote {output} ({k} designs)")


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


@model_command("smoothness", old="latent-smoothness")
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
    k: Annotated[int, typer.Option("--k", help="Neighbours per design (at least 1).")] = 5,
    boot: Annotated[int, typer.Option("--boot", help="Bootstrap resamples (at least 10).")] = 1000,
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
    from glso.control.fidelity import get_fidelity
    from glso.control.task import get_task
    from glso.model.smoothness import compare_models
    from glso.search.registry import get_method
    from glso.study.plan import split_list

    if not db.is_file():
        raise GlsoError(f"{db}: no such results database")
    wanted = None if methods.strip() == "all" else split_list(methods, "methods")
    # unknown names are errors, as in the other commands (not an empty selection)
    task = get_task(task).key
    fidelity = get_fidelity(fidelity).name if fidelity is not None else None
    wanted = [get_method(m).name for m in wanted] if wanted is not None else None
    designs, rewards = _evaluated_designs(db, task, wanted, fidelity, max_run)
    paths = list(models) if models else [None]
    names = [p.name if p is not None else "shipped" for p in paths]
    try:
        out, n_common = compare_models(
            [_load_model(p) for p in paths], names, designs, rewards, k, boot, seed
        )
    except GlsoError as exc:
        if str(exc).startswith("only "):
            raise GlsoError(f"{db}: {exc} on {task}") from None
        raise
    for row, path in zip(out, paths, strict=True):
        row["path"] = None if path is None else str(path)
    skipped = len(designs) - n_common
    if as_json:
        print(
            json.dumps(
                {"task": task, "methods": wanted or "all", "skipped": skipped, "models": out}, indent=1
            )
        )
        return
    source = "all methods" if wanted is None else ", ".join(wanted)
    outside = f"; {skipped} outside a model's vocabulary" if skipped else ""
    print(f"{task}: {n_common} distinct valid designs ({source}{outside}), k = {k}, {boot} resamples")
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
