"""A fixed set point (regulation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edrm._validation import as_vector
from edrm.trajectories._base import Path


@dataclass(frozen=True, kw_only=True)
class PointPath(Path):
    """``Vd(t) = target`` for all t: a set-point regulation task.

    Parameters
    ----------
    target : array_like, shape (m,)
        The set point, m.
    """

    target: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", as_vector("path.target", self.target, np.size(self.target)))

    @property
    def n_task(self) -> int:
        return int(self.target.size)

    def position(self, t: float) -> np.ndarray:
        return self.target.copy()

    def velocity(self, t: float) -> np.ndarray:
        return np.zeros(self.target.size)

    def acceleration(self, t: float) -> np.ndarray:
        return np.zeros(self.target.size)

    def positions(self, times: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.target, (np.size(times), self.target.size)).copy()
