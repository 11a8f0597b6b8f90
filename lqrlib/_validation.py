"""Input conversion and validation: each failure names the argument and what was expected (no silent NaN)."""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
import scipy.sparse
import torch

from .errors import LQRInputError

# Relative tolerance for "symmetric": loose enough for M @ M.T / n, tight enough to catch a real error.
SYM_RTOL = 1e-10


def infer_dtype_device(*args):
    """Dtype and device of the first floating tensor among ``args``, else ``(torch.float64, cpu)``."""
    for a in args:
        if isinstance(a, torch.Tensor) and a.is_floating_point():
            check_dtype(a.dtype)
            return a.dtype, a.device
    return torch.float64, torch.device("cpu")


#: Floating dtypes lqrlib computes in. Half precisions lack kernels (eigvals, solves) and
#: cannot meet any accuracy bound of :mod:`lqrlib.linalg`.
SUPPORTED_DTYPES = (torch.float64, torch.float32)


def check_dtype(dtype, name="the inputs"):
    """Raise unless ``dtype`` is float64 or float32."""
    if dtype not in SUPPORTED_DTYPES:
        raise LQRInputError(f"{name} have dtype {dtype}, which lqrlib does not support; expected torch.float64 "
                            "(the default) or torch.float32 (convert with .double() or .float())")
    return dtype


def as_tensor(x, name, dtype, device):
    """Convert ``x`` (array-like or tensor) to a tensor of ``dtype`` on ``device``."""
    if isinstance(x, torch.Tensor):
        if x.is_complex():
            raise LQRInputError(f"{name} must be real, got a complex tensor")
        return x.to(dtype=dtype, device=device)
    try:
        arr = np.asarray(x)
    except Exception as exc:  # pragma: no cover - numpy's own message is kept
        raise LQRInputError(f"{name} must be array-like, got {type(x).__name__}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise LQRInputError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise LQRInputError(f"{name} must be real, got a complex array")
    return torch.as_tensor(arr.astype(np.float64), dtype=dtype, device=device)


def check_finite(t, name):
    """Raise if ``t`` holds NaN or inf."""
    if not bool(torch.isfinite(t).all()):
        raise LQRInputError(f"{name} contains NaN or inf entries; expected finite values")


def check_shape(t, name, shape):
    """Raise unless ``t.shape == shape``; ``shape`` entries may be None (any)."""
    ok = t.dim() == len(shape) and all(s is None or s == d for s, d in zip(shape, t.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise LQRInputError(f"{name} must have shape {want}, got {tuple(t.shape)}")


def _rtol(rtol, t):
    """``rtol``, raised to ``100 eps`` for dtypes (float32) where it is below rounding."""
    return max(rtol, 100 * torch.finfo(t.dtype).eps)


def _own_scale(t):
    """``max |t_ij|``: tolerances are relative to the matrix's own size, whatever it is (issue 16, case 6)."""
    return float(t.abs().max()) if t.numel() else 0.0


def _equilibrated_min_eig(t):
    """Smallest eigenvalue of ``D t D``, ``D = diag(|t_ii|)^(-1/2)``: definiteness without a scale.

    A negative ``t_ii`` becomes ``-1`` (indefinite, exactly); an exact zero is scaled as
    ``eps^2 max |t_ii|``, so a coupling of it shows as a large negative eigenvalue. ``D t D`` has
    the inertia of ``t`` (Sylvester) and, if PSD, entries ``<= 1``, so it is judged against rounding
    (``100 n eps``) whatever the scaling of ``t`` (e.g. ``diag(1e12, 1e-12)``).
    """
    d = torch.diagonal(t).abs()
    dmax = float(d.max())
    if dmax == 0:
        return -_own_scale(t)  # zero diagonal: PSD only if t == 0 (then 0)
    # only an exact zero is replaced: a tiny positive entry is a unit, not a zero (u = 2^-60 u~)
    r = torch.rsqrt(torch.where(d > 0, d, torch.finfo(t.dtype).eps ** 2 * dmax))
    return float(torch.linalg.eigvalsh(r[:, None] * t * r[None, :]).min())


def check_symmetric(t, name):
    """Raise unless ``t`` is symmetric to a relative tolerance; return (t + t')/2."""
    asym = float((t - t.T).abs().max()) if t.numel() else 0.0
    if asym > _rtol(SYM_RTOL, t) * _own_scale(t):
        raise LQRInputError(f"{name} must be symmetric; max |{name} - {name}'| = {asym:.3g}")
    return (t + t.T) / 2


def check_psd(t, name, strict=False):
    """Raise unless symmetric ``t`` is positive semidefinite (definite if ``strict``)."""
    if not t.numel():
        return
    lam_min = float(torch.linalg.eigvalsh(t).min())
    lam_eq = _equilibrated_min_eig(t)  # scale-free (issue 16, case 6)
    tol = 100 * t.shape[0] * torch.finfo(t.dtype).eps
    if (lam_eq <= tol) if strict else (lam_eq < -tol):
        what, want = ("definite", f"> {tol:.2g}") if strict else ("semidefinite", f">= -{tol:.2g}")
        raise LQRInputError(f"{name} must be positive {what}; its smallest eigenvalue is {lam_min:.3g} "
                            f"({lam_eq:.3g} after scaling its diagonal to one, expected {want})")


def check_gamma(gamma):
    """Return ``gamma`` as a float in the open interval (0, 1) or raise."""
    if isinstance(gamma, torch.Tensor):
        if gamma.requires_grad:
            raise LQRInputError("gamma must not require grad: lqrlib treats the discount factor as a constant and "
                                "does not differentiate with respect to it; pass float(gamma) (or gamma.detach()) "
                                "to evaluate at a fixed gamma")
        if gamma.numel() != 1:
            raise LQRInputError(f"gamma must be a scalar in (0, 1), got shape {tuple(gamma.shape)}")
        gamma = gamma.item()
    if isinstance(gamma, bool) or not isinstance(gamma, Real):
        raise LQRInputError(f"gamma must be a real number in (0, 1), got {gamma!r}")
    gamma = float(gamma)
    if not math.isfinite(gamma) or not 0.0 < gamma < 1.0:
        raise LQRInputError(f"gamma must lie in the open interval (0, 1), got {gamma}"
                            + ("; with additive noise and gamma = 1 the cost diverges" if gamma >= 1 else ""))
    return gamma


def check_stein_operator(A, gamma):
    """Check ``X - gamma A X A'``: ``A`` a finite square tensor, ``gamma`` in (0, 1) (returned as a float)."""
    if not isinstance(A, torch.Tensor) or A.dim() != 2 or A.shape[0] != A.shape[1]:
        shape = tuple(A.shape) if isinstance(A, torch.Tensor) else type(A).__name__
        raise LQRInputError(f"A must be a square 2-D tensor, got {shape}")
    if not bool(torch.isfinite(A.detach()).all()):
        raise LQRInputError("A contains NaN or inf entries; expected finite values")
    return check_gamma(gamma)


def as_float64_matrix(value, name, shape=None):
    """``value`` (array_like or scipy.sparse) as a finite 2-D float64 numpy array, of ``shape`` if given."""
    if scipy.sparse.issparse(value):
        value = value.toarray()
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2:
        raise LQRInputError(f"{name} must be a 2-D matrix, got shape {array.shape}")
    if shape is not None and array.shape != tuple(shape):
        raise LQRInputError(f"{name} must have shape {tuple(shape)}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise LQRInputError(f"{name} must have finite entries")
    return array


def check_real(value, name):
    """Return ``value`` as a finite float or raise."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise LQRInputError(f"{name} must be a finite real number, got {value!r}")
    return float(value)


def check_positive_int(value, name, minimum=1):
    """Return ``value`` as an int >= ``minimum`` or raise (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        want = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise LQRInputError(f"{name} must be {want}, got {value!r}")
    return int(value)


def check_positive_float(value, name, allow_zero=False):
    """Return ``value`` as a finite float > 0 (>= 0 if ``allow_zero``) or raise."""
    value_f = check_real(value, name)
    if value_f < 0 or (value_f == 0 and not allow_zero):
        want = "non-negative" if allow_zero else "positive"
        raise LQRInputError(f"{name} must be {want}, got {value!r}")
    return value_f
