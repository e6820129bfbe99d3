"""Classical fixed-step fourth-order Runge-Kutta."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Dynamics = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(dynamics: Dynamics, t: float, x: np.ndarray, step: float) -> np.ndarray:
    """One classical RK4 step of ``x' = f(t, x)``.

    Parameters
    ----------
    dynamics : callable
        ``f(t, x) -> x'`` with ``x`` of shape (k,).
    t : float
        Start time, s.
    x : numpy.ndarray, shape (k,)
        State at ``t``.
    step : float
        Step length, s.

    Returns
    -------
    numpy.ndarray, shape (k,)
        State at ``t + step``; local error O(step^5), global error O(step^4).
    """
    half = 0.5 * step
    k1 = dynamics(t, x)
    k2 = dynamics(t + half, x + half * k1)
    k3 = dynamics(t + half, x + half * k2)
    k4 = dynamics(t + step, x + step * k3)
    return x + (step / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def rk4_integrate(dynamics: Dynamics, t0: float, x0: np.ndarray, step: float, steps: int) -> np.ndarray:
    """``steps`` RK4 steps of length ``step`` from ``(t0, x0)``; returns the final state."""
    x = np.asarray(x0, dtype=float)
    for k in range(steps):
        x = rk4_step(dynamics, t0 + k * step, x, step)
    return x
