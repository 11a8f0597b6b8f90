"""The book's protocols (book/protocols.py) and book/harness.py run end to end and return what they promise."""

import math

import numpy as np
import pytest
import torch

import harness
import lqrlib
import protocols
from lqrlib import systems
from lqrlib.errors import LQRInputError, NoStabilizingGainError, RiccatiAccuracyError
from lqrlib.riccati import riccati_gain


def test_closed_forms_match_autograd():
    c = protocols.closed_forms_vs_autograd()
    for backend in ("structured", "kronecker"):
        assert c.grad[backend] < 1e-12
        assert c.hessian[backend] < 1e-12
        assert c.gauss_newton_alone[backend] > 0.5  # away from K*, Lambda matters
    assert c.lambda_share_opt < 1e-12
    assert c.grad_norm_opt < 1e-10
    lqr = systems.random_system(3, 2, 1)
    assert lqr.is_stabilizing(c.K)


def test_pendulum_second_order_rules_converge():
    comp = protocols.pendulum_four_rules(rules=("natural", "gauss_newton", "newton"))
    assert len(comp.starts) == 5
    for rule, hs in comp.histories.items():
        for h in hs:
            assert h.converged and h.error[-1] < 1e-6, (rule, h)
            assert all(comp.lqr.is_stabilizing(K) for K in h.gains)
    rows = {r["rule"]: r for r in comp.summary(tol=1e-6)}
    assert rows["gauss_newton"]["iterations"] < rows["natural"]["iterations"]
    assert rows["natural"]["converged"] == 5
    errs = comp.errors("natural")
    assert errs.shape[0] == 5 and np.all(np.isfinite(errs))


def test_random_gn_vs_newton_lambda_share_and_convergence():
    comp = protocols.random_gn_vs_newton(starts=3)
    share = comp.settings["lambda_share_at_starts"]
    assert share.shape == (3,) and np.all((share > 0) & (share < 1.5))
    # the share is gamma |Lambda| / |H + gamma Lambda| at each start, recomputed independently
    lqr = comp.lqr
    for K0, sh in zip(comp.starts, share):
        pt = lqr.at(K0)
        lam = pt.hessian - pt.gauss_newton  # gamma Lambda
        assert sh == pytest.approx(float(torch.linalg.norm(lam) / torch.linalg.norm(pt.hessian)), rel=1e-10)
    for hs in comp.histories.values():
        assert all(h.converged for h in hs)


def test_hessian_assembly_timing_and_notes():
    t = protocols.hessian_assembly_timing([8, 32], backends=("kronecker", "structured"), family="reconstruction",
                                          repeats=1)
    assert all(math.isfinite(x) and x > 0 for x in (t.seconds["kronecker"][0], t.seconds["structured"][0]))
    # random_system(32, 1, 32) is at the edge of float64 (open-loop radius ~2.8, one input): where K* is
    # not computable (on every machine seen so far) that is recorded, never timed silently; whether it is
    # computable is the machine's business, the note's agreement with optimal_gain is not
    try:
        systems.random_system(32, 1, 32).optimal_gain()
        computable = True
    except (NoStabilizingGainError, RiccatiAccuracyError):
        computable = False
    assert (32 in t.notes) == (not computable)
    assert computable or "not computable" in t.notes[32]
    assert 8 not in t.notes
    s = protocols.hessian_assembly_timing([8, 16, 24], backends=("structured",), family="stable", repeats=1)
    assert all(math.isfinite(x) for x in s.seconds["structured"])
    with pytest.raises(LQRInputError, match="family"):
        protocols.hessian_assembly_timing([8], family="nope")


def test_fit_exponent_recovers_a_power_law():
    n = np.array([10, 20, 40, 80])
    assert harness.fit_exponent(n, 3e-7 * n**3.0) == pytest.approx(3.0, abs=1e-12)
    with pytest.raises(LQRInputError, match="at least 2"):
        harness.fit_exponent([8], [1.0])


def test_draw_starts_are_stabilizing_and_seeded():
    lqr = systems.pendulum()
    K_star = lqr.optimal_gain()
    a = harness.draw_starts(lqr, K_star, 4, 0.5, seed=3)
    b = harness.draw_starts(lqr, K_star, 4, 0.5, seed=3)
    assert len(a) == 4 and all(lqr.is_stabilizing(K) for K in a)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    with pytest.raises(LQRInputError, match="gamma-stabilizing in max_draws"):
        harness.draw_starts(lqr, K_star, 3, 1e4, seed=0, max_draws=5)
    with pytest.raises(LQRInputError, match="count"):
        harness.draw_starts(lqr, K_star, 0, 0.5, seed=0)


def test_building_fixed_protocol_small():
    comp = protocols.building_comparison(rules=("gauss_newton",), starts=2, iterations=12)
    for h in comp.histories["gauss_newton"]:
        assert h.iterations == 12 and h.line_search == "fixed"
        # fixed step 0.5: the error ratio tends to 1 - 0.5
        assert abs(h.error[-1] / h.error[-2] - 0.5) < 0.02
    with pytest.raises(LQRInputError, match="protocol"):
        protocols.building_comparison(protocol="adaptive")


def test_reference_solvers_on_a_stable_system():
    lqr = systems.stable_random_system(6, 2, 0)
    out = protocols.reference_solvers(lqr, tol=1e-8, repeats=1)
    assert out["riccati_seconds"] > 0 and out["hewer_converged"]
    # Hewer's iteration by its own formula (K+ = gamma G^{-1} B'PA) from K = 0 reaches the tolerance
    K, K_star = torch.zeros(2, 6, dtype=torch.float64), lqr.optimal_gain()
    for _ in range(out["hewer_iterations"]):
        K = riccati_gain(lqr, lqr.value_matrix(K))
    assert float(torch.linalg.matrix_norm(K - K_star)) < 1e-8 * 10


def test_peak_memory_sees_the_kronecker_matrix():
    n = 48  # large enough that the n^2 x n^2 matrix dwarfs the ~5 MB first-use overhead of LAPACK
    need = (n * n) ** 2 * 8  # one n^2 x n^2 float64 matrix
    assert protocols.hessian_peak_memory(n, 1, "kronecker") >= need
    assert protocols.hessian_peak_memory(n, 1, "structured") < need


def test_iteration_cost_times_each_rule_and_refuses_unknown_ones():
    cost = protocols.iteration_cost([6, 10], rules=("natural", "newton"), repeats=1)
    assert set(cost) == {"natural", "newton"}
    assert all(len(v) == 2 and all(t > 0 for t in v) for v in cost.values())
    with pytest.raises(LQRInputError, match="rule must be one of"):
        protocols.iteration_cost([6], rules=("hewer",), repeats=1)


def test_median_time_returns_the_median_and_the_last_result():
    calls = []
    t, repeats, out = harness.median_time(lambda: calls.append(1) or len(calls), 5, warmup=2)
    assert repeats == 5 and len(calls) == 7 and out == 7 and t >= 0


def test_relative_error_is_scale_free():
    x, ref = np.array([1.0, 2.0, 2.0]), np.array([1.0, 2.0, 2.5])
    assert harness.relative_error(x, ref) == pytest.approx(0.5 / float(np.linalg.norm(ref)), rel=1e-15)
    assert harness.relative_error(1e9 * x, 1e9 * ref) == pytest.approx(harness.relative_error(x, ref), rel=1e-14)


# -- where the fixed unit Newton step fails ------------------------------------


def test_newton_spread_sweep_matches_an_independent_newton_step():
    lqr = systems.shear_building(n_stories=4)
    K_star = lqr.optimal_gain()
    sw = protocols.newton_spread_sweep(lqr, (0.02, 0.3), starts=4, iterations=10)
    assert sw.distance.shape == (2, 4) and list(sw.found) == [4, 4]
    for i in range(2):
        for j, K0 in enumerate(sw.starts[i]):
            assert lqr.is_stabilizing(K0)
            # the literal Kronecker forms (Eqs 16, 19, 21-23), not the structured ones the sweep uses
            H = lqr.hessian(K0, backend="kronecker")
            g = lqr.grad(K0).mT.reshape(-1)  # vec(grad), by hand
            lam = torch.linalg.eigvalsh(H)
            assert sw.min_eig[i, j] == pytest.approx(float(lam[0]), rel=1e-8, abs=1e-10 * float(lam.abs().max()))
            d0 = float(torch.linalg.matrix_norm(K0 - K_star))
            assert sw.distance[i, j] == pytest.approx(d0, rel=1e-12)
            if lam[0] > 0:  # undamped Newton step
                D = -torch.linalg.solve(H, g).reshape(lqr.n, lqr.m).T
                assert sw.step_ratio[i, j] == pytest.approx(float(D.norm()) / d0, rel=1e-6)
                assert sw.first_leaves[i, j] == (not lqr.is_stabilizing(K0 + D))
                # the bound the class docstring states: |K0 + D - K*| <= model_error |K0 - K*|
                assert float((K0 + D - K_star).norm()) <= sw.model_error[i, j] * d0 * (1 + 1e-9)
    # the run either left the set or stayed stabilizing to its end
    assert np.all(sw.run_leaves | np.isfinite(sw.final_error))
    assert sw.share_leaving().shape == (2,) and len(sw.rows()) == 2


def test_newton_spread_sweep_relative_scale_and_fewer_starts():
    lqr = systems.shear_building(n_stories=3)
    sw = protocols.newton_spread_sweep(lqr, (0.1,), relative=True, starts=3, iterations=5)
    assert sw.scales[0] == pytest.approx(0.1 * sw.K_star_norm / math.sqrt(lqr.m * lqr.n), rel=1e-12)
    d = sw.distance[0]
    assert np.all(d < 10 * 0.1 * sw.K_star_norm)
    # far too wide: no stabilizing start in 3 draws, reported as NaN, not as a number
    far = protocols.newton_spread_sweep(lqr, (1e6,), starts=2, max_draws=3)
    assert far.found[0] == 0 and math.isnan(far.share_leaving()[0]) and math.isnan(far.median_step_ratio()[0])
    with pytest.raises(LQRInputError, match="spreads"):
        protocols.newton_spread_sweep(lqr, (0.1, -1.0))
    with pytest.raises(LQRInputError, match="spreads"):
        protocols.newton_spread_sweep(lqr, ())
    with pytest.raises(LQRInputError, match="starts"):
        protocols.newton_spread_sweep(lqr, (0.1,), starts=0)


def test_slicot_building_is_nearly_quadratic_for_newton():
    # |B|_F ~ 1.3e-4: near K* a unit Newton step lands on K* (step ratio 1) and never leaves the set
    lqr = systems.slicot_building()
    sw = protocols.newton_spread_sweep(lqr, (0.02, 0.5), starts=3, iterations=8)
    assert np.all(sw.definite) and not sw.run_leaves.any() and not sw.first_leaves.any()
    assert np.all(np.abs(sw.step_ratio - 1) < 0.01), sw.step_ratio
    assert np.all(sw.final_error < 1e-10)


def test_reference_gains_value_iteration_and_scipy():
    r = protocols.value_iteration_vs_scipy(sizes=(8, 48), max_iter=5000)
    # n = 8: value iteration converges to rounding level (whether its 1e-14 test is met is rounding's
    # decision) and agrees with scipy; both stabilizing, far inside the set
    assert r.vi_finite[0] and r.vi_change[0] < 1e-12 and r.vi_rho[0] < 0.99 and r.scipy_rho[0] < 0.99
    assert r.vi_stabilizing[0] and r.scipy_stabilizing[0] and r.scipy_raised[0] == ""
    assert r.gain_gap[0] < 1e-10 and r.optimal_gain_error[0] == ""
    lqr = systems.random_system(8, 1, 8)
    assert r.vi_rho[0] == pytest.approx(lqr.discounted_radius(lqr.optimal_gain()), rel=1e-10)
    # n = 48: no float64 reference is stabilizing (value iteration's gain is not; scipy raises, or returns
    # a P whose gain is not: which of the two depends on the machine), and optimal_gain says so
    assert not r.stabilizing_reference(1) and r.vi_rho[1] > 1
    assert r.scipy_raised[1] != "" or r.scipy_rho[1] > 1
    assert r.optimal_gain_error[1] != ""
    with pytest.raises(LQRInputError, match="max_iter"):
        protocols.value_iteration_vs_scipy(sizes=(8,), max_iter=0)


def test_seconds_per_update_counts_moving_updates_only():
    # hand-made histories: K moves in updates 1 and 2 only, then stays (a converged run's cache hits)
    def history(gains, times):
        n = len(gains)
        g = np.array(gains, dtype=float).reshape(n, 1, 1)
        return lqrlib.History(rule="newton", thetas=g.reshape(n, 1), gains=g, cost=np.ones(n), grad_norm=np.ones(n),
                              relative_grad=np.ones(n), evaluations=np.arange(1, n + 1), time=np.array(times),
                              converged=True, reason="test")

    moving = history([0.0, 1.0, 2.0, 2.0, 2.0], [0.0, 3.0, 6.0, 6.1, 6.2])
    always = history([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])
    comp = harness.Comparison(None, None, [], {"newton": [moving], "gradient": [always]})
    assert comp.seconds_per_update("newton") == pytest.approx(3.0)  # 6 s over the 2 moving updates, not 6.2 / 4
    assert comp.seconds_per_update("gradient") == pytest.approx(1.0)
    comp.histories["still"] = [history([1.0, 1.0], [0.0, 1.0])]
    assert math.isnan(comp.seconds_per_update("still"))  # no moving update: left out


def test_value_iteration_vs_scipy_stops_at_its_own_tolerance():
    # a looser rtol stops earlier; vi_stopped must judge by that rtol, not by 1e-14
    r = protocols.value_iteration_vs_scipy(sizes=(8,), rtol=1e-8, max_iter=5000)
    assert r.vi_finite[0] and 1e-14 < r.vi_change[0] <= 1e-8
    assert r.vi_stopped(0)
