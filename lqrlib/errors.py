"""Exceptions and warnings raised by lqrlib.

Every error is a :class:`ValueError`. The one warning, :class:`IllConditionedWarning`, says that a
returned value may be less accurate than the bound; its docstring states lqrlib's accuracy contract.
"""

import contextlib
import warnings

__all__ = ["LQRInputError", "NotStabilizingError", "NoStabilizingGainError", "RiccatiAccuracyError",
           "IllConditionedWarning"]


class LQRInputError(ValueError):
    """An argument has the wrong shape, symmetry, definiteness or value.

    Examples
    --------
    >>> from lqrlib import systems
    >>> try:
    ...     systems.pendulum().cost([[1.0]])
    ... except LQRInputError as err:
    ...     print(err)
    K must have shape (1, 2), got (1, 1)
    """


class NotStabilizingError(LQRInputError):
    """A gain ``K`` is not gamma-stabilizing: rho(sqrt(gamma) (A - B K)) >= 1 - 4 n eps.

    Decided by :func:`lqrlib.linalg.gamma_stability` on every path. The cost and its derivatives are
    infinite (or undefined) there, so lqrlib refuses to evaluate them instead of returning NaN.

    Examples
    --------
    The pendulum's open loop is unstable:

    >>> from lqrlib import systems
    >>> try:
    ...     systems.pendulum().cost([[0.0, 0.0]])
    ... except NotStabilizingError as err:
    ...     print(str(err)[:27])
    K is not gamma-stabilizing:
    """


class NoStabilizingGainError(LQRInputError):
    """The system has no gamma-stabilizing gain, so no optimum K* exists.

    Raised only when the data say so (an uncontrollable mode of ``sqrt(gamma) A`` on or outside the
    unit circle, relative to the data's scale), or when the Riccati equation has no stabilizing solution.

    Examples
    --------
    No input reaches the unstable state ``x' = 2 x + 0 u + w``:

    >>> from lqrlib import LQR
    >>> one = [[1.0]]
    >>> lqr = LQR([[2.0]], [[0.0]], one, one, one, one, gamma=0.9)
    >>> try:
    ...     lqr.optimal_gain()
    ... except NoStabilizingGainError as err:
    ...     print(str(err)[:43])
    the system has no gamma-stabilizing gain: (
    """


class RiccatiAccuracyError(LQRInputError):
    """A Riccati solver did not deliver an accurate gamma-stabilizing solution.

    A statement about the *solver*, not the system: a stabilizing gain may exist (value iteration can
    converge to a non-stabilizing solution when Q leaves an unstable mode unobserved; scipy's DARE loses
    digits when the input is very expensive). The message says which check failed and what to try.

    Examples
    --------
    With ``Q = 0`` value iteration from ``P = 0`` stays at the minimal solution ``P = 0``, whose gain
    ``K = 0`` does not stabilize:

    >>> from lqrlib import LQR
    >>> one = [[1.0]]
    >>> lqr = LQR([[2.0]], one, [[0.0]], one, one, one, gamma=0.9)
    >>> try:
    ...     lqr.optimal_gain(solver="value_iteration")
    ... except RiccatiAccuracyError as err:
    ...     print(str(err)[:40])
    value iteration converged to a Riccati s
    >>> lqr.optimal_gain()  # the stabilizing solution
    tensor([[1.4444]], dtype=torch.float64)
    """


class IllConditionedWarning(UserWarning):
    """The problem is so ill-conditioned that a returned value may be inaccurate.

    **The accuracy contract of lqrlib** (stated here once). Every returned value is accurate, or this
    warning is emitted, or a true error is raised (:class:`LQRInputError` and subclasses). *Accurate*:
    a relative error below :data:`lqrlib.linalg.WARN_RTOL` (1e-6 in float64, 1e-2 in float32) against
    the exact answer to the problem as stored, relative to *the size of the terms that cancel*
    (``pt.accuracy.scales()``, :meth:`lqrlib.conditioning.PointAccuracy.scales`):

    * P, Sigma, the cost (no cancellation): their own norm;
    * ``E = R K - gamma B' P Acl`` and the natural ``-2 E`` and Gauss-Newton ``-G^{-1} E``
      directions: ``|R K| + gamma |B' P Acl|``;
    * the gradient ``2 E Sigma``: ``2 (|R K Sigma| + gamma |B' P Acl Sigma|)`` (at K* it vanishes
      and only this scale is meaningful);
    * the Hessian ``2 Sigma kron G + gamma Lambda``, its products, the Newton direction:
      ``2 |Sigma| |G| + gamma |Lambda|``;
    * K* from :func:`lqrlib.riccati.optimal_gain`: ``|K*|``.

    Far from K* each scale is within a small factor of the quantity's norm (plain relative error).
    The warning is emitted when an *estimate* of the error exceeds the bound: ``error_factor * cond *
    eps`` for P, Sigma, the cost (``error_factor``: 20, more on the doubling path for a non-normal
    loop, :attr:`lqrlib.linalg.SteinSolver.error_factor`; ``cond``: the norm of the inverse Stein operator of the
    value's own solve, :meth:`lqrlib.linalg.SteinSolver.conditions`, asked alone or not, or the literal path's LU,
    :func:`lqrlib.kronecker.checked_solve`); first-order estimates with the actual right-hand sides
    for E, the gradient, the Hessian (``pt.accuracy.estimates()``; ``~cond^2 eps`` when Q or the noise
    misses a slow mode); for K* a statistical estimate of the Stein condition's effect
    (:func:`lqrlib.conditioning.gain_forward_error`), which a small Riccati residual cannot replace.
    Every estimate counts the rounding of ``A - B K`` itself (``eps |B| |K|``, large for a huge gain),
    and is taken in the coordinates that balance the closed loop when those give less, so that a
    change of state units does not change it. Estimates may be pessimistic, not meant to be below
    the error (the accuracy chapter measures both).
    ``LQR(check_accuracy=False)`` turns the estimates and this warning off.

    Examples
    --------
    A closed loop with a nearly unit discounted radius (``1 - 1e-9``) and
    ``Q`` blind to it is warned about, not returned silently:

    >>> import warnings
    >>> from lqrlib import LQR
    >>> A, B = [[1 - 1e-9, 0.0], [0.0, 0.5]], [[0.0], [1.0]]
    >>> Q, I = [[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]
    >>> lqr = LQR(A, B, Q, [[1.0]], I, I, gamma=1 - 1e-12)
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     g = lqr.grad([[0.0, 0.1]])
    >>> any(issubclass(w.category, IllConditionedWarning) for w in caught)
    True
    """


def not_stabilizing_message(name, rho):
    """The one message for a gain ``name`` (``"K"``, ``"K0"``, ...), ``rho = rho(sqrt(gamma) (A - B K))``."""
    shown = f"{rho:.17g}" if abs(rho - 1) < 1e-6 else f"{rho:.6g}"  # near 1, the digits that decided
    return (
        f"{name} is not gamma-stabilizing: rho(sqrt(gamma) (A - B {name})) = {shown}, "
        "expected < 1 - 4 n eps (lqrlib.linalg.gamma_stability)"
    )


@contextlib.contextmanager
def collect_ill_conditioned():
    """Catch :class:`IllConditionedWarning` in the block: the yielded list holds ``True`` after it if one
    was emitted; other warnings pass on unchanged."""
    flagged = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        yield flagged
    if any(issubclass(w.category, IllConditionedWarning) for w in caught):
        flagged.append(True)
    for w in caught:
        if not issubclass(w.category, IllConditionedWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
