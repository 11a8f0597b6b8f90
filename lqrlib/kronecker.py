"""The paper's formulas as written: Kronecker products and dense solves of order n^2.

Each function is a line-by-line transcription of one equation of Valaei et
al. (2026). The cost is O(n^6) time and O(n^4) memory, so this path is for
checking and for small n only; :mod:`lqrlib.structured` computes the same
quantities in O(n^3).

All functions take the closed loop ``Acl = A - B K`` and return tensors in
the dtype and device of their inputs. The solves of Eqs 8 and 18 estimate
their condition from their own LU (:func:`lqrlib.conditioning.kronecker_solve`)
and warn like the structured path; the accuracy contract is stated in
:class:`lqrlib.IllConditionedWarning`.

The mpmath oracle that checks both paths lives in :mod:`lqrlib.accuracy`.
"""

from __future__ import annotations

import torch

from . import conditioning
from .errors import LQRInputError
from .linalg import commutation, kron, unvec, vec

__all__ = [
    "MAX_BYTES",
    "value_matrix",
    "state_covariance",
    "gauss_newton",
    "jacobian_value_matrix",
    "transition_term",
]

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


def value_matrix(Acl, Q, R, K, gamma, rhs_min=0.0):
    """Eq 8: ``vec P = (I - gamma Acl' kron Acl')^{-1} vec(Q + K'RK)``.

    ``rhs_min``: a lower bound on ``lmin(Q + K'RK)`` if known (``lmin(Q)``
    will do), which may spare the condition check its extra solve
    (:func:`lqrlib.conditioning.kronecker_solve`).
    """
    n = Acl.shape[0]
    T = _stein_operator(Acl.mT, gamma)
    return unvec(conditioning.kronecker_solve(T, vec(Q + K.mT @ R @ K), "Eq 8's solve", rhs_min), n, n)


def state_covariance(Acl, Sigma_eff, gamma, rhs_min=0.0):
    """Eq 18: ``vec Sigma = (I - gamma Acl kron Acl)^{-1} vec(Sigma0 + gamma/(1-gamma) Sigma_w)``.

    ``rhs_min``: a lower bound on ``lmin(Sigma_eff)`` if known (see :func:`value_matrix`).
    """
    n = Acl.shape[0]
    T = _stein_operator(Acl, gamma)
    return unvec(conditioning.kronecker_solve(T, vec(Sigma_eff), "Eq 18's solve", rhs_min), n, n)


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
