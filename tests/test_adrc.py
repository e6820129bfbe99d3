"""Tests of the linear ADRC baseline (:class:`ActiveDisturbanceRejectionController`).

Evidence: the ESO's defining property (a constant disturbance is estimated exactly, here a load
torque on the real plant with an exact nominal model, against the closed-form task-space
disturbance), the zero-order-hold discretisation against an independent ODE solution,
closed-loop stability on the exact model and on the ``paper`` preset, and parameter validation.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import edrm
from edrm.control import ReferenceSample
from edrm.control._adrc import ADRC_DEFAULTS, ActiveDisturbanceRejectionController
from edrm.errors import ConfigError
from edrm.simulation import simulate_closed_loop


def _run(scenario, controller=None):
    built = scenario.build()
    controller = controller or ActiveDisturbanceRejectionController(model=built.nominal)
    result = simulate_closed_loop(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    return built, controller, result


def test_defaults_are_the_documented_ones():
    built = edrm.scenarios.paper().build()
    controller = ActiveDisturbanceRejectionController(model=built.nominal)
    np.testing.assert_array_equal(controller.observer_bandwidth, ADRC_DEFAULTS["observer_bandwidth"])
    np.testing.assert_array_equal(controller.controller_bandwidth, ADRC_DEFAULTS["controller_bandwidth"])
    w = ADRC_DEFAULTS["observer_bandwidth"]
    np.testing.assert_allclose(controller.observer_gains[0], [3 * w, 3 * w**2, w**3])
    kp, kd = controller.controller_gains
    wc = ADRC_DEFAULTS["controller_bandwidth"]
    np.testing.assert_allclose([kp[0], kd[0]], [wc**2, 2 * wc])
    assert controller.n_states == 6
    np.testing.assert_array_equal(controller.initial_state(), np.zeros(6))


def test_observer_poles_are_at_minus_the_bandwidth():
    """The ESO matrix (per axis) has the triple eigenvalue -w_o: the bandwidth parametrisation."""
    built = edrm.scenarios.paper().build()
    controller = ActiveDisturbanceRejectionController(model=built.nominal, observer_bandwidth=[50.0, 70.0])
    a, _ = controller._observer_matrices
    for axis, w in enumerate([50.0, 70.0]):
        # characteristic polynomial s^3 + 3 w s^2 + 3 w^2 s + w^3 = (s + w)^3
        np.testing.assert_allclose(np.poly(a[axis]), np.poly([-w, -w, -w]), rtol=1e-12)


def test_eso_estimates_a_constant_load_disturbance_exactly():
    """Defining property: z3 -> f for a constant disturbance.

    Exact nominal model, set point at the start, constant load torque T_l from 0.1 s. The inner
    loop then leaves ``h'' = v' + f`` with ``f = -J Dbar^-1 (R r / Km) T_l`` (the load enters
    Cbar as ``R Km^-1 r T_l``, eq. 5). The ESO error dynamics are linear with all poles at
    -w_o = -800 1/s, so 0.5 s after the step the transient is below e^-400: what is left is
    round-off (|f| ~ 2 m/s^2; tolerance 1e-6 relative).
    """
    start = edrm.scenarios.paper().build()
    h0 = start.plant.arm.forward_kinematics(start.initial_state[:2])
    scenario = edrm.scenarios.paper().with_({
        "simulation.duration": 0.6, "nominal.factors": {}, "path": {"kind": "point", "target": list(h0)},
        "load": {"kind": "step", "level": [2.0, -1.0], "start_time": 0.1},
    })  # fmt: skip
    built, _, result = _run(scenario)
    plant, q = built.plant, result.q[-1]
    load = plant.R * plant.r / plant.Km * plant.load_torque(1.0)
    expected = -plant.arm.jacobian(q) @ np.linalg.solve(plant.Dbar(q), load)
    assert np.min(np.abs(expected)) > 0.5  # a real disturbance, not a trivially small one
    estimate = result.controller_state[-1].reshape(2, 3)[:, 2]
    np.testing.assert_allclose(estimate, expected, rtol=1e-6)
    # before the step there is nothing to estimate (exact model): z3 ~ 0 up to round-off
    before = result.controller_state[round(0.1 * 1000)].reshape(2, 3)[:, 2]
    assert np.max(np.abs(before)) < 1e-8
    # and the disturbance is rejected: the arm is back on the set point (step ~1e-4 m transient)
    assert np.max(np.abs(result.h[-1] - h0)) < 1e-9


def test_sampled_update_is_the_exact_zero_order_hold_solution():
    """``sampled_update`` = the continuous observer integrated with xi and v' - hd'' held (ZOH)."""
    built = edrm.scenarios.paper().build()
    controller = ActiveDisturbanceRejectionController(model=built.nominal, observer_bandwidth=[800.0, 500.0])
    rng = np.random.default_rng(3)
    state = rng.normal(size=6) * [1e-3, 1e-2, 1.0, 1e-3, 1e-2, 1.0]
    q, qd = built.initial_state[:2] + np.array([0.01, -0.02]), np.array([0.3, -0.2])
    h = built.nominal.arm.forward_kinematics(q)
    reference = ReferenceSample(h, h - [2e-4, -1e-4], np.array([0.01, 0.02]), np.array([0.5, -0.3]))
    evaluation = controller.evaluate(0.0, q, qd, reference, state)
    zeta0 = state.reshape(2, 3)
    held = -controller.controller_gains[0] * zeta0[:, 0] - controller.controller_gains[1] * zeta0[:, 1] - zeta0[:, 2]
    a, b = controller._observer_matrices
    period = 1e-3

    def rate(_, y):
        zeta = y.reshape(2, 3)
        inputs = np.stack((evaluation.task_error, held), axis=1)
        return (np.einsum("kij,kj->ki", a, zeta) + np.einsum("kij,kj->ki", b, inputs)).ravel()

    # the continuous rate at the start is the evaluation's state_derivative
    np.testing.assert_allclose(rate(0.0, state), evaluation.state_derivative, rtol=1e-12, atol=1e-12)
    solution = solve_ivp(rate, (0.0, period), state, method="DOP853", rtol=1e-12, atol=1e-14)
    # tolerance: the ODE solver's (rtol 1e-12) on states of size ~1
    updated = controller.sampled_update(state, evaluation, period)
    np.testing.assert_allclose(updated, solution.y[:, -1], rtol=1e-9, atol=1e-12)


def test_stabilises_the_exact_model():
    # measured rms 5e-7 m over 10 s; 2 s runs include the start transient: bound 5e-6 m
    _, _, result = _run(edrm.scenarios.paper().with_({"simulation.duration": 2.0, "nominal.factors": {}}))
    metrics = result.metrics()
    assert metrics.final_time_s == pytest.approx(2.0)
    assert metrics.rms_task_error_m < 5e-6
    assert metrics.max_abs_voltage_V < 60.0


def test_stabilises_the_paper_preset():
    # measured rms 8.9e-6 m over 2 s (4.2e-6 m over 10 s), peak 24.8 V: bounds with a 2x-3x margin;
    # the PD-only ablation of the paper's controller has 7e-4 m, so this is a real rejection.
    _, _, result = _run(edrm.scenarios.paper().with_({"simulation.duration": 2.0}))
    metrics = result.metrics()
    assert metrics.final_time_s == pytest.approx(2.0)
    assert metrics.rms_task_error_m < 3e-5
    assert metrics.max_task_error_m < 5e-4
    assert metrics.max_abs_voltage_V < 60.0


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("observer_bandwidth", 0.0),
        ("observer_bandwidth", -10.0),
        ("observer_bandwidth", float("nan")),
        ("controller_bandwidth", 0.0),
        ("controller_bandwidth", float("inf")),
        ("controller_bandwidth", [1.0, 2.0, 3.0]),
    ],
)
def test_bad_parameters_raise_config_error_naming_them(name, value):
    built = edrm.scenarios.paper().build()
    with pytest.raises(ConfigError, match=f"controller.{name}"):
        ActiveDisturbanceRejectionController(model=built.nominal, **{name: value})
