"""Problems for structured gains: a shear building with one actuator per story, and a small output-feedback plant."""

from __future__ import annotations

import numpy as np

from .._validation import check_positive_float, check_positive_int
from ..errors import LQRInputError
from ._common import _make_lqr, zoh
from .shear import shear_building, shear_building_model

__all__ = ["neighbour_pattern", "output_feedback_example", "story_actuator_building"]


def story_actuator_building(n_stories=6, r=1.0, **kwargs):
    """The shear building of :func:`~lqrlib.systems.shear_building` with one actuator on every floor.

    Input ``u_i`` is a force (100 kN) on floor ``i`` (ground floor first), an
    idealized active tendon or mass driver per story. The state (drifts and
    drift rates, cm and cm/s), ``Q``, the noise, ``Sigma0`` and ``gamma`` are
    those of :func:`~lqrlib.systems.shear_building` with the same arguments;
    ``R = r I_N``. Built by calling :func:`~lqrlib.systems.shear_building_model`
    once per actuator floor and discretizing all inputs with one zero-order hold.

    Parameters
    ----------
    n_stories : int
        Number of stories ``N`` (``n = 2N`` states, ``m = N`` inputs).
    r : float
        Weight of each squared control force, positive.
    **kwargs
        Passed to :func:`~lqrlib.systems.shear_building` (``ts``, ``gamma``,
        ``q_drift``, ``q_velocity``, noise, ``sigma0``, model parameters);
        ``actuator_floor`` is not accepted.

    Returns
    -------
    LQR
    """
    n = check_positive_int(n_stories, "n_stories")
    r = check_positive_float(r, "r")
    if "actuator_floor" in kwargs:
        raise LQRInputError("actuator_floor is not accepted: the building has an actuator on every floor")
    one = shear_building(n_stories=n, **kwargs)
    ts = kwargs.get("ts", 0.01)
    model_keys = ("floor_mass", "story_stiffness", "base_stiffness", "top_stiffness_ratio", "damping_ratio")
    model_kwargs = {k: v for k, v in kwargs.items() if k in model_keys}
    models = [shear_building_model(n_stories=n, actuator_floor=i + 1, **model_kwargs) for i in range(n)]
    B_c = np.hstack([mdl.B_c for mdl in models])
    A_d, B_d = zoh(models[0].A_c, B_c, ts)
    np.testing.assert_allclose(A_d, one.A.numpy(), rtol=1e-12, atol=1e-14)  # the same building
    return _make_lqr(A_d, B_d, one.Q.numpy(), r * np.eye(n), one.Sigma0.numpy(), one.Sigma_w.numpy(), one.gamma)


def neighbour_pattern(n_stories, reach=1):
    """Sparsity mask of a decentralized building gain: actuator ``i`` sees stories ``|i - j| <= reach``.

    Returns
    -------
    numpy.ndarray of bool, shape (N, 2N)
        ``mask[i, j]`` and ``mask[i, N + j]`` (drift and drift rate of story ``j``)
        are True when ``|i - j| <= reach``.
    """
    n = check_positive_int(n_stories, "n_stories")
    reach = check_positive_int(reach, "reach", minimum=0)
    i, j = np.indices((n, n))
    near = np.abs(i - j) <= reach
    return np.hstack([near, near])


def output_feedback_example(gamma=0.8):
    """A three-state, one-input, two-output plant whose static output feedback has two parameters.

    ``x+ = A x + B u + w``, ``y = C x``, ``u = -F y`` with ``F = (f1, f2)``;
    ``Q = I``, ``R = 1``, ``Sigma0 = I``, ``Sigma_w = 0``. The open loop is
    unstable. With the default ``gamma = 0.8`` the gamma-stabilizing set of ``F``
    is connected and holds two local minima with a saddle between them, in a
    region where the Hessian is indefinite; with ``gamma = 0.9`` the set splits
    into two components, one minimum in each. No Riccati equation applies, and
    a local method finds different answers from different starts (see the
    chapter "Beyond state feedback").

    Returns
    -------
    (LQR, numpy.ndarray)
        The system and ``C`` (shape (2, 3)).
    """
    A = np.array([[0.0, -2.0, -4.0], [-1.0, 4.0, -1.0], [4.0, 3.0, 2.0]]) / 4
    B = np.array([[1.0], [-2.0], [-1.0]]) / 2
    C = np.array([[1.0, -2.0, -2.0], [0.0, 2.0, -2.0]]) / 2
    return _make_lqr(A, B, np.eye(3), np.eye(1), np.eye(3), np.zeros((3, 3)), gamma), C
