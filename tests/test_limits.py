"""Limits and validation: memory, progress of long compiled runs, file encodings, the whole path in the
workspace, stable designs, and no bare numpy / Python errors reaching a user.
"""

from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest
from typer.testing import CliRunner

import edrm
from edrm.config import Scenario, scenario_from_toml
from edrm.control import ReferenceSample, SlidingModeController
from edrm.models import TwoLinkPlanarArm
from edrm.simulation import SimulationOptions, SimulationResult, _compiled, _options, simulate_closed_loop
from edrm.simulation._options import SINGLE_RUN_USE_FACTOR
from edrm.trajectories import CirclePath, FunctionPath

runner = CliRunner()


def _run(scenario, engine="auto", **overrides):
    built = scenario.build()
    arguments = dict(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine=engine,
    )  # fmt: skip
    return simulate_closed_loop(**{**arguments, **overrides})


def _clean(error: BaseException) -> str:
    """The message of a ConfigError that carries no chained library exception."""
    assert type(error) is edrm.ConfigError, type(error)
    assert error.__cause__ is None
    assert error.__context__ is None or error.__suppress_context__
    return str(error)


def _cli(*arguments):
    from edrm.cli import app

    return runner.invoke(app, [str(a) for a in arguments])


# ------------------------------------------------------------------------------------------------
# 1. a run whose log would not fit in memory is refused before any work
# ------------------------------------------------------------------------------------------------


@pytest.fixture
def memory(monkeypatch):
    """Set the memory "available now" (bytes); the budget is half of it."""

    def set_available(available: int) -> None:
        monkeypatch.setattr(_options, "available_memory_bytes", lambda: available)
        monkeypatch.setattr(_options, "ALWAYS_AFFORDABLE_BYTES", 0)  # these tests use tiny budgets

    return set_available


def test_small_runs_do_not_ask_the_system_for_its_memory(monkeypatch):
    def unreadable() -> int:
        raise AssertionError("read the system's memory for a small run")

    monkeypatch.setattr(_options, "available_memory_bytes", unreadable)
    assert edrm.simulate(edrm.scenarios.paper()).t.size == 10_001  # 10,001 x 17 x 8 bytes: 1.4 MB
    with pytest.raises(AssertionError, match="small run"):  # above the floor it does ask
        edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 1000.0}))


def test_a_horizon_of_1e9_s_is_refused_before_any_work(monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the run started")

    monkeypatch.setattr(_compiled, "reference_trajectory", no_work)
    with pytest.raises(edrm.ConfigError) as info:
        edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 1e9}))
    message = _clean(info.value)
    samples = 10**12 + 1
    # the compiled path's arrays of the paper: x (4), h (2), u (2), filter states (2), [hd, hd'] and Vd (6), t (1),
    # times the single run's share for writing and drawing them
    for part in ("simulation.duration", "simulation.control_rate", "1e+09 s", f"{samples:,} samples x 17 values",
                 f"x {SINGLE_RUN_USE_FACTOR:g} for writing and drawing them",
                 f"{samples * 17 * 8 * SINGLE_RUN_USE_FACTOR / 2**40:.3g} TiB", "Monte Carlo"):  # fmt: skip
        assert part in message, message


def test_a_control_rate_of_1e7_hz_over_10_s_is_refused(memory):
    memory(16 * 2**30)  # a budget of 8 GiB: the log needs 12.7 GiB, 31.7 GiB with writing and drawing it
    with pytest.raises(edrm.ConfigError) as info:
        edrm.simulate(edrm.scenarios.paper().with_({"simulation.control_rate": 1e7}))
    message = _clean(info.value)
    needed = f"{(10**8 + 1) * 17 * 8 * SINGLE_RUN_USE_FACTOR / 2**30:.3g} GiB"
    assert "simulation.control_rate" in message and needed in message and "8 GiB" in message, message


def test_the_budget_is_half_the_available_memory_to_the_byte(memory):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.1})
    size = int(101 * 17 * 8 * SINGLE_RUN_USE_FACTOR)  # samples x values x bytes on the compiled path, x its use
    memory(2 * size)
    assert _run(scenario).t.size == 101
    memory(2 * size - 2)
    with pytest.raises(edrm.ConfigError, match=r"simulation\.duration"):
        _run(scenario)


def test_the_readable_path_counts_its_own_arrays(memory):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.1})
    # log 15 values, reference model 37 (grid, [hd, hd'], Vd, 6 quadrature nodes with their path values and a copy)
    memory(2 * int(101 * 52 * 8 * SINGLE_RUN_USE_FACTOR) - 2)
    with pytest.raises(edrm.ConfigError) as info:
        _run(scenario, engine="readable")
    assert "101 samples x 52 values" in _clean(info.value)


def test_monte_carlo_is_not_refused_for_the_log_only_for_its_reference(memory):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.1})
    memory(2 * int(101 * 17 * 8 * SINGLE_RUN_USE_FACTOR) - 2)  # a single run does not fit ...
    with pytest.raises(edrm.ConfigError):
        edrm.simulate(scenario)
    study = edrm.monte_carlo(scenario, trials=2, seed=0, workers=1)  # ... a study, which keeps metrics, does
    assert list(study.status) == ["ok", "ok"]
    memory(2 * 101 * 6 * 8 - 2)  # but not when its reference trajectory ([hd, hd'], Vd) does not fit
    with pytest.raises(edrm.ConfigError) as info:
        edrm.monte_carlo(scenario, trials=2, seed=0, workers=1)
    message = _clean(info.value)
    assert "reference trajectory" in message and "101 samples x 6 values" in message


def test_the_cli_run_refuses_a_log_that_does_not_fit(tmp_path):
    file = tmp_path / "long.toml"
    file.write_text("[simulation]\nduration = 1e9\n", encoding="utf-8")
    result = _cli("run", file, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert "simulation.duration" in result.output and "TiB" in result.output
    assert "Traceback" not in result.output


# ------------------------------------------------------------------------------------------------
# 2. long compiled runs report progress; the segments do not change a bit
# ------------------------------------------------------------------------------------------------

SEGMENT_CASES = {
    "paper": {},
    "delay, noise, encoder, saturation": {
        "simulation.computation_delay": True, "sensors.position_noise": 1e-5, "sensors.velocity_noise": 1e-3,
        "sensors.encoder_counts": 20000, "simulation.voltage_limit": 18.0, "controller.anti_windup": "none",
    },
    "inductance, friction, load, p = 2": {
        "motors.L": 1e-3, "friction.viscous": [0.1, 0.05],
        "load": {"kind": "step", "level": [0.3, 0.1], "start_time": 0.1}, "controller.alpha": [0.0, 0.0],
        "controller.gains": {
            "method": "place", "poles": [[-40.0, 0.0], [-60.0, 0.0], [-116.21, 172.91], [-116.21, -172.91]],
        },
    },
    "tde": {"controller.kind": "tde"},
    "adrc": {"controller.kind": "adrc"},
    "fourier-adaptive": {"controller.kind": "fourier-adaptive"},
}  # fmt: skip


@pytest.mark.parametrize("changes", SEGMENT_CASES.values(), ids=SEGMENT_CASES.keys())
def test_a_segmented_run_is_bit_for_bit_the_run_in_one_call(monkeypatch, changes):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.3, **changes})
    whole = _run(scenario, engine="compiled")
    monkeypatch.setattr(_compiled, "_SEGMENT_PERIODS_MIN", 7)  # 43 segments of 7 periods (the last one short)
    reports = []
    cut = _run(scenario, engine="compiled", progress=lambda done, total: reports.append((done, total)))
    assert reports == [(7 * i, 300) for i in range(1, 43)] + [(300, 300)]
    for name in ("t", "q", "qd", "h", "hd", "path", "u", "controller_state"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(whole, name), err_msg=name)
    assert (cut.currents is None) == (whole.currents is None)
    if whole.currents is not None:
        np.testing.assert_array_equal(cut.currents, whole.currents)
    assert cut.metrics() == whole.metrics()


def test_a_failing_segmented_run_stops_where_the_whole_run_stops(monkeypatch):
    # a joint passes 1.5 rad/s at t = 0.944 s: inside the 32nd segment of 30 periods
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 3.0, "simulation.max_joint_speed": 1.5})
    with pytest.raises(edrm.DivergenceError) as whole:
        _run(scenario, engine="compiled")
    monkeypatch.setattr(_compiled, "_SEGMENT_PERIODS_MIN", 5)
    reports = []
    with pytest.raises(edrm.DivergenceError) as cut:
        _run(scenario, engine="compiled", progress=lambda done, total: reports.append(done))
    assert cut.value.time == whole.value.time
    np.testing.assert_array_equal(cut.value.state, whole.value.state)
    np.testing.assert_array_equal(cut.value.partial_result.u, whole.value.partial_result.u)
    assert whole.value.time == pytest.approx(0.944, abs=1e-12)
    assert reports == list(range(30, 931, 30))  # segments of ceil(3000 / 100) periods, reported until the stop


def test_a_long_compiled_run_reports_progress_between_kernel_calls():
    reports = []
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 30.0})
    result = edrm.simulate(scenario, progress=lambda done, total: reports.append((done, total)))
    assert result.t.size == 30001
    # 30,000 periods: segments of 10,000 (the fewest per call), each reported, then the end
    assert reports == [(10000, 30000), (20000, 30000), (30000, 30000)]


# ------------------------------------------------------------------------------------------------
# 3. scenario files that are not UTF-8; a file without a name is named after itself
# ------------------------------------------------------------------------------------------------


def test_a_latin1_file_is_a_config_error_with_the_byte_offset(tmp_path):
    file = tmp_path / "latin.toml"
    file.write_bytes('name = "café"\n'.encode("latin-1"))
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(file)
    message = _clean(info.value)
    for part in (repr(str(file)), "not UTF-8 text", "byte 11", "line 1", "0xe9"):
        assert part in message, message


def test_a_binary_file_is_a_config_error(tmp_path):
    file = tmp_path / "image.toml"
    file.write_bytes(b"[simulation]\nduration = 1.0\n\x89PNG\r\n\x1a\n\x00\xff")
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(file)
    message = _clean(info.value)
    assert "not UTF-8 text" in message and "byte 28 (line 3)" in message and "0x89" in message, message


def test_the_cli_refuses_a_latin1_file_with_exit_code_2(tmp_path):
    file = tmp_path / "latin.toml"
    file.write_bytes("# réglages\n".encode("latin-1"))
    result = _cli("scenario", "show", file)
    assert result.exit_code == 2 and "not UTF-8" in result.output and "Traceback" not in result.output


def test_a_byte_order_mark_is_accepted(tmp_path):
    file = tmp_path / "bom.toml"
    file.write_bytes(b"\xef\xbb\xbf[simulation]\nduration = 0.5\n")
    assert edrm.load_scenario(file).simulation.duration == 0.5


def test_a_file_without_a_name_is_named_after_its_stem(tmp_path):
    unnamed = tmp_path / "my_robot.toml"
    unnamed.write_text("[simulation]\nduration = 0.5\n", encoding="utf-8")
    assert edrm.load_scenario(unnamed).name == "my_robot"
    named = tmp_path / "other.toml"
    named.write_text('name = "kept"\n', encoding="utf-8")
    assert edrm.load_scenario(named).name == "kept"
    assert scenario_from_toml("").name == "paper"  # text without a file keeps the preset's name
    # written back, the name is in the file, so the round trip keeps it
    again = tmp_path / "again.toml"
    again.write_text(edrm.load_scenario(unnamed).to_toml(), encoding="utf-8")
    assert edrm.load_scenario(again).name == "my_robot"


# ------------------------------------------------------------------------------------------------
# 4. the whole path inside the workspace
# ------------------------------------------------------------------------------------------------

ARM = TwoLinkPlanarArm()
NEAR, FAR = abs(ARM.l1 - ARM.l2), ARM.l1 + ARM.l2


def _refusal(changes: dict) -> str:
    with pytest.raises(edrm.ConfigError) as info:
        edrm.scenarios.paper().with_(changes)
    return _clean(info.value)


def test_reachable_is_the_annulus_with_its_edges():
    points = np.array([[FAR, 0.0], [0.0, NEAR], [FAR * (1 + 1e-12), 0.0], [NEAR * (1 - 1e-12), 0.0], [0.5, 0.35]])
    np.testing.assert_array_equal(ARM.reachable(points), [True, True, False, False, True])
    assert ARM.reach == (NEAR, FAR)


def test_a_circle_partly_outside_is_refused_where_it_first_leaves():
    # starts inside at (0.95, 0.35), 1.012 m from the base; its far side reaches 1.095 m > l1 + l2
    message = _refusal({"path.radius": 0.6})
    path = CirclePath(center=(0.35, 0.35), radius=0.6)
    t = float(message.split("leaves the workspace at t = ")[1].split(" s")[0])
    # the reported time is where the circle crosses |Vd| = l1 + l2 (to the 6 digits printed)
    assert np.hypot(*path.position(t)) == pytest.approx(FAR, abs=1e-5)
    assert np.all(ARM.reachable(path.positions(np.linspace(0.0, t - 1e-5, 1000))))
    assert not ARM.reachable(path.position(t + 1e-5)[None])[0]
    for part in ("path:", "path.radius = 0.6", "path.center = [0.35, 0.35]", "0.2173 m <= |h| <= 1.0809 m", "1.09497"):
        assert part in message, message


def test_a_circle_through_the_inner_hole_is_refused():
    message = _refusal({"path.center": [0.0, 0.3], "path.radius": 0.2})
    assert "leaves the workspace at t = 1.24232 s" in message and "0.2173 m from the base" in message, message


def test_a_brief_excursion_between_control_instants_is_found():
    # the far side pokes 1 micrometre beyond l1 + l2 for about 0.18 ms, between two samples (1 kHz); the
    # near side stays 2 mm beyond |l1 - l2|
    radius = FAR + 1e-6 - 0.65
    changes = {
        "path.center": [0.65, 0.0], "path.radius": radius, "path.angular_rate": 10 * math.pi,
        "path.phase": math.pi + 0.3,
    }  # fmt: skip
    path = CirclePath(center=(0.65, 0.0), radius=radius, angular_rate=10 * math.pi, phase=math.pi + 0.3)
    assert np.all(ARM.reachable(path.positions(np.arange(10001) * 1e-3)))  # no control instant is outside
    message = _refusal(changes)
    t = float(message.split("leaves the workspace at t = ")[1].split(" s")[0])
    assert 0.090 < t < (math.pi - 0.3) / (10 * math.pi) < 0.091


def test_only_the_simulated_horizon_counts():
    assert edrm.scenarios.paper().with_({"path.radius": 0.6, "simulation.duration": 0.1}).path.radius == 0.6
    assert "t = 0.147339 s" in _refusal({"path.radius": 0.6, "simulation.duration": 0.2})


def test_a_point_outside_is_refused_naming_the_target():
    message = _refusal({"path": {"kind": "point", "target": [1.2, 0.0]}})
    assert "path.target = [1.2, 0.0]" in message and "1.2 m from the base" in message and "1.0809" in message, message


def test_a_start_outside_is_refused_at_t_0():
    message = _refusal({"path.center": [0.9, 0.3]})
    assert "starts outside the workspace: V_d(0) = (1.05, 0.3) m" in message, message


def test_a_user_path_is_checked_at_the_control_instants():
    def position(t):
        return np.array([0.5 + 0.7 * t, 0.0])  # leaves |h| <= 1.0809 m at t = 0.82986 s

    path = FunctionPath(position=position, velocity=lambda t: np.array([0.7, 0.0]), acceleration=lambda t: np.zeros(2))
    t, point = ARM.workspace_violation(path, duration=2.0, period=1e-3)
    assert t == pytest.approx(0.830, abs=1e-12)  # the first control instant beyond (FAR - 0.5) / 0.7 = 0.82986 s
    np.testing.assert_allclose(point, position(0.830))
    assert ARM.workspace_violation(path, duration=0.8, period=1e-3) is None


# ------------------------------------------------------------------------------------------------
# 5. an unstable corrective design is an error in run and analyze alike
# ------------------------------------------------------------------------------------------------

UNSTABLE_MU = [-236.465, 5.6916, 0.0245]  # Lambda - Psi mu: 30.1419, -153.071 +/- 198.317j
EIGENVALUES = "30.1419, -153.071 ± 198.317j"


def test_an_unstable_mu_is_refused_by_the_api():
    message = _refusal({"controller.gains.mu": UNSTABLE_MU})
    for part in ("controller.gains", "axis x", EIGENVALUES, "controller.gains.mu", "controller.corrective = false"):
        assert part in message, message
    # a Scenario that skipped validation is refused when edrm.simulate builds it
    data = edrm.scenarios.paper().model_dump(mode="json", by_alias=True)
    data["controller"]["gains"]["mu"] = UNSTABLE_MU
    unchecked = Scenario.model_validate(data)
    with pytest.raises(edrm.ConfigError, match=EIGENVALUES):
        edrm.simulate(unchecked)


def test_unstable_poles_are_refused_naming_them():
    poles = [[10.0, 0.0], [-60.0, 0.0], [-100.0, 0.0]]
    message = _refusal({"controller.gains": {"method": "place", "poles": poles}})
    assert "10, -60, -100" in message and "controller.gains.poles" in message, message


def test_the_ablation_is_exempt_and_does_not_use_mu():
    ablation = {"controller.corrective": False, "simulation.duration": 0.3}
    result = edrm.simulate(edrm.scenarios.paper().with_({**ablation, "controller.gains.mu": UNSTABLE_MU}))
    reference = edrm.simulate(edrm.scenarios.paper().with_(ablation))
    np.testing.assert_array_equal(result.u, reference.u)


def test_the_cli_run_and_analyze_refuse_an_unstable_design(tmp_path):
    file = tmp_path / "unstable.toml"
    file.write_text("[controller.gains]\nmu = [-236.465, 5.6916, 0.0245]\n", encoding="utf-8")
    for arguments in (("run", file, "--out", tmp_path / "out"), ("analyze", file)):
        result = _cli(*arguments)
        assert result.exit_code == 2, result.output
        assert EIGENVALUES in result.output and "controller.gains" in result.output, result.output
        assert "Traceback" not in result.output
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_another_controller_runs_but_analyze_refuses_the_design_it_analyses(tmp_path):
    # the sliding-mode controller does not use mu; `analyze` analyses the proposed design, which is unstable
    file = tmp_path / "smc.toml"
    file.write_text(
        '[controller]\nkind = "smc-boundary-layer"\n[controller.gains]\nmu = [-236.465, 5.6916, 0.0245]\n'
        "[simulation]\nduration = 0.05\n",
        encoding="utf-8",
    )
    scenario = edrm.load_scenario(file)
    assert edrm.simulate(scenario).t.size == 51
    with pytest.raises(edrm.ConfigError, match=EIGENVALUES):
        edrm.analyze(scenario)
    result = _cli("analyze", file)
    assert result.exit_code == 2 and EIGENVALUES in result.output, result.output


# ------------------------------------------------------------------------------------------------
# 7. no bare ValueError (or numpy / Python error) reaching a user
# ------------------------------------------------------------------------------------------------


def test_per_axis_boundary_layers_run_on_the_readable_path(capsys):
    built = edrm.scenarios.paper().with_({"controller.kind": "smc-boundary-layer", "simulation.duration": 0.3}).build()
    controller = SlidingModeController(
        model=built.nominal, surface_slope=200.0, bound=20.0, boundary_layer=[0.02, 0.03]
    )  # fmt: skip
    arguments = dict(
        plant=built.plant, controller=controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    capsys.readouterr()
    auto = simulate_closed_loop(**arguments)
    notice = capsys.readouterr().err
    assert "readable" in notice and "boundary layer per axis" in notice, notice
    readable = simulate_closed_loop(**arguments, engine="readable")
    np.testing.assert_array_equal(auto.u, readable.u)
    np.testing.assert_array_equal(auto.h, readable.h)
    with pytest.raises(edrm.ConfigError, match="boundary layer per axis"):
        simulate_closed_loop(**arguments, engine="compiled")


def _short_run(**overrides):
    return _run(edrm.scenarios.paper().with_({"simulation.duration": 0.01}), **overrides)


def _evaluate_without_acceleration(kind: str):
    controller = edrm.scenarios.paper().with_({"controller.kind": kind}).build().controller
    reference = ReferenceSample(np.zeros(2), np.zeros(2), np.zeros(2), None)
    return controller.evaluate(0.0, np.array([0.0, 1.0]), np.zeros(2), reference, controller.initial_state())


MISUSE = {
    "load_scenario(None)": (lambda: edrm.load_scenario(None), "scenario file"),
    "scenario_from_toml(bytes)": (lambda: scenario_from_toml(b"[simulation]"), "text"),
    "with_ a non-str key": (lambda: edrm.scenarios.paper().with_({1: 2.0}), "with_()"),
    "with_ a list": (lambda: edrm.scenarios.paper().with_([("simulation.duration", 1.0)]), "with_()"),
    "ragged mu rows": (
        lambda: edrm.scenarios.paper().with_({"controller.gains.mu": [[1.0, 2.0, 3.0], [3.0]]}), "controller.gains.mu",
    ),
    "lqr weights of 1e300": (
        lambda: edrm.scenarios.paper().with_({"controller.gains": {"method": "lqr", "q_diagonal": [1e300] * 3}}),
        "controller.gains.q_diagonal",
    ),
    "initial.q of 1e308": (lambda: edrm.scenarios.paper().with_({"initial.q": [1e308, 1e308]}), "initial.q"),
    "motors.L of 1e-300": (lambda: edrm.scenarios.paper().with_({"motors.L": 1e-300}), "motors.L"),
    "analyze q_matrix text": (lambda: edrm.analyze(edrm.scenarios.paper(), q_matrix="abc"), "q_matrix"),
    "initial_state text": (lambda: _short_run(initial_state="ab"), "initial_state"),
    "options None": (lambda: _short_run(options=None), "options"),
    "progress not callable": (lambda: _short_run(progress=3), "progress"),
    "smc without hd''": (lambda: _evaluate_without_acceleration("smc"), "reference.acceleration"),
    "fourier without hd''": (lambda: _evaluate_without_acceleration("fourier-adaptive"), "reference.acceleration"),
    "result with task axes that do not fit": (
        lambda: SimulationResult(
            t=np.zeros(1), q=np.zeros((1, 3)), qd=np.zeros((1, 3)), h=np.zeros((1, 3)), hd=np.zeros((1, 3)),
            path=np.zeros((1, 3)), u=np.zeros((1, 3)), currents=None, controller_state=np.zeros((1, 0)),
            task_axes=("x", "y"),
        ),
        "result.task_axes",
    ),
}  # fmt: skip


@pytest.mark.parametrize(("call", "key"), MISUSE.values(), ids=MISUSE.keys())
def test_misuse_is_a_config_error_naming_the_field(call, key):
    with pytest.raises(edrm.ConfigError) as info:
        call()
    assert key in _clean(info.value)
    assert not isinstance(info.value, pydantic.ValidationError)


def test_the_fallback_substeps_bound_matches_the_schema():
    options = SimulationOptions(duration=0.01)
    assert options.integration_substeps(options.period / 50_000) == 100_000
    with pytest.raises(edrm.ConfigError, match=r"motors\.L"):
        options.integration_substeps(options.period / 50_001)


def test_an_encoder_finer_than_an_int64_count_agrees_on_both_paths():
    # 1e20 counts per turn: q / resolution exceeds 2^63, which an integer floor would wrap around
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.2, "sensors.encoder_counts": 10**20})
    compiled, readable = _run(scenario, engine="compiled"), _run(scenario, engine="readable")
    np.testing.assert_allclose(compiled.h, readable.h, rtol=0, atol=1e-9)
    exact = _run(edrm.scenarios.paper().with_({"simulation.duration": 0.2}), engine="compiled")
    np.testing.assert_allclose(compiled.h, exact.h, rtol=0, atol=1e-9)
