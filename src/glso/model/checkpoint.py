"""Model files: training checkpoints and shipped models, with what they were trained for.

A model file is a ``torch.save`` dictionary (loaded with ``weights_only=True``)::

    {"format": "glso-vae", "version": 1,
     "config": VAEConfig.to_dict(),            # architecture
     "vocabulary": Vocabulary.to_dict(),       # the label table the model reads and writes
     "grammar": {"name": ..., "hash": ...},    # content hash of the grammar the data came from (None: nogram)
     "data": {"path": ..., "fingerprint": ..., "n": ..., "kind": "grammar" | "random"},
     "holdout": [indices into the data file], "train": TrainConfig.to_dict(),
     "step": int, "elapsed_s": float, "model": state_dict,
     "optimizer": Adam state (checkpoints only), "eval": vae-eval metrics (shipped models), ...}

Checkpoints are written atomically (a temporary file in the same folder, then ``os.replace``), so an
interrupted run always leaves the previous checkpoint intact. ``export_model`` strips the optimizer state
and can store the weights as float16 (a shipped model is under 20 MB).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from glso.design.encoding import Vocabulary
from glso.errors import GlsoError
from glso.model.config import ModelError, VAEConfig
from glso.model.vae import GraphVAE
from glso.output import atomic_write

FORMAT = "glso-vae"
VERSION = 1
#: The shipped default model inside the package.
SHIPPED_MODEL = "data/default_vae.pt"


@dataclass
class LoadedModel:
    model: GraphVAE
    vocabulary: Any  # glso.design.encoding.Vocabulary
    grammar_hash: str | None
    path: Path
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def config(self) -> VAEConfig:
        return self.model.config


def save_atomic(obj: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    with atomic_write(path, fsync=False) as tmp:
        torch.save(obj, tmp)
    return path


def read_model_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise ModelError(f"{path}: no such model file")
    if path.is_dir():
        raise ModelError(f"{path}: is a directory, expected a model file")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a foreign file
        raise ModelError(f"{path}: not a glso model file ({type(exc).__name__})") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise ModelError(f"{path}: not a glso model file (format is not {FORMAT!r})")
    if int(obj.get("version", 0)) > VERSION:
        raise ModelError(f"{path}: model file version {obj.get('version')} is newer than this glso reads")
    return obj


def shipped_model_path() -> Path | None:
    p = resources.files("glso.model").joinpath(SHIPPED_MODEL)
    path = Path(str(p))
    return path if path.is_file() else None


def resolve_model_path(path: str | os.PathLike[str] | None) -> Path:
    if path is not None:
        return Path(path)
    shipped = shipped_model_path()
    if shipped is None:
        raise ModelError(
            "no model given and no default model is shipped with this glso; train one (docs/model.md) "
            "and give its file as the model",
            field="model",
        )
    return shipped


def load_model(path: str | os.PathLike[str] | None = None) -> LoadedModel:
    """Load a model file (``None``: the shipped default model) in float32, eval mode.

    A file that cannot give a working model (an entry missing, a config that disagrees with the
    vocabulary or the weights, non-finite weights) is a one-line ``ModelError``.
    """
    p = resolve_model_path(path)
    obj = read_model_file(p)

    def malformed(message: str) -> ModelError:
        return ModelError(f"{p}: malformed model file: {message}")

    for key in ("config", "model", "vocabulary"):
        if not isinstance(obj.get(key), dict):
            raise malformed(f"no {key!r} entry" if obj.get(key) is None else f"{key!r} is not a dictionary")
    try:
        config = VAEConfig.from_dict(obj["config"])
        vocab = Vocabulary.from_dict(obj["vocabulary"])
    except (KeyError, TypeError, ValueError, GlsoError) as exc:
        raise malformed(" ".join(str(exc).split())) from None
    if config.vocab_size != vocab.size:
        raise malformed(f"config.vocab_size is {config.vocab_size}, the vocabulary has {vocab.size} labels")
    bad = [b for b in config.body_labels if not 0 <= b < config.vocab_size]
    if bad:
        raise malformed(f"config.body_labels has {bad[0]}, outside the vocabulary (size {config.vocab_size})")
    try:
        model = GraphVAE(config)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise malformed(" ".join(str(exc).split())) from None
    state = obj["model"]
    _check_state(model, state, malformed)
    state = {k: v.float() if v.is_floating_point() else v for k, v in state.items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:  # not expected after _check_state
        raise malformed(" ".join(str(exc).split())) from None
    model.eval()
    grammar = obj.get("grammar") or {}
    meta = {k: v for k, v in obj.items() if k not in ("model", "optimizer")}
    return LoadedModel(model, vocab, grammar.get("hash"), p, meta)


def _check_state(model: GraphVAE, state: dict[str, Any], malformed: Any) -> None:
    """The weights ``state`` fit ``model`` exactly (names, shapes) and are finite; else ``malformed(...)``."""
    expected = model.state_dict()
    for name in expected:
        if name not in state:
            raise malformed(f"weight {name!r} is missing (the config does not match the weights)")
    for name, value in state.items():
        if name not in expected:
            raise malformed(f"unexpected weight {name!r} (the config does not match the weights)")
        if not isinstance(value, torch.Tensor):
            raise malformed(f"weight {name!r} is not a tensor")
        if value.shape != expected[name].shape:
            raise malformed(
                f"weight {name!r} has shape {tuple(value.shape)}, the config gives "
                f"{tuple(expected[name].shape)}"
            )
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise malformed(f"non-finite weights in {name}")


def export_model(checkpoint: dict[str, Any], path: str | os.PathLike[str], half: bool = True) -> Path:
    """Write a model file without the optimizer state (weights in float16 when ``half``)."""
    out = {k: v for k, v in checkpoint.items() if k not in ("optimizer", "rng")}
    out["model"] = {
        k: (v.half() if half and v.is_floating_point() else v) for k, v in checkpoint["model"].items()
    }
    return save_atomic(out, path)


def vocabulary_key(vocab: Any) -> Any:
    """The physical content of a vocabulary (names and colours left out): what the labels mean."""
    d = vocab.to_dict()
    drop = ("name", "color", "label")
    return (
        d["numbering"],
        tuple(tuple(sorted((k, repr(v)) for k, v in e.items() if k not in drop)) for e in d["links"]),
        tuple(tuple(sorted((k, repr(v)) for k, v in e.items() if k not in drop)) for e in d["joints"]),
    )


def check_vocabulary(loaded: LoadedModel, vocab: Any, grammar_hash: str | None, what: str) -> None:
    """Refuse ``what`` (data, a design) whose vocabulary or grammar the model was not trained for."""
    if (
        loaded.vocabulary is not None
        and vocab is not None
        and vocabulary_key(loaded.vocabulary) != vocabulary_key(vocab)
    ):
        raise ModelError(
            f"{loaded.path}: the model was trained for another vocabulary "
            f"({loaded.vocabulary.size} labels) than {what} ({vocab.size} labels)"
        )
    if loaded.grammar_hash is not None and grammar_hash is not None and loaded.grammar_hash != grammar_hash:
        raise ModelError(
            f"{loaded.path}: the model was trained for grammar {loaded.grammar_hash}, "
            f"not {what}'s grammar {grammar_hash}"
        )
