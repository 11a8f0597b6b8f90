"""Structured gains at scale: the exact in-class Armijo test, preconditioned Newton-CG in theta, the
sparsity pattern's index maps and the story-actuator building up to 100 stories."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lqrlib import FullGain, OutputFeedback, SparsityPattern, armijo_step, optimizers, relative_gradient, run, systems


def _inner(X, Y):
    return float((X * Y).sum())


def _building(N):
    return systems.story_actuator_building(N), SparsityPattern(systems.neighbour_pattern(N, 1))


def _start(lqr, pol, seed, scale=0.1):
    rng = np.random.default_rng(seed)
    while True:
        t = torch.as_tensor(scale * rng.standard_normal(pol.p))
        if lqr.is_stabilizing(pol.gain(t)):
            return t


def test_pattern_index_maps_agree_with_the_dense_map():
    lqr, pol = _building(5)
    L = pol.L()
    assert L.shape == (lqr.m * lqr.n, pol.p) and int(torch.linalg.matrix_rank(L)) == pol.p
    t = torch.randn(3, pol.p, dtype=torch.float64)
    X = torch.randn(3, lqr.m, lqr.n, dtype=torch.float64)
    assert torch.equal(pol.gain(t), (t @ L.mT).reshape(3, lqr.n, lqr.m).mT)
    assert torch.equal(pol.pullback(X), X.mT.reshape(3, -1) @ L)
    tp = pol.at(lqr, _start(lqr, pol, 0))
    H = torch.randn(lqr.m * lqr.n, lqr.m * lqr.n, dtype=torch.float64)
    assert torch.equal(pol.pullback_matrix(H), L.mT @ H @ L)
    dense = L.mT @ tp.point.gauss_newton @ L
    assert torch.allclose(tp.gauss_newton, dense, rtol=1e-13, atol=0)


@pytest.mark.parametrize("make", ["full", "output"])
def test_gauss_newton_solve_inverts_the_gauss_newton_matrix(make):
    lqr = systems.stable_random_system(6, 2, 0)
    if make == "full":
        pol, t = FullGain(2, 6), torch.zeros(12, dtype=torch.float64)
    else:
        pol = OutputFeedback(np.eye(6)[:3], 2)
        t = torch.zeros(pol.p, dtype=torch.float64)
    tp = pol.at(lqr, t)
    r = torch.randn(pol.p, dtype=torch.float64)
    assert torch.allclose(tp.gauss_newton @ tp.gauss_newton_solve(r), r, rtol=1e-10, atol=1e-12 * float(r.norm()))
    assert torch.allclose(tp.gauss_newton_direction(), -tp.gauss_newton_solve(tp.grad), rtol=1e-10)


def test_identity_along_the_exact_step_is_the_cost_difference():
    lqr, pol = _building(4)
    tp = pol.at(lqr, _start(lqr, pol, 1))
    d = -tp.grad * (1e-3 / float(tp.grad.norm()))
    new = pol.at(lqr, tp.theta + d)
    exact = optimizers._identity(tp.point, new.point, pol.gain(d))
    assert exact == pytest.approx(float(tp.point.cost_difference(new.point)), rel=1e-9)
    assert exact < 0


def test_preconditioned_cg_solves_a_positive_definite_system_in_few_products():
    rng = np.random.default_rng(3)
    U = torch.as_tensor(np.linalg.qr(rng.standard_normal((40, 40)))[0])
    H = U @ torch.diag(torch.logspace(0, 4, 40, dtype=torch.float64)) @ U.mT
    g = torch.as_tensor(rng.standard_normal(40))
    calls = {"plain": 0, "pre": 0}

    def counted(key):
        def hvp(v):
            calls[key] += 1
            return H @ v
        return hvp

    d, neg = optimizers._truncated_cg(counted("plain"), g, 200, rel=1e-12)
    M = H + 1e-2 * torch.eye(40, dtype=torch.float64)  # a close preconditioner
    d_pre, neg_pre = optimizers._truncated_cg(counted("pre"), g, 200, lambda r: torch.linalg.solve(M, r), rel=1e-12)
    assert not neg and not neg_pre
    for x in (d, d_pre):
        assert float((H @ x + g).norm()) <= 1e-6 * float(g.norm())
    assert calls["pre"] < calls["plain"] / 3
    # negative curvature at the first product: the preconditioned steepest descent direction
    d_neg, met = optimizers._truncated_cg(lambda v: -v, g, 10, lambda r: 2 * r)
    assert met and torch.equal(d_neg, -2 * g)


@pytest.mark.parametrize("N", [6, 15])
def test_newton_cg_in_theta_reaches_the_structured_optimum(N):
    lqr, pol = _building(N)
    for seed in range(2):
        h = run(lqr, _start(lqr, pol, seed), "newton_cg", policy=pol, grad_tol=1e-10, max_iter=60)
        assert h.converged and h.relative_grad[-1] <= 1e-10
        assert np.all(np.diff(h.cost) <= 1e-12 * abs(h.cost[0]))  # Armijo on the identity: J never rises


def test_newton_cg_serves_state_feedback():
    lqr = systems.stable_random_system(8, 2, 4)
    K0 = torch.zeros(2, 8, dtype=torch.float64)
    h = run(lqr, K0, "newton_cg", grad_tol=1e-10)
    assert h.converged
    assert torch.allclose(torch.as_tensor(h.K), lqr.optimal_gain(), rtol=1e-6, atol=1e-9)


def test_the_hundred_story_building_is_well_posed_and_solved_by_newton_cg():
    lqr, pol = _building(100)
    assert (lqr.n, lqr.m, pol.p) == (200, 100, 596)
    assert lqr.is_stabilizing(torch.zeros(lqr.m, lqr.n, dtype=torch.float64))  # the open loop is stable
    t0 = _start(lqr, pol, 0)
    h = run(lqr, t0, "newton_cg", policy=pol, grad_tol=1e-8, max_iter=40)
    assert h.converged and math.isfinite(h.cost[-1])
    J_full = float(lqr.at(lqr.optimal_gain()).cost)
    assert J_full <= h.cost[-1] <= 1.2 * J_full  # the structure costs a little, as at six stories
    assert relative_gradient(pol.at(lqr, torch.as_tensor(h.theta))) <= 1e-8


def test_armijo_decides_on_the_exact_in_class_step():
    # The stall of the Newton / Gauss-Newton rule near a structured optimum: there E Sigma is not zero
    # (only E Sigma C' is), so the rounding of the trial gain K + D (off the class K = F C) moves J by
    # eps |K| |E Sigma|, far more than the decrease of a Newton step at a relative gradient of 1e-11.
    # The identity between the two rounded gains (PolicyPoint.cost_difference, the old test) then
    # decides on rounding; along the exact in-class step D = K(d) it follows the quadratic model.
    lqr, C = systems.output_feedback_example()
    pol = OutputFeedback(C, 1)
    h = run(lqr, [1.0, -0.5], "newton", policy=pol, grad_tol=1e-14, max_iter=50)
    k = int(np.flatnonzero((h.relative_grad < 1e-9) & (h.relative_grad > 1e-14))[0])
    tp = pol.at(lqr, torch.as_tensor(h.thetas[k]))
    assert float(torch.linalg.matrix_norm(tp.point.E @ tp.point.Sigma)) > 1  # far from zero
    d = -torch.linalg.solve(tp.hessian, tp.grad)
    model = float(tp.grad @ d + 0.5 * d @ tp.hessian @ d)  # the true change, to third order in |d|
    D = pol.gain(d)
    rounding = 1e-3 * torch.finfo(torch.float64).eps * abs(float(tp.cost))
    assert model < 0 and abs(model) < rounding  # below what the difference of two rounded gains resolves
    # the stall: the old test (the identity between the rounded gains) rejected this unit Newton step
    a, new = armijo_step(lqr, tp.point, D, 1.0)
    assert a == 1.0
    assert optimizers._identity(tp.point, new, D) == pytest.approx(model, rel=0.05)
    # and the rules reach 1e-10 from every start of the example's square (the stall was at 2.6e-9)
    rng = np.random.default_rng(5)
    for _ in range(6):
        t = torch.as_tensor(rng.uniform(-2, 2, 2))
        if lqr.is_stabilizing(pol.gain(t)):
            for rule in ("newton_gn", "newton"):
                hr = run(lqr, t, rule, policy=pol, grad_tol=1e-10, max_iter=100)
                assert hr.converged and hr.relative_grad[-1] <= 1e-10, (rule, hr)
