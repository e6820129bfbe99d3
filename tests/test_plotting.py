"""Figures: panels and insets where the reader needs them, titles and tick labels that fit, degenerate input."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.ticker import FixedLocator, FuncFormatter

import edrm
from edrm.analysis import METRIC_LABELS
from edrm.plotting import (
    plot_ablation_overlay,
    plot_compare_error,
    plot_compare_monte_carlo,
    plot_compare_voltage,
    plot_monte_carlo_histograms,
    plot_path,
    plot_task_error,
    plot_voltages,
)
from edrm.plotting._layout import fit_text_width, log_ticks, renderer_of, thin_ticks, visible_tick_labels

plt.switch_backend("Agg")  # files and measurements only, whatever the developer's default backend

PAPER = edrm.scenarios.paper()
ONE_SECOND = PAPER.with_({"simulation.duration": 1.0})
SHORT = PAPER.with_({"simulation.duration": 0.2})
LONG_NAME = "paper, trial seed 12345678901234567890"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def run():
    return edrm.simulate(ONE_SECOND)


@pytest.fixture(scope="module")
def ablation_run():
    return edrm.simulate(ONE_SECOND.with_({"controller.corrective": False}))


@pytest.fixture(scope="module")
def comparison():
    return edrm.compare(SHORT, controllers="proposed,smc,tde", trials=8, workers=1)


@pytest.fixture(scope="module")
def study():
    return edrm.monte_carlo(SHORT, trials=8, seed=3, workers=1)


def _head(result, count: int):
    """The first ``count`` samples of a run (what a run that stopped early returns)."""
    arrays = {f.name: getattr(result, f.name) for f in dataclasses.fields(result)}
    sliced = {name: value[:count] if isinstance(value, np.ndarray) else value for name, value in arrays.items()}
    return dataclasses.replace(result, **sliced)


def _failed(study, ok: int = 0):
    """``study`` with all but its first ``ok`` trials marked diverged (metrics NaN, as a failed trial has)."""
    status = study.status.copy()
    status[ok:] = "diverged"
    metrics = study.metrics.copy()
    metrics[ok:] = np.nan
    reason = study.reason.copy()
    reason[ok:] = "joint speed above the limit"
    return dataclasses.replace(study, status=status, metrics=metrics, reason=reason)


def _in_box(ax, x, y, bounds) -> int:
    """How many points ``(x, y)`` (data) fall inside ``bounds`` (axes fractions) of ``ax``."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    fx, fy = (np.asarray(x) - x0) / (x1 - x0), (np.asarray(y) - y0) / (y1 - y0)
    bx, by, bw, bh = bounds
    return int(np.count_nonzero((fx > bx) & (fx < bx + bw) & (fy > by) & (fy < by + bh)))


def _inset_bounds(ax, inset):
    """The inset's box in ``ax``'s axes fractions (after a layout pass)."""
    renderer_of(ax.figure)
    box = inset.get_position().transformed(ax.figure.transFigure).transformed(ax.transAxes.inverted())
    return (box.x0, box.y0, box.width, box.height)


def _assert_line(line, x, y) -> None:
    """``line`` draws exactly the points ``(x, y)``."""
    np.testing.assert_allclose(line.get_xdata(), x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(line.get_ydata(), y, rtol=1e-12, atol=0)


def _legend_texts(legend) -> list[str]:
    return [text.get_text() for text in legend.get_texts()]


def _assert_limits_hold(ax, x=None, y=None) -> None:
    """The axes' limits contain every finite value of ``x`` and ``y`` (nothing drawn is cut off)."""
    for values, (low, high) in ((x, ax.get_xlim()), (y, ax.get_ylim())):
        if values is not None:
            finite = np.asarray(values)[np.isfinite(values)]
            assert low <= finite.min() and finite.max() <= high, (low, high, finite.min(), finite.max())


def _assert_texts_inside(figure) -> None:
    """Every title (figure and axes) lies within the figure's width and height."""
    renderer = renderer_of(figure)
    frame = figure.bbox
    texts = [*figure.texts, *(t for ax in figure.axes for t in (ax.title, ax._left_title, ax._right_title))]
    for text in texts:
        if not text.get_text() or not text.get_visible():
            continue
        box = text.get_window_extent(renderer)
        assert box.x0 >= frame.x0 - 0.5 and box.x1 <= frame.x1 + 0.5, f"{text.get_text()!r} is cut at the sides"
        assert box.y0 >= frame.y0 - 0.5 and box.y1 <= frame.y1 + 0.5, f"{text.get_text()!r} is cut at the top"


def _assert_no_tick_overlap(figure) -> None:
    renderer = renderer_of(figure)
    for ax in figure.axes:
        for axis in (ax.xaxis, ax.yaxis):
            boxes = [label.get_window_extent(renderer) for label in visible_tick_labels(axis)]
            for i in range(len(boxes)):
                for j in range(i + 1, len(boxes)):
                    assert not boxes[i].overlaps(boxes[j]), f"tick labels {i} and {j} of {ax.get_xlabel()!r} overlap"


def _assert_legends_beside(figure) -> None:
    """No legend lies on an axes' plotting area."""
    renderer = renderer_of(figure)
    legends = [*figure.legends, *(ax.get_legend() for ax in figure.axes if ax.get_legend() is not None)]
    assert legends
    for legend in legends:
        for ax in figure.axes:
            assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


# -- Fig. 1 -----------------------------------------------------------------------------------------------------------


def test_path_figure_has_the_plane_the_distances_and_an_inset_of_the_start(run):
    figure = plot_path(run)
    plane, distances = figure.axes
    (inset,) = plane.child_axes
    count = int(np.count_nonzero(run.t <= 0.05)) + 1
    path_line, hd_line, h_line = inset.get_lines()[:3]
    np.testing.assert_allclose(h_line.get_xydata(), 1e3 * (run.h[:count] - run.h[0]))
    np.testing.assert_allclose(path_line.get_xydata(), 1e3 * (run.path[:count] - run.h[0]))
    # the three curves are told apart in the inset: at their largest, h is pixels away from hd, hd from Vd
    renderer_of(figure)
    pixels = {line: inset.transData.transform(line.get_xydata()) for line in (path_line, hd_line, h_line)}
    box = inset.get_window_extent()
    # Vd runs ahead of the inset's frame: compare it with hd where both are drawn
    pairs = zip(pixels[path_line], pixels[hd_line], strict=True)
    shown = np.array([box.contains(*a) and box.contains(*b) for a, b in pairs])
    assert np.max(np.linalg.norm(pixels[h_line] - pixels[hd_line], axis=1)) > 10.0
    assert np.max(np.linalg.norm(pixels[hd_line] - pixels[path_line], axis=1)[shown]) > 10.0
    # the inset sits on no part of the drawn circle
    assert _in_box(plane, run.path[:, 0], run.path[:, 1], _inset_bounds(plane, inset)) == 0
    assert _in_box(plane, run.h[:, 0], run.h[:, 1], _inset_bounds(plane, inset)) == 0
    assert distances.get_yscale() == "log"
    lag, error = distances.get_lines()
    np.testing.assert_allclose(lag.get_ydata()[1:], 1e3 * np.linalg.norm(run.hd - run.path, axis=1)[1:])
    np.testing.assert_allclose(error.get_ydata()[1:], 1e3 * np.linalg.norm(run.h - run.hd, axis=1)[1:])
    assert np.isnan(error.get_ydata()[0])  # hd(0) = h(0): a round-off zero is left off the log axis
    # the plane draws the whole path, hd and h in m, named, on limits that hold them
    for line, points in zip(plane.get_lines()[:3], (run.path, run.hd, run.h), strict=True):
        _assert_line(line, points[:, 0], points[:, 1])
        _assert_limits_hold(plane, points[:, 0], points[:, 1])
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("x (m)", "y (m)")
    assert (distances.get_xlabel(), distances.get_ylabel()) == ("t (s)", "distance (mm)")
    np.testing.assert_array_equal(lag.get_xdata(), run.t)
    assert distances.get_xlim() == (run.t[0], run.t[-1])
    assert _legend_texts(figure.legends[0]) == [
        r"path $V_d$", r"desired output $h_d$", r"actual $h$", "start",
        r"$\|h_d - V_d\|$: lag of the reference model (16)", r"$\|h - h_d\| = \|\xi\|$: tracking error (18)",
    ]  # fmt: skip
    _assert_legends_beside(figure)


def test_path_into_a_given_axes_draws_only_the_plane(run):
    figure, ax = plt.subplots()
    assert plot_path(run, ax=ax) is figure
    assert figure.axes == [ax] and len(ax.child_axes) == 1
    for line, points in zip(ax.get_lines(), (run.path, run.hd, run.h, run.h[:1]), strict=True):
        _assert_line(line, points[:, 0], points[:, 1])
    assert _legend_texts(ax.get_legend()) == [r"path $V_d$", r"desired output $h_d$", r"actual $h$", "start"]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    figure, ax = plt.subplots()
    plot_path(run, ax=ax, inset=False)
    assert ax.child_axes == []


# -- Fig. 2 and the ablation ------------------------------------------------------------------------------------------


def test_task_error_scales_the_linear_panel_to_the_steady_state_and_shows_the_start_on_a_log_panel(run):
    figure = plot_task_error(run)
    components, norm = figure.axes
    steady = 1e3 * np.max(np.abs(run.task_error[run.t >= 0.1]))
    start = 1e3 * np.max(np.abs(run.task_error))
    assert start > 10 * steady  # the transient that would flatten the steady state
    assert components.get_ylim() == pytest.approx((-1.15 * steady, 1.15 * steady))
    peak = 1e3 * np.max(np.linalg.norm(run.task_error, axis=1))
    assert f"{peak:.3g} mm" in components._left_title.get_text()
    assert norm.get_yscale() == "log"
    np.testing.assert_allclose(norm.get_lines()[0].get_ydata()[1:], 1e3 * np.linalg.norm(run.task_error, axis=1)[1:])
    for axis, line in enumerate(components.get_lines()):
        _assert_line(line, run.t, 1e3 * run.task_error[:, axis])  # mm
    assert _legend_texts(components.get_legend()) == [r"$\xi_x$", r"$\xi_y$"]
    assert components.get_ylabel() == r"$\xi = h - h_d$ (mm)"
    assert (norm.get_xlabel(), norm.get_ylabel()) == ("t (s)", r"$\|\xi\|$ (mm)")
    assert components.get_xlim() == norm.get_xlim() == (run.t[0], run.t[-1])
    _assert_limits_hold(norm, y=norm.get_lines()[0].get_ydata())
    _assert_legends_beside(figure)


def test_task_error_into_a_given_axes_is_unclipped(run):
    figure, ax = plt.subplots()
    plot_task_error(run, ax=ax)
    assert figure.axes == [ax]
    for axis, line in enumerate(ax.get_lines()):
        _assert_line(line, run.t, 1e3 * run.task_error[:, axis])
    _assert_limits_hold(ax, run.t, 1e3 * run.task_error)  # the start-up peak too: not scaled to the steady state
    assert _legend_texts(ax.get_legend()) == [r"$\xi_x$", r"$\xi_y$"]


def test_ablation_overlay_draws_both_runs_on_the_same_axes(run, ablation_run):
    figure = plot_ablation_overlay(run, ablation_run)
    components, norm = figure.axes
    assert len(components.get_lines()) == 4 and len(norm.get_lines()) == 2
    for line, result in zip(norm.get_lines(), (run, ablation_run), strict=True):
        np.testing.assert_allclose(line.get_ydata()[1:], 1e3 * np.linalg.norm(result.task_error, axis=1)[1:])
    curves = [(result, axis) for result in (run, ablation_run) for axis in range(2)]  # each run's x, then y
    for line, (result, axis) in zip(components.get_lines(), curves, strict=True):
        _assert_line(line, result.t, 1e3 * result.task_error[:, axis])
    steady = 1e3 * max(np.max(np.abs(r.task_error[r.t >= 0.1])) for r in (run, ablation_run))
    assert components.get_ylim() == pytest.approx((-1.15 * steady, 1.15 * steady))
    assert "Without the corrective term" in figure._suptitle.get_text()
    assert "vs the proposed controller" in figure._suptitle.get_text()
    _assert_legends_beside(figure)


# -- Fig. 3 -----------------------------------------------------------------------------------------------------------


def test_voltages_inset_shows_the_first_50_ms_off_the_data(run):
    figure = plot_voltages(run)
    (ax,) = figure.axes
    (inset,) = ax.child_axes
    for joint, line in enumerate(ax.get_lines()):
        _assert_line(line, run.t, run.u[:, joint])  # V, held: drawn as steps
        assert line.get_drawstyle() == "steps-post"
    _assert_limits_hold(ax, run.t, run.u)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t (s)", "motor voltage (V)")
    assert _legend_texts(ax.get_legend()) == ["$u_1$", "$u_2$"]  # no limit line: the paper's run has no limit
    assert inset.get_xlim() == pytest.approx((0.0, 0.05))
    peak = np.max(np.abs(run.u[run.t <= 0.05]))
    assert max(abs(v) for v in inset.get_ylim()) >= peak  # the start-up peak is inside the inset
    bounds = _inset_bounds(ax, inset)
    for joint in range(run.u.shape[1]):
        assert _in_box(ax, run.t, run.u[:, joint], bounds) == 0
    _assert_legends_beside(figure)


def test_voltages_inset_makes_room_when_every_corner_holds_data(run):
    # a voltage that sweeps the whole range in every part of the run: no corner is free
    t = run.t
    u = np.column_stack([10 * np.sin(2 * np.pi * 8 * t), 10 * np.cos(2 * np.pi * 8 * t)])
    figure = plot_voltages(dataclasses.replace(run, u=u))
    (ax,) = figure.axes
    (inset,) = ax.child_axes
    bounds = _inset_bounds(ax, inset)
    for joint in range(2):
        assert _in_box(ax, t, u[:, joint], bounds) == 0


def test_voltages_show_the_limit_when_the_run_has_one(run):
    if "voltage_limit" not in {f.name for f in dataclasses.fields(run)}:
        pytest.skip("SimulationResult has no voltage_limit in this tree")
    clipped = dataclasses.replace(run, u=np.clip(run.u, -20.0, 20.0), voltage_limit=20.0)
    (ax,) = plot_voltages(clipped).axes
    limit_lines = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert sorted(float(line.get_ydata()[0]) for line in limit_lines) == [-20.0, 20.0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["$u_1$", "$u_2$", "voltage limit"]
    assert ax.get_ylim()[0] < -20.0 and ax.get_ylim()[1] > 20.0


# -- titles and degenerate runs ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("plot", [plot_path, plot_task_error, plot_voltages])
def test_long_run_names_are_wrapped_to_fit(run, plot):
    figure = plot(dataclasses.replace(run, name=LONG_NAME))
    _assert_texts_inside(figure)
    title = figure._suptitle if figure._suptitle is not None else figure.axes[0].title
    assert "12345678901234567890" in title.get_text()  # wrapped, not cut


def _drawn_texts(figure) -> list:
    """Every text the figure draws: titles, axis labels, tick labels in view, legends, annotations (insets too)."""
    texts = [*figure.texts, *(t for legend in figure.legends for t in legend.get_texts())]
    for ax in figure.axes:
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        texts += [ax.xaxis.get_offset_text(), ax.yaxis.get_offset_text()]
        texts += [*visible_tick_labels(ax.xaxis), *visible_tick_labels(ax.yaxis)]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
    return [text for text in texts if text.get_visible() and text.get_text()]


@pytest.mark.parametrize("name", ["", LONG_NAME])
def test_no_text_of_the_paper_figures_crosses_the_figure_boundary(run, name):
    for plot in (plot_path, plot_task_error, plot_voltages):
        figure = plot(dataclasses.replace(run, name=name))
        renderer = renderer_of(figure)
        frame = figure.bbox
        texts = _drawn_texts(figure)
        assert len(texts) > 10  # titles, labels and ticks: the check sees the figure's text
        for text in texts:
            box = text.get_window_extent(renderer)
            inside = frame.x0 - 0.5 <= box.x0 and box.x1 <= frame.x1 + 0.5 and frame.y0 - 0.5 <= box.y0
            assert inside and box.y1 <= frame.y1 + 0.5, f"{plot.__name__}: {text.get_text()!r} crosses the edge"
        plt.close(figure)


def test_overlay_title_and_panel_note_fit(run, ablation_run):
    _assert_texts_inside(plot_ablation_overlay(dataclasses.replace(run, name=LONG_NAME), ablation_run))


@pytest.mark.parametrize("count", [1, 2, 30])
def test_runs_that_stopped_early_still_plot(run, ablation_run, count):
    short = _head(run, count)
    for figure in (plot_path(short), plot_task_error(short), plot_voltages(short),
                   plot_ablation_overlay(short, _head(ablation_run, count))):  # fmt: skip
        renderer_of(figure)
        assert all(ax.child_axes == [] for ax in figure.axes)  # shorter than twice the inset's window: no inset
    # what there is of the run is drawn, all of it
    (voltages,) = plot_voltages(short).axes
    for joint, line in enumerate(voltages.get_lines()):
        _assert_line(line, short.t, short.u[:, joint])
    _assert_limits_hold(voltages, y=short.u)
    components = plot_task_error(short).axes[0]
    for axis, line in enumerate(components.get_lines()):
        _assert_line(line, short.t, 1e3 * short.task_error[:, axis])


def test_fit_text_width_shrinks_a_word_wider_than_the_figure():
    figure, ax = plt.subplots(figsize=(3.0, 2.0), layout="constrained")
    title = ax.set_title("x" * 60)
    fit_text_width(figure, title)
    _assert_texts_inside(figure)
    assert title.get_fontsize() < 10


# -- comparisons ------------------------------------------------------------------------------------------------------


def test_compare_error_puts_the_switching_smc_in_its_own_panel(comparison):
    figure = plot_compare_error(comparison)
    others, switching = figure.axes
    assert [line.get_label() for line in others.get_lines()] == ["proposed", "tde"]
    assert [line.get_label() for line in switching.get_lines()] == ["smc"]
    assert others.get_yscale() == switching.get_yscale() == "log"
    assert others.get_ylim() == switching.get_ylim()  # the same scale, so the panels compare
    for line in [*others.get_lines(), *switching.get_lines()]:
        result = comparison.results[line.get_label()]
        error = 1e3 * np.linalg.norm(result.task_error, axis=1)
        np.testing.assert_array_equal(line.get_xdata(), result.t)
        np.testing.assert_allclose(line.get_ydata()[1:], error[1:], rtol=1e-12)  # mm; the zero at t = 0 left off
        _assert_limits_hold(line.axes, y=line.get_ydata())
    assert others.get_ylabel() == switching.get_ylabel() == r"$\|h - h_d\|$ (mm)"
    assert switching.get_xlabel() == "t (s)"
    _assert_legends_beside(figure)
    _assert_texts_inside(figure)


def test_compare_without_smc_has_one_panel():
    only = edrm.compare(SHORT, controllers="proposed,tde")
    (errors,) = plot_compare_error(only).axes
    assert [line.get_label() for line in errors.get_lines()] == ["proposed", "tde"]
    voltages = plot_compare_voltage(only).axes  # one row per motor
    assert [ax.get_ylabel() for ax in voltages] == ["$u_1$ (V)", "$u_2$ (V)"]
    for joint, ax in enumerate(voltages):
        for line, name in zip(ax.get_lines(), ("proposed", "tde"), strict=True):
            _assert_line(line, only.results[name].t, only.results[name].u[:, joint])


def test_compare_voltage_gives_smc_its_own_column(comparison):
    figure = plot_compare_voltage(comparison)
    axes = np.array(figure.axes).reshape(2, 2)
    for joint, row in enumerate(axes):
        assert [line.get_label() for line in row[0].get_lines()] == ["proposed", "tde"]
        assert [line.get_label() for line in row[1].get_lines()] == ["smc"]
        assert row[0].get_ylabel() == f"$u_{joint + 1}$ (V)"
        for line in [*row[0].get_lines(), *row[1].get_lines()]:
            result = comparison.results[line.get_label()]
            _assert_line(line, result.t, result.u[:, joint])
            _assert_limits_hold(line.axes, result.t, result.u[:, joint])
    assert [ax.get_xlabel() for ax in axes[-1]] == ["t (s)", "t (s)"]
    _assert_legends_beside(figure)


def test_compare_monte_carlo_labels_give_n_and_failures(comparison):
    figure = plot_compare_monte_carlo(comparison)
    keys = ("rms_task_error_m", "max_abs_voltage_V", "voltage_total_variation_V")
    assert [ax.get_xlabel() for ax in figure.axes] == [METRIC_LABELS[key][0] for key in keys]
    for ax, key in zip(figure.axes, keys, strict=True):
        scale = METRIC_LABELS[key][1]
        values = np.concatenate([scale * s.metric(key)[s.status == "ok"] for s in comparison.monte_carlo.values()])
        _assert_limits_hold(ax, x=values)  # every trial's box and fliers are on the axis
    labels = [label.get_text() for label in figure.axes[0].get_yticklabels()]
    expected = [f"{name}\nn={int(np.count_nonzero(s.status == 'ok'))}, {s.failures} failed"
                for name, s in comparison.monte_carlo.items()]  # fmt: skip
    assert labels == expected
    _assert_no_tick_overlap(figure)
    _assert_texts_inside(figure)


def test_compare_monte_carlo_with_a_controller_without_ok_trials(comparison):
    studies = dict(comparison.monte_carlo)
    studies["smc"] = _failed(studies["smc"])
    figure = plot_compare_monte_carlo(dataclasses.replace(comparison, monte_carlo=studies))
    labels = [label.get_text() for label in figure.axes[0].get_yticklabels()]
    assert labels[1] == "smc\nn=0, 8 failed"
    everyone_failed = {name: _failed(s) for name, s in studies.items()}
    figure = plot_compare_monte_carlo(dataclasses.replace(comparison, monte_carlo=everyone_failed))
    renderer_of(figure)
    assert all(any(t.get_text() == "no trial finished" for t in ax.texts) for ax in figure.axes)


def test_compare_monte_carlo_needs_trials():
    only = edrm.compare(SHORT, controllers="proposed")
    with pytest.raises(ValueError, match="trials > 0"):
        plot_compare_monte_carlo(only)


# -- Monte Carlo histograms -------------------------------------------------------------------------------------------


def test_histograms_count_every_trial_and_their_tick_labels_do_not_overlap(study):
    ablation = edrm.monte_carlo(SHORT, trials=8, seed=3, workers=1, corrective=False)
    figure = plot_monte_carlo_histograms(study, ablation)
    errors, _ = figure.axes
    assert errors.get_xscale() == "log"
    assert len(visible_tick_labels(errors.xaxis)) >= 2
    _assert_no_tick_overlap(figure)
    labels = figure.legends[0].get_texts()
    assert [label.get_text() for label in labels] == ["proposed: 8 ok", r"no corrective term ($\mu = 0$): 8 ok"]
    for ax, key in zip(figure.axes, ("rms_task_error_m", "max_abs_voltage_V"), strict=True):
        label, scale = METRIC_LABELS[key]
        assert (ax.get_xlabel(), ax.get_ylabel()) == (label, "trials")
        for bars, run in zip(ax.containers, (study, ablation), strict=True):  # one set of bars per study
            values = scale * run.metric(key)
            edges = np.array([bar.get_x() for bar in bars] + [bars[-1].get_x() + bars[-1].get_width()])
            # the edges read back from the bars are the drawn ones to round-off: the extreme values lie on them
            assert edges[0] - values.min() < 1e-9 * edges[-1] and values.max() - edges[-1] < 1e-9 * edges[-1]
            edges[0], edges[-1] = min(edges[0], values.min()), max(edges[-1], values.max())
            counts, _ = np.histogram(values, bins=edges)
            np.testing.assert_array_equal([bar.get_height() for bar in bars], counts)
            assert counts.sum() == 8  # every ok trial is in a bar
            _assert_limits_hold(ax, x=values)


def test_histograms_of_a_study_where_every_trial_failed(study):
    figure = plot_monte_carlo_histograms(_failed(study))
    renderer_of(figure)
    for ax in figure.axes:
        assert sum(patch.get_height() for patch in ax.patches) == 0
        assert [t.get_text() for t in ax.texts] == ["no trial finished"]
    assert figure.legends[0].get_texts()[0].get_text() == "proposed: 0 ok, 8 failed"
    _assert_no_tick_overlap(figure)


def test_histograms_of_a_single_ok_trial(study):
    single = _failed(study, ok=1)
    figure = plot_monte_carlo_histograms(single)
    for ax in figure.axes:
        heights = [patch.get_height() for patch in ax.patches]
        assert sum(heights) == 1 and max(heights) == 1
    _assert_no_tick_overlap(figure)


def test_histogram_title_with_a_long_scenario_name_fits(study):
    name = " ".join(letter * 30 for letter in "abc")
    long = dataclasses.replace(study, scenario=study.scenario.with_({"name": name}))
    _assert_texts_inside(plot_monte_carlo_histograms(long))


# -- layout helpers ---------------------------------------------------------------------------------------------------


def test_log_ticks_at_most_six_and_at_least_two():
    np.testing.assert_allclose(log_ticks(1e-3, 10.0), [1e-3, 1e-2, 1e-1, 1.0, 10.0])
    np.testing.assert_allclose(log_ticks(0.012, 0.045), [0.02, 0.03, 0.04])  # less than a decade
    np.testing.assert_allclose(log_ticks(0.15, 0.9), [0.2, 0.5])
    np.testing.assert_allclose(log_ticks(1e-6, 1e6), [1e-6, 1e-3, 1.0, 1e3, 1e6])
    assert log_ticks(0.0, 1.0).size == 0 and log_ticks(2.0, 1.0).size == 0


def test_thin_ticks_removes_overlapping_labels():
    figure, ax = plt.subplots(figsize=(3.0, 2.0), layout="constrained")
    ax.set_xlim(0, 1)
    ax.xaxis.set_major_locator(FixedLocator(np.linspace(0, 1, 41)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.6f}"))
    renderer = renderer_of(figure)
    before = [label.get_window_extent(renderer) for label in visible_tick_labels(ax.xaxis)]
    assert any(before[i].overlaps(before[i + 1]) for i in range(len(before) - 1))
    thin_ticks(ax, "x")
    _assert_no_tick_overlap(figure)
    assert len(visible_tick_labels(ax.xaxis)) >= 2


# -- docs/make_figures.py ---------------------------------------------------------------------------------------------


def test_make_figures_writes_exactly_the_documented_figures(tmp_path):
    script = Path(__file__).parents[1] / "docs" / "make_figures.py"
    spec = importlib.util.spec_from_file_location("make_figures", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ur5 = edrm.scenarios.ur5_position().with_({"simulation.duration": 0.2})
    ur5_pose = edrm.scenarios.ur5().with_({"simulation.duration": 0.2})
    written = module.make_figures(
        tmp_path, scenario=SHORT, ur5_scenario=ur5, ur5_pose_scenario=ur5_pose, compare_trials=4,
        monte_carlo_trials=4, workers=1,
    )  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(module.FIGURES) == sorted(p.name for p in written)
    # every figure is shown on a page of the docs (the README shows one; tests/test_docs.py checks the links)
    docs = Path(__file__).parents[1] / "docs"
    pages = "".join(page.read_text(encoding="utf-8") for page in sorted(docs.rglob("*.md")))
    assert all(f"figures/{name})" in pages for name in module.FIGURES)
    assert module.main(["a", "b"]) == 2
