"""Plotting: the paper's figures, the ablation overlay, comparisons and Monte Carlo studies.

matplotlib is imported only in this package, and only when one of these names is first used (PEP 562).
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_animation": ["animate_run"],
        "_compare": ["plot_compare_error", "plot_compare_monte_carlo", "plot_compare_voltage"],
        "_figures": [
            "PAPER_FIGURES", "plot_ablation_overlay", "plot_path", "plot_task_error", "plot_voltages",
            "save_paper_figures",
        ],
        "_montecarlo": ["plot_monte_carlo_boxes", "plot_monte_carlo_histograms"],
        "_sweep": ["plot_sweep", "save_sweep_figures"],
        "_tune": ["plot_tune_history"],
    },
)  # fmt: skip

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.plotting._animation import animate_run
    from edrm.plotting._compare import plot_compare_error, plot_compare_monte_carlo, plot_compare_voltage
    from edrm.plotting._figures import (
        PAPER_FIGURES,
        plot_ablation_overlay,
        plot_path,
        plot_task_error,
        plot_voltages,
        save_paper_figures,
    )
    from edrm.plotting._montecarlo import plot_monte_carlo_boxes, plot_monte_carlo_histograms
    from edrm.plotting._sweep import plot_sweep, save_sweep_figures
    from edrm.plotting._tune import plot_tune_history
