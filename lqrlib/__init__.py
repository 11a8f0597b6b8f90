"""lqrlib: second-order policy gradient for the discounted linear quadratic regulator.

Closed forms of the policy gradient, the Gauss-Newton matrix and the exact
Hessian of Valaei, Bahari Kordabad and Soudjani (2026), in two
implementations (the paper's Kronecker forms and O(n^3) structured solves),
with the optimizers and test systems. The book's protocols, comparison
harness, timers and figure grids live with the book (``book/``), not here.

"The reconstruction", in docstrings, is the published reconstruction of the
paper's experiments: a re-checking article whose protocols (seeds, step
rules, Armijo parameters, tolerances) some defaults here follow; the book's
introduction describes it (no author or venue is known to us).

Sign convention: a direction ``D`` is added, ``K_next = K + a D``, and every
function that returns a direction returns a descent direction
(:mod:`lqrlib.optimizers`).

Accuracy: every returned value is accurate, or lqrlib emits
:class:`IllConditionedWarning`, or it raises a clear and true error; the
contract (what "accurate" means, per quantity and dtype) is stated once, in
the docstring of :class:`IllConditionedWarning`. Half precision is refused.
"""

from .errors import (
    IllConditionedWarning,
    LQRInputError,
    NoStabilizingGainError,
    NotStabilizingError,
    RiccatiAccuracyError,
)
from .linalg import SteinSolver, commutation, gamma_stability, solve_stein, unvec, vec
from .lqr import LQR, PolicyPoint
from .optimizers import Armijo, History, armijo_step, direction, relative_gradient, run
from .policies import FullGain, LinearPolicy, OutputFeedback, SparsityPattern
from .response import closed_loop_response

__all__ = [
    "LQR",
    "PolicyPoint",
    "LQRInputError",
    "NotStabilizingError",
    "NoStabilizingGainError",
    "RiccatiAccuracyError",
    "IllConditionedWarning",
    "SteinSolver",
    "commutation",
    "solve_stein",
    "gamma_stability",
    "unvec",
    "vec",
    "closed_loop_response",
    "run",
    "Armijo",
    "History",
    "armijo_step",
    "direction",
    "relative_gradient",
    "LinearPolicy",
    "FullGain",
    "SparsityPattern",
    "OutputFeedback",
]

__version__ = "0.1.0"
