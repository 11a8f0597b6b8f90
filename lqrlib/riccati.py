"""The optimal gain K*: the discounted Riccati equation, solved two ways.

Discounting is the undiscounted problem for the scaled pair
``(sqrt(gamma) A, sqrt(gamma) B)``; additive noise does not change the gain
(certainty equivalence). K* is the gain of the stabilizing solution of

    P = Q + gamma A'PA - gamma^2 A'PB (R + gamma B'PB)^{-1} B'PA,
    K* = gamma (R + gamma B'PB)^{-1} B'PA.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import torch

from . import conditioning, structured
from ._validation import check_positive_float, check_positive_int
from .errors import (
    LQRInputError,
    NoStabilizingGainError,
    RiccatiAccuracyError,
    not_stabilizing_message,
)
from .linalg import SteinSolver, gamma_stability, stability_margin


def _np(t):
    return t.detach().cpu().numpy().astype(np.float64)


def _to(lqr, x):
    return torch.as_tensor(x, dtype=lqr.dtype, device=lqr.device)


def riccati_gain(lqr, P):
    """``K = gamma (R + gamma B'PB)^{-1} B'PA`` for a value matrix ``P``."""
    g, B = lqr.gamma, lqr.B
    return torch.linalg.solve(lqr.R + g * B.mT @ P @ B, g * B.mT @ P @ lqr.A)


def riccati_residual(lqr, P):
    """Scale-relative residual of the discounted Riccati equation at ``P`` (zero at the solution).

    ``|Res|_F / (|Q|_F + gamma |A'PA|_F + gamma |A'PBK|_F + |P|_F)`` with ``Res = Q + gamma A'PA - gamma
    A'PB K - P``, ``K`` the Riccati gain of ``P``: rounding leaves about ``n eps`` whatever the scaling of Q and R.
    """
    K = riccati_gain(lqr, P)
    g, A, B = lqr.gamma, lqr.A, lqr.B
    APA, APBK = A.mT @ P @ A, A.mT @ P @ B @ K
    res = lqr.Q + g * APA - g * APBK - P
    nrm = torch.linalg.matrix_norm
    scale = float(nrm(lqr.Q) + g * nrm(APA) + g * nrm(APBK) + nrm(P))
    return float(nrm(res)) / scale if scale > 0 else 0.0


def _pbh_tol(n, dtype):
    """Rank tolerance of the PBH test: rounding of the scaled pencil, ``100 n eps``."""
    return 100 * n * torch.finfo(dtype).eps


def _pbh_modes(A, B, tol, dtype):
    """PBH test: ``[(lam, sigma_min), ...]`` for modes ``|lam| >= 1`` of ``A`` where ``[lam I - A, B]`` loses rank.

    Both blocks are normalized (``(lam I - A) / |A|_2``, ``B / |B|_2``); rank is judged by ``sigma_min <= tol``.
    """
    n = A.shape[0]
    a_scale = max(np.linalg.norm(A, 2), np.finfo(float).tiny)
    b_scale = np.linalg.norm(B, 2)
    Bn = (B if b_scale == 0 else B / b_scale).astype(complex)
    # gamma_stability's edge: an uncontrollable mode stays an eigenvalue of every closed loop,
    # so past this edge every gain is refused, and "no gamma-stabilizing gain" is what lqrlib decides
    edge = 1 - stability_margin(n, dtype)
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= edge:
            s = np.linalg.svd(np.hstack([(lam * np.eye(n) - A) / a_scale, Bn]), compute_uv=False)
            if s[-1] <= tol:
                bad.append((complex(lam), float(s[-1])))
    return bad


def uncontrollable_modes(lqr, tol=None):
    """``[(lam, sigma_min), ...]``: eigenvalues of ``sqrt(gamma) A``, ``|lam| >= 1``, that no gain can move.

    Popov-Belevitch-Hautus, relative to the data's scale: ``[lam I - sqrt(gamma) A, B]`` with both blocks
    normalized loses rank, its smallest singular value at most ``tol`` (default ``100 n eps``). So
    ``B = [1e-9, 1]'`` is controllable (a gain of order 1e9 moves the first mode), and a stable mode
    (``|lam| < 1``, however close) needs no control.
    """
    tol_ = _pbh_tol(lqr.n, lqr.dtype) if tol is None else check_positive_float(tol, "tol")
    bad = _pbh_modes(np.sqrt(lqr.gamma) * _np(lqr.A), _np(lqr.B), tol_, lqr.dtype)
    # issue 16 hook (case 5): a mode clearly controllable in the row-scaled coordinates is controllable
    return [] if bad and tol is None and _scaled_pair_controllable(lqr) else bad


def is_stabilizable(lqr, tol=None):
    """PBH: some gain makes ``sqrt(gamma) (A - B K)`` a contraction (no :func:`uncontrollable_modes`)."""
    return not uncontrollable_modes(lqr, tol)


def _scaled_pair_controllable(lqr):
    """PBH on ``(T^{-1} A T, T^{-1} B)``, ``T = diag(t)`` from :func:`lqrlib.conditioning.row_scaling`.

    Stabilizability is invariant under a state similarity: with ``B = [1e-13, 1]'`` the raw pencil's
    smallest singular value is rounding level, the scaled one's of order one.
    """
    t = conditioning.row_scaling(lqr)
    if np.all(t == 1):
        return False
    A = np.sqrt(lqr.gamma) * (_np(lqr.A) * t[None, :] / t[:, None])
    B = _np(lqr.B) / t[:, None]
    return not _pbh_modes(A, B, _pbh_tol(lqr.n, lqr.dtype), lqr.dtype)


def _undetectable_unit_modes(lqr, band=None):
    """Eigenvalues of ``sqrt(gamma) A`` within ``band`` of the unit circle that Q does not observe."""
    A = np.sqrt(lqr.gamma) * _np(lqr.A)
    Q = _np(lqr.Q)
    lam, V = np.linalg.eig(A)
    tol = 100 * lqr.n * torch.finfo(lqr.dtype).eps
    band = tol if band is None else band
    q = max(np.linalg.norm(Q, 2), np.finfo(float).tiny)
    return [complex(z) for z, v in zip(lam, V.T)
            if abs(abs(z) - 1) <= band and np.linalg.norm(Q @ v) <= tol * q * np.linalg.norm(v)]


def _require_well_posed(lqr):
    """Refuse a pair with an uncontrollable mode, then an unobserved mode within ``2 x 4 n eps`` of the unit circle.

    K* leaves a mode Q does not see at ``min(|lam|, 1 / |lam|)``: for the latter it is (within rounding)
    on the boundary :func:`lqrlib.linalg.gamma_stability` refuses, or does not exist (``|lam| = 1``);
    which flips with the last bit of A, the message does not.
    """
    bad = uncontrollable_modes(lqr)
    if bad:
        lam, smin = bad[0]
        raise NoStabilizingGainError(
            "the system has no gamma-stabilizing gain: (sqrt(gamma) A, sqrt(gamma) B) "
            f"has an uncontrollable mode with eigenvalue {lam:.6g} of sqrt(gamma) A "
            f"(|eigenvalue| = {abs(lam):.17g}, not below 1 - 4 n eps, so every closed loop keeps it and "
            "lqrlib.linalg.gamma_stability refuses every gain; PBH smallest singular value "
            f"{smin:.2g} of the scaled [lam I - sqrt(gamma) A, B]); expected a stabilizable pair"
        )
    band = 2 * stability_margin(lqr.n, lqr.dtype)
    unit = _undetectable_unit_modes(lqr, band)
    if unit:
        raise NoStabilizingGainError(
            f"no gamma-stabilizing optimal gain: sqrt(gamma) A has the eigenvalue {unit[0]:.17g} "
            f"(|eigenvalue| = {abs(unit[0]):.17g}) on or within rounding (8 n eps = {band:.2g}) of the unit "
            "circle that Q does not observe; the optimum leaves such a mode at |eigenvalue| or its inverse, "
            "on or within rounding of the boundary of the gamma-stabilizing set; expected (sqrt(gamma) A, "
            "Q^(1/2)) to have no ""unobservable mode on or near the unit circle"
        )


def _rescaling_advice(lqr):
    """Which units look badly scaled: the states (rows of B) or the inputs (diag R, columns of B)."""
    t = conditioning.row_scaling(lqr)
    state_spread = float(t.max() / t.min())
    r = np.sqrt(np.abs(np.diag(_np(lqr.R))))
    b = np.linalg.norm(_np(lqr.B), axis=0)
    b = b[b > 0]
    input_spread = max(float(r.max() / r.min()), float(b.max() / b.min()) if b.size else 1.0)
    if input_spread > state_spread:
        return f"try rescaling the inputs (u = D u~, B -> B D, R -> D R D: their scales span {input_spread:.2g})"
    return f"try rescaling the states (x = T x~: the rows of B span {state_spread:.2g})"


def _hewer_from_witness(lqr, A, B, Q, t, steps=60):
    """Hewer iteration on the row-scaled ``T^{-1} A T, T^{-1} B, T Q T``; ``P = T^{-1} P~ T^{-1}`` (numpy) or None.

    It starts from the scaled system's Riccati gain with ``Q = I`` (stabilizing, as for any positive definite
    weight) and converges from any stabilizing gain (Hewer 1971); scaled, its Stein solves are well conditioned.
    """
    s = np.sqrt(lqr.gamma)
    try:
        Pw = scipy.linalg.solve_discrete_are(s * A, s * B, np.eye(lqr.n), _np(lqr.R))
    except (np.linalg.LinAlgError, ValueError):
        return None
    eye = np.eye(lqr.n)
    scaled = type(lqr)(A, B, (Q + Q.T) / 2, _np(lqr.R), eye, eye, lqr.gamma)
    K = riccati_gain(scaled, torch.as_tensor(Pw, dtype=torch.float64))
    best, nrm = None, torch.linalg.matrix_norm
    for _ in range(steps):
        P = _hewer_step(scaled, K)
        if P is None or not bool(torch.isfinite(P).all()):
            break
        done = best is not None and float(nrm(P - best)) <= 4 * 2.2e-16 * float(nrm(P))
        best, K = P, riccati_gain(scaled, P)
        if done:
            break
    return None if best is None else _np(best) / t[:, None] / t[None, :]


def _scaled_dare_or_raise(lqr, exc):
    """scipy's DARE failed: retry on the row-scaled system, else raise an error that says what is true."""
    s = np.sqrt(lqr.gamma)
    t = conditioning.row_scaling(lqr)
    if not np.all(t == 1):
        A, B, Q = _np(lqr.A) * t[None, :] / t[:, None], _np(lqr.B) / t[:, None], _np(lqr.Q) * t[:, None] * t[None, :]
        try:
            Pt = scipy.linalg.solve_discrete_are(s * A, s * B, Q, _np(lqr.R))
        except (np.linalg.LinAlgError, ValueError):
            Pt = None
        if Pt is not None and np.all(np.isfinite(Pt)):
            return Pt / t[:, None] / t[None, :]  # P = T^{-T} P~ T^{-1}
        P = _hewer_from_witness(lqr, A, B, Q, t)
        if P is not None:
            return P
    unit = _undetectable_unit_modes(lqr)
    if unit:
        raise NoStabilizingGainError(
            f"the discounted Riccati equation has no stabilizing solution ({exc}): sqrt(gamma) A has the "
            f"eigenvalue {unit[0]:.6g} on the unit circle that Q does not observe; expected "
            "(sqrt(gamma) A, Q^(1/2)) to have no unobservable mode on the unit circle"
        ) from exc
    raise RiccatiAccuracyError(
        f"solve_discrete_are failed ({exc}) on this system and on its row-scaled form; the pair is stabilizable "
        "(PBH test) and no mode of sqrt(gamma) A on the unit circle is unobserved by Q, so a stabilizing "
        f"solution exists: the failure is numerical (badly scaled data); {_rescaling_advice(lqr)}"
    ) from exc


def riccati_solution(lqr):
    """P of the discounted Riccati equation from ``scipy.linalg.solve_discrete_are``.

    Raises
    ------
    NoStabilizingGainError
        If no gamma-stabilizing gain exists, or no stabilizing solution (a unit-circle mode Q does not observe).
    RiccatiAccuracyError
        If scipy fails on the system and its row-scaled form although a stabilizing solution exists.
    """
    _require_well_posed(lqr)
    s = np.sqrt(lqr.gamma)
    # P does not depend on the input units: u = D^{-1} u~ (powers of two, exact) equalizes diag R
    d = np.exp2(np.round(np.log2(np.sqrt(np.diag(_np(lqr.R))))))
    B, R = _np(lqr.B) / d[None, :], _np(lqr.R) / d[:, None] / d[None, :]
    try:
        P = scipy.linalg.solve_discrete_are(s * _np(lqr.A), s * B, _np(lqr.Q), R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        P = _scaled_dare_or_raise(lqr, exc)  # issue 16 hook (case 5): a true message
    return _to(lqr, (P + P.T) / 2)


def _hewer_step(lqr, K):
    """One Newton-Kleinman/Hewer step: P of the gain K (Eq 8, one Stein solve), or None if K is not stabilizing."""
    Acl = lqr.A - lqr.B @ K
    stable, rho = gamma_stability(Acl, lqr.gamma)
    if not stable:
        return None
    # warn=False: a polishing step is judged by the Riccati residual, not by a warning
    solver = SteinSolver(Acl, lqr.gamma, warn=False, radius=rho)
    return structured.value_matrix(solver, lqr.Q, lqr.R, K)


def polish(lqr, P, steps=4):
    """Newton-Kleinman/Hewer steps on ``P``; returns the best ``(P, residual)``.

    A step replaces ``P`` by the value matrix of its Riccati gain (Eq 8, one Stein solve), converging
    quadratically from any stabilizing gain (Hewer 1971); it is kept only while it lowers :func:`riccati_residual`.
    """
    best, best_res = P, riccati_residual(lqr, P)
    for _ in range(steps):
        P_new = _hewer_step(lqr, riccati_gain(lqr, best))
        if P_new is None or not bool(torch.isfinite(P_new).all()):
            break
        res = riccati_residual(lqr, P_new)
        if not res < best_res:
            break
        best, best_res = P_new, res
        if res <= 4 * torch.finfo(lqr.dtype).eps:
            break
    return best, best_res


def residual_tolerance(lqr):
    """Largest accepted :func:`riccati_residual`: ``max(1e-8, 1e3 eps)`` (1.2e-4 in float32); rounding leaves n eps."""
    return max(1e-8, 1e3 * torch.finfo(lqr.dtype).eps)


def _check_stabilizing_solution(lqr, P, how):
    """Raise the true error if the Riccati gain of ``P`` (found by ``how``) is not gamma-stabilizing."""
    stable, rho = gamma_stability(lqr.A - lqr.B @ riccati_gain(lqr, P), lqr.gamma)
    if stable:
        return
    if how == "value iteration":
        raise RiccatiAccuracyError(
            f"{how} converged to a Riccati solution whose gain is not gamma-stabilizing "
            f"({not_stabilizing_message('K', rho)}): Q leaves a mode of "
            "sqrt(gamma) A with |eigenvalue| >= 1 unobserved, so the iteration found the "
            "minimal solution, not the stabilizing one; use solver='riccati' for the stabilizing solution"
        )
    unit = _undetectable_unit_modes(lqr)  # issue 16 hook: a true message for the Riccati method
    if unit:
        raise NoStabilizingGainError(
            "the discounted Riccati equation has no stabilizing solution: sqrt(gamma) A has the eigenvalue "
            f"{unit[0]:.6g} on the unit circle that Q does not observe (solve_discrete_are's gain leaves "
            f"rho(sqrt(gamma) (A - B K)) = {rho:.6g}); expected (sqrt(gamma) A, Q^(1/2)) to have no unobservable "
            "mode on the unit circle"
        )
    raise RiccatiAccuracyError(
        f"solve_discrete_are returned a Riccati solution whose gain is not gamma-stabilizing "
        f"(rho(sqrt(gamma) (A - B K)) = {rho:.6g}, expected < 1) although the pair is stabilizable and no mode on "
        "the unit circle is unobserved; the failure is numerical (this does not mean that no stabilizing gain exists)"
    )


def value_iteration(lqr, rtol=None, max_iter=5000, return_info=False):
    """P by value iteration from ``P = Q`` (the reconstruction's reference), until the relative change is ``<= rtol``.

    Parameters
    ----------
    lqr : LQR
    rtol : float, optional
        ``|P_{k+1} - P_k|_F <= rtol |P_{k+1}|_F`` stops (also both zero: ``Q = 0``, stable A); default
        1e-14 (the reconstruction's), raised to ``10 eps`` where that is below rounding.
    max_iter : int
        Iteration bound (5000 in the reconstruction).
    return_info : bool
        Also return ``(iterations, last relative change)``.

    Raises
    ------
    NoStabilizingGainError
        If the system is not stabilizable.
    RiccatiAccuracyError
        If the iteration does not reach ``rtol`` in ``max_iter`` steps, diverges, or converges to a
        non-stabilizing solution (an unstable mode Q does not observe); a stabilizing gain may still exist.
    """
    rtol = max(1e-14, 10 * torch.finfo(lqr.dtype).eps) if rtol is None else check_positive_float(rtol, "rtol")
    max_iter = check_positive_int(max_iter, "max_iter")
    _require_well_posed(lqr)
    P, it, change, finite = riccati_map_iterates(lqr, rtol, max_iter)
    if not finite:
        raise RiccatiAccuracyError(f"value iteration diverged (non-finite P) at iteration {it}; "
                                   "expected finite iterates")
    if change <= rtol:
        _check_stabilizing_solution(lqr, P, "value iteration")
        return (P, (it, change)) if return_info else P
    raise RiccatiAccuracyError(
        f"value iteration did not converge: relative change {change:.3g} after {max_iter} "
        f"iterations, expected <= {rtol:g}"
    )


def riccati_map_iterates(lqr, rtol, max_iter):
    """``P <- Q + gamma A' P (A - B K(P))`` from ``P = Q``: :func:`value_iteration`'s loop, unchecked.

    Stops when the relative change ``|P_{k+1} - P_k|_F / |P_{k+1}|_F`` (0 if both are zero) is at most
    ``rtol``, after ``max_iter`` iterations, or at a non-finite iterate. Returns ``(P, iterations, change,
    finite)``: the last finite iterate, the iterations run, its relative change, whether all were finite.
    """
    g, A, B, Q = lqr.gamma, lqr.A, lqr.B, lqr.Q
    P, change, it = Q.clone(), math.inf, 0
    for it in range(1, max_iter + 1):
        P_new = Q + g * A.mT @ P @ (A - B @ riccati_gain(lqr, P))
        P_new = (P_new + P_new.mT) / 2
        diff = float(torch.linalg.matrix_norm(P_new - P))
        new_change = 0.0 if diff == 0 else diff / float(torch.linalg.matrix_norm(P_new))
        if not (math.isfinite(new_change) and bool(torch.isfinite(P_new).all())):
            return P, it, change, False
        P, change = P_new, new_change
        if change <= rtol:
            break
    return P, it, change, True


def optimal_gain(lqr, solver="riccati", return_value_matrix=False, rtol=None, max_iter=5000):
    """The optimal gain ``K*`` (m x n) of the discounted LQR.

    Parameters
    ----------
    lqr : LQR
    solver : {"riccati", "value_iteration"}
        ``"riccati"``: ``scipy.linalg.solve_discrete_are`` on the ``sqrt(gamma)``-scaled system (Laub 1979),
        polished by up to four Newton-Kleinman/Hewer steps (:func:`polish`), accepted if its residual is
        below :func:`residual_tolerance` and its gain stabilizing; ``"value_iteration"``: :func:`value_iteration`.
    return_value_matrix : bool
        Also return the Riccati solution ``P*``.
    rtol, max_iter : optional
        Stopping test and iteration cap of ``solver="value_iteration"`` (see :func:`value_iteration`).

    Raises
    ------
    NoStabilizingGainError
        If no gamma-stabilizing gain exists (a mode no gain can move, judged relative to the data's scale)
        or the Riccati equation has no stabilizing solution.
    RiccatiAccuracyError
        If the answer fails its accuracy checks even after polishing (about the solver, not the system).
    LQRInputError
        For an unknown ``solver``.
    """
    if solver == "riccati":
        P = riccati_solution(lqr)
        P, res = polish(lqr, P)
        tol = residual_tolerance(lqr)
        if not res < tol:
            raise RiccatiAccuracyError(
                f"solve_discrete_are returned P with scale-relative Riccati residual {res:.3g} even after "
                f"Newton-Kleinman polishing, expected < {tol:.3g}; the problem is too ill-conditioned "
                f"for float arithmetic (this does not mean that no stabilizing gain exists); {_rescaling_advice(lqr)}"
            )
        _check_stabilizing_solution(lqr, P, "solve_discrete_are")
    elif solver == "value_iteration":
        P = value_iteration(lqr, rtol=rtol, max_iter=max_iter)
    else:
        raise LQRInputError(f"solver must be 'riccati' or 'value_iteration', got {solver!r}")
    K = riccati_gain(lqr, P)
    conditioning.check_optimal_gain(lqr, K, P)  # issue 16 hook: K*'s forward error, which the residual cannot judge
    return (K, P) if return_value_matrix else K
