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
  certainty-equivalent gain (Recht 2019).

The chapter's sample-efficiency protocol lives in ``book/sample_efficiency.py``
(Recht's anchor in ``book/recht_anchor.py``), outside the library.

Every estimator returns an :class:`Estimate` (or a :class:`QFunction`) with
the number of rollouts and state transitions it used.
"""

from ._common import Estimate
from .environment import GAUSSIAN, LQRSimulator, Noise, as_environment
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
    "GAUSSIAN",
    "Estimate",
    "LQRSimulator",
    "Moments",
    "Noise",
    "QFunction",
    "Rollouts",
    "Transitions",
    "as_environment",
    "collect_transitions",
    "estimate_sigma",
    "estimated_cost",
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
    "rollout",
    "run_policy",
    "sampled_hessian",
    "sphere_directions",
    "truncated_cost",
    "truncation_bias",
    "zeroth_order_gradient",
]
