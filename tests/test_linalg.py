"""vec/unvec, commutation, kron and the Stein solves of lqrlib.linalg."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import torch

from lqrlib import LQRInputError, NotStabilizingError
from lqrlib.linalg import (
    SteinSolver,
    commutation,
    kron,
    solve_stein,
    spectral_radius,
    unvec,
    vec,
)

SHAPES = [(1, 1), (1, 4), (3, 1), (2, 3), (3, 2), (4, 4)]


def randn(*shape, seed=0):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def stable(n, rho, seed=0):
    """Random n x n matrix with spectral radius ``rho``."""
    A = randn(n, n, seed=seed)
    return A * (rho / float(torch.linalg.eigvals(A).abs().max()))


def rel(a, b):
    return float(torch.linalg.norm((a - b).flatten()) / torch.linalg.norm(b.flatten()))


# -- vec / unvec ---------------------------------------------------------------


@pytest.mark.parametrize("m, n", SHAPES)
def test_vec_stacks_columns(m, n):
    X = randn(m, n, seed=m * 10 + n)
    v = vec(X)
    assert v.shape == (m * n,)
    for i in range(m):
        for j in range(n):
            assert v[i + j * m] == X[i, j]
    np.testing.assert_array_equal(v.numpy(), X.numpy().flatten(order="F"))


@pytest.mark.parametrize("m, n", SHAPES)
def test_unvec_inverts_vec_batched(m, n):
    X = randn(2, 3, m, n, seed=1)
    v = vec(X)
    assert v.shape == (2, 3, m * n)
    for b in range(2):
        torch.testing.assert_close(v[b, 1], vec(X[b, 1]), rtol=0, atol=0)
    torch.testing.assert_close(unvec(v, m, n), X, rtol=0, atol=0)
    theta = randn(m * n, seed=2)
    torch.testing.assert_close(vec(unvec(theta, m, n)), theta, rtol=0, atol=0)


@pytest.mark.parametrize("p, q, r, s", [(2, 3, 3, 4), (1, 1, 1, 1), (4, 2, 2, 1), (3, 3, 3, 3)])
def test_vec_of_product(p, q, r, s):
    """vec(A X B) = (B' kron A) vec(X)."""
    A, X, B = randn(p, q, seed=3), randn(q, r, seed=4), randn(r, s, seed=5)
    torch.testing.assert_close(vec(A @ X @ B), kron(B.T, A) @ vec(X), rtol=1e-13, atol=1e-13)


def test_vec_unvec_reject_bad_shapes():
    with pytest.raises(LQRInputError, match=r"X must have at least 2 dimensions, got shape \(3,\)"):
        vec(torch.zeros(3))
    with pytest.raises(LQRInputError, match=r"theta must have last dimension m\*n = 6, got shape \(5,\)"):
        unvec(torch.zeros(5), 2, 3)


# -- commutation and kron ------------------------------------------------------


@pytest.mark.parametrize("m, n", SHAPES)
def test_commutation_transposes(m, n):
    Kmn = commutation(m, n)
    X = randn(m, n, seed=6)
    torch.testing.assert_close(Kmn @ vec(X), vec(X.T), rtol=0, atol=0)
    # a permutation: orthogonal, inverse K_nm, 0/1 entries with one 1 per row
    torch.testing.assert_close(Kmn.T, commutation(n, m), rtol=0, atol=0)
    torch.testing.assert_close(commutation(n, m) @ Kmn, torch.eye(m * n, dtype=Kmn.dtype), rtol=0, atol=0)
    assert bool(((Kmn == 0) | (Kmn == 1)).all()) and bool((Kmn.sum(0) == 1).all())


def test_commutation_kron_swap():
    """K_rp (A kron B) K_qs = B kron A for A p x q, B r x s (Magnus and Neudecker)."""
    A, B = randn(2, 3, seed=7), randn(4, 1, seed=8)
    lhs = commutation(4, 2) @ kron(A, B) @ commutation(3, 1)
    torch.testing.assert_close(lhs, kron(B, A), rtol=0, atol=0)


def test_commutation_dtype_device():
    K = commutation(2, 3, dtype=torch.float32)
    assert K.dtype == torch.float32 and K.device.type == "cpu"


@pytest.mark.parametrize("sx, sy", [((2, 3), (4, 5)), ((1, 1), (3, 3)), ((3, 1), (1, 2)), ((4, 4), (2, 2))])
def test_kron_matches_torch_and_numpy(sx, sy):
    X, Y = randn(*sx, seed=9), randn(*sy, seed=10)
    out = kron(X, Y)
    torch.testing.assert_close(out, torch.kron(X, Y), rtol=0, atol=0)
    np.testing.assert_array_equal(out.numpy(), np.kron(X.numpy(), Y.numpy()))


def test_kron_transposed_views():
    x, Y = randn(3, 1, seed=11), randn(2, 2, seed=12)
    np.testing.assert_array_equal(kron(x.mT, Y.mT).numpy(), np.kron(x.numpy().T, Y.numpy().T))


def test_spectral_radius_matches_numpy():
    A = randn(6, 6, seed=13)
    assert spectral_radius(A) == pytest.approx(np.abs(np.linalg.eigvals(A.numpy())).max(), rel=1e-12)


# -- Stein solves --------------------------------------------------------------


def rhs(n, seed, batch=()):
    M = randn(*batch, n, n, seed=seed)
    return M @ M.mT + torch.eye(n, dtype=M.dtype)


@pytest.mark.parametrize("n", [1, 2, 5, 8])
@pytest.mark.parametrize("gamma, rho", [(0.5, 0.9), (0.9, 0.99), (0.99, 0.999)])
def test_stein_residuals(n, gamma, rho):
    """X - gamma A X A' = C and X - gamma A' X A = C, for rho(sqrt(gamma) A) = rho."""
    A = stable(n, rho / math.sqrt(gamma), seed=n)
    C = rhs(n, seed=n + 1)
    X = solve_stein(A, C, gamma)
    Y = solve_stein(A, C, gamma, adjoint=True)
    scale = float(torch.linalg.norm(X))
    assert float(torch.linalg.norm(X - gamma * A @ X @ A.T - C)) <= 1e-12 * scale
    scale = float(torch.linalg.norm(Y))
    assert float(torch.linalg.norm(Y - gamma * A.T @ Y @ A - C)) <= 1e-12 * scale


@pytest.mark.parametrize("n", [1, 3, 6])
@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_stein_against_scipy_and_kronecker(n, gamma):
    A = stable(n, 0.95 / math.sqrt(gamma), seed=20 + n)
    C = rhs(n, seed=21)
    s = math.sqrt(gamma)
    ref = torch.as_tensor(scipy.linalg.solve_discrete_lyapunov(s * A.numpy(), C.numpy()))
    ref_adj = torch.as_tensor(scipy.linalg.solve_discrete_lyapunov(s * A.numpy().T, C.numpy()))
    assert rel(solve_stein(A, C, gamma), ref) < 1e-11
    assert rel(solve_stein(A, C, gamma, adjoint=True), ref_adj) < 1e-11
    assert rel(solve_stein(A, C, gamma, algorithm="kronecker"), ref) < 1e-11
    assert rel(solve_stein(A, C, gamma, adjoint=True, algorithm="kronecker"), ref_adj) < 1e-11


def test_stein_non_normal_contraction():
    """Large norm, spectral radius < 1: doubling must not stop on the norm of A itself."""
    A = torch.tensor([[0.5, 50.0], [0.0, 0.6]], dtype=torch.float64)
    C = torch.eye(2, dtype=torch.float64)
    X = solve_stein(A, C, 0.9)
    assert float(torch.linalg.norm(X - 0.9 * A @ X @ A.T - C)) <= 1e-11 * float(torch.linalg.norm(X))
    assert rel(X, solve_stein(A, C, 0.9, algorithm="kronecker")) < 1e-11


def test_stein_batched_rhs():
    n, gamma = 4, 0.9
    A = stable(n, 0.9, seed=30)
    C = rhs(n, seed=31, batch=(2, 3))
    solver = SteinSolver(A, gamma)
    X, Y = solver.solve(C), solver.solve_adjoint(C)
    assert X.shape == Y.shape == (2, 3, n, n)
    for i in range(2):
        for j in range(3):
            assert rel(X[i, j], solve_stein(A, C[i, j], gamma, algorithm="kronecker")) < 1e-12
            assert rel(Y[i, j], solve_stein(A, C[i, j], gamma, adjoint=True, algorithm="kronecker")) < 1e-12
    # the Kronecker solve broadcasts over the batch as well
    assert rel(solve_stein(A, C, gamma, algorithm="kronecker"), X) < 1e-12
    # non-symmetric right-hand sides are fine: the equation is linear
    N = randn(n, n, seed=32)
    Z = solver.solve(N)
    assert float(torch.linalg.norm(Z - gamma * A @ Z @ A.T - N)) <= 1e-12 * float(torch.linalg.norm(Z))


def test_stein_differentiable():
    """Autograd through the doubling solve matches finite differences (gradcheck)."""
    A = stable(3, 0.8, seed=40).requires_grad_()
    C = rhs(3, seed=41).requires_grad_()
    assert torch.autograd.gradcheck(lambda A, C: solve_stein(A, C, 0.9), (A, C))
    assert torch.autograd.gradgradcheck(lambda A, C: solve_stein(A, C, 0.9, adjoint=True), (A, C))


@pytest.mark.parametrize("rho", [1.0, 1.0 + 1e-9, 1.5, 100.0])
def test_stein_rejects_non_contraction(rho):
    n, gamma = 3, 0.9
    if rho == 1.0:  # an orthogonal matrix: |eigenvalues| = 1 exactly, powers never decay
        Qm, _ = torch.linalg.qr(randn(n, n, seed=50))
        A = Qm / math.sqrt(gamma)
    else:
        A = stable(n, rho / math.sqrt(gamma), seed=51)
    C = rhs(n, seed=52)
    with pytest.raises(NotStabilizingError, match=r"sqrt\(gamma\) A is not a contraction.*expected below 1"):
        solve_stein(A, C, gamma)
    with pytest.raises(NotStabilizingError, match="not a contraction"):
        SteinSolver(A, gamma)
    with pytest.raises(ValueError):  # NotStabilizingError is a ValueError
        solve_stein(A, C, gamma, adjoint=True)


def test_stein_and_commutation_reject_bad_input():
    A = 0.5 * torch.eye(3, dtype=torch.float64)
    C = torch.eye(3, dtype=torch.float64)
    with pytest.raises(LQRInputError, match="A must be a square 2-D tensor"):
        solve_stein(torch.ones(3, 2, dtype=torch.float64), C, 0.9)
    with pytest.raises(LQRInputError, match="gamma must lie in"):
        solve_stein(A, C, 1.5)
    with pytest.raises(LQRInputError, match=r"C must have shape \(\.\.\., 3, 3\)"):
        solve_stein(A, torch.eye(2, dtype=torch.float64), 0.9)
    with pytest.raises(LQRInputError, match="C contains NaN"):
        solve_stein(A, torch.full((3, 3), float("nan"), dtype=torch.float64), 0.9, algorithm="kronecker")
    with pytest.raises(LQRInputError, match="A contains NaN"):
        SteinSolver(torch.full((3, 3), float("inf"), dtype=torch.float64), 0.9)
    with pytest.raises(LQRInputError, match="m must be a positive integer"):
        commutation(0, 3)


@pytest.mark.parametrize("n", [1, 2, 4])
@pytest.mark.parametrize("adjoint", [False, True])
def test_schur_path_solves_every_order(n, adjoint):
    # n = 1 included: the flipped Schur factors of a 1 x 1 matrix are a negative-stride view
    g = torch.Generator().manual_seed(n)
    A = 0.3 * torch.randn(n, n, generator=g, dtype=torch.float64)
    C = torch.eye(n, dtype=torch.float64)
    X = SteinSolver(A, 0.9, algorithm="schur")._solve(C, adjoint)
    At = A.mT if adjoint else A
    assert float((X - 0.9 * At @ X @ At.mT - C).norm()) < 1e-14 * float(X.norm())
