"""Structured gains: exact Newton against Gauss-Newton (= the classical iteration), gradient,
Newton-CG and scipy's BFGS / trust-ncg, measured side by side in one run.

    python bench/structured_gains.py            # full run (about 5 minutes on the loaded 2-core dev machine)
    python bench/structured_gains.py --quick    # smoke run (< 30 s)
    python bench/structured_gains.py --scale    # the building at N = 10, 25, 50, 100 (see scale_main), then the
                                                # small examples (1e-10 within 10 iterations); 25 to 30 CPU minutes
    python bench/structured_gains.py --scale --sizes 100 --no-small   # one size only (--slow-starts: fewer starts
                                                                      # for the methods other than Newton-CG)
    python bench/structured_gains.py --scale --quick    # the same at N = 4, 8 (< 1 minute)

Two problems (lqrlib.systems):
  building  story_actuator_building(N) (a shear building with one actuator per floor, n = 2N,
            m = N), decentralized gain SparsityPattern(neighbour_pattern(N, 1)): actuator i sees
            the drifts and drift rates of stories i-1, i, i+1;
  example   output_feedback_example() (n = 3, m = 1, two outputs: F has two entries).
Starts: 10 per problem, seeded; building theta0 = 0.1 N(0, I) (redrawn until gamma-stabilizing;
K = 0 is stabilizing, the open loop is stable), example theta0 uniform in [-2, 2]^2 (redrawn
until stabilizing). Stopping: the relative gradient |grad_theta J| max(|theta|, 1) / J <= tol
(lqrlib.relative_gradient; tol = 1e-8; the Newton rows also to 1e-10 for the moonshot).
Seconds: the median over --repeats runs of each start, then the median over starts; ratios are
medians of per-start ratios to exact Newton.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
for _p in (_ROOT, _HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import numpy as np
import scipy.linalg
import torch

from _common import machine_info, table  # (also puts book/ on sys.path)
from baselines import classical_iteration, minimize  # the book's baselines (book/baselines.py)
from lqrlib import OutputFeedback, SparsityPattern, run, systems
from lqrlib.linalg import SteinSolver


def _run(rule, **kw):
    """``callable(lqr, pol, theta0, tol, max_iter) -> lqrlib.History`` for one rule of lqrlib.run."""
    return lambda lqr, p, t, tol, it: run(lqr, t, rule, policy=p, grad_tol=tol, max_iter=it, **kw)


#: name -> (callable(lqr, pol, theta0, tol, max_iter) -> lqrlib.History)
METHODS = {
    "gradient": _run("gradient"),
    "Gauss-Newton (unit step)": _run("gauss_newton", line_search="fixed"),
    "classical (scipy Lyapunov)": lambda lqr, p, t, tol, it: classical_iteration(
        lqr, p, t, grad_tol=tol, max_iter=it),
    "Gauss-Newton (Armijo)": _run("gauss_newton"),
    "Newton (diagonal damping)": _run("newton"),
    "Newton (eigen modification)": _run("newton", damping="eigen"),
    "Newton or Gauss-Newton (better unit step)": _run("newton_gn"),
    "Newton-CG (hvp)": _run("newton_cg"),
    "scipy BFGS": lambda lqr, p, t, tol, it: minimize(lqr, p, t, "BFGS", grad_tol=tol, max_iter=it),
    "scipy trust-ncg (hvp)": lambda lqr, p, t, tol, it: minimize(lqr, p, t, "trust-ncg", grad_tol=tol, max_iter=it),
}
BASE = "Newton (diagonal damping)"
HYBRID = "Newton or Gauss-Newton (better unit step)"


def problems(n_stories, n_starts):
    out = {}
    lqr = systems.story_actuator_building(n_stories)
    pol = SparsityPattern(systems.neighbour_pattern(n_stories, 1))
    rng = np.random.default_rng(0)
    starts = []
    while len(starts) < n_starts:
        t = torch.as_tensor(0.1 * rng.standard_normal(pol.p))
        if lqr.is_stabilizing(pol.gain(t)):
            starts.append(t)
    out["building"] = (lqr, pol, starts)
    lqr, C = systems.output_feedback_example()
    pol = OutputFeedback(C, 1)
    rng = np.random.default_rng(1)
    starts = []
    while len(starts) < n_starts:
        t = torch.as_tensor(rng.uniform(-2, 2, 2))
        if lqr.is_stabilizing(pol.gain(t)):
            starts.append(t)
    out["example"] = (lqr, pol, starts)
    return out


def _median(xs):
    """The median, or nan for no values (a method that never converged)."""
    return statistics.median(xs) if xs else math.nan


def tail_rate(h):
    """Median contraction |g_{k+1}| / |g_k| over the last iterations with |g| in [1e-9, 1e-3] |g0| (linear rate)."""
    r = h.relative_grad
    ks = [k for k in range(len(r) - 1) if 1e-9 < r[k] < 1e-3]
    return statistics.median(r[k + 1] / r[k] for k in ks) if ks else math.nan


def measure(name, lqr, pol, starts, tol, max_iter, repeats):
    fn = METHODS[name]
    rows = []
    for t0 in starts:
        times, h = [], None
        for _ in range(repeats):
            a = time.perf_counter()
            h = fn(lqr, pol, t0, tol, max_iter)
            times.append(time.perf_counter() - a)
        rows.append({"h": h, "sec": statistics.median(times)})
    return rows


class SteinCount:
    """Counts the right-hand sides of lqrlib's Stein solves (P, Sigma, and two per Hessian-vector product)."""

    def __init__(self):
        self.count, self._orig = 0, SteinSolver._solve

    def __enter__(self):
        def counted(solver, C, adjoint, graph=True):
            self.count += C.numel() // (C.shape[-1] * C.shape[-2])
            return self._orig(solver, C, adjoint, graph)
        SteinSolver._solve = counted
        return self

    def __exit__(self, *exc):
        SteinSolver._solve = self._orig


def riccati_unit(lqr, repeats=3, clock=time.perf_counter):
    """Median seconds (of ``clock``) of one ``scipy.linalg.solve_discrete_are`` on the discounted system."""
    A, B, Q, R = (x.detach().numpy() for x in (lqr.A, lqr.B, lqr.Q, lqr.R))
    g, times = math.sqrt(lqr.gamma), []
    for _ in range(repeats):
        a = clock()
        scipy.linalg.solve_discrete_are(g * A, g * B, Q, R)
        times.append(clock() - a)
    return statistics.median(times)


#: name -> (callable(lqr, pol, theta0, tol, max_iter) -> History, max_iter, largest N it runs at)
SCALE_METHODS = {
    "Newton-CG (preconditioned, hvp)": (_run("newton_cg"), 100, 1000),
    "Newton (assembled Hessian)": (_run("newton"), 100, 25),
    "Newton or Gauss-Newton": (_run("newton_gn"), 100, 25),
    "Gauss-Newton (Armijo) = Moerder-Calise": (_run("gauss_newton"), 100, 1000),
    "scipy L-BFGS-B": (lambda lqr, p, t, tol, it: minimize(lqr, p, t, "L-BFGS-B", grad_tol=tol, max_iter=it),
                       3000, 1000),
    "scipy trust-ncg (hvp)": (lambda lqr, p, t, tol, it: minimize(lqr, p, t, "trust-ncg", grad_tol=tol,
                                                                  max_iter=it), 200, 1000),
}
CG, LBFGS, LOOSE = "Newton-CG (preconditioned, hvp)", "scipy L-BFGS-B", 1e-6


def time_to(h, tol):
    """Seconds until ``h`` first had a relative gradient ``<= tol`` (inf if never)."""
    hit = np.flatnonzero(h.relative_grad <= tol)
    return float(h.time[hit[0]]) if hit.size else math.inf


def scale_main(args):
    """The building at scale: Riccati units, Stein solves and iterations to a relative gradient of 1e-8.

    story_actuator_building(N), SparsityPattern(neighbour_pattern(N, 1)), theta0 = 0.1 N(0, I) (seeded,
    redrawn until gamma-stabilizing); one run per start (medians over starts); the unit is the median of
    three scipy.linalg.solve_discrete_are on the same system, timed in the same run. Seconds are CPU
    seconds of this process (time.process_time; one thread everywhere: torch's and, with
    OPENBLAS_NUM_THREADS=1, scipy's), so that the load of a shared machine does not enter; the time to
    a tolerance is the run's CPU seconds times the share of its wall time (History.time) spent until then.
    L-BFGS-B's line search compares rounded costs and stops short of 1e-8 here, so it is also compared at
    1e-6, from the same runs (the first iterate at or below it). For a sparsity pattern the classical
    iteration's step (E Sigma = 0 on the pattern, P and Sigma frozen) is the
    Gauss-Newton step, so Moerder and Calise's step control is Gauss-Newton with Armijo (one row).
    ``--slow-starts`` caps the starts of the methods other than Newton-CG at the largest N.
    """
    sizes = (4, 8) if args.quick else tuple(args.sizes)
    tol, summary = 1e-8, []
    for N in sizes:
        lqr, pol, starts = next(iter(problems(N, 2 if args.quick else args.starts).values()))
        unit = riccati_unit(lqr, clock=time.process_time)
        print(f"\n== N = {N}: n = {lqr.n}, m = {lqr.m}, p = {pol.p}; one Riccati solve (scipy DARE) = "
              f"{unit:.3g} CPU s; {len(starts)} starts ==")
        res = {}
        for name, (fn, cap, largest) in SCALE_METHODS.items():
            if N > largest:
                continue
            use = starts if name == CG or N < max(sizes) else starts[:args.slow_starts]
            rows = []
            for t0 in use:
                with SteinCount() as sc:
                    a = time.process_time()
                    h = fn(lqr, pol, t0, tol, cap)
                    sec = time.process_time() - a
                rows.append({"h": h, "sec": sec, "units": sec / unit, "stein": sc.count})
            res[name] = rows
        for rows in res.values():
            for r in rows:
                share = r["sec"] / float(r["h"].time[-1]) / unit  # CPU seconds per wall second, in units
                r["tight"], r["loose"] = time_to(r["h"], tol) * share, time_to(r["h"], LOOSE) * share
        out = []
        for name, rows in res.items():
            conv = [r for r in rows if r["h"].converged]
            ratio, ratio6 = (_median([res[LBFGS][i][key] / r[key] for i, r in enumerate(rows[:len(res[LBFGS])])
                                      if math.isfinite(r[key] + res[LBFGS][i][key])]) for key in ("tight", "loose"))
            out.append([name, f"{len(conv)}/{len(rows)}", f"{_median([r['h'].iterations for r in rows]):.0f}",
                        f"{_median([r['stein'] for r in rows]):.0f}", f"{_median([r['sec'] for r in conv]):.3g}",
                        f"{_median([r['units'] for r in conv]):.3g}", f"{ratio:.3g}",
                        f"{_median([r['loose'] for r in rows if math.isfinite(r['loose'])]):.3g}", f"{ratio6:.3g}",
                        f"{max(r['h'].relative_grad[-1] for r in rows):.1e}"])
        print("iterations and Stein solves: medians over all runs (to 1e-8 or the stop); CPU s and Riccati units: "
              "over the runs that reached 1e-8")
        print(table(["method", "reached", "iterations", "Stein solves", "CPU s", "Riccati units",
                     "L-BFGS-B / it", "units to 1e-6", "L-BFGS-B / it (1e-6)", "worst final"], out))
        print("L-BFGS-B stop reasons: " + "; ".join(sorted({r["h"].reason for r in res[LBFGS]})))
        cg = res[CG]
        summary.append((N, sum(r["h"].converged and r["units"] <= 50 for r in cg), len(cg),
                        max(r["units"] for r in cg), min((res[LBFGS][i]["loose"] / r["loose"] for i, r in
                                                          enumerate(cg[:len(res[LBFGS])])), default=math.nan)))
    print("\n== Newton-CG: starts to 1e-8 within 50 Riccati units; the worst; the least L-BFGS-B time / its ==")
    for N, ok, k, worst, least in summary:
        print(f"N = {N:3d}: {ok}/{k} starts within 50 units (worst {worst:.3g}); "
              f"L-BFGS-B / Newton-CG time to 1e-6 >= {least:.3g}")
    N, ok, k, worst, least = summary[-1]
    print(f"moonshot at N = {N}: {ok}/{k} starts within 50 Riccati units: {'PASS' if ok == k else 'FAIL'}; "
          f"L-BFGS-B >= 3x slower from every start (to 1e-6: it does not reach 1e-8): "
          f"{'PASS' if least >= 3 else 'FAIL'} (least ratio {least:.3g})")
    if not args.no_small:
        small_examples(args)


def small_examples(args):
    """The moonshot's second half: starts from which a second-order rule reaches 1e-10 within 10 iterations.

    The output-feedback example (theta0 uniform in [-2, 2]^2), the decentralized building at N = 6 and 10
    (theta0 = 0.1 N(0, I)) and output feedback on stable_random_system(8, 2, seed) with a random 4 x 8 C
    (theta0 = 0.3 N(0, I)), all redrawn until gamma-stabilizing; ``--small-starts`` starts each.
    """
    n = 4 if args.quick else args.small_starts
    cases = {f"building N = {N}": problems(N, n)["building"] for N in ((4,) if args.quick else (6, 10))}
    cases["output-feedback example"] = problems(4, n)["example"]
    for seed in range(1 if args.quick else 3):
        lqr = systems.stable_random_system(8, 2, seed)
        rng = np.random.default_rng(100 + seed)
        pol, starts = OutputFeedback(rng.standard_normal((4, 8)), 2), []
        while len(starts) < n:
            t = torch.as_tensor(0.3 * rng.standard_normal(pol.p))
            if lqr.is_stabilizing(pol.gain(t)):
                starts.append(t)
        cases[f"random output feedback, seed {seed}"] = (lqr, pol, starts)
    rules = ("newton", "newton_gn", "newton_cg")
    print("\n== small examples: starts reaching a relative gradient of 1e-10 within 10 iterations ==")
    out, totals = [], dict.fromkeys(rules, 0)
    for case, (lqr, pol, starts) in cases.items():
        row = [case, f"n = {lqr.n}, p = {pol.p}"]
        for rule in rules:
            ok = sum(run(lqr, t, rule, policy=pol, grad_tol=1e-10, max_iter=10).converged for t in starts)
            totals[rule] += ok
            row.append(f"{ok}/{len(starts)}")
        out.append(row)
    total = sum(len(c[2]) for c in cases.values())
    out.append(["all", ""] + [f"{totals[r]}/{total} ({100 * totals[r] / total:.0f} %)" for r in rules])
    print(table(["problem", "size"] + list(rules), out))
    best = max(rules, key=totals.get)
    print(f"moonshot (>= 95 % of starts, one rule): {best} {totals[best]}/{total}: "
          f"{'PASS' if totals[best] >= 0.95 * total else 'FAIL'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 starts, 4 stories, 1 repeat")
    ap.add_argument("--scale", action="store_true", help="the building at N = 10, 25, 50, 100 (scale_main)")
    ap.add_argument("--slow-starts", type=int, default=10, help="starts of the other methods at the largest N")
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 25, 50, 100], help="stories N (--scale)")
    ap.add_argument("--no-small", action="store_true", help="--scale without the small examples")
    ap.add_argument("--stories", type=int, default=6)
    ap.add_argument("--starts", type=int, default=10)
    ap.add_argument("--small-starts", type=int, default=20, help="starts per small example (--scale)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    args = ap.parse_args(argv)
    if args.quick:
        args.stories, args.starts, args.repeats = 4, 3, 1
    if args.threads:
        torch.set_num_threads(args.threads)
    print("\n".join(machine_info()))
    if args.scale:
        return scale_main(args)
    tol = 1e-8
    caps = {"gradient": 300 if args.quick else 2000}
    verdict = {}
    for prob, (lqr, pol, starts) in problems(args.stories, args.starts).items():
        print(f"\n== {prob}: n = {lqr.n}, m = {lqr.m}, p = {pol.p} parameters, {len(starts)} starts, "
              f"tol = {tol:g} (relative gradient), {args.repeats} repeat(s) ==")
        print("evaluations = closed-loop evaluations (P, Sigma at a new gain; scipy: objective calls); "
              "tail rate = median |g_k+1|/|g_k| once the relative gradient is in (1e-9, 1e-3)")
        res = {}
        for name in METHODS:
            if name.startswith("classical") and not isinstance(pol, OutputFeedback):
                continue
            # gradient descent is slow and far from the others: timed once per start
            reps = 1 if name == "gradient" else args.repeats
            res[name] = measure(name, lqr, pol, starts, tol, caps.get(name.split()[0], 500), reps)
        # the best stationary point found, and who reached it
        J_best = min(r["h"].cost[-1] for rows in res.values() for r in rows if r["h"].converged)
        base = {i: r["sec"] for i, r in enumerate(res[BASE])}
        out = []
        for name, rows in res.items():
            conv = [r for r in rows if r["h"].converged]
            same = sum(abs(r["h"].cost[-1] - J_best) <= 1e-7 * abs(J_best) for r in conv)
            ratio = _median([r["sec"] / base[i] for i, r in enumerate(rows)
                             if r["h"].converged and res[BASE][i]["h"].converged])
            out.append([name, f"{len(conv)}/{len(rows)}", f"{same}",
                        f"{_median([r['h'].iterations for r in conv]):.0f}",
                        f"{_median([r['h'].evaluations[-1] for r in conv]):.0f}",
                        f"{_median([r['sec'] for r in conv]):.3g}", f"{ratio:.2f}",
                        f"{_median([tail_rate(r['h']) for r in conv]):.2g}",
                        f"{max(r['h'].relative_grad[-1] for r in rows):.1e}"])
        print(table(["method", "reached", "at best J", "iterations", "evaluations", "seconds", "x Newton",
                     "tail rate", "worst final"], out))
        # BFGS's line search compares two rounded costs and may stop ("precision loss") before 1e-8:
        # seconds to a looser tolerance as well, where it still resolves the decrease
        loose = 1e-6
        sub = {name: measure(name, lqr, pol, starts, loose, 500, args.repeats)
               for name in (BASE, HYBRID, "Gauss-Newton (Armijo)", "scipy BFGS", "scipy trust-ncg (hvp)")}
        bf = sub["scipy BFGS"]
        rows2 = []
        for name, rows in sub.items():
            ok = [i for i, r in enumerate(rows) if r["h"].converged and bf[i]["h"].converged]
            rows2.append([name, f"{sum(r['h'].converged for r in rows)}/{len(rows)}",
                          f"{statistics.median(r['sec'] for r in rows if r['h'].converged):.3g}",
                          f"{statistics.median(bf[i]['sec'] / rows[i]['sec'] for i in ok):.2f}" if ok else "nan"])
        print(f"to relative gradient {loose:g}:")
        print(table(["method", "reached", "seconds", "BFGS seconds / its seconds"], rows2))
        print("BFGS stop reasons at 1e-8: " + "; ".join(sorted({r["h"].reason for r in res["scipy BFGS"]})))
        # the moonshot: Newton to 1e-10 in <= 10 iterations, and BFGS's seconds over Newton's
        for name in (BASE, HYBRID):
            hs = [METHODS[name](lqr, pol, t0, 1e-10, 100) for t0 in starts]
            ok = sum(h.converged and h.iterations <= 10 for h in hs)
            print(f"{name} to 1e-10: {sum(h.converged for h in hs)}/{len(hs)} reached it, {ok}/{len(hs)} "
                  f"within 10 iterations (iterations {sorted(h.iterations for h in hs)})")
            b = [r["sec"] / sub[name][i]["sec"] for i, r in enumerate(sub["scipy BFGS"])
                 if r["h"].converged and sub[name][i]["h"].converged]
            verdict[(prob, name)] = (ok, len(hs), statistics.median(b) if b else math.nan)
    print("\n== moonshot: Newton to 1e-10 in <= 10 iterations from >= 95 % of starts; faster than BFGS (building) ==")
    for (prob, name), (ok, n, bfgs) in verdict.items():
        print(f"{prob:9s} {name:42s} {ok}/{n} starts: {'PASS' if ok >= 0.95 * n else 'FAIL'};  "
              f"BFGS seconds / its seconds to {1e-6:g} (median over starts) = {bfgs:.2f}"
              + (f" ({'PASS' if bfgs > 1 else 'FAIL'})" if prob == "building" else ""))


if __name__ == "__main__":
    main()
