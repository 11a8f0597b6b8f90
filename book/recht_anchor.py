"""Recht's (2019) double-integrator experiment, run here as an anchor.

A protocol module of the book (``book/recht_anchor.py``), not part of
:mod:`lqrlib`: the chapter "Learning from samples" runs it with
:func:`recht_anchor`.

The setting of "A Tour of Reinforcement Learning" and its
``lqr_policy_comparisons`` notebook: ``A = [[1, 1], [0, 1]]``,
``B = [0, 1]'``, ``Q = diag(1, 0)``, ``R = 1``, every rollout starts at
``x0 = (-1, 0)``, the process noise is ``1e-2 * randn`` (covariance
``1e-4 I``), rollouts of horizon ``tau = 10`` are scored UNDISCOUNTED, and a
gain is judged by its infinite-horizon cost ``tr(P_K)`` with
``P_K = Q + K'RK + A_K' P_K A_K`` (``inf`` if ``A - B K`` is not Schur
stable), relative to the optimal gain's. Three learners, all through
:class:`~lqrlib.sampling.LQRSimulator` (the model is used only by the
referee and, as the cost weights, by nominal control):

* ``"nominal"``: least squares on rollouts with open-loop white-noise inputs
  ``u ~ N(0, 1)``, then the undiscounted Riccati gain of the fitted model;
* ``"policy_gradient"``: REINFORCE with a Gaussian policy
  ``u = -K x + sigma eta``, batch 40 rollouts per step, the batch mean as
  baseline, Adam steps;
* ``"random_search"``: basic random search with independent rollouts at
  ``K +- nu delta`` (``delta ~ N(0, I)``), 20 directions (40 rollouts) per
  step, scaled by the standard deviation of the returns (ARS V1-t, Mania,
  Guy and Recht 2018).

All start from ``K0 = 0`` (open loop, marginally unstable: relative error inf).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import torch

from lqrlib import LQR
from lqrlib.sampling import LQRSimulator, collect_transitions, identify, rollout
from sample_efficiency import Trace  # the book's protocol module, next to this one

__all__ = ["RechtAnchor", "recht_anchor", "recht_cost", "recht_simulator"]

A_RECHT = np.array([[1.0, 1.0], [0.0, 1.0]])
B_RECHT = np.array([[0.0], [1.0]])
Q_RECHT = np.diag([1.0, 0.0])
R_RECHT = np.array([[1.0]])
HORIZON = 10
NOISE_STD = 1e-2


def recht_simulator():
    """Recht's double integrator as an environment: fixed ``x0 = (-1, 0)``, noise ``1e-2 randn``.

    Its ``gamma`` (0.9) is a placeholder, as is ``Sigma0`` (fixed ``x0``): Recht's
    score is undiscounted, the sum of the recorded stage costs (:func:`_returns`).
    """

    def t(a):
        return torch.tensor(a, dtype=torch.float64)

    lqr = LQR(t(A_RECHT), t(B_RECHT), t(Q_RECHT), t(R_RECHT), t(np.eye(2)), t(NOISE_STD**2 * np.eye(2)), 0.9)
    return LQRSimulator(lqr, x0=(-1.0, 0.0))


def _returns(r):
    """Recht's undiscounted returns of recorded rollouts ``r``: the sums of their stage costs."""
    return r.costs.sum(0)


def _riccati_gain(A, B, Q, R):
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def recht_cost(K):
    """Recht's score of a gain: ``tr(P_K)`` of the undiscounted closed loop, ``inf`` unless Schur stable."""
    K = np.asarray(K, float).reshape(1, 2)
    Acl = A_RECHT - B_RECHT @ K
    if not np.all(np.isfinite(K)) or np.max(np.abs(np.linalg.eigvals(Acl))) >= 1 - 1e-6:
        return math.inf
    return float(np.trace(scipy.linalg.solve_discrete_lyapunov(Acl.T, Q_RECHT + K.T @ R_RECHT @ K)))


@dataclass
class RechtAnchor:
    """Result of :func:`recht_anchor`: ``traces`` (learner -> Trace of relative errors) and the settings."""

    traces: dict
    J_star: float
    settings: dict = field(default_factory=dict)

    def median_error_at(self, learner, budget):
        """Median over seeds of the relative error of the last gain within ``budget`` rollouts."""
        return float(np.median(self.traces[learner].error_at([budget])[:, 0]))

    def unstable_share_at(self, learner, budget):
        """Share of seeds whose gain within ``budget`` rollouts is not stabilizing."""
        return float(1 - self.traces[learner].stable_share([budget])[0])


def _adam(shape, lr, b1=0.9, b2=0.999, eps=1e-8):
    state = {"m": torch.zeros(shape, dtype=torch.float64), "v": torch.zeros(shape, dtype=torch.float64), "t": 0}

    def step(g):
        state["t"] += 1
        state["m"] = b1 * state["m"] + (1 - b1) * g
        state["v"] = b2 * state["v"] + (1 - b2) * g * g
        mh = state["m"] / (1 - b1 ** state["t"])
        vh = state["v"] / (1 - b2 ** state["t"])
        return lr * mh / (vh.sqrt() + eps)

    return step


def _policy_gradient(env, rel, seeds, max_rollouts, batch, sigma, lr, seed):
    gen = torch.Generator().manual_seed(seed)
    Ks = torch.zeros(seeds, 1, 2, dtype=torch.float64)
    adam = _adam(Ks.shape, lr)
    rolls, errs = [[0.0] for _ in range(seeds)], [[rel(k)] for k in Ks]
    used = 0
    while used + batch <= max_rollouts:
        gains = Ks.repeat_interleave(batch, 0)
        r = rollout(env, gains, seeds * batch, HORIZON, gen, explore=sigma, record=True)
        X, U = r.states[:-1], r.inputs  # (T, S*b, n), (T, S*b, m)
        eta = (U + (gains * X.unsqueeze(-2)).sum(-1)) / sigma  # u = -K x + sigma eta
        score = -(eta.unsqueeze(-1) * X.unsqueeze(-2)).sum(0) / sigma  # sum_t d log pi / dK, (S*b, m, n)
        R = _returns(r).reshape(seeds, batch)
        adv = (R - R.mean(1, keepdim=True)).reshape(-1, 1, 1)
        g = (adv * score).reshape(seeds, batch, 1, 2).mean(1)
        g = torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)
        Ks = Ks - adam(g)
        used += batch
        for s in range(seeds):
            rolls[s].append(float(used))
            errs[s].append(rel(Ks[s]))
    return Trace([np.array(x) for x in rolls], [np.array(e) for e in errs])


def _random_search(env, rel, seeds, max_rollouts, directions, radius, step, seed):
    """Basic random search with the returns' standard deviation as scale (Mania, Guy, Recht 2018, ARS V1-t)."""
    gen = torch.Generator().manual_seed(seed)
    Ks = torch.zeros(seeds, 1, 2, dtype=torch.float64)
    rolls, errs = [[0.0] for _ in range(seeds)], [[rel(k)] for k in Ks]
    used = 0
    while used + 2 * directions <= max_rollouts:
        delta = torch.randn(seeds, directions, 1, 2, generator=gen, dtype=torch.float64)
        gains = torch.cat([(Ks[:, None] + radius * delta).reshape(-1, 1, 2),
                           (Ks[:, None] - radius * delta).reshape(-1, 1, 2)])
        ret = _returns(rollout(env, gains, 2 * seeds * directions, HORIZON, gen, record=True))
        half = seeds * directions
        plus, minus = ret[:half].reshape(seeds, directions), ret[half:].reshape(seeds, directions)
        sd = torch.cat([plus, minus], 1).std(1).clamp(min=1e-12)
        g = ((plus - minus)[..., None, None] * delta).mean(1) / sd[:, None, None]
        Ks = Ks - step * torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)
        used += 2 * directions
        for s in range(seeds):
            rolls[s].append(float(used))
            errs[s].append(rel(Ks[s]))
    return Trace([np.array(x) for x in rolls], [np.array(e) for e in errs])


def _nominal(env, rel, seeds, max_rollouts, seed):
    grid = [2**j for j in range(int(math.log2(max_rollouts)) + 1)]
    rolls, errs = [], []
    for s in range(seeds):
        gen = torch.Generator().manual_seed(seed + s)
        data = [collect_transitions(env, torch.zeros(1, 2, dtype=torch.float64), 1, HORIZON, gen, 1.0).moments()
                for _ in range(grid[-1])]
        r, e = [0.0], [math.inf]
        for b in grid:
            A_hat, B_hat = (t.numpy() for t in identify(sum(data[1:b], data[0])))
            try:
                err = rel(_riccati_gain(A_hat, B_hat, Q_RECHT, R_RECHT))
            except (ValueError, np.linalg.LinAlgError):
                err = math.inf
            r.append(float(b))
            e.append(err)
        rolls.append(np.array(r))
        errs.append(np.array(e))
    return Trace(rolls, errs)


def recht_anchor(seeds=10, max_rollouts=5000, nominal_rollouts=64, pg_batch=40, pg_sigma=0.05, pg_lr=0.1,
                 rs_directions=20, rs_radius=0.02, rs_step=0.03, seed=0):
    """Run Recht's three learners on his double integrator for ``seeds`` seeds.

    Parameters
    ----------
    seeds : int
    max_rollouts : int
        Budget of policy gradient and random search.
    nominal_rollouts : int
        Largest number of open-loop rollouts for nominal control (fits after 1, 2, 4, ... rollouts).
    pg_batch, pg_sigma, pg_lr : int, float, float
        Policy gradient's rollouts per step, exploration standard deviation, Adam step.
    rs_directions, rs_radius, rs_step : int, float, float
        Random search's directions per step, radius, step.
    seed : int

    Returns
    -------
    RechtAnchor
    """
    env = recht_simulator()
    K_star = _riccati_gain(A_RECHT, B_RECHT, Q_RECHT, R_RECHT)
    J_star = recht_cost(K_star)

    def rel(K):
        J = recht_cost(torch.as_tensor(K).detach().numpy() if isinstance(K, torch.Tensor) else K)
        return (J - J_star) / J_star

    traces = {
        "nominal": _nominal(env, rel, seeds, nominal_rollouts, seed),
        "policy_gradient": _policy_gradient(env, rel, seeds, max_rollouts, pg_batch, pg_sigma, pg_lr, seed),
        "random_search": _random_search(env, rel, seeds, max_rollouts, rs_directions, rs_radius, rs_step, seed),
    }
    settings = {"seeds": seeds, "max_rollouts": max_rollouts,
                "pg_batch": pg_batch, "pg_sigma": pg_sigma, "pg_lr": pg_lr,
                "rs_directions": rs_directions, "rs_radius": rs_radius, "rs_step": rs_step}
    return RechtAnchor(traces, J_star, settings)
