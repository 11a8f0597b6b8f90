"""The Stein solves and the warning contract (issue 10; the derivative estimates of issue 16).

Against the literal Kronecker solve in mpmath at 50 to 60 digits
(:func:`oracle.reference`, ``book/oracle.py``); the contract is stated in
:class:`lqrlib.IllConditionedWarning`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

import oracle
from conftest import ray_to_radius
from lqrlib import (
    LQR,
    IllConditionedWarning,
    LQRInputError,
    NotStabilizingError,
    SteinSolver,
    structured,
    systems,
)
from lqrlib.linalg import ERROR_FACTOR, solve_stein, stability_margin, warn_rtol
from numerics_helpers import I2, ORDINARY, no_warning, rel

# -- issue 10, case 1: stabilizing gains that doubling cannot handle ----------------------


class TestNonNormalClosedLoops:
    """Repeated squaring overflows or loses its digits on strongly non-normal
    closed loops; the Schur solve takes over, and nothing contradicts is_stabilizing."""

    @pytest.mark.parametrize("cond, seed", [(1e5, 2), (1e6, 3), (3e5, 4)])
    def test_schur_fallback_matches_mpmath(self, cond, seed):
        lqr, K = oracle.margin_system(0.05, cond=cond, n=3, m=1, seed=seed)
        ref = oracle.reference(lqr, K, dps=60)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            pt = lqr.at(K)
            assert pt.stein.path == "schur"  # |F|^2 beyond 1/sqrt(eps): doubling is not trusted
            errs = [rel(pt.cost, ref["cost"]), rel(pt.grad, ref["grad"]), rel(pt.hessian, ref["hessian"])]
        # within the documented estimate, and usable: a few-ulp change of the data moves these errors by
        # a factor of 2 or more (1e-6 to 2e-5 under the rounding fuzz), so the plain bound has a margin of 5
        assert max(errs) <= pt.stein.error_estimate()
        assert max(errs) < 1e-4

    @pytest.mark.parametrize("seed, direction", [(0, 0), (0, 1), (3, 0)])
    def test_stabilizing_gain_is_evaluated_not_refused(self, seed, direction):
        """random_system(30, 1, seed), K = K* + t D with rho(sqrt(gamma) Acl) = 0.967."""
        lqr = systems.random_system(30, 1, seed)
        # K* itself is judged ill-conditioned (closed-loop Stein condition ~1e15 at K*): issue 16, case 4
        with pytest.warns(IllConditionedWarning, match=r"K\* with an estimated relative forward error"):
            K_star = lqr.optimal_gain()
        gen = torch.Generator().manual_seed(100 * seed + direction)
        D = torch.randn(K_star.shape, generator=gen, dtype=torch.float64)
        K = K_star + ray_to_radius(lqr, K_star, D, 0.967, hi=1e-6, steps=60) * D
        assert lqr.is_stabilizing(K)
        # doubling alone cannot sum this series; it says so, and does not call a stabilizing gain unstable
        with pytest.raises(LQRInputError, match="did not decay") as err:
            SteinSolver(lqr.closed_loop(K), lqr.gamma, algorithm="doubling", warn=False)
        assert not isinstance(err.value, NotStabilizingError)
        # the default path evaluates it, and says that float64 cannot be trusted here
        with pytest.warns(IllConditionedWarning, match=r"ill-conditioned.*Schur method"):
            J = lqr.cost(K)
        assert math.isfinite(float(J)) and float(J) > 0
        assert lqr.at(K).stein.condition > 1e12  # transient growth squared

    def test_autograd_through_schur_path(self):
        A = torch.tensor([[0.5, 2e4, 0.0], [0.0, 0.6, 1.0], [0.0, 0.0, -0.4]], dtype=torch.float64)
        C = torch.tensor([[2.0, 0.1, 0.0], [0.1, 1.0, 0.2], [0.0, 0.2, 1.5]], dtype=torch.float64)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            assert SteinSolver(A, 0.9).path == "schur"
            for adjoint in (False, True):
                X = SteinSolver(A, 0.9).solve_adjoint(C) if adjoint else SteinSolver(A, 0.9).solve(C)
                assert rel(X, solve_stein(A, C, 0.9, adjoint=adjoint, algorithm="kronecker").numpy()) < 1e-8
        # gradients and second derivatives of the custom adjoint rule, on a milder operator
        Am = (0.3 * torch.randn(4, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)).requires_grad_()
        Cm = torch.eye(4, dtype=torch.float64).requires_grad_()
        for adjoint in (False, True):
            def f(A, C, adjoint=adjoint):
                return getattr(SteinSolver(A, 0.9, algorithm="schur"), "solve_adjoint" if adjoint else "solve")(C)

            assert torch.autograd.gradcheck(f, (Am, Cm))
            assert torch.autograd.gradgradcheck(f, (Am, Cm))

    def test_autograd_hessian_of_cost_on_schur_path(self):
        lqr, K = oracle.margin_system(0.05, cond=1e5, n=3, m=1, seed=2)
        ref = oracle.reference(lqr, K, dps=60)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            H = torch.autograd.functional.hessian(lambda k: lqr.cost(k.reshape(1, 3)), K.reshape(-1).clone())
            k = K.reshape(-1).clone().requires_grad_()
            (g,) = torch.autograd.grad(lqr.cost(k.reshape(1, 3)), k)
            assert lqr.at(K).stein.path == "schur"
        assert rel(g, ref["grad"]) < 1e-5
        assert rel(H, ref["hessian"]) < 1e-5

    @pytest.mark.parametrize("rho, cond", [(1.0 + 1e-9, 1.0), (1.01, 1e5), (2.0, 1e5)])
    def test_refusals_agree_with_is_stabilizing(self, rho, cond):
        # (with cond(W) = 1e5 the eigenvalues themselves are only known to ~1e-6)
        lqr, _ = oracle.margin_system(0.05, cond=cond, n=3, m=1, seed=2)
        A = lqr.A * (rho / 0.95)
        bad = LQR(A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma)
        K = torch.zeros(1, 3, dtype=torch.float64)
        assert not bad.is_stabilizing(K)
        with pytest.raises(NotStabilizingError, match="not gamma-stabilizing"):
            bad.cost(K)
        with pytest.raises(NotStabilizingError, match="not a contraction.*gamma_stability"):
            SteinSolver(bad.closed_loop(K), bad.gamma, algorithm="schur")


# -- issue 10, case 2: the eigenbasis contraction of Lambda in float32 --------------------


class TestEigenbasisThreshold:
    """The eigenbasis contraction's error grows like cond(W) eps: its threshold depends on the dtype."""

    def test_cond_limit_per_dtype(self):
        assert structured.cond_limit(torch.float64) == structured.COND_MAX == 1e4
        eps32 = torch.finfo(torch.float32).eps
        assert structured.cond_limit(torch.float32) * eps32 == pytest.approx(structured.EIG_RTOL)

    @pytest.mark.parametrize("l1, l2, c", [(0.7, 0.7003, 1.0), (0.6, 0.6002, 0.5), (0.8, 0.8005, 2.0)])
    def test_nearly_defective_float32(self, l1, l2, c):
        A = np.array([[l1, c], [0.0, l2]])
        lqr = LQR(A, [[0.3], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        K = np.zeros((1, 2))
        ref = oracle.reference(lqr, K)
        cond_w = float(torch.linalg.cond(torch.linalg.eig(torch.as_tensor(A))[1]))
        assert 1e3 < cond_w < structured.COND_MAX  # below the float64 limit, far above float32's
        errs = oracle.relative_errors(lqr, K, ref, torch.float32)
        assert not errs["warned"] and errs["lambda_path"] == "directions"
        assert errs["hessian"] < 1e-5 and errs["hvp"] < 1e-5
        # Lambda itself (float32 takes the directional path here) ...
        low = oracle.in_dtype(lqr, torch.float32)  # the same problem in float32 (not fuzzed again)
        lam_ref = (ref["hessian"] - lqr.gauss_newton(K).numpy()) / 0.9
        assert rel(low.transition_term(torch.zeros(1, 2)), lam_ref) < 1e-5
        # ... while float64 still contracts in the eigenbasis (cond(W) < 1e4), accurately: a similarity
        # by W on both sides carries cond(W)^2 eps (2.2e-10 seen under the rounding fuzz, bound 5e-9 here)
        assert rel(lqr.transition_term(K), lam_ref) < cond_w**2 * torch.finfo(torch.float64).eps
        assert structured.cond_limit(torch.float32) < cond_w <= structured.cond_limit(torch.float64)


# -- issue 10, case 6 and issue 16: warn when the answer may be inaccurate ---------------


class TestIllConditionedWarning:
    @pytest.mark.parametrize("cond", [1.0, 10.0, 100.0])
    @pytest.mark.parametrize("margin", [1e-1, 1e-3, 1e-5, 1e-7, 1e-9, 1e-11, 1e-13])
    def test_contract_float64(self, margin, cond):
        """No warning => relative error below 1e-6; a warning whenever the estimate says so."""
        lqr, K = oracle.margin_system(margin, cond=cond, n=3, m=1, seed=1)
        ref = oracle.reference(lqr, K, dps=60)
        try:
            errs = oracle.relative_errors(lqr, K, ref, torch.float64)
        except NotStabilizingError:
            # the eigenvalues of a loop with cond(U) are known to about cond(U) eps: a margin below a
            # few dozen of that is within rounding of the boundary, where a refusal is honest
            assert margin < 64 * cond * torch.finfo(torch.float64).eps
            return
        warned = errs["warned"]
        worst = max(errs[k] for k in ("cost", "grad", "hessian", "hvp"))
        if not warned:
            assert worst < warn_rtol(torch.float64)
        assert warned == (errs["estimate"] > warn_rtol(torch.float64)) or abs(
            math.log10(errs["estimate"] / warn_rtol(torch.float64))
        ) < 1  # the cheap check and the exact estimate agree away from the threshold
        if margin <= 1e-11:
            assert warned

    @pytest.mark.parametrize("margin", [1e-1, 1e-2, 1e-3, 1e-4, 1e-6])
    def test_contract_float32(self, margin):
        lqr, K = oracle.margin_system(margin, cond=3.0, n=3, m=1, seed=2)
        ref = oracle.reference(lqr, K, dps=50)
        if margin < 2 * stability_margin(3, torch.float32):
            # within a few float32 ulps of the boundary: lqrlib's one stability decision may refuse
            # (rho < 1 - 4 n eps is not resolvable there); if it evaluates, it must warn (below)
            try:
                errs = oracle.relative_errors(lqr, K, ref, torch.float32)
            except NotStabilizingError as err:
                assert "expected < 1 - 4 n eps" in str(err)
                return
        else:
            errs = oracle.relative_errors(lqr, K, ref, torch.float32)
        warned = errs["warned"]
        worst = max(errs[k] for k in ("cost", "grad", "hessian", "hvp"))
        if not warned:
            assert worst < warn_rtol(torch.float32)
        if margin <= 1e-4:
            assert warned

    def test_message(self):
        lqr, K = oracle.margin_system(1e-12, n=3, seed=1)
        match = r"relative error up to about .* in torch\.float64 \(bound 1e-06"
        with pytest.warns(IllConditionedWarning, match=match):
            lqr.cost(K)

    @pytest.mark.parametrize("name", list(ORDINARY))
    def test_ordinary_problems_do_not_warn(self, name):
        lqr = ORDINARY[name]()
        with no_warning():
            K_star = lqr.optimal_gain()
            gains = [K_star]
            gen = torch.Generator().manual_seed(7)
            for _ in range(3):
                D = torch.randn(K_star.shape, generator=gen, dtype=torch.float64)
                K = K_star + 0.5 * D
                while not lqr.is_stabilizing(K):
                    K = K_star + (K - K_star) / 2
                gains.append(K)
            for K in gains:
                pt = lqr.at(K)
                pt.cost, pt.grad, pt.hessian
                pt.hvp(torch.ones(lqr.m, lqr.n, dtype=torch.float64))
                lqr.natural_direction(K)
                assert pt.stein.path == "doubling"
                assert ERROR_FACTOR * pt.stein.condition * 2.2e-16 < 1e-6
                # the derivative estimates (issue 16) are below the bound too, with a margin
                lam = float(torch.linalg.vector_norm(pt.transition_term))
                est = pt.accuracy.estimates(lam_norm=lam)
                assert max(est[k] for k in ("E", "grad", "hessian")) < 0.5 * warn_rtol(torch.float64)




class TestDoublingErrorModel:
    """The doubling path's constant grows with the transient growth of its powers (issue 26)."""

    @pytest.mark.parametrize("cond, margin, seed", [(3000, 1e-3, 6), (3000, 1e-4, 6), (1e4, 1e-2, 4), (1000, 1e-3, 5),
                                                    (300, 1e-2, 0), (30, 1e-4, 1)])
    def test_values_within_the_path_estimate_or_warned(self, cond, margin, seed):
        # margin_system(1e-3, cond=3000, seed=6): P, Sigma and the cost were off by 1.3e-6, silently,
        # against ERROR_FACTOR cond eps; the estimate is now error_factor cond eps
        lqr, K = oracle.margin_system(margin, cond=cond, seed=seed)
        ref = oracle.reference(lqr, K, dps=40)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pt = lqr.at(K)
            values = {"P": pt.P, "Sigma": pt.Sigma, "cost": pt.cost}
        warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
        err = max(rel(values[k], ref[k]) for k in values)
        assert err <= pt.stein.error_estimate()
        assert err <= 1e-6 or warned


class TestValueAskedAlone:
    """P, Sigma or the cost asked alone, on a fresh point, is judged as it is with the gradient (issue 26)."""

    @staticmethod
    def blind_slow_mode(margin, blind, seed=0):
        # a normal closed loop (K = 0) with one slow mode at 1 - margin; Q (or Sigma_eff) does not see it
        rng = np.random.default_rng(seed)
        Orth, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        g = 0.9
        A = Orth @ np.diag([1 - margin, 0.5, 0.3]) @ Orth.T / math.sqrt(g)
        v = Orth[:, :1]
        W = np.eye(3) - v @ v.T  # PSD, blind to v
        Q, S = (W, np.eye(3)) if blind == "Q" else (np.eye(3), W)
        return LQR(A, rng.standard_normal((3, 1)), Q, np.eye(1), S, S if blind == "Sigma" else np.eye(3), g)

    @pytest.mark.parametrize("margin", [1e-13, 1e-14, 3e-15])
    @pytest.mark.parametrize("blind", ["Q", "Sigma"])
    @pytest.mark.parametrize("value", ["P", "Sigma", "cost"])
    def test_accurate_or_warned(self, margin, blind, value):
        lqr = self.blind_slow_mode(margin, blind)
        K = torch.zeros(1, 3, dtype=torch.float64)
        ref = oracle.reference(lqr, K, dps=60)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = getattr(lqr.at(K), value)
        warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
        assert rel(got, ref[value]) <= warn_rtol(torch.float64) or warned

    def test_the_estimate_is_the_gradients(self):
        # the value's warning fires exactly when the point's cost estimate (asked with the gradient) is over
        for margin in (1e-3, 1e-8, 1e-13):
            lqr = self.blind_slow_mode(margin, "Q")
            K = torch.zeros(1, 3, dtype=torch.float64)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                lqr.at(K).P
            est = lqr.at(K).accuracy.estimates()["cost"]
            if abs(math.log(est / warn_rtol(torch.float64))) > 1:  # away from the edge
                assert bool(caught) == (est > warn_rtol(torch.float64)), (margin, est)
