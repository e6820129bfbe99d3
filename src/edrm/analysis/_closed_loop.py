"""Closed-loop analysis of the error system (paper eq. 33-37)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from edrm.control import closed_loop_matrix
from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.control import TaskSpaceRobustController


def eigenvalues_text(values: np.ndarray, spec: str = ".4f") -> str:
    """Eigenvalues (1/s) as text: real ones as numbers, each conjugate pair once as ``a ± bj``, in ascending |value|.

    ``spec`` is the format of each number (``".4f"`` for ``edrm analyze``, ``".4g"`` on the design page).
    """
    parts = []
    for value in sorted(values, key=lambda v: (abs(v), v.imag)):
        if abs(value.imag) < 1e-9 * max(1.0, abs(value.real)):
            parts.append(format(value.real, spec))
        elif value.imag > 0:
            parts.append(f"{value.real:{spec}} ± {value.imag:{spec}}j")
    return ", ".join(parts)


@dataclass(frozen=True, kw_only=True)
class AxisAnalysis:
    """Stability figures of one task axis.

    Attributes
    ----------
    eigenvalues : numpy.ndarray, shape (p + 2,)
        Eigenvalues of ``Lambda - Psi mu`` (eq. 33), 1/s, sorted by real part then imaginary part.
    lyapunov_matrix : numpy.ndarray, shape (p + 2, p + 2)
        ``P`` solving ``(Lambda - Psi mu)^T P + P (Lambda - Psi mu) + Q = 0`` (eq. 34).
    p_eigenvalue_min, p_eigenvalue_max : float
        Extreme eigenvalues of ``P``.
    q_eigenvalue_min : float
        Smallest eigenvalue of ``Q``.
    ultimate_bound_factor : float
        ``2 lambda_max(P) / lambda_min(Q)``: ``||Z||`` is ultimately bounded by this times
        ``||Xi||`` (eq. 37).
    """

    eigenvalues: np.ndarray
    lyapunov_matrix: np.ndarray
    p_eigenvalue_min: float
    p_eigenvalue_max: float
    q_eigenvalue_min: float
    ultimate_bound_factor: float

    @property
    def is_stable(self) -> bool:
        """True when every eigenvalue has a negative real part."""
        return bool(np.all(self.eigenvalues.real < 0.0))

    def ultimate_bound(self, approximation_error_norm: float) -> float:
        """The bound (37) on ``||Z||`` for a given ``||Xi||``."""
        if not (np.isfinite(approximation_error_norm) and approximation_error_norm >= 0):
            raise ConfigError(f"||Xi||: {approximation_error_norm!r} is not allowed; it must be finite and >= 0")
        return self.ultimate_bound_factor * float(approximation_error_norm)


def analyze_axis(
    a0: float, a1: float, alpha: np.ndarray, mu: np.ndarray, *, q_matrix: np.ndarray | None = None
) -> AxisAnalysis:
    """Eigenvalues, Lyapunov matrix and ultimate-bound factor of one axis.

    Parameters
    ----------
    a0, a1 : float
        The axis's outer-loop gains.
    alpha : numpy.ndarray, shape (p,)
        Uncertainty-model coefficients.
    mu : numpy.ndarray, shape (p + 2,)
        Corrective gains.
    q_matrix : numpy.ndarray, shape (p + 2, p + 2), optional
        The positive definite ``Q`` of eq. (34); identity by default.

    Raises
    ------
    ConfigError
        If ``Q`` is not symmetric positive definite, or the closed loop is unstable (then no
        positive definite ``P`` exists).
    """
    closed = closed_loop_matrix(a0, a1, alpha, mu)
    size = closed.shape[0]
    q = np.eye(size) if q_matrix is None else np.asarray(q_matrix, dtype=float)
    if q.shape != (size, size) or not np.allclose(q, q.T) or np.min(np.linalg.eigvalsh(q)) <= 0:
        raise ConfigError(f"Q: a symmetric positive definite {size} x {size} matrix is required")
    eigenvalues = np.linalg.eigvals(closed)
    eigenvalues = eigenvalues[np.lexsort((eigenvalues.imag, eigenvalues.real))]
    if np.any(eigenvalues.real >= 0):
        raise ConfigError(
            f"controller.mu: Lambda - Psi mu has eigenvalues {eigenvalues}; the closed loop is not stable"
        )
    import control  # here, not at the top: python-control loads scipy.signal and matplotlib

    # control.lyap(A, Q) solves A X + X A^T + Q = 0; eq. (34) is A^T P + P A + Q = 0.
    lyapunov = np.asarray(control.lyap(closed.T, q), dtype=float)
    lyapunov = 0.5 * (lyapunov + lyapunov.T)
    p_eigenvalues = np.linalg.eigvalsh(lyapunov)
    q_min = float(np.min(np.linalg.eigvalsh(q)))
    return AxisAnalysis(
        eigenvalues=eigenvalues,
        lyapunov_matrix=lyapunov,
        p_eigenvalue_min=float(p_eigenvalues[0]),
        p_eigenvalue_max=float(p_eigenvalues[-1]),
        q_eigenvalue_min=q_min,
        ultimate_bound_factor=2.0 * float(p_eigenvalues[-1]) / q_min,
    )


def analyze_controller(
    controller: TaskSpaceRobustController, *, q_matrix: np.ndarray | None = None
) -> tuple[AxisAnalysis, ...]:
    """:func:`analyze_axis` for every task axis of the paper's controller."""
    return tuple(
        analyze_axis(
            float(controller.a0[axis]),
            float(controller.a1[axis]),
            controller.alpha,
            controller.mu[axis],
            q_matrix=q_matrix,
        )
        for axis in range(controller.a0.size)
    )
