"""What a learner may see of a system: an environment that produces transitions.

Every estimator of :mod:`lqrlib.sampling` takes the system as an
*environment*, an object with

* ``n``, ``m``: the state and input dimensions;
* ``gamma``: the discount of the task (part of the objective, not of the model);
* ``dtype``, ``device``: of the tensors it returns;
* ``reset(batch, generator)``: start ``batch`` trajectories, return their
  initial states, shape ``(batch, n)``;
* ``step(u)``: apply the inputs ``u`` (``(batch, m)``) to the current states,
  return ``(x_next, c)``: the next states ``(batch, n)`` and the stage costs
  ``c = x'Qx + u'Ru`` of the states and inputs just applied, shape ``(batch,)``.

That is all: no ``A``, ``B``, noise covariances or cost matrices. A real plant
offers exactly this. :class:`LQRSimulator` is the one implementation used in
the book; it simulates an :class:`~lqrlib.LQR` and keeps the model private.
It has one capability that a real plant lacks, named as such: *common random
numbers*, ``reset(batch, generator, replicas=k)`` replays the same initial
states and noise sequences in ``k`` blocks of ``batch`` trajectories (used by
the simulator-only option of :func:`~lqrlib.sampling.zeroth_order_gradient`).

The noise law is one object, :class:`Noise`.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral

import torch

from .._validation import check_positive_int
from ..errors import LQRInputError
from ..lqr import LQR

__all__ = ["GAUSSIAN", "LQRSimulator", "Noise", "as_environment"]

LAWS = ("gaussian", "student-t")


@dataclass(frozen=True)
class Noise:
    """The law of the initial state and of the process noise, scaled to the system's covariances.

    Attributes
    ----------
    law : {"gaussian", "student-t"}
        ``"gaussian"``: standard normal. ``"student-t"``: multivariate
        Student-t, ``z / sqrt(chi2_dof / dof)`` with one chi-square per vector,
        scaled by ``sqrt((dof - 2) / dof)`` so its covariance is the identity
        (heavy tails, same second moments).
    dof : int
        Degrees of freedom of the Student-t law, at least 3 (ignored for ``"gaussian"``).
    """

    law: str = "gaussian"
    dof: int = 5

    def __post_init__(self):
        if self.law not in LAWS:
            raise LQRInputError(f"noise must be one of {LAWS}, got {self.law!r}")
        if self.law == "student-t":
            check_positive_int(self.dof, "dof", minimum=3)

    def draw(self, shape, generator, dtype, device):
        """Standardized draws of ``shape`` (last axis the vector): identity covariance."""
        z = torch.randn(shape, generator=generator, dtype=dtype, device=device)
        if self.law == "gaussian":
            return z
        g = torch.randn(tuple(shape[:-1]) + (self.dof,), generator=generator, dtype=dtype, device=device)
        chi2 = (g * g).sum(-1, keepdim=True)
        return z * torch.sqrt((self.dof - 2) / chi2)


GAUSSIAN = Noise()


def as_noise(noise):
    """A :class:`Noise` from a Noise or a law name (``"student-t"`` gets 5 degrees of freedom)."""
    if isinstance(noise, Noise):
        return noise
    if isinstance(noise, str):
        return Noise(noise)
    raise LQRInputError(f"noise must be a Noise or one of {LAWS}, got {noise!r}")


def _factor(S):
    """A square-root factor of PSD ``S``: the vector of square roots when diagonal, else ``S^{1/2}``."""
    if bool((S == torch.diag(torch.diagonal(S))).all()):
        return torch.diagonal(S).clamp(min=0).sqrt()
    lam, U = torch.linalg.eigh(S)
    return (U * lam.clamp(min=0).sqrt()) @ U.mT


def _apply(z, L):
    return z * L if L.dim() == 1 else z @ L


class LQRSimulator:
    """A simulated linear system ``x' = A x + B u + w`` seen only through transitions.

    Parameters
    ----------
    lqr : LQR
        The system to simulate. It is kept private: the simulator exposes only
        the environment interface (see the module docstring).
    noise : Noise or str
        Law of ``x0 ~ Sigma0^{1/2} z`` and ``w ~ Sigma_w^{1/2} z``.
    x0 : array_like, optional
        A fixed initial state (every trajectory starts there) instead of
        drawing it from ``Sigma0`` (Recht's setting).
    gamma : float, optional
        The task's discount, default ``lqr.gamma`` (1 for an undiscounted
        finite-horizon task).
    """

    def __init__(self, lqr, noise=GAUSSIAN, x0=None, gamma=None):
        self.__A, self.__B = lqr.A, lqr.B
        self.__Q, self.__R = lqr.Q, lqr.R
        self.__L0 = _factor(lqr.Sigma0)
        self.__Lw = _factor(lqr.Sigma_w)
        self.__x0 = None if x0 is None else torch.as_tensor(x0, dtype=lqr.dtype, device=lqr.device).reshape(-1)
        self.__noise = as_noise(noise)
        self.n, self.m = lqr.n, lqr.m
        self.gamma = lqr.gamma if gamma is None else float(gamma)
        self.dtype, self.device = lqr.dtype, lqr.device
        self.__x = None
        self.__gen = None
        self.__replicas = 1

    def __repr__(self):
        return f"LQRSimulator(n={self.n}, m={self.m}, gamma={self.gamma}, noise={self.__noise})"

    def reset(self, batch, generator, replicas=1):
        """Start ``replicas * batch`` trajectories; return their initial states ``(replicas * batch, n)``.

        ``replicas > 1`` is the simulator-only *common random numbers*
        option: block ``k`` of ``batch`` trajectories replays the initial
        states and the noise sequence of block 0.
        """
        batch = check_positive_int(batch, "batch")
        replicas = check_positive_int(replicas, "replicas")
        if not isinstance(generator, torch.Generator):
            raise LQRInputError(f"generator must be a torch.Generator, got {generator!r}")
        self.__gen, self.__replicas, self.__batch = generator, replicas, batch
        if self.__x0 is None:
            x = _apply(self.__noise.draw((batch, self.n), generator, self.dtype, self.device), self.__L0)
        else:
            x = self.__x0.expand(batch, -1).clone()
        self.__x = x.repeat(replicas, 1) if replicas > 1 else x
        return self.__x

    def step(self, u):
        """Apply ``u`` (``(batch, m)``); return ``(x_next, c)`` with ``c = x'Qx + u'Ru`` of this step."""
        if self.__x is None:
            raise LQRInputError("step called before reset")
        x = self.__x
        if u.shape != (x.shape[0], self.m):
            raise LQRInputError(f"u must have shape ({x.shape[0]}, {self.m}), got {tuple(u.shape)}")
        c = ((x @ self.__Q) * x).sum(-1) + ((u @ self.__R) * u).sum(-1)
        w = _apply(self.__noise.draw((self.__batch, self.n), self.__gen, self.dtype, self.device), self.__Lw)
        if self.__replicas > 1:
            w = w.repeat(self.__replicas, 1)
        self.__x = torch.addmm(w, x, self.__A.mT) + u @ self.__B.mT
        return self.__x, c


def as_environment(system, noise=None):
    """The environment of ``system``: itself if it has ``reset`` and ``step``, an :class:`LQRSimulator` of an LQR."""
    if isinstance(system, LQR):
        return LQRSimulator(system, GAUSSIAN if noise is None else noise)
    if noise is not None:
        raise LQRInputError("noise is a property of the environment: pass it to LQRSimulator")
    for attr in ("reset", "step", "n", "m", "gamma"):
        try:
            getattr(system, attr)
        except AttributeError as exc:
            raise LQRInputError(
                f"system must be an LQR or an environment with reset, step, n, m and gamma; lacks {attr!r}"
            ) from exc
    return system


def as_generator(generator, device):
    """A ``torch.Generator`` on ``device``: ``generator`` itself, or a new one seeded with the int ``generator``."""
    if isinstance(generator, torch.Generator):
        if torch.device(generator.device).type != torch.device(device).type:
            raise LQRInputError(f"generator lives on {generator.device}, expected the system's device {device}")
        return generator
    if isinstance(generator, Integral) and not isinstance(generator, bool):
        return torch.Generator(device=device).manual_seed(int(generator))
    raise LQRInputError(f"generator must be a torch.Generator or an int seed, got {generator!r}")
