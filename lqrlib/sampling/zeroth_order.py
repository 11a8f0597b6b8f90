"""Zeroth-order (derivative-free) gradient estimates by smoothing on a sphere.

With ``U`` uniform on the sphere of radius ``r`` in ``R^d`` (``d = m n``) and
``J_r(K) = E_{V in ball(r)} J(K + V)`` the ball-smoothed cost,

.. math::

    \\nabla J_r(K) = \\frac{d}{r^2}\\, \\mathbb{E}_U [J(K + U)\\, U]
                  = \\frac{d}{2 r^2}\\, \\mathbb{E}_U [(J(K + U) - J(K - U))\\, U]

(Flaxman et al. 2005; Fazel et al. 2018 for the LQR; the two-point form is
Malik et al. 2019). Each ``J`` is replaced by one truncated rollout. On a real
system the rollouts at ``K + U`` and ``K - U`` have independent initial
states and noises (the default). A simulator can replay the same initial
state and noise sequence for both (``common_random_numbers=True``, a
simulator-only option), which cancels most of the variance.

Bias: ``E[estimate] = grad J_{r,T}``, the smoothed gradient of the truncated
cost. Smoothing bias ``grad J_r - grad J = E_V[grad J(K+V) - grad J(K) - H V]``
is ``O(r^2)`` (the Hessian term averages out by symmetry):
``|grad J_r - grad J| <= (r^2 / 2) sup_{ball(r)} |D^3 J|``.
"""

from __future__ import annotations

import torch

from ..errors import LQRInputError
from ..linalg import unvec
from ._common import Estimate, check_count, check_horizon, check_radius, env_gain
from .environment import as_generator
from .rollouts import run_policy

__all__ = ["sphere_directions", "zeroth_order_gradient"]


def sphere_directions(count, d, radius, generator, dtype=torch.float64, device="cpu"):
    """``count`` directions uniform on the sphere of radius ``radius`` in ``R^d``, shape (count, d)."""
    U = torch.randn((count, d), generator=generator, dtype=dtype, device=device)
    return radius * U / torch.linalg.vector_norm(U, dim=-1, keepdim=True)


def zeroth_order_gradient(system, K, n_directions, radius, horizon, generator, two_point=True,
                          common_random_numbers=False):
    """Estimate ``grad J(K)`` (Eq 16, as vec) from rollouts at randomly perturbed gains.

    Parameters
    ----------
    system : environment or LQR
        Seen only through returns (see :mod:`lqrlib.sampling.environment`).
    K : array_like, shape (m, n), or torch.Tensor (S, m, n)
        A gamma-stabilizing gain, or a batch of ``S`` gains estimated
        independently in one batched simulation. The perturbed gains
        ``K +- U`` are simulated as they are (choose ``radius`` small enough
        for them to stabilize; Fazel et al. 2018).
    n_directions : int
        Number of random directions ``U`` per gain.
    radius : float
        Smoothing radius ``r > 0``.
    horizon : int
        Rollout length ``tau``.
    generator : torch.Generator or int
    two_point : bool
        Two-point (``J(K+U) - J(K-U)``, two rollouts per direction) or one-point
        (``J(K+U)``, one rollout per direction) smoothing.
    common_random_numbers : bool
        Simulator only: the rollouts at ``K + U`` and ``K - U`` replay the
        same initial state and noises (needs an environment whose ``reset``
        takes ``replicas``, such as :class:`~lqrlib.sampling.LQRSimulator`).
        Default False: independent rollouts, as on a real system.

    Returns
    -------
    Estimate
        ``value`` of shape ``(m n,)`` (or ``(S, m n)``); ``rollouts`` and
        ``transitions`` count all gains of the batch.

    Raises
    ------
    LQRInputError
        Non-stabilizing ``K``, ``n_directions`` or ``horizon`` not positive
        ints, ``radius <= 0``, common random numbers on an environment that
        cannot replay.
    """
    env, K = env_gain(system, K)
    n_directions = check_count(n_directions, "n_directions")
    radius = check_radius(radius)
    horizon = check_horizon(horizon)
    crn = bool(common_random_numbers)
    if crn and not two_point:
        raise LQRInputError("common_random_numbers needs two_point=True")
    gen = as_generator(generator, env.device)
    batched = K.dim() == 3
    Ks = K if batched else K[None]
    S, m, n = Ks.shape
    d = m * n
    U = sphere_directions(S * n_directions, d, radius, gen, env.dtype, env.device)
    Um = unvec(U, m, n).reshape(S, n_directions, m, n)
    plus = (Ks[:, None] + Um).reshape(-1, m, n)
    N = S * n_directions
    if two_point:
        minus = (Ks[:, None] - Um).reshape(-1, m, n)
        gains = torch.cat([plus, minus])
        if crn:
            try:
                r = run_policy(env, gains, N, horizon, gen, replicas=2)
            except TypeError as exc:
                raise LQRInputError("common_random_numbers needs a simulator whose reset takes replicas") from exc
        else:
            r = run_policy(env, gains, 2 * N, horizon, gen)
        diff = (r.returns[:N] - r.returns[N:]).reshape(S, n_directions, 1)
        g = d / (2 * radius**2) * (diff * U.reshape(S, n_directions, d)).mean(1)
        rollouts = 2 * N
    else:
        r = run_policy(env, plus, N, horizon, gen)
        J = r.returns.reshape(S, n_directions, 1)
        g = d / radius**2 * (J * U.reshape(S, n_directions, d)).mean(1)
        rollouts = N
    return Estimate(g if batched else g[0], rollouts, rollouts * horizon)
