"""Tests of lqrlib.optimizers: the update rules, the line search and the run loop.

Systems come from :mod:`lqrlib.systems` (scalar, pendulum, the reconstruction's
random generator). Every assertion is a property that a wrong implementation
would break: convergence to K*, stabilizing iterates, the Armijo inequality,
descent of the damped Newton direction, unit-step Gauss-Newton = Hewer, closed-form
first iterates on the scalar system, Newton-CG vs Newton, the History layout
and the input checks.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch

import lqrlib
from conftest import ray_to_radius
from lqrlib import Armijo, History, LQRInputError, NotStabilizingError, PolicyPoint, armijo_step, direction, systems
from lqrlib.linalg import vec
from lqrlib.optimizers import _DEFAULT_STEP, RULES, _damped_solve
from lqrlib.riccati import riccati_gain
from lqrlib.systems import pendulum, random_system, scalar

F64 = torch.float64

# State-feedback runs to |K - K*|_F < 1e-8 unless a test says otherwise (no gradient test).
run = functools.partial(lqrlib.run, grad_tol=None, tol=1e-8)


def _inner(X, Y):
    """<X, Y> of two m x n matrices (= vec(X) . vec(Y))."""
    return float((X * Y).sum())


# ---------------------------------------------------------------------------
# systems and starting gains
# ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _system(name):
    """``(lqr, K*)`` for a named small system (cached: K* is a Riccati solve)."""
    lqr = {
        "scalar": lambda: scalar(),
        "pendulum": lambda: pendulum(),
        "random42": lambda: random_system(4, 2, seed=2),
        "random52": lambda: random_system(5, 2, seed=3),
    }[name]()
    assert lqr.gamma == 0.9
    return lqr, lqr.optimal_gain().detach()


def _starts(lqr, K_star, count, scale, seed):
    """``count`` gamma-stabilizing gains ``K* + scale * randn`` (redrawn until stabilizing)."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(1000):
        K = K_star + scale * torch.randn(*K_star.shape, generator=g, dtype=F64)
        if lqr.is_stabilizing(K):
            out.append(K)
            if len(out) == count:
                return out
    raise AssertionError("could not draw stabilizing starts")  # pragma: no cover


def _near_boundary(lqr, K_star, seed, target=0.999):
    """A gain on the ray ``K* + t V`` with ``rho(sqrt(gamma)(A - B K)) ~= target`` (< 1)."""
    g = torch.Generator().manual_seed(seed)
    V = torch.randn(*K_star.shape, generator=g, dtype=F64)
    V = V / torch.linalg.matrix_norm(V)
    K = K_star + ray_to_radius(lqr, K_star, V, target) * V
    rho = lqr.discounted_radius(K)
    assert target - 1e-3 < rho < 1
    return K


def _indefinite_point(lqr, K_star, seed=0, scale=1.0):
    """A stabilizing gain where the exact Hessian has a negative eigenvalue."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(500):
        K = K_star + scale * torch.randn(*K_star.shape, generator=g, dtype=F64)
        if lqr.is_stabilizing(K) and float(torch.linalg.eigvalsh(lqr.at(K).hessian)[0]) < 0:
            return K
    raise AssertionError("no indefinite point found")  # pragma: no cover


# ---------------------------------------------------------------------------
# convergence
# ---------------------------------------------------------------------------

# (system, scale of the starts, tolerance). First-order rules need many more
# iterations; 1e-6 is the reconstruction's pendulum tolerance.
SYSTEMS = [("scalar", 0.3), ("pendulum", 0.5), ("random42", 0.3)]

# Fixed-step cases of the brief: Gauss-Newton 0.5 and 1 (Hewer's policy iteration), Newton 1.
FIXED = [("gauss_newton", 0.5), ("gauss_newton", 1.0), ("newton", 1.0)]


def _tol(rule, name):
    # The Armijo test decides on the performance-difference identity, accurate
    # relative to the decrease itself, so even on the pendulum (J ~ 1e6) the
    # line search keeps making progress far below eps |J|. The tolerances sit
    # three or more decades above what each rule reaches (about 1e-12 for the
    # first-order rules, 1e-14 for the second-order ones), so no rounding can
    # decide whether a run gets there.
    if rule in ("gradient", "natural"):
        return 1e-9
    return 1e-10


def _max_iter(rule):
    return 3000 if rule == "gradient" else 300


@pytest.mark.parametrize("name,scale", SYSTEMS)
@pytest.mark.parametrize("rule", RULES)
def test_every_rule_converges_with_armijo(name, scale, rule):
    lqr, K_star = _system(name)
    tol = _tol(rule, name)
    for K0 in _starts(lqr, K_star, 3, scale, seed=3):
        h = run(lqr, K0, rule, line_search="armijo", K_star=K_star, tol=tol, max_iter=_max_iter(rule))
        assert h.converged, (name, rule, h)
        assert h.error[-1] < tol
        assert np.linalg.norm(h.K - K_star.numpy()) < tol
        assert "K - K*" in h.reason
        # converged means: stopped at the first iterate inside the tolerance
        assert np.all(h.error[:-1] >= tol)


@pytest.mark.parametrize("name,scale", SYSTEMS)
@pytest.mark.parametrize("rule,step_size", FIXED)
def test_second_order_rules_converge_with_fixed_steps(name, scale, rule, step_size):
    lqr, K_star = _system(name)
    # Undamped-region starts: a fixed unit Newton step from far away may leave
    # the stabilizing set (tested below), so start closer than for Armijo.
    for K0 in _starts(lqr, K_star, 3, scale / 3, seed=4):
        h = run(lqr, K0, rule, line_search="fixed", step_size=step_size, K_star=K_star, tol=1e-8, max_iter=200)
        assert h.converged, (name, rule, step_size, h)
        assert h.error[-1] < 1e-8
        assert h.line_search == "fixed"
        np.testing.assert_array_equal(h.step[:-1], step_size)
    if rule == "gauss_newton" and step_size == 0.5:
        # half steps contract the error by ~1/2 per iteration near K*: linear, not quadratic
        ratios = h.error[-4:] / h.error[-5:-1]
        assert np.all(np.abs(ratios - 0.5) < 0.05), ratios


def test_newton_is_quadratic_near_optimum():
    lqr, K_star = _system("random42")
    (K0,) = _starts(lqr, K_star, 1, 0.02, seed=0)
    h = run(lqr, K0, "newton", line_search="fixed", step_size=1.0, K_star=K_star, tol=1e-12, max_iter=20)
    e = h.error
    assert h.converged
    # e_{k+1} <= C e_k^2 while the error is above rounding level (C ~ 1 here);
    # a linearly convergent rule would break this within two steps
    for k in range(len(e) - 1):
        if e[k + 1] > 1e-13:
            assert e[k + 1] <= 5 * e[k] ** 2, (k, e)
    gn = run(lqr, K0, "gauss_newton", line_search="fixed", step_size=1.0, K_star=K_star, tol=1e-12, max_iter=20)
    assert gn.converged


# ---------------------------------------------------------------------------
# stabilizing iterates and the Armijo line search
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["scalar", "pendulum", "random42"])
def test_armijo_iterates_stay_stabilizing_from_near_boundary(name):
    lqr, K_star = _system(name)
    starts = [_near_boundary(lqr, K_star, seed=s) for s in range(2)]
    starts += _starts(lqr, K_star, 2, 1.0, seed=7)  # far, generic starts
    for K0 in starts:
        for rule in RULES:
            h = run(lqr, K0, rule, K_star=K_star, tol=_tol(rule, name), max_iter=60)
            for K in h.gains:
                assert lqr.is_stabilizing(K), (name, rule)
                assert lqr.discounted_radius(K) < 1
            assert np.all(np.isfinite(h.cost))
            # Armijo: each accepted step decreases the cost. Near K* the
            # decrease is below the rounding of J, so the separately rounded
            # costs may tie or tick up by a rounding unit; the accurate
            # difference (tested independently in test_cost_difference) may not.
            eps_J = 1e-12 * np.abs(h.cost[:-1])
            assert np.all(np.diff(h.cost) <= eps_J), (name, rule)
            for K, K_new in zip(h.gains[:-1], h.gains[1:]):
                assert float(lqr.cost_difference(K, K_new)) <= 0, (name, rule)


@pytest.mark.parametrize("params", [Armijo(), Armijo(c=0.5, shrink=0.7), Armijo(c=0.9, shrink=0.3, tries=60)])
def test_armijo_step_accepts_first_trial_satisfying_the_documented_rule(params):
    lqr, K_star = _system("pendulum")
    checked = 0
    for seed in range(3):
        pt = lqr.at(_near_boundary(lqr, K_star, seed=seed, target=0.99))
        for rule, initial in [("gradient", 1e-2), ("gradient", 10.0), ("natural", 5.0), ("newton", 4.0)]:
            D = direction(pt, rule)
            a, new = armijo_step(lqr, pt, D, initial, params)
            slope = _inner(pt.grad, D)
            J0 = float(pt.cost)
            assert slope < 0
            if a is None:
                # documented: no trial of the search was acceptable
                assert new is None
                for j in range(params.tries):
                    aj = initial * params.shrink**j
                    Kj = pt.K + aj * D
                    assert not (lqr.is_stabilizing(Kj) and float(lqr.at(Kj).cost) <= J0 + params.c * aj * slope)
                continue
            # the accepted trial: a = initial * shrink^i, stabilizing, Armijo inequality
            i = round(math.log(a / initial) / math.log(params.shrink))
            assert 0 <= i < params.tries
            assert a == pytest.approx(initial * params.shrink**i, rel=1e-12)
            assert lqr.is_stabilizing(new.K)
            torch.testing.assert_close(new.K, pt.K + a * D, rtol=0, atol=0)
            assert float(new.cost) <= J0 + params.c * a * slope
            # ... and the first such: every earlier trial was rejected
            for j in range(i):
                aj = initial * params.shrink**j
                Kj = pt.K + aj * D
                if lqr.is_stabilizing(Kj):
                    assert float(lqr.at(Kj).cost) > J0 + params.c * aj * slope
            checked += i > 0
    assert checked >= 2  # searches were accepted after backtracking


def test_armijo_step_rejects_ascent_and_exhausted_searches():
    lqr, K_star = _system("random42")
    (K0,) = _starts(lqr, K_star, 1, 0.3, seed=1)
    pt = lqr.at(K0)
    D = direction(pt, "gradient")
    assert armijo_step(lqr, pt, -D, 1e-2) == (None, None)  # ascent direction
    assert armijo_step(lqr, pt, torch.zeros_like(D), 1.0) == (None, None)  # zero slope
    # one enormous trial only: leaves the stabilizing set, no acceptable step
    assert armijo_step(lqr, pt, D, 1e8, Armijo(tries=1)) == (None, None)
    a, new = armijo_step(lqr, pt, D, 1e8, Armijo(tries=60))
    assert a is not None and lqr.is_stabilizing(new.K)


# ---------------------------------------------------------------------------
# damped Newton at an indefinite Hessian
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["random42", "random52"])
@pytest.mark.parametrize("damping", ["diagonal", "eigen"])
def test_damped_newton_direction_is_descent_at_indefinite_hessian(name, damping):
    lqr, K_star = _system(name)
    K = _indefinite_point(lqr, K_star)
    pt = lqr.at(K)
    H, g = pt.hessian, vec(pt.grad)
    lam = torch.linalg.eigvalsh(H)
    assert lam[0] < 0 < lam[-1]
    D = direction(pt, "newton", damping)
    delta = _damped_solve(H, g, damping)[1]
    assert float(g @ vec(D)) < 0
    assert delta > 0
    eye = torch.eye(H.shape[0], dtype=F64)
    if damping == "diagonal":
        assert float(torch.linalg.eigvalsh(H + delta * eye)[0]) > 0
        # and it solves the damped system
        torch.testing.assert_close((H + delta * eye) @ vec(D), -g, rtol=1e-8, atol=1e-10 * float(g.norm()))
        # delta is on the documented grid 1e-10 max|H| * 2^k, the first that works
        base = 1e-10 * float(H.abs().max())
        k = round(math.log2(delta / base))
        assert delta == pytest.approx(base * 2**k, rel=1e-12)
        assert float(torch.linalg.eigvalsh(H + (delta / 2) * eye)[0]) <= 1e-12 * float(H.abs().max())
    else:
        # eigenvalues replaced by their absolute values: the shift covers -lambda_min
        assert delta >= -float(lam[0]) - 1e-12
        U = torch.linalg.eigh(H).eigenvectors
        H_mod = U @ torch.diag(lam.abs()) @ U.mT
        torch.testing.assert_close(H_mod @ vec(D), -g, rtol=1e-8, atol=1e-10 * float(g.norm()))
    # the undamped Newton step is not a descent direction here in general, but
    # a run with either damping from this point still converges
    h = run(lqr, K, "newton", damping=damping, K_star=K_star, tol=1e-8, max_iter=100)
    assert h.converged
    assert h.min_eig[0] < 0 and h.shift[0] > 0


def test_newton_cg_direction_is_descent_at_indefinite_hessian():
    lqr, K_star = _system("random42")
    pt = lqr.at(_indefinite_point(lqr, K_star))
    D = direction(pt, "newton_cg")
    assert _inner(pt.grad, D) < 0


def test_positive_definite_hessian_gets_no_damping():
    lqr, K_star = _system("random42")
    (K,) = _starts(lqr, K_star, 1, 0.01, seed=2)
    pt = lqr.at(K)
    assert float(torch.linalg.eigvalsh(pt.hessian)[0]) > 0
    assert _damped_solve(pt.hessian, vec(pt.grad), "diagonal")[1] == 0.0
    D0, D1 = direction(pt, "newton", "diagonal"), direction(pt, "newton", "none")
    torch.testing.assert_close(D0, D1, rtol=1e-10, atol=1e-14)
    exact = -torch.linalg.solve(pt.hessian, vec(pt.grad))
    torch.testing.assert_close(vec(D0), exact, rtol=1e-10, atol=1e-14)


# ---------------------------------------------------------------------------
# Gauss-Newton with unit step is Hewer's policy iteration
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name,scale", SYSTEMS + [("random52", 0.3)])
def test_unit_step_gauss_newton_is_hewer(name, scale):
    lqr, K_star = _system(name)
    for K0 in _starts(lqr, K_star, 2, scale, seed=5):
        gn = run(lqr, K0, "gauss_newton", line_search="fixed", step_size=1, tol=None, max_iter=5)
        hw = [K0]  # Hewer's policy iteration, K+ = gamma G^{-1} B'PA, by the Riccati gain formula
        for _ in range(5):
            hw.append(riccati_gain(lqr, lqr.value_matrix(hw[-1])))
        assert gn.iterations == 5
        scale_K = max(1.0, float(K_star.abs().max()))
        assert np.abs(gn.gains - torch.stack(hw).numpy()).max() < 1e-10 * scale_K
        # policy iteration is monotone
        assert np.all(np.diff(gn.cost) <= 1e-12 * gn.cost[0])
        # both actually move (the comparison is not trivially between constants)
        assert np.abs(gn.gains[1] - gn.gains[0]).max() > 1e-3


@pytest.mark.parametrize("name", ["scalar", "pendulum", "random42", "random52"])
def test_unit_gauss_newton_step_matches_hewers_formula(name):
    lqr, K_star = _system(name)
    for K in _starts(lqr, K_star, 2, 0.3, seed=6):
        P = lqr.value_matrix(K)
        A, B, R, g = lqr.A, lqr.B, lqr.R, lqr.gamma
        expected = g * torch.linalg.inv(R + g * B.T @ P @ B) @ B.T @ P @ A
        D = direction(lqr.at(K), "gauss_newton")
        torch.testing.assert_close(K + D, expected, rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------------------
# first fixed-step iterate on the scalar system, by hand
# ---------------------------------------------------------------------------

A_, B_, Q_, R_, S0_, SW_, G_ = 1.2, 0.8, 0.7, 0.3, 1.0, 0.5, 0.9


def _scalar_closed_forms(k):
    acl = A_ - B_ * k
    denom = 1 - G_ * acl**2
    p = (Q_ + R_ * k**2) / denom
    sigma_eff = S0_ + G_ / (1 - G_) * SW_
    sigma = sigma_eff / denom
    e = R_ * k - G_ * B_ * p * acl
    grad = 2 * e * sigma
    gn = 2 * sigma * (R_ + G_ * B_**2 * p)
    return dict(p=p, sigma=sigma, e=e, grad=grad, gn=gn, cost=p * sigma_eff)


def _scalar_grad(k):
    return _scalar_closed_forms(k)["grad"]


@pytest.fixture(scope="module")
def scalar_case():
    lqr = scalar(a=A_, b=B_, q=Q_, r=R_, sigma0=S0_, sigma_w=SW_, gamma=G_)
    k_star = float(lqr.optimal_gain())
    k0 = k_star + 0.25
    assert lqr.is_stabilizing([[k0]])
    return lqr, k0


def test_scalar_closed_forms_match_library(scalar_case):
    lqr, k0 = scalar_case
    cf = _scalar_closed_forms(k0)
    pt = lqr.at([[k0]])
    assert float(pt.P) == pytest.approx(cf["p"], rel=1e-12)
    assert float(pt.Sigma) == pytest.approx(cf["sigma"], rel=1e-12)
    assert float(pt.grad) == pytest.approx(cf["grad"], rel=1e-12)
    assert float(pt.cost) == pytest.approx(cf["cost"], rel=1e-12)


@pytest.mark.parametrize(
    "rule,step_size",
    [("gradient", 1e-3), ("natural", 0.5), ("natural", 0.1), ("gauss_newton", 1.0), ("gauss_newton", 0.5),
     ("newton", 1.0), ("newton", 0.5)],
)
def test_first_fixed_step_iterate_by_hand(scalar_case, rule, step_size):
    lqr, k0 = scalar_case
    cf = _scalar_closed_forms(k0)
    if rule == "gradient":
        k1 = k0 - step_size * cf["grad"]
    elif rule == "natural":
        k1 = k0 - step_size * 2 * cf["e"]
    elif rule == "gauss_newton":
        k1 = k0 - step_size * cf["grad"] / cf["gn"]
    else:
        h = 1e-5
        second = (_scalar_grad(k0 + h) - _scalar_grad(k0 - h)) / (2 * h)
        assert second > 0  # no damping at this start
        k1 = k0 - step_size * cf["grad"] / second
    hist = run(lqr, [[k0]], rule, line_search="fixed", step_size=step_size, tol=None, max_iter=1)
    assert hist.iterations == 1
    assert hist.gains[0].item() == k0
    assert hist.gains[1].item() == pytest.approx(k1, rel=1e-8, abs=1e-12)
    assert hist.gains[1].item() != pytest.approx(k0, rel=1e-6)  # it moved
    assert hist.step[0] == step_size
    if rule == "newton":
        assert hist.shift[0] == 0.0


# ---------------------------------------------------------------------------
# Newton-CG
# ---------------------------------------------------------------------------


def test_newton_cg_agrees_with_newton_near_optimum():
    lqr, K_star = _system("random52")
    for K0 in _starts(lqr, K_star, 3, 0.01, seed=8):
        pt = lqr.at(K0)
        H, g = pt.hessian, vec(pt.grad)
        lam_min = float(torch.linalg.eigvalsh(H)[0])
        assert lam_min > 0
        # the truncated CG step is within its residual tolerance of the Newton step:
        # |d_cg - d_N| <= |H d_cg + g| / lambda_min <= min(0.5, sqrt|g|) |g| / lambda_min
        D_cg = direction(pt, "newton_cg")
        D_n = direction(pt, "newton", "none")
        gn = float(g.norm())
        eta = min(0.5, math.sqrt(gn)) * gn
        assert float((H @ vec(D_cg) + g).norm()) <= eta * (1 + 1e-8)
        assert float(torch.linalg.matrix_norm(D_cg - D_n)) <= eta / lam_min * (1 + 1e-8)
        assert float(torch.linalg.matrix_norm(D_cg - D_n)) < 0.5 * float(torch.linalg.matrix_norm(D_n))

        hn = run(lqr, K0, "newton", K_star=K_star, tol=1e-9, max_iter=50)
        hc = run(lqr, K0, "newton_cg", K_star=K_star, tol=1e-9, max_iter=50)
        assert hn.converged and hc.converged
        assert hc.iterations <= 2 * hn.iterations + 3
        assert hn.iterations <= hc.iterations + 1
        e1 = np.linalg.norm(hn.gains[1] - hc.gains[1])
        assert e1 < 0.5 * float(torch.linalg.matrix_norm(K0 - K_star))
        np.testing.assert_allclose(hc.K, hn.K, rtol=0, atol=2e-9)


def test_newton_cg_uses_only_hessian_vector_products(monkeypatch):
    lqr = random_system(5, 2, seed=3)  # fresh: no cached Hessian anywhere
    K_star = lqr.optimal_gain().detach()
    (K0,) = _starts(lqr, K_star, 1, 0.05, seed=9)

    def forbidden(self):
        raise AssertionError("newton_cg formed the Hessian")

    for attr in ("hessian", "transition_term"):
        monkeypatch.setattr(PolicyPoint, attr, property(forbidden))
    calls = {"hvp": 0}
    original = PolicyPoint.hvp

    def counting_hvp(self, V):
        calls["hvp"] += 1
        return original(self, V)

    monkeypatch.setattr(PolicyPoint, "hvp", counting_hvp)
    h = run(lqr, K0, "newton_cg", K_star=K_star, tol=1e-8, max_iter=50)
    assert h.converged
    assert calls["hvp"] > 0
    assert np.all(np.isnan(h.lambda_share)) and np.all(np.isnan(h.min_eig))
    # the monkeypatch is effective: Newton itself now fails
    with pytest.raises(AssertionError, match="formed the Hessian"):
        run(lqr, K0, "newton", K_star=K_star, tol=1e-8, max_iter=5)


# ---------------------------------------------------------------------------
# History
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("diagnostics", [False, True])
def test_history_fields(rule, diagnostics):
    lqr, K_star = _system("random42")
    (K0,) = _starts(lqr, K_star, 1, 0.3, seed=10)
    h = run(lqr, K0, rule, K_star=K_star, tol=1e-6, max_iter=3000, diagnostics=diagnostics)
    assert isinstance(h, History)
    assert h.converged
    N = h.iterations + 1
    assert h.iterations >= 1
    assert h.gains.shape == (N, lqr.m, lqr.n) and h.thetas.shape == (N, lqr.m * lqr.n)
    for arr in (h.cost, h.error, h.grad_norm, h.relative_grad, h.step, h.shift, h.negative_curvature,
                h.lambda_share, h.min_eig, h.evaluations, h.time):
        assert isinstance(arr, np.ndarray) and arr.shape == (N,)
    np.testing.assert_array_equal(h.gains[0], K0.numpy())
    np.testing.assert_array_equal(h.K, h.gains[-1])
    np.testing.assert_array_equal(h.thetas, h.gains.transpose(0, 2, 1).reshape(N, -1))  # theta = vec(K)
    assert h.rule == rule
    assert h.line_search == "armijo"
    newton = rule in ("newton", "newton_gn")
    assert h.damping == ("diagonal" if newton else "none")
    # time and evaluations: nonnegative, nondecreasing
    assert h.time[0] >= 0 and np.all(np.diff(h.time) >= 0)
    assert h.evaluations[0] == 1 and np.all(np.diff(h.evaluations) >= 1)
    # step / shift: what took iterate k to k+1, NaN at the last one
    assert math.isnan(h.step[-1]) and math.isnan(h.shift[-1])
    assert np.all(np.isfinite(h.step[:-1])) and np.all(h.step[:-1] > 0)
    assert np.all(h.step[:-1] <= _DEFAULT_STEP[rule])
    assert np.all(np.isfinite(h.shift[:-1])) and np.all(h.shift[:-1] >= 0)
    if not newton:
        assert np.all(h.shift[:-1] == 0)
    if rule != "newton_cg":
        assert not h.negative_curvature.any()
    # cost, error, gradient norms recomputed from the gains
    for k in range(N):
        pt = lqr.at(h.gains[k])
        assert h.cost[k] == pytest.approx(float(pt.cost), rel=1e-12)
        assert h.grad_norm[k] == pytest.approx(float(pt.grad.norm()), rel=1e-10)
        assert h.relative_grad[k] == pytest.approx(lqrlib.relative_gradient(pt), rel=1e-10)
        assert h.error[k] == pytest.approx(np.linalg.norm(h.gains[k] - K_star.numpy()), rel=1e-12)
    assert np.all(np.diff(h.cost) <= 0)
    # Lambda share and smallest eigenvalue: where the Hessian was computed
    if diagnostics or newton:
        assert np.all(np.isfinite(h.lambda_share)) and np.all(np.isfinite(h.min_eig))
        assert np.all(h.lambda_share >= 0) and np.all(h.lambda_share <= 1.5)
        for k in (0, N - 1):
            Hk = lqr.at(h.gains[k]).hessian
            assert h.min_eig[k] == pytest.approx(float(torch.linalg.eigvalsh(Hk)[0]), rel=1e-8, abs=1e-12)
        # Lambda vanishes at the optimum: the share drops by orders of magnitude
        assert h.lambda_share[-1] < 1e-3 * max(h.lambda_share[0], 1e-3)
    else:
        assert np.all(np.isnan(h.lambda_share)) and np.all(np.isnan(h.min_eig))


def test_history_error_uses_given_K_star_and_defaults_to_optimum():
    lqr, K_star = _system("pendulum")
    (K0,) = _starts(lqr, K_star, 1, 0.5, seed=11)
    ref = K_star + torch.tensor([[0.3, -0.2]], dtype=F64)
    h = run(lqr, K0, "natural", K_star=ref, tol=None, max_iter=5)
    expected = [np.linalg.norm(K - ref.numpy()) for K in h.gains]
    np.testing.assert_allclose(h.error, expected, rtol=1e-13)
    assert not h.converged and h.reason == "max_iter reached"
    # tol given, K_star omitted: the optimum is computed
    h = run(lqr, K0, "gauss_newton", tol=1e-8, max_iter=20)
    expected = [np.linalg.norm(K - K_star.numpy()) for K in h.gains]
    np.testing.assert_allclose(h.error, expected, rtol=1e-8, atol=1e-10)
    assert h.converged
    # neither tol nor K_star: no error available
    h = run(lqr, K0, "gauss_newton", tol=None, max_iter=2)
    assert np.all(np.isnan(h.error))


def test_history_grad_tol_and_max_iter_zero():
    lqr, K_star = _system("random42")
    (K0,) = _starts(lqr, K_star, 1, 0.3, seed=12)
    h = run(lqr, K0, "newton", tol=None, grad_tol=1e-6, max_iter=50)  # relative: scale-free
    assert h.converged and "relative gradient" in h.reason
    assert h.relative_grad[-1] <= 1e-6 and np.all(h.relative_grad[:-1] > 1e-6)
    scaled = lqrlib.LQR(lqr.A, lqr.B, 1e6 * lqr.Q, 1e6 * lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma)
    hs = run(scaled, K0, "newton", tol=None, grad_tol=1e-6, max_iter=50)
    np.testing.assert_allclose(hs.gains, h.gains, rtol=1e-6, atol=1e-9)  # same path, same stop
    h0 = run(lqr, K0, "gradient", K_star=K_star, max_iter=0)
    assert h0.iterations == 0 and len(h0.gains) == 1
    assert math.isnan(h0.step[0]) and not h0.converged
    # vec(K0) is accepted as well as the m x n matrix
    hv = run(lqr, vec(K0), "gauss_newton", K_star=K_star, max_iter=3)
    hm = run(lqr, K0, "gauss_newton", K_star=K_star, max_iter=3)
    np.testing.assert_array_equal(hv.gains, hm.gains)


def test_unknown_keywords_and_wrong_types_are_refused(pend):
    lqr, K0 = pend
    with pytest.raises(TypeError):
        lqrlib.run(lqr, K0, "gradient", grad_tolerance=1e-8)  # explicit signature, no **kwargs
    with pytest.raises(LQRInputError, match="policy"):
        lqrlib.run(lqr, K0, "gradient", policy="full")
    with pytest.raises(LQRInputError, match="armijo"):
        lqrlib.run(lqr, K0, "gradient", armijo=dict(c=0.5))


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pend():
    lqr, K_star = _system("pendulum")
    (K0,) = _starts(lqr, K_star, 1, 0.5, seed=13)
    return lqr, K0


def test_non_stabilizing_start_raises(pend):
    lqr, _ = pend
    K_bad = torch.zeros(1, 2, dtype=F64)  # the pendulum is open-loop unstable
    assert not lqr.is_stabilizing(K_bad)
    with pytest.raises(NotStabilizingError, match="K0 is not gamma-stabilizing"):
        run(lqr, K_bad, "gradient")
    with pytest.raises(ValueError, match="K0 is not gamma-stabilizing"):
        run(lqr, K_bad, "newton", line_search="fixed")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(rule="newtn"), "rule"),
        (dict(rule="Newton"), "rule"),
        (dict(rule="gradient", line_search="wolfe"), "line_search"),
        (dict(rule="hewer"), "rule"),
        (dict(rule="newton", damping="levenberg"), "damping"),
        (dict(rule="gradient", damping=None), "damping"),
        (dict(rule="gradient", tol=0), "tol"),
        (dict(rule="gradient", tol=-1e-8), "tol"),
        (dict(rule="gradient", tol=float("nan")), "tol"),
        (dict(rule="gradient", tol=float("inf")), "tol"),
        (dict(rule="gradient", grad_tol=-1.0), "grad_tol"),
        (dict(rule="gradient", grad_tol=float("nan")), "grad_tol"),
        (dict(rule="gradient", max_iter=-1), "max_iter"),
        (dict(rule="gradient", max_iter=2.0), "max_iter"),
        (dict(rule="gradient", max_iter=10.5), "max_iter"),
        (dict(rule="gradient", max_iter=True), "max_iter"),
        (dict(rule="gradient", max_iter="10"), "max_iter"),
        (dict(rule="gradient", step_size=0), "step_size"),
        (dict(rule="gradient", step_size=-0.1), "step_size"),
        (dict(rule="natural", line_search="fixed", step_size=float("nan")), "step_size"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(pend, kwargs, match):
    lqr, K0 = pend
    with pytest.raises(ValueError, match=rf"\b{match}\b") as info:
        run(lqr, K0, **kwargs)
    assert isinstance(info.value, LQRInputError)


def test_every_rule_has_a_default_step():
    assert set(RULES) == set(_DEFAULT_STEP)
    assert all(_DEFAULT_STEP[r] > 0 for r in RULES)


@pytest.mark.parametrize(
    "kwargs", [dict(c=2), dict(c=0), dict(c=1), dict(shrink=1.0), dict(shrink=0), dict(tries=0), dict(tries=2.5)]
)
def test_armijo_parameters_validated(kwargs):
    with pytest.raises(ValueError):
        Armijo(**kwargs)


@pytest.mark.parametrize(
    "name,rule,step_size",
    [("pendulum", "gradient", 1.0), ("scalar", "natural", 50.0), ("random42", "gauss_newton", 40.0),
     ("random42", "newton", 40.0)],
)
def test_fixed_step_leaving_stabilizing_set_stops_cleanly(name, rule, step_size):
    lqr, K_star = _system(name)
    (K0,) = _starts(lqr, K_star, 1, 0.3, seed=14)
    h = run(lqr, K0, rule, line_search="fixed", step_size=step_size, K_star=K_star, max_iter=10**6)
    assert not h.converged
    assert "stabilizing" in h.reason
    assert h.iterations < 50
    assert np.all(np.isfinite(h.cost)) and np.all(np.isfinite(h.error))
    assert all(lqr.is_stabilizing(K) for K in h.gains)
    # the rejected update really leaves the set
    K = torch.as_tensor(h.K)
    assert not lqr.is_stabilizing(K + step_size * direction(lqr.at(K), rule))
    assert math.isnan(h.step[-1])


def test_damped_solve_rejects_unknown_damping_and_makes_descent(pend):
    with pytest.raises(ValueError, match="damping must be one of"):
        direction(pend[0].at(pend[1]), "newton", "levenberg")
    H = torch.tensor([[2.0, 0.0], [0.0, -1.0]], dtype=torch.float64)
    g = torch.tensor([1.0, 1.0], dtype=torch.float64)
    for rule in ("diagonal", "eigen"):
        d, delta = _damped_solve(H, g, rule)
        assert float(g @ d) < 0 and delta > 1.0  # shifted past the eigenvalue -1
    d, delta = _damped_solve(H, g, "none")
    assert delta == 0.0 and torch.allclose(H @ d, -g)


@pytest.mark.exact("the first trial gain is exactly on the boundary: (z - 3/4)(z^2 - 3z/20 + 5/4), |z|^2 = 1/gamma")
def test_armijo_step_treats_a_boundary_trial_as_not_stabilizing():
    # issue 24: a trial gain that the constructor accepted and the Stein solver then refused raised
    # from inside the search; with one stability decision the trial is built and evaluated, or shrunk
    lqr, C = systems.output_feedback_example()
    t = np.linspace(-2, 2, 21)  # t[12] = 0.4 + 4e-16, t[11] = 0.2 + 2e-16, as in the landscape test
    K_b = torch.tensor([[t[12], t[11]]], dtype=torch.float64) @ torch.as_tensor(C)
    assert abs(lqr.discounted_radius(K_b) - 1) < 1e-12
    K_star = lqr.optimal_gain()
    K0 = K_star - 0.1 * (K_b - K_star)  # so that D = K_b - K0 = 1.1 (K_b - K*) descends from K0
    pt = lqr.at(K0)
    D = K_b - K0
    assert _inner(pt.grad, D) < 0
    a, new = armijo_step(lqr, pt, D, 1.0)
    assert a is not None and 0 < a < 1  # the boundary is never accepted: J is infinite there
    assert lqr.is_stabilizing(new.K) and math.isfinite(float(new.cost))
