"""Figures of a gain tuning run: the objective and the constraints against the evaluation."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib
import matplotlib.ticker
import numpy as np

from edrm.analysis._metrics import METRIC_LABELS
from edrm.plotting._figures import _STYLE
from edrm.plotting._layout import figure_title, readable_log_axis

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from edrm.studies._objective import Statistic
    from edrm.studies._tune import TuningResult


def _scale_of(statistic: Statistic) -> tuple[str, float]:
    """The axis label and the factor to the shown unit (mm for lengths) of a statistic."""
    label, scale = METRIC_LABELS.get(statistic.key, (statistic.key, 1.0))
    return f"{statistic.name} of {label}", scale


def _log_if_positive(ax: Axes, values: np.ndarray) -> None:
    finite = values[np.isfinite(values)]
    if finite.size and np.all(finite > 0) and finite.max() > 20 * finite.min():
        ax.set_yscale("log")
        readable_log_axis(ax, "y")


def plot_tune_history(result: TuningResult) -> Figure:
    """The objective of every evaluation (feasible: dots, infeasible: crosses), the best so far, and each constraint.

    Evaluation 0 is the scenario's own gains (a dashed line across). Each constraint gets its own axes, with its bound
    as a line. Values on the training plants, in the metrics' units (mm for lengths). An evaluation in which every
    trial failed has no objective and is left out of the first axes.

    Returns
    -------
    matplotlib.figure.Figure
        1 + (number of constraints) axes, one above the other, sharing the evaluation axis, and one more for the
        failed trials of each evaluation when any trial failed.
    """
    import matplotlib.pyplot as plt

    history = result.history
    evaluations = np.arange(len(history))
    feasible = np.array([a.feasible for a in history], dtype=bool)
    failures = np.array([a.failures for a in history])
    panels = 1 + len(result.constraints) + bool(failures.any())
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(
            panels, 1, figsize=(7.5, 2.6 + 1.9 * (panels - 1)), sharex=True, layout="constrained", squeeze=False
        )
        axes = axes[:, 0]
        objective = np.array([a.objective for a in history])
        single = len(result.objective.terms) == 1 and result.objective.terms[0][0] == 1.0
        label, scale = _scale_of(result.objective.statistics[0]) if single else (result.objective.text, 1.0)
        ax = axes[0]
        for chosen, marker, color, name in ((feasible, "o", "tab:blue", "feasible"), (~feasible, "x", "tab:red",
                                                                                      "infeasible")):  # fmt: skip
            if chosen.any():  # no legend entry for an empty set
                ax.plot(evaluations[chosen], scale * objective[chosen], marker, ms=3, color=color, label=name)
        ax.step(evaluations, scale * result.best_objective, where="post", color="k", lw=1.2, label="best feasible")
        ax.axhline(scale * objective[0], color="0.5", ls="--", lw=1.0, label="scenario's gains (evaluation 0)")
        _log_if_positive(ax, scale * objective)
        ax.set_ylabel(label)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        for ax, (i, constraint) in zip(
            axes[1 : 1 + len(result.constraints)], enumerate(result.constraints), strict=True
        ):
            values = np.array([a.constraints[i] for a in history])
            name, factor = _scale_of(constraint.statistic)
            met = np.array([constraint.violation(v) == 0.0 for v in values], dtype=bool)
            ax.plot(evaluations[met], factor * values[met], "o", ms=3, color="tab:blue")
            ax.plot(evaluations[~met], factor * values[~met], "x", ms=3, color="tab:red")
            ax.axhline(factor * constraint.bound, color="tab:red", lw=1.0, label=f"bound: {constraint.text}")
            _log_if_positive(ax, factor * values)
            ax.set_ylabel(name)
            ax.legend(fontsize=7, loc="upper right")
        if failures.any():  # "no failed trial" is a constraint too
            ax = axes[-1]
            ax.plot(evaluations, failures, "o", ms=3, color="tab:red")
            ax.set_ylabel(f"failed trials (of {result.trials})")
        axes[-1].set_xlabel("evaluation")
        axes[-1].xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        state = "feasible" if result.feasible else "no feasible evaluation"
        figure_title(
            figure,
            f"Tuning {result.controller} on {result.scenario.name}: {len(history)} evaluations of {result.trials} "
            f"plants (seed {result.seed}); best: evaluation {result.best}, {state}",
        )
    return figure
