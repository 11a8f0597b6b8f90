"""Batched rollouts of the discounted stochastic LQR.

All trajectories of a batch advance together: one tensor operation per time
step over the whole batch,

.. math::

    x_{t+1} = A x_t + B u_t + w_t, \\qquad u_t = -K x_t + \\sigma_u \\eta_t,

with ``x_0 ~ Sigma0^{1/2} z``, ``w_t ~ Sigma_w^{1/2} z`` (``z`` standard
Gaussian, or a multivariate Student-t scaled to the same covariance) and
optional exploration ``eta_t ~ N(0, I)`` on the input. A rollout of horizon
``T`` returns the truncated discounted return
``J_T = sum_{t<T} gamma^t (x_t'Q x_t + u_t'R u_t)``.

Truncation bias (no exploration): since the cost-to-go from ``x_T`` is
``x_T'P x_T + gamma/(1-gamma) tr(P Sigma_w)``,

.. math::

    J(K) - \\mathbb{E} J_T(K) = \\gamma^T \\Big(\\operatorname{tr}(P \\Sigma_T)
        + \\tfrac{\\gamma}{1-\\gamma} \\operatorname{tr}(P \\Sigma_w)\\Big),
    \\qquad \\Sigma_T = \\mathbb{E}\\, x_T x_T^\\top,

``gamma^T`` times a number computed by :func:`truncation_bias` in
``O(T n^3)`` (``Sigma_{t+1} = Acl Sigma_t Acl' + Sigma_w``, ``Sigma_0 = Sigma0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._validation import check_positive_float
from ..errors import LQRInputError
from ._common import as_generator, check_count, check_gain, check_horizon, check_noise

__all__ = ["Rollouts", "rollout", "simulate", "truncation_bias", "truncated_cost", "sqrt_psd", "draw_noise"]


@dataclass(frozen=True)
class Rollouts:
    """A batch of trajectories.

    Attributes
    ----------
    returns : torch.Tensor, shape (N,)
        Truncated discounted returns ``J_T`` of each rollout.
    states : torch.Tensor or None, shape (T+1, N, n)
        States, when recorded.
    inputs : torch.Tensor or None, shape (T, N, m)
        Inputs, when recorded.
    costs : torch.Tensor or None, shape (T, N)
        Stage costs ``x'Qx + u'Ru`` (undiscounted), when recorded.
    horizon : int
        ``T``.
    """

    returns: torch.Tensor
    states: torch.Tensor | None
    inputs: torch.Tensor | None
    costs: torch.Tensor | None
    horizon: int

    @property
    def n_rollouts(self):
        """Number of trajectories ``N``."""
        return int(self.returns.shape[0])

    @property
    def transitions(self):
        """Number of simulated state transitions, ``N T``."""
        return self.n_rollouts * self.horizon


def sqrt_psd(S):
    """A symmetric square root of a PSD matrix (eigenvalues clipped at 0); works for singular ``S``."""
    lam, U = torch.linalg.eigh(S)
    return (U * lam.clamp(min=0).sqrt()) @ U.mT


def _factor(S):
    """A square-root factor of PSD ``S``: the vector of square roots when ``S`` is diagonal, else ``S^{1/2}``."""
    if bool((S == torch.diag(torch.diagonal(S))).all()):
        return torch.diagonal(S).clamp(min=0).sqrt()
    return sqrt_psd(S)


def _apply(z, L):
    """``z @ S^{1/2}`` for rows ``z`` given ``L = _factor(S)`` (O(n) per row for diagonal ``S``)."""
    return z * L if L.dim() == 1 else z @ L


def _scaled(z, S):
    """``z @ S^{1/2}`` for rows ``z``."""
    return _apply(z, _factor(S))


def draw_noise(shape, generator, dtype, device, noise="gaussian", dof=5):
    """Standardized noise of ``shape`` (last axis the vector): identity covariance.

    ``"gaussian"``: standard normal. ``"student-t"``: multivariate Student-t with
    ``dof`` degrees of freedom, ``z / sqrt(chi2_dof / dof)`` with one chi-square
    per vector, scaled by ``sqrt((dof - 2)/dof)`` so its covariance is the
    identity (heavy tails, same second moments).
    """
    z = torch.randn(shape, generator=generator, dtype=dtype, device=device)
    if noise == "gaussian":
        return z
    g = torch.randn(tuple(shape[:-1]) + (dof,), generator=generator, dtype=dtype, device=device)
    chi2 = (g * g).sum(-1, keepdim=True)
    return z * torch.sqrt((dof - 2) / chi2)


def simulate(lqr, gains, n_rollouts, horizon, generator, explore=0.0, noise="gaussian", dof=5,
             record=False, repeat=1, x0=None, w=None):
    """Core batched simulation (no validation of the gains; see :func:`rollout`).

    Parameters
    ----------
    gains : torch.Tensor, shape (m, n) or (repeat * N, m, n)
        One gain for all, or one gain per rollout.
    repeat : int
        Draw the noises for ``N = n_rollouts`` trajectories and reuse them
        ``repeat`` times (common random numbers: rollout ``i + k N`` sees the
        noise of rollout ``i``); the batch has ``repeat * N`` rollouts.
    x0, w : torch.Tensor, optional
        Given initial states ``(N, n)`` and noises ``(T, N, n)`` instead of drawing
        them (used for pathwise derivatives in K).

    Returns
    -------
    Rollouts
    """
    A, B, Q, R, gamma = lqr.A, lqr.B, lqr.Q, lqr.R, lqr.gamma
    n, m = lqr.n, lqr.m
    dt, dev = lqr.dtype, lqr.device
    N = n_rollouts
    per_rollout = gains.dim() == 3
    if x0 is None:
        x0 = _scaled(draw_noise((N, n), generator, dt, dev, noise, dof), lqr.Sigma0)
    Lw = _factor(lqr.Sigma_w) if w is None else None
    x = x0.repeat(repeat, 1) if repeat > 1 else x0
    AT, BT = A.mT, B.mT
    if not per_rollout:
        KT = gains.mT
    ret = torch.zeros(x.shape[0], dtype=dt, device=dev)
    states, inputs, costs = ([x] if record else None), ([] if record else None), ([] if record else None)
    disc = 1.0
    for t in range(horizon):
        u = -(gains * x.unsqueeze(-2)).sum(-1) if per_rollout else -(x @ KT)
        if explore:
            eta = torch.randn((N, m), generator=generator, dtype=dt, device=dev)
            u = u + explore * (eta.repeat(repeat, 1) if repeat > 1 else eta)
        c = ((x @ Q) * x).sum(-1) + ((u @ R) * u).sum(-1)
        ret = ret + disc * c
        wt = _apply(draw_noise((N, n), generator, dt, dev, noise, dof), Lw) if w is None else w[t]
        if repeat > 1:
            wt = wt.repeat(repeat, 1)
        x = torch.addmm(wt, x, AT) + u @ BT
        disc *= gamma
        if record:
            states.append(x)
            inputs.append(u)
            costs.append(c)
    if record:
        return Rollouts(ret, torch.stack(states), torch.stack(inputs), torch.stack(costs), horizon)
    return Rollouts(ret, None, None, None, horizon)


def rollout(lqr, K, n_rollouts, horizon, generator, explore=0.0, noise="gaussian", dof=5, record=False):
    """Simulate ``n_rollouts`` trajectories of the closed loop ``u = -K x`` (+ exploration).

    Parameters
    ----------
    lqr : LQR
        The system (its dtype and device are used throughout).
    K : array_like, shape (m, n) or vec(K)
        A gamma-stabilizing gain.
    n_rollouts : int
        Number of trajectories, positive.
    horizon : int
        Number of steps ``T``, positive.
    generator : torch.Generator or int
        Source of randomness (an int seeds a new generator on the system's device).
    explore : float
        Standard deviation ``sigma_u`` of Gaussian exploration added to the input (0: none).
    noise : {"gaussian", "student-t"}
        Law of ``x0`` and ``w`` (both with the covariances of ``lqr``).
    dof : int
        Degrees of freedom of the Student-t law, at least 3.
    record : bool
        Keep states, inputs and stage costs (memory ``O(N T n)``).

    Returns
    -------
    Rollouts

    Raises
    ------
    LQRInputError
        For a non-stabilizing ``K`` (:class:`~lqrlib.NotStabilizingError`),
        ``n_rollouts`` or ``horizon`` not a positive int, ``explore < 0``, an
        unknown noise law.
    """
    K = check_gain(lqr, K)
    if K.dim() != 2:
        raise LQRInputError(f"K must be one (m, n) gain, got shape {tuple(K.shape)}")
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    horizon = check_horizon(horizon)
    explore = check_positive_float(explore, "explore", allow_zero=True)
    noise, dof = check_noise(noise, dof)
    gen = as_generator(generator, lqr.device)
    return simulate(lqr, K, n_rollouts, horizon, gen, explore, noise, dof, record)


def _covariance_at(lqr, Acl, horizon):
    S = lqr.Sigma0.clone()
    for _ in range(horizon):
        S = Acl @ S @ Acl.mT + lqr.Sigma_w
    return S


def truncation_bias(lqr, K, horizon):
    """``J(K) - E J_T(K) = gamma^T (tr(P Sigma_T) + gamma/(1-gamma) tr(P Sigma_w))`` (no exploration).

    Parameters
    ----------
    lqr : LQR
    K : array_like
        A gamma-stabilizing gain.
    horizon : int
        ``T``, positive.

    Returns
    -------
    float
        The exact bias, a non-negative number of the form ``gamma^T c_T``.
    """
    K = check_gain(lqr, K)
    horizon = check_horizon(horizon)
    pt = lqr.at(K)
    S_T = _covariance_at(lqr, pt.Acl, horizon)
    g = lqr.gamma
    c_T = torch.trace(pt.P @ S_T) + g / (1 - g) * torch.trace(pt.P @ lqr.Sigma_w)
    return float(g**horizon * c_T)


def truncated_cost(lqr, K, horizon):
    """``E J_T(K) = J(K) - truncation_bias(K, T)``: the expected truncated return."""
    return float(lqr.cost(check_gain(lqr, K))) - truncation_bias(lqr, K, horizon)
