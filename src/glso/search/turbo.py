"""``glso-turbo``: noise-aware trust-region Bayesian optimisation in a VAE's latent space (glso's own).

GLSO's BO (``glso.search.latent_bo``, method ``glso``) treats MPPI scores as nearly noise-free although
the same design scores differently under another MPPI seed. This searcher keeps GLSO's space, initial
design and invalid-design scores, and changes the loop after the initial points:

* **GP with a learned noise level** on the latent box scaled to the unit cube, targets standardised:
  a constant mean, a Matern-5/2 kernel with one length scale per latent dimension (ARD) and unit signal
  variance, homoscedastic Gaussian noise; hyperparameters are the MAP estimate under BoTorch's default
  priors (``get_covar_module_with_dim_scaled_prior``: length scales LogNormal(sqrt2 + log(d)/2, sqrt3),
  at least 0.025; ``get_gaussian_likelihood_with_lognormal_prior``: noise variance LogNormal(-4, 1), at
  least 1e-4), found by L-BFGS-B with autograd gradients (``fit_noisy_gp``). Replicates of a design
  sit at the same latent point, so they inform the noise level directly.
* **Warm-started fits**: every ``gp_warm``-th fit starts from the priors' modes and from the previous
  fit's hyperparameters (200 iterations each, the better wins); the others run 50 iterations from the
  previous fit's hyperparameters, stored with each record (``info["gp_state"]``) so that a resumed run
  fits exactly as an uninterrupted one. Above ``gp_fit_max`` points the hyperparameters are fitted on
  the ``gp_fit_max`` points nearest the incumbent; the posterior always conditions on every point.
* **Noisy expected improvement in log space** (Letham et al. 2019; BoTorch's ``qLogNoisyExpectedImprovement``
  for q = 1, Ament et al. 2023): the improvement of f(x) over the best value of f at a baseline (the
  ``nei_baseline`` evaluated points with the highest posterior means), averaged over ``mc_samples``
  scrambled-Sobol samples of f at the baseline; given each sample, f(x) is Gaussian, so its expected
  improvement is taken analytically (BoTorch's ``_log_ei_helper``) and the samples are averaged with
  log-mean-exp (``LogNEI``). Pending points (``X_pending``, for a parallel executor) are sampled jointly
  with the baseline: a sample's improvement is then max(f(x), f(pending)) - max f(baseline).
* **Trust region** (TuRBO, Eriksson et al. 2019; ``TrustRegion``): a box of side ``length`` (unit cube
  units; per dimension scaled by its length scale over their geometric mean) centred on the incumbent,
  intersected with the cube. A proposal succeeds when its score beats the incumbent's posterior mean by
  ``tr_margin`` noise standard deviations; ``tr_succ`` successes in a row double the side (at most
  ``tr_max``), ``tr_fail`` failures in a row halve it; below ``tr_min``, or when no proposal inside it
  decodes to a new design, it restarts at ``tr_length``. The GP keeps every point across restarts.
  Candidates: ``raw_samples`` points of the region, each perturbing a random subset of the incumbent's
  coordinates (each with probability min(1, 20/d)), then L-BFGS-B from the ``n_starts`` best.
* **New designs only** (``novel_tries`` K): the candidates are decoded in order of the acquisition
  (local optima first) and the first whose design the run has not recorded takes the step; if none of
  the first K is new, the first new one of K uniform points of the whole box (and the region restarts);
  only if none of those is new either, the acquisition maximum (a repeat). Repeats are thus rare; they
  use no budget (the runner's accounting), do not enter the GP and leave the trust region unchanged.
  K = 0 (the dedup ablation) takes the acquisition maximum as ``glso`` does and, as there, registers a
  repeat as a GP point with the copied score.
* **Incumbent by posterior mean**: the valid evaluated design with the highest posterior mean centres
  the region and is what the run reports as its best estimate (``info["incumbent_*"]``); the maximum of
  the noisy scores is stored beside it (``info["best_observed*"]``). ``final_incumbent`` gives it after
  a run's last record.
* **Replicates** (``replicate_share`` s): whenever fewer than floor(s (n + 1)) of the n evaluations
  after the initial points were replicates, the step re-evaluates the incumbent instead (unless it was
  evaluated ``replicate_max`` times already): the runner simulates it with the step's new MPPI seed,
  counts it against the budget and records it as a replicate (``info["replicate_of"]``, the step of the
  design's first evaluation; ``repeat`` stays 0).

``noise_model`` false (an ablation) fixes the noise at GLSO's 1e-3 on the standardised scale, uses
log expected improvement over the best score and takes the best score as the incumbent;
``trust_region`` false (an ablation) searches the whole box.

The initial design is GLSO's: the first ``init`` steps are uniform points of [-bound, bound]^d drawn
exactly as ``glso`` draws them, so a ``glso`` and a ``glso-turbo`` run with the same seed start with
the same records. All randomness of step k comes from ``SearchContext.rng(k, stream)``; the GP runs on
one torch thread in float64.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from glso.design.design_file import record_key
from glso.errors import GlsoError
from glso.records.record import Record

from .base import (
    Candidate,
    LatentDecoder,
    SearchContext,
    Searcher,
    SearchError,
    decode_candidate,
    decode_new,
    decode_or_none,
)
from .methods import TurboOptions

#: Score assumed for a record without one (never happens under the ``glso`` invalid policy).
MISSING_REWARD = 3.8
#: L-BFGS-B iterations of a full GP fit (per start) and of a warm-started one.
FULL_MAXITER = 200
WARM_MAXITER = 50
#: L-BFGS-B iterations of the acquisition maximisation (all starts at once).
ACQ_MAXITER = 50
#: BoTorch's default priors and constraints (``glso.search.turbo`` docstring).
NOISE_PRIOR = (-4.0, 1.0)
MIN_LENGTHSCALE, MAX_LENGTHSCALE = 2.5e-2, 1e3
MIN_NOISE, MAX_NOISE = 1e-4, 10.0
#: GLSO's fixed noise on the standardised scale (scikit-learn's alpha), for ``noise_model`` false.
FIXED_NOISE = 1e-3


# -- the trust region ----------------------------------------------------------------------------


@dataclass(frozen=True)
class TrustRegion:
    """TuRBO's trust-region state: side ``length`` in unit-cube units, the current runs of successes
    and failures, and the number of restarts so far."""

    length: float
    successes: int = 0
    failures: int = 0
    restarts: int = 0

    def after(self, success: bool, opts: TurboOptions) -> TrustRegion:
        """The state after one proposal's outcome: grown after ``tr_succ`` successes in a row, halved
        after ``tr_fail`` failures in a row, restarted (``restarted``) once below ``tr_min``."""
        s, f = (self.successes + 1, 0) if success else (0, self.failures + 1)
        length = self.length
        if s >= opts.tr_succ:
            length, s = min(2.0 * length, opts.tr_max), 0
        elif f >= opts.tr_fail:
            length, f = length / 2.0, 0
        state = replace(self, length=length, successes=s, failures=f)
        return state.restarted(opts) if length < opts.tr_min else state

    def restarted(self, opts: TurboOptions) -> TrustRegion:
        return TrustRegion(opts.tr_length, 0, 0, self.restarts + 1)

    def box(self, centre: np.ndarray, lengthscales: np.ndarray) -> np.ndarray:
        """The region's bounds (d x 2) in the unit cube around ``centre``: TuRBO's side lengths, each
        dimension's scaled by its length scale over their geometric mean."""
        ls = np.asarray(lengthscales, dtype=float)
        weights = ls / math.exp(float(np.mean(np.log(ls))))
        half = weights * self.length / 2.0
        return np.stack([np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)], axis=1)


# -- the GP --------------------------------------------------------------------------------------


def _lognormal_logpdf(value: Any, loc: float, scale: float) -> Any:
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    log_v = torch.log(value)
    return -log_v - math.log(scale * math.sqrt(2 * math.pi)) - (log_v - loc) ** 2 / (2 * scale**2)


def _matern(sq: Any) -> Any:
    """Matern-5/2 of squared scaled distances (exact zeros stay differentiable)."""
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    s5r = torch.sqrt(5.0 * sq.clamp_min(1e-30))
    return (1.0 + s5r + s5r * s5r / 3.0) * torch.exp(-s5r)


def _sq_dist(a: Any, b: Any, lengthscales: Any) -> Any:
    a, b = a / lengthscales, b / lengthscales
    sq = (a * a).sum(-1, keepdim=True) - 2.0 * a @ b.transpose(-1, -2) + (b * b).sum(-1).unsqueeze(-2)
    return sq.clamp_min(0.0)


def default_state(dim: int, learn_noise: bool) -> list[float]:
    """The priors' modes as a start: [log length scales (d)] + [log noise variance] + [mean]."""
    loc, scale = math.sqrt(2) + 0.5 * math.log(dim), math.sqrt(3)
    ls = math.log(max(math.exp(loc - scale**2), MIN_LENGTHSCALE))
    noise = [NOISE_PRIOR[0] - NOISE_PRIOR[1] ** 2] if learn_noise else []
    return [ls] * dim + noise + [0.0]


@dataclass
class NoisyGP:
    """A fitted GP on unit-cube inputs ``x`` (n x d) and standardised targets ``y`` (n): constant mean,
    ARD Matern-5/2 with unit signal variance, noise variance ``noise``. ``state`` is the raw
    hyperparameter vector (``default_state``'s layout) that a warm start continues from."""

    x: Any
    y: Any
    lengthscales: Any
    noise: float
    mean: float
    y_mean: float
    y_std: float
    state: list[float]
    fit: str
    chol: Any = None
    alpha: Any = None

    def __post_init__(self) -> None:
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        if self.chol is None:
            k = _matern(_sq_dist(self.x, self.x, self.lengthscales))
            k = k + self.noise * torch.eye(len(self.x), dtype=torch.float64)
            self.chol = _cholesky(k)
            self.alpha = torch.cholesky_solve((self.y - self.mean).unsqueeze(-1), self.chol).squeeze(-1)

    def cross(self, xq: Any) -> Any:
        return _matern(_sq_dist(xq, self.x, self.lengthscales))

    def posterior(self, xq: Any) -> tuple[Any, Any, Any]:
        """Standardised posterior mean and variance of f at ``xq`` (m x d), and L^-1 k(X, xq)."""
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        kx = self.cross(xq)
        v = torch.linalg.solve_triangular(self.chol, kx.transpose(-1, -2), upper=False)
        return self.mean + kx @ self.alpha, (1.0 - (v * v).sum(0)).clamp_min(1e-12), v

    def train_mean(self) -> Any:
        """Standardised posterior mean of f at the training points: y - noise alpha (as
        (K + noise I) alpha = y - mean), without the n x n solves of ``posterior``."""
        return self.y - self.noise * self.alpha

    def raw_mean(self, xq: Any) -> tuple[Any, Any]:
        """Posterior mean and standard deviation of f in reward units."""
        mean, var, _ = self.posterior(xq)
        return self.y_mean + self.y_std * mean, self.y_std * var.sqrt()

    @property
    def noise_sd(self) -> float:
        """The noise standard deviation in reward units."""
        return self.y_std * math.sqrt(self.noise)


def _cholesky(k: Any) -> Any:
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    jitter = 0.0
    for _ in range(6):
        chol, info = torch.linalg.cholesky_ex(k + jitter * torch.eye(len(k), dtype=k.dtype))
        if int(info) == 0:
            return chol
        jitter = 1e-9 if jitter == 0 else jitter * 100
    raise GlsoError("GP covariance is not positive definite")


def standardise(y: np.ndarray) -> tuple[np.ndarray, float, float]:
    mean, std = float(np.mean(y)), float(np.std(y))
    if not std > 1e-12:
        std = 1.0
    return (y - mean) / std, mean, std


def map_loss(values: np.ndarray, x: Any, y: Any, learn_noise: bool = True) -> tuple[float, np.ndarray]:
    """The negative log posterior of the raw hyperparameters ``values`` (``default_state``'s layout)
    given unit-cube points ``x`` (m x d) and standardised targets ``y`` (torch), up to a constant,
    and its exact gradient: with W = (K^-1 - alpha alpha') / 2 and M = W o dk/d(sq), the length
    scale terms are -2 / l_j^2 (2 (x_j^2)' M 1 - 2 x_j' M x_j), the noise term noise tr(W) and the
    mean's -sum(alpha), plus the log-normal priors' (tested against autograd)."""
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    d = x.shape[1]
    theta = torch.as_tensor(values, dtype=torch.float64)
    ls = torch.exp(theta[:d])
    noise = torch.exp(theta[d]) if learn_noise else torch.tensor(FIXED_NOISE, dtype=torch.float64)
    mean = theta[-1]
    s = torch.sqrt(5.0 * _sq_dist(x, x, ls).clamp_min(1e-30))
    decay = torch.exp(-s)
    k = (1.0 + s + s * s / 3.0) * decay
    k.diagonal().add_(noise)
    chol, info = torch.linalg.cholesky_ex(k)
    if int(info) != 0:
        return math.inf, np.zeros(len(values))
    r = (y - mean).unsqueeze(-1)
    alpha = torch.cholesky_solve(r, chol)
    loss = 0.5 * float((r * alpha).sum()) + float(torch.log(torch.diagonal(chol)).sum())
    w = 0.5 * (torch.cholesky_inverse(chol) - alpha @ alpha.transpose(-1, -2))
    mk = w * (-5.0 / 6.0) * (1.0 + s) * decay  # W o dk/d(sq)
    quad = 2.0 * (x * x).transpose(-1, -2) @ mk.sum(-1) - 2.0 * (x * (mk @ x)).sum(0)
    grad = [(-2.0 / (ls * ls)) * quad]
    loc, scale = math.sqrt(2) + 0.5 * math.log(d), math.sqrt(3)
    log_ls = theta[:d]
    loss += float((log_ls + (log_ls - loc) ** 2 / (2 * scale**2)).sum())  # -log LogNormal, up to a constant
    grad[0] = grad[0] + 1.0 + (log_ls - loc) / scale**2
    if learn_noise:
        mu, sd = NOISE_PRIOR
        loss += float(theta[d] + (theta[d] - mu) ** 2 / (2 * sd**2))
        grad.append((noise * torch.diagonal(w).sum() + 1.0 + (theta[d] - mu) / sd**2).reshape(1))
    grad.append(-alpha.sum().reshape(1))
    return loss, torch.cat(grad).numpy().astype(float)


def fit_noisy_gp(
    x: np.ndarray,
    y: np.ndarray,
    *,
    learn_noise: bool = True,
    starts: Sequence[Sequence[float]] = (),
    maxiter: int = FULL_MAXITER,
    fit_rows: np.ndarray | None = None,
    fit: str = "full",
) -> NoisyGP:
    """MAP-fit the GP (module docstring) to unit-cube points ``x`` and raw scores ``y`` by L-BFGS-B
    from each of ``starts`` (raw states; the priors' modes when empty), on the rows ``fit_rows`` only
    when given; the best optimum wins and the GP conditions on every point."""
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    # scipy, botorch: seconds to load (see torch above)
    from scipy.optimize import minimize

    ys, y_mean, y_std = standardise(np.asarray(y, dtype=float))
    tx = torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64)
    ty = torch.as_tensor(ys, dtype=torch.float64)
    n, d = tx.shape
    rows = np.arange(n) if fit_rows is None else np.asarray(fit_rows)
    fx, fy = tx[rows], ty[rows]
    bounds = [(math.log(MIN_LENGTHSCALE), math.log(MAX_LENGTHSCALE))] * d
    if learn_noise:
        bounds.append((math.log(MIN_NOISE), math.log(MAX_NOISE)))
    bounds.append((-5.0, 5.0))

    def unpack(theta: Any) -> tuple[Any, Any, Any]:
        ls = torch.exp(theta[:d])
        noise = torch.exp(theta[d]) if learn_noise else torch.tensor(FIXED_NOISE, dtype=torch.float64)
        return ls, noise, theta[-1]

    def objective(values: np.ndarray) -> tuple[float, np.ndarray]:
        return map_loss(values, fx, fy, learn_noise)

    best: tuple[float, np.ndarray] | None = None
    for start in list(starts) or [default_state(d, learn_noise)]:
        theta0 = np.clip(np.asarray(start, dtype=float), [b[0] for b in bounds], [b[1] for b in bounds])
        try:
            res = minimize(
                objective,
                theta0,
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": int(maxiter)},
            )
        except (RuntimeError, ValueError):
            continue
        value, theta = float(res.fun), np.asarray(res.x, dtype=float)
        if not math.isfinite(value):
            value, theta = objective(theta0)[0], theta0
        if math.isfinite(value) and (best is None or value < best[0]):
            best = (value, theta)
    if best is None:
        raise GlsoError("the GP fit failed from every start")
    theta = torch.as_tensor(best[1], dtype=torch.float64)
    ls, noise, mean = unpack(theta)
    return NoisyGP(tx, ty, ls, float(noise), float(mean), y_mean, y_std, [float(v) for v in best[1]], fit)


# -- the acquisition -----------------------------------------------------------------------------


def qmc_normal(n: int, dim: int, seed: int) -> Any:
    """``n`` scrambled-Sobol standard normal vectors (n x dim), as BoTorch's ``NormalQMCEngine``."""
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    # scipy, botorch: seconds to load (see torch above)
    from botorch.sampling.qmc import NormalQMCEngine

    return NormalQMCEngine(dim, seed=int(seed)).draw(int(n), dtype=torch.float64)


class LogNEI:
    """Log noisy expected improvement for one candidate (module docstring), on standardised scores.

    ``baseline`` (k x d) are the evaluated points whose best value is improved on; ``pending`` (p x d,
    may be empty) points proposed but not yet scored. Call with candidates (m x d) -> (m,).
    ``noisy`` False: log expected improvement over ``best_f`` (deterministic), baseline unused."""

    def __init__(
        self,
        gp: NoisyGP,
        baseline: Any,
        pending: Any = None,
        *,
        samples: int = 128,
        seed: int = 0,
        noisy: bool = True,
        best_f: float | None = None,
    ) -> None:
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        self.gp = gp
        self.noisy = noisy
        self.best_f = best_f
        if not noisy:
            return
        joint = baseline if pending is None or len(pending) == 0 else torch.cat([baseline, pending])
        self.n_base = len(baseline)
        mean, _, v = gp.posterior(joint)
        cov = _matern(_sq_dist(joint, joint, gp.lengthscales)) - v.transpose(-1, -2) @ v
        self.joint, self.v_joint, self.mean_joint = joint, v, mean
        self.chol_joint = _cholesky(0.5 * (cov + cov.transpose(-1, -2)))
        self.z = qmc_normal(samples, len(joint), seed)  # S x J
        f = mean + self.z @ self.chol_joint.transpose(-1, -2)
        self.best = f[:, : self.n_base].max(-1).values  # S
        self.pending_best = f[:, self.n_base :].max(-1).values if len(joint) > self.n_base else None

    def __call__(self, xq: Any) -> Any:
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        # scipy, botorch: seconds to load (see torch above)
        from botorch.acquisition.analytic import _log_ei_helper

        mean, var, v = self.gp.posterior(xq)
        if not self.noisy:
            sd = var.sqrt()
            return _log_ei_helper((mean - self.best_f) / sd) + torch.log(sd)
        cross = _matern(_sq_dist(xq, self.joint, self.gp.lengthscales)) - v.transpose(-1, -2) @ self.v_joint
        w = torch.linalg.solve_triangular(self.chol_joint, cross.transpose(-1, -2), upper=False)  # J x m
        sd = (var - (w * w).sum(0)).clamp_min(1e-12).sqrt()  # m
        cond = mean.unsqueeze(-1) + w.transpose(-1, -2) @ self.z.transpose(-1, -2)  # m x S
        level = self.best if self.pending_best is None else torch.maximum(self.best, self.pending_best)
        log_ei = _log_ei_helper((cond - level) / sd.unsqueeze(-1)) + torch.log(sd).unsqueeze(-1)
        if self.pending_best is not None:  # + (max(f(pending), best) - best), constant in x
            gap = torch.log((level - self.best).clamp_min(0.0))
            log_ei = torch.logaddexp(log_ei, gap.expand_as(log_ei))
        return torch.logsumexp(log_ei, dim=-1) - math.log(log_ei.shape[-1])


def perturbed_candidates(centre: np.ndarray, box: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """TuRBO's candidates: uniform points of ``box`` of which each coordinate is kept (else the
    centre's) with probability min(1, 20/d), at least one per point."""
    d = len(centre)
    points = rng.uniform(box[:, 0], box[:, 1], size=(int(n), d))
    mask = rng.random((int(n), d)) <= min(1.0, 20.0 / d)
    none = ~mask.any(axis=1)
    mask[none, rng.integers(0, d, size=int(none.sum()))] = True
    return np.where(mask, points, centre)


def maximise(
    acq: Any, box: np.ndarray, raw: np.ndarray, n_starts: int, maxiter: int = ACQ_MAXITER
) -> list[tuple[np.ndarray, float]]:
    """Maximise ``acq`` over ``box``: L-BFGS-B from the ``n_starts`` best of ``raw`` (all at once, as
    BoTorch's ``gen_candidates_scipy``). Returns the optima then the raw points, each (x, value), best
    first within each group."""
    # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
    import torch

    # scipy, botorch: seconds to load (see torch above)
    from scipy.optimize import minimize

    with torch.no_grad():
        values = acq(torch.as_tensor(raw, dtype=torch.float64)).numpy()
    values = np.where(np.isfinite(values), values, -np.inf)
    order = np.argsort(-values, kind="stable")
    starts = raw[order[:n_starts]]
    d = raw.shape[1]

    def negative(flat: np.ndarray) -> tuple[float, np.ndarray]:
        xt = torch.as_tensor(flat, dtype=torch.float64).reshape(-1, d).requires_grad_(True)
        value = acq(xt)
        total = value.clamp_min(-1e6).sum()
        (grad,) = torch.autograd.grad(total, xt)
        return -float(total.detach()), -grad.reshape(-1).numpy().astype(float)

    bounds = list(zip(np.tile(box[:, 0], len(starts)), np.tile(box[:, 1], len(starts)), strict=True))
    res = minimize(
        negative,
        starts.reshape(-1),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": int(maxiter)},
    )
    optima = np.clip(np.asarray(res.x, dtype=float).reshape(-1, d), box[:, 0], box[:, 1])
    with torch.no_grad():
        opt_values = acq(torch.as_tensor(optima, dtype=torch.float64)).numpy()
    ranked = [(optima[i], float(opt_values[i])) for i in np.argsort(-opt_values, kind="stable")]
    return ranked + [(raw[i], float(values[i])) for i in order]


# -- the incumbent -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Incumbent:
    """The design with the highest posterior mean: its hash, the step of its first evaluation, its
    posterior mean and standard deviation of f (reward units), and its latent point (unit cube)."""

    design_hash: str
    step: int
    mean: float
    sd: float
    point: np.ndarray


# -- the searcher --------------------------------------------------------------------------------


@dataclass
class _Point:
    u: np.ndarray  # unit-cube latent
    y: float
    design_hash: str
    valid: bool
    step: int  # of the design's first evaluation


class TurboBO(Searcher):
    """The ``glso-turbo`` loop as an ask/tell searcher (module docstring)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        if context.decoder is None:
            raise SearchError("the glso-turbo method needs a latent decoder (a model)", field="model")
        self.decoder: LatentDecoder = context.decoder
        self.opts = TurboOptions.from_dict(context.options)
        self.dim = int(self.decoder.latent_dim)
        self.bound = float(self.opts.bound)
        self.global_bounds = np.tile([-self.bound, self.bound], (self.dim, 1)).astype(float)
        self.tr = TrustRegion(self.opts.tr_length)
        self.points: list[_Point] = []
        self.first_step: dict[str, int] = {}  # design hash -> step of its first evaluation
        self.evaluations: dict[str, int] = {}  # design hash -> evaluations (first + replicates)
        self.seen: set[str] = set()
        self.gp_state: list[float] | None = None
        self.n_fits = 0
        self.n_post = 0  # counted records after the initial points
        self.best_observed: tuple[float, str, bool] | None = None  # (score, hash, valid)
        self.last_incumbent_step: int | None = None
        self.pending: list[np.ndarray] = []  # latents asked and not told yet (a parallel executor)
        self._decoded: tuple[np.ndarray, Any] | None = None

    # unit cube <-> latent box
    def to_unit(self, z: np.ndarray) -> np.ndarray:
        return (np.asarray(z, dtype=float) + self.bound) / (2.0 * self.bound)

    def to_latent(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(u, dtype=float) * (2.0 * self.bound) - self.bound

    # -- model --------------------------------------------------------------------------------

    def fit(self, full: bool | None = None) -> NoisyGP:
        """The GP of the points so far (a full fit every ``gp_warm``-th fit, or when ``full``)."""
        x = np.stack([p.u for p in self.points])
        y = np.asarray([p.y for p in self.points])
        if full is None:
            full = self.gp_state is None or self.n_fits % self.opts.gp_warm == 0
        rows = None
        if len(x) > self.opts.gp_fit_max:
            centre = x[-1] if self.last_incumbent_step is None else self._point_of(self.last_incumbent_step)
            near = np.argsort(np.sum((x - centre) ** 2, axis=1), kind="stable")
            rows = np.sort(near[: self.opts.gp_fit_max])
        learn = self.opts.noise_model
        if full:
            starts = [default_state(self.dim, learn)] + ([self.gp_state] if self.gp_state else [])
            return fit_noisy_gp(x, y, learn_noise=learn, starts=starts, maxiter=FULL_MAXITER, fit_rows=rows)
        return fit_noisy_gp(
            x, y, learn_noise=learn, starts=[self.gp_state], maxiter=WARM_MAXITER, fit_rows=rows, fit="warm"
        )

    def _point_of(self, step: int) -> np.ndarray:
        for p in self.points:
            if p.step == step:
                return p.u
        return self.points[-1].u

    def incumbent(self, gp: NoisyGP) -> Incumbent:
        """The valid design with the highest posterior mean (any design when none is valid); with
        ``noise_model`` false the one with the best score."""
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        pool = [i for i, p in enumerate(self.points) if p.valid] or list(range(len(self.points)))
        if not self.opts.noise_model and self.best_observed is not None:
            best = [i for i in pool if self.points[i].design_hash == self.best_observed[1]] or pool
            pool = best[:1]
        with torch.no_grad():
            means = gp.train_mean()[pool]  # the GP's points are self.points, in order
            p = self.points[pool[int(torch.argmax(means))]]
            mean, sd = gp.raw_mean(torch.as_tensor(p.u, dtype=torch.float64).unsqueeze(0))
        return Incumbent(
            p.design_hash, self.first_step.get(p.design_hash, p.step), float(mean), float(sd), p.u
        )

    # -- asking -------------------------------------------------------------------------------

    def phase(self, step: int) -> str:
        return "init" if step < self.opts.init else "bo"

    def replicate_due(self) -> bool:
        """Whether the next evaluation after the initial points is a replicate slot: one in every
        1 / ``replicate_share`` (the slot is a BO step when the incumbent has had its replicates)."""
        share = self.opts.replicate_share
        return math.floor(share * (self.n_post + 1)) > math.floor(share * self.n_post)

    def ask(self) -> Candidate:
        from .threads import single_threaded  # torch: seconds to load; only a step needs it

        with single_threaded():
            return self._ask(self.n_asked)

    def add_pending(self, candidate: Candidate, design_hash: str, ask: int | None = None) -> None:
        """A pending evaluation's latent point joins the acquisition's ``X_pending`` (``acquisition``)."""
        super().add_pending(candidate, design_hash, ask)
        if candidate.latent is not None:
            self.pending.append(np.asarray(candidate.latent, dtype=float))

    def _ask(self, step: int) -> Candidate:
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        rng = self.context.rng(step, 0)
        if self.phase(step) == "init" or len(self.points) < 2:
            z = rng.uniform(self.global_bounds[:, 0], self.global_bounds[:, 1])  # as glso draws it
            return self._candidate(z, {"phase": "init" if self.phase(step) == "init" else "random"})
        gp, inc, info = self.model_step()
        if self.replicate_due() and self.evaluations.get(inc.design_hash, 0) < self.opts.replicate_max:
            graph = decode_or_none(self.decoder, self.to_latent(inc.point))

            if graph is not None and record_key(graph, self.context.grammar) == inc.design_hash:
                info["phase"] = "replicate"
                return Candidate(graph, latent=self.to_latent(inc.point), info=info, replicate=True)
        acq, ranked = self.rank_candidates(step, gp, inc)
        info["acq"] = _finite(ranked[0][1])
        if not self.opts.novel_tries:
            return self._candidate(self.to_latent(ranked[0][0]), info)
        for rank, (u, value) in enumerate(ranked[: self.opts.novel_tries]):
            z = self.to_latent(u)
            if self._novel(z):
                info["novel"], info["acq"] = rank, _finite(value)
                return self._candidate(z, info)
        info["novel"] = -1  # the region holds no new design: look in the whole box, and restart it
        tries = self.context.rng(step, 2).uniform(0.0, 1.0, size=(self.opts.novel_tries, self.dim))
        with torch.no_grad():
            values = acq(torch.as_tensor(tries, dtype=torch.float64)).numpy()
        for k in np.argsort(-values, kind="stable"):
            z = self.to_latent(tries[k])
            if self._novel(z):
                info["global"], info["acq"] = int(k), _finite(float(values[k]))
                return self._candidate(z, info)
        return self._candidate(self.to_latent(ranked[0][0]), info)

    def model_step(self) -> tuple[NoisyGP, Incumbent, dict[str, Any]]:
        """The GP fit of a BO step, its incumbent, and what the step's record says about both."""
        gp = self.fit()
        inc = self.incumbent(gp)
        info: dict[str, Any] = {
            "phase": "bo",
            "incumbent_mean": inc.mean,
            "incumbent_sd": inc.sd,
            "incumbent_hash": inc.design_hash,
            "incumbent_step": inc.step,
            "noise_sd": gp.noise_sd,
            "gp_fit": gp.fit,
            "gp_state": gp.state,
        }
        if self.best_observed is not None:
            info["best_observed"], info["best_observed_hash"] = self.best_observed[0], self.best_observed[1]
        if self.opts.trust_region:
            info.update(
                tr=self.tr.length,
                tr_successes=self.tr.successes,
                tr_failures=self.tr.failures,
                tr_restarts=self.tr.restarts,
            )
        return gp, inc, info

    def rank_candidates(self, step: int, gp: NoisyGP, inc: Incumbent) -> tuple[LogNEI, list]:
        """The acquisition of ``step`` and the candidates of its region ranked by it (``maximise``)."""
        box = np.tile([0.0, 1.0], (self.dim, 1))
        if self.opts.trust_region:
            box = self.tr.box(inc.point, gp.lengthscales.numpy())
        raw = perturbed_candidates(inc.point, box, self.opts.raw_samples, self.context.rng(step, 1))
        acq = self.acquisition(gp, step)
        return acq, maximise(acq, box, raw, self.opts.n_starts)

    def acquisition(self, gp: NoisyGP, step: int) -> LogNEI:
        # torch: seconds to load, and glso.search imports this module (TURBO_DEFAULTS)
        import torch

        if not self.opts.noise_model:
            return LogNEI(gp, None, noisy=False, best_f=float(gp.y.max()))
        x = gp.x
        with torch.no_grad():
            mean = gp.train_mean()
        unique = {}
        for i in torch.argsort(-mean, stable=True).tolist():
            unique.setdefault(tuple(self.points[i].u), i)
            if len(unique) >= self.opts.nei_baseline:
                break
        baseline = x[list(unique.values())]
        pending = None
        if self.pending:
            pending = torch.as_tensor(np.stack([self.to_unit(z) for z in self.pending]), dtype=torch.float64)
        seed = int(self.context.rng(step, 3).integers(2**31))
        return LogNEI(gp, baseline, pending, samples=self.opts.mc_samples, seed=seed)

    def _novel(self, z: np.ndarray) -> bool:
        """Whether ``z`` decodes to a design neither evaluated nor out (kept for ``_candidate``)."""
        graph = decode_new(self, self.decoder, z, self.seen)
        if graph is not None:
            self._decoded = (z, graph)
        return graph is not None

    def _candidate(self, z: np.ndarray, info: dict[str, Any]) -> Candidate:
        decoded, self._decoded = self._decoded, None
        return decode_candidate(self.decoder, z, info, decoded=decoded)

    # -- telling ------------------------------------------------------------------------------

    def tell(self, record: Record) -> None:
        if record.latent is None:
            raise SearchError(f"step {record.step} has no latent point; not a glso-turbo record")
        for k, z in enumerate(self.pending):
            if np.array_equal(z, record.latent):
                del self.pending[k]
                break
        info = record.info
        phase = info.get("phase", "init")
        reward = MISSING_REWARD if record.reward is None else float(record.reward)
        self.seen.add(record.design_hash)
        if "gp_state" in info:
            self.gp_state = [float(v) for v in info["gp_state"]]
            self.n_fits += 1
            self.last_incumbent_step = int(info["incumbent_step"])
        if record.counted and phase != "init":
            self.n_post += 1
        if not record.repeat or not self.opts.novel_tries:
            first = self.first_step.setdefault(record.design_hash, record.step)
            self.points.append(
                _Point(self.to_unit(record.latent), reward, record.design_hash, bool(record.valid), first)
            )
        if not record.repeat:
            self.evaluations[record.design_hash] = self.evaluations.get(record.design_hash, 0) + 1
            if record.counted:
                key = (bool(record.valid), reward)
                if self.best_observed is None or key > (self.best_observed[2], self.best_observed[0]):
                    self.best_observed = (reward, record.design_hash, bool(record.valid))
        if phase == "bo" and self.opts.trust_region:
            if info.get("novel") == -1:  # no new design in the region (a repeat or not): restart it
                self.tr = self.tr.restarted(self.opts)
            elif not record.repeat:
                margin = self.opts.tr_margin * float(info.get("noise_sd", 0.0))
                success = reward > float(info["incumbent_mean"]) + margin
                self.tr = self.tr.after(success, self.opts)
        super().tell(record)


def _finite(value: float) -> float | None:
    """A value for a record's JSON ``info``: None for NaN or infinities."""
    return float(value) if math.isfinite(value) else None


def make_searcher(context: SearchContext) -> TurboBO:
    return TurboBO(context)


def final_incumbent(context: SearchContext, records: Sequence[Record]) -> Incumbent | None:
    """The incumbent by posterior mean after ``records`` (a run's stored records), from a full GP fit;
    None before two points. What a report shows beside the run's best score."""
    searcher = TurboBO(context)
    searcher.restore(records)
    if len(searcher.points) < 2:
        return None
    from .threads import single_threaded  # torch: seconds to load

    with single_threaded():
        return searcher.incumbent(searcher.fit(full=True))


__all__ = [
    "Incumbent",
    "LogNEI",
    "NoisyGP",
    "TrustRegion",
    "TurboBO",
    "TurboOptions",
    "final_incumbent",
    "fit_noisy_gp",
    "make_searcher",
    "maximise",
    "perturbed_candidates",
]
