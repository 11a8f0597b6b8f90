"""The discounted stochastic LQR of Valaei et al. (2026) and its policy landscape.

``x' = A x + B u + w`` with ``w`` zero mean, covariance ``Sigma_w``; ``x0``
with covariance ``Sigma0``; policy ``u = -K x``; cost
``J(K) = E sum_t gamma^t (x'Qx + u'Ru) = tr(P Sigma0) + gamma/(1-gamma) tr(P Sigma_w)``.
"""

from __future__ import annotations

from functools import cached_property

import torch

from . import conditioning, fuzz, structured
from ._validation import (
    as_tensor,
    check_finite,
    check_gamma,
    check_psd,
    check_shape,
    check_symmetric,
    infer_dtype_device,
)
from .backends import BACKENDS
from .errors import LQRInputError, NotStabilizingError, not_stabilizing_message
from .linalg import SteinSolver, discounted_radius, gamma_stability, unvec
from .riccati import optimal_gain

__all__ = ["LQR", "PolicyPoint"]


def _check_backend(backend):
    if backend not in BACKENDS:
        raise LQRInputError(f"backend must be one of {tuple(BACKENDS)}, got {backend!r}")
    return backend


class LQR:
    """A discounted stochastic linear quadratic regulator.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.
    Sigma0 : array_like, shape (n, n)
        Covariance of the initial state, symmetric PSD.
    Sigma_w : array_like, shape (n, n)
        Covariance of the additive noise, symmetric PSD.
    gamma : float
        Discount factor in the open interval (0, 1).
    backend : {"structured", "kronecker"}, optional
        Default implementation of the matrix equations (:data:`lqrlib.backends.BACKENDS`;
        see the module docstrings of :mod:`lqrlib.structured` and
        :mod:`lqrlib.kronecker`).
    check_accuracy : bool, optional
        Estimate the error of every returned value and emit
        :class:`lqrlib.IllConditionedWarning` where it may exceed the contract's
        bound (default True; the contract is stated there). False skips the
        estimates and their warnings; the values are the same.

    Notes
    -----
    Inputs: numpy arrays or torch tensors; computation in the dtype and on the device of the first
    floating-point tensor among them, else float64 on the CPU. Gains ``K``: ``(m, n)`` or ``theta = vec(K)``
    (columns stacked, as in the paper). Every method takes ``K`` (and ``backend``, default ``self.backend``)
    and evaluates :meth:`at`. Gradients, residuals, directions and Hessian-vector products are ``(m, n)``;
    the Gauss-Newton matrix, Lambda and the Hessian are ``(mn, mn)`` in ``vec`` order, so
    ``vec(hvp(K, V)) = hessian(K) @ vec(V)``. In ``theta`` (:class:`lqrlib.LinearPolicy`) all are vectors.

    Raises
    ------
    LQRInputError
        A ``ValueError`` naming the argument: wrong shapes, NaN or inf entries, asymmetric or indefinite
        weights or covariances, gamma outside (0, 1).

    Examples
    --------
    A scalar system, its optimal gain, and the gradient and Hessian there:

    >>> from lqrlib import LQR
    >>> lqr = LQR([[1.1]], [[1.0]], [[1.0]], [[1.0]],
    ...           [[1.0]], [[0.0]], 0.9)
    >>> K = lqr.optimal_gain()
    >>> bool(lqr.discounted_radius(K) < 1)
    True
    >>> bool(lqr.grad(K).abs().max() < 1e-10)
    True
    >>> H = lqr.hessian(K)
    >>> bool((H - lqr.hessian(K, backend="kronecker")).abs().max() < 1e-10)
    True
    """

    def __init__(self, A, B, Q, R, Sigma0, Sigma_w, gamma, backend="structured", check_accuracy=True):
        dtype, device = infer_dtype_device(A, B, Q, R, Sigma0, Sigma_w)
        mats = {}
        for name, x in dict(A=A, B=B, Q=Q, R=R, Sigma0=Sigma0, Sigma_w=Sigma_w).items():
            t = as_tensor(x, name, dtype, device)
            if t.dim() != 2:
                raise LQRInputError(f"{name} must be a 2-D matrix, got shape {tuple(t.shape)}")
            check_finite(t, name)
            # the rounding fuzz (off unless LQRLIB_FUZZ_SEED is set): a few ulps, symmetric for weights
            mats[name] = fuzz.perturb(t, name, symmetric=name not in ("A", "B"))
        n = mats["A"].shape[0]
        check_shape(mats["A"], "A", (n, n))
        check_shape(mats["B"], "B", (n, None))
        m = mats["B"].shape[1]
        if m == 0 or n == 0:
            raise LQRInputError(f"A and B must be non-empty, got n = {n}, m = {m}")
        for name, shape in dict(Q=(n, n), R=(m, m), Sigma0=(n, n), Sigma_w=(n, n)).items():
            check_shape(mats[name], name, shape)
            mats[name] = check_symmetric(mats[name], name)
            check_psd(mats[name], name, strict=(name == "R"))
        self.gamma = check_gamma(gamma)
        self.backend = _check_backend(backend)
        if not isinstance(check_accuracy, bool):
            raise LQRInputError(f"check_accuracy must be True or False, got {check_accuracy!r}")
        self.check_accuracy = check_accuracy
        self.A, self.B, self.Q, self.R = mats["A"], mats["B"], mats["Q"], mats["R"]
        self.Sigma0, self.Sigma_w = mats["Sigma0"], mats["Sigma_w"]
        self.n, self.m = n, m
        self._cache = None

    @property
    def dtype(self):
        """Floating dtype of all computations."""
        return self.A.dtype

    @property
    def device(self):
        """Device of all computations."""
        return self.A.device

    @cached_property
    def _weights(self):
        """Constants of the accuracy estimates (:class:`lqrlib.conditioning.Weights`), computed once."""
        return conditioning.Weights(self)

    @property
    def Sigma_eff(self):
        """``Sigma0 + gamma/(1-gamma) Sigma_w``, the right side of Eq 18."""
        return self.Sigma0 + self.gamma / (1 - self.gamma) * self.Sigma_w

    def __repr__(self):
        return f"LQR(n={self.n}, m={self.m}, gamma={self.gamma}, backend={self.backend!r})"

    def _gain_tensor(self, K, name):
        # (m, n) or vec(K) of length m*n, in the system's dtype and device
        K = as_tensor(K, name, self.dtype, self.device)
        if K.dim() == 1 and K.shape[0] == self.m * self.n:
            K = unvec(K, self.m, self.n)
        check_shape(K, name, (self.m, self.n))
        return K

    def as_gain(self, K, name="K"):
        """``K`` (or ``vec(K)``) as an ``(m, n)`` tensor, validated for shape and finiteness, autograd graph kept."""
        K = self._gain_tensor(K, name)
        check_finite(K.detach(), name)
        return K

    def closed_loop(self, K):
        """``Acl = A - B K``."""
        return self.A - self.B @ self.as_gain(K)

    def discounted_radius(self, K):
        """``rho(sqrt(gamma) (A - B K))``, a float (:meth:`is_stabilizing` takes the decision)."""
        return discounted_radius(self.closed_loop(K).detach(), self.gamma)

    def is_stabilizing(self, K):
        """Whether ``K`` is gamma-stabilizing: ``rho(sqrt(gamma) (A - B K)) < 1 - 4 n eps``.

        lqrlib's one stability decision (:func:`lqrlib.linalg.gamma_stability`; its margin keeps a gain on the
        boundary unstable on every machine): ``lqr.at(K)`` succeeds exactly when True. False for non-finite ``K``.
        """
        K = self._gain_tensor(K, "K")
        if not bool(torch.isfinite(K.detach()).all()):
            return False
        return gamma_stability(self.A - self.B @ K.detach(), self.gamma)[0]

    def at(self, K, backend=None):
        """The :class:`PolicyPoint` at ``K``, caching P, Sigma, ... (NotStabilizingError if not gamma-stabilizing)."""
        backend = _check_backend(self.backend if backend is None else backend)
        K = self.as_gain(K)
        if K.requires_grad:
            return PolicyPoint(self, K, backend)
        key = (backend, K.detach().cpu().numpy().tobytes())
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, PolicyPoint(self, K, backend))
        return self._cache[1]

    def value_matrix(self, K, backend=None):
        """P of Eq 8, ``P = Q + K'RK + gamma Acl' P Acl``."""
        return self.at(K, backend).P

    def state_covariance(self, K, backend=None):
        """Sigma of Eq 18, ``Sigma - gamma Acl Sigma Acl' = Sigma0 + gamma/(1-gamma) Sigma_w``."""
        return self.at(K, backend).Sigma

    def cost(self, K, backend=None):
        """``J(K) = tr(P Sigma0) + gamma/(1-gamma) tr(P Sigma_w)``, 0-d; twice differentiable by autograd with the
        structured backend (its Stein solves are matrix products, :class:`lqrlib.linalg.SteinSolver`)."""
        return self.at(K, backend).cost

    def cost_difference(self, K, K_new, backend=None):
        """``J(K_new) - J(K)`` as one quantity (:meth:`PolicyPoint.cost_difference`; NotStabilizingError unless both
        gains are gamma-stabilizing): its rounding error is relative to the difference, not ``eps |J|``."""
        return self.at(K, backend).cost_difference(self.at(K_new, backend))

    def residual(self, K, backend=None):
        """The m x n matrix ``R K - gamma B' P Acl`` of Eq 16 (zero at K*)."""
        return self.at(K, backend).E

    def grad(self, K, backend=None):
        """Eq 16: the m x n gradient ``2 (R K - gamma B' P Acl) Sigma``."""
        return self.at(K, backend).grad

    def natural_direction(self, K, backend=None):
        """``-2 E``: minus the gradient preconditioned by the Fisher proxy ``Sigma kron I`` (Kakade 2001; Fazel
        et al. 2018); added, ``K + a D``."""
        return -2 * self.at(K, backend).E

    def gauss_newton(self, K, backend=None):
        """Eq 19: ``H = 2 Sigma kron (R + gamma B' P B)``, mn x mn."""
        return self.at(K, backend).gauss_newton

    def transition_term(self, K, backend=None):
        """Lambda of Eqs 21-23, mn x mn (zero at K*)."""
        return self.at(K, backend).transition_term

    def hessian(self, K, backend=None):
        """The exact Hessian ``H + gamma Lambda`` (Eq 21), mn x mn."""
        return self.at(K, backend).hessian

    def hvp(self, K, V, backend=None):
        """Exact Hessian times directions ``V`` (``(..., m, n)``, the result's shape too), without forming it;
        ``O(n^3)`` per direction with the structured backend."""
        return self.at(K, backend).hvp(V)

    def optimal_gain(self, solver="riccati", return_value_matrix=False, rtol=None, max_iter=5000):
        """The optimal gain K* (see :func:`lqrlib.riccati.optimal_gain`; unknown keywords raise ``TypeError``)."""
        return optimal_gain(self, solver=solver, return_value_matrix=return_value_matrix, rtol=rtol, max_iter=max_iter)


class PolicyPoint:
    """Everything about the discounted LQR at one gain ``K``, computed lazily once (:meth:`LQR.at`).

    Tensors in the system's dtype: ``P`` and ``Sigma`` (two Stein solves, one solver), then ``E``, ``G``, the
    gradient, Gauss-Newton matrix, Lambda and the Hessian built on them.

    Parameters
    ----------
    lqr : LQR
        The system.
    K : torch.Tensor, shape (m, n)
        A gamma-stabilizing gain, already validated by :meth:`LQR.as_gain`.
    backend : {"structured", "kronecker"}
        Implementation of the matrix equations (:data:`lqrlib.backends.BACKENDS`).

    Raises
    ------
    NotStabilizingError
        If ``K`` is not gamma-stabilizing (:func:`lqrlib.gamma_stability`).

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.pendulum()
    >>> pt = lqr.at(lqr.optimal_gain())
    >>> # K* is the minimum
    >>> float(pt.cost_difference(lqr.at(1.1 * pt.K))) > 0
    True
    >>> bool(torch.linalg.eigvalsh(pt.hessian).min() > 0)
    True
    """

    def __init__(self, lqr, K, backend="structured"):
        self.lqr, self.K, self.backend = lqr, K, _check_backend(backend)
        self._impl = BACKENDS[backend]
        self.Acl = lqr.A - lqr.B @ K
        stable, rho = gamma_stability(self.Acl.detach(), lqr.gamma)
        if not stable:
            raise NotStabilizingError(not_stabilizing_message("K", rho))
        self.discounted_radius = rho

    @cached_property
    def stein(self):
        """Shared Stein solver for the closed loop (structured backend; its values' checks are the point's)."""
        return SteinSolver(self.Acl, self.lqr.gamma, radius=self.discounted_radius, warn=False)

    @cached_property
    def accuracy(self):
        """The error estimates at this point (:class:`lqrlib.conditioning.PointAccuracy`)."""
        return conditioning.PointAccuracy(self)

    @cached_property
    def P(self):
        """Value matrix, Eq 8."""
        return self._checked(self._impl.value_matrix(self), adjoint=True)

    @cached_property
    def Sigma(self):
        """Discounted state covariance, Eq 18."""
        return self._checked(self._impl.state_covariance(self), adjoint=False)

    def _checked(self, X, adjoint):
        if self.backend == "structured":  # the Kronecker solves check themselves
            self.accuracy.check_solve(X, adjoint)
        return X

    @cached_property
    def cost(self):
        """J(K)."""
        return torch.trace(self.P @ self.lqr.Sigma_eff)

    @cached_property
    def E(self):
        """Residual ``E = R K - gamma B' P Acl`` of Eq 16."""
        s = self.lqr
        E = structured.residual(s.R, s.B, self.P, self.Acl, self.K, s.gamma)
        self.accuracy.check("E", E)  # issue 16 hook: the derivative estimate
        return E

    @cached_property
    def G(self):
        """``R + gamma B' P B`` (m x m), the curvature factor of Eq 19."""
        s = self.lqr
        return s.R + s.gamma * s.B.mT @ self.P @ s.B

    def cost_difference(self, other):
        """``J(other.K) - J(self.K) = tr(Sigma' (D'E + E'D + D'G D))`` (Fazel et al. 2018, Lemma 10, discounted).

        ``D = K' - K``, ``E``, ``G`` here, ``Sigma'`` (Eq 18) at ``other``, a PolicyPoint of the same system: with
        ``M = Q + K'^T R K' + gamma Acl'^T P Acl' - P`` (P here), ``J(K') = J(K) + tr(Sigma' M)``, and ``K' = K + D``,
        ``Acl' = Acl - B D`` in Eq 8 leave ``M = D'E + E'D + D'G D``.
        """
        if not isinstance(other, PolicyPoint) or other.lqr is not self.lqr:
            raise LQRInputError("other must be a PolicyPoint of the same "
                                "LQR (from lqr.at(K_new))")
        D = other.K - self.K
        DE = D.mT @ self.E
        M = DE + DE.mT + D.mT @ self.G @ D
        return (other.Sigma * M).sum()

    @cached_property
    def grad(self):
        """Gradient, Eq 16, the m x n matrix ``2 E Sigma``."""
        S = self.Sigma  # before E, so that E's estimate can use Sigma's bounds as well
        self.accuracy.check("grad")  # issue 16 hook: the derivative estimate
        return structured.gradient(self.E, S)

    @cached_property
    def gauss_newton(self):
        """Gauss-Newton matrix, Eq 19."""
        return self._impl.gauss_newton(self)

    @cached_property
    def transition_term(self):
        """Lambda, Eqs 21-23."""
        return self._impl.transition_term(self)

    @cached_property
    def hessian(self):
        """Exact Hessian ``H + gamma Lambda``, symmetrized against rounding."""
        H = self.gauss_newton + self.lqr.gamma * self.transition_term
        self.accuracy.check("hessian", lam_norm=lambda: float(torch.linalg.vector_norm(self.transition_term.detach())))
        return (H + H.mT) / 2

    def hvp(self, V):
        """Exact Hessian times directions ``V`` of shape ``(..., m, n)`` (see :meth:`LQR.hvp`)."""
        s = self.lqr
        m, n = s.m, s.n
        V = as_tensor(V, "V", s.dtype, s.device)
        check_finite(V.detach(), "V")
        if V.dim() < 2 or tuple(V.shape[-2:]) != (m, n):
            raise LQRInputError(f"V must have shape (..., {m}, {n}) (a vec v: unvec(v, m, n)), got {tuple(V.shape)}")
        out = self._impl.hvp(self, V)
        self.accuracy.check_hvp(V, out)
        return out
