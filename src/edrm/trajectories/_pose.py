"""A pose path: a position path and an orientation that is fixed or turns at a constant rate about a fixed axis."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from edrm._rotations import (
    exp_so3,
    log_so3,
    require_rotation,
    right_jacobian_inverse,
    right_jacobian_inverse_rate,
)
from edrm._validation import as_vector, require_finite
from edrm.errors import ConfigError
from edrm.trajectories._base import Path


@dataclass(frozen=True, kw_only=True, eq=False)
class PosePath(Path):
    """``Vd(t) = [p(t), phi_d(t)]``: a position path and the orientation coordinate of a pose task (6 coordinates).

    The desired orientation turns at ``rate`` about the world axis ``axis`` from ``start``:
    ``R_d(t) = exp([axis] rate t) R_start`` (``rate = 0``: fixed). Its coordinate is the rotation vector
    relative to the task's reference orientation, ``phi_d(t) = log(R_ref^T R_d(t))`` (docs/design.md
    section 6), with the derivatives

        phi_d'  = J_r(phi_d)^-1 omega_b,          omega_b = R_d^T axis rate (constant: R_start^T axis rate)
        phi_d'' = (d/dt J_r(phi_d)^-1) omega_b.

    The coordinate is cut at an angle of pi: :meth:`max_angle` tells how far a run goes.

    Parameters
    ----------
    position_path : Path
        The position part ``p(t)`` (3 coordinates), m.
    start : array_like, shape (3, 3)
        ``R_d(0)``, a world-frame rotation matrix.
    axis : array_like, shape (3,)
        The world axis of the rotation (normalised; not used when ``rate`` is 0).
    rate : float
        rad/s.
    reference : array_like, shape (3, 3)
        ``R_ref`` of the task.
    """

    position_path: Path
    start: np.ndarray
    axis: np.ndarray = (0.0, 0.0, 1.0)  # type: ignore[assignment]
    rate: float = 0.0
    reference: np.ndarray = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # type: ignore[assignment]
    # derived in __post_init__: R_ref^T R_start and the body-frame angular velocity R_start^T axis rate (constant)
    _relative_start: np.ndarray = field(init=False, repr=False)
    _body_rate: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.position_path.n_task != 3:
            raise ConfigError(f"path: {self.position_path.n_task} coordinates; a pose task's position has 3 (x, y, z)")
        object.__setattr__(self, "start", require_rotation("orientation.start", self.start))
        object.__setattr__(self, "reference", require_rotation("task.reference_orientation", self.reference))
        object.__setattr__(self, "rate", require_finite("orientation.rate", self.rate))
        axis = as_vector("orientation.axis", self.axis, 3)
        length = float(np.linalg.norm(axis))
        if length == 0.0:
            raise ConfigError(f"orientation.axis: {axis.tolist()!r} is not allowed; a non-zero vector is required")
        object.__setattr__(self, "axis", axis / length)
        object.__setattr__(self, "_relative_start", self.reference.T @ self.start)
        object.__setattr__(self, "_body_rate", self.start.T @ self.axis * self.rate)

    @property
    def n_task(self) -> int:
        return 6

    def rotation(self, t: float) -> np.ndarray:
        """``R_d(t)``, shape (3, 3)."""
        return exp_so3(self.axis * (self.rate * t)) @ self.start

    def _phi(self, t: float) -> np.ndarray:
        # R_ref^T exp([a] w t) R_start = R_ref^T R_start exp([R_start^T a] w t)
        relative: np.ndarray = self._relative_start @ exp_so3(self._body_rate * t)
        return log_so3(relative)

    def position(self, t: float) -> np.ndarray:
        return np.concatenate((self.position_path.position(t), self._phi(t)))

    def velocity(self, t: float) -> np.ndarray:
        phi = self._phi(t)
        return np.concatenate((self.position_path.velocity(t), right_jacobian_inverse(phi) @ self._body_rate))

    def acceleration(self, t: float) -> np.ndarray:
        phi = self._phi(t)
        omega: np.ndarray = self._body_rate
        phi_rate = right_jacobian_inverse(phi) @ omega
        return np.concatenate((self.position_path.acceleration(t), right_jacobian_inverse_rate(phi, phi_rate) @ omega))

    def positions(self, times: np.ndarray) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        times = np.asarray(times, dtype=float).ravel()
        if self.rate == 0.0:  # a fixed orientation: one coordinate for every time
            fixed = np.broadcast_to(self._phi(0.0), (times.size, 3))
            return np.column_stack((self.position_path.positions(times), fixed))
        relative = Rotation.from_matrix(self._relative_start) * Rotation.from_rotvec(np.outer(times, self._body_rate))
        return np.column_stack((self.position_path.positions(times), relative.as_rotvec()))

    def max_angle(self, duration: float) -> tuple[float, float]:
        """``(angle, t)``: the largest angle of ``R_ref^T R_d(t)`` over ``[0, duration]`` (rad) and where it is.

        The angle of ``R_ref^T R_start exp([w_b] t)`` changes at most at the rate ``|w_b| = |rate|``; it is
        sampled at most every 1e-3 rad of turning (and at the ends), then refined between the samples
        around the largest one, so that it is found to about 1e-9 rad.
        """
        from scipy.optimize import minimize_scalar

        turn = abs(self.rate) * duration
        count = max(2, min(2_000_001, math.ceil(turn / 1e-3) + 1))
        times = np.linspace(0.0, duration, count)
        angles = np.linalg.norm(self.positions(times)[:, 3:], axis=1)
        best = int(np.argmax(angles))
        angle, where = float(angles[best]), float(times[best])
        if count > 2 and 0 < best < count - 1:
            found = minimize_scalar(
                lambda t: -float(np.linalg.norm(self._phi(t))), bounds=(times[best - 1], times[best + 1]),
                method="bounded", options={"xatol": 1e-12},
            )  # fmt: skip
            if -found.fun > angle:
                angle, where = float(-found.fun), float(found.x)
        return angle, where
