"""Tracking and effort metrics of a simulated run."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from edrm.errors import ConfigError

#: Task axes of a pose task's orientation coordinate ``phi = log(R_ref^T R)`` (rad), in this order.
ORIENTATION_AXES: tuple[str, ...] = ("rx", "ry", "rz")

#: The metrics only a pose task has (None in :class:`Metrics` otherwise).
ORIENTATION_METRIC_KEYS: tuple[str, ...] = ("rms_orientation_error_rad", "max_orientation_error_rad")


def task_columns(task_axes: Sequence[str] | None, count: int | None = None) -> tuple[list[int], list[int]]:
    """The columns of ``h`` that hold positions and those that hold the orientation coordinate.

    Parameters
    ----------
    task_axes : sequence of str or None
        Names of the task coordinates, e.g. ``("x", "y")`` or ``("x", "y", "z", "rx", "ry", "rz")``. A name
        starting with ``"r"`` is an orientation coordinate (rad), any other a position (m). None: ``count``
        columns, every one a position.
    count : int, optional
        The number of columns; given, ``task_axes`` must name each one once.

    Returns
    -------
    tuple of two lists of int
        The position columns and the orientation columns (empty but for a pose task, where they are the
        columns of ``rx``, ``ry`` and ``rz`` in that order).

    Raises
    ------
    ConfigError
        If ``task_axes`` and ``count`` disagree, or the orientation axes are other than ``rx, ry, rz`` in order.

    Examples
    --------
    >>> task_columns(("x", "y", "z", "rx", "ry", "rz"))
    ([0, 1, 2], [3, 4, 5])
    """
    if task_axes is None:
        return list(range(count or 0)), []
    names = tuple(task_axes)
    if count is not None and len(names) != count:
        raise ConfigError(f"task_axes: {names!r} names {len(names)} coordinates; h has {count} columns")
    position = [i for i, name in enumerate(names) if not name.startswith("r")]
    orientation = [i for i, name in enumerate(names) if name.startswith("r")]
    if orientation and tuple(names[i] for i in orientation) != ORIENTATION_AXES:
        raise ConfigError(
            f"task_axes: {names!r}; the orientation coordinates of a pose task are {ORIENTATION_AXES!r}, in this order"
        )
    return position, orientation


def is_pose(task_axes: Sequence[str] | None) -> bool:
    """Whether task coordinates named ``task_axes`` include an orientation (a pose task); False for None."""
    return task_axes is not None and any(name.startswith("r") for name in task_axes)


def metric_keys(task_axes: Sequence[str] | None = None) -> tuple[str, ...]:
    """The keys of :meth:`Metrics.as_dict` (and ``metrics.json``) for a run with these task axes.

    :data:`METRIC_KEYS` for a pose task; without :data:`ORIENTATION_METRIC_KEYS` otherwise (None: not a pose).
    """
    if is_pose(task_axes):
        return METRIC_KEYS
    return tuple(key for key in METRIC_KEYS if key not in ORIENTATION_METRIC_KEYS)


def shown_metric_keys(rows: Iterable[Mapping[str, Any] | None]) -> tuple[str, ...]:
    """The metric keys a table of these rows (metrics, or None for a run without any) shows, in METRIC_KEYS order.

    The orientation errors only when a row has a value of them: a table of runs without orientation (the
    paper's) keeps its columns, and in one that has them a row without a value gets an empty cell.
    """
    present = {key for row in rows if row is not None for key in ORIENTATION_METRIC_KEYS if row.get(key) is not None}
    return tuple(key for key in METRIC_KEYS if key not in ORIENTATION_METRIC_KEYS or key in present)


def orientation_error_angles(h_rot: np.ndarray, hd_rot: np.ndarray) -> np.ndarray:
    """The angle of ``R_d^T R`` at each sample, rad, in [0, pi]: how far the orientation is from the desired one.

    Parameters
    ----------
    h_rot, hd_rot : numpy.ndarray, shape (K, 3)
        The orientation coordinates ``phi = log(R_ref^T R)`` of the tip and ``phi_d`` of the desired output
        (rad); ``R = R_ref exp([phi])``, so ``R_d^T R = exp([phi_d])^T exp([phi])`` and ``R_ref`` cancels.

    Returns
    -------
    numpy.ndarray, shape (K,)
        ``rotation_angle(exp_so3(phi_d).T @ exp_so3(phi))`` per sample (``edrm._rotations``), from
        ``atan2(|axis part|, (trace - 1) / 2)``, so accurate near 0 and pi.
    """
    from scipy.spatial.transform import Rotation

    h_rot, hd_rot = np.atleast_2d(np.asarray(h_rot, dtype=float)), np.atleast_2d(np.asarray(hd_rot, dtype=float))
    if h_rot.shape[0] == 0:
        return np.zeros(0)
    actual = np.asarray(Rotation.from_rotvec(h_rot).as_matrix()).reshape(-1, 3, 3)
    desired = np.asarray(Rotation.from_rotvec(hd_rot).as_matrix()).reshape(-1, 3, 3)
    relative = np.einsum("kji,kjl->kil", desired, actual)  # R_d^T R
    cosine = 0.5 * (np.trace(relative, axis1=1, axis2=2) - 1.0)
    axis = np.stack([relative[:, 2, 1] - relative[:, 1, 2], relative[:, 0, 2] - relative[:, 2, 0],
                     relative[:, 1, 0] - relative[:, 0, 1]], axis=1)  # fmt: skip
    return np.arctan2(0.5 * np.linalg.norm(axis, axis=1), cosine)


@dataclass(frozen=True, kw_only=True)
class Metrics(Mapping):
    """Summary of one run, computed over the logged control samples.

    A named result that is also a read-only mapping: ``metrics.rms_task_error_m``,
    ``metrics["rms_task_error_m"]`` and ``dict(metrics)`` all work. The mapping holds the metrics the run
    has (:meth:`as_dict`): the orientation errors only for a pose task; indexing one a run lacks gives None.

    Attributes
    ----------
    rms_task_error_m : float
        ``sqrt(mean_k ||h_k - hd_k||^2)``: Euclidean task-space error against the reference
        model's output, m, over the position coordinates (all of them but for a pose task).
    max_task_error_m : float
        ``max_k ||h_k - hd_k||``, m, over the position coordinates.
    rms_path_error_m, max_path_error_m : float
        The same against the path ``Vd``, m.
    rms_orientation_error_rad, max_orientation_error_rad : float or None
        For a pose task: ``sqrt(mean_k angle_k^2)`` and ``max_k angle_k`` of the angle of ``R_d^T R``
        (:func:`orientation_error_angles`), rad; None for any other task (a NaN given here is stored as None:
        the Monte Carlo table's value for a task without orientation).
    max_abs_voltage_V : float
        Largest ``|u|`` over samples and motors, V.
    rms_voltage_V : float
        ``sqrt(mean over samples and motors of u^2)``, V.
    voltage_total_variation_V : float
        ``sum_k sum_j |u_j[k+1] - u_j[k]|``, V: a chattering measure.
    saturated_fraction : float
        Share of the logged samples at which any motor's applied voltage is at the voltage limit
        (``max_j |u_j[k]| >= voltage_limit``, i.e. clipped) or, with ``motors.current_limit``, at its drive's
        current limit, in [0, 1]; 0 without a limit. With a
        computation delay the logged ``u`` is the applied one, so the count is of applied voltages.
    final_time_s : float
        Time of the last sample, s.
    steps : int
        Number of control periods simulated.
    """

    rms_task_error_m: float
    max_task_error_m: float
    rms_path_error_m: float
    max_path_error_m: float
    rms_orientation_error_rad: float | None = None
    max_orientation_error_rad: float | None = None
    max_abs_voltage_V: float
    rms_voltage_V: float
    voltage_total_variation_V: float
    saturated_fraction: float
    final_time_s: float
    steps: int

    def __post_init__(self) -> None:
        for key in ORIENTATION_METRIC_KEYS:
            value = getattr(self, key)
            if value is not None and math.isnan(value):
                object.__setattr__(self, key, None)

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict, keyed by the attribute names: the orientation errors only for a pose task."""
        return {name: getattr(self, name) for name in self}

    def __getitem__(self, key: str) -> Any:
        if key not in self.__dataclass_fields__:
            raise KeyError(f"{key!r} is not a metric; metrics: {', '.join(self.__dataclass_fields__)}")
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return (
            f.name for f in fields(self) if getattr(self, f.name) is not None or f.name not in ORIENTATION_METRIC_KEYS
        )

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __contains__(self, key: object) -> bool:
        return any(key == name for name in self)


def compute_metrics(
    *,
    t: np.ndarray,
    h: np.ndarray,
    hd: np.ndarray,
    path: np.ndarray,
    u: np.ndarray,
    voltage_limit: float | None = None,
    task_axes: Sequence[str] | None = None,
    at_limit: np.ndarray | None = None,
) -> Metrics:
    """Metrics from logged arrays.

    Parameters
    ----------
    t : numpy.ndarray, shape (K,)
        Sample times, s.
    h, hd, path : numpy.ndarray, shape (K, m)
        Actual task coordinates, reference-model output and path: positions in m, a pose task's orientation
        coordinates in rad.
    u : numpy.ndarray, shape (K, n)
        Voltages held from each sample to the next (after clipping), V.
    voltage_limit : float, optional
        The limit ``u`` was clipped to, V; None (default) for none (``saturated_fraction`` = 0).
    task_axes : sequence of str, optional
        Names of the m task coordinates (``SimulationResult.task_axes``), e.g. ``("x", "y")`` or
        ``("x", "y", "z", "rx", "ry", "rz")``: the task and path errors are over the position coordinates
        (names not starting with ``"r"``), the orientation errors over ``rx, ry, rz`` (:func:`task_columns`).
        None (default): every column is a position, as for the paper's ``("x", "y")``.
    at_limit : numpy.ndarray of bool, shape (K,), optional
        Which samples were at a limit (with a drive current limit: the voltage or the current limit); when given,
        ``saturated_fraction`` is their share instead of the samples at ``voltage_limit``.

    Raises
    ------
    ConfigError
        If ``task_axes`` does not name the m columns, or names orientation axes other than ``rx, ry, rz``.
    """
    h, hd, path = np.asarray(h), np.asarray(hd), np.asarray(path)
    position, orientation = task_columns(task_axes, h.shape[1])
    saturated: float
    if at_limit is not None:
        saturated = float(np.count_nonzero(at_limit) / t.size)
    elif voltage_limit is None:
        saturated = 0.0
    else:  # clipping gives exactly +/- the limit, so ">=" counts the clipped samples
        saturated = np.count_nonzero(np.any(np.abs(u) >= voltage_limit, axis=1)) / t.size
    rms_angle = max_angle = None
    if orientation:
        angle = orientation_error_angles(h[:, orientation], hd[:, orientation])
        rms_angle, max_angle = float(np.sqrt(np.mean(angle**2))), float(np.max(angle))
        h, hd, path = h[:, position], hd[:, position], path[:, position]
    task_error = np.linalg.norm(h - hd, axis=1)
    path_error = np.linalg.norm(h - path, axis=1)
    return Metrics(
        rms_task_error_m=float(np.sqrt(np.mean(task_error**2))),
        max_task_error_m=float(np.max(task_error)),
        rms_path_error_m=float(np.sqrt(np.mean(path_error**2))),
        max_path_error_m=float(np.max(path_error)),
        rms_orientation_error_rad=rms_angle,
        max_orientation_error_rad=max_angle,
        max_abs_voltage_V=float(np.max(np.abs(u))),
        rms_voltage_V=float(np.sqrt(np.mean(u**2))),
        voltage_total_variation_V=float(np.sum(np.abs(np.diff(u, axis=0)))),
        saturated_fraction=float(saturated),
        final_time_s=float(t[-1]),
        steps=int(t.size - 1),
    )


METRIC_KEYS: tuple[str, ...] = tuple(Metrics.__dataclass_fields__)

#: How tables and figures head each metric: (label with its display unit, scale from the SI value).
METRIC_LABELS: dict[str, tuple[str, float]] = {
    "rms_task_error_m": ("rms task error (mm)", 1e3),
    "max_task_error_m": ("max task error (mm)", 1e3),
    "rms_path_error_m": ("rms path error (mm)", 1e3),
    "max_path_error_m": ("max path error (mm)", 1e3),
    "rms_orientation_error_rad": ("rms orientation error (mrad)", 1e3),
    "max_orientation_error_rad": ("max orientation error (mrad)", 1e3),
    "max_abs_voltage_V": ("max |u| (V)", 1.0),
    "rms_voltage_V": ("rms u (V)", 1.0),
    "voltage_total_variation_V": ("total variation of u (V)", 1.0),
    "saturated_fraction": ("samples at a limit (%)", 100.0),  # the voltage or a drive current limit
    "final_time_s": ("final time (s)", 1.0),
    "steps": ("control periods", 1.0),
}
