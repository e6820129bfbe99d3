"""The paper's closed loop as one ODE for scipy ``solve_ivp``: what a user writes by hand."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.integrate

from edrm.config import BuiltScenario
from edrm.control import ReferenceSample


def closed_loop_rhs(built: BuiltScenario) -> Callable[[float, np.ndarray], np.ndarray]:
    """``f(t, y)`` of the continuous-time closed loop, ``y = [x_plant, z_controller, hd, hd']``."""
    plant, controller, path, reference = built.plant, built.controller, built.path, built.reference_model
    size, n_controller = plant.state_size, controller.n_states
    m = plant.arm.n_task
    a, b = reference.state_matrix, reference.input_matrix

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        x, z, r = y[:size], y[size : size + n_controller], y[size + n_controller :]
        vd = path.position(t)
        evaluation = controller.evaluate(
            t, x[: plant.n_joints], x[plant.n_joints : 2 * plant.n_joints], ReferenceSample(vd, r[:m], r[m:]), z
        )
        u = evaluation.voltages
        if built.options.voltage_limit is not None:
            u = np.clip(u, -built.options.voltage_limit, built.options.voltage_limit)
        return np.concatenate((plant.derivative(t, x, u), evaluation.state_derivative, a @ r + b @ vd))

    return rhs


def solve_ivp_closed_loop(
    built: BuiltScenario, *, method: str = "RK45", max_step: float = 1e-3, rtol: float = 1e-3, atol: float = 1e-6
) -> Any:
    """Integrate the closed loop over the horizon with ``scipy.integrate.solve_ivp``.

    Returns the ``OdeResult`` with ``t_eval`` on the control grid; rows of ``y`` are
    ``[q, q', (i), z, hd, hd']``.
    """
    options = built.options
    h0 = built.plant.arm.forward_kinematics(built.initial_state[: built.plant.n_joints])
    y0 = np.concatenate((built.initial_state, built.controller.initial_state(), h0, np.zeros(h0.size)))
    times = np.arange(options.control_periods + 1) * options.period
    return scipy.integrate.solve_ivp(
        closed_loop_rhs(built),
        (0.0, times[-1]),
        y0,
        method=method,
        t_eval=times,
        max_step=max_step,
        rtol=rtol,
        atol=atol,
    )
