"""The paper's circular path (eq. 40), in a plane of the task space or in a plane of 3D space."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from edrm._validation import as_vector, require_finite, require_positive
from edrm.errors import ConfigError
from edrm.trajectories._base import Path

#: The default ``normal``: the circle lies in a plane parallel to world x-y.
_UP = (0.0, 0.0, 1.0)
#: A normal whose projection removes all but this much of world x counts as parallel to x (e1 is then from y).
_PARALLEL = 1e-9


@dataclass(frozen=True, kw_only=True)
class CirclePath(Path):
    """A circle at constant angular rate: the paper's eq. (40), or a circle in any plane of 3D space.

    With a centre of two coordinates (a planar task)::

        Vd(t) = center + radius (cos(a), sin(a)),    a = w t + phase

    With a centre of three coordinates (a position task) the circle lies in the plane through ``center``
    perpendicular to ``normal``::

        Vd(t) = center + radius (cos(a) e1 + sin(a) e2),    a = w t + phase

    where ``e1`` is world x projected onto the plane and normalised (world y instead when ``normal`` is
    parallel to x) and ``e2 = normal x e1``. The circle runs counter-clockwise seen from the side
    ``normal`` points to, and starts (a = 0) at ``center + radius e1``: with the default normal +z, seen from
    above, starting at ``center + radius x``, as the planar circle does in the x-y plane.

    Parameters
    ----------
    center : array_like, shape (2,) or (3,)
        Centre of the circle, m; its length is the number of task coordinates ``m``.
    radius : float
        Radius, m (> 0).
    angular_rate : float
        ``w``, rad/s (any sign: negative runs clockwise).
    phase : float
        Angle at ``t = 0``, rad.
    normal : array_like, shape (3,)
        Normal of the circle's plane (any length > 0; stored normalised), for a 3D centre. A planar circle
        takes only the default (0, 0, 1): it lies in the task plane.

    Raises
    ------
    ConfigError
        For a centre of another length, a non-positive radius, non-finite values, a zero normal, or a
        normal other than the default with a 2D centre (each naming its ``path.`` key).

    Notes
    -----
    The defaults are the paper's eq. (40): centre (0.35, 0.35) m, radius 0.15 m,
    w = pi rad/s (one turn in 2 s).

    Examples
    --------
    >>> circle = CirclePath(center=(0.4, 0.0, 0.3), radius=0.1, normal=(1.0, 0.0, 0.0))  # in a y-z plane
    >>> circle.plane_basis[0], circle.plane_basis[1]
    (array([0., 1., 0.]), array([0., 0., 1.]))
    """

    center: np.ndarray = (0.35, 0.35)  # type: ignore[assignment]
    radius: float = 0.15
    angular_rate: float = math.pi
    phase: float = 0.0
    normal: np.ndarray = _UP  # type: ignore[assignment]
    _basis: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            shape: tuple[int, ...] | None = np.shape(self.center)
        except ValueError:  # ragged: as_vector says so
            shape = None
        if shape is not None and shape not in ((), (2,), (3,)):
            raise ConfigError(
                f"path.center: {self.center!r} has shape {shape}; 2 values (a planar task) or 3 (a position task) "
                "are required"
            )
        center = as_vector("path.center", self.center, 3 if shape == (3,) else 2)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", require_positive("path.radius", self.radius))
        object.__setattr__(self, "angular_rate", require_finite("path.angular_rate", self.angular_rate))
        object.__setattr__(self, "phase", require_finite("path.phase", self.phase))
        given = as_vector("path.normal", self.normal, 3)
        length = float(np.linalg.norm(given))
        if not (length > 0.0 and math.isfinite(length)):
            raise ConfigError(f"path.normal: {_plain(given)} is not allowed; a non-zero vector is required")
        normal = given / length
        if center.size == 2:
            if not np.array_equal(normal, _UP):
                raise ConfigError(
                    f"path.normal: {_plain(given)} is not allowed with a centre of two coordinates (a planar task: "
                    "the circle lies in the task plane); give a centre of three coordinates, or leave the normal "
                    "out (a negative path.angular_rate runs the circle the other way)"
                )
            basis = np.eye(2)
        else:
            basis = _plane_basis(normal)
        normal.setflags(write=False)
        basis.setflags(write=False)
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "_basis", basis)

    @property
    def n_task(self) -> int:
        return int(self.center.size)

    @property
    def plane_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """``(e1, e2)``: the circle's in-plane unit vectors, shape (m,) each (the task axes for a 2D centre)."""
        return self._basis[0].copy(), self._basis[1].copy()

    def position(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        if self.center.size == 2:
            return self.center + self.radius * np.array([math.cos(angle), math.sin(angle)])
        return self.center + self.radius * (math.cos(angle) * self._basis[0] + math.sin(angle) * self._basis[1])

    def velocity(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        if self.center.size == 2:
            return self.radius * self.angular_rate * np.array([-math.sin(angle), math.cos(angle)])
        return self.radius * self.angular_rate * (-math.sin(angle) * self._basis[0] + math.cos(angle) * self._basis[1])

    def acceleration(self, t: float) -> np.ndarray:
        angle = self.angular_rate * t + self.phase
        if self.center.size == 2:
            return -self.radius * self.angular_rate**2 * np.array([math.cos(angle), math.sin(angle)])
        return (
            -self.radius * self.angular_rate**2 * (math.cos(angle) * self._basis[0] + math.sin(angle) * self._basis[1])
        )

    def positions(self, times: np.ndarray) -> np.ndarray:
        angle = self.angular_rate * np.asarray(times, dtype=float).ravel() + self.phase
        if self.center.size == 2:
            return self.center + self.radius * np.stack((np.cos(angle), np.sin(angle)), axis=-1)
        return self.center + self.radius * (
            np.cos(angle)[:, None] * self._basis[0] + np.sin(angle)[:, None] * self._basis[1]
        )


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """``[e1, e2]`` (rows) of the plane perpendicular to the unit ``normal``: see :class:`CirclePath`."""
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        projected = axis - float(axis @ normal) * normal
        length = float(np.linalg.norm(projected))
        if length > _PARALLEL:
            e1 = projected / length
            return np.stack((e1, np.cross(normal, e1)))
    raise AssertionError("unreachable: a unit normal cannot be parallel to both x and y")  # pragma: no cover


def _plain(vector: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in vector) + "]"
