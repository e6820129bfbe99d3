"""Plain-language warnings for a run that completed but whose numbers are likely useless."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = [
    "LOST_PATH_ABSOLUTE_M",
    "LOST_PATH_FRACTION",
    "SATURATION_WARNING_FRACTION",
    "lost_path_threshold_m",
    "result_warnings",
]

#: Share of logged samples with a motor at the voltage limit from which a run is reported as saturated.
#: Brief clipping during the start-up transient is normal; 5 % of a run at the limit means the loop spent a
#: real part of the horizon open (no anti-windup), so its error figures describe the limit, not the design.
SATURATION_WARNING_FRACTION = 0.05

#: Task-space error ``max ||h - h_d||`` (m, over the position coordinates) beyond which the arm has lost its
#: reference, whatever the path.
LOST_PATH_ABSOLUTE_M = 0.05

#: ... or beyond this fraction of the path's size (a circle's diameter), where that is smaller.
LOST_PATH_FRACTION = 0.1


def _path_size_m(scenario: Any) -> float | None:
    """The size of the scenario's path (a circle's diameter), m; None for a set point or an unknown path."""
    path = getattr(scenario, "path", None)
    if path is not None and getattr(path, "kind", None) == "circle":
        return 2.0 * float(path.radius)
    return None


def lost_path_threshold_m(scenario: Any) -> float:
    """The ``max ||h - h_d||`` (m) above which :func:`result_warnings` says the arm lost its reference.

    ``min(LOST_PATH_ABSOLUTE_M, LOST_PATH_FRACTION * size)`` for a circle (size: its diameter), else
    ``LOST_PATH_ABSOLUTE_M``. For the ``paper`` preset (0.3 m circle): 0.03 m, a hundred times the
    proposed controller's start-up peak (0.28 mm) and fifteen times the ablation's (1.9 mm).
    """
    size = _path_size_m(scenario)
    return LOST_PATH_ABSOLUTE_M if size is None else min(LOST_PATH_ABSOLUTE_M, LOST_PATH_FRACTION * size)


def result_warnings(metrics: Mapping[str, Any], scenario: Any = None) -> list[str]:
    """Why a completed run's results are likely useless, as sentences; empty when nothing is wrong.

    Two checks, on the metrics alone (so that a single run, a comparison and a Monte Carlo trial are
    judged alike):

    - saturation: ``saturated_fraction >= SATURATION_WARNING_FRACTION`` (the voltages were at
      ``simulation.voltage_limit`` on that share of the logged samples);
    - a lost reference: ``max_task_error_m`` above :func:`lost_path_threshold_m`. The error against the
      reference-model output h_d (eq. 16, 18) is used rather than the error against the path V_d because
      h_d starts at h(0): a set point far from the start gives a large path error at t = 0 without the arm
      having lost anything, while ``||h - h_d||`` grows only when tracking is lost. It is over the position
      coordinates only (a length; a pose task's orientation error, in rad, is not judged), as
      ``max_task_error_m`` is.

    Parameters
    ----------
    metrics : mapping
        A run's metrics (:class:`~edrm.analysis.Metrics` or its ``as_dict()``). A missing or non-finite
        value is not judged.
    scenario : Scenario, optional
        The scenario that ran: its path sets the lost-reference threshold and its voltage limit is quoted.

    Returns
    -------
    list of str
        One sentence per finding, e.g. ``"the voltages were at the limit (simulation.voltage_limit = 1 V)
        on 99 % of samples"``.
    """
    found = []
    saturated = _finite(metrics, "saturated_fraction")
    if saturated is not None and saturated >= SATURATION_WARNING_FRACTION:
        limit = getattr(getattr(scenario, "simulation", None), "voltage_limit", None)
        current = getattr(getattr(scenario, "motors", None), "current_limit", None)
        limits = [f"simulation.voltage_limit = {limit:g} V"] if limit is not None else []
        if current is not None:
            limits.append(f"motors.current_limit = {current!r} A")
        where = f" ({', '.join(limits)})" if limits else ""
        noun = "a limit" if current is not None else "the limit"
        found.append(f"the voltages were at {noun}{where} on {_percent(saturated)} of samples")
    error = _finite(metrics, "max_task_error_m")
    threshold = lost_path_threshold_m(scenario)
    if error is not None and error > threshold:
        size = _path_size_m(scenario)
        basis = (
            f"{100 * LOST_PATH_FRACTION:g} % of the path's {size:g} m diameter"
            if size is not None and threshold < LOST_PATH_ABSOLUTE_M
            else "the absolute threshold"
        )
        pose = _finite(metrics, "max_orientation_error_rad") is not None  # the position part of a pose task
        found.append(
            f"the arm lost its reference: max ||h - h_d||{' (position)' if pose else ''} = {_length(error)} exceeds "
            f"{_length(threshold)} ({basis})"
        )
    return found


def _finite(metrics: Mapping[str, Any], key: str) -> float | None:
    try:
        value = float(metrics[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _percent(fraction: float) -> str:
    percent = 100.0 * fraction
    return f"{percent:.0f} %" if percent >= 10 else f"{percent:.1f} %"


def _length(metres: float) -> str:
    return f"{metres:.3g} m" if metres >= 1.0 else f"{1e3 * metres:.3g} mm"
