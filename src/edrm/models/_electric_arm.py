"""The electrically driven arm: rigid arm + geared PMDC motors (paper eq. 4-5, 9-10)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from edrm.actuators import DCMotor
from edrm.errors import ConfigError
from edrm.models._arm import RigidArm
from edrm.models._friction import JointFriction
from edrm.models._load import LoadTorque, NoLoad


class TaskSpaceDynamics(NamedTuple):
    """Task-space model ``M(h) h'' + H(h, h') = v`` (eq. 9-10).

    Attributes
    ----------
    M : numpy.ndarray, shape (m, m)
        Task-space inertia ``J^-T Dbar J^-1``, V s^2/m^2 (voltage per task acceleration).
    H : numpy.ndarray, shape (m,)
        Task-space bias ``J^-T (Cbar - Dbar J^-1 J' q')``, V/m.
    """

    M: np.ndarray
    H: np.ndarray


@dataclass(frozen=True, kw_only=True, eq=False)
class ElectricallyDrivenArm:
    """A rigid arm whose joints are driven through gears by permanent-magnet DC motors.

    The state vector is ``x = [q, q']`` (shape ``(2n,)``) for the quasi-static model (all
    ``L = 0``, paper eq. 4) and ``x = [q, q', i]`` (shape ``(3n,)``) when the armature
    inductances are positive (all ``L > 0``); mixing zero and positive inductances is rejected.

    Quasi-static (eq. 4-5)::

        Dbar(q) q'' + Cbar(q, q', t) = u
        Dbar = R Km^-1 (Jm r^-1 + r D(q))
        Cbar = (R Km^-1 B r^-1 + Kb r^-1) q' + R Km^-1 r (C q' + g + F(q') + T_l(t))

    With inductance (docs/design.md section 1)::

        L i' = u - R i - (Kb / r) q'
        (D + Jm / r^2) q'' + (B / r^2) q' + C q' + g + F + T_l = (Km / r) i

    Parameters
    ----------
    arm : RigidArm
        Link data.
    motors : tuple of DCMotor
        One motor per joint.
    friction : JointFriction, optional
        Joint friction (off by default).
    load : LoadTorque, optional
        External load torque (zero by default).
    current_limit : array_like, shape (n,), optional
        The drives' current limit per joint, A (> 0; None: none). With ``L = 0`` the current follows the
        voltage at once, so the drive bounds the voltage it applies to ``Kb q' / r +- R i_max``
        (:meth:`current_limited`). With ``L > 0`` it is a hard limit on the current state: the drive holds
        ``|i| <= i_max`` (``i' = 0`` while the voltage would push the current beyond it, :meth:`derivative`;
        :meth:`limit_currents` after each integration step).
    """

    arm: RigidArm
    motors: tuple[DCMotor, ...]
    friction: JointFriction | None = None
    load: LoadTorque = field(default_factory=NoLoad)
    current_limit: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.arm.n_joints
        if self.current_limit is not None:
            limit = np.atleast_1d(np.asarray(self.current_limit, dtype=float))
            if limit.shape != (n,) or not np.all(np.isfinite(limit)) or not np.all(limit > 0):
                raise ConfigError(
                    f"motors.current_limit: {np.ravel(self.current_limit).tolist()!r} is not allowed; {n} finite "
                    "currents > 0 (A), one per joint, are required (or none)"
                )
            limit.setflags(write=False)
            object.__setattr__(self, "current_limit", limit)
        object.__setattr__(self, "motors", tuple(self.motors))
        if len(self.motors) != n:
            raise ConfigError(f"motors: {len(self.motors)} motors given; the arm has {n} joints and needs {n}")
        if self.friction is None:
            object.__setattr__(self, "friction", JointFriction.none(n))
        if self._joint_friction.viscous.size != n:
            raise ConfigError(
                f"friction: {self._joint_friction.viscous.size} coefficients given; the arm has {n} joints"
            )
        load_size = np.size(self.load.torque(0.0))
        if load_size != n:
            raise ConfigError(f"load: the torque has {load_size} entries; the arm has {n} joints and needs {n}")
        inductances = [m.L for m in self.motors]
        if any(value > 0 for value in inductances) and not all(value > 0 for value in inductances):
            raise ConfigError(
                f"motors.L: {inductances} mixes zero and positive inductances; use all zero (quasi-static) or all > 0"
            )

    def current_limited(self, qd: np.ndarray, u: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """``u`` (shape (n,), V) as the current-limited drives apply it at joint speeds ``qd`` (rad/s).

        With ``L = 0`` the current is ``(u - Kb q' / r) / R``: ``|i| <= i_max`` bounds ``u`` to
        ``Kb q' / r +- R i_max`` per joint. With ``L > 0`` (``current``, the armature currents, A): on a joint whose
        current is at its limit and whose voltage would push it further, the drive applies ``R i + Kb q' / r``,
        the voltage that holds the current (``i' = 0``). Unchanged without a current limit.
        """
        if self.current_limit is None:
            return u
        back_emf = self.Kb * qd / self.r
        if not self.has_inductance:
            bound = self.R * self.current_limit
            return np.minimum(np.maximum(u, back_emf - bound), back_emf + bound)
        assert current is not None, "the armature currents are needed with L > 0"
        holding = self.R * current + back_emf
        pushing = self._at_current_limit(current) & ((u - holding) * current > 0.0)
        return np.where(pushing, holding, u)

    def _at_current_limit(self, current: np.ndarray) -> np.ndarray:
        """``|i| >= i_max (1 - 1e-12)`` (L > 0): the current is held at the limit, up to round-off."""
        assert self.current_limit is not None
        return np.abs(current) >= self.current_limit * (1.0 - 1e-12)

    def limit_currents(self, x: np.ndarray) -> np.ndarray:
        """The state with the armature currents clipped to ``+-i_max`` (L > 0); ``x`` itself otherwise."""
        if self.current_limit is None or not self.has_inductance:
            return x
        n = self.n_joints
        limited = x.copy()
        limited[2 * n :] = np.clip(x[2 * n :], -self.current_limit, self.current_limit)
        return limited

    def at_drive_limit(
        self, qd: np.ndarray, u: np.ndarray, voltage_limit: float | None, current: np.ndarray | None = None
    ) -> np.ndarray:
        """Per sample, whether a joint was at the voltage or the current limit: shape (K,), bool.

        ``qd`` (K, n) rad/s, ``u`` (K, n) V and, with ``L > 0``, ``current`` (K, n) A as logged. At the current
        limit means ``|u - Kb q' / r| >= R i_max (1 - 1e-12)`` with ``L = 0`` (the clamp puts ``u`` on that bound
        up to round-off) and ``|i| >= i_max (1 - 1e-12)`` with ``L > 0``.
        """
        limited = np.zeros(u.shape[0], dtype=bool)
        if voltage_limit is not None:
            limited |= np.any(np.abs(u) >= voltage_limit, axis=1)
        if self.current_limit is not None:
            if self.has_inductance:
                assert current is not None, "the armature currents are needed with L > 0"
                limited |= np.any(self._at_current_limit(current), axis=1)
            else:
                bound = self.R * self.current_limit * (1.0 - 1e-12)
                limited |= np.any(np.abs(u - self.Kb * qd / self.r) >= bound, axis=1)
        return limited

    @property
    def _joint_friction(self) -> JointFriction:
        """``friction``, never None once built: ``__post_init__`` replaces a None with ``JointFriction.none(n)``."""
        friction = self.friction
        assert friction is not None  # set in __post_init__
        return friction

    # -- per-joint parameter vectors (shape (n,)) -------------------------------------------
    def _motor_vector(self, name: str) -> np.ndarray:
        vector = np.array([getattr(m, name) for m in self.motors])
        vector.setflags(write=False)
        return vector

    @cached_property
    def R(self) -> np.ndarray:
        """Armature resistances, shape (n,), ohm."""
        return self._motor_vector("R")

    @cached_property
    def L(self) -> np.ndarray:
        """Armature inductances, shape (n,), H."""
        return self._motor_vector("L")

    @cached_property
    def Km(self) -> np.ndarray:
        """Torque constants, shape (n,), N m/A."""
        return self._motor_vector("Km")

    @cached_property
    def Kb(self) -> np.ndarray:
        """Back-EMF constants, shape (n,), V s/rad."""
        return self._motor_vector("Kb")

    @cached_property
    def Jm(self) -> np.ndarray:
        """Rotor inertias, shape (n,), kg m^2."""
        return self._motor_vector("Jm")

    @cached_property
    def B(self) -> np.ndarray:
        """Motor viscous friction, shape (n,), N m s/rad."""
        return self._motor_vector("B")

    @cached_property
    def r(self) -> np.ndarray:
        """Transmission ratios ``q' / theta'``, shape (n,)."""
        return self._motor_vector("r")

    @cached_property
    def _input_gain(self) -> np.ndarray:
        # R Km^-1 r: torque at the joint -> voltage (eq. 5)
        vector = self.R * self.r / self.Km
        vector.setflags(write=False)
        return vector

    @cached_property
    def _velocity_gain(self) -> np.ndarray:
        # R Km^-1 B r^-1 + Kb r^-1: the motors' viscous and back-EMF terms of Cbar (eq. 5)
        vector = (self.R * self.B / self.Km + self.Kb) / self.r
        vector.setflags(write=False)
        return vector

    # -- named parameters (what nominal factors and Monte Carlo studies scale) -------------------
    def parameters(self) -> dict[str, float]:
        """Every scalar parameter by name, SI units: the arm's, then each motor's as ``R_1 ... r_n``."""
        values = dict(self.arm.parameters())
        for name in DCMotor.parameter_names():
            for joint, motor in enumerate(self.motors):
                values[f"{name}_{joint + 1}"] = float(getattr(motor, name))
        return values

    def parameter_groups(self) -> dict[str, tuple[str, ...]]:
        """Names that stand for several parameters: a motor parameter (``R``) for every joint, and the arm's groups."""
        groups = dict(self.arm.parameter_groups())
        for name in DCMotor.parameter_names():
            groups[name] = tuple(f"{name}_{joint + 1}" for joint in range(self.n_joints))
        return groups

    def expand_parameter(self, name: str) -> tuple[str, ...]:
        """The parameters ``name`` stands for: itself, or a group's members (``"R"`` -> ``("R_1", ..., "R_n")``).

        Raises
        ------
        KeyError
            If ``name`` is neither a parameter nor a group.
        """
        groups = self.parameter_groups()
        if name in groups:
            return groups[name]
        if name in self.arm.parameters() or name in self.parameters():
            return (name,)
        raise KeyError(name)

    def scalable_names(self) -> tuple[str, ...]:
        """Every name :meth:`expand_parameter` accepts: the groups first, then single parameters."""
        groups = self.parameter_groups()
        return tuple(groups) + tuple(name for name in self.parameters() if name not in groups)

    def with_parameters(self, values: Mapping[str, float]) -> ElectricallyDrivenArm:
        """A copy with the named parameters (keys of :meth:`parameters`) set to ``values``, SI units.

        Raises
        ------
        ConfigError
            For an unknown name or a value the parameter cannot take.
        """
        arm_names = self.arm.parameters()
        motor_changes: dict[int, dict[str, float]] = {}
        arm_changes: dict[str, float] = {}
        for label, value in values.items():
            if label in arm_names:
                arm_changes[label] = float(value)
                continue
            name, _, joint = label.rpartition("_")
            if name not in DCMotor.parameter_names() or not joint.isdigit() or not 1 <= int(joint) <= self.n_joints:
                raise ConfigError(
                    f"parameters: {label!r} is not a parameter of this plant; parameters: "
                    f"{', '.join(self.parameters())}"
                )
            motor_changes.setdefault(int(joint) - 1, {})[name] = float(value)
        arm = self.arm.with_parameters(arm_changes) if arm_changes else self.arm
        motors = tuple(
            dataclasses.replace(motor, **motor_changes[j]) if j in motor_changes else motor
            for j, motor in enumerate(self.motors)
        )
        return dataclasses.replace(self, arm=arm, motors=motors)

    # -- layout of the state -----------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints ``n``."""
        return self.arm.n_joints

    @property
    def has_inductance(self) -> bool:
        """True when the armature currents are states (all ``L > 0``)."""
        return bool(self.L[0] > 0.0)

    @property
    def state_size(self) -> int:
        """Length of the state vector: ``2n`` (quasi-static) or ``3n`` (with currents)."""
        return 3 * self.n_joints if self.has_inductance else 2 * self.n_joints

    def split_state(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Views ``(q, q', i)`` of a state vector; ``i`` is None for the quasi-static model."""
        n = self.n_joints
        return x[:n], x[n : 2 * n], (x[2 * n : 3 * n] if self.has_inductance else None)

    # -- eq. 4-5 ------------------------------------------------------------------------------
    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """Joint friction ``F(q')``, shape (n,), N m."""
        return self._joint_friction.torque(qd)

    def load_torque(self, t: float) -> np.ndarray:
        """External load ``T_l(t)``, shape (n,), N m."""
        return self.load.torque(t)

    def joint_bias_torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``C(q, q') q' + g(q) + F(q') + T_l(t)``, shape (n,), N m (link side)."""
        torque = self.arm.bias_torque(q, qd)
        friction = self._joint_friction
        if not friction.is_zero:
            torque = torque + friction.torque(qd)
        if not self.load.is_zero:
            torque = torque + self.load.torque(t)
        return torque

    def Dbar(self, q: np.ndarray) -> np.ndarray:
        """Voltage-side inertia ``R Km^-1 (Jm r^-1 + r D(q))`` (eq. 5), shape (n, n), V s^2/rad."""
        matrix = self._input_gain[:, None] * self.arm.mass_matrix(q)
        matrix[np.diag_indices_from(matrix)] += self.R * self.Jm / (self.Km * self.r)
        return matrix

    def Cbar(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Voltage-side bias of eq. (5), shape (n,), V."""
        return self._velocity_gain * qd + self._input_gain * self.joint_bias_torque(t, q, qd)

    def quasi_static_current(self, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Armature current when ``L = 0``: ``(u - Kb q' / r) / R``, shape (n,), A."""
        return (u - self.Kb * qd / self.r) / self.R

    def reflected_inertia(self, q: np.ndarray) -> np.ndarray:
        """Joint-side inertia ``D(q) + Jm / r^2``, shape (n, n), kg m^2."""
        matrix = self.arm.mass_matrix(q)
        matrix[np.diag_indices_from(matrix)] += self.Jm / self.r**2
        return matrix

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivative ``x'`` for armature voltages ``u`` (V, shape (n,)) held at time ``t`` (s).

        This is the one dynamics signature of edrm: ``f(t, x, u) -> x'``, shapes ``(2n,)`` or ``(3n,)``.
        """
        q, qd, current = self.split_state(x)
        if current is None:
            qdd = np.linalg.solve(self.Dbar(q), u - self.Cbar(t, q, qd))
            return np.concatenate((qd, qdd))
        joint_torque = self.Km * current / self.r - self.B * qd / self.r**2 - self.joint_bias_torque(t, q, qd)
        qdd = np.linalg.solve(self.reflected_inertia(q), joint_torque)
        current_dot = (u - self.R * current - self.Kb * qd / self.r) / self.L
        if self.current_limit is not None:  # the drive holds the current at its limit
            held = ((current >= self.current_limit) & (current_dot > 0.0)) | (
                (current <= -self.current_limit) & (current_dot < 0.0)
            )
            current_dot = np.where(held, 0.0, current_dot)
        return np.concatenate((qd, qdd, current_dot))

    # -- eq. 9-10 -----------------------------------------------------------------------------
    def task_space_dynamics(self, t: float, q: np.ndarray, qd: np.ndarray) -> TaskSpaceDynamics:
        """``M`` and ``H`` of the task-space model ``M h'' + H = v``, ``v = J^-T u`` (eq. 9-10)."""
        jac = self.arm.jacobian(q)
        jac_inv = np.linalg.inv(jac)
        dbar = self.Dbar(q)
        mass = jac_inv.T @ dbar @ jac_inv
        bias = jac_inv.T @ (self.Cbar(t, q, qd) - dbar @ jac_inv @ self.arm.jacobian_dot_times_qd(q, qd))
        return TaskSpaceDynamics(M=mass, H=bias)

    # -- energy bookkeeping (used by the power-balance check) ---------------------------------
    def stored_energy(self, x: np.ndarray) -> float:
        """Kinetic (links and rotors) + potential + magnetic energy, J."""
        q, qd, current = self.split_state(x)
        energy = self.arm.kinetic_energy(q, qd) + self.arm.potential_energy(q)
        energy += 0.5 * float(np.sum(self.Jm * (qd / self.r) ** 2))
        if current is not None:
            energy += 0.5 * float(np.sum(self.L * current**2))
        return energy

    def current(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Armature currents, shape (n,), A: the state when ``L > 0``, else the quasi-static value."""
        _, qd, current = self.split_state(x)
        return current.copy() if current is not None else self.quasi_static_current(qd, u)
