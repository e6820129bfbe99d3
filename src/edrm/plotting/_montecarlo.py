"""Figures of a Monte Carlo study."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib
import numpy as np

from edrm.plotting._figures import _STYLE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.studies import MonteCarloResult


def plot_monte_carlo_histograms(result: "MonteCarloResult", ablation: "MonteCarloResult | None" = None) -> "Figure":
    """Distributions of ``rms_task_error_m`` (log scale, mm) and ``max_abs_voltage_V`` over the ok trials.

    With ``ablation`` (the same sampled plants without the corrective term) both are overlaid.
    """
    import matplotlib.pyplot as plt

    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), layout="constrained")
        studies = [(result, "proposed", "tab:blue")]
        if ablation is not None:
            studies.append((ablation, "no corrective term (mu = 0)", "tab:red"))
        errors = [1e3 * study.metric("rms_task_error_m")[study.status == "ok"] for study, _, _ in studies]
        positive = np.concatenate([e[e > 0] for e in errors]) if errors else np.array([1.0])
        bins = np.geomspace(positive.min(), positive.max(), 50) if positive.size and positive.min() < positive.max() else 50
        for (study, label, color), error in zip(studies, errors):
            axes[0].hist(error, bins=bins, color=color, alpha=0.6, label=f"{label} ({error.size} ok)")
        axes[0].set_xscale("log")
        axes[0].set_xlabel("rms task-space error (mm)")
        axes[0].set_ylabel("trials")
        voltages = [study.metric("max_abs_voltage_V")[study.status == "ok"] for study, _, _ in studies]
        joined = np.concatenate(voltages)
        voltage_bins = np.linspace(joined.min(), joined.max(), 50) if joined.size and joined.min() < joined.max() else 50
        for (study, label, color), voltage in zip(studies, voltages):
            axes[1].hist(voltage, bins=voltage_bins, color=color, alpha=0.6, label=label)
        axes[1].set_xlabel("max |u| (V)")
        axes[1].set_ylabel("trials")
        failures = sum(study.failures for study, _, _ in studies)
        figure.suptitle(
            f"Monte Carlo: {result.scenario.name}, {result.trials} sampled plants, seed {result.seed}"
            + (f", {failures} failed" if failures else "")
        )
        axes[0].legend(loc="upper right", fontsize=8)
    return figure
