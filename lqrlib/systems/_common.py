"""Shared helpers of the system constructors: input checks and zero-order hold."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import torch

from .._validation import as_float64_matrix, check_positive_float
from ..errors import LQRInputError
from ..lqr import LQR


def _per_story(name, value, n_stories):
    """Broadcast a scalar, or check a sequence, to ``n_stories`` positive values."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(n_stories, float(array))
    if array.shape != (n_stories,):
        raise LQRInputError(
            f"{name} must be a scalar or have length n_stories={n_stories}, "
            f"got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise LQRInputError(f"{name} must be finite and positive, got {array}")
    return array


def _make_lqr(A, B, Q, R, Sigma0, Sigma_w, gamma):
    return LQR(A, B, Q, R, Sigma0, Sigma_w, gamma)


def zoh(A_c, B_c, ts):
    """Zero-order-hold discretization of ``x' = A_c x + B_c u``.

    With the input held constant over each sample of length ``ts``,

    .. math::

        A_d = e^{A_c t_s}, \\qquad
        B_d = \\int_0^{t_s} e^{A_c s} \\, ds \\; B_c,

    both read off one matrix exponential,
    ``expm([[A_c, B_c], [0, 0]] * ts) = [[A_d, B_d], [0, I]]``, which needs no
    inverse of ``A_c`` (it may be singular).

    Parameters
    ----------
    A_c : array_like or torch.Tensor, shape (n, n)
        Continuous-time state matrix.
    B_c : array_like or torch.Tensor, shape (n, m)
        Continuous-time input matrix.
    ts : float
        Sample time, positive and finite.

    Returns
    -------
    A_d, B_d : numpy.ndarray or torch.Tensor
        Discrete matrices, float64, of shapes (n, n) and (n, m). Torch tensors
        when ``A_c`` is a tensor, numpy arrays otherwise.

    Raises
    ------
    LQRInputError
        A ``ValueError``: if ``A_c`` is not square, ``B_c`` does not have
        ``n`` rows, or ``ts`` is not positive and finite.
    """
    ts = check_positive_float(ts, "ts")
    as_torch = isinstance(A_c, torch.Tensor)
    A = as_float64_matrix(A_c.detach().cpu().numpy() if as_torch else A_c, "A_c")
    if A.shape[0] != A.shape[1]:
        raise LQRInputError(f"A_c must be square, got shape {A.shape}")
    n = A.shape[0]
    B_np = B_c.detach().cpu().numpy() if isinstance(B_c, torch.Tensor) else B_c
    B = as_float64_matrix(B_np, "B_c")
    if B.shape[0] != n:
        raise LQRInputError(f"B_c must have n={n} rows to match A_c, got shape {B.shape}")
    m = B.shape[1]

    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    phi = scipy.linalg.expm(augmented * ts)
    A_d, B_d = phi[:n, :n], phi[:n, n:]
    if as_torch:
        return torch.from_numpy(A_d.copy()), torch.from_numpy(B_d.copy())
    return A_d, B_d


