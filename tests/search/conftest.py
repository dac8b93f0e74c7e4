"""Shared helpers of the search tests: a projection decoder, cheap evaluators, and fast GP settings."""

from __future__ import annotations

import random
from types import SimpleNamespace

import numpy as np

from glso.design.canonical import design_hash
from glso.design.robot import build_robot
from glso.grammar.derive import random_derivation

FAST = {"n_warmup": 300, "n_starts": 2, "gp_restarts": 1}


class ProjectionDecoder:
    """A fake VAE decoder: a fixed random projection of z (``rows`` rows, seed 7) picks one of
    ``levels ** rows`` rule-choice streams."""

    def __init__(self, grammar, dim: int = 3, levels: int = 24, rows: int = 4) -> None:
        self.grammar = grammar
        self.levels = levels
        self.w = np.random.default_rng(7).standard_normal((rows, dim))
        self._dim = dim
        self.cache: dict = {}

    @property
    def latent_dim(self) -> int:
        return self._dim

    def decode(self, z):
        u = (np.tanh(self.w @ np.asarray(z) / 2) + 1) / 2
        choice = tuple(int(c) for c in np.clip(np.floor(u * self.levels), 0, self.levels - 1))
        if choice not in self.cache:
            self.cache[choice] = random_derivation(self.grammar, random.Random(str(choice))).graph
        return self.cache[choice]


class FakeEvaluator:
    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, graph, task, fidelity, seed, threads, policy):
        self.calls += 1
        v = int(design_hash(graph)[:6], 16)
        if v % 3 == 0:
            return SimpleNamespace(
                reward=3.8, valid=False, reason="self_collision", physics_steps=1, inputs=None
            )
        return SimpleNamespace(
            reward=4.0 + (v % 101) / 101, valid=True, reason=None, physics_steps=5, inputs=None
        )


def size_evaluator(graph, task, fidelity, seed, threads, policy):
    """A cheap deterministic stand-in for MPPI: bigger designs score more; every 7th size blows up."""
    robot = build_robot(graph)
    valid = len(robot.links) % 7 != 0
    reward = robot.n_dofs * 0.1 + len(robot.links) * 0.01 if valid else None
    return SimpleNamespace(
        reward=reward, valid=valid, reason=None if valid else "unstable", physics_steps=1, inputs=None
    )
