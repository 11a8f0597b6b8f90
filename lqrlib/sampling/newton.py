"""The exact Newton direction (Eqs 21-23) from samples.

The exact Hessian is the derivative of the gradient, ``grad J(K) = 2 E_K Sigma_K``
(Eq 16). Both factors have model-free estimates that are smooth functions of
``K`` on FIXED data:

* ``E_K = Theta_uu(K) K - Theta_ux(K)`` from off-policy LSTD-Q
  (:func:`lqrlib.sampling.qfunction.lstdq`): one set of exploring transitions, the
  target gain entering only through the next actions ``-K x'``;
* ``Sigma_K`` from rollouts with their initial states and noises held fixed
  (common random numbers): each state ``x_t`` is a polynomial in ``K``.

The sampled Hessian is the Jacobian of ``vec(2 E_hat(K) Sigma_hat(K))`` in
``vec(K)`` (by autograd), symmetrized. It contains the Gauss-Newton part
``2 Sigma kron G`` AND the transition term ``gamma Lambda``: how ``P`` changes
with ``K`` enters through ``d Theta / d K``, i.e. through the Q-functions of
the neighbouring gains evaluated on the same data.

Consistency: the LSTD-Q matrix and right side are sample means of
polynomials in ``K`` (features quadratic in ``K x'``), so they and all their
``K``-derivatives are polynomials whose coefficients are sample moments of
``(x, u, x')``; by the law of large numbers the coefficients converge, hence
``E_hat`` and its derivatives converge to ``E`` and its derivatives,
uniformly near ``K``, wherever the limit matrix is invertible. Likewise
``Sigma_hat(K)`` is a polynomial (degree ``2T``) in ``K`` with sample-mean
coefficients, converging with its derivatives to ``Sigma_T(K)``, which is
``gamma^T``-close to ``Sigma_K``. The error is ``O(N^{-1/2})`` plus
``O(gamma^T)``.
"""

from __future__ import annotations

import torch

from .._validation import check_positive_float
from ..errors import LQRInputError
from ..linalg import unvec, vec
from ._common import Estimate, as_generator, check_count, check_gain, check_horizon, check_noise
from .qfunction import collect_transitions, estimate_sigma, lstdq
from .rollouts import _scaled, draw_noise

__all__ = ["sampled_hessian", "newton_direction"]


def sampled_hessian(lqr, K, n_rollouts, horizon, generator, explore, noise="gaussian", dof=5):
    """Sampled gradient and exact Hessian at ``K``.

    Half of the rollouts (rounded up) explore and feed LSTD-Q, the other half
    (at least one) run ``u = -K x`` and feed ``Sigma_hat``.

    Parameters
    ----------
    lqr : LQR
    K : array_like
        A gamma-stabilizing gain.
    n_rollouts : int
        Total rollouts, at least 2.
    horizon : int
    generator : torch.Generator or int
    explore : float
        Exploration standard deviation of the LSTD-Q rollouts, positive.
    noise, dof
        Noise law.

    Returns
    -------
    Estimate
        ``value``: the mn x mn symmetrized Hessian estimate; ``extra`` holds
        ``grad`` (vec, length mn), ``E``, ``G`` and ``Sigma``.
    """
    K = check_gain(lqr, K)
    n_rollouts = check_count(n_rollouts, "n_rollouts")
    if n_rollouts < 2:
        raise LQRInputError(f"n_rollouts must be at least 2 (LSTD-Q and Sigma rollouts), got {n_rollouts}")
    horizon = check_horizon(horizon)
    explore = check_positive_float(explore, "explore")
    noise, dof = check_noise(noise, dof)
    gen = as_generator(generator, lqr.device)
    n_q = (n_rollouts + 1) // 2
    n_s = n_rollouts - n_q
    tr = collect_transitions(lqr, K, n_q, horizon, gen, explore, noise, dof)
    n, m = lqr.n, lqr.m
    x0 = _scaled(draw_noise((n_s, n), gen, lqr.dtype, lqr.device, noise, dof), lqr.Sigma0)
    w = _scaled(draw_noise((horizon, n_s, n), gen, lqr.dtype, lqr.device, noise, dof), lqr.Sigma_w)

    def parts(theta):
        Kt = unvec(theta, m, n)
        q = lstdq(tr, Kt, lqr.gamma)
        Sig = estimate_sigma(lqr, Kt, n_s, horizon, None, x0=x0, w=w).value
        return q, Sig

    def grad_fn(theta):
        q, Sig = parts(theta)
        return vec(2 * q.E @ Sig)

    theta = vec(K).detach()
    H = torch.autograd.functional.jacobian(grad_fn, theta)
    H = (H + H.mT) / 2
    q, Sig = parts(theta)
    g = vec(2 * q.E @ Sig)
    return Estimate(H, n_rollouts, n_rollouts * horizon,
                    extra=dict(grad=g, E=q.E, G=q.G, Sigma=Sig))


def newton_direction(lqr, K, n_rollouts, horizon, generator, explore, noise="gaussian", dof=5):
    """Sampled exact-Newton direction ``D`` (m x n) solving ``(H + gamma Lambda) vec(D) = grad``.

    The step is ``K - D``. See :func:`sampled_hessian` for the estimates; if
    the sampled Hessian is not positive definite the direction is the
    Gauss-Newton one ``G_hat^{-1} E_hat`` (recorded in ``extra["fallback"]``).

    Returns
    -------
    Estimate
        ``value``: the m x n direction; ``extra`` as in :func:`sampled_hessian`
        plus ``hessian`` and ``fallback``.
    """
    est = sampled_hessian(lqr, K, n_rollouts, horizon, generator, explore, noise, dof)
    H, g = est.value, est.extra["grad"]
    L, info = torch.linalg.cholesky_ex(H)
    if int(info) == 0:
        D = unvec(torch.cholesky_solve(g[:, None], L)[:, 0], lqr.m, lqr.n)
        fallback = False
    else:
        D = torch.linalg.solve(est.extra["G"], est.extra["E"])
        fallback = True
    return Estimate(D, est.rollouts, est.transitions, extra=dict(est.extra, hessian=H, fallback=fallback))
