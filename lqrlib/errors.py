"""Exceptions and warnings raised by lqrlib.

Every error is a subclass of :class:`ValueError`, so callers that only care
about "bad input" can catch that one class. The one warning class,
:class:`IllConditionedWarning`, says that a returned value may be less
accurate than the documented bound; its docstring states lqrlib's accuracy contract.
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

    The decision is :func:`lqrlib.linalg.gamma_stability`'s, the one every
    path of lqrlib takes.

    The discounted cost, its gradient and Hessians are infinite (or undefined)
    there, so lqrlib refuses to evaluate them instead of returning NaN.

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

    Raised only when that is what the data say (an uncontrollable mode of
    ``sqrt(gamma) A`` on or outside the unit circle, judged relative to the
    data's scale), or when the Riccati equation has no stabilizing solution.

    Examples
    --------
    No input reaches the unstable state ``x' = 2 x + 0 u + w``:

    >>> from lqrlib import LQR
    >>> lqr = LQR([[2.0]], [[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], gamma=0.9)
    >>> try:
    ...     lqr.optimal_gain()
    ... except NoStabilizingGainError as err:
    ...     print(str(err)[:43])
    the system has no gamma-stabilizing gain: (
    """


class RiccatiAccuracyError(LQRInputError):
    """A Riccati solver did not deliver an accurate gamma-stabilizing solution.

    This is a statement about the *solver*, not the system: a stabilizing gain
    may well exist (for example, value iteration can converge to a
    non-stabilizing solution when Q leaves an unstable mode unobserved, and
    scipy's DARE loses digits when the input is very expensive). The message
    says which check failed and what to try.

    Examples
    --------
    With ``Q = 0`` the unstable mode is unobserved; value iteration from
    ``P = 0`` stays at the minimal solution ``P = 0``, whose gain ``K = 0`` does
    not stabilize:

    >>> from lqrlib import LQR
    >>> lqr = LQR([[2.0]], [[1.0]], [[0.0]], [[1.0]], [[1.0]], [[1.0]], gamma=0.9)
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

    **The accuracy contract of lqrlib** (stated here once; everything else refers here).
    Every value lqrlib returns is accurate, or this warning is emitted, or a
    clear and true error is raised (:class:`LQRInputError` and its subclasses).
    *Accurate* means a relative error below :data:`lqrlib.linalg.WARN_RTOL`
    for the dtype (1e-6 in float64, 1e-2 in float32) against the exact answer
    to the problem exactly as stored in floating point, where the error of a
    quantity is measured relative to *the size of the terms that cancel in
    it* (:meth:`lqrlib.conditioning.PointAccuracy.scales`, ``pt.accuracy.scales()``):

    * P, Sigma and the cost (no cancellation): relative to their own norm;
    * the residual ``E = R K - gamma B' P Acl`` and the directions built from
      it (natural ``-2 E``, Gauss-Newton ``-G^{-1} E``): relative to
      ``|R K| + gamma |B' P Acl|``;
    * the gradient ``2 E Sigma``: relative to
      ``2 (|R K Sigma| + gamma |B' P Acl Sigma|)``; at K* the gradient
      vanishes and only this scale is meaningful (its own relative error is
      rounding noise there);
    * the Hessian ``2 Sigma kron G + gamma Lambda``, its products and the
      Newton direction: relative to ``2 |Sigma| |G| + gamma |Lambda|``;
    * K* from :func:`lqrlib.riccati.optimal_gain`: relative to ``|K*|``.

    Far from K* each scale is within a small factor of the quantity's own
    norm, so there the contract is the plain relative error.

    The warning is emitted when an *estimate* of that error exceeds the
    bound: ``ERROR_FACTOR * cond * eps`` for P, Sigma and the cost, ``cond``
    the norm of the inverse Stein operator of the closed loop
    (:attr:`lqrlib.linalg.SteinSolver.condition`, or from the LU of the
    literal path, :func:`lqrlib.kronecker.checked_solve`); first-order
    estimates with the actual right-hand sides for E, the gradient and the
    Hessian (``pt.accuracy.estimates()``: they grow like ``cond^2 eps``
    when Q or the noise does not see a slow mode); and a statistical estimate
    of the closed-loop Stein condition's effect on K*
    (:func:`lqrlib.conditioning.gain_forward_error`), which a small Riccati
    residual cannot replace. Estimates may be pessimistic; they are not meant
    to be below the error. The book's accuracy chapter measures errors
    against estimates on these problem families. ``LQR(check_accuracy=False)``
    turns the estimates and this warning off.

    Examples
    --------
    A closed loop with a nearly unit discounted radius (``1 - 1e-9``) and
    ``Q`` blind to it is warned about, not returned silently:

    >>> import warnings
    >>> from lqrlib import LQR
    >>> lqr = LQR([[1 - 1e-9, 0.0], [0.0, 0.5]], [[0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0]], [[1.0]],
    ...           [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]], gamma=1 - 1e-12)
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     g = lqr.grad([[0.0, 0.1]])
    >>> any(issubclass(w.category, IllConditionedWarning) for w in caught)
    True
    """


def not_stabilizing_message(name, rho):
    """The one message for a gain that is not gamma-stabilizing.

    ``name`` is the argument (``"K"``, ``"K0"``, ...) and ``rho`` its
    discounted radius ``rho(sqrt(gamma) (A - B K))``.
    """
    shown = f"{rho:.17g}" if abs(rho - 1) < 1e-6 else f"{rho:.6g}"  # near 1, the digits that decided
    return (
        f"{name} is not gamma-stabilizing: rho(sqrt(gamma) (A - B {name})) = {shown}, "
        "expected < 1 - 4 n eps (lqrlib.linalg.gamma_stability)"
    )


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
