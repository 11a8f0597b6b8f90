"""lqrlib's one stability decision (issue 24): lqrlib.linalg.gamma_stability.

Every path that asks whether a gain is gamma-stabilizing takes the same
decision, so a point that was built can always be evaluated, and a search or
grid meets "not stabilizing" in one place only. The gains tested here sit
within rounding of the boundary, where the computed radius falls on either
side of 1 by machine: the tests assert the consistency of the decision, never
the decision itself.
"""

from __future__ import annotations

import math
import warnings

import pytest
import torch

from conftest import ray_to_radius
from lqrlib import IllConditionedWarning, LQRInputError, NotStabilizingError, SteinSolver, systems
from lqrlib.linalg import STABILITY_MARGIN, gamma_stability, solve_stein, stability_margin


def _boundary_gains(lqr, seed, count=5):
    """Gains along a random ray from K* bisected onto the boundary rho = 1, and their neighbours in ulps."""
    K_star = lqr.optimal_gain()
    D = torch.randn(K_star.shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    t = [ray_to_radius(lqr, K_star, D, 1.0)]
    for _ in range(count):
        t.append(math.nextafter(t[-1], math.inf))
    return [K_star + s * D for s in t]


@pytest.mark.parametrize("system", ["pendulum", "random"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_built_point_always_evaluates(system, seed):
    lqr = systems.pendulum() if system == "pendulum" else systems.random_system(4, 2, seed)
    for K in _boundary_gains(lqr, seed):
        assert abs(lqr.discounted_radius(K) - 1) < 1e-9  # within rounding of the boundary
        stable = lqr.is_stabilizing(K)
        try:
            pt = lqr.at(K)
        except NotStabilizingError:
            assert not stable  # refused exactly when is_stabilizing says so
            continue
        assert stable
        # evaluation may warn (the problem is as ill-conditioned as can be) but never says "not stabilizing"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            values = [pt.cost, pt.grad, pt.hessian, pt.hvp(torch.ones(lqr.m, lqr.n, dtype=torch.float64)),
                      lqr.at(K, backend="kronecker").cost]
        assert all(isinstance(v, torch.Tensor) for v in values)


def test_the_decision_is_rho_below_one_minus_the_margin():
    n, gamma = 3, 0.81
    eps = torch.finfo(torch.float64).eps
    assert stability_margin(n, torch.float64) == STABILITY_MARGIN * n * eps
    for r, expected in ((1 - 1e-9, True), (1 + 1e-9, False), (0.5, True), (2.0, False)):
        A = torch.diag(torch.tensor([r / 0.9, 0.1, -0.2], dtype=torch.float64))
        stable, rho = gamma_stability(A, gamma)
        assert abs(rho - r) < 1e-14 and stable is expected
    # a float32 matrix judged with float32's eps: 1e-6 is within 4 n eps32 = 1.4e-6 of the boundary
    A32 = torch.diag(torch.tensor([(1 - 1e-7) / 0.9, 0.1, 0.2], dtype=torch.float32))
    assert not gamma_stability(A32, gamma)[0]


def test_stein_solver_takes_the_same_decision():
    A = torch.diag(torch.tensor([1.2, 0.3], dtype=torch.float64))
    with pytest.raises(NotStabilizingError, match=r"not a contraction.*expected below 1 - .*gamma_stability"):
        SteinSolver(A, 0.9)
    with pytest.raises(NotStabilizingError, match="gamma_stability"):
        solve_stein(A, torch.eye(2, dtype=torch.float64), 0.9)
    # with the decision already taken (as PolicyPoint does), the solver solves
    stable, rho = gamma_stability(0.5 * A, 0.9)
    assert stable and SteinSolver(0.5 * A, 0.9, radius=rho).discounted_radius == rho


def test_doubling_alone_says_it_failed_not_that_the_gain_is_unstable():
    # strong transient growth: a stable operator whose doubling powers grow past the threshold
    A = torch.tensor([[0.5, 2e4, 0.0], [0.0, 0.6, 1.0], [0.0, 0.0, -0.4]], dtype=torch.float64)
    assert gamma_stability(A, 0.9)[0]
    with pytest.raises(LQRInputError, match="did not decay") as err:
        SteinSolver(A, 0.9, algorithm="doubling", warn=False)
    assert not isinstance(err.value, NotStabilizingError)
