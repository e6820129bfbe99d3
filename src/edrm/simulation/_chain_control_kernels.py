"""The controllers of the compiled loop for URDF arms (numba), for any number of task axes m.

Every built-in controller is the nominal inner loop of eq. (11), ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``,
under an outer loop that commands the task acceleration ``v'``; they differ in the outer loop only:

* the paper's controller (eq. 14, 20, 32; the inverse-dynamics PD is its special case ``mu = [ki, 0, 0]``):
  ``v' = a0 (Vd + V') - a1 h' - a0 h`` with the corrective ``V' = -mu (z, xi, xi')`` and the filter state z;
* ``SlidingModeController``, ``TimeDelayEstimationController``, ``ActiveDisturbanceRejectionController``,
  ``FourierAdaptiveController`` (``edrm.control``, one module each, which document the laws).

They compute what those classes' ``evaluate`` and ``sampled_update`` compute, in the same order up to
round-off. A controller is passed as one tuple, ``control``, made by
:func:`edrm.simulation._compiled_chain.chain_control`::

    (kind, a0 (m), a1 (m), mu (m, p + 2), A_d (p, p), B_d (p), corrective, gains (rows, m), extra (2),
     matrices (m, 3, 5), windup, G_d (m, p or 1))

with ``kind`` one of ``edrm.simulation._kernels.KIND_*`` and, by kind, ``gains`` rows: SMC ``lambda, K,
k_s, phi`` (phi = 0: sgn); TDE ``kp, kd`` (``extra[0]`` the period T); ADRC ``kp, kd`` (``matrices`` the
observer's zero-order-hold ``[A_d | B_d]`` per axis); Fourier ``lambda, k, gamma`` (``matrices[:, 0, :2]``
the leaky law's exact decay and input factors, ``extra`` = ``w0, N``). A baseline's state is one vector in its
class's layout (``state``); the paper's controller keeps its filter in ``z`` (m, p). ``windup`` is the
controller's anti-windup (``edrm.simulation._kernels.WINDUP_*``, NONE where no state can wind up) and ``G_d``
back-calculation's zero-order-hold input (:func:`edrm.simulation._compiled.windup_arrays`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from edrm.simulation._kernels import (
    KIND_ADRC,
    KIND_FOURIER,
    KIND_PROPOSED,
    KIND_SMC,
    KIND_TDE,
    WINDUP_BACK_CALCULATION,
    WINDUP_NONE,
)


@njit(cache=True, inline="always", error_model="numpy")
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def task_command(control, t, h, velocity, hd, hdv, vd, z, state, command, errors):
    """The commanded task acceleration ``v'`` (m,) into ``command``, and ``xi = h - hd`` (eq. 18) into ``errors``.

    ``h`` (m) and ``velocity = J q'`` (m/s) are measured, ``hd``, ``hdv`` the reference model's solution and
    ``vd`` the path at time ``t`` (s); ``z`` (m, p) and ``state`` are the controllers' states (read only).
    """
    kind, a0, a1, mu, _a_d, _b_d, corrective, gains, extra, _matrices, _windup, _windup_input = control
    m = h.size
    p = z.shape[1]
    for i in range(m):
        errors[i] = h[i] - hd[i]
    if kind == KIND_PROPOSED:
        for i in range(m):
            offset = 0.0
            if corrective:
                error_rate = velocity[i] - hdv[i]
                offset = -mu[i, p] * errors[i] - mu[i, p + 1] * error_rate
                for s in range(p):
                    offset -= mu[i, s] * z[i, s]
            command[i] = a0[i] * (vd[i] + offset) - a1[i] * velocity[i] - a0[i] * h[i]  # eq. 14
        return
    for i in range(m):
        hdd = a0[i] * (vd[i] - hd[i]) - a1[i] * hdv[i]  # eq. 16
        error_rate = velocity[i] - hdv[i]
        if kind == KIND_SMC:
            sliding = error_rate + gains[0, i] * errors[i]
            phi = gains[3, i]
            switch = min(max(sliding / phi, -1.0), 1.0) if phi > 0.0 else _sign(sliding)
            command[i] = hdd - gains[0, i] * error_rate - gains[2, i] * sliding - gains[1, i] * switch
        elif kind == KIND_TDE:
            estimate = 0.0
            if state[3 * m] >= 2.0:
                estimate = (h[i] - 2.0 * state[i] + state[m + i]) / (extra[0] * extra[0]) - state[2 * m + i]
            command[i] = hdd + gains[1, i] * (hdv[i] - velocity[i]) + gains[0, i] * (hd[i] - h[i]) - estimate
        elif kind == KIND_ADRC:
            base = 3 * i
            command[i] = hdd + (-gains[0, i] * state[base] - gains[1, i] * state[base + 1] - state[base + 2])
        else:  # KIND_FOURIER
            harmonics = int(extra[1])
            base = i * (2 * harmonics + 1)
            estimate = state[base]
            for j in range(1, harmonics + 1):
                phase = extra[0] * t * j
                estimate += state[base + 2 * j - 1] * math.cos(phase) + state[base + 2 * j] * math.sin(phase)
            sliding = error_rate + gains[0, i] * errors[i]
            command[i] = hdd - gains[0, i] * error_rate - gains[1, i] * sliding - estimate


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def controller_update(control, t, h, velocity, hdv, errors, command, z, state, scratch, limited, shortfall):
    """The controller's state after one sample (its class's ``sampled_update``), in place.

    Arguments as for :func:`task_command`, with its outputs ``errors`` and ``command``; ``scratch``: p floats.
    ``limited``: the limit changed this sample's voltages; then ``shortfall`` (m) holds ``J Dbar_hat^-1 (u_s -
    u_c)`` (m/s^2) and the update is the class's ``limited_update`` (``edrm.control._anti_windup``).
    """
    kind, a0, _a1, mu, a_d, b_d, corrective, gains, extra, matrices, windup_mode, windup_input = control
    windup = windup_mode if limited else WINDUP_NONE
    m = h.size
    if kind == KIND_PROPOSED:  # the filter's zero-order-hold update (xi held over the period)
        p = z.shape[1]
        for i in range(m):
            for r in range(p):
                value = b_d[r] * errors[i]
                for s in range(p):
                    value += a_d[r, s] * z[i, s]
                scratch[r] = value
            if corrective and windup != WINDUP_NONE:
                e = shortfall[i] / a0[i]  # V'_s - V'_c
                if windup == WINDUP_BACK_CALCULATION:
                    for r in range(p):
                        scratch[r] += windup_input[i, r] * e
                else:  # conditional: the axis holds while its update widens e
                    change = 0.0
                    for s in range(p):
                        change -= mu[i, s] * (scratch[s] - z[i, s])
                    if e != 0.0 and change * e < 0.0:
                        continue
            for s in range(p):
                z[i, s] = scratch[s]
    elif kind == KIND_TDE:  # [h_k, h_(k-1), v'_k, min(seen + 1, 2)]
        for i in range(m):
            state[m + i] = state[i]
            state[i] = h[i]
            state[2 * m + i] = command[i]
            if windup != WINDUP_NONE:  # the acceleration the applied voltages command
                state[2 * m + i] += shortfall[i]
        state[3 * m] = min(state[3 * m] + 1.0, 2.0)
    elif kind == KIND_ADRC:  # the observer's zero-order-hold update, [xi, v' - hd''] held
        for i in range(m):
            base = 3 * i
            z0, z1, z2 = state[base], state[base + 1], state[base + 2]
            offset = -gains[0, i] * z0 - gains[1, i] * z1 - z2
            for row in range(3):
                state[base + row] = (
                    matrices[i, row, 0] * z0 + matrices[i, row, 1] * z1 + matrices[i, row, 2] * z2
                    + matrices[i, row, 3] * errors[i] + matrices[i, row, 4] * offset
                )  # fmt: skip
                if windup != WINDUP_NONE:  # the observer takes the achieved input
                    state[base + row] += matrices[i, row, 4] * shortfall[i]
    elif kind == KIND_FOURIER:  # the leaky adaptation law's exact update, gamma z(t) s held
        harmonics = int(extra[1])
        n_basis = 2 * harmonics + 1
        for i in range(m):
            sliding = (velocity[i] - hdv[i]) + gains[0, i] * errors[i]
            drive = gains[2, i] * sliding
            decay, factor = matrices[i, 0, 0], matrices[i, 0, 1]
            base = i * n_basis
            if windup != WINDUP_NONE and windup != WINDUP_BACK_CALCULATION and shortfall[i] != 0.0:
                # conditional: the axis's weights hold while their update takes the command further away
                change = -(decay * state[base] + factor * drive - state[base])
                for j in range(1, harmonics + 1):
                    phase = extra[0] * t * j
                    cj, sj = math.cos(phase), math.sin(phase)
                    old_c, old_s = state[base + 2 * j - 1], state[base + 2 * j]
                    change -= (decay * old_c + factor * (drive * cj) - old_c) * cj
                    change -= (decay * old_s + factor * (drive * sj) - old_s) * sj
                if change * shortfall[i] < 0.0:
                    continue
            correction = 0.0  # back-calculation: adapt on s - d / k
            if windup == WINDUP_BACK_CALCULATION:
                correction = gains[2, i] * (shortfall[i] / gains[1, i])
            state[base] = decay * state[base] + factor * drive
            if windup == WINDUP_BACK_CALCULATION:
                state[base] -= factor * correction
            for j in range(1, harmonics + 1):
                phase = extra[0] * t * j
                state[base + 2 * j - 1] = decay * state[base + 2 * j - 1] + factor * (drive * math.cos(phase))
                state[base + 2 * j] = decay * state[base + 2 * j] + factor * (drive * math.sin(phase))
                if windup == WINDUP_BACK_CALCULATION:
                    state[base + 2 * j - 1] -= factor * (correction * math.cos(phase))
                    state[base + 2 * j] -= factor * (correction * math.sin(phase))
    # KIND_SMC: no states


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def nominal_voltages(constants, d_hat, bias_hat, qd, joint_acceleration, out):
    """``u = Dbar_hat q'' + Cbar_hat`` (eq. 5 and 11) into ``out`` (n), V.

    ``d_hat`` (n, n) and ``bias_hat`` (n) are the nominal arm's ``D`` and joint bias (friction and load
    included) at the measured state, link side; ``constants`` the nominal motors' per-joint constants
    (:func:`edrm.simulation._chain_plant_kernels.motor_constants`).
    """
    n = qd.size
    for j in range(n):
        total = bias_hat[j] + constants[0, j] * joint_acceleration[j]  # (D + Jm / r^2) q'' + bias
        for i in range(n):
            total += d_hat[j, i] * joint_acceleration[i]
        out[j] = constants[8, j] * total + constants[9, j] * qd[j]


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def lu_factor(matrix, pivots):
    """Gaussian elimination with partial pivoting of ``matrix`` (m, m) in place; returns ``|det matrix|``.

    Leaves U in the upper triangle, the multipliers below it and the pivot row of each column in ``pivots``
    (m floats) for :func:`lu_solve_factored`. Returns 0 at the first zero pivot, where it stops.
    """
    n = matrix.shape[0]
    det = 1.0
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(matrix[row, col]) > abs(matrix[pivot, col]):
                pivot = row
        pivots[col] = pivot
        if matrix[pivot, col] == 0.0:
            return 0.0
        if pivot != col:
            for k in range(col, n):
                matrix[col, k], matrix[pivot, k] = matrix[pivot, k], matrix[col, k]
        det *= matrix[col, col]
        for row in range(col + 1, n):
            factor = matrix[row, col] / matrix[col, col]
            matrix[row, col] = factor
            for k in range(col + 1, n):
                matrix[row, k] -= factor * matrix[col, k]
    return abs(det)


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def lu_solve_factored(matrix, pivots, rhs, out):
    """``out = A^-1 rhs`` from :func:`lu_factor`'s ``matrix`` and ``pivots`` (``rhs`` overwritten).

    Gaussian elimination of the right-hand side with the factorisation's row swaps and multipliers, then back
    substitution: for a non-singular A the operations of one elimination of ``[A | rhs]``.
    """
    n = rhs.size
    for col in range(n):
        pivot = int(pivots[col])
        if pivot != col:
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for row in range(col + 1, n):
            rhs[row] -= matrix[row, col] * rhs[col]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for k in range(i + 1, n):
            s -= matrix[i, k] * out[k]
        out[i] = s / matrix[i, i]


@njit(cache=True, inline="always", error_model="numpy")
def regular_by_bound(det, frobenius_sq, m, threshold):
    """True when ``sigma_min / sigma_max >= threshold`` for sure, from ``|det J|`` and ``|J|_F^2`` of a square J (m, m).

    ``sigma_max <= F`` and, since the product of the other m - 1 singular values is at most
    ``(F^2 / (m - 1))^((m - 1) / 2)`` (the AM-GM inequality on their squares), ``sigma_min >= |det J| /
    (F^2 / (m - 1))^((m - 1) / 2)``. False when that lower bound on the ratio is below ``threshold`` (or not
    finite): then an SVD decides.
    """
    others = (frobenius_sq / (m - 1)) ** (0.5 * (m - 1))
    return det >= threshold * np.sqrt(frobenius_sq) * others


@njit(cache=True, error_model="numpy")
def singular_value_ratio(jac):
    """``sigma_min / sigma_max`` of ``jac`` (m, m) by an SVD (allocates)."""
    singular = np.linalg.svd(jac)[1]
    return singular[jac.shape[0] - 1] / singular[0]
