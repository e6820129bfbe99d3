"""A controller written once as a ControlLaw: named in a scenario, compiled (URDF arms, the two-link arm), readable.

The laws are ``tests/control_laws.py``'s ``PD`` (no states) and ``PID`` (an integral held at the voltage limit), and
``AllocatingPD`` (``PD`` making arrays per call, so its compiled loop keeps numba's reference counting).
"""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.control import LawController
from edrm.errors import ConfigError
from edrm.simulation import simulate_closed_loop

SHORT = {"simulation.duration": 0.6}


def _arguments(scenario: edrm.Scenario) -> dict:
    built = scenario.build()
    return dict(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip


def _law_scenario(kind: str, **changes: object) -> edrm.Scenario:
    return edrm.scenarios.ur5_position().with_({"controller.kind": kind, **SHORT, **changes})


@pytest.mark.parametrize(
    ("kind", "changes", "bound"),
    [
        ("control_laws:PD", {}, 0.06),  # no feedforward of hd'': tens of millimetres
        ("control_laws:PID", {"simulation.voltage_limit": 6.0}, 0.06),  # the integral holds on the limited samples
        ("control_laws:PID", {"sensors.encoder_counts": 2**16, "sensors.position_noise": 1e-5}, 0.06),
        ("control_laws:AllocatingPD", {}, 0.06),  # its loop keeps numba's reference counting
    ],
)
def test_compiled_law_is_the_readable_law(kind, changes, bound) -> None:
    """One source per law: the compiled loop and the readable simulator give the same run to 1e-9."""
    arguments = _arguments(_law_scenario(kind, **changes))
    assert isinstance(arguments["controller"], LawController)
    compiled = simulate_closed_loop(**arguments, engine="compiled")
    readable = simulate_closed_loop(**arguments, engine="readable")
    assert compiled.t.size == readable.t.size == 601
    scale = np.max(np.abs(readable.u))
    assert np.max(np.abs(compiled.u - readable.u)) <= 1e-9 * scale
    assert np.max(np.abs(compiled.q - readable.q)) <= 1e-9
    assert np.allclose(compiled.controller_state, readable.controller_state, rtol=1e-9, atol=1e-12)
    for key, value in readable.metrics().as_dict().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
    # the laws track (a wrong sign or a wrong Jacobian diverges; the path's radius is 0.1 m)
    assert readable.metrics()["max_task_error_m"] < bound
    print(kind, readable.metrics()["max_task_error_m"], readable.metrics()["rms_task_error_m"])


@pytest.mark.parametrize(
    ("kind", "allocates"),
    [("control_laws:PD", False), ("control_laws:PID", False), ("control_laws:AllocatingPD", True)],
)
@pytest.mark.parametrize("preset", ["paper", "ur5_position"])
def test_a_law_that_allocates_is_told_from_one_that_does_not(kind, allocates, preset) -> None:
    """Only a law that makes arrays runs in a loop with reference counting (the others' loops run without)."""
    from edrm.simulation._law_core import needs_refcounting

    controller = getattr(edrm.scenarios, preset)().with_({"controller.kind": kind}).build().controller
    assert needs_refcounting(controller) is allocates


def test_a_law_with_a_rate_runs_in_continuous_time() -> None:
    """Continuous-time control integrates the law's rate: the PID's state is the integral of the task error."""
    scenario = edrm.scenarios.paper().with_(
        {"controller.kind": "control_laws:PID", "simulation.control_mode": "continuous", **SHORT}
    )
    result = edrm.simulate(scenario)
    error = result.h - result.hd  # at the control instants; the state integrates it at every RK4 stage
    period = result.t[1] - result.t[0]
    integral = np.vstack((np.zeros(2), np.cumsum(0.5 * period * (error[1:] + error[:-1]), axis=0)))
    scale = np.max(np.abs(integral))
    assert scale > 0.0
    assert np.max(np.abs(result.controller_state - integral)) <= 1e-2 * scale
    # without a rate, a law with states is refused in continuous time (its update is over a period)
    from control_laws import PID

    class NoRate(PID):
        rate = None

    controller = LawController(
        law=NoRate, kind="NoRate", parameters=PID.Parameters(), model=scenario.build().controller.model, period=period
    )
    with pytest.raises(ConfigError, match="control_mode"):
        controller.require_control_mode("continuous")


def test_pid_integral_holds_while_limited() -> None:
    """The PID's conditional integration: on every limited sample its state does not change."""
    result = edrm.simulate(_law_scenario("control_laws:PID", **{"simulation.voltage_limit": 6.0}))
    limited = np.any(np.abs(result.u) >= 6.0, axis=1)
    assert 0 < limited.sum() < limited.size - 1
    change = np.abs(np.diff(result.controller_state, axis=0)).max(axis=1)
    assert np.all(change[limited[:-1]] == 0.0)
    assert np.any(change[~limited[:-1]] > 0.0)


def test_parameters_come_from_the_table() -> None:
    """``[controller.parameters]`` reaches the law: a softer PD tracks worse, on the compiled core."""
    stiff = edrm.simulate(_law_scenario("control_laws:PD", **{"controller.parameters": {"kp": 8000.0}}))
    soft = edrm.simulate(_law_scenario("control_laws:PD", **{"controller.parameters": {"kp": 1000.0}}))
    assert soft.metrics()["rms_task_error_m"] > 2.0 * stiff.metrics()["rms_task_error_m"]


def test_a_law_from_a_toml_file(tmp_path) -> None:
    text = _law_scenario("control_laws:PD", **{"controller.parameters": {"kp": 5000.0}}).to_toml()
    assert "[controller.parameters]" in text
    file = tmp_path / "mine.toml"
    file.write_text(text)
    scenario = edrm.load_scenario(file)
    controller = scenario.build().controller
    assert isinstance(controller, LawController) and controller.parameters.kp == 5000.0
    assert 'kind = "control_laws:PD"' in scenario.to_toml()


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        (
            {"controller.kind": "control_laws:PD", "controller.parameters": {"kq": 1.0}},
            ["controller.parameters.kq", "kp"],
        ),
        (
            {"controller.kind": "control_laws:PD", "controller.parameters": {"kp": -1.0}},
            ["controller.parameters.kp", "-1"],
        ),
        ({"controller.kind": "no_such_module_xyz:PD"}, ["no_such_module_xyz", "import"]),
        ({"controller.kind": "control_laws:Missing"}, ["has no 'Missing'"]),
        ({"controller.kind": "control_laws:NotALaw"}, ["not a subclass of edrm.control.ControlLaw"]),
        ({"controller.kind": "control_laws:NoVoltages"}, ["voltages"]),
        ({"controller.kind": "pid"}, ["'pid' is not a controller", "module:ClassName"]),
        ({"controller.kind": "smc", "controller.parameters": {"kp": 1.0}}, ["controller.parameters", "built-in"]),
    ],
)
def test_bad_law_input_is_a_clear_error(changes, words) -> None:
    with pytest.raises(ConfigError) as caught:
        edrm.scenarios.ur5_position().with_(changes).build()
    for word in words:
        assert word in str(caught.value)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        # the voltage limit (the integral holds), friction and a step load on plant and nominal model
        {
            "simulation.voltage_limit": 12.0,
            "friction.viscous": 0.05,
            "friction.coulomb": 0.1,
            "load.kind": "step",
            "load.level": [1.0, 0.5],
            "load.start_time": 0.2,
        },
        # quantised, noisy measurements and a computation delay
        {
            "sensors.encoder_counts": 2**14,
            "sensors.position_noise": 1e-5,
            "sensors.velocity_noise": 1e-4,
            "simulation.computation_delay": True,
        },
        # the motors' inductance in the plant (L > 0), with the drives' current limit
        {"motors.L": 1e-3, "motors.current_limit": 10.0},  # at the current limit on about 18 % of the samples
    ],
    ids=["plain", "limits-friction-load", "sensors-delay", "inductance-current-limit"],
)
def test_a_law_on_the_two_link_arm_runs_on_the_two_link_core(capsys, changes) -> None:
    """``paper``'s closed-form arm: the law in the two-link core, with each plant option, = readable to 1e-9."""
    from edrm.simulation import _compiled

    scenario = edrm.scenarios.paper().with_({"controller.kind": "control_laws:PID", "simulation.duration": 0.5,
                                             **changes})  # fmt: skip
    arguments = _arguments(scenario)
    assert _compiled.unsupported_reason(**{key: arguments[key] for key in ("plant", "controller", "path", "options")}) \
        is None  # fmt: skip
    compiled = simulate_closed_loop(**arguments, engine="compiled")
    assert "readable" not in capsys.readouterr().err  # no fallback notice
    readable = simulate_closed_loop(**arguments, engine="readable")  # the two-link closed form of eq. (38)
    assert compiled.joint_names == readable.joint_names == ("q1", "q2")
    assert compiled.t.size == readable.t.size == 501
    assert np.max(np.abs(compiled.u - readable.u)) <= 1e-9 * np.max(np.abs(readable.u))
    assert np.max(np.abs(compiled.q - readable.q)) <= 1e-9
    assert np.allclose(compiled.controller_state, readable.controller_state, rtol=1e-9, atol=1e-12)
    for key, value in readable.metrics().as_dict().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
    assert readable.metrics()["max_task_error_m"] < 0.02


def test_a_two_link_monte_carlo_of_a_law_runs_its_trials_in_lockstep_batches() -> None:
    """The two-link core runs a law's trials in batches: each equals its plant's readable run and its own rerun."""
    from edrm.studies import monte_carlo, monte_carlo_trial
    from edrm.studies._montecarlo import _prepare, sampled_plant

    scenario = edrm.scenarios.paper().with_({"controller.kind": "control_laws:PID", "simulation.duration": 0.3,
                                             "simulation.voltage_limit": 12.0})  # fmt: skip
    study = monte_carlo(scenario, trials=5, seed=5, workers=1)
    work = _prepare(scenario, None)
    assert work["readable"] is None and work["kernel"][0].py_func.__name__ == "run_law_batch_plain"
    built = scenario.build()
    rms = study.columns()["rms_task_error_m"]
    for trial in (1, 4):
        plant = sampled_plant(built.plant, work["sampler"].labels, study.parameters[trial])
        alone = simulate_closed_loop(
            plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine="readable",
        )  # fmt: skip
        assert rms[trial] == pytest.approx(alone.metrics()["rms_task_error_m"], rel=1e-9)
        rerun = monte_carlo_trial(scenario, seed=int(study.trial_seeds[trial]))  # a batch of one
        assert rerun.metrics is not None and rerun.metrics["rms_task_error_m"] == rms[trial]


def test_a_law_in_a_monte_carlo_study_with_workers() -> None:
    """Spawned workers import the law's module by name; the trials equal the single runs of their plants."""
    from edrm.studies import monte_carlo, monte_carlo_trial

    scenario = _law_scenario("control_laws:PD", **{"simulation.duration": 0.3})
    one = monte_carlo(scenario, trials=4, seed=7, workers=1)
    two = monte_carlo(scenario, trials=4, seed=7, workers=2, start_method="spawn", _chunk_size=1)
    assert np.array_equal(one.metrics, two.metrics, equal_nan=True)  # NaN: the orientation metrics of a position task
    assert np.all(np.isfinite(one.columns()["rms_task_error_m"]))
    again = monte_carlo_trial(scenario, seed=int(one.trial_seeds[2]))
    assert again.metrics is not None
    assert again.metrics["rms_task_error_m"] == pytest.approx(one.columns()["rms_task_error_m"][2], rel=1e-12)


def test_compare_runs_a_law_beside_the_built_ins() -> None:
    """``controllers`` takes a ControlLaw's kind: one more row, the same run as a single simulation of it."""
    from edrm.studies import compare

    scenario = _law_scenario("control_laws:PID", **{"controller.parameters": {"ki": 1e4}, "simulation.duration": 0.3})
    comparison = compare(scenario, controllers="inverse-dynamics-pd,control_laws:PID", trials=0, workers=1)
    assert comparison.controllers == ("inverse-dynamics-pd", "control_laws:PID")
    alone = edrm.simulate(scenario)
    assert comparison.results["control_laws:PID"].metrics()["rms_task_error_m"] == alone.metrics()["rms_task_error_m"]
    # the built-in's variant leaves out the law's [controller.parameters] (a built-in refuses them)
    pd = edrm.simulate(scenario.with_({"controller.kind": "inverse-dynamics-pd", "controller.parameters": {}}))
    assert comparison.results["inverse-dynamics-pd"].metrics()["rms_task_error_m"] == pd.metrics()["rms_task_error_m"]


def test_tune_searches_a_laws_declared_space() -> None:
    from edrm.studies import tune

    scenario = _law_scenario("control_laws:PD", **{"simulation.duration": 0.3})
    result = tune(scenario, trials=2, budget=4, workers=1)
    assert result.space.names == ("kp", "kd")
    assert tuple(result.gains[0]) == pytest.approx((4000.0, 120.0), rel=1e-12)  # evaluation 0: the defaults
    tuned = result.tuned_scenario.controller.parameters
    assert 500.0 <= tuned["kp"] <= 20000.0 and 10.0 <= tuned["kd"] <= 1000.0
    assert result.best_objective[-1] <= result.best_objective[0]


def test_edrm_run_says_which_module_it_imports(tmp_path) -> None:
    import os
    import subprocess
    import sys
    from pathlib import Path

    file = tmp_path / "mine.toml"
    file.write_text(_law_scenario("control_laws:PD", **{"simulation.duration": 0.1}).to_toml())
    environment = {**os.environ, "PYTHONPATH": str(Path(__file__).parent), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", "from edrm.cli import main; main()", "run", str(file), "--out", str(tmp_path / "out")],
        capture_output=True, text=True, env=environment, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "importing 'control_laws' (this runs its code)" in done.stdout
    assert (tmp_path / "out" / "metrics.json").is_file()


@pytest.mark.parametrize(
    ("preset", "kind", "words"),
    [
        ("ur5-position", "control_laws:NaNVoltages", ["u[0]", "nan at t = 0", "the voltages must be finite"]),
        ("ur5-position", "control_laws:NotCompilable", ["numba cannot compile the law", "control_laws.py, line"]),
        # the two-link core's preflight (its compile error takes numba two minutes to reach: the same helper)
        ("paper", "control_laws:NaNVoltages", ["u[0]", "nan at t = 0", "the voltages must be finite"]),
    ],
)
def test_a_bad_law_stops_before_the_run_and_before_a_study(preset, kind, words) -> None:
    from edrm.studies import monte_carlo

    scenario = edrm.scenarios.preset(preset).with_({"controller.kind": kind, "simulation.duration": 0.1})
    for start in (lambda: edrm.simulate(scenario), lambda: monte_carlo(scenario, trials=2, workers=1)):
        with pytest.raises(ConfigError) as caught:
            start()
        assert kind in str(caught.value)
        for word in words:
            assert word in str(caught.value), str(caught.value)


def test_an_installed_entry_point_names_a_law(tmp_path, monkeypatch) -> None:
    """A package's ``[project.entry-points."edrm.controllers"]`` entry: its name is a kind, and the page offers it."""
    import sys

    from edrm.app._session import page_controls
    from edrm.control._registry import entry_point_names

    info = tmp_path / "my_controllers-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-controllers\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[edrm.controllers]\npd-installed = control_laws:PD\n")
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    assert "pd-installed" in entry_point_names()
    scenario = edrm.scenarios.ur5_position().with_({"controller.kind": "pd-installed", **SHORT})
    controller = scenario.build().controller
    assert isinstance(controller, LawController) and controller.law.__name__ == "PD"
    kinds = next(control for control in page_controls(edrm.scenarios.paper()) if control.key == "controller.kind")
    assert "pd-installed" in kinds.choices and "control_laws:PD" not in kinds.choices


def test_an_edited_law_gets_a_new_cache_identity(tmp_path, monkeypatch) -> None:
    """The compiled loop is cached under the law's name and its module's source: an edit must never load stale code."""
    import importlib
    import sys

    from edrm.control._law import law_identity
    from edrm.simulation._law_cache import kernel_sources_digest

    source = (
        "from edrm.control import ControlLaw\n\n\nclass Zero(ControlLaw):\n    @staticmethod\n"
        "    def voltages(gains, t, view, reference, state, out):\n        for j in range(out.size):\n"
        "            out[j] = {value}\n"
    )
    (tmp_path / "edited_law.py").write_text(source.format(value="0.0"))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("edited_law")
    first = law_identity(module.Zero)
    assert first.startswith("edited_law:Zero:") and law_identity(module.Zero) == first  # stable while unchanged
    (tmp_path / "edited_law.py").write_text(source.format(value="1.0"))
    module = importlib.reload(module)
    assert law_identity(module.Zero) != first
    sys.modules.pop("edited_law", None)
    assert len(kernel_sources_digest()) == 16  # edrm's own kernels are part of every loop's key too


def test_a_sweep_over_a_laws_parameter(tmp_path) -> None:
    """``--vary controller.parameters.kp=...``: each cell's rows equal that cell's Monte Carlo study of the law."""
    from edrm.studies import monte_carlo, sweep

    scenario = _law_scenario("control_laws:PD", **{"simulation.duration": 0.2})
    result = sweep(scenario, ["controller.parameters.kp=2000,8000"], trials=2, seed=3, out=tmp_path / "s", workers=0)
    table = result.table
    assert table.num_rows == 4 and set(table.column("status").to_pylist()) == {"ok"}
    kps = table.column("controller.parameters.kp").to_pylist()
    errors = table.column("rms_task_error_m").to_pylist()
    for kp in (2000, 8000):
        cell = [error for value, error in zip(kps, errors, strict=True) if value == kp]
        alone = monte_carlo(scenario.with_({"controller.parameters.kp": float(kp)}), trials=2, seed=3, workers=1)
        assert cell == list(alone.columns()["rms_task_error_m"])
    assert errors[0] > errors[2]  # the softer PD tracks worse
