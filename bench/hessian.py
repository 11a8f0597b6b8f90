"""Timing of the exact Hessian: the structured O(n^3) path against the paper's
Kronecker forms, measured side by side in one run.

    python bench/hessian.py            # full run (a few minutes on 2 cores)
    python bench/hessian.py --quick    # smoke run for CI (< 30 s)

Tables (see bench/README.md for what each one measures):
  1. one exact Hessian at n = 48, m = 1: structured vs kronecker
  2. (one structured Hessian from scratch) / (the Stein solves for P and Sigma)
  3. one exact Hessian at n = 256, m = 3: time and peak memory (child process)
  4. one Hessian-vector product at n = 1024, m = 4, checked by finite differences
  5. fitted growth exponents of both paths
and a summary of the requirements with PASS/FAIL. ``--strict`` makes any FAIL
exit with status 1 (timings on a shared machine are noisy: off by default).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
for _p in (_ROOT, _HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import torch

from _common import (
    FAMILY_DOC,
    evaluation_gain,
    fit_exponent,
    machine_info,
    median_time,
    table,
    well_posed,
)
from harness import proc_status_bytes
from lqrlib import PolicyPoint, structured
from lqrlib.riccati import riccati_gain

# The reconstruction's reported times of one exact Hessian (kronecker), n = 8..48.
RECON_N = [8, 16, 24, 32, 48]
RECON_T = [0.0012, 0.0052, 0.0761, 0.1693, 1.2307]


def fmt_t(t):
    """Seconds with a unit that keeps 3 significant figures readable."""
    if t < 1e-3:
        return f"{t * 1e6:.1f} us"
    if t < 1:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.3f} s"


def rel(a, b):
    return float(torch.linalg.norm(a - b) / torch.linalg.norm(b))


# -- systems and gains ------------------------------------------------------

_SYSTEMS = {}
#: Largest n whose K* comes from scipy's DARE (set from the Config).
DARE_MAX = [512]


def gain_kind(n):
    return "K* (DARE)" if n <= DARE_MAX[0] else "2 Hewer steps from K = 0"


def system(n, m, seed=None):
    """``(lqr, K, K*)`` for ``well_posed(n, m, seed=n)``, cached per run.

    ``K = K* + 10 % perturbation``. K* comes from scipy's DARE for
    n <= DARE_MAX (512; 64 with --quick). Beyond that (DARE takes minutes at
    n = 1024) K* is replaced by two Hewer policy-iteration steps from K = 0,
    each one Stein solve, O(n^3); A is open-loop stable, so K = 0 is
    stabilizing and every step stays so.
    """
    seed = n if seed is None else seed
    key = (n, m, seed)
    if key not in _SYSTEMS:
        lqr, g = well_posed(n, m, seed)
        if n <= DARE_MAX[0]:
            K, Kstar = evaluation_gain(lqr, g)
        else:
            Kh = torch.zeros(m, n, dtype=lqr.dtype)
            for _ in range(2):
                Kh = riccati_gain(lqr, PolicyPoint(lqr, Kh, "structured").P)
            D = torch.randn(Kh.shape, generator=g, dtype=Kh.dtype)
            D = D * (0.1 * float(torch.linalg.norm(Kh)) / float(torch.linalg.norm(D)))
            while not lqr.is_stabilizing(Kh + D):
                D = D / 2
            K, Kstar = Kh + D, Kh
        _SYSTEMS[key] = (lqr, K, Kstar)
    return _SYSTEMS[key]


def structured_hessian(lqr, K):
    """One exact Hessian from scratch (fresh point: Stein solves included)."""
    return PolicyPoint(lqr, K, "structured").hessian


def kronecker_hessian(lqr, K):
    return PolicyPoint(lqr, K, "kronecker").hessian


def stein_solves(lqr, K):
    """P and Sigma alone at a fresh point (SteinSolver construction included)."""
    pt = PolicyPoint(lqr, K, "structured")
    return pt.P, pt.Sigma


def fallback_hessian(lqr, K):
    """The exact Hessian from scratch with Lambda by ``mn`` batched directional solves."""
    pt = PolicyPoint(lqr, K, "structured")
    Lam = structured._transition_by_directions(pt.stein, lqr.B, pt.Acl, pt.Sigma, pt.E, lqr.gamma)
    H = pt.gauss_newton + lqr.gamma * Lam
    return (H + H.mT) / 2


def eig_cond(lqr, K):
    _, V = torch.linalg.eig(lqr.A - lqr.B @ K)
    return float(torch.linalg.cond(V))


# -- child process for peak memory --------------------------------------------


def _proc_status(field):
    """A ``kB`` field of /proc/self/status (Linux)."""
    return proc_status_bytes(field) // 1024


def child_main(argv):
    """``--_child MODE n m seed Kfile repeats threads``: print one JSON line.

    MODE ``baseline``: import torch and lqrlib, build the system, load K, stop.
    MODE ``hessian``: the same, then one exact Hessian (timed), then repeats.
    Memory is read from /proc/self/status (VmHWM, VmRSS; Linux), because
    ``ru_maxrss`` of a child on Linux also counts the parent's RSS at fork.
    """
    mode, n, m, seed, kfile, repeats, threads = argv
    n, m, seed, repeats, threads = int(n), int(m), int(seed), int(repeats), int(threads)
    torch.set_num_threads(threads)
    lqr, _ = well_posed(n, m, seed)
    K = torch.load(kfile)
    out = {"mode": mode, "hwm_setup_kb": _proc_status("VmHWM")}
    if mode == "hessian":
        # Reset the high-water mark to the current RSS (clear_refs "5"), so
        # VmHWM afterwards is the peak during the Hessian alone.
        out["rss_now_kb"] = _proc_status("VmRSS")
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        t0 = time.perf_counter()
        H = structured_hessian(lqr, K)
        out["t_first"] = time.perf_counter() - t0
        out["hwm_hessian_kb"] = _proc_status("VmHWM")
        out["shape"] = list(H.shape)
        out["finite"] = bool(torch.isfinite(H).all())
        del H
        if repeats > 0:
            out["t_median"], out["repeats"], _ = median_time(
                lambda lqr=lqr, K=K: structured_hessian(lqr, K), repeats, 0)
        out["hwm_final_kb"] = max(out["hwm_setup_kb"], _proc_status("VmHWM"))
    else:
        out["hwm_final_kb"] = _proc_status("VmHWM")
    out["ru_maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps(out))


def run_child(mode, n, m, seed, kfile, repeats):
    cmd = [sys.executable, os.path.abspath(__file__), "--_child", mode, str(n), str(m), str(seed),
           kfile, str(repeats), str(torch.get_num_threads())]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([_ROOT, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"child {mode} failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


# -- the five tables ------------------------------------------------------------


def section1(cfg, results):
    n, m = 48, 1
    lqr, K, Kstar = system(n, m)
    print(f"\n[1] One exact Hessian at n = {n}, m = {m} ({n * m} parameters), fresh PolicyPoint each time")
    gs = float(torch.linalg.norm(PolicyPoint(lqr, Kstar, "structured").grad))
    gk = float(torch.linalg.norm(PolicyPoint(lqr, K, "structured").grad))
    print(f"    check of K* (DARE): rho(sqrt(gamma) Acl*) = {lqr.discounted_radius(Kstar):.4f}, "
          f"|grad J(K*)| = {gs:.1e} vs |grad J(K)| = {gk:.1e} at the evaluation gain")
    print(f"    eigenvector condition number of Acl: {eig_cond(lqr, K):.3g} "
          f"(eigenbasis path used when <= {structured.COND_MAX:g})")
    ts, rs, Hs = median_time(lambda: structured_hessian(lqr, K), cfg.reps_fast)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        ts1, rs1, _ = median_time(lambda: structured_hessian(lqr, K), cfg.reps_fast)
    finally:
        torch.set_num_threads(threads)
    tk, rk, Hk = median_time(lambda: kronecker_hessian(lqr, K), cfg.reps_kron48, cfg.warm_kron)
    pt = PolicyPoint(lqr, K, "structured")
    share = float(torch.linalg.norm(lqr.gamma * pt.transition_term) / torch.linalg.norm(pt.hessian))
    d = rel(Hs, Hk)
    rows = [
        ["structured", fmt_t(ts), rs, threads, f"{tk / ts:.0f}x"],
        ["structured, 1 thread", fmt_t(ts1), rs1, 1, f"{tk / ts1:.0f}x"],
        ["kronecker", fmt_t(tk), rk, threads, "1x"],
    ]
    print(table(["backend", "median", "repeats", "threads", "kronecker / this"], rows))
    if ts > 3 * ts1:
        print(f"    NOTE: {threads} threads is {ts / ts1:.0f}x slower than 1 thread: thread contention in the many")
        print("    small MKL calls (48 x 48 matmuls, LU, eig) when the machine is loaded; see bench/README.md")
    print(f"    |H_structured - H_kronecker|_F / |H_kronecker|_F = {d:.2e}")
    print(f"    |gamma Lambda|_F / |Hessian|_F = {share:.3f} (K = K* + 10 %, so Lambda is not zero)")

    # Where the structured time goes (cumulative cached properties, fresh point).
    stages = ["__init__ (rho via eigvals)", "stein (powers)", "P", "Sigma", "E", "gauss_newton",
              "transition_term (eig, inv, contraction)", "hessian (sum, symmetrize)"]
    acc = {s: [] for s in stages}
    for _ in range(cfg.reps_fast):
        t0 = time.perf_counter()
        p = PolicyPoint(lqr, K, "structured")
        t = [time.perf_counter()]
        for attr in ("stein", "P", "Sigma", "E", "gauss_newton", "transition_term", "hessian"):
            getattr(p, attr)
            t.append(time.perf_counter())
        for s, a, b in zip(stages, [t0] + t[:-1], t):
            acc[s].append(b - a)
    rows = [[s, fmt_t(sorted(v)[len(v) // 2])] for s, v in acc.items()]
    print("    breakdown of the structured Hessian (median per stage, same repeats):")
    print("    " + table(["stage", "median"], rows).replace("\n", "\n    "))
    results.update(s_48=ts, s_48_1t=ts1, k_48=tk, k_48_reps=rk, diff_48=d)


def section2(cfg, results):
    print("\n[2] (one exact Hessian from scratch) / (Stein solves for P and Sigma alone), m = 1")
    print("    solves = fresh PolicyPoint's .P and .Sigma (SteinSolver construction included);")
    print("    fallback = the same Hessian with Lambda from structured._transition_by_directions;")
    print("    the calls are interleaved (solves, hessian[, fallback]) per repeat and each ratio is the")
    print("    median of the per-repeat ratios, so that load changes hit numerator and denominator alike")
    rows, ns, ratios, fb_ns, fb_ratios = [], [], [], [], []
    med = statistics.median
    for n in cfg.s2_sizes:
        lqr, K, _ = system(n, 1)
        reps = cfg.reps_fast if n <= 128 else cfg.reps_mid
        with_fb = n in cfg.fb_sizes
        fb_reps = cfg.reps_fast if n <= 48 else (cfg.reps_mid if n <= 128 else cfg.reps_slow)
        # warm-up (the fallback at the largest size is warm from the smaller ones)
        stein_solves(lqr, K)
        H = structured_hessian(lqr, K)
        if with_fb and n <= 128:
            fallback_hessian(lqr, K)
        tsv, th, tf, rh, rf = [], [], [], [], []
        for i in range(max(reps, fb_reps if with_fb else 0)):
            a, _, _ = median_time(lambda lqr=lqr, K=K: stein_solves(lqr, K), 1, 0)
            if i < reps:
                b, _, H = median_time(lambda lqr=lqr, K=K: structured_hessian(lqr, K), 1, 0)
                tsv.append(a)
                th.append(b)
                rh.append(b / a)
            if with_fb and i < fb_reps:
                c, _, Hf = median_time(lambda lqr=lqr, K=K: fallback_hessian(lqr, K), 1, 0)
                tf.append(c)
                rf.append(c / a)
        row = [n, fmt_t(med(tsv)), fmt_t(med(th)), reps, f"{med(rh):.2f}"]
        ns.append(n)
        ratios.append(med(rh))
        if with_fb:
            row += [fmt_t(med(tf)), fb_reps, f"{med(rf):.1f}", f"{rel(Hf, H):.1e}"]
            fb_ns.append(n)
            fb_ratios.append(med(rf))
        else:
            row += ["-", "-", "-", "-"]
        rows.append(row)
    print(table(["n", "solves", "hessian", "reps", "hess/solves",
                 "fallback", "reps", "fallback/solves", "|Hf-H|/|H|"], rows))
    slope = fit_exponent(ns, ratios)
    fb_slope = fit_exponent(fb_ns, fb_ratios) if len(fb_ns) > 1 else float("nan")
    print(f"    growth of the ratio with n (log-log slope): structured {slope:+.2f}, "
          f"fallback {fb_slope:+.2f} (a ratio growing like n has slope +1)")
    results.update(ratio_max=max(ratios), ratio_slope=slope, fb_slope=fb_slope)


def section3(cfg, results):
    n, m = cfg.mem_n, 3
    lqr, K, _ = system(n, m)
    print(f"\n[3] One exact Hessian at n = {n}, m = {m} ({n * m} parameters): time and peak memory")
    print(f"    gain: {gain_kind(n)} + 10 %")
    print("    in fresh child processes that import torch and lqrlib, build the system and load K;")
    print("    a baseline child stops there (not with --quick), the hessian child then computes the")
    print("    Hessian (+ repeats)")
    with tempfile.TemporaryDirectory() as tmp:
        kfile = os.path.join(tmp, "K.pt")
        torch.save(K, kfile)
        base = None if cfg.quick else run_child("baseline", n, m, n, kfile, 0)
        hess = run_child("hessian", n, m, n, kfile, cfg.reps_mem)
    mb = 1024 / 1e6
    own = (hess["hwm_hessian_kb"] - hess["rss_now_kb"]) * 1024
    diff = own if base is None else (hess["hwm_final_kb"] - base["hwm_final_kb"]) * 1024
    peak = max(diff, own)
    literal = (n * n) ** 2 * 8
    jac = (n * n) * (m * n) * 8
    rows = [
        ["first call (cold child)", fmt_t(hess["t_first"]), 1],
        ["later calls, median", fmt_t(hess["t_median"]), hess["repeats"]],
    ]
    print(table(["structured Hessian", "time", "repeats"], rows))
    print(f"    Hessian shape {tuple(hess['shape'])}, finite: {hess['finite']}, "
          f"eigenvector cond {eig_cond(lqr, K):.3g}")
    rows = [["peak RSS (VmHWM), hessian child", f"{hess['hwm_final_kb'] * mb:.1f} MB"]]
    if base is not None:
        rows += [["peak RSS (VmHWM), baseline child", f"{base['hwm_final_kb'] * mb:.1f} MB"],
                 ["  difference", f"{diff / 1e6:.1f} MB"]]
    rows += [["Hessian's own peak over the RSS just before it", f"{own / 1e6:.1f} MB"],
             ["ru_maxrss, hessian child (not used)", f"{hess['ru_maxrss_kb'] * mb:.0f} MB"]]
    print(table(["memory", "value"], rows))
    print("    own peak: VmHWM reset to VmRSS by /proc/self/clear_refs just before the first Hessian;")
    print("    the child difference also covers the timed repeats. ru_maxrss is not used: on Linux a")
    print("    child's ru_maxrss also counts the parent's RSS at fork.")
    print(f"    literal Kronecker form: T = I - gamma Acl' kron Acl' alone is (n^2)^2 * 8 bytes = "
          f"{literal / 1e9:.1f} GB,")
    print(f"    dvec(P)/dtheta another n^2 * mn * 8 = {jac / 1e9:.2f} GB; lqrlib.kronecker refuses "
          "n^2 x n^2 matrices over 2 GiB")
    results.update(mem_t=max(hess["t_first"], hess["t_median"]), mem_peak=peak, mem_n=n,
                   mem_finite=hess["finite"])


def section4(cfg, results):
    n, m = cfg.hvp_n, cfg.hvp_m
    t0 = time.perf_counter()
    lqr, K, _ = system(n, m)
    tg = time.perf_counter() - t0
    print(f"\n[4] One Hessian-vector product at n = {n}, m = {m} ({n * m} parameters)")
    print(f"    gain: {gain_kind(n)} + 10 % "
          f"(built in {tg:.1f} s, not timed); V random, |V|_F = 1")
    g = torch.Generator().manual_seed(1)
    V = torch.randn(m, n, generator=g, dtype=lqr.dtype)
    V = V / torch.linalg.norm(V)

    def setup():
        pt = PolicyPoint(lqr, K, "structured")
        pt.P, pt.Sigma, pt.E  # noqa: B018
        return pt

    ts, r1, pt = median_time(setup, cfg.reps_hvp, 0)
    th, r2, hv = median_time(lambda: pt.hvp(V), cfg.reps_hvp, 1)
    te = ts + th  # one hvp from scratch = setup + hvp (each median of its own repeats)
    h = 1e-6 * float(torch.linalg.norm(K))
    gp = PolicyPoint(lqr, K + h * V, "structured").grad
    gm = PolicyPoint(lqr, K - h * V, "structured").grad
    fd = (gp - gm) / (2 * h)
    err = rel(hv, fd)
    rows = [
        ["setup: fresh point, P, Sigma, E", fmt_t(ts), r1],
        ["hvp given P, Sigma, E", fmt_t(th), r2],
        ["one hvp from scratch (sum of the two)", fmt_t(te), "-"],
    ]
    print(table(["stage", "median", "repeats"], rows))
    print(f"    central finite difference of the gradient along V (h = 1e-6 |K|_F = {h:.2e}): "
          f"|hvp - fd| / |fd| = {err:.2e}")
    results.update(hvp_t=te, hvp_err=err, hvp_n=n, hvp_m=m)


def section5(cfg, results):
    print("\n[5] Growth of one exact Hessian with n (m = 1); slope of log time against log n")
    kt = []
    for n in cfg.kron_sizes:
        if n == 48 and "k_48" in results:
            kt.append((n, results["k_48"], results["k_48_reps"]))
            continue
        lqr, K, _ = system(n, 1)
        reps = cfg.reps_kron_small if n <= 32 else cfg.reps_kron48
        t, r, _ = median_time(lambda lqr=lqr, K=K: kronecker_hessian(lqr, K), reps, 1 if n <= 32 else cfg.warm_kron)
        kt.append((n, t, r))
    st = []
    for n in cfg.s_sizes:
        lqr, K, _ = system(n, 1)
        reps = cfg.reps_fast if n <= 128 else (cfg.reps_mid if n <= 256 else cfg.reps_slow)
        t, r, _ = median_time(lambda lqr=lqr, K=K: structured_hessian(lqr, K), reps, 1)
        st.append((n, t, r))
    rows = [[f"kronecker n = {n}", fmt_t(t), r] for n, t, r in kt]
    rows += [[f"structured n = {n}", fmt_t(t), r] for n, t, r in st]
    print(table(["one exact Hessian", "median", "repeats"], rows))

    def fits(pairs):
        ns, ts = [p[0] for p in pairs], [p[1] for p in pairs]
        return fit_exponent(ns, ts), fit_exponent(ns[-3:], ts[-3:]), ns

    k_all, k_last, kn = fits(kt)
    s_all, s_last, sn = fits(st)
    kd = dict((n, t) for n, t, _ in kt)
    rows = [
        ["kronecker", f"{kn[0]}..{kn[-1]}", f"{k_all:.2f}", f"{kn[-3]},{kn[-2]},{kn[-1]}", f"{k_last:.2f}"],
        ["structured", f"{sn[0]}..{sn[-1]}", f"{s_all:.2f}", f"{sn[-3]},{sn[-2]},{sn[-1]}", f"{s_last:.2f}"],
    ]
    if all(x in kd for x in (24, 32, 48)):
        rows.append(["kronecker, reconstruction's window", "-", "-", "24,32,48",
                     f"{fit_exponent([24, 32, 48], [kd[24], kd[32], kd[48]]):.2f}"])
    rows.append(["reconstruction's reported times", "8..48", f"{fit_exponent(RECON_N, RECON_T):.2f}",
                 "24,32,48", f"{fit_exponent(RECON_N[-3:], RECON_T[-3:]):.2f}"])
    print(table(["path", "sizes", "slope (all)", "last three", "slope (last three)"], rows))
    print("    asymptotics: kronecker O(n^6) (dense LU of order n^2), structured O(n^3);")
    print("    the reconstruction reported 'about 4 (4.7 in another run)' over its last three sizes")
    results.update(k_last=k_last, s_last=s_last, s_sizes=sn)


# -- configuration and summary --------------------------------------------------


class Config:
    def __init__(self, quick):
        self.quick = quick
        if quick:
            self.dare_max = 64
            self.reps_fast, self.reps_mid, self.reps_slow = 7, 2, 1
            self.reps_kron48, self.warm_kron, self.reps_kron_small = 1, 0, 3
            self.s2_sizes, self.fb_sizes = [48, 128], [48, 128]
            self.mem_n, self.reps_mem = 256, 1
            self.hvp_n, self.hvp_m, self.reps_hvp = 256, 3, 1  # the system of [3], already built
            self.kron_sizes, self.s_sizes = [8, 16, 24, 32, 48], [32, 64, 128]
        else:
            self.dare_max = 512
            self.reps_fast, self.reps_mid, self.reps_slow = 31, 9, 3
            self.reps_kron48, self.warm_kron, self.reps_kron_small = 5, 1, 9
            self.s2_sizes, self.fb_sizes = [48, 128, 256], [48, 128, 256]
            self.mem_n, self.reps_mem = 256, 5
            self.hvp_n, self.hvp_m, self.reps_hvp = 1024, 4, 3
            self.kron_sizes, self.s_sizes = [8, 16, 24, 32, 48, 64], [32, 64, 128, 256, 512]


def summary(cfg, r):
    def line(ok, text):
        return ["PASS" if ok else "FAIL", text]

    mem_gb = r["mem_peak"] / 1e9
    rows = [
        line(r["k_48"] / r["s_48"] >= 100,
             f"[1] structured >= 100x faster than kronecker, n = 48: {r['k_48'] / r['s_48']:.0f}x"),
        line(r["s_48"] < 0.020, f"[1] structured Hessian, n = 48, median < 20 ms: {fmt_t(r['s_48'])}"),
        line(r["k_48"] / r["s_48_1t"] >= 100,
             f"[1] same, structured at 1 thread: {r['k_48'] / r['s_48_1t']:.0f}x"),
        line(r["s_48_1t"] < 0.020, f"[1] same, structured at 1 thread, < 20 ms: {fmt_t(r['s_48_1t'])}"),
        line(r["diff_48"] < 1e-10, f"[1] structured = kronecker to < 1e-10 (relative): {r['diff_48']:.1e}"),
        line(r["ratio_max"] <= 10,
             f"[2] hessian/solves <= 10 at every n (slope {r['ratio_slope']:+.2f}; "
             f"fallback {r['fb_slope']:+.2f}): max {r['ratio_max']:.2f}"),
        line(r["mem_t"] < 30 and r["mem_finite"],
             f"[3] Hessian n = {r['mem_n']}, m = 3 in < 30 s: {fmt_t(r['mem_t'])}"),
        line(mem_gb < 4, f"[3] Hessian n = {r['mem_n']}, m = 3 peak memory < 4 GB: {mem_gb * 1e3:.0f} MB"),
        line(r["hvp_t"] < 10,
             f"[4] one hvp from scratch, n = {r['hvp_n']}, m = {r['hvp_m']}, < 10 s: {fmt_t(r['hvp_t'])}"),
        line(r["hvp_err"] < 1e-5, f"[4] hvp vs finite difference < 1e-5 (relative): {r['hvp_err']:.1e}"),
        line(r["s_last"] < 3.5,
             f"[5] structured growth exponent over n = {','.join(map(str, r['s_sizes'][-3:]))} "
             f"< 3.5: {r['s_last']:.2f}"),
    ]
    quick = " (QUICK run: [4] at n = 256, m = 3, not n = 1024, m = 4; [2], [5] fewer sizes; fewer repeats)"
    print("\nSummary" + (quick if cfg.quick else ""))
    print(table(["", "requirement: measured"], rows))
    return all(x[0] == "PASS" for x in rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fast smoke run (< 30 s), fewer sizes and repeats")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch.set_num_threads (default 1: small matrices on a shared machine; "
                         "0 keeps torch's default)")
    ap.add_argument("--strict", action="store_true", help="exit with status 1 if any requirement fails")
    ap.add_argument("--_child", nargs=7, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._child:
        child_main(args._child)
        return 0
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = Config(args.quick)
    DARE_MAX[0] = cfg.dare_max
    t_start = time.perf_counter()
    print("bench/hessian.py: one exact Hessian of the discounted LQR, structured vs kronecker")
    print(f"mode: {'quick' if args.quick else 'full'}; times are medians over the repeats shown "
          "(time.perf_counter, one untimed warm-up call unless stated)")
    for s in machine_info():
        print("  " + s)
    print(FAMILY_DOC)
    print(f"This run: K* by DARE for n <= {cfg.dare_max}; for larger n, K* is replaced by two Hewer")
    print("policy-iteration steps from K = 0 (A is stable, so K = 0 stabilizes). Gains are never timed.")
    # Global warm-up: first calls into LAPACK / MKL and the lazy imports.
    lqr, K, _ = system(16, 1)
    structured_hessian(lqr, K)
    kronecker_hessian(lqr, K)
    results = {}
    for sec in (section1, section2, section3, section4, section5):
        t0 = time.perf_counter()
        sec(cfg, results)
        print(f"    ({sec.__name__} took {time.perf_counter() - t0:.1f} s of wall time, gains included)")
    ok = summary(cfg, results)
    try:
        load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s; load average at the end {load}")
    return 0 if (ok or not args.strict) else 1


if __name__ == "__main__":
    sys.exit(main())
