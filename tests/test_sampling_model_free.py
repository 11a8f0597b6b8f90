"""Model-freeness of lqrlib.sampling, structurally, and the model-free exact Hessian's sqrt(N) rate.

Every estimator is handed an environment that raises on ANY attribute other
than the transition interface (reset, step, n, m, gamma, dtype, device):
A, B, Q, R, the noise covariances, ``lqr``, ``model``, private names. A
learner that touched the model would fail here.

Rate tests fit a log-log slope of the median error (over fixed seeds) against
the number of rollouts over a 256-fold range; theory says -1/2, the accepted
band [-0.8, -0.3] leaves room for the medians' scatter (about 0.1 in the
slope for 8 draws per size) and does not hinge on a random stream.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sample_efficiency as SE  # the book's protocol module (book/ is on sys.path, tests/conftest.py)
from lqrlib import LQRInputError, sampling as S, systems
from lqrlib.linalg import unvec, vec

ALLOWED = ("reset", "step", "n", "m", "gamma", "dtype", "device")
SIZES = (16, 64, 256, 1024, 4096)


class ModelAccess(AssertionError):
    pass


class RaisingEnvironment:
    """Only the transition interface; any other attribute (A, B, Sigma_w, ...) raises ModelAccess."""

    def __init__(self, lqr):
        sim = S.LQRSimulator(lqr)

        def get(name):
            if name == "reset":  # a real plant: no replay of noise (no common random numbers)
                return lambda batch, generator: sim.reset(batch, generator)
            return getattr(sim, name)

        object.__setattr__(self, "_get", get)

    def __getattribute__(self, name):
        if name in ALLOWED:
            return object.__getattribute__(self, "_get")(name)
        if name in ("__class__", "__dict__"):
            return object.__getattribute__(self, name)
        raise ModelAccess(f"model-free code read {name!r}")

    def __getattr__(self, name):  # pragma: no cover - __getattribute__ already raises
        raise ModelAccess(f"model-free code read {name!r}")


def rel(a, b):
    return float(torch.linalg.norm((a - b).flatten()) / torch.linalg.norm(b.flatten()))


@pytest.fixture(scope="module")
def di():
    return systems.double_integrator()


K_DI = torch.tensor([[0.2, 0.8]], dtype=torch.float64)


def test_the_raising_environment_raises_on_the_model(di):
    env = RaisingEnvironment(di)
    for name in ("A", "B", "Q", "R", "Sigma0", "Sigma_w", "lqr", "model", "_LQRSimulator__A"):
        with pytest.raises(ModelAccess):
            getattr(env, name)
    assert env.n == 2 and env.m == 1 and env.gamma == di.gamma


def test_every_estimator_runs_on_transitions_alone(di):
    env = RaisingEnvironment(di)
    pt = di.at(K_DI)
    r = S.rollout(env, K_DI, 50, 20, 0, explore=0.5, record=True)
    assert r.states.shape == (21, 50, 2)
    g = S.zeroth_order_gradient(env, K_DI, 400, 0.05, 60, 1).value
    assert rel(g, pt.grad) < 1.0
    with pytest.raises(LQRInputError, match="common_random_numbers needs a simulator"):
        S.zeroth_order_gradient(env, K_DI, 4, 0.05, 10, 1, common_random_numbers=True)
    tr = S.collect_transitions(env, K_DI, 200, 60, 2, explore=1.0)
    q = S.q_function(tr, K_DI, env.gamma)
    assert rel(q.E, pt.E) < 0.2 and rel(q.G, pt.G) < 0.2
    assert rel(S.state_covariance(tr, K_DI, env.gamma), pt.Sigma) < 0.3
    assert abs(q.cost / float(di.cost(K_DI)) - 1) < 0.3
    h = S.sampled_hessian(S.collect_transitions(env, K_DI, 200, 60, 5, explore=1.0), K_DI, env.gamma)
    assert rel(h.value, pt.hessian) < 0.3
    D = S.newton_direction(S.collect_transitions(env, K_DI, 200, 60, 6, explore=1.0), K_DI, env.gamma).value
    D_true = -unvec(torch.linalg.solve(pt.hessian, vec(pt.grad)), 1, 2)
    assert rel(D, D_true) < 0.3
    A_hat, B_hat = S.identify(tr)
    assert rel(torch.cat([A_hat, B_hat], 1), torch.cat([di.A, di.B], 1)) < 0.05
    K_nom = S.nominal_gain(tr.moments(), di.Q, di.R, env.gamma).value  # the cost weights are known
    assert rel(K_nom, di.optimal_gain()) < 0.05


@pytest.mark.parametrize("learner", ["natural", "gauss_newton", "newton", "gauss_newton_reuse", "newton_reuse",
                                     "zeroth_order", "nominal"])
def test_every_learner_runs_on_transitions_alone(di, learner):
    env = RaisingEnvironment(di)
    K0 = torch.tensor([[0.1, 0.5]], dtype=torch.float64)
    res = SE.sample_efficiency(di, K0, seeds=2, horizon=20, max_rollouts=24, learners=(learner,), environment=env,
                               directions=4, zo_step=1e-3)
    assert all(len(r) >= 2 for r in res.traces[learner].rollouts)


def _hessian_errors(lqr, K, explore, horizon, seeds=8):
    pt = lqr.at(K)
    m, n = K.shape
    D_true = -unvec(torch.linalg.solve(pt.hessian, vec(pt.grad)), m, n)
    env = RaisingEnvironment(lqr)
    eh, ed = [], []
    for N in SIZES:
        hs, ds = [], []
        for s in range(seeds):
            tr = S.collect_transitions(env, K, N, horizon, 7919 * N + s, explore)
            est = S.newton_direction(tr, K, env.gamma)
            hs.append(rel(est.extra["hessian"], pt.hessian))
            ds.append(rel(est.value, D_true))
        eh.append(np.median(hs))
        ed.append(np.median(ds))
    return np.array(eh), np.array(ed)


@pytest.mark.parametrize("system", ["double_integrator", "random_3x2"])
def test_model_free_hessian_and_newton_direction_converge_at_root_n(di, random_lqr, stabilizing_gain, system):
    if system == "double_integrator":
        lqr, K = di, K_DI
    else:
        lqr = random_lqr(3, 2, 17)
        K_star = lqr.optimal_gain()
        K = K_star + 0.3 * (stabilizing_gain(lqr, 17) - K_star)  # a gain where the Hessian is positive definite
    assert float(torch.linalg.eigvalsh(lqr.hessian(K))[0]) > 0  # so the Newton direction exists
    eh, ed = _hessian_errors(lqr, K, explore=1.0, horizon=20)
    pt = lqr.at(K)
    slope_h = SE.fit_slope(SIZES, eh)
    slope_d = SE.fit_slope(SIZES, ed)
    assert -0.8 <= slope_h <= -0.3, slope_h
    assert -0.8 <= slope_d <= -0.3, slope_d
    if system == "double_integrator":  # Lambda is large here (Gauss-Newton is off by 0.6)
        # Lambda is present: at the largest N the estimate is far closer to the Hessian than Gauss-Newton is
        assert eh[-1] < 0.25 * rel(pt.gauss_newton, pt.hessian)


def test_hessian_identity_holds_with_exact_quantities(random_lqr, stabilizing_gain):
    """H = J1 + J1' - 2 Sigma kron G with J1 = d vec(2 E(K') Sigma) / d vec(K') (Sigma fixed), exact forms."""
    from lqrlib.linalg import vec

    lqr = random_lqr(3, 2, 4)
    K = stabilizing_gain(lqr, 4)
    pt = lqr.at(K)
    Sig, G = pt.Sigma, pt.G

    def e_sigma(theta):
        return vec(2 * lqr.residual(unvec(theta, 2, 3)) @ Sig)

    J1 = torch.autograd.functional.jacobian(e_sigma, vec(K))
    H = J1 + J1.mT - 2 * torch.kron(Sig, G)
    assert rel(H, pt.hessian) < 1e-12


def test_state_covariance_and_hessian_are_exact_without_noise_given_the_start_covariance(di):
    """Noise-free: LSTD evaluates the Sigma of the sample start covariance exactly, off-policy."""
    from lqrlib import LQR

    clean = LQR(di.A, di.B, di.Q, di.R, di.Sigma0, torch.zeros_like(di.Sigma_w), di.gamma)
    tr = S.collect_transitions(clean, K_DI, 6, 15, 0, explore=1.0)
    S0 = tr.x0.mT @ tr.x0 / tr.rollouts
    sample = LQR(di.A, di.B, di.Q, di.R, S0, torch.zeros_like(di.Sigma_w), di.gamma)
    K2 = torch.tensor([[0.4, 1.2]], dtype=torch.float64)  # off-policy target
    assert rel(S.state_covariance(tr, K2, di.gamma), sample.at(K2).Sigma) < 1e-9
    h = S.sampled_hessian(tr, K2, di.gamma)
    assert rel(h.value, sample.hessian(K2)) < 1e-8


def test_moments_pool_is_the_moments_of_the_pooled_transitions(di):
    a = S.collect_transitions(di, K_DI, 3, 10, 0, explore=1.0)
    b = S.collect_transitions(di, 0.5 * K_DI, 4, 10, 1, explore=1.0)
    both = type(a)(*(torch.cat([getattr(a, f), getattr(b, f)]) for f in ("x", "u", "c", "x_next", "x0")), 7)
    pooled, direct = a.moments() + b.moments(), both.moments()
    for f in ("FF", "FN", "Fc", "ZZ", "ZX", "S0"):
        torch.testing.assert_close(getattr(pooled, f), getattr(direct, f), rtol=1e-12, atol=1e-12)
    assert (pooled.count, pooled.rollouts) == (70, 7)
    torch.testing.assert_close(S.q_function(pooled, K_DI, 0.9).Theta, S.q_function(both, K_DI, 0.9).Theta)
    for A, B in zip(S.identify(pooled), S.identify(both)):  # identification reads the same sums
        torch.testing.assert_close(A, B, rtol=1e-10, atol=1e-12)


def test_common_random_numbers_is_a_named_option_and_cuts_the_error(di):
    g = di.grad(K_DI)
    e_ind = [rel(S.zeroth_order_gradient(di, K_DI, 200, 0.05, 60, s).value, g) for s in range(8)]
    e_crn = [rel(S.zeroth_order_gradient(di, K_DI, 200, 0.05, 60, s, common_random_numbers=True).value, g)
             for s in range(8)]
    # replaying the noise removes the variance of J(K) itself: at least 3x (measured about 10x on this system)
    assert np.median(e_ind) > 3 * np.median(e_crn)


def test_simulator_replays_noise_only_when_asked(di):
    env = S.LQRSimulator(di)
    g = torch.Generator().manual_seed(3)
    x = env.reset(4, g, replicas=2)
    torch.testing.assert_close(x[:4], x[4:], rtol=0, atol=0)
    x1, _ = env.step(torch.zeros(8, 1, dtype=torch.float64))
    torch.testing.assert_close(x1[:4], x1[4:], rtol=0, atol=0)  # same noise in both blocks
    y = env.reset(8, g)
    assert float((y[:4] - y[4:]).abs().min()) > 0  # independent otherwise
    with pytest.raises(LQRInputError, match=r"u must have shape \(8, 1\)"):
        env.step(torch.zeros(3, 1, dtype=torch.float64))
    with pytest.raises(LQRInputError, match="step called before reset"):
        S.LQRSimulator(di).step(torch.zeros(1, 1, dtype=torch.float64))


def test_gamma_is_a_discount_in_the_open_unit_interval_everywhere(di):
    # one convention, LQR's: the simulator's gamma is the LQR's, and no environment may bring gamma = 1
    assert S.LQRSimulator(di).gamma == di.gamma
    with pytest.raises(TypeError, match="gamma"):
        S.LQRSimulator(di, gamma=1.0)

    class Undiscounted:
        n, m, gamma, dtype, device = 2, 1, 1.0, torch.float64, "cpu"
        reset = step = None

    for estimator in (lambda env: S.rollout(env, K_DI, 2, 5, 0),
                      lambda env: S.zeroth_order_gradient(env, K_DI, 2, 0.05, 5, 0),
                      lambda env: S.collect_transitions(env, K_DI, 2, 5, 0, explore=1.0)):
        with pytest.raises(LQRInputError, match="gamma must lie in the open interval"):
            estimator(Undiscounted())
    # an undiscounted finite-horizon score is the sum of the recorded stage costs
    r = S.rollout(di, K_DI, 5, 8, 0, record=True)
    disc = di.gamma ** torch.arange(8, dtype=torch.float64)
    torch.testing.assert_close(r.returns, (disc[:, None] * r.costs).sum(0), rtol=1e-13, atol=0)
