"""The accuracy oracle of the book and the tests: mpmath references, test problems, error measurements.

:func:`reference` evaluates the paper's formulas (:mod:`lqrlib.kronecker`)
in mpmath at 50+ digits, the oracle of the accuracy tests and of the book's
accuracy chapter; :func:`margin_system` builds test problems with a chosen
stability margin and eigenvector condition; :func:`relative_errors` and
:func:`contract_errors` measure lqrlib's float64/float32 errors against the
oracle. Not part of lqrlib: ``import oracle`` from ``book/`` (the tests put
it on ``sys.path``).
"""

from __future__ import annotations

import contextlib
import math
import warnings

import mpmath
import numpy as np
import torch

from lqrlib import LQR, IllConditionedWarning, LQRInputError, fuzz, structured
from lqrlib._validation import check_positive_float, check_positive_int
from lqrlib.linalg import vec


@contextlib.contextmanager
def collect_ill_conditioned():
    """Record the :class:`lqrlib.IllConditionedWarning`\\ s of the block; other warnings pass on.

    Yields a list that holds the recorded warnings once the block has run
    (empty, so false, when none was emitted).
    """
    flagged = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        yield flagged
    flagged.extend(w for w in caught if issubclass(w.category, IllConditionedWarning))
    for w in caught:
        if not issubclass(w.category, IllConditionedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

def reference(lqr, K, dps=50):
    """Cost, gradient and exact Hessian at ``K`` in ``dps``-digit arithmetic (mpmath).

    An independent oracle for small ``n`` (the Kronecker solves of order
    ``n^2`` in mpmath; ``n <= 6`` takes well under a second), used by the
    accuracy tests and by the book's accuracy chapter to measure the error
    of the float64 and float32 paths. The inputs are taken exactly as the
    floating-point numbers stored in ``lqr`` and ``K``, so the result is the
    exact answer to the rounded problem, to about ``dps`` digits (as long as
    ``dps`` digits exceed the problem's conditioning).

    Parameters
    ----------
    lqr : LQR
    K : array_like, shape (m, n)
        A gamma-stabilizing gain.
    dps : int
        Decimal digits of the working precision (50 by default).

    Returns
    -------
    dict
        ``cost`` (float), ``P``, ``Sigma``, ``grad`` (``vec``, length mn),
        ``hessian`` (mn x mn), as float64 numpy arrays rounded from the
        high-precision values.
    """
    dps = check_positive_int(dps, "dps")
    K = lqr.as_gain(K).detach()
    n, m = lqr.n, lqr.m
    with mpmath.workdps(dps):
        mp = mpmath.mp

        g = mp.mpf(lqr.gamma)  # the float gamma, exactly
        A, B, Q, R, Kmp = (_mp_matrix(t) for t in (lqr.A, lqr.B, lqr.Q, lqr.R, K))
        Seff = _mp_matrix(lqr.Sigma0) + g / (1 - g) * _mp_matrix(lqr.Sigma_w)
        Acl = A - B * Kmp

        eye = mp.eye(n * n)
        T_fwd = eye - g * _kron_mp(Acl, Acl)  # X - g Acl X Acl'
        T_adj = eye - g * _kron_mp(Acl.T, Acl.T)  # X - g Acl' X Acl
        # LU once per operator (mpmath caches nothing across calls)
        def solver(T):
            Tinv = mp.inverse(T)
            return lambda C: _unvec_mp(Tinv * _vec_mp(C), n, n)

        fwd, adj = solver(T_fwd), solver(T_adj)
        P = adj(Q + Kmp.T * R * Kmp)
        Sigma = fwd(Seff)
        E = R * Kmp - g * B.T * P * Acl
        G = R + g * B.T * P * B
        cost = sum(P[i, j] * Seff[j, i] for i in range(n) for j in range(n))
        grad = _vec_mp(2 * E * Sigma)
        H = mp.zeros(m * n, m * n)
        for col in range(m * n):
            V = mp.zeros(m, n)
            V[col % m, col // m] = 1
            dP = adj(V.T * E + E.T * V)
            AS = Acl * Sigma
            dSigma = fwd(-g * (B * V * AS.T + AS * V.T * B.T))
            HV = 2 * G * V * Sigma - 2 * g * B.T * dP * Acl * Sigma + 2 * E * dSigma
            H[:, col] = _vec_mp(HV)

        Hn = _np_from_mp(H)
        return {
            "cost": float(cost),
            "P": _np_from_mp(P),
            "Sigma": _np_from_mp(Sigma),
            "grad": _np_from_mp(grad).ravel(),
            "hessian": (Hn + Hn.T) / 2,
        }


# mpmath helpers of :func:`reference`; they work in the precision of the caller's
# ``mpmath.workdps`` block (mpmath.mp is the global context that it sets).


def _mp_matrix(t):
    """The tensor's float64 values, exactly, as an mpmath matrix."""
    a = t.detach().cpu().double().numpy()
    return mpmath.mp.matrix([[mpmath.mp.mpf(float(x)) for x in row] for row in a])


def _kron_mp(X, Y):
    """The Kronecker product of two mpmath matrices."""
    out = mpmath.mp.zeros(X.rows * Y.rows, X.cols * Y.cols)
    for i in range(X.rows):
        for j in range(X.cols):
            for r in range(Y.rows):
                for s in range(Y.cols):
                    out[i * Y.rows + r, j * Y.cols + s] = X[i, j] * Y[r, s]
    return out


def _vec_mp(X):
    """The columns of an mpmath matrix stacked (vec)."""
    return mpmath.mp.matrix([X[i, j] for j in range(X.cols) for i in range(X.rows)])


def _unvec_mp(v, r, c):
    """The inverse of :func:`_vec_mp`: an r x c mpmath matrix."""
    X = mpmath.mp.zeros(r, c)
    for j in range(c):
        for i in range(r):
            X[i, j] = v[i + j * r]
    return X


def _np_from_mp(X):
    """An mpmath matrix rounded to a float64 numpy array."""
    return np.array([[float(X[i, j]) for j in range(X.cols)] for i in range(X.rows)])


def margin_system(margin, cond=1.0, n=3, m=1, seed=0, gamma=0.9):
    """A test problem whose closed loop at ``K = 0`` has a chosen stability margin and eigenvector condition.

    ``A = U diag(lam) U^{-1}`` with real eigenvalues ``lam`` spread in
    ``[0.3, 1 - margin] / sqrt(gamma)`` (the largest exactly at
    ``1 - margin``), ``U = O1 diag(s) O2'`` with random orthogonal ``O1, O2``
    and singular values ``s`` spread geometrically so that ``cond(U) = cond``.
    ``B`` random, ``Q = I``, ``R = I``, ``Sigma0 = Sigma_w = I``. Used by the
    accuracy tests and the accuracy chapter: ``1 - rho(sqrt(gamma) A) = margin``
    and K = 0 is gamma-stabilizing.

    Returns
    -------
    (LQR, torch.Tensor)
        The system and the gain ``K = 0`` (m x n).
    """
    margin = check_positive_float(margin, "margin")
    cond = check_positive_float(cond, "cond")
    n, m = check_positive_int(n, "n"), check_positive_int(m, "m")
    if not margin < 0.7 or cond < 1:
        raise LQRInputError(f"expected 0 < margin < 0.7 and cond >= 1, got margin={margin}, cond={cond}")
    rng = np.random.default_rng(seed)
    O1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    O2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    U = O1 @ np.diag(np.geomspace(1.0, 1.0 / cond, n)) @ O2.T
    lam = np.linspace(0.3, 1 - margin, n) / np.sqrt(gamma)
    lam[-1] = (1 - margin) / np.sqrt(gamma)
    A = U @ np.diag(lam) @ np.linalg.inv(U)
    B = rng.standard_normal((n, m))
    eye = np.eye(n)
    lqr = LQR(A, B, eye, np.eye(m), eye, eye, gamma)
    return lqr, torch.zeros(m, n, dtype=torch.float64)


def relative_errors(lqr, K, ref, dtype=torch.float64):
    """Relative errors of lqrlib's cost, gradient and Hessian at ``K`` against ``ref`` (:func:`reference`).

    The problem is rounded to ``dtype`` first (so float32 errors include the
    rounding of the data, as a float32 user would see them). Errors are
    ``|x - x_ref| / |x_ref|`` in the Frobenius norm.
    :class:`lqrlib.IllConditionedWarning` is caught and reported, not re-emitted.

    Returns
    -------
    dict
        ``cost``, ``grad``, ``hessian``, ``hvp`` (the Hessian applied to the
        all-ones direction, against ``ref['hessian']`` times it), the
        ``estimate`` (``ERROR_FACTOR * condition * eps`` of the Stein solves, or
        ``EIG_ERROR_FACTOR * cond(U) * eps`` of the eigenbasis contraction if larger), ``path``
        (``"doubling"`` or ``"schur"``), ``lambda_path`` (``"eigenbasis"`` or
        ``"directions"``) and ``warned`` (whether lqrlib warned).
    """
    low = in_dtype(lqr, dtype)
    Kl = torch.as_tensor(K).to(dtype)
    with collect_ill_conditioned() as flagged:
        out = _errors_at(low.at(Kl), ref, low)
    out["warned"] = bool(flagged)
    pt = low.at(Kl)
    cond_u = float(torch.linalg.cond(torch.linalg.eig(pt.Acl)[1]))
    out["cond_U"] = cond_u
    out["lambda_path"] = structured.lambda_path(pt)
    if out["lambda_path"] == "eigenbasis":  # the contraction's own error, for the Hessian
        out["estimate"] = max(out["estimate"], structured.EIG_ERROR_FACTOR * cond_u * torch.finfo(dtype).eps)
    return out


def in_dtype(lqr, dtype):
    """The same problem with its data rounded to ``dtype`` (the problem :func:`relative_errors` evaluates).

    Rebuilt with the rounding fuzz suspended (:func:`lqrlib.fuzz.suspended`):
    it is a copy of ``lqr`` (its backend and ``check_accuracy`` too), not new
    data, so an mpmath reference of it is the reference of what lqrlib evaluates.
    """
    with fuzz.suspended():
        return LQR(*(x.to(dtype) for x in (lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w)), lqr.gamma,
                   backend=lqr.backend, check_accuracy=lqr.check_accuracy)


def _errors_at(pt, ref, low):
    def err(x, r):
        x = np.asarray(x.detach().double().cpu().numpy() if isinstance(x, torch.Tensor) else x, dtype=float)
        return float(np.linalg.norm(x - r) / np.linalg.norm(r))

    ones = torch.ones(low.m, low.n, dtype=low.dtype)
    return {
        "cost": err(pt.cost, ref["cost"]),
        "grad": err(vec(pt.grad), ref["grad"]),
        "hessian": err(pt.hessian, ref["hessian"]),
        "hvp": err(vec(pt.hvp(ones)), ref["hessian"] @ np.ones(low.m * low.n)),
        "estimate": pt.stein.error_estimate(),
        "path": pt.stein.path,
    }


def contract_errors(lqr, K, ref, dtype=torch.float64):
    """Errors of lqrlib at ``K`` as the contract measures them, next to their estimates.

    ``ref`` is the mpmath oracle's dict (:func:`reference`).
    The problem is rounded to ``dtype`` first. Each error is
    ``|x - x_ref|_F`` divided by the contract's scale (``pt.accuracy.scales()``,
    :meth:`lqrlib.conditioning.PointAccuracy.scales`, computed by lqrlib; the cost's own size). Warnings are caught
    and reported, not re-emitted.

    Returns
    -------
    dict
        ``cost``, ``grad``, ``hessian``, ``hvp`` (the all-ones direction) errors;
        ``est_cost``, ``est_grad``, ``est_hessian`` (``pt.accuracy.estimates``, with
        ``|Lambda|``); ``plain_grad`` (relative to ``|grad_ref|``); ``condition``;
        ``warned``.
    """
    low = in_dtype(lqr, dtype)
    Kl = torch.as_tensor(K).to(dtype)

    def diff(x, r):
        x = np.asarray(x.detach().double().cpu().numpy(), dtype=float)
        return float(np.linalg.norm(x - r))

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        pt = low.at(Kl)
        cost, grad, hess = pt.cost, vec(pt.grad), pt.hessian
        hv = vec(pt.hvp(torch.ones(low.m, low.n, dtype=dtype)))
        lam = float(torch.linalg.vector_norm(pt.transition_term.detach().double()))
        sc = pt.accuracy.scales()
        est = pt.accuracy.estimates(lam_norm=lam)
    warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
    for w in caught:
        if not issubclass(w.category, IllConditionedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    g = lqr.gamma
    s_h = sc["hessian_gn"] + g * lam
    href = ref["hessian"]
    return {
        "cost": abs(float(cost) - ref["cost"]) / abs(ref["cost"]),
        "grad": diff(grad, ref["grad"]) / sc["grad"],
        "plain_grad": diff(grad, ref["grad"]) / float(np.linalg.norm(ref["grad"])),
        "hessian": diff(hess, href) / s_h,
        "hvp": diff(hv, href @ np.ones(href.shape[0])) / (s_h * math.sqrt(href.shape[0])),
        "est_cost": est["cost"],
        "est_grad": est["grad"],
        "est_hessian": est["hessian"],
        "condition": est["condition"],
        "warned": warned,
    }
