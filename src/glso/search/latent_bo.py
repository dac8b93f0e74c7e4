"""GLSO's Bayesian optimisation in a VAE's latent space (GLSO's ``run_bo.py``), on BoTorch/GPyTorch.

As in GLSO's ``run_bo.py`` (bayes_opt + scikit-learn), per run:

* space: the latent box [-bound, bound]^d, bound = 3;
* ``init`` = 50 points uniformly at random in the box;
* then one point per iteration i = 0, 1, ...: a uniform random point within the current bounds when
  (i + 1) % ``explore_every`` == 0 (``--rd_explore``), otherwise the maximiser of expected
  improvement under a GP fitted to every point so far;
* after every iteration (random ones included, not during the initial points) sequential domain
  reduction moves the bounds (``glso.search.domain_reduction``), unless ``domain_reduction`` is off;
* glso's addition (``repeat_restart``, default 25; 0 turns it off): after that many consecutive repeats
  (proposals that decode to designs the run has already evaluated, which do not count against the
  budget here, unlike GLSO's, where every call counts) the domain-reduction window restarts from the
  whole box, as a new transformer would, and shrinks again around the incumbent; without it a window
  that has collapsed onto one decoded design proposes repeats until the runner stops the run as stalled;
* glso's ``novel_tries`` = K (off by default): an EI step decodes the K best points its
  maximisation looked at (the uniform tries and the local optima, ranked by EI) in order and takes
  the first whose design the run has not recorded yet, instead of the maximum when that decodes to
  a design already evaluated; the maximum when none of the K is new (``info["novel"]``: the rank
  taken, -1 for none). A window that has collapsed onto the incumbent otherwise spends many BO steps
  (each a GP fit over every point so far) on repeats;
* each point is greedily decoded into a design, which the runner evaluates (GLSO's invalid scores:
  3.8 self-collision, 4.0 blow-up) or answers from the run's repeat cache; every point and its reward
  are registered into the GP.

The GP reproduces scikit-learn's ``GaussianProcessRegressor(Matern(nu=2.5), alpha=1e-3,
normalize_y=True, n_restarts_optimizer=5)``, which bayes_opt uses:

* targets standardised with their mean and (population) standard deviation (1 when that is 0);
* a zero-mean GP on the standardised targets with a Matern-5/2 kernel, one isotropic length scale and
  no signal variance (a BoTorch ``SingleTaskGP`` with a bare gpytorch ``MaternKernel``, a ``ZeroMean``,
  no outcome transform, and ``train_Yvar`` = 1e-3: a fixed-noise likelihood, i.e. alpha on the
  diagonal);
* the length scale maximises the exact log marginal likelihood with L-BFGS-B over log(length scale)
  in [log 1e-5, log 1e5], from 1 and from 5 log-uniform random starts; the best optimum wins;
  glso adds a start at the best of 32 log-spaced length scales (``gp_scan``; 0 turns it off), because
  scikit-learn's starts often stop on the likelihood's white-noise plateau (``fit_gp``);
* glso's ``gp_warm`` = K variant (off by default): only every K-th iteration fits in full as above;
  the others run L-BFGS-B once, from the length scale the latest EI step fitted. On stored runs it
  reached the full fit's optimum (within 1e-11 nats) 11-30x faster at 120-925 points
  (``benchmarks/gp_warm.py``);
* gpytorch's ``MaternKernel`` gives the covariances; the GP algebra is done in torch (it equals the
  posterior of BoTorch's ``SingleTaskGP`` with the same kernel, ``FittedGP.botorch_model``);
* predictions are de-standardised: mu = mean + std * mu_s, sigma = std * sigma_s (latent, no noise).

EI = (mu - y_max - xi) Phi(Z) + sigma phi(Z), Z = (mu - y_max - xi) / sigma, xi = 0.01, on raw rewards.
It is maximised like bayes_opt's ``acq_max``: the best of 10,000 uniform points in the current bounds,
then L-BFGS-B from 10 uniform starts in the bounds (a local optimum replaces the incumbent when it is
at least as good); here L-BFGS-B gets the exact gradient from autograd instead of finite differences.

All randomness of step k comes from generators seeded by (run seed, k), so a run rebuilt from its
stored history continues exactly as it would have.
"""

from __future__ import annotations

import copy
import hashlib
import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize
import torch
from botorch.models import SingleTaskGP
from gpytorch.constraints import Positive
from gpytorch.kernels import MaternKernel
from gpytorch.means import ZeroMean
from scipy.stats import norm

from glso.design.encoding import decode_tree
from glso.errors import GlsoError
from glso.grammar.derive import random_derivation
from glso.grammar.grammar import Grammar
from glso.grammar.graph import Graph
from glso.model import checkpoint
from glso.model.checkpoint import load_model
from glso.records.record import Record

from .base import (
    Candidate,
    LatentDecoder,
    SearchContext,
    Searcher,
    SearchError,
    ask_index,
    decode_candidate,
    decode_new,
)
from .domain_reduction import SequentialDomainReduction
from .methods import GlsoOptions
from .threads import single_threaded

#: scikit-learn's default length-scale bounds of ``Matern``.
LENGTHSCALE_BOUNDS = (1e-5, 1e5)
#: Consecutive repeats after which the domain-reduction window restarts from the whole box (glso's
#: addition; ``repeat_restart=0`` never restarts, as GLSO, whose budget counts the repeats).
DEFAULT_REPEAT_RESTART = GlsoOptions.repeat_restart
#: Log-spaced length scales whose likelihood is scanned before the L-BFGS-B fit (glso's addition;
#: ``gp_scan=0`` fits from scikit-learn's starts only, see ``fit_gp``).
DEFAULT_GP_SCAN = GlsoOptions.gp_scan
#: A warm-started GP fit searches within this factor of its start (``fit_gp``).
WARM_RANGE = 4.0
#: Reward assumed for a record without one (never happens under the ``glso`` invalid policy).
MISSING_REWARD = 3.8
#: In a parallel run (``--parallel`` Q > 1) an EI step decodes up to this many of its best points
#: and takes the first whose design is neither evaluated nor pending (``novel_tries``, when set, wins).
PARALLEL_NOVEL_TRIES = 16


# -- the GP ------------------------------------------------------------------------------------


@dataclass
class FittedGP:
    """A fitted GP on standardised targets, with the scaling that maps predictions back.

    ``kernel`` is the gpytorch ``MaternKernel`` (fitted length scale, no gradients); ``chol`` the
    Cholesky factor of K + noise I and ``alpha`` = (K + noise I)^-1 y_s.
    """

    kernel: Any
    train_x: Any
    train_y: Any  # standardised, (n,)
    chol: Any
    alpha: Any
    noise: float
    y_mean: float
    y_std: float
    lengthscale: float
    log_marginal_likelihood: float
    fit: str = "full"  # or "warm": one L-BFGS-B run from a given length scale (fit_gp's warm_start)

    def predict_standardised(self, x: Any) -> tuple[Any, Any]:
        """Posterior mean and variance of f on the standardised scale at ``x`` (n x d torch)."""
        cross = self.kernel.forward(x, self.train_x)  # n x N
        mean = cross @ self.alpha
        v = torch.linalg.solve_triangular(self.chol, cross.transpose(-1, -2), upper=False)
        var = (1.0 - (v * v).sum(dim=0)).clamp_min(0.0)  # the Matern kernel has k(x, x) = 1
        return mean, var

    def predict(self, x: Any) -> tuple[Any, Any]:
        """Raw-unit posterior mean and standard deviation of f at ``x`` (torch, n x d), differentiable."""
        mean, var = self.predict_standardised(x)
        return self.y_mean + self.y_std * mean, self.y_std * var.sqrt()

    def with_fantasies(self, x_pending: np.ndarray) -> FittedGP:
        """This GP conditioned on pending points at its own posterior mean (the *kriging believer*
        fantasy of batch BO; Ginsbourger et al. 2010), with the fitted length scale and the target
        scaling unchanged: the posterior variance at and near a pending point collapses, so expected
        improvement there drops to almost nothing, while the mean elsewhere is the same."""
        import torch  # torch: seconds to load; only this path needs it

        xp = torch.as_tensor(np.asarray(x_pending, dtype=float), dtype=torch.float64).reshape(
            -1, self.train_x.shape[-1]
        )
        with torch.no_grad():
            believed, _ = self.predict_standardised(xp)
            train_x = torch.cat([self.train_x, xp])
            train_y = torch.cat([self.train_y, believed])
            eye = torch.eye(train_x.shape[0], dtype=torch.float64)
            chol = torch.linalg.cholesky(self.kernel.forward(train_x, train_x) + self.noise * eye)
            alpha = torch.cholesky_solve(train_y.unsqueeze(-1), chol).squeeze(-1)
        return FittedGP(
            self.kernel,
            train_x,
            train_y,
            chol,
            alpha,
            self.noise,
            self.y_mean,
            self.y_std,
            self.lengthscale,
            self.log_marginal_likelihood,
            self.fit,
        )

    def botorch_model(self) -> Any:
        """The same GP as a BoTorch ``SingleTaskGP`` (standardised targets), in eval mode."""
        train_y = self.train_y.unsqueeze(-1)
        model = SingleTaskGP(
            self.train_x,
            train_y,
            train_Yvar=torch.full_like(train_y, self.noise),
            covar_module=copy.deepcopy(self.kernel),
            mean_module=ZeroMean(),
            outcome_transform=None,
        ).to(torch.float64)
        model.eval()
        return model


def _standardise(y: np.ndarray) -> tuple[np.ndarray, float, float]:
    mean = float(np.mean(y))
    std = float(np.std(y))
    if std < 10 * np.finfo(float).eps:  # scikit-learn's _handle_zeros_in_scale
        std = 1.0
    return (y - mean) / std, mean, std


def matern_kernel(lengthscale: float = 1.0) -> Any:
    """A gpytorch Matern-5/2 kernel with one length scale whose raw parameter is log(length scale)."""
    kernel = MaternKernel(
        nu=2.5, lengthscale_constraint=Positive(transform=torch.exp, inv_transform=torch.log)
    )
    kernel = kernel.to(torch.float64)
    with torch.no_grad():
        kernel.raw_lengthscale.fill_(math.log(lengthscale))
    kernel.raw_lengthscale.requires_grad_(False)
    return kernel


def matern52(r: Any) -> Any:
    """The Matern-5/2 correlation of scaled distance r: (1 + sqrt5 r + 5/3 r^2) exp(-sqrt5 r)."""
    s5r = math.sqrt(5.0) * r
    return (1.0 + s5r + s5r * s5r / 3.0) * torch.exp(-s5r)


def fit_gp(
    x: np.ndarray,
    y: np.ndarray,
    *,
    noise: float = 1e-3,
    restarts: int = 5,
    rng: np.random.Generator | None = None,
    scan: int = 0,
    warm_start: float | None = None,
) -> FittedGP:
    """Fit the scikit-learn-equivalent GP (module docstring) to points ``x`` (n x d) and rewards ``y``.

    ``warm_start`` (a length scale; glso's ``gp_warm`` variant) replaces all of that by one L-BFGS-B
    run from that length scale, typically the previous step's optimum, within a factor
    ``WARM_RANGE`` of it (and within the bounds): no restarts, no scan. When that run ends on the
    edge of its range (the optimum has moved further, or L-BFGS-B's first step ran off towards the
    plateau, as it does from too far above the optimum), does not move, ends on the white-noise
    plateau (it started there, where the gradient vanishes) or fails, the fit is done in full instead
    (``FittedGP.fit`` says which).

    ``scan`` > 0 (glso's addition) also evaluates the likelihood at that many log-spaced length scales
    across the bounds and starts L-BFGS-B from the best of them too. scikit-learn's starts alone
    (``scan`` 0) often miss the maximum: from length scale 1 the first L-BFGS-B step can jump to the
    lower bound, onto the flat white-noise plateau of the likelihood (every point uncorrelated), where
    the gradient vanishes and the fit stops, although a length scale near 0.3 is far more likely.

    The kernel is gpytorch's; the exact-GP algebra (Cholesky, log marginal likelihood, posterior) is
    done directly in torch, which is what BoTorch's ``SingleTaskGP`` computes for this model
    (``FittedGP.botorch_model``; tested equal) without its per-call overhead.
    """
    ys, y_mean, y_std = _standardise(np.asarray(y, dtype=float))
    train_x = torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64)
    train_y = torch.as_tensor(ys, dtype=torch.float64)
    n = train_x.shape[0]
    eye = torch.eye(n, dtype=torch.float64)
    kernel = matern_kernel()
    half_log_2pi = 0.5 * math.log(2.0 * math.pi)
    # Pairwise distances once; during the fit only the length scale changes (gpytorch's kernel is
    # the same function of distance / length scale, see matern52).
    dist = torch.cdist(train_x, train_x)

    def solve(k: Any) -> tuple[Any, Any]:
        chol, info = torch.linalg.cholesky_ex(k + noise * eye)
        if int(info) != 0:
            raise RuntimeError("Cholesky failed")
        alpha = torch.cholesky_solve(train_y.unsqueeze(-1), chol).squeeze(-1)
        return chol, alpha

    def loss_at(log_ls: float) -> float:
        with torch.no_grad():
            try:
                chol, alpha = solve(matern52(dist / math.exp(log_ls)))
            except RuntimeError:
                return math.inf
            return float(0.5 * (train_y @ alpha) + torch.log(torch.diagonal(chol)).sum() + n * half_log_2pi)

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        # The negative log likelihood and its exact derivative in theta = log(length scale):
        # d/dtheta = 0.5 tr(K^-1 dK) - 0.5 alpha' dK alpha, with dk/dtheta = s^2/3 (1 + s) e^-s for
        # s = sqrt5 d / l (3x faster than autograd through the Cholesky; tested equal).
        with torch.no_grad():
            s5r = (math.sqrt(5.0) / math.exp(float(theta[0]))) * dist
            decay = torch.exp(-s5r)
            chol, alpha = solve((1.0 + s5r + s5r * s5r / 3.0) * decay)
            loss = 0.5 * (train_y @ alpha) + torch.log(torch.diagonal(chol)).sum() + n * half_log_2pi
            d_k = (s5r * s5r / 3.0) * (1.0 + s5r) * decay
            grad = 0.5 * (torch.cholesky_inverse(chol) * d_k).sum() - 0.5 * (alpha @ (d_k @ alpha))
        return float(loss), np.array([float(grad)])

    log_bounds = (math.log(LENGTHSCALE_BOUNDS[0]), math.log(LENGTHSCALE_BOUNDS[1]))
    restarts_asked, scan_asked = restarts, scan
    search_bounds = log_bounds
    if warm_start is not None:
        theta0 = min(max(math.log(float(warm_start)), log_bounds[0]), log_bounds[1])
        restarts, scan, starts = 0, 0, [theta0]
        reach = math.log(WARM_RANGE)
        search_bounds = (max(log_bounds[0], theta0 - reach), min(log_bounds[1], theta0 + reach))
    else:
        starts = [0.0]
    if restarts > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        starts += list(rng.uniform(log_bounds[0], log_bounds[1], size=int(restarts)))
    best_theta, best_loss = 0.0, math.inf
    if scan > 0:
        grid = np.linspace(log_bounds[0], log_bounds[1], int(scan))
        losses = [loss_at(float(t)) for t in grid]
        k = int(np.argmin(losses))
        if math.isfinite(losses[k]):
            best_theta, best_loss = float(grid[k]), float(losses[k])
            starts.append(best_theta)
    moved = False
    for start in starts:
        try:
            res = scipy.optimize.minimize(
                objective, np.array([start]), jac=True, method="L-BFGS-B", bounds=[search_bounds]
            )
        except RuntimeError:  # a Cholesky failure at an extreme length scale
            continue
        moved = moved or res.nit > 0
        if math.isfinite(res.fun) and res.fun < best_loss:
            best_theta, best_loss = float(res.x[0]), float(res.fun)
    on_edge = any(abs(best_theta - b) < 1e-6 for b in search_bounds)
    # the white-noise plateau: every point uncorrelated, K + noise I = (1 + noise) I
    white = float(0.5 * (train_y @ train_y) / (1.0 + noise)) + 0.5 * n * math.log1p(noise) + n * half_log_2pi
    on_plateau = best_loss >= white - 1e-3  # (cdist leaves ~1e-7 on its diagonal: not exact)
    if warm_start is not None and (on_edge or on_plateau or not moved or not math.isfinite(best_loss)):
        return fit_gp(x, y, noise=noise, restarts=restarts_asked, rng=rng, scan=scan_asked)
    kernel = matern_kernel(math.exp(best_theta))
    with torch.no_grad():
        chol, alpha = solve(kernel.forward(train_x, train_x))
    return FittedGP(
        kernel,
        train_x,
        train_y,
        chol,
        alpha,
        float(noise),
        y_mean,
        y_std,
        math.exp(best_theta),
        -best_loss,
        "full" if warm_start is None else "warm",
    )


# -- expected improvement and its maximisation --------------------------------------------------


def expected_improvement(mu: Any, sigma: Any, y_max: float, xi: float = 0.01) -> Any:
    """EI = (mu - y_max - xi) Phi(Z) + sigma phi(Z) with Z = (mu - y_max - xi) / sigma (torch or numpy)."""
    if isinstance(mu, np.ndarray | float | int):
        mu = np.asarray(mu, dtype=float)
        sigma = np.maximum(np.asarray(sigma, dtype=float), 1e-12)
        a = mu - y_max - xi
        z = a / sigma
        return a * norm.cdf(z) + sigma * norm.pdf(z)

    sigma = sigma.clamp_min(1e-12)
    a = mu - y_max - xi
    z = a / sigma
    normal = torch.distributions.Normal(torch.zeros_like(z), torch.ones_like(z))
    return a * normal.cdf(z) + sigma * torch.exp(normal.log_prob(z))


def maximize_acquisition(
    acq: Any,
    bounds: np.ndarray,
    rng: np.random.Generator,
    n_warmup: int = 10000,
    n_starts: int = 10,
    chunk: int = 2000,
    ranked: list[tuple[np.ndarray, float]] | None = None,
    rank_limit: int | None = None,
) -> tuple[np.ndarray, float]:
    """Maximise ``acq`` (torch n x d -> n) in ``bounds`` like bayes_opt's ``acq_max``; (x, value).

    With ``ranked`` (a list), also fill it with every point this looked at (the uniform tries and
    the local optima), best first, the returned maximum at its head; nothing else changes. With
    ``rank_limit`` K, only the first K of them (the same K, ties included, without sorting all
    the tries)."""
    lo, hi = bounds[:, 0], bounds[:, 1]
    d = bounds.shape[0]
    tries = rng.uniform(lo, hi, size=(int(n_warmup), d))
    values = []
    with torch.no_grad():
        for i in range(0, len(tries), chunk):
            values.append(acq(torch.as_tensor(tries[i : i + chunk], dtype=torch.float64)).numpy())
    values = np.concatenate(values) if values else np.zeros(0)
    if len(values):
        k = int(np.argmax(values))
        x_best, v_best = tries[k].copy(), float(values[k])
    else:
        x_best, v_best = rng.uniform(lo, hi), -math.inf
    seeds = rng.uniform(lo, hi, size=(int(n_starts), d))

    def negative(x: np.ndarray) -> tuple[float, np.ndarray]:
        xt = torch.as_tensor(x, dtype=torch.float64).reshape(1, -1).requires_grad_(True)
        value = acq(xt).sum()
        (grad,) = torch.autograd.grad(value, xt)
        return -float(value.item()), -grad.reshape(-1).numpy().astype(float)

    optima = []
    for seed in seeds:
        res = scipy.optimize.minimize(
            negative, seed, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True))
        )
        if not res.success:
            continue
        value = -float(np.squeeze(res.fun))
        optima.append((np.clip(np.asarray(res.x, dtype=float), lo, hi), value))
        if value >= v_best:
            x_best, v_best = np.asarray(res.x, dtype=float), value
    x_best = np.clip(x_best, lo, hi)
    if ranked is not None:
        top = np.arange(len(values))
        if rank_limit is not None and rank_limit + 1 < len(values) and not np.isnan(values).any():
            # the K + 1 best tries (one of them may be the maximum) and every try tied with them,
            # in index order, so that the stable sort below orders them as it orders all the tries
            cut = len(values) - (rank_limit + 1)
            top = np.flatnonzero(values >= np.partition(values, cut)[cut])
        order = top[np.argsort(-values[top], kind="stable")]
        rest = optima + [(tries[k], float(values[k])) for k in order]
        rest.sort(key=lambda item: -item[1])  # stable: local optima before equal uniform tries
        ranked[:] = [(x_best, v_best)] + [(x, v) for x, v in rest if not np.array_equal(x, x_best)]
        if rank_limit is not None:
            del ranked[rank_limit:]
    return x_best, v_best


# -- the searcher ------------------------------------------------------------------------------


class LatentBO(Searcher):
    """GLSO's BO loop as an ask/tell searcher (module docstring)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        if context.decoder is None:
            raise SearchError("the glso method needs a latent decoder (a model)", field="model")
        self.decoder: LatentDecoder = context.decoder
        o = GlsoOptions.from_dict(context.options)
        self.dim = int(self.decoder.latent_dim)
        self.n_init = o.init
        self.explore_every = o.explore_every
        self.xi = o.xi
        self.noise = o.noise
        self.n_warmup = o.n_warmup
        self.n_starts = o.n_starts
        self.gp_restarts = o.gp_restarts
        self.gp_scan = o.gp_scan
        self.gp_warm = o.gp_warm
        self.last_lengthscale: float | None = None  # of the latest EI step (gp_warm's start)
        self.novel_tries = o.novel_tries
        self.seen: set[str] = set()  # the design hashes of this run's records (novel_tries)
        # how many of an EI step's best points are decoded to find a design not evaluated (or
        # pending): novel_tries, or PARALLEL_NOVEL_TRIES in a parallel run, else 0 (GLSO: the maximum)
        parallel = int(getattr(context, "parallel", 1))
        self.novel_limit = self.novel_tries or (PARALLEL_NOVEL_TRIES if parallel > 1 else 0)
        self._decoded: tuple[np.ndarray, Graph] | None = None  # (z, graph) that suggest decoded already
        self.global_bounds = np.tile([-o.bound, o.bound], (self.dim, 1)).astype(float)
        self.reduction: SequentialDomainReduction | None = None
        if o.domain_reduction:
            self.reduction = SequentialDomainReduction(
                self.global_bounds,
                minimum_window=o.min_window,
                gamma_osc=o.gamma_osc,
                gamma_pan=o.gamma_pan,
                eta=o.eta,
            )
        self.repeat_restart = o.repeat_restart
        self.repeats_in_a_row = 0
        self.restarts = 0
        self.bounds = self.global_bounds.copy()
        self.x: list[np.ndarray] = []
        self.y: list[float] = []

    def phase(self, step: int) -> str:
        """``init``, ``explore`` (uniform in the current bounds) or ``ei`` for the point of ``step``."""
        if step < self.n_init:
            return "init"
        i = step - self.n_init
        if self.explore_every > 0 and (i + 1) % self.explore_every == 0:
            return "explore"
        return "ei"

    def warm_start(self, step: int) -> float | None:
        """``gp_warm``'s start for the GP fit of ``step``: the latest EI step's length scale, except
        on every ``gp_warm``-th iteration (and before any EI step), which fit in full (None)."""
        if not self.gp_warm or self.last_lengthscale is None:
            return None
        return None if (step - self.n_init) % self.gp_warm == 0 else self.last_lengthscale

    def suggest(self, step: int) -> tuple[np.ndarray, dict[str, Any]]:
        """The latent point of ``step`` and what to record about how it was chosen."""
        phase = self.phase(step)
        rng = self.context.rng(step, 0)
        info: dict[str, Any] = {"phase": phase}
        if phase == "init" or not self.x:
            return rng.uniform(self.global_bounds[:, 0], self.global_bounds[:, 1]), info
        if self.reduction is not None:
            info["window"] = float(np.mean(self.bounds[:, 1] - self.bounds[:, 0]))
            if self.restarts:
                info["restarts"] = self.restarts
        if phase == "explore":
            return rng.uniform(self.bounds[:, 0], self.bounds[:, 1]), info
        warm = self.warm_start(step)
        gp = fit_gp(
            np.stack(self.x),
            np.asarray(self.y),
            noise=self.noise,
            restarts=self.gp_restarts,
            rng=self.context.rng(step, 1),
            scan=self.gp_scan,
            warm_start=warm,
        )
        if self.gp_warm:
            info["gp_fit"] = gp.fit
        y_max = float(np.max(self.y))
        pending = [p.candidate.latent for p in self.in_flight.values() if p.candidate.latent is not None]
        if pending:  # a parallel run: condition on the evaluations still out (kriging believer)
            gp = gp.with_fantasies(np.stack(pending))
            info["pending"] = len(pending)

        def acq(xt: Any) -> Any:
            mu, sigma = gp.predict(xt)
            return expected_improvement(mu, sigma, y_max, self.xi)

        ranked: list[tuple[np.ndarray, float]] | None = [] if self.novel_limit else None
        z, value = maximize_acquisition(
            acq,
            self.bounds,
            self.context.rng(step, 2),
            self.n_warmup,
            self.n_starts,
            ranked=ranked,
            rank_limit=self.novel_limit or None,
        )
        if ranked:
            z, value, info["novel"] = self.first_novel(ranked)
        info["ei"] = value
        info["lengthscale"] = gp.lengthscale
        return z, info

    def first_novel(self, ranked: list[tuple[np.ndarray, float]]) -> tuple[np.ndarray, float, int]:
        """``novel_tries`` (glso's addition): of the ``novel_tries`` best points by EI, the first
        whose design decodes and is not among this run's records yet, with its rank; the EI maximum
        and rank -1 when none is."""

        for rank, (z, value) in enumerate(ranked[: self.novel_limit]):
            graph = decode_new(self, self.decoder, z, self.seen)
            if graph is not None:
                self._decoded = (z, graph)
                return z, value, rank
        self._decoded = None
        return ranked[0][0], ranked[0][1], -1

    def ask(self) -> Candidate:
        with single_threaded():
            self._decoded = None
            z, info = self.suggest(self.n_asked)
            return decode_candidate(self.decoder, z, info, decoded=self._decoded)  # novel_tries decoded it?

    def tell(self, record: Record) -> None:
        if record.latent is None:
            raise SearchError(f"step {record.step} has no latent point; not a glso record")
        phase = self.phase(ask_index(record))
        if self.novel_limit:
            self.seen.add(record.design_hash)
        self.x.append(np.asarray(record.latent, dtype=float))
        self.y.append(MISSING_REWARD if record.reward is None else float(record.reward))
        if "lengthscale" in record.info:  # an EI step (also when restored from the store)
            self.last_lengthscale = float(record.info["lengthscale"])
        self.repeats_in_a_row = self.repeats_in_a_row + 1 if record.repeat else 0
        if self.reduction is not None and phase != "init":
            if self.repeat_restart and self.repeats_in_a_row >= self.repeat_restart:
                # the window has collapsed onto designs already evaluated: start it afresh
                self.reduction = self.reduction.restarted()
                self.repeats_in_a_row = 0
                self.restarts += 1
            self.bounds = self.reduction.update(self.x[int(np.argmax(self.y))])
        super().tell(record)


def make_searcher(context: SearchContext) -> LatentBO:
    return LatentBO(context)


# -- decoders ----------------------------------------------------------------------------------


class ToyDecoder:
    """A stand-in latent decoder for tests and dry runs (no VAE): a fixed random projection of z onto
    ``k`` coordinates, cut into cells of width ``cell``; each cell seeds one random grammar derivation.
    Nearby points decode to the same design, so the map is piecewise constant, like a VAE's greedy
    decoder, with at most ``(2 cells)^k`` designs."""

    def __init__(
        self,
        grammar: Grammar,
        latent_dim: int = 4,
        k: int = 3,
        cell: float = 0.25,
        cells: int = 12,
        seed: int = 0,
    ):
        self.grammar = grammar
        self._dim = int(latent_dim)
        self.cell_width = float(cell)
        self.cells = int(cells)
        self.seed = int(seed)
        rng = np.random.default_rng(seed)
        self.projection = rng.standard_normal((int(k), self._dim)) / math.sqrt(self._dim)
        self._cache: dict[tuple[int, ...], Graph] = {}

    @property
    def latent_dim(self) -> int:
        return self._dim

    def cell(self, z: np.ndarray) -> tuple[int, ...]:
        p = self.projection @ np.asarray(z, dtype=float) / self.cell_width
        return tuple(int(c) for c in np.clip(np.floor(p), -self.cells, self.cells - 1))

    def decode(self, z: np.ndarray) -> Graph:
        key = self.cell(z)
        if key not in self._cache:
            rng = random.Random(f"toy-decoder:{self.seed}:{key}")
            self._cache[key] = random_derivation(self.grammar, rng).graph
        return self._cache[key].copy()


def model_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:12]


def shipped_model_path(name: str | None = None) -> Path | None:
    """A shipped model file (``glso/model/data``): the default one, or the one called ``name``; None if
    it is not shipped."""
    if name is None:
        return checkpoint.shipped_model_path()
    default = checkpoint.shipped_model_path()
    folder = (default.parent if default is not None else Path(checkpoint.__file__).parent / "data").resolve()
    path = folder / name
    return path if path.is_file() and path.parent == folder else None


class DecodeError(GlsoError):
    """A latent point decoded into something that is not a design tree."""

    def __init__(self, message: str, key: str) -> None:
        super().__init__(message)
        self.key = key


class VAEDecoder:
    """``LatentDecoder`` adapter for a glso VAE (``glso.model``): greedy decoding of one latent point
    into (parents, labels), then ``glso.design.encoding.decode_tree`` with the model's vocabulary."""

    def __init__(self, loaded: checkpoint.LoadedModel) -> None:
        if loaded.vocabulary is None:
            raise SearchError(f"{loaded.path}: the model has no vocabulary; it cannot decode designs")
        self.loaded = loaded

    @property
    def latent_dim(self) -> int:
        return int(self.loaded.config.latent)

    def decode(self, z: np.ndarray) -> Graph:
        ((parents, labels),) = self.loaded.model.decode(np.asarray(z, dtype=np.float32).reshape(1, -1))
        try:
            return decode_tree(parents, labels, self.loaded.vocabulary)
        except GlsoError as exc:
            key = f"{np.asarray(parents).tolist()}|{np.asarray(labels).tolist()}"
            raise DecodeError(str(exc), key) from None


def load_vae_decoder(path: Path, grammar: Grammar | None = None) -> LatentDecoder:
    """Load a VAE model file (``glso.model.checkpoint.load_model``) as a ``LatentDecoder``."""
    return VAEDecoder(load_model(path))


def resolve_decoder(model: str | None, grammar: Grammar) -> tuple[LatentDecoder, str, str | None]:
    """A run's ``model`` setting -> (decoder, label stored in the run's identity, model path or None).

    ``None``/``default``: the shipped model; ``toy`` or ``toy:D``: a ``ToyDecoder`` of dimension D (4);
    anything else: a checkpoint path, or the name of a shipped model file (``nopred.pt``).
    """
    if model is None or model == "default":
        path = shipped_model_path()
        if path is None:
            raise SearchError(
                "no VAE model is shipped with this glso; give a model file (or the model toy, a stand-in)",
                field="model",
            )
        return load_vae_decoder(path, grammar), f"{path.name}@{model_digest(path)}", str(path)
    if model == "toy" or model.startswith("toy:"):
        dim_text = model.partition(":")[2] or "4"
        if not dim_text.isdigit() or int(dim_text) < 1:
            raise SearchError(
                f"model {model}: expected toy or toy:DIM with DIM a positive integer", field="model"
            )
        dim = int(dim_text)
        return ToyDecoder(grammar, latent_dim=dim), f"toy:{dim}", None
    path = Path(model)
    if not path.is_file():
        shipped = shipped_model_path(model)
        if shipped is None:
            raise SearchError(
                f"model {model}: no such model file (and no shipped model of that name)", field="model"
            )
        path = shipped
    return load_vae_decoder(path, grammar), f"{path.name}@{model_digest(path)}", str(path.resolve())


__all__ = [
    "DecodeError",
    "FittedGP",
    "LatentBO",
    "ToyDecoder",
    "VAEDecoder",
    "expected_improvement",
    "fit_gp",
    "load_vae_decoder",
    "make_searcher",
    "maximize_acquisition",
    "resolve_decoder",
    "shipped_model_path",
]
