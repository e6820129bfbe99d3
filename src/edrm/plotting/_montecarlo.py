"""Figures of a Monte Carlo study."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib
import numpy as np

from edrm.analysis._metrics import METRIC_LABELS
from edrm.plotting._figures import _STYLE
from edrm.plotting._layout import figure_title, readable_log_axis, thin_ticks

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.studies import MonteCarloResult

_BINS = 50


def _ok_values(study: MonteCarloResult, key: str, scale: float = 1.0) -> np.ndarray:
    """``key`` over the trials that finished, finite values only."""
    values = scale * study.metric(key)[study.status == "ok"]
    return values[np.isfinite(values)]


def _bins(values: np.ndarray, *, log: bool) -> np.ndarray:
    """Common bin edges for every study: ``_BINS`` bins over the range, or a narrow range around a single value.

    On a log axis the edges are geometric and only positive values count.
    """
    if log:
        values = values[values > 0]
    if values.size == 0:
        return np.geomspace(0.1, 10.0, _BINS + 1) if log else np.linspace(0.0, 1.0, _BINS + 1)
    low, high = float(values.min()), float(values.max())
    if low == high:  # one trial, or all alike: a bin of +/-10 % around the value (or +/-1 around zero)
        if log:
            return np.geomspace(low / 1.1, low * 1.1, 11)
        half = 0.1 * abs(low) or 1.0
        return np.linspace(low - half, low + half, 11)
    return np.geomspace(low, high, _BINS + 1) if log else np.linspace(low, high, _BINS + 1)


def plot_monte_carlo_histograms(result: MonteCarloResult, ablation: MonteCarloResult | None = None) -> Figure:
    """Distributions of ``rms_task_error_m`` (log scale, mm) and ``max_abs_voltage_V`` over the ok trials.

    A study of a pose task (whose trials have orientation errors) also gets the distribution of
    ``rms_orientation_error_rad`` (log scale, mrad), between the two; ``rms_task_error_m`` is then over the position.

    Parameters
    ----------
    result : MonteCarloResult
        The study of the proposed controller.
    ablation : MonteCarloResult, optional
        The same sampled plants without the corrective term; overlaid.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (three for a pose task). Tick labels are plain numbers and are thinned until none overlap; a
        study in which every trial failed draws no bars (the legend says "0 ok"), and a single ok trial gets one
        narrow bar.
    """
    import matplotlib.pyplot as plt

    panels = [("rms_task_error_m", True), ("max_abs_voltage_V", False)]
    if any(_ok_values(study, "rms_orientation_error_rad").size for study in (result, ablation) if study is not None):
        panels.insert(1, ("rms_orientation_error_rad", True))  # a pose task: the orientation error apart
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.8), layout="constrained")
        studies = [(result, "proposed", "tab:blue")]
        if ablation is not None:
            studies.append((ablation, r"no corrective term ($\mu = 0$)", "tab:red"))
        for ax, (key, log) in zip(axes, panels, strict=True):
            label, scale = METRIC_LABELS[key]
            values = [_ok_values(study, key, scale) for study, _, _ in studies]
            edges = _bins(np.concatenate(values), log=log)
            for (study, name, color), data in zip(studies, values, strict=True):
                shown = data[data > 0] if log else data
                failed = f", {study.failures} failed" if study.failures else ""
                ax.hist(shown, bins=edges, color=color, alpha=0.6, label=f"{name}: {data.size} ok{failed}")
            if log:
                ax.set_xscale("log")
            ax.set_xlim(edges[0], edges[-1])
            if log:
                readable_log_axis(ax, "x")
            ax.set_xlabel(label)
            ax.set_ylabel("trials")
            if not any(data.size for data in values):
                ax.text(0.5, 0.5, "no trial finished", transform=ax.transAxes, ha="center", va="center")
        figure.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=len(studies), fontsize=8)
        failures = sum(study.failures for study, _, _ in studies)
        figure_title(
            figure,
            f"Monte Carlo: {result.scenario.name}, {result.trials} sampled plants, seed {result.seed}"
            + (f", {failures} failed" if failures else ""),
        )
        for ax in axes:
            thin_ticks(ax, "x")
            thin_ticks(ax, "y")
    return figure


def plot_monte_carlo_boxes(result: MonteCarloResult) -> Figure:
    """Box plots of the rms task error (mm, log), max |u| (V) and the total variation of u (V, log) over the ok trials.

    Boxes span the quartiles, whiskers the 5th to 95th percentiles, with every trial beyond them drawn. The figure
    is made without pyplot, so a server thread can draw it (the design page does).

    Parameters
    ----------
    result : MonteCarloResult

    Returns
    -------
    matplotlib.figure.Figure
        Three axes; an axis whose metric no trial finished says so.
    """
    from matplotlib.figure import Figure

    panels = [("rms_task_error_m", True), ("max_abs_voltage_V", False), ("voltage_total_variation_V", True)]
    with matplotlib.rc_context(_STYLE):
        figure = Figure(figsize=(9.0, 3.2), layout="constrained")
        axes = figure.subplots(1, len(panels))
        for ax, (key, log) in zip(axes, panels, strict=True):
            label, scale = METRIC_LABELS[key]
            values = _ok_values(result, key, scale)
            values = values[values > 0] if log else values
            if values.size:
                ax.boxplot(values, whis=(5, 95), widths=0.5, flierprops={"markersize": 3})
            else:
                ax.text(0.5, 0.5, "no trial finished", transform=ax.transAxes, ha="center", va="center")
            if log and values.size:
                ax.set_yscale("log")
            ax.set_xticks([])
            ax.set_ylabel(label)
        failed = f", {result.failures} failed" if result.failures else ""
        figure_title(figure, f"Monte Carlo: {result.scenario.name}, {result.trials} sampled plants{failed}")
    return figure
