"""Pose tasks end to end: the orientation path and its coordinate, the reference model on it, the ur5 preset.

The arm's pose Jacobian and J' q' against finite differences are in test_urdf_arm.py; the rotation helpers
are checked here against Pinocchio's own (Jlog3 is J_r^-1) and finite differences.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import edited_preset_toml
from typer.testing import CliRunner

pytest.importorskip("pinocchio")

import edrm
from edrm._rotations import (
    exp_so3,
    log_so3,
    right_jacobian_inverse,
    right_jacobian_inverse_rate,
    rotation_angle,
)
from edrm.analysis import power_balance
from edrm.cli import app
from edrm.control import ReferenceModel
from edrm.control._registry import CONTROLLER_NAMES
from edrm.studies import monte_carlo
from edrm.trajectories import CirclePath, PointPath, PosePath

runner = CliRunner()
RNG = np.random.default_rng(7)


def _random_rotation(angle: float) -> np.ndarray:
    axis = RNG.normal(size=3)
    return exp_so3(axis / np.linalg.norm(axis) * angle)


# -- rotations -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 0.05, 0.29, 0.31, 1.0, np.pi / 2, 2.5, 3.0])
def test_right_jacobian_inverse_is_pinocchios_jlog3_and_its_rate_the_derivative(angle):
    import pinocchio as pin

    for _ in range(5):
        direction = RNG.normal(size=3)
        phi = direction / np.linalg.norm(direction) * angle
        np.testing.assert_allclose(right_jacobian_inverse(phi), pin.Jlog3(pin.exp3(phi)), atol=1e-12)
        rate, step = RNG.normal(size=3), 1e-6
        numeric = (right_jacobian_inverse(phi + step * rate) - right_jacobian_inverse(phi - step * rate)) / (2 * step)
        np.testing.assert_allclose(right_jacobian_inverse_rate(phi, rate), numeric, atol=2e-8)


def test_rotation_angle_and_log_agree_near_zero_and_pi():
    for angle in (0.0, 1e-12, 1e-6, 1.0, np.pi - 1e-6):
        rotation = _random_rotation(angle)
        assert rotation_angle(rotation) == pytest.approx(angle, abs=1e-12)
        np.testing.assert_allclose(exp_so3(log_so3(rotation)), rotation, atol=1e-12)


# -- the pose path -------------------------------------------------------------------------------------------------
def _pose_path(angle_from_reference: float, rate: float, position=None) -> PosePath:
    start = _random_rotation(1.0)
    reference = start @ _random_rotation(angle_from_reference).T
    axis = RNG.normal(size=3)
    circle = CirclePath(center=np.array([0.4, 0.1, 0.3]), radius=0.1, angular_rate=np.pi)
    return PosePath(position_path=position or circle, start=start, axis=axis, rate=rate, reference=reference)


@pytest.mark.parametrize("angle", [0.0, 1e-4, np.pi / 2, 2.5])
@pytest.mark.parametrize("rate", [0.0, 0.3, -0.2])
def test_pose_path_derivatives_are_those_of_its_coordinates(angle, rate):
    path = _pose_path(angle, rate)
    for t in (0.0, 0.37, 1.1):
        step = 1e-5
        position = path.position
        np.testing.assert_allclose(path.velocity(t), (position(t + step) - position(t - step)) / (2 * step), atol=1e-8)
        velocity = path.velocity
        np.testing.assert_allclose(
            path.acceleration(t), (velocity(t + step) - velocity(t - step)) / (2 * step), atol=1e-7
        )
        # the coordinate is the rotation vector of R_ref^T R_d(t), R_d(t) = exp([axis] rate t) R_start
        np.testing.assert_allclose(exp_so3(position(t)[3:]), path.reference.T @ path.rotation(t), atol=1e-12)
    times = np.linspace(0.0, 2.0, 17)
    np.testing.assert_allclose(path.positions(times), np.array([path.position(t) for t in times]), atol=1e-13)


def test_max_angle_of_a_turn_from_the_reference_is_rate_times_duration():
    start = _random_rotation(0.7)
    path = PosePath(
        position_path=PointPath(target=np.zeros(3)), start=start, axis=[0, 1, 1], rate=-0.3, reference=start
    )
    angle, at = path.max_angle(5.0)
    assert angle == pytest.approx(1.5, abs=1e-9) and at == pytest.approx(5.0)


def test_reference_model_on_a_turning_orientation_lags_by_a1_over_a0_times_the_rate():
    # with R_ref = R_start the coordinate is a ramp, phi_d(t) = (R_start^T axis) rate t: the reference model (16)
    # settles at V_d - h_d = (a1 / a0) phi_d' on each orientation axis
    start = _random_rotation(0.4)
    axis = np.array([0.0, 0.6, 0.8])
    path = PosePath(position_path=PointPath(target=np.zeros(3)), start=start, axis=axis, rate=0.2, reference=start)
    model = ReferenceModel(a0=np.full(6, 8000.0), a1=np.full(6, 80.0))
    times = np.arange(0, 2001) * 1e-3
    states = model.solve(path, times, np.zeros(12))
    slope = start.T @ axis * 0.2
    lag = path.positions(times)[-1, 3:] - states[-1, 3:6]
    np.testing.assert_allclose(lag, 80.0 / 8000.0 * slope, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(states[-1, 9:12], slope, rtol=1e-8)


# -- scenarios ------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ur5_run():
    return edrm.simulate(edrm.scenarios.ur5())


def _short(scenario: edrm.Scenario, duration: float) -> edrm.Scenario:
    return scenario.with_({"simulation.duration": duration})


@pytest.mark.slow
def test_ur5_tracks_position_and_orientation_and_the_ablation_is_worse(ur5_run):
    metrics = ur5_run.metrics()
    assert metrics.final_time_s == 10.0
    assert metrics.rms_task_error_m < 2e-4 and metrics.rms_orientation_error_rad < 2e-3
    assert metrics.max_abs_voltage_V < 48.0
    ablation = edrm.simulate(edrm.scenarios.ur5().with_({"controller.corrective": False})).metrics()
    assert ablation.rms_task_error_m > 10 * metrics.rms_task_error_m
    assert ablation.rms_orientation_error_rad > 10 * metrics.rms_orientation_error_rad


def test_ur5_holds_the_tool_down(ur5_run):
    built = edrm.scenarios.ur5().build()
    arm = built.plant.arm
    for q in ur5_run.q[::500]:
        assert rotation_angle(arm.tip_rotation(q).T @ np.array(edrm.scenarios.UR5_TOOL_DOWN)) < 5e-3
    ratios = [np.linalg.svd(arm.singularity_jacobian(q), compute_uv=False) for q in ur5_run.q[::250]]
    assert min(s[-1] / s[0] for s in ratios) > 0.05


def test_power_balance_along_a_ur5_run():
    scenario = _short(edrm.scenarios.ur5(), 0.5)
    plant = scenario.build().plant
    result = edrm.simulate(scenario)
    for k in range(0, result.t.size, 50):
        x, u, t = np.concatenate((result.q[k], result.qd[k])), result.u[k], float(result.t[k])
        balance = power_balance(plant, t, x, u)
        scale = abs(balance.electrical_input) + balance.copper_loss + abs(balance.stored_energy_rate) + 1e-3
        assert abs(balance.residual) <= 1e-7 * scale, (t, balance)


#: Each controller's bounds on the ur5 pose task over 0.5 s (rms and max of ||h - hd|| over the position, m; rms
#: angle of R_d^T R, rad): three times what each measured when the bounds were set (POSE_MEASURED), so that
#: round-off and small changes pass and a broken law or gain does not (a tenth of every compiled gain fails them all).
POSE_MEASURED = {
    "proposed": (0.000135, 0.000531, 0.00056),
    "inverse-dynamics-pd": (0.00383, 0.00502, 0.0143),
    "smc": (0.00372, 0.00722, 0.0547),
    "smc-boundary-layer": (0.00379, 0.00729, 0.0547),
    "tde": (7.63e-06, 3.43e-05, 3.07e-05),
    "adrc": (3.04e-05, 0.000161, 0.00014),
    "fourier-adaptive": (3.46e-05, 0.000176, 0.000155),
}  # fmt: skip
POSE_BOUNDS = {name: tuple(3.0 * value for value in measured) for name, measured in POSE_MEASURED.items()}


def test_every_controller_has_a_pose_tracking_bound():
    assert tuple(POSE_BOUNDS) == CONTROLLER_NAMES


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_every_controller_tracks_the_ur5_pose(controller):
    result = edrm.simulate(_short(edrm.scenarios.ur5(), 0.5).with_({"controller.kind": controller}))
    assert result.h.shape == (501, 6) and result.u.shape == (501, 6) and np.all(np.isfinite(result.u))
    metrics = result.metrics()
    rms, peak, orientation = POSE_BOUNDS[controller]
    assert metrics.rms_task_error_m < rms and metrics.max_task_error_m < peak, dict(metrics)
    assert metrics.rms_orientation_error_rad < orientation, dict(metrics)


def test_a_turning_tool_is_tracked():
    scenario = _short(edrm.scenarios.ur5(), 2.0).with_({"orientation.rate": 0.5, "orientation.axis": [0, 0, 1]})
    result = edrm.simulate(scenario)
    assert result.metrics().rms_orientation_error_rad < 5e-3
    built = scenario.build()
    final = built.plant.arm.tip_rotation(result.q[-1])
    assert rotation_angle(final.T @ built.path.rotation(float(result.t[-1]))) < 1e-2


def test_monte_carlo_and_analyze_on_ur5(tmp_path):
    study = monte_carlo(_short(edrm.scenarios.ur5(), 0.2), trials=3, seed=0, workers=1)
    assert study.failures == 0
    assert np.all(np.isfinite(study.metric("rms_orientation_error_rad")))
    axes = edrm.analyze(edrm.scenarios.ur5())
    assert len(axes) == 6
    shown = runner.invoke(app, ["analyze", "ur5"])
    assert shown.exit_code == 0 and "rz" in shown.output


def test_cli_run_writes_the_reference_orientation(tmp_path):
    scenario = _short(edrm.scenarios.ur5(), 0.2)
    source = tmp_path / "ur5_short.toml"
    source.write_text(scenario.to_toml(), encoding="utf-8")
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(source), "--out", str(out)])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    written = edrm.load_scenario(out / "scenario.toml")
    reference = np.array(written.task.reference_orientation)
    np.testing.assert_allclose(reference, np.array(edrm.scenarios.UR5_TOOL_DOWN), atol=0)
    np.testing.assert_array_equal(np.array(metrics["reference_orientation"]), reference)
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[1:7] == ["h_x_m", "h_y_m", "h_z_m", "h_rx_rad", "h_ry_rad", "h_rz_rad"]
    montecarlo = runner.invoke(app, ["montecarlo", str(source), "--trials", "50", "--out", str(tmp_path / "mc")])
    assert montecarlo.exit_code == 0, montecarlo.output
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["count"] == 50 and summary["metrics"]["rms_orientation_error_rad"]["median"] > 0
    compared = runner.invoke(app, ["compare", str(source), "--out", str(tmp_path / "compare")])
    assert compared.exit_code == 0, compared.output
    table = (tmp_path / "compare" / "comparison.md").read_text()
    assert "orientation" in table and all(name in table for name in CONTROLLER_NAMES)


# -- bad input: exit code 2 from the CLI, ConfigError from Python -----------------------------------------------------
NOT_A_ROTATION = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]  # det -1

BAD_POSE_INPUT = [
    ("pose-on-three-joints", "ur5-position", {"task.kind": "pose"}, ("task.kind", "'pose'", "6")),
    ("reference-not-a-rotation", "ur5", {"task.reference_orientation": NOT_A_ROTATION},
     ("task.reference_orientation", "not a rotation")),
    ("start-not-orthonormal", "ur5", {"orientation.start": [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
     ("orientation.start", "not a rotation")),
    ("leaves-the-region", "ur5", {"orientation.rate": 0.5}, ("orientation", "below pi", "t = ")),
    ("orientation-for-position-task", "ur5-position", {"orientation.rate": 0.1}, ("orientation.rate", "'pose'")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("preset", "changes", "parts"), [c[1:] for c in BAD_POSE_INPUT], ids=[c[0] for c in BAD_POSE_INPUT]
)
def test_bad_pose_input_is_a_clear_error(tmp_path, preset, changes, parts):
    path = tmp_path / "bad.toml"
    path.write_text(edited_preset_toml(preset, changes), encoding="utf-8")
    with pytest.raises(edrm.ConfigError) as caught:
        edrm.load_scenario(path)
    for part in parts:
        assert part in str(caught.value), (part, str(caught.value))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
