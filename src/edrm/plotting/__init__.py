"""Plotting: the paper's figures (matplotlib is imported only in this package)."""

from edrm.plotting._compare import plot_compare_error, plot_compare_monte_carlo, plot_compare_voltage
from edrm.plotting._figures import PAPER_FIGURES, plot_path, plot_task_error, plot_voltages, save_paper_figures
from edrm.plotting._montecarlo import plot_monte_carlo_histograms

__all__ = ["PAPER_FIGURES", "plot_compare_error", "plot_compare_monte_carlo", "plot_compare_voltage", "plot_monte_carlo_histograms", "plot_path", "plot_task_error", "plot_voltages", "save_paper_figures"]
