"""A curvature atlas of a two-parameter policy landscape (the pendulum's).

For a system whose gain has two entries (``m * n == 2``, e.g. the inverted
pendulum, ``K = (k1, k2)``), :func:`curvature_atlas` evaluates on a grid of
``theta = vec(K) = (k1, k2)`` everything needed to draw the landscape: the
gamma-stabilizing set, the cost, the eigenvalues of the exact Hessian
``H + gamma Lambda`` (Eq 21) and of the Gauss-Newton matrix ``H`` (Eq 19),
and the undamped Newton and Gauss-Newton directions. Where the smallest
eigenvalue of the exact Hessian is negative the Newton model is a saddle,
and its direction need not descend; ``H = 2 Sigma kron G`` is positive
definite at every stabilizing gain (``Sigma > 0`` when ``Sigma_eff > 0``).

Every quantity comes from :meth:`lqrlib.LQR.at`, the same closed forms the
optimizers use, and every cell is marked by lqrlib's one stability decision
(:func:`lqrlib.linalg.gamma_stability`); a 200 x 120 grid over the pendulum
takes a few seconds on one core. This is the book's figure tool (``book/``),
not part of lqrlib.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lqrlib import LQR, FullGain
from lqrlib._validation import as_tensor, check_finite
from lqrlib.errors import LQRInputError, NotStabilizingError
from oracle import collect_ill_conditioned

__all__ = ["CurvatureAtlas", "curvature_atlas"]


@dataclass(frozen=True)
class CurvatureAtlas:
    """The policy landscape on a grid (see :func:`curvature_atlas`).

    Grid arrays have shape ``(len(k2), len(k1))`` (row ``i`` is ``k2[i]``,
    column ``j`` is ``k1[j]``, as ``matplotlib.pcolormesh(k1, k2, Z)``
    expects); vector fields have a trailing axis of length 2 holding
    ``vec`` components ``(d k1, d k2)``. Entries at gains that are not
    gamma-stabilizing are NaN, and ``stabilizing`` says which they are.

    Attributes
    ----------
    k1, k2 : numpy.ndarray
        The grid axes, ``theta = vec(K) = (k1, k2)``.
    discounted_radius : numpy.ndarray
        ``rho(sqrt(gamma) (A - B K))`` at every grid point.
    stabilizing : numpy.ndarray of bool
        Where the gain is gamma-stabilizing (``discounted_radius < 1 - 4 n eps``,
        :func:`lqrlib.linalg.gamma_stability`).
    cost : numpy.ndarray
        ``J(K)``.
    hessian_eigenvalues : numpy.ndarray, shape (len(k2), len(k1), 2)
        Eigenvalues of the exact Hessian ``H + gamma Lambda``, ascending.
    gauss_newton_eigenvalues : numpy.ndarray, shape (len(k2), len(k1), 2)
        Eigenvalues of the Gauss-Newton matrix ``H = 2 Sigma kron G``, ascending.
    grad : numpy.ndarray, shape (len(k2), len(k1), 2)
        ``grad J`` (Eq 16).
    newton : numpy.ndarray, shape (len(k2), len(k1), 2)
        The undamped Newton direction ``-(H + gamma Lambda)^{-1} grad J``
        (NaN also where the exact Hessian is singular).
    gauss_newton : numpy.ndarray, shape (len(k2), len(k1), 2)
        The Gauss-Newton direction ``-H^{-1} grad J = vec(-G^{-1} E)``.
    ill_conditioned : numpy.ndarray of bool
        Stabilizing points where the Stein solves warned
        (:class:`lqrlib.IllConditionedWarning`: the closed loop is so close to
        the edge of the set that the values may carry a larger relative
        error). The atlas collects these warnings here instead of emitting
        one per grid point.
    """

    k1: np.ndarray
    k2: np.ndarray
    discounted_radius: np.ndarray
    stabilizing: np.ndarray
    cost: np.ndarray
    hessian_eigenvalues: np.ndarray
    gauss_newton_eigenvalues: np.ndarray
    grad: np.ndarray
    newton: np.ndarray
    gauss_newton: np.ndarray
    ill_conditioned: np.ndarray

    @property
    def min_eigenvalue(self):
        """Smallest eigenvalue of the exact Hessian (NaN outside the set)."""
        return self.hessian_eigenvalues[..., 0]

    @property
    def indefinite(self):
        """Stabilizing grid points where the exact Hessian has a negative eigenvalue."""
        with np.errstate(invalid="ignore"):
            return self.stabilizing & (self.min_eigenvalue < 0)

    @property
    def newton_ascent(self):
        """Stabilizing grid points where the undamped Newton direction increases J.

        ``<grad J, d_N> = -g' (H + gamma Lambda)^{-1} g > 0`` is possible only
        where the exact Hessian is indefinite.
        """
        with np.errstate(invalid="ignore"):
            return self.stabilizing & (np.sum(self.grad * self.newton, axis=-1) > 0)

    @property
    def gains(self):
        """The grid's gains as an array ``(len(k2), len(k1), 2)`` of ``vec(K)``."""
        K1, K2 = np.meshgrid(self.k1, self.k2)
        return np.stack([K1, K2], axis=-1)


def _axis(x, name):
    arr = as_tensor(x, name, torch.float64, torch.device("cpu"))
    if arr.dim() != 1 or arr.numel() < 1:
        raise LQRInputError(f"{name} must be a non-empty 1-D array of grid values, got shape {tuple(arr.shape)}")
    check_finite(arr, name)
    if arr.numel() > 1 and not bool((arr[1:] > arr[:-1]).all()):
        raise LQRInputError(f"{name} must be strictly increasing")
    return arr.numpy()


def _policy_class(lqr, policy):
    """``(gain, point, gn_direction)`` of :func:`curvature_atlas` for a two-parameter class, in ``theta``."""
    policy.check(lqr)
    if policy.p != 2:
        raise LQRInputError(f"the atlas needs a class with two parameters, got p = {policy.p}")

    def point(theta):
        pt = policy.at(lqr, theta)
        return pt, pt.point

    def gn_direction(pt):
        return pt.gauss_newton_direction()

    return policy.gain, point, gn_direction


def curvature_atlas(lqr, k1, k2, policy=None):
    """Cost, curvature and Newton / Gauss-Newton directions on a grid of two parameters.

    The book's one gain grid: the full gain of a system with two gain entries
    (``policy=None``), or a two-parameter policy class ``K(theta)``
    (:class:`lqrlib.LinearPolicy` with ``p == 2``), in ``theta``.

    Parameters
    ----------
    lqr : LQR
        The system; with ``policy=None`` its gain has two entries (``lqr.m * lqr.n == 2``).
    k1, k2 : array_like, 1-D
        Strictly increasing grid values of ``theta = (k1, k2)``: ``vec(K)``
        for the full gain (for the pendulum, ``K = [[k1, k2]]``), the class's
        parameters otherwise.
    policy : LinearPolicy, optional
        A two-parameter class; derivatives are then in ``theta``.

    Returns
    -------
    CurvatureAtlas
        Arrays of shape ``(len(k2), len(k1))`` (and ``(..., 2)`` for
        eigenvalues and directions), NaN at gains that are not
        gamma-stabilizing (see ``CurvatureAtlas.stabilizing``).

    Raises
    ------
    LQRInputError
        If ``lqr`` is not an :class:`~lqrlib.LQR` with ``m * n == 2`` (or the
        class has ``p != 2``), or ``k1``/``k2`` are not finite, strictly
        increasing 1-D arrays.

    Notes
    -----
    One batched eigenvalue computation gives the radii; every cell inside
    the set or within 1e-6 of its boundary is then judged by
    :meth:`lqrlib.LQR.at` (or :meth:`lqrlib.LinearPolicy.at`),
    whose stability decision (:func:`lqrlib.linalg.gamma_stability`) marks
    the cell, so ``stabilizing`` is ``discounted_radius < 1 - 4 n eps`` cell by cell;
    stabilizing points are evaluated there (the closed forms of Eqs 8, 16,
    18, 19, 21-23), and the eigenvalues and Newton solves are batched at the
    end.
    """
    if not isinstance(lqr, LQR):
        raise LQRInputError(f"lqr must be an lqrlib.LQR, got {type(lqr).__name__}")
    if policy is None and lqr.m * lqr.n != 2:
        raise LQRInputError(f"the atlas needs a gain with two entries (m * n == 2), got m = {lqr.m}, n = {lqr.n}")
    gain, point, gn_direction = _policy_class(lqr, FullGain(lqr.m, lqr.n) if policy is None else policy)
    k1, k2 = _axis(k1, "k1"), _axis(k2, "k2")
    shape = (k2.size, k1.size)
    K1, K2 = np.meshgrid(k1, k2)
    theta = torch.as_tensor(np.stack([K1.ravel(), K2.ravel()], axis=1), dtype=lqr.dtype, device=lqr.device)
    # one batched eigenvalue computation for the radii; a cell within 1e-6 of the boundary or inside
    # is then judged by the point itself (lqrlib's one decision, lqrlib.linalg.gamma_stability), and
    # a cell further out is unstable by any computation: no eigenvalue of these loops errs by 1e-6
    Acl = lqr.A - lqr.B @ torch.stack([gain(t) for t in theta])
    rho = (lqr.gamma**0.5 * torch.linalg.eigvals(Acl).abs().amax(-1)).cpu().numpy()

    idx, costs, hess, gn, grads, gn_dirs, ill = [], [], [], [], [], [], []
    for i in np.flatnonzero(rho < 1 + 1e-6):
        try:
            pt, full_point = point(theta[i])
        except NotStabilizingError:
            rho[i] = lqr.discounted_radius(gain(theta[i]))  # the radius the decision saw
            continue
        rho[i] = full_point.discounted_radius
        with collect_ill_conditioned() as flagged:
            values = (float(pt.cost), pt.hessian, pt.gauss_newton, pt.grad, gn_direction(pt))
        idx.append(i)
        ill.append(bool(flagged))
        for store, v in zip((costs, hess, gn, grads, gn_dirs), values):
            store.append(v)
    stab = np.zeros(K1.size, dtype=bool)
    stab[idx] = True
    ill_mask = np.zeros(K1.size, dtype=bool)
    ill_mask[idx] = ill

    def full(last=None):
        return np.full((K1.size,) if last is None else (K1.size, last), np.nan)

    cost, eig_h, eig_gn, grad, newton, gauss = full(), full(2), full(2), full(2), full(2), full(2)
    if idx:
        Hs, GNs, gs = torch.stack(hess), torch.stack(gn), torch.stack(grads)
        eig_h[idx] = torch.linalg.eigvalsh(Hs).cpu().numpy()
        eig_gn[idx] = torch.linalg.eigvalsh(GNs).cpu().numpy()
        grad[idx] = gs.cpu().numpy()
        gauss[idx] = torch.stack(gn_dirs).cpu().numpy()
        d, info = torch.linalg.solve_ex(Hs, -gs.unsqueeze(-1))
        d = d.squeeze(-1).cpu().numpy()
        d[info.cpu().numpy() != 0] = np.nan
        newton[idx] = d
        cost[idx] = costs

    def grid(a):
        return a.reshape(shape + a.shape[1:])

    return CurvatureAtlas(
        k1=k1,
        k2=k2,
        discounted_radius=grid(rho),
        stabilizing=grid(stab),
        cost=grid(cost),
        hessian_eigenvalues=grid(eig_h),
        gauss_newton_eigenvalues=grid(eig_gn),
        grad=grid(grad),
        newton=grid(newton),
        gauss_newton=grid(gauss),
        ill_conditioned=grid(ill_mask),
    )
