"""The sample-efficiency protocol of the chapter "Learning from samples".

:func:`sample_efficiency` runs, for several seeds, the five learners below
from one starting gain ``K0`` and records the relative cost error
``(J(K) - J*) / J*`` of the current gain against the cumulative number of
rollouts (all of horizon ``T``). ``inf`` marks a gain that is not
gamma-stabilizing (a learner whose iterate leaves the stabilizing set stops).

* ``"zeroth_order"``: policy gradient with two-point smoothing estimates
  (``directions`` directions, ``2 directions`` rollouts per step, radius
  ``radius``), fixed step ``zo_step / L`` with ``L`` the larger of
  ``lambda_max`` of the exact Hessian at ``K0`` and at ``K*`` (tuned with
  the model, which favours this learner);
* ``"natural"``: ``K <- K - eta 2 E_hat``, ``eta = nat_step / (2 lambda_max(G_hat))``;
* ``"gauss_newton"``: ``K <- K - G_hat^{-1} E_hat`` (Hewer / Bradtke et al. 1994);
* ``"newton"``: ``K <- K - D_hat``, the sampled exact-Newton direction
  (:func:`lqrlib.sampling.newton_direction`), unit step;
* ``"nominal"``: least-squares (A, B) from the first ``b`` exploring rollouts
  at ``K0``, then the Riccati gain, for ``b`` on a doubling grid.

The three Q-function learners draw ``ceil(batch0 growth^k)`` fresh rollouts
at iteration ``k`` (exploration ``explore``), so that their statistical
error keeps falling; the zeroth-order learner uses a fixed batch, as in
Recht (2019) and Fazel et al. (2018).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from .._validation import check_positive_float, check_positive_int
from ..errors import LQRInputError
from ..linalg import unvec
from ._common import check_gain, check_noise
from .qfunction import collect_transitions, estimate_sigma, gauss_newton_direction, lstdq, natural_direction, q_function
from .newton import newton_direction, sampled_hessian
from .nominal import identify, nominal_gain
from .zeroth_order import zeroth_order_gradient

__all__ = ["METHODS", "ESTIMATORS", "Trace", "SampleEfficiency", "sample_efficiency", "fit_slope", "estimator_errors", "verdict"]

METHODS = ("zeroth_order", "natural", "gauss_newton", "newton", "nominal")


@dataclass
class Trace:
    """Cumulative rollouts and relative cost errors of one learner, one array pair per seed."""

    rollouts: list
    errors: list

    def reached(self, eps):
        """Per seed: the first cumulative rollout count with error <= ``eps`` (``inf`` if never)."""
        out = []
        for r, e in zip(self.rollouts, self.errors):
            hit = np.nonzero(e <= eps)[0]
            out.append(float(r[hit[0]]) if hit.size else math.inf)
        return np.array(out)

    def error_at(self, budgets):
        """Array (seeds, budgets): the error of the last gain obtained within each budget.

        Before the first record the learner still holds ``K0`` (error ``nan`` is
        never used: the first record is the starting gain at 0 rollouts).
        """
        res = np.empty((len(self.rollouts), len(budgets)))
        for s, (r, e) in enumerate(zip(self.rollouts, self.errors)):
            idx = np.searchsorted(r, budgets, side="right") - 1
            res[s] = e[np.clip(idx, 0, None)]
        return res

    def stable_share(self, budgets):
        """Share of seeds whose gain within each budget is gamma-stabilizing."""
        return np.isfinite(self.error_at(budgets)).mean(0)


@dataclass
class SampleEfficiency:
    """Result of :func:`sample_efficiency`.

    Attributes
    ----------
    traces : dict
        ``method -> Trace``.
    J_star : float
        Optimal cost.
    start_error : float
        Relative cost error of ``K0``.
    horizon : int
    seeds : int
    settings : dict
        The parameters used.
    """

    traces: dict
    J_star: float
    start_error: float
    horizon: int
    seeds: int
    settings: dict = field(default_factory=dict)

    def rollouts_to_reach(self, eps):
        """``method -> median over seeds of the rollouts needed to reach ``eps`` (inf if most never do)."""
        return {k: float(np.median(t.reached(eps))) for k, t in self.traces.items()}

    def budget(self, method):
        """The rollout budget ``method`` was given."""
        key = "zo_max_rollouts" if method == "zeroth_order" else "max_rollouts"
        return self.settings[key]

    def median_errors(self, budgets):
        """``method -> median over seeds of the error within each budget`` (inf counts as large)."""
        return {k: np.median(t.error_at(budgets), 0) for k, t in self.traces.items()}

    def slopes(self, budgets):
        """``method -> fitted log-log slope of the median error against the budget``.

        Fitted over the budgets within the method's own budget where the median
        error is finite, positive and at most half the starting error (past
        the first transient).
        """
        out = {}
        b = np.asarray(budgets)
        for k, e in self.median_errors(budgets).items():
            keep = np.isfinite(e) & (e > 0) & (e <= 0.5 * self.start_error) & (b <= self.budget(k))
            out[k] = fit_slope(np.asarray(budgets)[keep], e[keep])
        return out


def verdict(results, eps_list=(1e-1, 1e-2, 1e-4)):
    """One row per (system, accuracy): who reaches it with the fewest rollouts (median over seeds).

    Parameters
    ----------
    results : dict
        ``system name -> SampleEfficiency`` (all methods present).
    eps_list : sequence of float

    Returns
    -------
    list of dict
        Keys ``system, eps, best, best_rollouts, best_model_free,
        best_model_free_rollouts, zeroth_order_rollouts, nominal_rollouts,
        zo_over_best_model_free, model_free_over_nominal`` (inf where a learner
        never reaches ``eps`` within its budget).
    """
    rows = []
    for name, res in results.items():
        for eps in eps_list:
            need = res.rollouts_to_reach(eps)
            best = min(need, key=lambda k: need[k])
            free = {k: v for k, v in need.items() if k not in ("nominal", "zeroth_order")}
            best_free = min(free, key=lambda k: free[k])
            bf = free[best_free]
            rows.append(dict(
                system=name, eps=eps, best=best, best_rollouts=need[best],
                best_model_free=best_free, best_model_free_rollouts=bf,
                zeroth_order_rollouts=need["zeroth_order"], nominal_rollouts=need["nominal"],
                zo_over_best_model_free=need["zeroth_order"] / bf if math.isfinite(bf) else math.nan,
                model_free_over_nominal=bf / need["nominal"] if math.isfinite(need["nominal"]) else math.nan,
            ))
    return rows


def fit_slope(budgets, errors):
    """Least-squares slope of ``log(error)`` against ``log(budget)`` over the finite, positive points."""
    b, e = np.asarray(budgets, float), np.asarray(errors, float)
    ok = np.isfinite(e) & (e > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(b[ok]), np.log(e[ok]), 1)[0])


def _rel_error(lqr, K, J_star):
    if not lqr.is_stabilizing(K):
        return math.inf
    return float((lqr.cost(K) - J_star) / J_star)


def _zeroth_order(lqr, K0, seeds, horizon, max_rollouts, directions, radius, step, noise, dof, seed0):
    J_star = float(lqr.cost(lqr.optimal_gain()))
    curv = max(float(torch.linalg.eigvalsh(lqr.hessian(k)).max()) for k in (K0, lqr.optimal_gain()))
    eta = step / curv
    gen = torch.Generator(device=lqr.device).manual_seed(seed0)
    Ks = K0.expand(seeds, -1, -1).clone()
    alive = np.ones(seeds, bool)
    e0 = _rel_error(lqr, K0, J_star)
    rolls, errs = [[0.0] for _ in range(seeds)], [[e0] for _ in range(seeds)]
    used = 0
    per_iter = 2 * directions
    record_every = max(1, (max_rollouts // per_iter) // 60)
    it = 0
    while used + per_iter <= max_rollouts and alive.any():
        idx = np.nonzero(alive)[0]
        g = zeroth_order_gradient(lqr, Ks[idx], directions, radius, horizon, gen, noise=noise, dof=dof).value
        Ks[idx] = Ks[idx] - eta * unvec(g, lqr.m, lqr.n)
        used += per_iter
        it += 1
        for s in idx:
            if not lqr.is_stabilizing(Ks[s]):
                alive[s] = False
                rolls[s].append(float(used))
                errs[s].append(math.inf)
            elif used <= 1024 or it % record_every == 0:
                rolls[s].append(float(used))
                errs[s].append(_rel_error(lqr, Ks[s], J_star))
    return Trace([np.array(r) for r in rolls], [np.array(e) for e in errs])


def _q_learner(lqr, method, K0, seeds, horizon, max_rollouts, batch0, growth, explore, nat_step, noise, dof, seed0):
    J_star = float(lqr.cost(lqr.optimal_gain()))
    rolls, errs = [], []
    for s in range(seeds):
        gen = torch.Generator(device=lqr.device).manual_seed(seed0 + s)
        K = K0.clone()
        r, e = [0.0], [_rel_error(lqr, K, J_star)]
        used, k = 0, 0
        while True:
            b = max(2, math.ceil(batch0 * growth**k))
            if used + b > max_rollouts:
                break
            k += 1
            used += b
            try:
                if method == "newton":
                    D = newton_direction(lqr, K, b, horizon, gen, explore, noise, dof).value
                else:
                    q = q_function(lqr, K, b, horizon, gen, explore, noise, dof)
                    if method == "natural":
                        eta = nat_step / (2 * float(torch.linalg.eigvalsh(q.G).max()))
                        D = eta * natural_direction(q)
                    else:
                        D = gauss_newton_direction(q)
                K = K - D
            except (LQRInputError, RuntimeError):
                K = K * math.nan
            err = _rel_error(lqr, K, J_star)
            r.append(float(used))
            e.append(err)
            if not math.isfinite(err):
                break
        rolls.append(np.array(r))
        errs.append(np.array(e))
    return Trace(rolls, errs)


def _nominal(lqr, K0, seeds, horizon, max_rollouts, explore, noise, dof, seed0):
    J_star = float(lqr.cost(lqr.optimal_gain()))
    grid = [2**j for j in range(int(math.log2(max_rollouts)) + 1)]
    rolls, errs = [], []
    for s in range(seeds):
        gen = torch.Generator(device=lqr.device).manual_seed(seed0 + s)
        data = collect_transitions(lqr, K0, grid[-1], horizon, gen, explore, noise, dof)
        r, e = [0.0], [_rel_error(lqr, K0, J_star)]
        for b in grid:
            try:
                K = nominal_gain(lqr, data.head(b, horizon)).value
                err = _rel_error(lqr, K, J_star)
            except LQRInputError:
                err = math.inf
            r.append(float(b))
            e.append(err)
        rolls.append(np.array(r))
        errs.append(np.array(e))
    return Trace(rolls, errs)


def sample_efficiency(lqr, K0, seeds=10, horizon=60, max_rollouts=4096, methods=METHODS,
                      explore=1.0, directions=20, radius=0.05, zo_step=0.5, zo_max_rollouts=None,
                      batch0=2.0, growth=1.5, nat_step=0.5, noise="gaussian", dof=5, seed=0):
    """Rollouts needed by each learner to reach a relative cost error (the chapter's experiment).

    Parameters
    ----------
    lqr : LQR
    K0 : array_like
        Gamma-stabilizing starting gain (and the behaviour gain of nominal control).
    seeds : int
        Independent repetitions (seed ``seed + s`` for the Q-function learners
        and nominal control; one generator seeded ``seed`` for the batched
        zeroth-order runs).
    horizon : int
        Rollout length ``T``.
    max_rollouts : int
        Budget of every learner (``zo_max_rollouts`` for zeroth order, default the same).
    methods : sequence of str
        Subset of :data:`METHODS`.
    explore : float
        Input exploration standard deviation (Q-function learners, nominal control).
    directions, radius, zo_step : int, float, float
        Zeroth-order directions per step, smoothing radius, step
        (times ``1 / L``, see above).
    batch0, growth : float
        Rollouts at iteration ``k``: ``ceil(batch0 growth^k)`` (at least 2).
    nat_step : float
        Natural-gradient step as a fraction of ``1 / (2 lambda_max(G_hat))``.
    noise, dof
        Noise law (see :func:`lqrlib.sampling.rollout`).
    seed : int

    Returns
    -------
    SampleEfficiency
    """
    K0 = check_gain(lqr, K0)
    seeds = check_positive_int(seeds, "seeds")
    horizon = check_positive_int(horizon, "horizon")
    max_rollouts = check_positive_int(max_rollouts, "max_rollouts", minimum=2)
    zo_max = max_rollouts if zo_max_rollouts is None else check_positive_int(zo_max_rollouts, "zo_max_rollouts", 2)
    explore = check_positive_float(explore, "explore")
    noise, dof = check_noise(noise, dof)
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise LQRInputError(f"methods must be a non-empty subset of {METHODS}, got {methods!r}")
    J_star = float(lqr.cost(lqr.optimal_gain()))
    traces = {}
    for m in methods:
        if m == "zeroth_order":
            traces[m] = _zeroth_order(lqr, K0, seeds, horizon, zo_max, directions, radius, zo_step,
                                      noise, dof, seed)
        elif m == "nominal":
            traces[m] = _nominal(lqr, K0, seeds, horizon, max_rollouts, explore, noise, dof, seed)
        else:
            traces[m] = _q_learner(lqr, m, K0, seeds, horizon, max_rollouts, batch0, growth, explore,
                                   nat_step, noise, dof, seed)
    settings = dict(explore=explore, directions=directions, radius=radius, zo_step=zo_step,
                    batch0=batch0, growth=growth, nat_step=nat_step, noise=noise, dof=dof,
                    max_rollouts=max_rollouts, zo_max_rollouts=zo_max)
    return SampleEfficiency(traces, J_star, _rel_error(lqr, K0, J_star), horizon, seeds, settings)


ESTIMATORS = ("zeroth_order", "lstdq", "sigma", "hessian", "nominal")


def estimator_errors(lqr, K, sizes, seeds=6, horizon=60, explore=1.0, radius=0.05, seed=0):
    """Relative errors of each estimator against its closed form, for growing sample sizes.

    Parameters
    ----------
    lqr : LQR
    K : array_like
        A gamma-stabilizing gain.
    sizes : sequence of int
        Numbers of rollouts (each at least 2).
    seeds : int
    horizon, explore, radius
        Rollout length, input exploration, smoothing radius.

    Returns
    -------
    dict
        ``estimator -> array (seeds, len(sizes))`` of relative errors:
        ``"zeroth_order"`` (two-point gradient vs ``lqr.grad``), ``"lstdq"``
        (``[G, E]`` vs ``lqr.at(K).G, .E``), ``"sigma"`` (vs ``.Sigma``),
        ``"hessian"`` (sampled exact Hessian vs ``lqr.hessian``),
        ``"nominal"`` (``[A_hat, B_hat]`` vs ``[A, B]``).
    """
    K = check_gain(lqr, K)
    seeds = check_positive_int(seeds, "seeds")
    sizes = [check_positive_int(s, "sizes", minimum=2) for s in sizes]
    pt = lqr.at(K)

    def rel(a, b):
        return float(torch.linalg.norm((a - b).flatten()) / torch.linalg.norm(b.flatten()))

    out = {k: np.empty((seeds, len(sizes))) for k in ESTIMATORS}
    GE = torch.cat([pt.G, pt.E], 1)
    AB = torch.cat([lqr.A, lqr.B], 1)
    for s in range(seeds):
        for j, N in enumerate(sizes):
            gen = torch.Generator(device=lqr.device).manual_seed(seed + 1000 * s + j)
            out["zeroth_order"][s, j] = rel(
                zeroth_order_gradient(lqr, K, N // 2, radius, horizon, gen).value, pt.grad)
            tr = collect_transitions(lqr, K, N, horizon, gen, explore)
            q = lstdq(tr, K, lqr.gamma)
            out["lstdq"][s, j] = rel(torch.cat([q.G, q.E], 1), GE)
            out["nominal"][s, j] = rel(torch.cat(identify(tr), 1), AB)
            out["sigma"][s, j] = rel(estimate_sigma(lqr, K, N, horizon, gen).value, pt.Sigma)
            out["hessian"][s, j] = rel(sampled_hessian(lqr, K, N, horizon, gen, explore).value, pt.hessian)
    return out
