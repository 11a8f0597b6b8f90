"""Benchmark LQR problems of the book; each constructor returns an :class:`lqrlib.LQR` (float64).

* :func:`scalar`, :func:`pendulum`: the paper's scalar example and the
  inverted pendulum of its Figure 1;
* :func:`double_integrator`: Recht's (2019) double integrator, discounted;
* :func:`random_system`: the published reconstruction's random generator;
  :func:`stable_random_system`: a family well posed at every size;
* :func:`slicot_building`: the SLICOT ``build`` benchmark the paper cites
  (48 states, shipped); :func:`load_slicot`: any SLICOT ``.mat`` file;
* :func:`shear_building`: a 24-story shear building (48 states) from first
  principles, our stress test; :func:`story_actuator_building` and
  :func:`neighbour_pattern`: one actuator per story, a decentralized pattern;
* :func:`output_feedback_example`: a small static-output-feedback plant.
"""

from .classic import double_integrator, output_feedback_example, pendulum, scalar
from .random_family import random_system, stable_random_system
from .shear import neighbour_pattern, shear_building, story_actuator_building
from .slicot import load_slicot, slicot_building

__all__ = [
    "double_integrator",
    "load_slicot",
    "neighbour_pattern",
    "output_feedback_example",
    "pendulum",
    "random_system",
    "scalar",
    "shear_building",
    "slicot_building",
    "stable_random_system",
    "story_actuator_building",
]
