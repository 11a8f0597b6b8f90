"""Issue 26: a value asked alone is judged as when the gradient is asked.

With Q (or Sigma_eff) blind to a slow mode, the solve for P (or Sigma) sees a
small right-hand side along it, so the Stein solver's own watch (the
amplification of the actual solve) stays quiet while the error of P, Sigma
and the cost is of order ``cond eps``. ``pt.accuracy.check_value`` judges
each by the condition of its own solve, whatever the right-hand side. Every
case ends accurate (against the mpmath oracle on the exact stored floats,
``book/oracle.py``) or warned; the ordinary problems stay silent.
"""

from __future__ import annotations

import pytest
import torch

import oracle
from lqrlib import PolicyPoint
from lqrlib.linalg import warn_rtol
from numerics_helpers import ORDINARY, no_warning, recorded, rel, slow_mode_system


@pytest.mark.parametrize("delta", [1e-13, 3e-14, 1e-14])
@pytest.mark.parametrize("singular_sigma", [False, True])
def test_value_asked_alone_is_accurate_or_warned(delta, singular_sigma):
    lqr, K = slow_mode_system(delta, singular_sigma=singular_sigma)
    ref = oracle.reference(lqr, K, dps=60)
    for what in ("P", "Sigma", "cost"):
        with recorded() as caught:
            x = getattr(PolicyPoint(lqr, lqr.as_gain(K)), what)  # a fresh point: this value alone
        err = rel(x, ref[what])
        assert err <= warn_rtol(torch.float64) or caught, (what, err)


def test_p_alone_warns_where_the_solver_watch_is_silent():
    """Q blind to the slow mode: P's right-hand side does not excite it, its condition does."""
    lqr, K = slow_mode_system(1e-14)
    with recorded() as caught:
        PolicyPoint(lqr, lqr.as_gain(K)).P  # noqa: B018
    assert any("value matrix P" in str(w.message) for w in caught)


@pytest.mark.parametrize("name", sorted(ORDINARY))
def test_ordinary_values_asked_alone_are_silent(name):
    lqr = ORDINARY[name]()
    with no_warning():
        K = lqr.optimal_gain()
        for G in (K, 1.1 * K):
            for what in ("P", "Sigma", "cost"):
                getattr(PolicyPoint(lqr, G), what)
