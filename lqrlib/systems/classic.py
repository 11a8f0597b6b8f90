"""Small examples: the paper's scalar LQR and pendulum, Recht's double integrator, an output-feedback plant."""

from __future__ import annotations

import math

import numpy as np

from .._validation import check_gamma, check_positive_float, check_real
from ..errors import LQRInputError
from ..lqr import LQR


def scalar(a=1.0, b=1.0, q=0.5, r=0.5, sigma0=1.0, sigma_w=1.0, gamma=0.9):
    """Scalar LQR ``x' = a x + b u + w`` (``n = m = 1``).

    The paper's case is ``a = b = 1``, ``Q = R = 0.5``; it states no noise or
    discount, ``sigma0 = sigma_w = 1`` and ``gamma = 0.9`` are our choice.

    Parameters
    ----------
    a, b, q, r : float
        System coefficients (``b`` nonzero), state weight (non-negative), input weight (positive).
    sigma0, sigma_w : float
        Variances of the initial state and of the process noise, non-negative.
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    LQR

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.scalar()
    >>> (lqr.n, lqr.m, lqr.gamma)
    (1, 1, 0.9)
    """
    a, b = check_real(a, "a"), check_real(b, "b")
    if b == 0.0:
        raise LQRInputError("b must be nonzero, got 0.0")
    q = check_positive_float(q, "q", allow_zero=True)
    r = check_positive_float(r, "r")
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    return LQR(*(np.array([[v]]) for v in (a, b, q, r, sigma0, sigma_w)), check_gamma(gamma))


def pendulum(gamma=0.9, ts=0.05, g=9.81, length=1.0, mass=1.0, angle_deg=40.0, q_eigs=(1e5, 1e-4), r=0.1,
             sigma_w=1.0, sigma0=0.1):
    """Inverted pendulum linearized about the upright position (the paper's Figure 1).

    ``A = [[0, 1], [g/l, 0]]``, ``B = [0, 1/(m l^2)]'`` (angle, rate; torque),
    discretized by forward Euler, ``A_d = I + ts A``, ``B_d = ts B``, as the
    published reconstruction does (the paper states no discretization).
    ``Q = C diag(q_eigs) C'`` with ``C`` the rotation by ``angle_deg`` (the
    paper's ill-conditioned weight: 1e5 and 1e-4 at 40 degrees), ``R = r``,
    ``Sigma_w = sigma_w I``, ``Sigma0 = sigma0 I``. Open-loop unstable.

    Parameters
    ----------
    gamma, ts : float
        Discount factor in (0, 1); Euler step in s, positive.
    g, length, mass : float
        Gravity (m/s^2), rod length (m), point mass (kg), positive.
    angle_deg, q_eigs : float, tuple of two floats
        Rotation (degrees) of the axes of ``Q``, and its eigenvalues (non-negative, the first along the angle).
    r, sigma_w, sigma0 : float
        Input weight (positive), noise and initial-state variances (multiples of I, non-negative).

    Returns
    -------
    LQR

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.pendulum()
    >>> lqr.is_stabilizing(lqr.optimal_gain())
    True
    """
    gamma = check_gamma(gamma)
    ts = check_positive_float(ts, "ts")
    g, length, mass = (check_positive_float(v, k) for v, k in ((g, "g"), (length, "length"), (mass, "mass")))
    angle = math.radians(check_real(angle_deg, "angle_deg"))
    if len(q_eigs) != 2:
        raise LQRInputError(f"q_eigs must hold two eigenvalues, got {q_eigs!r}")
    q_eigs = [check_positive_float(v, "q_eigs", allow_zero=True) for v in q_eigs]
    r = check_positive_float(r, "r")
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    A_d = np.eye(2) + ts * np.array([[0.0, 1.0], [g / length, 0.0]])
    B_d = ts * np.array([[0.0], [1.0 / (mass * length**2)]])
    C = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    Q = C @ np.diag(q_eigs) @ C.T
    Q = 0.5 * (Q + Q.T)  # exact symmetry despite rounding
    return LQR(A_d, B_d, Q, np.array([[r]]), sigma0 * np.eye(2), sigma_w * np.eye(2), gamma)


def double_integrator(gamma=0.9, r=1.0, sigma0=1.0, sigma_w=1e-2):
    """Recht's (2019) double integrator as a discounted stochastic LQR.

    ``A = [[1, 1], [0, 1]]``, ``B = [0, 1]'``, ``Q = diag(1, 0)``, ``R = r``
    (Recht, "A tour of reinforcement learning: the view from continuous
    control"). Recht scores 10 undiscounted steps from ``x0 = (-1, 0)`` with
    noise covariance ``1e-4 I`` (run as it is in ``book/recht_anchor.py``);
    the discounted setting here takes ``gamma = 0.9`` (horizon
    ``1/(1-gamma) = 10``), ``Sigma0 = sigma0 I`` and ``Sigma_w = sigma_w I``,
    ``sigma_w = 1e-2`` by default (pass ``1e-4`` for his noise). ``(A, B)`` is
    controllable and ``([1, 0], A)`` observable, so the Riccati solution is
    unique although ``Q`` is singular; ``K = 0`` is gamma-stabilizing
    (``rho(sqrt(gamma) A) = sqrt(gamma)``).

    Parameters
    ----------
    gamma, r : float
        Discount factor in (0, 1); input weight, positive.
    sigma0, sigma_w : float
        Initial-state and noise variances (multiples of I), non-negative.

    Returns
    -------
    LQR

    Examples
    --------
    >>> import torch
    >>> from lqrlib import systems
    >>> lqr = systems.double_integrator()
    >>> lqr.is_stabilizing(torch.zeros(1, 2, dtype=torch.float64))
    True
    """
    gamma = check_gamma(gamma)
    r = check_positive_float(r, "r")
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    return LQR(A, B, np.diag([1.0, 0.0]), np.array([[r]]), sigma0 * np.eye(2), sigma_w * np.eye(2), gamma)


def output_feedback_example(gamma=0.8):
    """A three-state, one-input, two-output plant whose static output feedback ``u = -F y`` has two parameters.

    ``y = C x``, ``Q = I``, ``R = 1``, ``Sigma0 = I``, ``Sigma_w = 0``; open-loop
    unstable. At ``gamma = 0.8`` the gamma-stabilizing set of ``F`` is connected
    and holds two local minima with a saddle between them; at ``0.9`` it splits
    into two components, one minimum each (the chapter "Beyond state feedback").

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    (LQR, numpy.ndarray)
        The system and ``C``, shape (2, 3).

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr, C = systems.output_feedback_example()
    >>> (lqr.n, lqr.m, C.shape)
    (3, 1, (2, 3))
    """
    A = np.array([[0.0, -2.0, -4.0], [-1.0, 4.0, -1.0], [4.0, 3.0, 2.0]]) / 4
    B = np.array([[1.0], [-2.0], [-1.0]]) / 2
    C = np.array([[1.0, -2.0, -2.0], [0.0, 2.0, -2.0]]) / 2
    return LQR(A, B, np.eye(3), np.eye(1), np.eye(3), np.zeros((3, 3)), check_gamma(gamma)), C
