"""The environment interface, batched rollouts (of return ``J_tau = sum_{t<tau} gamma^t (x_t'Q x_t +
u_t'R u_t)``, one tensor operation per step for a whole batch), truncation bias, zeroth order."""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Integral

import torch

from .._validation import check_gamma, check_positive_float, check_positive_int
from ..errors import LQRInputError, NotStabilizingError, not_stabilizing_message
from ..linalg import unvec
from ..lqr import LQR

__all__ = ["Estimate", "LQRSimulator", "Noise", "rollout", "truncation_bias", "zeroth_order_gradient"]

_LAWS = ("gaussian", "student-t")


@dataclass(frozen=True)
class Noise:
    """The law of the initial state and of the process noise, scaled to the system's covariances.

    Attributes
    ----------
    law : {"gaussian", "student-t"}
        Standard normal, or multivariate Student-t ``z / sqrt(chi2_dof / dof)`` scaled by
        ``sqrt((dof - 2) / dof)`` to identity covariance (heavy tails, same second moments).
    dof : int
        Degrees of freedom of the Student-t law, at least 3.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> noise = sampling.Noise("student-t", dof=4)
    >>> sampling.LQRSimulator(systems.double_integrator(), noise=noise)
    LQRSimulator(n=2, m=1, gamma=0.9, noise=Noise(law='student-t', dof=4))
    """

    law: str = "gaussian"
    dof: int = 5

    def __post_init__(self):
        if self.law not in _LAWS:
            raise LQRInputError(f"noise must be one of {_LAWS}, got {self.law!r}")
        if self.law == "student-t":
            check_positive_int(self.dof, "dof", minimum=3)

    def draw(self, shape, generator, dtype, device):
        """Standardized draws of ``shape`` (the last axis is the vector): identity covariance."""
        z = torch.randn(shape, generator=generator, dtype=dtype, device=device)
        if self.law == "gaussian":
            return z
        g = torch.randn(tuple(shape[:-1]) + (self.dof,), generator=generator, dtype=dtype, device=device)
        return z * torch.sqrt((self.dof - 2) / (g * g).sum(-1, keepdim=True))


def _factor(S):
    """A square root of PSD ``S``: the vector of square roots when diagonal (applied entrywise), else ``S^{1/2}``."""
    if bool((S == torch.diag(torch.diagonal(S))).all()):
        return torch.diagonal(S).clamp(min=0).sqrt()
    lam, U = torch.linalg.eigh(S)
    return (U * lam.clamp(min=0).sqrt()) @ U.mT


def _apply(z, L):
    return z * L if L.dim() == 1 else z @ L


class LQRSimulator:
    """A simulated ``x' = A x + B u + w`` seen only through the environment interface, all a learner sees.

    An environment has ``n``, ``m``, ``gamma`` (in (0, 1)), ``dtype``, ``device``, ``reset(batch,
    generator)`` (initial states, ``(batch, n)``) and ``step(u)`` (``(x_next, c)``, ``c = x'Qx + u'Ru``),
    no ``A``, ``B``, weights or covariances. Here ``x0 ~ Sigma0^{1/2} z``, ``w ~ Sigma_w^{1/2} z``; only a
    simulator has ``reset(batch, generator, replicas=k)``: ``k`` blocks with the same draws (*common random numbers*).

    Parameters
    ----------
    lqr : LQR
        The system, kept private.
    noise : Noise or str
        Law of the standardized draws ``z``.
    x0 : array_like, optional
        A fixed initial state for every trajectory (Recht's setting) instead of draws from ``Sigma0``.

    Examples
    --------
    >>> import torch
    >>> from lqrlib import sampling, systems
    >>> env = sampling.LQRSimulator(systems.double_integrator())
    >>> x = env.reset(3, torch.Generator().manual_seed(0))
    >>> x_next, c = env.step(torch.zeros(3, 1, dtype=torch.float64))
    >>> tuple(x_next.shape), tuple(c.shape), env.gamma
    ((3, 2), (3,), 0.9)
    """

    def __init__(self, lqr, noise="gaussian", x0=None):
        if not isinstance(lqr, LQR):
            raise LQRInputError(f"lqr must be an LQR, got {type(lqr).__name__}")
        self.__A, self.__B, self.__Q, self.__R = lqr.A, lqr.B, lqr.Q, lqr.R
        self.__L0, self.__Lw = _factor(lqr.Sigma0), _factor(lqr.Sigma_w)
        self.__x0 = None if x0 is None else torch.as_tensor(x0, dtype=lqr.dtype, device=lqr.device).reshape(-1)
        if not isinstance(noise, (Noise, str)):
            raise LQRInputError(f"noise must be a Noise or one of {_LAWS}, got {noise!r}")
        self.__noise = Noise(noise) if isinstance(noise, str) else noise
        self.n, self.m, self.gamma, self.dtype, self.device = lqr.n, lqr.m, lqr.gamma, lqr.dtype, lqr.device
        self.__x = self.__gen = None
        self.__replicas = self.__batch = 1

    def __repr__(self):
        return f"LQRSimulator(n={self.n}, m={self.m}, gamma={self.gamma}, noise={self.__noise})"

    def reset(self, batch, generator, replicas=1):
        batch, replicas = check_positive_int(batch, "batch"), check_positive_int(replicas, "replicas")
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
        if self.__x is None:
            raise LQRInputError("step called before reset")
        x = self.__x
        if u.shape != (x.shape[0], self.m):
            raise LQRInputError(f"u must have shape ({x.shape[0]}, {self.m}), got {tuple(u.shape)}")
        c = ((x @ self.__Q) * x).sum(-1) + ((u @ self.__R) * u).sum(-1)
        w = _apply(self.__noise.draw((self.__batch, self.n), self.__gen, self.dtype, self.device), self.__Lw)
        w = w.repeat(self.__replicas, 1) if self.__replicas > 1 else w
        self.__x = torch.addmm(w, x, self.__A.mT) + u @ self.__B.mT
        return self.__x, c


@dataclass(frozen=True)
class Estimate:
    """An estimate with the samples it used.

    Attributes
    ----------
    value : torch.Tensor
        The estimate.
    rollouts, transitions : int
        Trajectories and state transitions ``x_t -> x_{t+1}`` simulated.
    extra : dict
        Named by-products (e.g. ``E``, ``G``, ``Sigma`` of a sampled Hessian).

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> # each estimator counts its samples
    >>> sampling.rollout(systems.scalar(), [[0.5]], 4, 10, 0).transitions
    40
    """

    value: torch.Tensor
    rollouts: int
    transitions: int
    extra: dict = field(default_factory=dict)


def _as_generator(generator, device):
    """``generator`` itself, or a new one on ``device`` seeded with the int ``generator``."""
    if isinstance(generator, torch.Generator):
        if torch.device(generator.device).type != torch.device(device).type:
            raise LQRInputError(f"generator lives on {generator.device}, expected the system's device {device}")
        return generator
    if isinstance(generator, Integral) and not isinstance(generator, bool):
        return torch.Generator(device=device).manual_seed(int(generator))
    raise LQRInputError(f"generator must be a torch.Generator or an int seed, got {generator!r}")


def _check_gain(lqr, K, name="K"):
    batched = isinstance(K, torch.Tensor) and K.dim() == 3
    Ks = torch.stack([lqr.as_gain(k, name) for k in K]) if batched else lqr.as_gain(K, name)[None]
    for k in Ks:
        if not lqr.is_stabilizing(k):
            raise NotStabilizingError(not_stabilizing_message(name, lqr.discounted_radius(k)))
    return Ks if batched else Ks[0]


def _env_gain(system, K, name="K"):
    """The environment of ``system`` (an LQR is simulated) and ``K`` as (m, n) or (S, m, n): checked to be
    gamma-stabilizing with an LQR, else (no model) only its shape and finiteness."""
    if isinstance(system, LQR):
        return LQRSimulator(system), _check_gain(system, K, name)
    for attr in ("reset", "step", "n", "m", "gamma"):
        if not hasattr(system, attr):
            raise LQRInputError(f"system must be an LQR or an environment (reset, step, n, m, gamma); lacks {attr!r}")
    check_gamma(system.gamma)  # one convention: a discount in (0, 1), as in LQR
    try:
        K = torch.as_tensor(K, dtype=system.dtype, device=system.device)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise LQRInputError(f"{name} must be a numeric (m, n) array, got {type(K).__name__}") from exc
    if K.dim() == 1 and K.numel() == system.m * system.n:
        K = K.reshape(system.n, system.m).mT  # vec(K) stacks columns
    if K.shape[-2:] != (system.m, system.n) or K.dim() not in (2, 3):
        raise LQRInputError(f"{name} must have shape ({system.m}, {system.n}), got {tuple(K.shape)}")
    if not bool(torch.isfinite(K).all()):
        raise LQRInputError(f"{name} contains NaN or inf entries; expected finite values")
    return system, K


@dataclass(frozen=True)
class Rollouts:
    """A batch of ``N`` trajectories: ``returns`` (N,), and when recorded ``states`` (T+1, N, n),
    ``inputs`` (T, N, m) and undiscounted stage ``costs`` (T, N); ``horizon`` is ``tau``."""

    returns: torch.Tensor
    states: torch.Tensor | None
    inputs: torch.Tensor | None
    costs: torch.Tensor | None
    horizon: int

    @property
    def transitions(self):
        """Number of simulated state transitions, ``N tau``."""
        return int(self.returns.shape[0]) * self.horizon


def _run_policy(env, gains, n_rollouts, horizon, generator, explore=0.0, record=False, replicas=1):
    """The batched rollout (no validation). ``gains``: (m, n) or ``(replicas * n_rollouts, m, n)``;
    ``replicas > 1``: blocks with the same draws (common random numbers)."""
    N, per_rollout = n_rollouts, gains.dim() == 3
    x = env.reset(N, generator, replicas) if replicas > 1 else env.reset(N, generator)
    ret = torch.zeros(x.shape[0], dtype=env.dtype, device=env.device)
    states, inputs, costs, disc = [x], [], [], 1.0
    for _ in range(horizon):
        u = -(gains * x.unsqueeze(-2)).sum(-1) if per_rollout else -(x @ gains.mT)
        if explore:
            eta = torch.randn((N, env.m), generator=generator, dtype=env.dtype, device=env.device)
            u = u + explore * (eta.repeat(replicas, 1) if replicas > 1 else eta)
        x, c = env.step(u)
        ret = ret + disc * c
        disc *= env.gamma
        if record:
            states.append(x), inputs.append(u), costs.append(c)
    if not bool(torch.isfinite(ret).all()):
        raise NotStabilizingError("K is not gamma-stabilizing: the rollouts diverged (non-finite returns)")
    return Rollouts(ret, *(torch.stack(v) if record else None for v in (states, inputs, costs)), horizon)


def rollout(system, K, n_rollouts, horizon, generator, explore=0.0, record=False):
    """Simulate ``n_rollouts`` trajectories of ``u = -K x + explore * eta``.

    Parameters
    ----------
    system : environment or LQR
        An environment, or an LQR (simulated by :class:`LQRSimulator` with Gaussian noise).
    K : array_like, shape (m, n) or vec(K), or torch.Tensor (n_rollouts, m, n)
        One gain, or one gain per rollout; each gamma-stabilizing (checked
        with the model for an LQR, from the data otherwise).
    n_rollouts, horizon : int
        Number of trajectories and of steps ``tau``, positive.
    generator : torch.Generator or int
        Source of randomness (an int seeds a new generator on the system's device).
    explore, record : float, bool
        Standard deviation of the input exploration (non-negative); keep states, inputs, stage costs.

    Returns
    -------
    Rollouts
        ``returns`` (N,) and, if recorded, ``states``, ``inputs``, ``costs``.

    Raises
    ------
    LQRInputError
        For a bad argument; :class:`~lqrlib.NotStabilizingError` for a non-stabilizing ``K`` or diverged returns.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> r = sampling.rollout(lqr, [[0.1, 0.5]], n_rollouts=8, horizon=20,
    ...                      generator=0)
    >>> tuple(r.returns.shape), r.transitions
    ((8,), 160)
    """
    env, K = _env_gain(system, K)
    n_rollouts = check_positive_int(n_rollouts, "n_rollouts")
    if K.dim() == 3 and K.shape[0] != n_rollouts:
        raise LQRInputError(f"K must hold one gain or n_rollouts={n_rollouts} gains, got {K.shape[0]}")
    horizon = check_positive_int(horizon, "horizon")
    explore = check_positive_float(explore, "explore", allow_zero=True)
    return _run_policy(env, K, n_rollouts, horizon, _as_generator(generator, env.device), explore, record)


def truncation_bias(lqr, K, horizon):
    """``J(K) - E J_tau(K) = gamma^tau (tr(P Sigma_tau) + gamma/(1-gamma) tr(P Sigma_w))``, without exploration.

    The cost-to-go from ``x_tau`` is ``x_tau'P x_tau + gamma/(1-gamma) tr(P Sigma_w)``; ``Sigma_tau =
    E x_tau x_tau'`` follows ``Sigma_{t+1} = Acl Sigma_t Acl' + Sigma_w`` from ``Sigma0`` (``O(tau n^3)``).

    Parameters
    ----------
    lqr, K, horizon : LQR, array_like, int
        The model, a gamma-stabilizing gain, ``tau`` (positive).

    Returns
    -------
    float
        The exact bias, non-negative.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> K = [[0.1, 0.5]]
    >>> bias = [sampling.truncation_bias(lqr, K, T) for T in (200, 10)]
    >>> bias[0] < 1e-6 < bias[1]
    True
    """
    K, horizon = _check_gain(lqr, K), check_positive_int(horizon, "horizon")
    pt, S, g = lqr.at(K), lqr.Sigma0, lqr.gamma
    for _ in range(horizon):
        S = pt.Acl @ S @ pt.Acl.mT + lqr.Sigma_w
    return float(g**horizon * (torch.trace(pt.P @ S) + g / (1 - g) * torch.trace(pt.P @ lqr.Sigma_w)))


def zeroth_order_gradient(system, K, n_directions, radius, horizon, generator, two_point=True,
                          common_random_numbers=False):
    """Estimate ``grad J(K)`` (Eq 16, an m x n matrix) from rollouts at randomly perturbed gains ``K +- U``.

    With ``U`` uniform on the sphere of radius ``r`` in ``R^{mn}``, ``grad J_r(K) = (mn / r^2) E[J(K + U) U]
    = (mn / (2 r^2)) E[(J(K + U) - J(K - U)) U]`` for the ball-smoothed ``J_r`` (Flaxman et al. 2005;
    Fazel et al. 2018; two-point: Malik et al. 2019), each ``J`` one truncated rollout;
    ``|grad J_r - grad J| <= (r^2 / 2) sup_{ball(r)} |D^3 J|``.

    Parameters
    ----------
    system : environment or LQR
        Seen only through returns.
    K : array_like, shape (m, n), or torch.Tensor (S, m, n)
        A gamma-stabilizing gain, or ``S`` gains estimated independently in one batched simulation
        (``radius`` small enough for ``K +- U`` to stabilize).
    n_directions, radius, horizon : int, float, int
        Random directions ``U`` per gain, smoothing radius ``r``, rollout length ``tau``; positive.
    generator : torch.Generator or int
        Source of randomness.
    two_point : bool
        Two-point (``J(K+U) - J(K-U)``, two rollouts per direction) or one-point smoothing.
    common_random_numbers : bool
        Simulator only (``reset`` takes ``replicas``): the rollouts at ``K +- U`` replay the same draws.
        Default: independent, as on a real system.

    Returns
    -------
    Estimate
        ``value`` of shape ``(m, n)`` (or ``(S, m, n)``); counts for all gains.

    Raises
    ------
    LQRInputError
        Non-stabilizing ``K``, bad counts or radius, common random numbers that cannot be replayed.

    Examples
    --------
    >>> from lqrlib import sampling, systems
    >>> lqr = systems.double_integrator()
    >>> K = [[0.1, 0.5]]
    >>> est = sampling.zeroth_order_gradient(lqr, K, 200, 0.05, 60, 0,
    ...                                      common_random_numbers=True)
    >>> tuple(est.value.shape), est.rollouts
    ((1, 2), 400)
    """
    env, K = _env_gain(system, K)
    n_directions, radius = check_positive_int(n_directions, "n_directions"), check_positive_float(radius, "radius")
    horizon = check_positive_int(horizon, "horizon")
    if common_random_numbers and not two_point:
        raise LQRInputError("common_random_numbers needs two_point=True")
    gen = _as_generator(generator, env.device)
    Ks = K if K.dim() == 3 else K[None]
    S, m, n = Ks.shape
    d, N = m * n, S * n_directions
    U = torch.randn((N, d), generator=gen, dtype=env.dtype, device=env.device)
    U = radius * U / torch.linalg.vector_norm(U, dim=-1, keepdim=True)
    Um = unvec(U, m, n).reshape(S, n_directions, m, n)
    plus = (Ks[:, None] + Um).reshape(-1, m, n)
    if two_point:
        gains = torch.cat([plus, (Ks[:, None] - Um).reshape(-1, m, n)])
        if common_random_numbers:
            try:
                r = _run_policy(env, gains, N, horizon, gen, replicas=2)
            except TypeError as exc:
                raise LQRInputError("common_random_numbers needs a simulator whose reset takes replicas") from exc
        else:
            r = _run_policy(env, gains, 2 * N, horizon, gen)
        J, scale, rollouts = r.returns[:N] - r.returns[N:], d / (2 * radius**2), 2 * N
    else:
        J, scale, rollouts = _run_policy(env, plus, N, horizon, gen).returns, d / radius**2, N
    g = unvec(scale * (J.reshape(S, n_directions, 1) * U.reshape(S, n_directions, d)).mean(1), m, n)
    return Estimate(g if K.dim() == 3 else g[0], rollouts, rollouts * horizon)
