"""The rigid-arm contract: kinematics and joint-space dynamics (paper eq. 1, 6-7)."""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:
    from edrm.trajectories import Path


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

    # -- fast paths (subclasses with a shared computation may override) ----------------------
    def bias_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``C(q, q') q' + g(q)``, shape ``(n,)``, N m (Pinocchio calls this the non-linear effects)."""
        return self.coriolis_matrix(q, qd) @ qd + self.gravity_torque(q)

    def jacobian_dot_times_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``J'(q, q') q'``, shape ``(m,)``, m/s^2: the task acceleration at ``q'' = 0``."""
        return self.jacobian_dot(q, qd) @ qd

    def singularity_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The Jacobian whose sigma_min / sigma_max the singularity stop watches, shape ``(m, n)``.

        ``J`` itself when every task coordinate is a length; a task with angles scales those rows by a
        stated length, so that the ratio does not depend on units.
        """
        return self.jacobian(q)

    # -- task-space description ---------------------------------------------------------------
    @property
    def task_axis_names(self) -> tuple[str, ...]:
        """World axis of each task coordinate, e.g. ``("x", "y")``, ``("x", "z")`` or ``("x", "y", "z")``."""
        return ("x", "y", "z")[: self.n_task]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the actuated joints in state order (``q1 ... qn`` unless the model names them)."""
        return tuple(f"q{j + 1}" for j in range(self.n_joints))

    # -- named parameters (what nominal factors and Monte Carlo studies scale) -----------------
    @abstractmethod
    def parameters(self) -> dict[str, float]:
        """The arm's scalar parameters by name, SI units (e.g. ``{"l1": 0.4318, "m1": 3.0, ...}``).

        A study scales these and builds the changed arm with :meth:`with_parameters`; it never
        writes into a compiled kernel's arrays.
        """

    def parameter_groups(self) -> dict[str, tuple[str, ...]]:
        """Names that stand for several parameters at once (e.g. ``"mass"``: every link's mass)."""
        return {}

    def parameter_names(self) -> tuple[str, ...]:
        """Names of the scalar parameters that a nominal-model factor may scale."""
        return tuple(self.parameters())

    @abstractmethod
    def with_parameters(self, values: Mapping[str, float]) -> RigidArm:
        """A copy with the named parameters (keys of :meth:`parameters`) set to ``values``, SI units.

        Raises
        ------
        ConfigError
            For an unknown name or a value the parameter cannot take.
        """

    def without_payload(self) -> RigidArm:
        """The arm without its payload (the controller's nominal model does not know it)."""
        return self

    # -- inverse kinematics and workspace ---------------------------------------------------------
    @abstractmethod
    def inverse_kinematics(self, h: np.ndarray, *, q_guess: np.ndarray | None = None) -> np.ndarray:
        """Joint positions ``q`` (shape ``(n,)``) with ``forward_kinematics(q) == h`` (shape ``(m,)``).

        ``q_guess`` selects the solution (the one nearest, or found from, this guess).

        Raises
        ------
        WorkspaceError
            If ``h`` is not reachable.
        """

    def describe_workspace(self, point: np.ndarray | None = None) -> str:
        """The workspace in words, for messages; ``point`` (task coordinates, m) is one it does not reach."""
        return "inverse kinematics found no joint positions that reach it"

    def workspace_violation(
        self, path: Path, *, duration: float, period: float, q_guess: np.ndarray | None = None
    ) -> tuple[float, np.ndarray] | None:
        """The first time in ``[0, duration]`` at which ``path`` is unreachable, and its point there, or None.

        This general version follows the path with inverse kinematics, each solve started from the
        previous one, at the control instants ``k period`` but at most 2,001 evenly spaced times
        (so a path that leaves the workspace for less than ``duration / 2000`` can pass unseen);
        arms with a closed-form workspace override it with an exact test.
        """
        from edrm.errors import WorkspaceError

        samples = int(round(duration / period)) + 1
        times = np.linspace(0.0, duration, min(samples, 2001))
        guess = q_guess
        for t in times:
            point = path.position(float(t))
            try:
                guess = self.inverse_kinematics(point, q_guess=guess)
            except WorkspaceError:
                return float(t), point
        return None
