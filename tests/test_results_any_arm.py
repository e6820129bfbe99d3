"""Results, the time-series CSV, the figures and the circle path for any number of joints and task axes."""

from __future__ import annotations

import dataclasses
import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

import edrm
from edrm.plotting import (
    PAPER_FIGURES,
    plot_ablation_overlay,
    plot_compare_error,
    plot_compare_monte_carlo,
    plot_compare_voltage,
    plot_monte_carlo_histograms,
    plot_path,
    plot_task_error,
    plot_voltages,
    save_paper_figures,
)
from edrm.simulation import TIMESERIES_HEADER, SimulationResult, simulate_closed_loop
from edrm.simulation._result import timeseries_header
from edrm.trajectories import CirclePath, PointPath

plt.switch_backend("Agg")

SHORT = edrm.scenarios.paper().with_({"simulation.duration": 0.2})
SIX_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _synthetic(
    n: int,
    axes: tuple[str, ...],
    *,
    currents: bool = False,
    joint_names: tuple[str, ...] | None = None,
    duration: float = 0.5,
    name: str = "synthetic",
    voltage_limit: float | None = None,
) -> SimulationResult:
    """A result of ``n`` joints and task ``axes`` sampled at 1 kHz: a circle, a lagging hd, an h that settles on it."""
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    m = len(axes)
    center = np.array([0.4, 0.1, 0.3])[:m]
    path = CirclePath(center=center, radius=0.1, normal=(1.0, 1.0, 1.0)) if m == 3 else CirclePath(center=center)
    vd = path.positions(t)
    hd = path.positions(t - 0.01)
    h = hd + 3e-4 * np.exp(-t / 0.02)[:, None] * np.ones(m) + 1e-6 * np.sin(40 * t)[:, None]
    joints = np.arange(1, n + 1)
    q = 0.2 * joints * np.sin(np.outer(t, joints))
    return SimulationResult(
        t=t, q=q, qd=np.gradient(q, t, axis=0), h=h, hd=hd, path=vd, u=5.0 * np.cos(np.outer(t, 3 * joints)),
        currents=0.1 * q if currents else None, controller_state=np.zeros((t.size, 2 * m)), name=name,
        voltage_limit=voltage_limit, task_axes=axes, joint_names=joint_names,
    )  # fmt: skip


def _paper_readable():
    built = SHORT.with_({"simulation.duration": 0.01}).build()
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine="readable",
    )  # fmt: skip


# -- SimulationResult and the CSV -------------------------------------------------------------------------------------


def test_the_paper_header_is_unchanged():
    assert TIMESERIES_HEADER == (
        "t_s", "h_x_m", "h_y_m", "hd_x_m", "hd_y_m", "Vd_x_m", "Vd_y_m",
        "u1_V", "u2_V", "q1_rad", "q2_rad", "qdot1_rad_s", "qdot2_rad_s",
    )  # fmt: skip
    assert timeseries_header(("x", "y"), 2, False) == TIMESERIES_HEADER


@pytest.mark.parametrize("engine_run", [_paper_readable, lambda: edrm.simulate(SHORT)], ids=["readable", "auto"])
def test_a_paper_run_names_its_axes_and_writes_the_paper_header(engine_run, tmp_path):
    result = engine_run()
    assert result.task_axes == ("x", "y")
    assert result.joint_names in (None, ("q1", "q2"))  # the compiled core leaves the default
    result.to_csv(tmp_path / "ts.csv")
    assert (tmp_path / "ts.csv").read_text().splitlines()[0] == ",".join(TIMESERIES_HEADER)
    assert tuple(result.timeseries_columns()) == TIMESERIES_HEADER


def test_three_joints_xyz_with_currents_has_the_expected_header_and_reads_back(tmp_path):
    result = _synthetic(3, ("x", "y", "z"), currents=True)
    expected = (
        "t_s", "h_x_m", "h_y_m", "h_z_m", "hd_x_m", "hd_y_m", "hd_z_m", "Vd_x_m", "Vd_y_m", "Vd_z_m",
        "u1_V", "u2_V", "u3_V", "q1_rad", "q2_rad", "q3_rad", "qdot1_rad_s", "qdot2_rad_s", "qdot3_rad_s",
        "i1_A", "i2_A", "i3_A",
    )  # fmt: skip
    assert timeseries_header(("x", "y", "z"), 3, True) == expected
    target = tmp_path / "ts.csv"
    result.to_csv(target)
    assert target.read_text().splitlines()[0] == ",".join(expected)
    rows = np.loadtxt(target, delimiter=",", skiprows=1)
    assert rows.shape == (result.t.size, len(expected))
    blocks = [result.t[:, None], result.h, result.hd, result.path, result.u, result.q, result.qd, result.currents]
    np.testing.assert_array_equal(rows, np.column_stack(blocks))  # %.17g: every float back exactly


def test_a_planar_xz_result_names_its_columns_by_its_axes(tmp_path):
    result = _synthetic(2, ("x", "z"))
    header = timeseries_header(result.task_axes, 2, False)
    assert header[:7] == ("t_s", "h_x_m", "h_z_m", "hd_x_m", "hd_z_m", "Vd_x_m", "Vd_z_m")
    assert header[7:] == TIMESERIES_HEADER[7:]
    columns = result.timeseries_columns()
    np.testing.assert_array_equal(columns["h_z_m"], result.h[:, 1])
    np.testing.assert_array_equal(columns["qdot2_rad_s"], result.qd[:, 1])


def test_six_joints_without_currents():
    header = timeseries_header(("x", "y", "z"), 6, False)
    assert len(header) == 1 + 9 + 18 and header[-1] == "qdot6_rad_s" and "i1_A" not in header


BAD = {
    "two names for three axes": (dict(axes=("x", "y")), "task_axes"),
    "a repeated axis": (dict(axes=("x", "x", "z")), "task_axes"),
    "one string for the axes": (dict(axes="xyz"), "task_axes"),
    "an empty axis name": (dict(axes=("x", "", "z")), "task_axes"),
    "two joint names for three joints": (dict(joint_names=("a", "b")), "joint_names"),
    "a joint name with a comma": (dict(joint_names=("a", "b,c", "d")), "joint_names"),
}


@pytest.mark.parametrize(("change", "key"), BAD.values(), ids=BAD.keys())
def test_names_that_do_not_fit_the_arrays_are_config_errors(change, key):
    base = _synthetic(3, ("x", "y", "z"), duration=0.01)
    with pytest.raises(edrm.ConfigError, match=rf"result\.{key}"):
        dataclasses.replace(base, task_axes=change.get("axes", base.task_axes), joint_names=change.get("joint_names"))


def test_arrays_of_different_widths_are_config_errors():
    base = _synthetic(3, ("x", "y", "z"), duration=0.01)
    with pytest.raises(edrm.ConfigError, match="h, hd and path"):
        dataclasses.replace(base, hd=base.hd[:, :2])
    with pytest.raises(edrm.ConfigError, match="q, qd, u and currents"):
        dataclasses.replace(base, u=base.u[:, :2])
    with pytest.raises(edrm.ConfigError, match=r"result\.h\b"):
        dataclasses.replace(base, h=base.h[:, 0], hd=base.hd[:, 0], path=base.path[:, 0])
    # the default axes are the paper's: a three-axis result must say which axes it has
    arrays = {f.name: getattr(base, f.name) for f in dataclasses.fields(base) if f.name not in ("task_axes",)}
    with pytest.raises(edrm.ConfigError, match="task_axes"):
        SimulationResult(**arrays)


def test_names_are_stored_as_tuples():
    result = dataclasses.replace(_synthetic(3, ("x", "y", "z"), duration=0.01), task_axes=["x", "y", "z"],
                                 joint_names=["a", "b", "c"])  # fmt: skip
    assert result.task_axes == ("x", "y", "z") and result.joint_names == ("a", "b", "c")


# -- figures ----------------------------------------------------------------------------------------------------------

ARMS = {
    "3 joints, xyz": dict(n=3, axes=("x", "y", "z")),
    "6 joints, xyz": dict(n=6, axes=("x", "y", "z"), joint_names=SIX_JOINTS),
    "2 joints, xz": dict(n=2, axes=("x", "z")),
}


@pytest.fixture(params=list(ARMS), scope="module")
def arm(request):
    return _synthetic(**ARMS[request.param])


def test_every_figure_function_runs_for_any_arm(arm, tmp_path):
    for figure in (plot_path(arm), plot_task_error(arm), plot_voltages(arm), plot_ablation_overlay(arm, arm)):
        figure.canvas.draw()
    written = save_paper_figures(arm, tmp_path)
    assert [p.name for p in written] == list(PAPER_FIGURES)
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)


def test_path_of_three_axes_has_three_projections_on_one_scale_and_the_distances():
    result = _synthetic(3, ("x", "y", "z"))
    figure = plot_path(result)
    *planes, distances = figure.axes
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in planes] == [
        ("x (m)", "y (m)"), ("x (m)", "z (m)"), ("y (m)", "z (m)"),
    ]  # fmt: skip
    for ax, (i, j) in zip(planes, ((0, 1), (0, 2), (1, 2)), strict=True):
        path_line, hd_line, h_line, _start = ax.get_lines()
        np.testing.assert_array_equal(path_line.get_xydata(), result.path[:, [i, j]])
        np.testing.assert_array_equal(hd_line.get_xydata(), result.hd[:, [i, j]])
        np.testing.assert_array_equal(h_line.get_xydata(), result.h[:, [i, j]])
        assert ax.child_axes == []  # no insets on the projections
    widths = [np.diff(ax.get_xlim())[0] for ax in planes] + [np.diff(ax.get_ylim())[0] for ax in planes]
    assert widths == pytest.approx([widths[0]] * 6)  # one scale for the three
    assert distances.get_yscale() == "log" and len(distances.get_lines()) == 2
    assert distances.get_xlabel() == "t (s)"
    labels = [text.get_text() for text in figure.legends[0].get_texts()]
    assert labels[:4] == [r"path $V_d$", r"desired output $h_d$", r"actual $h$", "start"] and len(labels) == 6


def test_path_of_a_planar_xz_task_labels_its_axes_and_inset():
    result = _synthetic(2, ("x", "z"))
    figure = plot_path(result)
    plane, _ = figure.axes
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("x (m)", "z (m)")
    (inset,) = plane.child_axes
    assert (inset.get_xlabel(), inset.get_ylabel()) == ("x − x(0) (mm)", "z − z(0) (mm)")


def test_path_of_three_axes_into_a_given_axes():
    result = _synthetic(3, ("x", "y", "z"))
    figure, ax = plt.subplots()
    assert plot_path(result, ax=ax, plane=("x", "z")) is figure
    assert figure.axes == [ax] and (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "z (m)")
    np.testing.assert_array_equal(ax.get_lines()[2].get_xydata(), result.h[:, [0, 2]])
    assert len(ax.child_axes) == 1 and "x-z" in ax.get_title()
    figure = plt.figure()
    space = figure.add_subplot(projection="3d")
    plot_path(result, ax=space)
    assert (space.get_xlabel(), space.get_ylabel(), space.get_zlabel()) == ("x (m)", "y (m)", "z (m)")
    assert len(space.get_lines()) == 4
    np.testing.assert_array_equal(np.array(space.get_lines()[2].get_data_3d()).T, result.h)


@pytest.mark.parametrize(
    ("plane", "where"),
    [(("x", "q"), "2d"), (("x", "x"), "2d"), (("x", "y"), "none"), (("x", "y"), "3d")],
)
def test_a_plane_that_cannot_be_drawn_is_a_config_error(plane, where):
    result = _synthetic(3, ("x", "y", "z"), duration=0.01)
    figure = plt.figure()
    ax = {"2d": figure.add_subplot(), "3d": figure.add_subplot(projection="3d"), "none": None}[where]
    with pytest.raises(edrm.ConfigError, match="plane"):
        plot_path(result, ax=ax, plane=plane)


def test_path_needs_two_or_three_axes():
    three = _synthetic(4, ("x", "y", "z"), duration=0.01)
    four = {name: np.column_stack((getattr(three, name), getattr(three, name)[:, 0])) for name in ("h", "hd", "path")}
    result = dataclasses.replace(three, **four, task_axes=("x", "y", "z", "w"))
    with pytest.raises(edrm.ConfigError, match="task_axes"):
        plot_path(result)


@pytest.mark.parametrize("axes", [("x", "y", "z"), ("x", "z"), ("y", "z")])
def test_task_error_has_one_component_per_axis_and_the_norm(axes):
    result = _synthetic(len(axes), axes)
    figure = plot_task_error(result)
    components, norm = figure.axes
    assert [line.get_label() for line in components.get_lines()] == [rf"$\xi_{a}$" for a in axes]
    for line, column in zip(components.get_lines(), range(len(axes)), strict=True):
        np.testing.assert_allclose(line.get_ydata(), 1e3 * result.task_error[:, column])
    assert len(norm.get_lines()) == 1 and norm.get_yscale() == "log"
    np.testing.assert_allclose(norm.get_lines()[0].get_ydata(), 1e3 * np.linalg.norm(result.task_error, axis=1))


def test_ablation_overlay_of_three_axes():
    result = _synthetic(3, ("x", "y", "z"))
    figure = plot_ablation_overlay(result, dataclasses.replace(result, h=result.h + 1e-5))
    components, norm = figure.axes
    assert len(components.get_lines()) == 6 and len(norm.get_lines()) == 2
    assert [line.get_linestyle() for line in components.get_lines()] == ["-", "--", ":"] * 2
    labels = [text.get_text() for text in figure.legends[0].get_texts()]
    assert labels[:3] == [rf"proposed $\xi_{a}$" for a in "xyz"]
    with pytest.raises(edrm.ConfigError, match="task axes"):
        plot_ablation_overlay(result, _synthetic(2, ("x", "y")))


def test_voltages_of_three_joints_share_one_axes():
    figure = plot_voltages(_synthetic(3, ("x", "y", "z"), joint_names=("a", "q2", "c")))
    (ax,) = figure.axes
    assert len(ax.get_lines()) == 3 and len(ax.child_axes) == 1
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["$u_1$ (a)", "$u_2$", "$u_3$ (c)"]


def test_voltages_of_six_joints_get_one_panel_each_on_a_shared_time_axis():
    result = _synthetic(6, ("x", "y", "z"), joint_names=SIX_JOINTS, voltage_limit=5.0)
    figure = plot_voltages(result)
    assert len(figure.axes) == 6
    for joint, ax in enumerate(figure.axes):
        curve = ax.get_lines()[0]
        np.testing.assert_array_equal(curve.get_ydata(), result.u[:, joint])
        assert ax.get_ylabel() == f"$u_{joint + 1}$ (V)"
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend[0] == f"$u_{joint + 1}$ ({SIX_JOINTS[joint]})"
        assert ("voltage limit" in legend) == (joint == 0)  # the limit is named once
        assert ax.get_ylim()[0] < -5.0 and ax.get_ylim()[1] > 5.0
        assert ax.child_axes == []
    assert figure.axes[-1].get_xlabel() == "t (s)"
    assert all(ax.get_shared_x_axes().joined(ax, figure.axes[0]) for ax in figure.axes)
    # into a given axes every joint shares it
    one, ax = plt.subplots()
    plot_voltages(result, ax=ax, inset=False)
    assert one.axes == [ax] and len([line for line in ax.get_lines() if line.get_linestyle() != ":"]) == 6


def test_paper_figures_keep_their_labels():
    result = edrm.simulate(SHORT)
    plane, _ = plot_path(result).axes
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("x (m)", "y (m)")
    (inset,) = plane.child_axes
    assert (inset.get_xlabel(), inset.get_ylabel()) == ("x − x(0) (mm)", "y − y(0) (mm)")
    components, _ = plot_task_error(result).axes
    assert [line.get_label() for line in components.get_lines()] == [r"$\xi_x$", r"$\xi_y$"]
    (ax,) = plot_voltages(result).axes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["$u_1$", "$u_2$"]


@pytest.fixture(scope="module")
def six_joint_comparison():
    """A real comparison's structure (and Monte Carlo studies) with synthetic six-joint results in place."""
    comparison = edrm.compare(SHORT, controllers="proposed,smc,tde", trials=4, workers=1)
    results = {
        name: _synthetic(6, ("x", "y", "z"), joint_names=SIX_JOINTS, name=name) for name in comparison.controllers
    }
    return dataclasses.replace(comparison, results=results)


def test_comparison_figures_for_six_joints(six_joint_comparison):
    error = plot_compare_error(six_joint_comparison)
    assert len(error.axes) == 2  # the smooth laws, then smc on its own
    assert [line.get_label() for line in error.axes[0].get_lines()] == ["proposed", "tde"]
    voltage = plot_compare_voltage(six_joint_comparison)
    axes = np.array(voltage.axes).reshape(6, 2)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == [f"$u_{j}$ (V)" for j in range(1, 7)]
    for joint, row in enumerate(axes):
        np.testing.assert_array_equal(
            row[1].get_lines()[0].get_ydata(), six_joint_comparison.results["smc"].u[:, joint]
        )
    assert voltage.get_size_inches()[1] == pytest.approx(1.2 + 1.4 * 6)
    assert len(plot_compare_monte_carlo(six_joint_comparison).axes) == 3  # metrics only: any arm
    assert len(plot_monte_carlo_histograms(six_joint_comparison.monte_carlo["proposed"]).axes) == 2


# -- the circle path --------------------------------------------------------------------------------------------------

NORMALS = [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (1.0, 2.0, -0.5), (-3.0, 0.1, 0.2)]


def _circle(normal, **overrides):
    values = dict(center=(0.4, -0.1, 0.3), radius=0.12, angular_rate=2.3, phase=0.7, normal=normal)
    return CirclePath(**{**values, **overrides})


@pytest.mark.parametrize("normal", NORMALS)
def test_a_3d_circle_lies_in_its_plane_at_its_radius(normal):
    circle = _circle(normal)
    unit = np.array(normal) / np.linalg.norm(normal)
    np.testing.assert_allclose(circle.normal, unit, rtol=0, atol=1e-15)
    assert circle.n_task == 3
    times = np.linspace(0.0, 3.0, 301)
    points = circle.positions(times)
    assert points.shape == (301, 3)
    np.testing.assert_allclose((points - circle.center) @ unit, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(points - circle.center, axis=1), 0.12, rtol=1e-14)
    np.testing.assert_allclose(points, np.array([circle.position(float(t)) for t in times]), rtol=0, atol=1e-15)
    e1, e2 = circle.plane_basis
    np.testing.assert_allclose([e1 @ e1, e2 @ e2, e1 @ e2, e1 @ unit, e2 @ unit], [1, 1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(np.cross(e1, e2), unit, atol=1e-15)  # right-handed: counter-clockwise about normal


@pytest.mark.parametrize("circle", [CirclePath(), CirclePath(center=(0.3, 0.2), phase=1.0, angular_rate=-4.0),
                                    *(_circle(n) for n in NORMALS)])  # fmt: skip
def test_velocity_and_acceleration_are_the_derivatives_of_position(circle):
    step = 1e-5
    for t in (0.0, 0.37, 1.9):
        central = (circle.position(t + step) - circle.position(t - step)) / (2 * step)
        np.testing.assert_allclose(circle.velocity(t), central, rtol=0, atol=1e-8)
        second = (circle.velocity(t + step) - circle.velocity(t - step)) / (2 * step)
        np.testing.assert_allclose(circle.acceleration(t), second, rtol=0, atol=1e-7)


def test_the_in_plane_basis_follows_the_rule():
    up = _circle((0.0, 0.0, 2.0), phase=0.0)
    np.testing.assert_array_equal(up.plane_basis[0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(up.plane_basis[1], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(up.position(0.0), up.center + np.array([0.12, 0.0, 0.0]))  # starts at centre + radius x
    assert up.velocity(0.0)[1] > 0  # counter-clockwise seen from above
    along_x = _circle((-2.0, 0.0, 0.0))  # parallel to x: e1 from world y
    np.testing.assert_array_equal(along_x.plane_basis[0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(along_x.plane_basis[1], np.cross([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    along_y = _circle((0.0, 1.0, 0.0))
    np.testing.assert_array_equal(along_y.plane_basis[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(along_y.plane_basis[1], [0.0, 0.0, -1.0])  # y cross x
    tilted = _circle((1.0, 1.0, 0.0))
    np.testing.assert_allclose(tilted.plane_basis[0], [math.sqrt(0.5), -math.sqrt(0.5), 0.0])


def test_the_paper_circle_is_unchanged():
    circle = CirclePath(center=(0.35, 0.35), radius=0.15, angular_rate=math.pi, phase=0.0)
    assert circle.n_task == 2 and CirclePath().n_task == 2
    for t in (0.0, 0.123, 1.5, 7.77):
        angle = math.pi * t
        cos, sin = math.cos(angle), math.sin(angle)
        assert np.array_equal(circle.position(t), np.array([0.35, 0.35]) + 0.15 * np.array([cos, sin]))
        assert np.array_equal(circle.velocity(t), 0.15 * math.pi * np.array([-sin, cos]))
        assert np.array_equal(circle.acceleration(t), -0.15 * math.pi**2 * np.array([cos, sin]))
    times = np.linspace(0.0, 2.0, 11)
    expected = np.array([0.35, 0.35]) + 0.15 * np.stack((np.cos(math.pi * times), np.sin(math.pi * times)), axis=-1)
    assert np.array_equal(circle.positions(times), expected)
    np.testing.assert_array_equal(CirclePath(normal=(0.0, 0.0, 5.0)).position(0.3), CirclePath().position(0.3))


@pytest.mark.parametrize(
    ("arguments", "key"),
    [
        (dict(center=(0.4, 0.0, 0.3), normal=(0.0, 0.0, 0.0)), "path.normal"),
        (dict(center=(0.4, 0.0, 0.3), normal=(0.0, 1.0)), "path.normal"),
        (dict(center=(0.4, 0.0, 0.3), normal=(0.0, math.nan, 1.0)), "path.normal"),
        (dict(center=(0.4, 0.3), normal=(1.0, 0.0, 0.0)), "path.normal"),
        (dict(center=(0.4, 0.3), normal=(0.0, 0.0, -1.0)), "path.normal"),
        (dict(center=(0.4, 0.3, 0.2, 0.1)), "path.center"),
        (dict(center=(0.4, 0.3, 0.2), radius=0.0), "path.radius"),
    ],
)
def test_a_circle_that_cannot_be_is_a_config_error_naming_its_key(arguments, key):
    with pytest.raises(edrm.ConfigError, match=key.replace(".", r"\.")):
        CirclePath(**arguments)


def test_a_3d_circle_pickles_and_replaces():
    import pickle

    circle = _circle((1.0, 2.0, 3.0))
    copy = pickle.loads(pickle.dumps(circle))
    np.testing.assert_array_equal(copy.positions(np.arange(5.0)), circle.positions(np.arange(5.0)))
    moved = dataclasses.replace(circle, normal=(0.0, 0.0, 1.0))
    np.testing.assert_array_equal(moved.plane_basis[0], [1.0, 0.0, 0.0])


def test_a_point_path_of_three_coordinates():
    point = PointPath(target=(0.4, 0.1, 0.3))
    assert point.n_task == 3 and point.positions(np.arange(4.0)).shape == (4, 3)
