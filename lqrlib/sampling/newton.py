"""The exact Newton direction (Eqs 21-23) from transitions alone.

The exact Hessian is the derivative of the gradient ``grad J(K) = vec(2 E_K Sigma_K)``
(Eq 16). Differentiating only the first factor, ``Sigma`` held fixed,

.. math::

    J_1 = \\frac{\\partial \\operatorname{vec}(2 E_{K'} \\Sigma_K)}{\\partial \\operatorname{vec} K'}
        = 2 (\\Sigma \\otimes G) - 2 \\gamma L, \\qquad
    L = (\\Sigma A_K^\\top \\otimes B^\\top) \\frac{\\partial \\operatorname{vec} P}{\\partial \\theta},

because ``dE = G dK - gamma B' dP A_K``. The exact Hessian of Eqs 21-23 is
``2 (Sigma kron G) - 2 gamma (L + L')``, so

.. math::

    \\nabla^2 J = J_1 + J_1^\\top - 2 (\\Sigma \\otimes G):

the transition term needs no derivative of ``Sigma`` (hence no model to
simulate states with). Every piece has an off-policy estimate from ONE set of
exploring transitions:

* ``E_hat(K') = Theta_uu(K') K' - Theta_ux(K')`` by LSTD-Q
  (:func:`lqrlib.sampling.lstdq`), a smooth function of the target ``K'``
  (it enters only through the next actions ``-K' x'``), differentiated by
  autograd at ``K' = K``;
* ``G_hat = Theta_uu(K)`` from the same Q-function;
* ``Sigma_hat`` by :func:`lqrlib.sampling.lstd_sigma` (LSTD with the stage
  costs ``x_i x_j`` and the observed initial states).

Consistency: the LSTD matrix and right-hand sides are sample means of
polynomials in ``K'``, so they and their ``K'``-derivatives converge by the
law of large numbers, uniformly near ``K``; wherever the limit matrix is
invertible ``E_hat``, its Jacobian, ``G_hat`` and ``Sigma_hat`` converge at
the rate ``O(M^{-1/2})`` in the number ``M`` of transitions (no truncation
bias: each transition is used as it is).
"""

from __future__ import annotations

import torch

from ..errors import LQRInputError
from ..linalg import unvec, vec
from ._common import Estimate, env_gain
from .qfunction import Moments, Transitions, collect_transitions, lstd_sigma, lstdq

__all__ = ["hessian_from_transitions", "newton_direction", "newton_from_transitions", "sampled_hessian"]


def hessian_from_transitions(transitions, K, gamma):
    """Sampled gradient and exact Hessian at ``K`` from transitions (any exploring behaviour).

    Parameters
    ----------
    transitions : Transitions or Moments
        The data (pooled moments for data reuse).
    K : torch.Tensor, shape (m, n)
    gamma : float

    Returns
    -------
    Estimate
        ``value``: the mn x mn Hessian estimate ``J1 + J1' - 2 Sigma_hat kron G_hat``
        (symmetric by construction); ``extra`` holds ``grad`` (vec, length mn),
        ``E``, ``G`` and ``Sigma``.
    """
    if not isinstance(transitions, (Transitions, Moments)):
        raise LQRInputError(f"transitions must be a Transitions or Moments, got {type(transitions).__name__}")
    mo = Moments.of(transitions)
    m, n = K.shape
    K = K.detach()
    q = lstdq(mo, K, gamma)
    Sig = lstd_sigma(mo, K, gamma)

    def grad_fn(theta):
        return vec(2 * lstdq(mo, unvec(theta, m, n), gamma).E @ Sig)

    J1 = torch.autograd.functional.jacobian(grad_fn, vec(K))
    H = J1 + J1.mT - 2 * torch.kron(Sig, q.G)
    H = (H + H.mT) / 2
    g = vec(2 * q.E @ Sig)
    return Estimate(H, mo.rollouts, mo.count, extra={"grad": g, "E": q.E, "G": q.G, "Sigma": Sig})


def newton_from_transitions(transitions, K, gamma):
    """Sampled exact-Newton descent direction ``D = -(H + gamma Lambda)^{-1} grad`` (m x n), to be added.

    If the sampled Hessian is not positive definite the direction is the
    Gauss-Newton one ``-G_hat^{-1} E_hat`` (``extra["fallback"]`` is True).
    """
    est = hessian_from_transitions(transitions, K, gamma)
    H, g = est.value, est.extra["grad"]
    m, n = K.shape
    L, info = torch.linalg.cholesky_ex(H)
    if int(info) == 0:
        D = -unvec(torch.cholesky_solve(g[:, None], L)[:, 0], m, n)
        fallback = False
    else:
        D = -torch.linalg.solve(est.extra["G"], est.extra["E"])
        fallback = True
    return Estimate(D, est.rollouts, est.transitions, extra=dict(est.extra, hessian=H, fallback=fallback))


def sampled_hessian(system, K, n_rollouts, horizon, generator, explore):
    """Collect exploring rollouts at ``K`` and return :func:`hessian_from_transitions` of them.

    Parameters
    ----------
    system : environment or LQR
        Seen only through transitions (see :mod:`lqrlib.sampling.environment`).
    K : array_like
    n_rollouts, horizon : int
    generator : torch.Generator or int
    explore : float
        Exploration standard deviation, positive.

    Returns
    -------
    Estimate
    """
    env, K = env_gain(system, K)
    tr = collect_transitions(env, K, n_rollouts, horizon, generator, explore)
    return hessian_from_transitions(tr, K, env.gamma)


def newton_direction(system, K, n_rollouts, horizon, generator, explore):
    """Collect exploring rollouts at ``K`` and return :func:`newton_from_transitions` of them."""
    env, K = env_gain(system, K)
    tr = collect_transitions(env, K, n_rollouts, horizon, generator, explore)
    return newton_from_transitions(tr, K, env.gamma)
