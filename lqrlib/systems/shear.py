"""A 24-story seismic shear building (48 states) built from first principles: our stress test."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validation import check_gamma, check_positive_float, check_positive_int
from ..errors import LQRInputError
from ._common import _make_lqr, _per_story, zoh

#: Units of the building's state and input (see :func:`shear_building_model`).
BUILDING_UNITS = {
    "drift": "cm",
    "velocity": "cm/s",
    "control force": "100 kN",
    "ground acceleration": "m/s^2",
}

_CM_PER_M = 100.0
_N_PER_FORCE_UNIT = 1.0e5  # force unit of 100 kN keeps B_d and K* of order one


@dataclass(frozen=True)
class BuildingModel:
    """Continuous-time shear-building model in drift coordinates.

    State ``x = [d_1..d_N, d'_1..d'_N]`` with interstory drifts
    ``d_i = q_i - q_{i-1}`` in cm (``q_0 = 0`` is the ground) and their rates
    in cm/s; input: control force in units of 100 kN; disturbance: ground
    acceleration in m/s^2, so ``x' = A_c x + B_c u + Bg_c a_g``.

    Attributes
    ----------
    A_c : numpy.ndarray, shape (2N, 2N)
    B_c : numpy.ndarray, shape (2N, 1)
    Bg_c : numpy.ndarray, shape (2N, 1)
    masses : numpy.ndarray, shape (N,)
        Floor masses in kg, ground floor first.
    stiffnesses : numpy.ndarray, shape (N,)
        Story stiffnesses in N/m; story ``i`` joins floors ``i-1`` and ``i``.
    damping : numpy.ndarray, shape (N, N)
        Rayleigh damping matrix in floor coordinates, N s/m.
    natural_periods : numpy.ndarray, shape (N,)
        Undamped natural periods in s, longest first.
    """

    A_c: np.ndarray
    B_c: np.ndarray
    Bg_c: np.ndarray
    masses: np.ndarray
    stiffnesses: np.ndarray
    damping: np.ndarray
    natural_periods: np.ndarray

    @property
    def n_stories(self):
        """Number of stories ``N``."""
        return self.masses.shape[0]

    @property
    def mass_matrix(self):
        """Diagonal mass matrix in floor coordinates, kg."""
        return np.diag(self.masses)

    @property
    def stiffness_matrix(self):
        """Tridiagonal stiffness matrix in floor coordinates, N/m."""
        return _shear_stiffness(self.stiffnesses)


def _shear_stiffness(k):
    """Floor-coordinate stiffness of a shear building with story stiffnesses ``k``.

    Story ``i`` pulls floors ``i-1`` and ``i`` together with force
    ``k_i (q_i - q_{i-1})``, so ``K[i, i] = k_i + k_{i+1}`` (``k_{N+1} = 0``)
    and ``K[i, i+1] = -k_{i+1}``.
    """
    k_above = np.append(k[1:], 0.0)
    return np.diag(k + k_above) - np.diag(k[1:], 1) - np.diag(k[1:], -1)


def _rayleigh(M, S, omega_1, omega_2, zeta):
    """Rayleigh damping ``a0 M + a1 S`` (``S`` the stiffness matrix) giving ratio ``zeta`` at two frequencies.

    From ``zeta_n = a0 / (2 omega_n) + a1 omega_n / 2`` at both frequencies
    (Chopra 2012, Section 11.4).
    """
    a1 = 2.0 * zeta / (omega_1 + omega_2)
    a0 = a1 * omega_1 * omega_2
    return a0 * M + a1 * S


def _drift_transform(n):
    """The drift map ``Phi`` with ``d = Phi q``: ones on the diagonal, minus ones below it."""
    return np.eye(n) - np.eye(n, k=-1)


def _tapered_stiffness(n, base, top_ratio):
    # stiffness falls linearly with height, a common sizing of shear frames
    return base * (1.0 - (1.0 - top_ratio) * np.arange(n) / max(n - 1, 1))


def shear_building_model(
    n_stories=24,
    floor_mass=3.5e5,
    story_stiffness=None,
    base_stiffness=6.5e8,
    top_stiffness_ratio=0.5,
    damping_ratio=0.02,
    actuator_floor=None,
):
    """Continuous-time model of a seismically excited shear building.

    Floors are lumped masses joined by massless shear stories (Chopra,
    *Dynamics of Structures*, 4th ed., 2012, Sections 9.2 and 9.4). In floor
    coordinates ``q`` (displacements relative to the ground),

    .. math::

        M q'' + C q' + K q = b u - M \\mathbf{1} a_g,

    with ``M = diag(m_i)``, ``S`` (the stiffness matrix) tridiagonal from the story stiffnesses, ``C``
    Rayleigh damping with ratio ``damping_ratio`` in the first two modes
    (Chopra 2012, Section 11.4), ``a_g`` the ground acceleration and ``u`` one
    control force on floor ``actuator_floor``: an idealized active mass
    driver at the roof by default, whose own mass and stroke dynamics are
    neglected. The drifts are ``d = Phi q`` with ``Phi`` lower bidiagonal (1 on
    the diagonal, -1 below), so ``q = Phi^{-1} d`` is a cumulative sum and, as
    ``Phi 1 = e_1``, the ground acceleration drives the first story only:

    .. math::

        A_c = \\begin{bmatrix} 0 & I \\\\ -\\Phi M^{-1} \\mathcal{S} \\Phi^{-1} & -\\Phi M^{-1} \\mathcal{C} \\Phi^{-1}
        \\end{bmatrix},

    .. math::

        B_c = \\begin{bmatrix} 0 \\\\ \\Phi M^{-1} b \\end{bmatrix}, \\quad
        B_{g,c} = \\begin{bmatrix} 0 \\\\ -e_1 \\end{bmatrix}.

    The state is scaled to cm and cm/s and the force to units of 100 kN (see
    :class:`BuildingModel`), so that ``B_d`` has norm of about 0.27 at
    ``ts = 0.01`` and the optimal gain has entries of order one; in MN the
    paper's starting gains ``K* + 0.5 N(0, 1)`` would mostly be
    destabilizing.

    Our own choices (the paper gives none of them): uniform floor masses of
    350 t; story stiffness tapering linearly from 650 MN/m at the base to half
    of that at the top, which puts the first period at about 2.5 s for 24
    stories, in line with the code estimate ``T = C_t h^x`` of ASCE 7 for
    moment frames of 86 m height and Chopra's ``T ~ N / 10`` s; 2 % damping,
    typical of steel frames at low stress levels (Chopra 2012, Table 11.2.1).

    Parameters
    ----------
    n_stories : int
        Number of stories ``N`` (the state has ``2N`` entries).
    floor_mass : float or sequence of float
        Floor masses in kg, one value or ``N`` values (ground floor first).
    story_stiffness : float or sequence of float, optional
        Story stiffnesses in N/m; if omitted, the linear taper from
        ``base_stiffness`` to ``top_stiffness_ratio * base_stiffness``.
    base_stiffness : float
        Stiffness of the first story in N/m when ``story_stiffness`` is omitted.
    top_stiffness_ratio : float
        Ratio of top to base stiffness for the taper, in (0, 1].
    damping_ratio : float
        Modal damping ratio of modes 1 and 2 (or of mode 1 when ``N = 1``),
        in (0, 1).
    actuator_floor : int, optional
        Floor (1..N) on which the control force acts; the roof by default.

    Returns
    -------
    BuildingModel
    """
    n = check_positive_int(n_stories, "n_stories")
    masses = _per_story("floor_mass", floor_mass, n)
    if story_stiffness is None:
        base = check_positive_float(base_stiffness, "base_stiffness")
        ratio = check_positive_float(top_stiffness_ratio, "top_stiffness_ratio")
        if ratio > 1.0:
            raise LQRInputError(
                f"top_stiffness_ratio must be in (0, 1], got {top_stiffness_ratio!r}"
            )
        story_stiffness = _tapered_stiffness(n, base, ratio)
    stiffnesses = _per_story("story_stiffness", story_stiffness, n)
    zeta = check_positive_float(damping_ratio, "damping_ratio")
    if zeta >= 1.0:
        raise LQRInputError(f"damping_ratio must be in (0, 1), got {damping_ratio!r}")
    floor = n if actuator_floor is None else check_positive_int(actuator_floor, "actuator_floor")
    if floor > n:
        raise LQRInputError(f"actuator_floor must be in 1..{n}, got {actuator_floor!r}")

    M = np.diag(masses)
    K = _shear_stiffness(stiffnesses)
    omega_sq = scipy.linalg.eigh(K, M, eigvals_only=True)
    omega = np.sqrt(omega_sq)
    C = _rayleigh(M, K, omega[0], omega[min(1, n - 1)], zeta)

    T = _drift_transform(n)
    T_inv = np.tril(np.ones((n, n)))  # q = cumulative sum of drifts
    M_inv = np.diag(1.0 / masses)
    b = np.zeros((n, 1))
    b[floor - 1, 0] = 1.0

    A_c = np.zeros((2 * n, 2 * n))
    A_c[:n, n:] = np.eye(n)
    A_c[n:, :n] = -T @ M_inv @ K @ T_inv
    A_c[n:, n:] = -T @ M_inv @ C @ T_inv
    B_c = np.zeros((2 * n, 1))
    # force in units of 100 kN acting on metres -> state in cm
    B_c[n:] = T @ M_inv @ b * (_N_PER_FORCE_UNIT * _CM_PER_M)
    Bg_c = np.zeros((2 * n, 1))
    Bg_c[n, 0] = -_CM_PER_M  # a_g in m/s^2 -> drift acceleration in cm/s^2

    return BuildingModel(
        A_c=A_c,
        B_c=B_c,
        Bg_c=Bg_c,
        masses=masses,
        stiffnesses=stiffnesses,
        damping=C,
        natural_periods=2.0 * np.pi / omega,
    )


def _ground_noise_covariance(Bg_d, variance, floor):
    """``Bg_d Bg_d' variance + floor I``.

    ``Bg_d Bg_d'`` has rank one (a single disturbance channel); the small
    multiple of the identity keeps ``Sigma_w`` positive definite, as the
    book's general results assume.
    """
    n = Bg_d.shape[0]
    return variance * (Bg_d @ Bg_d.T) + floor * np.eye(n)


def shear_building(
    n_stories=24,
    ts=0.01,
    gamma=0.99,
    q_drift=1.0,
    q_velocity=1.0,
    r=1.0,
    ground_accel_var=1.0,
    noise_floor=1e-4,
    sigma0=1.0,
    **model_kwargs,
):
    """Seismic shear building as a discrete discounted LQR.

    The continuous model of :func:`shear_building_model` (state in cm and
    cm/s, force in units of 100 kN) is discretized by zero-order hold at
    ``ts`` (the paper's 0.01 s), input and ground acceleration held over each
    sample. With ``a_g`` white with variance ``ground_accel_var``
    (m/s^2)^2 per sample, the process noise is ``w = Bg_d a_g`` and

    ``Sigma_w = ground_accel_var Bg_d Bg_d' + noise_floor I``,

    the identity term keeping ``Sigma_w`` positive definite (``Bg_d Bg_d'`` has
    rank one). The costs are ``Q = blockdiag(q_drift I, q_velocity I)``
    (the identity by default, perfectly conditioned) and ``R = [[r]]``;
    ``Sigma0 = sigma0 I``.

    The paper states none of ``Q``, ``R``, the noise or ``gamma``; these
    defaults are our choice. ``gamma = 0.99`` makes the effective horizon
    ``ts / (1 - gamma) = 1`` s, about 0.4 of the first period (with 0.95 it
    would be 0.2 s and the controller would hardly act on the first mode).
    With the defaults the optimal gain raises the first-mode damping from
    2 % to about 5 %, a typical target of active mass drivers, and most of
    the paper's starting gains ``K* + 0.5 N(0, 1)`` are stabilizing. The
    damped structure is open-loop Schur stable, so ``K = 0`` is stabilizing.

    Parameters
    ----------
    n_stories : int
        Number of stories; 24 gives the paper's 48 states.
    ts : float
        Sample time in s, positive.
    gamma : float
        Discount factor in (0, 1).
    q_drift, q_velocity : float
        Weights of squared drifts (cm^2) and drift rates ((cm/s)^2),
        positive.
    r : float
        Weight of the squared control force ((100 kN)^2), positive.
    ground_accel_var : float
        Variance of the sampled ground acceleration, (m/s^2)^2, non-negative.
    noise_floor : float
        Multiple of the identity added to ``Sigma_w``, non-negative.
    sigma0 : float
        Initial-state variance (multiple of the identity), non-negative.
    **model_kwargs
        Passed to :func:`shear_building_model` (masses, stiffnesses, damping,
        actuator floor).

    Returns
    -------
    LQR
    """
    ts = check_positive_float(ts, "ts")
    gamma = check_gamma(gamma)
    q_drift = check_positive_float(q_drift, "q_drift")
    q_velocity = check_positive_float(q_velocity, "q_velocity")
    r = check_positive_float(r, "r")
    ground_accel_var = check_positive_float(ground_accel_var, "ground_accel_var", allow_zero=True)
    noise_floor = check_positive_float(noise_floor, "noise_floor", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)

    model = shear_building_model(n_stories=n_stories, **model_kwargs)
    n = model.n_stories
    # one ZOH for control and disturbance: both are held over a sample
    A_d, BBg_d = zoh(model.A_c, np.hstack([model.B_c, model.Bg_c]), ts)
    B_d, Bg_d = BBg_d[:, :1], BBg_d[:, 1:]
    Q = np.diag(np.r_[np.full(n, q_drift), np.full(n, q_velocity)])
    Sigma_w = _ground_noise_covariance(Bg_d, ground_accel_var, noise_floor)
    return _make_lqr(
        A_d, B_d, Q, np.array([[r]]), sigma0 * np.eye(2 * n), Sigma_w, gamma
    )


def ground_input_matrix(ts=0.01, **model_kwargs):
    """Discrete ground-acceleration input ``Bg_d`` of the shear building.

    The same zero-order hold as :func:`shear_building` (input and ground
    acceleration held over each sample), so that with ``a_g`` in m/s^2 the
    disturbance of ``x_{t+1} = A x_t + B u_t + w_t`` is ``w_t = Bg_d a_{g,t}``.

    Parameters
    ----------
    ts : float
        Sample time in s, positive.
    **model_kwargs
        Passed to :func:`shear_building_model`.

    Returns
    -------
    numpy.ndarray, shape (2N, 1)
    """
    ts = check_positive_float(ts, "ts")
    model = shear_building_model(**model_kwargs)
    _, BBg_d = zoh(model.A_c, np.hstack([model.B_c, model.Bg_c]), ts)
    return BBg_d[:, 1:]


def synthetic_ground_motion(duration=20.0, ts=0.01, pga=3.0, seed=0, omega_g=15.6, zeta_g=0.6,
                            rise=2.0, strong=8.0, decay=0.4):
    """A synthetic earthquake record: Kanai-Tajimi filtered white noise in an envelope.

    White noise (``numpy.random.default_rng(seed)``) drives the Kanai-Tajimi
    soil filter ``x'' + 2 zeta_g omega_g x' + omega_g^2 x = -n(t)``, whose
    absolute acceleration ``-(2 zeta_g omega_g x' + omega_g^2 x)`` is the
    stationary ground acceleration (Kanai 1957, Tajimi 1960; ``omega_g =
    15.6`` rad/s and ``zeta_g = 0.6`` are the usual firm-soil values). It is
    shaped by the envelope of Jennings, Housner and Tsai (1968): ``(t /
    rise)^2`` while rising, 1 for ``strong`` seconds, then ``exp(-decay (t -
    rise - strong))``, and scaled so its peak is ``pga``. It is a stand-in:
    no recorded accelerogram ships with the book.

    Parameters
    ----------
    duration, ts : float
        Length of the record and its sample time, s, positive.
    pga : float
        Peak ground acceleration, m/s^2, positive (3 m/s^2 is about 0.3 g).
    seed : int
        Seed of the white noise.
    omega_g, zeta_g : float
        Soil-filter frequency (rad/s) and damping ratio, positive.
    rise, strong, decay : float
        Envelope: rise time (s), strong-motion duration (s), decay rate (1/s).

    Returns
    -------
    t, a_g : numpy.ndarray, shape (steps,)
        Times ``k ts`` and the ground acceleration in m/s^2, ``steps =
        round(duration / ts)``.
    """
    duration = check_positive_float(duration, "duration")
    ts = check_positive_float(ts, "ts")
    pga = check_positive_float(pga, "pga")
    omega_g = check_positive_float(omega_g, "omega_g")
    zeta_g = check_positive_float(zeta_g, "zeta_g")
    rise = check_positive_float(rise, "rise")
    strong = check_positive_float(strong, "strong", allow_zero=True)
    decay = check_positive_float(decay, "decay")
    steps = int(round(duration / ts))
    if steps < 2:
        raise LQRInputError(f"duration must span at least 2 samples of ts = {ts}, got {duration}")
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(steps) / np.sqrt(ts)  # unit-intensity white noise, held per sample
    A_c = np.array([[0.0, 1.0], [-omega_g**2, -2 * zeta_g * omega_g]])
    A_d, B_d = zoh(A_c, np.array([[0.0], [-1.0]]), ts)
    x = np.zeros(2)
    out = np.empty(steps)
    for k in range(steps):
        out[k] = -(omega_g**2 * x[0] + 2 * zeta_g * omega_g * x[1])
        x = A_d @ x + B_d[:, 0] * noise[k]
    t = ts * np.arange(steps)
    env = np.where(t < rise, (t / rise) ** 2,
                   np.where(t < rise + strong, 1.0, np.exp(-decay * (t - rise - strong))))
    a = env * out
    return t, a * (pga / np.abs(a).max())
