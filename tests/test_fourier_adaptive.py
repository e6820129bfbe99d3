"""Tests of the Fourier-series (FAT) adaptive sliding controller.

Evidence, strongest first: closed forms (the basis, the exact solution of the adaptation law over
a held period), identities with the shared inner loop (eq. 11) and the written control and
adaptation laws, then closed-loop runs: exact model, the ``paper`` preset, and the defining
property (bounded parameters, better tracking than the same controller without adaptation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import edrm
from edrm.control import ReferenceSample, nominal_inverse_dynamics, task_state
from edrm.control._fourier_adaptive import FourierAdaptiveController
from edrm.errors import ConfigError
from edrm.simulation import simulate_closed_loop


def _run(changes: dict | None = None, **controller_options):
    built = edrm.scenarios.paper().with_(changes or {}).build()
    controller = FourierAdaptiveController(model=built.nominal, **controller_options)
    return simulate_closed_loop(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip


@pytest.fixture(scope="module")
def nominal():
    return edrm.scenarios.paper().build().nominal


@pytest.fixture(scope="module")
def paper_runs():
    """The full 10 s ``paper`` run with the defaults, and the same controller with gamma = 0."""
    return _run(), _run(adaptation_rate=0.0)


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("surface_slope", 0.0),
        ("surface_slope", [1.0, 2.0, 3.0]),
        ("gain", -1.0),
        ("gain", math.inf),
        ("adaptation_rate", -1.0),
        ("leakage", -0.1),
        ("harmonics", 0),
        ("harmonics", 2.5),
        ("harmonics", True),
        ("base_frequency", 0.0),
        ("base_frequency", math.nan),
        ("base_frequency", "fast"),
    ],
)
def test_bad_parameters_raise_config_error_naming_them(nominal, name, value):
    with pytest.raises(ConfigError, match=rf"controllers\.fourier-adaptive\.{name}"):
        FourierAdaptiveController(model=nominal, **{name: value})


def test_zero_adaptation_and_leakage_are_allowed_and_per_axis_values_broadcast(nominal):
    controller = FourierAdaptiveController(model=nominal, adaptation_rate=0.0, leakage=[0.0, 0.5], harmonics=2)
    assert controller.adaptation_rate.tolist() == [0.0, 0.0]
    assert controller.leakage.tolist() == [0.0, 0.5]
    assert controller.n_states == 2 * 5
    assert controller.base_frequency == pytest.approx(math.pi)  # the paper path's angular rate


# --------------------------------------------------------------------------------------------
# closed forms and identities
# --------------------------------------------------------------------------------------------
def test_basis_is_the_truncated_fourier_series(nominal):
    controller = FourierAdaptiveController(model=nominal, harmonics=3, base_frequency=2.0)
    t = 0.37
    expected = [1.0] + [f(j * 2.0 * t) for j in (1, 2, 3) for f in (math.cos, math.sin)]
    np.testing.assert_allclose(controller.basis(t), expected, rtol=0, atol=1e-15)
    # |z|^2 = N + 1 at every instant (the adaptation loop's gain factor in the docstring)
    assert controller.basis(1.234) @ controller.basis(1.234) == pytest.approx(4.0, rel=1e-14)


def test_evaluate_implements_the_control_and_adaptation_laws(nominal):
    controller = FourierAdaptiveController(
        model=nominal, surface_slope=[30.0, 40.0], gain=[50.0, 60.0], adaptation_rate=[7.0, 9.0],
        leakage=[0.2, 0.3], harmonics=2,
    )  # fmt: skip
    rng = np.random.default_rng(3)
    q, qd = np.array([0.3, 1.2]), np.array([0.4, -0.7])
    reference = ReferenceSample(
        path=np.array([0.5, 0.35]), position=np.array([0.48, 0.37]), velocity=np.array([0.1, -0.2]),
        acceleration=np.array([1.5, -0.5]),
    )  # fmt: skip
    state = rng.normal(size=controller.n_states)
    state_before, q_before = state.copy(), q.copy()
    t = 0.81
    evaluation = controller.evaluate(t, q, qd, reference, state)

    h, hd_, jacobian = task_state(nominal, q, qd)
    e, e_rate = h - reference.position, hd_ - reference.velocity
    s = e_rate + controller.surface_slope * e
    z = controller.basis(t)
    w = state.reshape(2, 5)
    command = reference.acceleration - controller.surface_slope * e_rate - controller.gain * s - w @ z
    np.testing.assert_allclose(evaluation.voltages, nominal_inverse_dynamics(nominal, t, q, qd, jacobian, command))
    np.testing.assert_allclose(
        evaluation.state_derivative.reshape(2, 5),
        controller.adaptation_rate[:, None] * np.outer(s, z) - controller.leakage[:, None] * w,
    )
    np.testing.assert_allclose(evaluation.task_error, e)
    assert np.array_equal(state, state_before) and np.array_equal(q, q_before)


@pytest.mark.parametrize("leakage", [0.0, 0.4, 50.0])
def test_sampled_update_is_the_exact_solution_with_the_drive_held(nominal, leakage):
    """``w' = -sigma w + d`` with ``d = gamma z s`` constant: ``w(T) = e^(-sigma T) w + (1 - e^(-sigma T)) d / sigma``.

    Checked against many tiny forward-Euler steps of the same ODE (error O(step): 1e-6 relative
    with 1e5 steps, hence the 1e-4 tolerance), and for sigma = 0 against one Euler step exactly; ``d`` is the
    evaluation's own (its state rate plus ``sigma w``) at a state away from the reference.
    """
    controller = FourierAdaptiveController(model=nominal, leakage=leakage, harmonics=1)
    rng = np.random.default_rng(5)
    state = rng.normal(size=controller.n_states)
    reference = ReferenceSample(
        path=np.array([0.5, 0.35]), position=np.array([0.48, 0.37]), velocity=np.array([0.1, -0.2]),
        acceleration=np.array([1.5, -0.5]),
    )  # fmt: skip
    evaluation = controller.evaluate(0.37, np.array([0.3, 1.2]), np.array([0.4, -0.7]), reference, state)
    derivative = evaluation.state_derivative
    drive = derivative + leakage * state
    assert np.min(np.abs(drive)) > 1e-3  # the drive moves every weight
    period = 0.02
    state_before = state.copy()
    updated = controller.sampled_update(state, evaluation, period)
    assert np.array_equal(state, state_before)
    reference_state, steps = state.copy(), 100_000
    for _ in range(steps):
        reference_state = reference_state + (period / steps) * (drive - leakage * reference_state)
    np.testing.assert_allclose(updated, reference_state, rtol=1e-4, atol=1e-9)
    if leakage == 0.0:
        np.testing.assert_array_equal(updated, state + period * derivative)


# --------------------------------------------------------------------------------------------
# closed loop
# --------------------------------------------------------------------------------------------
def test_exact_model_tracks_hd_closely():
    """Exact nominal model: eta is only the 1 kHz hold's effect, so the error is sub-micrometre.

    Measured over 2 s: rms 1.1e-6 m, max 1.3e-5 m (at the start, where hd'' jumps and the hold
    lags it). The bounds are those the paper's controller meets on this case (rms 5e-6, max 5e-5 m),
    a factor about 4 above the measured values.
    """
    metrics = _run({"nominal.factors": {}, "simulation.duration": 2.0}).metrics()
    assert metrics.rms_task_error_m < 5e-6
    assert metrics.max_task_error_m < 5e-5
    assert metrics.max_abs_voltage_V < 60.0


def test_exact_model_continuous_control_tracks_to_the_integration_error():
    """Continuous-time control on the exact model: eta = 0, so the error is RK4's (measured 1.8e-8 m)."""
    result = _run({"nominal.factors": {}, "simulation.duration": 0.5, "simulation.control_mode": "continuous"})
    assert result.metrics().max_task_error_m < 5e-8


def _logged_adaptation_rates(built, controller, result) -> np.ndarray:
    """``w_hat'`` of the adaptation law at each logged sample, from the run's own states, shape (K, 2 (2N + 1))."""
    m, model = 2, built.reference_model
    reference = model.solve(built.path, result.t, np.concatenate((result.h[0], np.zeros(m))))
    rates = []
    for k, t in enumerate(result.t):
        vd = result.path[k]
        sample = ReferenceSample(vd, reference[k, :m], reference[k, m:], model.acceleration(reference[k], vd))
        evaluation = controller.evaluate(float(t), result.q[k], result.qd[k], sample, result.controller_state[k])
        rates.append(evaluation.state_derivative)
    return np.array(rates)


def test_continuous_control_integrates_the_adaptation_law():
    """Continuous-time control integrates ``state_derivative`` beside the plant.

    On the ``paper`` preset (eta != 0, so the estimate moves by several m/s^2), the logged
    ``w_hat(t_k) - w_hat(0)`` equals the trapezoid integral of the law evaluated on the logged
    states up to the trapezoid rule's O(T^2) error: measured 1.5e-3 of max |w_hat| at 1 kHz and
    4.0e-4 at 2 kHz (ratio 3.8; 4 for O(T^2)). A state that did not follow the law would differ by O(1).
    """
    errors = []
    for rate in (1000.0, 2000.0):
        changes = {"simulation.duration": 0.5, "simulation.control_mode": "continuous", "simulation.control_rate": rate}
        built = edrm.scenarios.paper().with_(changes).build()
        controller = FourierAdaptiveController(model=built.nominal)
        result = simulate_closed_loop(
            plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options,
        )  # fmt: skip
        rates = _logged_adaptation_rates(built, controller, result)
        period = result.t[1] - result.t[0]
        steps = 0.5 * (rates[1:] + rates[:-1]) * period
        integral = np.concatenate((np.zeros((1, rates.shape[1])), np.cumsum(steps, axis=0)))
        moved = result.controller_state - result.controller_state[0]
        scale = float(np.max(np.abs(moved)))
        assert scale > 1.0  # the estimate really adapts
        errors.append(float(np.max(np.abs(moved - integral))) / scale)
    assert errors[0] < 3e-3
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_paper_preset_is_stabilised_with_small_error_and_realistic_voltages(paper_runs):
    """The 10 s ``paper`` run: measured rms 4.7e-6 m, max 1.2e-4 m (start-up); the bounds leave factors 4 and 2.5.

    rms below 2e-5 m puts it at least at the paper's own controller's level (1.49e-5 m); the
    voltages stay far below the 60 V bound (measured peak 24.5 V, total variation 227 V).
    """
    metrics = paper_runs[0].metrics()
    assert metrics.final_time_s == pytest.approx(10.0)
    assert metrics.rms_task_error_m < 2e-5
    assert metrics.max_task_error_m < 3e-4
    assert metrics.max_abs_voltage_V < 60.0
    assert metrics.voltage_total_variation_V < 400.0  # no chattering (measured 227 V)


def test_adaptive_parameters_stay_bounded_and_settle(paper_runs):
    """Defining property, first half: ``||w_hat||`` is finite and does not grow in the second half.

    Measured: max over the first 5 s 11.4, over the last 5 s 9.3 (ratio 0.81); a drifting or
    bursting estimate would exceed 1.5 times the first half's peak. The estimate must also be of
    the size of eta (a few m/s^2, not zero and not huge).
    """
    norms = np.linalg.norm(paper_runs[0].controller_state, axis=1)
    assert np.all(np.isfinite(norms))
    half = norms.size // 2
    first, last = float(np.max(norms[:half])), float(np.max(norms[half:]))
    assert 1.0 < first < 100.0
    assert last < 1.5 * first
    # settled: the last second's norm varies by a small fraction of its size
    last_second = norms[-1000:]
    assert np.ptp(last_second) < 0.5 * np.mean(last_second)


def test_adaptation_improves_tracking_over_no_adaptation(paper_runs):
    """Defining property, second half: gamma = 0 leaves eta to the sliding loop alone.

    Measured rms 4.7e-6 m against 1.4e-4 m (30 times); the test asks for 10 times, overall and
    over the last 5 s, where the learned estimate acts (measured 1.3e-6 against 1.4e-4 m).
    """
    adaptive, fixed = paper_runs
    assert np.all(fixed.controller_state == 0.0)  # gamma = 0: w_hat stays at zero
    assert adaptive.metrics().rms_task_error_m < 0.1 * fixed.metrics().rms_task_error_m

    def late_rms(result) -> float:
        error = result.task_error[result.task_error.shape[0] // 2 :]
        return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))

    assert late_rms(adaptive) < 0.1 * late_rms(fixed)
