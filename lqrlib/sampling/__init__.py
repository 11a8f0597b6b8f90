"""Learning the LQR from samples: batched rollouts and model-free estimators.

Modules, by job:

* :mod:`~lqrlib.sampling.rollouts`: batched torch rollouts (:func:`rollout`),
  truncation bias (:func:`truncation_bias`);
* :mod:`~lqrlib.sampling.zeroth_order`: one- and two-point smoothing gradient
  estimates (:func:`zeroth_order_gradient`; Fazel et al. 2018, Malik et al. 2019);
* :mod:`~lqrlib.sampling.qfunction`: transitions, LSTD-Q Q-functions (Bradtke,
  Ydstie, Barto 1994) giving ``G`` and ``E``, sampled natural-gradient and
  Gauss-Newton directions, ``Sigma_K`` from rollouts;
* :mod:`~lqrlib.sampling.newton`: the exact Newton direction (with Lambda)
  from samples;
* :mod:`~lqrlib.sampling.nominal`: least-squares identification and the
  certainty-equivalent gain (Recht 2019);
* :mod:`~lqrlib.sampling.experiment`: the sample-efficiency protocol of the
  chapter "Learning from samples".

Every estimator returns an :class:`Estimate` (or a :class:`QFunction`) with
the number of rollouts and state transitions it used.
"""

from ._common import Estimate
from .qfunction import (
    QFunction,
    Transitions,
    collect_transitions,
    estimate_sigma,
    gauss_newton_direction,
    lstdq,
    natural_direction,
    q_function,
)
from .newton import newton_direction, sampled_hessian
from .nominal import identify, nominal_gain
from .rollouts import Rollouts, draw_noise, rollout, simulate, truncated_cost, truncation_bias
from .zeroth_order import sphere_directions, zeroth_order_gradient
from .experiment import ESTIMATORS, METHODS, SampleEfficiency, Trace, estimator_errors, fit_slope, sample_efficiency, verdict

__all__ = [
    "Estimate",
    "ESTIMATORS",
    "METHODS",
    "SampleEfficiency",
    "Trace",
    "fit_slope",
    "sample_efficiency",
    "QFunction",
    "Rollouts",
    "Transitions",
    "collect_transitions",
    "draw_noise",
    "estimate_sigma",
    "estimator_errors",
    "gauss_newton_direction",
    "identify",
    "lstdq",
    "natural_direction",
    "newton_direction",
    "nominal_gain",
    "q_function",
    "rollout",
    "sampled_hessian",
    "simulate",
    "sphere_directions",
    "truncated_cost",
    "truncation_bias",
    "verdict",
    "zeroth_order_gradient",
]
