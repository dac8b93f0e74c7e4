"""A training run's settings (``TrainConfig``: optimiser, learning-rate and KL-weight schedules, hold-out,
checkpoints), the batch of each update, and the statistics every update reports.

``glso.model.train`` runs the updates; ``glso.model.parallel`` shares each update's batch between
worker processes, which draw the same batches from these settings.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from glso.limits import check_seed
from glso.model.checkpoint import ModelError

SIBLING_ORDERS = ("canonical", "robot")


@dataclass
class TrainConfig:
    """Optimisation settings; defaults are GLSO's ``vae_train.py`` (docs/model.md)."""

    batch: int = 32
    lr: float = 1e-3
    lr_decay: float = 0.9
    lr_every: int = 40_000
    clip: float = 50.0
    beta0: float = 0.0
    beta_warmup: int = 40_000
    beta_step: float = 0.002
    beta_every: int = 2_000
    beta_max: float = 1.0
    gamma: float = 20.0
    seed: int = 0
    holdout: float = 0.05  # fraction of the data held out (at most holdout_max designs)
    holdout_max: int = 2_000
    bf16: bool = False
    log_every: int = 50
    checkpoint_every: int = 1_000
    checkpoint_minutes: float = 5.0
    #: "canonical": siblings sorted by ``canonical_sibling_order`` before training (glso's default; the
    #: encoder cannot see sibling order, so the decoder should not have to guess it); "robot": the built
    #: robot's breadth-first order, as the original trains.
    sibling_order: str = "canonical"

    def __post_init__(self) -> None:
        check_seed(self.seed)
        if self.sibling_order not in SIBLING_ORDERS:
            raise ModelError(
                f"sibling_order: expected one of {', '.join(SIBLING_ORDERS)}, got {self.sibling_order!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})

    def lr_at(self, step: int) -> float:
        return self.lr * self.lr_decay ** (1 + step // self.lr_every)

    def beta_at(self, step: int) -> float:
        """beta used by update ``step`` (0-based): increments after updates k = beta_every, 2 beta_every, ...
        with k >= beta_warmup and k <= step."""
        if step < 1 or self.beta_every <= 0:
            return min(self.beta_max, self.beta0)
        first = max(self.beta_warmup, self.beta_every)
        first = math.ceil(first / self.beta_every) * self.beta_every
        n = 0 if step < first else (step - first) // self.beta_every + 1
        return min(self.beta_max, self.beta0 + n * self.beta_step)


def batch_indices(train: np.ndarray, step: int, cfg: TrainConfig) -> np.ndarray:
    per_epoch = math.ceil(len(train) / cfg.batch)
    epoch, k = divmod(step, per_epoch)
    perm = np.random.default_rng([cfg.seed, 0xE90C, epoch]).permutation(train)
    return perm[k * cfg.batch : (k + 1) * cfg.batch]


#: The statistics of one update, in the order of the all-reduced vector (``glso.model.parallel``).
STAT_KEYS = ("loss", "label_loss", "stop_loss", "kl", "ppn", "label_acc", "stop_acc")


__all__ = ["SIBLING_ORDERS", "STAT_KEYS", "TrainConfig", "batch_indices"]
