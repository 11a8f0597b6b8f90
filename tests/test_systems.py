"""Tests of the benchmark systems in :mod:`lqrlib.systems`."""

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.linalg
import scipy.signal
import scipy.sparse
import torch

import earthquake  # the building chapter's model and record (book/earthquake.py)
from earthquake import BuildingModel, shear_building_model
from lqrlib import systems
from lqrlib.systems import load_slicot, pendulum, random_system, scalar, shear_building, slicot_building
from lqrlib.systems.shear import _zoh as zoh
from lqrlib.systems.slicot import _SLICOT_BUILD_FILE as SLICOT_BUILD_FILE, _read_slicot as read_slicot

# the shared data folder beside the repository, when it exists (only to compare the shipped copy)
SHARED_SLICOT_BUILD = Path(__file__).resolve().parents[2] / "shared/data/slicot_build.mat"
SLICOT_BUILD = SLICOT_BUILD_FILE


def np_(t):
    return t.detach().cpu().numpy()


def dare_gain(lqr):
    """K* from scipy's Riccati solver on the sqrt(gamma)-scaled system."""
    A, B, Q, R, g = np_(lqr.A), np_(lqr.B), np_(lqr.Q), np_(lqr.R), lqr.gamma
    P = scipy.linalg.solve_discrete_are(math.sqrt(g) * A, math.sqrt(g) * B, Q, R)
    K = np.linalg.solve(R + g * B.T @ P @ B, g * B.T @ P @ A)
    return K, P


# ---------------------------------------------------------------------------
# scalar
# ---------------------------------------------------------------------------


@pytest.mark.exact("the scalar constructor's entries compared with ==")
def test_scalar_paper_case():
    lqr = scalar()
    assert (lqr.n, lqr.m) == (1, 1)
    for name, value in dict(A=1.0, B=1.0, Q=0.5, R=0.5, Sigma0=1.0, Sigma_w=1.0).items():
        t = getattr(lqr, name)
        assert t.dtype == torch.float64 and t.shape == (1, 1)
        assert t.item() == value, name
    assert lqr.gamma == 0.9


@pytest.mark.exact("the scalar constructor's entries compared with ==")
def test_scalar_custom_values_and_optimum():
    lqr = scalar(a=1.2, b=0.7, q=2.0, r=0.3, sigma0=0.4, sigma_w=0.1, gamma=0.8)
    assert lqr.A.item() == 1.2 and lqr.B.item() == 0.7
    assert lqr.Sigma0.item() == 0.4 and lqr.Sigma_w.item() == 0.1
    # scalar discounted Riccati: p = q + g a^2 p r / (r + g b^2 p)
    a, b, q, r, g = 1.2, 0.7, 2.0, 0.3, 0.8
    p = np.roots([g * b**2, r - g * a**2 * r - q * g * b**2, -q * r]).max()
    k = g * a * b * p / (r + g * b**2 * p)
    assert lqr.optimal_gain().item() == pytest.approx(k, rel=1e-10)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(b=0.0), "b must be nonzero"),
        (dict(r=0.0), "r must be positive"),
        (dict(q=-1.0), "q must be non-negative"),
        (dict(gamma=1.0), "gamma must lie in the open interval"),
        (dict(a=float("nan")), "a must be a finite real number"),
    ],
)
def test_scalar_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        scalar(**kwargs)


# ---------------------------------------------------------------------------
# pendulum
# ---------------------------------------------------------------------------


@pytest.mark.exact("the pendulum's matrices compared entry by entry with a hand computation")
def test_pendulum_matrices_by_hand():
    lqr = pendulum()
    ts, g = 0.05, 9.81
    np.testing.assert_allclose(np_(lqr.A), [[1.0, ts], [g * ts, 1.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np_(lqr.B), [[0.0], [ts]], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np_(lqr.R), [[0.1]])
    np.testing.assert_array_equal(np_(lqr.Sigma_w), np.eye(2))
    np.testing.assert_allclose(np_(lqr.Sigma0), 0.1 * np.eye(2))
    assert lqr.gamma == 0.9


@pytest.mark.exact("the pendulum's state weight compared entry by entry with its rotation")
def test_pendulum_state_weight_is_rotated():
    Q = np_(pendulum().Q)
    np.testing.assert_allclose(Q, Q.T, rtol=0, atol=0)
    eigvals, eigvecs = np.linalg.eigh(Q)
    # rounding at the scale of 1e5 limits the small eigenvalue's accuracy
    np.testing.assert_allclose(eigvals, [1e-4, 1e5], rtol=1e-12, atol=1e-10)
    top = eigvecs[:, 1] * np.sign(eigvecs[0, 1])
    assert math.degrees(math.atan2(top[1], top[0])) == pytest.approx(40.0, abs=1e-9)
    # the small eigenvalue lies along the orthogonal direction, at 130 degrees
    theta = math.radians(130.0)
    v = np.array([math.cos(theta), math.sin(theta)])
    assert v @ Q @ v == pytest.approx(1e-4, abs=1e-10)


def test_pendulum_parameters_enter_the_formulas():
    lqr = pendulum(ts=0.1, g=10.0, length=2.0, mass=3.0, angle_deg=0.0, q_eigs=(2.0, 5.0))
    np.testing.assert_allclose(np_(lqr.A), [[1.0, 0.1], [0.5, 1.0]], atol=1e-15)
    np.testing.assert_allclose(np_(lqr.B), [[0.0], [0.1 / 12.0]], atol=1e-15)
    np.testing.assert_allclose(np_(lqr.Q), np.diag([2.0, 5.0]), atol=1e-15)


def test_pendulum_open_loop_unstable_but_optimum_stabilizes():
    lqr = pendulum()
    assert not lqr.is_stabilizing(torch.zeros(1, 2, dtype=torch.float64))
    K_ref, _ = dare_gain(lqr)
    np.testing.assert_allclose(np_(lqr.optimal_gain()), K_ref, rtol=1e-8)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(ts=0.0), "ts must be positive"),
        (dict(length=-1.0), "length must be positive"),
        (dict(q_eigs=(1.0,)), "q_eigs must hold two eigenvalues"),
        (dict(gamma=0.0), "gamma must lie in the open interval"),
    ],
)
def test_pendulum_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pendulum(**kwargs)


# ---------------------------------------------------------------------------
# random_system
# ---------------------------------------------------------------------------


def _redraw(n, m, seed, order=("A", "B", "M", "N")):
    gen = torch.Generator().manual_seed(seed)
    shapes = dict(A=(n, n), B=(n, m), M=(n, n), N=(m, m))
    draws = {k: torch.randn(*shapes[k], generator=gen, dtype=torch.float64) for k in order}
    A = 0.5 * draws["A"]
    Q = draws["M"] @ draws["M"].T / n + 0.1 * torch.eye(n, dtype=torch.float64)
    R = draws["N"] @ draws["N"].T + 0.5 * torch.eye(m, dtype=torch.float64)
    return A, draws["B"], Q, R


@pytest.mark.exact("the generator's draw order compared entry by entry with the constructor's matrices")
@pytest.mark.parametrize("n, m, seed", [(3, 2, 1), (8, 3, 11), (5, 1, 5)])
def test_random_system_draw_order(n, m, seed):
    lqr = random_system(n, m, seed)
    A, B, Q, R = _redraw(n, m, seed)
    for name, ref in dict(A=A, B=B, Q=Q, R=R).items():
        torch.testing.assert_close(getattr(lqr, name), ref, rtol=0, atol=1e-15, msg=name)
    torch.testing.assert_close(lqr.Sigma_w, 0.2 * torch.eye(n, dtype=torch.float64))
    torch.testing.assert_close(lqr.Sigma0, 0.5 * torch.eye(n, dtype=torch.float64))
    assert lqr.gamma == 0.9


def test_random_system_order_is_detectable():
    # the comparison above must fail if the draws came in another order
    lqr = random_system(3, 2, 1)
    _, B_swapped, _, _ = _redraw(3, 2, 1, order=("B", "A", "M", "N"))
    _, _, Q_swapped, _ = _redraw(3, 2, 1, order=("A", "M", "B", "N"))
    _, _, _, R_swapped = _redraw(3, 2, 1, order=("A", "B", "N", "M"))
    assert not torch.allclose(lqr.B, B_swapped)
    assert not torch.allclose(lqr.Q, Q_swapped)
    assert not torch.allclose(lqr.R, R_swapped)


def test_random_system_deterministic_in_seed():
    a, b, c = random_system(4, 2, 7), random_system(4, 2, 7), random_system(4, 2, 8)
    for name in ("A", "B", "Q", "R"):
        assert torch.equal(getattr(a, name), getattr(b, name))
        assert not torch.equal(getattr(a, name), getattr(c, name))
    assert random_system(4, 2, 7, gamma=0.5).gamma == 0.5


def test_random_system_ignores_global_rng():
    torch.manual_seed(0)
    a = random_system(3, 2, 1)
    torch.randn(10)
    b = random_system(3, 2, 1)
    assert torch.equal(a.A, b.A)


@pytest.mark.parametrize(
    "args, match",
    [
        ((0, 1, 0), "n must be a positive integer, got 0"),
        ((-1, 1, 0), "n must be a positive integer, got -1"),
        ((2.5, 1, 0), "n must be a positive integer"),
        ((True, 1, 0), "n must be a positive integer"),
        ((3, 0, 0), "m must be a positive integer, got 0"),
        ((3, 1, 1.5), "seed must be an integer"),
    ],
)
def test_random_system_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        random_system(*args)


# ---------------------------------------------------------------------------
# zoh
# ---------------------------------------------------------------------------


def test_zoh_matches_scipy_cont2discrete():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((5, 5))
    B = rng.standard_normal((5, 2))
    A_d, B_d = zoh(A, B, 0.07)
    ref = scipy.signal.cont2discrete((A, B, np.eye(5), np.zeros((5, 2))), 0.07, method="zoh")
    np.testing.assert_allclose(A_d, ref[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(B_d, ref[1], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("a", [-2.0, 0.5, 3.0])
def test_zoh_scalar_closed_form(a):
    b, ts = 1.7, 0.3
    A_d, B_d = zoh(np.array([[a]]), np.array([[b]]), ts)
    assert A_d.item() == pytest.approx(math.exp(a * ts), rel=1e-14)
    assert B_d.item() == pytest.approx((math.exp(a * ts) - 1.0) / a * b, rel=1e-13)


def test_zoh_singular_state_matrix():
    # double integrator: A_c is singular, the augmented exponential still works
    ts = 0.2
    A_d, B_d = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), ts)
    np.testing.assert_allclose(A_d, [[1.0, ts], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(B_d, [[ts**2 / 2], [ts]], atol=1e-15)


@pytest.mark.parametrize(
    "ts, match",
    [(0.0, "ts must be positive"), (-0.1, "ts must be positive"), (float("inf"), "ts must be a finite real number"),
     (float("nan"), "ts must be a finite real number")],
)
def test_zoh_sample_time_is_checked_by_the_builders(ts, match):
    # _zoh is private and gets the builders' own matrices; they check ts before it is called
    for build in (shear_building, systems.story_actuator_building):
        with pytest.raises(ValueError, match=match):
            build(3, ts=ts)


# ---------------------------------------------------------------------------
# shear building
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model():
    return shear_building_model()


@pytest.fixture(scope="module")
def shear():
    return shear_building()


def test_building_model_shapes_and_parameters(model):
    assert isinstance(model, BuildingModel)
    N = 24
    assert model.n_stories == N
    assert model.A_c.shape == (2 * N, 2 * N)
    assert model.B_c.shape == (2 * N, 1) and model.Bg_c.shape == (2 * N, 1)
    assert model.damping.shape == (N, N) and model.natural_periods.shape == (N,)
    assert np.all(model.masses > 0) and np.all(model.stiffnesses > 0)
    # stiffness tapers from the base to half of it at the roof
    assert model.stiffnesses[0] == pytest.approx(6.5e8)
    assert model.stiffnesses[-1] == pytest.approx(3.25e8)
    assert np.all(np.diff(model.natural_periods) < 0)


def test_building_block_structure(model):
    N = 24
    A = model.A_c
    np.testing.assert_array_equal(A[:N, :N], 0.0)
    np.testing.assert_array_equal(A[:N, N:], np.eye(N))
    np.testing.assert_array_equal(model.B_c[:N], 0.0)
    np.testing.assert_array_equal(model.Bg_c[:N], 0.0)
    # ground acceleration drives the first story only (T 1 = e_1), in cm/s^2
    expected_E = np.zeros(N)
    expected_E[0] = -100.0
    np.testing.assert_array_equal(model.Bg_c[N:, 0], expected_E)
    # roof actuator: a force on the top floor accelerates the top drift only
    expected_B = np.zeros(N)
    expected_B[-1] = 1e5 * 100.0 / model.masses[-1]
    np.testing.assert_allclose(model.B_c[N:, 0], expected_B, rtol=1e-14)


def test_building_drift_coordinates_match_floor_model(model):
    # undo d = T q: the floor-coordinate model M q'' + C q' + K q = ... returns
    N = 24
    T = np.eye(N) - np.eye(N, k=-1)
    T_inv = np.linalg.inv(T)
    M, K, C = model.mass_matrix, model.stiffness_matrix, model.damping
    MK, MC = np.linalg.solve(M, K), np.linalg.solve(M, C)
    scale_K, scale_C = np.abs(MK).max(), np.abs(MC).max()
    np.testing.assert_allclose(T_inv @ model.A_c[N:, :N] @ T, -MK, rtol=0, atol=1e-12 * scale_K)
    np.testing.assert_allclose(T_inv @ model.A_c[N:, N:] @ T, -MC, rtol=0, atol=1e-12 * scale_C)
    # the ground acceleration appears as -1 a_g on every floor
    np.testing.assert_allclose(T_inv @ model.Bg_c[N:, 0], -100.0 * np.ones(N))
    # top row of K: story N alone; first row: stories 1 and 2
    k = model.stiffnesses
    assert K[-1, -1] == k[-1] and K[0, 0] == k[0] + k[1] and K[0, 1] == -k[1]


def test_building_modes_are_mass_orthogonal(model):
    M, K = model.mass_matrix, model.stiffness_matrix
    m_half_inv = np.diag(model.masses**-0.5)
    S = m_half_inv @ K @ m_half_inv
    np.testing.assert_allclose(S, S.T, rtol=0, atol=0)
    assert np.linalg.eigvalsh(S).min() > 0
    omega2, phi = scipy.linalg.eigh(K, M)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(24), atol=1e-10)
    np.testing.assert_allclose(phi.T @ K @ phi, np.diag(omega2), rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(2 * np.pi / np.sqrt(omega2), model.natural_periods, rtol=1e-12)
    # Rayleigh damping is classical: diagonal in modal coordinates, 2% in modes 1, 2
    modal_C = phi.T @ model.damping @ phi
    off = modal_C - np.diag(np.diag(modal_C))
    assert np.abs(off).max() < 1e-9 * np.abs(modal_C).max()
    zeta = np.diag(modal_C) / (2 * np.sqrt(omega2))
    np.testing.assert_allclose(zeta[:2], 0.02, rtol=1e-10)
    assert np.all(zeta[2:] > 0.02)


def test_building_first_period_plausible(model):
    # 24 stories: T1 ~ N/10 s; the ASCE 7 estimate for 86 m frames is about 2.5 s
    T1 = model.natural_periods[0]
    assert 2.0 < T1 < 3.0


def test_building_continuous_eigenvalues_damped_pairs(model):
    eig = np.linalg.eigvals(model.A_c)
    assert np.all(eig.real < 0)
    assert np.all(np.abs(eig.imag) > 0)
    upper = np.sort_complex(eig[eig.imag > 0])
    lower = np.sort_complex(np.conj(eig[eig.imag < 0]))
    assert upper.shape == (24,)
    np.testing.assert_allclose(upper, lower, rtol=1e-10)
    # undamped frequencies are the magnitudes of the pairs
    np.testing.assert_allclose(
        np.sort(np.abs(upper)), np.sort(2 * np.pi / model.natural_periods), rtol=1e-10
    )


def test_building_discretization(model, shear):
    A_d, B_d = np_(shear.A), np_(shear.B)
    assert A_d.shape == (48, 48) and B_d.shape == (48, 1)
    np.testing.assert_allclose(A_d, scipy.linalg.expm(0.01 * model.A_c), rtol=1e-10, atol=1e-13)
    # ZOH: A_d commutes with A_c and B_d = A_c^{-1} (A_d - I) B_c
    np.testing.assert_allclose(A_d @ model.A_c, model.A_c @ A_d, atol=1e-10)
    np.testing.assert_allclose(
        B_d, np.linalg.solve(model.A_c, (A_d - np.eye(48)) @ model.B_c), rtol=1e-8, atol=1e-12
    )
    # block relations from A_d A_c = A_c A_d with A_c = [[0, I], [A21, A22]]:
    # A_d21 = A_d12 A21 and A_d22 = A_d11 + A_d12 A22
    N = 24
    A21, A22 = model.A_c[N:, :N], model.A_c[N:, N:]
    Ad11, Ad12, Ad21, Ad22 = A_d[:N, :N], A_d[:N, N:], A_d[N:, :N], A_d[N:, N:]
    np.testing.assert_allclose(Ad21, Ad12 @ A21, atol=1e-9)
    np.testing.assert_allclose(Ad22, Ad11 + Ad12 @ A22, atol=1e-11)
    # drifts integrate velocities: A_d12 = ts I + O(ts^2)
    assert np.all((np.diag(Ad12) > 0.8 * 0.01) & (np.diag(Ad12) < 0.01))
    rho = np.abs(np.linalg.eigvals(A_d)).max()
    assert rho < 1.0
    assert shear.is_stabilizing(torch.zeros(1, 48, dtype=torch.float64))


@pytest.mark.exact("the shear building's weights and noise compared entry by entry with the constructor's")
def test_building_costs_and_noise():
    shear = shear_building()  # built here, not by the module fixture: the marker must see its construction
    n = 48
    assert (shear.n, shear.m, shear.gamma) == (48, 1, 0.99)
    np.testing.assert_array_equal(np_(shear.Q), np.eye(n))
    np.testing.assert_array_equal(np_(shear.R), [[1.0]])
    np.testing.assert_array_equal(np_(shear.Sigma0), np.eye(n))
    Sw = np_(shear.Sigma_w)
    assert np.linalg.eigvalsh(Sw).min() >= 1e-4 * (1 - 1e-9)
    # the ground-acceleration part has rank one and sits on the first story
    G = Sw - 1e-4 * np.eye(n)
    assert np.linalg.matrix_rank(G, tol=1e-12) == 1
    i = np.argmax(np.diag(G))
    assert i == 24


def test_building_optimal_gain(shear):
    K_ref, P = dare_gain(shear)
    A, B, Q, R, g = (np_(shear.A), np_(shear.B), np_(shear.Q), np_(shear.R), shear.gamma)
    Acl = A - B @ K_ref
    residual = Q + K_ref.T @ R @ K_ref + g * Acl.T @ P @ Acl - P
    assert np.linalg.norm(residual) < 1e-10 * np.linalg.norm(P)
    K = shear.optimal_gain()
    assert K.shape == (1, 48)
    np.testing.assert_allclose(np_(K), K_ref, rtol=1e-7, atol=1e-9)
    assert shear.is_stabilizing(K)
    # the optimal gain is of order one: neither negligible nor huge
    assert 0.1 < np.abs(K_ref).max() < 100


def test_building_paper_starts_often_stabilizing(shear):
    # the paper draws K* + 0.5 N(0, 1) and keeps the stabilizing ones
    K, _ = dare_gain(shear)
    K = torch.from_numpy(K)
    gen = torch.Generator().manual_seed(0)
    draws = 100
    kept = sum(
        shear.is_stabilizing(K + 0.5 * torch.randn(K.shape, generator=gen, dtype=torch.float64))
        for _ in range(draws)
    )
    assert kept / draws >= 0.3


@pytest.mark.exact("the building constructor's options compared entry by entry with its matrices")
def test_building_options():
    small = shear_building_model(n_stories=3, floor_mass=[1.0, 2.0, 3.0], story_stiffness=100.0,
                                 actuator_floor=1)
    np.testing.assert_array_equal(small.masses, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(small.stiffnesses, [100.0] * 3)
    # a force on floor 1 accelerates drift 1 up and drift 2 down (d_2 = q_2 - q_1)
    np.testing.assert_allclose(small.B_c[3:, 0], [1e7, -1e7, 0.0])
    lqr = shear_building(n_stories=3, ts=0.02, gamma=0.9, q_drift=2.0, q_velocity=3.0, r=4.0,
                         floor_mass=1e5)
    assert lqr.n == 6
    np.testing.assert_array_equal(np.diag(np_(lqr.Q)), [2.0] * 3 + [3.0] * 3)
    assert lqr.R.item() == 4.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_stories=0), "n_stories must be a positive integer, got 0"),
        (dict(floor_mass=[1.0, 2.0]), "floor_mass must be a scalar or have length n_stories=24"),
        (dict(floor_mass=-1.0), "floor_mass must be finite and positive"),
        (dict(damping_ratio=1.5), "damping_ratio must be in"),
        (dict(actuator_floor=25), "actuator_floor must be in 1..24"),
        (dict(top_stiffness_ratio=2.0), "top_stiffness_ratio must be in"),
    ],
)
def test_building_model_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        shear_building_model(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(ts=0.0), "ts must be positive"),
        (dict(gamma=1.0), "gamma must lie in the open interval"),
        (dict(r=0.0), "r must be positive"),
        (dict(noise_floor=-1.0), "noise_floor must be non-negative"),
    ],
)
def test_shear_building_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        shear_building(**kwargs)


# ---------------------------------------------------------------------------
# SLICOT files
# ---------------------------------------------------------------------------


def test_slicot_build_file_ships_inside_the_package():
    pkg = Path(systems.__file__).resolve().parents[1]
    assert SLICOT_BUILD.is_file() and pkg in SLICOT_BUILD.parents
    assert (SLICOT_BUILD.parent / "README.md").is_file()
    # no library code reads the shared folder
    for src in pkg.rglob("*.py"):
        assert "shared/data" not in src.read_text() and "../shared" not in src.read_text(), src


@pytest.mark.skipif(not SHARED_SLICOT_BUILD.is_file(), reason="no shared data folder beside the repository")
def test_shipped_slicot_file_is_the_shared_one():
    assert SLICOT_BUILD.read_bytes() == SHARED_SLICOT_BUILD.read_bytes()


def test_slicot_building_needs_no_path():
    lqr = slicot_building()
    ref = load_slicot(SLICOT_BUILD)
    assert (lqr.n, lqr.m) == (48, 1) and lqr.gamma == 0.99
    assert torch.equal(lqr.A, ref.A) and torch.equal(lqr.B, ref.B)
    via = slicot_building(gamma=0.9)
    assert via.gamma == 0.9 and torch.equal(via.A, lqr.A)
    assert slicot_building(ts=0.02).A.ne(lqr.A).any()
    with pytest.raises(ValueError, match="gamma"):
        slicot_building(gamma=1.5)
    with pytest.raises(TypeError, match="path"):
        slicot_building(path="x.mat")


def test_slicot_building_nearly_quadratic_scale():
    # |B|_F ~ 1.3e-4 after ZOH at 0.01 s: the input barely moves the state per sample
    lqr = slicot_building()
    b = float(torch.linalg.matrix_norm(lqr.B))
    assert 1e-4 < b < 2e-4, b
    # zero-order hold of a small step: B_d ~ ts B_c
    _, B_c, _ = read_slicot(SLICOT_BUILD)
    assert abs(b / (0.01 * np.linalg.norm(B_c)) - 1) < 0.05


@pytest.mark.exact("the SLICOT file's matrices compared entry by entry with the constructor's")
def test_slicot_build_file():
    A, B, C = read_slicot(SLICOT_BUILD)
    assert A.shape == (48, 48) and B.shape == (48, 1) and C.shape == (1, 48)
    assert A.dtype == np.float64 and C.dtype == np.float64
    assert np.linalg.eigvals(A).real.max() < 0  # Hurwitz
    lqr = load_slicot(SLICOT_BUILD, ts=0.01)
    assert (lqr.n, lqr.m) == (48, 1)
    A_d, B_d = zoh(A, B, 0.01)
    np.testing.assert_allclose(np_(lqr.A), A_d, rtol=0, atol=0)
    np.testing.assert_allclose(np_(lqr.B), B_d, rtol=0, atol=0)
    assert np.abs(np.linalg.eigvals(A_d)).max() < 1  # Schur
    np.testing.assert_array_equal(np_(lqr.Q), np.eye(48))
    np.testing.assert_array_equal(np_(lqr.R), [[1.0]])
    assert lqr.is_stabilizing(torch.zeros(1, 48, dtype=torch.float64))


@pytest.mark.exact("the SLICOT building's matrices compared entry by entry with the file's")
def test_load_slicot_options():
    lqr = load_slicot(SLICOT_BUILD, gamma=0.9, sigma_w=0.5)
    assert lqr.n == 48 and lqr.gamma == 0.9
    assert lqr.Sigma_w[0, 0].item() == 0.5
    assert load_slicot(str(SLICOT_BUILD)).n == 48


@pytest.mark.exact("custom weights compared entry by entry with the loaded matrices")
def test_load_slicot_sparse_and_custom_weights(tmp_path):
    path = tmp_path / "toy.mat"
    A = scipy.sparse.csc_matrix(np.array([[-1.0, 1.0], [0.0, -2.0]]))
    scipy.io.savemat(path, {"A": A, "B": np.array([[0.0], [1.0]])})
    A_np, _, C = read_slicot(path)
    assert isinstance(A_np, np.ndarray) and C is None
    lqr = load_slicot(path, ts=0.1, gamma=0.5, Q=2 * np.eye(2), R=[[3.0]], sigma0=0.2)
    A_d, B_d = zoh(A.toarray(), np.array([[0.0], [1.0]]), 0.1)
    np.testing.assert_allclose(np_(lqr.A), A_d)
    np.testing.assert_allclose(np_(lqr.B), B_d)
    assert lqr.Q[0, 0].item() == 2.0 and lqr.R.item() == 3.0
    assert lqr.Sigma0[1, 1].item() == 0.2 and lqr.gamma == 0.5
    with pytest.raises(ValueError, match=r"Q must have shape \(2, 2\)"):
        load_slicot(path, Q=np.eye(3))


def test_load_slicot_missing_file(tmp_path):
    missing = tmp_path / "nope.mat"
    with pytest.raises(FileNotFoundError, match="nope.mat"):
        load_slicot(missing)
    with pytest.raises(FileNotFoundError):
        load_slicot(str(missing))


@pytest.mark.parametrize("missing", ["A", "B"])
def test_load_slicot_missing_key(tmp_path, missing):
    path = tmp_path / "partial.mat"
    data = {"A": -np.eye(2), "B": np.ones((2, 1))}
    del data[missing]
    scipy.io.savemat(path, data)
    with pytest.raises(ValueError, match=f"no key '{missing}'"):
        load_slicot(path)


def test_load_slicot_mismatched_shapes(tmp_path):
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, {"A": -np.eye(2), "B": np.ones((3, 1))})
    with pytest.raises(ValueError, match="B must have 2 rows"):
        load_slicot(path)
    with pytest.raises(ValueError, match="ts must be positive"):
        load_slicot(path, ts=-1.0)


# ---------------------------------------------------------------------------
# ground motion
# ---------------------------------------------------------------------------


def test_ground_input_matrix_is_the_noise_channel_of_the_building():
    E = earthquake.ground_input_matrix(ts=0.01)
    lqr = shear_building(ground_accel_var=1.0, noise_floor=0.0)
    np.testing.assert_allclose(np_(lqr.Sigma_w), E @ E.T, rtol=1e-12, atol=1e-15)
    model = shear_building_model()
    # zero-order hold of a short sample: Bg_d = ts Bg_c + O(ts^2); the drift rate of story 1 only to first order
    # (the stiff, heavily damped modes make the O(ts^2) term a few per cent here)
    np.testing.assert_allclose(E[24, 0], 0.01 * model.Bg_c[24, 0], rtol=0.1)
    assert abs(E[24, 0]) > 10 * np.abs(np.delete(E[24:, 0], 0)).max()


def test_synthetic_ground_motion_properties():
    t, a = earthquake.synthetic_ground_motion(duration=20.0, ts=0.01, pga=3.0, seed=1)
    assert t.shape == a.shape == (2000,) and t[1] - t[0] == pytest.approx(0.01)
    assert np.abs(a).max() == pytest.approx(3.0, rel=1e-12)
    t2, a2 = earthquake.synthetic_ground_motion(duration=20.0, ts=0.01, pga=3.0, seed=1)
    np.testing.assert_array_equal(a, a2)
    assert not np.array_equal(a, earthquake.synthetic_ground_motion(seed=2)[1])
    # envelope: quiet at the start and after the decay, strongest in the strong-motion phase

    def rms(lo, hi):
        return float(np.sqrt(np.mean(a[(t >= lo) & (t < hi)] ** 2)))

    assert rms(0, 0.5) < 0.2 * rms(2, 10) and rms(17, 20) < 0.2 * rms(2, 10)
    # Kanai-Tajimi: the spectrum of the strong phase is centred near omega_g / (2 pi) = 2.5 Hz
    seg = a[(t >= 2) & (t < 10)]
    f = np.fft.rfftfreq(seg.size, 0.01)
    p = np.abs(np.fft.rfft(seg)) ** 2
    centroid = float((f * p).sum() / p.sum())
    assert 1.0 < centroid < 6.0, centroid
    with pytest.raises(ValueError, match="pga"):
        earthquake.synthetic_ground_motion(pga=-1.0)
    with pytest.raises(ValueError, match="duration"):
        earthquake.synthetic_ground_motion(duration=0.01, ts=0.01)
