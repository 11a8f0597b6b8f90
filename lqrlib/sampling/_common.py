"""Shared pieces of the sampling estimators: the result record and input checks."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from .._validation import check_positive_float, check_positive_int
from ..errors import LQRInputError, NotStabilizingError, not_stabilizing_message
from ..lqr import LQR
from .environment import as_environment, as_generator

__all__ = [
    "Estimate",
    "as_environment",
    "as_generator",
    "check_count",
    "check_gain",
    "check_horizon",
    "env_gain",
]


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


def _is_lqr(system):
    return isinstance(system, LQR)


def check_gain(lqr, K, name="K"):
    """``K`` as an (m, n) tensor of the system, or a batch (S, m, n); every gain gamma-stabilizing (model check)."""
    batched = isinstance(K, torch.Tensor) and K.dim() == 3
    Ks = torch.stack([lqr.as_gain(k, name) for k in K]) if batched else lqr.as_gain(K, name)[None]
    for k in Ks:
        if not lqr.is_stabilizing(k):
            raise NotStabilizingError(not_stabilizing_message(name, lqr.discounted_radius(k)))
    return Ks if batched else Ks[0]


def env_gain(system, K, name="K"):
    """The environment of ``system`` and ``K`` as a tensor of shape (m, n) or (S, m, n).

    For an :class:`~lqrlib.LQR` (a simulator whose model the caller holds)
    the gain is also checked to be gamma-stabilizing, a simulator-side
    referee check; an environment reveals no model, so only the shape and
    finiteness are checked (a destabilizing gain shows in the data).
    """
    if _is_lqr(system):
        return as_environment(system), check_gain(system, K, name)
    env = as_environment(system)
    try:
        K = torch.as_tensor(K, dtype=env.dtype, device=env.device)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise LQRInputError(f"{name} must be a numeric (m, n) array, got {type(K).__name__}") from exc
    if K.dim() == 1 and K.numel() == env.m * env.n:
        K = K.reshape(env.n, env.m).mT  # vec(K) stacks columns
    if K.shape[-2:] != (env.m, env.n) or K.dim() not in (2, 3):
        raise LQRInputError(f"{name} must have shape ({env.m}, {env.n}), got {tuple(K.shape)}")
    if not bool(torch.isfinite(K).all()):
        raise LQRInputError(f"{name} contains NaN or inf entries; expected finite values")
    return env, K


def check_count(value, name):
    """A positive int (number of rollouts, directions, ...)."""
    return check_positive_int(value, name)


def check_horizon(value):
    """A positive int horizon."""
    return check_positive_int(value, "horizon")


def check_radius(radius):
    """A positive smoothing radius."""
    return check_positive_float(radius, "radius")
