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
from .qfunction import Moments

__all__ = ["identify", "nominal_gain"]


def identify(transitions):
    """Least-squares ``(A_hat, B_hat)`` from transitions (or their pooled :class:`Moments`, normal equations).

    Returns
    -------
    A_hat, B_hat : torch.Tensor, shapes (n, n), (n, m)

    Raises
    ------
    LQRInputError
        With fewer transitions than ``n + m`` (under-determined).
    """
    if isinstance(transitions, Moments):
        n, m, count = transitions.n, transitions.m, transitions.count
        if count < n + m:
            raise LQRInputError(f"transitions must number at least n + m = {n + m}, got {count}")
        ZZ, ZX = transitions.ZZ, transitions.ZX
        s = torch.diagonal(ZZ).sqrt().clamp(min=torch.finfo(ZZ.dtype).tiny)
        Theta = torch.linalg.solve(ZZ / s[:, None] / s[None, :], ZX / s[:, None]) / s[:, None]
        return Theta[:n].mT, Theta[n:].mT
    x, u, xn = transitions.x, transitions.u, transitions.x_next
    n, m = x.shape[1], u.shape[1]
    if transitions.count < n + m:
        raise LQRInputError(f"transitions must number at least n + m = {n + m}, got {transitions.count}")
    Z = torch.cat([x, u], dim=1)
    Theta = torch.linalg.lstsq(Z, xn).solution  # (n+m, n): xn ~ Z Theta
    return Theta[:n].mT, Theta[n:].mT


def nominal_gain(transitions, Q, R, gamma):
    """The Riccati gain of the identified model with the known cost (certainty equivalence).

    Parameters
    ----------
    transitions : Transitions
        Any excited transitions (Recht's open-loop white-noise inputs, or the
        learners' exploring rollouts).
    Q, R : torch.Tensor
        The cost weights, known to the designer (the cost is specified, the
        dynamics are not).
    gamma : float
        Discount.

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
    n = A_hat.shape[0]
    eye = torch.eye(n, dtype=A_hat.dtype, device=A_hat.device)
    # Sigma0 and Sigma_w do not change the optimal gain; identity and zero stand in for them
    model = LQR(A_hat, B_hat, Q, R, eye, 0 * eye, gamma)
    K = model.optimal_gain()
    return Estimate(K, transitions.rollouts, transitions.count, extra={"A": A_hat, "B": B_hat})
