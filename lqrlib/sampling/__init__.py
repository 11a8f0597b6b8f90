"""Learning the LQR from samples: batched rollouts and model-free estimators.

Every estimator sees the system only as an *environment* that produces
transitions (:mod:`~lqrlib.sampling.environment`: ``reset`` / ``step``;
:class:`LQRSimulator` simulates an LQR and keeps its model private). Passing
an :class:`~lqrlib.LQR` where an environment is expected wraps it in an
``LQRSimulator`` with Gaussian noise.

Modules, by job:

* :mod:`~lqrlib.sampling.environment`: the environment interface, the
  simulator and the noise law (:class:`Noise`);
* :mod:`~lqrlib.sampling.rollouts`: batched torch rollouts (:func:`rollout`),
  truncation bias (:func:`truncation_bias`);
* :mod:`~lqrlib.sampling.zeroth_order`: one- and two-point smoothing gradient
  estimates (:func:`zeroth_order_gradient`; Fazel et al. 2018, Malik et al. 2019);
* :mod:`~lqrlib.sampling.qfunction`: transitions, LSTD-Q Q-functions (Bradtke,
  Ydstie, Barto 1994) giving ``G`` and ``E``, sampled natural-gradient and
  Gauss-Newton directions, ``Sigma_K`` from rollouts;
* :mod:`~lqrlib.sampling.newton`: the exact Hessian and Newton direction
  (with Lambda) from transitions alone;
* :mod:`~lqrlib.sampling.nominal`: least-squares identification and the
  certainty-equivalent gain (Recht 2019);
* :mod:`~lqrlib.sampling.experiment`: the sample-efficiency protocol of the
  chapter "Learning from samples" (:data:`LEARNERS`, data reuse);
* :mod:`~lqrlib.sampling.anchor`: Recht's (2019) undiscounted double-integrator
  experiment, run as an anchor.

Every estimator returns an :class:`Estimate` (or a :class:`QFunction`) with
the number of rollouts and state transitions it used.
"""

from ._common import Estimate
from .anchor import RechtAnchor, recht_anchor
from .environment import GAUSSIAN, LQRSimulator, Noise, as_environment
from .experiment import (
    ESTIMATORS,
    LEARNERS,
    ZO_STEPS,
    SampleEfficiency,
    Trace,
    estimator_errors,
    fit_slope,
    run_verdict,
    sample_efficiency,
    tune_zeroth_order_step,
    verdict,
    verdict_systems,
)
from .newton import (
    hessian_from_transitions,
    newton_direction,
    newton_from_transitions,
    sampled_hessian,
)
from .nominal import identify, nominal_gain
from .qfunction import (
    Moments,
    QFunction,
    Transitions,
    collect_transitions,
    estimate_sigma,
    estimated_cost,
    gauss_newton_direction,
    lstd_sigma,
    lstdq,
    natural_direction,
    q_function,
)
from .rollouts import Rollouts, rollout, run_policy, truncated_cost, truncation_bias
from .zeroth_order import sphere_directions, zeroth_order_gradient

__all__ = [
    "ESTIMATORS",
    "GAUSSIAN",
    "LEARNERS",
    "ZO_STEPS",
    "Estimate",
    "LQRSimulator",
    "Moments",
    "Noise",
    "QFunction",
    "RechtAnchor",
    "Rollouts",
    "SampleEfficiency",
    "Trace",
    "Transitions",
    "as_environment",
    "collect_transitions",
    "estimate_sigma",
    "estimated_cost",
    "estimator_errors",
    "fit_slope",
    "gauss_newton_direction",
    "hessian_from_transitions",
    "identify",
    "lstd_sigma",
    "lstdq",
    "natural_direction",
    "newton_direction",
    "newton_from_transitions",
    "nominal_gain",
    "q_function",
    "recht_anchor",
    "rollout",
    "run_policy",
    "run_verdict",
    "sample_efficiency",
    "sampled_hessian",
    "sphere_directions",
    "truncated_cost",
    "truncation_bias",
    "tune_zeroth_order_step",
    "verdict",
    "verdict_systems",
    "zeroth_order_gradient",
]
