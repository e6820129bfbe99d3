"""Figures of a controller comparison."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

from edrm.analysis._metrics import METRIC_LABELS, is_pose, task_columns
from edrm.control._registry import CONTROLLER_KINDS
from edrm.plotting._envelope import envelope
from edrm.plotting._figures import _ANGLE, _POSITION_NORM, _STYLE, _log_curve, _subscript, orientation_angle_mrad
from edrm.plotting._layout import axes_title, figure_title, readable_log_axis, thin_ticks

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.studies import ComparisonResult

_COLORS = {name: kind.colour for name, kind in CONTROLLER_KINDS.items()}


def _colour(name: str) -> str:
    """A built-in's registry colour, a ControlLaw's own ``colour`` (imported already by the comparison)."""
    if name in _COLORS:
        return _COLORS[name]
    from edrm.control._registry import resolve_kind

    return str(resolve_kind(name).colour)


#: Controllers whose voltages switch every sample: drawn in their own panel, where their chattering hides no one.
OWN_PANEL = ("smc",)
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)


def _groups(comparison: ComparisonResult) -> list[tuple[str, list[str]]]:
    """``(panel title, controller names)`` per panel: the smooth laws, then each switching one on its own."""
    drawn = [name for name in comparison.controllers if comparison.results[name].t.size >= 2]
    switching = [name for name in drawn if name in OWN_PANEL]
    smooth = [name for name in drawn if name not in OWN_PANEL]
    groups = [("the other controllers" if switching else "", smooth)] if smooth else []
    groups += [(f"{name} (switching), on its own", [name]) for name in switching]
    return groups or [("no controller ran", [])]


def _time_limits(ax: Any, comparison: ComparisonResult, groups: list) -> None:
    """The shared time axis spans exactly the runs drawn."""
    times = [comparison.results[name].t for _, names in groups for name in names]
    if times:
        start, end = min(float(t[0]) for t in times), max(float(t[-1]) for t in times)
        if end > start:
            ax.set_xlim(start, end)


def _label(comparison: ComparisonResult, name: str) -> str:
    if name in comparison.failures:
        return f"{name} (stopped at t = {comparison.results[name].t[-1]:.3g} s)"
    return name


def _is_pose(comparison: ComparisonResult) -> bool:
    """Whether the comparison's runs are of a pose task (position and orientation are then drawn apart)."""
    return any(is_pose(result.task_axes) for result in comparison.results.values())


def plot_compare_error(comparison: ComparisonResult) -> Figure:
    """``||h - hd||`` (mm, log scale) against t for every controller.

    The switching sliding-mode controller (:data:`OWN_PANEL`) gets its own panel below the others, with the
    same axes, so that its chattering does not hide the other curves; legends sit beside the panels. For a
    pose task each panel is a pair side by side: ``||h - hd||`` over the position (mm) and the orientation
    error, the angle of ``R_d^T R`` (mrad), both log scale.

    Parameters
    ----------
    comparison : ComparisonResult
        From :func:`edrm.compare`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per panel (one, or two when ``smc`` ran beside other controllers); two per panel, position then
        orientation, for a pose task.
    """
    import matplotlib.pyplot as plt

    groups = _groups(comparison)
    pose = _is_pose(comparison)
    columns = 2 if pose else 1
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(len(groups), columns, figsize=(7.6 + 4.4 * (columns - 1), 1.2 + 2.6 * len(groups)),
                                    sharex=True, sharey="col" if pose else True, layout="constrained",
                                    squeeze=False)  # fmt: skip
        for row, (title, names) in enumerate(groups):
            for name in names:
                result = comparison.results[name]
                style = dict(lw=0.9, color=_colour(name), label=_label(comparison, name))
                if pose:
                    position = task_columns(result.task_axes, result.h.shape[1])[0]
                    error = 1e3 * np.linalg.norm(result.task_error[:, position], axis=1)
                    axes[row, 1].semilogy(*_log_curve(result.t, orientation_angle_mrad(result)), **style)
                else:
                    error = 1e3 * np.linalg.norm(result.task_error, axis=1)
                axes[row, 0].semilogy(*_log_curve(result.t, error), **style)
            axes[row, 0].set_ylabel(f"{_POSITION_NORM} (mm)" if pose else r"$\|h - h_d\|$ (mm)")
            if pose:
                axes[row, 1].set_ylabel(f"{_ANGLE} (mrad)")
            if len(groups) > 1:
                axes_title(axes[row, 0], title, loc="left", fontsize=8)
            if names:
                axes[row, -1].legend(**_LEGEND)
        if pose:
            axes_title(axes[0, 0], "position" + (f": {groups[0][0]}" if len(groups) > 1 else ""), loc="left",
                       fontsize=8)  # fmt: skip
            axes_title(axes[0, 1], r"orientation, the angle of $R_d^T R$", loc="left", fontsize=8)
        for column in range(columns):
            axes[-1, column].set_xlabel("t (s)")
        _time_limits(axes[-1, 0], comparison, groups)
        for column in range(columns):
            for ax in axes[:, column]:
                if ax.get_lines():
                    readable_log_axis(ax, "y")
                    break
        figure_title(figure, f"Tracking error, {comparison.scenario.name}")
    return figure


def plot_compare_voltage(comparison: ComparisonResult) -> Figure:
    """The motor voltages against t for every controller: one row per motor.

    The switching sliding-mode controller (:data:`OWN_PANEL`) is drawn in its own column, with the same
    voltage axis per motor; the legend sits beside the panels.

    Parameters
    ----------
    comparison : ComparisonResult
        From :func:`edrm.compare`.

    Returns
    -------
    matplotlib.figure.Figure
        ``joints x panels`` axes (any number of joints: lower rows beyond three).
    """
    import matplotlib.pyplot as plt

    groups = _groups(comparison)
    joints = max((comparison.results[name].u.shape[1] for _, names in groups for name in names), default=1)
    row = 2.2 if joints <= 3 else 1.4  # an arm of many joints: lower rows, so that the figure stays on a page
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(joints, len(groups), figsize=(3.0 + 3.6 * len(groups), 1.2 + row * joints),
                                    sharex=True, sharey="row", layout="constrained", squeeze=False)  # fmt: skip
        for column, (title, names) in enumerate(groups):
            for name in names:
                result = comparison.results[name]
                for joint in range(result.u.shape[1]):
                    axes[joint, column].step(*envelope(result.t, result.u[:, joint]), where="post", lw=0.7,
                                             color=_colour(name), label=_label(comparison, name))  # fmt: skip
            if len(groups) > 1:
                axes_title(axes[0, column], title, loc="left", fontsize=8)
            axes[-1, column].set_xlabel("t (s)")
        handles = [handle for ax in axes[0] for handle in ax.get_legend_handles_labels()[0]]
        if handles:  # one legend beside the grid, so that the columns sit side by side
            figure.legend(handles=handles, loc="outside right upper", fontsize=8)
        for joint in range(joints):
            axes[joint, 0].set_ylabel(f"{_subscript('u', str(joint + 1))} (V)")
        _time_limits(axes[-1, 0], comparison, groups)
        figure_title(figure, f"Motor voltages, {comparison.scenario.name}")
    return figure


#: The metrics of the box plots; labels and scales from ``edrm.analysis.METRIC_LABELS``. A pose task adds
#: ``rms_orientation_error_rad`` after the (position) task error.
_BOX_METRICS = ("rms_task_error_m", "max_abs_voltage_V", "voltage_total_variation_V")


def _horizontal() -> dict[str, Any]:
    # ``orientation`` replaced ``vert`` in matplotlib 3.10; ``vert`` warns there, and 3.8-3.9 know only it
    major, minor = (int(part) for part in matplotlib.__version__.split(".")[:2])
    return {"orientation": "horizontal"} if (major, minor) >= (3, 10) else {"vert": False}


def plot_compare_monte_carlo(comparison: ComparisonResult) -> Figure:
    """Box plots over the sampled plants: rms error, max |u| and total variation per controller (log scales).

    Each controller's label gives ``n``, the number of trials that finished (the box is drawn over them), and
    the number that failed; a controller with no finished trial gets a label and no box. For a pose task the
    rms error is over the position, and the rms orientation error (mrad) has a panel of its own beside it.

    Parameters
    ----------
    comparison : ComparisonResult
        From :func:`edrm.compare` with ``trials > 0``.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per metric, sharing the controller axis.

    Raises
    ------
    ConfigError
        If the comparison has no Monte Carlo study.
    """
    import matplotlib.pyplot as plt

    from edrm.errors import ConfigError

    if not comparison.monte_carlo:
        raise ConfigError("trials: the comparison has no Monte Carlo study; run it with trials > 0")
    names = list(comparison.monte_carlo)
    studies = list(comparison.monte_carlo.values())
    ok = [study.status == "ok" for study in studies]
    labels = [f"{name}\nn={int(np.count_nonzero(good))}, {study.failures} failed"
              for name, study, good in zip(names, studies, ok, strict=True)]  # fmt: skip
    positions = np.arange(len(names), 0, -1)  # the first controller on top
    keys: tuple[str, ...] = _BOX_METRICS
    if _is_pose(comparison):
        keys = (keys[0], "rms_orientation_error_rad", *keys[1:])
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(1, len(keys), figsize=(11.0 * len(keys) / 3, 1.4 + 0.55 * len(names)), sharey=True,
                                    layout="constrained", squeeze=False)  # fmt: skip
        for ax, key in zip(axes[0], keys, strict=True):
            label, scale = METRIC_LABELS[key]
            data = []
            for study, good in zip(studies, ok, strict=True):
                values = scale * study.metric(key)[good]
                data.append(values[np.isfinite(values) & (values > 0)])  # a log axis: positive values only
            box = ax.boxplot(data, positions=positions, widths=0.6, patch_artist=True, showfliers=True,
                             manage_ticks=False, flierprops=dict(markersize=3, alpha=0.6),
                             medianprops=dict(color="black", lw=1.2), **_horizontal())  # fmt: skip
            for patch, name in zip(box["boxes"], names, strict=True):
                patch.set_facecolor(_colour(name))
                patch.set_alpha(0.6)
            ax.set_xlabel(label)
            ax.grid(False, axis="y")
            if any(values.size for values in data):
                ax.set_xscale("log")
                joined = np.concatenate(data)
                low, high = np.log10(joined.min()), np.log10(joined.max())
                if high - low >= 2:  # many decades: whole decades, so that every box has a labelled power of ten
                    ax.set_xlim(10 ** np.floor(low), 10 ** np.ceil(high))
                readable_log_axis(ax, "x")
            else:
                ax.text(0.5, 0.5, "no trial finished", transform=ax.transAxes, ha="center", va="center")
        axes[0, 0].set_yticks(positions, labels, fontsize=8)
        axes[0, 0].set_ylim(0.4, len(names) + 0.6)
        trials = studies[0].trials
        figure_title(figure, f"{trials} sampled plants, the same for every controller ({comparison.scenario.name})")
        for ax in axes[0]:
            thin_ticks(ax, "x")
    return figure
