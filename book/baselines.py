"""The baselines of the chapter "Beyond state feedback" and ``bench/structured_gains.py`` (not part of lqrlib).

:func:`minimize` runs a ``scipy.optimize.minimize`` method on lqrlib's cost
and gradient in ``theta`` (and Hessian-vector products for trust-ncg and
Newton-CG), stopped by lqrlib's scale-free test, so a comparison with
:func:`lqrlib.run` is like for like. :func:`classical_update` and
:func:`classical_iteration` are the classical output-feedback iteration from
coupled Lyapunov equations solved by scipy: an independent check of
:class:`lqrlib.OutputFeedback`'s unit Gauss-Newton step.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg
import scipy.optimize
import torch

from lqrlib import History, OutputFeedback, relative_gradient
from lqrlib._validation import check_positive_float, check_positive_int
from lqrlib.errors import LQRInputError, NotStabilizingError, not_stabilizing_message
from lqrlib.linalg import vec
from lqrlib.optimizers import _start

__all__ = ["classical_iteration", "classical_update", "minimize"]


def _np(x):
    return x.detach().cpu().to(torch.float64).numpy()


def _at_or_none(policy, lqr, theta):
    try:
        return policy.at(lqr, theta)
    except NotStabilizingError:
        return None


def _check_common(grad_tol, max_iter):
    return check_positive_float(grad_tol, "grad_tol"), check_positive_int(max_iter, "max_iter", minimum=0)


def _history(rule, policy, rec, converged, reason, step=None):
    """A :class:`lqrlib.History` from the recorded theta, cost, |grad|, relative gradient, evaluations, time."""
    thetas = np.array(rec["theta"])
    gains = np.stack([_np(policy.gain(torch.as_tensor(t))) for t in thetas])
    return History(rule=rule, thetas=thetas, gains=gains, cost=np.array(rec["cost"]), grad_norm=np.array(rec["grad"]),
                   relative_grad=np.array(rec["rel"]), evaluations=np.array(rec["evals"]), time=np.array(rec["time"]),
                   converged=converged, reason=reason, step=step)


def _record(rec, pt, evals, t0):
    for key, val in (("theta", _np(pt.theta)), ("cost", float(pt.cost)), ("grad", float(pt.grad.norm())),
                     ("rel", relative_gradient(pt)), ("evals", evals), ("time", time.perf_counter() - t0)):
        rec[key].append(val)


def classical_update(lqr, C, F):
    """One classical output-feedback step, from coupled Lyapunov equations solved by scipy.

    Levine and Athans (1970), Anderson and Moore (1971), Moerder and Calise
    (1985), discounted discrete-time form: with ``Acl = A - B F C``,
    ``P = Q + C'F'RFC + gamma Acl' P Acl``, ``Sigma = Sigma_eff + gamma Acl Sigma Acl'``,
    ``F+ = gamma (R + gamma B'PB)^{-1} B'PA Sigma C' (C Sigma C')^{-1}``
    (``E Sigma C' = 0`` solved for ``F`` with ``P`` and ``Sigma`` frozen).
    ``scipy.linalg.solve_discrete_lyapunov`` only, none of lqrlib's solvers.

    Returns
    -------
    numpy.ndarray, shape (m, q)

    Raises
    ------
    NotStabilizingError
        If ``F C`` is not gamma-stabilizing.
    """
    A, B, Q, R = (_np(x) for x in (lqr.A, lqr.B, lqr.Q, lqr.R))
    g = lqr.gamma
    S_eff = _np(lqr.Sigma0) + g / (1 - g) * _np(lqr.Sigma_w)
    C, F = np.asarray(C, dtype=float), np.asarray(F, dtype=float)
    if C.ndim != 2 or C.shape[1] != A.shape[0] or F.shape != (B.shape[1], C.shape[0]):
        raise LQRInputError(f"C must be (q, {A.shape[0]}) and F ({B.shape[1]}, q), got C {C.shape} and F {F.shape}")
    K = F @ C
    if not lqr.is_stabilizing(K):
        raise NotStabilizingError(not_stabilizing_message("F C", lqr.discounted_radius(K)))
    Acl = np.sqrt(g) * (A - B @ K)
    P = scipy.linalg.solve_discrete_lyapunov(Acl.T, Q + K.T @ R @ K)
    Sigma = scipy.linalg.solve_discrete_lyapunov(Acl, S_eff)
    G = R + g * B.T @ P @ B
    X = np.linalg.solve(G, g * B.T @ P @ A @ Sigma @ C.T)
    return np.linalg.solve(C @ Sigma @ C.T, X.T).T


def classical_iteration(lqr, policy, theta0, grad_tol=1e-8, max_iter=100):
    """The classical iteration ``F+ = classical_update(F)`` (unit step, no line search) in ``theta = vec(F)``.

    The stopping test is :func:`lqrlib.run`'s (:func:`lqrlib.relative_gradient`,
    from lqrlib at each new point). Moerder and Calise's step length is
    Gauss-Newton with Armijo, ``lqrlib.run(..., "gauss_newton", policy=policy)``.

    Raises
    ------
    LQRInputError
        If ``policy`` is not an :class:`lqrlib.OutputFeedback`.
    """
    if not isinstance(policy, OutputFeedback):
        raise LQRInputError(f"the classical iteration needs an OutputFeedback policy, got {type(policy).__name__}")
    grad_tol, max_iter = _check_common(grad_tol, max_iter)
    t0 = time.perf_counter()
    pt = _start(lqr, policy, theta0)
    C = policy.C.numpy()
    rec = {k: [] for k in ("theta", "cost", "grad", "rel", "evals", "time")}
    converged, reason = False, "max_iter reached"
    for k in range(max_iter + 1):
        _record(rec, pt, k + 1, t0)
        if rec["rel"][-1] <= grad_tol:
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
    return _history("classical", policy, rec, converged, reason, step=np.ones(len(rec["cost"]) - 1))

_SCIPY_METHODS = ("BFGS", "trust-ncg", "Newton-CG", "L-BFGS-B")


def _scipy_options(method, max_iter):
    """scipy's options for ``method``: its own gradient test out of reach (:func:`minimize` stops)."""
    if method == "Newton-CG":
        return {"maxiter": max_iter, "xtol": 1e-30}
    options = {"maxiter": max_iter, "gtol": 1e-300}
    if method == "BFGS":
        options["norm"] = 2
    if method == "L-BFGS-B":  # no test on the relative decrease of J either (it stops near 1e-7)
        options["ftol"] = 0.0
    return options


def minimize(lqr, policy, theta0, method="BFGS", grad_tol=1e-8, max_iter=1000):
    """``scipy.optimize.minimize`` in ``theta`` on lqrlib's cost, gradient and Hessian-vector products.

    The objective returns ``J`` and ``grad_theta J`` from one evaluation
    (``jac=True``), and ``+inf`` outside the gamma-stabilizing set (the usual
    barrier: line searches and trust regions then shrink). ``hessp`` is
    :meth:`ThetaPoint.hvp` for the methods that take it. The stopping test is
    the one of :func:`run` (:func:`relative_gradient` ``<= grad_tol``), applied
    in the callback (which stops scipy by ``StopIteration``); scipy's own
    ``gtol`` is set out of reach, so scipy stops earlier only by its own
    failure tests (e.g. a line search that finds no decrease).

    Returns
    -------
    lqrlib.History
        One entry per scipy iteration (from its callback); ``evaluations``
        counts objective calls.
    """
    if method not in _SCIPY_METHODS:
        raise LQRInputError(f"method must be one of {_SCIPY_METHODS}, got {method!r}")
    grad_tol, max_iter = _check_common(grad_tol, max_iter)
    t0 = time.perf_counter()
    pt0 = _start(lqr, policy, theta0)
    done = {"converged": relative_gradient(pt0) <= grad_tol}
    cache = {}
    count = {"f": 0, "hvp": 0}

    def point(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = _at_or_none(policy, lqr, torch.as_tensor(x, dtype=lqr.dtype, device=lqr.device))
        return cache[key]

    def fun(x):
        count["f"] += 1
        p = point(x)
        if p is None:
            return math.inf, np.zeros_like(x)
        return float(p.cost), _np(p.grad)

    def hessp(x, v):
        count["hvp"] += 1
        return _np(point(x).hvp(torch.as_tensor(v, dtype=lqr.dtype, device=lqr.device)))

    rec = {k: [] for k in ("theta", "cost", "grad", "rel", "evals", "time")}
    _record(rec, pt0, 1, t0)

    def callback(x, *args):
        p = point(x)
        _record(rec, p, count["f"], t0)
        if rec["rel"][-1] <= grad_tol:
            done["converged"] = True
            raise StopIteration

    options = _scipy_options(method, 0 if done["converged"] else max_iter)
    kwargs = {"hessp": hessp} if method in ("trust-ncg", "Newton-CG") else {}
    with np.errstate(invalid="ignore", over="ignore"):
        res = scipy.optimize.minimize(fun, _np(pt0.theta), jac=True, method=method, callback=callback,
                                      options=options, **kwargs)
    if not np.array_equal(rec["theta"][-1], res.x) and point(res.x) is not None:
        try:
            callback(res.x)
        except StopIteration:
            pass
    converged = bool(done["converged"])
    return _history(method, policy, rec, converged,
                    f"relative gradient <= {grad_tol:g}" if converged else str(res.message))
