"""Training the graph VAE: data, schedules, the loop, checkpoints and resume.

Schedules are pure functions of the step, as GLSO's ``vae_train.py`` computes them:

* learning rate ``lr * lr_decay ** (1 + step // lr_every)``: the original steps ``ExponentialLR(0.9)`` once
  before training (so it starts at 0.9 lr) and then every 40,000 steps;
* ``beta`` starts at ``beta0``; from step ``beta_warmup`` on it grows by ``beta_step`` every ``beta_every``
  steps, capped at ``beta_max`` (original: 0 / 40,000 / 0.002 / 2,000 / 1.0).

Data order: epoch ``e`` visits the training designs in the permutation drawn from ``(seed, e)`` in batches
of ``batch`` (the last partial batch is kept, as the original); the latent noise of step ``s`` comes from
a generator seeded with ``(seed, s)``. With the Adam state saved in the checkpoint, a resumed run therefore
continues exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from glso.data import store
from glso.design.robot import BODY_RADIUS
from glso.errors import GlsoError
from glso.limits import check_threads
from glso.model.batches import STAT_KEYS, batch_indices, batch_losses
from glso.model.batching import TreeInfo, canonical_sibling_order, tree_info
from glso.model.checkpoint import FORMAT, VERSION, read_model_file, save_atomic
from glso.model.config import ModelError, TrainConfig
from glso.model.parallel import GradientGroup, step_generator
from glso.model.vae import GraphVAE, VAEConfig
from glso.output import atomic_write


@dataclass
class TrainingData:
    """Encoded designs (and their contact vectors) ready for training or evaluation."""

    trees: list[TreeInfo]
    contacts: np.ndarray | None  # (N, 16) float32, None for data without contacts
    vocabulary: Any  # glso.design.encoding.Vocabulary or None
    grammar_hash: str | None
    grammar_name: str | None = None
    kind: str = "grammar"  # "grammar" or "random"
    path: str = ""
    fingerprint: str = ""
    hashes: list[str] | None = None  # canonical design hashes (novelty of prior samples)

    def __post_init__(self) -> None:
        if not self.fingerprint:
            self.fingerprint = fingerprint(self.trees)
        if self.contacts is not None and len(self.contacts) != len(self.trees):
            raise ModelError(f"{self.path}: {len(self.trees)} designs but {len(self.contacts)} contact rows")

    def __len__(self) -> int:
        return len(self.trees)

    @property
    def body_labels(self) -> tuple[int, ...]:
        return body_labels(self.vocabulary)


def fingerprint(trees: Sequence[TreeInfo]) -> str:
    h = hashlib.sha256()
    for t in trees:
        h.update(t.parents.astype(np.int32).tobytes())
        h.update(b"|")
        h.update(t.labels.astype(np.int32).tobytes())
        h.update(b";")
    return h.hexdigest()[:16]


def body_labels(vocab: Any) -> tuple[int, ...]:
    """Labels whose link is a body segment (radius 0.045), from the vocabulary."""
    if vocab is None:
        return ()

    body = [k for k, a in enumerate(vocab.links) if math.isclose(a.radius, BODY_RADIUS, rel_tol=1e-6)]
    return tuple(k * vocab.n_joints + j for k in body for j in range(vocab.n_joints))


def data_from_arrays(
    parents: Sequence[Sequence[int]],
    labels: Sequence[Sequence[int]],
    contacts: np.ndarray | None,
    vocabulary: Any,
    grammar_hash: str | None,
    **kw: Any,
) -> TrainingData:
    trees = [tree_info(p, lab) for p, lab in zip(parents, labels, strict=True)]
    c = None if contacts is None else np.asarray(contacts, dtype=np.float32).reshape(len(trees), -1)
    return TrainingData(trees, c, vocabulary, grammar_hash, **kw)


def load_training_data(path: str | os.PathLike[str]) -> TrainingData:
    """Read a dataset file written by ``glso collect`` (see ``glso.data.store``)."""
    ds = store.load_dataset(path)
    vocab = ds.vocabulary
    kind = "random" if getattr(ds, "kind", "grammar") == "random" else "grammar"
    return data_from_arrays(
        ds.parents,
        ds.labels,
        ds.contacts if kind == "grammar" else None,
        vocab,
        ds.grammar_hash if kind == "grammar" else None,
        grammar_name=getattr(ds, "grammar_name", None),
        kind=kind,
        path=str(path),
        hashes=[f"{int(h):016x}" for h in ds.hashes],
    )


def training_trees(data: TrainingData, sibling_order: str) -> list[TreeInfo]:
    """The trees as the decoder is taught them (see ``TrainConfig.sibling_order``)."""
    if sibling_order == "robot":
        return data.trees
    return [tree_info(*canonical_sibling_order(t.parents, t.labels)) for t in data.trees]


def split_holdout(n: int, cfg: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """(train indices, held-out indices), drawn from the seed."""
    k = min(cfg.holdout_max, round(cfg.holdout * n))
    if n >= 2:
        k = max(k, 1) if cfg.holdout > 0 else 0
        k = min(k, n - 1)
    else:
        k = 0
    perm = np.random.default_rng([cfg.seed, 0x401D]).permutation(n)
    held = np.sort(perm[:k])
    train = np.sort(perm[k:])
    return train, held


@dataclass
class Meter:
    sums: dict[str, float] = field(default_factory=dict)
    n: int = 0

    def add(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.n += 1

    def mean(self) -> dict[str, float]:
        return {k: v / max(1, self.n) for k, v in self.sums.items()}


def new_checkpoint(data: TrainingData, model: GraphVAE, cfg: TrainConfig, held: np.ndarray) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "vocabulary": data.vocabulary.to_dict(),  # train() refuses data without one
        "grammar": {"name": data.grammar_name, "hash": data.grammar_hash},
        "data": {"path": data.path, "fingerprint": data.fingerprint, "n": len(data), "kind": data.kind},
        "holdout": [int(i) for i in held],
        "train_hashes": _train_hashes(data, held),
        "train": cfg.to_dict(),
        "step": 0,
        "elapsed_s": 0.0,
    }


def _train_hashes(data: TrainingData, held: np.ndarray) -> torch.Tensor | None:
    """Distinct canonical hashes of the training designs (int64 bit patterns), for novelty."""
    if data.hashes is None:
        return None
    keep = np.ones(len(data), dtype=bool)
    keep[held] = False
    values = np.unique(
        np.array([int(h, 16) for h, k in zip(data.hashes, keep, strict=True) if k], dtype=np.uint64)
    )
    return torch.from_numpy(values.view(np.int64))


def _check_train_call(
    data: TrainingData, steps: int | None, minutes: float | None, workers: int, threads: int | None
) -> None:
    """Refuse a bad call before anything is read or written; sets torch's threads (``threads``)."""
    if steps is None and minutes is None:
        raise ModelError("give steps or minutes (or both)", field=("steps", "minutes"))
    if steps is not None and steps < 1:
        raise ModelError(f"steps {steps}: must be at least 1", field="steps")
    if minutes is not None and not (math.isfinite(minutes) and minutes >= 0):
        raise ModelError(f"minutes {minutes}: must be a finite number >= 0", field="minutes")
    if workers < 1:
        raise ModelError(f"workers: expected at least 1, got {workers}", field="workers")
    if threads is not None:
        torch.set_num_threads(check_threads(threads))
    if data.vocabulary is None:
        # the model file must carry the vocabulary: load_model refuses one without it (no decoding)
        raise ModelError(f"{data.path or 'training data'}: no vocabulary (the labels cannot be decoded)")


@dataclass
class _Start:
    """Where a call of ``train`` starts: its settings, model, checkpoint dictionary and the indices
    of the training designs (the others are held out)."""

    cfg: TrainConfig
    model: GraphVAE
    ckpt: dict[str, Any]
    train_idx: np.ndarray


def _resumed(
    data: TrainingData, out: Path, ckpt: dict[str, Any], cfg: TrainConfig, mc: VAEConfig, log_path: Path
) -> _Start:
    """The run of checkpoint ``ckpt`` (trained with ``cfg`` and ``mc``), continued on ``data``: its
    weights, its held-out designs, its log cut back to its step."""
    if ckpt.get("data", {}).get("fingerprint") != data.fingerprint:
        raise ModelError(f"{out}: cannot resume: the checkpoint was trained on other data")
    model = GraphVAE(mc)
    model.load_state_dict(ckpt["model"])
    held = np.asarray(ckpt["holdout"], dtype=np.int64)
    keep = np.ones(len(data), dtype=bool)
    keep[held] = False
    _truncate_log(log_path, int(ckpt["step"]))
    return _Start(cfg, model, ckpt, np.flatnonzero(keep))


def _fresh(data: TrainingData, cfg: TrainConfig, mc: VAEConfig, log_path: Path) -> _Start:
    """A new run: the architecture fitted to ``data`` (its vocabulary and body labels; no property
    predictor without contacts or with ``gamma`` 0), weights drawn from ``cfg.seed``, the held-out
    split, and no log yet."""
    mc = VAEConfig.from_dict({**mc.to_dict(), "vocab_size": data.vocabulary.size})
    if not mc.body_labels:
        mc = VAEConfig.from_dict({**mc.to_dict(), "body_labels": list(data.body_labels)})
    if data.contacts is None or cfg.gamma == 0.0:
        mc = VAEConfig.from_dict({**mc.to_dict(), "ppn": False})
    torch.manual_seed(cfg.seed)
    model = GraphVAE(mc)
    train_idx, held = split_holdout(len(data), cfg)
    ckpt = new_checkpoint(data, model, cfg, held)
    if log_path.exists():
        log_path.unlink()
    return _Start(cfg, model, ckpt, train_idx)


def _update(
    model: GraphVAE,
    optimizer: torch.optim.Optimizer,
    trees: list[TreeInfo],
    contacts: torch.Tensor | None,
    idx: np.ndarray,
    step: int,
    cfg: TrainConfig,
) -> dict[str, float]:
    """One update of the batch ``idx`` in this process (``contacts`` None: no property predictor);
    the batch's losses (``STAT_KEYS``)."""
    for g in optimizer.param_groups:
        g["lr"] = cfg.lr_at(step)
    res = batch_losses(model, trees, contacts, idx, step, cfg, generator=step_generator(cfg.seed, step))
    optimizer.zero_grad(set_to_none=True)
    res["loss"].backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip)
    optimizer.step()
    return {k: float(res[k].detach()) for k in STAT_KEYS}


def train(
    data: TrainingData,
    out: str | os.PathLike[str],
    *,
    model_config: VAEConfig | None = None,
    cfg: TrainConfig | None = None,
    steps: int | None = None,
    minutes: float | None = None,
    resume: bool = False,
    log_path: str | os.PathLike[str] | None = None,
    progress: bool = True,
    on_log: Callable[[dict[str, Any]], None] | None = None,
    workers: int = 1,
    given: Collection[str] = (),
    threads: int | None = None,
) -> dict[str, Any]:
    """Train (or resume) and write the checkpoint ``out``; returns the final checkpoint dictionary
    with ``updates``, the number of updates this call made, added (not stored).

    ``steps`` is the total number of updates (a resumed run continues up to it); ``minutes`` bounds the
    wall time of this call. At least one of them must be given. ``workers`` > 1 shares each batch among
    that many processes (``glso.model.parallel``: the same updates up to rounding); ``threads`` sets
    torch's CPU threads in this process (1..CPUs; None: torch's choice).

    An existing ``out`` is continued only with ``resume``; a resumed run keeps its checkpoint's
    settings, and ``given`` names the settings of ``cfg`` and ``model_config`` (fields, and ``ppn``)
    the caller chose: one that differs from the checkpoint's is refused (``ModelError``). A resumed
    run that is already at ``steps`` is left as it is (``updates`` 0).
    """
    _check_train_call(data, steps, minutes, workers, threads)
    out = Path(out)
    log_path = Path(log_path) if log_path is not None else out.with_name(out.name + ".metrics.jsonl")
    if resume and not out.exists():
        raise ModelError(f"{out}: cannot resume: no checkpoint there (start one without resume)")
    if out.exists() and not resume:
        raise ModelError(f"{out}: exists; continue it with resume, or remove it", field="resume")
    if resume:
        ckpt = read_model_file(out)
        trained_cfg, trained_mc = _checkpoint_configs(out, ckpt)
        _check_resumable(out, trained_cfg, trained_mc, cfg, model_config, given)
        if steps is not None and int(ckpt.get("step", 0)) >= steps:
            return {**ckpt, "updates": 0}
        start = _resumed(data, out, ckpt, trained_cfg, trained_mc, log_path)
    else:
        start = _fresh(data, cfg or TrainConfig(), model_config or VAEConfig(), log_path)
    cfg, model, ckpt, train_idx = start.cfg, start.model, start.ckpt, start.train_idx
    if len(train_idx) == 0:
        raise ModelError("no training designs (the data set is empty)")
    trees = training_trees(data, cfg.sibling_order)
    max_label = max(int(t.labels.max()) for t in data.trees)
    if max_label >= model.config.vocab_size:
        raise ModelError(f"{data.path}: label {max_label} is outside the model's vocabulary")
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr_at(0))
    if resume and "optimizer" in ckpt:
        optimizer.load_state_dict(ckpt["optimizer"])
    step = int(ckpt["step"])
    first_step = step
    elapsed0 = float(ckpt["elapsed_s"])
    contacts = torch.from_numpy(data.contacts) if data.contacts is not None else None
    if model.predictor is None:
        contacts = None  # no property predictor: the contacts are not trained on

    def save() -> None:
        if not all(bool(torch.isfinite(p).all()) for p in model.parameters()):
            raise _diverged(out, step, "non-finite weights")
        ckpt["model"] = model.state_dict()
        ckpt["optimizer"] = optimizer.state_dict()
        ckpt["step"] = step
        ckpt["elapsed_s"] = elapsed0 + (time.monotonic() - t_start)
        save_atomic(ckpt, out)

    t_start = time.monotonic()
    deadline = t_start + 60.0 * minutes if minutes is not None else math.inf
    last_save = t_start
    meter = Meter()
    designs = 0
    t_log = t_start
    bar = _progress(progress, steps, minutes)
    model.train()
    group = None
    finished = False

    def another(done: int) -> bool:
        return (steps is None or done < steps) and time.monotonic() < deadline

    more = another(step)
    try:
        if more and workers > 1:
            group = GradientGroup(workers, model, optimizer, step, trees, contacts, train_idx, cfg)
        with bar as pb:
            task = pb.add_task("training", total=None if steps is None else steps, completed=step)
            while more:
                idx = batch_indices(train_idx, step, cfg)
                beta = cfg.beta_at(step)
                more = another(step + 1)
                if group is not None:
                    stats = group.update(step, idx, more)
                else:
                    stats = _update(model, optimizer, trees, contacts, idx, step, cfg)
                if not math.isfinite(stats["loss"]):
                    # The update is done and the weights may now be NaN: stop without writing them.
                    # The checkpoint at ``out`` (if any) stays the last one written, finite.
                    raise _diverged(out, step + 1, f"the loss is {stats['loss']}")
                step += 1
                designs += len(idx)
                meter.add(stats)
                pb.update(task, completed=step, description=_describe(meter.mean(), beta))
                if step % cfg.log_every == 0 or (steps is not None and step == steps):
                    now = time.monotonic()
                    row = {
                        "step": step,
                        "time_s": round(elapsed0 + now - t_start, 2),
                        **{k: round(v, 5) for k, v in meter.mean().items()},
                        "beta": beta,
                        "lr": cfg.lr_at(step - 1),
                        "designs_per_s": round(designs / max(1e-9, now - t_log), 2),
                    }
                    _write_log_row(log_path, row, on_log)
                    ckpt["last"] = row
                    meter = Meter()
                    designs = 0
                    t_log = now
                if (
                    step % cfg.checkpoint_every == 0
                    or time.monotonic() - last_save > 60 * cfg.checkpoint_minutes
                ):
                    save()
                    last_save = time.monotonic()
        finished = True
    except KeyboardInterrupt:
        save()
        raise
    finally:
        if group is not None:
            group.close(graceful=finished)
    save()
    return {**ckpt, "updates": step - first_step}


def _write_log_row(
    log_path: Path, row: dict[str, Any], on_log: Callable[[dict[str, Any]], None] | None
) -> None:
    """Append a metrics row to the training log (JSON lines) and hand it to ``on_log``."""
    with log_path.open("a") as f:
        f.write(json.dumps(row) + "\n")
    if on_log is not None:
        on_log(row)


#: The settings a resumed run keeps from its checkpoint (TrainConfig fields; VAEConfig's below).
RESUME_FIXED = (
    "batch", "seed", "lr", "lr_every", "beta_warmup", "beta_every", "beta_step", "beta_max", "gamma",
    "holdout", "bf16", "sibling_order",
)  # fmt: skip
RESUME_FIXED_MODEL = ("hidden", "latent", "readout", "ppn")


def _checkpoint_configs(out: Path, ckpt: dict[str, Any]) -> tuple[TrainConfig, VAEConfig]:
    """The training settings and the architecture a checkpoint was made with."""
    try:
        # checkpoints written before sibling_order existed were trained in the robot's order
        cfg = TrainConfig.from_dict({"sibling_order": "robot", **ckpt["train"]})
        return cfg, VAEConfig.from_dict(ckpt["config"])
    except (KeyError, TypeError, ValueError, AttributeError, GlsoError) as exc:
        raise ModelError(f"{out}: malformed model file: {' '.join(str(exc).split())}") from None


def _check_resumable(
    out: Path,
    trained: TrainConfig,
    trained_mc: VAEConfig,
    cfg: TrainConfig | None,
    mc: VAEConfig | None,
    given: Collection[str],
) -> None:
    """Refuse a setting in ``given`` that disagrees with the checkpoint being resumed."""
    cfg, mc = cfg or TrainConfig(), mc or VAEConfig()
    for name in [*RESUME_FIXED_MODEL, *RESUME_FIXED]:
        if name not in given or (name == "gamma" and not mc.ppn):
            continue  # no property predictor trains with gamma 0 whatever gamma says
        model_setting = name in RESUME_FIXED_MODEL
        value = getattr(mc if model_setting else cfg, name)
        then = getattr(trained_mc if model_setting else trained, name)
        if name == "ppn" and not value and then:
            raise ModelError(
                f"ppn: {out} was trained with the property predictor; leave it out to resume", field="ppn"
            )
        if name == "bf16" and value and not then:
            raise ModelError(f"bf16: {out} was trained without bf16; leave it out to resume", field="bf16")
        if value == then or name in ("ppn", "bf16"):
            continue
        shown = f"{value:g}" if isinstance(value, float) else str(value)
        was = f"{then:g}" if isinstance(then, float) else str(then)
        raise ModelError(f"{name} {shown}: {out} was trained with {was}; leave it out to resume", field=name)


def _diverged(out: Path, step: int, what: str) -> ModelError:
    """The error of a run whose numbers stopped being finite; what ``out`` holds is left as it was."""
    kept = f"{out} keeps its last checkpoint" if out.exists() else f"{out} was not written"
    return ModelError(
        f"{out}: training diverged at step {step} ({what}); {kept} "
        "(try a lower learning rate, or check the data)"
    )


def _truncate_log(log_path: Path, step: int) -> None:
    """Drop the metrics lines after ``step`` (those of updates a resumed run makes again), atomically."""
    if not log_path.is_file():
        return
    lines = log_path.read_text().splitlines(keepends=True)
    kept = []
    for line in lines:
        try:
            row_step = int(json.loads(line)["step"])
        except (ValueError, KeyError, TypeError):
            break  # a line cut by a kill, and anything after it
        if row_step > step:
            break
        kept.append(line if line.endswith("\n") else line + "\n")
    if len(kept) == len(lines) and all(a == b for a, b in zip(kept, lines, strict=True)):
        return
    with atomic_write(log_path) as tmp:
        tmp.write_text("".join(kept))


def _describe(m: dict[str, float], beta: float) -> str:
    return (
        f"loss {m.get('loss', 0):.3f} word {m.get('label_acc', 0):.3f} topo {m.get('stop_acc', 0):.3f} "
        f"kl {m.get('kl', 0):.2f} ppn {m.get('ppn', 0):.4f} beta {beta:.3f}"
    )


class _NoBar:
    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, *a: object, **k: object) -> int:
        return 0

    def update(self, *a: object, **k: object) -> None:
        return None


def _progress(enabled: bool, steps: int | None, minutes: float | None) -> Any:
    if not enabled:
        return _NoBar()

    columns = [TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn()]
    if steps is not None:
        columns.insert(2, MofNCompleteColumn())
    return Progress(*columns, transient=False)
