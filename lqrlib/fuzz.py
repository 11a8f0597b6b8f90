"""The rounding fuzz: every system's data and every drawn start moved by a few ulps.

Another CPU, BLAS kernel or thread count changes lqrlib's results in their
last bits. A relative perturbation of the *inputs* at the level of rounding
does the same, on purpose and reproducibly, so a claim that still holds
under it does not hang on one machine's rounding.

The switch is the environment variable ``LQRLIB_FUZZ_SEED``, read here once,
at import (notebook kernels started by nbval or Jupyter Book inherit it).
Unset or empty, the fuzz is off and nothing changes, bit for bit. Set to an
integer, :class:`lqrlib.LQR` multiplies each entry of A, B, Q, R, Sigma0 and
Sigma_w by ``1 + ULPS * eps * z`` (``z`` standard normal, symmetric for the
symmetric matrices, so zeros, symmetry and sparsity stay exact), and the
start draws of the book and the tests pass their gains through
:func:`perturb` too. The draw of ``z`` depends on the seed, a tag and the
matrix itself, not on the order of construction, so a failure reproduces
alone.

``make fuzz`` runs the library tests and every notebook under three seeds.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os

import numpy as np
import torch

#: The environment variable that switches the fuzz on (an integer seed).
ENV = "LQRLIB_FUZZ_SEED"

#: Size of the relative perturbation, in units of the dtype's eps (times a standard normal).
ULPS = 4.0


def _read_seed():
    raw = os.environ.get(ENV, "").strip()
    if not raw:
        return None
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"{ENV} must be an integer seed (or unset), got {raw!r}") from None


#: The seed in force (None: the fuzz is off). Tests of exact structure set it to None for their run.
SEED = _read_seed()


def perturb(X, tag, symmetric=False):
    """``X * (1 + ULPS * eps * Z)`` under the fuzz; ``X`` itself when the fuzz is off.

    Parameters
    ----------
    X : torch.Tensor
        A floating-point matrix (or vector); returned unchanged if it is not floating.
    tag : str
        Names the role of ``X`` (``"A"``, ``"start"``, ...), so that two equal
        matrices in different roles get different perturbations.
    symmetric : bool, optional
        Draw a symmetric ``Z`` (for weights and covariances).

    Returns
    -------
    torch.Tensor
        Of the dtype and device of ``X``; autograd graphs through ``X`` are kept.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import fuzz
    >>> X = torch.eye(2, dtype=torch.float64)
    >>> with fuzz.suspended():  # off: X itself
    ...     fuzz.perturb(X, "Q", symmetric=True) is X
    True
    """
    if SEED is None or not isinstance(X, torch.Tensor) or not X.is_floating_point():
        return X
    data = X.detach().cpu().contiguous().numpy().tobytes()
    digest = hashlib.sha256(f"{SEED}:{tag}:{tuple(X.shape)}:".encode() + data).digest()
    z = np.random.default_rng(int.from_bytes(digest[:8], "little")).standard_normal(tuple(X.shape))
    if symmetric and z.ndim == 2 and z.shape[0] == z.shape[1]:
        z = (z + z.T) / math.sqrt(2)
    eps = torch.finfo(X.dtype).eps
    Z = torch.as_tensor(z, dtype=X.dtype, device=X.device)
    return X * (1 + ULPS * eps * Z)


@contextlib.contextmanager
def suspended():
    """Inside the block the fuzz is off: for a copy of a problem whose data were perturbed already.

    A problem rebuilt from another one (rounded to float32, say) is the same
    problem, not new data; perturbing it again would make the copy and its
    reference disagree.

    Examples
    --------
    >>> from lqrlib import fuzz
    >>> with fuzz.suspended():
    ...     fuzz.SEED is None
    True
    """
    global SEED
    seed, SEED = SEED, None
    try:
        yield
    finally:
        SEED = seed
