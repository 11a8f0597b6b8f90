"""Numerics of K* (issues 10 and 16): accurate, or warned, or a clear and true error.

References: a Newton-Kleinman iteration in mpmath (:func:`numerics_helpers.mp_optimal_gain`),
the scalar DARE's closed form in mpmath (:func:`numerics_helpers.mp_scalar_gain`),
and facts (a gain that stabilizes, a grid of gains that does not). The
accuracy contract is stated in :class:`lqrlib.IllConditionedWarning`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from lqrlib import (
    LQR,
    IllConditionedWarning,
    NoStabilizingGainError,
    RiccatiAccuracyError,
    conditioning,
    systems,
)
from lqrlib.riccati import (
    is_stabilizable,
    riccati_residual,
    uncontrollable_modes,
    value_iteration,
)
from numerics_helpers import I2, ORDINARY, mp_optimal_gain, mp_scalar_gain, no_warning

# -- issue 10, case 3: value iteration that converges to a non-stabilizing solution ------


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


# -- issue 10, case 4: expensive control --------------------------------------------------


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
        np.testing.assert_allclose(scaled.optimal_gain().numpy(), K.numpy(), rtol=1e-8,
                                   atol=1e-10 * float(K.abs().max()))

    def test_inaccurate_solver_is_named(self):
        """random_system(30, 1, 1): scipy's DARE is far off and no Hewer step can repair it."""
        lqr = systems.random_system(30, 1, 1)
        # scipy fails here one way or another (a P far off, or its own LinAlgError: which, depends on the
        # machine); lqrlib's answer is the same either way: a RiccatiAccuracyError that calls the failure
        # numerical, never a claim that no stabilizing gain exists
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            with pytest.raises(RiccatiAccuracyError, match=r"does not mean that no stabilizing gain exists|"
                                                           r"the failure is numerical") as err:
                lqr.optimal_gain()
        assert not isinstance(err.value, NoStabilizingGainError)


# -- issue 10, case 5: stabilizability relative to the data's scale -------------------------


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


# -- issue 16, case 4: K* that a residual cannot judge ------------------------------------


class TestGainForwardError:
    """Scalar, sqrt(gamma) A = 1, tiny q: the residual is rounding-level, the gain is not accurate."""

    @pytest.mark.parametrize("q", [1e-22, 1e-24, 1e-18])
    def test_tiny_state_weight_warns(self, q):
        lqr = LQR([[1 / math.sqrt(0.9)]], [[1.0]], [[q]], [[1.0]], [[1.0]], [[1.0]], 0.9)
        with pytest.warns(IllConditionedWarning, match=r"K\* with an estimated relative forward error"):
            K, P = lqr.optimal_gain(return_value_matrix=True)
        assert riccati_residual(lqr, P) < 1e-14  # the residual cannot tell
        err = abs(float(K) - mp_scalar_gain(lqr)) / abs(mp_scalar_gain(lqr))
        assert conditioning.gain_forward_error(lqr, K, P) >= err

    @pytest.mark.parametrize("q", [1e-10, 1e-6, 1.0])
    def test_moderate_state_weight_is_accurate_and_silent(self, q):
        lqr = LQR([[1 / math.sqrt(0.9)]], [[1.0]], [[q]], [[1.0]], [[1.0]], [[1.0]], 0.9)
        with no_warning():
            K, P = lqr.optimal_gain(return_value_matrix=True)
        err = abs(float(K) - mp_scalar_gain(lqr)) / abs(mp_scalar_gain(lqr))
        assert err < 1e-6 and conditioning.gain_forward_error(lqr, K, P) >= err

    @pytest.mark.parametrize("name", list(ORDINARY))
    def test_ordinary_optima_silent_and_estimate_small(self, name):
        lqr = ORDINARY[name]()
        with no_warning():
            K, P = lqr.optimal_gain(return_value_matrix=True)
        assert conditioning.gain_forward_error(lqr, K, P) < 1e-8
        if lqr.n <= 4:
            ref = mp_optimal_gain(lqr, K)
            assert float(np.abs(K.numpy() - ref).max()) < 1e-9 * float(np.abs(ref).max())


# -- issue 16, case 5: badly scaled input column -------------------------------------------


class TestBadlyScaledInput:
    """A = diag(1.2, 0.5), B = [b1, 1]': stabilizable, Q = I detectable; K* exists and is returned."""

    @pytest.mark.parametrize("b1", [1e-13, 3e-14, 1e-14])
    def test_solved_accurately(self, b1):
        lqr = LQR(np.diag([1.2, 0.5]), [[b1], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        assert lqr.is_stabilizing(np.array([[0.5 / b1, 0.0]]))  # a witness
        assert is_stabilizable(lqr)
        with no_warning():
            K = lqr.optimal_gain()
        assert lqr.discounted_radius(K) < 1
        ref = mp_optimal_gain(lqr, K)
        np.testing.assert_allclose(K.numpy(), ref, rtol=1e-9)

    def test_exactly_uncontrollable_still_named(self):
        lqr = LQR(np.diag([1.2, 0.5]), [[0.0], [1.0]], I2, [[1.0]], I2, I2, 0.9)
        with pytest.raises(NoStabilizingGainError, match="uncontrollable mode"):
            lqr.optimal_gain()

    @pytest.mark.exact("a mode of sqrt(gamma) A exactly on the unit circle (1/sqrt(0.9) times sqrt(0.9))")
    def test_unobserved_unit_circle_mode_is_named(self):
        """A mode of sqrt(gamma) A exactly on the unit circle that Q does not see: no stabilizing solution."""
        lam = 1 / math.sqrt(0.9)
        lqr = LQR(np.diag([lam, 0.5]), [[1.0], [1.0]], np.diag([0.0, 1.0]), [[1.0]], I2, I2, 0.9)
        assert is_stabilizable(lqr)  # a stabilizing gain exists; the Riccati equation has no stabilizing solution
        with pytest.raises(NoStabilizingGainError, match=r"of the unit circle that Q does not observe"):
            lqr.optimal_gain()
