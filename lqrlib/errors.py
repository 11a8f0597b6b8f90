"""Exceptions and warnings raised by lqrlib.

Every error is a subclass of :class:`ValueError`, so callers that only care
about "bad input" can catch that one class. The one warning class,
:class:`IllConditionedWarning`, says that a returned value may be less
accurate than the documented bound (see :mod:`lqrlib.linalg`).
"""

import contextlib
import warnings

__all__ = [
    "LQRInputError",
    "NotStabilizingError",
    "NoStabilizingGainError",
    "RiccatiAccuracyError",
    "IllConditionedWarning",
    "not_stabilizing_message",
    "collect_ill_conditioned",
]


class LQRInputError(ValueError):
    """An argument has the wrong shape, symmetry, definiteness or value."""


class NotStabilizingError(LQRInputError):
    """A gain ``K`` is not gamma-stabilizing: rho(sqrt(gamma) (A - B K)) >= 1.

    The discounted cost, its gradient and Hessians are infinite (or undefined)
    there, so lqrlib refuses to evaluate them instead of returning NaN.
    """


class NoStabilizingGainError(LQRInputError):
    """The system has no gamma-stabilizing gain, so no optimum K* exists.

    Raised only when that is what the data say (an uncontrollable mode of
    ``sqrt(gamma) A`` on or outside the unit circle, judged relative to the
    data's scale), or when the Riccati equation has no stabilizing solution.
    """


class RiccatiAccuracyError(LQRInputError):
    """A Riccati solver did not deliver an accurate gamma-stabilizing solution.

    This is a statement about the *solver*, not the system: a stabilizing gain
    may well exist (for example, value iteration can converge to a
    non-stabilizing solution when Q leaves an unstable mode unobserved, and
    scipy's DARE loses digits when the input is very expensive). The message
    says which check failed and what to try.
    """


class IllConditionedWarning(UserWarning):
    """The problem is so ill-conditioned that a returned value may be inaccurate.

    Emitted when the estimated relative error of what lqrlib returns exceeds
    the accuracy contract stated in :mod:`lqrlib` (:func:`lqrlib.linalg.warn_rtol`
    of the dtype). The estimate and its growth near the discount boundary and
    for non-normal closed loops are described at
    :attr:`lqrlib.linalg.SteinSolver.condition`.
    """


def not_stabilizing_message(name, rho):
    """The one message for a gain that is not gamma-stabilizing.

    ``name`` is the argument (``"K"``, ``"K0"``, ...) and ``rho`` its
    discounted radius ``rho(sqrt(gamma) (A - B K))``.
    """
    return f"{name} is not gamma-stabilizing: rho(sqrt(gamma) (A - B {name})) = {rho:.6g}, expected < 1"


@contextlib.contextmanager
def collect_ill_conditioned():
    """Catch :class:`IllConditionedWarning` inside the block and report whether one was raised.

    Yields a list that holds ``True`` once the block has emitted at least one
    IllConditionedWarning (read it after the block); any other warning is
    passed on unchanged.
    """
    flagged = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        yield flagged
    if any(issubclass(w.category, IllConditionedWarning) for w in caught):
        flagged.append(True)
    for w in caught:
        if not issubclass(w.category, IllConditionedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
