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
class's layout (``state``); the paper's controller keeps its filter in ``z`` (m p, axis by axis). ``windup`` is the
controller's anti-windup (``edrm.control._anti_windup.WINDUP_*``, NONE where no state can wind up) and ``G_d``
back-calculation's zero-order-hold input (:func:`edrm.simulation._compiled.windup_arrays`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from edrm.control._adrc import adrc_command, adrc_update
from edrm.control._anti_windup import WINDUP_NONE
from edrm.control._fourier_adaptive import fourier_command, fourier_estimate, fourier_update
from edrm.control._law import inverse_dynamics_voltages, lu_factor, lu_solve_factored
from edrm.control._proposed import filter_update, robust_command
from edrm.control._sliding_mode import sliding_mode_command
from edrm.control._time_delay import time_delay_command, time_delay_count, time_delay_estimate, time_delay_update
from edrm.simulation._kernels import KIND_ADRC, KIND_FOURIER, KIND_PROPOSED, KIND_SMC, KIND_TDE


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def task_command(control, t, h, velocity, hd, hdv, vd, hdd, z, state, command, errors):
    """The commanded task acceleration ``v'`` (m,) into ``command``, and ``xi = h - hd`` (eq. 18) into ``errors``.

    ``h`` (m) and ``velocity = J q'`` (m/s) are measured, ``hd``, ``hdv`` the reference model's solution and
    ``vd`` the path at time ``t`` (s), ``hdd`` the reference model's ``hd''`` (eq. 16, computed once by the loop);
    ``z`` (m p, axis by axis) and ``state`` are the controllers' states (read only). Each axis is its
    controller's law (``edrm.control``, one module each).
    """
    kind, a0, a1, mu, a_d, _b_d, corrective, gains, extra, _matrices, _windup, _windup_input = control
    m = h.size
    p = a_d.shape[0]
    if kind == KIND_PROPOSED:  # its own loop: the paper's controller is the one most runs use
        for i in range(m):
            errors[i] = h[i] - hd[i]
            command[i] = robust_command(
                a0[i], a1[i], mu, i, corrective, h[i], velocity[i], errors[i], velocity[i] - hdv[i], vd[i], z, i * p
            )  # eq. 14
        return
    harmonics = int(extra[1])
    for i in range(m):
        errors[i] = h[i] - hd[i]
        error_rate = velocity[i] - hdv[i]
        if kind == KIND_SMC:
            command[i] = sliding_mode_command(
                gains[0, i], gains[1, i], gains[2, i], gains[3, i], errors[i], error_rate, hdd[i]
            )
        elif kind == KIND_TDE:
            estimate = time_delay_estimate(extra[0], h[i], state, 0, m, i)
            command[i] = time_delay_command(
                gains[0, i], gains[1, i], h[i], velocity[i], hd[i], hdv[i], hdd[i], estimate
            )
        elif kind == KIND_ADRC:
            command[i] = adrc_command(gains[0, i], gains[1, i], hdd[i], state, 3 * i)
        else:  # KIND_FOURIER
            estimate = fourier_estimate(state, i * (2 * harmonics + 1), harmonics, extra[0], t)
            command[i] = fourier_command(gains[0, i], gains[1, i], errors[i], error_rate, hdd[i], estimate)


@njit(
    cache=True, inline="always", error_model="numpy", _nrt=False
)  # allocates nothing: no reference counting (see _chain_kernels)
def controller_update(control, t, h, velocity, hdv, errors, command, z, state, scratch, limited, shortfall):
    """The controller's state after one sample (its class's ``sampled_update``), in place: its law per axis.

    Arguments as for :func:`task_command`, with its outputs ``errors`` and ``command``; ``scratch``: p floats.
    ``limited``: the limit changed this sample's voltages; then ``shortfall`` (m) holds ``J Dbar_hat^-1 (u_s -
    u_c)`` (m/s^2) and the update is the class's ``limited_update`` (``edrm.control._anti_windup``).
    """
    kind, a0, _a1, mu, a_d, b_d, corrective, gains, extra, matrices, windup_mode, windup_input = control
    windup = windup_mode if limited else WINDUP_NONE
    m = h.size
    if kind == KIND_PROPOSED:  # the filter's zero-order-hold update (xi held over the period)
        p = a_d.shape[0]
        filter_windup = windup if corrective else WINDUP_NONE
        for i in range(m):
            command_shortfall = shortfall[i] / a0[i] if filter_windup != WINDUP_NONE else 0.0  # V'_s - V'_c
            filter_update(
                a_d, b_d, mu, i, z, i * p, errors[i], filter_windup, command_shortfall, windup_input, scratch
            )  # fmt: skip
    elif kind == KIND_TDE:  # [h_k, h_(k-1), v'_k, min(seen + 1, 2)]
        for i in range(m):
            time_delay_update(state, 0, m, i, h[i], command[i], shortfall[i] if windup != WINDUP_NONE else 0.0)
        time_delay_count(state, 0, m)
    elif kind == KIND_ADRC:  # the observer's zero-order-hold update, [xi, v' - hd''] held
        for i in range(m):
            adrc_update(matrices, i, gains[0, i], gains[1, i], state, 3 * i, errors[i], windup, shortfall[i])
    elif kind == KIND_FOURIER:  # the leaky adaptation law's exact update, gamma z(t) s held
        harmonics = int(extra[1])
        for i in range(m):
            fourier_update(
                state, i * (2 * harmonics + 1), harmonics, extra[0], t, gains[0, i], gains[1, i], gains[2, i],
                matrices[i, 0, 0], matrices[i, 0, 1], errors[i], velocity[i] - hdv[i], windup, shortfall[i],
            )  # fmt: skip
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
        for s in range(law_state[0].size):
            row[s] = law_state[0][s]
    else:
        for s in range(law_state[1].size):
            row[s] = law_state[1][s]
