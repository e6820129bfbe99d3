"""The compiled core agrees with the readable path, and is chosen (or not) as documented."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import edrm
from edrm.control import Controller, InverseDynamicsPD, ReferenceSample, TaskSpaceRobustController
from edrm.simulation import simulate_closed_loop
from edrm.trajectories import FunctionPath, PointPath

SHORT = {"simulation.duration": 2.0}
P2 = {
    "controller.alpha": [0.0, 0.0],
    "controller.gains": {
        "method": "place",
        "poles": [[-40.0, 0.0], [-60.0, 0.0], [-116.21, 172.91], [-116.21, -172.91]],
    },
}

CASES = {
    "paper p=1": {},
    "p=2": P2,
    "p=2, alpha != 0": {**P2, "controller.alpha": [0.0, -(2 * np.pi * 0.5) ** 2]},
    "inductance": {"motors.L": 1e-3},
    "inductance p=2": {**P2, "motors.L": 5e-4},
    "saturation": {"simulation.voltage_limit": 15.0, "controller.anti_windup": "none"},
    "saturation + inductance": {"simulation.voltage_limit": 20.0, "controller.anti_windup": "none", "motors.L": 1e-3},
    "ablation": {"controller.corrective": False},
    "ablation + inductance": {"controller.corrective": False, "motors.L": 1e-3},
    "friction and step load": {"friction.viscous": [0.1, 0.05], "friction.coulomb": [0.2, 0.1],
                               "load": {"kind": "step", "level": [0.5, -0.3], "start_time": 0.7}},
    "sinusoidal load": {"load": {"kind": "sinusoid", "amplitude": [0.4, 0.2], "frequency": 3.0, "phase": 0.3}},
    "point path, 500 Hz, substeps": {"path": {"kind": "point", "target": [0.45, 0.25]},
                                     "simulation.control_rate": 500.0, "simulation.substeps": 3},
    "per-joint motors and per-axis gains": {"motors.R": [1.0, 1.3], "motors.Km": [0.03, 0.04],
                                            "controller.a0": [8000.0, 6000.0], "controller.a1": [80.0, 70.0]},
    # anti-windup at a limit that binds on most samples (3 V) and in the start-up transient (12 V)
    "12 V, back-calculation": {"simulation.voltage_limit": 12.0},
    "3 V, back-calculation": {"simulation.voltage_limit": 3.0},
    "3 V, conditional": {"simulation.voltage_limit": 3.0, "controller.anti_windup": "conditional"},
    "3 V, back-calculation, p=2, unstable a(s)": {**P2, "controller.alpha": [2.0, -1.0],
                                                  "simulation.voltage_limit": 3.0},
    "3 V, conditional, p=2, unstable a(s)": {**P2, "controller.alpha": [2.0, -1.0], "simulation.voltage_limit": 3.0,
                                             "controller.anti_windup": "conditional"},
    "12 V, back-calculation, inductance, delay": {"simulation.voltage_limit": 12.0, "motors.L": 1e-3,
                                                  "simulation.computation_delay": True},
}  # fmt: skip


def _run(scenario, engine):
    return _run_built(scenario.build(), engine)


def _run_built(built, engine):
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine=engine,
    )  # fmt: skip


@pytest.mark.parametrize("changes", CASES.values(), ids=CASES.keys())
def test_compiled_matches_readable(changes):
    scenario = edrm.scenarios.paper().with_({**SHORT, **changes})
    compiled, readable = _run(scenario, "compiled"), _run(scenario, "readable")
    compiled_metrics, readable_metrics = compiled.metrics(), readable.metrics()
    for key in readable_metrics:
        assert compiled_metrics[key] == pytest.approx(readable_metrics[key], rel=1e-9, abs=1e-300), key
    # time series to 1e-9 m (positions) and the same relative size for everything else
    np.testing.assert_array_equal(compiled.t, readable.t)
    np.testing.assert_allclose(compiled.h, readable.h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.hd, readable.hd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.path, readable.path, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.q, readable.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.u, readable.u, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(readable.u))))
    np.testing.assert_allclose(compiled.controller_state, readable.controller_state, rtol=0, atol=1e-9)
    assert (compiled.currents is None) == (readable.currents is None)
    if readable.currents is not None:
        np.testing.assert_allclose(
            compiled.currents, readable.currents, rtol=0, atol=1e-9 * np.max(np.abs(readable.currents))
        )


@pytest.mark.slow  # the readable path over the full 10 s (about 4 s here)
def test_full_paper_run_agrees():
    scenario = edrm.scenarios.paper()
    compiled, readable = _run(scenario, "compiled"), _run(scenario, "readable")
    for key, value in readable.metrics().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9), key
    assert np.max(np.abs(compiled.h - readable.h)) < 1e-9


def _unreachable_target(built):
    # a set point beyond l1 + l2 = 1.0809 m pulls the arm straight into the singularity; a scenario
    # cannot ask for it (refused when read), so it is swapped in after building
    return dataclasses.replace(built, path=PointPath(target=[1.1, 0.1]))


@pytest.mark.parametrize(
    ("changes", "modify", "error"),
    [
        (
            {"path": {"kind": "point", "target": [0.9, 0.1]}, "initial.q": [-0.6148, 1.1825], "controller.a0": 100.0,
             "controller.a1": 20.0, "controller.corrective": False, "simulation.singularity_threshold": 0.01},
            _unreachable_target,
            edrm.SingularityError,
        ),
        ({"nominal.factors": {"Km": 1e-3}}, None, edrm.DivergenceError),
        ({"simulation.max_joint_speed": 0.5}, None, edrm.DivergenceError),
    ],
    ids=["singularity", "nominal Km 1e-3", "speed limit"],
)  # fmt: skip
def test_failures_are_reported_alike(changes, modify, error):
    built = edrm.scenarios.paper().with_({"simulation.duration": 3.0, **changes}).build()
    if modify is not None:
        built = modify(built)
    with pytest.raises(error) as compiled_info:
        _run_built(built, "compiled")
    with pytest.raises(error) as readable_info:
        _run_built(built, "readable")
    compiled_error, readable_error = compiled_info.value, readable_info.value
    assert 0.0 < readable_error.time < 3.0
    assert compiled_error.time == pytest.approx(readable_error.time, abs=1e-12)
    np.testing.assert_allclose(compiled_error.state, readable_error.state, rtol=1e-7, atol=1e-9)
    assert compiled_error.partial_result.t.size == readable_error.partial_result.t.size
    assert "t =" in str(compiled_error)


def test_auto_picks_compiled_for_built_in_parts(capsys):
    scenario = edrm.scenarios.paper().with_(SHORT)
    auto = edrm.simulate(scenario)
    assert capsys.readouterr().err.count("readable") == 0
    np.testing.assert_array_equal(auto.u, _run(scenario, "compiled").u)


class _WrappedController(Controller):
    """A user controller: delegates to the paper's, so the numbers must not change."""

    def __init__(self, inner: TaskSpaceRobustController) -> None:
        self.inner = inner

    @property
    def n_states(self) -> int:
        return self.inner.n_states

    def evaluate(self, t, q, qd, reference, state):
        return self.inner.evaluate(t, q, qd, reference, state)

    def sampled_update(self, state, evaluation, period):
        return self.inner.sampled_update(state, evaluation, period)


def test_user_controller_falls_back_with_a_one_line_notice(capsys):
    built = edrm.scenarios.paper().with_({"simulation.duration": 0.3}).build()
    result = simulate_closed_loop(
        plant=built.plant, controller=_WrappedController(built.controller), path=built.path,
        reference_model=built.reference_model, initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    notice = capsys.readouterr().err.strip().splitlines()
    assert len(notice) == 1 and "readable" in notice[0] and "_WrappedController" in notice[0]
    reference = _run(edrm.scenarios.paper().with_({"simulation.duration": 0.3}), "readable")
    np.testing.assert_array_equal(result.u, reference.u)
    with pytest.raises(edrm.ConfigError, match="compiled"):
        simulate_closed_loop(
            plant=built.plant, controller=_WrappedController(built.controller), path=built.path,
            reference_model=built.reference_model, initial_state=built.initial_state, options=built.options,
            engine="compiled",
        )  # fmt: skip


def test_user_path_falls_back(capsys):
    built = edrm.scenarios.paper().with_({"simulation.duration": 0.2}).build()
    circle = built.path
    user_path = FunctionPath(position=circle.position, velocity=circle.velocity, acceleration=circle.acceleration)
    result = simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=user_path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    assert "FunctionPath" in capsys.readouterr().err
    compiled = _run(edrm.scenarios.paper().with_({"simulation.duration": 0.2}), "compiled")
    np.testing.assert_allclose(result.h, compiled.h, atol=1e-12)


def test_unknown_engine_is_rejected():
    built = edrm.scenarios.paper().with_({"simulation.duration": 0.01}).build()
    with pytest.raises(edrm.ConfigError, match="engine"):
        simulate_closed_loop(
            plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine="fast",
        )  # fmt: skip


REALISM = {
    "encoder": {"sensors.encoder_counts": 4096},
    "noise": {"sensors.position_noise": 1e-5, "sensors.velocity_noise": 1e-3, "sensors.noise_seed": 5},
    "encoder + noise + delay": {"sensors.encoder_counts": 20000, "sensors.velocity_noise": 5e-4,
                                "simulation.computation_delay": True},
    "delay": {"simulation.computation_delay": True},
    "delay + inductance + load": {"simulation.computation_delay": True, "motors.L": 1e-3,
                                  "load": {"kind": "step", "level": [0.3, 0.1]}},
}  # fmt: skip


@pytest.mark.parametrize("changes", REALISM.values(), ids=REALISM.keys())
def test_realism_options_agree_between_paths(changes):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 1.0, **changes})
    compiled, readable = _run(scenario, "compiled"), _run(scenario, "readable")
    for key, value in readable.metrics().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9, abs=1e-300), key
    np.testing.assert_allclose(compiled.h, readable.h, rtol=0, atol=1e-9)


def _controller_outputs(built, result) -> np.ndarray:
    """The voltages the run's controller computes at each logged sample, shape (K, n), V.

    Evaluated afresh on the run's own logged ``q``, ``q'`` and controller states, with the
    reference model (16) solved on the logged grid from ``hd(0) = h(0)``, ``hd'(0) = 0``.
    """
    m = built.plant.arm.n_task
    model = built.reference_model
    reference = model.solve(built.path, result.t, np.concatenate((result.h[0], np.zeros(m))))
    outputs = np.empty_like(result.u)
    for k, t in enumerate(result.t):
        vd = result.path[k]
        sample = ReferenceSample(vd, reference[k, :m], reference[k, m:], model.acceleration(reference[k], vd))
        evaluation = built.controller.evaluate(float(t), result.q[k], result.qd[k], sample, result.controller_state[k])
        outputs[k] = evaluation.voltages
    return outputs


@pytest.mark.parametrize("engine", ["readable", "compiled"])
def test_computation_delay_applies_each_voltage_exactly_one_sample_late(engine):
    """With ``simulation.computation_delay`` the voltage held from t_(k+1) is the one computed at t_k.

    The controller is evaluated on the delayed run's own logged states: its output at sample k
    must be the logged (applied) u at k + 1, and u(0) = 0 (nothing was computed before t = 0).
    The readable path logs the very floats it evaluated, so the match is exact; the compiled core
    computes the same law in its own code, so it matches to round-off. Without the delay the
    same reconstruction gives u at k itself, which checks the reconstruction.
    """
    base = edrm.scenarios.paper().with_({"simulation.duration": 0.2})
    built = base.with_({"simulation.computation_delay": True}).build()
    delayed = _run_built(built, engine)
    computed = _controller_outputs(built, delayed)
    scale = np.max(np.abs(computed))
    tolerance = 0.0 if engine == "readable" else 1e-12 * scale
    np.testing.assert_array_equal(delayed.u[0], [0.0, 0.0])
    np.testing.assert_allclose(delayed.u[1:], computed[:-1], rtol=0, atol=tolerance)
    # the shift is not vacuous: u moves from one sample to the next by far more than the tolerance
    assert np.max(np.abs(delayed.u[1:] - computed[1:])) > 1e-4 * scale
    undelayed_built = base.build()
    undelayed = _run_built(undelayed_built, engine)
    np.testing.assert_allclose(undelayed.u, _controller_outputs(undelayed_built, undelayed), rtol=0, atol=tolerance)


def test_readable_inverse_dynamics_pd_is_the_compiled_ablation():
    """Two code paths, one law: the readable ``InverseDynamicsPD`` class and the compiled paper
    controller with ``controller.corrective = false`` (mu = 0) give the same run to round-off.
    """
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 2.0})
    built = scenario.build()
    pd = InverseDynamicsPD(model=built.nominal, a0=built.controller.a0, a1=built.controller.a1)
    readable = _run_built(dataclasses.replace(built, controller=pd), "readable")
    ablation = _run(scenario.with_({"controller.corrective": False}), "compiled")
    scale = np.max(np.abs(ablation.u))
    np.testing.assert_allclose(readable.u, ablation.u, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(readable.h, ablation.h, rtol=0, atol=1e-9)
    # and the comparison can tell controllers apart: the corrective term changes u by far more
    proposed = _run(scenario, "compiled")
    assert np.max(np.abs(proposed.u - ablation.u)) > 1e-3 * scale


def test_encoder_quantisation_is_what_the_controller_sees():
    counts = 1024
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.5, "sensors.encoder_counts": counts})
    coarse = edrm.simulate(scenario).metrics().rms_task_error_m
    fine = edrm.simulate(scenario.with_({"sensors.encoder_counts": 2**22})).metrics().rms_task_error_m
    exact = edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 0.5})).metrics().rms_task_error_m
    assert coarse > 3 * exact  # 6 mrad steps are visible in a micrometre-level tracking error
    assert fine == pytest.approx(exact, rel=0.05)


def test_sensor_options_reject_continuous_mode_and_bad_values():
    with pytest.raises(edrm.ConfigError, match="continuous"):
        edrm.scenarios.paper().with_({"simulation.control_mode": "continuous", "sensors.position_noise": 1e-4})
    with pytest.raises(edrm.ConfigError, match=r"sensors\.encoder_counts"):
        edrm.scenarios.paper().with_({"sensors.encoder_counts": 0})
    with pytest.raises(edrm.ConfigError, match=r"sensors\.position_noise"):
        edrm.scenarios.paper().with_({"sensors.position_noise": -1.0})


BASELINES = {
    "smc-boundary-layer": {"controller.kind": "smc-boundary-layer"},
    "tde": {"controller.kind": "tde"},
    "adrc": {"controller.kind": "adrc"},
    "fourier-adaptive": {"controller.kind": "fourier-adaptive"},
    "inverse-dynamics-pd with integral": {"controller.kind": "inverse-dynamics-pd",
                                          "controllers.inverse-dynamics-pd.integral_gain": 30.0},
    "adrc + friction + step load": {"controller.kind": "adrc", "friction.viscous": [0.05, 0.02],
                                    "load": {"kind": "step", "level": [0.3, 0.1]}},
    "smc-boundary-layer + inductance": {"controller.kind": "smc-boundary-layer", "motors.L": 1e-3},
    "tde + fine encoder": {"controller.kind": "tde", "sensors.encoder_counts": 2**24},
    "smc-boundary-layer + delay + noise": {"controller.kind": "smc-boundary-layer",
                                           "simulation.computation_delay": True, "sensors.velocity_noise": 1e-4},
    "fourier + saturation": {"controller.kind": "fourier-adaptive", "simulation.voltage_limit": 40.0,
                             "controller.anti_windup": "none"},
    **{
        f"{kind}, 3 V, {mode}": {"controller.kind": kind, "simulation.voltage_limit": 3.0,
                                 "controller.anti_windup": mode, **extra}
        for kind, extra in (("inverse-dynamics-pd", {"controllers.inverse-dynamics-pd.integral_gain": 30.0}),
                            ("tde", {}), ("adrc", {}), ("fourier-adaptive", {}))
        for mode in ("back-calculation", "conditional")
    },
}  # fmt: skip


@pytest.mark.parametrize("changes", BASELINES.values(), ids=BASELINES.keys())
def test_compiled_baselines_match_readable(changes):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 1.5, **changes})
    compiled, readable = _run(scenario, "compiled"), _run(scenario, "readable")
    for key, value in readable.metrics().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9, abs=1e-300), key
    np.testing.assert_allclose(compiled.h, readable.h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.u, readable.u, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(readable.u))))
    scale = max(1.0, np.max(np.abs(readable.controller_state))) if readable.controller_state.size else 1.0
    np.testing.assert_allclose(compiled.controller_state, readable.controller_state, rtol=0, atol=1e-9 * scale)


def test_compiled_switching_smc_matches_readable_statistically():
    # the switching law amplifies round-off: sgn(s) flips differently once s is within round-off of
    # zero, so the two paths cannot agree sample by sample; their statistics must
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 2.0, "controller.kind": "smc"})
    compiled, readable = _run(scenario, "compiled").metrics(), _run(scenario, "readable").metrics()
    for key in ("rms_task_error_m", "rms_voltage_V", "voltage_total_variation_V", "max_abs_voltage_V"):
        assert compiled[key] == pytest.approx(readable[key], rel=0.1), key


def test_monte_carlo_runs_baselines_on_the_compiled_core(capsys):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.5, "controller.kind": "adrc"})
    study = edrm.monte_carlo(scenario, trials=4, seed=2, workers=1)
    assert "readable" not in capsys.readouterr().err
    from edrm.studies import resimulate_trial

    rerun = resimulate_trial(scenario, seed=int(study.trial_seeds[1]))
    assert rerun.metrics().rms_task_error_m == pytest.approx(study.metric("rms_task_error_m")[1], rel=1e-12)
