"""The scipy baselines of the chapter "Beyond state feedback" and ``bench/structured_gains.py`` (not part of lqrlib).

:func:`minimize` runs a ``scipy.optimize.minimize`` method on lqrlib's cost
and gradient in ``theta`` (and Hessian-vector products for trust-ncg and
Newton-CG), stopped by lqrlib's scale-free test, so a comparison with
:func:`lqrlib.policies.run` is like for like.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.optimize
import torch

from lqrlib.errors import LQRInputError
from lqrlib.policies import PolicyHistory, _at_or_none, _check_common, _np, _start, relative_gradient

__all__ = ["minimize"]

_SCIPY_METHODS = ("BFGS", "trust-ncg", "Newton-CG", "L-BFGS-B")


def _scipy_options(method, max_iter):
    """scipy's options for ``method``: its own gradient test out of reach (:func:`minimize` stops)."""
    if method == "Newton-CG":
        return {"maxiter": max_iter, "xtol": 1e-30}
    options = {"maxiter": max_iter, "gtol": 1e-300}
    if method == "BFGS":
        options["norm"] = 2
    return options


def minimize(lqr, policy, theta0, method="BFGS", grad_tol=1e-8, max_iter=1000):
    """``scipy.optimize.minimize`` in ``theta`` on lqrlib's cost, gradient and Hessian-vector products.

    The objective returns ``J`` and ``grad_theta J`` from one evaluation
    (``jac=True``), and ``+inf`` outside the gamma-stabilizing set (the usual
    barrier: line searches and trust regions then shrink). ``hessp`` is
    :meth:`PolicyAt.hvp` for the methods that take it. The stopping test is
    the one of :func:`run` (:func:`relative_gradient` ``<= grad_tol``), applied
    in the callback (which stops scipy by ``StopIteration``); scipy's own
    ``gtol`` is set out of reach, so scipy stops earlier only by its own
    failure tests (e.g. a line search that finds no decrease).

    Returns
    -------
    PolicyHistory
        One entry per scipy iteration (from its callback); ``extra["result"]``
        is the ``OptimizeResult``, ``evaluations`` counts objective calls.
    """
    if method not in _SCIPY_METHODS:
        raise LQRInputError(f"method must be one of {_SCIPY_METHODS}, got {method!r}")
    grad_tol, max_iter = _check_common(grad_tol, max_iter)
    t0 = time.perf_counter()
    pt0 = _start(lqr, policy, theta0)
    g0 = float(pt0.grad.norm())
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

    rec = {"theta": [_np(pt0.theta)], "cost": [float(pt0.cost)], "grad": [g0], "evals": [1],
           "time": [time.perf_counter() - t0]}

    def callback(x, *args):
        p = point(x)
        rec["theta"].append(x.copy())
        rec["cost"].append(float(p.cost))
        rec["grad"].append(float(p.grad.norm()))
        rec["evals"].append(count["f"])
        rec["time"].append(time.perf_counter() - t0)
        if relative_gradient(p) <= grad_tol:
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
    gn = np.array(rec["grad"])
    converged = bool(done["converged"])
    return PolicyHistory(
        rule=method, thetas=np.array(rec["theta"]), cost=np.array(rec["cost"]), grad_norm=gn,
        step=np.full(len(gn), math.nan), evaluations=np.array(rec["evals"]), time=np.array(rec["time"]),
        converged=converged, reason=f"relative gradient <= {grad_tol:g}" if converged else str(res.message),
        extra={"result": res, "hvps": count["hvp"]},
    )
