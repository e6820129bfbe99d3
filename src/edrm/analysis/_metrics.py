"""Tracking and effort metrics of a simulated run."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np


@dataclass(frozen=True, kw_only=True)
class Metrics(Mapping):
    """Summary of one run, computed over the logged control samples.

    A named result that is also a read-only mapping: ``metrics.rms_task_error_m``,
    ``metrics["rms_task_error_m"]`` and ``dict(metrics)`` all work.

    Attributes
    ----------
    rms_task_error_m : float
        ``sqrt(mean_k ||h_k - hd_k||^2)``: Euclidean task-space error against the reference
        model's output, m.
    max_task_error_m : float
        ``max_k ||h_k - hd_k||``, m.
    rms_path_error_m, max_path_error_m : float
        The same against the path ``Vd``, m.
    max_abs_voltage_V : float
        Largest ``|u|`` over samples and motors, V.
    rms_voltage_V : float
        ``sqrt(mean over samples and motors of u^2)``, V.
    voltage_total_variation_V : float
        ``sum_k sum_j |u_j[k+1] - u_j[k]|``, V: a chattering measure.
    saturated_fraction : float
        Share of the logged samples at which any motor's applied voltage is at the voltage limit
        (``max_j |u_j[k]| >= voltage_limit``, i.e. clipped), in [0, 1]; 0 without a limit. With a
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
    max_abs_voltage_V: float
    rms_voltage_V: float
    voltage_total_variation_V: float
    saturated_fraction: float
    final_time_s: float
    steps: int

    def as_dict(self) -> dict[str, float | int]:
        """The metrics as a plain dict with exactly the attribute names as keys."""
        return asdict(self)

    def __getitem__(self, key: str) -> float | int:
        if key not in self.__dataclass_fields__:
            raise KeyError(f"{key!r} is not a metric; metrics: {', '.join(self.__dataclass_fields__)}")
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return (f.name for f in fields(self))

    def __len__(self) -> int:
        return len(self.__dataclass_fields__)


def compute_metrics(
    *, t: np.ndarray, h: np.ndarray, hd: np.ndarray, path: np.ndarray, u: np.ndarray, voltage_limit: float | None = None
) -> Metrics:
    """Metrics from logged arrays.

    Parameters
    ----------
    t : numpy.ndarray, shape (K,)
        Sample times, s.
    h, hd, path : numpy.ndarray, shape (K, m)
        Actual position, reference-model output and path, m.
    u : numpy.ndarray, shape (K, n)
        Voltages held from each sample to the next (after clipping), V.
    voltage_limit : float, optional
        The limit ``u`` was clipped to, V; None (default) for none (``saturated_fraction`` = 0).
    """
    if voltage_limit is None:
        saturated = 0.0
    else:  # clipping gives exactly +/- the limit, so ">=" counts the clipped samples
        saturated = np.count_nonzero(np.any(np.abs(u) >= voltage_limit, axis=1)) / t.size
    task_error = np.linalg.norm(h - hd, axis=1)
    path_error = np.linalg.norm(h - path, axis=1)
    return Metrics(
        rms_task_error_m=float(np.sqrt(np.mean(task_error**2))),
        max_task_error_m=float(np.max(task_error)),
        rms_path_error_m=float(np.sqrt(np.mean(path_error**2))),
        max_path_error_m=float(np.max(path_error)),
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
    "max_abs_voltage_V": ("max |u| (V)", 1.0),
    "rms_voltage_V": ("rms u (V)", 1.0),
    "voltage_total_variation_V": ("total variation of u (V)", 1.0),
    "saturated_fraction": ("samples at the voltage limit (%)", 100.0),
    "final_time_s": ("final time (s)", 1.0),
    "steps": ("control periods", 1.0),
}
