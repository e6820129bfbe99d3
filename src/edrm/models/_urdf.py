"""A rigid arm read from a URDF file, its kinematics and dynamics computed by Pinocchio.

Pinocchio (the Python package ``pin``) is an optional dependency (``pip install "edrm[urdf]"``), imported
on first use: ``import edrm`` does not load it.
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
import math
import os
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal
from xml.etree import ElementTree

import numpy as np

from edrm._rotations import require_rotation, right_jacobian_inverse, right_jacobian_inverse_rate
from edrm._validation import require_finite, require_non_negative, require_positive
from edrm.errors import ConfigError, WorkspaceError
from edrm.models._arm import RigidArm
from edrm.models._robots import INSTALL_HINT

_PLANE_ROWS: dict[str, tuple[int, int]] = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
_TASK_SIZES: dict[str, int] = {"planar": 2, "position": 3, "pose": 6}
_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
_REVOLUTE_TYPES = frozenset({"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"})
_PRISMATIC_TYPES = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"})

# inverse kinematics (see UrdfArm.inverse_kinematics)
_IK_ITERATIONS = 200  # damped least-squares iterations per start
_IK_RESTARTS = 8  # further starts (fixed, seeded) when the first one does not converge
_IK_POLISH = 30  # Newton steps at most
_IK_STEP = 1e-12  # rad (or m): Newton stops once its step is below this ...
_IK_RESIDUAL = 1e-13  # m: ... and the task residual below this
_IK_ACCEPT = 1e-9  # m: a solution with a larger residual is not one
_IK_NEWTON = 1e-6  # m: Newton polishes a damped least-squares result only when it is this close
_IK_SINGULAR = 1e-8  # smallest / largest singular value of J below this: singular
_IK_NEAR = 0.5  # rad (or m): Newton from a guess may move no joint further (else the damped solve decides)
_INNER_SAMPLES = 2000  # sampled joint positions that measure the inner limit of the workspace (describe_workspace)
_INNER_SEED = 20_261_221
_CHOICE_SAMPLES = 64  # random joint positions that score each set of joints (well_conditioned_joints)
_CHOICE_MARGIN = 0.1  # share of each joint's range left out at both ends of that sampling, twice
_CHOICE_SEED = 20_261_221

#: The parsed (full, unmodified) model of each URDF file: path -> ((mtime_ns, size), _Parsed). Instances copy the
#: model before changing inertias, so that dataclasses.replace and unpickling do not parse the file again.
_PARSED: dict[str, tuple[tuple[int, int], _Parsed]] = {}


def import_pinocchio(key: str) -> Any:
    """The ``pinocchio`` module, imported on first use.

    Raises
    ------
    ConfigError
        Naming ``key`` (the config key that asked for a URDF arm) if Pinocchio is not installed.
    """
    try:
        # import_module, not an import statement: Pinocchio ships no type information, so it is Any here
        return importlib.import_module("pinocchio")
    except ImportError as exc:
        raise ConfigError(
            f"{key}: a URDF arm needs Pinocchio (the Python package pin), which cannot be imported ({exc}); "
            f"{INSTALL_HINT}"
        ) from None


def _revolute_xml(path: str) -> str | None:
    """The URDF text of ``path`` with each continuous joint made a revolute joint without limits, or None.

    Pinocchio stores a continuous joint as (cos, sin) (nq = 2, nv = 1); edrm models every joint with one
    coordinate, so a continuous joint becomes a revolute one whose limits are ``lower = upper = 0``, which
    edrm reads as "no limits" (the URDF default). None: the file has no continuous joint (or is not XML,
    which the parser then reports), and is parsed as it is.
    """
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError, ValueError):
        return None
    continuous = [joint for joint in root.iter("joint") if joint.get("type") == "continuous"]
    if not continuous:
        return None
    for joint in continuous:
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:  # urdfdom requires a limit element (effort and velocity) on a revolute joint
            limit = ElementTree.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
        limit.set("lower", "0")
        limit.set("upper", "0")
    return ElementTree.tostring(root, encoding="unicode")


def _parse(pin: Any, path: str, xml: str | None = None) -> Any:
    """Pinocchio's model of the URDF file ``path`` (or of its text ``xml``, when given).

    On failure a _ParseError with what the URDF parser printed on stderr.

    urdfdom writes the reason a file is rejected to the process's stderr (file descriptor 2) and Pinocchio
    raises a generic "does not contain a valid URDF model": fd 2 is redirected for the call to capture it
    (what a successful parse prints, warnings, is dropped).
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (an embedded interpreter): parse without capturing
        return _build(pin, path, xml)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            model = _build(pin, path, xml)
        except Exception as exc:
            failure: Exception | None = exc
        else:
            failure = None
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if failure is not None:
            sink.seek(0)
            raise _ParseError(str(failure), sink.read().decode(errors="replace"))
    return model


def _build(pin: Any, path: str, xml: str | None) -> Any:
    return pin.buildModelFromUrdf(path) if xml is None else pin.buildModelFromXML(xml)


class _ParseError(Exception):
    def __init__(self, message: str, printed: str) -> None:
        super().__init__(message)
        self.message = message
        self.printed = printed


@dataclass(frozen=True)
class _Parsed:
    """A parsed URDF file (cached): its full model, not to be modified (copy it with ``pin.Model(model)``)."""

    model: Any
    links: tuple[str, ...]  # the link (URDF name) each joint moves, by joint id (entry 0: the universe)
    problem: str | None  # why a moving body is not physical (the first one found), or None


def _full_model(pin: Any, path: str, key: str) -> _Parsed:
    """The parsed and checked model of the URDF file ``path``, cached by path, modification time and size."""
    if not os.path.exists(path):
        raise ConfigError(f"{key}: the URDF file {path!r} does not exist")
    if not os.path.isfile(path):
        raise ConfigError(f"{key}: {path!r} is not a file; the path of a URDF file is required")
    stat = os.stat(path)
    stamp = (stat.st_mtime_ns, stat.st_size)
    cached = _PARSED.get(path)
    if cached is not None and cached[0] == stamp:
        return cached[1]
    try:
        model = _parse(pin, path, _revolute_xml(path))
    except _ParseError as exc:
        # urdfdom prints "Error:   <reason>\n         at line N in model.cpp": keep the reason
        reasons = [line.split("Error:", 1)[1].strip() for line in exc.printed.splitlines() if "Error:" in line]
        detail = f" ({'; '.join(reasons)})" if reasons else ""
        raise ConfigError(
            f"{key}: {os.path.basename(path)} ({path}) is not a URDF file Pinocchio can read: {exc.message}{detail}"
        ) from None
    links = ("", *(_link_name(pin, model, j) for j in range(1, model.njoints)))
    parsed = _Parsed(model=model, links=links, problem=_body_problem(model, links))
    _PARSED[path] = (stamp, parsed)
    return parsed


@dataclass(frozen=True)
class UrdfTree:
    """The movable joints and the frames of a URDF file, as :class:`UrdfArm` reads them.

    A continuous joint is a revolute joint without limits here too. Joints are in the model's order (each
    after its parent).

    Attributes
    ----------
    joints : tuple of str
        The movable joints.
    parents : tuple of int
        The index in ``joints`` of each joint's movable parent joint; -1 for a joint on the root link.
    lower, upper : tuple of float
        Each joint's limits, rad (or m for a prismatic joint); -inf and inf for a joint without limits.
    frames : tuple of (str, int, int)
        Every frame (links, joints, fixed joints), in Pinocchio's order: its name, the index in ``joints`` of
        the movable joint that moves it (-1: the root), and the index in ``frames`` of its parent frame (-1 for
        the first, the universe).
    """

    joints: tuple[str, ...]
    parents: tuple[int, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    frames: tuple[tuple[str, int, int], ...]

    def chain(self, frame: str) -> tuple[str, ...]:
        """The movable joints from the root to ``frame`` (a name of :attr:`frames`), root first."""
        joint = next((parent for name, parent, _ in self.frames if name == frame), None)
        if joint is None:
            raise ConfigError(f"arm.tip_frame: {frame!r} is not a frame; frames: {self.frame_names()}")
        chain: list[str] = []
        while joint >= 0:
            chain.append(self.joints[joint])
            joint = self.parents[joint]
        return tuple(reversed(chain))

    def frame_names(self) -> str:
        """The frame names, comma separated, each once (for messages)."""
        return ", ".join(dict.fromkeys(name for name, _, _ in self.frames))

    def serial_tip(self) -> str | None:
        """The end of the tree's serial chain: the default tip frame of a URDF file.

        From the root, follow the movable joints while exactly one movable joint lies below (a branch, such
        as a gripper's two fingers, ends the chain, as does the last joint). From that joint's own frame,
        follow the frames rigidly attached to it (fixed joints and links) while each has exactly one such
        child: the last one is the tip (e.g. the Panda's ``panda_hand_tcp``; a hand with fixed fingers ends at
        the link they branch from). None: the root already branches or the file has no movable joint.
        """
        joint = -1
        while True:
            children = [k for k, parent in enumerate(self.parents) if parent == joint]
            if len(children) != 1:
                break
            joint = children[0]
        if joint < 0:
            return None
        moved = [index for index, (_, parent, _) in enumerate(self.frames) if parent == joint]
        frame = moved[0]  # the joint's own frame comes first
        while True:
            below = [index for index in moved if self.frames[index][2] == frame]
            if len(below) != 1:
                return self.frames[frame][0]
            frame = below[0]


def read_urdf_tree(path: str, key: str = "arm.urdf") -> UrdfTree:
    """The joints and frames of the URDF file ``path`` (:class:`UrdfTree`), parsed by Pinocchio.

    Raises
    ------
    ConfigError
        Naming ``key``, for a missing or unreadable file, or without Pinocchio.
    """
    pin = import_pinocchio(key)
    model = _full_model(pin, path, key).model
    limits = [_limits(model, j) for j in range(1, model.njoints)]

    return UrdfTree(
        joints=tuple(str(model.names[j]) for j in range(1, model.njoints)),
        parents=tuple(int(model.parents[j]) - 1 for j in range(1, model.njoints)),
        lower=tuple(lower for lower, _ in limits),
        upper=tuple(upper for _, upper in limits),
        frames=tuple(
            (str(frame.name), int(frame.parentJoint) - 1, int(frame.parentFrame) if index > 0 else -1)
            for index, frame in enumerate(model.frames)
        ),
    )


def _link_name(pin: Any, model: Any, joint: int) -> str:
    """The URDF link moved by ``joint``: the first link (BODY frame) attached to it."""
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint == joint:
            return str(frame.name)
    return str(model.names[joint])


def _body_problem(model: Any, links: tuple[str, ...]) -> str | None:
    """Why a moving body of ``model`` (a link with the links fixed to it) is not a physical rigid body, or None."""
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        mass = float(inertia.mass)
        if not mass > 0.0 or not math.isfinite(mass):
            return (
                f"link {links[j]!r} (moved by joint {model.names[j]!r}) has mass {mass:.6g} kg; every moving link "
                "needs a mass > 0 (the links fixed to it included)"
            )
        problem = _inertia_problem(np.array(inertia.inertia))
        if problem is not None:
            return (
                f"link {links[j]!r}: its rotational inertia about its centre of mass {problem}; "
                "not a physical rigid body"
            )
    return None


def _inertia_matrix(values: tuple[float, ...]) -> np.ndarray:
    """The symmetric 3x3 matrix of ``(ixx, iyy, izz, ixy, ixz, iyz)``, kg m^2."""
    ixx, iyy, izz, ixy, ixz, iyz = values
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _inertia_problem(inertia: np.ndarray) -> str | None:
    """Why a rotational inertia about the centre of mass (3x3, kg m^2) is not a rigid body's, or None.

    It must be symmetric positive semi-definite with principal moments that satisfy the triangle inequality
    (each at most the sum of the other two); zero (a point mass) is valid. Tolerance: 1e-12 of the largest.
    """
    if not np.all(np.isfinite(inertia)):
        return "is not finite"
    scale = float(np.max(np.abs(inertia)))
    if scale == 0.0:
        return None
    tolerance = 1e-12 * scale
    if float(np.max(np.abs(inertia - inertia.T))) > tolerance:
        return "is not symmetric"
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))  # ascending
    text = ", ".join(f"{value:.6g}" for value in moments)
    if moments[0] < -tolerance:
        return f"has principal moments ({text}) kg m^2, one negative: not positive semi-definite"
    if moments[0] + moments[1] < moments[2] - tolerance:
        return (
            f"has principal moments ({text}) kg m^2 that violate the triangle inequality "
            "(the largest exceeds the sum of the other two)"
        )
    return None


def _limits(model: Any, joint: int) -> tuple[float, float]:
    """``(lower, upper)`` of a one-coordinate joint of ``model`` (rad or m); ``(-inf, inf)`` without limits.

    A joint with ``lower == upper`` in the file (the URDF default, and edrm's reading of a continuous joint)
    has no limits.
    """
    index = model.joints[joint].idx_q
    lower, upper = float(model.lowerPositionLimit[index]), float(model.upperPositionLimit[index])
    return (lower, upper) if lower < upper else (-math.inf, math.inf)


def lock_position(lower: float, upper: float) -> float:
    """Where to lock a joint with limits ``[lower, upper]`` (rad or m): the middle of the range, 0 without limits.

    Always within the limits, unlike 0 (outside some of the Panda's ranges, e.g. joint 4's [-3.07, -0.07] rad).
    An infinite bound (a joint without limits) gives 0.
    """
    if math.isfinite(lower) and math.isfinite(upper):
        return 0.5 * (lower + upper)
    return 0.0


def sampling_ranges(lower: np.ndarray, upper: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's range less ``margin`` (a share of it) at both ends; ``[-pi, pi]`` for a joint without limits.

    ``lower`` and ``upper`` (shape (n,), rad or m) as :attr:`UrdfArm.joint_limits` gives them (infinite without
    limits); returns the ``(low, high)`` bounds, shape (n,) each, for sampling joint positions.
    """
    limited = np.isfinite(lower) & np.isfinite(upper)
    width = np.where(limited, upper - lower, 2.0 * math.pi)
    low = np.where(limited, lower + margin * width, -math.pi)
    high = np.where(limited, upper - margin * width, math.pi)
    return low, high


def well_conditioned_joints(
    urdf: str,
    tip_frame: str,
    candidates: tuple[str, ...] | list[str],
    locked: Mapping[str, float],
    task: Literal["position", "planar", "pose"],
    *,
    label: str = "",
    key: str = "arm.urdf",
) -> tuple[str, ...]:
    """Of ``candidates``, the joints to actuate for ``task``: the set whose Jacobian is best conditioned.

    Each set of as many candidates as the task has coordinates (in chain order) is scored by the median, over
    :data:`_CHOICE_SAMPLES` seeded random joint positions (each joint's range less 20 % at both ends, see
    :func:`sampling_ranges`), of the smallest singular value of :meth:`UrdfArm.singularity_jacobian` (m per
    rad): the set that moves the tip fastest in its slowest direction wins (the first among equals). That
    keeps shoulder and elbow joints and leaves out sets that are singular everywhere (three joints whose
    axes meet in one point). Every joint outside a set is locked at its ``locked`` position (rad or m).

    Raises
    ------
    ConfigError
        As :class:`UrdfArm` does for the arms it builds (unknown joints, positions outside limits, ...).
    """
    size = _TASK_SIZES[task]
    rng = np.random.default_rng(_CHOICE_SEED)
    best: tuple[float, tuple[str, ...]] | None = None
    for subset in itertools.combinations(candidates, size):
        others = tuple((joint, float(value)) for joint, value in locked.items() if joint not in subset)
        arm = UrdfArm(urdf=urdf, tip_frame=tip_frame, joints=subset, locked=others, task=task, label=label, key=key)
        low, high = sampling_ranges(*arm.joint_limits, 2.0 * _CHOICE_MARGIN)
        samples = rng.uniform(low, high, size=(_CHOICE_SAMPLES, size))
        smallest = [float(np.linalg.svd(arm.singularity_jacobian(q), compute_uv=False)[-1]) for q in samples]
        score = float(np.median(smallest))
        if best is None or score > best[0]:
            best = (score, subset)
    if best is None:
        raise ConfigError(f"arm.joints: fewer than {size} joints to choose from ({', '.join(candidates) or 'none'})")
    return best[1]


def _scaled(pin: Any, inertia: Any, factor: float) -> Any:
    """``inertia`` (a pin.Inertia) with mass, first moment and rotational inertia all times ``factor``."""
    return pin.Inertia(inertia.mass * factor, np.array(inertia.lever), np.array(inertia.inertia) * factor)


def _nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation nearest ``matrix`` (a rotation to 1e-9, determinant > 0): its polar factor ``U V^T``."""
    u, _, vt = np.linalg.svd(matrix)
    return np.asarray(u @ vt)


@dataclass(frozen=True, kw_only=True)
class UrdfArm(RigidArm):
    """A serial arm from a URDF file: some joints actuated, the others locked, one frame controlled.

    Pinocchio computes everything (no rigid-body algorithm is written here): the joint-space inertia by
    CRBA, the Coriolis matrix (Christoffel form, so ``D' - 2 C`` is skew-symmetric), gravity, kinematics and
    frame Jacobians. The model is the URDF's kinematics and inertias (meshes are not read); the locked joints
    are frozen into a reduced model (``pin.buildReducedModel``), whose joints are the actuated ones.

    Parameters
    ----------
    urdf : str
        Absolute path of the URDF file.
    tip_frame : str
        The controlled frame: any Pinocchio frame name (a link, or a joint). A name that is both a joint
        and a link means the link.
    joints : tuple of str or None
        The actuated joints, in the order of ``q`` (any order); None: every movable joint between the
        base and ``tip_frame``, base first. Each must move the tip frame (lie on that chain).
    locked : tuple of (str, float)
        Positions of other movable joints (rad, or m for a prismatic joint), which are frozen there.
        A movable joint neither actuated nor named here is locked at 0, which must be within its limits.
    gravity : tuple of 3 float
        Gravitational acceleration in the URDF's world frame, m/s^2.
    task : {"position", "planar", "pose"}
        ``position``: ``h`` is the world position of the tip frame's origin (m = 3); ``planar``: two of its
        coordinates, those of ``plane`` (m = 2); ``pose``: ``h = (p, phi)`` (m = 6), the position ``p`` (m)
        and the orientation coordinate ``phi = log(R_ref^T R(q))`` (rad), the rotation vector of the tip
        frame's world rotation ``R(q)`` relative to ``reference_orientation`` (see Notes).
    plane : {"xy", "xz", "yz"}
        The world plane of a planar task: ``h = (x, y)``, ``(x, z)`` or ``(y, z)``.
    reference_orientation : tuple of 9 float
        ``R_ref`` of a pose task: a world-frame rotation matrix, row-major (a 3 x 3 nested list or array is
        accepted too and stored as the 9 numbers); orthonormal to 1e-9 with determinant +1. Default: the
        identity. Other tasks ignore it.
    link_masses : tuple of (str, float)
        Mass overrides ``(link, kg)``: the link's whole spatial inertia (mass, first moment and rotational
        inertia) is scaled by ``kg / URDF mass``, so it stays a physical body with the same centre of mass.
        A link here is a moving body: a link on a movable joint, with the links fixed to it merged in.
    payload_mass : float
        Mass of a rigid payload fixed to ``tip_frame``, kg.
    payload_com : tuple of 3 float
        Its centre of mass in ``tip_frame``, m.
    payload_inertia : tuple of 6 float
        Its rotational inertia about its centre of mass, tip-frame axes, ``(ixx, iyy, izz, ixy, ixz, iyz)``,
        kg m^2 (zero: a point mass); it must be zero when ``payload_mass`` is 0.
    label : str
        How messages name the model (e.g. ``"ur5"``); default: the file name.
    key : str
        The config key that gave the file (``"arm.urdf"`` or ``"arm.robot"``), named by file errors.

    Raises
    ------
    ConfigError
        At construction, for any invalid input: a missing or unreadable file, an unknown frame or joint, a
        joint that is not a one-degree-of-freedom one, a locked position outside its joint's limits, a link
        with mass <= 0 or a non-physical inertia, a bad payload, a reference orientation that is not a rotation,
        or a number of actuated joints that differs from the number of task coordinates.

    Notes
    -----
    A pose task's Jacobian is the analytic one, ``J = d h / d q``: the position rows are the tip origin's
    world-aligned linear Jacobian, the orientation rows ``J_r(phi)^-1 J_omega(q)``, with ``J_omega`` the
    body angular-velocity Jacobian (the LOCAL frame Jacobian's angular rows) and ``J_r`` the right Jacobian
    of SO(3) (``omega_b = J_r(phi) phi'``). The coordinate ``phi`` is cut at ``|phi| = pi`` (a rotation of
    pi from ``R_ref``): paths must stay below it, so ``R_ref`` is chosen near the path.
    Each instance holds one ``pin.Data`` workspace that every method writes into: an instance must not be
    used by two threads at once (processes are fine: it pickles by its fields and is rebuilt on arrival).
    Joint limits are read for the checks of ``locked`` and for the inverse kinematics' first guess only:
    the dynamics ignore them (as the rest of edrm does). A revolute joint with ``lower == upper`` in the
    file (the URDF default, 0 and 0, when limits are left out) counts as unlimited. A continuous joint is read
    as a revolute joint without limits (whatever limits its file gives).
    """

    urdf: str
    tip_frame: str
    joints: tuple[str, ...] | None = None
    locked: tuple[tuple[str, float], ...] = ()
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    task: Literal["position", "planar", "pose"] = "position"
    plane: Literal["xy", "xz", "yz"] = "xy"
    reference_orientation: tuple[float, ...] = _IDENTITY
    link_masses: tuple[tuple[str, float], ...] = ()
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_inertia: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    label: str = ""
    key: str = "arm.urdf"

    # Set by __post_init__ with object.__setattr__ on each instance, not fields (not compared, hashed, pickled or
    # replaced). ClassVar only keeps dataclasses from making them fields and tells type checkers their types.
    _pin: ClassVar[Any]  # the pinocchio module
    _name: ClassVar[str]  # label, or the file name
    _model: ClassVar[Any]  # the reduced pin.Model: the actuated joints only, gravity set
    _data: ClassVar[Any]  # its pin.Data (the workspace every method writes: not thread-safe)
    _frame: ClassVar[int]  # the tip frame's id in _model
    _rows: ClassVar[np.ndarray]  # the task's rows of a world-aligned linear velocity (pose: all three)
    _pose: ClassVar[bool]  # a pose task (position and orientation)
    _reference_t: ClassVar[np.ndarray]  # R_ref^T (projected onto the rotations), 3 x 3
    _reach: ClassVar[float]  # max_reach, m (the length that scales a pose task's orientation rows)
    _index: ClassVar[np.ndarray | None]  # model position of each state entry (None: the same order)
    _order: ClassVar[np.ndarray | None]  # state position of each model entry (None: the same order)
    _actuated: ClassVar[tuple[str, ...]]  # the actuated joints, state order
    _links: ClassVar[tuple[str, ...]]  # every moving link, model order
    _masses: ClassVar[dict[str, float]]  # their masses after link_masses (without the payload), kg
    _lower: ClassVar[np.ndarray]  # the actuated joints' limits from the file, state order
    _upper: ClassVar[np.ndarray]
    _revolute: ClassVar[np.ndarray]  # which actuated joints are revolute (bool, state order)
    _prismatic: ClassVar[np.ndarray]
    _lower_triangle: ClassVar[tuple[np.ndarray, np.ndarray]]  # indices of the strictly lower triangle of D

    # -- construction ---------------------------------------------------------------------------
    def __post_init__(self) -> None:
        self._normalise_fields()
        pin = import_pinocchio(self.key)
        name = self.label or os.path.basename(self.urdf)
        parsed = _full_model(pin, self.urdf, self.key)
        if parsed.problem is not None:
            raise ConfigError(f"{self.key}: in {name}, {parsed.problem}")
        full = pin.Model(parsed.model)  # a copy: its inertias are changed below
        links = parsed.links

        movable = [full.names[j] for j in range(1, full.njoints)]  # the parser adds no root joint: all move
        joint_id = {joint: j for j, joint in enumerate(full.names) if j > 0}

        # the tip frame (a name shared by a joint frame and a link means the link)
        if not full.existFrame(self.tip_frame):
            frames = ", ".join(dict.fromkeys(frame.name for frame in full.frames))
            raise ConfigError(f"arm.tip_frame: {self.tip_frame!r} is not a frame of {name}; frames: {frames}")
        if full.existFrame(self.tip_frame, pin.FrameType.BODY):
            tip_full = full.getFrameId(self.tip_frame, pin.FrameType.BODY)
        else:
            tip_full = full.getFrameId(self.tip_frame)
        tip_joint = int(full.frames[tip_full].parentJoint)
        chain = [full.names[j] for j in list(full.supports[tip_joint]) if j > 0]

        limits = {joint: _limits(full, joint_id[joint]) for joint in movable}
        actuated = self._actuated_joints(name, movable, chain, limits)
        for joint in movable:  # each is actuated or locked
            model = full.joints[joint_id[joint]]
            if model.nq != 1 or model.nv != 1:
                where = "arm.joints" if joint in actuated else f"arm.locked.{joint}"
                raise ConfigError(
                    f"{where}: joint {joint!r} of {name} is a {model.shortname()} (nq = {model.nq}, "
                    f"nv = {model.nv}); such joints (planar, floating, spherical) are not supported: every movable "
                    "joint, actuated or locked, must be a one-degree-of-freedom (revolute, continuous or prismatic) "
                    "joint"
                )
        positions = self._locked_positions(full, name, movable, joint_id, actuated)

        masses = self._override_masses(pin, full, name, links)
        self._add_payload(pin, full, tip_full, tip_joint)

        # freeze the locked joints where they are told to be (the actuated ones' entries do not matter)
        q_reference = pin.neutral(full)
        for joint, value in positions.items():
            q_reference[full.joints[joint_id[joint]].idx_q] = value
        locked_ids = [joint_id[joint] for joint in movable if joint in positions]
        try:
            model = pin.buildReducedModel(full, locked_ids, q_reference) if locked_ids else full
        except (ValueError, RuntimeError) as exc:  # e.g. a frame name Pinocchio finds ambiguous while merging
            raise ConfigError(
                f"{self.key}: Pinocchio cannot lock the joints {', '.join(positions)} of {name}: {exc}"
            ) from None
        model.gravity = pin.Motion(np.array(self.gravity, dtype=float), np.zeros(3))
        if model.existFrame(self.tip_frame, pin.FrameType.BODY):
            frame = model.getFrameId(self.tip_frame, pin.FrameType.BODY)
        else:
            frame = model.getFrameId(self.tip_frame)

        # state order (the user's) -> the reduced model's order (the tree's)
        index = np.array([model.joints[model.getJointId(joint)].idx_q for joint in actuated], dtype=np.intp)
        identity = bool(np.array_equal(index, np.arange(len(actuated))))
        lower = np.array([full.lowerPositionLimit[full.joints[joint_id[j]].idx_q] for j in actuated], dtype=float)
        upper = np.array([full.upperPositionLimit[full.joints[joint_id[j]].idx_q] for j in actuated], dtype=float)
        kinds = [full.joints[joint_id[j]].shortname() for j in actuated]

        attributes = {
            "_pin": pin,
            "_name": name,
            "_model": model,
            "_data": model.createData(),
            "_frame": frame,
            "_rows": np.array(_PLANE_ROWS[self.plane] if self.task == "planar" else (0, 1, 2), dtype=np.intp),
            "_pose": self.task == "pose",
            "_reference_t": _nearest_rotation(np.array(self.reference_orientation).reshape(3, 3)).T,
            "_index": None if identity else index,
            "_order": None if identity else np.argsort(index),
            "_actuated": tuple(actuated),
            "_links": links[1:],
            "_masses": masses,
            "_lower": lower,
            "_upper": upper,
            "_revolute": np.array([kind in _REVOLUTE_TYPES for kind in kinds]),
            "_prismatic": np.array([kind in _PRISMATIC_TYPES for kind in kinds]),
            "_lower_triangle": np.tril_indices(len(actuated), -1),
        }
        for attribute, value in attributes.items():
            object.__setattr__(self, attribute, value)
        object.__setattr__(self, "_reach", self.max_reach)

    def _normalise_fields(self) -> None:
        """Fields as hashable tuples of str/float (a list or a dict is accepted), checked for type and finiteness."""
        setattr_ = object.__setattr__
        if isinstance(self.joints, str):
            raise ConfigError(f"arm.joints: {self.joints!r} is not allowed; a list of joint names is required")
        if self.joints is not None:
            setattr_(self, "joints", tuple(str(joint) for joint in self.joints))
        locked = self.locked.items() if isinstance(self.locked, Mapping) else self.locked
        setattr_(self, "locked", tuple((str(j), require_finite(f"arm.locked.{j}", v)) for j, v in locked))
        masses = self.link_masses.items() if isinstance(self.link_masses, Mapping) else self.link_masses
        setattr_(self, "link_masses", tuple((str(k), require_finite(f"arm.link_masses.{k}", kg)) for k, kg in masses))
        setattr_(self, "gravity", self._vector("arm.gravity", self.gravity, 3))
        setattr_(self, "payload_com", self._vector("payload.com", self.payload_com, 3))
        setattr_(self, "payload_inertia", self._vector("payload.inertia", self.payload_inertia, 6))
        setattr_(self, "payload_mass", require_non_negative("payload.mass", self.payload_mass))
        if self.task not in _TASK_SIZES:
            raise ConfigError(f"task.kind: {self.task!r} is not allowed; use 'position', 'planar' or 'pose'")
        if self.plane not in _PLANE_ROWS:
            raise ConfigError(f"task.plane: {self.plane!r} is not allowed; use 'xy', 'xz' or 'yz'")
        reference = self._rotation("task.reference_orientation", self.reference_orientation)
        setattr_(self, "reference_orientation", reference)
        setattr_(self, "urdf", str(self.urdf))
        setattr_(self, "tip_frame", str(self.tip_frame))

    @staticmethod
    def _rotation(key: str, value: Any) -> tuple[float, ...]:
        """A rotation matrix given as 9 numbers (row-major) or 3 x 3, checked, as the 9-tuple."""
        try:
            flat = np.array(value, dtype=float)
        except (TypeError, ValueError):
            flat = None  # require_rotation says why
        matrix = require_rotation(key, flat.reshape(3, 3) if flat is not None and flat.shape == (9,) else value)
        return tuple(float(v) for v in matrix.reshape(-1))

    @staticmethod
    def _vector(key: str, value: Any, length: int) -> Any:
        try:
            items = tuple(value)
        except TypeError:
            raise ConfigError(f"{key}: {value!r} is not allowed; a list of {length} numbers is required") from None
        if len(items) != length:
            raise ConfigError(f"{key}: {value!r} is not allowed; a list of {length} numbers is required")
        return tuple(require_finite(key, item) for item in items)

    def _actuated_joints(
        self, name: str, movable: list[str], chain: list[str], limits: dict[str, tuple[float, float]]
    ) -> list[str]:
        """The actuated joints in state order, checked against the model and the task size."""
        if self.joints is None:
            actuated = list(chain)
        else:
            actuated = list(self.joints)
            for joint in actuated:
                if joint not in movable:
                    raise ConfigError(
                        f"arm.joints: {joint!r} is not a movable joint of {name}; movable joints: {', '.join(movable)}"
                    )
                if joint not in chain:
                    raise ConfigError(
                        f"arm.joints: {joint!r} does not move arm.tip_frame {self.tip_frame!r} of {name} (it is not "
                        f"between the base and the tip); joints between the base and the tip: {', '.join(chain)}"
                    )
            repeated = sorted({joint for joint in actuated if actuated.count(joint) > 1})
            if repeated:
                names = ", ".join(map(repr, repeated))
                what = f"joint {names} is" if len(repeated) == 1 else f"joints {names} are"
                raise ConfigError(f"arm.joints: {what} listed more than once; list each actuated joint once")
        task_size = _TASK_SIZES[self.task]
        if len(actuated) != task_size:
            raise ConfigError(self._size_mismatch(name, actuated, chain, task_size, movable, limits))
        return actuated

    def _size_mismatch(
        self,
        name: str,
        actuated: list[str],
        chain: list[str],
        task_size: int,
        movable: list[str],
        limits: dict[str, tuple[float, float]],
    ) -> str:
        n = len(actuated)
        given = "arm.joints" if self.joints is not None else "arm.joints (default: every joint from base to tip)"
        text = (
            f"{given} and task.kind: {n} actuated joints of {name} ({', '.join(actuated) or 'none'}) but "
            f"task.kind = {self.task!r} has {task_size} coordinates; edrm needs as many actuated joints as task "
            "coordinates: "
        )

        def other_task(size: int) -> str:
            kinds = [kind for kind, count in _TASK_SIZES.items() if count == size]
            if kinds:
                return f"; or choose task.kind = {kinds[0]!r} ({size} coordinates)"
            return f"; no task has {size} coordinates (planar has 2, position 3, pose 6)"

        if n > task_size:
            locked_at = dict(self.locked)
            positions = {joint: locked_at.get(joint, lock_position(*limits[joint])) for joint in movable}
            try:  # the best-conditioned set: the first joints may be singular everywhere (the Panda's shoulder)
                keep = list(well_conditioned_joints(self.urdf, self.tip_frame, actuated, positions, self.task,
                                                    label=name, key=self.key))  # fmt: skip
            except ConfigError:
                keep = actuated[:task_size]
            # every joint the suggestion leaves out, at a position within its limits (0 is outside some)
            locks = ", ".join(f"{joint} = {positions[joint]:.4g}" for joint in movable if joint not in keep)
            return text + (
                f"lock {n - task_size} of the {n} joints, e.g. with arm.joints = [{', '.join(map(repr, keep))}] and "
                f"arm.locked = {{{locks}}} (within their limits: the middle of each joint's range, 0 for a joint "
                f"without limits), or let `edrm scenario new` choose the joints and where to lock the others"
                f"{other_task(n)}"
            )
        if len(chain) >= task_size:
            suggestion = ", ".join(repr(joint) for joint in chain[:task_size])
            return text + f"actuate {task_size} joints, e.g. arm.joints = [{suggestion}]{other_task(n)}"
        return text + (
            f"only {len(chain)} joints lie between the base and arm.tip_frame {self.tip_frame!r}: choose another tip "
            f"frame{other_task(len(chain))}"
        )

    def _locked_positions(
        self, full: Any, name: str, movable: list[str], joint_id: dict[str, int], actuated: list[str]
    ) -> dict[str, float]:
        """Position of every movable joint that is not actuated, checked against its limits."""
        given: dict[str, float] = {}
        for joint, value in self.locked:
            if joint not in movable:
                raise ConfigError(
                    f"arm.locked.{joint}: {joint!r} is not a movable joint of {name}; movable joints: "
                    f"{', '.join(movable)}"
                )
            if joint in actuated:
                raise ConfigError(
                    f"arm.locked.{joint}: joint {joint!r} is actuated (in arm.joints) and cannot also be locked"
                )
            if joint in given:
                raise ConfigError(f"arm.locked.{joint}: given more than once")
            given[joint] = value
        positions: dict[str, float] = {}
        for joint in movable:
            if joint in actuated:
                continue
            index = full.joints[joint_id[joint]].idx_q
            lower, upper = float(full.lowerPositionLimit[index]), float(full.upperPositionLimit[index])
            limited = lower < upper  # lower == upper: the URDF's default when no limits are given
            value = given.get(joint, 0.0)
            if limited and not lower <= value <= upper:
                if joint in given:
                    raise ConfigError(
                        f"arm.locked.{joint}: {value!r} is outside the joint's limits [{lower:.6g}, {upper:.6g}] "
                        f"in {name}"
                    )
                raise ConfigError(
                    f"arm.locked.{joint}: joint {joint!r} is not actuated, so it is locked, by default at 0, which "
                    f"is outside its limits [{lower:.6g}, {upper:.6g}] in {name}: give its position in arm.locked"
                )
            positions[joint] = value
        return positions

    def _override_masses(self, pin: Any, full: Any, name: str, links: tuple[str, ...]) -> dict[str, float]:
        """Apply ``link_masses`` to ``full`` (a copy), and return each moving link's mass, kg."""
        by_link = {link: j for j, link in enumerate(links) if j > 0}
        seen: set[str] = set()
        for link, kg in self.link_masses:
            key = f"arm.link_masses.{link}"
            if link not in by_link:
                raise ConfigError(f"{key}: {link!r} is not a moving link of {name}; links: {', '.join(by_link)}")
            if link in seen:
                raise ConfigError(f"{key}: given more than once")
            seen.add(link)
            j = by_link[link]
            factor = require_positive(key, kg) / float(full.inertias[j].mass)
            full.inertias[j] = _scaled(pin, full.inertias[j], factor)
        return {links[j]: float(full.inertias[j].mass) for j in range(1, full.njoints)}

    def _add_payload(self, pin: Any, full: Any, tip_frame: int, tip_joint: int) -> None:
        """Fix the payload to the body that carries ``tip_frame`` (before the reduction merges bodies)."""
        inertia = _inertia_matrix(self.payload_inertia)
        if self.payload_mass == 0.0:
            if np.any(inertia != 0.0):
                raise ConfigError(
                    f"payload.inertia: {list(self.payload_inertia)!r} is not allowed with payload.mass = 0; "
                    "give the payload's mass, or no inertia"
                )
            return
        problem = _inertia_problem(inertia)
        if problem is not None:
            raise ConfigError(
                f"payload.inertia: {list(self.payload_inertia)!r} (ixx, iyy, izz, ixy, ixz, iyz) {problem}; "
                "not a physical rigid body"
            )
        body = pin.Inertia(self.payload_mass, np.array(self.payload_com, dtype=float), inertia)
        full.inertias[tip_joint] = full.inertias[tip_joint] + full.frames[tip_frame].placement.act(body)

    # -- pickling: by the fields, rebuilt on arrival (a Monte Carlo study sends arms to worker processes) ---
    def __getstate__(self) -> dict[str, Any]:
        return {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)
        self.__post_init__()

    # -- sizes and names ----------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of actuated joints ``n``."""
        return len(self._actuated)

    @property
    def n_task(self) -> int:
        """Number of task coordinates ``m`` (3 for ``position``, 2 for ``planar``, 6 for ``pose``; equal to ``n``)."""
        return 6 if self._pose else len(self._rows)

    @property
    def task_axis_names(self) -> tuple[str, ...]:
        """World axes of ``h``: ``("x", "y", "z")``, the plane's two (e.g. ``("x", "z")``), or a pose task's six.

        A pose task's are ``("x", "y", "z", "rx", "ry", "rz")``: the position, then the components of ``phi``.
        """
        if self._pose:
            return ("x", "y", "z", "rx", "ry", "rz")
        return tuple("xyz"[row] for row in self._rows)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits of the actuated joints from the file, state order, shape (n,) each, rad (or m).

        ``-inf`` and ``inf`` for a joint without limits (``lower == upper`` in the file, or a continuous joint).
        """
        limited = self._lower < self._upper
        return np.where(limited, self._lower, -math.inf), np.where(limited, self._upper, math.inf)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The actuated joints' URDF names, in state order."""
        return self._actuated

    # -- state order <-> model order ----------------------------------------------------------------
    def _q(self, q: np.ndarray) -> np.ndarray:
        """``q`` (state order) in the reduced model's order, as a float array."""
        q = np.asarray(q, dtype=float)
        return q if self._order is None else q[self._order]

    def _matrix(self, matrix: np.ndarray) -> np.ndarray:
        """A joint-space matrix of the model, rows and columns in state order (a new array)."""
        return np.array(matrix) if self._index is None else matrix[np.ix_(self._index, self._index)]

    def _vector_out(self, vector: np.ndarray) -> np.ndarray:
        return np.array(vector) if self._index is None else vector[self._index]

    def _columns(self, matrix: np.ndarray) -> np.ndarray:
        """Task rows of a 6 x n frame Jacobian (its linear part), columns in state order (a new array)."""
        rows = matrix[self._rows]  # fancy indexing: a copy
        return rows if self._index is None else rows[:, self._index]

    # -- dynamics ---------------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia ``D(q)`` (CRBA), shape ``(n, n)``, kg m^2 (or kg for prismatic joints)."""
        matrix = np.array(self._pin.crba(self._model, self._data, self._q(q)))
        # CRBA fills the upper triangle (Pinocchio 4's Python binding fills both): mirror it, in model order
        # (indexing the triangle costs 1 us, np.triu 9 us)
        lower = self._lower_triangle
        matrix[lower] = matrix.T[lower]
        return matrix if self._index is None else matrix[np.ix_(self._index, self._index)]

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis matrix ``C(q, q')`` (Christoffel form: ``D' - 2 C`` skew), shape ``(n, n)``, kg m^2/s."""
        return self._matrix(self._pin.computeCoriolisMatrix(self._model, self._data, self._q(q), self._q(qd)))

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque ``g(q)``, shape ``(n,)``, N m."""
        return self._vector_out(self._pin.computeGeneralizedGravity(self._model, self._data, self._q(q)))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy ``-sum_i m_i gravity . c_i`` (zero at the world origin), J."""
        return float(self._pin.computePotentialEnergy(self._model, self._data, self._q(q)))

    def bias_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``C(q, q') q' + g(q)`` in one pass (Pinocchio's non-linear effects), shape ``(n,)``, N m."""
        return self._vector_out(self._pin.nonLinearEffects(self._model, self._data, self._q(q), self._q(qd)))

    # -- kinematics -------------------------------------------------------------------------------
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Task coordinates ``h``: the tip frame origin's world coordinates (all three, or the plane's), m.

        A pose task's ``h`` (shape (6,)) continues with ``phi = log(R_ref^T R(q))``, rad.
        """
        pin, model, data = self._pin, self._model, self._data
        pin.forwardKinematics(model, data, self._q(q))
        placement = pin.updateFramePlacement(model, data, self._frame)
        if not self._pose:
            return placement.translation[self._rows]
        return np.concatenate((placement.translation, self._phi(placement.rotation)))

    def skeleton(self, q: np.ndarray) -> np.ndarray:
        """The arm as points to draw: the world origin, each actuated joint's origin from the base on, the tip frame.

        The actuated joints are those of the reduced model, all on the chain to the tip frame, taken in the
        chain's order (base first, whatever the order of ``q``); a locked joint is no point of its own: the
        links between two actuated joints (or from the last one to the tip) are drawn as one straight segment.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint positions in state order, rad (m for a prismatic joint).

        Returns
        -------
        numpy.ndarray, shape (n + 2, 3)
            World coordinates, m: the URDF's world origin (where its root link is), the origins of the actuated
            joints, and the tip frame's origin (:meth:`forward_kinematics`'s position for a position task).
        """
        pin, model, data = self._pin, self._model, self._data
        pin.forwardKinematics(model, data, self._q(q))
        tip = pin.updateFramePlacement(model, data, self._frame).translation
        chain = [j for j in list(model.supports[int(model.frames[self._frame].parentJoint)]) if j > 0]
        points = [np.zeros(3), *(np.array(data.oMi[j].translation) for j in chain), np.array(tip)]
        return np.array(points, dtype=float)

    def _phi(self, rotation: np.ndarray) -> np.ndarray:
        """``phi = log(R_ref^T R)`` of a tip rotation ``R``, rad, shape (3,).

        Pinocchio's ``log3`` (0.3 us; scipy's, in :func:`edrm._rotations.log_so3`, takes 40 us): the two agree
        to 1e-14 up to 3 rad. ``J_r^-1`` is not Pinocchio's ``Jlog3``, which loses digits (5e-10, and its
        derivative 2e-4) for angles near 1e-3 rad, but :func:`edrm._rotations.right_jacobian_inverse`.
        """
        return np.asarray(self._pin.log3(self._reference_t @ rotation))

    def tip_rotation(self, q: np.ndarray) -> np.ndarray:
        """The tip frame's world rotation ``R(q)`` (its axes' world coordinates as columns), shape (3, 3)."""
        pin, model, data = self._pin, self._model, self._data
        pin.forwardKinematics(model, data, self._q(q))
        return np.array(pin.updateFramePlacement(model, data, self._frame).rotation)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J = d h / d q``, shape ``(m, n)``: task rows of the tip frame's linear Jacobian (world-aligned).

        For a pose task (m = 6) the orientation rows follow: ``J_r(phi)^-1 J_omega``, with ``J_omega`` the
        LOCAL frame Jacobian's angular rows (body angular velocity), in rad per rad.
        """
        pin, model, data = self._pin, self._model, self._data
        if not self._pose:
            jac = pin.computeFrameJacobian(model, data, self._q(q), self._frame, pin.LOCAL_WORLD_ALIGNED)
            return self._columns(jac)
        pin.computeJointJacobians(model, data, self._q(q))  # also the placements
        rotation = pin.updateFramePlacement(model, data, self._frame).rotation
        local = pin.getFrameJacobian(model, data, self._frame, pin.LOCAL)
        rows = np.empty_like(local)
        rows[:3] = rotation @ local[:3]  # the world-aligned linear rows
        rows[3:] = right_jacobian_inverse(self._phi(rotation)) @ local[3:]
        return rows if self._index is None else rows[:, self._index]

    def jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``J'(q, q')``, shape ``(m, n)``, m/(rad s) (orientation rows of a pose task: 1/s).

        Pinocchio's time variation of the LOCAL_WORLD_ALIGNED frame Jacobian, which is the time derivative of
        the world-aligned Jacobian used by :meth:`jacobian` (checked against finite differences in the tests).
        A pose task's orientation rows are ``d/dt (J_r(phi)^-1 J_omega) = (d/dt J_r^-1) J_omega + J_r^-1
        J_omega'``, with ``J_omega'`` the angular rows of the LOCAL frame Jacobian's time variation and
        ``phi' = J_r^-1 J_omega q'``.
        """
        pin, model, data = self._pin, self._model, self._data
        v = self._q(qd)
        pin.computeJointJacobiansTimeVariation(model, data, self._q(q), v)
        placement = pin.updateFramePlacement(model, data, self._frame)
        world = pin.getFrameJacobianTimeVariation(model, data, self._frame, pin.LOCAL_WORLD_ALIGNED)
        if not self._pose:
            return self._columns(world)
        angular = pin.getFrameJacobian(model, data, self._frame, pin.LOCAL)[3:]
        angular_dot = pin.getFrameJacobianTimeVariation(model, data, self._frame, pin.LOCAL)[3:]
        phi = self._phi(placement.rotation)
        inverse = right_jacobian_inverse(phi)
        phi_dot = inverse @ (angular @ v)
        rows = np.empty_like(world)
        rows[:3] = world[:3]
        rows[3:] = right_jacobian_inverse_rate(phi, phi_dot) @ angular + inverse @ angular_dot
        return rows if self._index is None else rows[:, self._index]

    def jacobian_dot_times_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``J'(q, q') q'``: the task acceleration at ``q'' = 0``, shape ``(m,)``.

        The tip origin's (classical) acceleration, m/s^2; for a pose task then ``phi''`` at ``q'' = 0``,
        ``(d/dt J_r^-1) omega_b + J_r^-1 alpha_b`` (rad/s^2), with ``omega_b`` and ``alpha_b`` the tip frame's
        body angular velocity and acceleration (the angular part of its LOCAL spatial acceleration).
        """
        pin, model, data = self._pin, self._model, self._data
        v = self._q(qd)
        pin.forwardKinematics(model, data, self._q(q), v, np.zeros_like(v))
        linear = pin.getFrameClassicalAcceleration(model, data, self._frame, pin.LOCAL_WORLD_ALIGNED).linear
        if not self._pose:
            return linear[self._rows]
        omega = pin.getFrameVelocity(model, data, self._frame, pin.LOCAL).angular
        alpha = pin.getFrameAcceleration(model, data, self._frame, pin.LOCAL).angular
        phi = self._phi(pin.updateFramePlacement(model, data, self._frame).rotation)
        inverse = right_jacobian_inverse(phi)
        phi_dot = inverse @ omega
        return np.concatenate((linear, right_jacobian_inverse_rate(phi, phi_dot) @ omega + inverse @ alpha))

    def singularity_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The Jacobian whose sigma_min / sigma_max the singularity stop watches, shape ``(m, n)``.

        ``J`` for the position and planar tasks. For a pose task, ``J`` with its three orientation rows times
        :attr:`max_reach` (m, the length of the stretched chain), so that every row is in m per joint unit
        and the ratio does not depend on the choice of units.
        """
        jac = self.jacobian(q)
        if self._pose:
            jac[3:] *= self._reach
        return jac

    # -- parameters -------------------------------------------------------------------------------
    def parameters(self) -> dict[str, float]:
        """The parameters by name: ``mass_<link>`` (kg), ``gravity`` (``|g|``, m/s^2), ``payload_mass`` (kg).

        Every moving link has its ``mass_<link>``, in model order, locked ones included. A moving link is a
        link on a movable joint with the links fixed to it merged in (its mass is theirs together). The
        payload is not part of its link's mass.
        """
        values = {f"mass_{link}": mass for link, mass in self._masses.items()}
        values["gravity"] = float(np.linalg.norm(self.gravity))
        values["payload_mass"] = self.payload_mass
        return values

    def parameter_groups(self) -> dict[str, tuple[str, ...]]:
        """``{"mass": every mass_<link> name}``."""
        return {"mass": tuple(f"mass_{link}" for link in self._masses)}

    def with_parameters(self, values: Mapping[str, float]) -> UrdfArm:
        """A copy with the named parameters (keys of :meth:`parameters`) set to ``values``, SI units.

        ``mass_<link>`` scales the link's whole spatial inertia (see ``link_masses``); ``gravity`` scales the
        gravity vector along its direction; ``payload_mass`` scales the payload's rotational inertia with its
        mass (the same body made denser or lighter; from 0, the payload is a point mass at ``payload_com``).

        Raises
        ------
        ConfigError
            For an unknown name (the message lists the allowed ones), a mass <= 0 (a link's) or < 0 (the
            payload's), a negative gravity, or a gravity > 0 for an arm whose gravity vector is zero.
        """
        allowed = self.parameters()
        masses = dict(self.link_masses)
        gravity = self.gravity
        payload_mass, payload_inertia = self.payload_mass, self.payload_inertia
        for name, value in values.items():
            if name not in allowed:
                raise ConfigError(f"{name}: not a parameter of {self._name}; parameters: {', '.join(allowed)}")
            if name == "gravity":
                size = require_non_negative(name, value)
                norm = float(np.linalg.norm(self.gravity))
                if norm == 0.0 and size > 0.0:
                    raise ConfigError(f"gravity: {value!r} has no direction: the arm's gravity vector is zero")
                factor = size / norm if norm > 0.0 else 0.0
                gravity = (gravity[0] * factor, gravity[1] * factor, gravity[2] * factor)
            elif name == "payload_mass":
                payload_mass = require_non_negative(name, value)
                factor = payload_mass / self.payload_mass if self.payload_mass > 0.0 else 0.0
                payload_inertia = tuple(float(v) * factor for v in self.payload_inertia)
            else:
                masses[name.removeprefix("mass_")] = require_positive(name, value)
        link_masses = tuple((link, masses[link]) for link in self._links if link in masses)
        return dataclasses.replace(
            self,
            link_masses=link_masses,
            gravity=gravity,
            payload_mass=payload_mass,
            payload_inertia=payload_inertia,
        )

    def without_payload(self) -> UrdfArm:
        """The arm without its payload (mass, centre of mass and inertia 0: equal to the arm built without one)."""
        if self.payload_mass == 0.0 and not any(self.payload_com):
            return self
        return dataclasses.replace(self, payload_mass=0.0, payload_com=(0.0, 0.0, 0.0), payload_inertia=(0.0,) * 6)

    # -- inverse kinematics and workspace -----------------------------------------------------------
    def inverse_kinematics(self, h: np.ndarray, *, q_guess: np.ndarray | None = None) -> np.ndarray:
        """Joint positions ``q`` with ``forward_kinematics(q) == h``, found numerically.

        With ``q_guess``, Newton's method on the task coordinates from it comes first, and its result is taken
        when it plainly is the solution of the guess's basin (converged as below, no joint moved more than
        0.5 rad or m, a regular Jacobian): the quick case of a guess near a solution, as when following a path.
        Otherwise: damped least squares (Levenberg-Marquardt) from ``q_guess``, or else from the middle of each actuated
        joint's limits (0 for a joint without limits). A revolute joint's result is then taken within pi of
        its start (of the solution's 2 pi copies, the one nearest the guess), and Newton's method on the task
        coordinates polishes it until its step is below 1e-12 rad and the residual below 1e-13 (m, and rad for
        a pose task's orientation; at most 30 steps): a converged solution does not depend on the solver's
        tolerances, nor on the guess within one basin. If that start does not converge, 8 more fixed starts
        are tried (seeded, uniform in the middle of the limits +/- half their range, at most +/- pi for a
        revolute joint; +/- pi, or +/- 1 m, without limits). The result is not clipped to the joint limits
        (edrm's dynamics ignore them).

        For a pose task the damped phase measures the orientation error as the rotation vector from the tip
        rotation to the target one (``log(R(q)^T R_ref exp([phi]))``, continuous wherever ``phi(q)`` is cut at
        pi); Newton then solves for the coordinates themselves, so a target with ``|phi| >= pi`` (outside the
        coordinate's range) is not reached.

        Parameters
        ----------
        h : array_like, shape (m,)
            Task-space point: m, and for a pose task ``(p, phi)`` in m and rad.
        q_guess : array_like, shape (n,), optional
            First start, rad (m for a prismatic joint).

        Returns
        -------
        numpy.ndarray, shape (n,)

        Raises
        ------
        WorkspaceError
            If no start reaches ``h`` within 1e-9 (the norm of the task residual: m, and rad for a pose task's
            orientation), or the Jacobian is singular at the solution found (for a pose task, the Jacobian of
            :meth:`singularity_jacobian`).
        ConfigError
            If ``h`` or ``q_guess`` has the wrong shape or is not finite.
        """
        target = np.array(h, dtype=float).reshape(-1)
        if target.shape != (self.n_task,) or not np.all(np.isfinite(target)):
            units = "m, then rad" if self._pose else "m"
            raise ConfigError(f"h: {h!r} is not allowed; {self.n_task} finite coordinates ({units}) are required")
        centre, half_width = self._start_ranges()
        if q_guess is None:
            first = centre
        else:
            first = np.array(q_guess, dtype=float).reshape(-1)
            if first.shape != (self.n_joints,) or not np.all(np.isfinite(first)):
                raise ConfigError(
                    f"q_guess: {q_guess!r} is not allowed; {self.n_joints} finite joint positions are required"
                )
        if q_guess is not None:  # a guess near a solution (following a path, say): Newton alone reaches it
            q = self._newton_near(target, first)
            if q is not None:
                return q
        rng = np.random.default_rng(20_240_601)  # fixed: the same restarts every call
        starts = [first] + [centre + half_width * rng.uniform(-1.0, 1.0, self.n_joints) for _ in range(_IK_RESTARTS)]
        best: tuple[float, np.ndarray] | None = None
        singular = False
        for start in starts:
            q, residual = self._solve(target, start)
            if residual <= _IK_ACCEPT:
                values = np.linalg.svd(self.singularity_jacobian(q), compute_uv=False)
                if values[-1] > _IK_SINGULAR * values[0]:
                    return q
                singular = True
            if best is None or residual < best[0]:
                best = (residual, q)
        assert best is not None
        point = "(" + ", ".join(f"{value:.6g}" for value in target[:3]) + ") m"
        if self._pose:
            point += ", phi = (" + ", ".join(f"{value:.6g}" for value in target[3:]) + ") rad"
        if singular:
            raise WorkspaceError(
                f"h = {point} is reached by tip frame {self.tip_frame!r} of {self._name} only where the Jacobian is "
                "singular (the edge of the workspace, or a point on a joint axis): edrm needs an invertible Jacobian"
            )
        if not self._pose:
            raise WorkspaceError(
                f"h = {point} is not reachable by tip frame {self.tip_frame!r} of {self._name}: the closest tip "
                f"position inverse kinematics found is {best[0]:.3g} m away; {self.describe_workspace(target)}"
            )
        angle = float(np.linalg.norm(target[3:]))
        cut = (
            f"; |phi| = {angle:.6g} rad is not below pi, where the orientation coordinate is cut: choose "
            "task.reference_orientation nearer the target orientation"
            if angle >= math.pi - 1e-9
            else ""
        )
        raise WorkspaceError(
            f"h = {point} is not reachable by tip frame {self.tip_frame!r} of {self._name}: the smallest task "
            f"residual inverse kinematics found is {best[0]:.3g} (m and rad){cut}; {self.describe_workspace(target)}"
        )

    def start_guess(self) -> np.ndarray:
        """The first start of :meth:`inverse_kinematics` without ``q_guess``, shape (n,), rad (or m).

        The middle of each actuated joint's limits from the file, 0 for a joint without limits.
        """
        return self._start_ranges()[0]

    def _start_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre and half width of each actuated joint's range for starting guesses (rad or m)."""
        lower, upper = self._lower, self._upper
        limited = np.isfinite(lower) & np.isfinite(upper) & (lower < upper)
        centre = np.where(limited, 0.5 * (lower + upper), 0.0)
        half = np.where(limited, 0.5 * (upper - lower), math.pi)
        # a revolute joint never needs more than a turn; an unlimited prismatic one gets +/- 1 m
        half = np.where(self._revolute, np.minimum(half, math.pi), half)
        half = np.where(self._prismatic & ~limited, 1.0, half)
        return np.where(np.isfinite(centre), centre, 0.0), half

    def _solve(self, target: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, float]:
        """One damped least-squares solve from ``start``, then Newton: ``(q, |h - phi(q)|)``."""
        if self._pose:  # the damped phase's residual: position, and rotation vector to the target rotation
            goal = self._reference_t.T @ self._pin.exp3(target[3:])

            def error_of(q: np.ndarray) -> np.ndarray:
                return self._pose_error(target[:3], goal, q)

            def jacobian_of(q: np.ndarray, error: np.ndarray) -> np.ndarray:
                return self._pose_error_jacobian(q, error)

        else:

            def error_of(q: np.ndarray) -> np.ndarray:
                return target - self.forward_kinematics(q)

            def jacobian_of(q: np.ndarray, error: np.ndarray) -> np.ndarray:
                return self.jacobian(q)

        q = start.copy()
        error = error_of(q)
        residual = float(np.linalg.norm(error))
        damping = 1e-3
        for _ in range(_IK_ITERATIONS):
            if residual < 1e-10:
                break
            jac = jacobian_of(q, error)
            normal, gradient = jac.T @ jac, jac.T @ error
            scale = max(float(np.trace(normal)) / self.n_joints, 1e-12)  # m^2: damping relative to J's size
            while True:
                step = np.linalg.solve(normal + damping * scale * np.eye(self.n_joints), gradient)
                trial = q + step
                trial_error = error_of(trial)
                trial_residual = float(np.linalg.norm(trial_error))
                if trial_residual < residual:
                    break
                damping *= 10.0
                if damping > 1e12:  # no descent at all: a local minimum of the residual
                    return q, self._task_residual(target, q, residual)
            stalled = residual - trial_residual <= 1e-12 * residual
            q, error, residual = trial, trial_error, trial_residual
            damping = max(damping * 0.1, 1e-12)
            if stalled:  # converging to a point at a positive distance: the closest the arm gets
                break
        residual = self._task_residual(target, q, residual)
        if not residual < _IK_NEWTON:  # not near a solution (the closest point of an unreachable target, say)
            return q, residual if math.isfinite(residual) else math.inf
        damped = (q, residual)
        # the solution's 2 pi copy nearest the start, for each revolute joint
        q = np.where(self._revolute, start + np.remainder(q - start + math.pi, 2.0 * math.pi) - math.pi, q)
        for _ in range(_IK_POLISH):
            error = target - self.forward_kinematics(q)
            try:
                step = np.linalg.solve(self.jacobian(q), error)
            except np.linalg.LinAlgError:
                break
            q = q + step
            if float(np.linalg.norm(step)) < _IK_STEP and float(np.linalg.norm(error)) < _IK_RESIDUAL:
                break
        residual = float(np.linalg.norm(target - self.forward_kinematics(q)))
        # Newton diverges where J is (nearly) singular at the solution: keep the damped result then
        return (q, residual) if residual <= damped[1] else damped

    def _newton_near(self, target: np.ndarray, start: np.ndarray) -> np.ndarray | None:
        """Newton's method on the task coordinates from ``start``: the solution, or None unless it is plainly one.

        Plainly: converged as the polishing phase of :meth:`inverse_kinematics` converges (step below
        ``_IK_STEP``, residual below ``_IK_RESIDUAL``), no joint more than ``_IK_NEAR`` from ``start`` (the
        solution of ``start``'s basin), and a regular Jacobian there. Anything else goes the long way.
        """
        q = start.copy()
        for _ in range(_IK_POLISH):
            error = target - self.forward_kinematics(q)
            try:
                step = np.linalg.solve(self.jacobian(q), error)
            except np.linalg.LinAlgError:
                return None
            q = q + step
            if not (np.all(np.isfinite(q)) and float(np.max(np.abs(q - start))) <= _IK_NEAR):
                return None
            if float(np.linalg.norm(step)) < _IK_STEP and float(np.linalg.norm(error)) < _IK_RESIDUAL:
                values = np.linalg.svd(self.singularity_jacobian(q), compute_uv=False)
                return q if values[-1] > _IK_SINGULAR * values[0] else None
        return None

    def _task_residual(self, target: np.ndarray, q: np.ndarray, residual: float) -> float:
        """``|h - phi(q)|``: ``residual`` itself unless the damped phase measured another one (a pose task)."""
        return float(np.linalg.norm(target - self.forward_kinematics(q))) if self._pose else residual

    def _pose_error(self, position: np.ndarray, goal: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``(p_goal - p(q), log(R(q)^T R_goal))``, m and rad, shape (6,)."""
        pin, model, data = self._pin, self._model, self._data
        pin.forwardKinematics(model, data, self._q(q))
        placement = pin.updateFramePlacement(model, data, self._frame)
        return np.concatenate((position - placement.translation, pin.log3(placement.rotation.T @ goal)))

    def _pose_error_jacobian(self, q: np.ndarray, error: np.ndarray) -> np.ndarray:
        """``-d (pose error) / d q`` at ``q`` (whose error is ``error``), shape (6, n).

        ``R_goal = R exp([e])`` moved by a body rotation ``delta`` gives ``e - J_l(e)^-1 delta`` to first
        order, and ``J_l(e)^-1 = J_r(-e)^-1``.
        """
        pin, model, data = self._pin, self._model, self._data
        pin.computeJointJacobians(model, data, self._q(q))
        rotation = pin.updateFramePlacement(model, data, self._frame).rotation
        local = pin.getFrameJacobian(model, data, self._frame, pin.LOCAL)
        rows = np.empty_like(local)
        rows[:3] = rotation @ local[:3]
        rows[3:] = right_jacobian_inverse(-error[3:]) @ local[3:]
        return rows if self._index is None else rows[:, self._index]

    @property
    def max_reach(self) -> float:
        """An upper bound of the tip frame origin's distance from the first actuated joint's origin, m.

        The sum of the distances between consecutive joint origins along the chain (locked joints folded in),
        plus the tip frame's offset and the largest extension of each prismatic joint: what a fully stretched
        chain would reach. It is reached only if all these offsets can line up; it is a bound, not a sample.
        """
        model = self._model
        frame = model.frames[self._frame]
        chain = [j for j in list(model.supports[int(frame.parentJoint)]) if j > 0]
        reach = float(np.linalg.norm(frame.placement.translation))
        reach += sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[1:])
        for j in chain:
            if model.joints[j].shortname() in _PRISMATIC_TYPES:
                index = model.joints[j].idx_q
                reach += max(abs(float(model.lowerPositionLimit[index])), abs(float(model.upperPositionLimit[index])))
        return reach

    def describe_workspace(self, point: np.ndarray | None = None) -> str:
        """The workspace in words, for messages; with ``point`` (task coordinates, m) the limit it violates.

        The outer limit is :attr:`max_reach` about the first actuated joint's origin. A ``point`` within it is
        compared with an inner limit: the smallest distance of the tip from the first joint's axis (from its
        origin, for a prismatic first joint) over :data:`_INNER_SAMPLES` sampled joint positions (seeded, within
        the limits): a point closer than that lies in the hole about that axis (the UR5's shoulder offset keeps
        its tool out of a cylinder about the base axis).
        """
        start = self._chain_start()
        outer = (
            f"tip frame {self.tip_frame!r} of {self._name} stays within {self.max_reach:.4g} m of the origin of joint "
            f"{start!r} (the length of the stretched chain, an upper bound)"
        )
        searched = f"inverse kinematics (damped least squares from {1 + _IK_RESTARTS} starts)"
        inner = None if point is None or self.task == "planar" else self._inner_limit(np.asarray(point, dtype=float))
        if inner is None:
            return f"{outer}, and {searched} found no joint positions that reach the point"
        distance, closest, what = inner
        return (
            f"the point is {distance:.4g} m from {what} of joint {start!r}, inside the workspace's inner limit: in "
            f"{_INNER_SAMPLES} sampled joint positions tip frame {self.tip_frame!r} of {self._name} came no closer "
            f"than {closest:.4g} m to that {what.removeprefix('the ')} (the outer limit: {self.max_reach:.4g} m from "
            f"the joint's origin, the stretched chain); {searched} found no joint positions that reach the point"
        )

    def _inner_limit(self, point: np.ndarray) -> tuple[float, float, str] | None:
        """``(distance of point, smallest sampled distance of the tip, "the axis" or "the origin")`` or None.

        None where the point is beyond the outer limit or not closer to the first joint's axis (or origin)
        than every sampled tip position: then the inner limit is not what it violates.
        """
        pin, model, data = self._pin, self._model, self._data
        chain = [j for j in list(model.supports[int(model.frames[self._frame].parentJoint)]) if j > 0]
        if not chain:
            return None
        first = chain[0]
        pin.computeJointJacobians(model, data, pin.neutral(model))
        origin = np.array(data.oMi[first].translation)
        position = point[:3]
        if float(np.linalg.norm(position - origin)) > self.max_reach:
            return None
        revolute = model.joints[first].shortname() in _REVOLUTE_TYPES
        jacobian = pin.getJointJacobian(model, data, first, pin.LOCAL_WORLD_ALIGNED)
        axis = np.array(jacobian[3:, model.joints[first].idx_v])  # the joint's world axis (a unit vector)

        def distance(p: np.ndarray) -> float:
            offset = p - origin
            return float(np.linalg.norm(offset - (offset @ axis) * axis if revolute else offset))

        centre, half = self._start_ranges()
        rng = np.random.default_rng(_INNER_SEED)
        closest = min(
            distance(self._tip_position(centre + half * rng.uniform(-1.0, 1.0, self.n_joints)))
            for _ in range(_INNER_SAMPLES)
        )
        here = distance(position)
        return (here, closest, "the axis" if revolute else "the origin") if here < closest else None

    def _tip_position(self, q: np.ndarray) -> np.ndarray:
        pin, model, data = self._pin, self._model, self._data
        pin.forwardKinematics(model, data, self._q(q))
        return np.array(pin.updateFramePlacement(model, data, self._frame).translation)

    def _chain_start(self) -> str:
        model = self._model
        chain = [j for j in list(model.supports[int(model.frames[self._frame].parentJoint)]) if j > 0]
        return str(model.names[chain[0]]) if chain else "universe"
