"""The performance-difference identity behind the line search (issue 8).

``J(K') - J(K) = tr(Sigma_K' (D'E + E'D + D'G D))`` is checked against two
separately computed costs where they are accurate (steps of order one),
against a Gauss-Legendre integral of the gradient along the segment where
two costs are not (near K* on the pendulum), and against autograd.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import harness
from lqrlib import LQRInputError, NotStabilizingError, run, systems

CASES = [(3, 2, 1), (5, 1, 4), (6, 3, 7), (8, 3, 11)]


def _near_optimum(lqr, scale, seed):
    gen = torch.Generator().manual_seed(seed)
    K_star = lqr.optimal_gain()
    for _ in range(100):
        K = K_star + scale * torch.randn(lqr.m, lqr.n, generator=gen, dtype=lqr.dtype)
        if lqr.is_stabilizing(K):
            return K, gen
    raise AssertionError("no stabilizing draw")


def _integral_of_gradient(lqr, K, K_new, nodes=16):
    """``J(K_new) - J(K)`` as the integral of <grad J, D> along the segment (Gauss-Legendre)."""
    s, wts = np.polynomial.legendre.leggauss(nodes)
    D = K_new - K
    total = 0.0
    for si, wi in zip(s, wts):
        total += wi / 2 * float((lqr.grad(K + (si + 1) / 2 * D) * D).sum())
    return total


@pytest.mark.parametrize("n,m,seed", CASES)
def test_identity_matches_two_costs_for_large_steps(n, m, seed):
    lqr = systems.random_system(n, m, seed)
    K, gen = _near_optimum(lqr, 0.05, seed)
    for _ in range(3):
        K_new = K + 0.02 * torch.randn(m, n, generator=gen, dtype=lqr.dtype)
        if not lqr.is_stabilizing(K_new):
            continue
        two = float(lqr.cost(K_new) - lqr.cost(K))
        one = float(lqr.cost_difference(K, K_new))
        # two rounded costs carry an absolute error of order eps |J|
        bound = 1e-12 * abs(float(lqr.cost(K))) + 1e-10 * abs(two)
        assert abs(one - two) <= bound


@pytest.mark.parametrize("n,m,seed", CASES)
def test_identity_matches_integral_of_gradient(n, m, seed):
    lqr = systems.random_system(n, m, seed)
    K, gen = _near_optimum(lqr, 0.05, seed + 100)
    K_new = K + 1e-3 * torch.randn(m, n, generator=gen, dtype=lqr.dtype)
    ref = _integral_of_gradient(lqr, K, K_new)
    assert abs(float(lqr.cost_difference(K, K_new)) - ref) <= 1e-9 * abs(ref)


def test_identity_resolves_decreases_below_the_rounding_of_the_cost():
    # Near K* on the pendulum |J| ~ 9e5: a decrease of ~1e-13 is far below
    # eps |J| ~ 2e-10, so two separate costs cannot see it; the identity can.
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()
    K = K_star + 1e-6 * torch.tensor([[0.6, 0.8]], dtype=torch.float64)
    D = -lqr.grad(K)
    K_new = K + 1e-8 * D
    ref = _integral_of_gradient(lqr, K, K_new)
    eps_J = torch.finfo(torch.float64).eps * float(lqr.cost(K))
    assert abs(ref) < 1e-2 * eps_J  # the premise: the change is below the cost's rounding
    got = float(lqr.cost_difference(K, K_new))
    assert got < 0
    assert abs(got - ref) <= 1e-6 * abs(ref)


def test_identity_agrees_with_autograd():
    lqr = systems.random_system(4, 2, 3)
    K, gen = _near_optimum(lqr, 0.1, 3)
    K_new = (K + 0.01 * torch.randn(2, 4, generator=gen, dtype=lqr.dtype)).requires_grad_(True)
    diff = lqr.cost_difference(K, K_new)
    (g,) = torch.autograd.grad(diff, K_new)
    # d/dK' [J(K') - J(K)] = grad J(K')
    expected = lqr.grad(K_new.detach())
    assert torch.allclose(g, expected, rtol=1e-9, atol=1e-12 * float(expected.abs().max()))
    # and the slope at D = 0 is <grad J(K), D>
    D = torch.randn(2, 4, generator=gen, dtype=lqr.dtype)
    t = torch.zeros((), dtype=lqr.dtype, requires_grad=True)
    (slope,) = torch.autograd.grad(lqr.cost_difference(K, K + t * D), t)
    slope_ref = float((lqr.grad(K) * D).sum())
    assert abs(float(slope) - slope_ref) <= 1e-9 * abs(slope_ref)


def test_identity_is_zero_at_the_same_gain():
    lqr = systems.random_system(3, 2, 1)
    K, _ = _near_optimum(lqr, 0.1, 1)
    assert float(lqr.cost_difference(K, K)) == 0.0


def test_identity_refuses_bad_points():
    lqr = systems.random_system(3, 2, 1)
    K, _ = _near_optimum(lqr, 0.1, 1)
    with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
        lqr.cost_difference(K, K + 1e3)
    other = systems.random_system(3, 2, 2)
    with pytest.raises(LQRInputError, match="same LQR"):
        lqr.at(K).cost_difference(other.at(other.optimal_gain()))


def test_textbook_armijo_accepts_only_true_decreases():
    # every accepted step of the pendulum gradient run decreases J by the Armijo
    # amount, checked by the independent integral of the gradient
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()
    K0 = harness.draw_starts(lqr, K_star, 1, 0.5, 3)[0]
    h = run(lqr, K0, "gradient", grad_tol=None, K_star=K_star, tol=1e-7, max_iter=3000)
    for k in range(h.iterations - 5, h.iterations):
        K, K_new = (torch.as_tensor(x) for x in h.gains[k : k + 2])
        slope = -float(lqr.grad(K).norm() ** 2)
        assert _integral_of_gradient(lqr, K, K_new) <= 0.5e-4 * h.step[k] * slope
