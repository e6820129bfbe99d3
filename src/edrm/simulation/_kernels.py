"""The compiled simulation core (numba).

The built-in two-link arm, PMDC motors, reference model, the paper's controller and sampled-data
RK4, with the metrics accumulated on the fly.

It computes what the readable path computes (``ElectricallyDrivenArm.derivative``,
``TaskSpaceRobustController.evaluate`` / ``sampled_update``, ``ReferenceModel.solve``,
``simulate_closed_loop``), in the same order up to round-off, with scalar code instead of small
numpy arrays. ``tests/test_compiled.py`` holds the two to 1e-9.

One kernel, :func:`run_batch`, simulates a batch of B closed loops in lockstep: each RK4 stage is
a loop over the batch, so the CPU overlaps the long dependency chains (sines, cosines, the 2 x 2
solves) of independent trials. A single run is a batch of one. Every trial's arithmetic is the
same whatever the batch it runs in, so a Monte Carlo table does not depend on how trials are
grouped.

Division follows IEEE rules (``error_model="numpy"``): a zero denominator gives inf or nan,
which the run's finiteness checks report, instead of raising. Small helpers are
``inline="always"``: a call between separately compiled numba functions costs tens of nanoseconds
(reference counting of the array arguments), more than the arithmetic.

A plant is passed as a *pack*: one float vector with the layout below (a batch: one row per
trial), so that a Monte Carlo trial is a pack with some entries scaled. Everything is ``cache=True``: compiled once per
installation, loaded from numba's cache by later processes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

from edrm.control._adrc import adrc_command, adrc_update
from edrm.control._anti_windup import (  # the codes, also for the cores' packers (kernels.WINDUP_*)
    WINDUP_BACK_CALCULATION,  # noqa: F401
    WINDUP_CONDITIONAL,  # noqa: F401
    WINDUP_NONE,
)
from edrm.control._base import LAW_FUNCTIONS
from edrm.control._fourier_adaptive import fourier_command, fourier_estimate, fourier_update
from edrm.control._law import NominalView, ReferenceView, lu_factor
from edrm.control._proposed import filter_update, robust_command
from edrm.control._sliding_mode import sliding_mode_command
from edrm.control._time_delay import time_delay_command, time_delay_count, time_delay_estimate, time_delay_update
from edrm.simulation._law_cache import cache_under

# the built-in laws' functions, plain Python in edrm.control, become callable from the compiled loops
for _law_function in LAW_FUNCTIONS:
    register_jitable(forceinline=True, error_model="numpy")(_law_function)

# -- layout of a plant pack -------------------------------------------------------------------
ARM_L1, ARM_L2, ARM_M1, ARM_M2, ARM_GRAVITY = 0, 1, 2, 3, 4
MOTOR_R, MOTOR_L, MOTOR_KM, MOTOR_KB, MOTOR_JM, MOTOR_B, MOTOR_GEAR = 5, 7, 9, 11, 13, 15, 17  # two joints each
FRICTION_VISCOUS, FRICTION_COULOMB, FRICTION_SCALE = 19, 21, 23
LOAD_KIND, LOAD_PARAMETERS = 24, 25  # kind: 0 none, 1 step (level1, level2, start), 2 sinusoid (amp1, amp2, f, phase)
MOTOR_CURRENT_LIMIT = 29  # the drives' current limit, A, two joints (inf: none)
PACK_SIZE = 31
#: A voltage within this relative distance of the current limit's bound counts as at the limit
#: (``ElectricallyDrivenArm.at_drive_limit``).
CURRENT_LIMIT_TOLERANCE = 1e-12

LOAD_NONE, LOAD_STEP, LOAD_SINUSOID = 0, 1, 2
PATH_CIRCLE, PATH_POINT = 0, 1

# -- controller kinds of the core (the paper's controller and inverse-dynamics-pd are KIND_PROPOSED)
KIND_PROPOSED, KIND_SMC, KIND_TDE, KIND_ADRC, KIND_FOURIER = 0, 1, 2, 3, 4
#: A controller written as an ``edrm.control.ControlLaw``: its functions are compiled into a core of its own
#: (:func:`make_two_link_law_core`); the other cores call the stand-ins below, never reached.
KIND_LAW = 5

# -- status codes of a run --------------------------------------------------------------------
STATUS_OK, STATUS_NONFINITE_STATE, STATUS_RUNAWAY, STATUS_SINGULAR, STATUS_NONFINITE_VOLTAGE = 0, 1, 2, 3, 4

# -- metrics accumulated by the core (indices into its metrics vector) ------------------------
SUM_TASK_SQ, MAX_TASK, SUM_PATH_SQ, MAX_PATH, MAX_ABS_U, SUM_U_SQ, TOTAL_VARIATION, SAMPLES, SATURATED = range(9)
N_METRIC_SUMS = 9  # the maxima of the errors are kept squared until the run ends; SATURATED counts samples at the limit

# -- what a segment of a run carries to the next (see _run_batch's ``segment``), per trial ----------
# q1, q2, q1', q2', i1, i2, the previous sample's applied voltages (total variation), the voltages
# computed but not yet applied (computation delay); then the paper's filter states (2 p) and the
# baseline controller's states.
CARRY_STATE, CARRY_PREVIOUS, CARRY_PENDING, CARRY_FIXED = 0, 6, 8, 10


def carry_width(p: int, baseline_size: int) -> int:
    """Columns of the ``carry`` array of a segmented run: ``CARRY_FIXED + 2 p + baseline_size``."""
    return CARRY_FIXED + 2 * p + baseline_size


# -- constants derived from a pack once per run (they spare the hot loop its divisions) --------
D_GAIN, D_VELOCITY, D_ROTOR, D_TORQUE, D_MOTOR_DAMPING, D_REFLECTED, D_INV_L, D_BACK_EMF = 0, 2, 4, 6, 8, 10, 12, 14
D_INERTIA_0, D_INERTIA_COS, D_INERTIA_12, D_INERTIA_22, D_CORIOLIS, D_GRAVITY_1, D_GRAVITY_2 = (
    16,
    17,
    18,
    19,
    20,
    21,
    22,
)
DERIVED_SIZE = 23


@njit(cache=True, error_model="numpy")
def derive(pack):
    """Per-pack constants: R r/Km, (R B/Km + Kb)/r, R Jm/(Km r), Km/r, B/r^2, Jm/r^2, 1/L, Kb/r, inertia, gravity."""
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


def pack_flags(pack: np.ndarray) -> tuple[bool, int]:
    """(friction on, load kind) of a pack, for :func:`run_batch`'s compile-time switches."""
    friction = bool(
        np.any(pack[FRICTION_VISCOUS : FRICTION_VISCOUS + 2]) or np.any(pack[FRICTION_COULOMB : FRICTION_COULOMB + 2])
    )
    return friction, int(pack[LOAD_KIND])


@njit(cache=True, inline="always", error_model="numpy")
def _solve2(a11, a12, a21, a22, b1, b2):
    inverse_det = 1.0 / (a11 * a22 - a12 * a21)
    return (a22 * b1 - a12 * b2) * inverse_det, (a11 * b2 - a21 * b1) * inverse_det


@njit(cache=True, inline="always", error_model="numpy")
def _kinematics(packs, b, s1, c1, s12, c12, qd0, qd1):
    """H = phi(q), J(q) and J'(q, q') q' (eq. 39, typo fixed) from the sines and cosines of q1, q1 + q2."""
    l1, l2 = packs[b, ARM_L1], packs[b, ARM_L2]
    hx, hy = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
    j11, j12, j21, j22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
    w12 = qd0 + qd1
    jd11 = -l1 * c1 * qd0 - l2 * c12 * w12
    jd12 = -l2 * c12 * w12
    jd21 = -l1 * s1 * qd0 - l2 * s12 * w12
    jd22 = -l2 * s12 * w12
    return hx, hy, j11, j12, j21, j22, jd11 * qd0 + jd12 * qd1, jd21 * qd0 + jd22 * qd1


@njit(cache=True, inline="always", error_model="numpy")
def _mass_matrix(derived, b, c2):
    """D(q) of eq. (38) from cos q2."""
    d12 = derived[b, D_INERTIA_12] + 0.5 * derived[b, D_INERTIA_COS] * c2
    return derived[b, D_INERTIA_0] + derived[b, D_INERTIA_COS] * c2, d12, derived[b, D_INERTIA_22]


@njit(cache=True, inline="always", error_model="numpy")
def _bias_torque(packs, derived, b, friction_on, load_kind, t, s2, c1, c12, qd0, qd1):
    """C(q, q') q' + g(q) + F(q') + T_l(t), link side (eq. 38 and docs/design.md section 1).

    ``friction_on`` and ``load_kind`` are constants in :func:`run_batch_plain` (friction and load
    off), where the compiler drops these terms: their mere presence doubles the cost of a
    derivative.
    """
    k = -derived[b, D_CORIOLIS] * s2
    g2 = derived[b, D_GRAVITY_2]
    b0 = k * qd1 * qd0 + k * (qd0 + qd1) * qd1 + (derived[b, D_GRAVITY_1] * c1 + g2 * c12)
    b1 = -k * qd0 * qd0 + g2 * c12
    if friction_on:
        scale = packs[b, FRICTION_SCALE]
        b0 = b0 + (packs[b, FRICTION_VISCOUS] * qd0 + packs[b, FRICTION_COULOMB] * math.tanh(qd0 / scale))
        b1 = b1 + (packs[b, FRICTION_VISCOUS + 1] * qd1 + packs[b, FRICTION_COULOMB + 1] * math.tanh(qd1 / scale))
    if load_kind == LOAD_STEP:
        if t >= packs[b, LOAD_PARAMETERS + 2]:
            b0 = b0 + packs[b, LOAD_PARAMETERS]
            b1 = b1 + packs[b, LOAD_PARAMETERS + 1]
    elif load_kind == LOAD_SINUSOID:
        wave = math.sin(2.0 * math.pi * packs[b, LOAD_PARAMETERS + 2] * t + packs[b, LOAD_PARAMETERS + 3])
        b0 = b0 + packs[b, LOAD_PARAMETERS] * wave
        b1 = b1 + packs[b, LOAD_PARAMETERS + 1] * wave
    return b0, b1


@njit(cache=True, inline="always", error_model="numpy")
def _dbar_cbar(packs, derived, b, friction_on, load_kind, t, s2, c2, c1, c12, qd0, qd1):
    """Dbar (eq. 5) as (d11, d12, d21, d22) and Cbar as (c0, c1), for the quasi-static model."""
    d11, d12, d22 = _mass_matrix(derived, b, c2)
    b0, b1 = _bias_torque(packs, derived, b, friction_on, load_kind, t, s2, c1, c12, qd0, qd1)
    gain0, gain1 = derived[b, D_GAIN], derived[b, D_GAIN + 1]
    a11 = gain0 * d11 + derived[b, D_ROTOR]
    a22 = gain1 * d22 + derived[b, D_ROTOR + 1]
    cb0 = derived[b, D_VELOCITY] * qd0 + gain0 * b0
    cb1 = derived[b, D_VELOCITY + 1] * qd1 + gain1 * b1
    return a11, gain0 * d12, gain1 * d12, a22, cb0, cb1


@njit(cache=True, inline="always", error_model="numpy")
def _derivative(packs, derived, b, friction_on, load_kind, inductive, t, qd0, qd1, i0, i1, u0, u1, s2, c2, c1, c12):
    """(q1'', q2'', i1', i2') of the electrically driven arm (eq. 4-5, docs/design.md section 1).

    sin q2, cos q2, cos q1 and cos(q1 + q2) are given. ``inductive``: the currents are states
    (L > 0); otherwise L = 0 and the current derivatives are returned as zero.
    """
    if not inductive:
        a11, a12, a21, a22, cb0, cb1 = _dbar_cbar(
            packs, derived, b, friction_on, load_kind, t, s2, c2, c1, c12, qd0, qd1
        )
        qdd0, qdd1 = _solve2(a11, a12, a21, a22, u0 - cb0, u1 - cb1)
        return qdd0, qdd1, 0.0, 0.0
    b0, b1 = _bias_torque(packs, derived, b, friction_on, load_kind, t, s2, c1, c12, qd0, qd1)
    d11, d12, d22 = _mass_matrix(derived, b, c2)
    torque0 = derived[b, D_TORQUE] * i0 - derived[b, D_MOTOR_DAMPING] * qd0 - b0
    torque1 = derived[b, D_TORQUE + 1] * i1 - derived[b, D_MOTOR_DAMPING + 1] * qd1 - b1
    qdd0, qdd1 = _solve2(d11 + derived[b, D_REFLECTED], d12, d12, d22 + derived[b, D_REFLECTED + 1], torque0, torque1)
    di0 = (u0 - packs[b, MOTOR_R] * i0 - derived[b, D_BACK_EMF] * qd0) * derived[b, D_INV_L]
    di1 = (u1 - packs[b, MOTOR_R + 1] * i1 - derived[b, D_BACK_EMF + 1] * qd1) * derived[b, D_INV_L + 1]
    # the drives hold the currents at their limits (inf: none; ElectricallyDrivenArm.derivative)
    limit0, limit1 = packs[b, MOTOR_CURRENT_LIMIT], packs[b, MOTOR_CURRENT_LIMIT + 1]
    if (i0 >= limit0 and di0 > 0.0) or (i0 <= -limit0 and di0 < 0.0):
        di0 = 0.0
    if (i1 >= limit1 and di1 > 0.0) or (i1 <= -limit1 and di1 < 0.0):
        di1 = 0.0
    return qdd0, qdd1, di0, di1


@njit(cache=True, inline="always", error_model="numpy")
def _sincos_small(d):
    """(sin d, cos d): short Taylor polynomials for |d| <= 0.02 rad (errors < 1e-20), libm beyond."""
    if abs(d) > 0.02:
        return math.sin(d), math.cos(d)
    d2 = d * d
    sine = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0)))
    cosine = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))))
    return sine, cosine


@njit(cache=True, inline="always", error_model="numpy")
def _stage_trig(s1, c1, s2, c2, s12, c12, d0, d1):
    """Sin q2, cos q2, cos q1, cos(q1 + q2) at (q1 + d0, q2 + d1) from those at (q1, q2).

    An RK4 stage moves the angles by d = (step or step / 2) x speed, a small angle: rotating the
    known sines and cosines by it is cheaper than four library calls and as accurate (the
    difference is round-off: ``tests/test_compiled.py``).
    """
    sd0, cd0 = _sincos_small(d0)
    sd1, cd1 = _sincos_small(d1)
    sd01, cd01 = sd0 * cd1 + cd0 * sd1, cd0 * cd1 - sd0 * sd1
    return s2 * cd1 + c2 * sd1, c2 * cd1 - s2 * sd1, c1 * cd0 - s1 * sd0, c12 * cd01 - s12 * sd01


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
def _stage_derivative(
    packs, derived, b, friction_on, load_kind, inductive, t, base_trig, d0, d1, qd0, qd1, i0, i1, u0, u1
):
    """:func:`_derivative` at an RK4 stage: the angles are the sub-step's start moved by (d0, d1)."""
    s2, c2, c1, c12 = _stage_trig(
        base_trig[0, b], base_trig[1, b], base_trig[2, b], base_trig[3, b], base_trig[4, b], base_trig[5, b], d0, d1
    )
    return _derivative(
        packs, derived, b, friction_on, load_kind, inductive, t, qd0, qd1, i0, i1, u0, u1, s2, c2, c1, c12
    )


@njit(cache=True, inline="always", error_model="numpy")
def _controller(
    nominal,
    nominal_derived,
    nominal_friction,
    nominal_load,
    a0,
    a1,
    mu,
    corrective,
    t,
    qd0,
    qd1,
    trig,
    hd0,
    hd1,
    hdd0,
    hdd1,
    vd0,
    vd1,
    z,
    start,
):
    """Voltages and task error (u1, u2, xi_x, xi_y) of the paper's controller (eq. 11, 14, 32 realised).

    ``trig`` = (sin q1, cos q1, sin q2, cos q2, sin(q1 + q2), cos(q1 + q2)) of the measured q;
    ``z[start : start + 2 p]`` holds the corrective filter states of the trial, axis by axis
    (``edrm.control._proposed.robust_command`` is the law). Also returns the nominal ``J`` (j11, j12,
    j21, j22) and ``Dbar_hat`` (a11, a12, a21, a22) it used, which anti-windup reads the inner loop back with.
    """
    s1, c1, s2, c2, s12, c12 = trig
    hx, hy, j11, j12, j21, j22, jd0, jd1 = _kinematics(nominal, 0, s1, c1, s12, c12, qd0, qd1)
    vx, vy = j11 * qd0 + j12 * qd1, j21 * qd0 + j22 * qd1
    xi0, xi1 = hx - hd0, hy - hd1
    xid0, xid1 = vx - hdd0, vy - hdd1
    p = mu.shape[1] - 2
    outer0 = robust_command(a0[0], a1[0], mu, 0, corrective, hx, vx, xi0, xid0, vd0, z, start)  # eq. 14
    outer1 = robust_command(a0[1], a1[1], mu, 1, corrective, hy, vy, xi1, xid1, vd1, z, start + p)
    acc0, acc1 = _solve2(j11, j12, j21, j22, outer0 - jd0, outer1 - jd1)
    a11, a12, a21, a22, cb0, cb1 = _dbar_cbar(
        nominal, nominal_derived, 0, nominal_friction, nominal_load, t, s2, c2, c1, c12, qd0, qd1
    )
    return (
        a11 * acc0 + a12 * acc1 + cb0, a21 * acc0 + a22 * acc1 + cb1, xi0, xi1,
        (j11, j12, j21, j22), (a11, a12, a21, a22),
    )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _current_limited(packs, b, joint, qd, u):
    """``(u, at the limit)``: joint ``joint``'s voltage as its current-limited drive applies it (L = 0).

    ``u`` is bounded to ``Kb q' / r +- R i_max`` (``ElectricallyDrivenArm.current_limited``); at the limit:
    ``|u - Kb q' / r| >= R i_max (1 - CURRENT_LIMIT_TOLERANCE)`` (``at_drive_limit``).
    """
    limit = packs[b, MOTOR_CURRENT_LIMIT + joint]
    if not limit < math.inf:
        return u, False
    back_emf = packs[b, MOTOR_KB + joint] * qd / packs[b, MOTOR_GEAR + joint]
    bound = packs[b, MOTOR_R + joint] * limit
    applied = min(max(u, back_emf - bound), back_emf + bound)
    return applied, abs(applied - back_emf) >= bound * (1.0 - CURRENT_LIMIT_TOLERANCE)


@njit(cache=True, inline="always", error_model="numpy")
def _holding_voltage(packs, b, joint, qd, current, u):
    """``(voltage, at the limit)`` of joint ``joint`` with L > 0 and a drive current limit.

    The voltage is ``R i + Kb q' / r`` where the current is at the limit and ``u`` would push it further
    (``ElectricallyDrivenArm.current_limited``), else ``u``; at the limit: ``|i| >= i_max (1 -
    CURRENT_LIMIT_TOLERANCE)``.
    """
    limit = packs[b, MOTOR_CURRENT_LIMIT + joint]
    at_limit = abs(current) >= limit * (1.0 - CURRENT_LIMIT_TOLERANCE)
    holding = packs[b, MOTOR_R + joint] * current + packs[b, MOTOR_KB + joint] * qd / packs[b, MOTOR_GEAR + joint]
    if at_limit and (u - holding) * current > 0.0:
        return holding, True
    return u, at_limit


@njit(cache=True, inline="always", error_model="numpy")
def _shortfall(jacobian, dbar, du0, du1):
    """``J Dbar_hat^-1 (u_s - u_c)``: the task acceleration (m/s^2) the applied voltages fall short by."""
    j11, j12, j21, j22 = jacobian
    a11, a12, a21, a22 = dbar
    x0, x1 = _solve2(a11, a12, a21, a22, du0, du1)
    return j11 * x0 + j12 * x1, j21 * x0 + j22 * x1


@njit(cache=True, inline="always", error_model="numpy")
def _baseline_command(kind, gains, state, start, t, hx, hy, vx, vy, hd0, hd1, hdv0, hdv1, hdd0, hdd1):
    """The task acceleration v' (eq. 12) of a baseline controller: its law (``edrm.control``, one module each) per axis.

    Gains by kind: SMC [lambda(2), K(2), k_s(2), phi] (phi = 0 for sgn); TDE [kp(2), kd(2), T]; ADRC [kp(2),
    kd(2)]; Fourier [lambda(2), k(2), gamma(2), sigma(2), w0, N]. The trial's state is ``state[start :]`` in its
    class's layout. Writes nothing: see :func:`_baseline_update`.
    """
    e0, e1 = hx - hd0, hy - hd1
    ed0, ed1 = vx - hdv0, vy - hdv1
    if kind == KIND_SMC:
        return (
            sliding_mode_command(gains[0], gains[2], gains[4], gains[6], e0, ed0, hdd0),
            sliding_mode_command(gains[1], gains[3], gains[5], gains[6], e1, ed1, hdd1),
        )
    if kind == KIND_TDE:
        estimate0 = time_delay_estimate(gains[4], hx, state, start, 2, 0)
        estimate1 = time_delay_estimate(gains[4], hy, state, start, 2, 1)
        return (
            time_delay_command(gains[0], gains[2], hx, vx, hd0, hdv0, hdd0, estimate0),
            time_delay_command(gains[1], gains[3], hy, vy, hd1, hdv1, hdd1, estimate1),
        )
    if kind == KIND_ADRC:
        return (
            adrc_command(gains[0], gains[2], hdd0, state, start),
            adrc_command(gains[1], gains[3], hdd1, state, start + 3),
        )
    # KIND_FOURIER
    harmonics = int(gains[9])
    n_basis = 2 * harmonics + 1
    estimate0 = fourier_estimate(state, start, harmonics, gains[8], t)
    estimate1 = fourier_estimate(state, start + n_basis, harmonics, gains[8], t)
    return (
        fourier_command(gains[0], gains[2], e0, ed0, hdd0, estimate0),
        fourier_command(gains[1], gains[3], e1, ed1, hdd1, estimate1),
    )


@njit(cache=True, inline="always", error_model="numpy")
def _baseline_update(
    kind, gains, matrices, state, start, t, hx, hy, vx, vy, hd0, hd1, hdv0, hdv1, c0, c1, windup, short0, short1
):  # fmt: skip
    """The baseline controller's state after one sample (its ``sampled_update``), in place: its law per axis.

    ``windup`` (a ``WINDUP_*`` code, NONE on a sample the limit did not change) and the shortfall ``short0``,
    ``short1`` (m/s^2) give its ``limited_update`` (``edrm.control._anti_windup``). ``matrices`` (2, 3, 5): ADRC's
    ``[A_d | B_d]`` per axis, or the Fourier law's decay and factor in ``[axis, 0, :2]``.
    """
    if windup == WINDUP_NONE:
        short0 = short1 = 0.0
    if kind == KIND_TDE:
        time_delay_update(state, start, 2, 0, hx, c0, short0)
        time_delay_update(state, start, 2, 1, hy, c1, short1)
        time_delay_count(state, start, 2)
    elif kind == KIND_ADRC:
        adrc_update(matrices, 0, gains[0], gains[2], state, start, hx - hd0, windup, short0)
        adrc_update(matrices, 1, gains[1], gains[3], state, start + 3, hy - hd1, windup, short1)
    elif kind == KIND_FOURIER:
        harmonics = int(gains[9])
        n_basis = 2 * harmonics + 1
        fourier_update(
            state, start, harmonics, gains[8], t, gains[0], gains[2], gains[4], matrices[0, 0, 0], matrices[0, 0, 1],
            hx - hd0, vx - hdv0, windup, short0,
        )  # fmt: skip
        fourier_update(
            state, start + n_basis, harmonics, gains[8], t, gains[1], gains[3], gains[5], matrices[1, 0, 0],
            matrices[1, 0, 1], hy - hd1, vy - hdv1, windup, short1,
        )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _near_singular(j11, j12, j21, j22, threshold):
    """``sigma_min / sigma_max < threshold`` for a 2 x 2 J, without square roots or divisions.

    With r = sigma_min / sigma_max: sigma_min sigma_max = |det J| and sigma_min^2 + sigma_max^2 =
    ||J||_F^2, so r / (1 + r^2) = |det J| / ||J||_F^2, which increases with r on [0, 1].
    """
    frobenius_sq = j11 * j11 + j12 * j12 + j21 * j21 + j22 * j22
    det = abs(j11 * j22 - j12 * j21)
    return not (det >= frobenius_sq * (threshold / (1.0 + threshold * threshold)))


@njit(cache=True, inline="always", error_model="numpy")
def _law_inputs(
    nominal, nominal_derived, nominal_friction, nominal_load, a0, a1, t, mq0, mq1, mqd0, mqd1, measured_trig,
    references, paths, r, k, view, target,
):  # fmt: skip
    """What a ControlLaw reads at time t; returns the task error ``h - hd`` (eq. 18) of the measured state.

    Fills ``view`` (``edrm.control.NominalView``, its constant parts already set) with the nominal model at the
    measured ``q``, ``q'`` (``measured_trig`` their sines and cosines, as :func:`_controller` takes them) and
    ``target`` (``edrm.control.ReferenceView``) with [hd, hd'] = ``references[r, k]`` and Vd = ``paths[r, k]``
    (indexed, not sliced: a slice is an array view, whose reference counting costs more than the reads).
    """
    s1, c1, s2, c2, s12, c12 = measured_trig
    hx, hy, j11, j12, j21, j22, jd0, jd1 = _kinematics(nominal, 0, s1, c1, s12, c12, mqd0, mqd1)
    view.q[0], view.q[1], view.qd[0], view.qd[1] = mq0, mq1, mqd0, mqd1
    view.h[0], view.h[1] = hx, hy
    view.velocity[0], view.velocity[1] = j11 * mqd0 + j12 * mqd1, j21 * mqd0 + j22 * mqd1
    view.jacobian[0, 0], view.jacobian[0, 1], view.jacobian[1, 0], view.jacobian[1, 1] = j11, j12, j21, j22
    view.lu[0, 0], view.lu[0, 1], view.lu[1, 0], view.lu[1, 1] = j11, j12, j21, j22
    lu_factor(view.lu, view.pivots)
    view.jacobian_dot_qd[0], view.jacobian_dot_qd[1] = jd0, jd1
    d11, d12, d22 = _mass_matrix(nominal_derived, 0, c2)
    view.inertia[0, 0], view.inertia[0, 1], view.inertia[1, 0], view.inertia[1, 1] = d11, d12, d12, d22
    view.bias[0], view.bias[1] = _bias_torque(
        nominal, nominal_derived, 0, nominal_friction, nominal_load, t, s2, c1, c12, mqd0, mqd1
    )
    for i in range(2):
        vd, hd, hdv = paths[r, k, i], references[r, k, i], references[r, k, 2 + i]
        target.path[i] = vd
        target.position[i] = hd
        target.velocity[i] = hdv
        target.acceleration[i] = a0[i] * (vd - hd) - a1[i] * hdv  # eq. 16
    return hx - references[r, k, 0], hy - references[r, k, 1]


# stand-ins for a ControlLaw's functions in the built-in controllers' cores (their KIND_LAW branch is never taken);
# make_two_link_law_core replaces these globals of _run_batch by a law's
@njit(cache=True, inline="always", error_model="numpy")
def law_voltages(gains, t, view, reference, law_state, out):
    pass


@njit(cache=True, inline="always", error_model="numpy")
def law_update(gains, t, period, view, reference, law_state, asked, applied, limited):
    pass


@njit(cache=True, inline="always", error_model="numpy")
def law_row(gains, law_state, row):
    pass


@njit(cache=True, inline="always", error_model="numpy")
def _run_batch(plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment, law):
    """B sampled-data closed loops in lockstep (``simulate_closed_loop`` in "sampled" mode).

    The arguments are packed by concern: ``plants`` = (packs, nominal), ``control`` = (a0, a1, mu,
    filter_transition, filter_input, corrective), ``reference`` = (references, paths, reference_of), ``settings`` =
    (period, substeps, voltage_limit, max_joint_speed, singularity_threshold), ``logs`` = (log_x, log_h, log_u,
    log_z, sums, status, samples, final_states), ``terms`` = (friction_on, load_kind, nominal_friction,
    nominal_load), ``sensor`` = (sensing, resolution, noise, delay). Each is described below.

    Parameters
    ----------
    packs : (B, PACK_SIZE)
        The true plants. ``nominal`` (1, PACK_SIZE) is the controller's model, shared.
    a0, a1 (2,), mu (2, p + 2), filter_transition (p, p), filter_input (p,), corrective
        The paper's controller and the zero-order-hold discretisation of its filter.
    references : (R, N + 1, 4)
        [hd, hd'] at the control instants; ``paths`` (R, N + 1, 2) holds Vd; trial b uses
        ``reference_of[b]``.
    initial_states : (B, 4) or (B, 6)
        x(0) per trial ([q, q'] or [q, q', i]).
    log_x, log_h, log_u, log_z
        The time series of trial 0, written when ``log_x.shape[0] > 0`` (then B must be 1).

    friction_on, load_kind, nominal_friction, nominal_load
        Whether the plants (all of the batch) and the nominal model have friction, and their load
        kinds.
    sensing, resolution, noise, delay
        Sensor model: the controller sees ``q`` rounded to ``resolution`` (rad; 0: exact) plus
        ``noise[k, :2]`` and ``q'`` plus ``noise[k, 2:]`` (noise (N + 1, 4), shared by the batch);
        ``delay``: voltages are applied one sample after they are computed.

    segment : tuple (k_start, k_stop, carry)
        Simulate samples ``k_start <= k < k_stop`` only (``k_stop < 0``: to the end), so that a
        long run can report progress between calls. ``carry`` (B, :func:`carry_width`) holds what
        the next segment needs (plant state, held and delayed voltages, controller states); the
        kernel loads it at the start and stores it at the end, and fills it from
        ``initial_states`` when ``k_start == 0``. An empty ``carry`` (shape (0, 0)) is for a run
        in one call. Every number is the same, bit for bit, however a run is cut into segments:
        time is ``k * period`` with the absolute k, and nothing else depends on where a segment
        starts. ``sums``, ``status``, ``samples`` and the logs persist between calls.

    Writes ``sums`` (B, N_METRIC_SUMS) (the metric accumulators), ``status`` (B,) (a STATUS
    code), ``samples`` (B,) (samples taken: N + 1, or the sample at which the trial stopped) and
    ``final_states`` (B, size) (the state where it ended; written by the segment that ends the run).

    law : tuple (gains, initial state)
        With ``baseline[0] == KIND_LAW``: what a ControlLaw's ``gains`` packed and its initial state (its
        ``baseline_size`` entries). Its functions are this function's globals ``law_voltages``, ``law_update`` and
        ``law_row`` (the stand-ins below; :func:`make_two_link_law_core` compiles a copy of this function with the
        law's, in the loop's form of ``edrm.simulation._law_core``). The law reads an ``edrm.control.NominalView``
        of the nominal model at the measured state and an ``edrm.control.ReferenceView``, as on the core for URDF
        arms.
    """
    packs, nominal = plants
    filter_transition = control[3]
    references = reference[0]
    sums, status, samples = logs[4], logs[5], logs[6]
    kind, baseline_size = baseline[0], baseline[3]
    law_gains, law_initial = law
    batch = packs.shape[0]
    baseline_state = np.zeros(batch * baseline_size)  # trial b's from b * baseline_size, in its class's layout
    size = initial_states.shape[1]
    inductive = size == 6
    periods = references.shape[1] - 1
    derived = np.empty((batch, DERIVED_SIZE))
    for b in range(batch):
        derived[b] = derive(packs[b])
    nominal_derived = np.empty((1, DERIVED_SIZE))
    nominal_derived[0] = derive(nominal[0])
    p = filter_transition.shape[0]
    k_start, k_stop, carry = segment
    if k_stop < 0 or k_stop > periods + 1:
        k_stop = periods + 1
    width = CARRY_FIXED + 2 * p + baseline_size
    if carry.shape[0] == 0:  # a run in one call
        carry = np.zeros((batch, width))
    if k_start == 0:
        sums[:, :] = 0.0
        status[:] = STATUS_OK
        samples[:] = periods + 1
        carry[:, :] = 0.0
        carry[:, CARRY_STATE : CARRY_STATE + 4] = initial_states[:, :4]
        if kind == KIND_LAW:
            for b in range(batch):
                for j in range(baseline_size):
                    carry[b, CARRY_FIXED + 2 * p + j] = law_initial[j]
        if inductive:
            carry[:, CARRY_STATE + 4 : CARRY_STATE + 6] = initial_states[:, 4:6]
    alive = np.empty(batch, dtype=np.bool_)
    remaining = 0
    for b in range(batch):
        alive[b] = status[b] == STATUS_OK
        remaining += 1 if alive[b] else 0
    if remaining == 0:  # every trial stopped in an earlier segment (and that segment ended the run)
        return
    z = np.zeros(batch * 2 * p)  # the filter states of trial b, axis by axis, from 2 p b
    z_next = np.zeros(p)  # the filter update's scratch
    for b in range(batch):
        for j in range(2 * p):
            z[2 * p * b + j] = carry[b, CARRY_FIXED + j]
        for j in range(baseline_size):
            baseline_state[b * baseline_size + j] = carry[b, CARRY_FIXED + 2 * p + j]
    # what a ControlLaw reads and writes (the nominal model's constant parts filled once)
    view = NominalView(
        np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2)),
        np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((2, 2)), np.zeros(2),
    )  # fmt: skip
    target = ReferenceView(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    for j in range(2):
        view.rotor_inertia[j] = nominal_derived[0, D_REFLECTED + j]
        view.torque_gain[j] = nominal_derived[0, D_GAIN + j]
        view.speed_gain[j] = nominal_derived[0, D_VELOCITY + j]
    law_out, law_asked, law_applied = np.zeros(2), np.zeros(2), np.zeros(2)
    # the law's state of the trial at hand, copied from and back to baseline_state (no array views per sample)
    law_state = (np.zeros(baseline_size), np.zeros(baseline_size))
    law_log = np.zeros(baseline_size)
    # the state, one array per component (structure of arrays)
    q0, q1 = carry[:, CARRY_STATE].copy(), carry[:, CARRY_STATE + 1].copy()
    qd0, qd1 = carry[:, CARRY_STATE + 2].copy(), carry[:, CARRY_STATE + 3].copy()
    i0, i1 = carry[:, CARRY_STATE + 4].copy(), carry[:, CARRY_STATE + 5].copy()
    u0, u1 = np.zeros(batch), np.zeros(batch)
    previous0, previous1 = carry[:, CARRY_PREVIOUS].copy(), carry[:, CARRY_PREVIOUS + 1].copy()
    # computed, not yet applied (computation delay)
    pending0, pending1 = carry[:, CARRY_PENDING].copy(), carry[:, CARRY_PENDING + 1].copy()
    base_trig = np.zeros((6, batch))  # sin q1, cos q1, sin q2, cos q2, sin(q1 + q2), cos(q1 + q2) at a sub-step's start
    stages = np.zeros((12, batch))  # RK4 stage values and accumulators
    _builtin_samples(
        plants, (derived, nominal_derived), control, reference, settings, initial_states, logs, terms, sensor,
        baseline, law_gains, (k_start, k_stop, remaining),
        (carry, alive, z, z_next, baseline_state, view, target, law_out, law_asked, law_applied, law_state, law_log),
        (q0, q1, qd0, qd1, i0, i1, u0, u1, previous0, previous1, pending0, pending1, base_trig, stages),
    )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _rk4_period(packs, derived, terms, inductive, t, steps, alive, trajectory):
    """The plants of the trials still ``alive`` (B,) over one control period from t (s): RK4 sub-steps, u held.

    ``steps`` = (substeps, step, step / 2, step / 6) (s); ``trajectory`` is :func:`_run_samples`' (the state and
    the held voltages per component, the sines and cosines at a sub-step's start, the RK4 stages), changed in place.
    On the first sub-step the sines and cosines are the controller's (taken at the sample). ``terms`` as in
    :func:`_run_batch` (its first two entries, the plants' friction and load, are read).
    """
    friction_on, load_kind = terms[0], terms[1]
    q0, q1, qd0, qd1, i0, i1, u0, u1 = trajectory[:8]
    base_trig, stages = trajectory[12], trajectory[13]
    substeps, step, half, sixth = steps
    batch = packs.shape[0]
    sq0, sq1, sqd0, sqd1, si0, si1 = stages[0], stages[1], stages[2], stages[3], stages[4], stages[5]
    aq0, aq1, aqd0, aqd1, ai0, ai1 = stages[6], stages[7], stages[8], stages[9], stages[10], stages[11]
    for s in range(substeps):
        ts = t + s * step
        for b in range(batch):  # stage 1 (at the controller's sines and cosines on the first sub-step)
            if not alive[b]:
                continue
            if s > 0:  # the first sub-step starts where the controller took the sines and cosines
                s1, c1, s2, c2 = math.sin(q0[b]), math.cos(q0[b]), math.sin(q1[b]), math.cos(q1[b])
                base_trig[0, b], base_trig[1, b], base_trig[2, b], base_trig[3, b] = s1, c1, s2, c2
                base_trig[4, b], base_trig[5, b] = s1 * c2 + c1 * s2, c1 * c2 - s1 * s2
            f0, f1, g0, g1 = _derivative(
                packs, derived, b, friction_on, load_kind, inductive, ts, qd0[b], qd1[b], i0[b], i1[b], u0[b],
                u1[b], base_trig[2, b], base_trig[3, b], base_trig[1, b], base_trig[5, b],
            )  # fmt: skip
            aq0[b], aq1[b], aqd0[b], aqd1[b], ai0[b], ai1[b] = qd0[b], qd1[b], f0, f1, g0, g1
            sq0[b], sq1[b] = q0[b] + half * qd0[b], q1[b] + half * qd1[b]
            sqd0[b], sqd1[b] = qd0[b] + half * f0, qd1[b] + half * f1
            si0[b], si1[b] = i0[b] + half * g0, i1[b] + half * g1
        for b in range(batch):  # stage 2
            if not alive[b]:
                continue
            f0, f1, g0, g1 = _stage_derivative(
                packs,
                derived,
                b,
                friction_on,
                load_kind,
                inductive,
                ts + half,
                base_trig,
                half * aq0[b],
                half * aq1[b],
                sqd0[b],
                sqd1[b],
                si0[b],
                si1[b],
                u0[b],
                u1[b],
            )
            v0, v1 = sqd0[b], sqd1[b]
            aq0[b] += 2.0 * v0
            aq1[b] += 2.0 * v1
            aqd0[b] += 2.0 * f0
            aqd1[b] += 2.0 * f1
            ai0[b] += 2.0 * g0
            ai1[b] += 2.0 * g1
            sq0[b], sq1[b] = q0[b] + half * v0, q1[b] + half * v1
            sqd0[b], sqd1[b] = qd0[b] + half * f0, qd1[b] + half * f1
            si0[b], si1[b] = i0[b] + half * g0, i1[b] + half * g1
        for b in range(batch):  # stage 3
            if not alive[b]:
                continue
            f0, f1, g0, g1 = _stage_derivative(
                packs,
                derived,
                b,
                friction_on,
                load_kind,
                inductive,
                ts + half,
                base_trig,
                sq0[b] - q0[b],
                sq1[b] - q1[b],
                sqd0[b],
                sqd1[b],
                si0[b],
                si1[b],
                u0[b],
                u1[b],
            )
            v0, v1 = sqd0[b], sqd1[b]
            aq0[b] += 2.0 * v0
            aq1[b] += 2.0 * v1
            aqd0[b] += 2.0 * f0
            aqd1[b] += 2.0 * f1
            ai0[b] += 2.0 * g0
            ai1[b] += 2.0 * g1
            sq0[b], sq1[b] = q0[b] + step * v0, q1[b] + step * v1
            sqd0[b], sqd1[b] = qd0[b] + step * f0, qd1[b] + step * f1
            si0[b], si1[b] = i0[b] + step * g0, i1[b] + step * g1
        for b in range(batch):  # stage 4 and the step
            if not alive[b]:
                continue
            f0, f1, g0, g1 = _stage_derivative(
                packs,
                derived,
                b,
                friction_on,
                load_kind,
                inductive,
                ts + step,
                base_trig,
                sq0[b] - q0[b],
                sq1[b] - q1[b],
                sqd0[b],
                sqd1[b],
                si0[b],
                si1[b],
                u0[b],
                u1[b],
            )
            q0[b] += sixth * (aq0[b] + sqd0[b])
            q1[b] += sixth * (aq1[b] + sqd1[b])
            qd0[b] += sixth * (aqd0[b] + f0)
            qd1[b] += sixth * (aqd1[b] + f1)
            if inductive:
                i0[b] += sixth * (ai0[b] + g0)
                i1[b] += sixth * (ai1[b] + g1)
                # a drive's current limit (ElectricallyDrivenArm.limit_currents)
                limit0, limit1 = packs[b, MOTOR_CURRENT_LIMIT], packs[b, MOTOR_CURRENT_LIMIT + 1]
                i0[b] = min(max(i0[b], -limit0), limit0)
                i1[b] = min(max(i1[b], -limit1), limit1)


@njit(cache=True, inline="always", error_model="numpy")
def _run_samples(
    plants, derived_pair, control, reference, settings, initial_states, logs, terms, sensor, baseline, law_gains,
    bounds, work, trajectory,
):  # fmt: skip
    """The sample loop of :func:`_run_batch` over the workspace it allocated; allocates nothing itself.

    So it is compiled without numba's reference counting, for the built-in controllers (:func:`_builtin_samples`)
    and for a ControlLaw that allocates nothing (a copy with the law's functions, :func:`make_two_link_law_core`):
    counting the references of each array a law reads cost more than the law.
    The arguments are :func:`_run_batch`'s, and ``derived_pair`` = (derived (B, DERIVED_SIZE), nominal_derived
    (1, DERIVED_SIZE)), :func:`derive` of the packs; ``bounds`` = (k_start, k_stop, trials still running); ``work``
    and ``trajectory`` are the arrays :func:`_run_batch` made (the carry, the controllers' states and the law's
    views; the state and RK4 stages per component).
    """
    packs, nominal = plants
    derived, nominal_derived = derived_pair
    a0, a1, mu, filter_transition, filter_input, corrective = control
    references, paths, reference_of = reference
    period, substeps, voltage_limit, max_joint_speed, singularity_threshold = settings
    sensing, resolution, noise, delay = sensor
    kind, baseline_gains, baseline_matrices, baseline_size, windup_mode, windup_input = baseline
    log_x, log_h, log_u, log_z, sums, status, samples, final_states = logs
    nominal_friction, nominal_load = terms[2], terms[3]
    k_start, k_stop, remaining = bounds
    carry, alive, z, z_next, baseline_state, view, target, law_out, law_asked, law_applied, law_state, law_log = work
    q0, q1, qd0, qd1, i0, i1, u0, u1, previous0, previous1, pending0, pending1, base_trig = trajectory[:13]
    batch = packs.shape[0]
    inductive = initial_states.shape[1] == 6
    periods = references.shape[1] - 1
    p = filter_transition.shape[0]
    step = period / substeps
    half = 0.5 * step
    sixth = step / 6.0
    logging = log_x.shape[0] > 0
    for k in range(k_start, k_stop):
        t = k * period
        for b in range(batch):
            if not alive[b]:
                continue
            code = STATUS_OK
            if not (math.isfinite(q0[b]) and math.isfinite(q1[b]) and math.isfinite(qd0[b]) and math.isfinite(qd1[b])
                    and math.isfinite(i0[b]) and math.isfinite(i1[b])):  # fmt: skip
                code = STATUS_NONFINITE_STATE
            elif max(abs(qd0[b]), abs(qd1[b])) > max_joint_speed:
                code = STATUS_RUNAWAY
            if code == STATUS_OK:
                s1, c1, s2, c2 = math.sin(q0[b]), math.cos(q0[b]), math.sin(q1[b]), math.cos(q1[b])
                trig = (s1, c1, s2, c2, s1 * c2 + c1 * s2, c1 * c2 - s1 * s2)  # q1 + q2 by the addition theorems
                hx, hy, j11, j12, j21, j22, _, _ = _kinematics(packs, b, trig[0], trig[1], trig[4], trig[5], 0.0, 0.0)
                if _near_singular(j11, j12, j21, j22, singularity_threshold):
                    code = STATUS_SINGULAR
            if code == STATUS_OK:
                r = reference_of[b]
                mhx = mhy = mvx = mvy = hd0 = hd1 = hdv0 = hdv1 = c0 = c1 = 0.0
                measured_trig = trig
                mq0, mq1 = q0[b], q1[b]
                mqd0, mqd1 = qd0[b], qd1[b]
                if sensing:  # quantised, noisy joint measurements (as SimulationOptions documents)
                    if resolution > 0.0:
                        # np.floor stays a float; numba's math.floor is an int64, which overflows for fine encoders
                        mq0 = resolution * np.floor(mq0 / resolution + 0.5)
                        mq1 = resolution * np.floor(mq1 / resolution + 0.5)
                    mq0, mq1 = mq0 + noise[k, 0], mq1 + noise[k, 1]
                    mqd0, mqd1 = mqd0 + noise[k, 2], mqd1 + noise[k, 3]
                    ms1, mc1, ms2, mc2 = math.sin(mq0), math.cos(mq0), math.sin(mq1), math.cos(mq1)
                    measured_trig = (ms1, mc1, ms2, mc2, ms1 * mc2 + mc1 * ms2, mc1 * mc2 - ms1 * ms2)
                if kind == KIND_PROPOSED:
                    v0, v1, xi0, xi1, used_jacobian, used_dbar = _controller(
                        nominal, nominal_derived, nominal_friction, nominal_load, a0, a1, mu, corrective, t, mqd0, mqd1,
                        measured_trig, references[r, k, 0], references[r, k, 1], references[r, k, 2],
                        references[r, k, 3], paths[r, k, 0], paths[r, k, 1], z, 2 * p * b,
                    )  # fmt: skip
                elif kind == KIND_LAW:
                    xi0, xi1 = _law_inputs(
                        nominal, nominal_derived, nominal_friction, nominal_load, a0, a1, t, mq0, mq1, mqd0, mqd1,
                        measured_trig, references, paths, r, k, view, target,
                    )  # fmt: skip
                    for j in range(baseline_size):
                        law_state[0][j] = baseline_state[b * baseline_size + j]
                    law_voltages(law_gains, t, view, target, law_state, law_out)
                    v0, v1 = law_out[0], law_out[1]
                    used_jacobian = (view.jacobian[0, 0], view.jacobian[0, 1], view.jacobian[1, 0], view.jacobian[1, 1])
                    used_dbar = used_jacobian  # read only by the built-ins' anti-windup (windup_mode NONE here)
                else:
                    ms1, mc1, ms2, mc2, ms12, mc12 = measured_trig
                    mhx, mhy, mj11, mj12, mj21, mj22, mjd0, mjd1 = _kinematics(
                        nominal, 0, ms1, mc1, ms12, mc12, mqd0, mqd1
                    )
                    mvx, mvy = mj11 * mqd0 + mj12 * mqd1, mj21 * mqd0 + mj22 * mqd1
                    hd0, hd1, hdv0, hdv1 = (
                        references[r, k, 0],
                        references[r, k, 1],
                        references[r, k, 2],
                        references[r, k, 3],
                    )
                    hdd0 = a0[0] * (paths[r, k, 0] - hd0) - a1[0] * hdv0  # eq. 16
                    hdd1 = a0[1] * (paths[r, k, 1] - hd1) - a1[1] * hdv1
                    c0, c1 = _baseline_command(
                        kind,
                        baseline_gains,
                        baseline_state,
                        b * baseline_size,
                        t,
                        mhx,
                        mhy,
                        mvx,
                        mvy,
                        hd0,
                        hd1,
                        hdv0,
                        hdv1,
                        hdd0,
                        hdd1,
                    )
                    acc0, acc1 = _solve2(mj11, mj12, mj21, mj22, c0 - mjd0, c1 - mjd1)
                    d11, d12, d21, d22, cb0, cb1 = _dbar_cbar(
                        nominal, nominal_derived, 0, nominal_friction, nominal_load, t, ms2, mc2, mc1, mc12, mqd0, mqd1
                    )
                    v0, v1 = d11 * acc0 + d12 * acc1 + cb0, d21 * acc0 + d22 * acc1 + cb1
                    xi0, xi1 = mhx - hd0, mhy - hd1
                    used_jacobian, used_dbar = (mj11, mj12, mj21, mj22), (d11, d12, d21, d22)
                asked0, asked1 = v0, v1
                v0 = min(max(v0, -voltage_limit), voltage_limit)
                v1 = min(max(v1, -voltage_limit), voltage_limit)
                if not (math.isfinite(v0) and math.isfinite(v1)):
                    code = STATUS_NONFINITE_VOLTAGE
                # a sample the limit changed: the states learn the shortfall (the controller's limited_update)
                windup = windup_mode if (v0 != asked0 or v1 != asked1) else WINDUP_NONE
                short0 = short1 = 0.0
                at_current_limit = False
                applied0, applied1 = v0, v1  # what the controller learns the drives applied
                if packs[b, MOTOR_CURRENT_LIMIT] < math.inf or packs[b, MOTOR_CURRENT_LIMIT + 1] < math.inf:
                    if inductive:  # the plant holds the currents; the controller learns the holding voltages
                        applied0, hit0 = _holding_voltage(packs, b, 0, qd0[b], i0[b], v0)
                        applied1, hit1 = _holding_voltage(packs, b, 1, qd1[b], i1[b], v1)
                    else:  # L = 0: u within Kb q'/r +- R i_max, at the true joint speeds
                        v0, hit0 = _current_limited(packs, b, 0, qd0[b], v0)
                        v1, hit1 = _current_limited(packs, b, 1, qd1[b], v1)
                        applied0, applied1 = v0, v1
                    at_current_limit = hit0 or hit1
                    if not (math.isfinite(v0) and math.isfinite(v1)):
                        code = STATUS_NONFINITE_VOLTAGE
                    windup = windup_mode if (applied0 != asked0 or applied1 != asked1) else WINDUP_NONE
                if windup != WINDUP_NONE and code == STATUS_OK:
                    short0, short1 = _shortfall(used_jacobian, used_dbar, applied0 - asked0, applied1 - asked1)
            if code != STATUS_OK:
                status[b], samples[b], alive[b] = code, k, False
                remaining -= 1
                continue
            if delay:  # apply what the previous sample computed
                held0, held1 = pending0[b], pending1[b]
                pending0[b], pending1[b] = v0, v1
                v0, v1 = held0, held1
            u0[b], u1[b] = v0, v1
            for j in range(6):
                base_trig[j, b] = trig[j]
            if logging:
                log_x[k, 0], log_x[k, 1], log_x[k, 2], log_x[k, 3] = q0[b], q1[b], qd0[b], qd1[b]
                if inductive:
                    log_x[k, 4], log_x[k, 5] = i0[b], i1[b]
                log_h[k, 0], log_h[k, 1] = hx, hy
                log_u[k, 0], log_u[k, 1] = v0, v1
                if kind == KIND_PROPOSED:
                    for j in range(2 * p):
                        log_z[k, j] = z[2 * p * b + j]
                elif kind == KIND_LAW:
                    law_row(law_gains, law_state, law_log)
                    for j in range(baseline_size):
                        log_z[k, j] = law_log[j]
                else:
                    for j in range(baseline_size):
                        log_z[k, j] = baseline_state[b * baseline_size + j]
            ex, ey = hx - references[r, k, 0], hy - references[r, k, 1]
            task_sq = ex * ex + ey * ey
            px, py = hx - paths[r, k, 0], hy - paths[r, k, 1]
            path_sq = px * px + py * py
            sums[b, 0] += task_sq
            sums[b, 1] = max(sums[b, 1], task_sq)  # squared until the end of the run
            sums[b, 2] += path_sq
            sums[b, 3] = max(sums[b, 3], path_sq)
            sums[b, 4] = max(sums[b, 4], abs(v0), abs(v1))
            sums[b, 5] += v0 * v0 + v1 * v1
            if k > 0:
                sums[b, 6] += abs(v0 - previous0[b]) + abs(v1 - previous1[b])
            sums[b, 7] += 1.0
            if max(abs(v0), abs(v1)) >= voltage_limit or at_current_limit:  # at either limit (inf: none)
                sums[b, 8] += 1.0
            previous0[b], previous1[b] = v0, v1
            if kind == KIND_LAW:  # the law's update over the period (view and target are still trial b's)
                law_asked[0], law_asked[1] = asked0, asked1
                law_applied[0], law_applied[1] = applied0, applied1
                limited = applied0 != asked0 or applied1 != asked1
                law_update(law_gains, t, period, view, target, law_state, law_asked, law_applied, limited)
                for j in range(baseline_size):
                    baseline_state[b * baseline_size + j] = law_state[0][j]
                continue
            if kind != KIND_PROPOSED:
                _baseline_update(
                    kind,
                    baseline_gains,
                    baseline_matrices,
                    baseline_state,
                    b * baseline_size,
                    t,
                    mhx,
                    mhy,
                    mvx,
                    mvy,
                    hd0,
                    hd1,
                    hdv0,
                    hdv1,
                    c0,
                    c1,
                    windup,
                    short0,
                    short1,
                )
                continue
            # the corrective filter's zero-order-hold update (TaskSpaceRobustController.sampled_update), and its
            # limited_update on a sample the limit changed
            filter_windup = windup if corrective else WINDUP_NONE
            filter_update(
                filter_transition, filter_input, mu, 0, z, 2 * p * b, xi0, filter_windup, short0 / a0[0], windup_input,
                z_next,
            )  # fmt: skip
            filter_update(
                filter_transition, filter_input, mu, 1, z, 2 * p * b + p, xi1, filter_windup, short1 / a0[1],
                windup_input, z_next,
            )  # fmt: skip
        if k == periods or remaining == 0:
            break
        _rk4_period(packs, derived, terms, inductive, t, (substeps, step, half, sixth), alive, trajectory)
    for b in range(batch):
        carry[b, CARRY_STATE], carry[b, CARRY_STATE + 1], carry[b, CARRY_STATE + 2] = q0[b], q1[b], qd0[b]
        carry[b, CARRY_STATE + 3], carry[b, CARRY_STATE + 4], carry[b, CARRY_STATE + 5] = qd1[b], i0[b], i1[b]
        carry[b, CARRY_PREVIOUS], carry[b, CARRY_PREVIOUS + 1] = previous0[b], previous1[b]
        carry[b, CARRY_PENDING], carry[b, CARRY_PENDING + 1] = pending0[b], pending1[b]
        for j in range(2 * p):
            carry[b, CARRY_FIXED + j] = z[2 * p * b + j]
        for j in range(baseline_size):
            carry[b, CARRY_FIXED + 2 * p + j] = baseline_state[b * baseline_size + j]
    if remaining > 0 and k_stop < periods + 1:
        return  # the run goes on in the next segment
    for b in range(batch):
        sums[b, 1] = math.sqrt(sums[b, 1])
        sums[b, 3] = math.sqrt(sums[b, 3])
        final_states[b, 0], final_states[b, 1], final_states[b, 2], final_states[b, 3] = q0[b], q1[b], qd0[b], qd1[b]
        if inductive:
            final_states[b, 4], final_states[b, 5] = i0[b], i1[b]


def _with_globals(function, **names):  # type: ignore[no-untyped-def]
    """A copy of a numba function's code with other globals, to be inlined (numba resolves globals when it compiles)."""
    import types

    source = function.py_func
    namespace = {**source.__globals__, **names}
    copy = types.FunctionType(source.__code__, namespace, source.__name__, source.__defaults__, source.__closure__)
    return njit(inline="always", error_model="numpy")(copy)


def _sample_loops(samples, *, refcounting, plain_kind):  # type: ignore[no-untyped-def]
    """``(general, plain)``: ``samples`` (:func:`_run_samples` or a copy) as functions of their own, to be called.

    Called (not inlined) from the allocating part, and compiled with numba's reference counting only where
    ``refcounting``: a loop that allocates nothing runs several times faster without it (counting the references
    of the arrays the laws' functions read costs more than the laws). ``plain`` fixes the plain variant's
    terms, sensors and controller kind (``plain_kind``) inside its compiled unit, so that the unused code
    compiles away.
    """

    @njit(error_model="numpy", _nrt=refcounting)
    def general(  # type: ignore[no-untyped-def]
        plants, derived_pair, control, reference, settings, initial_states, logs, terms, sensor, baseline, law_gains,
        bounds, work, trajectory,
    ):  # fmt: skip
        samples(
            plants, derived_pair, control, reference, settings, initial_states, logs, terms, sensor, baseline,
            law_gains, bounds, work, trajectory,
        )  # fmt: skip

    @njit(error_model="numpy", _nrt=refcounting)
    def plain(  # type: ignore[no-untyped-def]
        plants, derived_pair, control, reference, settings, initial_states, logs, terms, sensor, baseline, law_gains,
        bounds, work, trajectory,
    ):  # fmt: skip
        samples(
            plants, derived_pair, control, reference, settings, initial_states, logs,
            (False, LOAD_NONE, False, LOAD_NONE), (False, 0.0, sensor[2], False),
            (plain_kind, baseline[1], baseline[2], baseline[3], baseline[4], baseline[5]), law_gains, bounds, work,
            trajectory,
        )  # fmt: skip

    return general, plain


# the built-in controllers' sample loops (they allocate nothing)
_builtin_samples, _builtin_samples_plain = _sample_loops(_run_samples, refcounting=False, plain_kind=KIND_PROPOSED)
_run_batch_plain = _with_globals(_run_batch, _builtin_samples=_builtin_samples_plain)


@njit(cache=True, error_model="numpy")
def run_batch(plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment):
    """The general kernel (see :func:`_run_batch` for the arguments): friction and load torques as ``terms`` say."""
    no_law = ((0.0,), np.zeros(0))
    _run_batch(plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment, no_law)


@njit(cache=True, error_model="numpy")
def run_batch_plain(plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment):
    """:func:`_run_batch` without friction, load torques, sensors and delay (all must be off): about twice as fast."""
    _run_batch_plain(
        plants, control, reference, settings, initial_states, logs, (False, LOAD_NONE, False, LOAD_NONE),
        (False, 0.0, sensor[2], False),
        (KIND_PROPOSED, baseline[1], baseline[2], baseline[3], baseline[4], baseline[5]), segment,
        ((0.0,), np.zeros(0)),
    )  # fmt: skip


# the built-in laws live in edrm.control's modules: numba checks only this file for staleness, so the two cores'
# cache entries are keyed on every module they hold as well (edrm.simulation._law_cache.KERNEL_MODULES)
cache_under(run_batch, "two-link-builtin")
cache_under(run_batch_plain, "two-link-builtin-plain")


def make_two_link_law_core(voltage_law, update_law, state_row, *, identity, refcounting=False):  # type: ignore[no-untyped-def]
    """The kernels (:func:`run_batch`'s arguments) with one ControlLaw in it: ``(general, plain)``.

    ``plain`` is :func:`run_batch_plain`'s counterpart (no friction, load torques, sensors or delay; faster), each
    compiled on first use and cached under ``identity``. ``voltage_law``, ``update_law``, ``state_row`` are the
    law's functions in the loop's form (``edrm.simulation._law_core``); ``baseline`` is
    :func:`edrm.simulation._compiled.baseline_arrays`' tuple for the law, ``(KIND_LAW, ..., state size,
    WINDUP_NONE, ..., gains, initial state)``. ``refcounting``: compile the sample loop with numba's reference
    counting, for a law that allocates arrays; without it (a law that only writes into the arrays it is given)
    the loop runs several times faster per sample.
    """
    # the law is called directly and inlined, as the built-ins' stand-ins are in run_batch
    samples = _with_globals(_run_samples, law_voltages=voltage_law, law_update=update_law, law_row=state_row)

    general_samples, plain_samples = _sample_loops(samples, refcounting=refcounting, plain_kind=KIND_LAW)
    batch = _with_globals(_run_batch, _builtin_samples=general_samples)
    batch_plain = _with_globals(_run_batch, _builtin_samples=plain_samples)

    @njit(error_model="numpy")
    def run_law_batch(  # type: ignore[no-untyped-def]
        plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment
    ):  # fmt: skip
        batch(
            plants, control, reference, settings, initial_states, logs, terms, sensor,
            (KIND_LAW, baseline[1], baseline[2], baseline[3], WINDUP_NONE, baseline[5]), segment,
            (baseline[6], baseline[7]),
        )  # fmt: skip

    @njit(error_model="numpy")
    def run_law_batch_plain(  # type: ignore[no-untyped-def]
        plants, control, reference, settings, initial_states, logs, terms, sensor, baseline, segment
    ):  # fmt: skip
        batch_plain(
            plants, control, reference, settings, initial_states, logs, (False, LOAD_NONE, False, LOAD_NONE),
            (False, 0.0, sensor[2], False),
            (KIND_LAW, baseline[1], baseline[2], baseline[3], WINDUP_NONE, baseline[5]), segment,
            (baseline[6], baseline[7]),
        )  # fmt: skip

    counting = "|refcounting" if refcounting else ""
    cache_under(run_law_batch, f"two-link|{identity}{counting}")
    cache_under(run_law_batch_plain, f"two-link-plain|{identity}{counting}")
    return run_law_batch, run_law_batch_plain


def whole_run() -> tuple:
    """The ``segment`` argument of :func:`_run_batch` for a run in one call."""
    return (0, -1, np.zeros((0, 0)))


def kernel_for(plant_pack: np.ndarray, nominal_pack: np.ndarray, options, baseline: tuple, law=None) -> tuple:
    """The fastest kernel for these packs, ``SimulationOptions`` and controller, with its ten trailing arguments.

    The last of them is the ``segment`` (:func:`whole_run`); a segmented run replaces it. ``law``: the
    ``edrm.control.LawController`` of a ``KIND_LAW`` baseline, whose law's own kernel runs it.
    """
    flags = (*pack_flags(plant_pack), *pack_flags(nominal_pack))
    sensing = options.has_sensor_model
    noise = options.measurement_noise(2) if sensing else np.zeros((0, 4))
    delay = bool(options.computation_delay)
    arguments = (flags, (sensing, options.encoder_resolution, noise, delay), baseline, whole_run())
    plain = flags == (False, LOAD_NONE, False, LOAD_NONE) and not sensing and not options.computation_delay
    if baseline[0] == KIND_LAW:
        from edrm.simulation._law_core import needs_refcounting, two_link_law_core

        cores = two_link_law_core(law.law, refcounting=needs_refcounting(law))
        return cores[1 if plain else 0], arguments
    plain = plain and baseline[0] == KIND_PROPOSED
    return (run_batch_plain if plain else run_batch), arguments
