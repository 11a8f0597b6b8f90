"""Property-based checks over random gamma-stabilizing systems and gains (hypothesis)."""

from __future__ import annotations

import torch
from hypothesis import given, strategies as st

from conftest import make_lqr, make_stabilizing_gain, rel_err
from lqrlib import unvec, vec


@st.composite
def landscapes(draw):
    """A random system with n in 1..5, m in 1..3, gamma in [0.3, 0.99] and a gamma-stabilizing K.

    ``rho(sqrt(gamma) A)`` is drawn in [0.2, 1.5]: when the open loop is
    gamma-stable K is a halved random gain, otherwise a perturbation of K*.
    """
    n = draw(st.integers(1, 5), label="n")
    m = draw(st.integers(1, 3), label="m")
    gamma = draw(st.floats(0.3, 0.99), label="gamma")
    rho = draw(st.floats(0.2, 1.5), label="rho")
    seed = draw(st.integers(0, 2**31 - 1), label="seed")
    scale = draw(st.sampled_from([0.1, 0.3, 1.0]), label="scale")
    lqr = make_lqr(n, m, seed, gamma, rho=rho)
    K = make_stabilizing_gain(lqr, seed, scale=scale)
    assert lqr.is_stabilizing(K)
    return lqr, K


def directions(lqr, seed, k=1):
    """``k`` random m x n directions."""
    g = torch.Generator().manual_seed(seed)
    return torch.randn(k, lqr.m, lqr.n, generator=g, dtype=torch.float64)


@given(landscapes())
def test_grad_matches_autograd(case):
    lqr, K = case

    def f(th):
        return lqr.cost(unvec(th, lqr.m, lqr.n))

    g_ad = torch.autograd.functional.jacobian(f, vec(K))
    assert rel_err(vec(lqr.grad(K)), g_ad) < 1e-10


@given(landscapes(), st.sampled_from(["structured", "kronecker"]))
def test_hessian_matches_autograd_for_both_backends(case, backend):
    lqr, K = case

    def f(th):
        return lqr.cost(unvec(th, lqr.m, lqr.n))

    H_ad = torch.autograd.functional.hessian(f, vec(K))
    assert rel_err(lqr.hessian(K, backend), H_ad) < 1e-8


@given(landscapes(), st.integers(0, 1000))
def test_hvp_is_symmetric(case, seed):
    """u' H v == v' H u for the matrix-free hvp (no symmetrization in that path)."""
    lqr, K = case
    u, v = directions(lqr, seed, 2)
    Hu, Hv = lqr.hvp(K, u), lqr.hvp(K, v)
    a, b = float((u * Hv).sum()), float((v * Hu).sum())
    scale = float(u.norm() * v.norm() * lqr.hessian(K).norm())
    assert abs(a - b) <= 1e-10 * scale


@given(landscapes())
def test_hessian_from_hvp_is_symmetric_and_matches(case):
    lqr, K = case
    mn = lqr.m * lqr.n
    cols = vec(lqr.hvp(K, unvec(torch.eye(mn, dtype=torch.float64), lqr.m, lqr.n)))  # row i is H e_i
    assert rel_err(cols, cols.T) < 1e-10
    H = lqr.hessian(K)  # symmetrized by construction; the hvp columns above are not
    assert rel_err(cols, H) < 1e-10


@given(landscapes())
def test_structured_equals_kronecker(case):
    lqr, K = case
    s, k = lqr.at(K, "structured"), lqr.at(K, "kronecker")
    for name in ("P", "Sigma", "cost", "grad", "gauss_newton", "transition_term", "hessian"):
        assert rel_err(getattr(s, name), getattr(k, name)) < 1e-10, name
    v = directions(lqr, 0)[0]
    assert rel_err(s.hvp(v), k.hvp(v)) < 1e-10


@given(landscapes())
def test_value_and_covariance_psd_and_cost_positive(case):
    """P >= Q + K'RK >= 0, Sigma >= S0 + gamma/(1-gamma) Sigma_w >= 0 (Loewner order), J > 0."""
    lqr, K = case
    P, Sigma = lqr.value_matrix(K), lqr.state_covariance(K)
    stage = lqr.Q + K.T @ lqr.R @ K
    for X, lower in ((P, stage), (Sigma, lqr.Sigma_eff)):
        tol = 1e-10 * float(X.norm())
        assert float(torch.linalg.eigvalsh(X).min()) >= -tol
        assert float(torch.linalg.eigvalsh(X - lower).min()) >= -tol
    J = float(lqr.cost(K))
    assert J > 0
    assert J >= float(torch.trace(stage @ lqr.Sigma_eff)) * (1 - 1e-12)


@given(landscapes())
def test_kstar_is_no_worse(case):
    lqr, K = case
    Kstar = lqr.optimal_gain()
    assert lqr.is_stabilizing(Kstar)
    assert float(lqr.cost(Kstar)) <= float(lqr.cost(K)) * (1 + 1e-10)
    assert float(lqr.grad(Kstar).norm()) <= 1e-8 * max(1.0, float(lqr.grad(K).norm()))
