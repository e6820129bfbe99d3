"""Tests of the sliding-mode baseline (Slotine & Li 1991, chapter 7; Utkin 1977).

Evidence: the closed-loop error stays within the bounds the sliding-mode analysis predicts from
the sliding variable's band; the sliding variable, recomputed from the logged run and an
independent solve of the reference model, stays in the predicted band (the defining property);
and the paper's argument against this design (section 1 of the paper) holds on the `paper`
preset: an underestimated bound loses accuracy, a generous one chatters, a boundary layer trades
the chatter away.
"""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.control._sliding_mode import (
    SMC_BOUNDARY_LAYER_DEFAULTS,
    SMC_DEFAULTS,
    SlidingModeController,
    sliding_mode_command,
)
from edrm.errors import ConfigError
from edrm.simulation import simulate_closed_loop

DURATION = 2.0  # s: one lap of the circle is 2 s


def _built(exact: bool = False, duration: float = DURATION):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": duration})
    if exact:
        scenario = scenario.with_({"nominal.factors": {}})
    return scenario.build()


def _run(built, **parameters):
    controller = SlidingModeController(model=built.nominal, **parameters)
    result = simulate_closed_loop(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    return controller, result


def _sliding_and_eta(built, controller, result):
    """``s`` (K, m) and the estimated ``eta`` (K - 1, m) recomputed from the logged run.

    ``h'`` = J q' from the logged joints; ``[hd, hd']`` from an independent solve of the reference
    model (16) on the logged grid; ``eta_k = (h'_(k+1) - h'_k) / T - v'_k`` (eq. 12, with ``h''``
    averaged over the held period).
    """
    arm = built.plant.arm
    m = arm.n_task
    velocity = np.array([arm.jacobian(q) @ qd for q, qd in zip(result.q, result.qd, strict=True)])
    reference = built.reference_model.solve(built.path, result.t, np.concatenate((result.h[0], np.zeros(m))))
    np.testing.assert_allclose(reference[:, :m], result.hd, atol=1e-12)  # same reference as the run's
    error, error_rate = result.h - reference[:, :m], velocity - reference[:, m:]
    sliding = error_rate + controller.surface_slope * error  # s = e' + lambda e
    acceleration = np.array(
        [built.reference_model.acceleration(r, p) for r, p in zip(reference, result.path, strict=True)]
    )
    command = acceleration - controller.surface_slope * error_rate - controller.linear_gain * sliding
    if controller.boundary_layer is None:
        command = command - controller.bound * np.sign(sliding)
    else:
        command = command - controller.bound * np.clip(sliding / controller.boundary_layer, -1.0, 1.0)
    period = float(result.t[1] - result.t[0])
    eta = np.diff(velocity, axis=0) / period - command[:-1]
    return sliding, eta


# --------------------------------------------------------------------------------------------
# stabilisation
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("exact", [True, False], ids=["exact-model", "paper"])
@pytest.mark.parametrize("defaults", [SMC_DEFAULTS, SMC_BOUNDARY_LAYER_DEFAULTS], ids=["smc", "smc-boundary-layer"])
def test_stabilises(exact, defaults):
    built = _built(exact)
    _, result = _run(built, **defaults)
    metrics = result.metrics()
    period = built.options.period
    # e(0) = s(0) = 0 (hd(0) = h(0), at rest), so |e(t)| <= sup |s| / lambda for all t (s = e' + lambda e
    # is a first-order low-pass of s). The switching law keeps |s| <= (K + |eta|) T <= 2 K T (one held
    # period of s' = -K sgn(s) + eta past a crossing, |eta| < K); the boundary layer keeps |s| <= phi.
    band = 2.0 * SMC_DEFAULTS["bound"] * period if defaults["boundary_layer"] is None else defaults["boundary_layer"]
    assert metrics.final_time_s == pytest.approx(DURATION)
    assert metrics.max_task_error_m <= band / defaults["surface_slope"]
    assert metrics.max_abs_voltage_V < 60.0  # a realistic voltage for 24 V-class motors (the paper's peak 24.4 V)


# --------------------------------------------------------------------------------------------
# defining property: the sliding variable reaches the surface and stays in a band
# --------------------------------------------------------------------------------------------
REACHING = 0.05  # s; s(0) = 0 here, so the surface is reached at once; 50 samples are skipped anyway


def test_switching_version_stays_in_a_sampling_band():
    built = _built()
    controller, result = _run(built, **SMC_DEFAULTS)
    sliding, _ = _sliding_and_eta(built, controller, result)
    after = result.t >= REACHING
    # quasi-sliding band of the sampled switch: past a crossing, s moves for at most one period T at
    # rate |s'| <= K + |eta| < 2K (k_s = 0), so |s| <= 2 K T = 0.04 m/s (observed: about 0.02 m/s)
    band = 2.0 * controller.bound * built.options.period
    assert np.all(np.abs(sliding[after]) <= band)
    # and it really switches: s changes sign often on each axis (a sliding mode, not a one-sided approach)
    crossings = np.sum(np.diff(np.sign(sliding[after]), axis=0) != 0, axis=0)
    assert np.all(crossings > 0.1 * np.sum(after))
    # the band is due to the switching term: without it (K = 0) s drifts far out of the band
    unswitched, result_0 = _run(built, **{**SMC_DEFAULTS, "bound": 0.0})
    sliding_0, _ = _sliding_and_eta(built, unswitched, result_0)
    assert np.all(np.max(np.abs(sliding_0[after]), axis=0) > 10.0 * band)


def test_boundary_layer_version_stays_in_the_layer():
    built = _built()
    controller, result = _run(built, **SMC_BOUNDARY_LAYER_DEFAULTS)
    sliding, _ = _sliding_and_eta(built, controller, result)
    after = result.t >= REACHING
    # outside the layer s s' <= -(K - |eta|) |s| < 0, so the layer |s| <= phi is invariant and attractive
    assert np.all(np.abs(sliding[after]) <= controller.boundary_layer)


# --------------------------------------------------------------------------------------------
# the paper's argument against this design
# --------------------------------------------------------------------------------------------
ARGUMENT_DURATION = 3.0  # s: 1.5 laps, so the metrics are dominated by the periodic steady state
UNDERESTIMATED_BOUND = 2.0  # m/s^2


@pytest.fixture(scope="module")
def argument_runs():
    built = _built(duration=ARGUMENT_DURATION)
    runs = {
        "smc": _run(built, **SMC_DEFAULTS),
        "underestimated": _run(built, **{**SMC_DEFAULTS, "bound": UNDERESTIMATED_BOUND}),
        "boundary-layer": _run(built, **SMC_BOUNDARY_LAYER_DEFAULTS),
        "thick-layer": _run(built, **{**SMC_BOUNDARY_LAYER_DEFAULTS, "boundary_layer": 0.1}),
    }
    metrics = {name: result.metrics() for name, (_, result) in runs.items()}
    proposed = edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": ARGUMENT_DURATION})).metrics()
    return built, runs, metrics, proposed


def test_underestimated_bound_loses_tracking(argument_runs):
    built, runs, metrics, proposed = argument_runs
    controller, result = runs["boundary-layer"]
    _, eta = _sliding_and_eta(built, controller, result)
    # the bound is far below the actual uncertainty (|eta| peaks at about 6-7 m/s^2 per axis)
    assert UNDERESTIMATED_BOUND < 0.5 * np.min(np.max(np.abs(eta[int(REACHING / built.options.period) :]), axis=0))
    # with it the sliding mode is lost: about 300 x the error of the generous bound (8.2e-3 vs 2.5e-5 m
    # on 10 s), and about 500 x the proposed controller's; a factor 10 leaves a wide margin
    assert metrics["underestimated"].rms_task_error_m > 10.0 * metrics["smc"].rms_task_error_m
    assert metrics["underestimated"].rms_task_error_m > 10.0 * proposed.rms_task_error_m


def test_generous_bound_chatters(argument_runs):
    _, _, metrics, proposed = argument_runs
    # the switch moves the voltages by about 2 K times the nominal inertia mapping at most every
    # sample: observed about 1000 x the proposed controller's total variation; the issue asks >= 10 x
    assert metrics["smc"].voltage_total_variation_V >= 10.0 * proposed.voltage_total_variation_V


def test_boundary_layer_trades_chattering_for_accuracy(argument_runs):
    _, _, metrics, proposed = argument_runs
    # the layer makes the law continuous: total variation comparable to the proposed controller's
    # (about 222 V against 227 V on 10 s) and about 1000 x below the switching version's
    assert metrics["boundary-layer"].voltage_total_variation_V < 0.01 * metrics["smc"].voltage_total_variation_V
    assert metrics["boundary-layer"].voltage_total_variation_V < 2.0 * proposed.voltage_total_variation_V
    # at the price of accuracy, growing with the layer's thickness (|e| <~ |eta| phi / (K lambda)):
    # a 5 x thicker layer is about 5 x less accurate than the switching version (observed 1.4e-4 vs 2.5e-5 m)
    assert metrics["thick-layer"].rms_task_error_m > 2.0 * metrics["smc"].rms_task_error_m
    assert metrics["thick-layer"].rms_task_error_m > 2.0 * metrics["boundary-layer"].rms_task_error_m


# --------------------------------------------------------------------------------------------
# parameter validation
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("parameter", "value"),
    [
        ("bound", -1.0),
        ("bound", [20.0, -1.0]),
        ("surface_slope", 0.0),
        ("surface_slope", -5.0),
        ("boundary_layer", 0.0),
        ("boundary_layer", -0.02),
        ("linear_gain", -1.0),
        ("surface_slope", [1.0, 2.0, 3.0]),
        ("bound", np.ones((2, 2))),
        ("boundary_layer", [0.02, 0.02, 0.02]),
        ("bound", float("nan")),
    ],
)
def test_bad_parameters_raise_config_error(parameter, value):
    built = _built()
    parameters = {**SMC_BOUNDARY_LAYER_DEFAULTS, parameter: value}
    with pytest.raises(ConfigError, match=f"controller.{parameter}"):
        SlidingModeController(model=built.nominal, **parameters)


def test_no_controller_states_and_per_axis_parameters():
    built = _built()
    controller = SlidingModeController(model=built.nominal, surface_slope=[100.0, 200.0], bound=[10.0, 20.0])
    assert controller.n_states == 0
    assert controller.initial_state().shape == (0,)
    np.testing.assert_array_equal(controller.surface_slope, [100.0, 200.0])
    # the law per axis with e' = 0 and hd'' = 0: v' = -K sgn(s), s = lambda e (k_s = 0)
    for axis, (error, expected) in enumerate(((0.5 / 100.0, -10.0), (-1e-9 / 200.0, 20.0))):
        command = sliding_mode_command(
            controller.surface_slope[axis], controller.bound[axis], controller.linear_gain[axis], 0.0, error, 0.0, 0.0
        )
        assert command == expected
