"""Cost of issue 16's error estimates on the ordinary path, measured side by side.

    python bench/estimates.py            # full run (about a minute on 2 cores)
    python bench/estimates.py --quick    # smoke run (< 20 s)

Every timing is taken twice, interleaved, on the same data in one run: with
the accuracy checks on (``LQR(..., check_accuracy=True)``, the library
default) and off (``check_accuracy=False``: no estimate and no warning, the
Stein solver's own check included), in adjacent pairs; the median of the
pairs' ratios on / off is printed. The tasks:

  point   a fresh PolicyPoint's cost, gradient and exact Hessian (structured)
  hvp     a fresh PolicyPoint's gradient and four Hessian-vector products
  kstar   optimal_gain (scipy DARE, Hewer polishing; the K* estimate is added)
  kron    cost, gradient and Hessian with backend="kronecker" (small n only)

on the bench family (bench/_common.FAMILY_DOC) at its evaluation gain, on
the two buildings at K* and on the pendulum at K* and at 1.5 K*. Target
(issue 25): over every task, a median ratio within 1.10 and the largest
within 1.25; the ordinary path (the structured backend: point, hvp, kstar)
and the literal path (kron) are also reported apart.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

# numpy's and scipy's BLAS pinned to one thread, like torch's below: with two on the
# shared 2-core machine, scipy's DARE at n = 64 took 35 to 140 ms from call to call
# (28 ms, steady, with one), which drowns a ratio of a few per cent
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
for _p in (_ROOT, _HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import torch

from _common import evaluation_gain, machine_info, table, well_posed
from lqrlib import LQR, PolicyPoint, systems

MEDIAN_TARGET, WORST_TARGET = 1.10, 1.25


def unchecked(lqr):
    """The same problem (the same tensors) with ``check_accuracy=False``."""
    return LQR(lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma, backend=lqr.backend,
               check_accuracy=False)


def paired(fns, repeats, budget):
    """Medians of ``fns[True]()`` (checks on) and ``fns[False]()`` (off), and of their ratio, call by call.

    The two run in adjacent pairs (the order alternating from pair to pair),
    and the ratio is the median of the pairs' ratios: on a shared machine the
    load changes from second to second, and a pair sees the same load. At
    least ``repeats`` pairs, more for fast tasks (up to about ``budget``
    seconds of calls, at most 1000 pairs).
    """
    for flag in (True, False):  # warm-up of both
        t0 = time.perf_counter()
        fns[flag]()
    repeats = max(repeats, min(1000, int(budget / (2 * max(time.perf_counter() - t0, 1e-6)))))
    on, off = [], []
    for i in range(repeats):
        for flag in ((True, False) if i % 2 else (False, True)):
            t0 = time.perf_counter()
            fns[flag]()
            (on if flag else off).append(time.perf_counter() - t0)
    return statistics.median(on), statistics.median(off), statistics.median(a / b for a, b in zip(on, off))


def tasks(lqr, K, kron):
    def point():
        pt = PolicyPoint(lqr, K, "structured")
        return pt.cost, pt.grad, pt.hessian

    V = torch.randn(4, lqr.m, lqr.n, generator=torch.Generator().manual_seed(0), dtype=lqr.dtype)

    def hvp():
        pt = PolicyPoint(lqr, K, "structured")
        return pt.grad, pt.hvp(V)

    def kstar():
        return lqr.optimal_gain()

    out = {"point": point, "hvp": hvp, "kstar": kstar}
    if kron:
        def kronecker():
            pt = PolicyPoint(lqr, K, "kronecker")
            return pt.cost, pt.grad, pt.hessian

        out["kron"] = kronecker
    return out


def fmt(t):
    return f"{t * 1e3:.2f} ms" if t < 1 else f"{t:.3f} s"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    reps, budget = (5, 0.1) if args.quick else (15, 1.0)
    print("\n".join(machine_info()))
    cases = []
    for n, m in ([(8, 2), (32, 2)] if args.quick else [(8, 2), (16, 2), (32, 3), (64, 3)]):
        lqr, g = well_posed(n, m, 0)
        K, _ = evaluation_gain(lqr, g)
        cases.append((f"family n={n} m={m}", lqr, K, n <= 16))
    for name, make in (("shear building", systems.shear_building), ("SLICOT building", systems.slicot_building)):
        lqr = make()
        Ks = lqr.optimal_gain()
        cases.append((f"{name} at K*", lqr, Ks, False))
    pend = systems.pendulum()
    Ks = pend.optimal_gain()
    cases += [("pendulum at K*", pend, Ks, True), ("pendulum at 1.5 K*", pend, 1.5 * Ks, False)]
    rows, ratios = [], {"ordinary": [], "literal": []}
    for label, lqr, K, kron in cases:
        checked, quiet = tasks(lqr, K, kron), tasks(unchecked(lqr), K, kron)
        for task in checked:
            if args.quick and task == "kstar" and lqr.n > 32:
                continue
            on, off, ratio = paired({True: checked[task], False: quiet[task]}, reps, budget)
            ratios["literal" if task == "kron" else "ordinary"].append(ratio)
            rows.append([label, task, fmt(off), fmt(on), f"{ratio:.3f}"])
    print()
    print(table(["problem", "task", "check_accuracy=False", "check_accuracy=True", "ratio"], rows))
    print()
    for path, r in ratios.items():
        print(f"{path} path: median ratio {statistics.median(r):.3f}, largest {max(r):.3f}")
    r = ratios["ordinary"] + ratios["literal"]
    med, worst = statistics.median(r), max(r)
    verdict = "PASS" if med <= MEDIAN_TARGET and worst <= WORST_TARGET else "ABOVE"
    print(f"every task: median ratio {med:.3f} (target {MEDIAN_TARGET}), largest {worst:.3f} "
          f"(target {WORST_TARGET}): {verdict}")


if __name__ == "__main__":
    main()
