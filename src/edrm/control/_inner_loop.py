"""Pieces every task-space controller shares: the measured task state and the nominal inner loop (eq. 11)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from edrm.models import ElectricallyDrivenArm


class TaskState(NamedTuple):
    """The task-space state a controller computes from the measured joints with its own model.

    Attributes
    ----------
    position : numpy.ndarray, shape (m,)
        ``h = phi(q)``, m (eq. 6).
    velocity : numpy.ndarray, shape (m,)
        ``h' = J q'``, m/s (eq. 7).
    jacobian : numpy.ndarray, shape (m, n)
        ``J(q)``.
    """

    position: np.ndarray
    velocity: np.ndarray
    jacobian: np.ndarray


def task_state(model: ElectricallyDrivenArm, q: np.ndarray, qd: np.ndarray) -> TaskState:
    """``h``, ``h'`` and ``J`` from measured ``q`` (rad) and ``q'`` (rad/s) with ``model``'s kinematics."""
    jacobian = model.arm.jacobian(q)
    return TaskState(model.arm.forward_kinematics(q), jacobian @ qd, jacobian)


def nominal_inverse_dynamics(
    model: ElectricallyDrivenArm,
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    jacobian: np.ndarray,
    task_acceleration: np.ndarray,
) -> np.ndarray:
    """Voltages ``u`` that give ``h'' = task_acceleration`` if ``model`` were the plant (eq. 11).

    ``u = J^T (Mhat v' + Hhat)``, evaluated in the equivalent joint form
    ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat`` (eq. 9-10), which needs no ``J^-T``.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (quasi-static) model.
    t : float
        Time, s.
    q, qd : numpy.ndarray, shape (n,)
        Measured joint angles (rad) and speeds (rad/s).
    jacobian : numpy.ndarray, shape (m, n)
        ``J(q)`` of ``model``.
    task_acceleration : numpy.ndarray, shape (m,)
        The commanded ``v'``, m/s^2.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Armature voltages, V.
    """
    joint_acceleration = np.linalg.solve(jacobian, task_acceleration - model.arm.jacobian_dot_times_qd(q, qd))
    return model.Dbar(q) @ joint_acceleration + model.Cbar(t, q, qd)
