"""The book's experiment protocols, with their fixed seeds and sizes, as plain functions returning data.

Not part of lqrlib: the chapters (``import protocols``, their working
directory being ``book/``), the tests and ``bench/`` call these and plot or
tabulate the results. Each is named after what it does; the defaults are
the protocols of the paper and of the published reconstruction (defined in
the book's introduction), stated in each docstring. The reusable pieces
(starts, rule comparisons, timers) are in ``book/harness.py``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import torch

from harness import (
    compare_rules,
    draw_starts,
    fit_exponent,
    median_time,
    relative_error,
    shrink_to_stabilizing,
    stabilizing_draws,
)
from lqrlib import PolicyPoint, direction, run, systems
from lqrlib._validation import check_positive_float, check_positive_int
from lqrlib.backends import BACKENDS
from lqrlib.errors import LQRInputError, NoStabilizingGainError, RiccatiAccuracyError
from lqrlib.linalg import unvec, vec
from lqrlib.riccati import riccati_gain, riccati_map_iterates, riccati_solution

__all__ = [
    "ClosedFormsVsAutograd",
    "closed_forms_vs_autograd",
    "pendulum_four_rules",
    "random_gn_vs_newton",
    "HessianTiming",
    "hessian_assembly_timing",
    "ValueIterationVsScipy",
    "value_iteration_vs_scipy",
    "building_comparison",
    "SpreadSweep",
    "newton_spread_sweep",
    "reference_solvers",
    "hessian_peak_memory",
    "iteration_cost",
]


@dataclass
class ClosedFormsVsAutograd:
    """Relative errors of the closed forms against torch autograd (per backend).

    ``grad``, ``hessian``, ``gauss_newton_alone`` map a backend name to
    ``|closed form - autograd| / |autograd|``; the last one compares the
    Gauss-Newton matrix alone with the autograd Hessian (large away from the
    optimum). ``lambda_share_opt`` is ``gamma |Lambda| / |Hessian|`` at K* and
    ``grad_norm_opt`` is ``|grad J(K*)|``.
    """

    K: torch.Tensor
    grad: dict
    hessian: dict
    gauss_newton_alone: dict
    lambda_share_opt: float
    grad_norm_opt: float



def closed_forms_vs_autograd(n=3, m=2, seed=1, gain_seed=0, gain_scale=0.3):
    """The closed forms (both backends) versus torch autograd at one random gain.

    ``random_system(3, 2, seed 1)``; ``K = 0.3 randn(2, 3)`` from a generator
    seeded with 0 (the same stream as the global generator after
    ``torch.manual_seed(0)``), halved until gamma-stabilizing.
    """
    lqr = systems.random_system(n, m, seed)
    gen = torch.Generator().manual_seed(gain_seed)
    K = shrink_to_stabilizing(lqr, 0.0, gain_scale * torch.randn(m, n, generator=gen, dtype=torch.float64))
    theta = vec(K)

    def cost(th):
        return lqr.cost(unvec(th, m, n))

    g_ad = torch.autograd.functional.jacobian(cost, theta)
    H_ad = torch.autograd.functional.hessian(cost, theta)
    grad, hess, gn = {}, {}, {}
    for backend in BACKENDS:
        pt = PolicyPoint(lqr, K, backend)
        grad[backend] = relative_error(vec(pt.grad), g_ad)
        hess[backend] = relative_error(pt.hessian, H_ad)
        gn[backend] = relative_error(pt.gauss_newton, H_ad)
    opt = lqr.at(lqr.optimal_gain())
    share = lqr.gamma * float(torch.linalg.norm(opt.transition_term) / torch.linalg.norm(opt.hessian))
    return ClosedFormsVsAutograd(K, grad, hess, gn, share, float(opt.grad.norm()))



def pendulum_four_rules(starts=5, seed=3, scale=0.5, tol=1e-6, max_iter=3000,
                        rules=("gradient", "natural", "gauss_newton", "newton"), diagnostics=False):
    """The four rules on the pendulum, 5 starts ``K* + 0.5 randn(1, 2)`` (generator seed 3,
    redrawn until stabilizing), Armijo line search, tol 1e-6, at most 3000
    iterations, all four rules."""
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()
    K0s = draw_starts(lqr, K_star, starts, scale, seed)
    return compare_rules(lqr, K0s, rules, K_star, tol=tol, max_iter=max_iter, diagnostics=diagnostics)



def random_gn_vs_newton(n=8, m=3, seed=11, starts=10, start_seed=5, scale=0.12, tol=1e-8,
                        max_iter=200, max_draws=500):
    """Gauss-Newton against Newton on ``random_system(8, 3, seed 11)``, 10 starts ``K* + 0.12 randn(3, 8)``
    (generator seed 5, up to 500 redraws), tol 1e-8, at most 200 iterations,
    Gauss-Newton and Newton with Armijo. ``settings["lambda_share_at_starts"]``
    holds ``gamma |Lambda| / |Hessian|`` at each start."""
    lqr = systems.random_system(n, m, seed)
    K_star = lqr.optimal_gain()
    K0s = draw_starts(lqr, K_star, starts, scale, start_seed, max_draws)
    comp = compare_rules(lqr, K0s, ("gauss_newton", "newton"), K_star, tol=tol, max_iter=max_iter)
    shares = []
    for K0 in K0s:
        pt = lqr.at(K0)
        shares.append(lqr.gamma * float(torch.linalg.norm(pt.transition_term) / torch.linalg.norm(pt.hessian)))
    comp.settings["lambda_share_at_starts"] = np.array(shares)
    return comp



@dataclass
class HessianTiming:
    """Median seconds of one exact-Hessian assembly per size and backend.

    ``seconds[backend][i]`` belongs to ``sizes[i]`` (NaN where not measured:
    Kronecker beyond its memory bound, or no gain available); ``notes[n]``
    says why a size was skipped.
    literal form needs for its n^2 x n^2 matrix.
    """

    sizes: list
    m: int
    family: str
    seconds: dict
    notes: dict
    repeats: int

    def exponent(self, backend, last=None):
        """Fitted growth exponent over measured sizes (the last ``last`` of them)."""
        pairs = [(n, t) for n, t in zip(self.sizes, self.seconds[backend]) if math.isfinite(t)]
        if last:
            pairs = pairs[-last:]
        return fit_exponent(*zip(*pairs))



def _timing_gain(lqr):
    """K* if it is computable; else scipy's inaccurate DARE gain if that is
    still gamma-stabilizing (timing barely depends on the gain); else None."""
    try:
        return lqr.optimal_gain(), ""
    except (NoStabilizingGainError, RiccatiAccuracyError) as exc:
        note = f"K* not computable ({exc})"
    try:
        K = riccati_gain(lqr, riccati_solution(lqr))
    except (NoStabilizingGainError, RiccatiAccuracyError):  # scipy found no P at all (machine-dependent)
        return None, note + "; scipy's DARE found no solution"
    if lqr.is_stabilizing(K):
        return K, note + "; timed at scipy's inaccurate DARE gain, which is gamma-stabilizing"
    return None, note + "; scipy's DARE gain is not gamma-stabilizing, so nothing can be timed"



def hessian_assembly_timing(sizes=(8, 16, 24, 32, 48), m=1, backends=("kronecker", "structured"),
                            family="reconstruction", repeats=3, kronecker_max_n=64):
    """Time one exact-Hessian assembly (P, Sigma and the Hessian, from scratch) at K*.

    ``family="reconstruction"`` uses ``random_system(n, m, seed n)`` as the
    reconstruction did; its K* is not computable in float64 for the larger
    sizes (see :func:`lqrlib.systems.stable_random_system`), and those sizes
    are recorded in ``notes`` instead of timed. ``family="stable"`` uses
    ``stable_random_system(n, m, seed n)``. Each timing is the median of
    ``repeats`` runs after one warm-up.
    """
    if family not in ("reconstruction", "stable"):
        raise LQRInputError(f"family must be 'reconstruction' or 'stable', got {family!r}")
    make = systems.random_system if family == "reconstruction" else systems.stable_random_system
    seconds = {b: [] for b in backends}
    notes = {}
    for n in sizes:
        lqr = make(n, m, n)
        K, note = _timing_gain(lqr)
        if note:
            notes[n] = note
        if K is None:
            for b in backends:
                seconds[b].append(math.nan)
            continue
        for b in backends:
            if b == "kronecker" and n > kronecker_max_n:
                seconds[b].append(math.nan)
                continue
            seconds[b].append(
                median_time(lambda lqr=lqr, K=K, b=b: PolicyPoint(lqr, K, b).hessian, repeats, warmup=1)[0])
    return HessianTiming(list(sizes), m, family, seconds, notes, repeats)



@dataclass
class ValueIterationVsScipy:
    """The two references for K* on the reconstruction's ``random_system(n, m, seed n)``.

    Per size ``n`` (lists in the order of ``sizes``):

    ``vi_iterations``, ``vi_change``
        Iterations of the reconstruction's value iteration and its last
        relative change ``|P_{k+1} - P_k|_F / |P_{k+1}|_F``; it stops below
        ``rtol`` (1e-14) or after ``max_iter`` (5000), or at the first
        non-finite iterate (``vi_finite`` False).
    ``vi_rho``
        ``rho(sqrt(gamma) (A - B K))`` of the gain of its last finite iterate.
    ``scipy_rho``
        The same for the gain of scipy's ``solve_discrete_are`` (unpolished);
        NaN where scipy found no solution at all (``scipy_raised``).
    ``scipy_raised``
        The name of the error :func:`lqrlib.riccati.riccati_solution` raised,
        or ``""``. Which way scipy fails on a hopeless problem (an error, or
        a P whose gain is not stabilizing) depends on the machine's rounding;
        that no float64 reference is stabilizing does not
        (:meth:`stabilizing_reference`).
    ``gain_gap``
        ``|K_vi - K_scipy|_F / |K_scipy|_F`` (NaN where scipy raised).
    ``optimal_gain_error``
        ``""`` when :meth:`LQR.optimal_gain` (scipy, polished and checked)
        succeeds, else the name of the error it raised.
    """

    sizes: list
    vi_iterations: list
    vi_change: list
    vi_finite: list
    vi_rho: list
    scipy_rho: list
    scipy_raised: list
    gain_gap: list
    optimal_gain_error: list
    vi_stabilizing: list
    scipy_stabilizing: list
    rtol: float = 1e-14

    def vi_stopped(self, i):
        """Whether value iteration met its stopping test (relative change <= ``rtol``) at size index ``i``."""
        return self.vi_finite[i] and self.vi_change[i] <= self.rtol

    def stabilizing_reference(self, i):
        """Whether either reference gives a gamma-stabilizing gain at size index ``i`` (lqrlib's one decision)."""
        return self.vi_stabilizing[i] or self.scipy_stabilizing[i]



def value_iteration_vs_scipy(sizes=(8, 16, 24, 32, 48), m=1, rtol=1e-14, max_iter=5000):
    """Value iteration as the reconstruction lists it, and scipy, on ``random_system(n, m, seed n)``.

    Value iteration starts from ``P = Q`` and applies the discounted Riccati
    map ``P <- Q + gamma A' P (A - B K(P))``, ``K(P) = gamma (R + gamma B'PB)^{-1}
    B'PA``, until the relative change is at most ``rtol`` or ``max_iter``
    iterations have run, and returns its last iterate whatever happened (as
    the reconstruction's listing does). See :class:`ValueIterationVsScipy`.
    """
    rtol = check_positive_float(rtol, "rtol")
    max_iter = check_positive_int(max_iter, "max_iter")
    out = ValueIterationVsScipy(list(sizes), *([] for _ in range(10)), rtol=rtol)
    for n in sizes:
        lqr = systems.random_system(n, m, n)
        P, it, change, finite = riccati_map_iterates(lqr, rtol, max_iter)
        K_vi = riccati_gain(lqr, P)
        try:
            K_sp, raised = riccati_gain(lqr, riccati_solution(lqr)), ""
        except (NoStabilizingGainError, RiccatiAccuracyError) as exc:
            K_sp, raised = None, type(exc).__name__
        try:
            lqr.optimal_gain()
            err = ""
        except (NoStabilizingGainError, RiccatiAccuracyError) as exc:
            err = type(exc).__name__
        out.vi_iterations.append(it)
        out.vi_change.append(change)
        out.vi_finite.append(finite)
        out.vi_rho.append(lqr.discounted_radius(K_vi))
        out.vi_stabilizing.append(lqr.is_stabilizing(K_vi))
        out.scipy_raised.append(raised)
        if K_sp is None:
            out.scipy_rho.append(math.nan)
            out.scipy_stabilizing.append(False)
            out.gain_gap.append(math.nan)
        else:
            out.scipy_rho.append(lqr.discounted_radius(K_sp))
            out.scipy_stabilizing.append(lqr.is_stabilizing(K_sp))
            out.gain_gap.append(float(torch.linalg.matrix_norm(K_vi - K_sp) / torch.linalg.matrix_norm(K_sp)))
        out.optimal_gain_error.append(err)
    return out



def building_comparison(lqr=None, rules=("gradient", "natural", "gauss_newton", "newton"),
                        protocol="fixed", starts=10, scale=0.5, seed=0, iterations=30,
                        tol=None, step_sizes=None, max_draws=200):
    """The paper's Section 4.3 experiment on a building.

    10 starts ``K* + 0.5 N(0, 1)`` kept if gamma-stabilizing (generator
    ``seed``). ``protocol="fixed"``: constant steps, by default the paper's
    0.5 for Gauss-Newton and 1 for Newton; the paper gives none for the
    first-order rules, so ours are ``0.1 / |G(K*)|_2`` for the natural
    gradient and ``0.1 / |H(K*)|_2`` for the gradient (a tenth of the
    curvature scale, ``G = R + gamma B'PB``, H of Eq 19). ``protocol="armijo"``:
    the reconstruction's line search. Runs ``iterations`` updates (an int, or a
    dict per rule), or stops at ``tol`` when given.
    """
    if protocol not in ("fixed", "armijo"):
        raise LQRInputError(f"protocol must be 'fixed' or 'armijo', got {protocol!r}")
    lqr = systems.shear_building() if lqr is None else lqr
    K_star = lqr.optimal_gain()
    K0s = draw_starts(lqr, K_star, starts, scale, seed, max_draws)
    steps = {}
    if protocol == "fixed":
        opt = lqr.at(K_star)
        G = opt.G
        steps = {
            "gradient": 0.1 / float(torch.linalg.matrix_norm(opt.gauss_newton, 2)),
            "natural": 0.1 / float(torch.linalg.matrix_norm(G, 2)),
            "gauss_newton": 0.5,
            "newton": 1.0,
            "newton_cg": 1.0,
        }
    steps.update(step_sizes or {})
    caps = iterations if isinstance(iterations, dict) else dict.fromkeys(rules, iterations)
    search = "fixed" if protocol == "fixed" else "armijo"
    comp = compare_rules(lqr, K0s, rules[:1], K_star, tol=tol, max_iter=caps[rules[0]], line_search=search,
                         step_sizes=steps)
    for rule in rules[1:]:  # compare_rules takes one max_iter: a rule at a time where they differ
        comp.histories.update(compare_rules(lqr, K0s, (rule,), K_star, tol=tol, max_iter=caps[rule],
                                            line_search=search, step_sizes=steps).histories)
    comp.settings.update(rules=tuple(rules), max_iter=caps, protocol=protocol)
    return comp



@dataclass
class SpreadSweep:
    """Where the fixed unit Newton step fails, start by start, for several start spreads.

    Arrays have shape ``(len(spreads), starts)`` (NaN / False where fewer
    stabilizing starts were found than asked for; ``found[i]`` says how many):

    ``distance``
        ``|K0 - K*|_F``.
    ``min_eig``
        Smallest eigenvalue of the exact Hessian ``H + gamma Lambda`` (Eqs 19,
        21-23) at ``K0``; ``definite`` is ``min_eig > 0``.
    ``step_ratio``
        ``|D| / |K0 - K*|_F`` for the first Newton direction ``D`` (with the
        run's damping; undamped wherever the Hessian is positive definite).
    ``first_leaves``
        The first unit step ``K0 + D`` is not gamma-stabilizing.
    ``run_leaves``
        A run of fixed unit Newton steps (``iterations`` updates, stopped at
        ``|K - K*|_F < tol``) left the stabilizing set.
    ``final_error``
        ``|K - K*|_F`` where that run ended.
    ``model_error``
        ``|grad J(K0) - Hess(K0) vec(K0 - K*)| / (|lambda_min| |K0 - K*|_F)``:
        how far the gradient is from that of the quadratic model at ``K0``
        (whose minimizer would be ``K*``), in units of the smallest curvature
        times the distance. For a positive definite Hessian the undamped unit
        step lands at ``K0 + D`` with ``|K0 + D - K*|_F <= model_error
        |K0 - K*|_F``, since ``K0 + D - K* = -Hess^{-1} (grad J - Hess
        vec(K0 - K*))``: below 1 the step gets closer to ``K*``.

    ``min_eig_star`` is ``lambda_min(Hess(K*))``; ``starts[i]`` lists the
    starting gains of spread ``i``.
    """

    spreads: np.ndarray
    relative: bool
    scales: np.ndarray
    K_star_norm: float
    found: np.ndarray
    distance: np.ndarray
    min_eig: np.ndarray
    step_ratio: np.ndarray
    first_leaves: np.ndarray
    run_leaves: np.ndarray
    final_error: np.ndarray
    model_error: np.ndarray
    min_eig_star: float
    starts: list

    def _share(self, a):
        return np.array([a[i, :f].mean() if f else math.nan for i, f in enumerate(self.found)])

    def share_leaving(self, first=False):
        """Share of the found starts, per spread, whose unit Newton run (or first step) left the set."""
        return self._share(self.first_leaves if first else self.run_leaves)

    def _median(self, a, mask=None):
        out = []
        for i, f in enumerate(self.found):
            vals = a[i, :f] if mask is None else a[i, :f][mask[i, :f]]
            out.append(float(np.median(vals)) if vals.size else math.nan)
        return np.array(out)

    def median_min_eig(self):
        """Median smallest Hessian eigenvalue per spread."""
        return self._median(self.min_eig)

    def median_step_ratio(self):
        """Median ``|Newton step| / |K0 - K*|`` per spread."""
        return self._median(self.step_ratio)

    def definite_share(self):
        """Share of the found starts, per spread, where the exact Hessian is positive definite."""
        return self._share(self.definite)

    @property
    def definite(self):
        """``min_eig > 0`` (False where no start was found)."""
        return np.nan_to_num(self.min_eig, nan=-1.0) > 0

    def median_model_error(self):
        """Median ``model_error`` per spread (see the class docstring)."""
        return self._median(self.model_error)

    def rows(self):
        """One dict per spread: spread, scale, starts, share leaving, definite share, medians."""
        share, dshare = self.share_leaving(), self.definite_share()
        eig, ratio = self.median_min_eig(), self.median_step_ratio()
        curv = self.median_model_error()
        return [dict(spread=float(sp), scale=float(sc), starts=int(f), share_leaving=float(sh),
                     share_definite=float(d), median_min_eig=float(e), median_step_ratio=float(r),
                     median_model_error=float(c))
                for sp, sc, f, sh, d, e, r, c in zip(self.spreads, self.scales, self.found, share, dshare,
                                                     eig, ratio, curv)]



def newton_spread_sweep(lqr, spreads=(0.02, 0.05, 0.1, 0.2, 0.5, 1.0), relative=False, starts=10,
                        seed=0, iterations=30, tol=1e-10, damping="diagonal", max_draws=500):
    """The fixed unit Newton step (the paper's Figure-2 protocol) against the start spread.

    For each spread ``s`` draws up to ``starts`` gamma-stabilizing gains
    ``K0 = K* + scale N(0, 1)`` (generator ``seed``, as
    :func:`draw_starts`, at most ``max_draws`` draws; fewer are kept if
    fewer are found), with ``scale = s`` (``relative=False``) or
    ``scale = s |K*|_F / sqrt(m n)`` (``relative=True``, so that
    ``E |K0 - K*|_F^2 = (s |K*|_F)^2``). At each start it records the
    smallest eigenvalue of the exact Hessian, the length of the first
    Newton step relative to ``|K0 - K*|_F``, whether that step leaves the
    stabilizing set, and whether a run of ``iterations`` unit Newton steps
    does (see :class:`SpreadSweep`).

    Parameters
    ----------
    lqr : LQR
    spreads : sequence of float
        Positive spreads.
    relative : bool
        Spreads relative to ``|K*|_F`` instead of absolute.
    starts, seed, iterations, max_draws : int
    tol : float
        A run stops once ``|K - K*|_F < tol``.
    damping : {"diagonal", "eigen", "none"}
        Newton's treatment of an indefinite Hessian (:func:`lqrlib.run`).

    Returns
    -------
    SpreadSweep

    Raises
    ------
    LQRInputError
        For a non-positive or non-finite spread, or bad counts.
    """
    spreads = np.asarray([check_positive_float(s, "spreads") for s in spreads], dtype=float)
    if spreads.size == 0:
        raise LQRInputError("spreads must hold at least one positive value, got none")
    starts = check_positive_int(starts, "starts")
    iterations = check_positive_int(iterations, "iterations")
    max_draws = check_positive_int(max_draws, "max_draws")
    tol = check_positive_float(tol, "tol")
    K_star = lqr.optimal_gain()
    k_norm = float(torch.linalg.matrix_norm(K_star))
    unit = k_norm / math.sqrt(lqr.m * lqr.n) if relative else 1.0
    scales = spreads * unit
    shape = (spreads.size, starts)
    dist, eig, ratio, ferr = (np.full(shape, math.nan) for _ in range(4))
    first, left = np.zeros(shape, bool), np.zeros(shape, bool)
    found = np.zeros(spreads.size, int)
    curv = np.full(shape, math.nan)
    all_starts = []
    eig_star = float(torch.linalg.eigvalsh(lqr.at(K_star).hessian)[0])
    for i, scale in enumerate(scales):
        K0s = stabilizing_draws(lqr, K_star, starts, float(scale), seed, max_draws)
        found[i] = len(K0s)
        all_starts.append(K0s)
        for j, K0 in enumerate(K0s):
            pt = lqr.at(K0)
            d0 = float(torch.linalg.matrix_norm(K0 - K_star))
            D = direction(pt, "newton", damping)
            dist[i, j] = d0
            eig[i, j] = float(torch.linalg.eigvalsh(pt.hessian)[0])
            resid = vec(pt.grad) - pt.hessian @ vec(K0 - K_star)
            curv[i, j] = float(torch.linalg.vector_norm(resid)) / (abs(eig[i, j]) * d0)
            ratio[i, j] = float(torch.linalg.matrix_norm(D)) / d0
            first[i, j] = not lqr.is_stabilizing(K0 + D)
            h = run(lqr, K0, "newton", line_search="fixed", step_size=1.0, grad_tol=None, K_star=K_star, tol=tol,
                    max_iter=iterations, damping=damping)
            left[i, j] = h.reason.startswith("fixed step left")
            ferr[i, j] = h.error[-1]
    return SpreadSweep(spreads, bool(relative), scales, k_norm, found, dist, eig, ratio, first, left, ferr,
                       curv, eig_star, all_starts)



def reference_solvers(lqr, tol=1e-8, repeats=5):
    """Direct references for a comparison: the Riccati solve and Hewer policy iteration.

    Returns a dict with the median seconds of ``lqr.optimal_gain()`` (scipy's
    ``solve_discrete_are``) and, from ``K = 0`` when it is stabilizing, the
    iterations and seconds of Hewer's iteration to ``|K - K*|_F < tol``.
    """
    K_star = lqr.optimal_gain()
    out = {"riccati_seconds": median_time(lqr.optimal_gain, repeats)[0]}
    K0 = torch.zeros(lqr.m, lqr.n, dtype=lqr.dtype, device=lqr.device)
    if lqr.is_stabilizing(K0):
        # Hewer's policy iteration is unit-step Gauss-Newton
        h = run(lqr, K0, "gauss_newton", line_search="fixed", step_size=1.0, grad_tol=None, K_star=K_star, tol=tol,
                max_iter=200)
        out.update(hewer_iterations=h.iterations, hewer_seconds=float(h.time[-1]), hewer_converged=h.converged)
    return out



_MEMORY_CHILD = r"""
import sys, torch
sys.path.insert(0, sys.argv[5])  # book/, for the book's harness
from lqrlib import PolicyPoint, systems
from harness import peak_memory_of
n, m, backend, seed = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
lqr = systems.stable_random_system(n, m, seed)
K = torch.zeros(m, n, dtype=torch.float64)
print(peak_memory_of(lambda: PolicyPoint(lqr, K, backend).hessian)[0])
"""


def hessian_peak_memory(n, m=1, backend="structured", seed=0):
    """Peak memory (bytes) added by one exact-Hessian assembly, measured in a child process.

    The child builds ``stable_random_system(n, m, seed)`` and assembles the
    Hessian at ``K = 0`` (stabilizing for that family) under
    :func:`harness.peak_memory_of`. Linux only.
    """
    book = os.path.dirname(os.path.abspath(__file__))
    out = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(n), str(m), backend, str(seed), book],
                         capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1])


def iteration_cost(sizes, rules=("natural", "gauss_newton", "newton", "newton_cg"), m=1, repeats=3, seed=0):
    """Median seconds of one update of each rule (evaluate P, Sigma, then the direction) per size.

    Uses ``stable_random_system(n, m, seed)`` at ``K = 0``; line searches are
    not included (they multiply every rule's cost by the number of trials).
    Returns ``{rule: [seconds per size]}``.
    """
    out = {rule: [] for rule in rules}
    for n in sizes:
        lqr = systems.stable_random_system(n, m, seed)
        K = torch.zeros(m, n, dtype=lqr.dtype)
        for rule in rules:
            out[rule].append(
                median_time(lambda lqr=lqr, K=K, r=rule: direction(PolicyPoint(lqr, K), r), repeats, warmup=1)[0])
    return out
