"""lqrlib.response: closed-loop time responses against matrix powers, and input checks."""

from __future__ import annotations

import pytest
import torch

from lqrlib import LQRInputError, systems
from lqrlib.response import closed_loop_response


def test_closed_loop_response_matches_powers():
    lqr = systems.pendulum()
    K = lqr.optimal_gain()
    x0 = torch.tensor([0.1, 0.0], dtype=torch.float64)
    xs, us = closed_loop_response(lqr, K, x0, 30)
    Acl = lqr.closed_loop(K)
    assert torch.allclose(xs[30], torch.linalg.matrix_power(Acl, 30) @ x0, rtol=1e-12, atol=1e-15)
    assert torch.allclose(us[0], -K @ x0)
    assert xs.shape == (31, 2) and us.shape == (30, 1)
    w = torch.zeros(30, 2, dtype=torch.float64)
    w[0, 1] = 1.0
    xs_w, _ = closed_loop_response(lqr, K, torch.zeros(2, dtype=torch.float64), 30, w=w)
    assert torch.allclose(xs_w[5], torch.linalg.matrix_power(Acl, 4) @ w[0], rtol=1e-12, atol=1e-15)


def test_closed_loop_response_validates():
    lqr = systems.pendulum()
    K = lqr.optimal_gain()
    with pytest.raises(LQRInputError, match="x0 must have shape"):
        closed_loop_response(lqr, K, [1.0, 2.0, 3.0], 5)
    with pytest.raises(LQRInputError, match="steps must be"):
        closed_loop_response(lqr, K, [1.0, 0.0], 0)
    with pytest.raises(LQRInputError, match="w must have shape"):
        closed_loop_response(lqr, K, [1.0, 0.0], 5, w=torch.zeros(4, 2))
    with pytest.raises(LQRInputError, match="NaN or inf"):
        closed_loop_response(lqr, K, [float("nan"), 0.0], 5)
