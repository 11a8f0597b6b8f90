"""P, Sigma, the cost, gradient, Gauss-Newton matrix, Lambda, Hessian and hvp.

Closed forms are checked against the equations they solve, against torch
autograd of the cost, against central finite differences, and the two
implementations ("structured", "kronecker") against each other.
"""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np
import pytest
import torch

from conftest import make_lqr, make_stabilizing_gain, rel_err
from lqrlib import LQR, IllConditionedWarning, LQRInputError, structured, unvec, vec
from lqrlib.backends import BACKENDS

# Every pair of levels of (n, m, gamma, rho) appears in some case (an L9
# orthogonal array, rho's third column level folded onto its first): 9 cases
# instead of the full 54-case grid; tests/test_properties.py draws random
# systems (hypothesis) for the breadth in between.
_LEVELS = ([1, 3, 8], [1, 2, 3], [0.5, 0.9, 0.99], [0.9, 1.3])
_L9 = [(0, 0, 0, 0), (0, 1, 1, 1), (0, 2, 2, 0), (1, 0, 1, 0), (1, 1, 2, 0), (1, 2, 0, 1),
       (2, 0, 2, 1), (2, 1, 0, 0), (2, 2, 1, 0)]
GRID = [tuple(levels[i] for levels, i in zip(_LEVELS, row)) for row in _L9]
GRID_IDS = [f"n{n}-m{m}-g{g}-rho{r}" for n, m, g, r in GRID]
SMALL = [c for c in GRID if c[0] <= 3 and c[2] != 0.5]
SMALL_IDS = [f"n{n}-m{m}-g{g}-rho{r}" for n, m, g, r in SMALL]


@lru_cache(maxsize=None)
def case(n, m, gamma, rho):
    """A system (open-loop gamma-stable when rho < 1) and a gain away from K*."""
    seed = 1000 * n + 100 * m + int(100 * gamma) + int(10 * rho)
    lqr = make_lqr(n, m, seed, gamma, rho=rho)
    return lqr, make_stabilizing_gain(lqr, seed)


def cost_fn(lqr, backend):
    return lambda th: lqr.cost(unvec(th, lqr.m, lqr.n), backend=backend)


# -- Eq 8, Eq 18 and the cost ----------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, m, gamma, rho", SMALL + [(8, 2, 0.9, 0.9), (8, 3, 0.99, 1.3)])
def test_value_matrix_and_covariance_solve_their_equations(n, m, gamma, rho, backend):
    lqr, K = case(n, m, gamma, rho)
    P, Sigma = lqr.value_matrix(K, backend), lqr.state_covariance(K, backend)
    Acl = lqr.A - lqr.B @ K
    res8 = P - (lqr.Q + K.T @ lqr.R @ K + gamma * Acl.T @ P @ Acl)
    res18 = Sigma - gamma * Acl @ Sigma @ Acl.T - (lqr.Sigma0 + gamma / (1 - gamma) * lqr.Sigma_w)
    assert float(res8.norm()) <= 1e-11 * float(P.norm())
    assert float(res18.norm()) <= 1e-11 * float(Sigma.norm())
    assert rel_err(P, P.T) < 1e-13 and rel_err(Sigma, Sigma.T) < 1e-13
    torch.testing.assert_close(lqr.closed_loop(K), Acl)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, m, gamma, rho", SMALL)
def test_cost_identities(n, m, gamma, rho, backend):
    """J = tr(P S0) + gamma/(1-gamma) tr(P Sigma_w) = tr((Q + K'RK) Sigma)."""
    lqr, K = case(n, m, gamma, rho)
    P, Sigma = lqr.value_matrix(K, backend), lqr.state_covariance(K, backend)
    J = float(lqr.cost(K, backend))
    by_P = float(torch.trace(P @ lqr.Sigma0) + gamma / (1 - gamma) * torch.trace(P @ lqr.Sigma_w))
    by_Sigma = float(torch.trace((lqr.Q + K.T @ lqr.R @ K) @ Sigma))
    assert J == pytest.approx(by_P, rel=1e-12)
    assert J == pytest.approx(by_Sigma, rel=1e-11)
    assert lqr.cost(K, backend).dim() == 0


def test_cost_against_discounted_series():
    """J equals the discounted sum of expected stage costs, E x_t x_t' propagated by hand."""
    lqr, K = case(3, 2, 0.9, 0.9)
    Acl = lqr.A - lqr.B @ K
    W = lqr.Q + K.T @ lqr.R @ K
    X, total = lqr.Sigma0.clone(), 0.0
    for t in range(2000):
        total += lqr.gamma**t * float(torch.trace(W @ X))
        X = Acl @ X @ Acl.T + lqr.Sigma_w
    assert float(lqr.cost(K)) == pytest.approx(total, rel=1e-10)


def test_gain_as_vec_or_matrix_and_cache_keys():
    lqr, K = case(3, 2, 0.9, 0.9)
    K2 = make_stabilizing_gain(lqr, seed=99)
    J1, J2 = float(lqr.cost(K)), float(lqr.cost(K2))
    assert J1 != J2
    assert float(lqr.cost(vec(K))) == J1
    assert float(lqr.cost(K.numpy())) == J1
    torch.testing.assert_close(lqr.hessian(vec(K)), lqr.hessian(K), rtol=0, atol=0)
    # alternating gains and methods must not return stale cached values
    assert float(lqr.cost(K2, "kronecker")) == pytest.approx(J2, rel=1e-12)
    assert float(lqr.cost(K)) == J1


# -- gradient and Hessian against autograd -----------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, m, gamma, rho", GRID, ids=GRID_IDS)
def test_grad_and_hessian_against_autograd(n, m, gamma, rho, backend):
    lqr, K = case(n, m, gamma, rho)
    th = vec(K).clone()
    f = cost_fn(lqr, backend)
    g_ad = torch.autograd.functional.jacobian(f, th)
    H_ad = torch.autograd.functional.hessian(f, th)
    assert rel_err(vec(lqr.grad(K, backend)), g_ad) < 1e-10
    assert rel_err(lqr.hessian(K, backend), H_ad) < 1e-10
    # Gauss-Newton alone is not the Hessian away from the optimum
    assert rel_err(lqr.gauss_newton(K, backend), H_ad) > 1e-2


def test_autograd_through_gain_with_grad():
    """lqr.cost(K) with K.requires_grad: backward gives Eq 16 (and bypasses the cache)."""
    lqr, K = case(3, 2, 0.9, 1.3)
    lqr.cost(K)  # fill the cache with a detached point
    Kg = K.clone().requires_grad_()
    J = lqr.cost(Kg)
    (gK,) = torch.autograd.grad(J, Kg)
    assert rel_err(gK, lqr.grad(K)) < 1e-10  # both m x n


# -- against central finite differences ------------------------------------------

FD_GRID = [c for c in GRID if c[0] in (1, 8) or c[1] == 2]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, m, gamma, rho", FD_GRID)
def test_grad_and_hessian_against_finite_differences(n, m, gamma, rho, backend):
    """Central differences, step 1e-5: of the cost for the gradient, of the gradient for the Hessian.

    The truncation error is O(h^2) (measured about 1e-7 relative at worst on this grid).
    """
    lqr, K = case(n, m, gamma, rho)
    th, h = vec(K).clone(), 1e-5
    eye = torch.eye(m * n, dtype=th.dtype)
    g_fd = torch.stack([(lqr.cost(th + h * e, backend) - lqr.cost(th - h * e, backend)) / (2 * h) for e in eye])
    H_fd = torch.stack([vec(lqr.grad(th + h * e, backend) - lqr.grad(th - h * e, backend)) / (2 * h) for e in eye])
    assert rel_err(vec(lqr.grad(K, backend)), g_fd) < 1e-6
    assert rel_err(lqr.hessian(K, backend), H_fd) < 1e-6


# -- pieces of the Hessian ---------------------------------------------------------


@pytest.mark.parametrize("n, m, gamma, rho", SMALL)
def test_gradient_gauss_newton_and_residual_formulas(n, m, gamma, rho):
    lqr, K = case(n, m, gamma, rho)
    P, Sigma = lqr.value_matrix(K), lqr.state_covariance(K)
    E = lqr.R @ K - gamma * lqr.B.T @ P @ (lqr.A - lqr.B @ K)
    torch.testing.assert_close(lqr.residual(K), E, rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(lqr.natural_direction(K), -2 * E, rtol=1e-12, atol=1e-14)  # a descent direction
    torch.testing.assert_close(lqr.grad(K), 2 * E @ Sigma, rtol=1e-12, atol=1e-14)
    G = lqr.R + gamma * lqr.B.T @ P @ lqr.B
    GN = lqr.gauss_newton(K)
    torch.testing.assert_close(GN, 2 * torch.kron(Sigma, G), rtol=1e-12, atol=1e-14)
    assert float(torch.linalg.eigvalsh(GN).min()) > 0  # Sigma > 0 and G > 0
    H = lqr.hessian(K)
    torch.testing.assert_close(H, GN + gamma * lqr.transition_term(K), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n, m, gamma, rho", GRID, ids=GRID_IDS)
def test_structured_equals_kronecker(n, m, gamma, rho):
    lqr, K = case(n, m, gamma, rho)
    s, k = lqr.at(K, "structured"), lqr.at(K, "kronecker")
    for name in ("P", "Sigma", "cost", "grad", "gauss_newton", "transition_term", "hessian"):
        assert rel_err(getattr(s, name), getattr(k, name)) < 1e-10, name


@pytest.mark.parametrize("n, m, gamma, rho", GRID, ids=GRID_IDS)
def test_eigenbasis_lambda_against_directional_solves(n, m, gamma, rho):
    lqr, K = case(n, m, gamma, rho)
    pt = lqr.at(K)
    by_dirs = structured._transition_by_directions(pt.stein, lqr.B, pt.Acl, pt.Sigma, pt.E, lqr.gamma)
    eig = structured.transition_term(pt.stein, lqr.B, pt.Acl, pt.Sigma, pt.E, lqr.gamma)
    assert rel_err(eig, by_dirs) < 1e-10
    assert rel_err(pt.transition_term, by_dirs) < 1e-10


class _Spy:
    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.fn(*args, **kwargs)


@pytest.mark.parametrize("n, m, gamma, rho", [(3, 2, 0.9, 0.9), (8, 3, 0.99, 1.3), (1, 1, 0.5, 0.9)])
def test_fallback_path_taken_and_correct(n, m, gamma, rho, monkeypatch):
    lqr, K = case(n, m, gamma, rho)
    pt = lqr.at(K)
    spy = _Spy(structured._transition_by_directions)
    monkeypatch.setattr(structured, "_transition_by_directions", spy)
    eig = structured.transition_term(pt.stein, lqr.B, pt.Acl, pt.Sigma, pt.E, lqr.gamma)
    assert spy.calls == 0
    fb = structured.transition_term(pt.stein, lqr.B, pt.Acl, pt.Sigma, pt.E, lqr.gamma, cond_max=0)
    assert spy.calls == 1
    ref = lqr.transition_term(K, "kronecker")
    assert rel_err(fb, ref) < 1e-10
    assert rel_err(eig, ref) < 1e-10


@pytest.mark.parametrize("split", [0.0, 1e-3])
def test_defective_closed_loop_uses_fallback(split, monkeypatch):
    """A Jordan block (split = 0) has no eigenbasis, a nearly split one (cond(V) ~ 1e9) a
    useless one; Lambda must still match kronecker and autograd."""
    n, m, gamma = 4, 2, 0.9
    A = 0.6 * torch.eye(n, dtype=torch.float64) + torch.diag(torch.ones(n - 1, dtype=torch.float64), 1)
    A = A + split * torch.diag(torch.arange(n, dtype=torch.float64))
    B = torch.randn(n, m, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    eye = torch.eye(n, dtype=torch.float64)
    lqr = LQR(A, B, eye, torch.eye(m, dtype=torch.float64), eye, 0.5 * eye, gamma)
    K = torch.zeros(m, n, dtype=torch.float64)  # Acl = A, defective
    spy = _Spy(structured._transition_by_directions)
    monkeypatch.setattr(structured, "_transition_by_directions", spy)
    Lam = lqr.transition_term(K)
    assert spy.calls == 1
    assert float(Lam.norm()) > 1e-3  # K = 0 is far from K*
    assert rel_err(Lam, lqr.transition_term(K, "kronecker")) < 1e-10
    H_ad = torch.autograd.functional.hessian(cost_fn(lqr, "structured"), vec(K))
    assert rel_err(lqr.hessian(K), H_ad) < 1e-10


def test_repeated_eigenvalues():
    """Acl = 0.5 I (repeated, diagonalizable): the eigenbasis path is taken and is exact."""
    n, m, gamma = 3, 2, 0.9
    eye = torch.eye(n, dtype=torch.float64)
    lqr = LQR(0.5 * eye, eye[:, :m], eye, torch.eye(m, dtype=torch.float64), eye, 0.2 * eye, gamma)
    K = torch.zeros(m, n, dtype=torch.float64)
    H_ad = torch.autograd.functional.hessian(cost_fn(lqr, "structured"), vec(K))
    assert rel_err(lqr.hessian(K), H_ad) < 1e-10
    assert rel_err(lqr.transition_term(K), lqr.transition_term(K, "kronecker")) < 1e-10


# -- Hessian-vector products --------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, m, gamma, rho", SMALL + [(8, 3, 0.9, 0.9)])
def test_hvp_against_hessian(n, m, gamma, rho, backend):
    lqr, K = case(n, m, gamma, rho)
    H = lqr.hessian(K, backend)
    gen = torch.Generator().manual_seed(7)
    v = torch.randn(m * n, generator=gen, dtype=torch.float64)
    Vb = torch.randn(2, 3, m, n, generator=gen, dtype=torch.float64)
    # an m x n direction: vec(hvp(V)) = H vec(V), the Hessian in vec order
    out = lqr.hvp(K, unvec(v, m, n), backend)
    assert out.shape == (m, n)
    assert rel_err(vec(out), H @ v) < 1e-10
    # batched matrices
    out = lqr.hvp(K, Vb, backend)
    assert out.shape == (2, 3, m, n)
    assert rel_err(out, unvec(vec(Vb) @ H.T, m, n)) < 1e-10
    # numpy directions are accepted; a vec-shaped one is refused (one convention: K-space is m x n)
    assert rel_err(vec(lqr.hvp(K, unvec(v, m, n).numpy(), backend)), H @ v) < 1e-10
    with pytest.raises(LQRInputError, match=r"V must have shape"):
        lqr.hvp(K, v, backend)


@pytest.mark.parametrize("n, m, gamma, rho", [(3, 2, 0.9, 0.9), (8, 1, 0.99, 1.3)])
def test_hvp_against_autograd_double_backward(n, m, gamma, rho):
    lqr, K = case(n, m, gamma, rho)
    v = torch.randn(m * n, generator=torch.Generator().manual_seed(8), dtype=torch.float64)
    _, Hv = torch.autograd.functional.hvp(cost_fn(lqr, "structured"), vec(K), v)
    assert rel_err(vec(lqr.hvp(K, unvec(v, m, n))), Hv) < 1e-10


# -- dtypes and devices ---------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_float32_system_keeps_float32(backend):
    lqr64 = make_lqr(4, 2, 5, 0.9, rho=0.8)
    lqr = make_lqr(4, 2, 5, 0.9, rho=0.8, dtype=torch.float32)
    assert lqr.dtype == torch.float32 and lqr.A.dtype == torch.float32
    K = torch.full((2, 4), 0.05, dtype=torch.float32)
    K64 = K.double()
    V = torch.ones(2, 4)
    for name in ("value_matrix", "state_covariance", "cost", "residual", "grad", "gauss_newton",
                 "transition_term", "hessian"):
        out = getattr(lqr, name)(K, backend)
        assert out.dtype == torch.float32, name
        assert rel_err(out, getattr(lqr64, name)(K64, backend)) < 1e-3, name
    assert lqr.hvp(K, V, backend).dtype == torch.float32
    # a float64 gain is computed in the system's dtype
    assert lqr.grad(K64, backend).dtype == torch.float32
    Kstar = lqr.optimal_gain()
    assert Kstar.dtype == torch.float32
    assert rel_err(Kstar, lqr64.optimal_gain()) < 1e-4


def test_float32_rank_deficient_covariance_accepted():
    """float32 rounding of a PSD (rank-1) Sigma_w must not be mistaken for indefiniteness."""
    b = torch.randn(6, 1, generator=torch.Generator().manual_seed(0))
    eye = torch.eye(6)
    lqr = LQR(0.5 * eye, torch.ones(6, 1), eye, torch.eye(1), eye, b @ b.T, 0.9)
    assert lqr.dtype == torch.float32
    assert float(lqr.cost(torch.zeros(1, 6))) > 0


def test_numpy_inputs_give_float64():
    lqr_t = make_lqr(3, 2, 6, 0.9)
    arrays = [x.numpy().astype(np.float32) for x in (lqr_t.A, lqr_t.B, lqr_t.Q, lqr_t.R)]
    lqr = LQR(*arrays, np.eye(3), np.zeros((3, 3)), 0.9)
    assert lqr.dtype == torch.float64 and lqr.device.type == "cpu"
    K = np.zeros((2, 3))
    assert lqr.cost(K).dtype == torch.float64
    assert lqr.hessian(K).dtype == torch.float64
    assert isinstance(lqr.grad(K), torch.Tensor) and lqr.grad(K).dtype == torch.float64
    # plain nested lists work as well
    lqr_l = LQR([[0.5]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], [[0.0]], 0.9)
    assert lqr_l.dtype == torch.float64
    # J = tr(P) with P = 1 / (1 - 0.9 * 0.25) for K = 0
    assert float(lqr_l.cost([[0.0]])) == pytest.approx(1 / (1 - 0.9 * 0.25), rel=1e-14)


def _slow_pair(margin, delta, seed, gamma=0.9):
    """A nearly defective slow pair: eigenvalues (1 - margin) / sqrt(gamma) - delta and (1 - margin) / sqrt(gamma)."""
    rng = np.random.default_rng(seed)
    S, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    lam = (1 - margin) / np.sqrt(gamma)
    A = S @ np.array([[lam - delta, 0.3, 0.0], [0.0, lam, 0.0], [0.0, 0.0, 0.5]]) @ S.T
    eye = np.eye(3)
    return LQR(A, rng.standard_normal((3, 1)), eye, np.eye(1), eye, eye, gamma)


@pytest.mark.parametrize("margin, delta", [(1e-3, 1e-2), (1e-4, 3e-4), (1e-5, 1e-4), (1e-6, 3e-4)])
@pytest.mark.parametrize("seed", [0, 1])
def test_hessian_times_v_agrees_with_hvp_or_warns(margin, delta, seed):
    # H @ v (the assembled Lambda, eigenbasis or directions) and hvp(v) (two Stein solves) answer
    # the same question; on the Hessian's own scale they agree to the contract's 1e-6, or lqrlib warns
    lqr = _slow_pair(margin, delta, seed)
    V = torch.tensor([[1.0, -0.5, 0.25]], dtype=torch.float64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pt = lqr.at(torch.zeros(1, 3, dtype=torch.float64))
        Hv = unvec(pt.hessian @ vec(V), 1, 3)
        hv = pt.hvp(V)
        path = structured.lambda_path(pt)
    warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
    scale = 2 * float(torch.linalg.matrix_norm(pt.Sigma, 2) * torch.linalg.matrix_norm(pt.G, 2)) + lqr.gamma * float(
        torch.linalg.matrix_norm(pt.transition_term, 2)
    )
    gap = float((Hv - hv).norm()) / (scale * float(V.norm()))
    assert gap <= 1e-6 or warned
    if path == "directions":  # the same solves: agreement to rounding
        assert gap <= 1e-10
