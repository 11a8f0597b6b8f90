"""The book's harness for comparing policy-optimization rules and timing them (not part of lqrlib).

Starting gains (:func:`draw_starts`), runs of several rules from the same
starts (:func:`compare_rules`, :class:`Comparison`), and the measurement
tools the book's protocols (``book/protocols.py``) and the ``bench/``
scripts share: a median timer (:func:`median_time`), a peak-memory probe
(:func:`peak_memory_of`, Linux), a log-log slope fit (:func:`fit_exponent`)
and the relative error (:func:`relative_error`).
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from lqrlib import fuzz, run
from lqrlib._validation import check_positive_float, check_positive_int
from lqrlib.errors import LQRInputError

__all__ = [
    "Comparison",
    "compare_rules",
    "draw_starts",
    "stabilizing_draws",
    "fit_exponent",
    "median_time",
    "peak_memory_of",
    "proc_status_bytes",
    "relative_error",
]


def _float64(x):
    return (x.detach().cpu() if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x))).double()


def relative_error(x, ref):
    """``|x - ref| / |ref|`` in the Frobenius (or vector 2-) norm, as a float.

    ``x`` and ``ref`` may be tensors, arrays or numbers (compared in float64).
    """
    x, ref = _float64(x), _float64(ref)
    return float(torch.linalg.vector_norm(x - ref) / torch.linalg.vector_norm(ref))


def median_time(fn, repeats, warmup=1):
    """Median wall time of ``fn()`` over ``repeats`` calls after ``warmup`` untimed calls.

    Returns
    -------
    (float, int, object)
        The median seconds, ``repeats`` and the last result of ``fn``.
    """
    repeats = check_positive_int(repeats, "repeats")
    out = None
    for _ in range(warmup):
        out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), repeats, out


def proc_status_bytes(field):
    """A memory field of ``/proc/self/status`` (``"VmRSS"``, ``"VmHWM"``, ...) in bytes (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise OSError(f"no {field} in /proc/self/status")


def peak_memory_of(fn):
    """Peak resident memory (bytes) that ``fn()`` adds above the current resident size (Linux).

    Resets the process's high-water mark (``/proc/self/clear_refs``), calls
    ``fn`` and reads it back. Meant to run in a fresh child process, so that
    freed memory of earlier work does not hide the peak.

    Returns
    -------
    (int, object)
        The bytes and the result of ``fn``.
    """
    before = proc_status_bytes("VmRSS")
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # reset the peak (VmHWM) to the current RSS
    out = fn()
    return proc_status_bytes("VmHWM") - before, out


def shrink_to_stabilizing(lqr, base, D, margin=None, halvings=60):
    """``base + D / 2^k`` for the first ``k`` whose gain is gamma-stabilizing (with a discounted radius
    at most ``margin``, if given); every trial passes the rounding fuzz (:func:`lqrlib.fuzz.perturb`)."""
    for _ in range(halvings):
        K = fuzz.perturb(base + D, "start")
        if lqr.is_stabilizing(K) and (margin is None or lqr.discounted_radius(K) <= margin):
            return K
        D = D / 2
    raise LQRInputError(f"no gamma-stabilizing gain along base + D / 2^k in {halvings} halvings")


def stabilizing_draws(lqr, K_star, count, scale, seed, max_draws):
    """Up to ``count`` gamma-stabilizing draws ``K* + scale randn`` from ``seed`` (fewer if
    ``max_draws`` runs out)."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(max_draws):
        K0 = fuzz.perturb(K_star + scale * torch.randn(lqr.m, lqr.n, generator=gen, dtype=lqr.dtype), "start")
        if lqr.is_stabilizing(K0):
            out.append(K0)
            if len(out) == count:
                break
    return out


def draw_starts(lqr, K_star, count, scale, seed, max_draws=500):
    """Starting gains ``K* + scale * randn(m, n)``, redrawn until gamma-stabilizing.

    Draws come from ``torch.Generator().manual_seed(seed)`` in sequence.

    Raises
    ------
    LQRInputError
        If fewer than ``count`` stabilizing gains appear in ``max_draws`` draws.

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.pendulum()
    >>> starts = draw_starts(lqr, lqr.optimal_gain(), 3, 0.5, seed=3)
    >>> len(starts), all(lqr.is_stabilizing(K) for K in starts)
    (3, True)
    """
    count = check_positive_int(count, "count")
    scale = check_positive_float(scale, "scale")
    max_draws = check_positive_int(max_draws, "max_draws")
    starts = stabilizing_draws(lqr, K_star, count, scale, seed, max_draws)
    if len(starts) == count:
        return starts
    raise LQRInputError(
        f"only {len(starts)} of {count} starts were gamma-stabilizing in max_draws = {max_draws} draws"
    )


@dataclass
class Comparison:
    """Histories of several rules from the same starts.

    ``histories[rule]`` is a list of :class:`lqrlib.History`, one per start.
    """

    lqr: object
    K_star: torch.Tensor
    starts: list
    histories: dict
    settings: dict = field(default_factory=dict)

    def summary(self, tol=None):
        """One row per rule: mean iterations, seconds, final error, converged count.

        With ``tol``, also the mean number of iterations and seconds until
        ``|K - K*|_F < tol`` first holds (NaN when a run never got there).
        """
        rows = []
        for rule, hs in self.histories.items():
            row = {
                "rule": rule,
                "iterations": statistics.fmean(h.iterations for h in hs),
                "seconds": statistics.fmean(h.time[-1] for h in hs),
                "seconds_per_iteration": statistics.fmean(
                    h.time[-1] / max(h.iterations, 1) for h in hs
                ),
                "final_error": statistics.fmean(h.error[-1] for h in hs),
                "converged": sum(h.converged for h in hs),
                "runs": len(hs),
            }
            if tol is not None:
                hits = [np.flatnonzero(h.error < tol) for h in hs]
                row["iterations_to_tol"] = statistics.fmean(
                    float(i[0]) if i.size else math.nan for i in hits
                )
                row["seconds_to_tol"] = statistics.fmean(
                    float(h.time[i[0]]) if i.size else math.nan for h, i in zip(hs, hits)
                )
            rows.append(row)
        return rows

    def seconds_per_update(self, rule):
        """Mean seconds per update of ``rule``, counting only the updates that changed K.

        Once an iterate stops changing in floating point (a converged
        Newton run, say), the next evaluation is a cache hit and costs almost
        nothing; counting those updates would make a rule look cheaper than
        it is. Runs with no such update are left out (NaN if none is left).
        """
        per = []
        for h in self.histories[rule]:
            moved = [k for k in range(h.iterations) if not np.array_equal(h.gains[k], h.gains[k + 1])]
            if moved:
                k = moved[-1] + 1
                per.append(float(h.time[k]) / k)
        return statistics.fmean(per) if per else math.nan

    def errors(self, rule, length=None):
        """``|K - K*|_F`` of every run of ``rule`` as an array (runs x iterates),
        padded with the last value to ``length`` iterates."""
        hs = self.histories[rule]
        length = length or max(len(h.error) for h in hs)
        return np.array([np.pad(h.error[:length], (0, max(0, length - len(h.error))), mode="edge") for h in hs])


def compare_rules(lqr, starts, rules, K_star=None, tol=1e-8, max_iter=100, line_search="armijo",
                  step_sizes=None, damping="diagonal", diagnostics=False):
    """Run each rule from each start to ``|K - K*|_F < tol`` (see :func:`lqrlib.run`; no gradient test).

    ``step_sizes`` maps a rule to its step (fixed) or first Armijo trial.
    """
    K_star = lqr.optimal_gain() if K_star is None else K_star
    step_sizes = step_sizes or {}
    histories = {
        rule: [run(lqr, K0, rule, line_search=line_search, step_size=step_sizes.get(rule), damping=damping,
                   grad_tol=None, tol=tol, K_star=K_star, max_iter=max_iter, diagnostics=diagnostics)
               for K0 in starts]
        for rule in rules
    }
    settings = dict(rules=tuple(rules), tol=tol, max_iter=max_iter, line_search=line_search,
                    step_sizes=dict(step_sizes), damping=damping)
    return Comparison(lqr, K_star, starts, histories, settings)


def fit_exponent(sizes, seconds):
    """Least-squares slope of ``log(seconds)`` against ``log(sizes)``."""
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(seconds, float))
    if x.size < 2:
        raise LQRInputError(f"fit_exponent needs at least 2 sizes, got {x.size}")
    return float(np.polyfit(x, y, 1)[0])
