"""SLICOT benchmark files, read and discretized; the ``build`` benchmark ships with the package."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.io

from .._validation import as_float64_matrix, check_gamma, check_positive_float
from ..errors import LQRInputError
from ..lqr import LQR
from .shear import _zoh

_SLICOT_BUILD_FILE = Path(__file__).resolve().parents[1] / "data" / "slicot_build.mat"


def _read_slicot(path):
    """``(A, B, C)`` of a SLICOT ``.mat`` file (``x' = A x + B u``, ``y = C x``; ``C`` None if absent)."""
    path = Path(os.fspath(path))
    if not path.is_file():
        raise FileNotFoundError(f"SLICOT file not found: {path}")
    data = scipy.io.loadmat(path)
    for key in ("A", "B"):
        if key not in data:
            raise LQRInputError(f"SLICOT file {path} has no key {key!r}")
    A = as_float64_matrix(data["A"], "A")
    if A.shape[0] != A.shape[1]:
        raise LQRInputError(f"A must be square, got shape {A.shape}")
    B = as_float64_matrix(data["B"], "B")
    if B.shape[0] != A.shape[0]:
        raise LQRInputError(f"B must have {A.shape[0]} rows to match A, got shape {B.shape}")
    C = as_float64_matrix(data["C"], "C") if "C" in data else None
    if C is not None and C.shape[1] != A.shape[0]:
        raise LQRInputError(f"C must have {A.shape[0]} columns to match A, got shape {C.shape}")
    return A, B, C


def load_slicot(path, ts=0.01, gamma=0.99, Q=None, R=None, sigma_w=1.0, sigma0=1.0):
    """A SLICOT benchmark (``.mat`` file, continuous time) as a discrete discounted LQR.

    Zero-order hold at ``ts``. The file brings no costs or noise; ours are
    ``Q = I_n`` (the ``build`` benchmark's output weight ``C'C`` has rank one;
    pass it as ``Q`` to use it), ``R = I_m``, ``Sigma_w = sigma_w I``,
    ``Sigma0 = sigma0 I``.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mat`` file with ``A``, ``B`` (and optionally ``C``); sparse matrices are densified.
    ts, gamma : float
        Sample time in s, positive; discount factor in (0, 1).
    Q, R : array_like, shapes (n, n) and (m, m), optional
        State and input weights; identities by default.
    sigma_w, sigma0 : float
        Noise and initial-state variances (multiples of I), non-negative.

    Returns
    -------
    LQR

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist; :class:`~lqrlib.LQRInputError` for a file without ``A``, ``B`` or a bad argument.

    Examples
    --------
    >>> import lqrlib, pathlib
    >>> data = pathlib.Path(lqrlib.__file__).parent / "data"
    >>> path = data / "slicot_build.mat"
    >>> lqr = lqrlib.systems.load_slicot(path, ts=0.02)
    >>> (lqr.n, lqr.m)
    (48, 1)
    """
    ts = check_positive_float(ts, "ts")
    gamma = check_gamma(gamma)
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    A_c, B_c, _ = _read_slicot(path)
    n, m = B_c.shape
    Q = np.eye(n) if Q is None else as_float64_matrix(Q, "Q", (n, n))
    R = np.eye(m) if R is None else as_float64_matrix(R, "R", (m, m))
    A_d, B_d = _zoh(A_c, B_c, ts)
    return LQR(A_d, B_d, Q, R, sigma0 * np.eye(n), sigma_w * np.eye(n), gamma)


def slicot_building(ts=0.01, gamma=0.99, Q=None, R=None, sigma_w=1.0, sigma0=1.0):
    """The SLICOT ``build`` benchmark shipped with the package (the building the paper cites), as a discounted LQR.

    The Los Angeles University Hospital building (Antoulas, Sorensen and
    Gugercin 2001) from the benchmark collection of Chahlaoui and Van Dooren
    (2005) distributed with SLICOT (BSD licence): 48 states, 1 input,
    continuous time, in ``lqrlib/data/slicot_build.mat``. Discretized by
    :func:`load_slicot`.

    Parameters
    ----------
    ts, gamma, Q, R, sigma_w, sigma0
        As in :func:`load_slicot` (zero-order hold at 0.01 s, ``gamma = 0.99``,
        ``Q = I``, ``R = I``, ``Sigma_w = Sigma0 = I`` by default).

    Returns
    -------
    LQR

    Examples
    --------
    >>> from lqrlib import systems
    >>> lqr = systems.slicot_building()
    >>> (lqr.n, lqr.m, lqr.gamma)
    (48, 1, 0.99)
    """
    return load_slicot(_SLICOT_BUILD_FILE, ts=ts, gamma=gamma, Q=Q, R=R, sigma_w=sigma_w, sigma0=sigma0)
