"""Tests of the lqrlib.sampling estimators against the closed forms of lqrlib.lqr.

Rate tests: over fixed seeds, the median error at 64 N must be at most 0.4
times the median error at N for an O(N^-1/2) estimator. The theory predicts
1/8 = 0.125; 0.4 leaves a factor 3.2, about 3.5 standard deviations of the
log-ratio of two medians of 12 draws (each median's log has a standard
deviation near 0.25 for a Rayleigh-like error norm), so the check does not
hinge on the particular random stream of a machine. Sizes are chosen so that
the bias of truncation (gamma^T) and smoothing (r^2) stays far below the
statistical error at 64 N.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import sample_efficiency as SE  # the book's protocol module (book/ is on sys.path, tests/conftest.py)
from lqrlib import LQR, LQRInputError, NotStabilizingError, sampling as S, systems
from lqrlib.linalg import vec

SEEDS = range(12)


@pytest.fixture(scope="module")
def di():
    return systems.double_integrator()


@pytest.fixture(scope="module")
def K_di():
    return torch.tensor([[0.2, 0.8]], dtype=torch.float64)


def median_ratio(err_small, err_large):
    return float(np.median(err_large) / np.median(err_small))


def rel(a, b):
    return float(torch.linalg.norm((a - b).flatten()) / torch.linalg.norm(b.flatten()))


def truncated_cost(lqr, K, T):
    """``E J_tau(K) = J(K) - truncation_bias``, the expected truncated return."""
    return float(lqr.cost(K)) - S.truncation_bias(lqr, K, T)


def transitions(lqr, K, N, T, seed, explore=1.0):
    return S.collect_transitions(lqr, K, N, T, seed, explore=explore)


def q_at(lqr, K, N, T, seed, explore=1.0):
    """LSTD-Q from fresh exploring rollouts at the gain itself."""
    return S.q_function(transitions(lqr, K, N, T, seed, explore), K, lqr.gamma)


def grad_vec(pt):
    return vec(pt.grad)


# -- the double integrator -------------------------------------------------


def test_double_integrator_is_well_posed(di):
    # to rounding (the fuzz moves each entry by a few ulps; zeros stay zero)
    torch.testing.assert_close(di.A, torch.tensor([[1.0, 1.0], [0.0, 1.0]], dtype=torch.float64), rtol=1e-14, atol=0)
    torch.testing.assert_close(di.B, torch.tensor([[0.0], [1.0]], dtype=torch.float64), rtol=1e-14, atol=0)
    assert di.gamma == 0.9
    K0 = torch.zeros(1, 2, dtype=torch.float64)
    assert di.discounted_radius(K0) == pytest.approx(math.sqrt(0.9))
    K = di.optimal_gain()
    assert di.is_stabilizing(K)
    assert float(torch.linalg.norm(di.grad(K))) < 1e-10 * float(torch.linalg.norm(di.grad(K0)))
    assert float(torch.linalg.eigvalsh(di.Sigma_eff).min()) > 0
    with pytest.raises(LQRInputError, match="gamma"):
        systems.double_integrator(gamma=1.0)
    with pytest.raises(LQRInputError, match="r must be positive"):
        systems.double_integrator(r=0.0)
    # Recht's noise, 1e-2 * randn, is covariance 1e-4 I; the chapter's default is 100 times that
    torch.testing.assert_close(di.Sigma_w, 1e-2 * torch.eye(2, dtype=torch.float64))
    recht = systems.double_integrator(sigma_w=1e-4)
    torch.testing.assert_close(recht.Sigma_w, 1e-4 * torch.eye(2, dtype=torch.float64))
    torch.testing.assert_close(recht.optimal_gain(), di.optimal_gain(), rtol=1e-9, atol=0)  # noise leaves K* alone


# -- rollouts and truncation ---------------------------------------------------


def test_rollout_shapes_dtype_and_seed(di, K_di):
    r = S.rollout(di, K_di, 7, 5, 3, explore=0.5, record=True)
    assert r.states.shape == (6, 7, 2) and r.inputs.shape == (5, 7, 1) and r.costs.shape == (5, 7)
    assert r.returns.dtype == torch.float64 and r.transitions == 35
    disc = 0.9 ** torch.arange(5, dtype=torch.float64)
    torch.testing.assert_close(r.returns, (disc[:, None] * r.costs).sum(0))
    # dynamics hold sample by sample: the residual x' - A x - B u is the noise (variance 1e-2)
    res = r.states[1:] - r.states[:-1] @ di.A.mT - r.inputs @ di.B.mT
    assert 0.02 < float(res.std()) < 0.3
    again = S.rollout(di, K_di, 7, 5, torch.Generator().manual_seed(3), explore=0.5)
    torch.testing.assert_close(again.returns, r.returns, rtol=0, atol=0)
    f32 = LQR(*(t.float() for t in (di.A, di.B, di.Q, di.R, di.Sigma0, di.Sigma_w)), di.gamma)
    assert S.rollout(f32, K_di, 4, 3, 0).returns.dtype == torch.float32


def test_truncation_bias_matches_an_independent_sum(di, K_di):
    pt = di.at(K_di)
    QK = di.Q + K_di.mT @ di.R @ K_di
    for T in (1, 5, 40):
        cov, partial = di.Sigma0.clone(), 0.0
        for t in range(T):
            partial += 0.9**t * float(torch.trace(QK @ cov))
            cov = pt.Acl @ cov @ pt.Acl.mT + di.Sigma_w
        assert truncated_cost(di, K_di, T) == pytest.approx(partial, rel=1e-10)
        assert S.truncation_bias(di, K_di, T) >= 0
    # geometric decay: bias(2T) / bias(T) is about gamma^T times a ratio of bounded numbers
    b20, b40 = S.truncation_bias(di, K_di, 20), S.truncation_bias(di, K_di, 40)
    assert b40 < 2 * 0.9**20 * b20


def test_mean_return_is_the_truncated_cost(di, K_di):
    T, N = 12, 40000
    r = S.rollout(di, K_di, N, T, 11)
    se = float(r.returns.std()) / math.sqrt(N)
    assert abs(float(r.returns.mean()) - truncated_cost(di, K_di, T)) < 4 * se
    # and the truncation bias at T = 12 is visible against J at this precision
    assert S.truncation_bias(di, K_di, T) > 4 * se


def test_student_t_noise_has_the_same_covariance_and_heavier_tails():
    g = torch.Generator().manual_seed(0)
    z = S.Noise("student-t", 5).draw((200000, 2), g, torch.float64, "cpu")
    torch.testing.assert_close(z.mT @ z / z.shape[0], torch.eye(2, dtype=torch.float64), atol=0.05, rtol=0)
    kurt = float((z[:, 0] ** 4).mean())
    assert kurt > 4.0  # Gaussian: 3; Student-t with 5 dof: 9 (heavy tails converge slowly)


# -- zeroth-order gradient ------------------------------------------------------------


def _smoothed_gradient_on_circle(lqr, K, r, nodes=256):
    """grad J_r = (d / r^2) E_U[J(K+U) U] on the circle (d = 2), trapezoid rule (spectrally accurate)."""
    ang = 2 * math.pi * torch.arange(nodes, dtype=torch.float64) / nodes
    U = r * torch.stack([torch.cos(ang), torch.sin(ang)], 1)
    J = torch.stack([lqr.cost(K + u.reshape(1, 2)) for u in U])  # vec of a 1 x 2 gain is itself
    return 2 / r**2 * (J[:, None] * U).mean(0)


def test_smoothing_bias_is_second_order_in_r(di, K_di):
    g = di.grad(K_di)
    b = [float(torch.linalg.norm(_smoothed_gradient_on_circle(di, K_di, r) - g)) for r in (0.01, 0.005)]
    assert 3.0 < b[0] / b[1] < 5.0  # O(r^2): ratio 4
    assert b[0] < 1e-2 * float(torch.linalg.norm(g))


@pytest.mark.parametrize("two_point, N", [(True, 40), (False, 400)])
def test_zeroth_order_error_falls_like_root_n(di, K_di, two_point, N):
    g = di.grad(K_di)
    errs = {}
    for n_dir in (N, 64 * N):
        errs[n_dir] = [rel(S.zeroth_order_gradient(di, K_di, n_dir, 0.02, 80, s, two_point=two_point).value, g)
                       for s in SEEDS]
    assert median_ratio(errs[N], errs[64 * N]) <= 0.4


def test_zeroth_order_counts_and_batches(di, K_di):
    e = S.zeroth_order_gradient(di, K_di, 10, 0.1, 7, 0)
    assert (e.rollouts, e.transitions) == (20, 140)
    e1 = S.zeroth_order_gradient(di, K_di, 10, 0.1, 7, 0, two_point=False)
    assert (e1.rollouts, e1.transitions) == (10, 70)
    Ks = torch.stack([K_di, 0.5 * K_di])
    eb = S.zeroth_order_gradient(di, Ks, 3000, 0.02, 80, 1, common_random_numbers=True)
    assert eb.value.shape == (2, 1, 2) and eb.rollouts == 12000  # one m x n gradient per gain
    for k, gk in zip(Ks, eb.value):
        assert rel(gk, di.grad(k)) < 0.1


# -- LSTD-Q, Sigma, natural and Gauss-Newton ----------------------------------------------


def _noise_free(lqr):
    return LQR(lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, torch.zeros_like(lqr.Sigma_w), lqr.gamma)


@pytest.mark.parametrize("system", ["di", "pendulum", "random"])
def test_lstdq_is_exact_without_noise(system, di, random_lqr, stabilizing_gain):
    if system == "di":
        lqr, K, ex = _noise_free(di), torch.tensor([[0.2, 0.8]], dtype=torch.float64), 1.0
    elif system == "pendulum":
        lqr = _noise_free(systems.pendulum())
        K, ex = 0.5 * lqr.optimal_gain(), 100.0
    else:
        lqr = _noise_free(random_lqr(4, 2, 3))
        K, ex = stabilizing_gain(lqr, 3), 1.0
    q = q_at(lqr, K, 5, 10, 0, explore=ex)
    pt = lqr.at(K)
    assert rel(q.G, pt.G) < 1e-8
    assert rel(q.E, pt.E) < 1e-8
    assert rel(q.P, pt.P) < 1e-8
    assert abs(float(q.q0)) < 1e-8 * float(torch.linalg.norm(pt.P))
    # descent directions, added (K + a D): -G^{-1} E and -2 E
    torch.testing.assert_close(S.gauss_newton_direction(q), -torch.linalg.solve(pt.G, pt.E), rtol=1e-7, atol=0)
    torch.testing.assert_close(S.natural_direction(q), -2 * pt.E, rtol=1e-7, atol=1e-9)


def test_lstdq_off_policy_target_gain(di, K_di):
    """The same exploring data give the Q-function of another gain (exactly without noise)."""
    lqr = _noise_free(di)
    tr = S.collect_transitions(lqr, K_di, 4, 10, 1, explore=1.0)
    K2 = torch.tensor([[0.4, 1.5]], dtype=torch.float64)
    q = S.q_function(tr, K2, lqr.gamma)
    assert rel(q.E, lqr.at(K2).E) < 1e-8 and rel(q.G, lqr.at(K2).G) < 1e-8


def test_lstdq_error_falls_like_root_n(di, K_di):
    pt = di.at(K_di)
    errs = {N: [rel(torch.cat([q.G, q.E], 1), torch.cat([pt.G, pt.E], 1))
                for q in (q_at(di, K_di, N, 20, s) for s in SEEDS)] for N in (4, 256)}
    assert median_ratio(errs[4], errs[256]) <= 0.4


def test_sigma_error_falls_like_root_n(di, K_di):
    Sig = di.at(K_di).Sigma
    errs = {N: [rel(S.state_covariance(transitions(di, K_di, N, 60, s), K_di, di.gamma), Sig) for s in SEEDS]
            for N in (20, 1280)}
    assert median_ratio(errs[20], errs[1280]) <= 0.4


# -- sampled Newton -------------------------------------------------------------------------


def test_sampled_hessian_error_falls_and_it_holds_lambda(di, K_di):
    H = di.hessian(K_di)
    H_gn = di.gauss_newton(K_di)
    errs = {}
    for N in (40, 2560):
        errs[N] = [rel(S.sampled_hessian(transitions(di, K_di, N, 80, s), K_di, di.gamma).value, H) for s in SEEDS[:8]]
    assert median_ratio(errs[40], errs[2560]) <= 0.4
    # the estimate is far closer to H + gamma Lambda than to the Gauss-Newton part alone
    assert np.median(errs[2560]) < 0.2 * rel(H_gn, H)


def test_newton_direction_converges(di, K_di):
    pt = di.at(K_di)
    D = -torch.linalg.solve(pt.hessian, grad_vec(pt))
    est = S.newton_direction(transitions(di, K_di, 4000, 80, 0), K_di, di.gamma)
    assert est.value.shape == (1, 2) and not est.extra["fallback"]
    assert rel(vec(est.value), D) < 0.1
    # a descent direction: <grad, D> < 0
    assert float(grad_vec(pt) @ vec(est.value)) < 0
    assert (est.rollouts, est.transitions) == (4000, 320000)


# -- nominal control --------------------------------------------------------------------


def test_identification_exact_without_noise_and_rate(di, K_di):
    lqr = _noise_free(di)
    A, B = S.identify(S.collect_transitions(lqr, K_di, 1, 10, 0, explore=1.0))
    torch.testing.assert_close(A, di.A, rtol=0, atol=1e-10)
    torch.testing.assert_close(B, di.B, rtol=0, atol=1e-10)
    AB = torch.cat([di.A, di.B], 1)
    errs = {}
    for N in (2, 128):
        errs[N] = [rel(torch.cat(S.identify(S.collect_transitions(di, K_di, N, 20, s, 1.0)), 1), AB) for s in SEEDS]
    assert median_ratio(errs[2], errs[128]) <= 0.4


def test_nominal_gain_approaches_k_star(di, K_di):
    K_star = di.optimal_gain()
    est = S.nominal_gain(S.collect_transitions(di, K_di, 20, 20, 0, 1.0), di.Q, di.R, di.gamma)
    assert rel(est.value, K_star) < 1e-2
    assert (est.rollouts, est.transitions) == (20, 400)
    torch.testing.assert_close(est.extra["A"], di.A, rtol=0, atol=0.05)


# -- bad input -------------------------------------------------------------------------------


def test_bad_input_raises(di, K_di):
    unstable = torch.tensor([[0.0, -2.0]], dtype=torch.float64)
    with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
        S.rollout(di, unstable, 10, 5, 0)
    with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
        S.zeroth_order_gradient(di, unstable, 10, 0.1, 5, 0)
    with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
        S.collect_transitions(di, unstable, 10, 5, 0, explore=1.0)
    with pytest.raises(LQRInputError, match="n_rollouts must be a positive integer"):
        S.rollout(di, K_di, 0, 5, 0)
    with pytest.raises(LQRInputError, match="horizon must be a positive integer"):
        S.rollout(di, K_di, 10, 0, 0)
    with pytest.raises(LQRInputError, match="radius must be positive"):
        S.zeroth_order_gradient(di, K_di, 10, 0.0, 5, 0)
    with pytest.raises(LQRInputError, match="radius must be positive"):
        S.zeroth_order_gradient(di, K_di, 10, -1.0, 5, 0)
    with pytest.raises(LQRInputError, match="n_directions must be a positive integer"):
        S.zeroth_order_gradient(di, K_di, 0, 0.1, 5, 0)
    with pytest.raises(LQRInputError, match="explore must be positive"):
        S.collect_transitions(di, K_di, 10, 5, 0, explore=0.0)
    with pytest.raises(LQRInputError, match="noise must be one of"):
        S.LQRSimulator(di, "cauchy")
    with pytest.raises(LQRInputError, match="dof must be an integer >= 3"):
        S.Noise("student-t", dof=2)
    with pytest.raises(LQRInputError, match="system must be an LQR or an environment"):
        S.rollout(object(), K_di, 10, 5, 0)
    with pytest.raises(LQRInputError, match=r"K must have shape \(1, 2\)"):
        S.rollout(S.LQRSimulator(di), torch.zeros(2, 2, dtype=torch.float64), 10, 5, 0)
    with pytest.raises(NotStabilizingError, match="diverged"):
        S.rollout(S.LQRSimulator(di), torch.tensor([[0.0, -1e3]], dtype=torch.float64), 10, 200, 0)
    with pytest.raises(LQRInputError, match="generator must be"):
        S.rollout(di, K_di, 10, 5, "seed")
    with pytest.raises(LQRInputError, match="transitions must number at least"):
        q_at(di, K_di, 1, 3, 0)
    with pytest.raises(LQRInputError, match="transitions must be a Transitions or Moments"):
        S.q_function([], K_di, 0.9)
    with pytest.raises(LQRInputError, match="K must hold one gain or n_rollouts=10 gains"):
        S.rollout(di, torch.stack([K_di] * 3), 10, 5, 0)
    with pytest.raises(NotStabilizingError, match="gamma-stabilizing"):
        S.truncation_bias(di, unstable, 5)
    with pytest.raises(LQRInputError, match="learners must be"):
        SE.sample_efficiency(di, K_di, learners=("adam",))


def test_mean_return_with_correlated_noise(random_lqr, stabilizing_gain):
    lqr = random_lqr(3, 2, 5)  # non-diagonal Sigma0, rank-deficient Sigma_w
    K = stabilizing_gain(lqr, 5)
    T, N = 15, 40000
    r = S.rollout(lqr, K, N, T, 2)
    se = float(r.returns.std()) / math.sqrt(N)
    assert abs(float(r.returns.mean()) - truncated_cost(lqr, K, T)) < 4 * se
    r_t = S.rollout(S.LQRSimulator(lqr, S.Noise("student-t", 5)), K, N, T, 3)  # same covariances: same mean
    se_t = float(r_t.returns.std()) / math.sqrt(N)
    assert abs(float(r_t.returns.mean()) - truncated_cost(lqr, K, T)) < 4 * se_t


def test_estimators_respect_float32(di, K_di):
    f32 = LQR(*(t.float() for t in (di.A, di.B, di.Q, di.R, di.Sigma0, di.Sigma_w)), di.gamma)
    K = K_di.float()
    g = S.zeroth_order_gradient(f32, K, 200, 0.05, 30, 0).value
    q = q_at(f32, K, 20, 30, 0)
    h = S.sampled_hessian(transitions(f32, K, 20, 30, 0), K, f32.gamma).value
    A_hat, _ = S.identify(S.collect_transitions(f32, K, 5, 30, 0, 1.0))
    assert all(t.dtype == torch.float32 for t in (g, q.G, q.E, h, A_hat))
    assert rel(q.G.double(), di.at(K_di).G) < 0.1
