"""The electrically driven URDF arm's state derivative for the compiled loop (numba): eq. (4)-(5).

The rigid-body terms come from :mod:`edrm.simulation._chain_kernels`; this module adds the
joint friction, the load torque, the motors' reflected rotor inertia and the armature (quasi-static, or with
inductance), and solves for q''. It computes what ``ElectricallyDrivenArm.derivative`` computes, in the same
order up to round-off. Division follows IEEE rules (``error_model="numpy"``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from edrm.simulation._chain_unrolled_ldl import unrolled_ldl_solve

#: Load kinds of the ``load_kind`` arguments: none, a step, a sinusoid (``edrm.models.StepLoad`` and
#: ``SinusoidalLoad``; the two-link core's codes).
LOAD_NONE, LOAD_STEP, LOAD_SINUSOID = 0, 1, 2


@njit(cache=True, inline="always", error_model="numpy")
def add_joint_disturbances(torque, qd, t, friction, load_kind, load):
    """``torque += F(q') + T_l(t)`` in place (``ElectricallyDrivenArm.joint_bias_torque``'s order), N m.

    ``friction`` (3, n): viscous coefficients (N m s/rad), Coulomb levels (N m), and in the last row the
    smoothing speed (rad/s) and a flag (1: friction on, 0: off, decided once per run). ``load_kind``: 0 none,
    1 step (``load`` = level (n), start time (s)), 2 sinusoid (amplitude (n), frequency (Hz), phase (rad)).
    """
    n = torque.size
    if friction[2, 1] != 0.0:
        for j in range(n):
            torque[j] = torque[j] + (friction[0, j] * qd[j] + friction[1, j] * np.tanh(qd[j] / friction[2, 0]))
    if load_kind == LOAD_STEP:
        if t >= load[n]:
            for j in range(n):
                torque[j] = torque[j] + load[j]
    elif load_kind == LOAD_SINUSOID:
        wave = np.sin(2.0 * np.pi * load[n] * t + load[n + 1])
        for j in range(n):
            torque[j] = torque[j] + load[j] * wave


@njit(cache=True, inline="always", error_model="numpy")
def ldl_solve(matrix, rhs, out):
    """``out = matrix^-1 rhs`` for a symmetric positive definite ``matrix`` (n, n), by ``L diag(d) L^T``.

    Square-root free; ``matrix``'s lower triangle is overwritten with L (below the diagonal) and d (on it).
    """
    n = rhs.size
    for j in range(n):
        pivot = matrix[j, j]
        for k in range(j):
            pivot -= matrix[j, k] * matrix[j, k] * matrix[k, k]
        matrix[j, j] = pivot
        inverse = 1.0 / pivot
        for i in range(j + 1, n):
            s = matrix[i, j]
            for k in range(j):
                s -= matrix[i, k] * matrix[j, k] * matrix[k, k]
            matrix[i, j] = s * inverse
    for i in range(n):  # L y = rhs
        s = rhs[i]
        for k in range(i):
            s -= matrix[i, k] * out[k]
        out[i] = s
    for i in range(n):  # diag(d) w = y
        out[i] = out[i] / matrix[i, i]
    for i in range(n - 1, -1, -1):  # L^T out = w
        s = out[i]
        for k in range(i + 1, n):
            s -= matrix[k, i] * out[k]
        out[i] = s


@njit(cache=True, inline="always", error_model="numpy")
def motor_constants(motors):
    """The motors' constants per joint, shape (11, n), computed once per run.

    Rows: Jm / r^2, Km / (R r), B / r^2 + Km Kb / (R r^2), Km / r, B / r^2, R, Kb / r, 1 / L, the voltage
    side's R r / Km and (R B / Km + Kb) / r (eq. 5's Dbar and Cbar per joint), and the drive's current limit.
    ``motors`` (8, n): R (ohm), L (H), Km (N m/A), Kb (V s/rad), Jm (kg m^2), B (N m s/rad), gear ratio r and
    the current limit (A, inf: none). A derivative then divides only in its solve.
    """
    n = motors.shape[1]
    constants = np.empty((11, n))
    for j in range(n):
        resistance, inductance, km, kb = motors[0, j], motors[1, j], motors[2, j], motors[3, j]
        jm, b, r = motors[4, j], motors[5, j], motors[6, j]
        constants[0, j] = jm / (r * r)  # the reflected rotor inertia, kg m^2
        constants[1, j] = km / (resistance * r)  # joint torque per volt (quasi-static), N m/V
        constants[2, j] = b / (r * r) + km * kb / (resistance * r * r)  # damping with the back EMF, N m s/rad
        constants[3, j] = km / r  # joint torque per ampere, N m/A
        constants[4, j] = b / (r * r)
        constants[5, j] = resistance
        constants[6, j] = kb / r  # back EMF per joint speed, V s/rad
        constants[7, j] = 1.0 / inductance if inductance > 0.0 else 0.0  # (quasi-static for L = 0: not used)
        constants[8, j] = resistance * r / km  # volts per N m of joint torque, V/(N m)
        constants[9, j] = (resistance * b / km + kb) / r  # volts per joint speed, V s/rad
        constants[10, j] = motors[7, j]  # the drive's current limit, A (inf: none)
    return constants


# _nrt=False: no reference counting (as for chain_terms_work, see edrm.simulation._chain_kernels): the
# derivative allocates nothing and keeps no array past the call
@njit(cache=True, inline="always", error_model="numpy", _nrt=False, fastmath={"contract"})
def derivative_from_terms(constants, inductive, t, x, u, out, d, bias, rhs, acc, friction, load_kind, load):
    """``x' = f(t, x, u)`` of the electrically driven arm (eq. 4-5; with currents when ``inductive``).

    From the true arm's rigid-body terms at ``x`` (``d`` = D(q), ``bias`` = C q' + g: the closed loop takes them
    from :func:`~edrm.simulation._chain_kernels.chain_dynamics_at` at a sample and from
    :func:`~edrm.simulation._chain_kernels.chain_terms_near` at the other RK4 stages).

    Parameters
    ----------
    constants : numpy.ndarray, shape (11, n)
        The motors' per-joint constants (:func:`motor_constants`). With currents, a current at the drive's limit
        is held there (``i' = 0`` while the voltage would push it further: ``ElectricallyDrivenArm.derivative``).
    inductive : bool
        The state holds the armature currents (3 n entries) instead of being quasi-static (2 n).
    t : float
        s. ``x``: the state (2 n or 3 n); ``u``: the held voltages (n), V; ``out``: x' (same size as x).
    d, bias
        D (n, n) and the joint bias (n), N m: overwritten (the motors' and disturbances' terms added, then the
        factorisation).
    rhs, acc
        Scratch (n): the right-hand side and q''.
    friction, load_kind, load
        See :func:`add_joint_disturbances`.
    """
    n = constants.shape[1]
    add_joint_disturbances(bias, x[n : 2 * n], t, friction, load_kind, load)  # C q' + g + F(q') + T_l(t)
    for j in range(n):
        qd = x[n + j]
        d[j, j] += constants[0, j]  # the reflected rotor inertia: (D + Jm / r^2) q'' = joint torque
        if inductive:
            current = x[2 * n + j]
            rhs[j] = constants[3, j] * current - constants[4, j] * qd - bias[j]
            rate = (u[j] - constants[5, j] * current - constants[6, j] * qd) * constants[7, j]
            limit = constants[10, j]
            if (current >= limit and rate > 0.0) or (current <= -limit and rate < 0.0):
                rate = 0.0
            out[2 * n + j] = rate
        else:  # the quasi-static current (u - Kb q' / r) / R: Km / (R r) u - (B / r^2 + Km Kb / (R r^2)) q'
            rhs[j] = constants[1, j] * u[j] - constants[2, j] * qd - bias[j]
        out[j] = qd
    if not unrolled_ldl_solve(d, rhs, acc):  # written out for up to MAX_UNROLLED joints, else the loops
        ldl_solve(d, rhs, acc)
    for j in range(n):
        out[n + j] = acc[j]
