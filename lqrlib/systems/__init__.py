"""Benchmark LQR problems used in the book.

Every constructor returns an :class:`lqrlib.lqr.LQR` (float64) describing

.. math::

    x_{t+1} = A x_t + B u_t + w_t, \\qquad
    J = \\mathbb{E} \\sum_t \\gamma^t (x_t^\\top Q x_t + u_t^\\top R u_t),

with :math:`w_t` zero mean with covariance ``Sigma_w`` and :math:`x_0` zero
mean with covariance ``Sigma0``.

The problems are

* :func:`scalar`: the paper's scalar example (``a = b = 1``, ``Q = R = 0.5``);
* :func:`pendulum`: the inverted pendulum of the paper's Figure 1, as the
  published reconstruction discretizes it;
* :func:`double_integrator`: Recht's (2019) double integrator, discounted
  (the chapter "Learning from samples");
* :func:`random_system`: the reconstruction's random generator;
* :func:`shear_building`: a 24-story seismic shear building (48 states) built
  from first principles, our stand-in for the paper's Section 4.3 model;
* :func:`slicot_building`: the SLICOT ``build`` benchmark (the building the
  paper cites), shipped with the package;
* :func:`load_slicot`: any SLICOT benchmark read from a ``.mat`` file;
* :func:`building`: picks between the shear building and the SLICOT one;
* :func:`story_actuator_building`, :func:`neighbour_pattern`: the shear
  building with one actuator per story and a decentralized sparsity pattern;
  :func:`output_feedback_example`: a small static-output-feedback plant
  (the chapter "Beyond state feedback").

:func:`zoh` (zero-order-hold discretization), :func:`shear_building_model`
(the continuous building model), :func:`ground_input_matrix` (its discrete
ground-acceleration input) and :func:`synthetic_ground_motion` (a synthetic
earthquake record) are exposed as well.

One module per family: :mod:`~lqrlib.systems.classic` (scalar, pendulum),
:mod:`~lqrlib.systems.random_family`, :mod:`~lqrlib.systems.shear` and
:mod:`~lqrlib.systems.slicot`; everything public is re-exported here.
"""

from ._common import zoh
from .classic import pendulum, scalar
from .decentralized import neighbour_pattern, output_feedback_example, story_actuator_building
from .integrator import double_integrator
from .random_family import random_system, stable_random_system
from .shear import (
    BUILDING_UNITS,
    BuildingModel,
    ground_input_matrix,
    shear_building,
    shear_building_model,
    synthetic_ground_motion,
)
from .slicot import SLICOT_BUILD_FILE, building, load_slicot, read_slicot, slicot_building

__all__ = [
    "BUILDING_UNITS",
    "BuildingModel",
    "SLICOT_BUILD_FILE",
    "building",
    "ground_input_matrix",
    "double_integrator",
    "load_slicot",
    "neighbour_pattern",
    "output_feedback_example",
    "pendulum",
    "random_system",
    "read_slicot",
    "scalar",
    "shear_building",
    "shear_building_model",
    "slicot_building",
    "stable_random_system",
    "story_actuator_building",
    "synthetic_ground_motion",
    "zoh",
]
