"""A genetic algorithm on labelled link trees: Neural Graph Evolution's graph mutation "with
uncertainty", as GLSO's paper describes its GA baseline (population 50, not grammar-constrained).

No code exists for this baseline (GLSO's paper describes it in words only); every choice below that
the sources do not fix is marked *(choice)* and listed in docs/baselines.md.

Genome
------
A design is its link tree in the VAE encoding (``glso.design.encoding``): ``parents`` (breadth-first,
``parents[i] < i``) and one label per link = link component x joint component of the grammar's
vocabulary (3 x 14 = 42 for the default grammar). The GA never consults the grammar's rules: any tree
over the vocabulary is a design (a mirrored joint is just one of the joint components). Trees are kept
canonical: decoded to a graph, built and re-encoded, so equal designs have equal genomes.

Mutations (one per child, uniformly among those that apply)
-----------------------------------------------------------
* ``add_leaf`` -- a new link with a uniformly random label hangs from a uniformly random link;
* ``remove_leaf`` -- a uniformly random non-root leaf is removed;
* ``change_link`` -- a random link gets another link component;
* ``change_joint`` -- a random non-root link gets another joint component;
* ``duplicate_limb`` -- the subtree under a random non-root link is copied and attached, with its own
  joint, to a random link outside it *(choice: NGE/GLSO do not say where the copy goes)*.
Children larger than ``max_links`` (40) are not produced *(choice)*.

Validity
--------
Children (and the random initial designs) that self-collide at rest are discarded by the searcher
without an evaluation *(choice: discard, not repair)*; so are children already evaluated or proposed.
A proposed design that blows up in simulation is resampled without using budget, as RoboGrammar's
searches do; the counts are in each candidate's ``info``.

Loop
----
1. Initial population *(choice)*: ``pop_size`` (50) random grammar derivations, as random search draws
   them, so the GA starts from the same distribution as the other baselines.
2. Each generation: the population is the best ``pop_size`` valid designs evaluated so far (elitist
   (mu + lambda) truncation). ``n_candidates`` (200) children are mutated from parents picked by
   tournaments of ``tournament`` (3) *(choice)*; a surrogate ranks them by an upper confidence bound
   and the best ``n_children`` (10) that pass the validity check are evaluated, one per ``ask``.
3. "Uncertainty" *(choice)*: an ensemble of ``ensemble`` (8) bootstrap ridge regressions on design
   features (label histogram, root link component, size, DOFs, leaves, depth, branching), fitted on all
   valid evaluations; UCB = mean + ``ucb_beta`` (1.0) x ensemble standard deviation. With fewer than 5
   evaluations the ranking is random.

Resuming replays the run (``ReplaySearcher``): a generation's children are drawn with the generator of
the step at which the generation started.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from glso.design.canonical import robot_hash
from glso.design.encoding import (
    ROOT_JOINT_TYPE,
    Vocabulary,
    check_tree,
    decode_tree,
    encode_robot,
    vocabulary_for_grammar,
)
from glso.design.robot import Robot, build_robot
from glso.grammar.derive import random_derivation
from glso.grammar.graph import Graph, JointType
from glso.records.record import Record
from glso.sim.model import presimulate

from .base import Candidate, SearchContext, SearchError
from .mcts import ReplaySearcher, record_result
from .methods import GAOptions

MUTATIONS = ("add_leaf", "remove_leaf", "change_link", "change_joint", "duplicate_limb")


# ----------------------------------------------------------------------------------------------
# Genomes


@dataclass(frozen=True)
class Tree:
    """A labelled link tree (``parents[0] == -1``, ``parents[i] < i``)."""

    parents: tuple[int, ...]
    labels: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.parents)

    def children(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in self.parents]
        for i, p in enumerate(self.parents[1:], start=1):
            out[p].append(i)
        return out

    def subtree(self, root: int) -> list[int]:
        """Links of the subtree under ``root`` (``root`` first, in index order)."""
        inside = {root}
        for i in range(root + 1, len(self.parents)):
            if self.parents[i] in inside:
                inside.add(i)
        return sorted(inside)


def tree_of_robot(robot: Robot, vocab: Vocabulary) -> Tree:
    parents, labels = encode_robot(robot, vocab)
    return Tree(tuple(int(p) for p in parents), tuple(int(x) for x in labels))


def tree_graph(tree: Tree, vocab: Vocabulary) -> Graph:
    return decode_tree(tree.parents, tree.labels, vocab)


def canonical_tree(parents: Sequence[int], labels: Sequence[int], vocab: Vocabulary) -> tuple[Tree, Robot]:
    """The canonical genome of a (well-formed) tree: decode, build, re-encode (breadth-first order)."""
    robot = build_robot(decode_tree(parents, labels, vocab))
    return tree_of_robot(robot, vocab), robot


def is_well_formed(tree: Tree, vocab: Vocabulary, max_links: int | None = None) -> bool:
    """A rooted tree with in-range labels, the root joint written as ``ROOT_JOINT_TYPE``."""
    try:
        check_tree(tree.parents, tree.labels, vocab.size)
    except Exception:
        return False
    if vocab.split(tree.labels[0])[1] != ROOT_JOINT_TYPE:
        return False
    return max_links is None or len(tree) <= max_links


def mutate(
    tree: Tree, vocab: Vocabulary, rng: np.random.Generator, max_links: int = 40, op: str | None = None
) -> tuple[Tree, str] | None:
    """One random mutation of ``tree`` (``op`` forces one); None when the chosen one does not apply.

    The result is canonical (breadth-first re-encoding) and well formed.
    """
    op = MUTATIONS[int(rng.integers(len(MUTATIONS)))] if op is None else op
    parents, labels = list(tree.parents), list(tree.labels)
    n = len(parents)
    nl, nj = vocab.n_links, vocab.n_joints
    if op == "add_leaf":
        if n + 1 > max_links:
            return None
        parents.append(int(rng.integers(n)))
        labels.append(vocab.label(int(rng.integers(nl)), int(rng.integers(nj))))
    elif op == "remove_leaf":
        kids = tree.children()
        leaves = [i for i in range(1, n) if not kids[i]]
        if not leaves:
            return None
        drop = leaves[int(rng.integers(len(leaves)))]
        parents = [p if p < drop else p - 1 for k, p in enumerate(parents) if k != drop]
        labels = [x for k, x in enumerate(labels) if k != drop]
    elif op == "change_link":
        if nl < 2:
            return None
        i = int(rng.integers(n))
        link, joint = vocab.split(labels[i])
        new = (link + 1 + int(rng.integers(nl - 1))) % nl
        labels[i] = vocab.label(new, joint)
    elif op == "change_joint":
        if n < 2 or nj < 2:
            return None
        i = 1 + int(rng.integers(n - 1))
        link, joint = vocab.split(labels[i])
        labels[i] = vocab.label(link, (joint + 1 + int(rng.integers(nj - 1))) % nj)
    elif op == "duplicate_limb":
        if n < 2:
            return None
        root = 1 + int(rng.integers(n - 1))
        sub = tree.subtree(root)
        if n + len(sub) > max_links:
            return None
        outside = [i for i in range(n) if i not in set(sub)]
        anchor = outside[int(rng.integers(len(outside)))]
        new_index = {}
        for k in sub:
            new_index[k] = len(parents)
            parents.append(anchor if k == root else new_index[tree.parents[k]])
            labels.append(labels[k])
    else:
        raise SearchError(f"unknown mutation {op!r}; valid: {', '.join(MUTATIONS)}")
    child, _ = canonical_tree(parents, labels, vocab)
    return child, op


# ----------------------------------------------------------------------------------------------
# The surrogate


def tree_features(tree: Tree, vocab: Vocabulary) -> np.ndarray:
    """Design features of the surrogate: histogram of non-root labels, root link component, links,
    hinges, leaves, maximum and mean depth, maximum number of children."""
    hist = np.zeros(vocab.size)
    for x in tree.labels[1:]:
        hist[x] += 1.0
    root = np.zeros(vocab.n_links)
    root[vocab.split(tree.labels[0])[0]] = 1.0
    depth = [0] * len(tree)
    for i in range(1, len(tree)):
        depth[i] = depth[tree.parents[i]] + 1
    kids = [len(c) for c in tree.children()]
    hinges = sum(1 for x in tree.labels[1:] if vocab.joints[vocab.split(x)[1]].type is JointType.HINGE)
    extra = [
        len(tree),
        hinges,
        sum(1 for k in kids if k == 0),
        max(depth),
        float(np.mean(depth)),
        max(kids),
    ]
    return np.concatenate([hist, root, np.asarray(extra, dtype=float)])


class RidgeEnsemble:
    """Bootstrap ridge regressions on standardised features: a cheap mean and uncertainty."""

    def __init__(self, n_models: int = 8, alpha: float = 1.0) -> None:
        self.n_models = int(n_models)
        self.alpha = float(alpha)
        self.weights: np.ndarray | None = None

    def fit(self, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> RidgeEnsemble:
        self.mean = x.mean(axis=0)
        self.scale = x.std(axis=0)
        self.scale[self.scale < 1e-9] = 1.0
        z = np.hstack([(x - self.mean) / self.scale, np.ones((len(x), 1))])
        eye = np.eye(z.shape[1]) * self.alpha
        eye[-1, -1] = 0.0  # the intercept is not penalised
        weights = []
        for _ in range(self.n_models):
            idx = rng.integers(len(x), size=len(x))
            zb, yb = z[idx], y[idx]
            weights.append(np.linalg.solve(zb.T @ zb + eye + 1e-9 * np.eye(z.shape[1]), zb.T @ yb))
        self.weights = np.stack(weights, axis=1)
        return self

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean, standard deviation) over the ensemble."""
        assert self.weights is not None
        z = np.hstack([(x - self.mean) / self.scale, np.ones((len(x), 1))])
        preds = z @ self.weights
        return preds.mean(axis=1), preds.std(axis=1)


# ----------------------------------------------------------------------------------------------
# The searcher


@dataclass
class _Pending:
    tree: Tree
    graph: Graph
    rules: tuple[int, ...] | None
    info: dict[str, Any]


class GASearcher(ReplaySearcher):
    """The genetic algorithm behind the ask/tell interface (options: ``GAOptions``)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        opts = GAOptions.from_dict(context.options)
        self.pop_size = opts.pop_size
        self.n_children = opts.n_children
        self.n_candidates = opts.n_candidates
        self.tournament = opts.tournament
        self.max_links = opts.max_links
        self.ensemble = opts.ensemble
        self.ridge = opts.ridge
        self.ucb_beta = opts.ucb_beta
        self.max_depth = opts.max_depth
        self.vocab = vocabulary_for_grammar(context.grammar)
        self.archive: dict[str, tuple[Tree, float]] = {}  # design hash -> (tree, reward), valid only
        self.seen: set[str] = set()  # design hashes proposed so far
        self.queue: list[_Pending] = []
        self.generation = 0
        self.discarded_self_collision = 0
        self.failed_evaluated = 0
        self._presim_cache: dict[str, bool] = {}

    # -- helpers ----------------------------------------------------------------------------------
    def _self_collides(self, robot: Robot, digest: str) -> bool:
        hit = self._presim_cache.get(digest)
        if hit is None:
            hit = presimulate(robot).self_collision
            self._presim_cache[digest] = hit
        if hit:
            self.discarded_self_collision += 1
        return hit

    def population(self) -> list[tuple[Tree, float]]:
        """The best ``pop_size`` valid designs evaluated so far (best first, earliest on ties)."""
        ranked = sorted(self.archive.values(), key=lambda e: -e[1])
        return ranked[: self.pop_size]

    def _info(self, op: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        info = {
            "generation": self.generation,
            "origin": op,
            "discarded_self_collision": self.discarded_self_collision,
            "failed_evaluated": self.failed_evaluated,
        }
        info.update(extra or {})
        return info

    # -- phases -----------------------------------------------------------------------------------
    def _initial(self) -> _Pending:
        """A fresh random grammar design that does not self-collide (initial population)."""
        rng = self.context.pyrandom(self.n_asked)
        for _ in range(100_000):
            derivation = random_derivation(self.context.grammar, rng, self.max_depth)
            robot = build_robot(derivation.graph)
            digest = robot_hash(robot)
            if self._self_collides(robot, digest):
                continue
            tree = tree_of_robot(robot, self.vocab)
            return _Pending(tree, derivation.graph, derivation.rules, self._info("random"))
        raise SearchError("ga: no valid random design found")

    def _generation(self) -> list[_Pending]:
        """The children of one generation, best upper confidence bound first."""
        rng = self.context.rng(self.n_asked, stream=1)
        pop = self.population()
        rewards = np.asarray([r for _, r in pop])
        children: dict[str, tuple[Tree, str]] = {}
        attempts = 0
        while len(children) < self.n_candidates and attempts < 50 * self.n_candidates:
            attempts += 1
            picks = rng.integers(len(pop), size=min(self.tournament, len(pop)))
            parent = pop[int(picks[np.argmax(rewards[picks])])][0]
            out = mutate(parent, self.vocab, rng, self.max_links)
            if out is None:
                continue
            child, op = out
            digest = robot_hash(build_robot(tree_graph(child, self.vocab)))
            if digest in self.seen or digest in children:
                continue
            children[digest] = (child, op)
        if not children:
            raise SearchError("ga: mutation produced no new design (population too uniform?)")
        digests = list(children)
        feats = np.stack([tree_features(children[d][0], self.vocab) for d in digests])
        if len(self.archive) >= 5:
            train = list(self.archive.values())
            x = np.stack([tree_features(t, self.vocab) for t, _ in train])
            y = np.asarray([r for _, r in train])
            model = RidgeEnsemble(self.ensemble, self.ridge).fit(x, y, rng)
            mean, std = model.predict(feats)
            ucb = mean + self.ucb_beta * std
        else:
            mean = std = np.full(len(digests), np.nan)
            ucb = rng.random(len(digests))
        order = np.argsort(-ucb, kind="stable")
        out_list: list[_Pending] = []
        for rank, k in enumerate(order):
            digest = digests[int(k)]
            child, op = children[digest]
            graph = tree_graph(child, self.vocab)
            robot = build_robot(graph)
            if self._self_collides(robot, digest):
                continue
            extra = {
                "rank": rank,
                "ucb": float(ucb[k]),
                "pred_mean": None if np.isnan(mean[k]) else float(mean[k]),
                "pred_std": None if np.isnan(std[k]) else float(std[k]),
            }
            out_list.append(_Pending(child, graph, None, self._info(op, extra)))
            self.seen.add(digest)
            if len(out_list) >= self.n_children:
                break
        if not out_list:
            raise SearchError("ga: every child of the generation self-collides")
        return out_list

    # -- ask / tell -------------------------------------------------------------------------------
    def ask(self) -> Candidate:
        if len(self.archive) < self.pop_size and self.generation == 0:
            pending = self._initial()
        else:
            if not self.queue:
                self.generation += 1
                self.queue = self._generation()
            pending = self.queue.pop(0)
            pending.info.update(self._info(pending.info["origin"]))
        self._remember(pending)
        return Candidate(pending.graph, rules=pending.rules, info=dict(pending.info))

    def tell(self, record: Record) -> None:
        pending = self._recall(record)
        self.seen.add(record.design_hash)
        result = record_result(record)
        if result is None:
            self.failed_evaluated += 1
            return
        if record.design_hash not in self.archive:
            self.archive[record.design_hash] = (pending.tree, result)


def make_searcher(context: SearchContext) -> GASearcher:
    return GASearcher(context)


__all__ = [
    "MUTATIONS",
    "GASearcher",
    "RidgeEnsemble",
    "Tree",
    "canonical_tree",
    "is_well_formed",
    "make_searcher",
    "mutate",
    "tree_features",
    "tree_graph",
    "tree_of_robot",
]
