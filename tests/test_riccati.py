"""The optimal gain K*: Riccati solution, value iteration, and optimality of K*."""

from __future__ import annotations

import math
from functools import lru_cache

import control
import numpy as np
import pytest
import scipy.linalg
import torch

from conftest import make_lqr, make_stabilizing_gain, rel_err
from lqrlib import LQR, NoStabilizingGainError, RiccatiAccuracyError, systems
from lqrlib.backends import BACKENDS
from lqrlib.riccati import (
    is_stabilizable,
    optimal_gain,
    riccati_gain,
    riccati_residual,
    riccati_solution,
    value_iteration,
)

# Every pair of levels of (n, m, gamma, rho) appears in some case (an L9
# orthogonal array, rho's third column level folded onto its first): 9 cases
# instead of the full 54-case grid; tests/test_properties.py draws random
# systems (hypothesis) for the breadth in between.
_LEVELS = ([1, 3, 6], [1, 2, 3], [0.5, 0.9, 0.99], [0.9, 1.3])
_L9 = [(0, 0, 0, 0), (0, 1, 1, 1), (0, 2, 2, 0), (1, 0, 1, 0), (1, 1, 2, 0), (1, 2, 0, 1),
       (2, 0, 2, 1), (2, 1, 0, 0), (2, 2, 1, 0)]
CASES = [tuple(levels[i] for levels, i in zip(_LEVELS, row)) for row in _L9]
IDS = [f"n{n}-m{m}-g{g}-rho{r}" for n, m, g, r in CASES]


@lru_cache(maxsize=None)
def system(n, m, gamma, rho):
    lqr = make_lqr(n, m, 500 + 100 * n + 10 * m + int(100 * gamma), gamma, rho=rho)
    Kstar, Pstar = lqr.optimal_gain(return_value_matrix=True)
    return lqr, Kstar, Pstar


def numpy_mats(lqr):
    return [x.numpy() for x in (lqr.A, lqr.B, lqr.Q, lqr.R)]


@pytest.mark.parametrize("n, m, gamma, rho", CASES, ids=IDS)
def test_against_scipy_and_python_control(n, m, gamma, rho):
    lqr, Kstar, Pstar = system(n, m, gamma, rho)
    A, B, Q, R = numpy_mats(lqr)
    s = math.sqrt(gamma)
    P = scipy.linalg.solve_discrete_are(s * A, s * B, Q, R)
    K = np.linalg.solve(R + gamma * B.T @ P @ B, gamma * B.T @ P @ A)
    assert Kstar.shape == (m, n)
    assert rel_err(Kstar, K) < 1e-10
    assert rel_err(Pstar, P) < 1e-10
    Kc, Sc, Ec = control.dlqr(s * A, s * B, Q, R)
    assert rel_err(Kstar, np.asarray(Kc)) < 1e-10
    assert rel_err(Pstar, np.asarray(Sc)) < 1e-10
    # closed-loop eigenvalues of the scaled system
    eig = np.linalg.eigvals(s * (A - B @ Kstar.numpy()))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(np.asarray(Ec)), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("n, m, gamma, rho", CASES, ids=IDS)
def test_riccati_residual_and_value_iteration(n, m, gamma, rho):
    lqr, Kstar, Pstar = system(n, m, gamma, rho)
    assert riccati_residual(lqr, Pstar) < 1e-12
    assert riccati_residual(lqr, lqr.Q) > 1e-3  # the check can fail
    # the Riccati gain solves G K = gamma B'PA (the stationarity condition E = 0), to rounding
    K, g, B = riccati_gain(lqr, Pstar), lqr.gamma, lqr.B
    lhs, rhs = (lqr.R + g * B.mT @ Pstar @ B) @ K, g * B.mT @ Pstar @ lqr.A
    assert float((lhs - rhs).norm()) <= 1e-12 * float(lhs.norm() + rhs.norm())
    Kvi = lqr.optimal_gain(solver="value_iteration")
    assert rel_err(Kvi, Kstar) < 1e-10
    Pvi, (iters, change) = value_iteration(lqr, return_info=True)
    assert rel_err(Pvi, Pstar) < 1e-10
    assert 1 <= iters <= 5000 and change <= 1e-14


@pytest.mark.parametrize("n, m, gamma, rho", CASES, ids=IDS)
def test_optimality_conditions_at_kstar(n, m, gamma, rho):
    lqr, Kstar, Pstar = system(n, m, gamma, rho)
    assert lqr.is_stabilizing(Kstar) and lqr.discounted_radius(Kstar) < 1
    # P(K*) from Eq 8 is the Riccati solution
    assert rel_err(lqr.value_matrix(Kstar), Pstar) < 1e-10
    K = make_stabilizing_gain(lqr, seed=n + m)
    g_far = float(lqr.grad(K).norm())
    for backend in BACKENDS:
        assert float(lqr.grad(Kstar, backend).norm()) <= 1e-10 * g_far
        assert float(lqr.residual(Kstar, backend).norm()) <= 1e-10 * float(lqr.residual(K, backend).norm())
        H = lqr.hessian(Kstar, backend)
        assert float(lqr.transition_term(Kstar, backend).norm()) < 1e-10 * float(H.norm())
        assert rel_err(lqr.gauss_newton(Kstar, backend), H) < 1e-10
        assert float(torch.linalg.eigvalsh(H).min()) > 0  # a strict local minimum


@pytest.mark.parametrize("n, m, gamma, rho", CASES[::3])
def test_kstar_minimizes_cost(n, m, gamma, rho):
    lqr, Kstar, _ = system(n, m, gamma, rho)
    J_star = float(lqr.cost(Kstar))
    for seed in range(6):
        K = make_stabilizing_gain(lqr, seed=seed, scale=0.5)
        assert J_star <= float(lqr.cost(K)) * (1 + 1e-12)
    # small perturbations raise the cost by about 0.5 d' H d
    d = 1e-3 * torch.randn(m, n, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    assert float(lqr.cost(Kstar + d)) > J_star


def test_certainty_equivalence():
    """K* does not depend on the noise or initial covariances."""
    lqr, Kstar, _ = system(3, 2, 0.9, 1.3)
    n = lqr.n
    other = LQR(lqr.A, lqr.B, lqr.Q, lqr.R, 3 * torch.eye(n, dtype=torch.float64),
                torch.diag(torch.arange(n, dtype=torch.float64)), lqr.gamma)
    assert rel_err(other.optimal_gain(), Kstar) < 1e-10
    K = make_stabilizing_gain(other, seed=3)
    assert float(other.grad(Kstar).norm()) < 1e-10 * float(other.grad(K).norm())


def test_discounting_stabilizes_mildly_unstable_open_loop():
    """rho(A) > 1 but rho(sqrt(gamma) A) < 1: K = 0 is gamma-stabilizing, J finite."""
    A = np.diag([1.02, 0.5])
    eye = np.eye(2)
    lqr = LQR(A, [[1.0], [0.0]], eye, [[1.0]], eye, eye, 0.9)
    assert lqr.is_stabilizing(np.zeros((1, 2)))
    assert np.isfinite(float(lqr.cost(np.zeros((1, 2)))))
    assert float(lqr.cost(lqr.optimal_gain())) <= float(lqr.cost(np.zeros((1, 2))))


def test_is_stabilizable():
    lqr, _, _ = system(3, 1, 0.9, 1.3)
    assert is_stabilizable(lqr)
    eye = np.eye(2)
    bad = LQR(np.diag([2.0, 0.5]), [[0.0], [1.0]], eye, [[1.0]], eye, eye, 0.9)
    assert not is_stabilizable(bad)
    # the same uncontrollable mode is harmless once discounting makes it stable
    ok = LQR(np.diag([1.02, 0.5]), [[0.0], [1.0]], eye, [[1.0]], eye, eye, 0.9)
    assert is_stabilizable(ok)
    K = ok.optimal_gain()
    assert ok.is_stabilizing(K)
    assert rel_err(riccati_solution(ok), ok.value_matrix(K)) < 1e-10


def test_optimal_gain_refuses_unknown_keywords():
    lqr = systems.pendulum()
    with pytest.raises(TypeError, match="typo_kwarg"):
        lqr.optimal_gain(typo_kwarg=5)
    with pytest.raises(TypeError, match="typo_kwarg"):
        optimal_gain(lqr, solver="value_iteration", typo_kwarg=5)


# --- messages at rounding level (issue 26): the same decision for every ulp in a stated band ------

def _two_modes(a, b, q11, gamma=0.25):
    """x1' = a x1 + b u, x2' = x2 / 2 + u; Q = diag(q11, 1). sqrt(0.25) = 1/2 exactly."""
    return LQR([[a, 0.0], [0.0, 0.5]], [[b], [1.0]], [[q11, 0.0], [0.0, 1.0]], [[1.0]],
               np.eye(2), np.eye(2), gamma)


@pytest.mark.exact("sqrt(gamma) A11 is placed k ulps from the unit circle; the fuzz would move it")
@pytest.mark.parametrize("k", range(-3, 4))
@pytest.mark.parametrize("solver", ["riccati", "value_iteration"])
def test_unobserved_mode_within_rounding_of_the_circle_one_message(k, solver):
    # controllable but unobserved, |sqrt(gamma) A11| = 1 + k ulp: K* would leave it at
    # |lam| or 1/|lam|, within rounding of the boundary; the message is the same for every k
    lqr = _two_modes(2 * (1 + k * 2.0**-52), 1.0, 0.0)
    with pytest.raises(NoStabilizingGainError, match=r"within rounding \(8 n eps = .*\) of the unit circle that Q"):
        lqr.optimal_gain(solver=solver)


@pytest.mark.parametrize("delta", [3e-17, 1e-16, 3e-16, 1e-15, 2e-15, 4e-15, 1e-14])
def test_uncontrollable_mode_near_the_circle_is_judged_as_gamma_stability_judges(delta):
    # an uncontrollable mode stays an eigenvalue of every closed loop: "no gamma-stabilizing gain"
    # must be raised exactly when is_stabilizing refuses the gains that place the other mode
    lqr = _two_modes(2 * (1 - delta), 0.0, 1.0)
    gains = [torch.zeros(1, 2, dtype=torch.float64), torch.tensor([[0.0, 0.4]], dtype=torch.float64)]
    try:
        K = lqr.optimal_gain()
    except NoStabilizingGainError as err:
        assert "every closed loop keeps it" in str(err)
        assert not any(lqr.is_stabilizing(G) for G in gains)
    else:
        assert lqr.is_stabilizing(K) and all(lqr.is_stabilizing(G) for G in gains)


def _failing_dare(*args, **kwargs):
    raise np.linalg.LinAlgError("forced failure")


@pytest.mark.parametrize("units, advice", [("inputs", "rescaling the inputs"), ("states", "rescaling the states")])
def test_a_failed_riccati_solve_names_the_units_that_are_badly_scaled(monkeypatch, units, advice):
    base = systems.random_system(3, 2, 0)
    D = torch.diag(torch.tensor([1.0, 2.0**40], dtype=torch.float64))
    if units == "inputs":  # u = D u~
        lqr = LQR(base.A, base.B @ D, base.Q, D @ base.R @ D, base.Sigma0, base.Sigma_w, base.gamma)
    else:  # x = T x~
        T = torch.diag(torch.tensor([1.0, 1.0, 2.0**40], dtype=torch.float64))
        Ti = torch.linalg.inv(T)
        lqr = LQR(Ti @ base.A @ T, Ti @ base.B, T @ base.Q @ T, base.R, Ti @ base.Sigma0 @ Ti,
                  Ti @ base.Sigma_w @ Ti, base.gamma)
    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", _failing_dare)
    with pytest.raises(RiccatiAccuracyError, match=advice):
        riccati_solution(lqr)


@pytest.mark.parametrize("spread", [2.0**20, 2.0**60, 2.0**120])
def test_optimal_gain_is_invariant_under_a_change_of_input_units(spread):
    # u = D u~ with D = diag(1/s, s): K~ = D^{-1} K*, to rounding, and R~ = D R D is still valid
    base = systems.random_system(4, 2, 1)
    D = torch.diag(torch.tensor([1 / spread**0.5, spread**0.5], dtype=torch.float64))
    lqr = LQR(base.A, base.B @ D, base.Q, D @ base.R @ D, base.Sigma0, base.Sigma_w, base.gamma)
    K = base.optimal_gain()
    assert rel_err(D @ lqr.optimal_gain(), K) < 1e-12


@pytest.mark.parametrize("spread", [2.0**10, 2.0**20, 2.0**30])
@pytest.mark.parametrize("name", ["pendulum", "random"])
def test_optimal_gain_is_invariant_under_a_change_of_state_units(name, spread):
    # x = T x~: A~ = T^{-1} A T, B~ = T^{-1} B, Q~ = T Q T, Sigma~ = T^{-1} Sigma T^{-1}; K~ = K* T
    base = systems.pendulum() if name == "pendulum" else systems.random_system(4, 1, 0)
    n = base.n
    T = torch.diag(torch.tensor([spread ** (i / (n - 1)) for i in range(n)], dtype=torch.float64))
    Ti = torch.linalg.inv(T)
    lqr = LQR(Ti @ base.A @ T, Ti @ base.B, T @ base.Q @ T, base.R, Ti @ base.Sigma0 @ Ti,
              Ti @ base.Sigma_w @ Ti, base.gamma)
    assert rel_err(lqr.optimal_gain() @ Ti, base.optimal_gain()) < 1e-11
