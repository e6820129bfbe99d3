"""The rigid-arm contract: kinematics and joint-space dynamics (paper eq. 1, 6-7)."""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np


class RigidArm(ABC):
    """Abstract rigid manipulator with ``n`` joints and ``m`` task coordinates.

    The arm's equation of motion is (paper eq. 1, with friction and load kept apart)::

        D(q) q'' + C(q, q') q' + g(q) = tau_l - F(q') - T_l(t)

    Subclasses are immutable parameter objects: they hold link data only and take the state
    as arguments, returning new arrays. Contract of every method:

    * ``q`` and ``qd`` are float arrays of shape ``(n,)`` in rad and rad/s;
    * matrices are returned as new ``numpy`` arrays (the caller may modify them);
    * :meth:`coriolis_matrix` returns the matrix ``C`` (not only ``C q'``) chosen so that
      ``D'(q) - 2 C(q, q')`` is skew-symmetric (Christoffel symbols of the first kind).

    edrm controls in task space with ``m == n`` (the paper's Assumption: square, invertible J).
    Concrete subclasses are frozen dataclasses, so :func:`dataclasses.replace` makes a changed copy.
    """

    #: Declared, never set here: every concrete subclass is a dataclass (the decorator sets it), which
    #: lets a type checker accept ``dataclasses.replace(arm, ...)`` on a ``RigidArm``.
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    @property
    @abstractmethod
    def n_joints(self) -> int:
        """Number of joints ``n``."""

    @property
    def n_task(self) -> int:
        """Number of task coordinates ``m`` (equal to ``n`` unless a subclass says otherwise)."""
        return self.n_joints

    @abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia ``D(q)``, shape ``(n, n)``, kg m^2, symmetric positive definite."""

    @abstractmethod
    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix ``C(q, q')``, shape ``(n, n)``, kg m^2/s."""

    @abstractmethod
    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque ``g(q)``, shape ``(n,)``, N m (the gradient of :meth:`potential_energy`)."""

    @abstractmethod
    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy, J."""

    @abstractmethod
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """End-effector position ``h = phi(q)`` (eq. 6), shape ``(m,)``, m."""

    @abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian ``J(q) = d phi / d q`` (eq. 7), shape ``(m, n)``, m/rad."""

    @abstractmethod
    def jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Time derivative ``J'(q, q')`` of the Jacobian, shape ``(m, n)``, m/(rad s)."""

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic energy of the links ``q'^T D(q) q' / 2``, J."""
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def task_velocity(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Task velocity ``h' = J(q) q'`` (eq. 7), shape ``(m,)``, m/s."""
        return self.jacobian(q) @ qd

    @abstractmethod
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the scalar parameters that a nominal-model factor may scale."""
