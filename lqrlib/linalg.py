"""vec/unvec, the commutation matrix, lqrlib's one stability decision, and Stein solves.

``vec`` stacks the **columns** (the paper's convention): ``K[i, j]`` of an
``(m, n)`` gain sits at ``theta[i + j*m]`` and ``vec(A X B) = (B' kron A) vec(X)``.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import warnings

import numpy as np
import scipy.linalg
import torch

from ._validation import check_positive_int, check_stein_operator
from .errors import IllConditionedWarning, LQRInputError, NotStabilizingError

__all__ = ["vec", "unvec", "commutation", "gamma_stability", "SteinSolver", "solve_stein"]


def vec(X):
    """Stack the columns of ``X`` (shape ``(..., m, n)``) into ``(..., m*n)``.

    Parameters
    ----------
    X : torch.Tensor
        A matrix, or a batch of matrices in the last two dimensions.

    Examples
    --------
    >>> import torch
    >>> vec(torch.tensor([[1, 2], [3, 4]]))
    tensor([1, 3, 2, 4])
    """
    X = torch.as_tensor(X)
    if X.dim() < 2:
        raise LQRInputError(f"X must have at least 2 dimensions, got shape {tuple(X.shape)}")
    return X.mT.reshape(*X.shape[:-2], X.shape[-1] * X.shape[-2])


def unvec(theta, m, n):
    """Inverse of :func:`vec`: turn ``(..., m*n)`` into ``(..., m, n)`` by columns.

    Parameters
    ----------
    theta : torch.Tensor
        Vector (or batch of vectors) of length ``m*n``.
    m, n : int
        Rows and columns of the result.

    Examples
    --------
    >>> import torch
    >>> unvec(torch.tensor([1, 3, 2, 4]), 2, 2)
    tensor([[1, 2],
            [3, 4]])
    """
    theta = torch.as_tensor(theta)
    if theta.dim() < 1 or theta.shape[-1] != m * n:
        raise LQRInputError(f"theta must have last dimension m*n = {m * n}, got shape {tuple(theta.shape)}")
    return theta.reshape(*theta.shape[:-1], n, m).mT.contiguous()


def kron(X, Y):
    """``X kron Y``, by broadcasting (``torch.kron`` rejects some transposed views)."""
    (p, q), (r, s) = X.shape, Y.shape
    return (X[:, None, :, None] * Y[None, :, None, :]).reshape(p * r, q * s)


def commutation(m, n, dtype=torch.float64, device=None):
    """The ``(m*n, m*n)`` permutation ``Pi_mn`` with ``Pi_mn vec(X) = vec(X')`` for ``X`` m x n.

    Parameters
    ----------
    m, n : int
        Shape of ``X``.
    dtype, device : optional
        Of the returned tensor (float64 on the CPU by default).

    Examples
    --------
    >>> import torch
    >>> X = torch.arange(6.0, dtype=torch.float64).reshape(2, 3)
    >>> bool((commutation(2, 3) @ vec(X) == vec(X.mT)).all())
    True
    """
    m, n = check_positive_int(m, "m"), check_positive_int(n, "n")
    idx = torch.arange(m * n, device=device)
    i, j = idx % m, idx // m  # vec(X)[i + j*m] = X[i, j]
    Kmn = torch.zeros(m * n, m * n, dtype=dtype, device=device)
    Kmn[j + i * n, idx] = 1  # vec(X')[j + i*n] = X[i, j]
    return Kmn


def spectral_radius(M):
    """Largest eigenvalue modulus of the square matrix ``M`` (a Python float)."""
    return float(torch.linalg.eigvals(M.detach()).abs().max())


#: lqrlib's one stability decision: ``A`` is a gamma-contraction when
#: ``rho(sqrt(gamma) A) < 1 - STABILITY_MARGIN * n * eps`` (see :func:`gamma_stability`).
STABILITY_MARGIN = 4


def stability_margin(n, dtype):
    """``STABILITY_MARGIN * n * eps``: how far below 1 a discounted radius must lie to count as stable."""
    return STABILITY_MARGIN * n * torch.finfo(dtype).eps


def discounted_radius(A, gamma):
    """``rho(sqrt(gamma) A)`` of a square matrix (a Python float), as :func:`gamma_stability` computes it."""
    return math.sqrt(gamma) * spectral_radius(A)


def gamma_stability(A, gamma):
    """lqrlib's one decision whether ``sqrt(gamma) A`` is a contraction: ``(stable, rho)``.

    ``stable`` is ``rho < 1 - STABILITY_MARGIN * n * eps``, ``rho = rho(sqrt(gamma) A)`` from
    ``torch.linalg.eigvals``; every stability question in lqrlib asks this, so a built point can
    always be evaluated. The margin ``4 n eps`` (an eigenvalue's rounding for a well-conditioned
    matrix) refuses a loop exactly on the boundary on every BLAS and CPU (none can for a nearly defective one).

    Parameters
    ----------
    A : torch.Tensor
        Square matrix ``(n, n)``, e.g. the closed loop ``A - B K``.
    gamma : float
        Discount factor.

    Examples
    --------
    A closed loop exactly on the boundary, ``sqrt(0.25) * 2 = 1``, is refused:

    >>> import torch
    >>> A = torch.tensor([[2.0]], dtype=torch.float64)
    >>> gamma_stability(A, 0.25)
    (False, 1.0)
    >>> bool(gamma_stability(0.75 * A, 0.25)[0])
    True
    """
    rho = discounted_radius(A, gamma)
    return rho < 1 - stability_margin(A.shape[-1], A.dtype), rho


def _require_contraction(A, gamma):
    """``rho(sqrt(gamma) A)``, or the one NotStabilizingError for an operator :func:`gamma_stability` refuses."""
    stable, rho = gamma_stability(A, gamma)
    if not stable:
        raise NotStabilizingError(
            f"sqrt(gamma) A is not a contraction: spectral radius {rho:.17g}, expected below "
            f"1 - {stability_margin(A.shape[0], A.dtype):.2g} (lqrlib.linalg.gamma_stability)"
        )
    return rho


def _check_stein_rhs(A, C):
    n = A.shape[0]
    if not isinstance(C, torch.Tensor) or C.dim() < 2 or tuple(C.shape[-2:]) != (n, n):
        shape = tuple(C.shape) if isinstance(C, torch.Tensor) else type(C).__name__
        raise LQRInputError(f"C must have shape (..., {n}, {n}), got {shape}")
    if not bool(torch.isfinite(C.detach()).all()):
        raise LQRInputError("C contains NaN or inf entries; expected finite values")


#: Per dtype, the relative-error bound of :class:`lqrlib.IllConditionedWarning`: lqrlib
#: warns when a value's estimated error ``ERROR_FACTOR * condition * eps`` exceeds it.
WARN_RTOL = {torch.float64: 1e-6, torch.float32: 1e-2}

#: Safety factor of that estimate; it covers the Hessian, the least accurate returned
#: quantity (measured in book/accuracy.ipynb; the cost's error is smaller).
ERROR_FACTOR = 20.0

#: Doubling's factor per unit of transient growth ``G = max_k |F_k|_F^2 / n``:
#: measured error up to ``0.5 sqrt(G) condition eps`` (margin_system, cond(U) up to
#: 3e4, margins 1e-1 to 1e-5, vs mpmath); estimate ``max(ERROR_FACTOR, GROWTH_FACTOR sqrt(G))``.
GROWTH_FACTOR = 2.0


def warn_rtol(dtype):
    """The relative-error bound of :class:`lqrlib.IllConditionedWarning` for ``dtype``."""
    return WARN_RTOL.get(dtype, 1e-2)


_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_FUNCTOOLS = os.path.abspath(functools.__file__)


def _user_stacklevel():
    """stacklevel that attributes a warning to the first caller outside lqrlib."""
    frame, level = sys._getframe(1), 1
    while frame is not None:
        path = os.path.abspath(frame.f_code.co_filename)
        if not (path.startswith(_PACKAGE_DIR + os.sep) or path == _FUNCTOOLS):  # cached_property
            break
        frame, level = frame.f_back, level + 1
    return level


def _triangular_stein(T, gamma, C):
    """Solve ``Y - gamma T Y T^H = C``, ``T`` upper triangular complex (Kitagawa 1977), ``O(n^3)``.

    Column ``j``, last first: ``(I - gamma conj(T_jj) T) y_j = c_j + gamma T sum_{l > j} y_l conj(T_jl)``.
    """
    n, Y = T.shape[-1], torch.zeros_like(C)
    eye = torch.eye(n, dtype=T.dtype, device=T.device)
    Tc = T.conj()
    for j in range(n - 1, -1, -1):
        rhs = C[..., :, j] + gamma * ((Y[..., :, j + 1:] @ Tc[j, j + 1:]) @ T.mT)  # empty sum at j = n-1
        M = eye - (gamma * Tc[j, j]) * T
        Y[..., :, j] = torch.linalg.solve_triangular(M, rhs.unsqueeze(-1), upper=True).squeeze(-1)
    return Y


class _SchurFactors:
    """Complex Schur form ``A = U T U^H`` (and the flipped one of ``A'``), computed once."""

    def __init__(self, A, gamma):
        a = A.detach().cpu().to(torch.float64).numpy()
        T, U = scipy.linalg.schur(a, output="complex")
        to = dict(dtype=torch.complex128 if A.dtype == torch.float64 else torch.complex64, device=A.device)
        self.gamma, self.real = gamma, not A.is_complex()
        self.T, self.U = torch.as_tensor(T).to(**to), torch.as_tensor(U).to(**to)
        # A' = A^H = U T^H U^H = (U J)(J T^H J)(J U^H), J the reversal: J T^H J is upper triangular
        self.T_adj, self.U_adj = (
            torch.as_tensor(np.array(x, order="C")).to(**to) for x in (T.conj().T[::-1, ::-1], U[:, ::-1])
        )

    def solve(self, C, adjoint):
        T, U = (self.T_adj, self.U_adj) if adjoint else (self.T, self.U)
        Ct = U.mH @ C.to(U.dtype) @ U
        X = U @ _triangular_stein(T, self.gamma, Ct) @ U.mH
        return X.real if self.real else X


class _SchurStein(torch.autograd.Function):
    """The Schur Stein solve; backward: ``W - gamma A' W A = G``, ``dC = W``, ``dA = gamma (W A X' + W' A X)``.

    The backward uses this same Function, so it is differentiable again (autograd Hessians).
    """

    @staticmethod
    def forward(ctx, A, C, factors, adjoint):
        with torch.no_grad():
            X = factors.solve(C, adjoint)
        ctx.factors, ctx.adjoint = factors, adjoint
        ctx.save_for_backward(A, X)
        return X

    @staticmethod
    def backward(ctx, G):
        A, X = ctx.saved_tensors
        g = ctx.factors.gamma
        W = _SchurStein.apply(A, G, ctx.factors, not ctx.adjoint)
        gA = None
        if ctx.needs_input_grad[0]:
            L, M = (X, W) if ctx.adjoint else (W, X)  # the adjoint equation swaps the roles of X and W
            gA = g * (L @ A @ M.mT + L.mT @ A @ M)
            if gA.dim() > 2:
                gA = gA.reshape(-1, *A.shape).sum(0)
        return gA, (W if ctx.needs_input_grad[1] else None), None, None


class SteinSolver:
    """Solve ``X - gamma A X A' = C`` and its adjoint: doubling, or a Schur solve.

    With ``F = sqrt(gamma) A``, ``X = sum_t F^t C F'^t``.

    * **Doubling** (default): Smith's (1968) squaring ``X <- X + F_k X F_k'``, ``F_{k+1} = F_k^2``,
      ``O(log(1 / (1 - rho)))`` steps; the powers serve all right-hand sides, and being matrix
      products it runs on any device and autograd differentiates it to any order.
    * **Schur** (fallback; squaring is not backward stable for a strongly non-normal ``F``): when a
      power has ``|F_k|_F^2 / n > eps^(-1/3)`` (1.7e5 in float64) or the powers do not decay within
      ``max_doublings``, the complex Schur form ``A = U T U^H`` (LAPACK, float64, CPU) and ``n``
      triangular solves (Kitagawa 1977), with the adjoint solve as autograd rule.

    Stability is decided once, by :func:`gamma_stability`; a built solver never refuses.

    Accuracy (:class:`lqrlib.IllConditionedWarning`'s contract): a Stein map is positive, so its
    inverse's norm induced by ``|.|_2`` is ``|T^{-1}(I)|_2``: ``|sum_t F^t F'^t|_2`` for :meth:`solve`,
    ``|sum_t F'^t F^t|_2`` for :meth:`solve_adjoint` (:meth:`conditions`; they differ for non-normal
    ``F``); :attr:`condition` is the larger (about ``1 / (1 - rho^2)`` for normal ``F``). Values built
    on the solves carry a relative error below ``error_factor * condition * eps`` (:attr:`error_factor`:
    ``ERROR_FACTOR`` on the Schur path, measured up to 14; on the doubling path it grows with the
    powers' transient growth, :data:`GROWTH_FACTOR`), and the solver warns when that exceeds
    :func:`warn_rtol` (:meth:`check_conditioning`).

    Parameters
    ----------
    A : torch.Tensor
        Square matrix ``(n, n)``.
    gamma : float
        Discount factor; ``rho(sqrt(gamma) A) < 1`` is required.
    max_doublings : int, optional
        Bound on the number of squarings (64 covers ``1 - rho`` down to 1e-17).
    algorithm : {"auto", "doubling", "schur"}, optional
        Doubling with the Schur fallback (default), doubling only (raises instead), or always Schur.
    warn : bool, optional
        Emit :class:`lqrlib.IllConditionedWarning` when the estimate exceeds the bound.
    radius : float, optional
        ``rho(sqrt(gamma) A)``, when the caller already judged ``A`` stable by
        :func:`gamma_stability` (as :class:`lqrlib.PolicyPoint` does).

    Attributes
    ----------
    path : str
        ``"doubling"`` or ``"schur"``, the algorithm in use.

    Raises
    ------
    NotStabilizingError
        If ``sqrt(gamma) A`` is not a contraction by :func:`gamma_stability`.
    LQRInputError
        With ``algorithm="doubling"``, if the powers do not decay.

    Examples
    --------
    >>> import torch
    >>> A = torch.tensor([[0.5, 1.0], [0.0, 0.5]], dtype=torch.float64)
    >>> solver = SteinSolver(A, 0.9)
    >>> C = torch.eye(2, dtype=torch.float64)
    >>> X = solver.solve(C)
    >>> float((X - 0.9 * A @ X @ A.mT - C).abs().max()) < 1e-14
    True
    >>> solver.path
    'doubling'
    """

    def __init__(self, A, gamma, max_doublings=64, algorithm="auto", warn=True, radius=None):
        gamma = check_stein_operator(A, gamma)
        if algorithm not in ("auto", "doubling", "schur"):
            raise LQRInputError(f"algorithm must be 'auto', 'doubling' or 'schur', got {algorithm!r}")
        if radius is None:
            radius = _require_contraction(A, gamma)
        self.A, self.gamma, self._radius = A, gamma, float(radius)
        self._bound = math.inf  # prod_k (1 + |F_k|_F^2) >= condition, free on the doubling path
        self._growth = 1.0  # max_k |F_k|_F^2 / n of the doubling powers
        self.powers, self._factors = None, None
        if algorithm != "schur":
            self.powers = self._doubling(A, gamma, max_doublings, torch.finfo(A.dtype).eps)
        if self.powers is None:
            if algorithm == "doubling":
                raise LQRInputError(
                    f"the doubling powers of sqrt(gamma) A did not decay in {max_doublings} doublings (spectral "
                    f"radius {self._radius:.6g}: strong transient growth); algorithm='auto' would take the Schur solve"
                )
            self._factors = _SchurFactors(A, gamma)
        self.path = "doubling" if self.powers is not None else "schur"
        if warn:
            self.check_conditioning()

    def _doubling(self, A, gamma, max_doublings, eps):
        F = math.sqrt(gamma) * A
        tol = eps / 8  # the tail after k doublings is <= |F_k|^2 |X|
        # fl(F_k F_k) errs by ~eps |F_k|^2 and the summed terms cancel: measured (book/accuracy.ipynb),
        # doubling's error outgrows ERROR_FACTOR * condition * eps once |F_k|_F^2 / n passes about
        # eps^(-1/3) (1.7e5 in float64, 2e2 in float32); the backward-stable Schur solve takes over.
        growth = eps ** (-1 / 3)
        powers, bound = [], 1.0
        for _ in range(max_doublings):
            nrm = float(torch.linalg.matrix_norm(F.detach()))
            # |F|_F^2 / n: a lower bound on |F|_2^2 that does not grow with n for normal F
            if not math.isfinite(nrm) or nrm * nrm > growth * A.shape[0]:
                return None
            self._growth = max(self._growth, nrm * nrm / A.shape[0])
            # Keep one doubling at least: the dropped tail F X F' is tiny, its second derivative is not.
            if nrm * nrm <= tol and powers:
                self._bound = bound
                return powers
            bound *= 1 + nrm * nrm
            powers.append(F)
            F = F @ F
        return None

    @property
    def discounted_radius(self):
        """``rho(sqrt(gamma) A)``, as :func:`gamma_stability` judged it."""
        return self._radius

    @functools.cached_property
    def _identity_solves(self):
        """``(T^{-1}(I), T_adj^{-1}(I))``, no graph (cached: :mod:`lqrlib.conditioning` reuses them)."""
        eye = torch.eye(self.A.shape[0], dtype=self.A.dtype, device=self.A.device)
        with torch.no_grad():
            return tuple(self._solve(eye, adjoint=a, graph=False) for a in (False, True))

    def conditions(self):
        """``(|T^{-1}|_2, |T_adj^{-1}|_2)``: the conditions of :meth:`solve` and :meth:`solve_adjoint`."""
        return tuple(float(torch.linalg.eigvalsh((W + W.mT) / 2)[-1]) for W in self._identity_solves)

    @property
    def condition(self):
        """The larger of :meth:`conditions`."""
        return max(self.conditions())

    def free_estimate(self):
        """An upper bound of :meth:`error_estimate` without a solve (doubling path; ``inf`` on Schur)."""
        return self.error_factor * self._bound * torch.finfo(self.A.dtype).eps

    def error_estimate(self):
        """Estimated relative error ``error_factor * condition * eps`` of values built on these solves."""
        return self.error_factor * self.condition * torch.finfo(self.A.dtype).eps

    @property
    def error_factor(self):
        """The path's constant: ``ERROR_FACTOR`` (Schur), ``max(ERROR_FACTOR, GROWTH_FACTOR sqrt(G))`` (doubling)."""
        if self.powers is None:
            return ERROR_FACTOR
        return max(ERROR_FACTOR, GROWTH_FACTOR * math.sqrt(self._growth))

    def check_conditioning(self):
        """Warn (:class:`lqrlib.IllConditionedWarning`) if :meth:`error_estimate` exceeds the bound
        (on the doubling path unless the free bound ``prod_k (1 + |F_k|_F^2)`` rules it out)."""
        bound = warn_rtol(self.A.dtype)
        if self.free_estimate() > bound and (est := self.error_estimate()) > bound:
            stein_warning(self.condition, est, bound, self)

    def _solve(self, C, adjoint, graph=True):
        if self.powers is not None:
            X = C
            for F in self.powers:
                X = X + (F.mT @ X @ F if adjoint else F @ X @ F.mT)
            return X
        return _SchurStein.apply(self.A, C, self._factors, adjoint) if graph else self._factors.solve(C, adjoint)

    def solve(self, C):
        """Return ``X`` with ``X - gamma A X A' = C`` (``C`` may be a batch)."""
        return self._solve(C, adjoint=False)

    def solve_adjoint(self, C):
        """Return ``X`` with ``X - gamma A' X A = C`` (``C`` may be a batch)."""
        return self._solve(C, adjoint=True)


def stein_warning(cond, est, bound, stein):
    """Emit the :class:`lqrlib.IllConditionedWarning` of Stein solves with condition ``cond``."""
    how = "doubling" if stein.powers is not None else "the Schur method"
    warnings.warn(f"ill-conditioned problem: the Stein solves of this closed loop have condition at least {cond:.3g} "
                  f"(|sum_t F^t F'^t|, F = sqrt(gamma) A, discounted radius {stein.discounted_radius:.12g}), so results"
                  f" may carry a relative error up to about {est:.2g} in {stein.A.dtype} (bound {bound:g}; solved by"
                  f" {how})", IllConditionedWarning, stacklevel=_user_stacklevel())


def solve_stein(A, C, gamma, adjoint=False, algorithm="auto"):
    """Solve the Stein equation ``X - gamma A X A' = C`` (or ``X - gamma A' X A = C``).

    Parameters
    ----------
    A : torch.Tensor
        ``(n, n)`` with ``rho(sqrt(gamma) A) < 1``.
    C : torch.Tensor
        ``(..., n, n)`` right-hand side(s).
    gamma : float
        Discount factor in (0, 1].
    adjoint : bool
        Solve the transposed equation ``X - gamma A' X A = C``.
    algorithm : {"auto", "doubling", "schur", "kronecker"}
        A :class:`SteinSolver` path, or ``"kronecker"``: the paper's literal
        ``(I - gamma A kron A) vec X = vec C``, dense of order ``n^2`` (``O(n^6)``), for checks.

    Raises
    ------
    NotStabilizingError
        If ``sqrt(gamma) A`` is not a contraction by :func:`gamma_stability`.

    Examples
    --------
    >>> import torch
    >>> A = torch.tensor([[0.5, 1.0], [0.0, 0.5]], dtype=torch.float64)
    >>> C = torch.eye(2, dtype=torch.float64)
    >>> X = solve_stein(A, C, 0.9)
    >>> X_kron = solve_stein(A, C, 0.9, algorithm="kronecker")
    >>> bool(torch.allclose(X, X_kron))
    True
    """
    if algorithm != "kronecker":
        solver = SteinSolver(A, gamma, algorithm=algorithm)  # checks A, gamma and algorithm
        _check_stein_rhs(A, C)
        return solver.solve_adjoint(C) if adjoint else solver.solve(C)
    gamma = check_stein_operator(A, gamma)
    _check_stein_rhs(A, C)
    _require_contraction(A, gamma)
    n = A.shape[-1]
    At = A.mT if adjoint else A
    T = torch.eye(n * n, dtype=A.dtype, device=A.device) - gamma * kron(At, At)
    return unvec(torch.linalg.solve(T, vec(C).unsqueeze(-1)).squeeze(-1), n, n)
