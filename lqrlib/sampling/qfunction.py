"""The Q-function of a gain by least squares on transitions (LSTD-Q), and Sigma_K from rollouts.

For the gain ``K`` the state-action value function is a quadratic plus a constant,

.. math::

    Q_K(x, u) = z^\\top \\Theta z + q_0, \\quad z = (x, u), \\quad
    \\Theta = \\begin{bmatrix} Q + \\gamma A^\\top P A & \\gamma A^\\top P B \\\\
                          \\gamma B^\\top P A & R + \\gamma B^\\top P B \\end{bmatrix},
    \\quad q_0 = \\tfrac{\\gamma}{1-\\gamma} \\operatorname{tr}(P \\Sigma_w),

with ``P = P_K`` of Eq 8. So ``Theta_uu = G = R + gamma B'PB`` and
``Theta_uu K - Theta_ux = R K - gamma B' P (A - B K) = E``: the Q-function holds
exactly what the natural gradient (``2 E``) and Gauss-Newton / Hewer
(``G^{-1} E``, Eq 19) need, without ``A`` or ``B``.

LSTD-Q (Bradtke, Ydstie, Barto 1994; Lagoudakis and Parr 2003): the Bellman
equation ``Q_K(x, u) = c(x, u) + gamma E[Q_K(x', -K x') | x, u]`` is linear in
the coefficients ``theta`` of the features ``phi(z) = (z_i z_j)_{i<=j}, 1``;
with the instruments ``phi(z_t)`` it gives the square system

.. math::

    \\Big[\\sum_t \\phi(z_t) (\\phi(z_t) - \\gamma \\phi(z'_t))^\\top\\Big] \\theta
      = \\sum_t \\phi(z_t)\\, c_t, \\qquad z'_t = (x_{t+1}, -K x_{t+1}).

It is consistent (the noise ``w_t`` is independent of the instrument and the
constant feature absorbs ``q_0``), exact when ``Sigma_w = 0`` (the Bellman
equation then holds sample by sample), and off-policy: the transitions may
come from any exploring behaviour, and the same data give ``Theta`` for any
target gain ``K`` (smoothly in ``K``, which :mod:`lqrlib.sampling.newton`
uses). It needs no truncation correction: each transition is used as is.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._validation import check_positive_float
from ..errors import LQRInputError
from ._common import Estimate, as_generator, check_count, check_gain, check_horizon, check_noise
from .rollouts import simulate

__all__ = ["Transitions", "QFunction", "collect_transitions", "lstdq", "q_function", "estimate_sigma",
           "natural_direction", "gauss_newton_direction"]


@dataclass(frozen=True)
class Transitions:
    """Flattened transitions ``(x_t, u_t, c_t, x_{t+1})`` of a batch of rollouts.

    Attributes
    ----------
    x, u, x_next : torch.Tensor, shapes (M, n), (M, m), (M, n)
    c : torch.Tensor, shape (M,)
        Stage costs ``x'Qx + u'Ru``.
    rollouts : int
        Rollouts they came from (``M = rollouts * horizon``).
    """

    x: torch.Tensor
    u: torch.Tensor
    c: torch.Tensor
    x_next: torch.Tensor
    rollouts: int

    @property
    def count(self):
        """Number of transitions ``M``."""
        return int(self.x.shape[0])

    def head(self, rollouts, horizon):
        """The transitions of the first ``rollouts`` rollouts (of ``horizon`` steps each)."""
        if rollouts > self.rollouts:
            raise LQRInputError(f"rollouts must be at most {self.rollouts}, got {rollouts}")
        # stored time-major within each rollout block: index t * N + i
        N = self.rollouts
        idx = (torch.arange(horizon)[:, None] * N + torch.arange(rollouts)[None, :]).reshape(-1)
        idx = idx.to(self.x.device)
        return Transitions(self.x[idx], self.u[idx], self.c[idx], self.x_next[idx], rollouts)


@dataclass(frozen=True)
class QFunction:
    """An estimated Q-function ``z' Theta z + q0`` of a gain ``K``.

    Attributes
    ----------
    Theta : torch.Tensor, shape (n+m, n+m)
    q0 : torch.Tensor, 0-d
    K : torch.Tensor, shape (m, n)
        The gain it evaluates.
    rollouts, transitions : int
        Samples used.
    """

    Theta: torch.Tensor
    q0: torch.Tensor
    K: torch.Tensor
    rollouts: int
    transitions: int

    @property
    def n(self):
        return self.K.shape[-1]

    @property
    def G(self):
        """``Theta_uu``, estimates ``G = R + gamma B'PB``."""
        n = self.n
        return self.Theta[n:, n:]

    @property
    def E(self):
        """``Theta_uu K - Theta_ux``, estimates ``E = R K - gamma B'P Acl`` (Eq 16's residual)."""
        n = self.n
        return self.Theta[n:, n:] @ self.K - self.Theta[n:, :n]

    @property
    def P(self):
        """``[I; -K]' Theta [I; -K]``, estimates the value matrix ``P`` of Eq 8."""
        n = self.n
        M = torch.cat([torch.eye(n, dtype=self.K.dtype, device=self.K.device), -self.K])
        return M.mT @ self.Theta @ M


def collect_transitions(lqr, K, n_rollouts, horizon, generator, explore, noise="gaussian", dof=5):
    """Simulate exploring rollouts ``u = -K x + explore * eta`` and return their transitions.

    Parameters
    ----------
    lqr : LQR
    K : array_like
        A gamma-stabilizing behaviour gain.
    n_rollouts, horizon : int
        Positive.
    generator : torch.Generator or int
    explore : float
        Exploration standard deviation, positive (LSTD-Q and least-squares
        identification need excited inputs).
    noise, dof
        Noise law (see :func:`lqrlib.sampling.rollout`).

    Returns
    -------
    Transitions
    """
    K = check_gain(lqr, K)
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    horizon = check_horizon(horizon)
    explore = check_positive_float(explore, "explore")
    noise, dof = check_noise(noise, dof)
    gen = as_generator(generator, lqr.device)
    r = simulate(lqr, K, n_rollouts, horizon, gen, explore, noise, dof, record=True)
    n, m = lqr.n, lqr.m
    return Transitions(
        r.states[:-1].reshape(-1, n), r.inputs.reshape(-1, m), r.costs.reshape(-1),
        r.states[1:].reshape(-1, n), n_rollouts,
    )


def _features(z):
    d = z.shape[-1]
    i, j = torch.triu_indices(d, d, device=z.device)
    return torch.cat([z[:, i] * z[:, j], torch.ones_like(z[:, :1])], dim=1)


def _theta_matrix(coef, d):
    i, j = torch.triu_indices(d, d, device=coef.device)
    half = torch.where(i == j, coef[:-1], coef[:-1] / 2)
    T = torch.zeros(d, d, dtype=coef.dtype, device=coef.device)
    T = T.index_put((i, j), half)
    T = T.index_put((j, i), half)
    return T


def _lstdq_solve(Phi, scale, x_next, c, K, gamma):
    z_next = torch.cat([x_next, -x_next @ K.mT], dim=1)
    Phi_next = _features(z_next)
    Ms = (Phi / scale).mT @ ((Phi - gamma * Phi_next) / scale)
    b = (Phi / scale).mT @ c
    return torch.linalg.solve(Ms, b) / scale


def lstdq(transitions, K, gamma):
    """LSTD-Q estimate of the Q-function of ``K`` from transitions (any behaviour).

    Differentiable in ``K`` (the data are fixed; the next actions are ``-K x'``).

    Parameters
    ----------
    transitions : Transitions
    K : torch.Tensor, shape (m, n)
        Target gain.
    gamma : float
        Discount factor.

    Returns
    -------
    QFunction

    Raises
    ------
    LQRInputError
        If there are fewer transitions than the ``(n+m)(n+m+1)/2 + 1``
        unknowns, or the least-squares system is singular (inputs not
        excited).
    """
    x, u, c = transitions.x, transitions.u, transitions.c
    n, m = x.shape[1], u.shape[1]
    if K.shape != (m, n):
        raise LQRInputError(f"K must have shape ({m}, {n}), got {tuple(K.shape)}")
    d = n + m
    p = d * (d + 1) // 2 + 1
    if transitions.count < p:
        raise LQRInputError(f"transitions must number at least {p} (the unknowns of Theta), got {transitions.count}")
    z = torch.cat([x, u], dim=1)
    Phi = _features(z)
    scale = Phi.pow(2).mean(0).sqrt().clamp(min=torch.finfo(Phi.dtype).tiny)
    try:
        coef = _lstdq_solve(Phi, scale, transitions.x_next, c, K, gamma)
    except RuntimeError as exc:  # torch.linalg.LinAlgError
        raise LQRInputError("LSTD-Q system is singular: the inputs are not excited (explore > 0?)") from exc
    if not bool(torch.isfinite(coef.detach()).all()):
        raise LQRInputError("LSTD-Q system is singular: the inputs are not excited (explore > 0?)")
    Theta = _theta_matrix(coef, d)
    M = transitions.count
    return QFunction(Theta, coef[-1], K, transitions.rollouts, M)


def q_function(lqr, K, n_rollouts, horizon, generator, explore, noise="gaussian", dof=5):
    """Collect exploring rollouts at ``K`` and return the LSTD-Q estimate of ``Q_K`` (see :func:`lstdq`)."""
    K = check_gain(lqr, K)
    tr = collect_transitions(lqr, K, n_rollouts, horizon, generator, explore, noise, dof)
    return lstdq(tr, K, lqr.gamma)


def natural_direction(q):
    """Sampled natural-gradient direction ``2 E`` (m x n) from an estimated Q-function."""
    return 2 * q.E


def gauss_newton_direction(q):
    """Sampled Gauss-Newton direction ``G^{-1} E`` (m x n): ``H^{-1} grad`` with Eq 19's ``H``.

    ``K - G^{-1} E = Theta_uu^{-1} Theta_ux`` is Hewer's policy-iteration step,
    Bradtke, Ydstie and Barto's (1994) Q-learning policy improvement.
    """
    return torch.linalg.solve(q.G, q.E)


def estimate_sigma(lqr, K, n_rollouts, horizon, generator, noise="gaussian", dof=5, x0=None, w=None):
    """Estimate the discounted state covariance Sigma_K of Eq 18 from rollouts.

    ``Sigma = sum_t gamma^t E[x_t x_t']`` (the sum solves Eq 18 with
    ``Sigma_eff = Sigma0 + gamma/(1-gamma) Sigma_w``); the estimate is the
    sample mean of ``sum_{t<T} gamma^t x_t x_t'``, biased low by
    ``gamma^T`` times a bounded matrix (the covariance from ``t = T`` on).

    Parameters
    ----------
    lqr : LQR
    K : array_like or torch.Tensor
        A gamma-stabilizing gain. When ``x0`` and ``w`` are given the result
        is differentiable in ``K`` (pathwise), and ``K`` is not validated.
    n_rollouts, horizon : int
    generator : torch.Generator or int
    noise, dof
        Noise law.
    x0, w : torch.Tensor, optional
        Fixed initial states ``(N, n)`` and noises ``(T, N, n)``.

    Returns
    -------
    Estimate
        ``value``: the n x n estimate.
    """
    if x0 is None or w is None:
        K = check_gain(lqr, K)
        n_rollouts = check_count(n_rollouts, "n_rollouts")
        horizon = check_horizon(horizon)
        noise, dof = check_noise(noise, dof)
        gen = as_generator(generator, lqr.device)
        r = simulate(lqr, K, n_rollouts, horizon, gen, noise=noise, dof=dof, record=True)
        X = r.states[:-1]
    else:
        X = _pathwise_states(lqr, K, x0, w)
        n_rollouts, horizon = x0.shape[0], w.shape[0]
    disc = lqr.gamma ** torch.arange(horizon, dtype=lqr.dtype, device=lqr.device)
    S = torch.einsum("t,tni,tnj->ij", disc, X, X) / n_rollouts
    return Estimate((S + S.mT) / 2, n_rollouts, n_rollouts * horizon)


def _pathwise_states(lqr, K, x0, w):
    AclT = (lqr.A - lqr.B @ K).mT
    xs = [x0]
    x = x0
    for t in range(w.shape[0] - 1):
        x = x @ AclT + w[t]
        xs.append(x)
    return torch.stack(xs)
