"""The path contract: a desired task-space path ``Vd(t)`` with its derivatives."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Path(ABC):
    """A desired end-effector path ``Vd(t)`` (the input of the reference model, eq. 16).

    Contract: each method takes the time ``t`` in s (a float) and returns a new array of
    shape ``(m,)``: position in m, velocity in m/s, acceleration in m/s^2. Assumption 2 of
    the paper asks for a uniformly continuous path with bounded, uniformly continuous
    derivatives.
    """

    @property
    @abstractmethod
    def n_task(self) -> int:
        """Number of task coordinates ``m``."""

    @abstractmethod
    def position(self, t: float) -> np.ndarray:
        """``Vd(t)``, shape (m,), m."""

    @abstractmethod
    def velocity(self, t: float) -> np.ndarray:
        """``Vd'(t)``, shape (m,), m/s."""

    @abstractmethod
    def acceleration(self, t: float) -> np.ndarray:
        """``Vd''(t)``, shape (m,), m/s^2."""

    def positions(self, times: np.ndarray) -> np.ndarray:
        """``Vd`` at many times, shape ``(len(times), m)``; subclasses may vectorise this."""
        return np.array([self.position(float(t)) for t in np.asarray(times).ravel()]).reshape(-1, self.n_task)
