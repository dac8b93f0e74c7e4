"""RoboGrammar's ``DefaultInputSampler`` (``optim.h``), vectorised over samples.

A sample is a ``dof x H`` input sequence (H = planning horizon in control steps):

* even ``k``: the periodic continuation of the last ``P`` columns of the input *history*, with
  ``P = ((k // 2) mod (H // 2)) + H // 2 + 1``, blended with the current plan as
  ``t * periodic + (1 - t) * plan`` where ``t = (j + 1) / H`` for column ``j``; noise sigma 0.05;
* odd ``k``: the current plan (warm start); noise sigma 0.25.

The noise is i.i.d. N(0, sigma^2) of shape ``dof x (H + 4)``, filled column by column (the element
order of an Eigen column-major matrix, as in the original), then smoothed by a 5-tap FIR low-pass
filter: column ``j`` of the result is ``sum_m FIR[m] * noise[:, j + m]``.

Random numbers. Sample ``k`` of an update with seed ``s`` draws from its own stream keyed by
``s + k``, exactly as the original seeds one ``mt19937`` per sample; the values differ from the
original's (a different generator), the structure does not. The stream is a counter-based
generator, so a whole batch of samples is produced by a few vectorised numpy operations:
element ``i`` of stream ``key`` is built from ``splitmix64`` outputs of the counters ``2p`` and
``2p + 1`` (``p = i // 2``) after the key itself is mixed by ``splitmix64``, turned into two
uniforms in (0, 1) and then into a standard normal pair by the Box-Muller transform (cosine branch
for even ``i``, sine branch for odd ``i``). A sample's noise therefore depends only on its key,
the DOF count and the horizon, never on the batch it is drawn in or on the thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The 5-tap low-pass FIR filter applied to the sampling noise (passband < 2 Hz, stopband > 4 Hz
#: at the 15 Hz control rate).
FIR = np.array(
    [
        0.10422766377112629,
        0.3239870556899027,
        0.3658903830367387,
        0.3239870556899027,
        0.10422766377112629,
    ]
)
FIR_TAPS = len(FIR)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TWO_PI = 2.0 * np.pi
_INV_2_53 = 1.0 / float(1 << 53)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser applied elementwise to a uint64 array (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def standard_normal(keys: np.ndarray | list[int], count: int) -> np.ndarray:
    """``count`` standard normal values from each stream in ``keys``: an array ``(len(keys), count)``.

    Deterministic: row ``r`` depends only on ``keys[r]`` and ``count`` (and a prefix of a longer
    row equals the shorter row).
    """
    keys = np.asarray(keys, dtype=np.int64).astype(np.uint64).reshape(-1)
    npairs = (count + 1) // 2
    mixed = _splitmix64(keys)[:, None]
    counters = np.arange(2 * npairs, dtype=np.uint64)[None, :]
    with np.errstate(over="ignore"):
        bits = _splitmix64(mixed + counters * _GOLDEN)
    uniform = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * _INV_2_53
    radius = np.sqrt(-2.0 * np.log(uniform[:, 0::2]))
    angle = _TWO_PI * uniform[:, 1::2]
    out = np.empty((keys.size, 2 * npairs))
    np.multiply(radius, np.cos(angle), out=out[:, 0::2])
    np.multiply(radius, np.sin(angle), out=out[:, 1::2])
    return out[:, :count]


def period(k: int | np.ndarray, horizon: int) -> int | np.ndarray:
    """Period of the history continuation used by (even) sample ``k``: 9..16 for H = 16."""
    half = horizon // 2
    if np.ndim(k):
        return (np.asarray(k) // 2) % half + half + 1
    return (int(k) // 2) % half + half + 1


def periodic_indices(k: int | np.ndarray, horizon: int) -> np.ndarray:
    """History column taken by each plan column for sample(s) ``k``: ``H - P + (j mod P)``.

    A scalar ``k`` gives an array ``(H,)``; an array of ``n`` samples gives ``(n, H)``.
    """
    p = np.asarray(period(k, horizon))[..., None]
    return (horizon - p + np.arange(horizon) % p).reshape((*np.shape(k), horizon))


def blend_weights(horizon: int) -> np.ndarray:
    """Weight ``t_j = (j + 1) / H`` of the periodic history continuation in plan column ``j``."""
    return (np.arange(horizon) + 1.0) / horizon


def fir_filter(noise: np.ndarray) -> np.ndarray:
    """Apply the FIR filter along the last axis: ``(..., H + 4) -> (..., H)``."""
    width = noise.shape[-1] - (FIR_TAPS - 1)
    out = FIR[0] * noise[..., 0:width]
    for m in range(1, FIR_TAPS):
        out += FIR[m] * noise[..., m : m + width]
    return out


@dataclass(frozen=True, slots=True)
class DefaultInputSampler:
    """RoboGrammar's default MPPI input sampler (history sigma 0.05, warm-start sigma 0.25)."""

    history_std: float = 0.05
    warm_start_std: float = 0.25

    def noise(self, seed: int, ks: np.ndarray, dof: int, horizon: int) -> np.ndarray:
        """Unscaled filtered noise for samples ``ks``: ``(len(ks), dof, horizon)``."""
        ks = np.asarray(ks, dtype=np.int64)
        raw = standard_normal(seed + ks, dof * (horizon + FIR_TAPS - 1))
        # Column-major fill: consecutive values run down a column (over the DOFs) first.
        raw = raw.reshape(ks.size, horizon + FIR_TAPS - 1, dof).transpose(0, 2, 1)
        return fir_filter(raw)

    def sample(
        self,
        seed: int,
        count: int,
        plan: np.ndarray,
        history: np.ndarray,
        out: np.ndarray | None = None,
        start: int = 0,
    ) -> np.ndarray:
        """Samples ``k = start .. start + count - 1`` of an update seeded with ``seed``.

        ``plan`` and ``history`` are ``dof x H``; the result is ``(count, dof, H)`` (written into
        ``out`` when given).
        """
        plan = np.asarray(plan, dtype=np.float64)
        history = np.asarray(history, dtype=np.float64)
        dof, horizon = plan.shape
        if horizon < 2:
            raise ValueError("the MPPI horizon must be at least 2 control steps")
        if history.shape != plan.shape:
            raise ValueError("plan and history must have the same shape")
        ks = np.arange(start, start + count, dtype=np.int64)
        if out is None:
            out = np.empty((count, dof, horizon))
        noise = self.noise(seed, ks, dof, horizon)
        even = ks % 2 == 0
        sigma = np.where(even, self.history_std, self.warm_start_std)
        # Odd samples: the plan itself.
        out[:] = plan
        # Even samples: blend the periodic history continuation into the plan.
        t = blend_weights(horizon)
        if even.any():
            cols = periodic_indices(ks[even], horizon)  # (n_even, H)
            periodic = history[:, cols].transpose(1, 0, 2)  # (n_even, dof, H)
            out[even] = t * periodic + (1.0 - t) * plan
        out += sigma[:, None, None] * noise
        return out


__all__ = [
    "FIR",
    "DefaultInputSampler",
    "blend_weights",
    "fir_filter",
    "period",
    "periodic_indices",
    "standard_normal",
]
