"""The curvature atlas (book/atlas.py): grid values against the closed forms,
autograd and the definitions of the stabilizing set and the directions."""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np
import pytest
import torch

from atlas import CurvatureAtlas, curvature_atlas
from conftest import make_lqr, rel_err
from lqrlib import IllConditionedWarning, LQRInputError, systems, unvec

K1 = np.linspace(-60, 1760, 40)
K2 = np.linspace(-6, 88, 24)


@lru_cache(maxsize=None)
def pendulum_atlas():
    lqr = systems.pendulum()
    return lqr, curvature_atlas(lqr, K1, K2)


def test_shapes_and_nan_outside():
    _, at = pendulum_atlas()
    assert isinstance(at, CurvatureAtlas)
    assert at.stabilizing.shape == at.cost.shape == (K2.size, K1.size)
    for name in ("hessian_eigenvalues", "gauss_newton_eigenvalues", "grad", "newton", "gauss_newton"):
        assert getattr(at, name).shape == (K2.size, K1.size, 2)
    inside, outside = at.stabilizing, ~at.stabilizing
    assert inside.any() and outside.any()
    assert np.isfinite(at.cost[inside]).all() and np.isnan(at.cost[outside]).all()
    assert np.isfinite(at.hessian_eigenvalues[inside]).all()
    assert np.array_equal(at.gains[..., 0][0], K1) and np.array_equal(at.gains[..., 1][:, 0], K2)


def test_stabilizing_mask_matches_the_definition():
    lqr, at = pendulum_atlas()
    # spectral radius of sqrt(gamma) (A - B K) from numpy, independently of torch's batch
    A, B, g = lqr.A.numpy(), lqr.B.numpy(), lqr.gamma
    for i, j in [(0, 0), (5, 3), (12, 1), (20, 30), (3, 2), (8, 10)]:
        K = np.array([[K1[j], K2[i]]])
        rho = np.sqrt(g) * np.abs(np.linalg.eigvals(A - B @ K)).max()
        assert abs(rho - at.discounted_radius[i, j]) < 1e-12 * max(1.0, rho)
        if abs(rho - 1) > 1e-9:
            assert at.stabilizing[i, j] == (rho < 1)


def test_values_equal_the_closed_forms_at_each_point():
    lqr, at = pendulum_atlas()
    rows, cols = np.nonzero(at.stabilizing)
    for i, j in list(zip(rows, cols))[::37]:
        K = torch.tensor([[K1[j], K2[i]]], dtype=torch.float64)
        pt = lqr.at(K)
        assert abs(at.cost[i, j] - float(pt.cost)) <= 1e-12 * float(pt.cost)
        lam = torch.linalg.eigvalsh(pt.hessian).numpy()
        assert np.allclose(at.hessian_eigenvalues[i, j], lam, rtol=1e-10, atol=1e-10 * np.abs(lam).max())
        H = pt.hessian.numpy()
        g = pt.grad.numpy()
        # Newton solves the exact Hessian system; Gauss-Newton the Eq 19 system
        assert np.linalg.norm(H @ at.newton[i, j] + g) <= 1e-9 * np.linalg.norm(g) * np.linalg.cond(H)
        Hgn = pt.gauss_newton.numpy()
        assert np.linalg.norm(Hgn @ at.gauss_newton[i, j] + g) <= 1e-10 * np.linalg.norm(g) * np.linalg.cond(Hgn)


def test_pendulum_hessian_indefinite_somewhere_and_autograd_agrees():
    lqr, at = pendulum_atlas()
    assert at.indefinite.any()
    i, j = np.argwhere(at.indefinite)[0]
    theta = torch.tensor([K1[j], K2[i]], dtype=torch.float64)
    H_ad = torch.autograd.functional.hessian(lambda th: lqr.cost(unvec(th, 1, 2)), theta)
    lam = torch.linalg.eigvalsh(H_ad).numpy()
    assert lam[0] < 0 < lam[1]
    assert rel_err(lam, at.hessian_eigenvalues[i, j]) < 1e-8
    # the determinant of a 2 x 2 matrix with eigenvalues of both signs is negative
    assert np.linalg.det(H_ad.numpy()) < 0


def test_gauss_newton_positive_definite_everywhere():
    _, at = pendulum_atlas()
    lam = at.gauss_newton_eigenvalues[at.stabilizing]
    assert (lam[:, 0] > 1e-8 * lam[:, 1]).all()
    # hence the Gauss-Newton direction descends wherever the gradient is not zero
    slope = np.sum(at.grad * at.gauss_newton, axis=-1)[at.stabilizing]
    assert (slope < 0).all()


def test_newton_ascends_only_where_the_hessian_is_indefinite():
    _, at = pendulum_atlas()
    assert not (at.newton_ascent & ~at.indefinite).any()
    # where H + gamma Lambda > 0, -g' H^{-1} g < 0
    pd = at.stabilizing & ~at.indefinite
    assert (np.sum(at.grad * at.newton, axis=-1)[pd] < 0).all()


def test_the_reported_indefinite_gain():
    # issue 9: K = (13.17, 18.49), rho = 0.94, eigenvalues about -5976 and 55641
    lqr = systems.pendulum()
    at = curvature_atlas(lqr, [13.17], [18.49])
    assert at.stabilizing[0, 0] and abs(at.discounted_radius[0, 0] - 0.94) < 0.005
    lam = at.hessian_eigenvalues[0, 0]
    assert abs(lam[0] + 5976) < 5 and abs(lam[1] - 55641) < 5


def test_other_two_entry_gain_n1_m2():
    lqr = make_lqr(1, 2, seed=7, gamma=0.9, rho=0.8)  # open loop gamma-stable
    at = curvature_atlas(lqr, np.linspace(-1, 1, 5), np.linspace(-1, 1, 4))
    assert at.stabilizing.any()
    i, j = np.argwhere(at.stabilizing)[0]
    K = unvec(torch.tensor([at.k1[j], at.k2[i]], dtype=torch.float64), 2, 1)
    assert abs(at.cost[i, j] - float(lqr.cost(K))) <= 1e-12 * float(lqr.cost(K))


def test_ill_conditioned_points_are_flagged_not_warned():
    # a gain a hair inside the edge of the set, on the segment from K* to a vertex of the
    # stabilizing triangle (sqrt(gamma) rho = 1 - 5e-6): the Stein solves are ill-conditioned
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()[0].numpy()
    vertex = np.array([10.98040173, -2.16370214])
    K = K_star + 0.99999 * (vertex - K_star)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        at = curvature_atlas(lqr, [K[0]], [K[1]])
    assert at.stabilizing[0, 0] and 1 - at.discounted_radius[0, 0] < 1e-5
    assert at.ill_conditioned[0, 0]
    assert not any(issubclass(w.category, IllConditionedWarning) for w in caught)
    _, coarse = pendulum_atlas()
    assert not (coarse.ill_conditioned & ~coarse.stabilizing).any()


def test_empty_stabilizing_region_gives_all_nan():
    lqr = systems.pendulum()
    at = curvature_atlas(lqr, [-500.0, -400.0], [-500.0, -400.0])
    assert not at.stabilizing.any() and np.isnan(at.cost).all() and not at.indefinite.any()


@pytest.mark.parametrize(
    "k1, k2, match",
    [
        ([[0.0, 1.0]], [0.0], "k1 must be a non-empty 1-D"),
        ([], [0.0], "k1 must be a non-empty 1-D"),
        ([0.0, np.nan], [0.0], "k1 contains NaN"),
        ([0.0], [1.0, 0.0], "k2 must be strictly increasing"),
    ],
)
def test_bad_grids(k1, k2, match):
    with pytest.raises(LQRInputError, match=match):
        curvature_atlas(systems.pendulum(), k1, k2)


def test_bad_systems():
    with pytest.raises(LQRInputError, match="lqr must be an lqrlib.LQR"):
        curvature_atlas("pendulum", [0.0], [0.0])
    with pytest.raises(LQRInputError, match="m \\* n == 2"):
        curvature_atlas(make_lqr(3, 1, seed=1), [0.0], [0.0])
    # m * n == 2 is accepted, and the one grid point is the system's own cost at K = 0
    lqr2 = make_lqr(2, 1, seed=1)
    one = curvature_atlas(lqr2, [0.0], [0.0])
    assert abs(float(one.cost[0, 0]) - float(lqr2.cost(torch.zeros(1, 2, dtype=torch.float64)))) <= 1e-12 * float(
        lqr2.cost(torch.zeros(1, 2, dtype=torch.float64)))
