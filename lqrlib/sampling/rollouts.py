"""Batched rollouts of a policy ``u = -K x`` (+ exploration) on an environment.

Rollouts see the system only through :mod:`~lqrlib.sampling.environment`
(``reset`` / ``step``). On a simulated LQR all trajectories of a batch advance together: one tensor operation per time
step over the whole batch,

.. math::

    x_{t+1} = A x_t + B u_t + w_t, \\qquad u_t = -K x_t + \\sigma_u \\eta_t,

with ``x_0 ~ Sigma0^{1/2} z``, ``w_t ~ Sigma_w^{1/2} z`` (``z`` standard
Gaussian, or a multivariate Student-t scaled to the same covariance) and
optional exploration ``eta_t ~ N(0, I)`` on the input. A rollout of horizon
``tau`` returns the truncated discounted return
``J_tau = sum_{t<tau} gamma^t (x_t'Q x_t + u_t'R u_t)``.

Truncation bias (no exploration): since the cost-to-go from ``x_tau`` is
``x_tau'P x_tau + gamma/(1-gamma) tr(P Sigma_w)``,

.. math::

    J(K) - \\mathbb{E} J_\\tau(K) = \\gamma^\\tau \\Big(\\operatorname{tr}(P \\Sigma_\\tau)
        + \\tfrac{\\gamma}{1-\\gamma} \\operatorname{tr}(P \\Sigma_w)\\Big),
    \\qquad \\Sigma_\\tau = \\mathbb{E}\\, x_\\tau x_\\tau^\\top,

``gamma^tau`` times a number computed by :func:`truncation_bias` in
``O(tau n^3)`` (``Sigma_{t+1} = Acl Sigma_t Acl' + Sigma_w``, ``Sigma_0 = Sigma0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._validation import check_positive_float
from ..errors import LQRInputError, NotStabilizingError
from ._common import check_count, check_gain, check_horizon, env_gain
from .environment import as_generator

__all__ = ["Rollouts", "rollout", "run_policy", "truncated_cost", "truncation_bias"]


@dataclass(frozen=True)
class Rollouts:
    """A batch of trajectories.

    Attributes
    ----------
    returns : torch.Tensor, shape (N,)
        Truncated discounted returns ``J_tau`` of each rollout.
    states : torch.Tensor or None, shape (T+1, N, n)
        States, when recorded.
    inputs : torch.Tensor or None, shape (T, N, m)
        Inputs, when recorded.
    costs : torch.Tensor or None, shape (T, N)
        Stage costs ``x'Qx + u'Ru`` (undiscounted), when recorded.
    horizon : int
        ``tau``.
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
        """Number of simulated state transitions, ``N tau``."""
        return self.n_rollouts * self.horizon


def run_policy(env, gains, n_rollouts, horizon, generator, explore=0.0, record=False, replicas=1):
    """Core batched rollout on an environment (no validation; see :func:`rollout`).

    Parameters
    ----------
    env : environment
        Anything with ``reset`` / ``step`` (see :mod:`lqrlib.sampling.environment`).
    gains : torch.Tensor, shape (m, n) or (replicas * N, m, n)
        One gain for all, or one gain per rollout.
    replicas : int
        Simulator-only common random numbers: ``replicas`` blocks of
        ``N = n_rollouts`` trajectories with the same initial states, noises
        and exploration (``env.reset(N, generator, replicas)``).

    Returns
    -------
    Rollouts
        Raises :class:`~lqrlib.NotStabilizingError` if a return is not finite.
    """
    N = n_rollouts
    per_rollout = gains.dim() == 3
    x = env.reset(N, generator, replicas) if replicas > 1 else env.reset(N, generator)
    KT = None if per_rollout else gains.mT
    ret = torch.zeros(x.shape[0], dtype=env.dtype, device=env.device)
    states, inputs, costs = ([x] if record else None), ([] if record else None), ([] if record else None)
    disc = 1.0
    for _ in range(horizon):
        u = -(gains * x.unsqueeze(-2)).sum(-1) if per_rollout else -(x @ KT)
        if explore:
            eta = torch.randn((N, env.m), generator=generator, dtype=env.dtype, device=env.device)
            u = u + explore * (eta.repeat(replicas, 1) if replicas > 1 else eta)
        x_next, c = env.step(u)
        ret = ret + disc * c
        disc *= env.gamma
        if record:
            states.append(x_next)
            inputs.append(u)
            costs.append(c)
        x = x_next
    if not bool(torch.isfinite(ret).all()):
        raise NotStabilizingError("K is not gamma-stabilizing: the rollouts diverged (non-finite returns)")
    if record:
        return Rollouts(ret, torch.stack(states), torch.stack(inputs), torch.stack(costs), horizon)
    return Rollouts(ret, None, None, None, horizon)


def rollout(system, K, n_rollouts, horizon, generator, explore=0.0, record=False):
    """Simulate ``n_rollouts`` trajectories of the closed loop ``u = -K x`` (+ exploration).

    Parameters
    ----------
    system : environment or LQR
        An environment (see :mod:`lqrlib.sampling.environment`), or an
        :class:`~lqrlib.LQR`, simulated with Gaussian noise by
        :class:`~lqrlib.sampling.LQRSimulator` (for another noise law pass
        ``LQRSimulator(lqr, noise)``).
    K : array_like, shape (m, n) or vec(K)
        The gain (gamma-stabilizing: checked with the model when ``system``
        is an LQR, from the data otherwise).
    n_rollouts : int
        Number of trajectories, positive.
    horizon : int
        Number of steps ``tau``, positive.
    generator : torch.Generator or int
        Source of randomness (an int seeds a new generator on the system's device).
    explore : float
        Standard deviation ``sigma_u`` of Gaussian exploration added to the input (0: none).
    record : bool
        Keep states, inputs and stage costs (memory ``O(N tau n)``).

    Returns
    -------
    Rollouts

    Raises
    ------
    LQRInputError
        For a non-stabilizing ``K`` (:class:`~lqrlib.NotStabilizingError`),
        ``n_rollouts`` or ``horizon`` not a positive int, ``explore < 0``.
    """
    env, K = env_gain(system, K)
    if K.dim() != 2:
        raise LQRInputError(f"K must be one (m, n) gain, got shape {tuple(K.shape)}")
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    horizon = check_horizon(horizon)
    explore = check_positive_float(explore, "explore", allow_zero=True)
    gen = as_generator(generator, env.device)
    return run_policy(env, K, n_rollouts, horizon, gen, explore, record)


def _covariance_at(lqr, Acl, horizon):
    S = lqr.Sigma0.clone()
    for _ in range(horizon):
        S = Acl @ S @ Acl.mT + lqr.Sigma_w
    return S


def truncation_bias(lqr, K, horizon):
    """``J(K) - E J_tau(K) = gamma^tau (tr(P Sigma_tau) + gamma/(1-gamma) tr(P Sigma_w))`` (no exploration).

    Parameters
    ----------
    lqr : LQR
    K : array_like
        A gamma-stabilizing gain.
    horizon : int
        ``tau``, positive.

    Returns
    -------
    float
        The exact bias, a non-negative number of the form ``gamma^tau c_tau``.
    """
    K = check_gain(lqr, K)
    horizon = check_horizon(horizon)
    pt = lqr.at(K)
    S_T = _covariance_at(lqr, pt.Acl, horizon)
    g = lqr.gamma
    c_T = torch.trace(pt.P @ S_T) + g / (1 - g) * torch.trace(pt.P @ lqr.Sigma_w)
    return float(g**horizon * c_T)


def truncated_cost(lqr, K, horizon):
    """``E J_tau(K) = J(K) - truncation_bias(K, tau)``: the expected truncated return."""
    return float(lqr.cost(check_gain(lqr, K))) - truncation_bias(lqr, K, horizon)
