"""Tests of the time-delay-estimation baseline (:class:`TimeDelayEstimationController`).

Evidence: the defining property (on the noiseless plant the estimate is the true lumped
uncertainty ``eta = h'' - v'`` one sample late, computed independently from the plant's
dynamics), the start of the estimate, the sampled-data guards, closed-loop stability on the
exact model and the ``paper`` preset, and parameter validation.
"""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.control._time_delay import TDE_DEFAULTS, TimeDelayEstimationController
from edrm.errors import ConfigError
from edrm.simulation import simulate_closed_loop


def _run(scenario, **gains):
    built = scenario.build()
    controller = TimeDelayEstimationController(model=built.nominal, period=built.options.period, **gains)
    result = simulate_closed_loop(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    return built, controller, result


def _plant_task_acceleration(built, result, k, voltages):
    """The plant's exact ``h'' = J q'' + J' q'`` at sample ``k`` with ``voltages`` held."""
    arm, q, qd = built.plant.arm, result.q[k], result.qd[k]
    qdd = built.plant.derivative(result.t[k], np.concatenate((q, qd)), voltages)[2:]
    return arm.jacobian(q) @ qdd + arm.jacobian_dot(q, qd) @ qd


def test_defaults_and_state_layout():
    built = edrm.scenarios.paper().build()
    controller = TimeDelayEstimationController(model=built.nominal, period=1e-3)
    np.testing.assert_array_equal(controller.kp, TDE_DEFAULTS["kp"])
    np.testing.assert_array_equal(controller.kd, TDE_DEFAULTS["kd"])
    assert controller.n_states == 7  # [h_(k-1), h_(k-2), v'_(k-1), samples seen]
    np.testing.assert_array_equal(controller.initial_state(), np.zeros(7))


def test_estimate_is_the_true_uncertainty_one_sample_late():
    """Defining property, on the noiseless ``paper`` plant (30 % model error, |eta| up to ~15 m/s^2).

    True uncertainty over the last interval, from the plant: ``eta(t) = h''(t) - v'_(k-1)`` on
    ``[t_(k-1), t_k)`` with the plant's exact ``h''`` (plant.derivative with the held voltage).
    The central difference of measured positions is exactly the hat-weighted mean of ``h''``
    over ``[t_(k-2), t_k]``; ``h''`` jumps at ``t_(k-1)`` (new held voltage), so to first order it
    is the mean of the one-sided values there, with a remainder ``(T/6) [h''']`` + O(T^2).
    Hence (a) eta_hat_k - [eta(t_(k-1)+) + half the jump] is small: 0.05 m/s^2 during the start
    transient (measured 0.03), 2e-3 m/s^2 after it (measured 8e-4): this checks the formula
    sharply; (b) the plain comparison with eta(t_(k-1)+) is within half the jump + 2e-3, and
    within 0.15 m/s^2 (~1 % of |eta|, measured 0.11) after the 50 ms start.
    """
    built, controller, result = _run(edrm.scenarios.paper().with_({"simulation.duration": 0.3}))
    m = 2
    sharp, plain, excess, magnitude = [], [], [], []
    for k in range(2, result.t.size):
        state = result.controller_state[k]  # the history at sample k, before its update
        estimate = controller.uncertainty_estimate(result.h[k], state)
        applied = state[2 * m : 3 * m]  # v'_(k-1)
        after = _plant_task_acceleration(built, result, k - 1, result.u[k - 1])
        before = _plant_task_acceleration(built, result, k - 1, result.u[k - 2])
        eta = after - applied
        half_jump = 0.5 * (before - after)
        sharp.append(np.max(np.abs(estimate - (eta + half_jump))))
        plain.append(np.max(np.abs(estimate - eta)))
        excess.append(np.max(np.abs(estimate - eta) - np.abs(half_jump)))
        magnitude.append(np.max(np.abs(eta)))
    start = 50  # samples: the first 50 ms, where v' moves fastest
    assert min(magnitude) > 1.0  # the uncertainty is real: a zero estimate would fail below
    assert max(sharp) < 0.05
    assert max(sharp[start:]) < 2e-3
    assert max(excess[start:]) < 2e-3
    assert max(plain[start:]) < 0.15


def test_estimate_is_zero_until_two_past_samples_exist():
    built = edrm.scenarios.paper().build()
    controller = TimeDelayEstimationController(model=built.nominal, period=1e-3)
    h = np.array([0.5, 0.35])
    state = controller.initial_state()
    state[:6] = [0.1, 0.2, 0.3, 0.4, 5.0, 6.0]  # a history that would give a large estimate
    for seen in (0, 1):
        state[-1] = seen
        np.testing.assert_array_equal(controller.uncertainty_estimate(h, state), 0.0)
    state[-1] = 2
    expected = (h - 2 * state[:2] + state[2:4]) / 1e-6 - state[4:6]
    np.testing.assert_allclose(controller.uncertainty_estimate(h, state), expected)


def test_sampled_update_shifts_the_history():
    built = edrm.scenarios.paper().build()
    controller = TimeDelayEstimationController(model=built.nominal, period=1e-3)
    q, qd = built.initial_state[:2], np.array([0.1, -0.2])
    h = built.nominal.arm.forward_kinematics(q)
    reference = edrm.control.ReferenceSample(h, h, np.zeros(2), np.array([0.3, -0.1]))
    state = controller.initial_state()
    for k in range(4):
        evaluation = controller.evaluate(k * 1e-3, q, qd, reference, state)
        new = controller.sampled_update(state, evaluation, 1e-3)
        np.testing.assert_allclose(new[:2], h, rtol=1e-12)  # h_k becomes h_(k-1)
        np.testing.assert_allclose(new[2:4], state[:2], rtol=1e-12, atol=1e-15)  # h_(k-1) becomes h_(k-2)
        assert new[-1] == min(k + 1, 2)
        state = new


def test_continuous_mode_and_a_wrong_period_are_refused():
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.01, "simulation.control_mode": "continuous"})
    with pytest.raises(ConfigError, match=r"controller\.period.*sampled-data"):
        _run(scenario)
    built = edrm.scenarios.paper().with_({"simulation.duration": 0.01}).build()
    controller = TimeDelayEstimationController(model=built.nominal, period=2e-3)  # simulator: 1e-3
    with pytest.raises(ConfigError, match=r"controller\.period"):
        simulate_closed_loop(
            plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options,
        )  # fmt: skip


def test_stabilises_the_exact_model():
    # measured rms 1.3e-7 m over 10 s; 2 s runs include the start transient: bound 2e-6 m
    _, _, result = _run(edrm.scenarios.paper().with_({"simulation.duration": 2.0, "nominal.factors": {}}))
    metrics = result.metrics()
    assert metrics.final_time_s == pytest.approx(2.0)
    assert metrics.rms_task_error_m < 2e-6
    assert metrics.max_abs_voltage_V < 60.0


def test_stabilises_the_paper_preset():
    # measured rms 2.1e-6 m over 2 s (9.9e-7 m over 10 s), peak 22.3 V: bounds with a ~3x margin;
    # the PD-only ablation of the paper's controller has 7e-4 m.
    _, _, result = _run(edrm.scenarios.paper().with_({"simulation.duration": 2.0}))
    metrics = result.metrics()
    assert metrics.final_time_s == pytest.approx(2.0)
    assert metrics.rms_task_error_m < 6e-6
    assert metrics.max_task_error_m < 1e-4
    assert metrics.max_abs_voltage_V < 60.0


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("period", 0.0),
        ("period", -1e-3),
        ("period", float("nan")),
        ("kp", 0.0),
        ("kp", [1.0, -1.0]),
        ("kd", -5.0),
        ("kd", [1.0, 2.0, 3.0]),
    ],
)
def test_bad_parameters_raise_config_error_naming_them(name, value):
    built = edrm.scenarios.paper().build()
    parameters = {"period": 1e-3, name: value}
    with pytest.raises(ConfigError, match=f"controller.{name}"):
        TimeDelayEstimationController(model=built.nominal, **parameters)
