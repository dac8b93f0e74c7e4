"""The batch of each update and the statistics every update reports, shared by
``glso.model.train`` (the updates) and ``glso.model.parallel`` (worker processes that draw the same
batches from the same settings, ``glso.model.config.TrainConfig``).
"""

from __future__ import annotations

import math

import numpy as np

from glso.model.config import TrainConfig


def batch_indices(train: np.ndarray, step: int, cfg: TrainConfig) -> np.ndarray:
    per_epoch = math.ceil(len(train) / cfg.batch)
    epoch, k = divmod(step, per_epoch)
    perm = np.random.default_rng([cfg.seed, 0xE90C, epoch]).permutation(train)
    return perm[k * cfg.batch : (k + 1) * cfg.batch]


#: The statistics of one update, in the order of the all-reduced vector (``glso.model.parallel``).
STAT_KEYS = ("loss", "label_loss", "stop_loss", "kl", "ppn", "label_acc", "stop_acc")


__all__ = ["STAT_KEYS", "batch_indices"]
