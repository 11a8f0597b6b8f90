"""The three tiers of the derivative estimates (issue 16) decide exactly as the full estimate would.

``pt.accuracy.check`` (:class:`lqrlib.conditioning.PointAccuracy`) first asks tier 1 (the free sandwich on
bounds from norms and traces, no product), then tier 2 (the free sandwich
on the products), then the four extra solves; it stops at the first tier
that rules a warning out. That is sound only if each tier bounds the next
from above, so these tests check the chain

    tier 1 >= tier 2 >= exact   (E, gradient, Hessian; tier 1 for any |Lambda|)

on ordinary points and on the ill-conditioned families of issue 16, in
float64 and float32; and the same for the two estimates of K*'s forward
error. The margin 1e-9 allows for the rounding of the bounds themselves.
And ``LQR(check_accuracy=False)`` turns the checks off without changing a value.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import oracle
from conftest import make_lqr, make_stabilizing_gain
from lqrlib import LQR, IllConditionedWarning, LQRInputError, conditioning, fuzz, systems
from lqrlib.linalg import warn_rtol
from numerics_helpers import no_warning, recorded, slow_mode_system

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
        lqr, K = oracle.margin_system(margin, cond=10.0)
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
            free = pt.accuracy.estimates(exact=False, lam_norm=scale * lam)
            exact = pt.accuracy.estimates(exact=True, lam_norm=scale * lam)
            for what in WHAT:
                tier1 = pt.accuracy.relative(what, "bounds")  # any |Lambda|
                assert tier1 >= ROUNDING * free[what], (what, tier1, free[what])
                assert free[what] >= ROUNDING * exact[what], (what, free[what], exact[what])


def test_tier_one_decides_alone_on_ordinary_points():
    """The point of tier 1: on a well-conditioned problem four norms rule every warning out."""
    lqr = make_lqr(8, 2, 0)
    pt = lqr.at(make_stabilizing_gain(lqr, 0))
    with no_warning():
        pt.grad, pt.hessian  # noqa: B018 - run the E, gradient and Hessian checks
    assert pt.accuracy.checked == set(WHAT) and not pt.accuracy.warned
    assert all(pt.accuracy.relative(w, "bounds") < 1e-6 for w in WHAT)


def test_singular_q_is_bounded_through_sigma():
    """A singular Q (lmin(Q) zero up to rounding) leaves only the Sigma branch of each sandwich.

    Before Sigma is computed tier 1 cannot bound E (infinite); with Sigma it can.
    """
    lqr, K = slow_mode_system(1e-4)  # Q = O diag(0, 1, 1) O'
    quiet = LQR(lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma, check_accuracy=False)
    pt = quiet.at(K)
    pt.E  # noqa: B018 - E alone (not checked: its check would compute Sigma)
    assert "Sigma" not in vars(pt)
    assert pt.accuracy.relative("E", "bounds") == math.inf
    pt.Sigma  # noqa: B018
    assert pt.accuracy.relative("E", "bounds") < warn_rtol(lqr.dtype)


def test_check_accuracy_false_changes_no_value_and_warns_nothing():
    lqr, K = slow_mode_system(1e-8)  # warns with the checks on
    with fuzz.suspended():  # the same data
        quiet = LQR(lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma, check_accuracy=False)
    assert oracle.in_dtype(quiet, torch.float64).check_accuracy is False  # a copy keeps it
    with pytest.warns(IllConditionedWarning):
        loud = lqr.at(K)
        values = [loud.cost, loud.grad, loud.hessian, loud.hvp(torch.ones(1, 3, dtype=torch.float64))]
    with no_warning():
        pt = quiet.at(K)
        quiet_values = [pt.cost, pt.grad, pt.hessian, pt.hvp(torch.ones(1, 3, dtype=torch.float64))]
        for backend in ("structured", "kronecker"):
            quiet.hessian(K, backend=backend)
        quiet.optimal_gain()
    for a, b in zip(values, quiet_values, strict=True):
        assert torch.equal(a, b)
    assert pt.accuracy.estimates()["grad"] > warn_rtol(torch.float64)  # the estimates still answer when asked
    with pytest.raises(LQRInputError, match="check_accuracy must be True or False"):
        LQR(lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma, check_accuracy=1)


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
        free = conditioning._gain_error_free(lqr, K, P, q)  # the free pre-check of check_optimal_gain
        assert free >= ROUNDING * est, (q, free, est)


def test_weight_floors_are_the_smallest_eigenvalues_or_zero_at_rounding_level():
    lqr = make_lqr(5, 2, 7)
    w = conditioning.Weights(lqr)
    q, sm = w.q, w.sm
    assert q == pytest.approx(float(np.linalg.eigvalsh(lqr.Q.numpy())[0]), rel=1e-12)
    assert sm == pytest.approx(float(np.linalg.eigvalsh(lqr.Sigma_eff.numpy())[0]), rel=1e-12)
    singular, _ = slow_mode_system(1e-4, singular_sigma=True)  # Q = Sigma0 = Sigma_w = O diag(0, 1, 1) O'
    # rounding leaves a tiny eigenvalue of either sign, which is no bound
    w = conditioning.Weights(singular)
    assert (w.q, w.sm) == (0.0, 0.0)
