"""External load torques ``T_l(t)`` at the joints (folded into Cbar in the paper's eq. 5)."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from edrm._validation import as_vector, require_finite, require_non_negative


class LoadTorque(ABC):
    """An external joint torque, a known function of time, that opposes the motors.

    Contract: :meth:`torque` takes the time in s and returns a new array of shape ``(n,)`` in
    N m, entering the arm's equation as ``D q'' + C q' + g + F + T_l = tau_l``.
    """

    @abstractmethod
    def torque(self, t: float) -> np.ndarray:
        """Load torque at time ``t`` (s), shape ``(n,)``, N m."""

    @property
    def is_zero(self) -> bool:
        """True when the torque is identically zero."""
        return False


@dataclass(frozen=True, kw_only=True)
class NoLoad(LoadTorque):
    """No external load (the default)."""

    n_joints: int = 2

    def torque(self, t: float) -> np.ndarray:
        return np.zeros(self.n_joints)

    @property
    def is_zero(self) -> bool:
        return True


@dataclass(frozen=True, kw_only=True)
class StepLoad(LoadTorque):
    """``T_l(t) = level`` for ``t >= start_time`` and zero before.

    Parameters
    ----------
    level : array_like, shape (n,)
        Step height per joint, N m.
    start_time : float
        Time of the step, s (>= 0; 0 gives a constant load).
    """

    level: np.ndarray
    start_time: float = 0.0

    def __post_init__(self) -> None:
        n = np.size(self.level)
        object.__setattr__(self, "level", as_vector("load.level", self.level, n))
        object.__setattr__(self, "start_time", require_non_negative("load.start_time", self.start_time))

    def torque(self, t: float) -> np.ndarray:
        return self.level.copy() if t >= self.start_time else np.zeros(self.level.size)


@dataclass(frozen=True, kw_only=True)
class SinusoidalLoad(LoadTorque):
    """``T_l(t) = amplitude * sin(2 pi frequency t + phase)``.

    Parameters
    ----------
    amplitude : array_like, shape (n,)
        Amplitude per joint, N m.
    frequency : float
        Frequency, Hz (>= 0).
    phase : float
        Phase, rad.
    """

    amplitude: np.ndarray
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        n = np.size(self.amplitude)
        object.__setattr__(self, "amplitude", as_vector("load.amplitude", self.amplitude, n))
        object.__setattr__(self, "frequency", require_non_negative("load.frequency", self.frequency))
        object.__setattr__(self, "phase", require_finite("load.phase", self.phase))

    def torque(self, t: float) -> np.ndarray:
        return self.amplitude * math.sin(2.0 * math.pi * self.frequency * t + self.phase)
