"""The electrically driven URDF arm's state derivative for the compiled loop (numba): eq. (4)-(5).

The rigid-body terms come from :func:`edrm.simulation._chain_kernels.chain_terms_work`; this module adds the
joint friction, the load torque, the motors' reflected rotor inertia and the armature (quasi-static, or with
inductance), and solves for q''. It computes what ``ElectricallyDrivenArm.derivative`` computes, in the same
order up to round-off. Division follows IEEE rules (``error_model="numpy"``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from edrm.simulation._chain_kernels import chain_terms_work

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
def cholesky_solve(matrix, rhs, out):
    """``out = matrix^-1 rhs`` for a symmetric positive definite ``matrix`` (n, n); ``matrix`` is overwritten."""
    n = rhs.size
    for j in range(n):
        s = matrix[j, j]
        for k in range(j):
            s -= matrix[j, k] * matrix[j, k]
        matrix[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = matrix[i, j]
            for k in range(j):
                s -= matrix[i, k] * matrix[j, k]
            matrix[i, j] = s / matrix[j, j]
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= matrix[i, k] * out[k]
        out[i] = s / matrix[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= matrix[k, i] * out[k]
        out[i] = s / matrix[i, i]


@njit(cache=True, error_model="numpy")
def plant_derivative(model, motors, inductive, t, x, u, out, scratch, friction, load_kind, load):
    """``x' = f(t, x, u)`` of the electrically driven arm (eq. 4-5; with currents when ``inductive``).

    Parameters
    ----------
    model : ChainModel
        The true arm.
    motors : numpy.ndarray, shape (7, n)
        Per joint R (ohm), L (H), Km (N m/A), Kb (V s/rad), Jm (kg m^2), B (N m s/rad), r (gear ratio).
    inductive : bool
        The state holds the armature currents (3 n entries) instead of being quasi-static (2 n).
    t : float
        s. ``x``: the state (2 n or 3 n); ``u``: the held voltages (n), V; ``out``: x' (same size as x).
    scratch : tuple
        Arrays (D (n, n), bias (n), right-hand side (n), q'' (n), unused h, unused J, workspace) made once per run.
    friction, load_kind, load
        See :func:`add_joint_disturbances`.
    """
    scratch_d, scratch_bias, rhs, acc, dummy_h, dummy_j, work = scratch
    n = motors.shape[1]
    q = x[:n]
    qd = x[n : 2 * n]
    chain_terms_work(model, q, qd, False, scratch_d, scratch_bias, dummy_h, dummy_j, dummy_h, work)
    add_joint_disturbances(scratch_bias, qd, t, friction, load_kind, load)  # C q' + g + F(q') + T_l(t)
    for j in range(n):
        resistance, inductance, km, kb, jm, b, r = (
            motors[0, j],
            motors[1, j],
            motors[2, j],
            motors[3, j],
            motors[4, j],
            motors[5, j],
            motors[6, j],
        )
        scratch_d[j, j] += jm / (r * r)  # the reflected rotor inertia
        if inductive:
            rhs[j] = km * x[2 * n + j] / r - b * qd[j] / (r * r) - scratch_bias[j]
            out[2 * n + j] = (u[j] - resistance * x[2 * n + j] - kb * qd[j] / r) / inductance
        else:
            # Dbar q'' = u - Cbar with Dbar = diag(R r / Km) (D + Jm / r^2): divide the row by R r / Km
            cbar = (resistance * b / km + kb) / r * qd[j] + resistance * r / km * scratch_bias[j]
            rhs[j] = (u[j] - cbar) * km / (resistance * r)
        out[j] = qd[j]
    cholesky_solve(scratch_d, rhs, acc)
    for j in range(n):
        out[n + j] = acc[j]
