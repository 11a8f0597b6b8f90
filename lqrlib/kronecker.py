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

:func:`reference` evaluates the same formulas in mpmath at 50+ digits, the
oracle of the accuracy tests; :func:`margin_system` and
:func:`relative_errors` are the accuracy chapter's test problems and
measurements.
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
    "gradient",
    "gauss_newton",
    "jacobian_value_matrix",
    "transition_term",
    "hessian",
    "reference",
    "margin_system",
    "relative_errors",
]

#: Largest n^2 x n^2 matrix this path will form (bytes). Larger systems raise.
MAX_BYTES = 2 * 1024**3


def _stein_operator(M, gamma):
    """``T = I - gamma (M kron M)``, refusing sizes beyond :data:`MAX_BYTES`."""
    n = M.shape[0]
    need = (n * n) ** 2 * M.element_size()
    if need > MAX_BYTES:
        raise LQRInputError(
            f"method='kronecker' would form a {n * n} x {n * n} matrix ({need / 1e9:.1f} GB) "
            f"for n = {n}; expected at most {MAX_BYTES / 1e9:.1f} GB: use method='structured'"
        )
    eye = torch.eye(n * n, dtype=M.dtype, device=M.device)
    return eye - gamma * kron(M, M)


def value_matrix(Acl, Q, R, K, gamma):
    """Eq 8: ``vec P = (I - gamma Acl' kron Acl')^{-1} vec(Q + K'RK)``."""
    n = Acl.shape[0]
    T = _stein_operator(Acl.mT, gamma)
    return unvec(conditioning.kronecker_solve(T, vec(Q + K.mT @ R @ K), "Eq 8's solve"), n, n)


def state_covariance(Acl, Sigma_eff, gamma):
    """Eq 18: ``vec Sigma = (I - gamma Acl kron Acl)^{-1} vec(S0 + gamma/(1-gamma) Sigma_w)``."""
    n = Acl.shape[0]
    T = _stein_operator(Acl, gamma)
    return unvec(conditioning.kronecker_solve(T, vec(Sigma_eff), "Eq 18's solve"), n, n)


def gradient(S, Sigma):
    """Eq 16: ``grad J = vec(2 S Sigma)`` with ``S = R K - gamma B' P Acl``."""
    return vec(2 * S @ Sigma)


def gauss_newton(Sigma, R, B, P, gamma):
    """Eq 19: ``H = 2 Sigma kron (R + gamma B' P B)``."""
    return 2 * kron(Sigma, R + gamma * B.mT @ P @ B)


def jacobian_value_matrix(Acl, S, gamma):
    """Eq 23: ``dvec(P)/dtheta = T^{-1} [(S' kron I) K_mn + (I kron S')]``, ``T = I - gamma Acl' kron Acl'``."""
    m, n = S.shape
    eye = torch.eye(n, dtype=S.dtype, device=S.device)
    Kmn = commutation(m, n, dtype=S.dtype, device=S.device)
    rhs = kron(S.mT, eye) @ Kmn + kron(eye, S.mT)
    return torch.linalg.solve(_stein_operator(Acl.mT, gamma), rhs)


def transition_term(Acl, B, Sigma, S, gamma):
    """Eqs 21-22: ``Lambda = -2 (L + L')`` with ``L = (Sigma Acl' kron B') dvec(P)/dtheta``."""
    L = kron(Sigma @ Acl.mT, B.mT) @ jacobian_value_matrix(Acl, S, gamma)
    return -2 * (L + L.mT)


def hessian(Acl, B, P, Sigma, R, S, gamma):
    """Exact Hessian, Eq 21: ``H + gamma Lambda``."""
    return gauss_newton(Sigma, R, B, P, gamma) + gamma * transition_term(Acl, B, Sigma, S, gamma)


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
    import mpmath
    import numpy as np

    from ._validation import check_positive_int

    dps = check_positive_int(dps, "dps")
    K = lqr.as_gain(K).detach()
    n, m = lqr.n, lqr.m
    with mpmath.workdps(dps):
        mp = mpmath.mp

        def M(t):
            a = t.detach().cpu().double().numpy()
            return mp.matrix([[mp.mpf(float(x)) for x in row] for row in a])

        g = mp.mpf(lqr.gamma)  # the float gamma, exactly
        A, B, Q, R, Kmp = M(lqr.A), M(lqr.B), M(lqr.Q), M(lqr.R), M(K)
        Seff = M(lqr.Sigma0) + g / (1 - g) * M(lqr.Sigma_w)
        Acl = A - B * Kmp

        def kronmp(X, Y):
            out = mp.zeros(X.rows * Y.rows, X.cols * Y.cols)
            for i in range(X.rows):
                for j in range(X.cols):
                    for k in range(Y.rows):
                        for l in range(Y.cols):
                            out[i * Y.rows + k, j * Y.cols + l] = X[i, j] * Y[k, l]
            return out

        def vecmp(X):
            return mp.matrix([X[i, j] for j in range(X.cols) for i in range(X.rows)])

        def unvecmp(v, r, c):
            X = mp.zeros(r, c)
            for j in range(c):
                for i in range(r):
                    X[i, j] = v[i + j * r]
            return X

        eye = mp.eye(n * n)
        T_fwd = eye - g * kronmp(Acl, Acl)  # X - g Acl X Acl'
        T_adj = eye - g * kronmp(Acl.T, Acl.T)  # X - g Acl' X Acl
        # LU once per operator (mpmath caches nothing across calls)
        def solver(T):
            Tinv = mp.inverse(T)
            return lambda C: unvecmp(Tinv * vecmp(C), n, n)

        fwd, adj = solver(T_fwd), solver(T_adj)
        P = adj(Q + Kmp.T * R * Kmp)
        Sigma = fwd(Seff)
        E = R * Kmp - g * B.T * P * Acl
        G = R + g * B.T * P * B
        cost = sum(P[i, j] * Seff[j, i] for i in range(n) for j in range(n))
        grad = vecmp(2 * E * Sigma)
        H = mp.zeros(m * n, m * n)
        for col in range(m * n):
            V = mp.zeros(m, n)
            V[col % m, col // m] = 1
            dP = adj(V.T * E + E.T * V)
            AS = Acl * Sigma
            dSigma = fwd(-g * (B * V * AS.T + AS * V.T * B.T))
            HV = 2 * G * V * Sigma - 2 * g * B.T * dP * Acl * Sigma + 2 * E * dSigma
            H[:, col] = vecmp(HV)

        def np_(X):
            return np.array([[float(X[i, j]) for j in range(X.cols)] for i in range(X.rows)])

        Hn = np_(H)
        return {
            "cost": float(cost),
            "P": np_(P),
            "Sigma": np_(Sigma),
            "grad": np_(grad).ravel(),
            "hessian": (Hn + Hn.T) / 2,
        }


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
    import numpy as np

    from ._validation import check_positive_float, check_positive_int
    from .lqr import LQR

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
    import warnings

    import numpy as np

    from . import structured
    from .errors import IllConditionedWarning
    from .lqr import LQR

    low = LQR(*(x.to(dtype) for x in (lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w)), lqr.gamma)
    Kl = torch.as_tensor(K).to(dtype)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        out = _errors_at(low.at(Kl), ref, low, np)
    out["warned"] = any(issubclass(w.category, IllConditionedWarning) for w in caught)
    for w in caught:  # anything else is passed on
        if not issubclass(w.category, IllConditionedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    U = torch.linalg.eig(low.at(Kl).Acl)[1]
    cond_u = float(torch.linalg.cond(U))
    out["cond_U"] = cond_u
    out["lambda_path"] = "eigenbasis" if cond_u <= structured.cond_limit(dtype) else "directions"
    if out["lambda_path"] == "eigenbasis":  # the contraction's own error, for the Hessian
        out["estimate"] = max(out["estimate"], structured.EIG_ERROR_FACTOR * cond_u * torch.finfo(dtype).eps)
    return out


def _errors_at(pt, ref, low, np):

    def err(x, r):
        x = np.asarray(x.detach().double().cpu().numpy() if isinstance(x, torch.Tensor) else x, dtype=float)
        return float(np.linalg.norm(x - r) / np.linalg.norm(r))

    ones = torch.ones(low.m * low.n, dtype=low.dtype)
    return {
        "cost": err(pt.cost, ref["cost"]),
        "grad": err(pt.grad, ref["grad"]),
        "hessian": err(pt.hessian, ref["hessian"]),
        "hvp": err(pt.hvp(ones), ref["hessian"] @ np.ones(low.m * low.n)),
        "estimate": pt.stein.error_estimate(),
        "path": pt.stein.path,
    }
