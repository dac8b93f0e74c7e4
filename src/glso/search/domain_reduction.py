"""Sequential domain reduction (Stander & Craig 2002), as GLSO uses it through bayes_opt (``run_bo.py``).

The search window is a box of width ``r`` (per dimension) centred on the incumbent (the best point so
far). After every iteration:

* ``d = 2 (x* - x*_prev) / r`` is the incumbent's move, normalised by the window's half width;
* ``c = d d_prev`` and ``ĉ = sign(c) sqrt|c|`` tell oscillation (ĉ < 0) from panning (ĉ > 0);
* ``γ = ((1 + ĉ) γ_pan + (1 - ĉ) γ_osc) / 2`` and the contraction ``λ = η + |d| (γ - η)``;
* ``r <- λ r`` and the window is ``x* ± r / 2``, trimmed to the global bounds and widened back to
  ``minimum_window`` where it became narrower.

Starting: the window is the whole box, centred on the box's centre, and ``r`` is contracted once by
``η`` (``d = 0`` at the start), as bayes_opt's transformer does when it is initialised.

Widening (docs/search.md): bayes_opt's Aug-2022 code widened a too-narrow window symmetrically and
could spill past the global bounds; v1.4 keeps it inside. This implementation keeps it inside: a
window widened past a global bound is shifted back so that it lies within the bounds (still at least
``minimum_window`` wide when the bounds allow it). ``r`` itself is never widened.
"""

from __future__ import annotations

import numpy as np


class SequentialDomainReduction:
    """The window state; ``update(incumbent)`` after each iteration returns the new bounds (d x 2)."""

    def __init__(
        self,
        bounds: np.ndarray,
        minimum_window: float | np.ndarray = 0.5,
        gamma_osc: float = 0.7,
        gamma_pan: float = 1.0,
        eta: float = 0.9,
    ) -> None:
        self.original = np.array(bounds, dtype=float)
        if self.original.ndim != 2 or self.original.shape[1] != 2:
            raise ValueError("bounds must be a (d, 2) array")
        d = self.original.shape[0]
        self.minimum_window = np.broadcast_to(np.asarray(minimum_window, dtype=float), (d,)).copy()
        self.gamma_osc = float(gamma_osc)
        self.gamma_pan = float(gamma_pan)
        self.eta = float(eta)
        self.bounds = self.original.copy()
        self.optimum = self.original.mean(axis=1)
        self.d = np.zeros(d)
        self.r = self.original[:, 1] - self.original[:, 0]
        self.r = self._contraction(self.d, self.d) * self.r
        self.iterations = 0

    def restarted(self) -> SequentialDomainReduction:
        """A fresh transformer with the same settings: the whole box again."""
        return SequentialDomainReduction(
            self.original, self.minimum_window, self.gamma_osc, self.gamma_pan, self.eta
        )

    def _contraction(self, d: np.ndarray, d_prev: np.ndarray) -> np.ndarray:
        c = d * d_prev
        c_hat = np.sign(c) * np.sqrt(np.abs(c))
        gamma = 0.5 * (self.gamma_pan * (1.0 + c_hat) + self.gamma_osc * (1.0 - c_hat))
        return self.eta + np.abs(d) * (gamma - self.eta)

    def update(self, incumbent: np.ndarray) -> np.ndarray:
        """Move and shrink the window after an iteration whose incumbent is ``incumbent``."""
        incumbent = np.asarray(incumbent, dtype=float)
        d_prev = self.d
        self.d = 2.0 * (incumbent - self.optimum) / self.r
        self.optimum = incumbent.copy()
        self.r = self._contraction(self.d, d_prev) * self.r
        self.bounds = self.trim(np.stack([incumbent - 0.5 * self.r, incumbent + 0.5 * self.r], axis=1))
        self.iterations += 1
        return self.bounds.copy()

    def trim(self, window: np.ndarray) -> np.ndarray:
        """Clip ``window`` to the global bounds, then widen narrow dimensions to the minimum window."""
        lo_g, hi_g = self.original[:, 0], self.original[:, 1]
        lo = np.clip(window[:, 0], lo_g, hi_g)
        hi = np.clip(window[:, 1], lo_g, hi_g)
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        width = hi - lo
        narrow = width < self.minimum_window
        grow = np.where(narrow, 0.5 * (self.minimum_window - width), 0.0)
        lo, hi = lo - grow, hi + grow
        # Shift a widened window back inside the global bounds (v1.4's redistribution).
        over_lo = np.maximum(lo_g - lo, 0.0)
        lo, hi = lo + over_lo, hi + over_lo
        over_hi = np.maximum(hi - hi_g, 0.0)
        lo, hi = lo - over_hi, hi - over_hi
        lo = np.maximum(lo, lo_g)
        return np.stack([lo, hi], axis=1)


__all__ = ["SequentialDomainReduction"]
