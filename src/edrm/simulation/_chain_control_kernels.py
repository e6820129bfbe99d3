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

from edrm.control._law import inverse_dynamics_voltages, lu_factor, lu_solve_factored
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
def task_command(control, t, h, velocity, hd, hdv, vd, hdd, z, state, command, errors):
    """The commanded task acceleration ``v'`` (m,) into ``command``, and ``xi = h - hd`` (eq. 18) into ``errors``.

    ``h`` (m) and ``velocity = J q'`` (m/s) are measured, ``hd``, ``hdv`` the reference model's solution and
    ``vd`` the path at time ``t`` (s), ``hdd`` the reference model's ``hd''`` (eq. 16, computed once by the loop);
    ``z`` (m, p) and ``state`` are the controllers' states (read only).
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
        error_rate = velocity[i] - hdv[i]
        if kind == KIND_SMC:
            sliding = error_rate + gains[0, i] * errors[i]
            phi = gains[3, i]
            switch = min(max(sliding / phi, -1.0), 1.0) if phi > 0.0 else _sign(sliding)
            command[i] = hdd[i] - gains[0, i] * error_rate - gains[2, i] * sliding - gains[1, i] * switch
        elif kind == KIND_TDE:
            estimate = 0.0
            if state[3 * m] >= 2.0:
                estimate = (h[i] - 2.0 * state[i] + state[m + i]) / (extra[0] * extra[0]) - state[2 * m + i]
            command[i] = hdd[i] + gains[1, i] * (hdv[i] - velocity[i]) + gains[0, i] * (hd[i] - h[i]) - estimate
        elif kind == KIND_ADRC:
            base = 3 * i
            command[i] = hdd[i] + (-gains[0, i] * state[base] - gains[1, i] * state[base + 1] - state[base + 2])
        else:  # KIND_FOURIER
            harmonics = int(extra[1])
            base = i * (2 * harmonics + 1)
            estimate = state[base]
            for j in range(1, harmonics + 1):
                phase = extra[0] * t * j
                estimate += state[base + 2 * j - 1] * math.cos(phase) + state[base + 2 * j] * math.sin(phase)
            sliding = error_rate + gains[0, i] * errors[i]
            command[i] = hdd[i] - gains[0, i] * error_rate - gains[1, i] * sliding - estimate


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


# -- the built-in controllers as one law of the compiled loop (edrm.simulation._chain_loop_kernels) -----------
# ``law_state`` is ``(z (m, p), state, command (m), errors (m), updated (max(p, 1)), joint acceleration (n),
# windup matrix (n, n), its pivots (n), windup rhs (n), windup joint (n), shortfall (m))``
# (:func:`edrm.simulation._compiled_chain.builtin_law_state`).


@njit(error_model="numpy", _nrt=False)
def builtin_voltages(control, t, view, reference, law_state, out):
    """Every built-in controller's voltages: its outer loop (:func:`task_command`) under the inner loop (eq. 11)."""
    # the law's arrays passed as law_state[i], not unpacked first: numba 0.68 inlining task_command and
    # controller_update into a function that unpacked them lost a write to one of them (the TDE's counter)
    task_command(
        control, t, view.h, view.velocity, reference.position, reference.velocity, reference.path,
        reference.acceleration, law_state[0], law_state[1], law_state[2], law_state[3],
    )  # fmt: skip
    inverse_dynamics_voltages(view, law_state[2], law_state[5], out)


@njit(error_model="numpy", _nrt=False)
def builtin_update(control, t, period, view, reference, law_state, asked, applied, limited):
    """Every built-in controller's update (:func:`controller_update`), with its anti-windup's shortfall.

    On a limited sample the shortfall is ``J Dbar_hat^-1 (u_s - u_c)`` (m/s^2), ``Dbar_hat = diag(R r / Km) (D_hat +
    diag(Jm / r^2))``: the task acceleration the applied voltages miss (``edrm.control._anti_windup``).
    """
    shortfall = law_state[10]
    if limited and control[10] != WINDUP_NONE:
        matrix, pivots, rhs, joint = law_state[6], law_state[7], law_state[8], law_state[9]
        n = view.qd.size
        for i in range(n):
            for j in range(n):
                matrix[i, j] = view.inertia[i, j]
            matrix[i, i] += view.rotor_inertia[i]
            rhs[i] = (applied[i] - asked[i]) / view.torque_gain[i]
        lu_factor(matrix, pivots)
        lu_solve_factored(matrix, pivots, rhs, joint)
        for i in range(view.h.size):
            value = 0.0
            for j in range(n):
                value += view.jacobian[i, j] * joint[j]
            shortfall[i] = value
    controller_update(
        control,
        t,
        view.h,
        view.velocity,
        reference.velocity,
        law_state[3],
        law_state[2],
        law_state[0],
        law_state[1],
        law_state[4],
        limited,
        shortfall,
    )


@njit(error_model="numpy", _nrt=False)
def builtin_state_row(control, law_state, row):
    """The logged controller state: the paper's filter z (m, p) row by row, or a baseline's state vector."""
    if control[0] == KIND_PROPOSED:
        p = law_state[0].shape[1]
        for i in range(law_state[0].shape[0]):
            for s in range(p):
                row[i * p + s] = law_state[0][i, s]
    else:
        for s in range(law_state[1].size):
            row[s] = law_state[1][s]
