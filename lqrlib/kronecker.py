"""The paper's formulas as written: Kronecker products and dense solves of order n^2.

Each function is a line-by-line transcription of one equation of Valaei et
al. (2026). The cost is O(n^6) time and O(n^4) memory, so this path is for
checking and for small n only; :mod:`lqrlib.structured` computes the same
quantities in O(n^3).

All functions take the closed loop ``Acl = A - B K`` and return tensors in
the dtype and device of their inputs. The solves of Eqs 8 and 18 estimate
their condition from their own LU (:func:`checked_solve`) and warn like the
structured path; the accuracy contract is stated in
:class:`lqrlib.IllConditionedWarning`. The mpmath oracle that checks both
paths is the book's (``book/oracle.py``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch

from .errors import IllConditionedWarning, LQRInputError
from .linalg import ERROR_FACTOR, _user_stacklevel, commutation, kron, unvec, vec, warn_rtol

#: Largest n^2 x n^2 matrix this path will form (bytes). Larger systems raise.
MAX_BYTES = 2 * 1024**3


def _stein_operator(M, gamma):
    """``T = I - gamma (M kron M)``, refusing sizes beyond :data:`MAX_BYTES`."""
    n = M.shape[0]
    need = (n * n) ** 2 * M.element_size()
    if need > MAX_BYTES:
        raise LQRInputError(
            f"backend='kronecker' would form a {n * n} x {n * n} matrix ({need / 1e9:.1f} GB) "
            f"for n = {n}; expected at most {MAX_BYTES / 1e9:.1f} GB: use backend='structured'"
        )
    eye = torch.eye(n * n, dtype=M.dtype, device=M.device)
    return eye - gamma * kron(M, M)


def checked_solve(T, rhs, what="the Kronecker solve", rhs_min=0.0, check=True):
    """``T^{-1} rhs`` by LU, and (``check``) the condition ``|T^{-1}(I)|_2`` from the same factors.

    ``T = I - gamma (M kron M)`` is a positive map, so its norm on symmetric
    matrices is ``|T^{-1}(I)|_2`` exactly: one more solve, of ``vec(I)`` (its
    Frobenius norm, an upper bound, decides first). Warns
    (:class:`lqrlib.IllConditionedWarning`) when ``ERROR_FACTOR * cond * eps``
    exceeds :func:`lqrlib.linalg.warn_rtol`, as :class:`lqrlib.SteinSolver`
    does. ``rhs_min``, a lower bound on ``lmin`` of the symmetric matrix
    ``unvec(rhs)`` (0 if unknown), may spare that solve: ``T^{-1}(I) <=
    T^{-1}(C) / rhs_min``.
    """
    LU, piv = torch.linalg.lu_factor(T)
    X = torch.linalg.lu_solve(LU, piv, rhs if rhs.dim() == 2 else rhs.unsqueeze(-1))
    X = X if rhs.dim() == 2 else X.squeeze(-1)
    eps, bound = torch.finfo(T.dtype).eps, warn_rtol(T.dtype)
    if not check or (rhs_min > 0 and ERROR_FACTOR * float(torch.linalg.vector_norm(X.detach())) / rhs_min * eps
                     <= bound):
        return X
    n = math.isqrt(T.shape[0])
    with torch.no_grad():
        eye = torch.eye(n, dtype=T.dtype, device=T.device).reshape(n * n, 1)
        w = torch.linalg.lu_solve(LU.detach(), piv, eye).squeeze(-1)
    # |W|_F >= lmax((W + W')/2), and finite only if every entry is
    if ERROR_FACTOR * float(torch.linalg.vector_norm(w)) * eps <= bound:
        return X
    W = unvec(w, n, n).cpu().double().numpy()
    cond = float(np.linalg.eigvalsh((W + W.T) / 2)[-1]) if np.all(np.isfinite(W)) else math.inf
    cond = cond if math.isfinite(cond) else math.inf
    if ERROR_FACTOR * cond * eps > bound:
        warnings.warn(
            f"ill-conditioned problem: {what} (an LU of order n^2) has condition at least {cond:.3g} "
            f"(|T^(-1)(I)|, from its LU factors), so results may carry a relative error up to about "
            f"{ERROR_FACTOR * cond * eps:.2g} in {T.dtype} (bound {bound:g})",
            IllConditionedWarning,
            stacklevel=_user_stacklevel(),
        )
    return X


def value_matrix(Acl, Q, R, K, gamma, rhs_min=0.0, check=True):
    """Eq 8: ``vec P = (I - gamma Acl' kron Acl')^{-1} vec(Q + K'RK)``.

    ``rhs_min``: a lower bound on ``lmin(Q + K'RK)`` if known (``lmin(Q)``
    will do), which may spare :func:`checked_solve` its extra solve; ``check``:
    estimate the condition and warn.
    """
    n = Acl.shape[0]
    T = _stein_operator(Acl.mT, gamma)
    return unvec(checked_solve(T, vec(Q + K.mT @ R @ K), "Eq 8's solve", rhs_min, check), n, n)


def state_covariance(Acl, Sigma_eff, gamma, rhs_min=0.0, check=True):
    """Eq 18: ``vec Sigma = (I - gamma Acl kron Acl)^{-1} vec(Sigma0 + gamma/(1-gamma) Sigma_w)``.

    ``rhs_min`` (a lower bound on ``lmin(Sigma_eff)``) and ``check`` as in :func:`value_matrix`.
    """
    n = Acl.shape[0]
    T = _stein_operator(Acl, gamma)
    return unvec(checked_solve(T, vec(Sigma_eff), "Eq 18's solve", rhs_min, check), n, n)


def gauss_newton(Sigma, R, B, P, gamma):
    """Eq 19: ``H = 2 Sigma kron (R + gamma B' P B)``."""
    return 2 * kron(Sigma, R + gamma * B.mT @ P @ B)


def jacobian_value_matrix(Acl, E, gamma):
    """Eq 23: ``dvec(P)/dtheta = T^{-1} [(E' kron I) Pi_mn + (I kron E')]``, ``T = I - gamma Acl' kron Acl'``.

    ``E = R K - gamma B' P Acl`` is the residual of Eq 16 and ``Pi_mn``
    the commutation matrix.
    """
    m, n = E.shape
    eye = torch.eye(n, dtype=E.dtype, device=E.device)
    Kmn = commutation(m, n, dtype=E.dtype, device=E.device)
    rhs = kron(E.mT, eye) @ Kmn + kron(eye, E.mT)
    return torch.linalg.solve(_stein_operator(Acl.mT, gamma), rhs)


def transition_term(Acl, B, Sigma, E, gamma):
    """Eqs 21-22: ``Lambda = -2 (L + L')`` with ``L = (Sigma Acl' kron B') dvec(P)/dtheta``."""
    L = kron(Sigma @ Acl.mT, B.mT) @ jacobian_value_matrix(Acl, E, gamma)
    return -2 * (L + L.mT)
