"""Rollout throughput of lqrlib.sampling, one zeroth-order gradient at polgrad-multinoise's size,
and the full sample-efficiency verdict (10 seeds) with Recht's anchor.

    python bench/rollouts.py            # throughput and one gradient (about a minute on 2 cores)
    python bench/rollouts.py --quick    # smoke run (a few seconds)
    python bench/rollouts.py --verdict  # the chapter's verdict table at full size, 10 seeds (a few minutes)

Prints
  1. state transitions per second of batched rollouts (lqrlib.sampling.rollout,
     horizon 20, float64, CPU) for n = 2, 4, 48 (m = 1) at batch sizes 1e3 .. 1e6;
     batches with N n > 2^24 entries per state tensor (128 MiB) are skipped;
  2. the time of one two-point zeroth-order gradient estimate from 10^6 rollouts
     of 20 steps at n = 2, m = 1 (the double integrator), the setting of
     TSummersLab/polgrad-multinoise, next to a plain per-rollout Python loop
     (numpy, one rollout at a time) timed on a subset of rollouts and
     extrapolated linearly to 10^6 (said so in the output), and their ratio.
Timings are medians of a few repeats on a shared machine: compare the ratios.
  3. (--verdict) rollouts to relative cost errors 1e-2 and 1e-4 of every learner of
     book/sample_efficiency.py's LEARNERS on the three verdict systems, 10 seeds (median, worst seed,
     median over nominal control's median), whether every iterate of every seed was
     stabilizing, and Recht's anchor (book/recht_anchor.py, 10 seeds). The chapter runs a
     smaller version.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
_BOOK = os.path.join(_ROOT, "book")  # the book's protocol modules (sample_efficiency, recht_anchor)
for _p in (_ROOT, _BOOK, _HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import numpy as np
import torch

import recht_anchor
import sample_efficiency
from _common import median_time
from lqrlib import sampling, systems, vec

HORIZON = 20
MAX_ENTRIES = 2**24


def _system(n):
    if n == 2:
        return systems.double_integrator()
    return systems.stable_random_system(n, 1, seed=n)


def throughput(sizes, batches, repeats):
    print(f"1. batched rollouts, horizon {HORIZON}, float64, torch threads = {torch.get_num_threads()}")
    print(f"{'n':>4} {'batch':>9} {'seconds':>9} {'transitions/s':>14}")
    for n in sizes:
        lqr = _system(n)
        K = torch.zeros(1, n, dtype=torch.float64)
        for N in batches:
            if N * n > MAX_ENTRIES:
                print(f"{n:>4} {N:>9} {'skipped (memory cap 2^24 entries)':>24}")
                continue
            gen = torch.Generator().manual_seed(0)
            t, _, _ = median_time(lambda lqr=lqr, K=K, N=N, gen=gen: sampling.rollout(lqr, K, N, HORIZON, gen),
                                  repeats, warmup=0)
            print(f"{n:>4} {N:>9} {t:>9.4f} {N * HORIZON / t:>14.3e}")


def _loop_zeroth_order(lqr, K, n_dir, radius, rng):
    """polgrad-multinoise style: one rollout at a time in Python/numpy (two-point)."""
    A, B, Q, R = (t.numpy() for t in (lqr.A, lqr.B, lqr.Q, lqr.R))
    L0 = np.linalg.cholesky(lqr.Sigma0.numpy())
    Lw = np.linalg.cholesky(lqr.Sigma_w.numpy())
    K = K.numpy()
    g = np.zeros(K.size)
    d = K.size
    for _ in range(n_dir):
        U = rng.standard_normal(K.shape)
        U *= radius / np.linalg.norm(U)
        x0 = L0 @ rng.standard_normal(2)
        ws = [Lw @ rng.standard_normal(2) for _ in range(HORIZON)]
        J = []
        for Kp in (K + U, K - U):
            x, ret, disc = x0, 0.0, 1.0
            for t in range(HORIZON):
                u = -Kp @ x
                ret += disc * (x @ Q @ x + u @ R @ u)
                x = A @ x + B @ u + ws[t]
                disc *= lqr.gamma
            J.append(ret)
        g += (J[0] - J[1]) * U.reshape(-1, order="F")
    return d / (2 * radius**2) * g / n_dir


def zeroth_order(rollouts, loop_rollouts, repeats):
    lqr = systems.double_integrator()
    K = torch.tensor([[0.2, 0.8]], dtype=torch.float64)
    print(f"\n2. one two-point zeroth-order gradient from {rollouts:.0e} rollouts of {HORIZON} steps, n = 2, m = 1")
    gen = torch.Generator().manual_seed(1)
    est = None

    def batched():
        nonlocal est
        # the loop below replays x0 and the noises for K +- U: the simulator's common random numbers
        est = sampling.zeroth_order_gradient(lqr, K, rollouts // 2, 0.05, HORIZON, gen, common_random_numbers=True)

    t_b, _, _ = median_time(batched, repeats, warmup=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    g_loop = _loop_zeroth_order(lqr, K, loop_rollouts // 2, 0.05, rng)
    t_l = (time.perf_counter() - t0) * rollouts / loop_rollouts
    print(f"   lqrlib.sampling (batched): {t_b:8.3f} s  ({est.rollouts} rollouts, {est.transitions} transitions)")
    print(f"   per-rollout Python loop:   {t_l:8.3f} s  (EXTRAPOLATED from {loop_rollouts} rollouts)")
    print(f"   ratio loop / batched:      {t_l / t_b:8.1f}")
    print(f"   target < 10 s: {'PASS' if t_b < 10 else 'FAIL'}")
    g = vec(lqr.grad(K))  # compared in vec order, whichever shape the estimate has
    v = est.value if est.value.dim() == 1 else vec(est.value)
    print(f"   relative error vs lqr.grad: batched {float(torch.linalg.norm(v - g) / torch.linalg.norm(g)):.3g}"
          f" (truncation at tau = {HORIZON} biases it), loop ({loop_rollouts} rollouts)"
          f" {float(np.linalg.norm(g_loop - g.numpy()) / np.linalg.norm(g.numpy())):.3g}")


def _fmt(x):
    return "never" if not np.isfinite(x) else f"{x:.0f}"


def verdict(seeds=10):
    print(f"\n3. verdict: rollouts (horizon 60) to a relative cost error, {seeds} seeds; median / worst seed; "
          "ratio = median over nominal's median")
    out = sample_efficiency.run_verdict(seeds=seeds)
    rows = sample_efficiency.verdict(out, (1e-2, 1e-4))
    print(f"{'system':<34} {'learner':<20} {'1e-2 med':>8} {'worst':>7} {'ratio':>6} {'1e-4 med':>8} {'worst':>7}"
          f" {'ratio':>6}  stabilizing")
    for r in rows:
        cells = []
        for eps in (1e-2, 1e-4):
            ratio = r["ratio"][eps]
            cells += [_fmt(r["median"][eps]), _fmt(r["worst"][eps]), f"{ratio:.2g}" if np.isfinite(ratio) else "-"]
        print(f"{r['system']:<34} {r['learner']:<20} {cells[0]:>8} {cells[1]:>7} {cells[2]:>6} {cells[3]:>8}"
              f" {cells[4]:>7} {cells[5]:>6}  {'10/10' if r['stabilizing'] else 'no'}")
    for name, res in out.items():
        print(f"   {name}: zeroth-order steps tuned on other seeds: {res.settings['zo_steps']}")
    a = recht_anchor.recht_anchor(seeds=seeds)
    print(f"\n   Recht's anchor ({seeds} seeds, undiscounted, horizon 10, x0 = (-1, 0), noise 1e-2 randn):")
    e1 = a.median_error_at("nominal", 1)
    print(f"   nominal control from 1 open-loop rollout: median relative error {e1:.2e}")
    for k in ("policy_gradient", "random_search"):
        reach = a.traces[k].reached(e1)
        print(f"   {k}: median error at 5000 rollouts {a.median_error_at(k, 5000):.2e}, worst seed "
              f"{np.max(a.traces[k].error_at([5000])):.2e}, unstable share {a.unstable_share_at(k, 5000):.1f}; "
              f"rollouts to match nominal's 1-rollout error: median {_fmt(np.median(reach))}, "
              f"{int(np.isfinite(reach).sum())} of {seeds} seeds within 5000")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    p.add_argument("--verdict", action="store_true", help="the full verdict table and Recht's anchor")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    if a.verdict:
        verdict()
    elif a.quick:
        throughput((2, 48), (1000, 10000), 1)
        zeroth_order(20000, 400, 1)
    else:
        throughput((2, 4, 48), (1000, 10000, 100000, 1000000), 3)
        zeroth_order(1000000, 4000, 3)


if __name__ == "__main__":
    main()
