"""The paper's three figures, publication style. matplotlib is imported only here."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.simulation import SimulationResult

_STYLE = {
    "figure.dpi": 150,
    "savefig.dpi": 200,
    "font.size": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
}


def _axes(ax: Any, size: tuple[float, float]):
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax.figure, ax
    with matplotlib.rc_context(_STYLE):
        figure, axes = plt.subplots(figsize=size, layout="constrained")
    return figure, axes


def plot_path(result: "SimulationResult", *, ax: Any = None) -> "Figure":
    """Fig. 1: end-effector path in the x-y plane: desired path Vd, desired output hd and actual h."""
    with matplotlib.rc_context(_STYLE):
        figure, axes = _axes(ax, (4.6, 4.4))
        axes.plot(result.path[:, 0], result.path[:, 1], color="0.55", lw=3.0, label=r"path $V_d$")
        axes.plot(result.hd[:, 0], result.hd[:, 1], color="tab:blue", lw=1.4, ls="--", label=r"desired output $h_d$")
        axes.plot(result.h[:, 0], result.h[:, 1], color="tab:red", lw=1.0, label=r"actual $h$")
        axes.plot(result.h[0, 0], result.h[0, 1], "ko", ms=4, label="start")
        axes.set_xlabel("x (m)")
        axes.set_ylabel("y (m)")
        axes.set_aspect("equal", adjustable="datalim")
        axes.set_title(f"End-effector path{_suffix(result)}")
        axes.legend(loc="center", fontsize=8)  # the circle's inside is empty
    return figure


def plot_task_error(result: "SimulationResult", *, ax: Any = None) -> "Figure":
    """Fig. 2: task-space error xi = h - hd (eq. 18) per axis against time, in mm."""
    with matplotlib.rc_context(_STYLE):
        figure, axes = _axes(ax, (6.0, 3.4))
        error_mm = 1e3 * result.task_error
        axes.plot(result.t, error_mm[:, 0], color="tab:blue", lw=1.0, label=r"$\xi_x$")
        axes.plot(result.t, error_mm[:, 1], color="tab:orange", lw=1.0, label=r"$\xi_y$")
        axes.set_xlabel("t (s)")
        axes.set_ylabel(r"task-space error $\xi = h - h_d$ (mm)")
        axes.set_title(f"Task-space tracking error{_suffix(result)}")
        axes.legend(loc="upper right")
        axes.set_xlim(result.t[0], result.t[-1])
    return figure


def plot_voltages(result: "SimulationResult", *, ax: Any = None) -> "Figure":
    """Fig. 3: armature voltages u1, u2 against time (held values: drawn as steps)."""
    with matplotlib.rc_context(_STYLE):
        figure, axes = _axes(ax, (6.0, 3.4))
        for joint, color in zip(range(result.u.shape[1]), ("tab:green", "tab:purple", "tab:brown", "tab:gray")):
            axes.step(result.t, result.u[:, joint], where="post", color=color, lw=1.0, label=f"$u_{joint + 1}$")
        axes.set_xlabel("t (s)")
        axes.set_ylabel("motor voltage (V)")
        axes.set_title(f"Motor voltages{_suffix(result)}")
        axes.legend(loc="upper right")
        axes.set_xlim(result.t[0], result.t[-1])
    return figure


def _suffix(result: "SimulationResult") -> str:
    return f" ({result.name})" if result.name else ""


PAPER_FIGURES = ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png")


def save_paper_figures(result: "SimulationResult", directory: str | Path) -> list[Path]:
    """Write Fig. 1-3 of the paper for ``result`` into ``directory``; returns the paths."""
    import matplotlib.pyplot as plt

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for file_name, plot in zip(PAPER_FIGURES, (plot_path, plot_task_error, plot_voltages)):
        figure = plot(result)
        target = out / file_name
        figure.savefig(target)
        plt.close(figure)
        written.append(target)
    return written
