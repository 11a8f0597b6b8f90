"""Shared helpers for the timing scripts in ``bench/``: the well-posed test
family, the evaluation gain, machine information and a table printer; the
median timer and the log-log slope fit are :mod:`harness`'s (book/harness.py)."""

from __future__ import annotations

import os
import platform
import sys
import time

import torch

# the book's measurement tools (book/harness.py) are not part of lqrlib
_BOOK = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "book")
if _BOOK not in sys.path:
    sys.path.insert(0, _BOOK)

from harness import fit_exponent, median_time
from lqrlib import systems

__all__ = [
    "FAMILY_DOC",
    "well_posed",
    "evaluation_gain",
    "median_time",
    "machine_info",
    "fit_exponent",
    "table",
]

FAMILY_DOC = """\
Test family lqrlib.systems.stable_random_system(n, m, seed), float64, one
torch.Generator seeded with `seed`, drawn in this order:
  A = 0.95 A0 / rho(A0), A0 = randn(n, n)      (open-loop stable, rho(A) = 0.95)
  B = randn(n, m) / sqrt(n)
  Q = M M'/n + 0.1 I, M = randn(n, n);  R = N N' + 0.5 I, N = randn(m, m)
  Sigma_w = 0.2 I, Sigma0 = 0.5 I, gamma = 0.9
Evaluation gain: K = K* + D, K* from lqr.optimal_gain() (scipy DARE), D random
with |D|_F = 0.1 |K*|_F (generator seeded seed + 10000; halved until gamma-stabilizing), so
Lambda != 0. (The reconstruction's A = 0.5 randn family has rho(A) ~ 0.5 sqrt(n)
and K* is not computable in float64 beyond n ~ 24 with m = 1.)"""


def well_posed(n, m, seed):
    """The bench's test system, :func:`lqrlib.systems.stable_random_system`, and a
    second generator (seeded ``seed + 10000``) for the evaluation gain."""
    return systems.stable_random_system(n, m, seed), torch.Generator().manual_seed(seed + 10_000)


def evaluation_gain(lqr, g, rel=0.1):
    """``K* + D`` with ``|D|_F = rel |K*|_F``, halved until gamma-stabilizing."""
    Kstar = lqr.optimal_gain()
    D = torch.randn(Kstar.shape, generator=g, dtype=Kstar.dtype)
    D = D * (rel * float(torch.linalg.matrix_norm(Kstar)) / float(torch.linalg.matrix_norm(D)))
    for _ in range(60):
        if lqr.is_stabilizing(Kstar + D):
            return Kstar + D, Kstar
        D = D / 2
    raise RuntimeError("no stabilizing perturbation of K*")


def machine_info():
    """One line per fact: host, CPUs, load, torch, BLAS threads."""
    try:
        load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return [
        f"date            {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        f"host            {platform.node()}  ({platform.system()} {platform.release()})",
        f"cpu             {cpu}; nproc = {os.cpu_count()}",
        f"load average    {load} (1/5/15 min, at start)",
        f"python / torch  {platform.python_version()} / {torch.__version__}",
        f"torch threads   {torch.get_num_threads()} intra-op, {torch.get_num_interop_threads()} inter-op",
        f"BLAS threads    OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}",
    ]


def table(header, rows):
    """Plain aligned text: first column left-aligned, the rest right-aligned."""
    cells = [list(map(str, header))] + [[str(c) for c in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i]) for i, c in enumerate(r)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * x for x in w))
    return "\n".join(lines)
