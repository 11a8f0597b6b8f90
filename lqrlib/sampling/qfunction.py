"""Estimators from transitions: LSTD-Q, ``Sigma_K``, sampled directions and Hessian, nominal control.

``Q_K(x, u) = z' Theta z + q0``, ``z = (x, u)``, ``Theta_uu = G``, ``Theta_uu K - Theta_ux = E``: what natural
gradient, Gauss-Newton (Eq 19) and Newton need, without ``A``, ``B``. LSTD-Q (Bradtke, Ydstie and Barto 1994;
Lagoudakis and Parr 2003) solves the Bellman equation in ``phi(z) = ((z_i z_j)_{i<=j}, 1)``, instruments
``phi(z_t)``: consistent, exact if ``Sigma_w = 0``, no truncation bias, off-policy (any target gain, smoothly).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .._validation import check_positive_float, check_positive_int
from ..errors import LQRInputError
from ..linalg import unvec, vec
from ..lqr import LQR
from .rollouts import Estimate, _as_generator, _env_gain, _run_policy

__all__ = ["collect_transitions", "gauss_newton_direction", "identify", "natural_direction", "newton_direction",
           "nominal_gain", "q_function", "sampled_hessian", "state_covariance"]


@dataclass(frozen=True)
class Transitions:
    """Flattened transitions ``(x_t, u_t, c_t, x_{t+1})`` (``count`` rows) and the initial state of each rollout."""

    x: torch.Tensor
    u: torch.Tensor
    c: torch.Tensor
    x_next: torch.Tensor
    x0: torch.Tensor
    rollouts: int

    count = property(lambda self: int(self.x.shape[0]))

    def moments(self):
        """Their sufficient statistics, a :class:`Moments` (pool batches with ``+``)."""
        z, costs = torch.cat([self.x, self.u], dim=1), torch.cat([self.c[:, None], _features(self.x)[:, :-1]], 1)
        Phi = _features(z)
        return Moments(Phi.mT @ Phi, Phi.mT @ _features(self.x_next), Phi.mT @ costs, z.mT @ z, z.mT @ self.x_next,
                       self.x0.mT @ self.x0, self.x.shape[1], self.u.shape[1], self.count, self.rollouts)


@dataclass(frozen=True)
class Moments:
    """Sums of ``phi(z) phi(z)'``, ``phi(z) psi(x')'``, ``phi(z) [c, x_i x_j]``, ``z z'``, ``z x''``, ``x0 x0'``."""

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

    def moments(self):
        return self

    def __add__(self, other):
        if (self.n, self.m) != (other.n, other.m):
            raise LQRInputError(f"moments must be of the same (n, m) = {(self.n, self.m)}, got {(other.n, other.m)}")
        return Moments(*(getattr(self, k) + getattr(other, k) for k in ("FF", "FN", "Fc", "ZZ", "ZX", "S0")),
                       self.n, self.m, self.count + other.count, self.rollouts + other.rollouts)

    Sigma0 = property(lambda self: self.S0 / self.rollouts, doc="Mean of ``x0 x0'`` over the initial states.")


@dataclass(frozen=True)
class QFunction:
    """An estimated ``Q_K(z) = z' Theta z + q0`` of the gain ``K``; ``Sigma0`` is the observed mean of ``x0 x0'``."""

    Theta: torch.Tensor
    q0: torch.Tensor
    K: torch.Tensor
    Sigma0: torch.Tensor
    rollouts: int
    transitions: int

    n = property(lambda self: self.K.shape[-1])
    G = property(lambda self: self.Theta[self.n:, self.n:], doc="``Theta_uu``, estimates ``G = R + gamma B'PB``.")
    E = property(lambda self: self.G @ self.K - self.Theta[self.n:, :self.n],
                 doc="``Theta_uu K - Theta_ux``, estimates ``E = R K - gamma B'P Acl`` (Eq 16).")
    P = property(lambda self: _value(self.Theta, self.K), doc="``[I; -K]' Theta [I; -K]``, estimates ``P`` (Eq 8).")
    cost = property(lambda self: float(torch.trace(self.P @ self.Sigma0) + self.q0),
                    doc="``tr(P Sigma0) + q0``, estimates ``J(K)`` (a float).")


def _value(Theta, K):
    M = torch.cat([torch.eye(K.shape[-1], dtype=K.dtype, device=K.device), -K])
    return M.mT @ Theta @ M


def _moments(data, K=None):
    if not isinstance(data, (Transitions, Moments)):
        raise LQRInputError(f"transitions must be a Transitions or Moments, got {type(data).__name__}")
    mo = data.moments()
    return mo, (None if K is None else torch.as_tensor(K, dtype=mo.FF.dtype, device=mo.FF.device))


def _features(z):
    i, j = torch.triu_indices(z.shape[-1], z.shape[-1], device=z.device)
    return torch.cat([z[:, i] * z[:, j], torch.ones_like(z[:, :1])], dim=1)


def _theta_matrix(coef, d):
    i, j = torch.triu_indices(d, d, device=coef.device)
    half = torch.where(i == j, coef[:-1], coef[:-1] / 2)
    return torch.zeros(d, d, dtype=coef.dtype, device=coef.device).index_put((i, j), half).index_put((j, i), half)


def _lift(K):
    """``L(K)`` with ``phi((x, -K x)) = L(K) psi(x)``, ``psi(x) = ((x_a x_b)_{a<=b}, 1)`` (quadratic in K)."""
    m, n = K.shape
    Mk = torch.cat([torch.eye(n, dtype=K.dtype, device=K.device), -K])  # z = Mk x
    i, j = torch.triu_indices(n + m, n + m, device=K.device)
    a, b = torch.triu_indices(n, n, device=K.device)
    W = Mk[i][:, a] * Mk[j][:, b] + torch.where(a == b, 0.0, 1.0) * Mk[i][:, b] * Mk[j][:, a]
    return torch.block_diag(W, K.new_ones(1, 1))


def _lstd(mo, K, gamma, which=slice(0, 1)):
    """LSTD-Q coefficients (one column per stage cost in ``which``) of the target gain ``K``, and ``n + m``."""
    n, m = mo.n, mo.m
    if K.shape != (m, n):
        raise LQRInputError(f"K must have shape ({m}, {n}), got {tuple(K.shape)}")
    p = (n + m) * (n + m + 1) // 2 + 1
    if mo.count < p:
        raise LQRInputError(f"transitions must number at least {p} (the unknowns of Theta), got {mo.count}")
    scale = (torch.diagonal(mo.FF) / mo.count).sqrt().clamp(min=torch.finfo(mo.FF.dtype).tiny)
    Mat = (mo.FF - gamma * mo.FN @ _lift(K).mT) / scale[:, None] / scale[None, :]
    coef, info = torch.linalg.solve_ex(Mat, mo.Fc[:, which] / scale[:, None])
    if int(info) != 0 or not bool(torch.isfinite(coef.detach()).all()):
        raise LQRInputError("LSTD-Q system is singular: the inputs are not excited (explore > 0?)")
    return coef / scale[:, None], n + m


def collect_transitions(system, K, n_rollouts, horizon, generator, explore):
    """Run exploring rollouts ``u = -K x + explore * eta`` and return their transitions.

    Parameters
    ----------
    system, K : environment or LQR, array_like
        See :func:`rollout`; the behaviour gain.
    n_rollouts, horizon, generator : int, int, torch.Generator or int
        Positive counts; the source of randomness.
    explore : float
        Exploration standard deviation, positive (LSTD-Q and identification need excited inputs).

    Returns
    -------
    Transitions
        ``x, u, c, x_next`` (one row each), ``x0``, ``rollouts``, ``count``; ``.moments()`` their sums.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> tr = sampling.collect_transitions(lqr, [[0.1, 0.5]], 4, 10, 0, 1.0)
    >>> tr.count, tr.rollouts
    (40, 4)
    """
    env, K = _env_gain(system, K)
    n_rollouts, horizon = check_positive_int(n_rollouts, "n_rollouts"), check_positive_int(horizon, "horizon")
    explore = check_positive_float(explore, "explore")
    r = _run_policy(env, K, n_rollouts, horizon, _as_generator(generator, env.device), explore, record=True)
    return Transitions(r.states[:-1].flatten(0, 1), r.inputs.flatten(0, 1), r.costs.reshape(-1),
                       r.states[1:].flatten(0, 1), r.states[0], n_rollouts)


def q_function(transitions, K, gamma):
    """LSTD-Q estimate of the Q-function of ``K`` from transitions of any exploring behaviour (off-policy).

    ``[sum_t phi(z_t) (phi(z_t) - gamma phi(z'_t))'] theta = sum_t phi(z_t) c_t``, ``z'_t = (x_{t+1}, -K x_{t+1})``;
    ``Theta = [[Q + gamma A'PA, gamma A'PB], [gamma B'PA, R + gamma B'PB]]``, ``q0 = gamma/(1-gamma) tr(P
    Sigma_w)`` (``P`` of Eq 8). Differentiable in ``K`` (the data are fixed).

    Parameters
    ----------
    transitions : Transitions or Moments
        The data, or their pooled sums.
    K, gamma : torch.Tensor (m, n), float
        The target gain and the discount factor of the task.

    Returns
    -------
    QFunction
        ``Theta``, ``q0`` and the estimates ``G``, ``E``, ``P``, ``cost`` (``J(K)``).

    Raises
    ------
    LQRInputError
        With fewer transitions than the ``(n+m)(n+m+1)/2 + 1`` unknowns, or unexcited inputs.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import LQR, sampling, systems
    >>> di, K = systems.double_integrator(), torch.tensor([[0.1, 0.5]])
    >>> # without noise, 40 transitions determine the Q-function exactly
    >>> no_noise = 0 * di.Sigma_w
    >>> clean = LQR(di.A, di.B, di.Q, di.R, di.Sigma0, no_noise, di.gamma)
    >>> tr = sampling.collect_transitions(clean, K, 4, 10, 0, explore=1.0)
    >>> q = sampling.q_function(tr, K, clean.gamma)
    >>> torch.allclose(q.E, clean.at(K).E, rtol=1e-8)
    True
    """
    mo, K = _moments(transitions, K)
    coef, d = _lstd(mo, K, gamma)
    return QFunction(_theta_matrix(coef[:, 0], d), coef[-1, 0], K, mo.Sigma0, mo.rollouts, mo.count)


def state_covariance(transitions, K, gamma):
    """Off-policy estimate of ``Sigma_K`` (Eq 18): ``Sigma_hat[i, j] = tr(P_ij Sigma0_hat) + q0_ij``.

    ``Sigma_K[i, j]``: discounted cost of the stage cost ``x_i x_j`` (LSTD); ``Sigma0_hat``: observed mean ``x0 x0'``.

    Parameters
    ----------
    transitions : Transitions or Moments
        The data, or their pooled sums.
    K, gamma : torch.Tensor (m, n), float
        The target gain and the discount factor of the task.

    Returns
    -------
    torch.Tensor, shape (n, n)

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> lqr, K = systems.double_integrator(), torch.tensor([[0.1, 0.5]])
    >>> tr = sampling.collect_transitions(lqr, K, 2000, 60, 0, 1.0)
    >>> S = sampling.state_covariance(tr, K, lqr.gamma)
    >>> S_true = lqr.at(K).Sigma
    >>> bool(torch.linalg.norm(S - S_true) < 0.1 * torch.linalg.norm(S_true))
    True
    """
    mo, K = _moments(transitions, K)
    n, k = mo.n, mo.n * (mo.n + 1) // 2
    coef, d = _lstd(mo, K, gamma, slice(1, 1 + k))
    vals = torch.stack([torch.trace(_value(_theta_matrix(c, d), K) @ mo.Sigma0) + c[-1] for c in coef.mT])
    i, j = torch.triu_indices(n, n, device=vals.device)
    S = torch.zeros(n, n, dtype=vals.dtype, device=vals.device).index_put((i, j), vals)
    return S + S.mT - torch.diag(torch.diagonal(S))


def natural_direction(q):
    """Sampled natural-gradient descent direction ``-2 E_hat`` (m x n), to be added: ``K + a D``.

    Parameters
    ----------
    q : QFunction
        From :func:`q_function`.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> tr = sampling.collect_transitions(lqr, [[0.1, 0.5]], 20, 60, 0, 1.0)
    >>> q = sampling.q_function(tr, [[0.1, 0.5]], 0.9)
    >>> bool((sampling.natural_direction(q) == -2 * q.E).all())
    True
    """
    return -2 * q.E


def gauss_newton_direction(q):
    """Sampled Gauss-Newton direction ``-G_hat^{-1} E_hat`` (m x n), ``-H^{-1} grad`` with Eq 19's ``H``.

    ``K - G^{-1} E = Theta_uu^{-1} Theta_ux``: Hewer's step, the policy improvement of Bradtke, Ydstie and Barto (1994).

    Parameters
    ----------
    q : QFunction
        From :func:`q_function`.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> tr = sampling.collect_transitions(lqr, [[0.1, 0.5]], 20, 60, 0, 1.0)
    >>> q = sampling.q_function(tr, [[0.1, 0.5]], 0.9)
    >>> torch.allclose(q.G @ sampling.gauss_newton_direction(q), -q.E)
    True
    """
    return -torch.linalg.solve(q.G, q.E)


def sampled_hessian(transitions, K, gamma):
    """Sampled exact Hessian ``J1 + J1' - 2 Sigma_hat kron G_hat`` (Eqs 21-23) at ``K``, from transitions.

    ``J_1 = d vec(2 E_{K'} Sigma_K) / d vec K'`` (Eq 16 differentiated in its first factor) is ``2 (Sigma kron G)
    - 2 gamma L``, ``L = (Sigma A_K' kron B') d vec P / d theta``, so ``H = 2 (Sigma kron G) - 2 gamma (L + L') =
    J_1 + J_1' - 2 (Sigma kron G)``: no derivative of ``Sigma``; ``E_hat`` by autograd; ``O(M^{-1/2})`` in M.

    Parameters
    ----------
    transitions : Transitions or Moments
        Transitions of any exploring behaviour, or their pooled sums.
    K, gamma : torch.Tensor (m, n), float
        The gain and the discount factor of the task.

    Returns
    -------
    Estimate
        ``value``: the symmetric mn x mn Hessian (vec order); ``extra``: ``grad`` (``2 E_hat Sigma_hat``),
        ``E``, ``G``, ``Sigma`` (:func:`state_covariance`).

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> lqr, K = systems.double_integrator(), torch.tensor([[0.1, 0.5]])
    >>> tr = sampling.collect_transitions(lqr, K, 4000, 60, 0, 1.0)
    >>> H = sampling.sampled_hessian(tr, K, lqr.gamma)
    >>> H_true = lqr.hessian(K)
    >>> bool(torch.linalg.norm(H.value - H_true) < 0.2 * H_true.norm())
    True
    """
    mo, K = _moments(transitions, K)
    m, n, K = *K.shape, K.detach()
    q, Sig = q_function(mo, K, gamma), state_covariance(mo, K, gamma)

    def grad_at(th):  # Eq 16 at K' = unvec(th), Sigma_K held fixed
        return vec(2 * q_function(mo, unvec(th, m, n), gamma).E @ Sig)

    J1 = torch.autograd.functional.jacobian(grad_at, vec(K))
    H = J1 + J1.mT - 2 * torch.kron(Sig, q.G)
    extra = {"grad": 2 * q.E @ Sig, "E": q.E, "G": q.G, "Sigma": Sig}
    return Estimate((H + H.mT) / 2, mo.rollouts, mo.count, extra)


def newton_direction(transitions, K, gamma):
    """Sampled exact-Newton descent direction ``D = -H_hat^{-1} grad_hat`` (m x n), to be added: ``K + a D``.

    Where the sampled Hessian is not positive definite: Gauss-Newton's ``-G_hat^{-1} E_hat``, ``extra["fallback"]``.

    Parameters
    ----------
    transitions : Transitions or Moments
        Transitions of any exploring behaviour, or their pooled sums.
    K, gamma : torch.Tensor (m, n), float
        The gain and the discount factor of the task.

    Returns
    -------
    Estimate
        ``value``: ``D``; ``extra``: those of :func:`sampled_hessian`, ``hessian`` and ``fallback``.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> lqr, K = systems.double_integrator(), torch.tensor([[0.1, 0.5]])
    >>> tr = sampling.collect_transitions(lqr, K, 400, 60, 0, 1.0)
    >>> D = sampling.newton_direction(tr, K, lqr.gamma)
    >>> bool(lqr.cost(K + D.value) < lqr.cost(K)), tuple(D.value.shape)
    (True, (1, 2))
    """
    est = sampled_hessian(transitions, K, gamma)
    H, ex, (m, n) = est.value, est.extra, est.extra["E"].shape
    L, info = torch.linalg.cholesky_ex(H)
    fallback = int(info) != 0
    D = (-torch.linalg.solve(ex["G"], ex["E"]) if fallback
         else -unvec(torch.cholesky_solve(vec(ex["grad"])[:, None], L)[:, 0], m, n))
    return Estimate(D, est.rollouts, est.transitions, extra=dict(ex, hessian=H, fallback=fallback))


def identify(transitions):
    """Least-squares ``(A_hat, B_hat) = argmin sum_t |x_{t+1} - A x_t - B u_t|^2`` (the scaled normal equations).

    Parameters
    ----------
    transitions : Transitions or Moments
        Transitions with excited inputs, or their pooled sums.

    Returns
    -------
    A_hat, B_hat : torch.Tensor, shapes (n, n), (n, m)

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> tr = sampling.collect_transitions(lqr, [[0.1, 0.5]], 50, 20, 0, 1.0)
    >>> A, B = sampling.identify(tr)
    >>> pairs = ((A, lqr.A), (B, lqr.B))
    >>> [torch.allclose(X, Y, atol=1e-2) for X, Y in pairs]
    [True, True]
    """
    mo, _ = _moments(transitions)
    if mo.count < mo.n + mo.m:
        raise LQRInputError(f"transitions must number at least n + m = {mo.n + mo.m}, got {mo.count}")
    s = torch.diagonal(mo.ZZ).sqrt().clamp(min=torch.finfo(mo.ZZ.dtype).tiny)
    Theta = torch.linalg.solve(mo.ZZ / s[:, None] / s[None, :], mo.ZX / s[:, None]) / s[:, None]  # x' ~ z Theta
    return Theta[:mo.n].mT, Theta[mo.n:].mT


def nominal_gain(transitions, Q, R, gamma):
    """The Riccati gain of the identified model with the known cost: certainty equivalence (Recht 2019).

    Parameters
    ----------
    transitions : Transitions or Moments
        Excited transitions (open-loop white-noise inputs, or exploring rollouts).
    Q, R, gamma : torch.Tensor, torch.Tensor, float
        The cost weights, known to the designer, and the discount factor.

    Returns
    -------
    Estimate
        ``value``: the gain (m x n); ``extra``: ``A`` and ``B``, the identified model.

    Raises
    ------
    NoStabilizingGainError
        If the identified model has no gamma-stabilizing gain.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> tr = sampling.collect_transitions(lqr, [[0.1, 0.5]], 50, 20, 0, 1.0)
    >>> K_hat = sampling.nominal_gain(tr, lqr.Q, lqr.R, lqr.gamma).value
    >>> lqr.is_stabilizing(K_hat)
    True
    """
    A_hat, B_hat = identify(transitions)
    eye = torch.eye(A_hat.shape[0], dtype=A_hat.dtype, device=A_hat.device)
    K = LQR(A_hat, B_hat, Q, R, eye, 0 * eye, gamma).optimal_gain()  # Sigma0, Sigma_w do not change K*
    return Estimate(K, transitions.rollouts, transitions.count, extra={"A": A_hat, "B": B_hat})
