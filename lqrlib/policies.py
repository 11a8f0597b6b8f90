"""Structured linear policies ``K = K(theta)``: sparsity patterns, static output feedback, linear maps.

Where the gain is restricted no Riccati equation gives the optimum, and policy
optimization is the tool. A *linear policy class* is a linear map
``vec(K) = L theta`` from ``p`` parameters to the ``m x n`` gain; lqrlib
provides

* :class:`LinearPolicy`: any ``L`` (shape ``(m n, p)``, full column rank);
* :class:`SparsityPattern`: the free entries of ``K`` given by a boolean mask
  (decentralized control), ``theta`` = the free entries in ``vec`` order;
* :class:`OutputFeedback`: ``u = -F y``, ``y = C x``, so ``K = F C`` and
  ``theta = vec(F)``, ``L = C' kron I_m``.

Everything in ``theta`` is a pullback of the full-gain quantity at
``K(theta)`` (:meth:`lqrlib.LQR.at`), so the cost is that of the structured
``O(m^2 n^3)`` path and, with the default structured backend, no ``n^2 x n^2``
matrix is formed:

``grad_theta = L' grad_K``, ``H_theta = L' (2 Sigma kron G) L`` (Gauss-Newton),
``Hess_theta = L' (H + gamma Lambda) L`` (exact), ``Hess_theta v = L' Hess_K (L v)``.

For output feedback the Gauss-Newton matrix is ``2 (C Sigma C') kron G``, and
the unit Gauss-Newton step is the classical output-feedback iteration
(:func:`classical_update`): with ``E = R K - gamma B'P Acl = G F C - gamma B'PA``,

``F - G^{-1} E Sigma C' (C Sigma C')^{-1} = gamma G^{-1} B'PA Sigma C' (C Sigma C')^{-1}``,

the way unit-step Gauss-Newton is Hewer's policy iteration for state feedback.

The optimizers (:func:`run`: gradient, Gauss-Newton, exact Newton with
damping, Newton-CG, and ``newton_gn``, the better of the unit Newton and
Gauss-Newton steps) and the baselines (:func:`classical_iteration`, coupled
Lyapunov equations solved by scipy; :func:`minimize`, ``scipy.optimize.minimize``
BFGS / trust-ncg / Newton-CG on lqrlib's cost, gradient and Hessian-vector
products) all run in ``theta``, stop on the scale-free
:func:`relative_gradient`, and return a :class:`PolicyHistory`. Line searches
decide on the cost-difference identity (:meth:`lqrlib.PolicyPoint.cost_difference`);
scipy's compare two rounded costs, which is why BFGS can stop with "precision
loss" before a tight tolerance.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
import torch

from ._validation import (
    as_tensor,
    check_finite,
    check_positive_float,
    check_positive_int,
)
from .errors import (
    LQRInputError,
    NoStabilizingGainError,
    NotStabilizingError,
    not_stabilizing_message,
)
from .linalg import unvec, vec
from .lqr import LQR
from .optimizers import Armijo, armijo_step, damped_solve, truncated_cg

__all__ = [
    "POLICY_RULES",
    "LinearPolicy",
    "OutputFeedback",
    "PolicyAt",
    "PolicyHistory",
    "SparsityPattern",
    "check_stabilizable",
    "classical_iteration",
    "classical_update",
    "fixed_modes",
    "relative_gradient",
    "run",
]

#: Rules of :func:`run`: directions added to theta, ``theta_next = theta + a d``.
POLICY_RULES = ("gradient", "gauss_newton", "newton", "newton_cg", "newton_gn")


def _check_lqr(lqr):
    if not isinstance(lqr, LQR):
        raise LQRInputError(f"lqr must be an lqrlib.LQR, got {type(lqr).__name__}")
    return lqr


class LinearPolicy:
    """A class of gains ``vec(K) = L theta``, linear in ``p`` parameters.

    Parameters
    ----------
    L : array_like, shape (m*n, p)
        The map from parameters to ``vec(K)`` (columns of ``K`` stacked),
        of full column rank ``p >= 1``.
    m, n : int
        Shape of the gain ``K`` (inputs, states).

    Raises
    ------
    LQRInputError
        If ``L`` is not finite, not of shape ``(m*n, p)``, or rank deficient
        (two parameter vectors would give the same gain).
    """

    def __init__(self, L, m, n):
        self.m = check_positive_int(m, "m")
        self.n = check_positive_int(n, "n")
        L = as_tensor(L, "L", torch.float64, torch.device("cpu"))
        if L.dim() != 2 or L.shape[0] != self.m * self.n or L.shape[1] < 1:
            raise LQRInputError(
                f"L must have shape ({self.m * self.n}, p) with p >= 1 (m*n rows), got {tuple(L.shape)}"
            )
        check_finite(L, "L")
        if int(torch.linalg.matrix_rank(L)) < L.shape[1]:
            raise LQRInputError("L must have full column rank: two parameter vectors give the same gain")
        self._L = L
        self.p = L.shape[1]

    def __repr__(self):
        return f"{type(self).__name__}(m={self.m}, n={self.n}, p={self.p})"

    # -- the linear map and its adjoint (subclasses override for speed) ------

    def L(self, dtype=torch.float64, device=None):
        """The ``(m n, p)`` matrix of the map ``theta -> vec(K)``."""
        return self._L.to(dtype=dtype, device=device)

    def gain(self, theta):
        """``K(theta)``, an ``(m, n)`` tensor (or ``(..., m, n)`` for a batch ``(..., p)``)."""
        return unvec(theta @ self.L(theta.dtype, theta.device).mT, self.m, self.n)

    def pullback(self, X):
        """The adjoint ``L'`` applied to an ``(..., m, n)`` matrix: ``L' vec(X)``, shape ``(..., p)``."""
        return vec(X) @ self.L(X.dtype, X.device)

    def pullback_matrix(self, H):
        """``L' H L`` for an ``(m n, m n)`` matrix ``H``."""
        L = self.L(H.dtype, H.device)
        return L.mT @ H @ L

    def project(self, K):
        """The least-squares parameters of a gain: ``theta`` minimizing ``|K(theta) - K|_F``."""
        K = torch.as_tensor(K, dtype=torch.float64)
        L = self.L(K.dtype, K.device)
        return torch.linalg.lstsq(L, vec(K).unsqueeze(-1)).solution.squeeze(-1)

    # -- evaluation ----------------------------------------------------------

    def check(self, lqr):
        """Raise :class:`LQRInputError` unless the class fits ``lqr`` (gain shape ``(m, n)``)."""
        _check_lqr(lqr)
        if (lqr.m, lqr.n) != (self.m, self.n):
            raise LQRInputError(
                f"the policy class makes ({self.m}, {self.n}) gains but the system needs "
                f"(m, n) = ({lqr.m}, {lqr.n})"
            )
        return lqr

    def theta(self, theta, lqr, name="theta"):
        """``theta`` as a float tensor of length ``p`` in the system's dtype (validated)."""
        t = as_tensor(theta, name, lqr.dtype, lqr.device)
        if t.dim() != 1 or t.shape[0] != self.p:
            raise LQRInputError(f"{name} must be a vector of length p = {self.p}, got shape {tuple(t.shape)}")
        check_finite(t.detach(), name)
        return t

    def at(self, lqr, theta):
        """Everything at ``K(theta)`` in ``theta`` coordinates: a :class:`PolicyAt`.

        Raises
        ------
        NotStabilizingError
            If ``K(theta)`` is not gamma-stabilizing.
        """
        self.check(lqr)
        t = self.theta(theta, lqr)
        return PolicyAt(self, lqr.at(self.gain(t)), t)


class SparsityPattern(LinearPolicy):
    """Gains with a fixed sparsity pattern: ``K[i, j]`` free where ``mask[i, j]``, zero elsewhere.

    ``theta`` holds the free entries in ``vec`` order (column by column).

    Parameters
    ----------
    mask : array_like of bool, shape (m, n)
        Which entries of ``K`` are free; at least one.
    """

    def __init__(self, mask):
        mask = np.asarray(mask)
        if mask.ndim != 2 or mask.size == 0:
            raise LQRInputError(f"mask must be a non-empty (m, n) array, got shape {mask.shape}")
        if mask.dtype != bool:
            if not np.isin(mask, (0, 1)).all():
                raise LQRInputError("mask must be boolean (or 0/1)")
            mask = mask.astype(bool)
        if not mask.any():
            raise LQRInputError("mask must free at least one entry of K")
        self.mask = mask
        m, n = mask.shape
        self.index = torch.as_tensor(np.flatnonzero(mask.T.ravel()))  # vec order: i + j*m
        L = torch.zeros(m * n, self.index.numel(), dtype=torch.float64)
        L[self.index, torch.arange(self.index.numel())] = 1.0
        super().__init__(L, m, n)

    def gain(self, theta):
        out = theta.new_zeros(*theta.shape[:-1], self.m * self.n)
        out = out.index_copy(-1, self.index.to(theta.device), theta)
        return unvec(out, self.m, self.n)

    def pullback(self, X):
        return vec(X)[..., self.index.to(X.device)]

    def pullback_matrix(self, H):
        i = self.index.to(H.device)
        return H[i][:, i]

    def project(self, K):
        return vec(torch.as_tensor(K, dtype=torch.float64))[..., self.index]


class OutputFeedback(LinearPolicy):
    """Static output feedback ``u = -F y`` with ``y = C x``: ``K = F C``, ``theta = vec(F)``.

    Parameters
    ----------
    C : array_like, shape (q, n)
        Output matrix, of full row rank ``q`` (else two ``F`` give one gain).
    m : int
        Number of inputs (``F`` is ``m x q``).
    """

    def __init__(self, C, m):
        C = as_tensor(C, "C", torch.float64, torch.device("cpu"))
        if C.dim() != 2 or C.numel() == 0:
            raise LQRInputError(f"C must be a non-empty (q, n) matrix, got shape {tuple(C.shape)}")
        check_finite(C, "C")
        q, n = C.shape
        if int(torch.linalg.matrix_rank(C)) < q:
            raise LQRInputError(f"C must have full row rank q = {q}: dependent outputs make F non-unique")
        self.C, self.q = C, q
        m = check_positive_int(m, "m")
        super().__init__(torch.kron(C.mT.contiguous(), torch.eye(m, dtype=torch.float64)), m, n)

    def gain(self, theta):
        return unvec(theta, self.m, self.q) @ self.C.to(theta.dtype)

    def feedback(self, theta):
        """``F`` (``m x q``) from ``theta = vec(F)``."""
        return unvec(theta, self.m, self.q)

    def pullback(self, X):
        return vec(X @ self.C.to(X.dtype).mT)


@dataclass
class PolicyAt:
    """A policy class at ``theta``: cost, gradient and curvature in ``theta``, pulled back from ``K(theta)``.

    Built by :meth:`LinearPolicy.at`. ``point`` is the full-gain
    :class:`lqrlib.PolicyPoint` at ``K(theta)``.
    """

    policy: LinearPolicy
    point: object
    theta: torch.Tensor

    @property
    def K(self):
        """The gain ``K(theta)``."""
        return self.point.K

    @property
    def cost(self):
        """``J(K(theta))``."""
        return self.point.cost

    @cached_property
    def grad(self):
        """``L' grad_K J``, length ``p``."""
        pt = self.point
        return self.policy.pullback(unvec(pt.grad, pt.lqr.m, pt.lqr.n))

    @cached_property
    def gauss_newton(self):
        """``L' (2 Sigma kron G) L``, ``p x p`` (positive definite when ``Sigma > 0``).

        For output feedback, ``2 (C Sigma C') kron G`` without forming the ``mn x mn`` matrix.
        """
        pt, pol = self.point, self.policy
        if isinstance(pol, OutputFeedback):
            C = pol.C.to(pt.Sigma.dtype)
            return 2 * torch.kron(C @ pt.Sigma @ C.mT, pt.G)
        return pol.pullback_matrix(2 * torch.kron(pt.Sigma, pt.G))

    @cached_property
    def hessian(self):
        """The exact Hessian ``L' (H + gamma Lambda) L``, ``p x p``, symmetrized."""
        Hs = self.policy.pullback_matrix(self.point.hessian)
        return (Hs + Hs.mT) / 2

    def hvp(self, v):
        """Exact Hessian in ``theta`` times ``v`` (``(..., p)``): ``L' Hess_K (L v)``, two Stein solves per vector."""
        return self.policy.pullback(self.point.hvp(self.policy.gain(v)))

    def gauss_newton_direction(self):
        """``-H_theta^{-1} grad_theta`` (a descent direction in theta).

        For output feedback, ``vec(-G^{-1} E Sigma C' (C Sigma C')^{-1})``.
        """
        pt, pol = self.point, self.policy
        if isinstance(pol, OutputFeedback):
            C = pol.C.to(pt.Sigma.dtype)
            S = C @ pt.Sigma @ C.mT
            X = torch.linalg.solve(pt.G, pt.E @ pt.Sigma @ C.mT)
            return -vec(torch.linalg.solve(S, X.mT).mT)
        return -torch.linalg.solve(self.gauss_newton, self.grad)

    def cost_difference(self, other):
        """``J(K(other.theta)) - J(K(theta))`` by the performance-difference identity."""
        return self.point.cost_difference(other.point)


# ---------------------------------------------------------------------------
# stabilizability of a class
# ---------------------------------------------------------------------------


def fixed_modes(lqr, policy, draws=3, seed=0, rtol=1e-8):
    """Eigenvalues of ``A`` that no gain of the class moves (structural fixed modes).

    An eigenvalue ``lambda`` of ``A`` is *fixed* when ``A - B K(theta) - lambda I``
    stays singular for every ``theta``; tested on ``draws`` random parameter
    vectors (a fixed mode stays for all of them; a movable one leaves almost
    surely). For output feedback these are the modes that are uncontrollable
    from ``B`` or unobservable from ``C``; for a pattern, the decentralized
    fixed modes of Wang and Davison (1973).

    Returns
    -------
    numpy.ndarray of complex
        The fixed eigenvalues (possibly empty).
    """
    policy.check(lqr)
    A = lqr.A.detach().cpu().to(torch.float64).numpy()
    B = lqr.B.detach().cpu().to(torch.float64).numpy()
    scale = max(np.linalg.norm(A, 2), 1.0)
    rng = np.random.default_rng(seed)
    lam = np.linalg.eigvals(A)
    fixed = np.ones(lam.size, dtype=bool)
    for _ in range(draws):
        theta = torch.as_tensor(rng.standard_normal(policy.p) * scale / max(np.linalg.norm(B, 2), 1e-300))
        Acl = A - B @ policy.gain(theta).numpy()
        for i, z in enumerate(lam):
            smin = np.linalg.svd(Acl - z * np.eye(A.shape[0]), compute_uv=False)[-1]
            fixed[i] &= smin <= rtol * max(np.linalg.norm(Acl, 2), scale)
    return lam[fixed]


def check_stabilizable(lqr, policy):
    """Raise :class:`NoStabilizingGainError` if a fixed mode of the class is not gamma-stable.

    A necessary condition only: static structured stabilization is hard in
    general, and a class can fail to stabilize without a fixed mode.
    """
    lam = fixed_modes(lqr, policy)
    bad = lam[np.sqrt(lqr.gamma) * np.abs(lam) >= 1]
    if bad.size:
        raise NoStabilizingGainError(
            f"no gain of this policy class is gamma-stabilizing: the mode(s) {np.round(bad, 6).tolist()} "
            "of A cannot be moved by it (uncontrollable, unobservable or a decentralized fixed mode) and "
            "have sqrt(gamma) |lambda| >= 1"
        )
    return lqr


# ---------------------------------------------------------------------------
# the classical output-feedback iteration (independent of lqrlib's solvers)
# ---------------------------------------------------------------------------


def _np(x):
    return x.detach().cpu().to(torch.float64).numpy()


def classical_update(lqr, C, F):
    """One classical output-feedback step, from coupled Lyapunov equations solved by scipy.

    Levine and Athans (1970), Anderson and Moore (1971), Moerder and Calise
    (1985), discounted discrete-time form: with ``Acl = A - B F C``,

    ``P = Q + C'F'RFC + gamma Acl' P Acl``, ``Sigma = Sigma_eff + gamma Acl Sigma Acl'``,

    ``F+ = gamma (R + gamma B'PB)^{-1} B'PA Sigma C' (C Sigma C')^{-1}``,

    the stationarity condition ``E Sigma C' = 0`` solved for ``F`` with ``P`` and
    ``Sigma`` frozen. Uses ``scipy.linalg.solve_discrete_lyapunov``, none of
    lqrlib's solvers, so it checks :class:`OutputFeedback` independently.

    Returns
    -------
    numpy.ndarray, shape (m, q)

    Raises
    ------
    NotStabilizingError
        If ``F C`` is not gamma-stabilizing.
    """
    _check_lqr(lqr)
    A, B, Q, R = (_np(x) for x in (lqr.A, lqr.B, lqr.Q, lqr.R))
    g = lqr.gamma
    S_eff = _np(lqr.Sigma0) + g / (1 - g) * _np(lqr.Sigma_w)
    C, F = np.asarray(C, dtype=float), np.asarray(F, dtype=float)
    if C.ndim != 2 or C.shape[1] != A.shape[0] or F.shape != (B.shape[1], C.shape[0]):
        raise LQRInputError(
            f"C must be (q, {A.shape[0]}) and F ({B.shape[1]}, q), got C {C.shape} and F {F.shape}"
        )
    K = F @ C
    if not lqr.is_stabilizing(K):
        raise NotStabilizingError(not_stabilizing_message("F C", lqr.discounted_radius(K)))
    Acl = np.sqrt(g) * (A - B @ K)
    P = scipy.linalg.solve_discrete_lyapunov(Acl.T, Q + K.T @ R @ K)
    Sigma = scipy.linalg.solve_discrete_lyapunov(Acl, S_eff)
    G = R + g * B.T @ P @ B
    X = np.linalg.solve(G, g * B.T @ P @ A @ Sigma @ C.T)
    return np.linalg.solve(C @ Sigma @ C.T, X.T).T


# ---------------------------------------------------------------------------
# optimizers in theta
# ---------------------------------------------------------------------------


@dataclass
class PolicyHistory:
    """What one optimizer run in ``theta`` did (index 0 is the start).

    ``grad_norm`` is ``|grad_theta J|_2`` and ``relative_grad`` the stopping
    measure of :func:`relative_gradient`; ``evaluations[k]`` counts the
    closed-loop evaluations (each one a pair of Stein solves for ``P`` and
    ``Sigma``, or one cost-and-gradient call of scipy) up to iterate ``k``;
    ``hvps[k]`` the Hessian-vector products; ``time[k]`` the wall time.
    """

    rule: str
    thetas: np.ndarray
    cost: np.ndarray
    grad_norm: np.ndarray
    step: np.ndarray
    evaluations: np.ndarray
    time: np.ndarray
    converged: bool
    reason: str
    extra: dict = field(default_factory=dict)

    @property
    def iterations(self):
        """Number of updates taken."""
        return len(self.cost) - 1

    @property
    def theta(self):
        """The final parameters."""
        return self.thetas[-1]

    @property
    def relative_grad(self):
        """``|grad(theta_k)| max(|theta_k|, 1) / J(theta_k)`` (see :func:`relative_gradient`)."""
        scale = np.maximum(np.linalg.norm(self.thetas, axis=-1), 1.0)
        return self.grad_norm * scale / np.abs(self.cost)

    def __repr__(self):
        return (
            f"PolicyHistory(rule={self.rule!r}, iterations={self.iterations}, converged={self.converged}, "
            f"reason={self.reason!r}, cost={self.cost[-1]:.10g}, relative grad={self.relative_grad[-1]:.2g})"
        )


def _better_unit_step(lqr, policy, pt, d_newton, d_gn, c):
    """Of the unit Newton and Gauss-Newton steps, the one with the lower cost that passes Armijo.

    Returns ``(d, None)`` with the Gauss-Newton direction (for a line search)
    when neither unit step is stabilizing and sufficiently decreasing, else
    ``(d, (name, point))``. Decided on the cost-difference identity.
    """
    best = None
    for name, d in (("newton", d_newton), ("gauss_newton", d_gn)):
        slope = float(pt.grad @ d)
        new = _at_or_none(policy, lqr, pt.theta + d) if slope < 0 else None
        if new is None:
            continue
        diff = float(pt.cost_difference(new))
        if diff <= c * slope and (best is None or diff < best[0]):
            best = (diff, d, name, new)
    if best is None:
        return d_gn, None
    return best[1], (best[2], best[3])


def _at_or_none(policy, lqr, theta):
    try:
        return policy.at(lqr, theta)
    except NotStabilizingError:
        return None


def _start(lqr, policy, theta0):
    policy.check(lqr)
    t = policy.theta(theta0, lqr, "theta0")
    try:
        return policy.at(lqr, t)
    except NotStabilizingError as err:
        check_stabilizable(lqr, policy)  # says so if no gain of the class can stabilize
        raise NotStabilizingError(f"theta0 is not gamma-stabilizing: {err}") from None


def relative_gradient(pt):
    """The scale-free stationarity measure ``|grad_theta J| max(|theta|, 1) / J`` (Dennis and Schnabel 1983, Sec. 7.2).

    The change of ``J`` relative to ``J`` per relative change of ``theta``: invariant
    under ``(Q, R, Sigma0, Sigma_w) -> c (Q, R, Sigma0, Sigma_w)`` and independent of
    where a run started (a start near the edge of the stabilizing set has an
    enormous gradient, so a test relative to it would be loose there).
    """
    return float(pt.grad.norm()) * max(float(pt.theta.norm()), 1.0) / abs(float(pt.cost))


def _check_common(grad_tol, max_iter):
    return check_positive_float(grad_tol, "grad_tol"), check_positive_int(max_iter, "max_iter", minimum=0)


def _record(rec, pt, evals, t0):
    """Append the iterate at ``pt`` to ``rec``: theta, cost, |grad|, evaluations so far, time since ``t0``."""
    rec["theta"].append(pt.theta.detach().cpu().numpy())
    rec["cost"].append(float(pt.cost))
    rec["grad"].append(float(pt.grad.norm()))
    rec["evals"].append(evals)
    rec["time"].append(time.perf_counter() - t0)


def _line_step(lqr, policy, pt, d, line_search, first, armijo):
    """One step of :func:`run` from ``pt`` along ``d``, trying ``first`` first.

    Returns ``(new, a, evaluations, reason)``: the new :class:`PolicyAt` and
    its step, or ``(None, None, evaluations, reason)`` when the step failed.
    """
    D = policy.gain(d)  # K(theta + a d) = K + a K(d): the class is linear
    if line_search == "fixed":
        new = _at_or_none(policy, lqr, pt.theta + first * d)
        if new is None:
            return None, None, 1, "fixed step left the gamma-stabilizing set"
        return new, first, 1, None
    a, new_pt = armijo_step(lqr, pt.point, D, first, armijo)
    if a is None:
        return None, None, armijo.tries, "line search found no acceptable step"
    evals = 1 + round(math.log(a / first) / math.log(armijo.shrink))
    return PolicyAt(policy, new_pt, pt.theta + a * d), a, evals, None


def run(lqr, policy, theta0, rule, line_search="armijo", step_size=1.0, grad_tol=1e-8, max_iter=100,
        damping="diagonal", armijo=None):
    """Run one rule in ``theta`` from ``theta0`` until ``|grad| max(|theta|, 1) / J <= grad_tol``.

    Parameters
    ----------
    lqr : LQR
    policy : LinearPolicy
    theta0 : array_like, shape (p,)
        Start; ``K(theta0)`` must be gamma-stabilizing.
    rule : {"gradient", "gauss_newton", "newton", "newton_cg", "newton_gn"}
        Direction ``d`` (added: ``theta + a d``): ``-grad``; ``-H_theta^{-1} grad``
        (Gauss-Newton, for output feedback the classical iteration at unit step);
        ``-(Hess_theta + delta I)^{-1} grad`` with ``delta`` from
        :func:`lqrlib.optimizers.damped_solve` (an indefinite Hessian is damped
        until positive definite); truncated CG on ``Hess_theta d = -grad``
        with Hessian-vector products only; ``newton_gn``: both unit steps,
        damped Newton and Gauss-Newton, are tried and the one with the lower
        cost that passes Armijo is taken (Gauss-Newton with Armijo
        backtracking if neither does): Gauss-Newton's global progress far from
        a minimum, Newton's quadratic rate near it, for two closed-loop
        evaluations per iteration (``line_search`` is used only for the fallback).
    line_search : {"armijo", "fixed"}
        Armijo backtracking on the cost-difference identity with the
        stabilizing guard (:func:`lqrlib.optimizers.armijo_step`), or a fixed
        step (the run stops if it leaves the stabilizing set).
    step_size : float
        Initial Armijo step, or the fixed step. For ``gradient`` with Armijo the
        first trial is ``2 x`` the last accepted step (starting at ``step_size``).
    grad_tol : float
        Tolerance on the relative gradient :func:`relative_gradient`.
    max_iter : int
        Largest number of updates.
    damping : {"diagonal", "eigen", "none"}
        Newton's rule for an indefinite Hessian.
    armijo : lqrlib.optimizers.Armijo, optional
        Line-search parameters (the defaults of :class:`~lqrlib.optimizers.Armijo`).

    Returns
    -------
    PolicyHistory

    Raises
    ------
    NoStabilizingGainError
        If ``K(theta0)`` is not gamma-stabilizing and the class has an unstable
        fixed mode (no ``theta`` can stabilize, see :func:`check_stabilizable`).
    NotStabilizingError
        If ``K(theta0)`` is not gamma-stabilizing otherwise.
    LQRInputError
        For an unknown rule or line search, or out-of-range tolerances.
    """
    if rule not in POLICY_RULES:
        raise LQRInputError(f"rule must be one of {POLICY_RULES}, got {rule!r}")
    if line_search not in ("armijo", "fixed"):
        raise LQRInputError(f"line_search must be 'armijo' or 'fixed', got {line_search!r}")
    a0 = check_positive_float(step_size, "step_size")
    grad_tol, max_iter = _check_common(grad_tol, max_iter)
    armijo = Armijo() if armijo is None else armijo
    t0 = time.perf_counter()
    pt = _start(lqr, policy, theta0)
    rec = {"theta": [], "cost": [], "grad": [], "step": [], "evals": [], "time": []}
    evals, hvps, deltas, picks = 1, 0, [], []
    converged, reason, last = False, "max_iter reached", a0
    for k in range(max_iter + 1):
        _record(rec, pt, evals, t0)
        if relative_gradient(pt) <= grad_tol:
            converged, reason = True, f"relative gradient <= {grad_tol:g}"
            break
        if k == max_iter:
            break
        if rule == "gradient":
            d = -pt.grad
        elif rule == "gauss_newton":
            d = pt.gauss_newton_direction()
        elif rule == "newton":
            d, delta = damped_solve(pt.hessian, pt.grad, damping)
            deltas.append(delta)
        elif rule == "newton_cg":
            d, used, _ = truncated_cg(pt.hvp, pt.grad, 2 * policy.p)
            hvps += used
        else:
            d, delta = damped_solve(pt.hessian, pt.grad, damping)
            deltas.append(delta)
            d, chosen = _better_unit_step(lqr, policy, pt, d, pt.gauss_newton_direction(), armijo.c)
            evals += 2
            picks.append(chosen is not None and chosen[0] == "newton")
            if chosen is not None:
                rec["step"].append(1.0)
                pt = chosen[1]
                continue
        first = 2 * last if rule == "gradient" and line_search == "armijo" else a0
        new, a, used, failed = _line_step(lqr, policy, pt, d, line_search, first, armijo)
        evals += used
        if new is None:
            reason = failed
            break
        last = a  # (read only by Armijo's next first trial)
        rec["step"].append(a)
        pt = new
    n = len(rec["cost"])
    return PolicyHistory(
        rule=rule, thetas=np.array(rec["theta"]), cost=np.array(rec["cost"]), grad_norm=np.array(rec["grad"]),
        step=np.array(rec["step"] + [math.nan] * (n - len(rec["step"]))), evaluations=np.array(rec["evals"]),
        time=np.array(rec["time"]), converged=converged, reason=reason,
        extra={"hvps": hvps, "damping": np.array(deltas), "line_search": line_search,
               "newton_picked": np.array(picks, dtype=bool)},
    )


def classical_iteration(lqr, policy, theta0, grad_tol=1e-8, max_iter=100):
    """The classical output-feedback iteration ``F+ = classical_update(F)`` (unit step), in ``theta = vec(F)``.

    Each step solves two Lyapunov equations with scipy (:func:`classical_update`);
    the gradient used for the stopping test comes from lqrlib at the new point.
    No line search: the fixed-point form of Levine-Athans / Anderson-Moore
    (Moerder and Calise add a step length; that is Gauss-Newton with Armijo,
    ``run(..., "gauss_newton")``).

    Raises
    ------
    LQRInputError
        If ``policy`` is not an :class:`OutputFeedback`.
    """
    if not isinstance(policy, OutputFeedback):
        raise LQRInputError(f"the classical iteration needs an OutputFeedback policy, got {type(policy).__name__}")
    grad_tol, max_iter = _check_common(grad_tol, max_iter)
    t0 = time.perf_counter()
    pt = _start(lqr, policy, theta0)
    C = policy.C.numpy()
    rec = {"theta": [], "cost": [], "grad": [], "evals": [], "time": []}
    converged, reason = False, "max_iter reached"
    for k in range(max_iter + 1):
        _record(rec, pt, k + 1, t0)
        if relative_gradient(pt) <= grad_tol:
            converged, reason = True, f"relative gradient <= {grad_tol:g}"
            break
        if k == max_iter:
            break
        F = classical_update(lqr, C, _np(policy.feedback(pt.theta)))
        new = _at_or_none(policy, lqr, vec(torch.as_tensor(F, dtype=lqr.dtype, device=lqr.device)))
        if new is None:
            reason = "the update left the gamma-stabilizing set"
            break
        pt = new
    n = len(rec["cost"])
    return PolicyHistory(
        rule="classical", thetas=np.array(rec["theta"]), cost=np.array(rec["cost"]),
        grad_norm=np.array(rec["grad"]), step=np.r_[np.ones(n - 1), math.nan], evaluations=np.array(rec["evals"]),
        time=np.array(rec["time"]), converged=converged, reason=reason,
    )
