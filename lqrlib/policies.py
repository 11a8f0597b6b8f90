"""Linear policy classes ``vec(K) = L theta``: the full gain, sparsity patterns, static output feedback.

Everything in ``theta`` (length ``p``) is pulled back from ``K(theta)`` (:meth:`lqrlib.LQR.at`), with no
``n^2 x n^2`` matrix: ``grad_theta = L' vec(grad_K)``, ``H_theta = L' (2 Sigma kron G) L``,
``Hess_theta = L' (H + gamma Lambda) L``, ``Hess_theta v = L' vec(Hess_K[K(v)])``. For output feedback the unit
Gauss-Newton step is Levine and Athans' (1970) ``F <- gamma G^{-1} B'PA Sigma C' (C Sigma C')^{-1}``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import torch

from ._validation import as_tensor, check_finite, check_positive_int
from .errors import LQRInputError, NoStabilizingGainError
from .linalg import unvec, vec
from .lqr import LQR

__all__ = ["FullGain", "LinearPolicy", "OutputFeedback", "SparsityPattern"]


class LinearPolicy:
    """A class of gains ``vec(K) = L theta``, linear in ``p`` parameters.

    Parameters
    ----------
    L : array_like, shape (m*n, p)
        The map ``theta -> vec(K)``, of full column rank ``p >= 1`` (else :class:`LQRInputError`).
    m, n : int
        The shape of ``K`` (inputs, states).

    Examples
    --------
    >>> from lqrlib import LinearPolicy, systems
    >>> policy = LinearPolicy([[1.0], [0.5]], 1, 2)  # K = theta [1, 0.5]
    >>> pt = policy.at(systems.pendulum(), [20.0])
    >>> pt.K.tolist(), tuple(pt.grad.shape)
    ([[20.0, 10.0]], (1,))
    """

    def __init__(self, L, m, n):
        self.m, self.n = check_positive_int(m, "m"), check_positive_int(n, "n")
        L = as_tensor(L, "L", torch.float64, torch.device("cpu"))
        if L.dim() != 2 or L.shape[0] != self.m * self.n or L.shape[1] < 1:
            raise LQRInputError(f"L must have shape ({self.m * self.n}, p) with p >= 1, got {tuple(L.shape)}")
        check_finite(L, "L")
        if int(torch.linalg.matrix_rank(L)) < L.shape[1]:
            raise LQRInputError("L must have full column rank: two parameter vectors give the same gain")
        self._L, self.p = L, L.shape[1]

    def __repr__(self):
        return f"{type(self).__name__}(m={self.m}, n={self.n}, p={self.p})"

    def L(self, dtype=torch.float64, device=None):
        """The ``(m n, p)`` matrix of the map ``theta -> vec(K)``."""
        return self._L.to(dtype=dtype, device=device)

    def gain(self, theta):
        """``K(theta)``, ``(m, n)`` (or ``(..., m, n)`` for a batch ``(..., p)``)."""
        return unvec(theta @ self.L(theta.dtype, theta.device).mT, self.m, self.n)

    def pullback(self, X):
        """The adjoint applied to ``(..., m, n)`` matrices: ``L' vec(X)``, shape ``(..., p)``."""
        return vec(X) @ self.L(X.dtype, X.device)

    def pullback_matrix(self, H):
        """``L' H L`` for an ``(m n, m n)`` matrix ``H``."""
        L = self.L(H.dtype, H.device)
        return L.mT @ H @ L

    def project(self, K):
        """The least-squares parameters of a gain: ``theta`` minimizing ``|K(theta) - K|_F``."""
        K = torch.as_tensor(K, dtype=torch.float64)
        return torch.linalg.lstsq(self.L(K.dtype, K.device), vec(K).unsqueeze(-1)).solution.squeeze(-1)

    def check(self, lqr):
        """Raise :class:`LQRInputError` unless ``lqr`` is an LQR whose gains are ``(m, n)``."""
        if not isinstance(lqr, LQR):
            raise LQRInputError(f"lqr must be an lqrlib.LQR, got {type(lqr).__name__}")
        if (lqr.m, lqr.n) != (self.m, self.n):
            raise LQRInputError(f"the policy class makes ({self.m}, {self.n}) gains but the system needs "
                                f"(m, n) = ({lqr.m}, {lqr.n})")
        return lqr

    def theta(self, theta, lqr, name="theta"):
        """``theta`` as a validated vector of length ``p`` in the system's dtype."""
        t = as_tensor(theta, name, lqr.dtype, lqr.device)
        if t.dim() != 1 or t.shape[0] != self.p:
            raise LQRInputError(f"{name} must be a vector of length p = {self.p}, got shape {tuple(t.shape)}")
        check_finite(t.detach(), name)
        return t

    def at(self, lqr, theta):
        """Everything at ``K(theta)`` in ``theta`` coordinates, a :class:`ThetaPoint` (NotStabilizingError if not)."""
        t = self.theta(theta, self.check(lqr))
        return ThetaPoint(self, lqr.at(self.gain(t)), t)

    def _gauss_newton(self, pt):
        return self.pullback_matrix(2 * torch.kron(pt.Sigma, pt.G))

    def _gauss_newton_direction(self, tp):
        return -tp.gauss_newton_solve(tp.grad)

    def _gauss_newton_solve(self, tp, r):
        return torch.cholesky_solve(r.unsqueeze(-1), tp._gn_factor).squeeze(-1)

    def _natural_direction(self, tp):
        S = tp.point.Sigma  # the Fisher proxy Sigma kron I, pulled back
        return -torch.linalg.solve(self.pullback_matrix(torch.kron(S, torch.eye(self.m, dtype=S.dtype))), tp.grad)


class FullGain(LinearPolicy):
    """Every gain, ``theta = vec(K)``: identity pullbacks, directions ``-2 E`` and ``-G^{-1} E`` in closed form.

    Parameters
    ----------
    m, n : int
        The shape of ``K`` (inputs, states).

    Examples
    --------
    >>> from lqrlib import FullGain, systems
    >>> lqr = systems.pendulum()
    >>> pt = FullGain(1, 2).at(lqr, [20.0, 10.0])
    >>> bool((pt.grad == lqr.grad([[20.0, 10.0]]).reshape(-1)).all())
    True
    """

    def __init__(self, m, n):
        self.m, self.n = check_positive_int(m, "m"), check_positive_int(n, "n")
        self.p = self.m * self.n

    def L(self, dtype=torch.float64, device=None):
        return torch.eye(self.p, dtype=dtype, device=device)

    def gain(self, theta):
        return unvec(theta, self.m, self.n)

    def pullback(self, X):
        return vec(X)

    def pullback_matrix(self, H):
        return H

    def project(self, K):
        return vec(torch.as_tensor(K, dtype=torch.float64))

    def theta(self, theta, lqr, name="theta"):
        """``vec(K)`` of an ``(m, n)`` gain or a vector of length ``m n``, validated."""
        return vec(lqr.as_gain(theta, name))

    def _gauss_newton(self, pt):
        return pt.gauss_newton

    def _gauss_newton_direction(self, tp):
        # (2 Sigma kron G)^{-1} vec(2 E Sigma) = vec(G^{-1} E): no mn x mn solve
        return -vec(torch.linalg.solve(tp.point.G, tp.point.E))

    def _gauss_newton_solve(self, tp, r):  # (2 Sigma kron G)^{-1} vec(X) = vec(G^{-1} X Sigma^{-1}) / 2
        pt = tp.point
        return vec(torch.linalg.solve(pt.Sigma, torch.linalg.solve(pt.G, unvec(r, self.m, self.n)).mT).mT) / 2

    def _natural_direction(self, tp):
        return -2 * vec(tp.point.E)


class SparsityPattern(LinearPolicy):
    """Gains ``K[i, j]`` free where ``mask[i, j]``, zero elsewhere; ``theta``: the free entries in ``vec`` order.

    Parameters
    ----------
    mask : array_like of bool, shape (m, n)
        Which entries of ``K`` are free; at least one.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import SparsityPattern
    >>> pol = SparsityPattern([[True, False], [True, True]])
    >>> pol.gain(torch.tensor([1.0, 2.0, 3.0])).tolist()
    [[1.0, 0.0], [2.0, 3.0]]
    """

    def __init__(self, mask):
        mask = np.asarray(mask)
        if mask.ndim != 2 or mask.size == 0:
            raise LQRInputError(f"mask must be a non-empty (m, n) array, got shape {mask.shape}")
        if mask.dtype != bool and not np.isin(mask, (0, 1)).all():
            raise LQRInputError("mask must be boolean (or 0/1)")
        self.mask = mask = mask.astype(bool)
        if not mask.any():
            raise LQRInputError("mask must free at least one entry of K")
        m, n = mask.shape
        self.index = torch.as_tensor(np.flatnonzero(mask.T.ravel()))  # vec order: i + j*m
        self.m, self.n, self.p = m, n, self.index.numel()  # L: columns of I, full rank; built when asked
        self._rows, self._cols = self.index % m, self.index // m

    def L(self, dtype=torch.float64, device=None):
        L = torch.zeros(self.m * self.n, self.p, dtype=dtype, device=device)
        return L.index_put_((self.index.to(L.device), torch.arange(self.p, device=L.device)), L.new_ones(()))

    def pullback_matrix(self, H):
        return H[self.index[:, None], self.index[None, :]]

    def gain(self, theta):
        K = theta.new_zeros(*theta.shape[:-1], self.m * self.n)
        return unvec(K.index_copy(-1, self.index.to(theta.device), theta), self.m, self.n)

    def pullback(self, X):
        return vec(X)[..., self.index]

    def _gauss_newton(self, pt):  # entries 2 Sigma[j, l] G[i, k] of the free (i, j), (k, l)
        i, j = self._rows, self._cols
        return 2 * pt.Sigma[j[:, None], j[None, :]] * pt.G[i[:, None], i[None, :]]


class OutputFeedback(LinearPolicy):
    """Static output feedback ``u = -F y`` with ``y = C x``: ``K = F C``, ``theta = vec(F)``.

    Parameters
    ----------
    C : array_like, shape (q, n)
        Output matrix, of full row rank ``q`` (else two ``F`` give one gain).
    m : int
        Number of inputs (``F`` is ``m x q``).

    Examples
    --------
    >>> import torch
    >>> from lqrlib import OutputFeedback
    >>> pol = OutputFeedback([[1.0, 0.0]], m=1)  # y = x_1
    >>> pol.gain(torch.tensor([2.0], dtype=torch.float64)).tolist()
    [[2.0, 0.0]]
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

    def feedback(self, theta):
        """``F`` (``m x q``) from ``theta = vec(F)``."""
        return unvec(theta, self.m, self.q)

    def _gauss_newton(self, pt):
        C = self.C.to(pt.Sigma.dtype)
        return 2 * torch.kron(C @ pt.Sigma @ C.mT, pt.G)

    def _gauss_newton_direction(self, tp):
        pt = tp.point
        C = self.C.to(pt.Sigma.dtype)
        X = torch.linalg.solve(pt.G, pt.E @ pt.Sigma @ C.mT)
        return -vec(torch.linalg.solve(C @ pt.Sigma @ C.mT, X.mT).mT)


class ThetaPoint:
    """A policy class at ``theta`` (:meth:`LinearPolicy.at`), pulled back from ``point`` (the PolicyPoint at K)."""

    def __init__(self, policy, point, theta):
        self.policy, self.point, self.theta = policy, point, theta

    K = property(lambda self: self.point.K, doc="The gain ``K(theta)``.")
    cost = property(lambda self: self.point.cost, doc="``J(K(theta))``.")

    @cached_property
    def grad(self):
        """``L' vec(grad_K J)``, length ``p``."""
        return self.policy.pullback(self.point.grad)

    @cached_property
    def gauss_newton(self):
        """``L' (2 Sigma kron G) L``, ``p x p``."""
        return self.policy._gauss_newton(self.point)

    @cached_property
    def hessian(self):
        """The exact Hessian ``L' (H + gamma Lambda) L``, ``p x p``, symmetrized."""
        H = self.policy.pullback_matrix(self.point.hessian)
        return (H + H.mT) / 2

    def hvp(self, v):
        """Exact Hessian in ``theta`` times ``v`` (``(..., p)``): ``L' vec(Hess_K[K(v)])``."""
        return self.policy.pullback(self.point.hvp(self.policy.gain(v)))

    @cached_property
    def _gn_factor(self):
        return torch.linalg.cholesky(self.gauss_newton)

    def gauss_newton_solve(self, r):
        """``H_theta^{-1} r``: Newton-CG's preconditioner (closed form for the full gain, else a cached Cholesky)."""
        return self.policy._gauss_newton_solve(self, r)

    def gauss_newton_direction(self):
        """``-H_theta^{-1} grad_theta`` (for output feedback, the classical step minus ``theta``)."""
        return self.policy._gauss_newton_direction(self)

    def natural_direction(self):
        """``-(L' (Sigma kron I) L)^{-1} grad_theta`` (``-2 vec(E)`` for the full gain)."""
        return self.policy._natural_direction(self)

    def cost_difference(self, other):
        """``J(K(other.theta)) - J(K(theta))`` by the performance-difference identity."""
        return self.point.cost_difference(other.point)


def _fixed_modes(lqr, policy, draws=3, seed=0, rtol=1e-8):
    """Eigenvalues of ``A`` no gain of the class moves (``A - B K(theta) - lambda I`` singular on random theta).

    For output feedback the uncontrollable or unobservable modes; for a pattern the decentralized fixed modes
    (Wang and Davison 1973)."""
    policy.check(lqr)
    A, B = (X.detach().cpu().to(torch.float64).numpy() for X in (lqr.A, lqr.B))
    scale, rng, lam = max(np.linalg.norm(A, 2), 1.0), np.random.default_rng(seed), np.linalg.eigvals(A)
    fixed = np.ones(lam.size, dtype=bool)
    for _ in range(draws):
        theta = torch.as_tensor(rng.standard_normal(policy.p) * scale / max(np.linalg.norm(B, 2), 1e-300))
        Acl = A - B @ policy.gain(theta).numpy()
        for i, z in enumerate(lam):
            smin = np.linalg.svd(Acl - z * np.eye(A.shape[0]), compute_uv=False)[-1]
            fixed[i] &= smin <= rtol * max(np.linalg.norm(Acl, 2), scale)
    return lam[fixed]


def _check_stabilizable(lqr, policy):
    """Raise :class:`NoStabilizingGainError` if a fixed mode of the class is not gamma-stable (necessary only)."""
    lam = _fixed_modes(lqr, policy)
    bad = lam[np.sqrt(lqr.gamma) * np.abs(lam) >= 1]
    if bad.size:
        raise NoStabilizingGainError(
            f"no gain of this policy class is gamma-stabilizing: the mode(s) {np.round(bad, 6).tolist()} "
            "of A cannot be moved by it (uncontrollable, unobservable or a decentralized fixed mode) and "
            "have sqrt(gamma) |lambda| >= 1"
        )
    return lqr
