"""A serial arm as flat arrays for the compiled core: :class:`ChainModel`, exported once from a URDF arm.

:func:`export_chain` reads the reduced Pinocchio model of a :class:`~edrm.models._urdf.UrdfArm` (its
actuated joints only; locked joints and the payload already folded into the bodies) into numpy arrays, which
numba takes as one tuple: the robot is data, so one compiled function serves every arm. The arm is written
in canonical joint frames, each joint's frame turned so that its axis is +z (``ChainModel.joint_rows``,
``tip_row``): the form the kernels read. The rigid-body terms of the exported arm
are computed by :func:`edrm.simulation._chain_kernels.chain_terms` (re-exported here with the other kernels;
importing this module imports numba).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from edrm.errors import ConfigError
from edrm.simulation._chain_kernels import (
    JOINT_ROW,
    TIP_ROW,
    WORK_COLUMNS,
    chain_dynamics_at,
    chain_gravity,
    chain_terms,
    chain_terms_work,
    log_rotation,
)

if TYPE_CHECKING:
    from edrm.models._urdf import UrdfArm

__all__ = [
    "JOINT_ROW",
    "TIP_ROW",
    "WORK_COLUMNS",
    "ChainModel",
    "chain_dynamics_at",
    "chain_gravity",
    "chain_task_size",
    "chain_terms",
    "chain_terms_work",
    "chain_workspace",
    "export_chain",
    "log_rotation",
]

#: Task kinds of ``ChainModel.task[0]``.
TASK_PLANAR, TASK_POSITION, TASK_POSE = 0, 1, 2
_TASK_KINDS = {"planar": TASK_PLANAR, "position": TASK_POSITION, "pose": TASK_POSE}
_TASK_SIZES = {TASK_PLANAR: 2, TASK_POSITION: 3, TASK_POSE: 6}
#: Pinocchio's one-axis joints: type -> (prismatic, unit axis in the joint frame; None: the joint's own ``axis``).
_JOINT_AXES: dict[str, tuple[int, tuple[float, float, float] | None]] = {
    "JointModelRX": (0, (1.0, 0.0, 0.0)),
    "JointModelRY": (0, (0.0, 1.0, 0.0)),
    "JointModelRZ": (0, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (0, None),
    "JointModelPX": (1, (1.0, 0.0, 0.0)),
    "JointModelPY": (1, (0.0, 1.0, 0.0)),
    "JointModelPZ": (1, (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": (1, None),
}


class ChainModel(NamedTuple):
    """A serial (or tree) arm of n one-axis joints as flat arrays, joints in the model's order (parents first).

    Every field is a C-contiguous numpy array (numba takes the tuple; its type does not depend on n, so one
    compilation serves every robot). The arm is held in canonical joint frames: joint i's canonical frame is
    its Pinocchio frame times ``frame_rotation[i]`` (``C_i``, whose third column is the joint's unit axis), so
    that every joint turns about (or slides along) its frame's +z; ``joint_rows`` and ``tip_row`` are in these
    frames.
    """

    parent: np.ndarray  #: int64 (n,): parent joint index (0..n-1), -1 for the base; parents come first
    prismatic: np.ndarray  #: int64 (n,): 0 revolute, 1 prismatic
    gravity: np.ndarray  #: float64 (3,): world gravity, m/s^2
    tip: np.ndarray  #: int64 (1,): the joint the tip frame is attached to
    task: np.ndarray  #: int64 (3,): kind (0 planar, 1 position, 2 pose), plane axes a and b (planar; else 0, 1)
    reference: np.ndarray  #: float64 (3, 3): R_ref of a pose task (identity otherwise)
    order: np.ndarray  #: int64 (n,): order[k] = model joint index of the arm's q[k] (arm.joint_names order)
    frame_rotation: np.ndarray  #: float64 (n, 3, 3): C_i, joint i's canonical frame in its Pinocchio frame
    #: float64 (n, JOINT_ROW): per joint, in canonical frames: placement rotation ``C_p^T R C_i`` (row-major, 9),
    #: translation ``C_p^T t`` (3, m), com ``C_i^T c`` (3, m), inertia ``C_i^T I C_i`` (xx, yy, zz, xy, xz, yz;
    #: kg m^2) and mass (kg, locked subtrees and the payload folded in); C_p = identity for a joint on the base
    joint_rows: np.ndarray
    #: float64 (TIP_ROW,): the tip frame in its joint's canonical frame: rotation ``C_t^T R_tip`` (row-major,
    #: 9), translation ``C_t^T t_tip`` (3, m)
    tip_row: np.ndarray


def _floats(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    return np.ascontiguousarray(np.array(value, dtype=np.float64).reshape(shape))


def _ints(value: Any) -> np.ndarray:
    return np.ascontiguousarray(np.array(value, dtype=np.int64).reshape(-1))


def _canonical_frame(axis: np.ndarray) -> np.ndarray:
    """A rotation C (3, 3) whose third column is the unit ``axis``: the identity for +z, exact for +-x, y, z.

    The first column is ``axis x e_k`` normalised, with e_k the unit vector of axis's smallest component (so
    ``|axis x e_k| >= sqrt(2/3)``), and the second is ``axis x`` the first: a right-handed frame.
    """
    if axis[0] == 0.0 and axis[1] == 0.0 and axis[2] == 1.0:
        return np.eye(3)
    unit = np.zeros(3)
    unit[int(np.argmin(np.abs(axis)))] = 1.0
    first = np.cross(axis, unit)
    first /= float(np.linalg.norm(first))
    return np.column_stack((first, np.cross(axis, first), axis))


@functools.lru_cache(maxsize=256)
def _canonical_frame_of(axis: tuple[float, float, float]) -> np.ndarray:
    """:func:`_canonical_frame` of ``axis``, remembered (a Monte Carlo study exports one geometry per trial)."""
    frame = _canonical_frame(np.array(axis))
    frame.setflags(write=False)
    return frame


def export_chain(arm: UrdfArm) -> ChainModel:
    """The arm's reduced Pinocchio model (actuated joints, locked ones and the payload folded in) as arrays.

    Parameters
    ----------
    arm : UrdfArm
        The arm; its gravity, tip frame, task kind, plane, reference orientation and joint order are exported.

    Returns
    -------
    ChainModel
        The arm in canonical frames: joint i's frame turned by ``C_i = frame_rotation[i]`` (third column the
        joint's unit axis; the identity for a +z axis), so that the placements become ``C_p^T R C_i`` and
        ``C_p^T t`` (C_p of the parent, the identity on the base), the bodies' com and inertia ``C_i^T c`` and
        ``C_i^T I C_i`` and the tip frame ``C_t^T R_tip``, ``C_t^T t_tip``.

    Raises
    ------
    ConfigError
        If a joint of the reduced model is not a revolute or prismatic joint about one axis (Pinocchio's
        ``JointModelR{X,Y,Z}``, ``P{X,Y,Z}``, ``RevoluteUnaligned`` or ``PrismaticUnaligned``), or the tip frame
        is not moved by any joint.
    """
    model = arm._model
    n = int(model.njoints) - 1
    parent = np.empty(n, dtype=np.int64)
    rotation = np.empty((n, 3, 3))
    translation = np.empty((n, 3))
    axis = np.empty((n, 3))
    prismatic = np.empty(n, dtype=np.int64)
    mass = np.empty(n)
    com = np.empty((n, 3))
    inertia = np.empty((n, 3, 3))
    for j in range(1, n + 1):
        joint = model.joints[j]
        kind = str(joint.shortname())
        name = str(model.names[j])
        if kind not in _JOINT_AXES or joint.nq != 1 or joint.nv != 1:
            raise ConfigError(
                f"arm.joints: joint {name!r} of {arm._name} is a {kind}; the compiled core takes revolute and "
                "prismatic joints about one axis only"
            )
        if int(joint.idx_q) != j - 1 or int(joint.idx_v) != j - 1:  # one coordinate per joint, in joint order
            raise ConfigError(f"arm.joints: joint {name!r} of {arm._name} has an unexpected index in q")
        kind_prismatic, unit = _JOINT_AXES[kind]
        vector = np.array(unit if unit is not None else joint.extract().axis, dtype=float)
        axis[j - 1] = vector / float(np.linalg.norm(vector))
        prismatic[j - 1] = kind_prismatic
        parent[j - 1] = int(model.parents[j]) - 1
        placement = model.jointPlacements[j]
        rotation[j - 1] = np.array(placement.rotation)
        translation[j - 1] = np.array(placement.translation)
        body = model.inertias[j]
        mass[j - 1] = float(body.mass)
        com[j - 1] = np.array(body.lever)
        inertia[j - 1] = np.array(body.inertia)
    frame = model.frames[arm._frame]
    tip = int(frame.parentJoint) - 1
    if tip < 0:
        raise ConfigError(f"arm.tip_frame: {arm.tip_frame!r} of {arm._name} is not moved by any actuated joint")
    kind_code = _TASK_KINDS[arm.task]
    rows = [int(row) for row in arm._rows]
    plane = rows[:2] if kind_code == TASK_PLANAR else [0, 1]
    reference = arm._reference_t.T if kind_code == TASK_POSE else np.eye(3)
    order = [int(model.getJointId(joint)) - 1 for joint in arm.joint_names]
    # canonical frames (joint axis +z): the kernels' R_i = R_p P_i Rz(q_i) then turns two columns only
    frames = np.array([_canonical_frame_of(tuple(axis[i])) for i in range(n)]).reshape(n, 3, 3)
    joint_rows = np.empty((n, JOINT_ROW))
    for i in range(n):
        outer = frames[parent[i]] if parent[i] >= 0 else np.eye(3)
        c = frames[i]
        body = c.T @ inertia[i] @ c
        joint_rows[i] = np.concatenate(
            (
                (outer.T @ rotation[i] @ c).reshape(-1),
                outer.T @ translation[i],
                c.T @ com[i],
                [body[0, 0], body[1, 1], body[2, 2], body[0, 1], body[0, 2], body[1, 2]],
                [mass[i]],
            )
        )
    tip_rotation = np.array(frame.placement.rotation)
    tip_translation = np.array(frame.placement.translation)
    tip_row = np.concatenate(((frames[tip].T @ tip_rotation).reshape(-1), frames[tip].T @ tip_translation))
    return ChainModel(
        parent=_ints(parent),
        prismatic=_ints(prismatic),
        gravity=_floats(model.gravity.linear, (3,)),
        tip=_ints([tip]),
        task=_ints([kind_code, *plane]),
        reference=_floats(reference, (3, 3)),
        order=_ints(order),
        frame_rotation=_floats(frames, (n, 3, 3)),
        joint_rows=_floats(joint_rows, (n, JOINT_ROW)),
        tip_row=_floats(tip_row, (TIP_ROW,)),
    )


def chain_task_size(model: ChainModel) -> int:
    """The number of task coordinates m of ``model``: 2 (planar), 3 (position) or 6 (pose)."""
    return _TASK_SIZES[int(model.task[0])]


def chain_workspace(model: ChainModel) -> np.ndarray:
    """A workspace for :func:`~edrm.simulation._chain_kernels.chain_terms_work`: ``(n, WORK_COLUMNS)``."""
    n = int(model.parent.shape[0])
    return np.empty((n, WORK_COLUMNS))
