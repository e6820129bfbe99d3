"""The reference model ``hd'' + a1 hd' + a0 hd = a0 Vd`` (paper eq. 16), solved exactly."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from edrm._validation import as_vector
from edrm.trajectories import Path

# Gauss-Legendre nodes for the forcing integral over one interval: with 6 nodes the rule is exact
# for polynomials of degree 11, so for a smooth Vd over a 1 ms interval its error is at round-off.
_QUADRATURE_NODES, _QUADRATURE_WEIGHTS = np.polynomial.legendre.leggauss(6)


@dataclass(frozen=True, kw_only=True, eq=False)
class ReferenceModel:
    """Second-order reference model per task axis (eq. 16).

    Its state is ``r = [hd, hd']`` (shape ``(2m,)``), ``r' = A r + B Vd(t)`` with
    ``A = [[0, I], [-a0, -a1]]`` and ``B = [0; a0]``.

    Parameters
    ----------
    a0 : array_like, shape (m,)
        Stiffness gains, 1/s^2 (> 0), the diagonal of the paper's ``a0``.
    a1 : array_like, shape (m,)
        Damping gains, 1/s (> 0), the diagonal of ``a1``.
    """

    a0: np.ndarray
    a1: np.ndarray

    def __post_init__(self) -> None:
        m = np.size(self.a0)
        object.__setattr__(self, "a0", as_vector("controller.a0", self.a0, m, positive=True))
        object.__setattr__(self, "a1", as_vector("controller.a1", self.a1, m, positive=True))

    @property
    def n_task(self) -> int:
        """Number of task axes ``m``."""
        return int(self.a0.size)

    @cached_property
    def state_matrix(self) -> np.ndarray:
        """``A``, shape (2m, 2m)."""
        m = self.n_task
        matrix = np.zeros((2 * m, 2 * m))
        matrix[:m, m:] = np.eye(m)
        matrix[m:, :m] = -np.diag(self.a0)
        matrix[m:, m:] = -np.diag(self.a1)
        return matrix

    @cached_property
    def input_matrix(self) -> np.ndarray:
        """``B``, shape (2m, m)."""
        m = self.n_task
        return np.vstack((np.zeros((m, m)), np.diag(self.a0)))

    def acceleration(self, state: np.ndarray, path_position: np.ndarray) -> np.ndarray:
        """``hd'' = a0 (Vd - hd) - a1 hd'`` (eq. 16) from ``state = [hd, hd']`` and ``Vd``, shape (m,)."""
        m = self.n_task
        return self.a0 * (path_position - state[:m]) - self.a1 * state[m:]

    def propagator(self, interval: float) -> ReferencePropagator:
        """Exact one-interval solution operator for steps of ``interval`` seconds."""
        return ReferencePropagator(self, interval)

    def solve(self, path: Path, times: np.ndarray, initial_state: np.ndarray) -> np.ndarray:
        """The reference state on a uniform time grid.

        Parameters
        ----------
        path : Path
            The desired path ``Vd`` (continuous in time: it is not held between samples).
        times : numpy.ndarray, shape (N + 1,)
            Uniform grid ``t_0 + k dt``, s.
        initial_state : numpy.ndarray, shape (2m,)
            ``[hd(t_0), hd'(t_0)]``.

        Returns
        -------
        numpy.ndarray, shape (N + 1, 2m)
            ``[hd, hd']`` at each time: exact up to the quadrature of the forcing (round-off
            for a smooth path).
        """
        states = np.empty((times.size, 2 * self.n_task))
        states[0] = initial_state
        if times.size == 1:
            return states
        step = float(times[1] - times[0])
        propagator = self.propagator(step)
        node_times = times[:-1, None] + propagator.node_offsets[None, :]
        forcing = path.positions(node_times.ravel()).reshape(times.size - 1, propagator.node_offsets.size, -1)
        for k in range(times.size - 1):
            states[k + 1] = propagator.transition @ states[k] + np.einsum("jab,jb->a", propagator.kernels, forcing[k])
        return states


class ReferencePropagator:
    """``r(t + tau) = e^(A tau) r(t) + integral_0^tau e^(A (tau - s)) B Vd(t + s) ds`` for a fixed ``tau``.

    Parameters
    ----------
    model : ReferenceModel
        The reference model (16).
    interval : float
        ``tau``, s (> 0).
    """

    __slots__ = ("interval", "kernels", "model", "node_offsets", "transition")

    def __init__(self, model: ReferenceModel, interval: float) -> None:
        import scipy.linalg  # here, so that importing edrm (and validating a scenario) does not load it

        offsets = 0.5 * interval * (_QUADRATURE_NODES + 1.0)
        weights = 0.5 * interval * _QUADRATURE_WEIGHTS
        a, b = model.state_matrix, model.input_matrix
        self.model = model
        self.interval = float(interval)
        self.transition = scipy.linalg.expm(a * interval)
        self.node_offsets = offsets
        #: shape (nodes, 2m, m): weight_j e^(A (tau - s_j)) B
        self.kernels = np.array(
            [w * scipy.linalg.expm(a * (interval - s)) @ b for s, w in zip(offsets, weights, strict=True)]
        )

    def step(self, state: np.ndarray, t: float, path: Path) -> np.ndarray:
        """The reference state at ``t + interval`` from ``state`` at ``t``, shape (2m,)."""
        forcing = path.positions(t + self.node_offsets)
        return self.transition @ state + np.einsum("jab,jb->a", self.kernels, forcing)
