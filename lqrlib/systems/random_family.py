"""Random families: the reconstruction's generator and a well-posed family for timing."""

from __future__ import annotations

import math
from numbers import Integral

import torch

from .._validation import check_gamma, check_positive_int
from ..errors import LQRInputError
from ._common import _make_lqr


def _random_args(n, m, seed, gamma):
    n = check_positive_int(n, "n")
    m = check_positive_int(m, "m")
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise LQRInputError(f"seed must be an integer, got {seed!r}")
    return n, m, int(seed), check_gamma(gamma)


def _gaussian_draws(n, m, seed):
    """The reconstruction's draws, in its order, from a fresh generator seeded
    with ``seed``: ``A0 = randn(n, n)``, ``B = randn(n, m)``, then
    ``Q = M M'/n + 0.1 I`` and ``R = N N' + 0.5 I`` from ``M, N = randn``."""
    gen = torch.Generator().manual_seed(seed)

    def randn(*shape):
        return torch.randn(*shape, generator=gen, dtype=torch.float64)

    A0 = randn(n, n)
    B = randn(n, m)
    M = randn(n, n)
    Q = M @ M.T / n + 0.1 * torch.eye(n, dtype=torch.float64)
    N = randn(m, m)
    R = N @ N.T + 0.5 * torch.eye(m, dtype=torch.float64)
    return A0, B, Q, R


def random_system(n, m, seed, gamma=0.9):
    """Random LQR problem, the published reconstruction's ``random(n, m, seed)``.

    A fresh ``torch.Generator`` seeded with ``seed`` draws, in this order and
    all float64,

    1. ``A = 0.5 randn(n, n)``,
    2. ``B = randn(n, m)``,
    3. ``M = randn(n, n)``, ``Q = M M' / n + 0.1 I``,
    4. ``N = randn(m, m)``, ``R = N N' + 0.5 I``;

    then ``Sigma_w = 0.2 I`` and ``Sigma0 = 0.5 I``. The order matters: the
    reconstruction's numbers are reproduced only with it. ``A`` may be
    open-loop unstable, so ``K = 0`` need not be stabilizing.

    Parameters
    ----------
    n, m : int
        State and input dimensions, positive.
    seed : int
        Seed of the generator.
    gamma : float
        Discount factor in (0, 1); the reconstruction uses 0.9.

    Returns
    -------
    LQR
    """
    n, m, seed, gamma = _random_args(n, m, seed, gamma)
    A0, B, Q, R = _gaussian_draws(n, m, seed)
    eye = torch.eye(n, dtype=torch.float64)
    return _make_lqr(0.5 * A0, B, Q, R, 0.5 * eye, 0.2 * eye, gamma)


def stable_random_system(n, m, seed, rho=0.95, gamma=0.9):
    """A well-conditioned random family for timing and scaling studies.

    :func:`random_system` draws ``A = 0.5 randn(n, n)``, whose spectral radius
    grows like ``0.5 sqrt(n)``: with one input its Riccati solution has norm
    ~1e9 at n = 16 and cannot be computed in float64 from n of about 32 on.
    This family keeps every size well posed: from a fresh generator seeded
    with ``seed``, ``A0 = randn(n, n)``, ``A = rho A0 / rho(A0)`` (open-loop
    Schur stable, so ``K = 0`` is stabilizing), ``B = randn(n, m) / sqrt(n)``,
    ``Q = M M'/n + 0.1 I``, ``R = N N' + 0.5 I``, ``Sigma_w = 0.2 I``,
    ``Sigma0 = 0.5 I``, in that order.

    Parameters
    ----------
    n, m : int
        State and input dimensions, positive.
    seed : int
        Seed of the generator.
    rho : float
        Open-loop spectral radius, in (0, 1).
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    LQR
    """
    n, m, seed, gamma = _random_args(n, m, seed, gamma)
    rho = float(rho)
    if not 0 < rho < 1:
        raise LQRInputError(f"rho must lie in (0, 1), got {rho}")
    A0, B, Q, R = _gaussian_draws(n, m, seed)
    A = rho * A0 / torch.linalg.eigvals(A0).abs().max()
    eye = torch.eye(n, dtype=torch.float64)
    return _make_lqr(A, B / math.sqrt(n), Q, R, 0.5 * eye, 0.2 * eye, gamma)


