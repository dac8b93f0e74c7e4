"""Expected improvement and the GP on hand examples; the GP against scikit-learn's GLSO setup."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from glso.search.latent_bo import expected_improvement, fit_gp, matern52, matern_kernel, maximize_acquisition


def test_ei_hand_values():
    # a = 1 - 0.5 - 0.01 = 0.49, Z = 0.49: Phi = 0.687933, phi = 0.353812 -> 0.49 * 0.687933 + 0.353812.
    assert expected_improvement(1.0, 1.0, 0.5, 0.01) == pytest.approx(0.690899, abs=1e-5)
    # a = -0.51, sigma = 0.5, Z = -1.02: Phi = 0.153864, phi = 0.237132 -> -0.078471 + 0.118566.
    assert expected_improvement(0.0, 0.5, 0.5, 0.01) == pytest.approx(0.040095, abs=1e-5)
    # No uncertainty: EI = max(a, 0).
    assert expected_improvement(2.0, 0.0, 1.0, 0.01) == pytest.approx(0.99)
    assert expected_improvement(0.0, 0.0, 1.0, 0.01) == pytest.approx(0.0)
    mu, sigma = torch.tensor([1.0, 0.0], dtype=torch.float64), torch.tensor([1.0, 0.5], dtype=torch.float64)
    ei = expected_improvement(mu, sigma, 0.5, 0.01)
    assert ei.numpy() == pytest.approx([0.690899, 0.040095], abs=1e-5)


def test_matern_matches_gpytorch_and_formula():
    x = torch.tensor([[0.0, 0.0], [0.3, -0.4], [2.0, 1.0]], dtype=torch.float64)
    k = matern_kernel(0.7).forward(x, x)
    r = torch.cdist(x, x) / 0.7
    assert torch.allclose(k, matern52(r))
    # r = 0.5 / 0.7: (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)
    r01 = 0.5 / 0.7
    assert float(k[0, 1]) == pytest.approx(
        (1 + math.sqrt(5) * r01 + 5 * r01**2 / 3) * math.exp(-math.sqrt(5) * r01)
    )


def _data():
    rng = np.random.default_rng(1)
    x = rng.uniform(-3, 3, size=(12, 2))
    y = 4.0 + np.sin(x[:, 0]) + 0.5 * np.cos(x[:, 1])
    return x, y


def test_gp_posterior_by_hand():
    x, y = _data()
    gp = fit_gp(x, y, restarts=2, rng=np.random.default_rng(0))
    ys = (y - y.mean()) / y.std()
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) / gp.lengthscale
    k = (1 + math.sqrt(5) * d + 5 * d**2 / 3) * np.exp(-math.sqrt(5) * d) + 1e-3 * np.eye(len(x))
    q = np.array([[0.5, 0.5], [-2.0, 1.0]])
    dq = np.linalg.norm(q[:, None] - x[None], axis=-1) / gp.lengthscale
    kq = (1 + math.sqrt(5) * dq + 5 * dq**2 / 3) * np.exp(-math.sqrt(5) * dq)
    mean = y.mean() + y.std() * kq @ np.linalg.solve(k, ys)
    std = y.std() * np.sqrt(1 - np.einsum("ij,ji->i", kq, np.linalg.solve(k, kq.T)))
    mu, sigma = gp.predict(torch.as_tensor(q))
    assert mu.numpy() == pytest.approx(mean, rel=1e-9)
    assert sigma.numpy() == pytest.approx(std, rel=1e-7)
    lml = -0.5 * ys @ np.linalg.solve(k, ys) - 0.5 * np.linalg.slogdet(k)[1] - 6 * math.log(2 * math.pi)
    assert gp.log_marginal_likelihood == pytest.approx(lml, rel=1e-9)
    # The same GP as a BoTorch SingleTaskGP gives the same posterior (standardised scale).
    post = gp.botorch_model().posterior(torch.as_tensor(q).unsqueeze(-2))
    assert (y.mean() + y.std() * post.mean.reshape(-1)).detach().numpy() == pytest.approx(mean, rel=1e-7)
    assert (y.std() * post.variance.reshape(-1).sqrt()).detach().numpy() == pytest.approx(std, rel=1e-5)


def test_gp_matches_scikit_learn():
    sklearn_gp = pytest.importorskip("sklearn.gaussian_process")
    from sklearn.gaussian_process.kernels import Matern

    x, y = _data()
    reference = sklearn_gp.GaussianProcessRegressor(
        kernel=Matern(length_scale=1.0, nu=2.5),
        alpha=1e-3,
        normalize_y=True,
        n_restarts_optimizer=5,
        random_state=0,
    ).fit(x, y)
    gp = fit_gp(x, y, restarts=5, rng=np.random.default_rng(0))
    assert gp.lengthscale == pytest.approx(reference.kernel_.length_scale, rel=1e-3)
    q = np.array([[0.5, 0.5], [-2.0, 1.0], [2.9, -2.9]])
    mean, std = reference.predict(q, return_std=True)
    mu, sigma = gp.predict(torch.as_tensor(q))
    assert mu.numpy() == pytest.approx(mean, rel=1e-4)
    assert sigma.numpy() == pytest.approx(std, rel=1e-3, abs=1e-6)


def plateau_case() -> tuple[np.ndarray, np.ndarray]:
    """A cluster of close points whose rewards vary (as designs near the incumbent do) among far
    points at the rest reward: 70 points in 28 dimensions."""
    rng = np.random.default_rng(0)
    centre = rng.uniform(-1, 1, 28)
    near = centre + 0.1 * rng.normal(size=(30, 28))
    x = np.vstack([rng.uniform(-3, 3, (40, 28)), near])
    y = np.r_[np.full(40, 4.0), 4.5 + 0.3 * np.sin(6 * (near - centre)).sum(1)]
    return x, y


def test_gp_scan_escapes_the_white_noise_plateau():
    # From length scale 1, scikit-learn's L-BFGS-B jumps to the lower bound and stops on the flat
    # plateau where every point is uncorrelated; the scan finds the real maximum.
    x, y = plateau_case()
    plain = fit_gp(x, y, restarts=0)
    scanned = fit_gp(x, y, restarts=0, scan=32)
    assert plain.lengthscale < 1e-3  # sklearn's optimiser stuck on the plateau
    assert 0.1 < scanned.lengthscale < 1.0
    assert scanned.log_marginal_likelihood > plain.log_marginal_likelihood + 3.0
    # ... and is at least as likely as scikit-learn's fit with its random restarts.
    restarted = fit_gp(x, y, restarts=5, rng=np.random.default_rng(3))
    assert scanned.log_marginal_likelihood >= restarted.log_marginal_likelihood - 1e-6


def test_warm_started_fit_finds_the_full_fits_optimum():
    # gp_warm's fit: one L-BFGS-B run from a nearby length scale (the previous step's), within a
    # factor 4 of it, reaches the optimum of the full fit (scan + restarts) on the same points.
    x, y = plateau_case()
    full = fit_gp(x, y, restarts=5, rng=np.random.default_rng(3), scan=32)
    assert full.fit == "full"
    for factor in (0.5, 1.1, 1.7, 3.0):  # unbounded, L-BFGS-B's first step from 1.7x runs off to 1e-5
        warm = fit_gp(x, y, warm_start=full.lengthscale * factor)
        assert warm.fit == "warm" and warm.lengthscale == pytest.approx(full.lengthscale, rel=1e-4)
        assert warm.log_marginal_likelihood == pytest.approx(full.log_marginal_likelihood, abs=1e-6)
    # the optimum beyond the warm range, or a start on (or near) the plateau: the fit is done in full
    for start in (full.lengthscale * 30, 1e-5, 1e-4, 1e-2):
        fallback = fit_gp(x, y, restarts=5, rng=np.random.default_rng(3), scan=32, warm_start=start)
        assert fallback.fit == "full" and fallback.lengthscale == pytest.approx(full.lengthscale, rel=1e-4)


def test_constant_targets_standardise_like_scikit_learn():
    x = np.array([[0.0], [1.0], [2.0]])
    gp = fit_gp(x, np.full(3, 4.0), restarts=0)
    assert gp.y_std == 1.0 and gp.y_mean == 4.0
    mu, _ = gp.predict(torch.tensor([[0.5]], dtype=torch.float64))
    assert float(mu) == pytest.approx(4.0)


def test_maximize_acquisition_finds_a_known_optimum():
    def acq(x):
        return -((x - torch.tensor([1.0, -0.5], dtype=torch.float64)) ** 2).sum(-1)

    bounds = np.array([[-3.0, 3.0], [-3.0, 3.0]])
    z, value = maximize_acquisition(acq, bounds, np.random.default_rng(0), n_warmup=100, n_starts=3)
    assert z == pytest.approx([1.0, -0.5], abs=1e-5) and value == pytest.approx(0.0, abs=1e-9)
    # Within narrowed bounds the optimum is on the boundary.
    z, _ = maximize_acquisition(acq, np.array([[-3.0, 0.0], [0.0, 3.0]]), np.random.default_rng(0), 100, 3)
    assert z == pytest.approx([0.0, 0.0], abs=1e-6)


def test_gp_likelihood_gradient_matches_autograd(monkeypatch):
    # fit_gp's L-BFGS-B objective uses an analytic derivative in log(length scale); check it against
    # autograd through the Cholesky at length scales from the plateau to the smooth end.
    from scipy.optimize import approx_fprime

    x, y = _data()
    ys = torch.as_tensor((y - y.mean()) / y.std())
    dist = torch.cdist(torch.as_tensor(x), torch.as_tensor(x))

    def autograd_loss(theta: float) -> tuple[float, float]:
        t = torch.tensor(theta, dtype=torch.float64, requires_grad=True)
        k = matern52(dist / torch.exp(t)) + 1e-3 * torch.eye(len(x), dtype=torch.float64)
        chol = torch.linalg.cholesky(k)
        alpha = torch.cholesky_solve(ys.unsqueeze(-1), chol).squeeze(-1)
        loss = 0.5 * ys @ alpha + torch.log(torch.diagonal(chol)).sum() + len(x) * 0.5 * math.log(2 * math.pi)
        loss.backward()
        return float(loss.detach()), float(t.grad)

    import scipy.optimize

    captured = {}
    real = scipy.optimize.minimize

    def spy(fun, x0, **kw):
        captured["fun"] = fun
        return real(fun, x0, **kw)

    monkeypatch.setattr(scipy.optimize, "minimize", spy)
    fit_gp(x, y, restarts=0)  # catch the objective it optimises
    objective = captured["fun"]
    for theta in (-6.0, -2.0, -0.5, 0.0, 0.7, 2.0, 4.0):
        loss, grad = objective(np.array([theta]))
        ref_loss, ref_grad = autograd_loss(theta)
        assert loss == pytest.approx(ref_loss, rel=1e-12, abs=1e-12)
        assert grad == pytest.approx(ref_grad, rel=1e-8, abs=1e-10)
        numeric = approx_fprime(np.array([theta]), lambda t: objective(t)[0], 1e-6)[0]
        assert grad == pytest.approx(numeric, rel=1e-4, abs=1e-6)
