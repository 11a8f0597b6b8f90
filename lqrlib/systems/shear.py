"""A seismic shear building (24 stories, 48 states) from first principles: our stress test."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import scipy.linalg

from .._validation import check_gamma, check_positive_float, check_positive_int
from ..errors import LQRInputError
from ..lqr import LQR


def _per_story(name, value, n_stories):
    """Broadcast a scalar, or check a sequence, to ``n_stories`` positive values."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(n_stories, float(array))
    if array.shape != (n_stories,):
        raise LQRInputError(f"{name} must be a scalar or have length n_stories={n_stories}, got shape {array.shape}")
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise LQRInputError(f"{name} must be finite and positive, got {array}")
    return array


def _zoh(A_c, B_c, ts):
    """Zero-order hold of ``x' = A_c x + B_c u`` at ``ts``: ``(A_d, B_d)``, read off
    ``expm([[A_c, B_c], [0, 0]] ts) = [[A_d, B_d], [0, I]]`` (no inverse of a possibly singular ``A_c``)."""
    n, k = B_c.shape
    augmented = np.zeros((n + k, n + k))
    augmented[:n, :n], augmented[:n, n:] = A_c, B_c
    phi = scipy.linalg.expm(augmented * ts)
    return phi[:n, :n], phi[:n, n:]


_CM_PER_M = 100.0
_N_PER_FORCE_UNIT = 1.0e5  # force unit of 100 kN keeps B_d and K* of order one


def _shear_stiffness(k):
    """Floor-coordinate stiffness: ``S[i, i] = k_i + k_{i+1}`` (``k_{N+1} = 0``), ``S[i, i+1] = -k_{i+1}``."""
    return np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)


def _shear_model(n_stories=24, floor_mass=3.5e5, story_stiffness=None, base_stiffness=6.5e8, top_stiffness_ratio=0.5,
                 damping_ratio=0.02, actuator_floors=None):
    """Continuous shear building in drift coordinates, ``x' = A_c x + B_c u + Bg_c a_g``.

    ``M q'' + C q' + S q = b u - M 1 a_g`` in floor coordinates (Chopra 2012), ``C`` Rayleigh damping. Drifts
    ``d = Phi q`` (``Phi`` lower bidiagonal, 1 and -1; ``Phi 1 = e_1``), so ``A_c = [[0, I], [-Phi M^-1 S Phi^-1,
    -Phi M^-1 C Phi^-1]]``, ``B_c = [0; Phi M^-1 b]``, ``Bg_c = [0; -e_1]``; state in cm and cm/s, force in
    100 kN, ``a_g`` in m/s^2. One force column per floor of ``actuator_floors`` (default: the roof).
    Returns a namespace with ``A_c, B_c, Bg_c, masses, stiffnesses, damping, omega``.
    """
    n = check_positive_int(n_stories, "n_stories")
    masses = _per_story("floor_mass", floor_mass, n)
    if story_stiffness is None:
        base = check_positive_float(base_stiffness, "base_stiffness")
        ratio = check_positive_float(top_stiffness_ratio, "top_stiffness_ratio")
        if ratio > 1.0:
            raise LQRInputError(f"top_stiffness_ratio must be in (0, 1], got {top_stiffness_ratio!r}")
        story_stiffness = base * (1.0 - (1.0 - ratio) * np.arange(n) / max(n - 1, 1))  # linear taper
    k = _per_story("story_stiffness", story_stiffness, n)
    zeta = check_positive_float(damping_ratio, "damping_ratio")
    if zeta >= 1.0:
        raise LQRInputError(f"damping_ratio must be in (0, 1), got {damping_ratio!r}")
    floors = [n] if actuator_floors is None else [check_positive_int(f, "actuator_floor") for f in actuator_floors]
    if max(floors) > n:
        raise LQRInputError(f"actuator_floor must be in 1..{n}, got {max(floors)!r}")
    M, S = np.diag(masses), _shear_stiffness(k)
    omega = np.sqrt(scipy.linalg.eigh(S, M, eigvals_only=True))
    a1 = 2.0 * zeta / (omega[0] + omega[min(1, n - 1)])  # zeta_n = a0/(2 w_n) + a1 w_n/2 at modes 1, 2
    C = a1 * omega[0] * omega[min(1, n - 1)] * M + a1 * S
    Phi, Phi_inv, M_inv = np.eye(n) - np.eye(n, k=-1), np.tril(np.ones((n, n))), np.diag(1.0 / masses)
    A_c = np.zeros((2 * n, 2 * n))
    A_c[:n, n:] = np.eye(n)
    A_c[n:, :n] = -Phi @ M_inv @ S @ Phi_inv
    A_c[n:, n:] = -Phi @ M_inv @ C @ Phi_inv
    b = np.zeros((n, len(floors)))
    b[np.array(floors) - 1, np.arange(len(floors))] = 1.0
    B_c = np.vstack([np.zeros((n, len(floors))), Phi @ M_inv @ b * (_N_PER_FORCE_UNIT * _CM_PER_M)])
    Bg_c = np.zeros((2 * n, 1))
    Bg_c[n, 0] = -_CM_PER_M  # a_g in m/s^2 -> drift acceleration in cm/s^2
    return SimpleNamespace(A_c=A_c, B_c=B_c, Bg_c=Bg_c, masses=masses, stiffnesses=k, damping=C, omega=omega)


def _building(model, ts, gamma, q_drift, q_velocity, r, ground_accel_var, noise_floor, sigma0):
    ts, gamma = check_positive_float(ts, "ts"), check_gamma(gamma)
    q_drift = check_positive_float(q_drift, "q_drift")
    q_velocity = check_positive_float(q_velocity, "q_velocity")
    r = check_positive_float(r, "r")
    ground_accel_var = check_positive_float(ground_accel_var, "ground_accel_var", allow_zero=True)
    noise_floor = check_positive_float(noise_floor, "noise_floor", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    n, m = model.masses.shape[0], model.B_c.shape[1]
    # one ZOH for control and ground acceleration: both are held over a sample
    A_d, BBg_d = _zoh(model.A_c, np.hstack([model.B_c, model.Bg_c]), ts)
    B_d, Bg_d = BBg_d[:, :m], BBg_d[:, m:]
    Q = np.diag(np.r_[np.full(n, q_drift), np.full(n, q_velocity)])
    Sigma_w = ground_accel_var * (Bg_d @ Bg_d.T) + noise_floor * np.eye(2 * n)
    return LQR(A_d, B_d, Q, r * np.eye(m), sigma0 * np.eye(2 * n), Sigma_w, gamma)


def shear_building(n_stories=24, ts=0.01, gamma=0.99, q_drift=1.0, q_velocity=1.0, r=1.0, ground_accel_var=1.0,
                   noise_floor=1e-4, sigma0=1.0, floor_mass=3.5e5, story_stiffness=None, base_stiffness=6.5e8,
                   top_stiffness_ratio=0.5, damping_ratio=0.02, actuator_floor=None):
    """Seismic shear building with one actuator, a discrete discounted LQR (our stand-in for Section 4.3's model).

    Lumped floors joined by shear stories (Chopra, *Dynamics of Structures*, 4th ed., 2012, Sections 9.2, 9.4;
    Rayleigh damping, 11.4); state: drifts (cm) and drift rates (cm/s); input: a force (100 kN) on
    ``actuator_floor`` (an idealized active mass driver, at the roof by default). Zero-order hold at ``ts`` (the
    paper's 0.01 s) of the input and of the ground acceleration, white with variance ``ground_accel_var``:
    ``Sigma_w = ground_accel_var Bg_d Bg_d' + noise_floor I``; ``Q = blockdiag(q_drift I, q_velocity I)``,
    ``R = r``, ``Sigma0 = sigma0 I``. The paper gives none of these; our choices: 350 t floors, stiffness tapering
    from 650 MN/m to half at the top (first period about 2.5 s, as ASCE 7's ``C_t h^x`` for 86 m frames and
    Chopra's ``N / 10`` s), 2 % damping (Chopra, Table 11.2.1), ``gamma = 0.99`` (a 1 s horizon). ``K*`` raises
    the first-mode damping to about 5 %, most of the paper's starts ``K* + 0.5 N(0, 1)`` stabilize, and so does 0.

    Parameters
    ----------
    n_stories : int
        Number of stories ``N`` (``2N`` states); 24 gives the paper's 48.
    ts, gamma : float
        Sample time in s, positive; discount factor in (0, 1).
    q_drift, q_velocity, r : float
        Weights of squared drifts (cm^2), drift rates ((cm/s)^2) and force ((100 kN)^2), positive.
    ground_accel_var, noise_floor, sigma0 : float
        Ground-acceleration variance ((m/s^2)^2), the multiple of I added to ``Sigma_w``, the initial-state
        variance (multiple of I); non-negative.
    floor_mass, story_stiffness : float or sequence of float
        Floor masses (kg) and story stiffnesses (N/m), one value or ``N``, ground floor first; stiffness
        default: the taper from ``base_stiffness``.
    base_stiffness, top_stiffness_ratio, damping_ratio : float
        First-story stiffness of the taper (N/m), its top-to-base ratio in (0, 1], the damping ratio of modes
        1 and 2 in (0, 1).
    actuator_floor : int, optional
        Floor (1..N) of the force; the roof by default.

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.shear_building(n_stories=3)
    >>> (lqr.n, lqr.m, lqr.gamma)
    (6, 1, 0.99)
    """
    floors = None if actuator_floor is None else [actuator_floor]
    model = _shear_model(n_stories, floor_mass, story_stiffness, base_stiffness, top_stiffness_ratio, damping_ratio,
                         floors)
    return _building(model, ts, gamma, q_drift, q_velocity, r, ground_accel_var, noise_floor, sigma0)


def story_actuator_building(n_stories=6, r=1.0, ts=0.01, gamma=0.99, q_drift=1.0, q_velocity=1.0,
                            ground_accel_var=1.0, noise_floor=1e-4, sigma0=1.0, floor_mass=3.5e5,
                            story_stiffness=None, base_stiffness=6.5e8, top_stiffness_ratio=0.5, damping_ratio=0.02):
    """The shear building of :func:`shear_building` with one actuator on every floor (``m = N``), an LQR.

    Input ``u_i`` is a force (100 kN) on floor ``i``, ground floor first; ``R = r I_N``. Well-posed up to ``N = 100``
    at least (``n = 200``; the open loop is stable, so ``K = 0`` stabilizes; book/structured_at_scale.ipynb).

    Parameters
    ----------
    n_stories : int
        Number of stories ``N`` (``2N`` states, ``N`` inputs).
    r : float
        Weight of each squared force, positive.
    ts, gamma, q_drift, q_velocity, ground_accel_var, noise_floor, sigma0 : float
        As in :func:`shear_building`.
    floor_mass, story_stiffness, base_stiffness, top_stiffness_ratio, damping_ratio : float
        As in :func:`shear_building`.

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.story_actuator_building(n_stories=4)
    >>> (lqr.n, lqr.m)
    (8, 4)
    """
    n = check_positive_int(n_stories, "n_stories")
    model = _shear_model(n, floor_mass, story_stiffness, base_stiffness, top_stiffness_ratio, damping_ratio,
                         range(1, n + 1))
    return _building(model, ts, gamma, q_drift, q_velocity, r, ground_accel_var, noise_floor, sigma0)


def neighbour_pattern(n_stories, reach=1):
    """Sparsity mask of a decentralized building gain: actuator ``i`` sees the stories ``j`` with ``|i - j| <= reach``.

    Parameters
    ----------
    n_stories, reach : int
        Number of stories ``N``, positive; how many stories above and below each actuator sees, non-negative.

    Returns
    -------
    numpy.ndarray of bool, shape (N, 2N)
        ``mask[i, j]`` and ``mask[i, N + j]`` (drift and drift rate of story ``j``).

    Examples
    --------
    >>> from lqrlib import systems
    >>> systems.neighbour_pattern(3, reach=0).astype(int)
    array([[1, 0, 0, 1, 0, 0],
           [0, 1, 0, 0, 1, 0],
           [0, 0, 1, 0, 0, 1]])
    """
    n = check_positive_int(n_stories, "n_stories")
    reach = check_positive_int(reach, "reach", minimum=0)
    i, j = np.indices((n, n))
    near = np.abs(i - j) <= reach
    return np.hstack([near, near])
