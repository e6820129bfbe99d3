"""Tests of the integration: RK4's order, the simulator's convergence, its modes, its failures,
and the exact solution of the reference model (16).

Evidence: closed-form solutions and measured convergence orders (errors at h, h/2, h/4, ...
with a fitted slope), self-convergence where no closed form exists, and an independent
closed-form / tight-tolerance solution of the reference model.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import edrm
from edrm.config import BuiltScenario
from edrm.control import ReferenceModel
from edrm.errors import DivergenceError, EdrmError, SimulationError, SingularityError
from edrm.simulation import SimulationResult, rk4_integrate, rk4_step, simulate_closed_loop
from edrm.trajectories import CirclePath, PointPath


def _order(steps, errors) -> float:
    """Least-squares slope of log(error) against log(step)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


# --------------------------------------------------------------------------------------------
# 1. rk4_step: order 4 against closed-form solutions
# --------------------------------------------------------------------------------------------
def _oscillator(t, x):
    # x'' + omega^2 x = 0, omega = 3: x = cos(3 t), x' = -3 sin(3 t) from (1, 0)
    return np.array([x[1], -9.0 * x[0]])


def _riccati(t, y):
    # y' = -2 t y^2, y(0) = 1: y = 1 / (1 + t^2); non-autonomous, so the stage times matter
    return -2.0 * t * y**2


def _forced(t, x):
    # x' = -x + sin(t), x(0) = 0: x = (sin t - cos t + e^-t) / 2
    return -x + np.sin(t)


CLOSED_FORM_CASES = [
    ("oscillator", _oscillator, np.array([1.0, 0.0]), 2.0, lambda t: np.array([math.cos(3 * t), -3 * math.sin(3 * t)])),
    ("riccati", _riccati, np.array([1.0]), 2.0, lambda t: np.array([1.0 / (1.0 + t * t)])),
    ("forced", _forced, np.array([0.0]), 3.0, lambda t: np.array([(math.sin(t) - math.cos(t) + math.exp(-t)) / 2])),
]


@pytest.mark.parametrize(
    ("name", "f", "x0", "t_end", "exact"), CLOSED_FORM_CASES, ids=[c[0] for c in CLOSED_FORM_CASES]
)
def test_rk4_step_is_fourth_order(name, f, x0, t_end, exact):
    counts = np.array([20, 40, 80, 160, 320])
    steps = t_end / counts
    errors = []
    for count, step in zip(counts, steps, strict=True):
        x = x0.copy()
        for k in range(count):
            x = rk4_step(f, k * step, x, step)
        errors.append(np.max(np.abs(x - exact(t_end))))
    errors = np.array(errors)
    assert 3.8 <= _order(steps, errors) <= 4.2
    assert np.all(errors[:-1] / errors[1:] > 12.0)  # each halving gains about 16


def test_rk4_local_error_is_fifth_order():
    # one step from the exact solution: error ~ C h^5
    steps = np.array([0.2, 0.1, 0.05, 0.025])
    errors = [abs(rk4_step(_riccati, 0.5, np.array([0.8]), h)[0] - 1.0 / (1.0 + (0.5 + h) ** 2)) for h in steps]
    assert 4.7 <= _order(steps, errors) <= 5.3


def test_rk4_is_exact_for_cubic_quadrature():
    # x' = f(t) with f cubic: RK4 is Simpson's rule, exact up to round-off
    def cubic(t, x):
        return np.array([4.0 * t**3 - 3.0 * t**2 + 2.0 * t - 1.0])

    x = rk4_integrate(cubic, 0.5, np.array([2.0]), 0.3, 7)
    t_end = 0.5 + 7 * 0.3

    def antiderivative(t):
        return t**4 - t**3 + t**2 - t

    np.testing.assert_allclose(x, [2.0 + antiderivative(t_end) - antiderivative(0.5)], rtol=1e-14)


def test_rk4_integrate_repeats_rk4_step_and_leaves_input_alone():
    x0 = np.array([1.0, 0.0])
    copy = x0.copy()
    x = x0
    for k in range(13):
        x = rk4_step(_oscillator, 0.1 + k * 0.05, x, 0.05)
    np.testing.assert_array_equal(rk4_integrate(_oscillator, 0.1, x0, 0.05, 13), x)
    np.testing.assert_array_equal(x0, copy)
    np.testing.assert_array_equal(rk4_integrate(_oscillator, 0.0, x0, 0.05, 0), x0)


# --------------------------------------------------------------------------------------------
# 2. RK4 on the electrically driven arm: self-convergence order 4
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("inductance", "horizon", "counts"),
    [(0.0, 0.5, [50, 100, 200, 400, 800]), (1e-3, 0.02, [40, 80, 160, 320, 640])],
    ids=["quasi-static", "with-inductance"],
)
def test_plant_rk4_self_convergence(inductance, horizon, counts):
    built = edrm.scenarios.paper().with_({"motors.L": inductance}).build()
    plant = built.plant
    x0 = built.initial_state.copy()
    q0 = x0[:2]
    # hold a voltage that is gravity compensation plus an offset: the arm accelerates visibly
    u = plant.Cbar(0.0, q0, np.zeros(2)) + np.array([0.5, -0.3])
    if plant.has_inductance:
        x0[4:] = plant.quasi_static_current(np.zeros(2), u)

    def dynamics(t, x):
        return plant.derivative(t, x, u)

    finals = [rk4_integrate(dynamics, 0.0, x0, horizon / count, count) for count in counts]
    assert np.max(np.abs(finals[-1][2:4])) > 0.05  # the joints did move
    differences = np.array([np.max(np.abs(finals[i] - finals[i + 1])) for i in range(len(finals) - 1)])
    steps = horizon / np.array(counts[:-1])
    assert 3.8 <= _order(steps, differences) <= 4.2
    ratios = differences[:-1] / differences[1:]
    assert np.all((ratios > 13.0) & (ratios < 20.0))


# --------------------------------------------------------------------------------------------
# 3. The sampled-data simulator converges as the sub-steps increase
# --------------------------------------------------------------------------------------------
def _final_state(result: SimulationResult) -> np.ndarray:
    parts = [result.q[-1], result.qd[-1]]
    if result.currents is not None:
        parts.append(result.currents[-1])
    return np.concatenate(parts)


@pytest.mark.parametrize(
    ("changes", "substeps"),
    [
        ({"simulation.duration": 0.2}, [1, 2, 4, 8]),
        ({"simulation.duration": 0.2, "simulation.control_rate": 250.0}, [1, 2, 4, 8]),
        ({"simulation.duration": 0.05, "motors.L": 1e-3}, [4, 8, 16, 32]),
    ],
    ids=["paper", "paper-250Hz", "with-inductance"],
)
def test_simulator_substeps_converge_at_fourth_order(changes, substeps):
    base = edrm.scenarios.paper().with_(changes)
    finals = [_final_state(edrm.simulate(base.with_({"simulation.substeps": s}))) for s in substeps]
    differences = np.array([np.max(np.abs(finals[i] - finals[i + 1])) for i in range(len(finals) - 1)])
    ratios = differences[:-1] / differences[1:]
    assert np.all((ratios > 12.0) & (ratios < 21.0)), ratios
    assert _order(1.0 / np.array(substeps[:-1]), differences) == pytest.approx(4.0, abs=0.35)


def test_substeps_do_not_change_the_sample_grid_or_the_reference():
    base = edrm.scenarios.paper().with_({"simulation.duration": 0.05})
    one = edrm.simulate(base)
    four = edrm.simulate(base.with_({"simulation.substeps": 4}))
    np.testing.assert_array_equal(one.t, four.t)
    np.testing.assert_allclose(one.t, np.arange(51) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(one.path, four.path)
    # hd depends only on h(0), which is the same
    np.testing.assert_array_equal(one.hd, four.hd)


# --------------------------------------------------------------------------------------------
# 4. Continuous-time control mode agrees with sampled mode to O(control period)
# --------------------------------------------------------------------------------------------
def test_continuous_mode_agrees_with_sampled_mode_to_first_order():
    differences = []
    for rate in (1000.0, 2000.0, 4000.0):
        scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.5, "simulation.control_rate": rate})
        sampled = edrm.simulate(scenario)
        continuous = edrm.simulate(scenario.with_({"simulation.control_mode": "continuous"}))
        np.testing.assert_array_equal(sampled.t, continuous.t)
        differences.append(np.max(np.abs(sampled.h - continuous.h)))
    differences = np.array(differences)
    assert differences[0] < 1e-4  # tens of micrometres at 1 kHz
    ratios = differences[:-1] / differences[1:]
    assert np.all((ratios > 1.7) & (ratios < 2.3)), ratios  # O(T): halving T halves the gap


def test_continuous_mode_logs_the_controller_states():
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.2, "simulation.control_mode": "continuous"})
    result = edrm.simulate(scenario)
    assert result.controller_state.shape == (201, 2)
    np.testing.assert_array_equal(result.controller_state[0], 0.0)
    # p = 1, alpha = 0: the state is the integral of xi (trapezoid rule to O(T^2) here)
    xi = result.task_error
    integral = np.concatenate((np.zeros((1, 2)), np.cumsum(0.5 * (xi[1:] + xi[:-1]) * 1e-3, axis=0)))
    scale = np.max(np.abs(integral))
    # measured 5.2e-6 m s: far above the tolerance below (the measured mismatch is 3.6e-4 of it)
    assert scale > 1e-6
    np.testing.assert_allclose(result.controller_state, integral, rtol=0, atol=1e-3 * scale)


# --------------------------------------------------------------------------------------------
# 5. Singularity and divergence
# --------------------------------------------------------------------------------------------
def _simulate_built(built: BuiltScenario, duration: float | None = None) -> SimulationResult:
    """Simulate built objects (which may be what no valid scenario file can describe), optionally shorter."""
    options = built.options if duration is None else dataclasses.replace(built.options, duration=duration)
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=options,
    )  # fmt: skip


def _check_partial_result(error: SimulationError, built: BuiltScenario) -> SimulationResult:
    """Common checks: the time is named, the partial result holds exactly the samples before it."""
    assert "t =" in str(error)
    assert f"t = {error.time:.6g} s" in str(error)
    partial = error.partial_result
    assert isinstance(partial, SimulationResult)
    period = built.options.period
    samples = int(round(error.time / period))
    assert partial.t.size == samples
    assert partial.q.shape == (samples, 2) and partial.u.shape == (samples, 2) and partial.h.shape == (samples, 2)
    assert error.state.shape == (4,) and np.all(np.isfinite(error.state))
    if samples:
        assert partial.t[-1] == pytest.approx(error.time - period)
        assert np.all(np.isfinite(partial.q)) and np.all(np.isfinite(partial.u))
        # it is the same as a run that stops just before the failure
        shorter = _simulate_built(built, (samples - 1) * period if samples > 1 else period)
        n = min(samples, shorter.t.size)
        np.testing.assert_array_equal(partial.q[:n], shorter.q[:n])
        np.testing.assert_array_equal(partial.u[:n], shorter.u[:n])
    return partial


def _singular_ratio(q) -> float:
    arm = edrm.scenarios.paper().build().plant.arm
    singular_values = np.linalg.svd(arm.jacobian(q), compute_uv=False)
    return float(singular_values[-1] / singular_values[0])


def test_target_beyond_reach_straightens_the_arm_into_the_singularity():
    # a set point just outside the workspace (l1 + l2 = 1.0809 m): a gentle outer loop pulls the arm
    # straight, q2 -> 0, and J loses rank (Assumption 1). A scenario file cannot ask for an
    # unreachable target (it is refused when read), so the set point is swapped in after building.
    arm = edrm.scenarios.paper().build().plant.arm
    start = np.array([0.9, 0.1])
    q0 = arm.inverse_kinematics(start)
    reachable = (
        edrm.scenarios.paper()
        .with_(
            {
                "path": {"kind": "point", "target": start.tolist()},
                "initial.q": [float(q0[0]), float(q0[1])],
                "controller.a0": 100.0,
                "controller.a1": 20.0,
                "controller.corrective": False,
                "simulation.duration": 3.0,
                "simulation.singularity_threshold": 0.01,
            }
        )
        .build()
    )
    built = dataclasses.replace(reachable, path=PointPath(target=[1.1, 0.1]))
    with pytest.raises(SingularityError) as caught:
        _simulate_built(built)
    error = caught.value
    assert isinstance(error, SimulationError) and isinstance(error, EdrmError)
    assert 0.0 < error.time < 3.0
    assert _singular_ratio(error.state[:2]) < 0.01
    assert abs(math.sin(error.state[1])) < 0.1  # the elbow is (nearly) straight
    assert "singular" in str(error)
    partial = _check_partial_result(error, built)
    assert partial.t.size > 100
    # before the stop the arm was still regular
    assert _singular_ratio(partial.q[-1]) >= 0.01


def test_initial_configuration_at_the_singularity_stops_at_once():
    scenario = edrm.scenarios.paper().with_({"initial.q": [0.3, 1e-5]})
    with pytest.raises(SingularityError) as caught:
        edrm.simulate(scenario)
    error = caught.value
    assert error.time == 0.0
    np.testing.assert_allclose(error.state, [0.3, 1e-5, 0.0, 0.0])
    partial = _check_partial_result(error, scenario.build())
    assert partial.t.size == 0


def _unstable_corrective_gains(built: BuiltScenario) -> BuiltScenario:
    # mu_0 < 0 puts an eigenvalue of Lambda - Psi mu at +218 1/s; scenarios refuse such gains when
    # read, so the controller is replaced after building
    unstable = dataclasses.replace(built.controller, mu=np.array([-2000.0, 0.0, 0.0]))
    return dataclasses.replace(built, controller=unstable)


@pytest.mark.parametrize(
    ("changes", "modify"),
    [
        ({"nominal.factors": {"Km": 1e-3}}, None),  # the nominal torque constant 1000x too small: loop gain 1000x
        ({"nominal.factors": {"m1": 30.0, "m2": 30.0}}, None),  # masses 30x too big: the sampled loop is unstable
        ({}, _unstable_corrective_gains),  # a destabilising corrective gain
    ],
    ids=["tiny-Km", "huge-masses", "unstable-mu"],
)
def test_runaway_raises_divergence_error(changes, modify):
    built = edrm.scenarios.paper().with_({**changes, "simulation.duration": 3.0}).build()
    if modify is not None:
        built = modify(built)
    with pytest.raises(DivergenceError) as caught:
        _simulate_built(built)
    error = caught.value
    assert 0.0 < error.time < 3.0
    assert "max_joint_speed" in str(error)
    assert np.max(np.abs(error.state[2:4])) > built.options.max_joint_speed
    partial = _check_partial_result(error, built)
    assert np.max(np.abs(partial.qd)) <= built.options.max_joint_speed


def test_divergence_threshold_is_the_option():
    # the paper run itself has joint speeds of a few rad/s: a 1 rad/s limit stops it
    scenario = edrm.scenarios.paper().with_({"simulation.max_joint_speed": 1.0, "simulation.duration": 2.0})
    with pytest.raises(DivergenceError) as caught:
        edrm.simulate(scenario)
    assert np.max(np.abs(caught.value.state[2:4])) > 1.0
    _check_partial_result(caught.value, scenario.build())


# --------------------------------------------------------------------------------------------
# 6. The reference model (16) is solved exactly
# --------------------------------------------------------------------------------------------
def _reference_closed_form(a0, a1, path: CirclePath, axis, t0, x0, v0, times):
    """Hd'' + a1 hd' + a0 hd = a0 Vd for one axis of a circle, two distinct roots.

    Vd_axis = c + r Re/Im(e^(i(w t + phase))); the particular solution is
    c + r Re/Im(G e^(i(w t + phase))) with G = a0 / (a0 - w^2 + i a1 w); the homogeneous
    part c1 e^(s1 (t - t0)) + c2 e^(s2 (t - t0)) matches hd(t0), hd'(t0).
    """
    w, r, c, phase = path.angular_rate, path.radius, path.center[axis], path.phase
    gain = a0 / (a0 - w**2 + 1j * a1 * w)
    pick = np.real if axis == 0 else np.imag

    def particular(t):
        e = gain * np.exp(1j * (w * t + phase))
        return c + r * pick(e), r * pick(1j * w * e)

    root = np.sqrt(complex(a1**2 - 4 * a0))
    s1, s2 = (-a1 + root) / 2, (-a1 - root) / 2
    p0, pv0 = particular(t0)
    c1, c2 = np.linalg.solve(np.array([[1, 1], [s1, s2]]), np.array([x0 - p0, v0 - pv0], dtype=complex))
    tau = times - t0
    homogeneous = c1 * np.exp(s1 * tau) + c2 * np.exp(s2 * tau)
    homogeneous_rate = c1 * s1 * np.exp(s1 * tau) + c2 * s2 * np.exp(s2 * tau)
    position, velocity = particular(times)
    return position + np.real(homogeneous), velocity + np.real(homogeneous_rate)


@pytest.mark.parametrize(
    ("a0", "a1"),
    [([8000.0, 8000.0], [80.0, 80.0]), ([100.0, 8000.0], [30.0, 80.0]), ([2.0e4, 50.0], [100.0, 20.0])],
    ids=["paper", "mixed", "stiff-and-slow"],
)
def test_reference_model_solve_matches_closed_form(a0, a1):
    path = CirclePath(center=[0.35, 0.35], radius=0.15, angular_rate=math.pi, phase=0.4)
    model = ReferenceModel(a0=a0, a1=a1)
    t0, dt = 0.25, 1e-3
    times = t0 + dt * np.arange(3001)
    initial = np.array([0.52, 0.31, -0.2, 0.4])  # [hd_x, hd_y, hd'_x, hd'_y], off the path, moving
    states = model.solve(path, times, initial)
    assert states.shape == (times.size, 4)
    np.testing.assert_array_equal(states[0], initial)
    for axis in range(2):
        position, velocity = _reference_closed_form(
            a0[axis], a1[axis], path, axis, t0, initial[axis], initial[2 + axis], times
        )
        np.testing.assert_allclose(states[:, axis], position, rtol=0, atol=1e-10)
        np.testing.assert_allclose(states[:, 2 + axis], velocity, rtol=0, atol=1e-8)


def test_reference_model_critically_damped_against_solve_ivp():
    # repeated root s = -20: compare with a tight-tolerance numerical solution
    a0, a1 = np.array([400.0, 400.0]), np.array([40.0, 40.0])
    path = CirclePath(center=[0.35, 0.35], radius=0.15, angular_rate=2.0 * math.pi, phase=0.0)
    model = ReferenceModel(a0=a0, a1=a1)
    times = np.arange(1001) * 2e-3
    initial = np.array([0.5, 0.35, 0.0, 0.0])
    states = model.solve(path, times, initial)

    def rhs(t, y):
        vd = path.position(t)
        return np.concatenate((y[2:], a0 * (vd - y[:2]) - a1 * y[2:]))

    sol = solve_ivp(rhs, (0.0, times[-1]), initial, t_eval=times, method="DOP853", rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(states[:, :2], sol.y[:2].T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(states[:, 2:], sol.y[2:].T, rtol=0, atol=1e-9)


def test_reference_propagator_steps_match_solve():
    path = CirclePath()
    model = ReferenceModel(a0=[8000.0, 8000.0], a1=[80.0, 80.0])
    times = np.arange(201) * 1e-3
    initial = np.array([0.5, 0.35, 0.0, 0.0])
    states = model.solve(path, times, initial)
    propagator = model.propagator(1e-3)
    state = initial
    for k in range(200):
        state = propagator.step(state, float(times[k]), path)
    np.testing.assert_allclose(state, states[-1], rtol=0, atol=1e-13)
    # two half steps equal one full step (semigroup property of the exact solution)
    half = model.propagator(5e-4)
    two_halves = half.step(half.step(initial, 0.0, path), 5e-4, path)
    np.testing.assert_allclose(two_halves, propagator.step(initial, 0.0, path), rtol=0, atol=1e-14)


def test_simulator_logs_the_exact_reference():
    # the simulator's hd is the response of (16) from hd(0) = h(0), hd'(0) = 0
    result = edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 1.0}))
    path = CirclePath()
    h0 = result.h[0]
    for axis in range(2):
        position, _ = _reference_closed_form(8000.0, 80.0, path, axis, 0.0, h0[axis], 0.0, result.t)
        np.testing.assert_allclose(result.hd[:, axis], position, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result.path, path.positions(result.t), rtol=0, atol=1e-15)
