"""Closed-loop time responses: what a control engineer looks at first.

``x_{t+1} = A x_t + B u_t + w_t`` with ``u_t = -K x_t``, from a given
initial state and an optional disturbance record. (Batched stochastic
rollouts for estimation live in :mod:`lqrlib.sampling`.)
"""

from __future__ import annotations

import torch

from ._validation import as_tensor, check_finite, check_positive_int, check_shape


def closed_loop_response(lqr, K, x0, steps, w=None):
    """Simulate the closed loop ``x_{t+1} = (A - B K) x_t + w_t`` for ``steps`` steps.

    Parameters
    ----------
    lqr : LQR
        The system (its ``A``, ``B``, dtype and device are used).
    K : array_like, shape (m, n) or (m*n,)
        The gain; it need not be stabilizing (a response may grow).
    x0 : array_like, shape (n,)
        Initial state.
    steps : int
        Number of steps, positive.
    w : array_like, shape (steps, n), optional
        Disturbance added at each step (zero when omitted).

    Returns
    -------
    states : torch.Tensor, shape (steps + 1, n)
        ``x_0, ..., x_steps``.
    inputs : torch.Tensor, shape (steps, m)
        ``u_t = -K x_t`` for ``t < steps``.

    Raises
    ------
    LQRInputError
        For wrong shapes, non-finite entries or a non-positive ``steps``.

    Examples
    --------
    The pendulum released from a tilt under its optimal gain:

    >>> from lqrlib import systems
    >>> lqr = systems.pendulum()
    >>> K = lqr.optimal_gain()
    >>> x, u = closed_loop_response(lqr, K, [0.1, 0.0], steps=200)
    >>> tuple(x.shape), tuple(u.shape), bool(x[-1].abs().max() < 1e-3)
    ((201, 2), (200, 1), True)
    """
    K = lqr.as_gain(K)
    steps = check_positive_int(steps, "steps")
    x = as_tensor(x0, "x0", lqr.dtype, lqr.device)
    check_shape(x, "x0", (lqr.n,))
    check_finite(x, "x0")
    if w is not None:
        w = as_tensor(w, "w", lqr.dtype, lqr.device)
        check_shape(w, "w", (steps, lqr.n))
        check_finite(w, "w")
    states, inputs = [x], []
    for t in range(steps):
        u = -K @ x
        x = lqr.A @ x + lqr.B @ u + (w[t] if w is not None else 0)
        states.append(x)
        inputs.append(u)
    return torch.stack(states), torch.stack(inputs)
