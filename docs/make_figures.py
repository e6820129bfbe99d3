"""Regenerate every figure the README and the docs show, from real runs through edrm's public API.

Usage::

    python docs/make_figures.py [OUT]        # OUT defaults to docs/figures

Runs the ``paper`` preset, its ablation (no corrective term), the controller comparison with a Monte
Carlo study over 500 sampled plants, a Monte Carlo study of 1000 sampled plants with the ablation on
the same plants, and the ``ur5-position`` and ``ur5`` presets (URDF arms), then writes exactly the PNGs in
:data:`FIGURES` into OUT (about a minute on two cores, after numba's first compilation).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

import edrm
from edrm.plotting import (
    plot_ablation_overlay,
    plot_compare_error,
    plot_compare_monte_carlo,
    plot_monte_carlo_histograms,
    plot_path,
    plot_task_error,
    plot_voltages,
)

#: The files written, in the order the docs show them.
FIGURES = (
    "fig1_path.png",
    "fig2_task_error.png",
    "fig3_voltages.png",
    "nocorrective_fig2_task_error.png",
    "fig_compare_error.png",
    "fig_compare_mc.png",
    "fig_mc_hist.png",
    "ur5_fig1_path.png",
    "ur5_fig3_voltages.png",
    "ur5_pose_fig2_task_error.png",
)
DEFAULT_OUT = Path(__file__).resolve().parent / "figures"


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def make_figures(
    out: str | Path = DEFAULT_OUT,
    *,
    scenario: edrm.Scenario | None = None,
    ur5_scenario: edrm.Scenario | None = None,
    ur5_pose_scenario: edrm.Scenario | None = None,
    compare_trials: int = 500,
    monte_carlo_trials: int = 1000,
    seed: int = 0,
    workers: int | None = None,
) -> list[Path]:
    """Run the studies and write :data:`FIGURES` into ``out``; returns the paths written.

    Parameters
    ----------
    out : str or Path
        Output folder (created if missing).
    scenario : Scenario, optional
        Default ``edrm.scenarios.paper()``; the tests pass a shorter one.
    ur5_scenario : Scenario, optional
        Default ``edrm.scenarios.ur5_position()`` (the figures of a URDF arm); the tests pass a shorter one.
    ur5_pose_scenario : Scenario, optional
        Default ``edrm.scenarios.ur5()`` (a pose task's errors); the tests pass a shorter one.
    compare_trials, monte_carlo_trials : int
        Sampled plants of the comparison's and of the Monte Carlo study's robustness runs.
    seed, workers
        As for :func:`edrm.monte_carlo`.
    """
    matplotlib.use("Agg")  # files only: no window, whatever the user's default backend
    import matplotlib.pyplot as plt

    scenario = edrm.scenarios.paper() if scenario is None else scenario
    target = Path(out)
    target.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    _log(f"{scenario.name}: simulating the proposed controller and the ablation (mu = 0)")
    proposed = edrm.simulate(scenario)
    ablation = edrm.simulate(scenario.with_({"controller.corrective": False}))
    _log(f"comparing every controller, with {compare_trials} sampled plants each")
    comparison = edrm.compare(scenario, trials=compare_trials, seed=seed, workers=workers)
    _log(f"Monte Carlo: {monte_carlo_trials} sampled plants, with and without the corrective term")
    study = edrm.monte_carlo(scenario, trials=monte_carlo_trials, seed=seed, workers=workers)
    study_ablation = edrm.monte_carlo(scenario, trials=monte_carlo_trials, seed=seed, workers=workers, corrective=False)
    ur5_scenario = edrm.scenarios.ur5_position() if ur5_scenario is None else ur5_scenario
    _log(f"{ur5_scenario.name}: a URDF arm through Pinocchio")
    ur5 = edrm.simulate(ur5_scenario)
    ur5_pose_scenario = edrm.scenarios.ur5() if ur5_pose_scenario is None else ur5_pose_scenario
    _log(f"{ur5_pose_scenario.name}: a pose task (position and orientation)")
    ur5_pose = edrm.simulate(ur5_pose_scenario)
    figures = {
        "fig1_path.png": lambda: plot_path(proposed),
        "fig2_task_error.png": lambda: plot_task_error(proposed),
        "fig3_voltages.png": lambda: plot_voltages(proposed),
        "nocorrective_fig2_task_error.png": lambda: plot_ablation_overlay(proposed, ablation),
        "fig_compare_error.png": lambda: plot_compare_error(comparison),
        "fig_compare_mc.png": lambda: plot_compare_monte_carlo(comparison),
        "fig_mc_hist.png": lambda: plot_monte_carlo_histograms(study, study_ablation),
        "ur5_fig1_path.png": lambda: plot_path(ur5),
        "ur5_fig3_voltages.png": lambda: plot_voltages(ur5),
        "ur5_pose_fig2_task_error.png": lambda: plot_task_error(ur5_pose),
    }
    written = []
    for name in FIGURES:
        figure = figures[name]()
        figure.savefig(target / name)
        plt.close(figure)
        written.append(target / name)
    _log(f"wrote {', '.join(FIGURES)} to {target} in {time.perf_counter() - start:.0f} s")
    return written


def main(argv: list[str] | None = None) -> int:
    """``python docs/make_figures.py [OUT]``."""
    arguments = sys.argv[1:] if argv is None else argv
    if len(arguments) > 1 or any(a in ("-h", "--help") for a in arguments):
        print("usage: python docs/make_figures.py [OUT]   (OUT defaults to docs/figures)", file=sys.stderr)
        return 0 if arguments in (["-h"], ["--help"]) else 2
    make_figures(arguments[0] if arguments else DEFAULT_OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
