"""The compiled simulation core (numba): the built-in two-link arm, PMDC motors, reference model,
the paper's controller and sampled-data RK4, with the metrics accumulated on the fly.

It computes exactly what the readable path computes (``ElectricallyDrivenArm.derivative``,
``TaskSpaceRobustController.evaluate`` / ``sampled_update``, ``ReferenceModel.solve``,
``simulate_closed_loop``), in the same order, with scalar code and preallocated buffers instead of
small numpy arrays. ``tests/test_compiled.py`` holds the two to 1e-9.

Division follows IEEE rules (``error_model="numpy"``): a zero denominator gives inf or nan,
which the run's finiteness checks report, instead of raising. Small helpers are ``inline="always"``: a call between separately compiled numba functions costs
tens of nanoseconds (reference counting of the array arguments), more than the arithmetic.

A plant is passed as a *pack*: one float vector with the layout below, so that a Monte Carlo
trial is a pack with some entries scaled. Everything is ``cache=True``: compiled once per
installation, loaded from numba's cache by later processes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- layout of a plant pack -------------------------------------------------------------------
ARM_L1, ARM_L2, ARM_M1, ARM_M2, ARM_GRAVITY = 0, 1, 2, 3, 4
MOTOR_R, MOTOR_L, MOTOR_KM, MOTOR_KB, MOTOR_JM, MOTOR_B, MOTOR_GEAR = 5, 7, 9, 11, 13, 15, 17  # two joints each
FRICTION_VISCOUS, FRICTION_COULOMB, FRICTION_SCALE = 19, 21, 23
LOAD_KIND, LOAD_PARAMETERS = 24, 25  # kind: 0 none, 1 step (level1, level2, start), 2 sinusoid (amp1, amp2, f, phase)
PACK_SIZE = 31

LOAD_NONE, LOAD_STEP, LOAD_SINUSOID = 0, 1, 2
PATH_CIRCLE, PATH_POINT = 0, 1

# -- status codes of a run --------------------------------------------------------------------
STATUS_OK, STATUS_NONFINITE_STATE, STATUS_RUNAWAY, STATUS_SINGULAR, STATUS_NONFINITE_VOLTAGE = 0, 1, 2, 3, 4

# -- metrics accumulated by the core (indices into its metrics vector) ------------------------
N_METRIC_SUMS = 8  # sum task err^2, max task err, sum path err^2, max path err, max |u|, sum u^2, total variation, samples


# -- constants derived from a pack once per run (they spare the hot loop its divisions) --------
D_GAIN, D_VELOCITY, D_ROTOR, D_TORQUE, D_MOTOR_DAMPING, D_REFLECTED, D_INV_L, D_BACK_EMF = 0, 2, 4, 6, 8, 10, 12, 14
D_INERTIA_0, D_INERTIA_COS, D_INERTIA_12, D_INERTIA_22, D_CORIOLIS, D_GRAVITY_1, D_GRAVITY_2 = 16, 17, 18, 19, 20, 21, 22
DERIVED_SIZE = 23


@njit(cache=True, error_model="numpy")
def derive(pack):
    """Per-pack constants: R r/Km, (R B/Km + Kb)/r, R Jm/(Km r), Km/r, B/r^2, Jm/r^2, 1/L, Kb/r, inertia and gravity terms."""
    d = np.zeros(DERIVED_SIZE)
    for j in range(2):
        r, km, n = pack[MOTOR_R + j], pack[MOTOR_KM + j], pack[MOTOR_GEAR + j]
        d[D_GAIN + j] = r * n / km
        d[D_VELOCITY + j] = (r * pack[MOTOR_B + j] / km + pack[MOTOR_KB + j]) / n
        d[D_ROTOR + j] = r * pack[MOTOR_JM + j] / (km * n)
        d[D_TORQUE + j] = km / n
        d[D_MOTOR_DAMPING + j] = pack[MOTOR_B + j] / n**2
        d[D_REFLECTED + j] = pack[MOTOR_JM + j] / n**2
        d[D_INV_L + j] = 1.0 / pack[MOTOR_L + j] if pack[MOTOR_L + j] > 0.0 else 0.0
        d[D_BACK_EMF + j] = pack[MOTOR_KB + j] / n
    l1, l2, m1, m2, g = pack[ARM_L1], pack[ARM_L2], pack[ARM_M1], pack[ARM_M2], pack[ARM_GRAVITY]
    d[D_INERTIA_0] = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2)
    d[D_INERTIA_COS] = m2 * 2.0 * l1 * l2
    d[D_INERTIA_12] = m2 * l2 * l2
    d[D_INERTIA_22] = m2 * l2 * l2
    d[D_CORIOLIS] = m2 * l1 * l2
    d[D_GRAVITY_1] = (m1 + m2) * l1 * g
    d[D_GRAVITY_2] = m2 * l2 * g
    return d


@njit(cache=True, inline="always", error_model="numpy")
def _solve2(a11, a12, a21, a22, b1, b2):
    inverse_det = 1.0 / (a11 * a22 - a12 * a21)
    return (a22 * b1 - a12 * b2) * inverse_det, (a11 * b2 - a21 * b1) * inverse_det


@njit(cache=True, inline="always", error_model="numpy")
def _kinematics(pack, s1, c1, s12, c12, qd0, qd1):
    """h = phi(q), J(q) and J'(q, q') q' (eq. 39, typo fixed) from the sines and cosines of q1, q1 + q2."""
    l1, l2 = pack[ARM_L1], pack[ARM_L2]
    hx, hy = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
    j11, j12, j21, j22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
    w12 = qd0 + qd1
    jd11 = -l1 * c1 * qd0 - l2 * c12 * w12
    jd12 = -l2 * c12 * w12
    jd21 = -l1 * s1 * qd0 - l2 * s12 * w12
    jd22 = -l2 * s12 * w12
    return hx, hy, j11, j12, j21, j22, jd11 * qd0 + jd12 * qd1, jd21 * qd0 + jd22 * qd1


@njit(cache=True, inline="always", error_model="numpy")
def _mass_matrix(d, c2):
    """D(q) of eq. (38) from cos q2."""
    d12 = d[D_INERTIA_12] + 0.5 * d[D_INERTIA_COS] * c2
    return d[D_INERTIA_0] + d[D_INERTIA_COS] * c2, d12, d[D_INERTIA_22]


@njit(cache=True, inline="always", error_model="numpy")
def _bias_torque(pack, d, t, s2, c1, c12, qd0, qd1):
    """C(q, q') q' + g(q) + F(q') + T_l(t), link side (eq. 38 and DESIGN section 1)."""
    k = -d[D_CORIOLIS] * s2
    b0 = k * qd1 * qd0 + k * (qd0 + qd1) * qd1 + (d[D_GRAVITY_1] * c1 + d[D_GRAVITY_2] * c12)
    b1 = -k * qd0 * qd0 + d[D_GRAVITY_2] * c12
    viscous0, viscous1 = pack[FRICTION_VISCOUS], pack[FRICTION_VISCOUS + 1]
    coulomb0, coulomb1 = pack[FRICTION_COULOMB], pack[FRICTION_COULOMB + 1]
    if viscous0 != 0.0 or viscous1 != 0.0 or coulomb0 != 0.0 or coulomb1 != 0.0:
        scale = pack[FRICTION_SCALE]
        b0 = b0 + (viscous0 * qd0 + coulomb0 * math.tanh(qd0 / scale))
        b1 = b1 + (viscous1 * qd1 + coulomb1 * math.tanh(qd1 / scale))
    kind = pack[LOAD_KIND]
    if kind == LOAD_STEP:
        if t >= pack[LOAD_PARAMETERS + 2]:
            b0 = b0 + pack[LOAD_PARAMETERS]
            b1 = b1 + pack[LOAD_PARAMETERS + 1]
    elif kind == LOAD_SINUSOID:
        s = math.sin(2.0 * math.pi * pack[LOAD_PARAMETERS + 2] * t + pack[LOAD_PARAMETERS + 3])
        b0 = b0 + pack[LOAD_PARAMETERS] * s
        b1 = b1 + pack[LOAD_PARAMETERS + 1] * s
    return b0, b1


@njit(cache=True, inline="always", error_model="numpy")
def _dbar_cbar(pack, d, t, s2, c2, c1, c12, qd0, qd1):
    """Dbar (eq. 5) as (d11, d12, d21, d22) and Cbar as (c0, c1), for the quasi-static model."""
    d11, d12, d22 = _mass_matrix(d, c2)
    b0, b1 = _bias_torque(pack, d, t, s2, c1, c12, qd0, qd1)
    gain0, gain1 = d[D_GAIN], d[D_GAIN + 1]
    a11 = gain0 * d11 + d[D_ROTOR]
    a22 = gain1 * d22 + d[D_ROTOR + 1]
    return a11, gain0 * d12, gain1 * d12, a22, d[D_VELOCITY] * qd0 + gain0 * b0, d[D_VELOCITY + 1] * qd1 + gain1 * b1


@njit(cache=True, inline="always", error_model="numpy")
def plant_derivative(pack, d, t, x, u0, u1, out):
    """x' of the electrically driven arm into ``out``; x = [q, q'] or [q, q', i] (eq. 4-5, DESIGN sec. 1)."""
    q0, q1 = x[0], x[1]
    _plant_derivative(pack, d, t, x, math.sin(q1), math.cos(q1), math.cos(q0), math.cos(q0 + q1), u0, u1, out)


@njit(cache=True, inline="always", error_model="numpy")
def _plant_derivative(pack, d, t, x, s2, c2, c1, c12, u0, u1, out):
    """:func:`plant_derivative` with sin q2, cos q2, cos q1 and cos(q1 + q2) already known."""
    qd0, qd1 = x[2], x[3]
    out[0] = qd0
    out[1] = qd1
    if x.size == 4:
        a11, a12, a21, a22, cb0, cb1 = _dbar_cbar(pack, d, t, s2, c2, c1, c12, qd0, qd1)
        out[2], out[3] = _solve2(a11, a12, a21, a22, u0 - cb0, u1 - cb1)
        return
    i0, i1 = x[4], x[5]
    d11, d12, d22 = _mass_matrix(d, c2)
    b0, b1 = _bias_torque(pack, d, t, s2, c1, c12, qd0, qd1)
    torque0 = d[D_TORQUE] * i0 - d[D_MOTOR_DAMPING] * qd0 - b0
    torque1 = d[D_TORQUE + 1] * i1 - d[D_MOTOR_DAMPING + 1] * qd1 - b1
    out[2], out[3] = _solve2(d11 + d[D_REFLECTED], d12, d12, d22 + d[D_REFLECTED + 1], torque0, torque1)
    out[4] = (u0 - pack[MOTOR_R] * i0 - d[D_BACK_EMF] * qd0) * d[D_INV_L]
    out[5] = (u1 - pack[MOTOR_R + 1] * i1 - d[D_BACK_EMF + 1] * qd1) * d[D_INV_L + 1]


@njit(cache=True, inline="always", error_model="numpy")
def path_position(kind, parameters, t):
    """Vd(t) of a built-in path: circle (cx, cy, radius, rate, phase) or point (x, y)."""
    if kind == PATH_CIRCLE:
        angle = parameters[3] * t + parameters[4]
        return parameters[0] + parameters[2] * math.cos(angle), parameters[1] + parameters[2] * math.sin(angle)
    return parameters[0], parameters[1]


@njit(cache=True, error_model="numpy")
def solve_reference(transition, kernels, offsets, path_kind, path_parameters, period, initial, out, path_out):
    """``ReferenceModel.solve`` on the grid k * period into ``out`` (N + 1, 4); Vd into ``path_out`` (N + 1, 2).

    The forcing integral is the same Gauss-Legendre sum as the readable path's. For the circle it
    is evaluated through ``cos(w (t + s_j) + phase) = cos(wt + phase) cos(w s_j) - ...``, which
    needs one sine and cosine per step instead of one per node.
    """
    nodes = offsets.size
    constant = np.zeros(4)  # sum_j K_j applied to the centre (circle) or the target (point)
    cos_coefficient = np.zeros(4)
    sin_coefficient = np.zeros(4)
    for row in range(4):
        for node in range(nodes):
            constant[row] += kernels[node, row, 0] * path_parameters[0] + kernels[node, row, 1] * path_parameters[1]
            if path_kind == PATH_CIRCLE:
                angle = path_parameters[3] * offsets[node]
                radius = path_parameters[2]
                ca, sa = math.cos(angle), math.sin(angle)
                cos_coefficient[row] += radius * (kernels[node, row, 0] * ca + kernels[node, row, 1] * sa)
                sin_coefficient[row] += radius * (-kernels[node, row, 0] * sa + kernels[node, row, 1] * ca)
    out[0, :] = initial
    for k in range(out.shape[0]):
        t = k * period
        path_out[k, 0], path_out[k, 1] = path_position(path_kind, path_parameters, t)
        if k == out.shape[0] - 1:
            break
        cos_t, sin_t = 1.0, 0.0
        if path_kind == PATH_CIRCLE:
            angle = path_parameters[3] * t + path_parameters[4]
            cos_t, sin_t = math.cos(angle), math.sin(angle)
        for row in range(4):
            value = 0.0
            for col in range(4):
                value += transition[row, col] * out[k, col]
            out[k + 1, row] = value + constant[row] + cos_coefficient[row] * cos_t + sin_coefficient[row] * sin_t


@njit(cache=True, inline="always", error_model="numpy")
def _controller(nominal, nominal_derived, a0, a1, mu, corrective, t, x, trig, hd0, hd1, hdd0, hdd1, vd0, vd1, z, task_error):
    """Voltages of the paper's controller (eq. 11, 14, 32 realised); writes xi into ``task_error``.

    ``trig`` = (sin q1, cos q1, sin q2, cos q2, sin(q1 + q2), cos(q1 + q2)) of the measured q.
    """
    qd0, qd1 = x[2], x[3]
    s1, c1, s2, c2, s12, c12 = trig
    hx, hy, j11, j12, j21, j22, jd0, jd1 = _kinematics(nominal, s1, c1, s12, c12, qd0, qd1)
    vx, vy = j11 * qd0 + j12 * qd1, j21 * qd0 + j22 * qd1
    xi0, xi1 = hx - hd0, hy - hd1
    xid0, xid1 = vx - hdd0, vy - hdd1
    task_error[0] = xi0
    task_error[1] = xi1
    p = z.shape[1]
    offset0 = 0.0
    offset1 = 0.0
    if corrective:
        filter0 = 0.0
        filter1 = 0.0
        for k in range(p):
            filter0 += mu[0, k] * z[0, k]
            filter1 += mu[1, k] * z[1, k]
        offset0 = -mu[0, p] * xi0 - mu[0, p + 1] * xid0 - filter0
        offset1 = -mu[1, p] * xi1 - mu[1, p + 1] * xid1 - filter1
    command0, command1 = vd0 + offset0, vd1 + offset1
    outer0 = a0[0] * command0 - a1[0] * vx - a0[0] * hx
    outer1 = a0[1] * command1 - a1[1] * vy - a0[1] * hy
    acc0, acc1 = _solve2(j11, j12, j21, j22, outer0 - jd0, outer1 - jd1)
    a11, a12, a21, a22, cb0, cb1 = _dbar_cbar(nominal, nominal_derived, t, s2, c2, c1, c12, qd0, qd1)
    return a11 * acc0 + a12 * acc1 + cb0, a21 * acc0 + a22 * acc1 + cb1


@njit(cache=True, inline="always", error_model="numpy")
def _singular_value_ratio(j11, j12, j21, j22):
    frobenius_sq = j11 * j11 + j12 * j12 + j21 * j21 + j22 * j22
    det = abs(j11 * j22 - j12 * j21)
    root = math.sqrt(max(frobenius_sq * frobenius_sq - 4.0 * det * det, 0.0))
    largest_sq = 0.5 * (frobenius_sq + root)
    if largest_sq == 0.0:
        return 0.0
    return det / largest_sq  # sigma_min / sigma_max = |det| / sigma_max^2


@njit(cache=True, error_model="numpy")
def run_closed_loop(
    plant, nominal, a0, a1, mu, filter_transition, filter_input, corrective, reference, path_samples,
    period, substeps, voltage_limit, max_joint_speed, singularity_threshold, x0,
    log_x, log_h, log_u, log_z, sums, final_state,
):  # fmt: skip
    """Sampled-data closed loop (``simulate_closed_loop`` in "sampled" mode).

    ``reference`` (N + 1, 4) and ``path_samples`` (N + 1, 2) hold [hd, hd'] and Vd at the control
    instants. Logs are written when ``log_x.shape[0] > 0``. ``sums`` (length N_METRIC_SUMS)
    receives the metric accumulators and ``final_state`` the state where the run ended. Returns
    ``(status, k)``: k is the sample at which a failed run stopped (the number of samples logged),
    or N + 1.
    """
    periods = reference.shape[0] - 1
    size = x0.size
    plant_derived = derive(plant)
    nominal_derived = derive(nominal)
    x = x0.copy()
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    stage = np.empty(size)
    p = filter_transition.shape[0]
    z = np.zeros((2, p))
    z_next = np.zeros((2, p))
    task_error = np.zeros(2)
    step = period / substeps
    half = 0.5 * step
    logging = log_x.shape[0] > 0
    for index in range(N_METRIC_SUMS):
        sums[index] = 0.0
    previous0 = 0.0
    previous1 = 0.0
    status = STATUS_OK
    samples = periods + 1
    for k in range(periods + 1):
        t = k * period
        finite = True
        for i in range(size):
            if not math.isfinite(x[i]):
                finite = False
        if not finite:
            status, samples = STATUS_NONFINITE_STATE, k
            break
        if max(abs(x[2]), abs(x[3])) > max_joint_speed:
            status, samples = STATUS_RUNAWAY, k
            break
        trig = (math.sin(x[0]), math.cos(x[0]), math.sin(x[1]), math.cos(x[1]), math.sin(x[0] + x[1]), math.cos(x[0] + x[1]))
        hx, hy, j11, j12, j21, j22, _, _ = _kinematics(plant, trig[0], trig[1], trig[4], trig[5], 0.0, 0.0)
        if _singular_value_ratio(j11, j12, j21, j22) < singularity_threshold:
            status, samples = STATUS_SINGULAR, k
            break
        u0, u1 = _controller(
            nominal, nominal_derived, a0, a1, mu, corrective, t, x, trig, reference[k, 0], reference[k, 1], reference[k, 2], reference[k, 3], path_samples[k, 0], path_samples[k, 1], z, task_error
        )
        u0 = min(max(u0, -voltage_limit), voltage_limit)
        u1 = min(max(u1, -voltage_limit), voltage_limit)
        if not (math.isfinite(u0) and math.isfinite(u1)):
            status, samples = STATUS_NONFINITE_VOLTAGE, k
            break
        if logging:
            for i in range(size):
                log_x[k, i] = x[i]
            log_h[k, 0] = hx
            log_h[k, 1] = hy
            log_u[k, 0] = u0
            log_u[k, 1] = u1
            for axis in range(2):
                for j in range(p):
                    log_z[k, axis * p + j] = z[axis, j]
        ex, ey = hx - reference[k, 0], hy - reference[k, 1]
        task_sq = ex * ex + ey * ey
        px, py = hx - path_samples[k, 0], hy - path_samples[k, 1]
        path_sq = px * px + py * py
        sums[0] += task_sq
        sums[1] = max(sums[1], task_sq)  # squared until the end of the run
        sums[2] += path_sq
        sums[3] = max(sums[3], path_sq)
        sums[4] = max(sums[4], abs(u0), abs(u1))
        sums[5] += u0 * u0 + u1 * u1
        if k > 0:
            sums[6] += abs(u0 - previous0) + abs(u1 - previous1)
        sums[7] += 1.0
        previous0, previous1 = u0, u1
        if k == periods:
            break
        # exact zero-order-hold update of the corrective filter (TaskSpaceRobustController.sampled_update)
        for axis in range(2):
            for row in range(p):
                value = 0.0
                for col in range(p):
                    value += z[axis, col] * filter_transition[row, col]
                z_next[axis, row] = value + task_error[axis] * filter_input[row]
        for axis in range(2):
            for row in range(p):
                z[axis, row] = z_next[axis, row]
        for s in range(substeps):
            ts = t + s * step
            if s == 0:  # the controller has just taken the sines and cosines of this very state
                _plant_derivative(plant, plant_derived, ts, x, trig[2], trig[3], trig[1], trig[5], u0, u1, k1)
            else:
                plant_derivative(plant, plant_derived, ts, x, u0, u1, k1)
            for i in range(size):
                stage[i] = x[i] + half * k1[i]
            plant_derivative(plant, plant_derived, ts + half, stage, u0, u1, k2)
            for i in range(size):
                stage[i] = x[i] + half * k2[i]
            plant_derivative(plant, plant_derived, ts + half, stage, u0, u1, k3)
            for i in range(size):
                stage[i] = x[i] + step * k3[i]
            plant_derivative(plant, plant_derived, ts + step, stage, u0, u1, k4)
            for i in range(size):
                x[i] = x[i] + (step / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    sums[1] = math.sqrt(sums[1])
    sums[3] = math.sqrt(sums[3])
    for i in range(size):
        final_state[i] = x[i]
    return status, samples
