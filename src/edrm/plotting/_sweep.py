"""Figures of a parameter sweep: each metric's median and p95 against the varied keys."""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

from edrm.analysis._metrics import METRIC_LABELS, ORIENTATION_METRIC_KEYS
from edrm.plotting._figures import _STYLE
from edrm.plotting._layout import axes_title, figure_title, readable_log_axis, thin_ticks

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.studies import SweepResult

__all__ = ["SWEEP_METRICS", "plot_sweep", "save_sweep_figures"]

#: The metrics :func:`save_sweep_figures` draws (the orientation errors only where a trial has them).
SWEEP_METRICS: tuple[str, ...] = (
    "rms_task_error_m", "max_task_error_m", *ORIENTATION_METRIC_KEYS, "rms_voltage_V", "max_abs_voltage_V",
)  # fmt: skip
#: A numeric axis whose values span this ratio or more (all > 0) is drawn on a log scale.
_LOG_SPAN = 10.0
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _text(value: Any) -> str:
    if isinstance(value, bool):  # as --vary and TOML write it
        return "true" if value else "false"
    return f"{value:g}" if _is_number(value) else str(value)


def _statistics(result: SweepResult, metric: str) -> dict[int, tuple[float, float]]:
    """``cell -> (median, p95)`` of ``metric`` in display units; NaN where the cell has no value."""
    scale = METRIC_LABELS.get(metric, (metric, 1.0))[1]
    out: dict[int, tuple[float, float]] = {}
    for row in result.summary():
        if row["metric"] == metric:
            median, p95 = (np.nan if row[k] is None else scale * row[k] for k in ("median", "p95"))
            out[int(row["cell"])] = (median, p95)
    return out


def _has_values(result: SweepResult, metric: str) -> bool:
    return any(np.isfinite(v).any() for v in _statistics(result, metric).values())


def _layout(result: SweepResult) -> tuple[list[int], list[int], list[int]]:
    """Indices of the axes: numeric ones (>= 2 numbers), other varied ones (>= 2 values), and fixed ones (1 value)."""
    numeric, other, fixed = [], [], []
    for index, axis in enumerate(result.grid.axes):
        if len(axis.values) < 2:
            fixed.append(index)
        elif all(_is_number(v) for v in axis.values):
            numeric.append(index)
        else:
            other.append(index)
    return numeric, other, fixed


def _cell_of(result: SweepResult) -> dict[tuple[Any, ...], int]:
    """The cell index of each combination of value positions (one position per axis)."""
    positions = []
    for cell in result.grid.cells:
        # identity, as in the sweep itself: 1 == True would confuse an equality lookup
        positions.append(
            tuple(next(i for i, v in enumerate(a.values) if v is value) for a, value in zip(
                result.grid.axes, cell.values, strict=True))
        )  # fmt: skip
    return {p: cell.index for p, cell in zip(positions, result.grid.cells, strict=True)}


def _title(result: SweepResult, metric: str, fixed: list[int]) -> str:
    grid = result.grid
    constants = "".join(f", {grid.axes[i].key} = {_text(grid.axes[i].values[0])}" for i in fixed)
    failures = sum(row["failures"] for row in result.summary() if row["metric"] == metric)
    partial = ", interrupted (stored chunks only)" if result.interrupted else ""
    return (
        f"Sweep: {grid.base.name}, {len(grid.cells)} cells x {result.trials} trials, seed {result.seed}{constants}"
        + (f", {failures} trials failed" if failures else "")
        + partial
    )


def _maybe_log(ax: Any, axis: str, values: np.ndarray) -> None:
    values = values[np.isfinite(values)]
    if values.size >= 2 and values.min() > 0 and values.max() / values.min() >= _LOG_SPAN:
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
        readable_log_axis(ax, axis)


def _heat_map(result: SweepResult, metric: str, numeric: list[int], fixed: list[int]) -> Figure:
    import matplotlib.pyplot as plt

    label = METRIC_LABELS.get(metric, (metric, 1.0))[0]
    statistics = _statistics(result, metric)
    cells = _cell_of(result)
    rows_axis, columns_axis = (result.grid.axes[i] for i in numeric)
    shape = (len(rows_axis.values), len(columns_axis.values))
    # rows and columns in increasing value, whatever order the values were given in
    row_of = {int(p): r for r, p in enumerate(np.argsort(np.asarray(rows_axis.values, dtype=float)))}
    column_of = {int(p): c for c, p in enumerate(np.argsort(np.asarray(columns_axis.values, dtype=float)))}
    median, p95 = np.full(shape, np.nan), np.full(shape, np.nan)
    for position, cell in cells.items():
        i, j = row_of[position[numeric[0]]], column_of[position[numeric[1]]]
        median[i, j], p95[i, j] = statistics.get(cell, (np.nan, np.nan))
    figure, ax = plt.subplots(figsize=(2.4 + 1.1 * shape[1], 1.6 + 0.7 * shape[0]), layout="constrained")
    ax.grid(False)
    image = ax.imshow(np.ma.masked_invalid(median), origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(shape[1]), [_text(v) for v in sorted(columns_axis.values)])
    ax.set_yticks(range(shape[0]), [_text(v) for v in sorted(rows_axis.values)])
    ax.set_xlabel(columns_axis.key)
    ax.set_ylabel(rows_axis.key)
    finite = median[np.isfinite(median)]
    middle = float(np.mean([finite.min(), finite.max()])) if finite.size else 0.0
    for i, j in itertools.product(range(shape[0]), range(shape[1])):
        text = "no ok trial" if np.isnan(median[i, j]) else f"{median[i, j]:.3g}\n(p95 {p95[i, j]:.3g})"
        # dark text on the bright end of viridis, white on the dark end
        color = "black" if np.isfinite(median[i, j]) and median[i, j] > middle else "white"
        ax.text(j, i, text, ha="center", va="center", fontsize=7, color=color if finite.size else "black")
    figure.colorbar(image, ax=ax, label=f"median {label}")
    axes_title(ax, f"median {label} per cell (p95 in brackets)", loc="left", fontsize=9)
    figure_title(figure, _title(result, metric, fixed))
    return figure


def _lines(result: SweepResult, metric: str, numeric: list[int], other: list[int], fixed: list[int]) -> Figure:
    import matplotlib.pyplot as plt

    grid = result.grid
    label = METRIC_LABELS.get(metric, (metric, 1.0))[0]
    statistics = _statistics(result, metric)
    cells = _cell_of(result)
    figure, axes = plt.subplots(1, len(numeric), figsize=(2.6 + 4.2 * len(numeric), 3.8), layout="constrained",
                                squeeze=False, sharey=True)  # fmt: skip
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, x_axis in zip(axes[0], numeric, strict=True):
        rest = [i for i in (*numeric, *other) if i != x_axis]
        combinations = list(itertools.product(*(range(len(grid.axes[i].values)) for i in rest)))
        order = np.argsort(np.asarray(grid.axes[x_axis].values, dtype=float))
        x = np.asarray(grid.axes[x_axis].values, dtype=float)[order]
        for n, combination in enumerate(combinations):
            chosen = dict(zip(rest, combination, strict=True))
            median, p95 = [], []
            for position in order:
                key = tuple(chosen.get(i, position if i == x_axis else 0) for i in range(len(grid.axes)))
                m, p = statistics.get(cells[key], (np.nan, np.nan))
                median.append(m)
                p95.append(p)
            name = ", ".join(f"{grid.axes[i].key} = {_text(grid.axes[i].values[chosen[i]])}" for i in rest)
            color = colors[n % len(colors)]
            ax.plot(x, median, "-o", color=color, ms=3.5, lw=1.3, label=name or "median")
            ax.plot(x, p95, "--", marker="o", color=color, ms=2.5, lw=1.0, mfc="none",
                    label="_p95" if rest else "p95")  # fmt: skip
        ax.set_xlabel(grid.axes[x_axis].key)
        _maybe_log(ax, "x", x)
        thin_ticks(ax, "x")
    axes[0, 0].set_ylabel(label)
    values = np.array([v for pair in statistics.values() for v in pair], dtype=float)
    if not np.isfinite(values).any():
        for ax in axes[0]:
            ax.text(0.5, 0.5, "no ok trial", transform=ax.transAxes, ha="center", va="center")
    else:
        for ax in axes[0]:
            ax.autoscale_view()
        _maybe_log(axes[0, 0], "y", values)
    axes_title(axes[0, 0], f"{label}: median (solid), p95 (dashed)", loc="left", fontsize=9)
    if len(axes[0]) > 1 or other or len(numeric) > 1:
        axes[0, -1].legend(**_LEGEND)
    else:
        axes[0, -1].legend(fontsize=8)
    figure_title(figure, _title(result, metric, fixed))
    return figure


def _bars(result: SweepResult, metric: str, other: list[int], fixed: list[int]) -> Figure:
    import matplotlib.pyplot as plt

    grid = result.grid
    label = METRIC_LABELS.get(metric, (metric, 1.0))[0]
    statistics = _statistics(result, metric)
    shown = other or list(range(len(grid.axes)))  # a one-value sweep still names its one cell
    names = ["\n".join(f"{grid.axes[i].key} = {_text(cell.values[i])}" for i in shown) for cell in grid.cells]
    median = np.array([statistics.get(cell.index, (np.nan, np.nan))[0] for cell in grid.cells])
    p95 = np.array([statistics.get(cell.index, (np.nan, np.nan))[1] for cell in grid.cells])
    figure, ax = plt.subplots(figsize=(3.0 + 1.2 * len(grid.cells), 4.2), layout="constrained")
    x = np.arange(len(grid.cells))
    ax.bar(x - 0.2, median, width=0.4, color="tab:blue", label="median")
    ax.bar(x + 0.2, p95, width=0.4, color="tab:blue", alpha=0.45, hatch="//", label="p95")
    ax.set_xticks(x, names, fontsize=7)
    ax.set_ylabel(label)
    if not np.isfinite(median).any():
        ax.text(0.5, 0.5, "no ok trial", transform=ax.transAxes, ha="center", va="center")
    ax.legend(fontsize=8)
    axes_title(ax, f"{label} per cell: median and p95", loc="left", fontsize=9)
    figure_title(figure, _title(result, metric, fixed))
    return figure


def plot_sweep(result: SweepResult, metric: str = "rms_task_error_m") -> Figure:
    """One metric of a sweep: its median and 95th percentile over each cell's ok trials against the varied keys.

    The kind of figure follows the varied keys (a key with a single value is a constant, named in the title):

    - exactly two numeric keys and no other: a heat map of the median (rows: the first key, columns: the
      second), each cell annotated with its median and p95;
    - otherwise, with numeric keys: one panel per numeric key, the metric's median (solid) and p95 (dashed)
      against that key, one colour per combination of the other varied keys' values (the legend);
    - no numeric key: a bar chart of the median and p95 per cell.

    Parameters
    ----------
    result : SweepResult
        From :func:`edrm.sweep` or :func:`edrm.studies.read_sweep` (an interrupted sweep draws its stored cells).
    metric : str
        One of :data:`edrm.analysis.METRIC_KEYS`, drawn in the units of its label (mm for lengths).

    Returns
    -------
    matplotlib.figure.Figure
        A cell without an ok trial is left out of the lines (a gap), masked in the heat map ("no ok trial").
    """
    from edrm.analysis import METRIC_KEYS
    from edrm.errors import ConfigError

    if metric not in METRIC_KEYS:
        raise ConfigError(f"metric: {metric!r} is not a metric; metrics: {', '.join(METRIC_KEYS)}")
    numeric, other, fixed = _layout(result)
    with matplotlib.rc_context(_STYLE):
        if len(numeric) == 2 and not other:
            return _heat_map(result, metric, numeric, fixed)
        if numeric:
            return _lines(result, metric, numeric, other, fixed)
        return _bars(result, metric, other, fixed)


def save_sweep_figures(result: SweepResult, folder: str | os.PathLike[str]) -> list[Path]:
    """Write ``sweep_<metric>.png`` into ``folder`` (created) for each of :data:`SWEEP_METRICS` that has a value.

    The orientation errors are drawn only when some ok trial has them (a pose task). Each file is written
    under a temporary name and moved into place, so an interrupted call leaves no half-written figure; an
    earlier ``sweep_*.png`` in ``folder`` that this sweep does not draw (another metric set) is removed.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    folder : path
        Where to write (usually the sweep's ``out/figures``).

    Returns
    -------
    list of pathlib.Path
        The files written, in :data:`SWEEP_METRICS` order.
    """
    import matplotlib.pyplot as plt

    target = Path(os.fspath(folder))
    target.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for metric in SWEEP_METRICS:
        if not _has_values(result, metric):
            continue
        path = target / f"sweep_{metric}.png"
        temporary = path.with_name(f".{path.name}.partial")
        figure = plot_sweep(result, metric)
        try:
            figure.savefig(temporary, format="png")
            os.replace(temporary, path)
        finally:
            plt.close(figure)
            temporary.unlink(missing_ok=True)
        written.append(path)
    for stale in target.glob("sweep_*.png"):
        if stale not in written:
            stale.unlink()
    return written
