"""The paper's quantities without any n^2 x n^2 matrix: O(n^3) per evaluation.

Two ideas replace the dense Kronecker solves of :mod:`lqrlib.kronecker`:

* every Stein equation (Eqs 8 and 18, and the directional derivatives of P and Sigma) is solved by doubling
  with powers of the closed loop that are computed once per gain (:class:`lqrlib.linalg.SteinSolver`);
* the transition term Lambda (Eqs 21-23) is contracted in the eigenbasis of the closed loop, where ``T^{-1}``
  is the elementwise kernel ``1 / (1 - gamma lambda_p lambda_q)``; that gives the whole ``mn x mn`` matrix in
  ``O(m^2 n^3)``. If the eigenvector matrix is ill-conditioned for the dtype (``cond > cond_limit(dtype)``:
  1e4 in float64, 84 in float32), it falls back to ``mn`` batched directional solves that share one set of
  powers (``O(m n^4)``).

Accuracy: the contract is stated in :class:`lqrlib.IllConditionedWarning` (estimates:
:class:`lqrlib.linalg.SteinSolver` for P and Sigma, :mod:`lqrlib.conditioning` for E, the gradient and the
Hessian); the eigenbasis contraction adds at most ``EIG_ERROR_FACTOR * cond * eps`` (4.4e-11 in float64, 2e-4
in float32).

Notation: ``Acl = A - B K``; ``E = R K - gamma B' P Acl`` is the m x n residual of Eq 16 (the paper writes S);
``G = R + gamma B' P B``.
"""

from __future__ import annotations

import torch

from .errors import LQRInputError
from .linalg import kron, unvec, vec, warn_rtol

#: Largest eigenvector condition number for which the eigenbasis contraction of Lambda is trusted in float64;
#: its rounding error grows like cond(U) * eps (U the eigenvector matrix), times about 20 (measured).
COND_MAX = 1e4

#: Largest ``cond(U) * eps`` for which the eigenbasis contraction is used in any dtype: with it the
#: contraction's own error stays near ``20 * EIG_RTOL = 2e-4``, well inside float32's 1e-2 bound.
EIG_RTOL = 1e-5

#: Measured factor of the eigenbasis contraction's relative error, ``EIG_ERROR_FACTOR * cond(U) * eps``
#: (book/accuracy.ipynb); with :data:`EIG_RTOL` it stays below ``2e-4`` in any dtype.
EIG_ERROR_FACTOR = 20.0


def cond_limit(dtype, cond_max=COND_MAX):
    """Eigenvector condition up to which Lambda is contracted in the eigenbasis, for ``dtype``.

    ``min(cond_max, EIG_RTOL / eps)``: 1e4 in float64, 84 in float32. Beyond it :func:`transition_term` uses
    the directional solves, whose error does not grow with ``cond(U)``.
    """
    return min(cond_max, EIG_RTOL / torch.finfo(dtype).eps)


def _sym(X):
    return (X + X.mT) / 2


def _eigenbasis(Acl, gamma, stein, cond_max=COND_MAX):
    """The eigen-decomposition of ``Acl`` when the contraction of Lambda in it is trusted, else None.

    Two tests. ``cond(U) <= cond_limit(dtype, cond_max)``; and the contraction's error, ``EIG_ERROR_FACTOR
    cond(U) max|Omega| eps`` relative to the Hessian's scale (measured: at most about 8 cond(U) max|Omega| eps on
    nearly defective slow pairs), is negligible (below ``1e-3`` of the contract's bound) or no larger than the
    Stein solves' own (:meth:`lqrlib.linalg.SteinSolver.error_estimate`), which the directional path shares.
    Otherwise the directional path is taken, which is ``hvp`` itself, so ``H @ v`` and ``hvp(v)`` agree.
    """
    lam, U = torch.linalg.eig(Acl)
    omega = 1 / (1 - gamma * lam[:, None] * lam[None, :])
    if cond_max is None:  # forced
        return lam, U, omega
    cond_u = float(torch.linalg.cond(U.detach()))  # detached: a condition number needs no graph
    if not cond_u <= cond_limit(Acl.dtype, cond_max):
        return None
    est = EIG_ERROR_FACTOR * cond_u * float(omega.detach().abs().max()) * torch.finfo(Acl.dtype).eps
    if est > 1e-3 * warn_rtol(Acl.dtype) and est > stein.error_estimate():
        return None
    return lam, U, omega


def lambda_path(pt):
    """``"eigenbasis"`` or ``"directions"``: the path :func:`transition_term` takes at a point."""
    return "directions" if _eigenbasis(pt.Acl, pt.lqr.gamma, pt.stein) is None else "eigenbasis"


def value_matrix(stein, Q, R, K):
    """Eq 8: ``P - gamma Acl' P Acl = Q + K' R K``."""
    return _sym(stein.solve_adjoint(Q + K.mT @ R @ K))


def state_covariance(stein, Sigma_eff):
    """Eq 18: ``Sigma - gamma Acl Sigma Acl' = Sigma0 + gamma/(1-gamma) Sigma_w``."""
    return _sym(stein.solve(Sigma_eff))


def residual(R, B, P, Acl, K, gamma):
    """The m x n matrix ``E = R K - gamma B' P Acl`` of Eq 16 (zero at K*)."""
    return R @ K - gamma * B.mT @ P @ Acl


def gradient(E, Sigma):
    """Eq 16: ``grad J = 2 E Sigma``, an m x n matrix."""
    return 2 * E @ Sigma


def gauss_newton(Sigma, G):
    """Eq 19: ``H = 2 Sigma kron G`` with ``G = R + gamma B' P B`` (only mn x mn is formed)."""
    return 2 * kron(Sigma, G)


def value_matrix_derivative(stein, E, V):
    """Directional derivative ``dP[V]``: ``dP - gamma Acl' dP Acl = V'E + E'V``."""
    return _sym(stein.solve_adjoint(V.mT @ E + E.mT @ V))


def state_covariance_derivative(stein, B, Acl, Sigma, V, gamma):
    """Directional derivative ``dSigma[V]``:
    ``dSigma - gamma Acl dSigma Acl' = -gamma (B V Sigma Acl' + Acl Sigma V' B')``."""
    AS = Acl @ Sigma
    return -gamma * _sym(stein.solve(B @ V @ AS.mT + AS @ V.mT @ B.mT))


def transition_apply(stein, B, Acl, Sigma, E, V, gamma):
    """``Lambda`` applied to directions ``V`` (shape ``(..., m, n)``), as matrices.

    ``Lambda V = -2 (B' dP[V] Acl Sigma) + (2 / gamma) E dSigma[V]``: the first
    term is ``L V`` of Eq 22, the second ``L' V`` (its adjoint, by the adjoint
    of a Stein solve). Two Stein solves per direction, ``O(n^3)``.
    """
    dP = value_matrix_derivative(stein, E, V)
    dSigma = state_covariance_derivative(stein, B, Acl, Sigma, V, gamma)
    return -2 * (B.mT @ dP @ Acl @ Sigma) + (2 / gamma) * (E @ dSigma)


def hvp(stein, B, Acl, Sigma, G, E, V, gamma):
    """Exact Hessian times directions ``V`` (``(..., m, n)``), without forming it.

    ``(H + gamma Lambda) V = 2 G V Sigma + gamma Lambda V`` with ``G = R + gamma B'PB``.
    """
    return 2 * G @ V @ Sigma + gamma * transition_apply(stein, B, Acl, Sigma, E, V, gamma)


def _transition_by_directions(stein, B, Acl, Sigma, E, gamma):
    """Lambda column by column: ``mn`` directional solves in one batch."""
    m, n = E.shape
    basis = unvec(torch.eye(m * n, dtype=E.dtype, device=E.device), m, n)
    cols = vec(transition_apply(stein, B, Acl, Sigma, E, basis, gamma))
    return _sym(cols.mT)


def transition_term(stein, B, Acl, Sigma, E, gamma, cond_max=COND_MAX, path="auto"):
    """Lambda of Eqs 21-23 as an ``mn x mn`` matrix, in ``O(m^2 n^3)``.

    With ``Acl = U diag(lam) U^{-1}``, ``beta_k = U^{-1} b_k``,
    ``z_i = U' e_i`` (``e_i`` the i-th row of E) and
    ``Omega_pq = 1 / (1 - gamma lam_p lam_q)``, the block of
    ``L = (Sigma Acl' kron B') dvec(P)/dtheta`` that couples ``K[k, l]`` with
    ``K[i, j]`` is entry ``(j, l)`` of ``U Z_ik U^{-1} Acl Sigma``, where
    ``Z_ik = Omega * (beta_k z_i') + diag(Omega (z_i * beta_k))``: the two
    terms come from ``dP`` and its transpose. Falls back to batched
    directional solves when ``cond(U) > cond_limit(dtype, cond_max)`` (1e4 in
    float64, 84 in float32; see :func:`cond_limit`), or when the contraction's
    error estimate exceeds the Stein solves' (see :func:`lambda_path`);
    ``path="eigenbasis"`` or ``"directions"`` forces one path.

    Accuracy: the eigenbasis contraction has relative error up to about
    ``EIG_ERROR_FACTOR cond(U) eps`` (20 cond(U) eps, at most 4.4e-11 in float64
    and 2e-4 in float32 below the limits); the directional path's error follows the Stein
    solves' (``condition * eps``, see :class:`lqrlib.linalg.SteinSolver`).
    """
    m, n = E.shape
    if path not in ("auto", "eigenbasis", "directions"):
        raise LQRInputError(
            f"path must be 'auto', 'eigenbasis' or 'directions', got {path!r}")
    eig = None
    if path != "directions":  # cond_max=None forces the eigenbasis
        limit = cond_max if path == "auto" else None
        eig = _eigenbasis(Acl, gamma, stein, limit)
    if eig is None:
        return _transition_by_directions(stein, B, Acl, Sigma, E, gamma)
    lam, U, Omega = eig
    c = U.dtype
    Uinv = torch.linalg.inv(U)
    beta = (Uinv @ B.to(c)).mT  # (m, n): row k is beta_k
    z = (U.mT @ E.mT.to(c)).mT  # (m, n): row i is z_i
    Mhat = Uinv @ (Acl @ Sigma).to(c)
    Z = Omega * (beta[None, :, :, None] * z[:, None, None, :])  # [i, k, p, q]
    Z = Z + torch.diag_embed((z[:, None, :] * beta[None, :, :]) @ Omega)
    L4 = (U @ Z @ Mhat).real  # [i, k, j, l]
    # vec index of K[i, j] is i + j*m: rows (l, k) -> l*m + k, columns (j, i).
    L = L4.permute(3, 1, 2, 0).reshape(n * m, n * m)
    return -2 * (L + L.mT)
