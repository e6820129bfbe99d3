"""Results of a pose task: position and orientation metrics apart, the CSV's rad columns, figures with separate axes."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest

import edrm
from edrm._rotations import exp_so3, log_so3, rotation_angle
from edrm.analysis import METRIC_KEYS, METRIC_LABELS, Metrics, compute_metrics, result_warnings
from edrm.analysis._metrics import (
    ORIENTATION_METRIC_KEYS,
    metric_keys,
    orientation_error_angles,
    shown_metric_keys,
    task_columns,
)
from edrm.plotting import (
    plot_ablation_overlay,
    plot_compare_error,
    plot_compare_monte_carlo,
    plot_monte_carlo_histograms,
    plot_path,
    plot_task_error,
)
from edrm.simulation import TIMESERIES_HEADER, SimulationResult, timeseries_header
from edrm.studies import ComparisonResult, MonteCarloResult
from edrm.trajectories import CirclePath

plt.switch_backend("Agg")

POSE = ("x", "y", "z", "rx", "ry", "rz")
#: The keys of the paper's metrics.json (a planar task): no orientation errors.
PAPER_KEYS = (
    "rms_task_error_m", "max_task_error_m", "rms_path_error_m", "max_path_error_m", "max_abs_voltage_V",
    "rms_voltage_V", "voltage_total_variation_V", "saturated_fraction", "final_time_s", "steps",
)  # fmt: skip


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _angle(t: np.ndarray) -> np.ndarray:
    """The known orientation error a(t), rad: a start-up of 20 mrad decaying, a 0.1 mrad ripple (sign changes)."""
    return 0.02 * np.exp(-t / 0.02) + 1e-4 * np.sin(40.0 * t)


def _pose(
    *, duration: float = 0.5, hd_rot: np.ndarray | None = None, name: str = "pose", offset: float = 0.0
) -> SimulationResult:
    """A six-joint pose result at 1 kHz: a circle in space, h 0.3 mm off hd at the start; R = R_d exp(a(t) [z]).

    ``hd_rot`` (K, 3): the desired orientation's coordinates (default 0); ``h_rot = log(exp(hd_rot) exp(a z))``,
    so the angle of R_d^T R is |a(t)| whatever hd_rot is.
    """
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    path = CirclePath(center=np.array([0.4, 0.1, 0.3]), radius=0.1, normal=(1.0, 1.0, 1.0))
    vd = path.positions(t)
    hd = path.positions(t - 0.01)
    h = hd + 3e-4 * np.exp(-t / 0.02)[:, None] * np.array([1.0, -2.0, 2.0]) / 3.0 + offset
    desired = np.zeros((t.size, 3)) if hd_rot is None else hd_rot
    actual = np.array([log_so3(exp_so3(d) @ exp_so3([0.0, 0.0, a])) for d, a in zip(desired, _angle(t), strict=True)])
    joints = np.arange(1, 7)
    q = 0.2 * joints * np.sin(np.outer(t, joints))
    return SimulationResult(
        t=t, q=q, qd=np.gradient(q, t, axis=0), h=np.column_stack((h, actual)), hd=np.column_stack((hd, desired)),
        path=np.column_stack((vd, desired)), u=5.0 * np.cos(np.outer(t, 3 * joints)), currents=None,
        controller_state=np.zeros((t.size, 12)), name=name, task_axes=POSE, joint_names=None,
    )  # fmt: skip


def _planar(duration: float = 0.5, name: str = "planar") -> SimulationResult:
    """A two-joint planar (x, y) result, like the paper's."""
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    path = CirclePath(center=np.array([0.4, 0.1]))
    hd = path.positions(t - 0.01)
    h = hd + 3e-4 * np.exp(-t / 0.02)[:, None] * np.ones(2)
    q = np.column_stack((np.sin(t), np.cos(t)))
    return SimulationResult(
        t=t, q=q, qd=np.gradient(q, t, axis=0), h=h, hd=hd, path=path.positions(t), u=np.cos(np.outer(t, [1, 2])),
        currents=None, controller_state=np.zeros((t.size, 4)), name=name,
    )  # fmt: skip


def _shown(values: np.ndarray) -> np.ndarray:
    """``values`` (mm or mrad) as a log axis shows them: below 1e-6 (round-off) left off."""
    return np.where(values >= 1e-6, values, np.nan)


def _split(row: str) -> list[str]:
    r"""The cells of a markdown table row (``\|`` inside a cell is not a separator)."""
    return [cell.strip() for cell in re.split(r"(?<!\\)\|", row.strip().strip("|"))]


# -- metrics ----------------------------------------------------------------------------------------------------------


def test_orientation_metrics_are_rms_and_max_of_the_known_angle():
    result = _pose()
    a = np.abs(_angle(result.t))
    metrics = result.metrics()
    assert metrics.rms_orientation_error_rad == pytest.approx(math.sqrt(np.mean(a**2)), rel=1e-12)
    assert metrics.max_orientation_error_rad == pytest.approx(0.02, rel=1e-12)  # at t = 0
    assert metrics["max_orientation_error_rad"] == metrics.max_orientation_error_rad


def test_the_angle_is_relative_to_the_desired_orientation_and_is_rotation_angle_per_sample():
    t = np.arange(501) * 1e-3
    turning = np.column_stack((0.3 * np.sin(2 * t), 0.2 * t, 1.5 + 0.1 * t))  # hd_rot far from 0 and moving
    result = _pose(hd_rot=turning)
    h_rot, hd_rot = result.h[:, 3:], result.hd[:, 3:]
    angles = orientation_error_angles(h_rot, hd_rot)
    by_hand = [rotation_angle(exp_so3(d).T @ exp_so3(h)) for h, d in zip(h_rot, hd_rot, strict=True)]
    np.testing.assert_allclose(angles, by_hand, rtol=0, atol=1e-15)
    np.testing.assert_allclose(angles, np.abs(_angle(t)), rtol=1e-9, atol=1e-15)
    # the coordinate differences are not the angle once hd_rot is far from 0: the metric is the angle
    assert np.max(np.abs(np.linalg.norm(h_rot - hd_rot, axis=1) / angles - 1.0)) > 1e-3
    assert result.metrics().max_orientation_error_rad == pytest.approx(0.02, rel=1e-9)


def test_task_and_path_errors_are_over_the_position_only():
    result = _pose(offset=0.0)
    position_error = np.linalg.norm(result.h[:, :3] - result.hd[:, :3], axis=1)
    path_error = np.linalg.norm(result.h[:, :3] - result.path[:, :3], axis=1)
    metrics = result.metrics()
    assert metrics.rms_task_error_m == pytest.approx(math.sqrt(np.mean(position_error**2)), rel=1e-12)
    assert metrics.max_task_error_m == pytest.approx(3e-4, rel=1e-12)  # |(1, -2, 2) / 3| = 1 at t = 0
    assert metrics.rms_path_error_m == pytest.approx(math.sqrt(np.mean(path_error**2)), rel=1e-12)
    assert metrics.max_path_error_m == pytest.approx(float(np.max(path_error)), rel=1e-12)
    # the orientation error (20 mrad) is not in them: with it they would be some 60 times larger
    assert metrics.max_task_error_m < 0.02 / 50


def test_pose_metrics_have_every_key_in_order_with_labels():
    metrics = _pose(duration=0.05).metrics()
    assert tuple(metrics.as_dict()) == METRIC_KEYS == tuple(metrics) == metric_keys(POSE)
    index = METRIC_KEYS.index("max_path_error_m")
    assert METRIC_KEYS[index + 1 : index + 3] == ORIENTATION_METRIC_KEYS
    assert METRIC_LABELS["rms_orientation_error_rad"] == ("rms orientation error (mrad)", 1e3)
    assert METRIC_LABELS["max_orientation_error_rad"] == ("max orientation error (mrad)", 1e3)
    assert set(METRIC_LABELS) == set(METRIC_KEYS)
    assert len(metrics) == len(METRIC_KEYS) and "rms_orientation_error_rad" in metrics


def test_a_task_without_orientation_has_none_and_the_papers_keys():
    metrics = _planar().metrics()
    assert metrics.rms_orientation_error_rad is None and metrics.max_orientation_error_rad is None
    assert metrics["rms_orientation_error_rad"] is None  # indexing any metric works
    assert tuple(metrics.as_dict()) == PAPER_KEYS == tuple(metrics) == metric_keys(("x", "y")) == metric_keys(None)
    assert dict(metrics) == metrics.as_dict() and len(metrics) == len(PAPER_KEYS)
    assert "rms_orientation_error_rad" not in metrics
    with pytest.raises(KeyError, match="not a metric"):
        metrics["rms_orientation_error"]
    # the same numbers as without task axes (every column a position) and as with the default ones
    zeros = np.zeros((3, 3))
    kwargs = dict(t=np.arange(3.0), h=zeros + 1.0, hd=zeros, path=zeros, u=np.ones((3, 3)))
    assert compute_metrics(**kwargs) == compute_metrics(**kwargs, task_axes=("x", "y", "z"))


def test_a_nan_orientation_metric_is_stored_as_none():
    # a Monte Carlo row of a task without orientation (NaN in the table) read back as Metrics
    values = dict(_planar(duration=0.05).metrics().as_dict(), rms_orientation_error_rad=np.nan,
                  max_orientation_error_rad=float("nan"))  # fmt: skip
    assert Metrics(**values) == _planar(duration=0.05).metrics()
    assert Metrics(**values).as_dict() == _planar(duration=0.05).metrics().as_dict()


@pytest.mark.parametrize(
    "axes", [("x", "y", "z", "ry", "rx", "rz"), ("x", "y", "rz"), ("x", "y", "z", "rx", "ry", "rz", "r")]
)
def test_orientation_axes_other_than_rx_ry_rz_are_config_errors(axes):
    with pytest.raises(edrm.ConfigError, match="task_axes"):
        task_columns(axes)


def test_task_axes_that_do_not_name_the_columns_are_config_errors():
    zeros = np.zeros((3, 2))
    with pytest.raises(edrm.ConfigError, match="task_axes"):
        compute_metrics(t=np.arange(3.0), h=zeros, hd=zeros, path=zeros, u=zeros, task_axes=("x", "y", "z"))


def test_task_columns_split_a_pose():
    assert task_columns(POSE) == ([0, 1, 2], [3, 4, 5])
    assert task_columns(("x", "z")) == ([0, 1], [])
    assert task_columns(None, 3) == ([0, 1, 2], [])


def test_the_lost_reference_warning_judges_the_position_only():
    metrics = _pose(duration=0.05).metrics().as_dict()
    far = dict(metrics, max_orientation_error_rad=3.0)  # a large angle alone is not judged
    assert result_warnings(far) == []
    lost = dict(metrics, max_task_error_m=0.2)
    (warning,) = result_warnings(lost)
    assert warning.startswith("the arm lost its reference: max ||h - h_d|| (position) = 200 mm exceeds 50 mm")
    (planar,) = result_warnings(dict(_planar(duration=0.05).metrics().as_dict(), max_task_error_m=0.2))
    assert planar.startswith("the arm lost its reference: max ||h - h_d|| = 200 mm")  # unchanged


# -- the CSV ----------------------------------------------------------------------------------------------------------


def test_pose_header_names_the_orientation_columns_in_rad_after_the_position():
    header = timeseries_header(POSE, 6, False)
    assert header[:19] == (
        "t_s", "h_x_m", "h_y_m", "h_z_m", "h_rx_rad", "h_ry_rad", "h_rz_rad",
        "hd_x_m", "hd_y_m", "hd_z_m", "hd_rx_rad", "hd_ry_rad", "hd_rz_rad",
        "Vd_x_m", "Vd_y_m", "Vd_z_m", "Vd_rx_rad", "Vd_ry_rad", "Vd_rz_rad",
    )  # fmt: skip
    assert header[19:] == timeseries_header(("x", "y", "z"), 6, False)[10:]
    assert timeseries_header(("x", "y"), 2, False) == TIMESERIES_HEADER  # the paper's


def test_pose_csv_reads_back(tmp_path):
    result = _pose(duration=0.05)
    result.to_csv(tmp_path / "ts.csv")
    with open(tmp_path / "ts.csv", newline="") as handle:
        header = next(csv.reader(handle))
    assert tuple(header) == timeseries_header(POSE, 6, False) == tuple(result.timeseries_columns())
    table = np.loadtxt(tmp_path / "ts.csv", delimiter=",", skiprows=1)
    column = {name: table[:, i] for i, name in enumerate(header)}
    np.testing.assert_array_equal(column["t_s"], result.t)
    for prefix, values in (("h", result.h), ("hd", result.hd), ("Vd", result.path)):
        for i, axis in enumerate(POSE):
            unit = "rad" if axis.startswith("r") else "m"
            np.testing.assert_array_equal(column[f"{prefix}_{axis}_{unit}"], values[:, i])  # %.17g: exact
    np.testing.assert_array_equal(column["qdot6_rad_s"], result.qd[:, 5])


# -- metrics.json -----------------------------------------------------------------------------------------------------


def _write_run_files(folder, result, **options):
    """What ``edrm run`` writes for ``result`` into ``folder`` (an output folder it commits)."""
    from edrm._output import OutputFolder
    from edrm.cli._app import _write_run_files

    with OutputFolder(folder, option="--out", command="edrm run") as output:
        _write_run_files(output, result, **options)
        output.commit()


def test_metrics_json_has_the_orientation_errors_for_a_pose_only(tmp_path):
    _write_run_files(tmp_path / "planar", _planar(duration=0.05))
    assert tuple(json.loads((tmp_path / "planar" / "metrics.json").read_text())) == PAPER_KEYS
    _write_run_files(tmp_path / "pose", _pose(duration=0.05))
    written = json.loads((tmp_path / "pose" / "metrics.json").read_text())
    assert tuple(written) == METRIC_KEYS
    assert written["max_orientation_error_rad"] == pytest.approx(0.02, rel=1e-12)
    assert (tmp_path / "pose" / "timeseries.csv").read_text().splitlines()[0].split(",")[4] == "h_rx_rad"


@pytest.mark.parametrize(("make", "keys"), [(_pose, METRIC_KEYS), (_planar, PAPER_KEYS)], ids=["pose", "planar"])
def test_a_run_that_failed_at_its_first_sample_writes_null_metrics_of_its_task(tmp_path, make, keys):
    result = make(duration=0.05)
    empty = dataclasses.replace(
        result, **{name: getattr(result, name)[:0] for name in ("t", "q", "qd", "h", "hd", "path", "u")},
        controller_state=result.controller_state[:0],
    )  # fmt: skip
    failure = edrm.DivergenceError("a joint speed exceeded simulation.max_joint_speed", time=0.0, state=[0.0])
    _write_run_files(tmp_path, empty, failure=failure)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert tuple(written) == ("status", "reason", "failure_time_s", *keys)
    assert all(written[key] is None for key in keys)
    assert not (tmp_path / "timeseries.csv").exists()  # no sample to write


# -- figures ----------------------------------------------------------------------------------------------------------


def test_task_error_of_a_pose_has_position_and_orientation_on_separate_axes():
    result = _pose()
    figure = plot_task_error(result)
    position, orientation, norm, angle = figure.axes
    assert position.get_ylabel() == r"position $\xi$ (mm)"
    assert orientation.get_ylabel() == r"orientation $\xi$ (mrad)"
    assert [line.get_label() for line in position.get_lines()] == [r"$\xi_x$", r"$\xi_y$", r"$\xi_z$"]
    assert [line.get_label() for line in orientation.get_lines()] == [r"$\xi_{rx}$", r"$\xi_{ry}$", r"$\xi_{rz}$"]
    for ax, offset in ((position, 0), (orientation, 3)):
        for k, line in enumerate(ax.get_lines()):
            np.testing.assert_allclose(line.get_ydata(), 1e3 * result.task_error[:, offset + k])
    assert norm.get_yscale() == "log" and angle.get_yscale() == "log"
    assert norm.get_ylabel() == r"$\|\xi_{\mathrm{pos}}\|$ (mm)"
    assert angle.get_ylabel() == r"$\angle(R_d^T R)$ (mrad)"
    np.testing.assert_allclose(
        norm.get_lines()[0].get_ydata(), _shown(1e3 * np.linalg.norm(result.task_error[:, :3], axis=1))
    )
    np.testing.assert_allclose(angle.get_lines()[0].get_ydata(), _shown(1e3 * np.abs(_angle(result.t))), rtol=1e-9)
    assert angle.get_xlabel() == "t (s)"
    # each component panel is fitted to the steady state: the start-up peaks (0.3 mm, 20 mrad) are off scale
    assert position.get_ylim()[1] < 0.3 and orientation.get_ylim()[1] < 20.0
    assert "mm at" in position._left_title.get_text() and "mrad at" in orientation._left_title.get_text()
    assert "20 mrad" in orientation._left_title.get_text()
    figure.canvas.draw()


def test_task_error_of_a_pose_into_given_axes():
    result = _pose(duration=0.05)
    figure, (first, second) = plt.subplots(2)
    assert plot_task_error(result, ax=(first, second)) is figure
    assert len(first.get_lines()) == 3 and first.get_ylabel() == r"position $\xi$ (mm)"
    assert len(second.get_lines()) == 3 and second.get_ylabel() == r"orientation $\xi$ (mrad)"
    figure, ax = plt.subplots()
    plot_task_error(result, ax=ax)  # one axes: the position error
    assert [line.get_label() for line in ax.get_lines()] == [r"$\xi_x$", r"$\xi_y$", r"$\xi_z$"]
    with pytest.raises(edrm.ConfigError, match="ax"):
        plot_task_error(result, ax=[ax, ax, ax])


def test_path_of_a_pose_draws_the_position_columns_as_three_projections():
    result = _pose()
    figure = plot_path(result)
    *planes, distances = figure.axes
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in planes] == [
        ("x (m)", "y (m)"), ("x (m)", "z (m)"), ("y (m)", "z (m)"),
    ]  # fmt: skip
    for ax, (i, j) in zip(planes, ((0, 1), (0, 2), (1, 2)), strict=True):
        np.testing.assert_array_equal(ax.get_lines()[2].get_xydata(), result.h[:, [i, j]])
    _lag, error = distances.get_lines()
    np.testing.assert_allclose(error.get_ydata(), _shown(1e3 * np.linalg.norm(result.task_error[:, :3], axis=1)))
    figure, space = plt.figure(), None
    space = figure.add_subplot(projection="3d")
    plot_path(result, ax=space)
    np.testing.assert_array_equal(np.array(space.get_lines()[2].get_data_3d()).T, result.h[:, :3])


def test_ablation_overlay_of_a_pose_keeps_position_and_orientation_apart():
    result = _pose()
    other = dataclasses.replace(result, h=result.h + np.array([1e-5] * 3 + [1e-3] * 3))
    figure = plot_ablation_overlay(result, other)
    position, orientation, norm, angle = figure.axes
    assert len(position.get_lines()) == 6 and len(orientation.get_lines()) == 6
    assert len(norm.get_lines()) == 2 and len(angle.get_lines()) == 2
    assert [line.get_linestyle() for line in orientation.get_lines()] == ["-", "--", ":"] * 2
    assert [line.get_color() for line in angle.get_lines()] == ["tab:blue", "tab:red"]
    assert position.get_ylabel() == r"position $\xi$ (mm)" and orientation.get_ylabel() == r"orientation $\xi$ (mrad)"
    labels = [text.get_text() for text in figure.legends[0].get_texts()]
    assert labels == ["proposed", r"without the corrective term ($\mu = 0$)", r"$\xi_x$, $\xi_{rx}$",
                      r"$\xi_y$, $\xi_{ry}$", r"$\xi_z$, $\xi_{rz}$"]  # fmt: skip
    figure.canvas.draw()


@pytest.fixture(scope="module")
def pose_comparison():
    """A comparison's structure with synthetic pose runs and Monte Carlo studies whose trials have orientation."""
    scenario = edrm.scenarios.paper()
    names = ("proposed", "smc", "tde")
    results = {name: _pose(name=name) for name in names}
    rng = np.random.default_rng(1)
    studies = {}
    for name in names:
        metrics = np.array([list(_pose(duration=0.05).metrics().as_dict().values())] * 5) * rng.uniform(1, 2, (5, 1))
        studies[name] = MonteCarloResult(
            scenario=scenario, seed=0, trial_seeds=np.arange(5, dtype=np.uint64), parameter_names=("m1",),
            parameters=np.ones((5, 1)), metrics=metrics, status=np.array(["ok"] * 5), reason=np.array([""] * 5),
            failure_time_s=np.full(5, np.nan), corrective=True,
        )  # fmt: skip
    return ComparisonResult(scenario=scenario, controllers=names, results=results, failures={}, monte_carlo=studies)


def test_comparison_error_of_a_pose_has_a_position_and_an_orientation_column(pose_comparison):
    figure = plot_compare_error(pose_comparison)
    assert len(figure.axes) == 4  # (the smooth laws, smc) x (position, orientation)
    smooth_position, smooth_angle, _, smc_angle = figure.axes
    assert smooth_position.get_ylabel() == r"$\|\xi_{\mathrm{pos}}\|$ (mm)"
    assert smooth_angle.get_ylabel() == r"$\angle(R_d^T R)$ (mrad)"
    assert [line.get_label() for line in smooth_angle.get_lines()] == ["proposed", "tde"]
    result = pose_comparison.results["proposed"]
    angle = _shown(1e3 * np.abs(_angle(result.t)))
    np.testing.assert_allclose(smooth_angle.get_lines()[0].get_ydata(), angle, rtol=1e-9)
    position = _shown(1e3 * np.linalg.norm(result.task_error[:, :3], axis=1))
    np.testing.assert_allclose(smooth_position.get_lines()[0].get_ydata(), position)
    assert len(smc_angle.get_lines()) == 1 and smc_angle.get_yscale() == "log"
    figure.canvas.draw()


def test_comparison_box_plots_of_a_pose_add_the_orientation_error(pose_comparison):
    figure = plot_compare_monte_carlo(pose_comparison)
    assert [ax.get_xlabel() for ax in figure.axes] == [
        "rms task error (mm)", "rms orientation error (mrad)", "max |u| (V)", "total variation of u (V)",
    ]  # fmt: skip


def test_monte_carlo_histograms_of_a_pose_add_the_orientation_error(pose_comparison):
    study = pose_comparison.monte_carlo["proposed"]
    figure = plot_monte_carlo_histograms(study, pose_comparison.monte_carlo["tde"])
    assert [ax.get_xlabel() for ax in figure.axes] == [
        "rms task error (mm)", "rms orientation error (mrad)", "max |u| (V)",
    ]  # fmt: skip
    assert figure.axes[1].get_xscale() == "log"


# -- tables -----------------------------------------------------------------------------------------------------------


def test_comparison_tables_mixing_tasks_leave_the_missing_orientation_empty(pose_comparison, tmp_path):
    mixed = dataclasses.replace(
        pose_comparison, results={**pose_comparison.results, "tde": _planar(name="tde")}, monte_carlo=None
    )
    mixed.to_csv(tmp_path / "comparison.csv")
    rows = list(csv.DictReader((tmp_path / "comparison.csv").open()))
    assert [row["rms_orientation_error_rad"] == "" for row in rows] == [False, False, True]
    assert float(rows[0]["max_orientation_error_rad"]) == pytest.approx(0.02, rel=1e-12)
    table = [line for line in mixed.to_markdown().splitlines() if line.startswith("|")]
    header = _split(table[0])
    assert header[5:7] == ["rms ∠(R_dᵀR) (mrad)", "max ∠(R_dᵀR) (mrad)"]
    tde = _split(table[-1])
    assert tde[0] == "`tde`" and tde[5:7] == ["", ""] and tde[1] != ""


def test_tables_without_orientation_keep_their_columns(pose_comparison, tmp_path):
    planar = dataclasses.replace(
        pose_comparison, results={name: _planar(name=name) for name in pose_comparison.controllers}, monte_carlo=None
    )
    table = [line for line in planar.to_markdown().splitlines() if line.startswith("|")]
    assert "∠" not in table[0] and len(_split(table[0])) == 1 + len(PAPER_KEYS)
    planar.to_csv(tmp_path / "comparison.csv")
    rows = list(csv.reader((tmp_path / "comparison.csv").open()))
    assert rows[0] == ["controller", *METRIC_KEYS]  # a fixed header: the orientation columns are empty
    assert all(row[rows[0].index("rms_orientation_error_rad")] == "" for row in rows[1:])
    assert shown_metric_keys([_planar().metrics(), None]) == PAPER_KEYS
    assert shown_metric_keys([_planar().metrics(), _pose(duration=0.05).metrics()]) == METRIC_KEYS


def test_monte_carlo_comparison_markdown_of_a_pose_has_the_orientation_column(pose_comparison):
    lines = pose_comparison.to_markdown().splitlines()
    header = lines.index(next(line for line in lines if line.startswith("| controller | rms ‖h − h_d‖ (mm) | rms ∠")))
    assert lines[header + 1] == "|---|---:|---:|---:|---:|---:|"
    assert len(_split(lines[header])) == len(_split(lines[header + 2])) == 6


def test_monte_carlo_of_a_task_without_orientation_has_empty_cells_and_no_statistics(tmp_path):
    scenario = edrm.scenarios.paper()
    row = np.array([np.nan if key in ORIENTATION_METRIC_KEYS else 1.0 for key in METRIC_KEYS])
    study = MonteCarloResult(
        scenario=scenario, seed=0, trial_seeds=np.arange(3, dtype=np.uint64), parameter_names=("m1",),
        parameters=np.ones((3, 1)), metrics=np.array([row, row, np.full(row.size, np.nan)]),
        status=np.array(["ok", "ok", "diverged"]), reason=np.array(["", "", "x"]),
        failure_time_s=np.array([np.nan] * 3), corrective=True,
    )  # fmt: skip
    statistics = study.summary()["metrics"]
    assert statistics["rms_orientation_error_rad"] == {"median": None, "p95": None, "max": None}
    assert statistics["rms_task_error_m"] == {"median": 1.0, "p95": 1.0, "max": 1.0}
    study.to_csv(tmp_path / "trials.csv")
    rows = list(csv.DictReader((tmp_path / "trials.csv").open()))
    assert [row["max_orientation_error_rad"] for row in rows] == ["", "", ""]
    assert [row["rms_task_error_m"] for row in rows] == ["1.0", "1.0", ""]
    assert [ax.get_xlabel() for ax in plot_monte_carlo_histograms(study).axes] == ["rms task error (mm)", "max |u| (V)"]


def _text(table) -> str:
    from rich.console import Console

    console = Console(width=200, record=True)
    console.print(table)
    return console.export_text()


def test_cli_monte_carlo_tables_show_the_orientation_error_of_a_pose_only(pose_comparison):
    from edrm.cli._app import _compare_monte_carlo_table, _monte_carlo_table

    studies = pose_comparison.monte_carlo
    text = _text(_monte_carlo_table({"proposed": studies["proposed"]}, "pose"))
    assert "rms orientation error (mrad)" in text and "max orientation error (mrad)" in text
    assert "orientation error: the angle of R_d^T R" in text
    assert "rms angle (mrad)" in _text(_compare_monte_carlo_table(studies))
    row = np.array([np.nan if key in ORIENTATION_METRIC_KEYS else 1.0 for key in METRIC_KEYS])
    planar = dataclasses.replace(studies["proposed"], metrics=np.array([row] * 5))
    text = _text(_monte_carlo_table({"proposed": planar}, "planar"))
    assert "orientation" not in text and "rms task error (mm)" in text
    assert "angle" not in _text(_compare_monte_carlo_table({"proposed": planar}))
