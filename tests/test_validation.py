"""Bad input raises a ValueError subclass that names the argument and the expectation.

Nothing returns NaN: every function either raises or returns finite values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lqrlib import LQR, LQRInputError, NoStabilizingGainError, NotStabilizingError, RiccatiAccuracyError, kronecker
from lqrlib.riccati import optimal_gain, value_iteration

N, M = 3, 2


def good():
    g = np.random.default_rng(0)
    A = 0.3 * g.standard_normal((N, N))
    B = g.standard_normal((N, M))
    return dict(A=A, B=B, Q=np.eye(N), R=np.eye(M), Sigma0=np.eye(N), Sigma_w=0.5 * np.eye(N), gamma=0.9)


def build(**over):
    kw = good()
    kw.update(over)
    return LQR(**kw)


def test_errors_are_value_errors():
    assert issubclass(LQRInputError, ValueError)
    assert issubclass(NotStabilizingError, LQRInputError)
    assert issubclass(NoStabilizingGainError, LQRInputError)


# -- shapes ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, value, pattern",
    [
        ("A", np.eye(N)[:, :2], r"A must have shape \(3, 3\), got \(3, 2\)"),
        ("A", np.ones(N), r"A must be a 2-D matrix, got shape \(3,\)"),
        ("B", np.ones((N + 1, M)), r"B must have shape \(3, \*\), got \(4, 2\)"),
        ("B", np.ones((N, 0)), r"A and B must be non-empty"),
        ("Q", np.eye(N + 1), r"Q must have shape \(3, 3\), got \(4, 4\)"),
        ("Q", np.eye(M), r"Q must have shape \(3, 3\), got \(2, 2\)"),
        ("R", np.eye(N), r"R must have shape \(2, 2\), got \(3, 3\)"),
        ("R", np.ones((M, 1)), r"R must have shape \(2, 2\), got \(2, 1\)"),
        ("Sigma0", np.eye(N - 1), r"Sigma0 must have shape \(3, 3\), got \(2, 2\)"),
        ("Sigma_w", np.eye(N + 2), r"Sigma_w must have shape \(3, 3\), got \(5, 5\)"),
        ("Sigma0", np.ones((1, N, N)), r"Sigma0 must be a 2-D matrix, got shape \(1, 3, 3\)"),
    ],
)
def test_mismatched_shapes(name, value, pattern):
    with pytest.raises(LQRInputError, match=pattern):
        build(**{name: value})


@pytest.mark.parametrize(
    "K, pattern",
    [
        (np.zeros((N, M)), r"K must have shape \(2, 3\), got \(3, 2\)"),
        (np.zeros(M * N + 1), r"K must have shape \(2, 3\), got \(7,\)"),
        (np.zeros((1, M, N)), r"K must have shape \(2, 3\), got \(1, 2, 3\)"),
        (np.zeros(()), r"K must have shape \(2, 3\), got \(\)"),
    ],
)
def test_wrong_gain_shape(K, pattern):
    lqr = build()
    for fn in (lqr.cost, lqr.grad, lqr.hessian, lqr.value_matrix, lqr.is_stabilizing):
        with pytest.raises(LQRInputError, match=pattern):
            fn(K)


def test_wrong_direction_shape():
    lqr = build()
    with pytest.raises(LQRInputError, match=r"V must have shape \(\.\.\., 2, 3\) .*got \(3, 2\)"):
        lqr.hvp(np.zeros((M, N)), np.zeros((N, M)))
    with pytest.raises(LQRInputError, match=r"V must have shape \(\.\.\., 2, 3\) .*got \(6,\)"):
        lqr.hvp(np.zeros((M, N)), np.zeros(M * N))  # vec-shaped: K-space directions are m x n
    with pytest.raises(LQRInputError, match="V contains NaN or inf"):
        lqr.hvp(np.zeros((M, N)), np.full((M, N), np.nan))


# -- symmetry and definiteness -----------------------------------------------------


def asym(n):
    X = np.eye(n)
    X[0, -1] += 0.1
    return X


@pytest.mark.parametrize("name", ["Q", "R", "Sigma0", "Sigma_w"])
def test_not_symmetric(name):
    n = M if name == "R" else N
    with pytest.raises(LQRInputError, match=rf"{name} must be symmetric; max \|{name} - {name}'\| = 0\.1"):
        build(**{name: asym(n)})


def test_tiny_asymmetry_is_accepted_and_changes_nothing_measurable():
    Q = np.eye(N)
    Q[0, 1] += 1e-13
    lqr, exact = build(Q=Q), build(Q=np.eye(N))
    # the stored weight moved by at most the asymmetry, and the cost by rounding only
    assert float((lqr.Q - torch.as_tensor(Q)).abs().max()) <= 1e-13
    K = np.zeros((M, N))
    assert abs(float(lqr.cost(K)) - float(exact.cost(K))) <= 1e-12 * float(exact.cost(K))


@pytest.mark.parametrize("name", ["Q", "Sigma0", "Sigma_w"])
def test_not_psd(name):
    with pytest.raises(LQRInputError, match=rf"{name} must be positive semidefinite; its smallest eigenvalue is -0\.5"):
        build(**{name: np.diag([1.0, -0.5, 2.0])})


@pytest.mark.parametrize(
    "R", [np.zeros((M, M)), np.diag([1.0, 0.0]), np.diag([1.0, -1.0]), np.array([[1.0, 2.0], [2.0, 1.0]])],
    ids=["zero", "singular", "indefinite-diag", "indefinite"],
)
def test_R_not_positive_definite(R):
    with pytest.raises(LQRInputError, match="R must be positive definite; its smallest eigenvalue is"):
        build(R=R)


def test_semidefinite_weights_accepted():
    """Q, Sigma0, Sigma_w may be singular (only R must be definite)."""
    lqr = build(Q=np.diag([1.0, 0.0, 0.0]), Sigma0=np.zeros((N, N)), Sigma_w=np.diag([0.0, 1.0, 0.0]))
    assert math.isfinite(float(lqr.cost(np.zeros((M, N)))))


# -- gamma ----------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0, 0.0, 1, 1.0, -0.1, 1.5, float("nan"), float("inf"), -float("inf")])
def test_gamma_out_of_range(gamma):
    with pytest.raises(LQRInputError, match=r"gamma must lie in the open interval \(0, 1\)"):
        build(gamma=gamma)


@pytest.mark.parametrize("gamma", ["0.9", None, [0.9], True, 0.9j])
def test_gamma_not_a_real_number(gamma):
    with pytest.raises(LQRInputError, match=r"gamma must be a real number in \(0, 1\)"):
        build(gamma=gamma)


def test_gamma_tensor():
    assert build(gamma=torch.tensor(0.9)).gamma == pytest.approx(0.9)
    assert build(gamma=np.float32(0.5)).gamma == 0.5
    with pytest.raises(LQRInputError, match=r"gamma must be a scalar in \(0, 1\), got shape \(2,\)"):
        build(gamma=torch.tensor([0.5, 0.9]))


# -- non-finite entries -----------------------------------------------------------------


@pytest.mark.parametrize("name", ["A", "B", "Q", "R", "Sigma0", "Sigma_w"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_matrix(name, bad):
    X = good()[name].copy()
    X[0, 0] = bad
    with pytest.raises(LQRInputError, match=rf"{name} contains NaN or inf entries; expected finite values"):
        build(**{name: X})


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_gain(bad):
    lqr = build()
    K = np.zeros((M, N))
    K[1, 2] = bad
    for fn in (lqr.cost, lqr.grad, lqr.gauss_newton, lqr.transition_term, lqr.hessian, lqr.value_matrix,
               lqr.state_covariance, lqr.residual):
        with pytest.raises(LQRInputError, match="K contains NaN or inf entries; expected finite values"):
            fn(K)
    with pytest.raises(LQRInputError, match="K contains NaN or inf"):
        lqr.hvp(K, np.ones((M, N)))
    assert lqr.is_stabilizing(K) is False


def test_non_numeric_and_complex_inputs():
    with pytest.raises(LQRInputError, match="A must be a numeric array"):
        build(A=[["a", "b", "c"]] * N)
    with pytest.raises(LQRInputError, match="B must be real, got a complex array"):
        build(B=np.ones((N, M)) * 1j)
    with pytest.raises(LQRInputError, match="Q must be real, got a complex tensor"):
        build(Q=torch.eye(N, dtype=torch.complex128))


# -- gains that are not gamma-stabilizing -------------------------------------------------


def unstable_gain(lqr):
    """K with rho(sqrt(gamma)(A - B K)) well above 1."""
    K = -10 * np.linalg.pinv(lqr.B.numpy())
    assert lqr.discounted_radius(K) > 1
    return K


@pytest.mark.parametrize("backend", ["structured", "kronecker"])
@pytest.mark.parametrize(
    "fn", ["cost", "grad", "gauss_newton", "transition_term", "hessian", "hvp", "value_matrix",
           "state_covariance", "residual", "natural_direction", "at"]
)
def test_not_gamma_stabilizing(fn, backend):
    lqr = build()
    K = unstable_gain(lqr)
    args = (K, np.ones((M, N)), backend) if fn == "hvp" else (K, backend)
    match = r"K is not gamma-stabilizing: rho\(sqrt\(gamma\) \(A - B K\)\) = .*expected < 1"
    with pytest.raises(NotStabilizingError, match=match):
        getattr(lqr, fn)(*args)
    assert lqr.is_stabilizing(K) is False


@pytest.mark.exact("sqrt(gamma) (A - B K) = 1 exactly: a gain exactly on the stability boundary")
def test_boundary_gain_raises_instead_of_nan():
    """A gain exactly on the stability boundary: rho(sqrt(gamma) Acl) = 1."""
    lqr = LQR([[3.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], 0.25)
    K_edge = np.array([[1.0]])  # Acl = 2, sqrt(gamma) Acl = 1 exactly
    assert lqr.discounted_radius(K_edge) == 1.0
    for fn in (lqr.cost, lqr.grad, lqr.hessian):
        with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
            fn(K_edge)
    # just inside, every output is finite
    K_in = np.array([[1.0 + 1e-6]])
    for fn in (lqr.cost, lqr.grad, lqr.gauss_newton, lqr.transition_term, lqr.hessian):
        assert bool(torch.isfinite(fn(K_in)).all())


def test_no_stabilizing_gain():
    lqr = LQR(np.diag([2.0, 0.5]), [[0.0], [1.0]], np.eye(2), [[1.0]], np.eye(2), np.eye(2), 0.9)
    pattern = r"no gamma-stabilizing gain.*expected a stabilizable pair"
    with pytest.raises(NoStabilizingGainError, match=pattern):
        lqr.optimal_gain()
    with pytest.raises(NoStabilizingGainError, match=pattern):
        lqr.optimal_gain(solver="value_iteration")
    with pytest.raises(NoStabilizingGainError, match=pattern):
        optimal_gain(lqr)
    # and no gain of a grid is gamma-stabilizing, as the error claims
    for k1 in np.linspace(-5, 5, 11):
        for k2 in np.linspace(-5, 5, 11):
            assert not lqr.is_stabilizing(np.array([[k1, k2]]))


def test_value_iteration_arguments():
    lqr = build()
    with pytest.raises(LQRInputError, match=r"rtol must be positive, got -1\.0"):
        value_iteration(lqr, rtol=-1.0)
    with pytest.raises(LQRInputError, match="max_iter must be a positive integer, got 0"):
        value_iteration(lqr, max_iter=0)
    with pytest.raises(RiccatiAccuracyError, match=r"value iteration did not converge.*after 2 iterations"):
        value_iteration(lqr, max_iter=2)


# -- backends, solvers and sizes ----------------------------------------------------------


def test_unknown_backend_and_solver():
    pattern = r"backend must be one of \('structured', 'kronecker'\), got 'dense'"
    with pytest.raises(LQRInputError, match=pattern):
        build(backend="dense")
    lqr = build()
    for fn in (lqr.cost, lqr.grad, lqr.hessian, lqr.at):
        with pytest.raises(LQRInputError, match=pattern):
            fn(np.zeros((M, N)), backend="dense")
    with pytest.raises(LQRInputError, match=r"solver must be 'riccati' or 'value_iteration', got 'newton'"):
        lqr.optimal_gain(solver="newton")


def test_kronecker_refuses_huge_n(monkeypatch):
    lqr = build(backend="kronecker")
    K = np.zeros((M, N))
    # n = 3: T is 9 x 9 float64 = 648 bytes
    monkeypatch.setattr(kronecker, "MAX_BYTES", 600)
    for fn in (lqr.cost, lqr.value_matrix, lqr.state_covariance, lqr.hessian, lqr.transition_term):
        with pytest.raises(LQRInputError,
                           match=r"backend='kronecker' would form a 9 x 9 matrix.*for n = 3; expected at most"):
            fn(K)
    # the structured path is unaffected
    assert math.isfinite(float(lqr.cost(K, backend="structured")))
    monkeypatch.setattr(kronecker, "MAX_BYTES", 648)
    assert math.isfinite(float(lqr.cost(K)))
