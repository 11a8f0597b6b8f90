"""Structured linear policies K(theta): pullbacks, reductions, optimizers, baselines, bad input."""

import math

import numpy as np
import pytest
import torch

from atlas import curvature_atlas  # the book's one gain grid (book/atlas.py)
from baselines import classical_iteration, classical_update, minimize  # the book's baselines (book/baselines.py)
from lqrlib import (
    LQR,
    FullGain,
    LinearPolicy,
    LQRInputError,
    NoStabilizingGainError,
    NotStabilizingError,
    OutputFeedback,
    PolicyPoint,
    SparsityPattern,
    direction,
    relative_gradient,
    run,
    systems,
)
from lqrlib.linalg import vec
from lqrlib.policies import _check_stabilizable, _fixed_modes

torch.set_num_threads(1)


def rel(a, b):
    a, b = torch.as_tensor(a), torch.as_tensor(b)
    return float((a - b).norm() / b.norm())


@pytest.fixture(scope="module")
def plant():
    return systems.random_system(4, 2, seed=1)


def _classes(lqr, seed=0):
    gen = torch.Generator().manual_seed(seed)
    n, m = lqr.n, lqr.m
    C = torch.randn(3, n, generator=gen, dtype=torch.float64)
    mask = np.zeros((m, n), dtype=bool)
    mask[0, :2] = mask[1, 1:] = True
    L = torch.randn(m * n, 5, generator=gen, dtype=torch.float64)
    return {"output": OutputFeedback(C, m), "pattern": SparsityPattern(mask), "linear": LinearPolicy(L, m, n)}


def _stabilizing_theta(lqr, pol):
    # the projection of K* onto the class, shrunk towards it until stabilizing
    K_star = lqr.optimal_gain()
    theta = pol.project(K_star)
    assert lqr.is_stabilizing(pol.gain(theta)), "test setup: the projected K* should stabilize"
    return theta


def _autograd(lqr, pol, theta):
    t = theta.clone().requires_grad_(True)
    J = lqr.cost(pol.gain(t))
    (g,) = torch.autograd.grad(J, t, create_graph=True)
    H = torch.stack([torch.autograd.grad(g[i], t, retain_graph=True)[0] for i in range(g.numel())])
    return g.detach(), H


@pytest.mark.parametrize("kind", ["output", "pattern", "linear"])
@pytest.mark.parametrize("scale", [1.0, 1e3])
def test_pullbacks_match_autograd_through_theta(plant, kind, scale):
    lqr = LQR(plant.A, plant.B, scale * plant.Q, scale * plant.R, plant.Sigma0, plant.Sigma_w, plant.gamma)
    pol = _classes(lqr)[kind]
    theta = _stabilizing_theta(lqr, pol)
    pt = pol.at(lqr, theta)
    g, H = _autograd(lqr, pol, theta)
    assert rel(pt.grad, g) < 1e-10
    assert rel(pt.hessian, H) < 1e-9
    v = torch.randn(pol.p, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    assert rel(pt.hvp(v), H @ v) < 1e-9
    # Gauss-Newton: L' (2 Sigma kron G) L, against the dense L and the Kronecker backend's matrix
    L = pol.L()
    kron = PolicyPoint(lqr, pt.K, "kronecker").gauss_newton
    assert rel(pt.gauss_newton, L.mT @ kron @ L) < 1e-10
    # the directions solve their systems (undamped Newton with the autograd Hessian)
    assert rel(H @ direction(pt, "newton", "none"), -g) < 1e-8
    assert rel(pt.gauss_newton @ direction(pt, "gauss_newton"), -g) < 1e-10
    fisher = L.mT @ torch.kron(pt.point.Sigma, torch.eye(lqr.m, dtype=torch.float64)) @ L
    assert rel(fisher @ direction(pt, "natural"), -g) < 1e-10


@pytest.mark.parametrize("kind", ["output", "pattern"])
def test_pullbacks_match_finite_differences(plant, kind):
    pol = _classes(plant)[kind]
    theta = _stabilizing_theta(plant, pol)
    pt = pol.at(plant, theta)
    h = 1e-5 * max(1.0, float(theta.norm()))
    eye = torch.eye(pol.p, dtype=torch.float64)
    g_fd = torch.stack([(pol.at(plant, theta + h * e).cost - pol.at(plant, theta - h * e).cost) / (2 * h) for e in eye])
    H_fd = torch.stack([(pol.at(plant, theta + h * e).grad - pol.at(plant, theta - h * e).grad) / (2 * h) for e in eye])
    assert rel(pt.grad, g_fd) < 1e-6
    assert rel(pt.hessian, (H_fd + H_fd.mT) / 2) < 1e-6


def test_full_pattern_and_identity_output_reduce_to_state_feedback(plant):
    K = plant.optimal_gain() + 0.01
    full = SparsityPattern(np.ones((plant.m, plant.n), dtype=bool))
    ident = OutputFeedback(torch.eye(plant.n, dtype=torch.float64), plant.m)
    ref = PolicyPoint(plant, K, "kronecker")  # the paper's literal forms: an independent implementation
    for pol in (full, ident):
        pt = pol.at(plant, vec(K))
        assert rel(pt.grad, vec(ref.grad)) < 1e-10
        assert rel(pt.hessian, ref.hessian) < 1e-10
        assert rel(pt.gauss_newton, ref.gauss_newton) < 1e-10  # OutputFeedback's (C Sigma C') kron G form
        # and the optimizers find K* (the Riccati solution)
        h = run(plant, vec(K), "newton", policy=pol, grad_tol=1e-12)
        assert h.converged
        assert rel(pol.gain(torch.as_tensor(h.theta)), plant.optimal_gain()) < 1e-9


@pytest.mark.parametrize("rule", ["gradient", "natural", "gauss_newton", "newton", "newton_cg", "newton_gn"])
def test_full_gain_fast_paths_equal_the_generic_identity_class(plant, rule):
    # FullGain's closed forms (-2E, -G^{-1}E, identity pullbacks) against LinearPolicy(I)'s generic solves
    K0 = plant.optimal_gain() + 0.05
    ident = LinearPolicy(torch.eye(plant.m * plant.n, dtype=torch.float64), plant.m, plant.n)
    a = run(plant, K0, rule, grad_tol=None, max_iter=4)
    b = run(plant, vec(K0), rule, policy=ident, grad_tol=None, max_iter=4)
    c = run(plant, vec(K0), rule, policy=FullGain(plant.m, plant.n), grad_tol=None, max_iter=4)
    np.testing.assert_array_equal(a.thetas, c.thetas)  # the default is FullGain
    assert np.abs(a.thetas - b.thetas).max() <= 1e-9 * np.abs(a.thetas).max()
    assert np.abs(a.thetas[-1] - a.thetas[0]).max() > 1e-4  # it moved


def test_output_feedback_gauss_newton_step_is_the_classical_iteration(plant):
    pol = _classes(plant)["output"]
    theta = _stabilizing_theta(plant, pol) * 0.9
    pt = pol.at(plant, theta)
    C = pol.C.numpy()
    F_gn = pol.feedback(theta + pt.gauss_newton_direction()).numpy()
    F_gn_matrix = pol.feedback(theta - torch.linalg.solve(pt.gauss_newton, pt.grad)).numpy()
    F_classical = classical_update(plant, C, pol.feedback(theta).numpy())  # scipy Lyapunov solves
    # the conjectured closed form with lqrlib's P and Sigma
    P, S, G = pt.point.P.numpy(), pt.point.Sigma.numpy(), pt.point.G.numpy()
    A, B, g = plant.A.numpy(), plant.B.numpy(), plant.gamma
    F_formula = np.linalg.solve(G, g * B.T @ P @ A @ S @ C.T) @ np.linalg.inv(C @ S @ C.T)
    for F in (F_gn_matrix, F_classical, F_formula):
        assert np.abs(F_gn - F).max() <= 1e-10 * np.abs(F).max()
    # and it is not a no-op here (the start is not stationary)
    assert np.abs(F_gn - pol.feedback(theta).numpy()).max() > 1e-3 * np.abs(F_gn).max()


def test_classical_iteration_and_unit_gauss_newton_follow_the_same_path(plant):
    pol = _classes(plant)["output"]
    theta = _stabilizing_theta(plant, pol) * 0.9
    a = classical_iteration(plant, pol, theta, max_iter=5, grad_tol=1e-30)
    b = run(plant, theta, "gauss_newton", policy=pol, line_search="fixed", step_size=1.0, max_iter=5, grad_tol=1e-30)
    assert a.iterations == b.iterations == 5
    assert np.abs(a.thetas - b.thetas).max() <= 1e-9 * np.abs(b.thetas).max()


def _newton_point(lqr, pol, theta0):
    h = run(lqr, theta0, "newton", policy=pol, grad_tol=1e-12, max_iter=60)
    assert h.converged, h
    return pol.at(lqr, torch.as_tensor(h.theta)), h


def _check_strict_local_minimum(lqr, pol, pt):
    # first order: the scale-free relative gradient |grad| max(|theta|, 1) / J is at rounding level
    assert relative_gradient(pt) <= 1e-11
    # second order: the Hessian in theta is positive definite with a margin
    lam = torch.linalg.eigvalsh(pt.hessian)
    assert float(lam[0]) > 1e-4 * float(lam[-1])
    # and the cost rises in every probed direction (cost-difference identity, not two rounded costs)
    gen = torch.Generator().manual_seed(5)
    for _ in range(5):
        v = torch.randn(pol.p, generator=gen, dtype=torch.float64)
        v = v / v.norm() * 1e-3 * max(1.0, float(pt.theta.norm()))
        rise = float(pt.cost_difference(pol.at(lqr, pt.theta + v)))
        quad = 0.5 * float(v @ pt.hessian @ v)
        assert rise > 0 and abs(rise - quad) < 0.05 * quad


def test_newton_stationary_point_on_the_building_satisfies_both_conditions():
    lqr = systems.story_actuator_building(3)
    pol = SparsityPattern(systems.neighbour_pattern(3, 1))
    theta0 = torch.zeros(pol.p, dtype=torch.float64)  # K = 0: the open loop is stable
    pt, _ = _newton_point(lqr, pol, theta0)
    _check_strict_local_minimum(lqr, pol, pt)
    # the decentralized optimum is worse than K* (the structure costs something) but not by orders
    J_star = float(lqr.cost(lqr.optimal_gain()))
    assert J_star < float(pt.cost) < 2 * J_star


def test_output_feedback_example_has_a_spurious_local_minimum():
    lqr, C = systems.output_feedback_example()
    pol = OutputFeedback(C, 1)
    minima = []
    for start in ([1.0, -0.5], [-0.2, -0.4]):
        theta0 = torch.tensor(start, dtype=torch.float64)
        pt, _ = _newton_point(lqr, pol, theta0)
        _check_strict_local_minimum(lqr, pol, pt)
        minima.append(pt)
    J = sorted(float(p.cost) for p in minima)
    assert J[1] > 1.1 * J[0]  # two different local minima, one of them spurious
    assert float((minima[0].theta - minima[1].theta).norm()) > 0.5


def test_scipy_baselines_reach_the_newton_point(plant):
    pol = _classes(plant)["pattern"]
    theta = _stabilizing_theta(plant, pol)
    pt, _ = _newton_point(plant, pol, theta)
    for method in ("BFGS", "trust-ncg"):
        # scipy may meet the 1e-8 test or stop earlier on its own line-search test (the reason is scipy's
        # and machine-dependent); either way it ends at the Newton point, to a relative gradient of 1e-6
        h = minimize(plant, pol, theta, method, grad_tol=1e-8)
        assert h.relative_grad[-1] <= 1e-6, h
        assert rel(h.theta, pt.theta) < 1e-5
    for rule in ("gradient", "gauss_newton", "newton_cg", "newton_gn"):
        h = run(plant, theta, rule, policy=pol, grad_tol=1e-6, max_iter=3000)
        assert h.converged, h
        assert rel(h.theta, pt.theta) < 1e-4
        assert np.all(np.diff(h.cost) <= 1e-12 * abs(h.cost[0]))  # Armijo: monotone up to rounding


def test_grid_of_a_policy_class_marks_the_stabilizing_set_and_indefinite_points():
    lqr, C = systems.output_feedback_example()
    pol = OutputFeedback(C, 1)
    t = np.linspace(-2, 2, 21)
    L = curvature_atlas(lqr, t, t, pol)
    assert L.stabilizing.any() and not L.stabilizing.all()
    assert np.all(np.isfinite(L.cost[L.stabilizing])) and np.all(np.isnan(L.cost[~L.stabilizing]))
    assert np.all(L.gauss_newton_eigenvalues[L.stabilizing][:, 0] > 0)  # Gauss-Newton is always PD
    assert L.indefinite.any()  # the exact Hessian is not
    # every cell is marked by lqrlib's one stability decision, and that decision is rho < 1 wherever
    # rounding cannot flip it (cells within 1e-10 of the boundary are not asserted on)
    T1, T2 = np.meshgrid(t, t)
    for i, j in np.ndindex(T1.shape):
        theta = torch.tensor([T1[i, j], T2[i, j]], dtype=torch.float64)
        assert L.stabilizing[i, j] == lqr.is_stabilizing(pol.gain(theta))
    away = np.abs(L.discounted_radius - 1) > 1e-10
    np.testing.assert_array_equal(L.stabilizing[away], L.discounted_radius[away] < 1)


@pytest.mark.exact("theta = (0.4, 0.2) is exactly on the boundary: (z - 3/4)(z^2 - 3z/20 + 5/4), |z|^2 = 1/gamma")
def test_grid_through_a_boundary_point_marks_it_once():
    # on the boundary the computed radius lands within ulps of 1, either side, by machine (issue 24):
    # the cell is marked by the one decision and a marked cell is evaluated, never raised from
    lqr, C = systems.output_feedback_example()
    pol = OutputFeedback(C, 1)
    t = np.linspace(-2, 2, 21)  # the grid of the test above: t[12] = 0.4 + 4e-16, t[11] = 0.2 + 2e-16
    L = curvature_atlas(lqr, t[11:14], t[10:13], pol)
    assert abs(L.discounted_radius[1, 1] - 1) < 1e-12
    boundary = pol.gain(torch.tensor([t[12], t[11]], dtype=torch.float64))
    assert L.stabilizing[1, 1] == lqr.is_stabilizing(boundary)
    assert np.all(np.isfinite(L.cost[L.stabilizing]))
    if L.stabilizing[1, 1]:  # the decision said stable: the point evaluates
        assert math.isfinite(float(lqr.at(boundary).cost))


def test_story_actuator_building_columns_are_the_single_actuator_buildings():
    lqr = systems.story_actuator_building(4)
    assert (lqr.n, lqr.m) == (8, 4)
    for i in range(4):
        one = systems.shear_building(n_stories=4, actuator_floor=i + 1)
        np.testing.assert_allclose(lqr.B[:, i].numpy(), one.B[:, 0].numpy(), rtol=1e-12, atol=1e-15)
    mask = systems.neighbour_pattern(4, 1)
    assert mask.shape == (4, 8) and mask[0, :2].all() and not mask[0, 2] and mask[0, 4:6].all()


def test_fixed_modes_of_a_structure_that_cannot_stabilize():
    # x2 is unstable and not seen by the output: no F stabilizes
    A = np.diag([0.5, 1.5])
    lqr = LQR(A, np.ones((2, 1)), np.eye(2), np.eye(1), np.eye(2), np.zeros((2, 2)), 0.9)
    pol = OutputFeedback([[1.0, 0.0]], 1)
    assert np.allclose(_fixed_modes(lqr, pol), [1.5])
    with pytest.raises(NoStabilizingGainError, match="cannot be moved"):
        _check_stabilizable(lqr, pol)
    ok = OutputFeedback([[1.0, 1.0]], 1)
    assert _fixed_modes(lqr, ok).size == 0
    assert _check_stabilizable(lqr, ok) is lqr
    # an optimizer started there says which: no gain of the class, or just not this start
    with pytest.raises(NoStabilizingGainError, match="no gain of this policy class"):
        run(lqr, torch.zeros(1), "newton", policy=pol)
    with pytest.raises(NotStabilizingError, match="theta0 is not gamma-stabilizing"):
        run(lqr, torch.zeros(1), "newton", policy=ok)


def test_relative_gradient_is_scale_free(plant):
    pol = _classes(plant)["pattern"]
    theta = _stabilizing_theta(plant, pol) * 0.9
    c = 1e4
    scaled = LQR(plant.A, plant.B, c * plant.Q, c * plant.R, c * plant.Sigma0, c * plant.Sigma_w, plant.gamma)
    a, b = relative_gradient(pol.at(plant, theta)), relative_gradient(pol.at(scaled, theta))
    assert a > 0 and abs(a - b) <= 1e-12 * a
    h = run(plant, theta, "newton", policy=pol, grad_tol=1e-9)
    assert h.converged and h.relative_grad[-1] <= 1e-9 < h.relative_grad[0]


def test_bad_input(plant):
    with pytest.raises(LQRInputError, match="mask must free at least one"):
        SparsityPattern(np.zeros((2, 4), dtype=bool))
    with pytest.raises(LQRInputError, match="full row rank"):
        OutputFeedback([[1.0, 0, 0, 0], [2.0, 0, 0, 0]], 2)
    with pytest.raises(LQRInputError, match="full column rank"):
        LinearPolicy(np.ones((8, 2)), 2, 4)
    with pytest.raises(LQRInputError, match=r"L must have shape \(8, p\)"):
        LinearPolicy(np.ones((7, 2)), 2, 4)
    with pytest.raises(LQRInputError, match=r"system needs \(m, n\) = \(2, 4\)"):
        SparsityPattern(np.ones((2, 3), dtype=bool)).at(plant, torch.zeros(6))
    pol = OutputFeedback(np.eye(4)[:2], 2)
    with pytest.raises(LQRInputError, match="theta must be a vector of length p = 4"):
        pol.at(plant, torch.zeros(3))
    with pytest.raises(NotStabilizingError, match="theta0 is not gamma-stabilizing"):
        run(plant, 1e3 * torch.ones(4), "newton", policy=pol)
    with pytest.raises(LQRInputError, match="rule must be one of"):
        run(plant, torch.zeros(4), "hewer", policy=pol)
    with pytest.raises(LQRInputError, match="needs an OutputFeedback"):
        classical_iteration(plant, SparsityPattern(np.ones((2, 4))), torch.zeros(8))
    with pytest.raises(LQRInputError, match="method must be one of"):
        minimize(plant, pol, torch.zeros(4), "Nelder-Mead")
    with pytest.raises(LQRInputError, match="two parameters"):
        curvature_atlas(plant, [0.0, 1.0], [0.0, 1.0], pol)
    with pytest.raises(NotStabilizingError, match="F C is not gamma-stabilizing"):
        classical_update(plant, np.eye(4)[:2], 1e3 * np.ones((2, 2)))
    with pytest.raises(TypeError, match="actuator_floor"):
        systems.story_actuator_building(3, actuator_floor=1)
