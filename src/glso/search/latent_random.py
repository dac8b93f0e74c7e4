"""A prior-only control for GLSO: uniform points of the VAE's latent box, decoded and evaluated, no BO.

GLSO's first ``init`` (50) points are uniform samples of the latent box [-bound, bound]^d, and on
their own they already find good designs: part of GLSO's gain over searches in the grammar may come
from the VAE's design distribution rather than from the Bayesian optimisation. ``latent-random``
separates the two. It draws exactly the stream of points ``glso`` draws for its initial points --
step k's point is ``SearchContext.rng(k, 0)`` uniform in the box, as in ``LatentBO.suggest`` -- and
continues it to the budget, so with the same seed and model its first ``init`` records equal a
``glso`` run's (same points, designs, MPPI seeds and rewards), and the two part only where the BO
begins. Everything else is ``glso``'s: greedy decoding, GLSO's scores for invalid designs (3.8
self-collision or a decoded graph that cannot be built, 4.0 blow-up; counted against the budget) and
the runner's repeat accounting (a design the run has evaluated is answered from its cache and costs
no budget). The searcher keeps no state beyond the step count, so it resumes exactly.
"""

from __future__ import annotations

import numpy as np

from .base import Candidate, LatentDecoder, SearchContext, Searcher, SearchError, decode_candidate
from .methods import LatentRandomOptions
from .threads import single_threaded


class LatentRandom(Searcher):
    """Uniform latent points, decoded (module docstring); step k's point depends on (seed, k) only."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        if context.decoder is None:
            raise SearchError("the latent-random method needs a latent decoder (a model)", field="model")
        self.decoder: LatentDecoder = context.decoder
        bound = LatentRandomOptions.from_dict(context.options).bound
        dim = int(self.decoder.latent_dim)
        # the same array as LatentBO.global_bounds, drawn from in the same way
        self.bounds = np.tile([-bound, bound], (dim, 1)).astype(float)

    def point(self, step: int) -> np.ndarray:
        """The latent point of ``step``: glso's initial point of that step."""
        return self.context.rng(step, 0).uniform(self.bounds[:, 0], self.bounds[:, 1])

    def ask(self) -> Candidate:
        z = self.point(self.n_asked)
        info: dict[str, object] = {"phase": "random"}
        with single_threaded():
            return decode_candidate(self.decoder, z, info)


def make_searcher(context: SearchContext) -> LatentRandom:
    return LatentRandom(context)


__all__ = ["LatentRandom", "make_searcher"]
