"""Issue 16, case 3: the literal Kronecker path obeys the same contract as the structured one.

Its solves estimate their condition from their own LU
(:func:`lqrlib.kronecker.checked_solve`, one extra solve with the same
factors) and the derivative quantities carry the same first-order estimates;
the contract is stated in :class:`lqrlib.IllConditionedWarning`.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import oracle
from conftest import ray_to_radius
from lqrlib import IllConditionedWarning, kronecker, systems
from lqrlib.linalg import kron, vec, warn_rtol
from numerics_helpers import ORDINARY, no_warning, recorded, rel


def _near_boundary_30():
    """random_system(30, 1, 0), K = K* + t D with rho(sqrt(gamma) Acl) = 0.967: strongly non-normal."""
    lqr = systems.random_system(30, 1, 0)
    with recorded():
        K_star = lqr.optimal_gain()
    D = torch.randn(K_star.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    return lqr, K_star + ray_to_radius(lqr, K_star, D, 0.967, hi=1e-6, steps=60) * D


def test_non_normal_30_state_loop_warns_on_both_paths():
    lqr, K = _near_boundary_30()
    for method in ("structured", "kronecker"):
        with pytest.warns(IllConditionedWarning, match="ill-conditioned"):
            J = float(lqr.cost(K, backend=method))
        assert np.isfinite(J)


@pytest.mark.parametrize("margin", [1e-13, 1e-11])
def test_margin_system_warns_and_errors_stay_below_estimate(margin):
    lqr, K = oracle.margin_system(margin, n=3, m=1, seed=1)
    ref = oracle.reference(lqr, K, dps=60)
    with recorded() as caught:
        pt = lqr.at(K, backend="kronecker")
        errs = {"cost": rel(pt.cost, ref["cost"]), "hessian": rel(pt.hessian, ref["hessian"])}
        cond = pt.stein.condition
    assert caught  # the structured path warns here too
    assert any("LU of order n^2" in str(w.message) for w in caught)
    assert max(errs.values()) <= 20 * cond * 2.2e-16 * 10  # the LU's condition estimate covers the error


def test_lu_condition_is_the_inverse_operator_norm():
    """|T^{-1}(I)|_2 from the LU is the norm of T^{-1} on symmetric matrices (spectral norms)."""
    lqr, K = oracle.margin_system(1e-3, cond=10.0, n=3, m=1, seed=2)
    Acl = lqr.closed_loop(K)
    T = torch.eye(9, dtype=torch.float64) - lqr.gamma * kron(Acl, Acl)
    with recorded() as caught:
        X = kronecker.checked_solve(T, vec(torch.eye(3, dtype=torch.float64)))
    assert not caught
    W = X.reshape(3, 3).mT
    smax = float(torch.linalg.svdvals(torch.linalg.inv(T))[0])  # |T^{-1}| from vec to vec (Frobenius norms)
    assert smax / 3**0.5 <= float(torch.linalg.matrix_norm(W, 2)) <= 3**0.5 * smax
    # positive map: no symmetric right-hand side with |C|_2 = 1 gives a larger solution than I
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        C = torch.randn(3, 3, generator=gen, dtype=torch.float64)
        C = (C + C.mT) / float(torch.linalg.matrix_norm(C + C.mT, 2))
        Y = torch.linalg.solve(T, vec(C)).reshape(3, 3).mT
        assert float(torch.linalg.matrix_norm(Y, 2)) <= float(torch.linalg.matrix_norm(W, 2)) * (1 + 1e-12)


@pytest.mark.parametrize("name", ["pendulum", "random3", "random8"])
def test_ordinary_problems_silent_on_the_literal_path(name):
    lqr = ORDINARY[name]()
    with no_warning():
        K = lqr.optimal_gain()
        for G in (K, K + 0.01):
            pt = lqr.at(G, backend="kronecker")
            _ = pt.cost, pt.grad, pt.hessian
            pt.hvp(torch.ones(lqr.m, lqr.n, dtype=torch.float64))
    assert warn_rtol(torch.float64) == 1e-6
