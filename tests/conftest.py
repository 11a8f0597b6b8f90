"""Shared fixtures: random discounted LQR systems and gamma-stabilizing gains.

Systems are built here with a seeded ``torch.Generator`` (independent of
``lqrlib.systems``) so that the library tests depend only on the core.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, settings

from lqrlib import LQR, fuzz

# One torch thread per test process (and per xdist worker): with two, OpenMP
# oversubscribes the machine under load and small solves get 20x slower.
torch.set_num_threads(1)

# The book's protocols (book/protocols.py) are not part of lqrlib; the
# chapters import them as `import protocols` from book/, and so do the tests.
BOOK = Path(__file__).resolve().parents[1] / "book"
if str(BOOK) not in sys.path:
    sys.path.insert(0, str(BOOK))

from harness import shrink_to_stabilizing  # noqa: E402  (book/ is on sys.path only from here)

settings.register_profile(
    "lqrlib",
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", max_examples=300, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "lqrlib"))


def make_lqr(n, m, seed, gamma=0.9, rho=0.9, backend="structured", dtype=torch.float64):
    """A random discounted LQR with ``rho(sqrt(gamma) A) == rho``.

    ``rho < 1`` gives an open-loop gamma-stable system (``K = 0`` stabilizes),
    ``rho > 1`` an unstable one. Q, R, Sigma0 are positive definite, Sigma_w
    positive semidefinite (rank-deficient when n > 1).
    """
    g = torch.Generator().manual_seed(seed)

    def randn(*shape):
        return torch.randn(*shape, generator=g, dtype=torch.float64)

    A = randn(n, n)
    A = A * (rho / (math.sqrt(gamma) * float(torch.linalg.eigvals(A).abs().max())))
    B = randn(n, m)
    M, N, S, W = randn(n, n), randn(m, m), randn(n, n), randn(n, max(1, n - 1))
    eye_n, eye_m = torch.eye(n, dtype=torch.float64), torch.eye(m, dtype=torch.float64)

    def sym(X):
        return ((X + X.T) / 2).to(dtype)

    return LQR(
        A.to(dtype),
        B.to(dtype),
        sym(M @ M.T / n + 0.1 * eye_n),
        sym(N @ N.T / m + 0.5 * eye_m),
        sym(S @ S.T / n + 0.1 * eye_n),
        sym(W @ W.T / n),
        gamma,
        backend=backend,
    )


def make_stabilizing_gain(lqr, seed, scale=0.3, margin=0.95):
    """A gamma-stabilizing gain away from the optimum.

    ``scale * randn`` halved until ``rho(sqrt(gamma) (A - B K)) <= margin``
    when the open loop is gamma-stable (K = 0 then qualifies); otherwise
    ``K* + scale * randn`` with the perturbation halved until the same holds
    (or until halfway between rho(K*) and 1). The margin keeps finite
    differences away from the blow-up of J at the stability boundary.
    """
    g = torch.Generator().manual_seed(10_000 + seed)
    D = scale * torch.randn(lqr.m, lqr.n, generator=g, dtype=torch.float64).to(lqr.dtype)
    base = torch.zeros_like(D)
    if lqr.discounted_radius(base) > margin:
        base = lqr.optimal_gain().detach()
        margin = max(margin, (1 + lqr.discounted_radius(base)) / 2)
    return shrink_to_stabilizing(lqr, base, D, margin)



def ray_to_radius(lqr, K, D, target, hi=1.0, steps=80):
    """The largest ``t`` found by bisection with ``rho(sqrt(gamma) (A - B (K + t D))) < target``."""
    lo = 0.0
    while lqr.discounted_radius(K + hi * D) < target:
        lo, hi = hi, 2 * hi
    for _ in range(steps):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if lqr.discounted_radius(K + mid * D) < target else (lo, mid)
    return lo

@pytest.fixture
def random_lqr():
    """Factory ``random_lqr(n, m, seed, gamma, rho=0.9, backend=..., dtype=...)``."""
    return make_lqr


@pytest.fixture
def stabilizing_gain():
    """Factory ``stabilizing_gain(lqr, seed, scale=0.3)``."""
    return make_stabilizing_gain


def rel_err(a, b):
    """``|a - b| / max(|b|, tiny)`` in the Frobenius / Euclidean norm (a float)."""
    a, b = torch.as_tensor(a, dtype=torch.float64), torch.as_tensor(b, dtype=torch.float64)
    return float(torch.linalg.norm((a - b).flatten()) / max(float(torch.linalg.norm(b.flatten())), 1e-300))


# -- the rounding fuzz (lqrlib.fuzz; `make fuzz`) ---------------------------------------


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "exact(reason): the subject is exact structure (a constructor's entries, a mode exactly on "
        "the unit circle, a singular weight, a point exactly on the boundary); under the rounding "
        "fuzz the test runs unperturbed. The reason, one line, is required.",
    )


@pytest.fixture(autouse=True)
def _exact_structure_runs_unperturbed(request, monkeypatch):
    """Under LQRLIB_FUZZ_SEED, a test marked ``exact`` sees the data exactly as written."""
    marker = request.node.get_closest_marker("exact")
    if marker is None:
        return
    if not (marker.args and isinstance(marker.args[0], str) and marker.args[0].strip()):
        raise pytest.UsageError(f"{request.node.nodeid}: @pytest.mark.exact needs a one-line reason")
    monkeypatch.setattr(fuzz, "SEED", None)
