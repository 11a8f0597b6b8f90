"""lqrlib: second-order policy gradient for the discounted linear quadratic regulator.

Closed forms of the policy gradient, the Gauss-Newton matrix and the exact
Hessian of Valaei, Bahari Kordabad and Soudjani (2026), in two
implementations (the paper's Kronecker forms and O(n^3) structured solves),
with the optimizers, test systems and a harness for comparing them.

"The reconstruction", in docstrings, is the published reconstruction of the
paper's experiments: a re-checking article whose protocols (seeds, step
rules, Armijo parameters, tolerances) some defaults here follow; the book's
introduction describes it (no author or venue is known to us).

Sign convention: a direction ``D`` is added, ``K_next = K + a D``, and every
function that returns a direction returns a descent direction
(:mod:`lqrlib.optimizers`).

Accuracy contract: every returned value has a relative error below 1e-6 in
float64 (1e-2 in float32), or lqrlib emits one
:class:`IllConditionedWarning` that says why it may not (the closed loop is
near the discount boundary or strongly non-normal); errors name what failed
(:class:`NotStabilizingError`, :class:`NoStabilizingGainError`,
:class:`RiccatiAccuracyError`). Half precision is refused. See
:class:`lqrlib.linalg.SteinSolver` and the book's accuracy chapter.
"""

from .errors import (
    IllConditionedWarning,
    LQRInputError,
    NoStabilizingGainError,
    NotStabilizingError,
    RiccatiAccuracyError,
)
from .linalg import SteinSolver, commutation, solve_stein, solve_stein_kronecker, spectral_radius, unvec, vec
from .lqr import BACKENDS, LQR, PolicyPoint

__all__ = [
    "LQR",
    "BACKENDS",
    "PolicyPoint",
    "LQRInputError",
    "NotStabilizingError",
    "NoStabilizingGainError",
    "RiccatiAccuracyError",
    "IllConditionedWarning",
    "SteinSolver",
    "commutation",
    "solve_stein",
    "solve_stein_kronecker",
    "spectral_radius",
    "unvec",
    "vec",
]

__version__ = "0.1.0"
