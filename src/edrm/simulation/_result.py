"""The logged outcome of a simulation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edrm.analysis._metrics import Metrics, compute_metrics
from edrm.errors import ConfigError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Column header of :meth:`SimulationResult.to_csv`.
TIMESERIES_HEADER: tuple[str, ...] = (
    "t_s", "h_x_m", "h_y_m", "hd_x_m", "hd_y_m", "Vd_x_m", "Vd_y_m",
    "u1_V", "u2_V", "q1_rad", "q2_rad", "qdot1_rad_s", "qdot2_rad_s",
)  # fmt: skip


@dataclass(frozen=True, kw_only=True, eq=False)
class SimulationResult:
    """Arrays logged at each control instant ``t_k = k / control_rate``, k = 0 .. N.

    Attributes
    ----------
    t : numpy.ndarray, shape (K,)
        Sample times, s.
    q, qd : numpy.ndarray, shape (K, n)
        Joint angles (rad) and speeds (rad/s).
    h, hd, path : numpy.ndarray, shape (K, m)
        Actual end-effector position ``h``, reference-model output ``hd`` (eq. 16) and desired
        path ``Vd`` (eq. 40), m.
    u : numpy.ndarray, shape (K, n)
        Armature voltages applied from ``t_k`` to ``t_(k+1)`` (after saturation), V.
    currents : numpy.ndarray, shape (K, n) or None
        Armature currents at ``t_k`` (A) when the plant has inductance; None otherwise.
    controller_state : numpy.ndarray, shape (K, n_states)
        The controller's internal states.
    name : str
        The scenario's name.
    voltage_limit : float or None
        The symmetric voltage limit the run clipped ``u`` to, V (``SimulationOptions.voltage_limit``);
        None for none. :meth:`metrics` counts the samples at it (``saturated_fraction``).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    h: np.ndarray
    hd: np.ndarray
    path: np.ndarray
    u: np.ndarray
    currents: np.ndarray | None
    controller_state: np.ndarray
    name: str = ""
    voltage_limit: float | None = None

    @property
    def task_error(self) -> np.ndarray:
        """``xi = h - hd`` (eq. 18), shape (K, m), m."""
        return self.h - self.hd

    def metrics(self) -> Metrics:
        """The run's :class:`~edrm.analysis.Metrics`."""
        return compute_metrics(
            t=self.t, h=self.h, hd=self.hd, path=self.path, u=self.u, voltage_limit=self.voltage_limit
        )

    def timeseries_columns(self) -> dict[str, np.ndarray]:
        """The columns of :data:`TIMESERIES_HEADER` (a two-joint, two-axis arm) by name."""
        if self.h.shape[1] != 2 or self.q.shape[1] != 2:
            raise ConfigError(
                f"result: {self.q.shape[1]} joints and {self.h.shape[1]} task axes are not allowed here; the CSV "
                "layout (TIMESERIES_HEADER) is defined for two joints and two task axes"
            )
        arrays = (self.t, self.h[:, 0], self.h[:, 1], self.hd[:, 0], self.hd[:, 1], self.path[:, 0], self.path[:, 1],
                  self.u[:, 0], self.u[:, 1], self.q[:, 0], self.q[:, 1], self.qd[:, 0], self.qd[:, 1])  # fmt: skip
        return dict(zip(TIMESERIES_HEADER, arrays, strict=True))

    def to_csv(self, path: Any) -> None:
        """Write one row per control sample with the header :data:`TIMESERIES_HEADER`."""
        table = np.column_stack(list(self.timeseries_columns().values()))
        np.savetxt(path, table, delimiter=",", header=",".join(TIMESERIES_HEADER), comments="", fmt="%.17g")

    # -- plotting: delegated so that matplotlib is only imported when a figure is asked for ----
    def plot_path(self, ax: Any = None) -> Figure:
        """Fig. 1: the x-y path (Vd, hd and h)."""
        from edrm.plotting import plot_path

        return plot_path(self, ax=ax)

    def plot_task_error(self, ax: Any = None) -> Figure:
        """Fig. 2: xi_x and xi_y against t."""
        from edrm.plotting import plot_task_error

        return plot_task_error(self, ax=ax)

    def plot_voltages(self, ax: Any = None) -> Figure:
        """Fig. 3: the motor voltages against t."""
        from edrm.plotting import plot_voltages

        return plot_voltages(self, ax=ax)
