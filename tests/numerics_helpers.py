"""Shared oracles and problem families of the tests/test_numerics_*.py files (issues 10 and 16).

The references are independent of the code under test: the literal Kronecker
solves in mpmath at 50 to 60 digits (:func:`oracle.reference`, ``book/oracle.py``), a
Newton-Kleinman iteration in mpmath for K*, the scalar DARE's closed form in
mpmath, or facts (a gain that stabilizes). The accuracy contract they check
is stated in :class:`lqrlib.IllConditionedWarning`.
"""

from __future__ import annotations

import contextlib
import math
import warnings

import mpmath
import numpy as np
import torch

from lqrlib import LQR, IllConditionedWarning, systems
from oracle import collect_ill_conditioned

I2 = np.eye(2)

#: The ordinary problems that must stay accurate and silent (issue 16), by name.
ORDINARY = {
    "pendulum": systems.pendulum,
    "random3": lambda: systems.random_system(3, 2, 1),
    "random8": lambda: systems.random_system(8, 3, 11),
    "shear": systems.shear_building,
    "slicot": systems.slicot_building,
}


def rel(x, ref):
    x = x.detach().double().numpy() if isinstance(x, torch.Tensor) else np.asarray(x, dtype=float)
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


@contextlib.contextmanager
def no_warning():
    """Turn IllConditionedWarning into an error inside the block."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        yield


recorded = collect_ill_conditioned  # the book's one collector (book/oracle.py)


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
                    for r in range(n):
                        for s in range(n):
                            T[i * n + r, j * n + s] -= g * Acl[j, i] * Acl[s, r]
            C = Q + K.T * R * K
            v = mp.lu_solve(T, mp.matrix([C[i, k] for i in range(n) for k in range(n)]))
            P = mp.matrix(n, n)
            for i in range(n):
                for k in range(n):
                    P[i, k] = v[i * n + k]
            K = mp.inverse(R + g * B.T * P * B) * (g * B.T * P * A)
        return np.array([[float(K[i, j]) for j in range(n)] for i in range(m)])


def mp_scalar_gain(lqr, dps=60):
    """K* of a scalar system from the closed form of the discounted DARE, in mpmath on the stored floats."""
    with mpmath.workdps(dps):

        def f(t):
            return mpmath.mpf(float(t.reshape(()).item()))

        g, A, B, q, r = mpmath.mpf(lqr.gamma), f(lqr.A), f(lqr.B), f(lqr.Q), f(lqr.R)
        a2, b2 = g * A**2, g * B**2  # (sqrt(gamma) A)^2, (sqrt(gamma) B)^2
        c1 = r * (1 - a2) - q * b2  # b2 p^2 + c1 p - q r = 0, the stabilizing (positive) root
        p = (-c1 + mpmath.sqrt(c1**2 + 4 * b2 * q * r)) / (2 * b2)
        return float(g * B * p * A / (r + g * B**2 * p))


def slow_mode_system(delta, seed=0, singular_sigma=False, gamma=0.9, unstable=None):
    """Issue 16, case 1: a slow mode ``1 - delta`` of sqrt(gamma) A that Q (and optionally the noise) does not see.

    ``A = U diag(1 - delta, 0.5, -0.3) U' / sqrt(gamma)`` with a random
    orthogonal U, B random 3 x 1, ``Q = U diag(0, 1, 1) U'``, R = 1,
    ``Sigma0 = Sigma_w = I`` (or ``= Q`` with ``singular_sigma``). With
    ``unstable`` the mode -0.3 is replaced by that (unstable) eigenvalue, so
    the gain of interest is K*, not 0. Returns ``(lqr, K0 = 0)``.
    """
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    third = -0.3 if unstable is None else unstable
    A = U @ np.diag([1 - delta, 0.5, third]) @ U.T / math.sqrt(gamma)
    B = rng.standard_normal((3, 1))
    Q = U @ np.diag([0.0, 1.0, 1.0]) @ U.T
    S = Q if singular_sigma else np.eye(3)
    return LQR(A, B, Q, np.eye(1), S, S, gamma), torch.zeros(1, 3, dtype=torch.float64)
