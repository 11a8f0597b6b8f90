"""Policy-optimization rules, their line search and the loop that runs them (:func:`run`).

Directions ``d`` in ``theta`` (:mod:`lqrlib.policies`; full gain: ``theta = vec(K)``, ``E = R K - gamma B'P Acl``,
``G = R + gamma B'PB``), added (``theta + a d``), descending. ``gradient``: ``-grad J`` (Eq 16). ``natural``: the
gradient preconditioned by the Fisher proxy ``Sigma kron I`` (Fazel et al. 2018), ``-2 E`` in K. ``gauss_newton``:
``-H^{-1} grad J`` (H of Eq 19), ``-G^{-1} E`` in K; at unit step Hewer's (1971) policy iteration. ``newton``:
``-(H + gamma Lambda + delta I)^{-1} grad J`` (Eq 21), ``damping`` ``"diagonal"`` (delta doubled until Cholesky
succeeds), ``"eigen"`` (floored absolute eigenvalues; Nocedal & Wright 2006, Sec. 3.4) or ``"none"``.
``newton_cg``: Newton by truncated CG from Hessian-vector products, preconditioned by H. ``newton_gn``: the
unit Newton step, or the unit Gauss-Newton step where it is clearly better, else Gauss-Newton with the line
search. Every Armijo test is the cost-difference identity along the exact step ``a K(d)``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numpy as np
import torch

from ._validation import check_positive_float, check_positive_int
from .errors import LQRInputError, NotStabilizingError
from .linalg import unvec, vec
from .policies import FullGain, LinearPolicy, ThetaPoint, _check_stabilizable

__all__ = ["Armijo", "History", "armijo_step", "direction", "relative_gradient", "run"]

RULES, LINE_SEARCHES, DAMPINGS = (("gradient", "natural", "gauss_newton", "newton", "newton_cg", "newton_gn"),
                                   ("armijo", "fixed"), ("diagonal", "eigen", "none"))

#: First Armijo trial or fixed step of each rule when ``step_size`` is not given (the reconstruction's).
_DEFAULT_STEP = dict.fromkeys(RULES, 1.0) | {"gradient": 1e-2, "natural": 0.5}


def _choice(value, name, choices):
    if value not in choices:
        raise LQRInputError(f"{name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class Armijo:
    """Armijo backtracking parameters (the reconstruction's defaults).

    Parameters
    ----------
    c, shrink : float
        In (0, 1): accept when ``J(K + a D) - J(K) <= c a <grad J, D>``; the step factor after a rejected trial.
    tries : int
        Trials before the search gives up.
    slack : float
        Also accept a trial missing the bound by at most ``slack |J(K)|`` (0: the textbook test).

    Examples
    --------
    >>> from lqrlib import Armijo
    >>> Armijo(shrink=0.25).tries
    40
    """

    c: float = 1e-4
    shrink: float = 0.5
    tries: int = 40
    slack: float = 0.0

    def __post_init__(self):
        for name, value in (("c", self.c), ("shrink", self.shrink)):
            if not 0 < value < 1:
                raise LQRInputError(f"Armijo {name} must lie in (0, 1), got {value}")
        check_positive_int(self.tries, "Armijo tries")
        if not (math.isfinite(self.slack) and self.slack >= 0):
            raise LQRInputError(f"Armijo slack must be a finite number >= 0, got {self.slack}")


@dataclass
class History:
    """What one run did, per iterate (index 0: the start; numpy arrays).

    Attributes
    ----------
    rule, reason, converged, line_search, damping : str or bool
        The rule (or baseline), why it stopped, whether a stopping test passed, ``"armijo"``, ``"fixed"``
        or ``"none"``, and Newton's damping (``"none"`` for other rules).
    thetas, gains, cost, grad_norm, relative_grad, evaluations, time : numpy.ndarray
        Parameters ``(k+1, p)``, gains ``(k+1, m, n)``, ``J``, ``|grad_theta J|_2``, :func:`relative_gradient`,
        closed-loop evaluations (or objective calls) and wall seconds (diagnostics excluded) so far.
    error, lambda_share, min_eig, step, shift, negative_curvature : numpy.ndarray or None
        ``|K - K*|_F``, ``gamma |Lambda_theta|_F / |Hess_theta|_F``, the smallest eigenvalue of ``Hess_theta``
        (NaN if unknown); per update k -> k+1 (NaN / False at the last): step, Newton's shift, CG's negative curvature.

    Examples
    --------
    >>> from lqrlib import run, systems
    >>> h = run(systems.pendulum(), [[20.0, 10.0]], "gauss_newton",
    ...         max_iter=3, grad_tol=None)
    >>> h.iterations, h.gains.shape, type(h.cost).__name__
    (3, (4, 1, 2), 'ndarray')
    """

    rule: str
    thetas: np.ndarray
    gains: np.ndarray
    cost: np.ndarray
    grad_norm: np.ndarray
    relative_grad: np.ndarray
    evaluations: np.ndarray
    time: np.ndarray
    converged: bool
    reason: str
    line_search: str = "none"
    damping: str = "none"
    error: np.ndarray | None = None
    step: np.ndarray | None = None
    shift: np.ndarray | None = None
    negative_curvature: np.ndarray | None = None
    lambda_share: np.ndarray | None = None
    min_eig: np.ndarray | None = None

    def __post_init__(self):  # pad per-update arrays to one entry per iterate; absent ones are NaN / False
        count = len(self.cost)
        for f in fields(self)[12:]:
            x = [] if getattr(self, f.name) is None else list(getattr(self, f.name))
            fill = False if f.name == "negative_curvature" else math.nan
            setattr(self, f.name, np.asarray(x + [fill] * (count - len(x))))

    iterations = property(lambda self: len(self.cost) - 1, doc="Number of updates taken.")
    theta = property(lambda self: self.thetas[-1], doc="The final parameters.")
    K = property(lambda self: self.gains[-1], doc="The final gain.")

    def __repr__(self):
        return (f"History(rule={self.rule!r}, iterations={self.iterations}, converged={self.converged}, "
                f"reason={self.reason!r}, cost={self.cost[-1]:.10g}, relative grad={self.relative_grad[-1]:.2g})")


def relative_gradient(pt):
    """The scale-free stationarity measure ``|grad J| max(|theta|, 1) / J`` (Dennis and Schnabel 1983, Sec. 7.2).

    Invariant under ``(Q, R, Sigma0, Sigma_w) -> c (Q, R, Sigma0, Sigma_w)`` and the start; :func:`run`'s ``grad_tol``.

    Parameters
    ----------
    pt : PolicyPoint or ThetaPoint
        From :meth:`lqrlib.LQR.at` (``theta = vec(K)``) or :meth:`lqrlib.LinearPolicy.at`.

    Examples
    --------
    >>> from lqrlib import relative_gradient, systems
    >>> lqr = systems.pendulum()
    >>> relative_gradient(lqr.at(lqr.optimal_gain())) < 1e-10
    True
    """
    x = pt.theta if isinstance(pt, ThetaPoint) else pt.K
    return float(pt.grad.norm()) * max(float(x.norm()), 1.0) / abs(float(pt.cost))


def _damped_solve(H, g, damping):
    """The Newton step ``d`` for a possibly indefinite ``H`` (``damping`` rule) and the shift used."""
    if damping == "none":
        return -torch.linalg.solve(H, g), 0.0
    if damping == "eigen":
        lam, U = torch.linalg.eigh(H)
        lam_mod = lam.abs().clamp_min(1e-8 * float(lam.abs().max()))
        return -U @ ((U.mT @ g) / lam_mod), float((lam_mod - lam).max())
    eye = torch.eye(H.shape[0], dtype=H.dtype, device=H.device)
    delta, base = 0.0, 1e-10 * float(H.abs().max())
    for _ in range(200):
        L, info = torch.linalg.cholesky_ex(H + delta * eye)
        if int(info) == 0:
            return -torch.cholesky_solve(g.unsqueeze(-1), L).squeeze(-1), delta
        delta = max(2 * delta, base)
    raise LQRInputError("diagonal damping did not make the Hessian positive definite in 200 doublings")


def _truncated_cg(hvp, g, max_iter, precondition=None, rel=math.inf):
    """Truncated CG on ``Hess d = -g``, preconditioned by ``precondition(r) = M^{-1} r`` (Nocedal & Wright 2006,
    Algs. 7.1, 5.3), to residual ``min(0.5, sqrt|g|, sqrt(rel)) |g|`` (``rel``: the relative gradient).

    Returns ``(d, negative curvature met)``; on negative curvature ``d`` is the iterate so far (first:
    ``-M^{-1} g``)."""
    gn = float(g.norm())
    eta = min(0.5, math.sqrt(gn), math.sqrt(rel)) * gn
    M = precondition or (lambda r: r)
    d, r = torch.zeros_like(g), g.clone()
    z = M(r)
    p, rz = -z, float(r @ z)
    for k in range(max_iter):
        Hp = hvp(p)
        curv = float(p @ Hp)
        if curv <= 0:
            return (-z if k == 0 else d), True
        alpha = rz / curv
        d, r = d + alpha * p, r + alpha * Hp
        if float(r.norm()) <= eta:
            break
        z = M(r)
        rz, rz_old = float(r @ z), rz
        p = -z + (rz / rz_old) * p
    return d, False


def _direction(tp, rule, damping):
    """``(d, shift, negative curvature)`` of ``rule`` at the :class:`ThetaPoint` ``tp``."""
    simple = {"gradient": lambda: -tp.grad, "natural": tp.natural_direction, "gauss_newton": tp.gauss_newton_direction}
    if rule in simple:  # the rules without a Hessian
        return simple[rule](), 0.0, False
    if rule in ("newton", "newton_gn"):
        return (*_damped_solve(tp.hessian, tp.grad, damping), False)
    d, negative = _truncated_cg(tp.hvp, tp.grad, 2 * tp.grad.numel(), tp.gauss_newton_solve, relative_gradient(tp))
    return d, 0.0, negative


def direction(pt, rule, damping="diagonal"):
    """The descent direction of ``rule`` at a point (added: ``next = current + step * direction``).

    Parameters
    ----------
    pt : PolicyPoint or ThetaPoint
        From :meth:`lqrlib.LQR.at` (the direction is ``(m, n)``) or :meth:`lqrlib.LinearPolicy.at` (length ``p``).
    rule, damping : str
        ``gradient``, ``natural``, ``gauss_newton``, ``newton`` or ``newton_cg`` (see :func:`run`); Newton's
        rule for an indefinite Hessian, ``"diagonal"``, ``"eigen"`` or ``"none"``.

    Examples
    --------
    >>> from lqrlib import direction, systems
    >>> pt = systems.pendulum().at([[20.0, 10.0]])
    >>> D = direction(pt, "natural")
    >>> bool((D == -2 * pt.E).all()), tuple(D.shape)
    (True, (1, 2))
    """
    _choice(rule, "rule", RULES[:-1])
    _choice(damping, "damping", DAMPINGS)
    if isinstance(pt, ThetaPoint):
        return _direction(pt, rule, damping)[0]
    return unvec(_direction(ThetaPoint(FullGain(pt.lqr.m, pt.lqr.n), pt, vec(pt.K)), rule, damping)[0], *pt.K.shape)


def _point_or_none(lqr, K):
    """``lqr.at(K)``, or None when ``K`` is not finite and gamma-stabilizing (one eigenvalue computation)."""
    try:
        return lqr.at(K) if bool(torch.isfinite(K.detach()).all()) else None
    except NotStabilizingError:
        return None


def armijo_step(lqr, pt, D, initial, params=Armijo()):
    """Backtracking along ``D``: the first ``a = initial shrink^i`` with a gamma-stabilizing gain that passes Armijo.

    ``J(K + a D) - J(K) <= c a <grad J, D> (+ slack |J(K)|)``, the difference by the identity along the exact
    step ``a D``, not two rounded costs (near K* the decrease is below the rounding of ``J``). Returns ``(step,
    point)``, or ``(None, None)`` when no trial passed or ``D`` is not a descent direction.

    Parameters
    ----------
    lqr, pt : LQR, PolicyPoint
        The system and the current point ``lqr.at(K)``.
    D, initial, params : torch.Tensor (m, n), float, Armijo
        The direction, the first trial step and the line-search parameters.

    Examples
    --------
    >>> from lqrlib import armijo_step, systems
    >>> lqr = systems.pendulum()
    >>> pt = lqr.at([[20.0, 10.0]])
    >>> a, new = armijo_step(lqr, pt, -pt.grad, 1e-2)
    >>> bool(new.cost < pt.cost)
    True
    """
    slope = float((pt.grad * D).sum())
    if not slope < 0:
        return None, None
    allowance = params.slack * abs(float(pt.cost)) if params.slack else 0.0
    a = initial
    for _ in range(params.tries):
        new = _point_or_none(lqr, pt.K + a * D)
        if new is not None and _identity(pt, new, a * D) <= params.c * a * slope + allowance:
            return a, new
        a *= params.shrink
    return None, None


def _identity(pt, new, D):
    """``J(new) - J(pt)`` by the identity of :meth:`lqrlib.PolicyPoint.cost_difference` along the exact step ``D``,
    not ``new.K - pt.K``: its rounding (off a class ``K = F C``) meets ``E Sigma``, nonzero at a structured optimum."""
    DE = D.mT @ pt.E
    return float((new.Sigma * (DE + DE.mT + D.mT @ pt.G @ D)).sum())


def _better_unit_step(lqr, tp, d_newton, d_gn, c):
    """``(d, point)`` of the unit Newton or Gauss-Newton step passing Armijo, or None: Gauss-Newton only if both
    pass and the identity ranks it lower by more than a margin (``1e-3`` of Newton's decrease ``+ 64 eps |J|``)."""
    passed = []
    for d in (d_newton, d_gn):
        slope = float(tp.grad @ d)
        D = tp.policy.gain(d)
        new = _point_or_none(lqr, tp.K + D) if slope < 0 else None
        diff = math.inf if new is None else _identity(tp.point, new, D)
        passed.append((diff, d, new) if diff <= c * slope else None)
    newton, gn = passed
    margin = newton and 1e-3 * abs(newton[0]) + 64 * torch.finfo(tp.K.dtype).eps * abs(float(tp.cost))
    return newton[1:] if newton is not None and (gn is None or gn[0] >= newton[0] - margin) else gn and gn[1:]


def _start(lqr, policy, start):
    name = "K0" if isinstance(policy, FullGain) else "theta0"
    t = policy.theta(start, policy.check(lqr), name)
    try:
        return policy.at(lqr, t)
    except NotStabilizingError as err:
        if not isinstance(policy, FullGain):
            _check_stabilizable(lqr, policy)  # says so if no gain of the class can stabilize
        raise NotStabilizingError(f"{name} is not gamma-stabilizing: {err}") from None


def _hessian_diagnostics(tp):
    H, lam = tp.hessian, tp.policy.pullback_matrix(tp.point.transition_term)
    share = tp.point.lqr.gamma * float(torch.linalg.matrix_norm(lam)) / float(torch.linalg.matrix_norm(H))
    return share, float(torch.linalg.eigvalsh(H)[0])


def _update(lqr, tp, d, rule, line_search, a0, armijo):
    """``(new ThetaPoint or None, step, evaluations)`` along ``d``; ``K(theta + a d) = K + a K(d)``."""
    if rule == "newton_gn":  # the better passing unit step, else Gauss-Newton with the line search
        d_gn = tp.gauss_newton_direction()
        best = _better_unit_step(lqr, tp, d, d_gn, armijo.c)
        if best is not None:
            return ThetaPoint(tp.policy, best[1], tp.theta + best[0]), 1.0, 2
        new, a, used = _update(lqr, tp, d_gn, "gauss_newton", line_search, a0, armijo)
        return new, a, used + 2
    D = tp.policy.gain(d)  # trials at K + a K(d), the identity along the exact a K(d)
    if line_search == "fixed":
        new, a = _point_or_none(lqr, tp.K + a0 * D), a0
    else:
        a, new = armijo_step(lqr, tp.point, D, a0, armijo)
    if new is None:
        return None, None, 1 if line_search == "fixed" else armijo.tries
    return ThetaPoint(tp.policy, new, tp.theta + a * d), a, 1 + round(math.log(a / a0) / math.log(armijo.shrink))


def _check_run(lqr, rule, policy, line_search, step_size, damping, grad_tol, tol, K_star, max_iter, armijo):
    for args in ((rule, "rule", RULES), (line_search, "line_search", LINE_SEARCHES), (damping, "damping", DAMPINGS)):
        _choice(*args)
    for value, name, kind in ((policy, "policy", LinearPolicy), (armijo, "armijo", Armijo)):
        if value is not None and not isinstance(value, kind):
            raise LQRInputError(f"{name} must be an lqrlib.{kind.__name__}, got {type(value).__name__}")
    max_iter = check_positive_int(max_iter, "max_iter", minimum=0)
    grad_tol, tol = (x if x is None else check_positive_float(x, s) for x, s in ((grad_tol, "grad_tol"), (tol, "tol")))
    a0 = _DEFAULT_STEP[rule] if step_size is None else check_positive_float(step_size, "step_size")
    K_star = lqr.optimal_gain() if K_star is None and tol is not None else K_star
    return a0, grad_tol, tol, None if K_star is None else lqr.as_gain(K_star, "K_star").detach(), max_iter


def run(lqr, start, rule, policy=None, line_search="armijo", step_size=None, damping="diagonal", grad_tol=1e-8,
        tol=None, K_star=None, max_iter=100, armijo=Armijo(), diagnostics=False):
    """Run one rule from ``start`` in the parameters of ``policy`` (the full gain by default): a :class:`History`.

    Stops at the first test that passes, ``|K - K*|_F < tol`` or ``relative_gradient <= grad_tol``,
    or after ``max_iter`` updates, or when a step fails (``History.reason`` says which).

    Parameters
    ----------
    lqr, start : LQR, array_like
        The system; a gamma-stabilizing ``K0`` (``(m, n)`` or ``vec(K0)``) for the full gain, else ``theta0``.
    rule : str
        A rule of :mod:`lqrlib.optimizers`: ``gradient``, ``natural``, ``gauss_newton``, ``newton``, ...
    policy : LinearPolicy, optional
        The parametrization; :class:`FullGain` (state feedback) by default.
    line_search, step_size : {"armijo", "fixed"}, float, optional
        :func:`armijo_step` (stabilizing trials only) or a constant step; the first Armijo trial or the fixed
        step, by default 1e-2 (gradient), 0.5 (natural), 1.
    damping : {"diagonal", "eigen", "none"}
        Newton's rule for an indefinite Hessian.
    grad_tol, tol : float or None
        Tolerances on :func:`relative_gradient` and on ``|K - K*|_F`` (None: no such test).
    K_star : array_like, optional
        The optimum for ``History.error``; :meth:`LQR.optimal_gain` when ``tol`` is given without it.
    max_iter, armijo : int, Armijo
        Largest number of updates (0 returns the start only); the line-search parameters.
    diagnostics : bool
        Record the Hessian's Lambda share and smallest eigenvalue for every rule (always for Newton's; untimed).

    Raises
    ------
    NotStabilizingError
        If the start is not gamma-stabilizing (``NoStabilizingGainError``: no gain of the class is).
    LQRInputError
        For an unknown rule, line search or damping, or out-of-range tolerances.

    Examples
    --------
    Hewer's policy iteration is unit-step Gauss-Newton:

    >>> from lqrlib import run, systems
    >>> h = run(systems.pendulum(), [[20.0, 10.0]], "gauss_newton",
    ...         line_search="fixed", step_size=1.0, grad_tol=None, tol=1e-10)
    >>> h.converged, bool(h.error[-1] < 1e-10)
    (True, True)
    """
    a0, grad_tol, tol, K_star, max_iter = _check_run(
        lqr, rule, policy, line_search, step_size, damping, grad_tol, tol, K_star, max_iter, armijo)
    policy = FullGain(lqr.m, lqr.n) if policy is None else policy
    t0, untimed = time.perf_counter(), 0.0
    tp = _start(lqr, policy, start)
    rec = {k: [] for k in ("thetas", "gains", "cost", "grad_norm", "relative_grad", "evaluations", "time", "error",
                           "step", "shift", "negative_curvature", "lambda_share", "min_eig")}
    evals, converged, reason, newton = 1, False, "max_iter reached", rule in ("newton", "newton_gn")
    for k in range(max_iter + 1):
        J, g = float(tp.cost), tp.grad  # timed: every rule needs them
        elapsed, u0 = time.perf_counter() - t0 - untimed, time.perf_counter()
        err = math.nan if K_star is None else float(torch.linalg.matrix_norm(tp.K.detach() - K_star))
        rel = relative_gradient(tp)
        for key, val in zip(rec, (tp.theta.detach().cpu().numpy(), tp.K.detach().cpu().numpy(), J,
                                  float(g.norm()), rel, evals, elapsed, err)):
            rec[key].append(val)
        if not (math.isfinite(J) and math.isfinite(rel)):
            raise NotStabilizingError(f"non-finite cost or gradient at iteration {k}")
        if tol is not None and err < tol:
            converged, reason = True, f"|K - K*|_F < {tol:g}"
        elif grad_tol is not None and rel <= grad_tol:
            converged, reason = True, f"relative gradient <= {grad_tol:g}"
        untimed += time.perf_counter() - u0
        if not converged and k < max_iter:
            d, shift, negative = _direction(tp, rule, damping)
        u0 = time.perf_counter()  # diagnostics after the direction: Newton's Hessian is cached (and timed)
        for key, val in zip(("lambda_share", "min_eig"),
                            _hessian_diagnostics(tp) if diagnostics or newton else (math.nan, math.nan)):
            rec[key].append(val)
        untimed += time.perf_counter() - u0
        if converged or k == max_iter:
            break
        new, a, used = _update(lqr, tp, d, rule, line_search, a0, armijo)
        evals += used
        if new is None:
            reason = ("fixed step left the gamma-stabilizing set" if line_search == "fixed"
                      else "line search found no acceptable step")
            break
        for key, val in (("step", a), ("shift", shift), ("negative_curvature", negative)):
            rec[key].append(val)
        tp = new
    return History(rule=rule, line_search=line_search, damping=damping if newton else "none",
                   converged=converged, reason=reason, **{k: np.array(v) for k, v in rec.items()})
