"""The book's asserted claims hold whatever the thread count (issues 8 and 24).

A claim that held on one machine by luck of rounding once failed on another
(the pendulum's textbook Armijo). Perturbations of the data and the starts
are the rounding fuzz's job (``lqrlib.fuzz``, ``make fuzz``, which runs this
file too); what the fuzz does not do is change torch's thread count, which
changes the order of floating-point sums in BLAS. This test reruns every
protocol whose result a chapter asserts with 1 and 2 threads and checks the
same claims: facts with margins (convergence, orderings with wide gaps,
error levels), never an exact iteration count.

``make robust`` (``LQR_ROBUST_FULL=1``) runs the building protocols with all
ten starts.
"""

from __future__ import annotations

import os
import statistics

import numpy as np
import pytest
import torch

import harness
from lqrlib import run, systems

FULL = os.environ.get("LQR_ROBUST_FULL") == "1"
THREADS = (1, 2)


@pytest.fixture(params=THREADS, ids=lambda t: f"threads{t}")
def threads(request):
    before = torch.get_num_threads()
    torch.set_num_threads(request.param)
    yield request.param
    torch.set_num_threads(before)


# -- the pendulum (book/pendulum.ipynb) ------------------------------------

# The reconstruction's listing, run as printed: mean iterations to |K - K*| < 1e-6.
LISTING = {"gradient": 66.6, "natural": 17.4, "gauss_newton": 2.4, "newton": 3.0}


def test_pendulum_claims(threads):
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()
    starts = harness.draw_starts(lqr, K_star, 5, 0.5, 3)
    # the reconstruction's protocol: tol 1e-6, at most 3000 iterations
    comp = harness.compare_rules(lqr, starts, tuple(LISTING), K_star, tol=1e-6, max_iter=3000)
    mean = {}
    for rule, hs in comp.histories.items():
        assert all(h.converged for h in hs), rule
        mean[rule] = statistics.fmean(h.iterations for h in hs)
    # the listing's ordering, whose gaps (2.4 / 3.0, 17.4, 66.6) are far wider than rounding can move a count
    assert max(mean["gauss_newton"], mean["newton"]) < 6 < mean["natural"] < 40 < mean["gradient"], mean
    # textbook Armijo (no allowance) goes far below the protocol's tolerance
    for rule, tol in (("gradient", 1e-9), ("natural", 1e-9), ("gauss_newton", 1e-12), ("newton", 1e-12)):
        for K0 in starts:
            h = run(lqr, K0, rule, grad_tol=None, K_star=K_star, tol=tol, max_iter=3000)
            assert h.error[-1] < tol, (rule, h)


# -- the random 8 x 3 system (book/reproducing.ipynb) -----------------------


def test_random_8x3_claims(threads):
    lqr = systems.random_system(8, 3, 11)
    K_star = lqr.optimal_gain()
    starts = harness.draw_starts(lqr, K_star, 10, 0.12, 5)
    comp = harness.compare_rules(lqr, starts, ("gauss_newton", "newton"), K_star, tol=1e-8, max_iter=200)
    mean = {}
    for rule, hs in comp.histories.items():
        assert all(h.converged for h in hs), rule
        mean[rule] = statistics.fmean(h.iterations for h in hs)
    # reported 5.1 and 9.8: Gauss-Newton needs fewer iterations here, with a gap rounding cannot close
    assert mean["gauss_newton"] + 2 < mean["newton"], mean
    shares = np.array([lqr.gamma * float(torch.linalg.norm(lqr.at(K).transition_term)
                                         / torch.linalg.norm(lqr.at(K).hessian)) for K in starts])
    assert abs(shares.mean() - 0.79) < 0.01 and abs(shares.max() - 1.00) < 0.01


# -- the scalar problem (book/scalar.ipynb) ---------------------------------


def test_scalar_hessian_never_negative(threads):
    # the chapter's sum-of-squares finding, on random parameters and gains
    gen = np.random.default_rng(7)
    for _ in range(40):
        a, b = gen.uniform(-2, 2), gen.uniform(0.1, 2) * gen.choice([-1, 1])
        q, r, gamma = gen.uniform(0, 2), gen.uniform(0.05, 2), gen.uniform(0.05, 0.99)
        lqr = systems.scalar(a=a, b=b, q=q, r=r, gamma=gamma)
        # gains across the stabilizing interval |a - b k| < 1/sqrt(gamma)
        lo, hi = sorted(((a - 1 / gamma**0.5) / b, (a + 1 / gamma**0.5) / b))
        for k in np.linspace(lo, hi, 9)[1:-1]:
            K = torch.tensor([[k]], dtype=torch.float64)
            h = float(lqr.hessian(K))
            assert h >= -1e-12 * abs(float(lqr.gauss_newton(K))), (a, b, q, r, gamma, k, h)


# -- the buildings (book/building.ipynb) ------------------------------------


def _building_starts(lqr, count):
    K_star = lqr.optimal_gain()
    return K_star, harness.draw_starts(lqr, K_star, count, 0.5, 0)


def test_slicot_building_claims(threads):
    lqr = systems.slicot_building()
    K_star, starts = _building_starts(lqr, 10 if FULL else 4)
    comp = harness.compare_rules(
        lqr, starts, ("natural", "gauss_newton", "newton"), K_star, tol=None, max_iter=30, line_search="fixed",
        step_sizes={"natural": 0.1 / float(torch.linalg.matrix_norm(lqr.at(K_star).G, 2)),
                    "gauss_newton": 0.5, "newton": 1.0},
    )
    scale = float(torch.linalg.matrix_norm(K_star))
    for h in comp.histories["newton"]:
        # the paper's fixed unit Newton step converges to rounding level
        assert h.iterations == 30 and h.error[-1] < 1e-10 * max(1.0, scale)
    for h in comp.histories["gauss_newton"]:
        # a half step contracts linearly by about 1/2: far from K* after 30 steps
        # compared with Newton, yet much closer than where it started
        assert h.error[-1] < 1e-6 * h.error[0]
        assert h.error[-1] > 1e3 * comp.histories["newton"][0].error[-1]
    for h in comp.histories["natural"]:
        assert h.error[-1] < h.error[0] and h.error[-1] > 1e-6


def test_shear_building_unit_newton_leaves_the_set(threads):
    lqr = systems.shear_building()
    K_star, starts = _building_starts(lqr, 10 if FULL else 4)
    for K0 in starts:
        h = run(lqr, K0, "newton", line_search="fixed", step_size=1.0, grad_tol=None, K_star=K_star, max_iter=30)
        assert "stabilizing" in h.reason, h
