"""Small examples: the paper's scalar LQR and the inverted pendulum of its Figure 1."""

from __future__ import annotations

import math

import numpy as np

from .._validation import check_gamma, check_positive_float, check_real
from ..errors import LQRInputError
from ._common import _make_lqr


def scalar(a=1.0, b=1.0, q=0.5, r=0.5, sigma0=1.0, sigma_w=1.0, gamma=0.9):
    """Scalar LQR (``n = m = 1``).

    The paper's case is ``a = b = 1``, ``Q = R = 0.5`` (the 2022 result it
    recovers). The paper does not state the noise levels or the discount for
    this example; ``sigma0 = sigma_w = 1`` and ``gamma = 0.9`` are our
    choice.

    Parameters
    ----------
    a, b : float
        System coefficients, ``x' = a x + b u + w``; ``b`` must be nonzero.
    q : float
        State weight, non-negative.
    r : float
        Input weight, positive.
    sigma0, sigma_w : float
        Variances of the initial state and of the process noise,
        non-negative.
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    LQR
    """
    a = check_real(a, "a")
    b = check_real(b, "b")
    if b == 0.0:
        raise LQRInputError("b must be nonzero, got 0.0")
    q = check_positive_float(q, "q", allow_zero=True)
    r = check_positive_float(r, "r")
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    gamma = check_gamma(gamma)
    return _make_lqr(*(np.array([[v]]) for v in (a, b, q, r, sigma0, sigma_w)), gamma)


def _rotation(angle_deg):
    theta = math.radians(angle_deg)
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def pendulum(
    gamma=0.9,
    ts=0.05,
    g=9.81,
    length=1.0,
    mass=1.0,
    angle_deg=40.0,
    q_eigs=(1e5, 1e-4),
    r=0.1,
    sigma_w=1.0,
    sigma0=0.1,
):
    """Inverted pendulum linearized about the upright position.

    The continuous model (state: angle, angular rate; input: torque) is

    .. math::

        A = \\begin{bmatrix} 0 & 1 \\\\ g/l & 0 \\end{bmatrix}, \\qquad
        B = \\begin{bmatrix} 0 \\\\ 1/(m l^2) \\end{bmatrix},

    discretized by forward Euler, ``A_d = I + ts A``, ``B_d = ts B``, as the
    published reconstruction does (the paper does not state its
    discretization; ``ts = 0.05`` is the reconstruction's choice). The state
    weight ``Q = C diag(q_eigs) C'`` has eigenvalues ``q_eigs`` along the axes
    rotated by ``angle_deg`` (the paper's ill-conditioned weight: 1e5 and 1e-4
    at 40 degrees), ``R = [[r]]``, ``Sigma_w = sigma_w I`` and
    ``Sigma0 = sigma0 I``. The open loop is unstable (eigenvalue
    ``1 + ts sqrt(g/l) > 1``).

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).
    ts : float
        Euler step in seconds, positive.
    g, length, mass : float
        Gravity (m/s^2), rod length (m) and point mass (kg), positive.
    angle_deg : float
        Rotation of the principal axes of ``Q``, in degrees.
    q_eigs : tuple of two floats
        Eigenvalues of ``Q``, non-negative; the first belongs to the
        eigenvector ``(cos angle, sin angle)``.
    r : float
        Input weight, positive.
    sigma_w, sigma0 : float
        Noise and initial-state variances (multiples of the identity),
        non-negative.

    Returns
    -------
    LQR
    """
    gamma = check_gamma(gamma)
    ts = check_positive_float(ts, "ts")
    g = check_positive_float(g, "g")
    length = check_positive_float(length, "length")
    mass = check_positive_float(mass, "mass")
    angle_deg = check_real(angle_deg, "angle_deg")
    if len(q_eigs) != 2:
        raise LQRInputError(f"q_eigs must hold two eigenvalues, got {q_eigs!r}")
    q_eigs = [check_positive_float(v, "q_eigs", allow_zero=True) for v in q_eigs]
    r = check_positive_float(r, "r")
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)

    A_c = np.array([[0.0, 1.0], [g / length, 0.0]])
    B_c = np.array([[0.0], [1.0 / (mass * length**2)]])
    A_d = np.eye(2) + ts * A_c
    B_d = ts * B_c
    C = _rotation(angle_deg)
    Q = C @ np.diag(q_eigs) @ C.T
    Q = 0.5 * (Q + Q.T)  # exact symmetry despite rounding
    return _make_lqr(
        A_d, B_d, Q, np.array([[r]]), sigma0 * np.eye(2), sigma_w * np.eye(2), gamma
    )


