"""Policy-optimization rules for the discounted LQR and the loop that runs them.

Rules (the update direction ``D`` at a gain ``K``; ``E = R K - gamma B'P Acl``,
``G = R + gamma B'PB``):

================  =======================================================
rule              direction
================  =======================================================
``gradient``      ``D = -grad J`` (Eq 16)
``natural``       ``D = -2 E``: the gradient preconditioned by the Fisher
                  proxy ``Sigma kron I`` (Fazel et al. 2018)
``gauss_newton``  ``D = -H^{-1} grad J = -G^{-1} E`` with H of Eq 19
``newton``        ``D = -(H + gamma Lambda + damping)^{-1} grad J`` (Eq 21)
``newton_cg``     the same Newton system solved by conjugate gradients
                  with Hessian-vector products only (no mn x mn matrix)
================  =======================================================

Sign convention (the one used throughout lqrlib): a direction ``D`` is
*added*, ``K_next = K + a D``, and every function that returns a direction
returns a descent direction. Hewer's (1971) policy iteration
``K+ = gamma G^{-1} B'PA`` is unit-step Gauss-Newton,
``run(lqr, K0, "gauss_newton", line_search="fixed", step_size=1.0)``
(:func:`hewer_update` is its formula, kept as an independent check).

Each rule runs with a fixed step (the paper's protocol) or with Armijo
backtracking that rejects gains which are not gamma-stabilizing (the
published reconstruction's protocol, see the book). Newton needs a rule for an indefinite Hessian:
``diagonal`` damping (the reconstruction's: ``delta = max(2 delta, 1e-10 max|H|)``
from 0 until Cholesky succeeds) or ``eigen`` modification (eigenvalues replaced
by their absolute values, floored; Nocedal & Wright 2006, Sec. 3.4).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from ._validation import check_positive_float, check_positive_int
from .errors import LQRInputError, NotStabilizingError, not_stabilizing_message
from .linalg import unvec, vec
from .riccati import riccati_gain

__all__ = [
    "RULES",
    "LINE_SEARCHES",
    "DAMPINGS",
    "DEFAULT_INITIAL_STEP",
    "Armijo",
    "Direction",
    "History",
    "direction",
    "solve_direction",
    "damped_solve",
    "hewer_update",
    "armijo_step",
    "truncated_cg",
    "run",
]

RULES = ("gradient", "natural", "gauss_newton", "newton", "newton_cg")
LINE_SEARCHES = ("armijo", "fixed")
DAMPINGS = ("diagonal", "eigen", "none")

#: Initial (Armijo) or constant (fixed) step of each rule: the reconstruction's
#: 1e-2 / 0.5 / 1 / 1, and 1 for Newton-CG.
DEFAULT_INITIAL_STEP = {
    "gradient": 1e-2,
    "natural": 0.5,
    "gauss_newton": 1.0,
    "newton": 1.0,
    "newton_cg": 1.0,
}


@dataclass(frozen=True)
class Armijo:
    """Armijo backtracking parameters (the reconstruction's defaults).

    Attributes
    ----------
    c : float
        Sufficient-decrease constant in ``J(K + a D) <= J(K) + c a <grad J, D>``.
    shrink : float
        Factor applied to the step after a rejected trial.
    tries : int
        Number of trial steps before the search gives up.
    slack : float
        Relative allowance: a trial is also accepted when the decrease falls
        short of the Armijo bound by at most ``slack |J(K)|``. The default,
        0, is the textbook (and the reconstruction's) test. The search
        decides on ``J(K + a D) - J(K)`` computed as one quantity by the
        performance-difference identity (:meth:`lqrlib.PolicyPoint.cost_difference`),
        accurate relative to the difference itself, so no allowance for the
        rounding of two separate costs (``eps |J|``, about 2e-10 on the
        pendulum) is needed; a positive ``slack`` only loosens the test.
    """

    c: float = 1e-4
    shrink: float = 0.5
    tries: int = 40
    slack: float = 0.0

    def __post_init__(self):
        if not 0 < self.c < 1:
            raise LQRInputError(f"Armijo c must lie in (0, 1), got {self.c}")
        if not 0 < self.shrink < 1:
            raise LQRInputError(f"Armijo shrink must lie in (0, 1), got {self.shrink}")
        check_positive_int(self.tries, "Armijo tries")
        if not (math.isfinite(self.slack) and self.slack >= 0):
            raise LQRInputError(f"Armijo slack must be a finite number >= 0, got {self.slack}")


@dataclass
class History:
    """What one run of :func:`run` did, iterate by iterate (index 0 is the start).

    Arrays have one entry per iterate. ``step[k]`` (the step length) and
    ``damping[k]`` (the damping added to, or the largest eigenvalue shift of,
    Newton's Hessian) are what was used to go from iterate k to k+1 (NaN at
    the last iterate); ``negative_curvature[k]`` says whether Newton-CG met
    negative curvature there;
    ``lambda_share[k]`` (``gamma |Lambda|_F / |H + gamma Lambda|_F``) and
    ``min_eig[k]`` (smallest eigenvalue of the exact Hessian) are NaN where the
    Hessian was not computed (rules that never form it, unless
    ``diagnostics=True``). ``time[k]`` is the wall time spent by the algorithm
    up to iterate k; diagnostics are not counted.
    """

    rule: str
    line_search: str
    damping_rule: str
    gains: torch.Tensor
    cost: np.ndarray
    error: np.ndarray
    grad_norm: np.ndarray
    step: np.ndarray
    damping: np.ndarray
    negative_curvature: np.ndarray
    lambda_share: np.ndarray
    min_eig: np.ndarray
    time: np.ndarray
    converged: bool
    reason: str

    @property
    def iterations(self):
        """Number of updates taken."""
        return len(self.cost) - 1

    @property
    def K(self):
        """The final gain."""
        return self.gains[-1]

    def __repr__(self):
        return (
            f"History(rule={self.rule!r}, iterations={self.iterations}, converged={self.converged}, "
            f"reason={self.reason!r}, final error={self.error[-1]:.3g}, cost={self.cost[-1]:.6g})"
        )


def _check_choice(value, name, choices):
    if value not in choices:
        raise LQRInputError(f"{name} must be one of {choices}, got {value!r}")
    return value


def hewer_update(pt):
    """Hewer's policy-iteration step ``K+ = gamma (R + gamma B'PB)^{-1} B'PA`` at a point."""
    return riccati_gain(pt.lqr, pt.P)


def damped_solve(H, g, damping="diagonal"):
    """The Newton step ``d`` for a possibly indefinite Hessian ``H`` and gradient ``g``.

    Parameters
    ----------
    H : torch.Tensor
        Symmetric ``(p, p)`` matrix.
    g : torch.Tensor
        ``(p,)`` gradient.
    damping : {"diagonal", "eigen", "none"}
        ``"diagonal"``: solve ``(H + delta I) d = -g`` with ``delta`` doubled
        from ``1e-10 max|H_ij|`` (starting at 0) until Cholesky succeeds (the
        reconstruction's rule); ``"eigen"``: replace the eigenvalues of ``H`` by
        their absolute values, floored at ``1e-8 max|lambda|``; ``"none"``: the
        plain solve ``H d = -g``.

    Returns
    -------
    (d, delta) : (torch.Tensor, float)
        The step and the damping used (for ``"eigen"``, the largest
        eigenvalue shift).
    """
    _check_choice(damping, "damping", DAMPINGS)
    if damping == "none":
        return -torch.linalg.solve(H, g), 0.0
    if damping == "eigen":
        lam, U = torch.linalg.eigh(H)
        floor = 1e-8 * float(lam.abs().max())
        lam_mod = lam.abs().clamp_min(floor)
        d = -U @ ((U.mT @ g) / lam_mod)
        return d, float((lam_mod - lam).max())
    eye = torch.eye(H.shape[0], dtype=H.dtype, device=H.device)
    delta, base = 0.0, 1e-10 * float(H.abs().max())
    for _ in range(200):
        L, info = torch.linalg.cholesky_ex(H + delta * eye)
        if int(info) == 0:
            return -torch.cholesky_solve(g.unsqueeze(-1), L).squeeze(-1), delta
        delta = max(2 * delta, base)
    raise LQRInputError("diagonal damping did not make the Hessian positive definite in 200 doublings")


def truncated_cg(hvp, g, max_iter):
    """Truncated conjugate gradients on ``Hess d = -g`` with Hessian-vector products (lqrlib's one CG).

    Stops at a relative residual ``min(0.5, sqrt|g|) |g|`` (Nocedal & Wright
    2006, Alg. 7.1) or after ``max_iter`` products; on negative curvature
    returns the iterate so far (``-g`` at the first step), a descent
    direction either way. Serves Newton-CG in K (:func:`solve_direction`) and
    in theta (:func:`lqrlib.policies.run`).

    Parameters
    ----------
    hvp : callable
        ``v -> Hess v`` for vectors shaped like ``g``.
    g : torch.Tensor
        The gradient (a vector).
    max_iter : int
        Most Hessian-vector products.

    Returns
    -------
    (torch.Tensor, int, bool)
        The direction, the products used, and whether negative curvature was met.

    Examples
    --------
    >>> import torch
    >>> H = 2 * torch.eye(2, dtype=torch.float64)  # one product
    >>> g = torch.tensor([2.0, 4.0], dtype=torch.float64)
    >>> d, used, negative = truncated_cg(lambda v: H @ v, g, 2)
    >>> d.tolist(), used, negative
    ([-1.0, -2.0], 1, False)
    """
    gn = float(g.norm())
    eta = min(0.5, math.sqrt(gn)) * gn
    d, r, p = torch.zeros_like(g), g.clone(), -g
    for k in range(max_iter):
        Hp = hvp(p)
        curv = float(p @ Hp)
        if curv <= 0:
            return (-g if k == 0 else d), k + 1, True
        alpha = float(r @ r) / curv
        d = d + alpha * p
        r_new = r + alpha * Hp
        if float(r_new.norm()) <= eta:
            return d, k + 1, False
        p, r = -r_new + (float(r_new @ r_new) / float(r @ r)) * p, r_new
    return d, max_iter, False


@dataclass(frozen=True)
class Direction:
    """A descent direction and how it was obtained (see :func:`solve_direction`).

    Attributes
    ----------
    D : torch.Tensor
        The m x n direction, added: ``K_next = K + a D``.
    damping : float
        Newton only: the damping ``delta`` added to the Hessian (``"diagonal"``)
        or the largest eigenvalue shift (``"eigen"``); 0 otherwise.
    negative_curvature : bool
        Newton-CG only: whether conjugate gradients met negative curvature.
    """

    D: torch.Tensor
    damping: float = 0.0
    negative_curvature: bool = False


def solve_direction(pt, rule, damping="diagonal"):
    """The descent direction of ``rule`` at the point ``pt``, with its damping and curvature report.

    Returns
    -------
    Direction
    """
    s = pt.lqr
    if rule == "gradient":
        return Direction(-unvec(pt.grad, s.m, s.n))
    if rule == "natural":
        return Direction(-2 * pt.E)
    if rule == "gauss_newton":
        # (2 Sigma kron G)^{-1} vec(2 E Sigma) = vec(G^{-1} E): no mn x mn solve needed.
        return Direction(-torch.linalg.solve(pt.G, pt.E))
    if rule == "newton":
        d, delta = damped_solve(pt.hessian, pt.grad, damping)
        return Direction(unvec(d, s.m, s.n), damping=delta)
    if rule == "newton_cg":
        d, _, negative = truncated_cg(pt.hvp, pt.grad, pt.grad.numel())
        return Direction(unvec(d, s.m, s.n), negative_curvature=negative)
    raise LQRInputError(f"rule must be one of {RULES}, got {rule!r}")


def direction(pt, rule, damping="diagonal"):
    """The descent direction ``D`` (an m x n matrix) of ``rule`` at the point ``pt``: ``K_next = K + step * D``.

    :func:`solve_direction` also reports Newton's damping and Newton-CG's
    negative curvature.
    """
    return solve_direction(pt, rule, damping).D


def _point_if_stabilizing(lqr, K):
    """``lqr.at(K)``, or None when ``K`` is not finite and gamma-stabilizing.

    The point's own stability check decides, so a trial gain costs one
    eigenvalue computation, not two (``is_stabilizing`` and then ``at``).
    """
    if not bool(torch.isfinite(K.detach()).all()):
        return None
    try:
        return lqr.at(K)
    except NotStabilizingError:
        return None


def armijo_step(lqr, pt, D, initial, params=Armijo()):
    """Backtracking line search along ``D`` from the point ``pt``.

    Accepts the first trial step ``a = initial * shrink^i`` whose gain is
    gamma-stabilizing and satisfies ``J(K + a D) - J(K) <= c a <grad J, D>``
    (plus ``params.slack |J(K)|``, 0 by default, see :class:`Armijo`). The
    difference on the left is computed by the performance-difference
    identity, not as two separately rounded costs: near K* the decrease is
    below the rounding error of ``J`` itself, and comparing two costs would
    accept steps that do not decrease J, or reject steps that do.

    Returns
    -------
    (step, point) : (float, PolicyPoint) or (None, None)
        The accepted step and the point there; ``(None, None)`` when no trial
        was accepted or ``D`` is not a descent direction.
    """
    slope = float(pt.grad @ vec(D))
    if not slope < 0:
        return None, None
    allowance = params.slack * abs(float(pt.cost)) if params.slack else 0.0
    a = initial
    for _ in range(params.tries):
        new = _point_if_stabilizing(lqr, pt.K + a * D)
        if new is not None and float(pt.cost_difference(new)) <= params.c * a * slope + allowance:
            return a, new
        a *= params.shrink
    return None, None


def _hessian_diagnostics(pt):
    H = pt.hessian
    share = pt.lqr.gamma * float(torch.linalg.matrix_norm(pt.transition_term)) / float(
        torch.linalg.matrix_norm(H)
    )
    return share, float(torch.linalg.eigvalsh(H)[0])


class _Recorder:
    """Collects one run's iterates and builds its :class:`History`."""

    _KEYS = ("K", "cost", "error", "grad_norm", "time", "share", "min_eig", "step", "damping", "negative")

    def __init__(self, K_star):
        self.K_star = K_star
        self.rec = {k: [] for k in self._KEYS}

    def iterate(self, k, pt, elapsed):
        """Record iterate ``k``; return ``(error, grad norm)``."""
        cost, gnorm = float(pt.cost), float(pt.grad.norm())
        if not math.isfinite(cost) or not math.isfinite(gnorm):
            raise NotStabilizingError(f"non-finite cost or gradient at iteration {k}")
        err = float(torch.linalg.matrix_norm(pt.K - self.K_star)) if self.K_star is not None else math.nan
        for key, val in zip(("K", "cost", "error", "grad_norm", "time"),
                            (pt.K.detach().clone(), cost, err, gnorm, elapsed)):
            self.rec[key].append(val)
        return err, gnorm

    def diagnostics(self, share, lam_min):
        self.rec["share"].append(share)
        self.rec["min_eig"].append(lam_min)

    def update(self, a, d):
        """Record the step length and the direction's report for the update just taken."""
        self.rec["step"].append(a)
        self.rec["damping"].append(d.damping)
        self.rec["negative"].append(d.negative_curvature)

    def history(self, rule, line_search, damping, converged, reason):
        rec, count = self.rec, len(self.rec["cost"])

        def pad(xs, fill=math.nan):
            return np.array(xs[: count - 1] + [fill] * (count - min(len(xs), count - 1)))

        return History(
            rule=rule,
            line_search=line_search,
            damping_rule=damping if rule == "newton" else "none",
            gains=torch.stack(rec["K"]),
            cost=np.array(rec["cost"]),
            error=np.array(rec["error"]),
            grad_norm=np.array(rec["grad_norm"]),
            step=pad(rec["step"]),
            damping=pad(rec["damping"]),
            negative_curvature=pad(rec["negative"], False).astype(bool),
            lambda_share=np.array(rec["share"]),
            min_eig=np.array(rec["min_eig"]),
            time=np.array(rec["time"]),
            converged=converged,
            reason=reason,
        )


def _take_step(lqr, pt, D, line_search, a0, armijo):
    """The step length and the next point, or ``(None, reason)`` when no step is taken."""
    if line_search == "fixed":
        new = _point_if_stabilizing(lqr, pt.K + a0 * D)
        return (a0, new) if new is not None else (None, "fixed step left the gamma-stabilizing set")
    a, new = armijo_step(lqr, pt, D, a0, armijo)
    return (a, new) if a is not None else (None, "line search found no acceptable step")


def _check_run_inputs(lqr, K0, rule, line_search, step_size, K_star, tol, grad_tol, max_iter, damping):
    _check_choice(rule, "rule", RULES)
    _check_choice(line_search, "line_search", LINE_SEARCHES)
    _check_choice(damping, "damping", DAMPINGS)
    max_iter = check_positive_int(max_iter, "max_iter", minimum=0)
    tol = None if tol is None else check_positive_float(tol, "tol")
    grad_tol = None if grad_tol is None else check_positive_float(grad_tol, "grad_tol")
    a0 = DEFAULT_INITIAL_STEP[rule] if step_size is None else check_positive_float(step_size, "step_size")
    K = lqr.as_gain(K0, "K0")
    if not lqr.is_stabilizing(K):
        raise NotStabilizingError(not_stabilizing_message("K0", lqr.discounted_radius(K)))
    if K_star is None and tol is not None:
        K_star = lqr.optimal_gain()
    K_star = None if K_star is None else lqr.as_gain(K_star, "K_star")
    return K, a0, K_star, tol, grad_tol, max_iter


def run(
    lqr,
    K0,
    rule,
    line_search="armijo",
    step_size=None,
    K_star=None,
    tol=1e-8,
    grad_tol=None,
    max_iter=100,
    damping="diagonal",
    armijo=Armijo(),
    diagnostics=False,
):
    """Run one policy-optimization rule from ``K0`` and record its history.

    Parameters
    ----------
    lqr : LQR
        The system.
    K0 : array_like, shape (m, n) or (m*n,)
        Starting gain; must be gamma-stabilizing.
    rule : str
        One of :data:`RULES`.
    line_search : {"armijo", "fixed"}
        Armijo backtracking (stabilizing trial gains only) or a constant step.
    step_size : float, optional
        Initial Armijo step or the fixed step; :data:`DEFAULT_INITIAL_STEP` by default.
    K_star : array_like, optional
        The optimum, for ``|K - K*|_F``; computed with :meth:`LQR.optimal_gain`
        when ``tol`` is given and ``K_star`` is not.
    tol : float or None
        Stop once ``|K - K*|_F < tol``.
    grad_tol : float or None
        Stop once ``|grad J|_2 < grad_tol``.
    max_iter : int
        Largest number of updates (0 returns the start only).
    damping : {"diagonal", "eigen", "none"}
        Newton's rule for an indefinite Hessian.
    armijo : Armijo
        Line-search parameters.
    diagnostics : bool
        Compute the exact Hessian's Lambda share and smallest eigenvalue at
        every iterate, for every rule (not counted in ``time``).

    Returns
    -------
    History

    Raises
    ------
    NotStabilizingError
        If ``K0`` is not gamma-stabilizing.
    LQRInputError
        For an unknown rule, line search or damping, or a tolerance or
        iteration count out of range.

    Examples
    --------
    Hewer's policy iteration is unit-step Gauss-Newton:

    >>> from lqrlib import systems
    >>> lqr = systems.pendulum()
    >>> h = run(lqr, [[20.0, 10.0]], "gauss_newton",
    ...         line_search="fixed", step_size=1.0, tol=1e-10)
    >>> h.converged
    True
    """
    K, a0, K_star, tol, grad_tol, max_iter = _check_run_inputs(
        lqr, K0, rule, line_search, step_size, K_star, tol, grad_tol, max_iter, damping
    )
    rec = _Recorder(K_star)
    elapsed, t0 = 0.0, time.perf_counter()
    pt = lqr.at(K)
    converged, reason = False, "max_iter reached"
    for k in range(max_iter + 1):
        elapsed += time.perf_counter() - t0
        err, gnorm = rec.iterate(k, pt, elapsed)
        stop = k == max_iter
        if tol is not None and err < tol:
            converged, reason, stop = True, f"|K - K*|_F < {tol:g}", True
        elif grad_tol is not None and gnorm < grad_tol:
            converged, reason, stop = True, f"|grad J| < {grad_tol:g}", True
        if not stop:
            t0 = time.perf_counter()
            d = solve_direction(pt, rule, damping)
            elapsed += time.perf_counter() - t0
        # Diagnostics after the direction: Newton's Hessian is then cached and
        # already timed; for other rules the extra Hessian is not timed.
        rec.diagnostics(*(_hessian_diagnostics(pt) if diagnostics or rule == "newton" else (math.nan, math.nan)))
        if stop:
            break
        t0 = time.perf_counter()
        a, new = _take_step(lqr, pt, d.D, line_search, a0, armijo)
        if a is None:
            elapsed += time.perf_counter() - t0
            reason = new
            break
        rec.update(a, d)
        pt = new
    return rec.history(rule, line_search, damping, converged, reason)
