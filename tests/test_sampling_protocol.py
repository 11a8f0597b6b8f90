"""The book's sample-efficiency protocol, the verdict rows, step tuning and Recht's anchor (tiny budgets).

The protocol modules live in book/ (``sample_efficiency.py``, ``recht_anchor.py``),
not in lqrlib; tests/conftest.py puts book/ on ``sys.path``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import recht_anchor as anchor
import sample_efficiency as SE
from lqrlib import LQRInputError, systems
from lqrlib.sampling import rollout


@pytest.fixture(scope="module")
def di():
    return systems.double_integrator()


K0 = torch.tensor([[0.1, 0.5]], dtype=torch.float64)


@pytest.fixture(scope="module")
def tiny(di):
    return SE.sample_efficiency(di, K0, seeds=2, horizon=20, max_rollouts=64, directions=4, zo_step=1e-3)


def test_sample_efficiency_protocol_tiny(di, tiny):
    res = tiny
    assert tuple(res.traces) == SE.LEARNERS
    assert res.start_error == pytest.approx(float((di.cost(K0) - res.J_star) / res.J_star))
    budgets = [1, 8, 64]
    for tr in res.traces.values():
        assert len(tr.rollouts) == 2
        for r, e in zip(tr.rollouts, tr.errors):
            assert r[0] == 0 and np.all(np.diff(r) > 0) and r[-1] <= 64
            assert np.all((e >= -1e-12) | np.isinf(e))
        share = tr.stable_share(budgets)
        assert np.all((share >= 0) & (share <= 1))
        reach = [tr.reached(eps) for eps in (1e-1, 1e-2, 1e-4)]
        assert np.all(reach[0] <= reach[1]) and np.all(reach[1] <= reach[2])
    # nominal control from 64 rollouts is far better than the start (Recht's point, tiny budget)
    assert np.all(res.traces["nominal"].error_at([64])[:, 0] < 1e-2 * res.start_error)


def test_zeroth_order_is_recorded_at_every_iteration(tiny):
    for k in ("zeroth_order", "zeroth_order_crn"):
        for r in tiny.traces[k].rollouts:
            np.testing.assert_array_equal(np.diff(r), 8.0)  # 2 x 4 directions per update, each update recorded


def test_nominal_gets_exactly_the_reuse_learners_rollouts(tiny):
    for a, b in zip(tiny.traces["nominal"].rollouts, tiny.traces["gauss_newton_reuse"].rollouts):
        np.testing.assert_array_equal(a[: len(b)], b)


def test_reuse_learners_stay_stabilizing_and_beat_the_start(di):
    res = SE.sample_efficiency(di, K0, seeds=3, horizon=30, max_rollouts=64,
                              learners=("gauss_newton_reuse", "newton_reuse", "nominal"))
    assert all(res.always_stabilizing().values())
    for k in ("gauss_newton_reuse", "newton_reuse"):
        assert np.all(res.traces[k].error_at([64])[:, 0] < 1e-2 * res.start_error)


def _hand_trace(hits, n=4):
    """A trace whose seed s first reaches an error <= 1e-2 at ``hits[s]`` rollouts (never if inf)."""
    r = np.arange(n + 1) * 10.0
    errs = []
    for h in hits:
        e = np.full(n + 1, 0.5)
        if math.isfinite(h):
            e[int(h // 10):] = 1e-3
        errs.append(e)
    return SE.Trace([r.copy() for _ in hits], errs)


def test_verdict_rows_on_hand_built_traces():
    # medians, worst seeds and ratios known by construction, not recomputed through the same methods
    res = SE.SampleEfficiency({"nominal": _hand_trace([20.0, 10.0, 40.0]),
                               "newton": _hand_trace([40.0, 30.0, math.inf]),
                               "never": _hand_trace([math.inf] * 3)}, J_star=1.0, start_error=0.5, horizon=20, seeds=3)
    res.traces["never"].errors[1][2] = math.inf  # one unstable iterate
    rows = {r["learner"]: r for r in SE.verdict({"di": res}, (1e-1, 1e-2))}
    assert set(rows) == {"nominal", "newton", "never"} and all(r["system"] == "di" for r in rows.values())
    for eps in (1e-1, 1e-2):  # 0.5 > 1e-1 > 1e-2 > 1e-3: both thresholds are first met at the same count
        assert rows["nominal"]["median"][eps] == 20.0 and rows["nominal"]["worst"][eps] == 40.0
        assert rows["nominal"]["ratio"][eps] == 1.0
        assert rows["newton"]["median"][eps] == 40.0 and math.isinf(rows["newton"]["worst"][eps])
        assert rows["newton"]["ratio"][eps] == 2.0
        assert math.isinf(rows["never"]["median"][eps]) and math.isinf(rows["never"]["ratio"][eps])
    assert rows["nominal"]["stabilizing"] and rows["newton"]["stabilizing"] and not rows["never"]["stabilizing"]
    # without the reference learner every ratio is nan
    no_ref = SE.verdict({"di": res}, (1e-2,), reference="adam")
    assert all(math.isnan(r["ratio"][1e-2]) for r in no_ref)


def test_verdict_rows_tiny(tiny):
    rows = SE.verdict({"di": tiny}, (1e-1, 1e-2))
    assert [r["learner"] for r in rows] == list(SE.LEARNERS)
    for r in rows:
        for eps in (1e-1, 1e-2):
            assert r["worst"][eps] >= r["median"][eps]  # the worst seed needs at least the median's count
        assert r["median"][1e-1] <= r["median"][1e-2]  # a looser accuracy is reached no later


def test_fit_slope():
    b = np.array([1.0, 10.0, 100.0])
    assert SE.fit_slope(b, 3.0 / b) == pytest.approx(-1.0)
    assert math.isnan(SE.fit_slope(b, [np.inf, np.inf, 1.0]))


def test_estimator_errors_tiny(di):
    K = torch.tensor([[0.2, 0.8]], dtype=torch.float64)
    errs = SE.estimator_errors(di, K, [4, 64], seeds=2, horizon=20)
    assert set(errs) == set(SE.ESTIMATORS)
    for v in errs.values():
        assert v.shape == (2, 2) and np.all(np.isfinite(v)) and np.all(v >= 0)


def test_tuned_step_is_a_candidate_and_refuses_all_unstable(di):
    steps = (1e-4, 1e-3)
    step = SE.tune_zeroth_order_step(di, K0, steps, seeds=2, horizon=20, max_rollouts=80, directions=4)
    assert step in steps
    with pytest.raises(LQRInputError, match="steps must hold"):
        SE.tune_zeroth_order_step(di, K0, (1e3,), seeds=2, horizon=20, max_rollouts=80, directions=4)


def test_recht_setting_and_score():
    env = anchor.recht_simulator()
    zero = torch.zeros(1, 2, dtype=torch.float64)
    # Recht scores undiscounted: J_1 = x0'Q x0 = 1, and every later stage cost counts in full
    one_step = anchor._returns(rollout(env, zero, 4, 1, 0, record=True))
    torch.testing.assert_close(one_step, torch.ones(4, dtype=torch.float64))
    r = rollout(env, zero, 4, anchor.HORIZON, 0, record=True)
    assert bool((anchor._returns(r) > r.returns).all())  # the simulator's own returns are discounted
    x0 = env.reset(3, torch.Generator().manual_seed(0))
    torch.testing.assert_close(x0, torch.tensor([[-1.0, 0.0]] * 3, dtype=torch.float64))
    # one step from x0 with u = 0: x1 = A x0 + w, w = 1e-2 randn (covariance 1e-4 I)
    x1, c = env.step(torch.zeros(3, 1, dtype=torch.float64))
    torch.testing.assert_close(c, torch.ones(3, dtype=torch.float64))  # x0'Qx0 = 1
    res = x1 - torch.tensor([-1.0, 0.0], dtype=torch.float64)
    assert float(res.abs().max()) < 0.06
    g = torch.Generator().manual_seed(1)
    env.reset(20000, g)
    w = env.step(torch.zeros(20000, 1, dtype=torch.float64))[0] - torch.tensor([-1.0, 0.0], dtype=torch.float64)
    assert 0.9e-4 < float(w.var(0).mean()) < 1.1e-4
    assert math.isinf(anchor.recht_cost(np.zeros((1, 2))))  # open loop: double eigenvalue 1
    K_star = anchor._riccati_gain(anchor.A_RECHT, anchor.B_RECHT, anchor.Q_RECHT, anchor.R_RECHT)
    J_star = anchor.recht_cost(K_star)
    for d in (np.array([[0.05, 0.0]]), np.array([[0.0, -0.05]])):
        assert anchor.recht_cost(K_star + d) > J_star


def test_recht_anchor_tiny():
    a = anchor.recht_anchor(seeds=2, max_rollouts=200, nominal_rollouts=4)
    assert set(a.traces) == {"nominal", "policy_gradient", "random_search"}
    # nominal control from ONE open-loop rollout of 10 steps: the cost within 1e-2 of optimal (Recht: ~3 digits)
    assert a.median_error_at("nominal", 1) < 1e-2
    for k in ("policy_gradient", "random_search"):
        r = a.traces[k].rollouts[0]
        np.testing.assert_array_equal(np.diff(r), 40.0)
