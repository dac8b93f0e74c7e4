"""The graph VAE's settings: its architecture (``VAEConfig``) and its training (``TrainConfig``).

Defaults are GLSO's; each setting is declared, with its default and its check, once here, and the
command line shows these defaults (``glso model train --help``). This module imports neither torch nor
numpy, so the command line reads it at startup.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from glso.errors import GlsoError
from glso.limits import check_seed

#: Graph readouts of the encoder (``glso.model.encoder``).
READOUTS = ("sum", "average", "root")
#: Most links a decoded tree may have: the original's decode limit is 100 steps, i.e. 50 nodes.
MAX_NODES = 50


class ModelError(GlsoError):
    """A model file is missing, malformed, or does not fit the data or grammar it is used with."""


class ConfigError(ModelError, ValueError):
    """A setting of ``VAEConfig`` or ``TrainConfig`` is out of its range (also a ``ValueError``, as
    the model file readers catch)."""


@dataclass(frozen=True)
class VAEConfig:
    """Architecture. Defaults are GLSO's (hidden 450, latent 28, sum-of-leaves readout, PPN to 16)."""

    vocab_size: int = 42
    hidden: int = 450
    latent: int = 28
    readout: str = "sum"
    body_labels: tuple[int, ...] = field(default_factory=tuple)
    ppn: bool = True
    contact_size: int = 16
    ppn_width: int = 128
    ppn_layers: int = 2
    max_nodes: int = MAX_NODES

    def __post_init__(self) -> None:
        # A config read from a file is checked here once: every size a positive integer (not a bool),
        # readout a string, ppn a bool (a damaged model file fails here, not in the middle of a decode).
        sizes = ("vocab_size", "hidden", "latent", "contact_size", "ppn_width", "ppn_layers", "max_nodes")
        for name in sizes:
            value = getattr(self, name)
            if isinstance(value, bool) or not hasattr(value, "__index__") or value < 1:
                raise ConfigError(
                    f"config.{name}: expected a positive integer, got {value!r}", field=f"config.{name}"
                )
        if not isinstance(self.readout, str) or self.readout not in READOUTS:
            raise ConfigError(
                f"config.readout: expected one of {', '.join(READOUTS)}, got {self.readout!r}",
                field="config.readout",
            )
        if not isinstance(self.ppn, bool):
            raise ConfigError(f"config.ppn: expected true or false, got {self.ppn!r}", field="config.ppn")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["body_labels"] = list(self.body_labels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> VAEConfig:
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if "body_labels" in known:
            known["body_labels"] = tuple(int(v) for v in known["body_labels"])
        return cls(**known)


SIBLING_ORDERS = ("canonical", "robot")
#: Largest held-out fraction (``TrainConfig.holdout``; at most ``holdout_max`` designs in any case).
HOLDOUT_MAX_FRACTION = 0.5


def _check_number(cfg: Any, name: str, low: float, high: float | None = None, integer: bool = False) -> None:
    """``cfg.name`` a finite number (an integer if ``integer``) in [low, high], else ``ConfigError``."""
    value = getattr(cfg, name)
    kind = "an integer" if integer else "a finite number"
    ok = not isinstance(value, bool) and (
        hasattr(value, "__index__") if integer else isinstance(value, int | float) and math.isfinite(value)
    )
    if not ok or value < low or (high is not None and value > high):
        bound = f">= {low:g}" if high is None else f"from {low:g} to {high:g}"
        raise ConfigError(f"{name} {value!r}: must be {kind} {bound}", field=name)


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
            raise ConfigError(
                f"sibling_order: expected one of {', '.join(SIBLING_ORDERS)}, got {self.sibling_order!r}",
                field="sibling_order",
            )
        for name in ("batch", "lr_every", "beta_every", "log_every", "checkpoint_every"):
            _check_number(self, name, low=1, integer=True)
        _check_number(self, "beta_warmup", low=0, integer=True)
        for name in ("lr", "beta_step", "beta_max", "gamma", "beta0", "clip", "checkpoint_minutes"):
            _check_number(self, name, low=0.0)
        _check_number(self, "holdout", low=0.0, high=HOLDOUT_MAX_FRACTION)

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
