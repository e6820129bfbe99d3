"""The rigid-body terms of any serial arm in one recursive pass (numba): D(q), C(q, q') q' + g(q), h, J, J' q'.

The arm is data, not code: a :class:`~edrm.simulation._chain.ChainModel` (flat arrays exported once from
the arm's Pinocchio model by :func:`~edrm.simulation._chain.export_chain`), so one compiled function serves
every robot. Pinocchio stays the reference: ``tests/test_chain.py`` holds these terms to the arm's own methods.

Every spatial vector is written in world coordinates at the world origin O (Featherstone's "spatial vectors
in base coordinates"): a motion ``(omega, v_O)`` (angular velocity, and the velocity of the body point at O)
and a force ``(n_O, f)`` (moment about O, and force). Inertias of bodies at one point then add without
transforms, and every joint's motion subspace is a plain 6-vector: ``(z, o x z)`` for a revolute joint with
world axis ``z`` through ``o``, ``(0, z)`` for a prismatic one. One call makes

1. a forward pass (parents first): each joint frame's world rotation and origin, its body's spatial velocity
   and its spatial acceleration at ``q'' = 0`` (the velocity-product term ``v_parent x S q'``), and the
   body's own Newton-Euler force ``I (a - a_g) + v x* (I v)`` with gravity as the base acceleration
   ``a_g = (0, g)`` (that is, the base accelerating at ``-g``);
2. a backward pass (children first): the subtree forces (RNEA with ``q'' = 0``: ``tau_i = S_i . F_i`` is
   ``C q' + g``) and the composite inertias (CRBA: ``D_ij = S_j . (I^c_i S_i)`` for each ancestor j of i);
3. the task terms (when asked): the tip's world position and rotation, the columns of its Jacobian from the
   joint axes (``z_j x (p - o_j)`` and ``z_j``; ``z_j`` and 0 for a prismatic joint), and its classical
   acceleration at ``q'' = 0`` (``a_O + alpha x p + omega x v_p``, no gravity); a pose task's orientation rows
   ``J_r(phi)^-1 R^T z_j`` and ``(d/dt J_r^-1) omega_b + J_r^-1 alpha_b`` with ``phi = log(R_ref^T R)``
   (docs/design.md section 6 and :mod:`edrm._rotations`, whose series and thresholds are repeated here).

Joint positions come in the arm's order (``UrdfArm.joint_names``) and the results go out in it; inside, the
model's order (parents first) is used, through ``ChainModel.order``. Division follows IEEE rules
(``error_model="numpy"``). Small helpers take and return scalars and are ``inline="always"``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from edrm.simulation._chain import ChainModel

# -- the workspace: one row per joint (model order), these columns ----------------------------------
_ROT = 0  # the joint frame's world rotation R_i, row-major (9)
_ORIGIN = 9  # its world origin o_i (3)
_MOTION = 12  # the joint's motion subspace S_i at O: angular, linear (6)
_VEL = 18  # the body's spatial velocity (omega, v_O) (6)
_ACC = 24  # its spatial acceleration at q'' = 0, without gravity (alpha, a_O) (6)
_FORCE = 30  # its Newton-Euler force (n_O, f) (6); after the backward pass, its subtree's
_MASS = 36  # its mass (1), first moment m c (3) and rotational inertia about O (xx, yy, zz, xy, xz, yz) (6);
_FIRST = 37  # after the backward pass, its subtree's (the composite inertia)
_INERTIA = 40
_TEMP = 46  # R_i I_i, row-major (9), while the inertia turns to world axes; then (tip row) the tip rotation
_Q = 55  # q_i and q'_i in model order
_QD = 56
_TAU = 57  # C q' + g, model order
_SUPPORT = 58  # 1.0 for a joint that moves the tip frame, else 0.0
_D = 59  # row i of D in model order (n)
#: Columns of the workspace besides the n of D: a workspace is ``np.empty((n, WORK_COLUMNS + n))``.
WORK_COLUMNS = 59

# -- rotation-vector series (edrm._rotations: the same thresholds and coefficients)
_SERIES_C = 0.1
_SERIES_C_RATE = 0.3
_SERIES_LOG = 1e-4  # below this angle theta / sin(theta) comes from its series
_LOG_NEAR_PI = -0.5  # cos(theta) below this: the axis from the symmetric part of R (accurate up to pi)


@njit(cache=True, inline="always", error_model="numpy")
def _cross(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> tuple[float, float, float]:
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always", error_model="numpy")
def _pick(row: int, x: float, y: float, z: float) -> float:
    if row == 0:
        return x
    if row == 1:
        return y
    return z


@njit(cache=True, inline="always", error_model="numpy")
def _inertia_times(
    work: np.ndarray, i: int, wx: float, wy: float, wz: float, vx: float, vy: float, vz: float
) -> tuple[float, float, float, float, float, float]:
    """``I (omega, v_O)`` of row i's inertia (mass, first moment h, rotational inertia about O): ``(H, L)``.

    ``H = I_O omega + h x v_O`` (moment about O), ``L = m v_O + omega x h`` (momentum).
    """
    m = work[i, _MASS]
    hx, hy, hz = work[i, _FIRST], work[i, _FIRST + 1], work[i, _FIRST + 2]
    ixx, iyy, izz = work[i, _INERTIA], work[i, _INERTIA + 1], work[i, _INERTIA + 2]
    ixy, ixz, iyz = work[i, _INERTIA + 3], work[i, _INERTIA + 4], work[i, _INERTIA + 5]
    cx, cy, cz = _cross(hx, hy, hz, vx, vy, vz)
    lx, ly, lz = _cross(wx, wy, wz, hx, hy, hz)
    return (
        ixx * wx + ixy * wy + ixz * wz + cx,
        ixy * wx + iyy * wy + iyz * wz + cy,
        ixz * wx + iyz * wy + izz * wz + cz,
        m * vx + lx,
        m * vy + ly,
        m * vz + lz,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _c(theta: float) -> float:
    """``c(theta) = 1 / theta^2 - (1 + cos theta) / (2 theta sin theta)`` (edrm._rotations._c)."""
    if theta < _SERIES_C:
        t2 = theta * theta
        return 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 / 47900160.0)))
    half = 0.5 * theta
    return 1.0 / (theta * theta) - math.cos(half) / (2.0 * theta * math.sin(half))


@njit(cache=True, inline="always", error_model="numpy")
def _c_rate_over_theta(theta: float) -> float:
    """``c'(theta) / theta`` (edrm._rotations._c_rate_over_theta)."""
    if theta < _SERIES_C_RATE:
        t2 = theta * theta
        return 1.0 / 360.0 + t2 * (1.0 / 7560.0 + t2 * (1.0 / 201600.0 + t2 / 5987520.0))
    half = 0.5 * theta
    sine = math.sin(half)
    derivative = (
        -2.0 / (theta * theta * theta)
        + 1.0 / (4.0 * theta * sine * sine)
        + math.cos(half) / (2.0 * theta * theta * sine)
    )
    return derivative / theta


@njit(cache=True, inline="always", error_model="numpy")
def _jr_inverse_times(
    px: float, py: float, pz: float, c: float, vx: float, vy: float, vz: float
) -> tuple[float, float, float]:
    """``J_r(phi)^-1 v = v + phi x v / 2 + c (phi (phi . v) - theta^2 v)``, with ``c = c(|phi|)``."""
    theta_sq = px * px + py * py + pz * pz
    dot = px * vx + py * vy + pz * vz
    kx, ky, kz = _cross(px, py, pz, vx, vy, vz)
    return (
        vx + 0.5 * kx + c * (px * dot - theta_sq * vx),
        vy + 0.5 * ky + c * (py * dot - theta_sq * vy),
        vz + 0.5 * kz + c * (pz * dot - theta_sq * vz),
    )


@njit(cache=True, error_model="numpy")
def log_rotation(
    m00: float,
    m01: float,
    m02: float,
    m10: float,
    m11: float,
    m12: float,
    m20: float,
    m21: float,
    m22: float,
) -> tuple[float, float, float]:
    """The rotation vector (rad, angle in [0, pi]) of the rotation matrix with these entries.

    The angle is ``atan2(sin, cos)`` of the skew and trace parts (accurate near 0 and near pi, unlike acos);
    ``phi = theta / sin(theta) * vee(skew part)``, with the series of ``theta / sin(theta)`` near 0. For
    ``cos(theta) < -0.5`` the axis comes from the symmetric part instead (``(R + R^T) / 2 - cos I =
    (1 - cos) a a^T``, signed by the skew part), which stays accurate up to pi.
    """
    cosine = 0.5 * (m00 + m11 + m22 - 1.0)
    sx, sy, sz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    sine = math.sqrt(sx * sx + sy * sy + sz * sz)
    theta = math.atan2(sine, cosine)
    if cosine >= _LOG_NEAR_PI:
        if theta < _SERIES_LOG:
            t2 = theta * theta
            ratio = 1.0 + t2 * (1.0 / 6.0 + t2 * 7.0 / 360.0)
        else:
            ratio = theta / sine
        return ratio * sx, ratio * sy, ratio * sz
    scale = 1.0 - cosine  # in (1.5, 2]
    bxx, byy, bzz = m00 - cosine, m11 - cosine, m22 - cosine
    bxy, bxz, byz = 0.5 * (m01 + m10), 0.5 * (m02 + m20), 0.5 * (m12 + m21)
    if bxx >= byy and bxx >= bzz:
        ax = math.sqrt(max(bxx, 0.0) / scale)
        ay, az = bxy / (scale * ax), bxz / (scale * ax)
    elif byy >= bzz:
        ay = math.sqrt(max(byy, 0.0) / scale)
        ax, az = bxy / (scale * ay), byz / (scale * ay)
    else:
        az = math.sqrt(max(bzz, 0.0) / scale)
        ax, ay = bxz / (scale * az), byz / (scale * az)
    if ax * sx + ay * sy + az * sz < 0.0:
        ax, ay, az = -ax, -ay, -az
    return theta * ax, theta * ay, theta * az


@njit(cache=True, error_model="numpy")
def chain_terms_work(
    model: ChainModel,
    q: np.ndarray,
    qd: np.ndarray,
    with_task: bool,
    D: np.ndarray,
    bias: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    jdqd: np.ndarray,
    work: np.ndarray,
) -> None:
    """:func:`chain_terms` with a workspace of the caller's, ``work`` (n, WORK_COLUMNS + n): no allocation."""
    parent = model.parent
    order = model.order
    n = parent.shape[0]
    gx, gy, gz = model.gravity[0], model.gravity[1], model.gravity[2]
    for k in range(n):
        i = order[k]
        work[i, _Q] = q[k]
        work[i, _QD] = qd[k]

    # -- forward pass: placements, motion subspaces, velocities, accelerations, each body's own force
    for i in range(n):
        p = parent[i]
        qi = work[i, _Q]
        qdi = work[i, _QD]
        # A = R_p Rplace_i (into _ROT), o = o_p + R_p tplace_i
        if p < 0:
            for r in range(3):
                for c in range(3):
                    work[i, _ROT + 3 * r + c] = model.placement_rotation[i, r, c]
                work[i, _ORIGIN + r] = model.placement_translation[i, r]
        else:
            for r in range(3):
                origin = work[p, _ORIGIN + r]
                for c in range(3):
                    s = 0.0
                    for k in range(3):
                        s += work[p, _ROT + 3 * r + k] * model.placement_rotation[i, k, c]
                    work[i, _ROT + 3 * r + c] = s
                    origin += work[p, _ROT + 3 * r + c] * model.placement_translation[i, c]
                work[i, _ORIGIN + r] = origin
        ax, ay, az = model.axis[i, 0], model.axis[i, 1], model.axis[i, 2]
        # the world axis A a (the joint's own rotation leaves its axis where it is)
        zx = work[i, _ROT] * ax + work[i, _ROT + 1] * ay + work[i, _ROT + 2] * az
        zy = work[i, _ROT + 3] * ax + work[i, _ROT + 4] * ay + work[i, _ROT + 5] * az
        zz = work[i, _ROT + 6] * ax + work[i, _ROT + 7] * ay + work[i, _ROT + 8] * az
        if model.prismatic[i] != 0:
            work[i, _ORIGIN] += zx * qi
            work[i, _ORIGIN + 1] += zy * qi
            work[i, _ORIGIN + 2] += zz * qi
            sax, say, saz, slx, sly, slz = 0.0, 0.0, 0.0, zx, zy, zz
        else:
            # R_i = A Rot(a, q), Rot = cos I + sin [a] + (1 - cos) a a^T
            cq, sq = math.cos(qi), math.sin(qi)
            t = 1.0 - cq
            r00, r01, r02 = cq + t * ax * ax, t * ax * ay - sq * az, t * ax * az + sq * ay
            r10, r11, r12 = t * ax * ay + sq * az, cq + t * ay * ay, t * ay * az - sq * ax
            r20, r21, r22 = t * ax * az - sq * ay, t * ay * az + sq * ax, cq + t * az * az
            for r in range(3):
                x, y, z = work[i, _ROT + 3 * r], work[i, _ROT + 3 * r + 1], work[i, _ROT + 3 * r + 2]
                work[i, _ROT + 3 * r] = x * r00 + y * r10 + z * r20
                work[i, _ROT + 3 * r + 1] = x * r01 + y * r11 + z * r21
                work[i, _ROT + 3 * r + 2] = x * r02 + y * r12 + z * r22
            ox, oy, oz = work[i, _ORIGIN], work[i, _ORIGIN + 1], work[i, _ORIGIN + 2]
            slx, sly, slz = _cross(ox, oy, oz, zx, zy, zz)
            sax, say, saz = zx, zy, zz
        work[i, _MOTION] = sax
        work[i, _MOTION + 1] = say
        work[i, _MOTION + 2] = saz
        work[i, _MOTION + 3] = slx
        work[i, _MOTION + 4] = sly
        work[i, _MOTION + 5] = slz

        # velocity v_i = v_p + S q'; acceleration a_i = a_p + (v_p x S) q' (q'' = 0, no gravity)
        if p < 0:
            pwx, pwy, pwz, pvx, pvy, pvz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            pax, pay, paz, plx, ply, plz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        else:
            pwx, pwy, pwz = work[p, _VEL], work[p, _VEL + 1], work[p, _VEL + 2]
            pvx, pvy, pvz = work[p, _VEL + 3], work[p, _VEL + 4], work[p, _VEL + 5]
            pax, pay, paz = work[p, _ACC], work[p, _ACC + 1], work[p, _ACC + 2]
            plx, ply, plz = work[p, _ACC + 3], work[p, _ACC + 4], work[p, _ACC + 5]
        wx, wy, wz = pwx + sax * qdi, pwy + say * qdi, pwz + saz * qdi
        vx, vy, vz = pvx + slx * qdi, pvy + sly * qdi, pvz + slz * qdi
        # v_p x S = (w_p x S_ang, w_p x S_lin + v_p x S_ang)
        c1x, c1y, c1z = _cross(pwx, pwy, pwz, sax, say, saz)
        c2x, c2y, c2z = _cross(pwx, pwy, pwz, slx, sly, slz)
        c3x, c3y, c3z = _cross(pvx, pvy, pvz, sax, say, saz)
        alx, aly, alz = pax + c1x * qdi, pay + c1y * qdi, paz + c1z * qdi
        acx, acy, acz = plx + (c2x + c3x) * qdi, ply + (c2y + c3y) * qdi, plz + (c2z + c3z) * qdi
        work[i, _VEL] = wx
        work[i, _VEL + 1] = wy
        work[i, _VEL + 2] = wz
        work[i, _VEL + 3] = vx
        work[i, _VEL + 4] = vy
        work[i, _VEL + 5] = vz
        work[i, _ACC] = alx
        work[i, _ACC + 1] = aly
        work[i, _ACC + 2] = alz
        work[i, _ACC + 3] = acx
        work[i, _ACC + 4] = acy
        work[i, _ACC + 5] = acz

        # the body's inertia at O: c = o + R com, I_w = R I R^T, I_O = I_w + m (|c|^2 1 - c c^T)
        m = model.mass[i]
        cx, cy, cz = work[i, _ORIGIN], work[i, _ORIGIN + 1], work[i, _ORIGIN + 2]
        for r in range(3):
            cx += work[i, _ROT + r] * model.com[i, r]
            cy += work[i, _ROT + 3 + r] * model.com[i, r]
            cz += work[i, _ROT + 6 + r] * model.com[i, r]
        for r in range(3):
            for c in range(3):
                s = 0.0
                for k in range(3):
                    s += work[i, _ROT + 3 * r + k] * model.inertia[i, k, c]
                work[i, _TEMP + 3 * r + c] = s
        for e in range(6):
            # (r, c) of the six entries xx, yy, zz, xy, xz, yz
            r = 0 if e == 0 or e == 3 or e == 4 else (1 if e == 1 or e == 5 else 2)
            c = 0 if e == 0 else (1 if e == 1 or e == 3 else 2)
            s = 0.0
            for k in range(3):
                s += work[i, _TEMP + 3 * r + k] * work[i, _ROT + 3 * c + k]
            work[i, _INERTIA + e] = s
        work[i, _INERTIA] += m * (cy * cy + cz * cz)
        work[i, _INERTIA + 1] += m * (cx * cx + cz * cz)
        work[i, _INERTIA + 2] += m * (cx * cx + cy * cy)
        work[i, _INERTIA + 3] -= m * cx * cy
        work[i, _INERTIA + 4] -= m * cx * cz
        work[i, _INERTIA + 5] -= m * cy * cz
        work[i, _MASS] = m
        work[i, _FIRST] = m * cx
        work[i, _FIRST + 1] = m * cy
        work[i, _FIRST + 2] = m * cz

        # its force I (a - a_g) + v x* (I v), a_g = (0, g): v x* (H, L) = (w x H + v x L, w x L)
        hx, hy, hz, lx, ly, lz = _inertia_times(work, i, wx, wy, wz, vx, vy, vz)
        fnx, fny, fnz, ffx, ffy, ffz = _inertia_times(work, i, alx, aly, alz, acx - gx, acy - gy, acz - gz)
        e1x, e1y, e1z = _cross(wx, wy, wz, hx, hy, hz)
        e2x, e2y, e2z = _cross(vx, vy, vz, lx, ly, lz)
        e3x, e3y, e3z = _cross(wx, wy, wz, lx, ly, lz)
        work[i, _FORCE] = fnx + e1x + e2x
        work[i, _FORCE + 1] = fny + e1y + e2y
        work[i, _FORCE + 2] = fnz + e1z + e2z
        work[i, _FORCE + 3] = ffx + e3x
        work[i, _FORCE + 4] = ffy + e3y
        work[i, _FORCE + 5] = ffz + e3z
        for j in range(n):
            work[i, _D + j] = 0.0

    # -- backward pass: subtree forces (RNEA, q'' = 0) and composite inertias (CRBA)
    for i in range(n - 1, -1, -1):
        sax, say, saz = work[i, _MOTION], work[i, _MOTION + 1], work[i, _MOTION + 2]
        slx, sly, slz = work[i, _MOTION + 3], work[i, _MOTION + 4], work[i, _MOTION + 5]
        tau = 0.0
        for e in range(6):
            tau += work[i, _MOTION + e] * work[i, _FORCE + e]
        work[i, _TAU] = tau
        hx, hy, hz, lx, ly, lz = _inertia_times(work, i, sax, say, saz, slx, sly, slz)
        j = i
        while j >= 0:
            value = (
                work[j, _MOTION] * hx
                + work[j, _MOTION + 1] * hy
                + work[j, _MOTION + 2] * hz
                + work[j, _MOTION + 3] * lx
                + work[j, _MOTION + 4] * ly
                + work[j, _MOTION + 5] * lz
            )
            work[i, _D + j] = value
            work[j, _D + i] = value
            j = parent[j]
        p = parent[i]
        if p >= 0:
            for e in range(6):
                work[p, _FORCE + e] += work[i, _FORCE + e]
            for e in range(10):
                work[p, _MASS + e] += work[i, _MASS + e]
    for k in range(n):
        i = order[k]
        bias[k] = work[i, _TAU]
        for col in range(n):
            D[k, col] = work[i, _D + order[col]]
    if not with_task:
        return

    # -- task terms: the tip frame's position p, rotation Rt = R_t R_tip, velocity and acceleration
    t = model.tip[0]
    px, py, pz = work[t, _ORIGIN], work[t, _ORIGIN + 1], work[t, _ORIGIN + 2]
    for r in range(3):
        px += work[t, _ROT + r] * model.tip_translation[r]
        py += work[t, _ROT + 3 + r] * model.tip_translation[r]
        pz += work[t, _ROT + 6 + r] * model.tip_translation[r]
    wx, wy, wz = work[t, _VEL], work[t, _VEL + 1], work[t, _VEL + 2]
    vx, vy, vz = work[t, _VEL + 3], work[t, _VEL + 4], work[t, _VEL + 5]
    alx, aly, alz = work[t, _ACC], work[t, _ACC + 1], work[t, _ACC + 2]
    acx, acy, acz = work[t, _ACC + 3], work[t, _ACC + 4], work[t, _ACC + 5]
    # the tip point's velocity v_O + w x p and classical acceleration a_O + alpha x p + w x v_p
    ux, uy, uz = _cross(wx, wy, wz, px, py, pz)
    tvx, tvy, tvz = vx + ux, vy + uy, vz + uz
    ux, uy, uz = _cross(alx, aly, alz, px, py, pz)
    ex, ey, ez = _cross(wx, wy, wz, tvx, tvy, tvz)
    tax, tay, taz = acx + ux + ex, acy + uy + ey, acz + uz + ez
    for j in range(n):
        work[j, _SUPPORT] = 0.0
    j = t
    while j >= 0:
        work[j, _SUPPORT] = 1.0
        j = parent[j]
    kind = model.task[0]
    if kind != 2:  # planar (rows task[1], task[2]) or position (rows 0, 1, 2)
        rows = 2 if kind == 0 else 3
        for r in range(rows):
            row = model.task[1 + r] if kind == 0 else r
            h[r] = _pick(row, px, py, pz)
            jdqd[r] = _pick(row, tax, tay, taz)
        for k in range(n):
            j = order[k]
            if work[j, _SUPPORT] == 0.0:
                for r in range(rows):
                    J[r, k] = 0.0
                continue
            zx, zy, zz = work[j, _MOTION], work[j, _MOTION + 1], work[j, _MOTION + 2]
            if model.prismatic[j] != 0:
                lx, ly, lz = work[j, _MOTION + 3], work[j, _MOTION + 4], work[j, _MOTION + 5]
            else:
                lx, ly, lz = _cross(
                    zx, zy, zz, px - work[j, _ORIGIN], py - work[j, _ORIGIN + 1], pz - work[j, _ORIGIN + 2]
                )
            for r in range(rows):
                row = model.task[1 + r] if kind == 0 else r
                J[r, k] = _pick(row, lx, ly, lz)
        return

    # a pose task: h = (p, phi), phi = log(R_ref^T Rt)
    for r in range(3):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += work[t, _ROT + 3 * r + k] * model.tip_rotation[k, c]
            work[t, _TEMP + 3 * r + c] = s  # Rt, row-major
    rt = work[t, _TEMP : _TEMP + 9]
    ref = model.reference
    m00 = ref[0, 0] * rt[0] + ref[1, 0] * rt[3] + ref[2, 0] * rt[6]
    m01 = ref[0, 0] * rt[1] + ref[1, 0] * rt[4] + ref[2, 0] * rt[7]
    m02 = ref[0, 0] * rt[2] + ref[1, 0] * rt[5] + ref[2, 0] * rt[8]
    m10 = ref[0, 1] * rt[0] + ref[1, 1] * rt[3] + ref[2, 1] * rt[6]
    m11 = ref[0, 1] * rt[1] + ref[1, 1] * rt[4] + ref[2, 1] * rt[7]
    m12 = ref[0, 1] * rt[2] + ref[1, 1] * rt[5] + ref[2, 1] * rt[8]
    m20 = ref[0, 2] * rt[0] + ref[1, 2] * rt[3] + ref[2, 2] * rt[6]
    m21 = ref[0, 2] * rt[1] + ref[1, 2] * rt[4] + ref[2, 2] * rt[7]
    m22 = ref[0, 2] * rt[2] + ref[1, 2] * rt[5] + ref[2, 2] * rt[8]
    fx, fy, fz = log_rotation(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    theta = math.sqrt(fx * fx + fy * fy + fz * fz)
    c_value = _c(theta)
    h[0], h[1], h[2] = px, py, pz
    h[3], h[4], h[5] = fx, fy, fz
    for k in range(n):
        j = order[k]
        if work[j, _SUPPORT] == 0.0:
            for r in range(6):
                J[r, k] = 0.0
            continue
        zx, zy, zz = work[j, _MOTION], work[j, _MOTION + 1], work[j, _MOTION + 2]
        if model.prismatic[j] != 0:
            J[0, k] = work[j, _MOTION + 3]
            J[1, k] = work[j, _MOTION + 4]
            J[2, k] = work[j, _MOTION + 5]
            J[3, k] = 0.0
            J[4, k] = 0.0
            J[5, k] = 0.0
            continue
        lx, ly, lz = _cross(zx, zy, zz, px - work[j, _ORIGIN], py - work[j, _ORIGIN + 1], pz - work[j, _ORIGIN + 2])
        J[0, k] = lx
        J[1, k] = ly
        J[2, k] = lz
        # body axis Rt^T z, then J_r^-1 of it
        bx = rt[0] * zx + rt[3] * zy + rt[6] * zz
        by = rt[1] * zx + rt[4] * zy + rt[7] * zz
        bz = rt[2] * zx + rt[5] * zy + rt[8] * zz
        J[3, k], J[4, k], J[5, k] = _jr_inverse_times(fx, fy, fz, c_value, bx, by, bz)
    # orientation part of J' q': (d/dt J_r^-1) omega_b + J_r^-1 alpha_b along phi' = J_r^-1 omega_b
    obx = rt[0] * wx + rt[3] * wy + rt[6] * wz
    oby = rt[1] * wx + rt[4] * wy + rt[7] * wz
    obz = rt[2] * wx + rt[5] * wy + rt[8] * wz
    abx = rt[0] * alx + rt[3] * aly + rt[6] * alz
    aby = rt[1] * alx + rt[4] * aly + rt[7] * alz
    abz = rt[2] * alx + rt[5] * aly + rt[8] * alz
    dx, dy, dz = _jr_inverse_times(fx, fy, fz, c_value, obx, oby, obz)  # phi'
    jx, jy, jz = _jr_inverse_times(fx, fy, fz, c_value, abx, aby, abz)
    # d/dt J_r^-1 times w: phi' x w / 2 + g (phi (phi . w) - theta^2 w) + c (phi (phi' . w) + phi' (phi . w)
    # - 2 (phi . phi') w), with g = c'(theta) / theta (phi . phi')
    theta_sq = theta * theta
    phi_rate = fx * dx + fy * dy + fz * dz
    growth = _c_rate_over_theta(theta) * phi_rate
    phi_w = fx * obx + fy * oby + fz * obz
    rate_w = dx * obx + dy * oby + dz * obz
    kx, ky, kz = _cross(dx, dy, dz, obx, oby, obz)
    h3 = 0.5 * kx + growth * (fx * phi_w - theta_sq * obx) + c_value * (fx * rate_w + dx * phi_w - 2.0 * phi_rate * obx)
    h4 = 0.5 * ky + growth * (fy * phi_w - theta_sq * oby) + c_value * (fy * rate_w + dy * phi_w - 2.0 * phi_rate * oby)
    h5 = 0.5 * kz + growth * (fz * phi_w - theta_sq * obz) + c_value * (fz * rate_w + dz * phi_w - 2.0 * phi_rate * obz)
    jdqd[0], jdqd[1], jdqd[2] = tax, tay, taz
    jdqd[3], jdqd[4], jdqd[5] = h3 + jx, h4 + jy, h5 + jz


@njit(cache=True, error_model="numpy")
def chain_terms(
    model: ChainModel,
    q: np.ndarray,
    qd: np.ndarray,
    with_task: bool,
    D: np.ndarray,
    bias: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    jdqd: np.ndarray,
) -> None:
    """The link-side rigid-body terms of ``model`` at ``(q, q')``, written into the given arrays.

    Parameters
    ----------
    model : ChainModel
        The exported arm (:func:`edrm.simulation._chain.export_chain`).
    q, qd : numpy.ndarray, shape (n,)
        Joint positions (rad, or m) and velocities, in the arm's order (``UrdfArm.joint_names``).
    with_task : bool
        Also compute the task terms ``h``, ``J`` and ``jdqd`` (otherwise they are not touched).
    D : numpy.ndarray, shape (n, n)
        Out: the joint-space inertia ``D(q)`` (``UrdfArm.mass_matrix``), arm order.
    bias : numpy.ndarray, shape (n,)
        Out: ``C(q, q') q' + g(q)`` (``UrdfArm.bias_torque``; link side, no motors), arm order.
    h : numpy.ndarray, shape (m,)
        Out: the task coordinates (``UrdfArm.forward_kinematics``); m = 2, 3 or 6 by task kind.
    J : numpy.ndarray, shape (m, n)
        Out: ``d h / d q`` (``UrdfArm.jacobian``), columns in arm order.
    jdqd : numpy.ndarray, shape (m,)
        Out: ``J' q'`` (``UrdfArm.jacobian_dot_times_qd``).

    Notes
    -----
    Allocates one workspace per call (``np.empty((n, WORK_COLUMNS + n))``); :func:`chain_terms_work`
    takes one from the caller instead.
    """
    n = model.parent.shape[0]
    work = np.empty((n, WORK_COLUMNS + n))
    chain_terms_work(model, q, qd, with_task, D, bias, h, J, jdqd, work)


@njit(cache=True, error_model="numpy")
def chain_gravity(model: ChainModel, q: np.ndarray, out: np.ndarray) -> None:
    """The gravity torque ``g(q)`` (``UrdfArm.gravity_torque``) into ``out`` (n,), arm order (allocates)."""
    n = model.parent.shape[0]
    qd = np.zeros(n)
    D = np.empty((n, n))
    h = np.empty(0)
    J = np.empty((0, 0))
    chain_terms(model, q, qd, False, D, out, h, J, h)
