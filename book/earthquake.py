"""The building chapter's earthquake: the continuous shear-building model, its ground input, a synthetic record.

A book module (``book/earthquake.py``), not part of :mod:`lqrlib`: only the
chapter "A seismic building" uses it, for its modal checks and its
time-response figure. :func:`lqrlib.systems.shear_building` is the LQR.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from lqrlib._validation import check_positive_float
from lqrlib.errors import LQRInputError
from lqrlib.systems.shear import _shear_model, _shear_stiffness

__all__ = ["BuildingModel", "ground_input_matrix", "shear_building_model", "synthetic_ground_motion"]


@dataclass(frozen=True)
class BuildingModel:
    """Continuous-time shear building in drift coordinates, ``x' = A_c x + B_c u + Bg_c a_g``.

    State: interstory drifts (cm) and their rates (cm/s); input: force in
    100 kN; ``a_g``: ground acceleration in m/s^2. ``masses`` (kg) and
    ``stiffnesses`` (N/m) ground floor first, ``damping`` the Rayleigh damping
    matrix in floor coordinates (N s/m), ``natural_periods`` (s) longest first.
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
        return self.masses.shape[0]

    @property
    def mass_matrix(self):
        return np.diag(self.masses)

    @property
    def stiffness_matrix(self):
        return _shear_stiffness(self.stiffnesses)


def shear_building_model(n_stories=24, floor_mass=3.5e5, story_stiffness=None, base_stiffness=6.5e8,
                         top_stiffness_ratio=0.5, damping_ratio=0.02, actuator_floor=None):
    """The continuous model that :func:`lqrlib.systems.shear_building` discretizes (same parameters)."""
    floors = None if actuator_floor is None else [actuator_floor]
    m = _shear_model(n_stories, floor_mass, story_stiffness, base_stiffness, top_stiffness_ratio, damping_ratio,
                     floors)
    return BuildingModel(m.A_c, m.B_c, m.Bg_c, m.masses, m.stiffnesses, m.damping, 2.0 * np.pi / m.omega)


def _zoh(A, B, ts):
    n = A.shape[0]
    A_d, B_d, *_ = scipy.signal.cont2discrete((A, B, np.eye(n), np.zeros((n, B.shape[1]))), ts, method="zoh")
    return A_d, B_d


def ground_input_matrix(ts=0.01, **model_kwargs):
    """``Bg_d``: the disturbance ``w_t = Bg_d a_{g,t}`` of the building sampled by zero-order hold at ``ts``."""
    model = shear_building_model(**model_kwargs)
    return _zoh(model.A_c, np.hstack([model.B_c, model.Bg_c]), check_positive_float(ts, "ts"))[1][:, 1:]


def synthetic_ground_motion(duration=20.0, ts=0.01, pga=3.0, seed=0, omega_g=15.6, zeta_g=0.6, rise=2.0, strong=8.0,
                            decay=0.4):
    """A synthetic earthquake record ``(t, a_g)``: Kanai-Tajimi filtered white noise in an envelope.

    White noise (``numpy.random.default_rng(seed)``) drives the soil filter
    ``x'' + 2 zeta_g omega_g x' + omega_g^2 x = -n(t)``, whose absolute
    acceleration ``-(2 zeta_g omega_g x' + omega_g^2 x)`` is the ground
    acceleration (Kanai 1957, Tajimi 1960; 15.6 rad/s and 0.6 are the usual
    firm-soil values), shaped by the envelope of Jennings, Housner and Tsai
    (1968): ``(t / rise)^2``, 1 for ``strong`` s, then ``exp(-decay (t - rise
    - strong))``, and scaled to the peak ``pga`` (m/s^2). A stand-in: no
    recorded accelerogram ships with the book.
    """
    duration, ts, pga = (check_positive_float(v, k) for v, k in ((duration, "duration"), (ts, "ts"), (pga, "pga")))
    omega_g, zeta_g = check_positive_float(omega_g, "omega_g"), check_positive_float(zeta_g, "zeta_g")
    rise, decay = check_positive_float(rise, "rise"), check_positive_float(decay, "decay")
    strong = check_positive_float(strong, "strong", allow_zero=True)
    steps = int(round(duration / ts))
    if steps < 2:
        raise LQRInputError(f"duration must span at least 2 samples of ts = {ts}, got {duration}")
    noise = np.random.default_rng(seed).standard_normal(steps) / np.sqrt(ts)  # unit-intensity white noise
    A_d, B_d = _zoh(np.array([[0.0, 1.0], [-omega_g**2, -2 * zeta_g * omega_g]]), np.array([[0.0], [-1.0]]), ts)
    x, out = np.zeros(2), np.empty(steps)
    for k in range(steps):
        out[k] = -(omega_g**2 * x[0] + 2 * zeta_g * omega_g * x[1])
        x = A_d @ x + B_d[:, 0] * noise[k]
    t = ts * np.arange(steps)
    env = np.where(t < rise, (t / rise) ** 2, np.where(t < rise + strong, 1.0, np.exp(-decay * (t - rise - strong))))
    a = env * out
    return t, a * (pga / np.abs(a).max())
