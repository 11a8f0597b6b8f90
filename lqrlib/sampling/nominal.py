"""Nominal (certainty-equivalent) control: identify (A, B) by least squares, then solve Riccati.

From transitions ``x_{t+1} = A x_t + B u_t + w_t`` with excited inputs,
``[A_hat, B_hat] = argmin sum_t |x_{t+1} - A x_t - B u_t|^2`` (ordinary least
squares, consistent at rate ``O(M^{-1/2})`` in the number ``M`` of
transitions), and the gain is the optimal one of the identified model with
the known cost, ``LQR(A_hat, B_hat, Q, R, ...).optimal_gain()`` (Recht 2019's
"nominal control"; Dean et al. 2019 for its sample complexity).
"""

from __future__ import annotations

import torch

from ..errors import LQRInputError
from ..lqr import LQR
from ._common import Estimate

__all__ = ["identify", "nominal_gain"]


def identify(transitions):
    """Least-squares ``(A_hat, B_hat)`` from transitions.

    Returns
    -------
    A_hat, B_hat : torch.Tensor, shapes (n, n), (n, m)

    Raises
    ------
    LQRInputError
        With fewer transitions than ``n + m`` (under-determined).
    """
    x, u, xn = transitions.x, transitions.u, transitions.x_next
    n, m = x.shape[1], u.shape[1]
    if transitions.count < n + m:
        raise LQRInputError(f"transitions must number at least n + m = {n + m}, got {transitions.count}")
    Z = torch.cat([x, u], dim=1)
    Theta = torch.linalg.lstsq(Z, xn).solution  # (n+m, n): xn ~ Z Theta
    return Theta[:n].mT, Theta[n:].mT


def nominal_gain(lqr, transitions):
    """The Riccati gain of the identified model (certainty equivalence).

    Parameters
    ----------
    lqr : LQR
        The true system; only its cost (``Q``, ``R``, ``gamma``) and noise
        covariances are used (the covariances do not change the gain).
    transitions : Transitions

    Returns
    -------
    Estimate
        ``value``: the gain (m x n); ``extra``: ``A`` and ``B`` estimates.

    Raises
    ------
    NoStabilizingGainError
        If the identified model has no gamma-stabilizing gain.
    """
    A_hat, B_hat = identify(transitions)
    model = LQR(A_hat, B_hat, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma)
    K = model.optimal_gain()
    return Estimate(K, transitions.rollouts, transitions.count, extra=dict(A=A_hat, B=B_hat))
