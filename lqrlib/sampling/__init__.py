"""Learning the LQR from samples: the environment interface, batched rollouts, model-free estimators.

Estimators see a system only as an environment (``reset`` / ``step``):
:class:`LQRSimulator` (with a :class:`Noise` law) simulates an
:class:`~lqrlib.LQR`, and an LQR passed as a system is simulated with Gaussian
noise. ``gamma`` lies in (0, 1) everywhere. :func:`rollout`,
:func:`truncation_bias`, :func:`zeroth_order_gradient`; from
:func:`collect_transitions` (``.moments()`` pools batches): :func:`q_function`
(LSTD-Q), :func:`state_covariance`, :func:`natural_direction`,
:func:`gauss_newton_direction`, :func:`sampled_hessian`,
:func:`newton_direction`, :func:`identify`, :func:`nominal_gain`. Estimators
return an :class:`Estimate` (or a Q-function) with the samples they used.
"""

from .qfunction import (
    collect_transitions,
    gauss_newton_direction,
    identify,
    natural_direction,
    newton_direction,
    nominal_gain,
    q_function,
    sampled_hessian,
    state_covariance,
)
from .rollouts import Estimate, LQRSimulator, Noise, rollout, truncation_bias, zeroth_order_gradient

__all__ = [
    "Estimate",
    "LQRSimulator",
    "Noise",
    "collect_transitions",
    "gauss_newton_direction",
    "identify",
    "natural_direction",
    "newton_direction",
    "nominal_gain",
    "q_function",
    "rollout",
    "sampled_hessian",
    "state_covariance",
    "truncation_bias",
    "zeroth_order_gradient",
]
