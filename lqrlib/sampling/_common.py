"""Shared pieces of the sampling estimators: the result record and input checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Integral

import torch

from .._validation import check_positive_float, check_positive_int
from ..errors import LQRInputError, NotStabilizingError

__all__ = ["Estimate", "as_generator", "check_gain", "check_count", "check_horizon", "check_noise"]

NOISES = ("gaussian", "student-t")


@dataclass(frozen=True)
class Estimate:
    """An estimate with the samples it used.

    Attributes
    ----------
    value : torch.Tensor
        The estimate (its shape is the estimated quantity's).
    rollouts : int
        Number of trajectories simulated.
    transitions : int
        Number of state transitions ``x_t -> x_{t+1}`` simulated (rollouts
        times horizon).
    extra : dict
        Named by-products (e.g. the Q-function's ``G`` and ``E``).
    """

    value: torch.Tensor
    rollouts: int
    transitions: int
    extra: dict = field(default_factory=dict)


def as_generator(generator, device):
    """A ``torch.Generator`` on ``device``: ``generator`` itself, or a new one seeded with the int ``generator``."""
    if isinstance(generator, torch.Generator):
        if torch.device(generator.device).type != torch.device(device).type:
            raise LQRInputError(
                f"generator lives on {generator.device}, expected the system's device {device}"
            )
        return generator
    if isinstance(generator, Integral) and not isinstance(generator, bool):
        return torch.Generator(device=device).manual_seed(int(generator))
    raise LQRInputError(f"generator must be a torch.Generator or an int seed, got {generator!r}")


def check_gain(lqr, K, name="K"):
    """``K`` as an (m, n) tensor of the system, or a batch (S, m, n); every gain gamma-stabilizing."""
    if isinstance(K, torch.Tensor) and K.dim() == 3:
        Ks = torch.stack([lqr.as_gain(k, name) for k in K])
    else:
        Ks = lqr.as_gain(K, name)[None]
    for k in Ks:
        rho = lqr.discounted_radius(k)
        if not rho < 1:
            raise NotStabilizingError(
                f"{name} is not gamma-stabilizing: rho(sqrt(gamma) (A - B K)) = {rho:.6g}, expected < 1"
            )
    return Ks if (isinstance(K, torch.Tensor) and K.dim() == 3) else Ks[0]


def check_count(value, name):
    """A positive int (number of rollouts, directions, ...)."""
    return check_positive_int(value, name)


def check_horizon(value):
    """A positive int horizon."""
    return check_positive_int(value, "horizon")


def check_noise(noise, dof):
    """Validate the noise law: ``"gaussian"`` or ``"student-t"`` with an integer ``dof > 2``."""
    if noise not in NOISES:
        raise LQRInputError(f"noise must be one of {NOISES}, got {noise!r}")
    if noise == "student-t":
        dof = check_positive_int(dof, "dof", minimum=3)
    return noise, dof


def check_radius(radius):
    """A positive smoothing radius."""
    return check_positive_float(radius, "radius")
