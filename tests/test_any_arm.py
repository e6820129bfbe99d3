"""Any arm end to end: URDF presets through the simulator, the controllers, studies and the CLI.

The model-level checks of the Pinocchio arm (D, C, g, J, J' q' against the closed form and finite differences,
inertia checks, payload, inverse kinematics) are in test_urdf_arm.py; here the whole chain is checked.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from conftest import edited_preset_toml
from typer.testing import CliRunner

pytest.importorskip("pinocchio")

import edrm
from edrm.analysis import METRIC_KEYS, power_balance
from edrm.cli import app
from edrm.control._registry import CONTROLLER_NAMES
from edrm.simulation import simulate_closed_loop
from edrm.simulation._compiled import unsupported_reason
from edrm.studies import monte_carlo

runner = CliRunner()


@pytest.fixture(scope="module")
def paper_metrics():
    return edrm.simulate(edrm.scenarios.paper()).metrics()


@pytest.fixture(scope="module")
def ur5_run():
    return edrm.simulate(edrm.scenarios.ur5_position())


def _short(scenario: edrm.Scenario, duration: float) -> edrm.Scenario:
    return scenario.with_({"simulation.duration": duration})


# -- paper-urdf: the general path reproduces the paper ----------------------------------------------------------------
@pytest.mark.slow
def test_paper_urdf_reproduces_paper_through_pinocchio(paper_metrics):
    scenario = edrm.scenarios.paper_urdf()
    built = scenario.build()
    reason = unsupported_reason(
        plant=built.plant, controller=built.controller, path=built.path, options=built.options
    )  # the path that ran: not the two-link core, which takes only TwoLinkPlanarArm
    assert reason is not None and "UrdfArm" in reason
    assert type(built.plant.arm).__name__ == "UrdfArm"
    # Pinocchio's own algorithms at every evaluation (edrm.simulate takes the compiled core for URDF arms)
    readable = simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine="readable",
    )  # fmt: skip
    metrics = readable.metrics()
    assert tuple(metrics) == tuple(paper_metrics)  # the paper's keys: no orientation errors
    for key in METRIC_KEYS:
        expected, value = paper_metrics[key], metrics[key]
        if expected is None:
            assert value is None, key
            continue
        assert value == pytest.approx(expected, rel=1e-9, abs=1e-15), key


def test_paper_urdf_monte_carlo_draws_the_papers_plants():
    # mass_link1, mass_link2 (the group "mass") play m1, m2 in the same order, so the same seeds give the same numbers
    paper = _short(edrm.scenarios.paper(), 0.5)
    general = _short(edrm.scenarios.paper_urdf(), 0.5)
    a = monte_carlo(paper, trials=3, seed=4, workers=1)
    b = monte_carlo(general, trials=3, seed=4, workers=1)
    assert b.parameter_names[:2] == ("mass_link1", "mass_link2") and a.parameter_names[:2] == ("m1", "m2")
    np.testing.assert_array_equal(a.parameters, b.parameters)
    np.testing.assert_allclose(b.metrics, a.metrics, rtol=1e-9, atol=1e-15)


# -- ur5-position ------------------------------------------------------------------------------------------------------
def test_ur5_position_tracks_and_the_ablation_is_clearly_worse(ur5_run):
    metrics = ur5_run.metrics()
    assert metrics.final_time_s == 10.0 and metrics.rms_task_error_m < 2e-4
    assert metrics.max_abs_voltage_V < 48.0  # within the 48 V supply the preset's motors are sized for
    ablation = edrm.simulate(edrm.scenarios.ur5_position().with_({"controller.corrective": False})).metrics()
    assert ablation.rms_task_error_m > 10.0 * metrics.rms_task_error_m


def test_ur5_position_path_stays_well_conditioned(ur5_run):
    arm = edrm.scenarios.ur5_position().build().plant.arm
    ratios = []
    for q in ur5_run.q[::50]:
        singular = np.linalg.svd(arm.jacobian(q), compute_uv=False)
        ratios.append(singular[-1] / singular[0])
    assert min(ratios) > 0.3


@pytest.mark.parametrize("name", ["ur5_position", "z1_position"])
def test_power_balance_along_a_simulated_trajectory(name):
    scenario = _short(getattr(edrm.scenarios, name)(), 1.0)
    plant = scenario.build().plant
    result = edrm.simulate(scenario)
    for k in range(0, result.t.size, 50):
        x, u, t = np.concatenate((result.q[k], result.qd[k])), result.u[k], float(result.t[k])
        balance = power_balance(plant, t, x, u)
        scale = abs(balance.electrical_input) + balance.copper_loss + abs(balance.stored_energy_rate) + 1e-3
        assert abs(balance.residual) <= 1e-7 * scale, (t, balance)


#: Each controller's bounds on ur5-position over 1 s (rms and max of ||h - hd||, m): three times what each measured
#: when the bounds were set (POSITION_MEASURED), so that round-off and small changes pass and a broken law or gain
#: does not (a tenth of every compiled gain fails them all).
POSITION_MEASURED = {
    "proposed": (8.69e-05, 0.000393),
    "inverse-dynamics-pd": (0.00477, 0.00638),
    "smc": (0.0197, 0.0358),
    "smc-boundary-layer": (0.0197, 0.0359),
    "tde": (4.66e-06, 2.59e-05),
    "adrc": (1.83e-05, 0.000122),
    "fourier-adaptive": (2.52e-05, 0.000133),
}  # fmt: skip
POSITION_BOUNDS = {name: tuple(3.0 * value for value in measured) for name, measured in POSITION_MEASURED.items()}


def test_every_controller_has_a_tracking_bound():
    assert tuple(POSITION_BOUNDS) == CONTROLLER_NAMES


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_every_controller_tracks_on_ur5(controller):
    scenario = _short(edrm.scenarios.ur5_position(), 1.0).with_({"controller.kind": controller})
    result = edrm.simulate(scenario)
    assert result.t[-1] == pytest.approx(1.0) and result.h.shape == (1001, 3) and result.u.shape == (1001, 3)
    assert np.all(np.isfinite(result.u))
    metrics = result.metrics()
    rms, peak = POSITION_BOUNDS[controller]
    assert metrics.rms_task_error_m < rms and metrics.max_task_error_m < peak, dict(metrics)


def test_z1_position_tracks():
    metrics = edrm.simulate(_short(edrm.scenarios.z1_position(), 4.0)).metrics()
    assert metrics.final_time_s == 4.0 and metrics.rms_task_error_m < 1e-4


def test_payload_is_on_the_plant_only():
    scenario = edrm.scenarios.ur5_position().with_({"payload.mass": 2.0, "payload.com": [0.0, 0.0, 0.05]})
    built = scenario.build()
    assert built.plant.arm.parameters()["payload_mass"] == 2.0
    assert built.nominal.arm.parameters()["payload_mass"] == 0.0
    without = edrm.scenarios.ur5_position().build()
    q = built.initial_state[:3]
    assert not np.allclose(built.plant.arm.gravity_torque(q), without.plant.arm.gravity_torque(q))
    np.testing.assert_array_equal(built.nominal.arm.gravity_torque(q), without.nominal.arm.gravity_torque(q))
    # the built-in arm's payload is a point mass at the tip: m2 + payload in every term, unknown to the controller
    two_link = edrm.scenarios.paper().with_({"payload.mass": 0.5}).build()
    heavier = edrm.scenarios.paper().with_({"arm.m2": 1.5}).build()
    q, qd = np.array([0.3, 1.1]), np.array([0.4, -0.7])
    np.testing.assert_array_equal(two_link.plant.arm.mass_matrix(q), heavier.plant.arm.mass_matrix(q))
    np.testing.assert_array_equal(two_link.plant.arm.bias_torque(q, qd), heavier.plant.arm.bias_torque(q, qd))
    assert two_link.nominal.arm.payload_mass == 0.0


def test_monte_carlo_samples_link_masses_per_link_and_payload():
    scenario = _short(edrm.scenarios.ur5_position(), 0.3).with_({
        "payload.mass": 1.0, "uncertainty.parameters": {"mass": {}, "payload_mass": {"spread": 0.5}, "R": {}},
    })  # fmt: skip
    study = monte_carlo(scenario, trials=4, seed=1, workers=2, _chunk_size=1)
    links = [name for name in study.parameter_names if name.startswith("mass_")]
    assert "mass_upper_arm_link" in links and len(links) >= 3
    assert study.parameter_names[-4:] == ("payload_mass", "R_1", "R_2", "R_3")
    assert study.failures == 0
    column = study.parameters[:, study.parameter_names.index("payload_mass")]
    assert np.all((column >= 0.5) & (column <= 1.5)) and np.unique(column).size == 4
    one = monte_carlo(scenario, trials=4, seed=1, workers=1)
    np.testing.assert_array_equal(one.metrics, study.metrics)  # chunks of 1 on 2 workers vs one batch


# -- CLI ---------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ur5_toml(tmp_path_factory):
    """ur5-position as printed by `edrm scenario show`, shortened to 1 s (the CLI studies below run it)."""
    shown = runner.invoke(app, ["scenario", "show", "ur5-position"])
    assert shown.exit_code == 0, shown.output
    scenario = edrm.config.scenario_from_toml(shown.output).with_({"simulation.duration": 1.0})
    path = tmp_path_factory.mktemp("ur5") / "ur5_short.toml"
    path.write_text(scenario.to_toml(), encoding="utf-8")
    return path


def test_scenario_show_prints_a_complete_editable_toml():
    shown = runner.invoke(app, ["scenario", "show", "ur5-position"])
    assert shown.exit_code == 0
    assert edrm.config.scenario_from_toml(shown.output) == edrm.scenarios.ur5_position()
    for key in ("[arm]", 'kind = "urdf"', 'robot = "ur5"', "[arm.locked]", "[task]", "[payload]", "normal"):
        assert key in shown.output
    listed = runner.invoke(app, ["scenario", "list"])
    for name in edrm.scenarios.PRESETS:
        assert f"{name}: " in listed.output
    robots = runner.invoke(app, ["scenario", "robots"])
    assert robots.exit_code == 0 and "ur5:" in robots.output and "z1:" in robots.output


@pytest.mark.slow
def test_run_ur5_position_writes_the_six_files(tmp_path):
    out = tmp_path / "ur5"
    result = runner.invoke(app, ["run", "ur5-position", "--out", str(out)])
    assert result.exit_code == 0, result.output
    names = {path.name for path in out.iterdir() if not path.name.startswith(".")}
    assert {"metrics.json", "scenario.toml", "timeseries.csv", "fig1_path.png", "fig2_task_error.png"} <= names
    assert len(names) == 6, names
    with open(out / "timeseries.csv", encoding="utf-8") as handle:
        header = next(csv.reader(handle))
    assert header[:4] == ["t_s", "h_x_m", "h_y_m", "h_z_m"]
    assert header[-6:] == ["q1_rad", "q2_rad", "q3_rad", "qdot1_rad_s", "qdot2_rad_s", "qdot3_rad_s"]
    assert "u3_V" in header
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["final_time_s"] == 10.0 and metrics["rms_task_error_m"] < 2e-4


def test_compare_and_montecarlo_run_on_ur5(ur5_toml, tmp_path):
    compared = runner.invoke(app, ["compare", str(ur5_toml), "--out", str(tmp_path / "compare")])
    assert compared.exit_code == 0, compared.output
    for name in CONTROLLER_NAMES:
        assert name in compared.output
    study = runner.invoke(app, ["montecarlo", str(ur5_toml), "--trials", "50", "--out", str(tmp_path / "mc")])
    assert study.exit_code == 0, study.output
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["count"] == 50 and summary["failures"] == 0


def test_relative_urdf_is_read_from_the_scenario_folder_and_written_absolute(tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    (folder / "arm.urdf").write_bytes(open(edrm.scenarios.paper_urdf_file(), "rb").read())
    text = edrm.scenarios.paper_urdf().with_({"simulation.duration": 0.05}).to_toml()
    text = text.replace(repr(edrm.scenarios.paper_urdf_file()).replace("'", '"'), '"arm.urdf"')
    assert 'urdf = "arm.urdf"' in text
    (folder / "s.toml").write_text(text, encoding="utf-8")
    loaded = edrm.load_scenario(folder / "s.toml")
    assert loaded.arm.urdf == str((folder / "arm.urdf").resolve())
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(folder / "s.toml"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f'urdf = "{(folder / "arm.urdf").resolve()}"' in (out / "scenario.toml").read_text()


# -- bad input: exit code 2 from the CLI, ConfigError from Python ------------------------------------------------------
_GARBAGE = "this is not xml <robot"

#: (id, preset, changes to its TOML data as dotted keys, what the message must name)
BAD_INPUT = [
    ("missing-urdf", "paper-urdf", {"arm.urdf": "no/such/file.urdf"}, ("arm.urdf", "file.urdf")),
    ("unknown-robot", "ur5-position", {"arm": {"kind": "urdf", "robot": "r2d2"}}, ("arm.robot", "'r2d2'", "ur5", "z1")),
    ("unknown-frame", "ur5-position", {"arm.tip_frame": "hand"}, ("arm.tip_frame", "'hand'", "tool0")),
    ("unknown-joint", "ur5-position", {"arm.joints": ["shoulder_pan_joint", "knee", "elbow_joint"]},
     ("arm.joints", "'knee'", "shoulder_lift_joint")),
    ("n-not-m", "ur5-position", {"arm": {"kind": "urdf", "robot": "ur5"}}, ("arm.joints", "task.kind", "6")),
    ("locked-outside-limits", "ur5-position", {"arm.locked": {"wrist_1_joint": 9.0}},
     ("arm.locked.wrist_1_joint", "9")),
    ("motor-list-length", "ur5-position", {"motors.R": [1.0, 1.0]}, ("motors.R", "3")),
    ("payload-negative", "ur5-position", {"payload.mass": -1.0}, ("payload.mass", "-1.0")),
    ("elbow-for-urdf", "paper-urdf", {"initial.elbow": "q2-negative"}, ("initial.elbow", "q_guess")),
    ("unreachable-start", "paper-urdf", {"path.center": [3.0, 0.35]}, ("path", "unreachable")),
    ("wrong-path-dimension", "paper-urdf", {"path.center": [0.35, 0.35, 0.1]},
     ("path.center", "2 position coordinates (x, y)")),
    ("planar-task-for-3-joints", "ur5-position",
     {"task.kind": "planar", "path.center": [0.45, 0.2], "path.normal": None}, ("task.kind", "3")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("preset", "changes", "parts"), [case[1:] for case in BAD_INPUT], ids=[case[0] for case in BAD_INPUT]
)
def test_bad_input_is_a_clear_error(tmp_path, preset, changes, parts):
    path = tmp_path / "bad.toml"
    path.write_text(edited_preset_toml(preset, changes), encoding="utf-8")
    with pytest.raises(edrm.ConfigError) as caught:
        edrm.load_scenario(path)
    for part in parts:
        assert part in str(caught.value), (part, str(caught.value))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and parts[0] in result.output


def test_not_a_urdf_and_bad_inertia_are_clear_errors(tmp_path):
    garbage = tmp_path / "garbage.urdf"
    garbage.write_text(_GARBAGE, encoding="utf-8")
    text = f'[arm]\nkind = "urdf"\nurdf = "{garbage}"\ntip_frame = "tip"\n'
    (tmp_path / "a.toml").write_text(text, encoding="utf-8")
    result = runner.invoke(app, ["run", str(tmp_path / "a.toml"), "--out", str(tmp_path / "o1")])
    assert result.exit_code == 2 and "arm.urdf" in result.output and "garbage.urdf" in result.output
    source = open(edrm.scenarios.paper_urdf_file(), encoding="utf-8").read()
    for name, edited, expected in (
        ("mass", source.replace('<mass value="1.0"/>', '<mass value="-1.0"/>'), ("link2", "-1")),
        ("inertia", source.replace('ixx="0" iyy="0" izz="0"', 'ixx="1" iyy="0.1" izz="0.1"', 1), ("link1",)),
    ):
        bad = tmp_path / f"bad_{name}.urdf"
        bad.write_text(edited, encoding="utf-8")
        scenario = edrm.scenarios.paper_urdf().to_toml().replace(edrm.scenarios.paper_urdf_file(), str(bad))
        (tmp_path / f"{name}.toml").write_text(scenario, encoding="utf-8")
        result = runner.invoke(app, ["run", str(tmp_path / f"{name}.toml"), "--out", str(tmp_path / name)])
        assert result.exit_code == 2, result.output
        for part in expected:
            assert part in result.output, (name, part, result.output)


def test_three_dimensional_circle_is_followed_in_its_plane(ur5_run):
    path = edrm.scenarios.ur5_position().build().path
    points = path.positions(ur5_run.t)
    assert np.allclose(points[:, 2], 0.2) and np.allclose(np.hypot(points[:, 0] - 0.45, points[:, 1] - 0.2), 0.1)
    assert math.isclose(float(np.max(np.abs(ur5_run.h[:, 2] - 0.2))), 0.0, abs_tol=2e-3)


def test_a_urdf_study_runs_on_spawned_workers():
    # a spawned worker gets the scenario pickled and rebuilds the Pinocchio model from the URDF file
    scenario = _short(edrm.scenarios.ur5_position(), 0.1)
    spawned = monte_carlo(scenario, trials=4, seed=2, workers=2, start_method="spawn", _chunk_size=1)
    alone = monte_carlo(scenario, trials=4, seed=2, workers=1)
    np.testing.assert_array_equal(spawned.metrics, alone.metrics)
    np.testing.assert_array_equal(spawned.parameters, alone.parameters)
    assert spawned.failures == 0 and np.unique(spawned.metrics[:, 0]).size == 4
