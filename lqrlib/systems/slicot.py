"""SLICOT benchmark files, read and discretized.

The SLICOT ``build`` benchmark (Los Angeles University Hospital, 48 states,
1 input) ships with the package as ``lqrlib/data/slicot_build.mat``;
:func:`slicot_building` loads it with no path (see ``lqrlib/data/README.md``
for its source and licence).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.io

from .._validation import as_float64_matrix, check_gamma, check_positive_float
from ..errors import LQRInputError
from ._common import _make_lqr, zoh
from .shear import shear_building

#: The SLICOT ``build`` benchmark file shipped with the package.
SLICOT_BUILD_FILE = Path(__file__).resolve().parents[1] / "data" / "slicot_build.mat"


def read_slicot(path):
    """Read a SLICOT benchmark ``.mat`` file (``x' = A x + B u``, ``y = C x``).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mat`` file (read with :func:`scipy.io.loadmat`).

    Returns
    -------
    A, B, C : numpy.ndarray
        Dense float64 matrices; sparse ones are densified. ``C`` is ``None``
        when the file has none.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    LQRInputError
        A ``ValueError``: if the file lacks ``'A'`` or ``'B'`` or their
        shapes do not match.
    """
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
    """SLICOT benchmark as a discrete discounted LQR.

    The continuous model of the file is discretized by :func:`zoh` at ``ts``.
    The file brings no costs or noise, so the defaults are ours:
    ``Q = I_n`` (the output weight ``C'C`` of the ``build`` benchmark has rank
    one and would need a regularizing ``eps I``; pass it as ``Q`` to use it),
    ``R = I_m``, ``Sigma_w = sigma_w I`` and ``Sigma0 = sigma0 I``.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mat`` file, e.g. SLICOT's ``build.mat`` (48 states, 1 input).
    ts : float
        Sample time in s, positive.
    gamma : float
        Discount factor in (0, 1).
    Q : array_like, shape (n, n), optional
        State weight; identity by default.
    R : array_like, shape (m, m), optional
        Input weight; identity by default.
    sigma_w, sigma0 : float
        Noise and initial-state variances (multiples of the identity),
        non-negative.

    Returns
    -------
    LQR

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    LQRInputError
        A ``ValueError``: if the file lacks ``'A'`` or ``'B'``, or an
        argument is invalid.
    """
    ts = check_positive_float(ts, "ts")
    gamma = check_gamma(gamma)
    sigma_w = check_positive_float(sigma_w, "sigma_w", allow_zero=True)
    sigma0 = check_positive_float(sigma0, "sigma0", allow_zero=True)
    A_c, B_c, _ = read_slicot(path)
    n, m = B_c.shape
    Q = np.eye(n) if Q is None else as_float64_matrix(Q, "Q", (n, n))
    R = np.eye(m) if R is None else as_float64_matrix(R, "R", (m, m))
    A_d, B_d = zoh(A_c, B_c, ts)
    return _make_lqr(A_d, B_d, Q, R, sigma0 * np.eye(n), sigma_w * np.eye(n), gamma)


def slicot_building(**kwargs):
    """The SLICOT ``build`` benchmark shipped with the package, as a discounted LQR.

    The Los Angeles University Hospital building of Antoulas, Sorensen and
    Gugercin (2001), from the benchmark collection of Chahlaoui and Van Dooren
    (2005) distributed with SLICOT (BSD licence): 48 states, 1 input, given
    in continuous time. The file is ``lqrlib/data/slicot_build.mat``; no path
    is needed.

    Parameters
    ----------
    **kwargs
        Passed to :func:`load_slicot` (``ts``, ``gamma``, ``Q``, ``R``,
        ``sigma_w``, ``sigma0``); the defaults are zero-order hold at 0.01 s,
        ``gamma = 0.99``, ``Q = I``, ``R = I``, ``Sigma_w = Sigma0 = I``.

    Returns
    -------
    LQR

    Raises
    ------
    LQRInputError
        A ``ValueError``: if an argument is invalid.
    """
    if "path" in kwargs:
        raise LQRInputError("slicot_building takes no path; use load_slicot(path) for other files")
    return load_slicot(SLICOT_BUILD_FILE, **kwargs)


def building(source="shear", **kwargs):
    """The building benchmark, from first principles or from a SLICOT file.

    Parameters
    ----------
    source : {"shear", "slicot"} or str or os.PathLike
        ``"shear"`` (default) builds :func:`shear_building`; ``"slicot"``
        loads the shipped SLICOT ``build`` benchmark (:func:`slicot_building`);
        anything else is taken as the path of a SLICOT ``.mat`` file for
        :func:`load_slicot`.
    **kwargs
        Passed to the chosen constructor.

    Returns
    -------
    LQR
    """
    if isinstance(source, str) and source == "shear":
        return shear_building(**kwargs)
    if isinstance(source, str) and source == "slicot":
        return slicot_building(**kwargs)
    if not isinstance(source, (str, os.PathLike)):
        raise LQRInputError(f'source must be "shear", "slicot" or a path to a .mat file, got {source!r}')
    return load_slicot(source, **kwargs)

