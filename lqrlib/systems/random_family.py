"""Random families: the reconstruction's generator and a well-posed family for timing."""

from __future__ import annotations

import math
from numbers import Integral

import torch

from .._validation import check_gamma, check_positive_int
from ..errors import LQRInputError
from ..lqr import LQR


def _gaussian_draws(n, m, seed, gamma):
    """Checked arguments and the draws ``A0, B = randn``, ``Q = M M'/n + 0.1 I``, ``R = N N' + 0.5 I``, in order."""
    n, m = check_positive_int(n, "n"), check_positive_int(m, "m")
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise LQRInputError(f"seed must be an integer, got {seed!r}")
    gamma = check_gamma(gamma)
    gen = torch.Generator().manual_seed(int(seed))

    def randn(*shape):
        return torch.randn(*shape, generator=gen, dtype=torch.float64)

    A0, B, M = randn(n, n), randn(n, m), randn(n, n)
    Q = M @ M.T / n + 0.1 * torch.eye(n, dtype=torch.float64)
    N = randn(m, m)
    R = N @ N.T + 0.5 * torch.eye(m, dtype=torch.float64)
    return A0, B, Q, R, 0.5 * torch.eye(n, dtype=torch.float64), 0.2 * torch.eye(n, dtype=torch.float64), gamma


def random_system(n, m, seed, gamma=0.9):
    """Random LQR problem, the published reconstruction's ``random(n, m, seed)``.

    A fresh ``torch.Generator`` seeded with ``seed`` draws, in this order (the
    reconstruction's numbers depend on it), ``A = 0.5 randn(n, n)``,
    ``B = randn(n, m)``, ``M = randn(n, n)``, ``Q = M M'/n + 0.1 I``,
    ``N = randn(m, m)``, ``R = N N' + 0.5 I``; ``Sigma0 = 0.5 I``,
    ``Sigma_w = 0.2 I``. ``A`` may be open-loop unstable.

    Parameters
    ----------
    n, m, seed : int
        State and input dimensions (positive), seed of the generator.
    gamma : float
        Discount factor in (0, 1); the reconstruction uses 0.9.

    Returns
    -------
    LQR

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.random_system(4, 2, seed=0)
    >>> (lqr.n, lqr.m)
    (4, 2)
    """
    A0, B, Q, R, Sigma0, Sigma_w, gamma = _gaussian_draws(n, m, seed, gamma)
    return LQR(0.5 * A0, B, Q, R, Sigma0, Sigma_w, gamma)


def stable_random_system(n, m, seed, rho=0.95, gamma=0.9):
    """A random family that stays well posed at every size (timing and scaling studies).

    :func:`random_system`'s ``A`` has spectral radius about ``0.5 sqrt(n)``
    (with one input its Riccati solution is not computable in float64 from
    n of about 32 on). Here, with the same draws, ``A = rho A0 / rho(A0)``
    (Schur stable, ``K = 0`` is stabilizing) and ``B = randn(n, m) / sqrt(n)``.

    Parameters
    ----------
    n, m, seed : int
        State and input dimensions (positive), seed of the generator.
    rho, gamma : float
        Open-loop spectral radius and discount factor, in (0, 1).

    Returns
    -------
    LQR

    Examples
    --------
    >>> import torch
    >>> from lqrlib import systems
    >>> lqr = systems.stable_random_system(8, 1, seed=0)
    >>> lqr.is_stabilizing(torch.zeros(1, 8, dtype=torch.float64))
    True
    """
    A0, B, Q, R, Sigma0, Sigma_w, gamma = _gaussian_draws(n, m, seed, gamma)
    rho = float(rho)
    if not 0 < rho < 1:
        raise LQRInputError(f"rho must lie in (0, 1), got {rho}")
    A = rho * A0 / torch.linalg.eigvals(A0).abs().max()
    return LQR(A, B / math.sqrt(B.shape[0]), Q, R, Sigma0, Sigma_w, gamma)
