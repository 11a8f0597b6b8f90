"""The sample-efficiency protocol of the chapter "Learning from samples".

A protocol module of the book (``book/sample_efficiency.py``), not part of
:mod:`lqrlib`: it composes the library's model-free estimators
(:mod:`lqrlib.sampling`) into the chapter's learners and verdict.

:func:`sample_efficiency` runs, for several seeds, the learners of
:data:`LEARNERS` from one starting gain ``K0`` and records the relative cost
error ``(J(K) - J*) / J*`` of the current gain after EVERY update against the
cumulative number of rollouts (all of horizon ``tau``). The learners see the
system only through an :class:`~lqrlib.sampling.LQRSimulator` (transitions);
the model is used only by the referee that scores their gains. ``inf`` marks
a gain that is not gamma-stabilizing (that learner stops there).

* ``"zeroth_order"``: policy gradient with two-point smoothing estimates
  (``directions`` directions, ``2 directions`` rollouts per step, radius
  ``radius``), independent rollouts at ``K +- U`` (as on a real system), fixed
  step ``zo_step`` (choose it without the model, e.g. by
  :func:`tune_zeroth_order_step` on other seeds);
* ``"zeroth_order_crn"``: the same with common random numbers (simulator only);
* ``"natural"``: ``K <- K + eta (-2 E_hat)``, ``eta = nat_step / (2 lambda_max(G_hat))``;
* ``"gauss_newton"``: ``K <- K - G_hat^{-1} E_hat`` (Hewer / Bradtke et al. 1994);
* ``"newton"``: ``K <- K + D_hat``, the sampled exact-Newton direction, unit step;
* ``"gauss_newton_reuse"``, ``"newton_reuse"``: the same directions from ALL
  transitions collected so far (off-policy LSTD-Q on the pooled moments,
  ``Transitions.moments()`` added up), up to 20 steps per
  batch on the pool, each guarded: the largest ``a`` in ``1, 1/2, ..., 1/32``
  for which the estimated cost (``QFunction.cost`` of :func:`~lqrlib.sampling.q_function`,
  same data) of ``K + a D`` is finite, positive and at most twice that of ``K``,
  and its ``G_hat`` positive definite; otherwise no step;
* ``"nominal"``: least-squares ``(A, B)`` and the Riccati gain, fitted after
  each batch to exactly the pooled transitions that ``"gauss_newton_reuse"``
  collected with the same seed (same rollouts, same counts).

The Q-function learners draw ``ceil(batch0 growth^k)`` fresh exploring
rollouts at iteration ``k`` (exploration ``explore``); zeroth order uses a
fixed batch, as in Recht (2019) and Fazel et al. (2018).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from lqrlib import systems
from lqrlib._validation import check_positive_float, check_positive_int
from lqrlib.errors import LQRInputError, NotStabilizingError
from lqrlib.linalg import unvec, vec
from lqrlib.sampling import (
    LQRSimulator,
    Noise,
    collect_transitions,
    gauss_newton_direction,
    identify,
    natural_direction,
    newton_direction,
    nominal_gain,
    q_function,
    rollout,
    sampled_hessian,
    zeroth_order_gradient,
)

__all__ = [
    "ESTIMATORS",
    "LEARNERS",
    "SampleEfficiency",
    "Trace",
    "estimator_errors",
    "fit_slope",
    "sample_efficiency",
    "tune_zeroth_order_step",
    "verdict",
]

LEARNERS = ("zeroth_order", "zeroth_order_crn", "natural", "gauss_newton", "newton",
            "gauss_newton_reuse", "newton_reuse", "nominal")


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
        ``learner -> Trace``.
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
        """``learner -> median over seeds of the rollouts needed to reach ``eps`` (inf if most never do)."""
        return {k: float(np.median(t.reached(eps))) for k, t in self.traces.items()}

    def worst_to_reach(self, eps):
        """``learner -> the largest rollout count over seeds to reach ``eps`` (inf if a seed never does)."""
        return {k: float(np.max(t.reached(eps))) for k, t in self.traces.items()}

    def always_stabilizing(self):
        """``learner -> True if every recorded iterate of every seed was gamma-stabilizing``."""
        return {k: all(bool(np.isfinite(e).all()) for e in t.errors) for k, t in self.traces.items()}

    def budget(self, learner):
        """The rollout budget ``learner`` was given."""
        key = "zo_max_rollouts" if learner.startswith("zeroth_order") else "max_rollouts"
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


def verdict(results, eps_list=(1e-2, 1e-4), reference="nominal"):
    """Rollouts to each accuracy per (system, learner): median, worst seed, and the ratio to ``reference``.

    Parameters
    ----------
    results : dict
        ``system name -> SampleEfficiency``.
    eps_list : sequence of float
    reference : str
        The learner the ratios are taken against.

    Returns
    -------
    list of dict
        One row per (system, learner) with keys ``system, learner, stabilizing``
        (every iterate of every seed) and, for each ``eps``, ``median[eps]``,
        ``worst[eps]``, ``ratio[eps]`` (median over the reference's median; inf
        where never reached).
    """
    rows = []
    for name, res in results.items():
        stab = res.always_stabilizing()
        meds = {eps: res.rollouts_to_reach(eps) for eps in eps_list}
        worst = {eps: res.worst_to_reach(eps) for eps in eps_list}
        for k in res.traces:
            row = {"system": name, "learner": k, "stabilizing": stab[k], "median": {}, "worst": {}, "ratio": {}}
            for eps in eps_list:
                ref = meds[eps].get(reference, math.nan)
                row["median"][eps] = meds[eps][k]
                row["worst"][eps] = worst[eps][k]
                row["ratio"][eps] = meds[eps][k] / ref if math.isfinite(ref) and ref > 0 else math.nan
            rows.append(row)
    return rows


def fit_slope(budgets, errors):
    """Least-squares slope of ``log(error)`` against ``log(budget)`` over the finite, positive points."""
    b, e = np.asarray(budgets, float), np.asarray(errors, float)
    ok = np.isfinite(e) & (e > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(b[ok]), np.log(e[ok]), 1)[0])


def _stabilizing_gain(lqr, K, name):
    """``K`` as a gain of ``lqr``, refused unless gamma-stabilizing (the referee's check)."""
    K = lqr.as_gain(K, name)
    if not lqr.is_stabilizing(K):
        raise NotStabilizingError(f"{name} is not gamma-stabilizing (rho = {lqr.discounted_radius(K):.6g})")
    return K


def _referee(lqr):
    J_star = float(lqr.cost(lqr.optimal_gain()))

    def rel_error(K):
        if not bool(torch.isfinite(K).all()) or not lqr.is_stabilizing(K):
            return math.inf
        return float((lqr.cost(K) - J_star) / J_star)

    return J_star, rel_error


def _zo_or_nan(env, K, directions, radius, horizon, gen, crn):
    try:
        return zeroth_order_gradient(env, K, directions, radius, horizon, gen, common_random_numbers=crn).value
    except LQRInputError:
        return torch.full_like(K, math.nan)


def _zeroth_order(env, rel_error, K0, seeds, horizon, max_rollouts, directions, radius, step, crn, seed0):
    gen = torch.Generator(device=env.device).manual_seed(seed0)
    Ks = K0.expand(seeds, -1, -1).clone()
    alive = np.ones(seeds, bool)
    e0 = rel_error(K0)
    rolls, errs = [[0.0] for _ in range(seeds)], [[e0] for _ in range(seeds)]
    used, per_iter = 0, 2 * directions
    while used + per_iter <= max_rollouts and alive.any():
        idx = np.nonzero(alive)[0]
        try:
            g = zeroth_order_gradient(env, Ks[idx], directions, radius, horizon, gen, common_random_numbers=crn).value
        except LQRInputError:  # some seed's rollouts diverged: estimate seed by seed, a diverged seed gets nan
            g = torch.stack([_zo_or_nan(env, Ks[s], directions, radius, horizon, gen, crn) for s in idx])
        Ks[idx] = Ks[idx] - step * g
        used += per_iter
        for s in idx:
            err = rel_error(Ks[s])
            rolls[s].append(float(used))
            errs[s].append(err)
            if not math.isfinite(err):
                alive[s] = False
    return Trace([np.array(r) for r in rolls], [np.array(e) for e in errs]), Ks


#: The guard accepts a step whose estimated cost is finite and at most this multiple of the current one.
#: It is not a descent test: the fixed point of pooled LSTD-Q policy iteration is not the minimizer
#: of the estimated cost, and a descent test stalls there (measured: 39 of 104 steps refused on the pendulum).
#: Nor does it ask for a positive definite P_hat: the pendulum's P has an eigenvalue near 1e-4 times its
#: largest, which sampling noise makes negative; it asks for a positive J_hat and a positive definite G_hat.
GUARD_GROWTH = 2.0


def _estimated_cost(mo, K, gamma):
    """``J_hat(K)`` on the moments ``mo``; inf unless it is finite and positive and ``G_hat`` positive definite."""
    try:
        q = q_function(mo, K, gamma)
    except LQRInputError:
        return math.inf
    G = (q.G + q.G.mT) / 2
    if not bool(torch.isfinite(q.Theta).all()) or float(torch.linalg.eigvalsh(G)[0]) <= 0:
        return math.inf
    j = q.cost
    return j if j > 0 else math.inf


def _guarded_step(mo, K, D, gamma, max_halvings=5, growth=GUARD_GROWTH):
    """The largest a in 1, 1/2, ... keeping J_hat(K + a D) finite (P_hat > 0) and below ``growth J_hat(K)``; else 0."""
    j0 = _estimated_cost(mo, K, gamma)
    a = 1.0
    for _ in range(max_halvings + 1):
        j = _estimated_cost(mo, K + a * D, gamma)
        if math.isfinite(j) and (not math.isfinite(j0) or j <= growth * j0):
            return a
        a /= 2
    return 0.0


def _direction(mo, K, rule, gamma, nat_step):
    if rule == "newton":
        return newton_direction(mo, K, gamma).value
    q = q_function(mo, K, gamma)
    if rule == "natural":
        return nat_step / (2 * float(torch.linalg.eigvalsh(q.G).max())) * natural_direction(q)
    return gauss_newton_direction(q)


def _q_learner(env, rel_error, learner, K0, seed, *, horizon, max_rollouts, batch0, growth, explore, nat_step,
               inner=20, Q=None, R=None):
    """One seed of a Q-function learner; returns (rollouts, errors) and, given Q and R, nominal's record.

    Without reuse: one unit step per batch from that batch alone. With reuse:
    the batch's moments are added to the pool and up to ``inner`` guarded
    steps are taken on the pool (policy iteration, or Newton, to the fixed
    point of the pooled estimate: the data are reused to the full).
    """
    gen = torch.Generator(device=env.device).manual_seed(seed)
    reuse = learner.endswith("_reuse")
    rule = learner.removesuffix("_reuse")
    K = K0.clone()
    r, e = [0.0], [rel_error(K)]
    nom = ([0.0], [rel_error(K0)]) if Q is not None else None
    pool, used, k = None, 0, 0
    while True:
        b = max(2, math.ceil(batch0 * growth**k))
        if used + b > max_rollouts:
            break
        k += 1
        used += b
        try:
            mo = collect_transitions(env, K, b, horizon, gen, explore).moments()
        except LQRInputError:  # the behaviour gain diverged
            r.append(float(used))
            e.append(math.inf)
            break
        pool = mo if pool is None else pool + mo
        if nom is not None:
            try:
                err_nom = rel_error(nominal_gain(pool, Q, R, env.gamma).value)
            except LQRInputError:
                err_nom = math.inf
            nom[0].append(float(used))
            nom[1].append(err_nom)
        try:
            if reuse:
                for _ in range(inner):
                    D = _direction(pool, K, rule, env.gamma, nat_step)
                    a = _guarded_step(pool, K, D, env.gamma)
                    K = K + a * D
                    if a == 0 or float(torch.linalg.norm(a * D)) <= 1e-10 * float(torch.linalg.norm(K)):
                        break
            else:
                K = K + _direction(mo, K, rule, env.gamma, nat_step)
        except (LQRInputError, RuntimeError):
            K = K * math.nan
        err = rel_error(K)
        r.append(float(used))
        e.append(err)
        if not math.isfinite(err):
            break
    return (np.array(r), np.array(e)), (None if nom is None else (np.array(nom[0]), np.array(nom[1])))


def _measured_cost(env, K, rollouts, horizon, gen):
    """Mean return of ``K`` over ``rollouts`` fresh rollouts (inf if they diverge): a model-free score."""
    if not bool(torch.isfinite(K).all()):
        return math.inf
    try:
        return float(rollout(env, K, rollouts, horizon, gen).returns.mean())
    except LQRInputError:
        return math.inf


def tune_zeroth_order_step(lqr, K0, steps, seeds=4, horizon=60, max_rollouts=4000, directions=20, radius=0.05,
                           common_random_numbers=False, noise="gaussian", seed=1000, eval_rollouts=400):
    """Pick a zeroth-order step from ``steps`` on tuning seeds, without the model.

    Each candidate runs zeroth-order policy gradient on the simulator for
    ``seeds`` seeds (generator seeded ``seed``, keep it disjoint from the
    evaluation seeds) and is scored by the median over seeds of the mean
    measured return of its final gain (``eval_rollouts`` rollouts); a
    candidate that destabilizes any seed scores inf. The tuning rollouts are
    not counted in any budget (say so where the step is used).

    Returns
    -------
    float
        The candidate with the lowest score.
    """
    env = LQRSimulator(lqr, noise)
    K0 = _stabilizing_gain(lqr, K0, "K0")
    best, best_score = None, math.inf
    for step in steps:
        _, Ks = _zeroth_order(env, lambda K: 0.0 if bool(torch.isfinite(K).all()) else math.inf, K0, seeds,
                              horizon, max_rollouts, directions, radius, float(step), common_random_numbers, seed)
        gen = torch.Generator(device=env.device).manual_seed(seed + 1)
        scores = []
        for k in Ks:
            scores.append(_measured_cost(env, k, eval_rollouts, horizon, gen))
        score = float(np.median(scores)) if all(math.isfinite(s) for s in scores) else math.inf
        if score < best_score:
            best, best_score = float(step), score
    if best is None:
        raise LQRInputError(f"steps must hold a step that keeps every tuning seed stabilizing, got {list(steps)}")
    return best


def sample_efficiency(lqr, K0, seeds=10, horizon=60, max_rollouts=4096, learners=LEARNERS, explore=1.0,
                      directions=20, radius=0.05, zo_step=1e-3, zo_max_rollouts=None, batch0=2.0, growth=1.5,
                      nat_step=0.5, noise="gaussian", seed=0, environment=None):
    """Rollouts needed by each learner to reach a relative cost error (the chapter's experiment).

    Parameters
    ----------
    lqr : LQR
        The system. The learners get only ``LQRSimulator(lqr, noise)``; the
        model scores their gains (the referee) and gives nominal control the
        cost weights ``Q``, ``R``.
    K0 : array_like
        Gamma-stabilizing starting gain.
    seeds : int
        Independent repetitions (seed ``seed + s`` for the Q-function learners
        and nominal control; one generator seeded ``seed`` for the batched
        zeroth-order runs).
    horizon : int
        Rollout length ``tau``.
    max_rollouts : int
        Budget of every learner (``zo_max_rollouts`` for zeroth order, default the same).
    learners : sequence of str
        Subset of :data:`LEARNERS`.
    explore : float
        Input exploration standard deviation (Q-function learners, nominal control).
    directions, radius, zo_step : int, float, float
        Zeroth-order directions per step, smoothing radius, step (absolute).
    batch0, growth : float
        Rollouts at iteration ``k``: ``ceil(batch0 growth^k)`` (at least 2).
    nat_step : float
        Natural-gradient step as a fraction of ``1 / (2 lambda_max(G_hat))``.
    noise : Noise or str
        Noise law of the simulator.
    seed : int
    environment : environment, optional
        What the learners see instead of ``LQRSimulator(lqr, noise)`` (it must
        simulate ``lqr``; ``lqr`` remains the referee).

    Returns
    -------
    SampleEfficiency
    """
    K0 = _stabilizing_gain(lqr, K0, "K0")
    seeds = check_positive_int(seeds, "seeds")
    horizon = check_positive_int(horizon, "horizon")
    max_rollouts = check_positive_int(max_rollouts, "max_rollouts", minimum=2)
    zo_max = max_rollouts if zo_max_rollouts is None else check_positive_int(zo_max_rollouts, "zo_max_rollouts", 2)
    explore = check_positive_float(explore, "explore")
    zo_step = check_positive_float(zo_step, "zo_step")
    noise = noise if isinstance(noise, Noise) else Noise(noise)
    learners = tuple(learners)
    bad = [k for k in learners if k not in LEARNERS]
    if bad or not learners:
        raise LQRInputError(f"learners must be a non-empty subset of {LEARNERS}, got {learners!r}")
    env = LQRSimulator(lqr, noise) if environment is None else environment
    J_star, rel_error = _referee(lqr)
    q_kw = {"horizon": horizon, "max_rollouts": max_rollouts, "batch0": batch0, "growth": growth, "explore": explore,
                "nat_step": nat_step}
    traces = {}
    for k in learners:
        if k.startswith("zeroth_order"):
            traces[k], _ = _zeroth_order(env, rel_error, K0, seeds, horizon, zo_max, directions, radius, zo_step,
                                         k.endswith("_crn"), seed)
        elif k == "nominal":
            continue
        else:
            runs = [_q_learner(env, rel_error, k, K0, seed + s, **q_kw,
                               **({"Q": lqr.Q, "R": lqr.R} if k == "gauss_newton_reuse" and "nominal" in learners
                                  else {}))
                    for s in range(seeds)]
            traces[k] = Trace([a[0][0] for a in runs], [a[0][1] for a in runs])
            if runs[0][1] is not None:
                traces["nominal"] = Trace([a[1][0] for a in runs], [a[1][1] for a in runs])
    if "nominal" in learners and "nominal" not in traces:
        runs = [_q_learner(env, rel_error, "gauss_newton_reuse", K0, seed + s, **q_kw, Q=lqr.Q, R=lqr.R)
                for s in range(seeds)]
        traces["nominal"] = Trace([a[1][0] for a in runs], [a[1][1] for a in runs])
    traces = {k: traces[k] for k in learners}
    settings = {"explore": explore, "directions": directions, "radius": radius, "zo_step": zo_step, "batch0": batch0,
                "growth": growth, "nat_step": nat_step, "noise": noise, "max_rollouts": max_rollouts,
                "zo_max_rollouts": zo_max}
    return SampleEfficiency(traces, J_star, rel_error(K0), horizon, seeds, settings)


ESTIMATORS = ("zeroth_order", "zeroth_order_crn", "lstdq", "sigma", "hessian", "newton", "nominal")


def estimator_errors(lqr, K, sizes, seeds=6, horizon=60, explore=1.0, radius=0.05, seed=0, noise="gaussian"):
    """Relative errors of each estimator against its closed form, for growing sample sizes.

    Parameters
    ----------
    lqr : LQR
        The referee; the estimators get ``LQRSimulator(lqr, noise)`` only.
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
        ``"zeroth_order"`` / ``"zeroth_order_crn"`` (two-point gradient,
        independent / common random numbers, vs ``lqr.grad``), ``"lstdq"``
        (``[G, E]``), ``"sigma"`` (off-policy ``Sigma_hat``), ``"hessian"``
        (model-free exact Hessian vs ``lqr.hessian``), ``"newton"`` (the Newton
        direction vs ``-hessian^{-1} grad``), ``"nominal"`` (``[A_hat, B_hat]``).
        All but zeroth order come from the same exploring transitions.
    """
    K = _stabilizing_gain(lqr, K, "K")
    seeds = check_positive_int(seeds, "seeds")
    sizes = [check_positive_int(s, "sizes", minimum=2) for s in sizes]
    env = LQRSimulator(lqr, noise)
    pt = lqr.at(K)
    m, n = K.shape

    def rel(a, b):
        return float(torch.linalg.norm((a - b).flatten()) / torch.linalg.norm(b.flatten()))

    out = {k: np.empty((seeds, len(sizes))) for k in ESTIMATORS}
    GE = torch.cat([pt.G, pt.E], 1)
    grad = pt.grad
    D_true = -unvec(torch.linalg.solve(pt.hessian, vec(grad)), m, n)
    for s in range(seeds):
        for j, N in enumerate(sizes):
            gen = torch.Generator(device=lqr.device).manual_seed(seed + 1000 * s + j)
            for crn, key in ((False, "zeroth_order"), (True, "zeroth_order_crn")):
                g = zeroth_order_gradient(env, K, N // 2, radius, horizon, gen, common_random_numbers=crn).value
                out[key][s, j] = rel(g, grad)
            tr = collect_transitions(env, K, N, horizon, gen, explore)
            q = q_function(tr, K, lqr.gamma)
            out["lstdq"][s, j] = rel(torch.cat([q.G, q.E], 1), GE)
            out["nominal"][s, j] = rel(torch.cat(identify(tr), 1), torch.cat([lqr.A, lqr.B], 1))
            h = sampled_hessian(tr, K, lqr.gamma)
            out["sigma"][s, j] = rel(h.extra["Sigma"], pt.Sigma)
            out["hessian"][s, j] = rel(h.value, pt.hessian)
            out["newton"][s, j] = rel(newton_direction(tr, K, lqr.gamma).value, D_true)
    return out


ZO_STEPS = tuple(float(10.0**k) for k in np.arange(-7.0, -0.9, 0.5))


def verdict_systems():
    """The chapter's three verdict systems: ``name -> dict(lqr, K0, explore, radius)``.

    The double integrator with the chapter's noise (``Sigma_w = 1e-2 I``) and
    with Recht's (``1e-4 I``), from ``K0 = [0.1, 0.5]`` (exploration 1, radius
    0.05), and the pendulum from ``K* / 2`` (exploration 100, radius 1).
    """
    K0 = torch.tensor([[0.1, 0.5]], dtype=torch.float64)
    pend = systems.pendulum()
    return {
        "double integrator": {"lqr": systems.double_integrator(), "K0": K0, "explore": 1.0, "radius": 0.05},
        "double integrator, Recht's noise": {"lqr": systems.double_integrator(sigma_w=1e-4), "K0": K0, "explore": 1.0,
                                                 "radius": 0.05},
        "pendulum": {"lqr": pend, "K0": 0.5 * pend.optimal_gain(), "explore": 100.0, "radius": 1.0},
    }


def run_verdict(seeds=10, horizon=60, max_rollouts=4096, zo_max_rollouts=20000, learners=LEARNERS,
                zo_steps=ZO_STEPS, tune_seeds=4, tune_rollouts=4000, seed=0, tune_seed=1000, names=None):
    """The verdict experiment on :func:`verdict_systems`: ``name -> SampleEfficiency``.

    The zeroth-order steps (one per system and per noise option) are tuned
    by :func:`tune_zeroth_order_step` from ``zo_steps`` on ``tune_seeds`` seeds
    seeded ``tune_seed`` (disjoint from the evaluation seeds ``seed, seed+1, ...``),
    with ``tune_rollouts`` rollouts each, not counted in the budgets; they are
    stored in ``settings["zo_steps"]``.
    """
    out = {}
    for name, spec in verdict_systems().items():
        if names is not None and name not in names:
            continue
        lqr, K0, explore, radius = spec["lqr"], spec["K0"], spec["explore"], spec["radius"]
        steps, traces, res = {}, {}, None
        zo = [k for k in learners if k.startswith("zeroth_order")]
        rest = tuple(k for k in learners if k not in zo)
        for k in zo:
            crn = k.endswith("_crn")
            steps[k] = tune_zeroth_order_step(lqr, K0, zo_steps, seeds=tune_seeds, horizon=horizon,
                                              max_rollouts=tune_rollouts, radius=radius,
                                              common_random_numbers=crn, seed=tune_seed)
            r = sample_efficiency(lqr, K0, seeds=seeds, horizon=horizon, max_rollouts=max_rollouts, learners=(k,),
                                  explore=explore, radius=radius, zo_step=steps[k], zo_max_rollouts=zo_max_rollouts,
                                  seed=seed)
            traces[k] = r.traces[k]
            res = r
        if rest:
            res = sample_efficiency(lqr, K0, seeds=seeds, horizon=horizon, max_rollouts=max_rollouts, learners=rest,
                                    explore=explore, radius=radius, zo_max_rollouts=zo_max_rollouts, seed=seed)
            traces.update(res.traces)
        res.traces = {k: traces[k] for k in learners}
        res.settings = dict(res.settings, zo_steps=steps, zo_max_rollouts=zo_max_rollouts, max_rollouts=max_rollouts)
        out[name] = res
    return out
