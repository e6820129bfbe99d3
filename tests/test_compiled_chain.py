"""The compiled core for URDF arms against the readable path: the same numbers, in every supported variant."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.simulation import simulate_closed_loop
from edrm.simulation._compiled_chain import chain_unsupported_reason
from edrm.studies import monte_carlo


def _run(scenario: edrm.Scenario, engine: str):
    built = scenario.build()
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine=engine,
    )  # fmt: skip


def _assert_same(compiled, readable, *, relative_to_peak=()):
    """Time series to 1e-9 (m, rad, V, ...); metrics to 1e-9 relative.

    Names in ``relative_to_peak`` are held to 1e-9 of each column's peak instead (see the ADRC test).
    """
    assert compiled.t.size == readable.t.size
    for name in ("q", "qd", "h", "hd", "path", "u", "controller_state"):
        expected = getattr(readable, name)
        if name in relative_to_peak:
            peaks = np.maximum(1.0, np.max(np.abs(expected), axis=0, initial=0.0))
            worst = float(np.max(np.abs(getattr(compiled, name) - expected) / peaks, initial=0.0))
            assert worst <= 1e-9, f"{name}: differs by {worst:.3g} of its peak"
        else:
            np.testing.assert_allclose(getattr(compiled, name), expected, rtol=0, atol=1e-9, err_msg=name)
    if readable.currents is not None:
        np.testing.assert_allclose(compiled.currents, readable.currents, rtol=0, atol=1e-9)
    a, b = compiled.metrics(), readable.metrics()
    for key in METRIC_KEYS:
        if b[key] is None:
            assert a[key] is None, key
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key


PLACED_POLES = [[-40.0, 0.0], [-60.0, 0.0], [-116.0, 170.0], [-116.0, -170.0]]
VARIANTS = {
    "ur5 pose": (edrm.scenarios.ur5, {}),
    "ur5 pose, turning tool": (edrm.scenarios.ur5, {"orientation.rate": 0.4}),
    "ur5-position": (edrm.scenarios.ur5_position, {}),
    "paper-urdf": (edrm.scenarios.paper_urdf, {}),
    "z1-position": (edrm.scenarios.z1_position, {}),
    "p = 2": (edrm.scenarios.ur5_position, {
        "controller.alpha": [0.0, -1.0],
        "controller.gains": {"method": "place", "poles": PLACED_POLES},
    }),
    "L > 0": (edrm.scenarios.ur5_position, {"motors.L": 1e-3}),
    "payload": (edrm.scenarios.ur5, {"payload.mass": 1.5, "payload.com": [0.0, 0.02, 0.05]}),
    "saturation": (edrm.scenarios.ur5_position, {"simulation.voltage_limit": 6.0, "controller.anti_windup": "none"}),
    "ablation": (edrm.scenarios.ur5, {"controller.corrective": False}),
    "pid": (edrm.scenarios.ur5_position, {"controller.kind": "inverse-dynamics-pd",
                                           "controllers.inverse-dynamics-pd.integral_gain": 50.0}),
    "delay": (edrm.scenarios.z1_position, {"simulation.computation_delay": True}),
    "friction": (edrm.scenarios.ur5, {"friction.viscous": 0.5, "friction.coulomb": [1.0, 2.0, 1.0, 0.2, 0.2, 0.1]}),
    "step load": (edrm.scenarios.ur5_position, {
        "load": {"kind": "step", "level": [1.0, -3.0, 2.0], "start_time": 0.25},
    }),
    "sinusoidal load, L > 0": (edrm.scenarios.z1_position, {
        "load": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 3.0, "phase": 0.2}, "motors.L": 5e-4,
    }),
    # every baseline controller, on a pose task (m = 6) and a position task (m = 3)
    # sgn(s) is discontinuous at s = 0, where every run starts (hd(0) = h(0)): a start with joint speed puts s
    # far from 0, so that round-off (this core's kinematics against Pinocchio's) cannot flip the switch
    "smc, pose": (edrm.scenarios.ur5, {"controller.kind": "smc", "initial.qd": [0.1, -0.1, 0.1, 0.2, -0.2, 0.1]}),
    "smc-boundary-layer, position": (edrm.scenarios.ur5_position, {"controller.kind": "smc-boundary-layer"}),
    "tde, pose": (edrm.scenarios.ur5, {"controller.kind": "tde"}),
    "tde, position": (edrm.scenarios.z1_position, {"controller.kind": "tde"}),
    "adrc, pose": (edrm.scenarios.ur5, {"controller.kind": "adrc"}),
    "adrc, position, saturation": (edrm.scenarios.ur5_position, {
        "controller.kind": "adrc", "simulation.voltage_limit": 6.0, "controller.anti_windup": "none",
    }),
    "fourier-adaptive, pose": (edrm.scenarios.ur5, {"controller.kind": "fourier-adaptive"}),
    "fourier-adaptive, position, delay": (edrm.scenarios.z1_position, {
        "controller.kind": "fourier-adaptive", "controllers.fourier-adaptive.harmonics": 3,
        "simulation.computation_delay": True,
    }),
    # the sensor models: the controller sees quantised, noisy joints; h is logged at the true joints
    "sensors, pose": (edrm.scenarios.ur5, {
        "sensors.encoder_counts": 4096 * 16, "sensors.position_noise": 1e-5, "sensors.velocity_noise": 1e-3,
    }),
    "sensors, tde, position": (edrm.scenarios.ur5_position, {
        "controller.kind": "tde", "sensors.position_noise": 2e-6, "sensors.noise_seed": 4,
    }),
    "encoder, planar": (edrm.scenarios.paper_urdf, {"sensors.encoder_counts": 2**14}),
    # anti-windup, at a limit that binds on nearly every sample
    "anti-windup, back-calculation": (edrm.scenarios.ur5_position, {"simulation.voltage_limit": 6.0}),
    "anti-windup, conditional, pose": (edrm.scenarios.ur5, {
        "simulation.voltage_limit": 6.0, "controller.anti_windup": "conditional",
    }),
    "anti-windup, p = 2": (edrm.scenarios.ur5_position, {
        "controller.alpha": [0.0, -1.0], "controller.gains": {"method": "place", "poles": PLACED_POLES},
        "simulation.voltage_limit": 6.0,
    }),
    "anti-windup, pid": (edrm.scenarios.ur5_position, {
        "controller.kind": "inverse-dynamics-pd", "controllers.inverse-dynamics-pd.integral_gain": 50.0,
        "simulation.voltage_limit": 6.0, "controller.anti_windup": "conditional",
    }),
    "anti-windup, tde, pose": (edrm.scenarios.ur5, {"controller.kind": "tde", "simulation.voltage_limit": 6.0}),
    "anti-windup, adrc, L > 0": (edrm.scenarios.ur5_position, {
        "controller.kind": "adrc", "simulation.voltage_limit": 6.0, "motors.L": 1e-3,
    }),
    "anti-windup, fourier, back-calculation": (edrm.scenarios.z1_position, {
        "controller.kind": "fourier-adaptive", "simulation.voltage_limit": 4.0,
    }),
    "anti-windup, fourier, conditional": (edrm.scenarios.ur5_position, {
        "controller.kind": "fourier-adaptive", "simulation.voltage_limit": 6.0, "controller.anti_windup": "conditional",
    }),
}  # fmt: skip


@pytest.mark.parametrize("name", VARIANTS)
def test_compiled_equals_readable(name):
    make, changes = VARIANTS[name]
    scenario = make().with_({"simulation.duration": 0.6, **changes})
    built = scenario.build()
    assert chain_unsupported_reason(
        plant=built.plant, controller=built.controller, path=built.path, options=built.options
    ) is None  # fmt: skip
    # voltages and controller states to 1e-9 of their peaks (docs/benchmarks.md): an ADRC disturbance estimate of
    # 1e4 held to 1e-9 absolute is 1e-13 relative, below the round-off that differs between CPUs (FMA contraction)
    _assert_same(_run(scenario, "compiled"), _run(scenario, "readable"), relative_to_peak=("u", "controller_state"))


@pytest.mark.parametrize(
    ("make", "changes"),
    [
        (edrm.scenarios.ur5, {"orientation.rate": 0.4}),  # pose: the orientation error metrics too
        (
            edrm.scenarios.ur5_position,
            {"simulation.voltage_limit": 6.0, "controller.anti_windup": "none"},
        ),  # some samples at the limit
        (edrm.scenarios.paper_urdf, {}),
    ],
)
def test_metrics_accumulated_on_the_fly_equal_those_of_the_time_series(make, changes):
    from edrm.simulation._compiled_chain import chain_trial_metrics
    from edrm.studies._montecarlo import _metrics_row

    scenario = make().with_({"simulation.duration": 0.8, **changes})
    built = scenario.build()
    arguments = dict(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    code, failure_time, sums = chain_trial_metrics(**arguments)
    assert code == 0 and np.isnan(failure_time)
    pose = built.plant.arm.n_task == 6
    row = dict(zip(METRIC_KEYS, _metrics_row(sums, built.options.period, built.plant.n_joints, pose), strict=True))
    expected = simulate_closed_loop(**arguments, engine="readable").metrics()
    for key in METRIC_KEYS:
        if expected[key] is None:
            assert np.isnan(row[key]), key
        else:
            assert row[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-15), key
    if "simulation.voltage_limit" in changes:
        assert 0.0 < row["saturated_fraction"] < 1.0


def test_auto_picks_the_compiled_core_and_falls_back_with_a_reason(monkeypatch):
    from edrm.plants import _edrm_engine

    scenario = edrm.scenarios.ur5_position().with_({"simulation.duration": 0.1})
    compiled = _run(scenario, "compiled")

    def no_readable_step(*args, **kwargs):
        raise AssertionError("the readable path ran")

    monkeypatch.setattr(_edrm_engine, "rk4_step", no_readable_step)  # the readable path's integrator
    _assert_same(_run(scenario, "auto"), compiled)
    monkeypatch.undo()
    continuous = scenario.with_({"simulation.control_mode": "continuous"})
    with pytest.raises(edrm.ConfigError, match="continuous"):
        _run(continuous, "compiled")


def test_adrc_with_inductance_and_saturation_equals_readable_to_round_off():
    # ADRC's observer gain w_o^3 = 5e8 1/s^3 amplifies round-off in h: about 1e-9 V on a 6 V voltage and 1e-7
    # m/s^2 on a disturbance estimate of hundreds of m/s^2, so those two are held to 1e-9 of their peaks; the
    # joints and the task coordinates still agree to 1e-9 (m, rad)
    scenario = edrm.scenarios.ur5_position().with_({
        "simulation.duration": 0.6, "controller.kind": "adrc", "simulation.voltage_limit": 6.0,
        "controller.anti_windup": "none", "motors.L": 1e-3,
    })  # fmt: skip
    _assert_same(_run(scenario, "compiled"), _run(scenario, "readable"), relative_to_peak=("u", "controller_state"))


def test_a_time_delay_controller_with_another_period_is_refused():
    from edrm.control import TimeDelayEstimationController

    built = edrm.scenarios.ur5_position().with_({"simulation.duration": 0.1}).build()
    controller = TimeDelayEstimationController(model=built.nominal, period=2e-3)  # the simulator's: 1e-3 s
    with pytest.raises(edrm.ConfigError, match=r"controller\.period"):
        simulate_closed_loop(
            plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine="compiled",
        )  # fmt: skip


def test_a_controller_model_with_friction_and_a_load_is_followed():
    # the scenarios' controller model knows no friction and no load; a user's may (eq. 5's Cbar_hat has both)
    import dataclasses

    from edrm.models import JointFriction, StepLoad

    built = edrm.scenarios.ur5_position().with_({"simulation.duration": 0.4}).build()
    model = dataclasses.replace(
        built.controller.model, friction=JointFriction(viscous=[0.4, 0.8, 0.2], coulomb=[0.5, 1.0, 0.3]),
        load=StepLoad(level=[0.5, -1.0, 0.4], start_time=0.1),
    )  # fmt: skip
    controller = dataclasses.replace(built.controller, model=model)
    arguments = dict(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    runs = [simulate_closed_loop(**arguments, engine=engine) for engine in ("compiled", "readable")]
    _assert_same(*runs)
    plain = _run(edrm.scenarios.ur5_position().with_({"simulation.duration": 0.4}), "compiled")
    assert np.max(np.abs(plain.u - runs[0].u)) > 0.01  # the model's friction and load changed the voltages


def test_paper_urdf_on_the_compiled_core_equals_the_two_link_core():
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 2.0})
    general = edrm.scenarios.paper_urdf().with_({"simulation.duration": 2.0})
    a, b = _run(general, "compiled").metrics(), _run(scenario, "compiled").metrics()
    for key in METRIC_KEYS:
        if b[key] is not None:
            assert a[key] == pytest.approx(b[key], rel=1e-9), key


def test_a_failure_stops_at_the_same_time_with_the_same_error():
    scenario = edrm.scenarios.ur5_position().with_({"simulation.duration": 2.0, "simulation.max_joint_speed": 0.2})
    errors = []
    for engine in ("compiled", "readable"):
        with pytest.raises(edrm.errors.SimulationError) as caught:
            _run(scenario, engine)
        errors.append(caught.value)
    assert type(errors[0]) is type(errors[1]) and errors[0].time == errors[1].time
    np.testing.assert_allclose(errors[0].state, errors[1].state, atol=1e-9)
    assert errors[0].partial_result.t.size == errors[1].partial_result.t.size


def test_monte_carlo_on_ur5_is_the_same_with_one_and_two_workers():
    scenario = edrm.scenarios.ur5().with_({"simulation.duration": 0.5})
    one = monte_carlo(scenario, trials=6, seed=3, workers=1)
    two = monte_carlo(scenario, trials=6, seed=3, workers=2, _chunk_size=2)
    np.testing.assert_array_equal(one.parameters, two.parameters)
    np.testing.assert_array_equal(np.nan_to_num(one.metrics, nan=-1.0), np.nan_to_num(two.metrics, nan=-1.0))
    assert one.failures == 0 and np.unique(one.metric("rms_task_error_m")).size == 6


def test_the_benchmarks_pinocchio_loop_peer_tracks_like_the_ablation():
    # the bench's peer (eq. 11 and 14 with Pinocchio from Python, no corrective term) must be a real closed
    # loop: it ends where edrm's ablation ends, up to the orientation drift term it leaves out
    from edrm.benchmark._pinocchio_loop import pinocchio_loop

    scenario = edrm.scenarios.ur5().with_({"simulation.duration": 0.5})
    final = pinocchio_loop(scenario)
    ablation = edrm.simulate(scenario.with_({"controller.corrective": False}))
    assert np.max(np.abs(final - ablation.q[-1])) < 1e-2
    with pytest.raises(ValueError, match="joints"):
        pinocchio_loop(edrm.scenarios.ur5_position())


def test_a_ur5_study_keeps_no_time_series():
    # peak memory flat in the number of trials: one trial's time series (301 samples of x, h, u, z) are about
    # 70 kB, so keeping those of 6 more trials would raise the peak by about 400 kB
    import tracemalloc

    scenario = edrm.scenarios.ur5().with_({"simulation.duration": 0.3})
    monte_carlo(scenario, trials=2, seed=1, workers=1)  # caches (numba, the reference) filled first
    peaks = []
    for trials in (2, 8):
        tracemalloc.start()
        study = monte_carlo(scenario, trials=trials, seed=1, workers=1)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert study.failures == 0
    assert peaks[1] < peaks[0] + 100_000, peaks


def _singular_value_ratios_and_bounds(scenario):
    """Along a readable run: sigma_min / sigma_max of the scaled J, and the loop's determinant bound on it."""
    result = _run(scenario, "readable")
    arm = scenario.build().plant.arm
    ratios, bounds = [], []
    for q in result.q:
        jac = arm.singularity_jacobian(q)
        singular = np.linalg.svd(jac, compute_uv=False)
        m = jac.shape[0]
        frobenius_sq = float(np.sum(jac * jac))
        bounds.append(abs(np.linalg.det(jac)) / (np.sqrt(frobenius_sq) * (frobenius_sq / (m - 1)) ** (0.5 * (m - 1))))
        ratios.append(singular[-1] / singular[0])
    return result, np.array(ratios), np.array(bounds)


def test_where_the_singularity_bound_cannot_decide_an_svd_does_and_the_run_goes_on():
    scenario = edrm.scenarios.ur5_position().with_({"simulation.duration": 1.0})
    _, ratios, bounds = _singular_value_ratios_and_bounds(scenario)
    threshold = 0.95 * float(ratios.min())  # never singular, but the bound is below it on some samples
    assert np.sum(bounds < threshold) > 10
    variant = scenario.with_({"simulation.singularity_threshold": threshold})
    _assert_same(_run(variant, "compiled"), _run(variant, "readable"))


def test_a_singular_stop_is_at_the_same_time_with_the_same_state():
    scenario = edrm.scenarios.ur5_position().with_({"simulation.duration": 1.0})
    _, ratios, _ = _singular_value_ratios_and_bounds(scenario)
    assert ratios.min() < ratios[0] - 1e-3
    threshold = 0.5 * float(ratios.min() + ratios[0])  # regular at the start, crossed on the way
    variant = scenario.with_({"simulation.singularity_threshold": threshold})
    errors = []
    for engine in ("compiled", "readable"):
        with pytest.raises(edrm.errors.SimulationError) as caught:
            _run(variant, engine)
        errors.append(caught.value)
    assert type(errors[0]) is type(errors[1]) and errors[0].time == errors[1].time > 0.0
    assert "singular" in str(errors[0]).lower()
    np.testing.assert_allclose(errors[0].state, errors[1].state, atol=1e-9)
