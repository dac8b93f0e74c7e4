"""VAE evaluation: reconstruction, prior validity, uniqueness and novelty, PPN error; encode/decode helpers.

* ``reconstruction``: the fraction of designs whose greedy decode of the posterior mean builds the same
  robot, i.e. has the same canonical hash (``glso.design.canonical``: sibling order does not matter);
* ``prior_valid``: the fraction of greedy decodes of z ~ N(0, I) that build into a robot and pass
  presimulation (no self-collision at rest, ``glso.sim.model``);
* ``prior_unique``: distinct canonical hashes among the valid prior decodes / valid prior decodes;
* ``prior_novel``: the fraction of those distinct valid designs that are not in the training data;
* ``ppn_mse``: mean squared error of the property predictor on the measured designs' contact vectors;
* ``reconstruction_by_links``: (hits, designs) per size bucket of the measured designs (``LINK_BUCKETS``);
* ``showcase``: for a model of the default grammar, whether each of RoboGrammar's four showcase designs
  (``glso.grammar.showcase``) is reconstructed exactly, by name (None for a model of another grammar).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from glso.design.canonical import robot_hash
from glso.design.encoding import decode_tree, encode_robot
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.grammar.loader import default_grammar
from glso.grammar.showcase import SHOWCASE, showcase_graph
from glso.limits import check_seed
from glso.model.batching import TreeInfo, make_batch, tree_info
from glso.model.checkpoint import LoadedModel
from glso.sim.model import presimulate


def encode_means(loaded: LoadedModel, trees: Sequence[TreeInfo], batch: int = 256) -> np.ndarray:
    """Posterior means (n, latent)."""
    out = []
    with torch.no_grad():
        for a in range(0, len(trees), batch):
            out.append(loaded.model.encode_mean(make_batch(list(trees[a : a + batch]))))
    if not out:
        return np.zeros((0, loaded.config.latent), dtype=np.float32)
    return np.concatenate(out).astype(np.float32)


def decode_latents(
    loaded: LoadedModel,
    z: np.ndarray,
    batch: int = 256,
    greedy: bool = True,
    generator: torch.Generator | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    out: list[tuple[np.ndarray, np.ndarray]] = []
    z = np.asarray(z, dtype=np.float32).reshape(-1, loaded.config.latent)
    for a in range(0, len(z), batch):
        out.extend(loaded.model.decode(z[a : a + batch], greedy=greedy, generator=generator))
    return out


def tree_graph(loaded: LoadedModel, parents: np.ndarray, labels: np.ndarray):
    if loaded.vocabulary is None:
        raise ValueError("the model has no vocabulary")
    return decode_tree(parents, labels, loaded.vocabulary)


def tree_hash(loaded: LoadedModel, parents: np.ndarray, labels: np.ndarray) -> str:
    return robot_hash(build_robot(tree_graph(loaded, parents, labels)))


def is_valid(loaded: LoadedModel, parents: np.ndarray, labels: np.ndarray) -> tuple[bool, str | None]:
    """(builds and passes presimulation, canonical hash or None)."""
    try:
        robot = build_robot(tree_graph(loaded, parents, labels))
        h = robot_hash(robot)
        ok = not presimulate(robot).self_collision
    except (GlsoError, ValueError):
        return False, None
    return ok, h


LINK_BUCKETS = ((0, 10), (11, 12), (13, 15), (16, 19), (20, 10**9))
"""Size buckets (inclusive link counts) of ``reconstruction_by_links``; empty buckets are left out."""


def miss_kind(target: TreeInfo, parents: np.ndarray, labels: np.ndarray) -> str:
    """How a decoded tree that is not its target differs from it: ``size`` (another number of links),
    ``labels`` (the same number, another multiset of link labels) or ``structure`` (the same labels,
    arranged in another tree)."""
    if len(parents) != target.size:
        return "size"
    if sorted(np.asarray(labels).tolist()) != sorted(np.asarray(target.labels).tolist()):
        return "labels"
    return "structure"


def link_bucket(n_links: int) -> str:
    for lo, hi in LINK_BUCKETS:
        if lo <= n_links <= hi:
            if lo == 0:
                return f"<={hi}"
            return f">={lo}" if hi >= 10**9 else f"{lo}-{hi}"
    raise ValueError(f"negative link count {n_links}")


_BUCKET_NAMES = tuple(link_bucket(lo) for lo, _ in LINK_BUCKETS)


@dataclass
class EvalResult:
    reconstruction: float
    prior_valid: float
    prior_unique: float
    prior_novel: float
    ppn_mse: float | None
    n_designs: int
    n_prior: int
    split: str
    mean_nodes_prior: float
    reconstruction_by_links: dict[str, tuple[int, int]]
    showcase: dict[str, bool] | None = None
    #: How the designs that do not come back differ from their decode (``miss_kind``): ``size``,
    #: ``labels``, ``structure``, each a count; ``invalid``: how many of the decodes do not build or
    #: collide with themselves at rest (``is_valid``), whatever their kind.
    misses: dict[str, int] | None = None

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def evaluate(
    loaded: LoadedModel,
    trees: Sequence[TreeInfo],
    *,
    hashes: Sequence[str] | None = None,
    contacts: np.ndarray | None = None,
    train_hashes: set[str] | None = None,
    n_prior: int = 1000,
    seed: int = 0,
    split: str = "all",
) -> EvalResult:
    """All metrics; ``trees`` (with their ``hashes`` / ``contacts`` if known) are the designs measured."""
    mu = encode_means(loaded, trees)
    decoded = decode_latents(loaded, mu)
    hits = 0
    buckets: dict[str, list[int]] = {}
    misses = {"size": 0, "labels": 0, "structure": 0, "invalid": 0}
    for i, ((p, lab), t) in enumerate(zip(decoded, trees, strict=True)):
        target = hashes[i] if hashes is not None else tree_hash(loaded, t.parents, t.labels)
        hit = tree_hash(loaded, p, lab) == target
        hits += hit
        if not hit:
            misses[miss_kind(t, p, lab)] += 1
            misses["invalid"] += not is_valid(loaded, p, lab)[0]
        b = buckets.setdefault(link_bucket(t.size), [0, 0])
        b[0] += hit
        b[1] += 1
    recon = hits / max(1, len(trees))
    ppn = None
    if contacts is not None and loaded.model.predictor is not None and len(trees):
        pred = loaded.model.predict_contacts(mu)
        ppn = float(np.mean((pred - np.asarray(contacts, dtype=np.float32)) ** 2))
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n_prior, loaded.config.latent)).astype(np.float32)
    prior = decode_latents(loaded, z)
    valid_hashes = []
    for p, lab in prior:
        ok, h = is_valid(loaded, p, lab)
        if ok and h is not None:
            valid_hashes.append(h)
    distinct = set(valid_hashes)
    novel = len(distinct - (train_hashes or set())) / max(1, len(distinct))
    return EvalResult(
        reconstruction=recon,
        prior_valid=len(valid_hashes) / max(1, n_prior),
        prior_unique=len(distinct) / max(1, len(valid_hashes)),
        prior_novel=novel,
        ppn_mse=ppn,
        n_designs=len(trees),
        n_prior=n_prior,
        split=split,
        mean_nodes_prior=float(np.mean([len(p) for p, _ in prior])) if prior else 0.0,
        reconstruction_by_links={k: (buckets[k][0], buckets[k][1]) for k in _BUCKET_NAMES if k in buckets},
        misses=misses,
    )


def showcase_reconstruction(loaded: LoadedModel) -> dict[str, bool] | None:
    """Whether the greedy decode of each showcase design's posterior mean builds the same robot (by
    name, ``glso.grammar.showcase.SHOWCASE``'s order); None when the model was not trained for the
    default grammar (another grammar, or a vocabulary that cannot encode them)."""
    grammar = default_grammar()
    if loaded.vocabulary is None or loaded.grammar_hash not in (None, grammar.content_hash):
        return None
    robots = [build_robot(showcase_graph(name, grammar)) for name in SHOWCASE]
    try:
        trees = [tree_info(*encode_robot(robot, loaded.vocabulary)) for robot in robots]
    except GlsoError:
        return None
    decoded = decode_latents(loaded, encode_means(loaded, trees))
    return {
        name: tree_hash(loaded, p, lab) == robot_hash(robot)
        for name, robot, (p, lab) in zip(SHOWCASE, robots, decoded, strict=True)
    }


SPLITS = ("held-out", "train", "all")


def evaluate_on_data(
    loaded: LoadedModel, data: Any, *, n: int = 1000, seed: int = 0, split: str | None = None
) -> EvalResult:
    """``evaluate`` on the designs of ``data`` (``glso.model.train.TrainingData``): for the model's
    own training file (same fingerprint) its recorded held-out split by default, or ``split``
    ``train`` or ``all``; another file whole. At most ``n`` designs (a subset drawn with ``seed``)
    and ``n`` prior samples."""
    from glso.model.checkpoint import check_vocabulary  # loads torch (seconds); only this path needs it

    check_seed(seed)
    if n < 1:
        raise GlsoError(f"n {n}: must be at least 1", field="n")
    if split not in (None, *SPLITS):
        raise GlsoError(f"split: expected held-out, train or all, got {split!r}", field="split")
    check_vocabulary(loaded, data.vocabulary, data.grammar_hash, f"the data {data.path}")
    own = loaded.meta.get("data", {}).get("fingerprint") == data.fingerprint
    if not own and split in ("held-out", "train"):
        raise GlsoError(f"split {split}: {data.path} is not the file the model was trained on", field="split")
    held = np.asarray(loaded.meta.get("holdout", []), dtype=np.int64) if own else np.zeros(0, np.int64)
    split = split or ("held-out" if own else "all")
    if split == "held-out":
        idx = held
        if len(idx) == 0:
            raise GlsoError(
                f"{data.path}: the model was trained on every design of this file (no held-out split)"
            )
    elif split == "train":
        keep = np.ones(len(data), dtype=bool)
        keep[held] = False
        idx = np.flatnonzero(keep)
    else:
        idx = np.arange(len(data))
    if len(idx) > n:
        idx = np.sort(np.random.default_rng(seed).choice(idx, n, replace=False))
    result = evaluate(
        loaded,
        [data.trees[i] for i in idx],
        hashes=[data.hashes[i] for i in idx] if data.hashes is not None else None,
        contacts=data.contacts[idx] if data.contacts is not None else None,
        train_hashes=_train_hashes(loaded, data, own),
        n_prior=n,
        seed=seed,
        split=split,
    )
    result.showcase = showcase_reconstruction(loaded)
    return result


def _train_hashes(loaded: LoadedModel, data: Any, own: bool) -> set[str]:
    """The canonical hashes of the model's training designs (for novelty): stored in the model
    file, else those of its own training file."""
    stored = loaded.meta.get("train_hashes")
    if stored is not None:
        return {f"{int(h) & 0xFFFFFFFFFFFFFFFF:016x}" for h in stored.tolist()}
    if own and data.hashes is not None:
        held = set(int(i) for i in loaded.meta.get("holdout", []))
        return {h for i, h in enumerate(data.hashes) if i not in held}
    return set()
