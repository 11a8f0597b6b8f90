"""Numerics that never lie (issue 10): every answer accurate, or a warning or an error that says why.

One test class per case of the issue, each on several instances of our own,
against independent references: the literal Kronecker solve in mpmath at 50
to 60 digits (:func:`lqrlib.accuracy.reference`), a Newton-Kleinman
iteration in mpmath for K*, or facts (a gain that stabilizes, a grid of gains
that does not).
"""

from __future__ import annotations

import contextlib
import math
import warnings

import mpmath
import numpy as np
import pytest
import torch

from lqrlib import (
    LQR,
    IllConditionedWarning,
    LQRInputError,
    NoStabilizingGainError,
    NotStabilizingError,
    RiccatiAccuracyError,
    SteinSolver,
    accuracy,
    structured,
    systems,
)
from lqrlib.linalg import ERROR_FACTOR, solve_stein_kronecker, warn_rtol
from lqrlib.riccati import is_stabilizable, riccati_residual, uncontrollable_modes, value_iteration

I2 = np.eye(2)


def rel(x, ref):
    x = x.detach().double().numpy() if isinstance(x, torch.Tensor) else np.asarray(x, dtype=float)
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


@contextlib.contextmanager
def no_warning():
    """Turn IllConditionedWarning into an error inside the block."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        yield


def mp_optimal_gain(lqr, K0, dps=50, steps=40):
    """K* by Newton-Kleinman (Hewer) in mpmath from a stabilizing K0: an oracle independent of scipy."""
    n, m = lqr.n, lqr.m
    with mpmath.workdps(dps):
        mp = mpmath.mp

        def M(t):
            a = np.asarray(t.detach().double().numpy() if isinstance(t, torch.Tensor) else t, dtype=float)
            return mp.matrix([[mp.mpf(float(x)) for x in row] for row in a])

        g = mp.mpf(lqr.gamma)
        A, B, Q, R, K = M(lqr.A), M(lqr.B), M(lqr.Q), M(lqr.R), M(K0)
        for _ in range(steps):
            Acl = A - B * K
            T = mp.eye(n * n)
            for i in range(n):
                for j in range(n):
                    for k in range(n):
                        for l in range(n):
                            T[i * n + k, j * n + l] -= g * Acl[j, i] * Acl[l, k]
            C = Q + K.T * R * K
            v = mp.lu_solve(T, mp.matrix([C[i, k] for i in range(n) for k in range(n)]))
            P = mp.matrix(n, n)
            for i in range(n):
                for k in range(n):
                    P[i, k] = v[i * n + k]
            K = mp.inverse(R + g * B.T * P * B) * (g * B.T * P * A)
        return np.array([[float(K[i, j]) for j in range(n)] for i in range(m)])


# -- case 1: stabilizing gains that doubling cannot handle --------------------------


class TestNonNormalClosedLoops:
    """Repeated squaring overflows or loses its digits on strongly non-normal
    closed loops; the Schur solve takes over, and nothing contradicts is_stabilizing."""

    @pytest.mark.parametrize("cond, seed", [(1e5, 2), (1e6, 3), (3e5, 4)])
    def test_schur_fallback_matches_mpmath(self, cond, seed):
        lqr, K = accuracy.margin_system(0.05, cond=cond, n=3, m=1, seed=seed)
        ref = accuracy.reference(lqr, K, dps=60)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            pt = lqr.at(K)
            assert pt.stein.path == "schur"  # |F|^2 beyond 1/sqrt(eps): doubling is not trusted
            errs = [rel(pt.cost, ref["cost"]), rel(pt.grad, ref["grad"]), rel(pt.hessian, ref["hessian"])]
        # within the documented estimate, and far better than the warning bound needs
        assert max(errs) <= pt.stein.error_estimate()
        assert max(errs) < 1e-5

    @pytest.mark.parametrize("seed, direction", [(0, 0), (0, 1), (3, 0)])
    def test_stabilizing_gain_is_evaluated_not_refused(self, seed, direction):
        """random_system(30, 1, seed), K = K* + t D with rho(sqrt(gamma) Acl) = 0.967."""
        lqr = systems.random_system(30, 1, seed)
        K_star = lqr.optimal_gain()
        D = torch.randn(K_star.shape, generator=torch.Generator().manual_seed(100 * seed + direction), dtype=torch.float64)
        lo, hi = 0.0, 1e-6  # bisect t so that the spectral radius is 0.967
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if lqr.discounted_radius(K_star + mid * D) < 0.967 else (lo, mid)
        K = K_star + lo * D
        assert lqr.is_stabilizing(K)
        with pytest.raises(NotStabilizingError, match="did not decay"):
            SteinSolver(lqr.closed_loop(K), lqr.gamma, algorithm="doubling", warn=False)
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
                assert rel(X, solve_stein_kronecker(A, C, 0.9, adjoint=adjoint).numpy()) < 1e-8
        # gradients and second derivatives of the custom adjoint rule, on a milder operator
        Am = (0.3 * torch.randn(4, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)).requires_grad_()
        Cm = torch.eye(4, dtype=torch.float64).requires_grad_()
        for adjoint in (False, True):
            f = lambda A, C: getattr(SteinSolver(A, 0.9, algorithm="schur"), "solve_adjoint" if adjoint else "solve")(C)
            assert torch.autograd.gradcheck(f, (Am, Cm))
            assert torch.autograd.gradgradcheck(f, (Am, Cm))

    def test_autograd_hessian_of_cost_on_schur_path(self):
        lqr, K = accuracy.margin_system(0.05, cond=1e5, n=3, m=1, seed=2)
        ref = accuracy.reference(lqr, K, dps=60)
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
        lqr, _ = accuracy.margin_system(0.05, cond=cond, n=3, m=1, seed=2)
        A = lqr.A * (rho / 0.95)
        bad = LQR(A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma)
        K = torch.zeros(1, 3, dtype=torch.float64)
        assert not bad.is_stabilizing(K)
        with pytest.raises(NotStabilizingError, match="not gamma-stabilizing"):
            bad.cost(K)
        with pytest.raises(NotStabilizingError, match="not a contraction.*Schur form"):
            SteinSolver(bad.closed_loop(K), bad.gamma, algorithm="schur")


# -- case 2: the eigenbasis contraction of Lambda in float32 ------------------------


class TestEigenbasisThreshold:
    """The eigenbasis contraction's error grows like cond(W) eps: its threshold depends on the dtype."""

    def test_cond_limit_per_dtype(self):
        assert structured.cond_limit(torch.float64) == structured.COND_MAX == 1e4
        assert structured.cond_limit(torch.float32) * torch.finfo(torch.float32).eps == pytest.approx(structured.EIG_RTOL)

    @pytest.mark.parametrize("l1, l2, c", [(0.7, 0.7003, 1.0), (0.6, 0.6002, 0.5), (0.8, 0.8005, 2.0)])
    def test_nearly_defective_float32(self, l1, l2, c):
        A = np.array([[l1, c], [0.0, l2]])
        lqr = LQR(A, [[0.3], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        K = np.zeros((1, 2))
        ref = accuracy.reference(lqr, K)
        cond_w = float(torch.linalg.cond(torch.linalg.eig(torch.as_tensor(A))[1]))
        assert 1e3 < cond_w < structured.COND_MAX  # below the float64 limit, far above float32's
        errs = accuracy.relative_errors(lqr, K, ref, torch.float32)
        assert not errs["warned"] and errs["lambda_path"] == "directions"
        assert errs["hessian"] < 1e-5 and errs["hvp"] < 1e-5
        # Lambda itself (float32 takes the directional path here) ...
        low = LQR(*(x.float() for x in (lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w)), 0.9)
        lam_ref = (ref["hessian"] - lqr.gauss_newton(K).numpy()) / 0.9
        assert rel(low.transition_term(torch.zeros(1, 2)), lam_ref) < 1e-5
        # ... while float64 still contracts in the eigenbasis (cond(W) < 1e4), accurately
        assert rel(lqr.transition_term(K), lam_ref) < 1e-10
        assert structured.cond_limit(torch.float32) < cond_w <= structured.cond_limit(torch.float64)


# -- case 3: value iteration that converges to a non-stabilizing solution ------------


class TestValueIteration:
    CASES = [
        (np.diag([1.2, 0.5]), I2, np.diag([0.0, 1.0])),
        (np.diag([1.5, 0.3]), np.array([[1.0], [1.0]]), np.diag([0.0, 2.0])),
        (np.array([[1.1, 0.0, 0.0], [0.0, 0.2, 1.0], [0.0, 0.0, 0.4]]), np.eye(3)[:, :2], np.diag([0.0, 1.0, 1.0])),
    ]

    @pytest.mark.parametrize("A, B, Q", CASES)
    def test_unobserved_unstable_mode_raises(self, A, B, Q):
        n, m = B.shape
        lqr = LQR(A, B, Q, np.eye(m), np.eye(n), np.eye(n), 0.9)
        with pytest.raises(RiccatiAccuracyError, match=r"not gamma-stabilizing.*solver='riccati'"):
            lqr.optimal_gain(solver="value_iteration")
        # the stabilizing solution exists, and the Riccati method returns it
        K = lqr.optimal_gain()
        assert lqr.discounted_radius(K) < 1
        np.testing.assert_allclose(K.numpy(), mp_optimal_gain(lqr, K), rtol=1e-9, atol=1e-12)
        assert not issubclass(RiccatiAccuracyError, NoStabilizingGainError)

    @pytest.mark.parametrize("A", [np.diag([0.8, 0.5]), np.array([[0.5, 1.0], [0.0, -0.3]])])
    def test_zero_state_weight(self, A):
        """Q = 0 with a stable A: P = 0 and K = 0 (no 0/0)."""
        lqr = LQR(A, I2, 0 * I2, I2, I2, I2, 0.9)
        P = value_iteration(lqr)
        assert float(P.abs().max()) == 0.0
        assert float(lqr.optimal_gain(solver="value_iteration").abs().max()) == 0.0
        assert float(lqr.optimal_gain().abs().max()) < 1e-14


# -- case 4: expensive control ---------------------------------------------------------


class TestExpensiveControl:
    @pytest.mark.parametrize("R", [1e10, 1e12, 1e14])
    @pytest.mark.parametrize("B", [[[1.0], [1.0]], [[1.0], [0.3]]])
    def test_gain_accurate_and_no_false_claim(self, R, B):
        lqr = LQR(np.diag([1.2, 0.5]), B, I2, [[R]], I2, I2, 0.9)
        K, P = lqr.optimal_gain(return_value_matrix=True)
        assert lqr.discounted_radius(K) < 1
        assert riccati_residual(lqr, P) < 1e-12
        ref = mp_optimal_gain(lqr, K)
        assert abs(K[0, 0].item() - ref[0, 0]) <= 1e-9 * abs(ref[0, 0])
        # the tiny entry is right relative to the gain's size (it is rounding-level there)
        assert float(np.abs(K.numpy() - ref).max()) <= 1e-9 * float(np.abs(ref).max())
        # the same problem scaled (Q / R, R = 1) has the same gain
        scaled = LQR(np.diag([1.2, 0.5]), B, I2 / R, [[1.0]], I2, I2, 0.9)
        np.testing.assert_allclose(scaled.optimal_gain().numpy(), K.numpy(), rtol=1e-8, atol=1e-10 * float(K.abs().max()))

    def test_inaccurate_solver_is_named(self):
        """random_system(30, 1, 1): scipy's DARE is far off and no Hewer step can repair it."""
        lqr = systems.random_system(30, 1, 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            with pytest.raises(RiccatiAccuracyError, match=r"Riccati residual.*does not mean that no stabilizing gain exists"):
                lqr.optimal_gain()


# -- case 5: stabilizability relative to the data's scale ------------------------------


class TestStabilizability:
    @pytest.mark.parametrize("b1", [1e-9, 1e-12, 1e-6])
    def test_tiny_input_column_is_controllable(self, b1):
        lqr = LQR(np.diag([1.2, 0.5]), [[b1], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        assert is_stabilizable(lqr)
        # a gain of order 1 / b1 stabilizes, as the test must then admit
        assert lqr.is_stabilizing(np.array([[0.3 / b1, 0.0]]))
        K = lqr.optimal_gain()
        assert lqr.discounted_radius(K) < 1
        np.testing.assert_allclose(K.numpy(), mp_optimal_gain(lqr, K), rtol=1e-6)

    @pytest.mark.parametrize("gap", [1e-10, 1e-6, 1e-3])
    def test_stable_uncontrollable_mode_needs_no_control(self, gap):
        lam = (1 - gap) / math.sqrt(0.9)
        lqr = LQR(np.diag([lam, 0.5]), [[0.0], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        assert is_stabilizable(lqr)
        K = lqr.optimal_gain()
        assert lqr.is_stabilizing(K)

    @pytest.mark.parametrize(
        "A, B, lam",
        [
            (np.diag([1.2, 0.5]), [[0.0], [1.0]], 1.2),
            (np.diag([0.5, 2.0, 0.1]), [[1.0], [0.0], [1.0]], 2.0),
            (np.diag([1.0 / math.sqrt(0.9), 0.3]), [[0.0], [1.0]], 1.0 / math.sqrt(0.9)),
        ],
    )
    def test_uncontrollable_unstable_mode_is_named(self, A, B, lam):
        n = A.shape[0]
        lqr = LQR(A, B, np.eye(n), [[1.0]], np.eye(n), np.eye(n), 0.9)
        bad = uncontrollable_modes(lqr)
        assert len(bad) == 1 and abs(bad[0][0] - math.sqrt(0.9) * lam) < 1e-12
        expected = f"{math.sqrt(0.9) * lam:.6g}".replace(".", r"\.")
        with pytest.raises(NoStabilizingGainError, match=rf"uncontrollable mode with eigenvalue \(?{expected}"):
            lqr.optimal_gain()
        # and indeed no gain on a grid stabilizes
        grid = np.linspace(-20, 20, 9)
        for k in grid:
            Kg = np.full((1, n), k)
            assert not lqr.is_stabilizing(Kg)


# -- case 6: the discount boundary: warn when the answer may be inaccurate ---------------


class TestIllConditionedWarning:
    @pytest.mark.parametrize("cond", [1.0, 10.0, 100.0])
    @pytest.mark.parametrize("margin", [1e-1, 1e-3, 1e-5, 1e-7, 1e-9, 1e-11, 1e-13])
    def test_contract_float64(self, margin, cond):
        """No warning => relative error below 1e-6; a warning whenever the estimate says so."""
        lqr, K = accuracy.margin_system(margin, cond=cond, n=3, m=1, seed=1)
        ref = accuracy.reference(lqr, K, dps=60)
        errs = accuracy.relative_errors(lqr, K, ref, torch.float64)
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
        lqr, K = accuracy.margin_system(margin, cond=3.0, n=3, m=1, seed=2)
        ref = accuracy.reference(lqr, K, dps=50)
        errs = accuracy.relative_errors(lqr, K, ref, torch.float32)
        warned = errs["warned"]
        worst = max(errs[k] for k in ("cost", "grad", "hessian", "hvp"))
        if not warned:
            assert worst < warn_rtol(torch.float32)
        if margin <= 1e-4:
            assert warned

    def test_message(self):
        lqr, K = accuracy.margin_system(1e-12, n=3, seed=1)
        with pytest.warns(IllConditionedWarning, match=r"relative error up to about .* in torch\.float64 \(bound 1e-06"):
            lqr.cost(K)

    @pytest.mark.parametrize(
        "name",
        ["pendulum", "random3", "random8", "shear", "slicot"],
    )
    def test_ordinary_problems_do_not_warn(self, name):
        lqr = {
            "pendulum": systems.pendulum,
            "random3": lambda: systems.random_system(3, 2, 1),
            "random8": lambda: systems.random_system(8, 3, 11),
            "shear": systems.building,
            "slicot": systems.slicot_building,
        }[name]()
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
                assert pt.stein.path == "doubling"
                assert ERROR_FACTOR * pt.stein.condition * 2.2e-16 < 1e-6


# -- smaller ones ---------------------------------------------------------------------


class TestSmaller:
    @pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
    def test_half_precision_refused(self, dtype):
        A = torch.eye(2, dtype=dtype) * 0.5
        with pytest.raises(LQRInputError, match=rf"dtype {dtype}.*expected torch\.float64"):
            LQR(A, I2, I2, I2, I2, I2, 0.9)

    def test_gamma_requiring_grad_refused(self):
        g = torch.tensor(0.9, dtype=torch.float64, requires_grad=True)
        with pytest.raises(LQRInputError, match="gamma must not require grad"):
            LQR(0.5 * I2, I2, I2, I2, I2, I2, g)
        # a plain tensor gamma is still fine
        assert LQR(0.5 * I2, I2, I2, I2, I2, I2, g.detach()).gamma == pytest.approx(0.9)
