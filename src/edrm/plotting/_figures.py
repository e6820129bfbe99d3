"""The paper's three figures and the ablation overlay, publication style. matplotlib is imported only here."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

from edrm.analysis._metrics import orientation_error_angles, task_columns
from edrm.errors import ConfigError
from edrm.plotting._envelope import envelope, envelope_indices
from edrm.plotting._layout import (
    CORNER_INSETS,
    axes_title,
    emptiest_bounds,
    figure_title,
    readable_log_axis,
    save_figure,
    square_candidates,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.typing import RcKeyType

    from edrm.simulation import SimulationResult

_STYLE: dict[RcKeyType, Any] = {
    "figure.dpi": 150,
    "savefig.dpi": 200,
    "font.size": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
}

#: Inset window of Fig. 1 and Fig. 3, s: the start-up transient of ``paper`` lasts about 50 ms.
START_WINDOW_S = 0.05
#: Fig. 2's linear panel is scaled to the error after this time, s (the transient is shown on the log panel).
TRANSIENT_WINDOW_S = 0.1
_INSET_FONT = 7
_JOINT_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:gray")
_AXIS_COLORS = ("tab:blue", "tab:orange", "tab:green")
# Fig. 1's inset goes in the middle when that is empty (inside a circle), else in the largest free square nearest it
_PATH_INSETS = [(0.3, 0.3, 0.48, 0.48), *square_candidates()]


def _figure(rows: int, size: tuple[float, float], **kwargs: Any) -> tuple[Figure, Any]:
    import matplotlib.pyplot as plt

    return plt.subplots(rows, 1, figsize=size, layout="constrained", squeeze=False, **kwargs)


#: Distances below this (mm) are left off log axes: 1 nm, far above the round-off of positions near 0.5 m
#: (about 1e-16 m; 1e-13 m after the inverse kinematics that give hd(0) = h(0)) and below anything an arm resolves.
LOG_FLOOR_MM = 1e-6


def _positive(values_mm: np.ndarray) -> np.ndarray:
    """Distances in mm (or angles in mrad) for a log axis: values below :data:`LOG_FLOOR_MM` masked as NaN.

    The floor is round-off for angles too: 1e-9 rad, far above the round-off of an orientation (about 1e-16 rad).
    """
    values_mm = np.asarray(values_mm, dtype=float)
    return np.where(values_mm >= LOG_FLOOR_MM, values_mm, np.nan)


def _log_curve(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A curve for a log axis: ``(t, values)`` (shape (K,) each) at their envelope, then :func:`_positive`."""
    t, values = envelope(t, values)
    return t, _positive(values)


def _position_view(result: SimulationResult) -> SimulationResult:
    """``result`` with only its position columns: a pose task's ``h``, ``hd`` and ``path`` without the orientation."""
    position, orientation = task_columns(result.task_axes, result.h.shape[1])
    if not orientation:
        return result
    names = tuple(result.task_axes[i] for i in position)
    return dataclasses.replace(result, h=result.h[:, position], hd=result.hd[:, position],
                               path=result.path[:, position], task_axes=names)  # fmt: skip


def _orientation_columns(result: SimulationResult) -> list[int]:
    """The columns of a pose task's orientation coordinates (rx, ry, rz) in ``result``; empty for any other task."""
    return task_columns(result.task_axes, result.h.shape[1])[1]


def orientation_angle_mrad(result: SimulationResult) -> np.ndarray:
    """The angle of ``R_d^T R`` at each sample of a pose result, mrad (``max_orientation_error_rad`` is its peak)."""
    columns = _orientation_columns(result)
    return 1e3 * orientation_error_angles(result.h[:, columns], result.hd[:, columns])


def _suffix(result: SimulationResult) -> str:
    return f" ({result.name})" if result.name else ""


def _window(result: SimulationResult, window: float) -> int:
    """Number of samples with ``t <= window`` (plus the next one, so held values reach the window's end)."""
    return min(result.t.size, int(np.searchsorted(result.t, result.t[0] + window, side="right")) + 1)


def plot_path(
    result: SimulationResult,
    *,
    ax: Any = None,
    inset: bool = True,
    inset_window: float = START_WINDOW_S,
    plane: tuple[str, str] | None = None,
) -> Figure:
    """Fig. 1: the end-effector path in the task plane (or three plane projections), with the distances against time.

    The path ``Vd`` (eq. 40), the reference-model output ``hd`` (eq. 16) and the actual ``h`` lie within
    millimetres of each other, so the figure has (a) the task plane (axes named by ``result.task_axes``, e.g.
    x-y or x-z) with a zoomed inset of the first ``inset_window`` seconds (markers every 10 ms on each curve
    show that ``hd`` lags ``Vd`` and where ``h`` leaves ``hd``), and (b) ``||hd - Vd||`` (the designed lag of
    eq. 16) and ``||h - hd||`` (``||xi||``, eq. 18) against t on a log scale.

    With three task axes (a position task) panel (a) becomes the three plane projections side by side (x-y,
    x-z and y-z for axes x, y, z), on one common scale so that their sizes compare; they have no inset (the
    start-up shows on the log scale of panel (b)). A pose task is drawn by its position columns (x, y, z) in
    the same way, and the distances of panel (b) are over them; its orientation is in :func:`plot_task_error`.

    Parameters
    ----------
    result : SimulationResult
        Logged run; ``h``, ``hd`` and ``path`` of shape (K, m), m with 2 or 3 position columns (a pose task's
        orientation columns ``rx, ry, rz`` are left out).
    ax : matplotlib Axes, optional
        Draw only the path (with its inset) into this axes; panel (b) is then not drawn. With m = 3 a 3D axes
        (``projection="3d"``) gets the curves in space (no inset), a 2D axes the projection onto ``plane``.
    inset : bool
        Draw the inset (skipped anyway when the run is shorter than twice ``inset_window``).
    inset_window : float
        Length of the zoomed start, s.
    plane : tuple of two str, optional
        Only for m = 3 drawn into a 2D ``ax``: the two task axes of the projection, e.g. ``("x", "z")``;
        default the first two task axes.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ConfigError
        For a result with other than 2 or 3 position axes, or a ``plane`` that is not two of its task axes.
    """
    result = _position_view(result)
    names = tuple(result.task_axes)
    if len(names) not in (2, 3):
        raise ConfigError(
            f"result.task_axes: {names!r}; plot_path draws two task axes (a plane) or three (projections)"
        )
    pair = _projection(names, plane, ax)
    with matplotlib.rc_context(_STYLE):
        curves = (
            (result.path, dict(color="0.6", lw=3.0, label=r"path $V_d$")),
            (result.hd, dict(color="tab:blue", lw=1.4, ls="--", label=r"desired output $h_d$")),
            (result.h, dict(color="tab:red", lw=1.0, label=r"actual $h$")),
        )
        if ax is not None:
            figure = ax.figure
            if getattr(ax, "name", "") == "3d":
                _space_panel(ax, result, curves)
            else:
                _plane_panel(ax, result, curves, pair, inset=inset, inset_window=inset_window)
            ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
            seen = "" if len(names) == 2 or getattr(ax, "name", "") == "3d" else f", {names[pair[0]]}-{names[pair[1]]}"
            axes_title(ax, f"End-effector path{seen}{_suffix(result)}")
            return figure
        if len(names) == 2:
            figure, grid = _figure(2, (5.0, 7.0), height_ratios=(2.0, 1.0))
            planes, distance_ax = [grid[0, 0]], grid[1, 0]
            _plane_panel(planes[0], result, curves, (0, 1), inset=inset, inset_window=inset_window)
        else:
            import matplotlib.pyplot as plt

            figure = plt.figure(figsize=(10.0, 6.6), layout="constrained")
            layout = figure.add_gridspec(2, 3, height_ratios=(1.3, 1.0))
            planes = [figure.add_subplot(layout[0, column]) for column in range(3)]
            distance_ax = figure.add_subplot(layout[1, :])
            points = np.concatenate([points for points, _ in curves])
            half = _half_width(points)
            for panel, projection in zip(planes, ((0, 1), (0, 2), (1, 2)), strict=True):
                _plane_panel(panel, result, curves, projection, inset=False, half=half)
                panel.set_title(f"{names[projection[0]]}-{names[projection[1]]} projection", loc="left", fontsize=8)
        _distance_panel(distance_ax, result)
        handles = [*planes[0].get_legend_handles_labels()[0], *distance_ax.get_legend_handles_labels()[0]]
        figure.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8)
        figure_title(figure, f"End-effector path{_suffix(result)}")
    return figure


def _projection(names: tuple[str, ...], plane: tuple[str, str] | None, ax: Any) -> tuple[int, int]:
    """Indices of the two task axes drawn into a given 2D ``ax`` (``plane``, or the first two)."""
    if plane is None:
        return (0, 1)
    if len(names) != 3 or ax is None or getattr(ax, "name", "") == "3d":
        raise ConfigError(
            f"plane: {plane!r} is not allowed here; it picks the projection of a result with three task axes drawn "
            "into a given 2D axes"
        )
    chosen = tuple(plane)
    if len(chosen) != 2 or len(set(chosen)) != 2 or not set(chosen) <= set(names):
        raise ConfigError(f"plane: {plane!r} is not allowed; two different task axes of {names!r} are required")
    return names.index(chosen[0]), names.index(chosen[1])


def _plane_panel(
    ax: Any,
    result: SimulationResult,
    curves: tuple,
    pair: tuple[int, int],
    *,
    inset: bool,
    inset_window: float = START_WINDOW_S,
    half: float | None = None,
) -> None:
    """The path's curves projected on task axes ``pair`` of ``result`` (equal scales), with the start inset."""
    first, second = pair
    for points, style in curves:
        ax.plot(*envelope(points[:, first], points[:, second]), **style)
    ax.plot(result.h[0, first], result.h[0, second], "ko", ms=4, label="start", zorder=5)
    _square_limits(ax, np.concatenate([points for points, _ in curves])[:, [first, second]], half=half)
    names = tuple(result.task_axes)
    ax.set_xlabel(f"{names[first]} (m)")
    ax.set_ylabel(f"{names[second]} (m)")
    if inset and result.t.size > 2 and result.t[-1] - result.t[0] > 2 * inset_window:
        _path_inset(ax, result, curves, inset_window, pair)


def _space_panel(ax: Any, result: SimulationResult, curves: tuple) -> None:
    """The path's curves in a 3D axes, on equal scales."""
    for points, style in curves:
        ax.plot(*envelope(points[:, 0], points[:, 1], points[:, 2]), **style)
    ax.plot([result.h[0, 0]], [result.h[0, 1]], [result.h[0, 2]], "ko", ms=4, label="start", zorder=5)
    points = np.concatenate([points for points, _ in curves])
    finite = points[np.all(np.isfinite(points), axis=1)]
    if finite.size:
        half, centre = _half_width(finite), 0.5 * (finite.min(axis=0) + finite.max(axis=0))
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
    names = tuple(result.task_axes)
    ax.set_xlabel(f"{names[0]} (m)")
    ax.set_ylabel(f"{names[1]} (m)")
    ax.set_zlabel(f"{names[2]} (m)")


def _distance_panel(ax: Any, result: SimulationResult) -> None:
    """Panel (b) of Fig. 1: the lag ``||hd - Vd||`` and the error ``||h - hd||`` against t, log scale."""
    lag = 1e3 * np.linalg.norm(result.hd - result.path, axis=1)
    error = 1e3 * np.linalg.norm(result.h - result.hd, axis=1)
    ax.semilogy(*_log_curve(result.t, lag), color="tab:blue", lw=1.2,
                label=r"$\|h_d - V_d\|$: lag of the reference model (16)")  # fmt: skip
    ax.semilogy(*_log_curve(result.t, error), color="tab:red", lw=1.0,
                label=r"$\|h - h_d\| = \|\xi\|$: tracking error (18)")  # fmt: skip
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (mm)")
    if result.t[-1] > result.t[0]:
        ax.set_xlim(result.t[0], result.t[-1])
    readable_log_axis(ax, "y")


def _half_width(points: np.ndarray) -> float:
    """Half the side of the square (cube) box that :func:`_square_limits` puts around ``points``, m."""
    finite = points[np.all(np.isfinite(points), axis=1)]
    if finite.size == 0:
        return 0.5 * 1e-6 * 1.08
    return 0.5 * max(float(np.max(finite.max(axis=0) - finite.min(axis=0))), 1e-6) * 1.08


def _square_limits(ax: Any, points: np.ndarray, *, half: float | None = None) -> None:
    """Equal scales on a square box around ``points`` (m), so that axes fractions map to data exactly.

    ``half`` is the box's half side (default: from ``points``); several panels given the same one share a scale.
    """
    finite = points[np.all(np.isfinite(points), axis=1)]
    if finite.size == 0:
        return
    low, high = finite.min(axis=0), finite.max(axis=0)
    if half is None:
        half = 0.5 * max(float(np.max(high - low)), 1e-6) * 1.08
    centre = 0.5 * (low + high)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")


def _path_inset(ax: Any, result: SimulationResult, curves: tuple, window: float, pair: tuple[int, int] = (0, 1)) -> Any:
    """The inset of Fig. 1: the first ``window`` s of each curve, in mm from the start, with 10 ms markers."""
    count = _window(result, window)
    columns = list(pair)
    origin = result.h[0, columns]
    every = max(1, int(round(0.01 / float(result.t[1] - result.t[0]))))
    xy = np.concatenate(
        [points[envelope_indices(points[:, columns[0]], points[:, columns[1]])][:, columns] for points, _ in curves]
    )  # the points the panel draws
    bounds, _ = emptiest_bounds(ax, xy[:, 0], xy[:, 1], _PATH_INSETS)
    inset = ax.inset_axes(bounds)
    for spine in inset.spines.values():
        spine.set_visible(True)
    marked = np.arange(0, count, every)
    for points, style in curves:
        local = 1e3 * (points[:count, columns] - origin)
        drawn = np.union1d(envelope_indices(local[:, 0], local[:, 1]), marked)  # the 10 ms samples kept for markers
        inset.plot(
            local[drawn, 0],
            local[drawn, 1],
            color=style["color"],
            lw=min(style["lw"], 2.0),
            ls=style.get("ls", "-"),
            marker="o",
            ms=2.5,
            markevery=np.searchsorted(drawn, marked).tolist(),
        )
    inset.plot(0.0, 0.0, "ko", ms=3)
    first, second = (result.task_axes[column] for column in columns)
    inset.set_xlabel(f"{first} − {first}(0) (mm)", fontsize=_INSET_FONT, labelpad=1)
    inset.set_ylabel(f"{second} − {second}(0) (mm)", fontsize=_INSET_FONT, labelpad=1)
    inset.tick_params(labelsize=_INSET_FONT, pad=1)
    inset.set_title(f"first {1e3 * window:g} ms, markers every 10 ms", fontsize=_INSET_FONT, pad=2)
    inset.locator_params(nbins=4)
    # framed on h and hd: Vd runs ahead of both (the lag of eq. 16) and is cut at the inset's edge, which keeps
    # the scale small enough to separate h from hd
    window_points = np.concatenate([result.hd[:count, columns], result.h[:count, columns]])
    low, high = window_points.min(axis=0), window_points.max(axis=0)
    margin = 0.06 * np.maximum(high - low, 1e-9)
    low, high = low - margin, high + margin
    inset.set_xlim(1e3 * (low[0] - origin[0]), 1e3 * (high[0] - origin[0]))
    inset.set_ylim(1e3 * (low[1] - origin[1]), 1e3 * (high[1] - origin[1]))
    ax.indicate_inset((low[0], low[1], high[0] - low[0], high[1] - low[1]), inset,
                      edgecolor="0.45", alpha=0.7)  # fmt: skip
    return inset


def plot_task_error(
    result: SimulationResult, *, ax: Any = None, transient_window: float = TRANSIENT_WINDOW_S
) -> Figure:
    """Fig. 2: the task-space error ``xi = h - hd`` (eq. 18) against time, in mm.

    The start-up transient (about 0.3 mm in the first 50 ms on ``paper``) is some thirty times the steady
    state, so the figure has two panels: (a) ``xi`` per task axis (one curve each, named by
    ``result.task_axes``: ``xi_x``, ``xi_y``, ...) on a linear scale fitted to ``t >=
    transient_window`` (the title says how large the off-scale start-up peak is), and (b) ``||xi||`` on a log
    scale, where both are readable.

    A pose task's position (mm) and orientation (mrad) do not share an axis: its figure has four panels, (a)
    the position error per axis and (b) the orientation error per axis (``xi_rx = phi_x - phi_d,x`` ...,
    differences of the rotation-vector coordinates, mrad), each fitted to ``t >= transient_window`` as above,
    then on log scales (c) ``||xi||`` over the position and (d) the orientation error angle, the angle of
    ``R_d^T R`` (whose rms and max are the metrics' orientation errors).

    Parameters
    ----------
    result : SimulationResult
        Logged run; ``h`` and ``hd`` of shape (K, m), m (and rad for a pose task's columns rx, ry, rz).
    ax : matplotlib Axes, optional
        Draw only the per-axis error, unclipped, into this axes (no log panel). For a pose task: the position
        error; or, given a pair of axes, the position error into the first and the orientation error into the
        second.
    transient_window : float
        Panel (a)'s scale ignores the samples before this time, s.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ConfigError
        If ``ax`` is a sequence of other than one or two axes (a pose task), or of more than one (any other).
    """
    pose = bool(_orientation_columns(result))
    with matplotlib.rc_context(_STYLE):
        if ax is not None:
            return _task_error_into(_axes_list(ax, 2 if pose else 1), result)
        if pose:
            figure, grid = _figure(4, (6.4, 9.4), sharex=True)
            panels = list(grid[:, 0])
            _pose_error_curves(panels, result, "", colors=_AXIS_COLORS, styles=("-",), norm_color="0.15")
            _finish_pose_panels(panels, [result], transient_window)
            for panel in panels[:2]:
                panel.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
            figure_title(figure, rf"Task-space tracking error $\xi = h - h_d${_suffix(result)}")
            return figure
        figure, grid = _figure(2, (6.4, 5.4), sharex=True)
        components, norm = grid[0, 0], grid[1, 0]
        _error_components(components, [(result, "", "-")], colors=_AXIS_COLORS)
        error = 1e3 * np.linalg.norm(result.task_error, axis=1)
        norm.semilogy(*_log_curve(result.t, error), color="0.15", lw=1.0, label=r"$\|\xi\|$")
        _finish_error_panels(figure, components, norm, [result], transient_window)
        components.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        figure_title(figure, rf"Task-space tracking error $\xi = h - h_d${_suffix(result)}")
    return figure


def _axes_list(ax: Any, most: int) -> list[Any]:
    """``ax`` (one axes, or a sequence of up to ``most``) as a list of axes."""
    axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    if not 1 <= len(axes) <= most:
        raise ConfigError(
            f"ax: {len(axes)} axes given; one axes is required"
            + (f", or {most} (position, orientation)" if most > 1 else "")
        )
    return axes


def _task_error_into(axes: list[Any], result: SimulationResult) -> Figure:
    """:func:`plot_task_error` into given axes: every axis into one, or a pose's position and orientation apart."""
    position, orientation = task_columns(result.task_axes, result.h.shape[1])
    if orientation:
        _error_components(axes[0], [(result, "", "-")], colors=_AXIS_COLORS, columns=position, ylabel=_POSITION_LABEL)
        if len(axes) > 1:
            _error_components(axes[1], [(result, "", "-")], colors=_AXIS_COLORS, columns=orientation,
                              ylabel=_ORIENTATION_LABEL)  # fmt: skip
    else:
        _error_components(axes[0], [(result, "", "-")], colors=_AXIS_COLORS)
    for ax in axes:
        if result.t[-1] > result.t[0]:
            ax.set_xlim(result.t[0], result.t[-1])
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes_title(axes[0], f"Task-space tracking error{_suffix(result)}")
    return axes[0].figure


def plot_ablation_overlay(
    proposed: SimulationResult,
    ablation: SimulationResult,
    *,
    labels: tuple[str, str] = ("proposed", r"without the corrective term ($\mu = 0$)"),
    transient_window: float = TRANSIENT_WINDOW_S,
) -> Figure:
    """Fig. 2 of the proposed controller and of the ablation (mu = 0) on the same axes.

    Parameters
    ----------
    proposed, ablation : SimulationResult
        The same scenario with and without the corrective term (``controller.corrective = false``).
    labels : tuple of str
        Legend names of the two runs.
    transient_window : float
        As for :func:`plot_task_error`, s.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels as in :func:`plot_task_error`: (a) ``xi`` per task axis (solid the first, e.g. x, dashed the
        second, dotted a third), (b) ``||xi||`` on a log scale; the proposed controller in blue, the ablation
        in red. A pose task gets the four panels of :func:`plot_task_error` (position and orientation apart),
        with the same colours and line styles (solid x and rx, dashed y and ry, dotted z and rz).

    Raises
    ------
    ConfigError
        If the two runs have different task axes.
    """
    if tuple(proposed.task_axes) != tuple(ablation.task_axes):
        raise ConfigError(
            f"ablation: its task axes {tuple(ablation.task_axes)!r} differ from the proposed run's "
            f"{tuple(proposed.task_axes)!r}; overlay two runs of the same arm"
        )
    styles = ("-", "--", ":")
    with matplotlib.rc_context(_STYLE):
        runs = ((proposed, labels[0], "tab:blue"), (ablation, labels[1], "tab:red"))
        if _orientation_columns(proposed):
            figure, grid = _figure(4, (6.4, 10.0), sharex=True)
            panels = list(grid[:, 0])
            for result, label, color in runs:
                _pose_error_curves(panels, result, label, colors=(color,), styles=styles, norm_color=color)
            _finish_pose_panels(panels, [proposed, ablation], transient_window)
            figure.legend(handles=_overlay_handles(proposed, runs, styles), loc="outside lower center", ncol=2,
                          fontsize=8)  # fmt: skip
        else:
            figure, grid = _figure(2, (6.4, 6.0), sharex=True)
            components, norm = grid[0, 0], grid[1, 0]
            for result, label, color in runs:
                _error_components(components, [(result, label, None)], colors=(color,) * 3, styles=styles)
                error = 1e3 * np.linalg.norm(result.task_error, axis=1)
                norm.semilogy(*_log_curve(result.t, error), color=color, lw=1.0)
            _finish_error_panels(figure, components, norm, [proposed, ablation], transient_window)
            figure.legend(*components.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8)
        name = proposed.name or ablation.name
        suffix = f" ({name})" if name else ""
        figure_title(figure, rf"Without the corrective term ($\mu = 0$) vs the proposed controller{suffix}")
    return figure


def _overlay_handles(result: SimulationResult, runs: tuple, styles: tuple[str, ...]) -> list[Any]:
    """Legend entries of a pose overlay: one colour per run, one line style per axis pair (x and rx, ...)."""
    from matplotlib.lines import Line2D

    position, orientation = task_columns(result.task_axes, result.h.shape[1])
    xi = r"\xi"
    handles = [Line2D([], [], color=color, lw=1.0, label=label) for _, label, color in runs]
    for style, first, second in zip(styles, position, orientation, strict=False):
        pair = f"{_subscript(xi, result.task_axes[first])}, {_subscript(xi, result.task_axes[second])}"
        handles.append(Line2D([], [], color="0.3", lw=1.0, ls=style, label=pair))
    return handles


#: The y labels of a pose task's component panels (Fig. 2 (a) and (b)).
_POSITION_LABEL = r"position $\xi$ (mm)"
_ORIENTATION_LABEL = r"orientation $\xi$ (mrad)"
_POSITION_NORM = r"$\|\xi_{\mathrm{pos}}\|$"
_ANGLE = r"$\angle(R_d^T R)$"


def _error_components(
    ax: Any,
    runs: list,
    *,
    colors: tuple,
    styles: tuple = ("-", "-", "-"),
    columns: list[int] | None = None,
    ylabel: str = r"$\xi = h - h_d$ (mm)",
) -> None:
    """Draw ``xi`` per task axis (mm; mrad for orientation) of each ``(result, label, _)`` into ``ax``.

    ``columns``: the task axes drawn (default all), named by ``result.task_axes``; the k-th drawn gets the k-th
    colour and line style.
    """
    for result, label, _ in runs:
        error_mm = 1e3 * result.task_error
        drawn = range(error_mm.shape[1]) if columns is None else columns
        for k, axis in enumerate(drawn):
            name = _subscript(r"\xi", result.task_axes[axis])
            ax.plot(*envelope(result.t, error_mm[:, axis]), color=colors[k % len(colors)], ls=styles[k % len(styles)],
                    lw=1.0, label=f"{label} {name}".strip())  # fmt: skip
    ax.set_ylabel(ylabel)


def _pose_error_curves(
    panels: list[Any], result: SimulationResult, label: str, *, colors: tuple, styles: tuple, norm_color: str
) -> None:
    """A pose run's curves in Fig. 2's four panels: position and orientation per axis, ``||xi_pos||``, the angle."""
    position, orientation = task_columns(result.task_axes, result.h.shape[1])
    run = [(result, label, None)]
    _error_components(panels[0], run, colors=colors, styles=styles, columns=position, ylabel=_POSITION_LABEL)
    _error_components(panels[1], run, colors=colors, styles=styles, columns=orientation, ylabel=_ORIENTATION_LABEL)
    norm = 1e3 * np.linalg.norm(result.task_error[:, position], axis=1)
    panels[2].semilogy(*_log_curve(result.t, norm), color=norm_color, lw=1.0, label=f"{label} {_POSITION_NORM}".strip())
    angle = orientation_angle_mrad(result)
    panels[3].semilogy(*_log_curve(result.t, angle), color=norm_color, lw=1.0, label=f"{label} {_ANGLE}".strip())


def _steady_scale(
    components: Any, results: list, errors: list, norms: list, window: float, *, symbol: str, unit: str, see: str
) -> str:
    """Fit ``components`` to the ``errors`` after ``window`` when the start-up peak dwarfs them; the note's tail.

    ``errors`` (per run, shape (K, c)) are what the panel draws and ``norms`` (per run, shape (K,)) their size,
    named ``symbol`` in ``unit`` in the note, which points to the log panel ``see``; "" when nothing is cut.
    """
    start, end = min(r.t[0] for r in results), max(r.t[-1] for r in results)
    steady = [np.abs(e[r.t >= r.t[0] + window]) for r, e in zip(results, errors, strict=True)]
    steady_peak = max((float(np.max(s)) for s in steady if s.size), default=0.0)
    peak = max((float(np.max(np.abs(e))) for r, e in zip(results, errors, strict=True) if r.t.size), default=0.0)
    if end - start > 2 * window and 0 < steady_peak and peak > 1.15 * steady_peak:
        components.set_ylim(-1.15 * steady_peak, 1.15 * steady_peak)
        run = int(np.argmax([np.max(n) if n.size else 0.0 for n in norms]))
        index = int(np.argmax(norms[run]))
        return (f", scaled to t ≥ {window:g} s; the start-up peak ({symbol} = {norms[run][index]:.3g} {unit} at "
                f"t = {results[run].t[index]:.3g} s) is off scale, see {see}")  # fmt: skip
    return ""


def _finish_error_panels(figure: Any, components: Any, norm: Any, results: list, window: float) -> None:
    """Scale panel (a) to the error after ``window`` and say so; label both panels."""
    start, end = min(r.t[0] for r in results), max(r.t[-1] for r in results)
    if end > start:
        components.set_xlim(start, end)
    errors = [1e3 * r.task_error for r in results]
    norms = [1e3 * np.linalg.norm(r.task_error, axis=1) for r in results]
    note = "(a) per axis" + _steady_scale(
        components, results, errors, norms, window, symbol=r"$\|\xi\|$", unit="mm", see="(b)"
    )
    axes_title(components, note, loc="left", fontsize=8)
    axes_title(norm, r"(b) $\|\xi\|$, log scale", loc="left", fontsize=8)
    norm.set_xlabel("t (s)")
    norm.set_ylabel(r"$\|\xi\|$ (mm)")
    readable_log_axis(norm, "y")


def _finish_pose_panels(panels: list[Any], results: list, window: float) -> None:
    """Fig. 2 of a pose task: scale (a) and (b) to the errors after ``window`` and say so; label the four panels."""
    position_panel, orientation_panel, norm, angle = panels
    start, end = min(r.t[0] for r in results), max(r.t[-1] for r in results)
    if end > start:
        position_panel.set_xlim(start, end)
    columns = [task_columns(r.task_axes, r.h.shape[1]) for r in results]
    position = [1e3 * r.task_error[:, c[0]] for r, c in zip(results, columns, strict=True)]
    orientation = [1e3 * r.task_error[:, c[1]] for r, c in zip(results, columns, strict=True)]
    norms = [np.linalg.norm(e, axis=1) for e in position]
    angles = [orientation_angle_mrad(r) for r in results]
    note = _steady_scale(position_panel, results, position, norms, window, symbol=_POSITION_NORM, unit="mm", see="(c)")
    axes_title(position_panel, "(a) position, per axis" + note, loc="left", fontsize=8)
    note = _steady_scale(orientation_panel, results, orientation, angles, window, symbol=_ANGLE, unit="mrad", see="(d)")
    axes_title(orientation_panel, r"(b) orientation ($\phi - \phi_d$, rotation vector), per axis" + note, loc="left",
               fontsize=8)  # fmt: skip
    axes_title(norm, rf"(c) {_POSITION_NORM}, log scale", loc="left", fontsize=8)
    axes_title(angle, rf"(d) orientation error: the angle {_ANGLE}, log scale", loc="left", fontsize=8)
    norm.set_ylabel(f"{_POSITION_NORM} (mm)")
    angle.set_ylabel(f"{_ANGLE} (mrad)")
    angle.set_xlabel("t (s)")
    readable_log_axis(norm, "y")
    readable_log_axis(angle, "y")


def plot_voltages(
    result: SimulationResult, *, ax: Any = None, inset: bool = True, inset_window: float = START_WINDOW_S
) -> Figure:
    """Fig. 3: armature voltages against time (held values: drawn as steps), with an inset of the start.

    Up to :data:`JOINTS_PER_AXES` joints share one axes (one curve each, ``u_1``, ``u_2``, ...); an arm with
    more gets one panel per joint on a shared time axis, without insets. Joints with names
    (``result.joint_names``) carry them in the legend.

    Parameters
    ----------
    result : SimulationResult
        Logged run; ``u`` of shape (K, n), V.
    ax : matplotlib Axes, optional
        Draw every joint into this axes instead of a new figure (the inset is drawn into it too unless
        ``inset=False``).
    inset : bool
        Draw an inset of the first ``inset_window`` seconds, where the start-up voltages peak (about 24 V on
        ``paper``). Skipped when the run is shorter than twice ``inset_window``. The inset goes in the
        emptiest corner; when every corner holds data, the y-range is extended upwards to make room.
    inset_window : float
        Length of the zoomed start, s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    joints = result.u.shape[1]
    with matplotlib.rc_context(_STYLE):
        if ax is None and joints > JOINTS_PER_AXES:
            figure, grid = _figure(joints, (6.4, 1.0 + 1.05 * joints), sharex=True)
            for joint, panel in enumerate(grid[:, 0]):
                _voltage_curves(panel, result, [joint], limit_label=joint == 0)
                panel.set_ylabel(f"{_subscript('u', str(joint + 1))} (V)")
                panel.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
            grid[-1, 0].set_xlabel("t (s)")
            if result.t[-1] > result.t[0]:
                grid[-1, 0].set_xlim(result.t[0], result.t[-1])
            figure_title(figure, f"Motor voltages{_suffix(result)}")
            return figure
        if ax is None:
            figure, grid = _figure(1, (6.4, 3.6))
            axes = grid[0, 0]
        else:
            figure, axes = ax.figure, ax
        _voltage_curves(axes, result, list(range(joints)))
        axes.set_xlabel("t (s)")
        axes.set_ylabel("motor voltage (V)")
        if result.t[-1] > result.t[0]:
            axes.set_xlim(result.t[0], result.t[-1])
        axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        if inset and result.t.size > 2 and result.t[-1] - result.t[0] > 2 * inset_window and result.u.size:
            _voltage_inset(axes, result, inset_window)
        axes_title(axes, f"Motor voltages{_suffix(result)}")
    return figure


#: :func:`plot_voltages` draws up to this many joints on one axes, more in one panel each.
JOINTS_PER_AXES = 3


def _voltage_label(result: SimulationResult, joint: int) -> str:
    """``$u_j$``, followed by the joint's name when the model names it (other than ``qj``)."""
    label = _subscript("u", str(joint + 1))
    names = result.joint_names
    if names is not None and names[joint] != f"q{joint + 1}":
        label += f" ({names[joint]})"
    return label


def _voltage_curves(axes: Any, result: SimulationResult, joints: list[int], *, limit_label: bool = True) -> None:
    """The voltages of ``joints`` as steps, the voltage limit when it is near the data, and the y-range."""
    for joint in joints:
        axes.step(*envelope(result.t, result.u[:, joint]), where="post",
                  color=_JOINT_COLORS[joint % len(_JOINT_COLORS)], lw=1.0,
                  label=_voltage_label(result, joint))  # fmt: skip
    shown = result.u[:, joints]
    low, high = (float(np.min(shown)), float(np.max(shown))) if shown.size else (-1.0, 1.0)
    limit = getattr(result, "voltage_limit", None)
    if limit is not None and limit <= 2.0 * max(abs(low), abs(high)):  # a limit far above the data would squash it
        for sign in (1.0, -1.0):
            label = "voltage limit" if sign > 0 and limit_label else None
            axes.axhline(sign * limit, color="0.4", lw=0.8, ls=":", label=label)
        low, high = min(low, -limit), max(high, limit)
    span = max(high - low, 1e-9)
    axes.set_ylim(low - 0.05 * span, high + 0.05 * span)


def _subscript(symbol: str, index: str) -> str:
    """``$symbol_index$`` in mathtext, braced when the index is longer than one character."""
    return f"${symbol}_{index}$" if len(index) == 1 else f"${symbol}_{{{index}}}$"


def _voltage_inset(ax: Any, result: SimulationResult, window: float) -> Any:
    """Fig. 3's inset of the first ``window`` s, in the emptiest corner (making room above the data if needed)."""
    bottom, top = ax.get_ylim()
    high = top - 0.05 * (top - bottom) / 1.1  # the data's top, below the 5 % margin plot_voltages left
    drawn = [envelope(result.t, result.u[:, joint]) for joint in range(result.u.shape[1])]  # what the axes show
    bounds, covered = emptiest_bounds(ax, np.concatenate([t for t, _ in drawn]), np.concatenate([u for _, u in drawn]))
    if covered:
        # no corner is free: raise the top of the y-range until the data right of the inset's left edge (and of
        # its tick labels) stay below its bottom, and put the inset in the upper right corner
        bounds = CORNER_INSETS[0]
        x0, x1 = ax.get_xlim()
        right = result.t >= x0 + (bounds[0] - 0.1) * (x1 - x0)
        below = float(np.max(result.u[right])) if np.any(right) else high
        ax.set_ylim(bottom, max(top, bottom + (below - bottom) / (bounds[1] - 0.12)))
    inset = ax.inset_axes(bounds)
    for spine in inset.spines.values():
        spine.set_visible(True)
    count = _window(result, window)
    for joint in range(result.u.shape[1]):
        inset.step(*envelope(result.t[:count], result.u[:count, joint]), where="post", lw=1.0,
                   color=_JOINT_COLORS[joint % len(_JOINT_COLORS)])  # fmt: skip
    inset.set_xlim(result.t[0], result.t[0] + window)
    inset.tick_params(labelsize=_INSET_FONT, pad=1)
    inset.set_xlabel("t (s)", fontsize=_INSET_FONT, labelpad=1)
    inset.set_title(f"first {1e3 * window:g} ms", fontsize=_INSET_FONT, pad=2)
    inset.locator_params(axis="x", nbins=3)
    inset.locator_params(axis="y", nbins=4)
    ax.indicate_inset_zoom(inset, edgecolor="0.45", alpha=0.7)
    return inset


PAPER_FIGURES = ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png")


def save_paper_figures(result: SimulationResult, directory: str | Path) -> list[Path]:
    """Write Fig. 1-3 of the paper for ``result`` into ``directory``; returns the paths."""
    import matplotlib.pyplot as plt

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    plots: tuple[Callable[[SimulationResult], Figure], ...] = (plot_path, plot_task_error, plot_voltages)
    for file_name, plot in zip(PAPER_FIGURES, plots, strict=True):
        figure = plot(result)
        target = out / file_name
        save_figure(figure, target)
        plt.close(figure)
        written.append(target)
    return written
