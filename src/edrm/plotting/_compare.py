"""Figures of a controller comparison."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib
import numpy as np

from edrm.plotting._figures import _STYLE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.studies import ComparisonResult

_COLORS = {
    "proposed": "tab:blue", "inverse-dynamics-pd": "tab:gray", "smc": "tab:red", "smc-boundary-layer": "tab:orange",
    "tde": "tab:green", "adrc": "tab:purple", "fourier-adaptive": "tab:brown",
}  # fmt: skip


def plot_compare_error(comparison: "ComparisonResult") -> "Figure":
    """||h - hd|| against t for every controller (log scale, mm)."""
    import matplotlib.pyplot as plt

    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(figsize=(7.0, 3.8), layout="constrained")
        for name in comparison.controllers:
            result = comparison.results[name]
            if result.t.size < 2:
                continue
            error = 1e3 * np.linalg.norm(result.task_error, axis=1)
            # from the second sample: the first error is zero by construction (hd(0) = h(0))
            axes.semilogy(result.t[1:], error[1:], lw=0.9, color=_COLORS.get(name), label=name)
        axes.set_xlabel("t (s)")
        axes.set_ylabel(r"task-space error $\|h - h_d\|$ (mm)")
        axes.set_title(f"Tracking error, {comparison.scenario.name}")
        axes.legend(loc="upper right", fontsize=7, ncol=2)
    return figure


def plot_compare_voltage(comparison: "ComparisonResult") -> "Figure":
    """u1 and u2 against t for every controller."""
    import matplotlib.pyplot as plt

    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(2, 1, figsize=(7.0, 5.2), sharex=True, layout="constrained")
        for name in comparison.controllers:
            result = comparison.results[name]
            if result.t.size < 2:
                continue
            for joint, ax in enumerate(axes):
                ax.step(result.t, result.u[:, joint], where="post", lw=0.7, color=_COLORS.get(name), label=name)
        for joint, ax in enumerate(axes):
            ax.set_ylabel(f"$u_{joint + 1}$ (V)")
        axes[-1].set_xlabel("t (s)")
        axes[0].set_title(f"Motor voltages, {comparison.scenario.name}")
        axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    return figure


def plot_compare_monte_carlo(comparison: "ComparisonResult") -> "Figure":
    """Box plots over the sampled plants: rms error, max |u| and total variation per controller."""
    import matplotlib.pyplot as plt

    if not comparison.monte_carlo:
        raise ValueError("the comparison has no Monte Carlo study (run it with trials > 0)")
    names = list(comparison.monte_carlo)
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(1, 3, figsize=(11.0, 3.8), layout="constrained")
        for ax, (key, label, scale, log) in zip(axes, (
            ("rms_task_error_m", "rms task error (mm)", 1e3, True),
            ("max_abs_voltage_V", "max |u| (V)", 1.0, True),
            ("voltage_total_variation_V", "total variation of u (V)", 1.0, True),
        )):  # fmt: skip
            data = [scale * study.metric(key)[study.status == "ok"] for study in comparison.monte_carlo.values()]
            box = ax.boxplot(data, patch_artist=True, showfliers=True)
            for patch, name in zip(box["boxes"], names):
                patch.set_facecolor(_COLORS.get(name, "0.7"))
                patch.set_alpha(0.6)
            ax.set_xticks(range(1, len(names) + 1), names, rotation=35, ha="right", fontsize=8)
            ax.set_ylabel(label)
            if log:
                ax.set_yscale("log")
        trials = next(iter(comparison.monte_carlo.values())).trials
        figure.suptitle(f"{trials} sampled plants, the same for every controller ({comparison.scenario.name})")
    return figure
