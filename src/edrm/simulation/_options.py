"""Options of the sampled-data simulator."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from edrm._validation import require_positive
from edrm.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class SimulationOptions:
    """How a closed loop is simulated.

    Parameters
    ----------
    duration : float
        Horizon, s (> 0). The paper: 10 s.
    control_rate : float
        Controller sampling rate, Hz (> 0). Default 1 kHz.
    substeps : int
        Minimum number of RK4 steps per control period (>= 1). With armature inductance the
        simulator uses more where needed so that each step is at most half the fastest
        electrical time constant ``L / R`` (:meth:`integration_substeps`).
    control_mode : {"sampled", "continuous"}
        "sampled": zero-order hold on the voltages between control instants (a digital
        controller). "continuous": the controller is evaluated at every integrator stage and its
        states integrated beside the plant's, which approximates the paper's continuous analysis.
    voltage_limit : float or None
        Symmetric armature-voltage limit, V (> 0), or None for no limit (the paper).
    max_joint_speed : float
        A joint speed above this (rad/s) stops the run as diverged (runaway).
    singularity_threshold : float
        The run stops when ``sigma_min(J) / sigma_max(J)`` falls below this (Assumption 1).
    """

    duration: float = 10.0
    control_rate: float = 1000.0
    substeps: int = 1
    control_mode: Literal["sampled", "continuous"] = "sampled"
    voltage_limit: float | None = None
    max_joint_speed: float = 100.0
    singularity_threshold: float = 1e-3

    def __post_init__(self) -> None:
        require_positive("simulation.duration", self.duration)
        require_positive("simulation.control_rate", self.control_rate)
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool) or self.substeps < 1:
            raise ConfigError(f"simulation.substeps: {self.substeps!r} is not allowed; an integer >= 1 is required")
        if self.control_mode not in ("sampled", "continuous"):
            raise ConfigError(
                f"simulation.control_mode: {self.control_mode!r} is not allowed; use 'sampled' or 'continuous'"
            )
        if self.voltage_limit is not None:
            require_positive("simulation.voltage_limit", self.voltage_limit)
        require_positive("simulation.max_joint_speed", self.max_joint_speed)
        threshold = require_positive("simulation.singularity_threshold", self.singularity_threshold)
        if threshold >= 1.0:
            raise ConfigError(f"simulation.singularity_threshold: {threshold!r} is not allowed; it must lie in (0, 1)")
        if self.control_periods < 1:
            raise ConfigError(
                f"simulation.duration: {self.duration!r} s is shorter than one control period ({self.period:.3g} s)"
            )

    @property
    def period(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate

    @property
    def control_periods(self) -> int:
        """Number of control periods in the horizon (the duration rounded to whole periods)."""
        return int(round(self.duration * self.control_rate))

    def integration_substeps(self, fastest_time_constant: float) -> int:
        """RK4 steps per control period for a plant whose fastest electrical time constant is given (s).

        ``0`` means no electrical dynamics (quasi-static model). Otherwise the step is kept at or
        below half the time constant, where RK4 is stable and accurate for the current transient.
        """
        if fastest_time_constant <= 0.0:
            return self.substeps
        return max(self.substeps, math.ceil(self.period / (0.5 * fastest_time_constant) - 1e-9))
