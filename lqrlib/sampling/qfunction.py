"""The Q-function of a gain by least squares on transitions (LSTD-Q), and Sigma_K from rollouts.

For the gain ``K`` the state-action value function is a quadratic plus a constant,

.. math::

    Q_K(x, u) = z^\\top \\Theta z + q_0, \\qquad z = (x, u), \\qquad
    q_0 = \\tfrac{\\gamma}{1-\\gamma} \\operatorname{tr}(P \\Sigma_w),

.. math::

    \\Theta = \\begin{bmatrix} Q + \\gamma A^\\top P A & \\gamma A^\\top P B \\\\
                          \\gamma B^\\top P A & R + \\gamma B^\\top P B \\end{bmatrix},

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

The same least-squares matrix with other right-hand sides evaluates other
stage costs. With the cost ``x_i x_j`` the value of ``K`` is
``Sigma_K[i, j]`` (``tr(M Sigma_K)`` is the discounted cost of ``x'Mx``), so
the state covariance of Eq 18 of ANY target gain is estimated off-policy
from the same transitions and the observed initial states
(:func:`lstd_sigma`): ``Sigma_hat[i, j] = tr(P_ij Sigma0_hat) + q0_ij``.
Everything here reads transitions only; nothing touches ``A`` or ``B``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._validation import check_positive_float
from ..errors import LQRInputError
from ._common import Estimate, check_count, check_horizon, env_gain
from .environment import as_generator
from .rollouts import run_policy

__all__ = [
    "Moments",
    "QFunction",
    "Transitions",
    "collect_transitions",
    "estimate_sigma",
    "estimated_cost",
    "gauss_newton_direction",
    "lstd_sigma",
    "lstdq",
    "natural_direction",
    "q_function",
]


@dataclass(frozen=True)
class Transitions:
    """Flattened transitions ``(x_t, u_t, c_t, x_{t+1})`` of rollouts, with their initial states.

    Attributes
    ----------
    x, u, x_next : torch.Tensor, shapes (M, n), (M, m), (M, n)
    c : torch.Tensor, shape (M,)
        Stage costs ``x'Qx + u'Ru`` as observed.
    x0 : torch.Tensor, shape (rollouts, n)
        The initial state of each rollout (for values of the start distribution).
    rollouts : int
        Rollouts they came from.
    """

    x: torch.Tensor
    u: torch.Tensor
    c: torch.Tensor
    x_next: torch.Tensor
    x0: torch.Tensor
    rollouts: int

    @property
    def count(self):
        """Number of transitions ``M``."""
        return int(self.x.shape[0])

    @staticmethod
    def cat(parts):
        """Pool several batches of transitions (off-policy estimators may use them all)."""
        parts = list(parts)
        if not parts:
            raise LQRInputError("parts must hold at least one Transitions")
        return Transitions(*(torch.cat([getattr(p, f) for p in parts]) for f in ("x", "u", "c", "x_next", "x0")),
                           sum(p.rollouts for p in parts))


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
        return _value(self.Theta, self.K)


def _value(Theta, K):
    n = K.shape[-1]
    M = torch.cat([torch.eye(n, dtype=K.dtype, device=K.device), -K])
    return M.mT @ Theta @ M


def collect_transitions(system, K, n_rollouts, horizon, generator, explore):
    """Run exploring rollouts ``u = -K x + explore * eta`` and return their transitions.

    Parameters
    ----------
    system : environment or LQR
        See :func:`lqrlib.sampling.rollout`.
    K : array_like
        The behaviour gain.
    n_rollouts, horizon : int
        Positive.
    generator : torch.Generator or int
    explore : float
        Exploration standard deviation, positive (LSTD-Q and least-squares
        identification need excited inputs).

    Returns
    -------
    Transitions
    """
    env, K = env_gain(system, K)
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    horizon = check_horizon(horizon)
    explore = check_positive_float(explore, "explore")
    gen = as_generator(generator, env.device)
    r = run_policy(env, K, n_rollouts, horizon, gen, explore, record=True)
    n, m = env.n, env.m
    return Transitions(r.states[:-1].reshape(-1, n), r.inputs.reshape(-1, m), r.costs.reshape(-1),
                       r.states[1:].reshape(-1, n), r.states[0], n_rollouts)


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


def _lift(K):
    """The matrix ``L(K)`` with ``phi((x, -K x)) = L(K) psi(x)``, ``psi(x) = (x_a x_b)_{a<=b}, 1`` (quadratic in K)."""
    m, n = K.shape
    d = n + m
    Mk = torch.cat([torch.eye(n, dtype=K.dtype, device=K.device), -K])  # z = Mk x
    i, j = torch.triu_indices(d, d, device=K.device)
    a, b = torch.triu_indices(n, n, device=K.device)
    W = Mk[i][:, a] * Mk[j][:, b] + torch.where(a == b, 0.0, 1.0) * Mk[i][:, b] * Mk[j][:, a]
    p, q = W.shape[0] + 1, W.shape[1] + 1
    return torch.cat([torch.cat([W, torch.zeros(p - 1, 1, dtype=K.dtype, device=K.device)], 1),
                   torch.cat([torch.zeros(1, q - 1, dtype=K.dtype, device=K.device),
                              torch.ones(1, 1, dtype=K.dtype, device=K.device)], 1)])


@dataclass(frozen=True)
class Moments:
    """Sufficient statistics of transitions for LSTD-Q, off-policy ``Sigma`` and least-squares identification.

    Sums over transitions of ``phi(z) phi(z)'``, ``phi(z) psi(x')'`` (the
    next features are ``L(K) psi(x')`` for any target gain ``K``), of
    ``phi(z)`` times the stage costs (the observed cost and the costs
    ``x_i x_j``), of ``z z'`` and ``z x''`` (identification), and of
    ``x0 x0'`` over the initial states. Adding a batch (``a + b``) is
    recursive, pooled LSTD-Q: every transition collected so far stays valid
    for evaluating any gain (off-policy), in O(1) memory.
    """

    FF: torch.Tensor
    FN: torch.Tensor
    Fc: torch.Tensor
    ZZ: torch.Tensor
    ZX: torch.Tensor
    S0: torch.Tensor
    n: int
    m: int
    count: int
    rollouts: int

    @staticmethod
    def of(transitions):
        """The moments of a :class:`Transitions` batch."""
        if isinstance(transitions, Moments):
            return transitions
        x, u, xn = transitions.x, transitions.u, transitions.x_next
        n, m = x.shape[1], u.shape[1]
        z = torch.cat([x, u], dim=1)
        Phi = _features(z)
        Psi = _features(xn)
        costs = torch.cat([transitions.c[:, None], _covariance_costs(x)[0]], 1)
        x0 = transitions.x0
        return Moments(Phi.mT @ Phi, Phi.mT @ Psi, Phi.mT @ costs, z.mT @ z, z.mT @ xn, x0.mT @ x0,
                       n, m, transitions.count, transitions.rollouts)

    def __add__(self, other):
        if (self.n, self.m) != (other.n, other.m):
            raise LQRInputError(f"moments must be of the same (n, m) = {(self.n, self.m)}, got {(other.n, other.m)}")
        f = ("FF", "FN", "Fc", "ZZ", "ZX", "S0")
        return Moments(*(getattr(self, k) + getattr(other, k) for k in f), self.n, self.m,
                       self.count + other.count, self.rollouts + other.rollouts)

    @property
    def Sigma0(self):
        """Mean of ``x0 x0'`` over the observed initial states."""
        return self.S0 / self.rollouts


def _lstd(data, K, gamma, which=slice(0, 1)):
    """LSTD-Q coefficients (one column per stage cost in ``which``) at the target gain ``K``."""
    mo = Moments.of(data)
    n, m = mo.n, mo.m
    if K.shape != (m, n):
        raise LQRInputError(f"K must have shape ({m}, {n}), got {tuple(K.shape)}")
    d = n + m
    p = d * (d + 1) // 2 + 1
    if mo.count < p:
        raise LQRInputError(f"transitions must number at least {p} (the unknowns of Theta), got {mo.count}")
    scale = (torch.diagonal(mo.FF) / mo.count).sqrt().clamp(min=torch.finfo(mo.FF.dtype).tiny)
    Mat = (mo.FF - gamma * mo.FN @ _lift(K).mT) / scale[:, None] / scale[None, :]
    b = mo.Fc[:, which] / scale[:, None]
    try:
        coef = torch.linalg.solve(Mat, b) / scale[:, None]
    except RuntimeError as exc:  # torch.linalg.LinAlgError
        raise LQRInputError("LSTD-Q system is singular: the inputs are not excited (explore > 0?)") from exc
    if not bool(torch.isfinite(coef.detach()).all()):
        raise LQRInputError("LSTD-Q system is singular: the inputs are not excited (explore > 0?)")
    return coef, d, mo


def lstdq(transitions, K, gamma):
    """LSTD-Q estimate of the Q-function of ``K`` from transitions (any behaviour).

    Differentiable in ``K`` (the data are fixed; the next actions are ``-K x'``).

    Parameters
    ----------
    transitions : Transitions or Moments
        The data, or their pooled sufficient statistics.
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
    coef, d, mo = _lstd(transitions, K, gamma)
    return QFunction(_theta_matrix(coef[:, 0], d), coef[-1, 0], K, mo.rollouts, mo.count)


def _covariance_costs(x):
    n = x.shape[1]
    i, j = torch.triu_indices(n, n, device=x.device)
    return x[:, i] * x[:, j], (i, j)


def lstd_sigma(transitions, K, gamma):
    """Off-policy estimate of ``Sigma_K`` (Eq 18) from transitions and their initial states.

    ``Sigma_K[i, j]`` is the discounted cost of the stage cost ``x_i x_j``
    under ``K``; LSTD-Q evaluates it (same matrix as :func:`lstdq`, other
    right-hand sides) and ``Sigma_hat[i, j] = tr(P_ij Sigma0_hat) + q0_ij``
    with ``Sigma0_hat`` the mean of ``x0 x0'`` over the observed initial states.

    Parameters
    ----------
    transitions : Transitions or Moments
    K : torch.Tensor, shape (m, n)
    gamma : float

    Returns
    -------
    torch.Tensor, shape (n, n)
    """
    mo = Moments.of(transitions)
    n = mo.n
    k = n * (n + 1) // 2
    coef, d, _ = _lstd(mo, K, gamma, slice(1, 1 + k))
    S0 = mo.Sigma0
    vals = torch.stack([torch.trace(_value(_theta_matrix(coef[:, c], d), K) @ S0) + coef[-1, c] for c in range(k)])
    i, j = torch.triu_indices(n, n, device=vals.device)
    S = torch.zeros(n, n, dtype=vals.dtype, device=vals.device).index_put((i, j), vals)
    return S + S.mT - torch.diag(torch.diagonal(S))


def estimated_cost(transitions, K, gamma):
    """Off-policy estimate of ``J(K) = E[x0'P x0] + q0`` from transitions (LSTD-Q and the observed ``x0``)."""
    q = lstdq(transitions, K, gamma)
    return float(torch.trace(q.P @ Moments.of(transitions).Sigma0) + q.q0)


def q_function(system, K, n_rollouts, horizon, generator, explore):
    """Collect exploring rollouts at ``K`` and return the LSTD-Q estimate of ``Q_K`` (see :func:`lstdq`)."""
    env, K = env_gain(system, K)
    tr = collect_transitions(env, K, n_rollouts, horizon, generator, explore)
    return lstdq(tr, K, env.gamma)


def natural_direction(q):
    """Sampled natural-gradient descent direction ``-2 E`` (m x n), to be added: ``K + a D``."""
    return -2 * q.E


def gauss_newton_direction(q):
    """Sampled Gauss-Newton descent direction ``-G^{-1} E`` (m x n): ``-H^{-1} grad`` with Eq 19's ``H``.

    ``K - G^{-1} E = Theta_uu^{-1} Theta_ux`` is Hewer's policy-iteration step,
    Bradtke, Ydstie and Barto's (1994) Q-learning policy improvement.
    """
    return -torch.linalg.solve(q.G, q.E)


def estimate_sigma(system, K, n_rollouts, horizon, generator):
    """Estimate the discounted state covariance Sigma_K of Eq 18 from on-policy rollouts.

    ``Sigma = sum_t gamma^t E[x_t x_t']`` (the sum solves Eq 18 with
    ``Sigma_eff = Sigma0 + gamma/(1-gamma) Sigma_w``); the estimate is the
    sample mean of ``sum_{t<tau} gamma^t x_t x_t'``, biased low by
    ``gamma^tau`` times a bounded matrix (the covariance from ``t = tau`` on).
    :func:`lstd_sigma` estimates it off-policy instead.

    Returns
    -------
    Estimate
        ``value``: the n x n estimate.
    """
    env, K = env_gain(system, K)
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    horizon = check_horizon(horizon)
    gen = as_generator(generator, env.device)
    X = run_policy(env, K, n_rollouts, horizon, gen, record=True).states[:-1]
    disc = env.gamma ** torch.arange(horizon, dtype=env.dtype, device=env.device)
    S = torch.einsum("t,tni,tnj->ij", disc, X, X) / n_rollouts
    return Estimate((S + S.mT) / 2, n_rollouts, n_rollouts * horizon)
