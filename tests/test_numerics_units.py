"""Issue 26: the gain's own cancellation, and the units of the states.

* A duplicated actuator, ``B = [b, b]``, and ``K = K* + c [v; -v]``: the closed loop is that of K*, but
  ``fl(A - BK)`` loses ``eps |B| |K|`` to cancellation. Each quantity is accurate within the contract
  or warned, and from ``|K| >= 1e11`` on it is warned (:func:`lqrlib.conditioning._first_order`).
* An exact change of state units ``x = T x~``, ``T = diag(2^k)`` (spreads up to ``2^30``): the errors
  do not change, and neither may the warnings (the estimates are judged in the balanced coordinates of
  :func:`lqrlib.conditioning.balancing` too); the values transform back to the unscaled ones.

References: mpmath at 60 digits on the exact float data (:func:`oracle.reference`).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import oracle
from lqrlib import LQR, PolicyPoint, systems, unvec, vec
from lqrlib.linalg import warn_rtol
from numerics_helpers import no_warning, recorded, rel

QUANTITIES = ("cost", "grad", "hessian", "hvp")
BOUND = warn_rtol(torch.float64)


def duplicated_actuator(c, seed=0):
    """``random_system(3, 1, seed)`` with its actuator twice (R = I) at ``K* + c [v; -v]``: ``BK = BK*``."""
    base = systems.random_system(3, 1, seed)
    B = torch.cat([base.B, base.B], 1)
    lqr = LQR(base.A, B, base.Q, torch.eye(2, dtype=torch.float64), base.Sigma0, base.Sigma_w, base.gamma)
    v = torch.tensor([[0.6, -0.8, 1.0]], dtype=torch.float64)
    return lqr, lqr.optimal_gain().detach() + c * torch.cat([v, -v])


class TestGainCancellation:
    @pytest.mark.parametrize("c", [0.0, 1e10, 1e11, 1e12])
    def test_accurate_or_warned(self, c):
        lqr, K = duplicated_actuator(c)
        ref = oracle.reference(lqr, K, dps=60)
        errs = oracle.contract_errors(lqr, K, ref)
        with recorded():
            pt = PolicyPoint(lqr, K)
            errs["P"], errs["Sigma"] = rel(pt.P, ref["P"]), rel(pt.Sigma, ref["Sigma"])
        worst = max(errs[k] for k in (*QUANTITIES, "P", "Sigma"))
        assert errs["warned"] or worst < BOUND, errs
        if float(torch.linalg.vector_norm(K)) >= 1e11:
            assert errs["warned"], errs
        if c == 0:  # at K* itself: accurate and silent
            assert not errs["warned"] and worst < BOUND, errs

    @pytest.mark.parametrize("c", [0.0, 1e10, 1e11, 1e12])
    @pytest.mark.parametrize("value", ["P", "Sigma", "cost"])
    def test_value_asked_alone_accurate_or_warned(self, c, value):
        # issue 26: asked alone on a fresh point, P was off by 2.4e-5 at |K| = 2e12, silently (the free bound
        # of the doubling path did not count fl(A - BK)'s cancellation)
        lqr, K = duplicated_actuator(c)
        ref = oracle.reference(lqr, K, dps=60)
        with recorded() as caught:
            got = getattr(PolicyPoint(lqr, K), value)
        assert caught or rel(got, ref[value]) < BOUND
        if c == 0:
            assert not caught


def change_of_units(base, spread):
    """``base`` in the units ``x = T x~``, ``T = diag(2^k)``, ``k`` from 0 to ``spread`` (exact in floats),
    its K* in those units (``K* T``) and ``t``."""
    t = torch.tensor(2.0 ** np.round(np.linspace(0, spread, base.n)), dtype=torch.float64)
    T, Ti = torch.diag(t), torch.diag(1 / t)
    lqr = LQR(Ti @ base.A @ T, Ti @ base.B, T @ base.Q @ T, base.R, Ti @ base.Sigma0 @ Ti,
              Ti @ base.Sigma_w @ Ti, base.gamma)
    return lqr, base.optimal_gain().detach() @ T, t


BASES = {"random(4,1,0)": lambda: systems.random_system(4, 1, 0), "pendulum": systems.pendulum}


class TestStateUnits:
    @pytest.mark.parametrize("spread", [10, 20, 30])
    @pytest.mark.parametrize("name", list(BASES))
    def test_silent_and_invariant(self, name, spread):
        base = BASES[name]()
        lqr, K, t = change_of_units(base, spread)
        m, n = lqr.m, lqr.n
        V = torch.ones(m, n, dtype=torch.float64)
        with no_warning():  # each asked alone, on a fresh point
            cost = PolicyPoint(lqr, K).cost
            grad = PolicyPoint(lqr, K).grad
            hess = PolicyPoint(lqr, K).hessian
            hv = PolicyPoint(lqr, K).hvp(V * t)
            pt0 = base.at(base.optimal_gain())
            ref0 = dict(cost=pt0.cost, grad=pt0.grad, hessian=pt0.hessian, hvp=pt0.hvp(V), s=pt0.accuracy.scales())
        # back to the unscaled units: J~(X) = J(X T^-1), so grad = grad~ T, hvp(V) = hvp~(V T) T, H = M^-T H~ M^-1
        M = torch.stack([vec(unvec(e, m, n) / t) for e in torch.eye(m * n, dtype=torch.float64)], 1)
        Mi = torch.linalg.inv(M)
        assert rel(cost, ref0["cost"].numpy()) < 1e-10
        assert float(torch.linalg.vector_norm(grad * t - ref0["grad"])) < 1e-10 * ref0["s"]["grad"]
        assert rel(Mi.mT @ hess @ Mi, ref0["hessian"].numpy()) < 1e-10
        assert rel(hv * t, ref0["hvp"].numpy()) < 1e-10
        # and within the contract against the oracle, unwarned, all asked at one point
        errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=60))
        assert not errs["warned"] and max(errs[k] for k in QUANTITIES) < BOUND, errs
