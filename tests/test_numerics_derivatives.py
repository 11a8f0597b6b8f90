"""Issue 16, cases 1, 2 and 7: the derivative quantities obey the accuracy contract.

The contract (:class:`lqrlib.IllConditionedWarning`) measures each quantity
against the size of the terms that cancel in it; the references are mpmath
solves at 60 digits on the exact float data (:func:`oracle.reference`, ``book/oracle.py``).
Each case ends accurate within the contract or warned, and the estimate that
decides the warning (``pt.accuracy.estimates()``) is not below the
measured error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import oracle
from lqrlib import IllConditionedWarning, systems
from lqrlib.linalg import warn_rtol
from numerics_helpers import ORDINARY, no_warning, recorded, slow_mode_system

QUANTITIES = ("cost", "grad", "hessian", "hvp")


def _contract_holds(errs, dtype):
    worst = max(errs[k] for k in QUANTITIES)
    return errs["warned"] or worst < warn_rtol(dtype)


class TestSlowModeQDoesNotSee:
    """Case 1: a slow mode of the closed loop that Q does not see; the gradient errs like cond^2 eps."""

    @pytest.mark.parametrize("delta, seed", [(1e-8, 0), (3e-9, 0), (1e-8, 4), (3e-9, 5)])
    def test_float64_warned_and_estimate_not_below_error(self, delta, seed):
        lqr, K = slow_mode_system(delta, seed=seed)
        errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=60))
        # the Stein condition alone would not warn: 20 cond eps is below the bound ...
        assert 20 * errs["condition"] * 2.2e-16 < warn_rtol(torch.float64)
        # ... while the gradient error is of order cond^2 eps, far above it, and above the bound: so the
        # warning is needed (its size is rounding's: 1e-5 to 8e-2 under the rounding fuzz)
        assert errs["grad"] > 10 * 20 * errs["condition"] * 2.2e-16
        assert errs["grad"] > warn_rtol(torch.float64)
        assert errs["warned"]
        assert errs["est_grad"] >= errs["grad"] and errs["est_hessian"] >= errs["hessian"]

    def test_singular_noise_too(self):
        """Sigma0 = Sigma_w = Q as well, delta = 1e-13: the Hessian is grossly wrong, and said so.

        How wrong is rounding's business (0.02 to 1 under the rounding fuzz, an entry of the wrong sign
        on some machines); that it is far outside the contract is not.
        """
        lqr, K = slow_mode_system(1e-13, singular_sigma=True)
        ref = oracle.reference(lqr, K, dps=60)
        errs = oracle.contract_errors(lqr, K, ref)
        assert errs["hessian"] > 1e3 * warn_rtol(torch.float64)  # grossly wrong ...
        assert errs["warned"] and errs["est_hessian"] >= errs["hessian"]  # ... and said so

    def test_at_lqrlibs_own_optimum(self):
        """The same family with an unstable mode 1.1 and the slow mode at 1 - 1e-8, at K*."""
        lqr, _ = slow_mode_system(1e-8, unstable=1.1 / math.sqrt(0.9))
        with recorded():  # K* itself may warn too; what is judged here is the Hessian at K*
            K = lqr.optimal_gain()
        errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=60))
        assert _contract_holds(errs, torch.float64)
        assert errs["est_hessian"] >= errs["hessian"] and errs["est_grad"] >= errs["grad"]

    @pytest.mark.parametrize("delta", [1e-2, 1e-4])
    def test_mild_slow_mode_stays_silent_and_accurate(self, delta):
        lqr, K = slow_mode_system(delta)
        errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=60))
        assert not errs["warned"]
        assert max(errs[k] for k in QUANTITIES) < warn_rtol(torch.float64)

    def test_directions_are_covered(self):
        """The natural and Gauss-Newton directions are built from E: warned where E may be wrong."""
        lqr, K = slow_mode_system(1e-13, singular_sigma=True)
        ref = oracle.reference(lqr, K, dps=60)
        Acl = lqr.A.numpy()
        E_ref = -lqr.gamma * lqr.B.numpy().T @ ref["P"] @ Acl  # K = 0
        with recorded() as caught:
            pt = lqr.at(K)
            D = -2 * pt.E
        est = pt.accuracy.estimates()["E"]
        err = float(np.linalg.norm(D.numpy() + 2 * E_ref)) / (2 * pt.accuracy.scales()["E"])
        assert est >= err
        assert caught or err < warn_rtol(torch.float64)


class TestSlowModeFloat32:
    """Case 2: the same in float32, delta = 2e-4 and 3e-4, sixteen seeds each."""

    @pytest.mark.parametrize("delta", [2e-4, 3e-4])
    def test_every_seed_accurate_or_warned(self, delta):
        far_off = 0
        for seed in range(16):
            lqr, K = slow_mode_system(delta, seed=seed)
            errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=50), torch.float32)
            assert _contract_holds(errs, torch.float32), seed
            assert errs["est_grad"] >= errs["grad"] and errs["est_hessian"] >= errs["hessian"], seed
            far_off += max(errs[k] for k in QUANTITIES) > warn_rtol(torch.float32)
        assert far_off >= 1  # the family does reach errors beyond the float32 bound


class TestVanishingQuantities:
    """Case 7: at K* the gradient vanishes; the contract measures it against the terms that cancel."""

    @pytest.mark.parametrize("name", ["pendulum", "random3"])
    def test_gradient_at_optimum_within_the_contract(self, name):
        lqr = ORDINARY[name]()
        with no_warning():
            K = lqr.optimal_gain()
            errs = oracle.contract_errors(lqr, K, oracle.reference(lqr, K, dps=60))
        assert not errs["warned"]
        # relative to the terms that cancel (R K Sigma and gamma B'P Acl Sigma): accurate ...
        assert errs["grad"] < warn_rtol(torch.float64) and errs["est_grad"] < warn_rtol(torch.float64)
        assert errs["est_grad"] >= errs["grad"]
        # ... while the gradient itself is tiny next to those terms, so its own relative error says nothing
        pt = lqr.at(K)
        assert float(pt.grad.norm()) < 1e-8 * pt.accuracy.scales()["grad"]

    def test_scale_equals_own_norm_without_cancellation(self):
        """Away from K* the scale is within a small factor of the quantity's own norm (no leniency)."""
        lqr = systems.random_system(3, 2, 1)
        K = lqr.optimal_gain() + 0.05
        assert lqr.is_stabilizing(K)
        pt = lqr.at(K)
        sc = pt.accuracy.scales()
        assert sc["grad"] <= 10 * float(torch.linalg.matrix_norm(pt.grad, 2)) * math.sqrt(6)
        assert sc["E"] <= 10 * float(torch.linalg.matrix_norm(pt.E, 2))

    def test_requires_grad_gain_without_torch_warning(self):
        """A K that requires grad works without torch's 'Converting a tensor ... to a scalar' warning."""
        import warnings

        lqr = systems.random_system(3, 2, 1)
        k = (lqr.optimal_gain() + 0.1).clone().requires_grad_()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            pt = lqr.at(k)
            H = pt.hessian
            pt.hvp(torch.ones(2, 3, dtype=torch.float64))
            (g,) = torch.autograd.grad(pt.cost, k)
        assert torch.allclose(g, pt.grad.detach(), rtol=1e-9, atol=0)
        assert H.shape == (6, 6)


def test_warning_names_the_quantity():
    lqr, K = slow_mode_system(1e-8)
    with pytest.warns(IllConditionedWarning, match=r"gradient [0-9.e+-]+.*terms that cancel"):
        lqr.grad(K)


@pytest.mark.parametrize("margin, cond", [(1e-3, 300), (1e-2, 1e3), (1e-4, 30), (1e-3, 3e3), (1e-5, 1)])
def test_hessian_and_its_products_are_judged_on_one_scale(margin, cond):
    # issue 26: on a fresh point each, hvp(V) warned where the Hessian did not (|Lambda V| / |V| stood
    # for |Lambda|); both now use |Lambda|_F, so they warn together, and each is accurate or warned
    lqr, K = oracle.margin_system(margin, cond=cond)
    ref = oracle.reference(lqr, K, dps=40)
    V = torch.ones(lqr.m, lqr.n, dtype=torch.float64)
    with recorded() as w_h:
        H = lqr.at(K).hessian
    with recorded() as w_v:
        HV = oracle.margin_system(margin, cond=cond)[0].at(K).hvp(V)  # a fresh point
    assert bool(w_h) == bool(w_v)
    scale = float(2 * lqr.at(K).Sigma.norm() * lqr.at(K).G.norm() + lqr.gamma * lqr.at(K).transition_term.norm())
    err_h = np.linalg.norm(H.numpy() - ref["hessian"]) / scale
    err_v = np.linalg.norm(HV.numpy().reshape(-1, order="F") - ref["hessian"] @ np.ones(lqr.m * lqr.n))
    assert max(err_h, err_v / (scale * math.sqrt(lqr.m * lqr.n))) <= warn_rtol(torch.float64) or w_h
