"""The paper's circular path (eq. 40)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from edrm._validation import as_vector, require_finite, require_positive
from edrm.trajectories._base import Path


@dataclass(frozen=True, kw_only=True)
class CirclePath(Path):
    """``Vd(t) = center + radius (cos(w t + phase), sin(w t + phase))``.

    Parameters
    ----------
    center : array_like, shape (2,)
        Centre of the circle, m.
    radius : float
        Radius, m (> 0).
    angular_rate : float
        ``w``, rad/s (any sign: negative runs clockwise).
    phase : float
        Angle at ``t = 0``, rad.

    Notes
    -----
    The defaults are the paper's eq. (40): centre (0.35, 0.35) m, radius 0.15 m,
    w = pi rad/s (one turn in 2 s).
    """

    center: np.ndarray = (0.35, 0.35)  # type: ignore[assignment]
    radius: float = 0.15
    angular_rate: float = math.pi
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector("path.center", self.center, 2))
        object.__setattr__(self, "radius", require_positive("path.radius", self.radius))
        object.__setattr__(self, "angular_rate", require_finite("path.angular_rate", self.angular_rate))
        object.__setattr__(self, "phase", require_finite("path.phase", self.phase))

    @property
    def n_task(self) -> int:
        return 2

    def position(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        return self.center + self.radius * np.array([math.cos(angle), math.sin(angle)])

    def velocity(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        return self.radius * self.angular_rate * np.array([-math.sin(angle), math.cos(angle)])

    def acceleration(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        return -self.radius * self.angular_rate**2 * np.array([math.cos(angle), math.sin(angle)])

    def positions(self, times: np.ndarray) -> np.ndarray:
        angle = self.angular_rate * np.asarray(times, dtype=float).ravel() + self.phase
        return self.center + self.radius * np.stack((np.cos(angle), np.sin(angle)), axis=-1)
