"""A user path given as Python functions."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from edrm.errors import ConfigError
from edrm.trajectories._base import Path

VectorFunction = Callable[[float], "np.typing.ArrayLike"]


@dataclass(frozen=True, kw_only=True)
class FunctionPath(Path):
    """A path from three user functions of time.

    Parameters
    ----------
    position, velocity, acceleration : callable
        ``f(t) -> array_like of shape (m,)`` giving ``Vd`` (m), ``Vd'`` (m/s), ``Vd''`` (m/s^2)
        at time ``t`` (s). They are checked once at ``t = 0`` for shape and finiteness.
    n_task : int
        ``m``, the number of task coordinates (2 for the planar arm).

    Examples
    --------
    >>> import numpy as np
    >>> line = FunctionPath(position=lambda t: np.array([0.4 + 0.01 * t, 0.3]),
    ...                     velocity=lambda t: np.array([0.01, 0.0]),
    ...                     acceleration=lambda t: np.zeros(2))
    >>> line.position(2.0), line.velocity(2.0)
    (array([0.42, 0.3 ]), array([0.01, 0.  ]))
    """

    position_function: VectorFunction
    velocity_function: VectorFunction
    acceleration_function: VectorFunction
    dimension: int = 2

    def __init__(
        self,
        *,
        position: VectorFunction,
        velocity: VectorFunction,
        acceleration: VectorFunction,
        n_task: int = 2,
    ) -> None:
        object.__setattr__(self, "position_function", position)
        object.__setattr__(self, "velocity_function", velocity)
        object.__setattr__(self, "acceleration_function", acceleration)
        object.__setattr__(self, "dimension", int(n_task))
        for name in ("position", "velocity", "acceleration"):
            getattr(self, name)(0.0)

    @property
    def n_task(self) -> int:
        return self.dimension

    def _call(self, name: str, function: VectorFunction, t: float) -> np.ndarray:
        value = np.asarray(function(t), dtype=float)
        if value.shape != (self.dimension,):
            raise ConfigError(
                f"path.{name}: returned shape {value.shape} at t = {t}; shape ({self.dimension},) is required"
            )
        if not np.all(np.isfinite(value)):
            raise ConfigError(f"path.{name}: returned {value} at t = {t}; finite values are required")
        return value

    def position(self, t: float) -> np.ndarray:
        return self._call("position", self.position_function, t)

    def velocity(self, t: float) -> np.ndarray:
        return self._call("velocity", self.velocity_function, t)

    def acceleration(self, t: float) -> np.ndarray:
        return self._call("acceleration", self.acceleration_function, t)
