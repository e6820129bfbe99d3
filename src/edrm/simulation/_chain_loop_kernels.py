"""The compiled closed loop for any serial arm (numba): sampled-data control, zero-order hold, RK4.

It runs what the readable simulator runs (``edrm.simulation._simulator``), in the same order, for an
electrically driven URDF arm whose rigid-body terms come from
:func:`edrm.simulation._chain_kernels.chain_terms_work` (one recursive pass over the exported chain, with
workspaces made once per run), and the paper's controller (eq. 11, 14, 20, 32; the inverse-dynamics PD as
its special case mu = [ki, 0, 0]). The reference model's solution and the path
are computed before the run (the same arrays as the readable path's); the metrics are computed afterwards
from the logs. The robot is data: one compiled loop serves every arm.

Status codes are those of the two-link core (``edrm.simulation._kernels.STATUS_*``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from edrm.simulation._chain_kernels import WORK_COLUMNS, chain_terms_work
from edrm.simulation._kernels import (
    STATUS_NONFINITE_STATE,
    STATUS_NONFINITE_VOLTAGE,
    STATUS_OK,
    STATUS_RUNAWAY,
    STATUS_SINGULAR,
)


@njit(cache=True, error_model="numpy")
def _cholesky_solve(matrix, rhs, out):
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
def _plant_derivative(model, motors, inductive, t, x, u, out, scratch, friction, load_kind, load):
    """``x' = f(t, x, u)`` of the electrically driven arm (eq. 4-5; with currents when ``inductive``).

    ``scratch``: the arrays (D, bias, right-hand side, q'', unused h, unused J, workspace) made once per run.
    ``friction`` (3, n): viscous coefficients, Coulomb levels, and in the last row the smoothing speed and a
    flag (1: friction on, 0: off); ``load_kind``
    0 none, 1 step (``load`` = level (n), start time), 2 sinusoid (amplitude (n), frequency, phase).
    """
    scratch_d, scratch_bias, rhs, acc, dummy_h, dummy_j, work = scratch
    n = motors.shape[1]
    q = x[:n]
    qd = x[n : 2 * n]
    chain_terms_work(model, q, qd, False, scratch_d, scratch_bias, dummy_h, dummy_j, dummy_h, work)
    # the joint bias C q' + g + F(q') + T_l(t), added in the readable path's order
    if friction[2, 1] != 0.0:  # friction on (decided once per run, not at every stage)
        for j in range(n):
            scratch_bias[j] = scratch_bias[j] + (
                friction[0, j] * qd[j] + friction[1, j] * np.tanh(qd[j] / friction[2, 0])
            )
    if load_kind == 1:
        if t >= load[n]:
            for j in range(n):
                scratch_bias[j] = scratch_bias[j] + load[j]
    elif load_kind == 2:
        wave = np.sin(2.0 * np.pi * load[n] * t + load[n + 1])
        for j in range(n):
            scratch_bias[j] = scratch_bias[j] + load[j] * wave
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
    _cholesky_solve(scratch_d, rhs, acc)
    for j in range(n):
        out[n + j] = acc[j]


@njit(cache=True, error_model="numpy")
def _lu_solve(matrix, rhs, out):
    """``out = matrix^-1 rhs`` by Gaussian elimination with partial pivoting; ``matrix``, ``rhs`` overwritten.

    Returns False when a pivot is zero (a singular matrix).
    """
    n = rhs.size
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(matrix[row, col]) > abs(matrix[pivot, col]):
                pivot = row
        if matrix[pivot, col] == 0.0:
            return False
        if pivot != col:
            for k in range(n):
                matrix[col, k], matrix[pivot, k] = matrix[pivot, k], matrix[col, k]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for row in range(col + 1, n):
            factor = matrix[row, col] / matrix[col, col]
            for k in range(col, n):
                matrix[row, k] -= factor * matrix[col, k]
            rhs[row] -= factor * rhs[col]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for k in range(i + 1, n):
            s -= matrix[i, k] * out[k]
        out[i] = s / matrix[i, i]
    return True


@njit(cache=True, error_model="numpy")
def _needs_svd(jac, work, inverse, threshold):
    """False when ``sigma_min / sigma_max >= threshold`` for sure, from Frobenius norms (no SVD needed).

    ``sigma_max <= |J|_F`` and ``sigma_min = 1 / |J^-1|_2 >= 1 / |J^-1|_F``, so the ratio is at least
    ``1 / (|J|_F |J^-1|_F)``; only when that bound is below the threshold does the exact test (an SVD) decide.
    """
    m = jac.shape[0]
    for i in range(m):
        for j in range(m):
            work[i, j] = jac[i, j]
            inverse[i, j] = 1.0 if i == j else 0.0
    # Gauss-Jordan with partial pivoting: inverse <- J^-1
    for col in range(m):
        pivot = col
        for row in range(col + 1, m):
            if abs(work[row, col]) > abs(work[pivot, col]):
                pivot = row
        if work[pivot, col] == 0.0:
            return True
        if pivot != col:
            for k in range(m):
                work[col, k], work[pivot, k] = work[pivot, k], work[col, k]
                inverse[col, k], inverse[pivot, k] = inverse[pivot, k], inverse[col, k]
        scale = 1.0 / work[col, col]
        for k in range(m):
            work[col, k] *= scale
            inverse[col, k] *= scale
        for row in range(m):
            if row != col:
                factor = work[row, col]
                if factor != 0.0:
                    for k in range(m):
                        work[row, k] -= factor * work[col, k]
                        inverse[row, k] -= factor * inverse[col, k]
    norm = 0.0
    norm_inverse = 0.0
    for i in range(m):
        for j in range(m):
            norm += jac[i, j] * jac[i, j]
            norm_inverse += inverse[i, j] * inverse[i, j]
    bound = 1.0 / np.sqrt(norm * norm_inverse)
    return not (bound >= threshold)  # NaN or a small bound: ask the SVD


@njit(cache=True, error_model="numpy")
def run_chain(
    plant, plant_motors, nominal, nominal_motors, a0, a1, mu, a_d, b_d, corrective, reference, path, period,
    substeps, limit, max_speed, threshold, orientation_scale, delay, friction, load_kind, load, x0, log_x, log_h,
    log_u, log_z,
):  # fmt: skip
    """One closed-loop run; returns ``(status, samples logged)`` and leaves the last state in ``log_x``'s row.

    Parameters
    ----------
    plant, nominal : ChainModel
        The true arm and the controller's model (same geometry; masses may differ).
    plant_motors, nominal_motors : numpy.ndarray, shape (7, n)
        Per-joint R, L, Km, Kb, Jm, B, r (the nominal model's L is not used: it is quasi-static).
    a0, a1 : numpy.ndarray, shape (m,)
        Outer-loop and reference-model gains (eq. 14, 16).
    mu : numpy.ndarray, shape (m, p + 2)
        Corrective gains (eq. 32).
    a_d, b_d : numpy.ndarray, shapes (p, p) and (p,)
        The corrective filter's zero-order-hold discretisation over one period.
    corrective : bool
        Whether the corrective term is on.
    reference : numpy.ndarray, shape (N + 1, 2 m)
        ``[hd, hd']`` at the control instants (the reference model's exact solution).
    path : numpy.ndarray, shape (N + 1, m)
        ``Vd`` at the control instants.
    period : float
        s. ``substeps``: RK4 steps per period.
    limit : float
        Voltage limit, V (inf for none). ``max_speed`` rad/s; ``threshold``: the singularity stop.
    orientation_scale : float
        Length (m) the orientation rows of J are multiplied by for the singularity test (1 for position tasks).
    delay : bool
        Voltages applied one sample after they are computed.
    friction, load_kind, load
        The plant's joint friction and load torque (see ``_plant_derivative``).
    x0 : numpy.ndarray, shape (state_size,)
    log_x, log_h, log_u, log_z : numpy.ndarray
        Logs, shapes (N + 2, state_size) (the extra row receives the state a failure stopped at), (N + 1, m),
        (N + 1, n), (N + 1, m p).
    """
    n = plant_motors.shape[1]
    m = a0.size
    p = a_d.shape[0]
    samples = reference.shape[0]
    size = x0.size
    inductive = size == 3 * n
    x = x0.copy()
    z = np.zeros((m, p))
    u = np.zeros(n)
    held = np.zeros(n)
    delayed = np.zeros(n)
    d_hat = np.zeros((n, n))
    bias_hat = np.zeros(n)
    h = np.zeros(m)
    jac = np.zeros((m, n))
    jdqd = np.zeros(m)
    scaled = np.zeros((m, n))
    work = np.zeros((m, n))
    rhs_m = np.zeros(m)
    qacc = np.zeros(n)
    scratch_d = np.zeros((n, n))
    scratch_bias = np.zeros(n)
    rhs = np.zeros(n)
    acc = np.zeros(n)
    dummy_h = np.zeros(m)
    dummy_j = np.zeros((m, n))
    errors = np.zeros(m)
    updated = np.zeros(p)
    work_plant = np.empty((n, WORK_COLUMNS + n))
    scratch = (scratch_d, scratch_bias, rhs, acc, dummy_h, dummy_j, work_plant)
    inverse_work = np.empty((m, m))
    inverse = np.empty((m, m))
    work_nominal = np.empty((n, WORK_COLUMNS + n))
    k1 = np.zeros(size)
    k2 = np.zeros(size)
    k3 = np.zeros(size)
    k4 = np.zeros(size)
    stage = np.zeros(size)
    step = period / substeps
    for k in range(samples):
        # -- the state checks of the readable path's state_failure, in its order
        for i in range(size):
            if not np.isfinite(x[i]):
                log_x[k] = x
                return STATUS_NONFINITE_STATE, k
        for j in range(n):
            if abs(x[n + j]) > max_speed:
                log_x[k] = x
                return STATUS_RUNAWAY, k
        q = x[:n]
        qd = x[n : 2 * n]
        chain_terms_work(nominal, q, qd, True, d_hat, bias_hat, h, jac, jdqd, work_nominal)
        for i in range(m):
            factor = orientation_scale if i >= 3 else 1.0
            for j in range(n):
                scaled[i, j] = jac[i, j] * factor
        if _needs_svd(scaled, inverse_work, inverse, threshold):
            singular = np.linalg.svd(scaled)[1]
            if singular[m - 1] / singular[0] < threshold:
                log_x[k] = x
                return STATUS_SINGULAR, k
        # -- the controller (eq. 11, 14, 18, 20, 32)
        for i in range(m):
            velocity = 0.0
            for j in range(n):
                velocity += jac[i, j] * qd[j]
            error = h[i] - reference[k, i]
            error_rate = velocity - reference[k, m + i]
            offset = 0.0
            if corrective:
                offset = -mu[i, p] * error - mu[i, p + 1] * error_rate
                for s in range(p):
                    offset -= mu[i, s] * z[i, s]
            command = path[k, i] + offset
            rhs_m[i] = a0[i] * command - a1[i] * velocity - a0[i] * h[i] - jdqd[i]
            for j in range(n):
                work[i, j] = jac[i, j]
            errors[i] = error  # xi, kept for the filter update below
        if not _lu_solve(work, rhs_m, qacc):
            log_x[k] = x
            return STATUS_SINGULAR, k
        for j in range(n):
            resistance, km, kb, jm, b, r = (
                nominal_motors[0, j],
                nominal_motors[2, j],
                nominal_motors[3, j],
                nominal_motors[4, j],
                nominal_motors[5, j],
                nominal_motors[6, j],
            )
            total = bias_hat[j] + jm / (r * r) * qacc[j]
            for i in range(n):
                total += d_hat[j, i] * qacc[i]
            value = resistance * r / km * total + (resistance * b / km + kb) / r * qd[j]
            u[j] = min(max(value, -limit), limit)
        for j in range(n):
            if not np.isfinite(u[j]):
                log_x[k] = x
                return STATUS_NONFINITE_VOLTAGE, k
        if delay:
            for j in range(n):
                u[j], delayed[j] = delayed[j], u[j]
        log_x[k] = x
        for i in range(m):
            log_h[k, i] = h[i]
            for s in range(p):
                log_z[k, i * p + s] = z[i, s]
        for j in range(n):
            log_u[k, j] = u[j]
        if k == samples - 1:
            break
        # -- the filter update (zero-order hold of xi over the period) and the plant over the period
        for i in range(m):
            for r_ in range(p):
                value = b_d[r_] * errors[i]
                for s in range(p):
                    value += a_d[r_, s] * z[i, s]
                updated[r_] = value
            for s in range(p):
                z[i, s] = updated[s]
        for j in range(n):
            held[j] = u[j]
        for sub in range(substeps):
            start = k * period + sub * step
            _plant_derivative(
                plant, plant_motors, inductive, start + 0.0, x, held, k1, scratch, friction, load_kind, load
            )
            for i in range(size):
                stage[i] = x[i] + 0.5 * step * k1[i]
            _plant_derivative(
                plant, plant_motors, inductive, start + 0.5 * step, stage, held, k2, scratch, friction, load_kind, load
            )
            for i in range(size):
                stage[i] = x[i] + 0.5 * step * k2[i]
            _plant_derivative(
                plant, plant_motors, inductive, start + 0.5 * step, stage, held, k3, scratch, friction, load_kind, load
            )
            for i in range(size):
                stage[i] = x[i] + step * k3[i]
            _plant_derivative(
                plant, plant_motors, inductive, start + step, stage, held, k4, scratch, friction, load_kind, load
            )
            for i in range(size):
                x[i] = x[i] + (step / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return STATUS_OK, samples
