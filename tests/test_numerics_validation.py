"""Input validation that does not depend on scale (issue 16, cases 6 and 7) and the smaller checks of issue 10.

Definiteness and symmetry are judged scale-free: an exact negative
eigenvalue is refused at any scale, a tiny positive one is accepted, and
asymmetry is measured against the matrix's own size. What holds for
``(Q, R)`` holds for ``(c Q, c R)``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lqrlib import LQR, LQRInputError
from numerics_helpers import I2, no_warning

A0 = np.diag([0.0, 0.99])
S0 = np.diag([0.0, 1.0])
B0 = np.array([[1.0], [0.0]])


class TestScaleFreeValidation:
    @pytest.mark.parametrize("c", [1e-12, 1.0, 1e12])
    def test_exact_negative_eigenvalue_refused_at_any_scale(self, c):
        with pytest.raises(LQRInputError, match="Q must be positive semidefinite; its smallest eigenvalue is -"):
            LQR(A0, B0, np.diag([1e12, -1.0]) * c, [[c]], S0, S0, 0.9)
        with pytest.raises(LQRInputError, match="Sigma0 must be positive semidefinite"):
            LQR(A0, B0, I2 * c, [[c]], np.diag([1e12, -50.0]), S0, 0.9)

    def test_rotated_negative_eigenvalue_refused(self):
        U, _ = np.linalg.qr(np.random.default_rng(0).standard_normal((2, 2)))
        with pytest.raises(LQRInputError, match="Q must be positive semidefinite"):
            LQR(A0, B0, U @ np.diag([1e12, -1.0]) @ U.T, [[1.0]], S0, S0, 0.9)

    @pytest.mark.parametrize("c", [1e-12, 1.0, 1e12])
    def test_asymmetry_relative_to_own_norm(self, c):
        with pytest.raises(LQRInputError, match="Q must be symmetric"):
            LQR(A0, B0, c * np.array([[1.0, 2.0], [0.0, 1.0]]), [[1.0]], S0, S0, 0.9)

    @pytest.mark.parametrize("R", [[[1e-12]], [[1e-5]], [[1e12]]])
    def test_tiny_positive_definite_R_accepted_and_scale_invariant(self, R):
        r = R[0][0]
        lqr = LQR(A0, B0, I2, R, S0, S0, 0.9)
        rescaled = LQR(A0, B0, I2 / r, [[1.0]], S0, S0, 0.9)
        with no_warning():
            K0 = np.zeros((1, 2))
            np.testing.assert_allclose(float(lqr.cost(K0)) / r, float(rescaled.cost(K0)), rtol=1e-12)

    def test_badly_scaled_diagonal_R_accepted(self):
        lqr = LQR(A0, I2, I2, np.diag([1e6, 1e-5]), S0, S0, 0.9)
        assert float(lqr.cost(np.zeros((2, 2)))) > 0

    def test_singular_R_refused(self):
        with pytest.raises(LQRInputError, match="R must be positive definite"):
            LQR(A0, I2, I2, np.array([[1.0, 1.0], [1.0, 1.0]]), S0, S0, 0.9)
        with pytest.raises(LQRInputError, match="R must be positive definite"):
            LQR(A0, I2, I2, np.diag([1e6, 0.0]), S0, S0, 0.9)

    def test_rounded_psd_matrix_accepted(self):
        """M M' / n rounded in floating point is PSD to rounding, whatever its scale."""
        gen = np.random.default_rng(1)
        M = gen.standard_normal((3, 1))
        for c in (1e-10, 1.0, 1e10):
            W = c * (M @ M.T) / 3  # rank one: eigenvalues 0 up to rounding
            LQR(0.5 * np.eye(3), np.eye(3)[:, :1], W, [[1.0]], W, W, 0.9)

    def test_zero_diagonal_with_coupling_refused(self):
        with pytest.raises(LQRInputError, match="Q must be positive semidefinite"):
            LQR(A0, B0, np.array([[0.0, 1e-8], [1e-8, 1.0]]), [[1.0]], S0, S0, 0.9)


class TestGammaMessages:
    @pytest.mark.parametrize("gamma", [0.0, -0.5])
    def test_nonpositive_gamma_message_has_no_gamma_one_clause(self, gamma):
        with pytest.raises(LQRInputError, match=r"open interval \(0, 1\), got -?0\.[05]$"):
            LQR(A0, B0, I2, [[1.0]], S0, S0, gamma)

    def test_gamma_one_message_says_why(self):
        with pytest.raises(LQRInputError, match="gamma = 1 the cost diverges"):
            LQR(A0, B0, I2, [[1.0]], S0, S0, 1.0)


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
