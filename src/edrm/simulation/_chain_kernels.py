"""The rigid-body terms of any serial arm in one recursive pass (numba): D(q), C(q, q') q' + g(q), h, J, J' q'.

The arm is data, not code: a :class:`~edrm.simulation._chain.ChainModel` (flat arrays exported once from
the arm's Pinocchio model by :func:`~edrm.simulation._chain.export_chain`), so one compiled function serves
every robot. Pinocchio stays the reference: ``tests/test_chain.py`` holds these terms to the arm's own methods.

The kernels read the arm in canonical joint frames (``ChainModel.joint_rows`` and ``tip_row``): the export
turns each joint's frame by a constant rotation whose third column is the joint's axis, and moves the
placements, bodies and tip frame with it, so that every joint turns about (or slides along) its own +z. A
joint frame's world rotation ``R_i = (R_p P_i) Rz(q_i)`` then turns two columns only, and its world axis is the
third column of ``R_p P_i``.

Every spatial vector is written in world coordinates at the world origin O (Featherstone's "spatial vectors
in base coordinates"): a motion ``(omega, v_O)`` (angular velocity, and the velocity of the body point at O)
and a force ``(n_O, f)`` (moment about O, and force). Inertias of bodies at one point then add without
transforms, and every joint's motion subspace is a plain 6-vector: ``(z, o x z)`` for a revolute joint with
world axis ``z`` through ``o``, ``(0, z)`` for a prismatic one. One call makes

1. a forward pass (parents first): each joint frame's world rotation and origin, its body's spatial velocity
   and its spatial acceleration at ``q'' = 0`` (the velocity-product term ``v_parent x S q'``), the body's
   rotational inertia in world axes ``I_w = R I_c R^T`` and its spatial inertia at O, and its own
   Newton-Euler force with gravity as the base acceleration ``a_g = (0, g)`` (the base accelerating at
   ``-g``), taken at the body's centre of mass c: ``f = m (a_c - g)``, ``n_O = c x f + I_w alpha + omega x
   (I_w omega)``;
2. a backward pass (children first): the subtree forces (RNEA with ``q'' = 0``: ``tau_i = S_i . F_i`` is
   ``C q' + g``) and the composite inertias (CRBA: ``D_ij = S_j . (I^c_i S_i)`` for each ancestor j of i);
3. the task terms (when asked): the tip's world position and rotation, the columns of its Jacobian from the
   joint axes (``z_j x (p - o_j)`` and ``z_j``; ``z_j`` and 0 for a prismatic joint), and its classical
   acceleration at ``q'' = 0`` (``a_O + alpha x p + omega x v_p``, no gravity); a pose task's orientation rows
   ``K z_j`` with ``K = J_r(phi)^-1 R^T``, and ``(d/dt J_r^-1) omega_b + J_r^-1 alpha_b`` with
   ``phi = log(R_ref^T R)`` (docs/design.md section 6 and :mod:`edrm._rotations`, whose series and thresholds
   are repeated here).

What makes it fast (the compiled closed loop calls :func:`chain_terms_work` five times per control sample):

- a chain (``parent[i] == i - 1`` for every joint, the common case) carries the parent's rotation, origin,
  velocity and acceleration in scalars from one joint to the next, and in the backward pass its subtree's
  composite inertia and force; a joint whose parent is not the previous joint (a tree) reads its parent's
  back from the workspace and adds its subtree into its parent's row instead;
- the joint angles' sines and cosines are taken before the forward pass: a library call inside it would push
  the carried scalars out to memory;
- a body whose inertia is diagonal in its canonical frame (most URDFs' links) multiplies ``R I_c`` in 9
  products instead of 27;
- the pass and its task part let LLVM fuse a product and a sum into one instruction (``fastmath={"contract"}``,
  fused multiply-add, the only fast-math flag set: NaN, infinity and signed-zero rules stay IEEE's), about a
  fifth of the pass's time; results differ from unfused code in the last bits only;
- :func:`chain_terms_work` and its task part run without numba's reference counting (``_nrt=False``, as
  numba's own allocation-free helpers do): they allocate nothing and only read the caller's arrays, and the
  atomic increments and decrements numba puts around each array of the model tuple (which its pruning pass
  leaves in place across these branches) cost about a third of the old pass.

Joint positions come in the arm's order (``UrdfArm.joint_names``) and the results go out in it; inside, the
model's order (parents first) is used, through ``ChainModel.order``. Division follows IEEE rules
(``error_model="numpy"``; of fast-math, only the fused multiply-add). Small helpers take and return scalars and
are ``inline="always"``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from edrm.simulation._chain import ChainModel

# -- ChainModel.joint_rows: one row per joint (model order), in canonical joint frames (the joint axis is +z)
_ROW_PLACEMENT = 0  # the joint frame in its parent's frame at q = 0: rotation P, row-major (9)
_ROW_OFFSET = 9  # and translation t (3), m
_ROW_COM = 12  # the body's centre of mass in the joint frame (3), m
_ROW_INERTIA = 15  # its rotational inertia about the com, joint-frame axes: xx, yy, zz, xy, xz, yz (6), kg m^2
_ROW_MASS = 21  # its mass (1), kg
#: Columns of ``ChainModel.joint_rows``.
JOINT_ROW = 22
# -- ChainModel.tip_row: the tip frame in its joint's canonical frame
_TIP_OFFSET = 9  # after the rotation, row-major (9): the translation (3), m
#: Entries of ``ChainModel.tip_row``.
TIP_ROW = 12

# -- the workspace: one row per joint (model order), these columns ----------------------------------
_ROT = 0  # the joint frame's world rotation R_i, row-major (9)
_ORIGIN = 9  # its world origin o_i (3)
_VEL = 12  # the body's spatial velocity (omega, v_O) (6)
_ACC = 18  # its spatial acceleration at q'' = 0, without gravity (alpha, a_O) (6)
_MOTION = 24  # the joint's motion subspace S_i at O: angular, linear (6)
_BODY = 30  # its mass (1), first moment m c (3) and rotational inertia about O (xx, yy, zz, xy, xz, yz) (6)
_FORCE = 40  # its Newton-Euler force (n_O, f) (6); a tree's subtrees that are not carried are added to both
_Q = 46  # q_i, q'_i, cos q_i and sin q_i in model order
_QD = 47
_COS = 48
_SIN = 49
_RANK = 50  # k with order[k] = i: where joint i's row and column go in the arm's order (a float)
_SUPPORT = 51  # (a tree's task terms) 1.0 for a joint that moves the tip frame, else 0.0
#: Columns of the workspace: a workspace is ``np.empty((n, WORK_COLUMNS))``.
WORK_COLUMNS = 52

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
    m: float,
    hx: float,
    hy: float,
    hz: float,
    ixx: float,
    iyy: float,
    izz: float,
    ixy: float,
    ixz: float,
    iyz: float,
    wx: float,
    wy: float,
    wz: float,
    vx: float,
    vy: float,
    vz: float,
) -> tuple[float, float, float, float, float, float]:
    """``I (omega, v_O)`` of a spatial inertia at O (mass m, first moment h, rotational inertia about O): ``(H, L)``.

    ``H = I_O omega + h x v_O`` (moment about O), ``L = m v_O + omega x h`` (momentum).
    """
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
def _c_pair(theta: float) -> tuple[float, float]:
    """``c(theta) = 1 / theta^2 - (1 + cos theta) / (2 theta sin theta)`` and ``c'(theta) / theta``.

    The series, thresholds and formulas of ``edrm._rotations._c`` and ``_c_rate_over_theta``, with one ``sin``
    and ``cos`` of ``theta / 2`` for both.
    """
    t2 = theta * theta
    if theta >= _SERIES_C:
        half = 0.5 * theta
        sine, cosine = math.sin(half), math.cos(half)
        c = 1.0 / t2 - cosine / (2.0 * theta * sine)
        if theta >= _SERIES_C_RATE:
            derivative = -2.0 / (t2 * theta) + 1.0 / (4.0 * theta * sine * sine) + cosine / (2.0 * t2 * sine)
            return c, derivative / theta
    else:
        c = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 / 47900160.0)))
    return c, 1.0 / 360.0 + t2 * (1.0 / 7560.0 + t2 * (1.0 / 201600.0 + t2 / 5987520.0))


@njit(cache=True, inline="always", error_model="numpy")
def _log_angle(
    m00: float,
    m01: float,
    m02: float,
    m10: float,
    m11: float,
    m12: float,
    m20: float,
    m21: float,
    m22: float,
) -> tuple[float, float, float, float]:
    """:func:`log_rotation` and the angle theta (rad) it found: ``(phi_x, phi_y, phi_z, theta)``."""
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
        return ratio * sx, ratio * sy, ratio * sz, theta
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
    return theta * ax, theta * ay, theta * az, theta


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
    fx, fy, fz, _ = _log_angle(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    return fx, fy, fz


@njit(cache=True, inline="always", error_model="numpy")
def _body_terms(
    rows: np.ndarray,
    i: int,
    gx: float,
    gy: float,
    gz: float,
    r00: float,
    r01: float,
    r02: float,
    r10: float,
    r11: float,
    r12: float,
    r20: float,
    r21: float,
    r22: float,
    ox: float,
    oy: float,
    oz: float,
    wx: float,
    wy: float,
    wz: float,
    vx: float,
    vy: float,
    vz: float,
    alx: float,
    aly: float,
    alz: float,
    acx: float,
    acy: float,
    acz: float,
    work: np.ndarray,
) -> None:
    """Body i's spatial inertia at O and its Newton-Euler force into ``work[i]`` (``_BODY``, ``_FORCE``).

    From its joint frame's world rotation ``r`` and origin ``o``, its spatial velocity ``(w, v)`` and
    acceleration at q'' = 0 ``(al, ac)`` (world, at O), the model's ``rows[i]`` (mass, com, inertia) and
    gravity ``g`` (m/s^2).
    """
    # the body's com c = o + R com and rotational inertia about it in world axes, I_w = R I_c R^T (M = R I_c,
    # then the six entries of M R^T)
    m = rows[i, _ROW_MASS]
    kx, ky, kz = rows[i, _ROW_COM], rows[i, _ROW_COM + 1], rows[i, _ROW_COM + 2]
    ixx, iyy, izz = rows[i, _ROW_INERTIA], rows[i, _ROW_INERTIA + 1], rows[i, _ROW_INERTIA + 2]
    ixy, ixz, iyz = rows[i, _ROW_INERTIA + 3], rows[i, _ROW_INERTIA + 4], rows[i, _ROW_INERTIA + 5]
    cx = ox + r00 * kx + r01 * ky + r02 * kz
    cy = oy + r10 * kx + r11 * ky + r12 * kz
    cz = oz + r20 * kx + r21 * ky + r22 * kz
    if ixy == 0.0 and ixz == 0.0 and iyz == 0.0:  # principal axes along the joint frame's (URDFs often)
        m00, m01, m02 = r00 * ixx, r01 * iyy, r02 * izz
        m10, m11, m12 = r10 * ixx, r11 * iyy, r12 * izz
        m20, m21, m22 = r20 * ixx, r21 * iyy, r22 * izz
    else:
        m00, m01, m02 = (
            r00 * ixx + r01 * ixy + r02 * ixz,
            r00 * ixy + r01 * iyy + r02 * iyz,
            r00 * ixz + r01 * iyz + r02 * izz,
        )
        m10, m11, m12 = (
            r10 * ixx + r11 * ixy + r12 * ixz,
            r10 * ixy + r11 * iyy + r12 * iyz,
            r10 * ixz + r11 * iyz + r12 * izz,
        )
        m20, m21, m22 = (
            r20 * ixx + r21 * ixy + r22 * ixz,
            r20 * ixy + r21 * iyy + r22 * iyz,
            r20 * ixz + r21 * iyz + r22 * izz,
        )
    wxx = m00 * r00 + m01 * r01 + m02 * r02
    wyy = m10 * r10 + m11 * r11 + m12 * r12
    wzz = m20 * r20 + m21 * r21 + m22 * r22
    wxy = m00 * r10 + m01 * r11 + m02 * r12
    wxz = m00 * r20 + m01 * r21 + m02 * r22
    wyz = m10 * r20 + m11 * r21 + m12 * r22

    # its Newton-Euler force about O with a_g = (0, g) (the base accelerating at -g), from the com: the com's
    # velocity v_c = v_O + w x c and acceleration a_c = a_O + alpha x c + w x v_c; f = m (a_c - g) and
    # n_O = c x f + I_w alpha + w x (I_w w)
    ux, uy, uz = _cross(wx, wy, wz, cx, cy, cz)
    ex, ey, ez = _cross(wx, wy, wz, vx + ux, vy + uy, vz + uz)
    ux, uy, uz = _cross(alx, aly, alz, cx, cy, cz)
    ffx, ffy, ffz = m * (acx + ux + ex - gx), m * (acy + uy + ey - gy), m * (acz + uz + ez - gz)
    lx = wxx * wx + wxy * wy + wxz * wz
    ly = wxy * wx + wyy * wy + wyz * wz
    lz = wxz * wx + wyz * wy + wzz * wz
    ex, ey, ez = _cross(wx, wy, wz, lx, ly, lz)
    ux, uy, uz = _cross(cx, cy, cz, ffx, ffy, ffz)
    fnx = ux + wxx * alx + wxy * aly + wxz * alz + ex
    fny = uy + wxy * alx + wyy * aly + wyz * alz + ey
    fnz = uz + wxz * alx + wyz * aly + wzz * alz + ez
    # its inertia at O: I_O = I_w + m (|c|^2 1 - c c^T), first moment m c
    hx, hy, hz = m * cx, m * cy, m * cz
    jxx = wxx + m * (cy * cy + cz * cz)
    jyy = wyy + m * (cx * cx + cz * cz)
    jzz = wzz + m * (cx * cx + cy * cy)
    jxy = wxy - hx * cy
    jxz = wxz - hx * cz
    jyz = wyz - hy * cz
    work[i, _BODY], work[i, _BODY + 1], work[i, _BODY + 2], work[i, _BODY + 3] = m, hx, hy, hz
    work[i, _BODY + 4], work[i, _BODY + 5], work[i, _BODY + 6] = jxx, jyy, jzz
    work[i, _BODY + 7], work[i, _BODY + 8], work[i, _BODY + 9] = jxy, jxz, jyz
    work[i, _FORCE], work[i, _FORCE + 1], work[i, _FORCE + 2] = fnx, fny, fnz
    work[i, _FORCE + 3], work[i, _FORCE + 4], work[i, _FORCE + 5] = ffx, ffy, ffz


@njit(cache=True, inline="always", error_model="numpy")
def _backward_pass(
    parent: np.ndarray, serial: bool, kinematics: np.ndarray, work: np.ndarray, D: np.ndarray, bias: np.ndarray
) -> None:
    """D and ``C q' + g`` (arm order) from the bodies' terms in ``work`` and the motion subspaces in ``kinematics``.

    Subtree forces (RNEA, q'' = 0) and composite inertias (CRBA). The subtree of the joint after i (when i is
    its parent) is carried in scalars; other children add theirs into their parent's row of ``work``.
    """
    n = parent.shape[0]
    if not serial:
        for r in range(n):
            for c in range(n):
                D[r, c] = 0.0
    m, hx, hy, hz, jxx, jyy, jzz, jxy, jxz, jyz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    fnx, fny, fnz, ffx, ffy, ffz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n - 1, -1, -1):
        m, hx, hy, hz = m + work[i, _BODY], hx + work[i, _BODY + 1], hy + work[i, _BODY + 2], hz + work[i, _BODY + 3]
        jxx, jyy, jzz = jxx + work[i, _BODY + 4], jyy + work[i, _BODY + 5], jzz + work[i, _BODY + 6]
        jxy, jxz, jyz = jxy + work[i, _BODY + 7], jxz + work[i, _BODY + 8], jyz + work[i, _BODY + 9]
        fnx, fny, fnz = fnx + work[i, _FORCE], fny + work[i, _FORCE + 1], fnz + work[i, _FORCE + 2]
        ffx, ffy, ffz = ffx + work[i, _FORCE + 3], ffy + work[i, _FORCE + 4], ffz + work[i, _FORCE + 5]
        sax, say, saz = kinematics[i, _MOTION], kinematics[i, _MOTION + 1], kinematics[i, _MOTION + 2]
        slx, sly, slz = kinematics[i, _MOTION + 3], kinematics[i, _MOTION + 4], kinematics[i, _MOTION + 5]
        ri = int(kinematics[i, _RANK])
        bias[ri] = sax * fnx + say * fny + saz * fnz + slx * ffx + sly * ffy + slz * ffz
        ux, uy, uz, lx, ly, lz = _inertia_times(
            m, hx, hy, hz, jxx, jyy, jzz, jxy, jxz, jyz, sax, say, saz, slx, sly, slz
        )
        j = i
        while j >= 0:  # D_ij = S_j . (I^c_i S_i) for i and its ancestors j
            value = (
                kinematics[j, _MOTION] * ux
                + kinematics[j, _MOTION + 1] * uy
                + kinematics[j, _MOTION + 2] * uz
                + kinematics[j, _MOTION + 3] * lx
                + kinematics[j, _MOTION + 4] * ly
                + kinematics[j, _MOTION + 5] * lz
            )
            rj = int(kinematics[j, _RANK])
            D[ri, rj] = value
            D[rj, ri] = value
            j = j - 1 if serial else parent[j]
        p = parent[i]
        if p != i - 1:
            if p >= 0:  # not carried: into the parent's row
                work[p, _BODY] += m
                work[p, _BODY + 1] += hx
                work[p, _BODY + 2] += hy
                work[p, _BODY + 3] += hz
                work[p, _BODY + 4] += jxx
                work[p, _BODY + 5] += jyy
                work[p, _BODY + 6] += jzz
                work[p, _BODY + 7] += jxy
                work[p, _BODY + 8] += jxz
                work[p, _BODY + 9] += jyz
                work[p, _FORCE] += fnx
                work[p, _FORCE + 1] += fny
                work[p, _FORCE + 2] += fnz
                work[p, _FORCE + 3] += ffx
                work[p, _FORCE + 4] += ffy
                work[p, _FORCE + 5] += ffz
            m, hx, hy, hz, jxx, jyy, jzz, jxy, jxz, jyz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            fnx, fny, fnz, ffx, ffy, ffz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


# _nrt=False: no reference counting (module notes): the pass allocates nothing and keeps no array past the call;
# numba's type stubs do not list this private option
@njit(cache=True, error_model="numpy", _nrt=False, fastmath={"contract"})  # type: ignore[call-overload]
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
    """:func:`chain_terms` with a workspace of the caller's, ``work`` (n, WORK_COLUMNS): no allocation."""
    order = model.order
    for k in range(q.size):  # into model order; the sines and cosines here, not in the forward pass (module notes)
        i = order[k]
        work[i, _Q] = q[k]
        work[i, _QD] = qd[k]
        work[i, _COS] = math.cos(q[k])
        work[i, _SIN] = math.sin(q[k])
        work[i, _RANK] = k
    _terms_at_joints(model, with_task, D, bias, h, J, jdqd, work)


#: Below this angle (rad) a turn's cosine and sine come from their Taylor series (remainders below 3e-21).
_SMALL_TURN = 1e-2


@njit(cache=True, inline="always", error_model="numpy", _nrt=False, fastmath={"contract"})  # type: ignore[call-overload]  # as chain_terms_work
def chain_terms_near(
    model: ChainModel,
    q: np.ndarray,
    qd: np.ndarray,
    near: np.ndarray,
    D: np.ndarray,
    bias: np.ndarray,
    work: np.ndarray,
) -> None:
    """D and ``C q' + g`` at ``(q, q')`` (as :func:`chain_terms_work` without the task) near an earlier pass's angles.

    ``near`` is the workspace of a pass at angles close to q (the sample's, for an RK4 stage): each joint's
    cosine and sine are that pass's turned by the difference of the angles, ``cos(q0 + d) = cos q0 cos d - sin
    q0 sin d``, with the series of ``cos d`` and ``sin d`` for ``|d| <`` :data:`_SMALL_TURN` (about two
    roundings instead of half of one: the results agree with ``math.cos`` and ``math.sin`` to a few 1e-16), and
    from the library otherwise. This saves the library's sine and cosine, a sixth of the pass.
    """
    order = model.order
    for k in range(q.size):
        i = order[k]
        work[i, _Q] = q[k]
        work[i, _QD] = qd[k]
        work[i, _RANK] = k
        turn = q[k] - near[i, _Q]
        if abs(turn) < _SMALL_TURN:
            t2 = turn * turn
            cos_turn = 1.0 - t2 * (0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0)))
            sin_turn = turn * (1.0 - t2 * (1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0))))
            cosine, sine = near[i, _COS], near[i, _SIN]
            work[i, _COS] = cosine * cos_turn - sine * sin_turn
            work[i, _SIN] = sine * cos_turn + cosine * sin_turn
        else:
            work[i, _COS] = math.cos(q[k])
            work[i, _SIN] = math.sin(q[k])
    _terms_at_joints(model, False, D, bias, bias, D, bias, work)  # without the task terms: h, J, J' q' not touched


@njit(cache=True, inline="always", error_model="numpy", _nrt=False, fastmath={"contract"})  # type: ignore[call-overload]  # as chain_terms_work
def _terms_at_joints(
    model: ChainModel,
    with_task: bool,
    D: np.ndarray,
    bias: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    jdqd: np.ndarray,
    work: np.ndarray,
) -> None:
    """The pass of :func:`chain_terms_work` from the joints' q, q', cosines, sines and ranks already in ``work``."""
    parent = model.parent
    prismatic = model.prismatic
    rows = model.joint_rows
    n = parent.shape[0]
    gx, gy, gz = model.gravity[0], model.gravity[1], model.gravity[2]
    serial = True  # parent[i] == i - 1 for every joint: a chain, the common case
    for i in range(n):
        if parent[i] != i - 1:
            serial = False

    # -- forward pass: placements, motion subspaces, velocities, accelerations, each body's own inertia and force.
    # The parent's state (world rotation r, origin o, velocity (w, v), acceleration (al, ac)) is carried in these
    # scalars from one joint to the next; only a joint whose parent is not the previous joint reads it back.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    ox, oy, oz = 0.0, 0.0, 0.0
    wx, wy, wz, vx, vy, vz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    alx, aly, alz, acx, acy, acz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        p = parent[i]
        if p != i - 1:
            if p < 0:  # the base: at the world origin, at rest
                r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
                ox, oy, oz = 0.0, 0.0, 0.0
                wx, wy, wz, vx, vy, vz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                alx, aly, alz, acx, acy, acz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            else:
                r00, r01, r02 = work[p, _ROT], work[p, _ROT + 1], work[p, _ROT + 2]
                r10, r11, r12 = work[p, _ROT + 3], work[p, _ROT + 4], work[p, _ROT + 5]
                r20, r21, r22 = work[p, _ROT + 6], work[p, _ROT + 7], work[p, _ROT + 8]
                ox, oy, oz = work[p, _ORIGIN], work[p, _ORIGIN + 1], work[p, _ORIGIN + 2]
                wx, wy, wz = work[p, _VEL], work[p, _VEL + 1], work[p, _VEL + 2]
                vx, vy, vz = work[p, _VEL + 3], work[p, _VEL + 4], work[p, _VEL + 5]
                alx, aly, alz = work[p, _ACC], work[p, _ACC + 1], work[p, _ACC + 2]
                acx, acy, acz = work[p, _ACC + 3], work[p, _ACC + 4], work[p, _ACC + 5]
        qi = work[i, _Q]
        qdi = work[i, _QD]
        # A = R_p P_i and o_i = o_p + R_p t_i; the joint axis is A's third column (canonical frames: +z)
        p00, p01, p02 = rows[i, _ROW_PLACEMENT], rows[i, _ROW_PLACEMENT + 1], rows[i, _ROW_PLACEMENT + 2]
        p10, p11, p12 = rows[i, _ROW_PLACEMENT + 3], rows[i, _ROW_PLACEMENT + 4], rows[i, _ROW_PLACEMENT + 5]
        p20, p21, p22 = rows[i, _ROW_PLACEMENT + 6], rows[i, _ROW_PLACEMENT + 7], rows[i, _ROW_PLACEMENT + 8]
        tx, ty, tz = rows[i, _ROW_OFFSET], rows[i, _ROW_OFFSET + 1], rows[i, _ROW_OFFSET + 2]
        a00, a01, a02 = (
            r00 * p00 + r01 * p10 + r02 * p20,
            r00 * p01 + r01 * p11 + r02 * p21,
            r00 * p02 + r01 * p12 + r02 * p22,
        )
        a10, a11, a12 = (
            r10 * p00 + r11 * p10 + r12 * p20,
            r10 * p01 + r11 * p11 + r12 * p21,
            r10 * p02 + r11 * p12 + r12 * p22,
        )
        a20, a21, a22 = (
            r20 * p00 + r21 * p10 + r22 * p20,
            r20 * p01 + r21 * p11 + r22 * p21,
            r20 * p02 + r21 * p12 + r22 * p22,
        )
        ox, oy, oz = (
            ox + r00 * tx + r01 * ty + r02 * tz,
            oy + r10 * tx + r11 * ty + r12 * tz,
            oz + r20 * tx + r21 * ty + r22 * tz,
        )
        zx, zy, zz = a02, a12, a22
        if prismatic[i] != 0:  # a translation along z: R_i = A
            ox, oy, oz = ox + zx * qi, oy + zy * qi, oz + zz * qi
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = a00, a01, a02, a10, a11, a12, a20, a21, a22
            sax, say, saz, slx, sly, slz = 0.0, 0.0, 0.0, zx, zy, zz
        else:  # R_i = A Rz(q): only the first two columns turn
            cq, sq = work[i, _COS], work[i, _SIN]
            r00, r01, r02 = a00 * cq + a01 * sq, a01 * cq - a00 * sq, a02
            r10, r11, r12 = a10 * cq + a11 * sq, a11 * cq - a10 * sq, a12
            r20, r21, r22 = a20 * cq + a21 * sq, a21 * cq - a20 * sq, a22
            slx, sly, slz = _cross(ox, oy, oz, zx, zy, zz)
            sax, say, saz = zx, zy, zz

        # acceleration a_i = a_p + (v_p x S) q' (q'' = 0, no gravity), v_p x S = (w_p x S_ang, w_p x S_lin +
        # v_p x S_ang); velocity v_i = v_p + S q'
        c1x, c1y, c1z = _cross(wx, wy, wz, sax, say, saz)
        c2x, c2y, c2z = _cross(wx, wy, wz, slx, sly, slz)
        c3x, c3y, c3z = _cross(vx, vy, vz, sax, say, saz)
        alx, aly, alz = alx + c1x * qdi, aly + c1y * qdi, alz + c1z * qdi
        acx, acy, acz = acx + (c2x + c3x) * qdi, acy + (c2y + c3y) * qdi, acz + (c2z + c3z) * qdi
        wx, wy, wz = wx + sax * qdi, wy + say * qdi, wz + saz * qdi
        vx, vy, vz = vx + slx * qdi, vy + sly * qdi, vz + slz * qdi

        _body_terms(
            rows, i, gx, gy, gz, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, wx, wy, wz, vx, vy, vz,
            alx, aly, alz, acx, acy, acz, work,
        )  # fmt: skip

        work[i, _ROT], work[i, _ROT + 1], work[i, _ROT + 2] = r00, r01, r02
        work[i, _ROT + 3], work[i, _ROT + 4], work[i, _ROT + 5] = r10, r11, r12
        work[i, _ROT + 6], work[i, _ROT + 7], work[i, _ROT + 8] = r20, r21, r22
        work[i, _ORIGIN], work[i, _ORIGIN + 1], work[i, _ORIGIN + 2] = ox, oy, oz
        work[i, _VEL], work[i, _VEL + 1], work[i, _VEL + 2] = wx, wy, wz
        work[i, _VEL + 3], work[i, _VEL + 4], work[i, _VEL + 5] = vx, vy, vz
        work[i, _ACC], work[i, _ACC + 1], work[i, _ACC + 2] = alx, aly, alz
        work[i, _ACC + 3], work[i, _ACC + 4], work[i, _ACC + 5] = acx, acy, acz
        work[i, _MOTION], work[i, _MOTION + 1], work[i, _MOTION + 2] = sax, say, saz
        work[i, _MOTION + 3], work[i, _MOTION + 4], work[i, _MOTION + 5] = slx, sly, slz

    _backward_pass(parent, serial, work, work, D, bias)
    if not with_task:
        return
    _task_terms(parent, prismatic, serial, model.tip[0], model.tip_row, model.task, model.reference, work, h, J, jdqd)


@njit(cache=True, inline="always", error_model="numpy", _nrt=False, fastmath={"contract"})  # type: ignore[call-overload]  # as chain_terms_work
def chain_dynamics_at(
    model: ChainModel, kinematics: np.ndarray, D: np.ndarray, bias: np.ndarray, work: np.ndarray
) -> None:
    """D and ``C q' + g`` of ``model`` at the state of an earlier pass over an arm of the same geometry.

    ``kinematics`` is that pass's workspace (:func:`chain_terms_work`'s ``work``, not changed): its joint frames,
    velocities, accelerations and motion subspaces depend on the geometry and the state only, so only the bodies'
    terms (``model``'s masses, centres of mass, inertias and gravity) and the backward pass are computed, into
    this call's workspace ``work`` (n, WORK_COLUMNS). The results equal ``chain_terms_work(model, q, qd, ...)``'s
    (the same operations on the same numbers). This is how the closed loop gets the true arm's terms for the
    first RK4 stage from the controller's pass over its nominal model at the same state.
    """
    parent = model.parent
    rows = model.joint_rows
    n = parent.shape[0]
    gx, gy, gz = model.gravity[0], model.gravity[1], model.gravity[2]
    serial = True
    for i in range(n):
        if parent[i] != i - 1:
            serial = False
    for i in range(n):
        _body_terms(
            rows, i, gx, gy, gz, kinematics[i, _ROT], kinematics[i, _ROT + 1], kinematics[i, _ROT + 2],
            kinematics[i, _ROT + 3], kinematics[i, _ROT + 4], kinematics[i, _ROT + 5], kinematics[i, _ROT + 6],
            kinematics[i, _ROT + 7], kinematics[i, _ROT + 8], kinematics[i, _ORIGIN], kinematics[i, _ORIGIN + 1],
            kinematics[i, _ORIGIN + 2], kinematics[i, _VEL], kinematics[i, _VEL + 1], kinematics[i, _VEL + 2],
            kinematics[i, _VEL + 3], kinematics[i, _VEL + 4], kinematics[i, _VEL + 5], kinematics[i, _ACC],
            kinematics[i, _ACC + 1], kinematics[i, _ACC + 2], kinematics[i, _ACC + 3], kinematics[i, _ACC + 4],
            kinematics[i, _ACC + 5], work,
        )  # fmt: skip
    _backward_pass(parent, serial, kinematics, work, D, bias)


@njit(cache=True, inline="always", error_model="numpy", _nrt=False, fastmath={"contract"})  # type: ignore[call-overload]  # as chain_terms_work
def _task_terms(
    parent: np.ndarray,
    prismatic: np.ndarray,
    serial: bool,
    t: int,
    tip: np.ndarray,
    task: np.ndarray,
    ref: np.ndarray,
    work: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    jdqd: np.ndarray,
) -> None:
    """The task terms h (m,), J (m, n) and J' q' (m,) from a forward pass's workspace (see the module notes).

    ``t``, ``tip``, ``task`` and ``ref`` are the model's tip joint, ``tip_row``, ``task`` and ``reference``.
    """
    n = parent.shape[0]
    # the tip frame: position p = o_t + R_t t_tip and rotation Rt = R_t R_tip (R_tip, t_tip in t's canonical frame)
    r00, r01, r02 = work[t, _ROT], work[t, _ROT + 1], work[t, _ROT + 2]
    r10, r11, r12 = work[t, _ROT + 3], work[t, _ROT + 4], work[t, _ROT + 5]
    r20, r21, r22 = work[t, _ROT + 6], work[t, _ROT + 7], work[t, _ROT + 8]
    tx, ty, tz = tip[_TIP_OFFSET], tip[_TIP_OFFSET + 1], tip[_TIP_OFFSET + 2]
    px = work[t, _ORIGIN] + r00 * tx + r01 * ty + r02 * tz
    py = work[t, _ORIGIN + 1] + r10 * tx + r11 * ty + r12 * tz
    pz = work[t, _ORIGIN + 2] + r20 * tx + r21 * ty + r22 * tz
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
    kind = task[0]
    rows = 6 if kind == 2 else (2 if kind == 0 else 3)
    a, b = (task[1], task[2]) if kind == 0 else (0, 1)  # the rows of a planar task's plane; else x, y (and z)
    # the columns of the joints that do not move the tip are 0 (in a chain: the joints after the tip's)
    if serial:
        for j in range(t + 1, n):
            k = int(work[j, _RANK])
            for r in range(rows):
                J[r, k] = 0.0
    else:
        for j in range(n):
            work[j, _SUPPORT] = 0.0
        j = t
        while j >= 0:
            work[j, _SUPPORT] = 1.0
            j = parent[j]
        for j in range(n):
            if work[j, _SUPPORT] == 0.0:
                k = int(work[j, _RANK])
                for r in range(rows):
                    J[r, k] = 0.0
    # the position rows of the tip's ancestors (itself included): z_j x (p - o_j), or z_j for a prismatic joint
    j = t
    while j >= 0:
        k = int(work[j, _RANK])
        lx, ly, lz = work[j, _MOTION + 3], work[j, _MOTION + 4], work[j, _MOTION + 5]
        if prismatic[j] == 0:
            zx, zy, zz = work[j, _MOTION], work[j, _MOTION + 1], work[j, _MOTION + 2]
            lx, ly, lz = _cross(zx, zy, zz, px - work[j, _ORIGIN], py - work[j, _ORIGIN + 1], pz - work[j, _ORIGIN + 2])
        J[0, k], J[1, k] = _pick(a, lx, ly, lz), _pick(b, lx, ly, lz)
        if kind != 0:
            J[2, k] = lz
        j = j - 1 if serial else parent[j]
    h[0], h[1] = _pick(a, px, py, pz), _pick(b, px, py, pz)
    jdqd[0], jdqd[1] = _pick(a, tax, tay, taz), _pick(b, tax, tay, taz)
    if kind == 0:
        return
    h[2], jdqd[2] = pz, taz
    if kind == 1:
        return

    # a pose task: h = (p, phi), phi = log(R_ref^T Rt)
    s00, s01, s02 = tip[0], tip[1], tip[2]
    s10, s11, s12 = tip[3], tip[4], tip[5]
    s20, s21, s22 = tip[6], tip[7], tip[8]
    t00, t01, t02 = (
        r00 * s00 + r01 * s10 + r02 * s20,
        r00 * s01 + r01 * s11 + r02 * s21,
        r00 * s02 + r01 * s12 + r02 * s22,
    )
    t10, t11, t12 = (
        r10 * s00 + r11 * s10 + r12 * s20,
        r10 * s01 + r11 * s11 + r12 * s21,
        r10 * s02 + r11 * s12 + r12 * s22,
    )
    t20, t21, t22 = (
        r20 * s00 + r21 * s10 + r22 * s20,
        r20 * s01 + r21 * s11 + r22 * s21,
        r20 * s02 + r21 * s12 + r22 * s22,
    )
    m00 = ref[0, 0] * t00 + ref[1, 0] * t10 + ref[2, 0] * t20
    m01 = ref[0, 0] * t01 + ref[1, 0] * t11 + ref[2, 0] * t21
    m02 = ref[0, 0] * t02 + ref[1, 0] * t12 + ref[2, 0] * t22
    m10 = ref[0, 1] * t00 + ref[1, 1] * t10 + ref[2, 1] * t20
    m11 = ref[0, 1] * t01 + ref[1, 1] * t11 + ref[2, 1] * t21
    m12 = ref[0, 1] * t02 + ref[1, 1] * t12 + ref[2, 1] * t22
    m20 = ref[0, 2] * t00 + ref[1, 2] * t10 + ref[2, 2] * t20
    m21 = ref[0, 2] * t01 + ref[1, 2] * t11 + ref[2, 2] * t21
    m22 = ref[0, 2] * t02 + ref[1, 2] * t12 + ref[2, 2] * t22
    fx, fy, fz, theta = _log_angle(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    theta_sq = theta * theta
    c_value, c_rate = _c_pair(theta)
    h[3], h[4], h[5] = fx, fy, fz
    # K = J_r(phi)^-1 Rt^T, J_r^-1 = I + [phi]x / 2 + c (phi phi^T - theta^2 I): K takes a world vector to phi'
    d = 1.0 - c_value * theta_sq
    cx, cy, cz = c_value * fx, c_value * fy, c_value * fz
    i00, i01, i02 = d + cx * fx, cx * fy - 0.5 * fz, cx * fz + 0.5 * fy
    i10, i11, i12 = cx * fy + 0.5 * fz, d + cy * fy, cy * fz - 0.5 * fx
    i20, i21, i22 = cx * fz - 0.5 * fy, cy * fz + 0.5 * fx, d + cz * fz
    k00, k01, k02 = (
        i00 * t00 + i01 * t01 + i02 * t02,
        i00 * t10 + i01 * t11 + i02 * t12,
        i00 * t20 + i01 * t21 + i02 * t22,
    )
    k10, k11, k12 = (
        i10 * t00 + i11 * t01 + i12 * t02,
        i10 * t10 + i11 * t11 + i12 * t12,
        i10 * t20 + i11 * t21 + i12 * t22,
    )
    k20, k21, k22 = (
        i20 * t00 + i21 * t01 + i22 * t02,
        i20 * t10 + i21 * t11 + i22 * t12,
        i20 * t20 + i21 * t21 + i22 * t22,
    )
    j = t
    while j >= 0:  # the orientation rows K z_j (0 for a prismatic joint)
        k = int(work[j, _RANK])
        if prismatic[j] != 0:
            J[3, k], J[4, k], J[5, k] = 0.0, 0.0, 0.0
        else:
            zx, zy, zz = work[j, _MOTION], work[j, _MOTION + 1], work[j, _MOTION + 2]
            J[3, k] = k00 * zx + k01 * zy + k02 * zz
            J[4, k] = k10 * zx + k11 * zy + k12 * zz
            J[5, k] = k20 * zx + k21 * zy + k22 * zz
        j = j - 1 if serial else parent[j]
    # orientation part of J' q': (d/dt J_r^-1) omega_b + J_r^-1 alpha_b along phi' = J_r^-1 omega_b = K omega
    obx = t00 * wx + t10 * wy + t20 * wz
    oby = t01 * wx + t11 * wy + t21 * wz
    obz = t02 * wx + t12 * wy + t22 * wz
    dx, dy, dz = k00 * wx + k01 * wy + k02 * wz, k10 * wx + k11 * wy + k12 * wz, k20 * wx + k21 * wy + k22 * wz
    jx, jy, jz = k00 * alx + k01 * aly + k02 * alz, k10 * alx + k11 * aly + k12 * alz, k20 * alx + k21 * aly + k22 * alz
    # d/dt J_r^-1 times w: phi' x w / 2 + g (phi (phi . w) - theta^2 w) + c (phi (phi' . w) + phi' (phi . w)
    # - 2 (phi . phi') w), with g = c'(theta) / theta (phi . phi')
    phi_rate = fx * dx + fy * dy + fz * dz
    growth = c_rate * phi_rate
    phi_w = fx * obx + fy * oby + fz * obz
    rate_w = dx * obx + dy * oby + dz * obz
    kx, ky, kz = _cross(dx, dy, dz, obx, oby, obz)
    h3 = 0.5 * kx + growth * (fx * phi_w - theta_sq * obx) + c_value * (fx * rate_w + dx * phi_w - 2.0 * phi_rate * obx)
    h4 = 0.5 * ky + growth * (fy * phi_w - theta_sq * oby) + c_value * (fy * rate_w + dy * phi_w - 2.0 * phi_rate * oby)
    h5 = 0.5 * kz + growth * (fz * phi_w - theta_sq * obz) + c_value * (fz * rate_w + dz * phi_w - 2.0 * phi_rate * obz)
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
    Allocates one workspace per call (``np.empty((n, WORK_COLUMNS))``); :func:`chain_terms_work`
    takes one from the caller instead.
    """
    n = model.parent.shape[0]
    work = np.empty((n, WORK_COLUMNS))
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
