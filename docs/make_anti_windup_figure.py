"""Draw docs/figures/anti_windup_12V.png and print the metrics table of docs/concepts/anti-windup.md.

The paper's scenario with ``simulation.voltage_limit = 12`` under each ``controller.anti_windup`` mode, beside the
unlimited run (the compiled core; a few seconds)::

    .venv/bin/python docs/make_anti_windup_figure.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

import edrm
from edrm.errors import SimulationError

FIGURE = Path(__file__).parent / "figures" / "anti_windup_12V.png"
MODES = ("none", "back-calculation", "conditional")


def main() -> None:
    """Run the four cases, print the table, write the figure."""
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"no limit": edrm.simulate(edrm.scenarios.paper())}
    stopped = {}
    for mode in MODES:
        scenario = edrm.scenarios.paper().with_({"simulation.voltage_limit": 12.0, "controller.anti_windup": mode})
        try:
            runs[f"12 V, {mode}"] = edrm.simulate(scenario)
        except SimulationError as error:
            runs[f"12 V, {mode}"] = error.partial_result
            stopped[f"12 V, {mode}"] = f"stopped at t = {error.time:.2f} s ({error.reason.split(' (')[0]})"
    print("| run | reaches | rms ‖h − V_d‖ (mm) | rms ‖h − h_d‖ (mm) | max \\|u\\| (V) | at the limit (%) |")
    print("|---|---|---|---|---|---|")
    for label, run in runs.items():
        metrics = run.metrics()
        reached = stopped.get(label, "10 s")
        print(
            f"| {label} | {reached} | {metrics.rms_path_error_m * 1e3:.3f} | {metrics.rms_task_error_m * 1e3:.4f} | "
            f"{metrics.max_abs_voltage_V:.1f} | {metrics.saturated_fraction * 100:.1f} |"
        )
    figure, (error_axis, voltage_axis) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, layout="constrained")
    for (label, run), color in zip(runs.items(), ("black", "tab:red", "tab:blue", "tab:green"), strict=True):
        error = np.linalg.norm(run.h - run.hd, axis=1)
        error_axis.semilogy(run.t, np.maximum(error, 1e-9), label=label, linewidth=1.0, color=color)
        voltage_axis.plot(run.t, run.u[:, 0], label=label, linewidth=0.8, color=color)
    error_axis.set_ylabel("‖h − h_d‖ (m)")
    error_axis.legend(fontsize="small")
    error_axis.set_title("paper, voltage limit 12 V: anti-windup of the corrective filter")
    voltage_axis.set_ylabel("u1 (V), the first second")
    voltage_axis.set_xlabel("t (s)")
    voltage_axis.set_xlim(0.0, 1.0)
    voltage_axis.legend(fontsize="small")
    figure.savefig(FIGURE, dpi=110)
    print(f"wrote {FIGURE}")


if __name__ == "__main__":
    main()
