"""The implementations of the matrix equations, behind one signature.

A backend is a namespace with five functions of a :class:`lqrlib.PolicyPoint`
``pt`` (which holds the system ``pt.lqr``, the gain ``pt.K``, the closed
loop ``pt.Acl`` and, lazily, ``pt.P``, ``pt.Sigma``, ``pt.E``, ``pt.G``):

``value_matrix(pt)``, ``state_covariance(pt)``, ``gauss_newton(pt)``,
``transition_term(pt)`` and ``hvp(pt, V)`` (``V`` matrix-shaped,
``(..., m, n)``; the result has the same shape).

:data:`BACKENDS` maps each name accepted by ``backend=`` to its namespace;
a third implementation is one more entry here.
"""

from __future__ import annotations

from types import SimpleNamespace

from . import kronecker, structured
from .linalg import unvec, vec


def _floor(pt, name):
    """``(rhs_min, check)`` of a literal solve: the weight's floor, when the point checks accuracy."""
    lqr = pt.lqr
    return (getattr(lqr._weights, name), True) if lqr.check_accuracy else (0.0, False)


def _kronecker_hvp(pt, V):
    m, n = pt.lqr.m, pt.lqr.n
    return unvec(vec(V) @ pt.hessian.mT, m, n)


#: The O(n^3) structured solves (:mod:`lqrlib.structured`), the default.
STRUCTURED = SimpleNamespace(
    name="structured",
    value_matrix=lambda pt: structured.value_matrix(pt.stein, pt.lqr.Q, pt.lqr.R, pt.K),
    state_covariance=lambda pt: structured.state_covariance(pt.stein, pt.lqr.Sigma_eff),
    gauss_newton=lambda pt: structured.gauss_newton(pt.Sigma, pt.G),
    transition_term=lambda pt: structured.transition_term(
        pt.stein, pt.lqr.B, pt.Acl, pt.Sigma, pt.E, pt.lqr.gamma
    ),
    hvp=lambda pt, V: structured.hvp(pt.stein, pt.lqr.B, pt.Acl, pt.Sigma, pt.G, pt.E, V, pt.lqr.gamma),
)

#: The paper's Kronecker forms as written (:mod:`lqrlib.kronecker`), for checking and small n.
KRONECKER = SimpleNamespace(
    name="kronecker",
    value_matrix=lambda pt: kronecker.value_matrix(
        pt.Acl, pt.lqr.Q, pt.lqr.R, pt.K, pt.lqr.gamma, *_floor(pt, "q")
    ),
    state_covariance=lambda pt: kronecker.state_covariance(
        pt.Acl, pt.lqr.Sigma_eff, pt.lqr.gamma, *_floor(pt, "sm")
    ),
    gauss_newton=lambda pt: kronecker.gauss_newton(pt.Sigma, pt.lqr.R, pt.lqr.B, pt.P, pt.lqr.gamma),
    transition_term=lambda pt: kronecker.transition_term(pt.Acl, pt.lqr.B, pt.Sigma, pt.E, pt.lqr.gamma),
    hvp=_kronecker_hvp,
)

#: Implementations of the matrix equations by name (``backend=``).
BACKENDS = {b.name: b for b in (STRUCTURED, KRONECKER)}
