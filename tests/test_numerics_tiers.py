"""The three tiers of the derivative estimates (issue 16) decide exactly as the full estimate would.

:func:`lqrlib.conditioning.check` first asks tier 1 (the free sandwich on
bounds from norms and traces, no product), then tier 2 (the free sandwich
on the products), then the four extra solves; it stops at the first tier
that rules a warning out. That is sound only if each tier bounds the next
from above, so these tests check the chain

    tier 1 >= tier 2 >= exact   (E, gradient, Hessian; tier 1 for any |Lambda|)

on ordinary points and on the ill-conditioned families of issue 16, in
float64 and float32; and the same for the two estimates of K*'s forward
error. The margin 1e-9 allows for the rounding of the bounds themselves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import make_lqr, make_stabilizing_gain
from lqrlib import LQR, accuracy, conditioning, structured, systems
from lqrlib.linalg import warn_rtol
from numerics_helpers import recorded, slow_mode_system

ROUNDING = 1 - 1e-9
WHAT = ("E", "grad", "hessian")


def _points():
    pts = []
    for n, m, seed in ((3, 1, 0), (6, 2, 1), (10, 3, 2)):
        lqr = make_lqr(n, m, seed)
        pts.append((f"random({n},{m},{seed})", lqr, make_stabilizing_gain(lqr, seed)))
    pend = systems.pendulum()
    pts.append(("pendulum at K*", pend, pend.optimal_gain()))
    pts.append(("pendulum at 1.1 K*", pend, 1.1 * pend.optimal_gain()))
    shear = systems.shear_building()
    pts.append(("shear building at K*", shear, shear.optimal_gain()))
    for delta in (1e-4, 1e-8):
        lqr, K = slow_mode_system(delta)
        pts.append((f"slow mode {delta:g}", lqr, K))
    lqr, K = slow_mode_system(1e-8, singular_sigma=True)
    pts.append(("slow mode, singular Sigma", lqr, K))
    for margin in (1e-2, 1e-11):
        lqr, K = accuracy.margin_system(margin, cond=10.0)
        pts.append((f"margin {margin:g}", lqr, K))
    lqr = make_lqr(5, 2, 3, dtype=torch.float32)
    pts.append(("random float32", lqr, make_stabilizing_gain(lqr, 3)))
    return pts


POINTS = _points()


@pytest.mark.parametrize("name, lqr, K", POINTS, ids=[p[0] for p in POINTS])
def test_bounds_above_free_above_exact(name, lqr, K):
    with recorded():  # the ill-conditioned families warn; what is judged here is the order of the tiers
        pt = lqr.at(K)
        lam = float(torch.linalg.vector_norm(pt.transition_term.detach()))
        for scale in (0.0, 1.0, 1e3):  # tier 1 holds whatever |Lambda| is
            free = conditioning.estimates(pt, exact=False, lam_norm=scale * lam)
            exact = conditioning.estimates(pt, exact=True, lam_norm=scale * lam)
            for what in WHAT:
                tier1 = conditioning._relative_one(pt, what, "bounds", None)  # any |Lambda|
                assert tier1 >= ROUNDING * free[what], (what, tier1, free[what])
                assert free[what] >= ROUNDING * exact[what], (what, free[what], exact[what])


def test_tier_one_decides_alone_on_ordinary_points():
    """The point of tier 1: on a well-conditioned problem no n^3 product is formed at all."""
    lqr = make_lqr(8, 2, 0)
    pt = lqr.at(make_stabilizing_gain(lqr, 0))
    pt.hessian  # noqa: B018 - runs the E, gradient and Hessian checks
    assert "_conditioning_data" not in pt.__dict__
    assert all(conditioning._relative_one(pt, w, "bounds", None) < 1e-6 for w in WHAT)


def test_singular_q_is_bounded_through_sigma():
    """A singular Q (lmin(Q) zero up to rounding) leaves only the Sigma branch of each sandwich.

    Before Sigma is computed tier 1 cannot bound E (infinite); with Sigma it can.
    """
    lqr, K = slow_mode_system(1e-4)  # Q = O diag(0, 1, 1) O'
    with recorded():
        pt = lqr.at(K)
        s = pt.lqr
        pt.__dict__["E"] = structured.residual(s.R, s.B, pt.P, pt.Acl, pt.K, s.gamma)  # E without its check
        assert conditioning._relative_one(pt, "E", "bounds", None) == math.inf
        pt.Sigma  # noqa: B018
        assert conditioning._relative_one(pt, "E", "bounds", None) < warn_rtol(lqr.dtype)


@pytest.mark.parametrize("make", [
    lambda: make_lqr(6, 2, 4),
    systems.pendulum,
    systems.shear_building,
    lambda: LQR([[1 / math.sqrt(0.9)]], [[1.0]], [[1e-6]], [[1.0]], [[1.0]], [[1.0]], 0.9),
])
def test_optimal_gain_free_bound_is_above_its_estimate(make):
    lqr = make()
    with recorded():
        K, P = lqr.optimal_gain(return_value_matrix=True)
    est = conditioning.gain_forward_error(lqr, K, P)
    q_Q = np.linalg.eigvalsh(lqr.Q.numpy())[0]
    for q in (None, q_Q):  # W_a <= P / lmin(Q + K'RK), and the looser P / lmin(Q)
        free = conditioning._gain_error_free(lqr, K, P, q)
        assert free >= ROUNDING * est, (q, free, est)


def test_weight_floors_are_the_smallest_eigenvalues_or_zero_at_rounding_level():
    lqr = make_lqr(5, 2, 7)
    q, sm = conditioning.weight_floors(lqr)
    assert q == pytest.approx(float(np.linalg.eigvalsh(lqr.Q.numpy())[0]), rel=1e-12)
    assert sm == pytest.approx(float(np.linalg.eigvalsh(lqr.Sigma_eff.numpy())[0]), rel=1e-12)
    singular, _ = slow_mode_system(1e-4, singular_sigma=True)  # Q = Sigma0 = Sigma_w = O diag(0, 1, 1) O'
    # rounding leaves a tiny eigenvalue of either sign, which is no bound
    assert conditioning.weight_floors(singular) == (0.0, 0.0)
