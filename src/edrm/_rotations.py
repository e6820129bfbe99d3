"""Rotations for pose tasks: the rotation-vector coordinate, its Jacobian and that Jacobian's rate.

A pose task's orientation coordinate is ``phi = log(R_ref^T R)`` (docs/design.md section 6): with
``R = R_ref exp([phi])`` the body angular velocity is ``omega_b = J_r(phi) phi'``, so

    phi'  = J_r(phi)^-1 omega_b
    phi'' = (d/dt J_r(phi)^-1) omega_b + J_r(phi)^-1 omega_b'

with, for ``theta = |phi|`` and ``K = [phi]`` (the skew matrix),

    J_r(phi)^-1 = I + K / 2 + c(theta) K^2,    c(theta) = 1 / theta^2 - (1 + cos theta) / (2 theta sin theta).

``c`` and ``c'(theta) / theta`` lose their digits to cancellation near theta = 0, where their Taylor
series are used (``c = 1/12 + theta^2/720 + ...``, from the Laurent series of ``cot(theta / 2)``). The map
is cut at theta = pi, where ``J_r^-1`` is singular: paths must keep away from it. The exponential and the
logarithm are scipy's (:class:`scipy.spatial.transform.Rotation`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from edrm.errors import ConfigError

#: Below these angles (rad) c and c'/theta come from their series (error below 1e-10 relative either way).
_SERIES_C = 0.1
_SERIES_C_RATE = 0.3


def skew(vector: np.ndarray) -> np.ndarray:
    """``[v]``, shape (3, 3), with ``[v] w = v x w``."""
    x, y, z = (float(v) for v in vector)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """The rotation matrix ``exp([phi])`` of a rotation vector ``phi`` (rad), shape (3, 3)."""
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_rotvec(np.asarray(phi, dtype=float)).as_matrix())


def log_so3(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector (rad, angle in [0, pi]) of a rotation matrix, shape (3,)."""
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_rotvec())


def rotation_angle(rotation: np.ndarray) -> float:
    """The angle of a rotation matrix, rad, in [0, pi] (the geodesic distance from the identity)."""
    cosine = 0.5 * (float(np.trace(rotation)) - 1.0)
    sine = 0.5 * float(np.linalg.norm([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                                       rotation[1, 0] - rotation[0, 1]]))  # fmt: skip
    return math.atan2(sine, cosine)  # accurate near 0 and pi, unlike acos of the trace


def _c(theta: float) -> float:
    if theta < _SERIES_C:
        t2 = theta * theta
        return 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 / 47900160.0)))
    half = 0.5 * theta
    return 1.0 / theta**2 - math.cos(half) / (2.0 * theta * math.sin(half))


def _c_rate_over_theta(theta: float) -> float:
    """``c'(theta) / theta``."""
    if theta < _SERIES_C_RATE:
        t2 = theta * theta
        return 1.0 / 360.0 + t2 * (1.0 / 7560.0 + t2 * (1.0 / 201600.0 + t2 / 5987520.0))
    half = 0.5 * theta
    sine = math.sin(half)
    derivative = -2.0 / theta**3 + 1.0 / (4.0 * theta * sine * sine) + math.cos(half) / (2.0 * theta**2 * sine)
    return derivative / theta


def right_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """``J_r(phi)^-1``, shape (3, 3): ``phi' = J_r^-1 omega_b`` for ``R = R_ref exp([phi])``."""
    # K^2 = phi phi^T - theta^2 I: the matrix from nine numbers, not from matrix products (a pose run calls
    # this at every evaluation of the controller and the plant's task map)
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    theta_sq = x * x + y * y + z * z
    c = _c(math.sqrt(theta_sq))
    d = 1.0 - c * theta_sq
    return np.array([
        [d + c * x * x, c * x * y - 0.5 * z, c * x * z + 0.5 * y],
        [c * x * y + 0.5 * z, d + c * y * y, c * y * z - 0.5 * x],
        [c * x * z - 0.5 * y, c * y * z + 0.5 * x, d + c * z * z],
    ])  # fmt: skip


def right_jacobian_inverse_rate(phi: np.ndarray, phi_rate: np.ndarray) -> np.ndarray:
    """``d/dt J_r(phi)^-1`` along ``phi' = phi_rate`` (1/s), shape (3, 3).

    With ``K = [phi]``, ``K' = [phi']``: ``K'/2 + (c'(theta)/theta) (phi . phi') K^2 + c (K' K + K K')``, where
    ``K^2 = phi phi^T - theta^2 I`` and ``K' K + K K' = phi phi'^T + phi' phi^T - 2 (phi . phi') I``.
    """
    phi = np.asarray(phi, dtype=float)
    rate = np.asarray(phi_rate, dtype=float)
    theta_sq = float(phi @ phi)
    theta = math.sqrt(theta_sq)
    dot = float(phi @ rate)
    c, growth = _c(theta), _c_rate_over_theta(theta) * dot
    outer = np.outer(phi, rate)
    matrix = growth * np.outer(phi, phi) + c * (outer + outer.T)
    diagonal = -growth * theta_sq - 2.0 * c * dot
    matrix[0, 0] += diagonal
    matrix[1, 1] += diagonal
    matrix[2, 2] += diagonal
    x, y, z = 0.5 * rate
    matrix[0, 1] -= z
    matrix[0, 2] += y
    matrix[1, 0] += z
    matrix[1, 2] -= x
    matrix[2, 0] -= y
    matrix[2, 1] += x
    return matrix


def require_rotation(key: str, value: Any) -> np.ndarray:
    """``value`` as a rotation matrix (3 x 3, orthonormal, determinant +1, to 1e-9), or a ConfigError naming ``key``."""
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{key}: {value!r} is not allowed; a 3 x 3 rotation matrix (3 rows of 3 numbers) is required"
        ) from None
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        raise ConfigError(
            f"{key}: {value!r} is not allowed; a 3 x 3 rotation matrix (3 rows of 3 finite numbers) is required"
        )
    deviation = float(np.max(np.abs(matrix.T @ matrix - np.eye(3))))
    determinant = float(np.linalg.det(matrix))
    if deviation > 1e-9 or determinant < 0.0:
        raise ConfigError(
            f"{key}: {matrix.tolist()!r} is not a rotation matrix: R^T R differs from I by {deviation:.3g} and "
            f"det R = {determinant:.6g}; a rotation has orthonormal rows (to 1e-9) and det R = +1"
        )
    return matrix
