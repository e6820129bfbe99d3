"""The logged outcome of a simulation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from edrm.analysis._metrics import Metrics, compute_metrics
from edrm.errors import ConfigError

#: Column header of :meth:`SimulationResult.to_csv` for the paper's arm: two joints, task axes x and y, no
#: currents (``timeseries_header(("x", "y"), 2, False)``).
TIMESERIES_HEADER: tuple[str, ...] = (
    "t_s", "h_x_m", "h_y_m", "hd_x_m", "hd_y_m", "Vd_x_m", "Vd_y_m",
    "u1_V", "u2_V", "q1_rad", "q2_rad", "qdot1_rad_s", "qdot2_rad_s",
)  # fmt: skip


def timeseries_header(task_axes: Sequence[str], n_joints: int, with_currents: bool) -> tuple[str, ...]:
    """Column header of :meth:`SimulationResult.to_csv` for any arm.

    Parameters
    ----------
    task_axes : sequence of str
        Name of each task coordinate, e.g. ``("x", "y")``, ``("x", "z")``, ``("x", "y", "z")`` or, for a pose
        task, ``("x", "y", "z", "rx", "ry", "rz")``: a name starting with ``"r"`` is an orientation coordinate.
    n_joints : int
        Number of joints ``n``.
    with_currents : bool
        Whether the armature currents are logged (a plant with inductance).

    Returns
    -------
    tuple of str
        ``t_s``; ``h_<axis>_<unit>``, ``hd_<axis>_<unit>`` and ``Vd_<axis>_<unit>`` for each task axis (unit
        ``m``, or ``rad`` for an orientation coordinate: ``h_rx_rad``); ``u1_V ... un_V``, ``q1_rad ... qn_rad``
        and ``qdot1_rad_s ... qdotn_rad_s``; then ``i1_A ... in_A`` with currents. For two joints, axes x and y
        and no currents this is :data:`TIMESERIES_HEADER`.

    Examples
    --------
    >>> timeseries_header(("x", "z"), 2, True)[:7]
    ('t_s', 'h_x_m', 'h_z_m', 'hd_x_m', 'hd_z_m', 'Vd_x_m', 'Vd_z_m')
    >>> timeseries_header(("x", "y", "z", "rx", "ry", "rz"), 6, False)[4:7]
    ('h_rx_rad', 'h_ry_rad', 'h_rz_rad')
    """
    axes = tuple(task_axes)
    joints = range(1, int(n_joints) + 1)
    header = ["t_s"]
    for prefix in ("h", "hd", "Vd"):
        header += [f"{prefix}_{axis}_{'rad' if axis.startswith('r') else 'm'}" for axis in axes]
    header += [f"u{j}_V" for j in joints] + [f"q{j}_rad" for j in joints] + [f"qdot{j}_rad_s" for j in joints]
    if with_currents:
        header += [f"i{j}_A" for j in joints]
    return tuple(header)


def _names(field: str, value: Any, count: int, what: str) -> tuple[str, ...]:
    """``value`` as a tuple of ``count`` distinct, non-empty names without commas or white space."""
    if isinstance(value, str):
        raise ConfigError(f"result.{field}: {value!r} is one string; a sequence of {count} names ({what}) is required")
    names = tuple(value)
    if len(names) != count:
        raise ConfigError(f"result.{field}: {len(names)} names {names!r} for {count} {what}; give one name per column")
    for name in names:
        if not isinstance(name, str) or not name or any(c == "," or c.isspace() for c in name):
            raise ConfigError(
                f"result.{field}: {name!r} is not allowed; names are non-empty strings without commas or spaces"
            )
    if len(set(names)) != len(names):
        raise ConfigError(f"result.{field}: {names!r} repeats a name; the names must differ")
    return names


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
        Actual task coordinates ``h``, reference-model output ``hd`` (eq. 16) and desired path ``Vd``
        (eq. 40): the end-effector position, m; a pose task adds the orientation coordinate
        ``phi = log(R_ref^T R)``, rad (columns ``rx``, ``ry``, ``rz`` after the position ones).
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
    task_axes : tuple of str
        Name of each task coordinate (the columns of ``h``, ``hd`` and ``path``), e.g. ``("x", "y")``,
        ``("x", "z")``, ``("x", "y", "z")`` or ``("x", "y", "z", "rx", "ry", "rz")`` (a pose task: names
        starting with ``"r"`` are the orientation coordinates); the simulator sets it from
        ``RigidArm.task_axis_names``. It names the CSV columns and the figures' axes, and splits the metrics
        into position and orientation errors.
    joint_names : tuple of str or None
        Names of the joints (the columns of ``q``, ``qd``, ``u``), for the figures' legends; None: q1 ... qn.
    at_limit : numpy.ndarray of bool, shape (K,), or None
        With a drive current limit (``motors.current_limit``): which samples had a joint at the voltage or the
        current limit (``ElectricallyDrivenArm.at_drive_limit``), which ``saturated_fraction`` then counts;
        None otherwise (the samples at ``voltage_limit`` are counted from ``u``).

    Raises
    ------
    ConfigError
        If ``h``, ``hd`` and ``path`` (or ``q``, ``qd``, ``u`` and ``currents``) differ in their number of
        columns, or ``task_axes`` (``joint_names``, when given) does not name each of them once.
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
    task_axes: tuple[str, ...] = ("x", "y")
    joint_names: tuple[str, ...] | None = None
    at_limit: np.ndarray | None = None

    def __post_init__(self) -> None:
        task = {name: _columns(name, getattr(self, name)) for name in ("h", "hd", "path")}
        if len(set(task.values())) > 1:
            raise ConfigError(f"result: h, hd and path have {task} columns; they must have the same number")
        object.__setattr__(self, "task_axes", _names("task_axes", self.task_axes, task["h"] or 0, "task coordinates"))
        joints = {name: _columns(name, getattr(self, name)) for name in ("q", "qd", "u", "currents")}
        counts = {value for value in joints.values() if value is not None}
        if len(counts) > 1:
            shown = {name: value for name, value in joints.items() if value is not None}
            raise ConfigError(f"result: q, qd, u and currents have {shown} columns; they must have the same number")
        if self.joint_names is not None:
            object.__setattr__(self, "joint_names", _names("joint_names", self.joint_names, joints["q"] or 0, "joints"))

    @property
    def task_error(self) -> np.ndarray:
        """``xi = h - hd`` (eq. 18), shape (K, m): m, and rad in a pose task's orientation columns."""
        return self.h - self.hd

    def metrics(self) -> Metrics:
        """The run's :class:`~edrm.analysis.Metrics` (task errors over the position coordinates of ``task_axes``)."""
        return compute_metrics(
            t=self.t, h=self.h, hd=self.hd, path=self.path, u=self.u, voltage_limit=self.voltage_limit,
            task_axes=self.task_axes, at_limit=self.at_limit,
        )  # fmt: skip

    def timeseries_columns(self) -> dict[str, np.ndarray]:
        """The CSV's columns by name, in the order of :func:`timeseries_header` (the header of ``to_csv``)."""
        n, m = self.q.shape[1], self.h.shape[1]
        arrays = [self.t]
        for values in (self.h, self.hd, self.path):
            arrays += [values[:, axis] for axis in range(m)]
        for values in (self.u, self.q, self.qd):
            arrays += [values[:, joint] for joint in range(n)]
        if self.currents is not None:
            arrays += [self.currents[:, joint] for joint in range(n)]
        header = timeseries_header(self.task_axes, n, self.currents is not None)
        return dict(zip(header, arrays, strict=True))

    def to_csv(self, path: Any) -> None:
        """Write one row per control sample, with the header :func:`timeseries_header` of this result.

        For the paper's arm (two joints, axes x and y, no inductance) the header is :data:`TIMESERIES_HEADER`;
        a plant with inductance adds the currents ``i1_A ... in_A`` at the end, a pose task the orientation
        columns ``h_rx_rad ...`` after the position ones.
        """
        columns = self.timeseries_columns()
        table = np.column_stack(list(columns.values()))
        np.savetxt(path, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")


def _columns(name: str, values: Any) -> int | None:
    """Number of columns of a logged (K, c) array; None for an absent one (``currents`` without inductance)."""
    if values is None:
        return None
    shape = np.shape(values)
    if len(shape) != 2:
        raise ConfigError(f"result.{name}: shape {shape}; a (samples, columns) array is required")
    return int(shape[1])
