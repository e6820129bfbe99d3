"""A starter scenario for any serial arm of a URDF file (``edrm scenario new``): :func:`new_scenario`.

Every choice is a documented rule (docs/howto/urdf-arms.md, "A new robot in one command"):

* tip frame: ``tip_frame``, else the robot's tool frame (``edrm scenario robots``), else the end of the URDF's
  serial chain (:meth:`edrm.models._urdf.UrdfTree.serial_tip`);
* task: ``pose`` (6 axes) for a chain of exactly six joints, ``position`` (3 axes) otherwise;
* actuated joints: as many as the task has axes (edrm needs a non-redundant arm); ``joints``, else of the
  joints between the root and the tip, the set with the largest median smallest singular value of the
  task Jacobian over 64 random joint positions (:func:`edrm.models._urdf.well_conditioned_joints`: its
  slowest direction moves fastest, a base-heavy choice that avoids sets singular everywhere, such as a
  spherical shoulder alone);
* every other movable joint locked at ``locked``'s value, else the middle of its limits (0 without limits);
* path: a horizontal circle (normal +z) at pi rad/s, of radius 10 % of the stretched chain, halved until it
  fits, about the tip position of a sampled joint position (the best-conditioned ones first, those with the tip
  above the root before those below); every point of the circle reached by inverse
  kinematics with ``sigma_min / sigma_max`` of the Jacobian above :data:`MANIPULABILITY_MARGIN` and every
  joint at least :data:`_LIMIT_MARGIN` of its range from its limits; a pose task keeps the tip's
  orientation there fixed;
* motors, control, uncertainty: the ``ur5`` preset's (:func:`edrm.scenarios.ur5`): a 101:1 harmonic drive
  and a frameless motor on every joint, the paper's gains on every axis, 30 % uncertainty.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Literal

import numpy as np

from edrm.config import Scenario
from edrm.errors import ConfigError, EdrmError, WorkspaceError
from edrm.models._robots import ROBOTS, default_tip_frame, robot_urdf
from edrm.models._urdf import (
    UrdfArm,
    UrdfTree,
    lock_position,
    read_urdf_tree,
    sampling_ranges,
    well_conditioned_joints,
)

__all__ = ["MANIPULABILITY_MARGIN", "check_scenario", "new_scenario", "starter_toml"]

#: Smallest ``sigma_min / sigma_max`` of the task Jacobian along the path (50 x the singularity stop's 1e-3; a pose
#: task's orientation rows are scaled by the stretched chain's length, which makes its ratios smaller: the
#: Kinova's best sampled pose ratio is about 0.09, the UR5's position-task preset stays above 0.3).
MANIPULABILITY_MARGIN = 0.05
_LIMIT_MARGIN = 0.1  # share of a joint's range that the path keeps from each limit
_CENTRE_SAMPLES = 400  # random joint positions whose tip positions are tried as the circle's centre
_CANDIDATES = 25  # the best-conditioned of them that are tried
_PATH_POINTS = 72  # points of the circle checked by inverse kinematics (every 5 degrees)
_MAX_JOINT_STEP = 0.3  # rad (or m): a larger jump between neighbouring points is another branch, not the path
_RADIUS_HALVINGS = 3  # the circle's radius is tried at 10 %, 5 %, 2.5 % and 1.25 % of the stretched chain
_TASK_SIZES = {"position": 3, "pose": 6}
_SEED = 20_261_221  # fixed: the same scenario every time for the same arguments


def _source(robot: str | None, urdf: str | None) -> tuple[str, str, str]:
    """``(path, key, label)`` of the URDF file given by ``robot`` or ``urdf``."""
    if (robot is None) == (urdf is None):
        raise ConfigError(
            f"robot, urdf (--robot, --urdf): give exactly one, got robot = {robot!r}, urdf = {urdf!r}; "
            f"robots: {', '.join(ROBOTS)}"
        )
    if robot is not None:
        if robot not in ROBOTS:
            raise ConfigError(
                f"robot (--robot): {robot!r} is not a robot shipped by example-robot-data; robots: "
                f"{', '.join(ROBOTS)} (edrm scenario robots lists them)"
            )
        return robot_urdf(robot), "arm.robot", robot
    assert urdf is not None
    path = os.path.abspath(os.path.expanduser(urdf))
    if not os.path.isfile(path):
        raise ConfigError(f"urdf (--urdf): {urdf!r} is not allowed: no such file; the path of a URDF file is required")
    return path, "arm.urdf", os.path.basename(path)


def _tip(tree: UrdfTree, robot: str | None, tip_frame: str | None, label: str) -> str:
    names = {name for name, _, _ in tree.frames}
    if tip_frame is not None:
        if tip_frame not in names:
            raise ConfigError(
                f"tip_frame (--tip): {tip_frame!r} is not a frame of {label}; frames: {tree.frame_names()}"
            )
        return tip_frame
    if robot is not None:
        return default_tip_frame(robot)
    tip = tree.serial_tip()
    if tip is None:
        raise ConfigError(
            f"tip_frame (--tip): {label} has no serial chain from its root (it branches at the root or has no movable "
            f"joint): name the controlled frame; frames: {tree.frame_names()}"
        )
    return tip


def _arm_limits(arm: UrdfArm) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = arm.joint_limits
    return np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)


def _singular_values(arm: UrdfArm, q: np.ndarray) -> np.ndarray:
    values: np.ndarray = np.linalg.svd(arm.singularity_jacobian(q), compute_uv=False)
    return values


@dataclasses.dataclass(frozen=True)
class _Circle:
    center: np.ndarray  # m, shape (3,)
    radius: float  # m
    q_start: np.ndarray  # the joint positions at the start (phase 0), rad
    rotation: np.ndarray | None  # the fixed tip orientation of a pose task, 3 x 3
    smallest_ratio: float  # the smallest sigma_min / sigma_max along the circle


def _follow(
    arm: UrdfArm, points: np.ndarray, q_guess: np.ndarray, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """Inverse kinematics along ``points`` (shape (k, m)) from ``q_guess``: ``(q at the first point, worst ratio)``.

    None if a point is not reached, a joint leaves ``[low, high]``, a step jumps (another branch), the ratio
    drops below the margin, or the closed circle does not come back to the first point's joint positions.
    """
    q = q_guess
    first: np.ndarray | None = None
    worst = math.inf
    for index, point in enumerate(points):
        try:
            solution = arm.inverse_kinematics(point, q_guess=q)
        except WorkspaceError:
            return None
        if first is not None and float(np.max(np.abs(solution - q))) > _MAX_JOINT_STEP:
            return None
        if np.any(solution < low) or np.any(solution > high):
            return None
        values = _singular_values(arm, solution)
        worst = min(worst, float(values[-1] / values[0]))
        if worst < MANIPULABILITY_MARGIN:
            return None
        q = solution
        if index == 0:
            first = solution
    assert first is not None
    # back at the start after a full turn: the same joint positions, not another of their solutions
    closing = arm.inverse_kinematics(points[0], q_guess=q)
    if float(np.max(np.abs(closing - first))) > 1e-6:
        return None
    return first, worst


def _circle_points(center: np.ndarray, radius: float, rotation_vector: np.ndarray | None) -> np.ndarray:
    """The circle's task points, phase 0 first (world x from the centre, counter-clockwise about +z)."""
    angles = np.linspace(0.0, 2.0 * math.pi, _PATH_POINTS, endpoint=False)
    positions = center + radius * np.stack((np.cos(angles), np.sin(angles), np.zeros_like(angles)), axis=1)
    if rotation_vector is None:
        return positions
    return np.concatenate((positions, np.tile(rotation_vector, (len(angles), 1))), axis=1)


def _find_circle(arm: UrdfArm) -> _Circle:
    """A horizontal circle the arm follows away from singularities and joint limits (see the module)."""
    rng = np.random.default_rng(_SEED + 1)
    lower, upper = _arm_limits(arm)
    low, high = sampling_ranges(lower, upper, 2.0 * _LIMIT_MARGIN)  # the centres: well inside the limits
    path_low, path_high = sampling_ranges(lower, upper, _LIMIT_MARGIN)  # the path: inside the margin
    samples = rng.uniform(low, high, size=(_CENTRE_SAMPLES, arm.n_joints))
    ratios = []
    for q in samples:
        values = _singular_values(arm, q)
        # a centre below the root (under a table-mounted arm's base) only when no sample has its tip above
        above = arm.forward_kinematics(q)[2] >= 0.0
        ratios.append(float(values[-1] / values[0]) + (1.0 if above else 0.0))
    order = np.argsort(ratios)[::-1][:_CANDIDATES]
    first_radius = 0.1 * arm.max_reach
    for halving in range(_RADIUS_HALVINGS + 1):
        radius = float(f"{first_radius / 2.0**halving:.2g}")  # two digits: a number a reader can change
        for index in order:
            q_centre = samples[index]
            pose_arm, rotation = arm, None
            if arm.n_task == 6:  # the tip keeps its orientation at the centre's joint positions: phi = 0 along it
                rotation = arm.tip_rotation(q_centre)
                pose_arm = dataclasses.replace(arm, reference_orientation=tuple(rotation.reshape(-1)))
            center = np.round(pose_arm.forward_kinematics(q_centre)[:3], 3)
            points = _circle_points(center, radius, None if rotation is None else np.zeros(3))
            found = _follow(pose_arm, points, q_centre, path_low, path_high)
            if found is not None:
                return _Circle(center=center, radius=radius, q_start=found[0], rotation=rotation,
                               smallest_ratio=found[1])  # fmt: skip
    raise ConfigError(
        f"path: no horizontal circle of radius {first_radius / 2.0**_RADIUS_HALVINGS:.2g} m or more found for tip "
        f"frame {arm.tip_frame!r} (about the tip positions of {len(order)} sampled joint positions) that stays "
        f"{MANIPULABILITY_MARGIN:g} in sigma_min / sigma_max from singularities and {_LIMIT_MARGIN:.0%} of each "
        "range from the joint limits: choose other joints (--joints), another tip frame (--tip) or task (--task)"
    )


def new_scenario(
    *,
    robot: str | None = None,
    urdf: str | None = None,
    tip_frame: str | None = None,
    task: str | None = None,
    joints: list[str] | tuple[str, ...] | None = None,
    locked: dict[str, float] | None = None,
    name: str | None = None,
) -> Scenario:
    """A starter scenario for the serial arm of a URDF file: joints, tip, a reachable circle, the ur5's drives.

    The rules of every choice are in the module docstring and docs/howto/urdf-arms.md; the scenario's
    ``description`` states the choices made. It needs ``pip install "edrm[urdf]"``.

    Parameters
    ----------
    robot : str, optional
        A robot of example-robot-data (``edrm scenario robots``); give ``robot`` or ``urdf``.
    urdf : str, optional
        A URDF file (written into the scenario as an absolute path).
    tip_frame : str, optional
        The controlled frame; default: the robot's tool frame, else the end of the URDF's serial chain.
    task : {"position", "pose"}, optional
        The task: 3 axes (the tip position, m) or 6 (position and orientation, m and rad). Default: pose for
        a chain of exactly six joints from the root to the tip, position otherwise.
    joints : sequence of str, optional
        The actuated joints, as many as the task has axes (3 or 6); default: chosen (see the module).
    locked : dict of str to float, optional
        Positions of joints that are not actuated, rad (or m); default for each: the middle of its limits, 0
        for a joint without limits.
    name : str, optional
        The scenario's name; default: the robot's name or the file's stem, then ``-position`` or ``-pose``.

    Returns
    -------
    Scenario
        A URDF arm with its task, a horizontal circle at pi rad/s whose every point is reached away from
        singularities and joint limits, the ``ur5`` preset's motors, gains and 30 % uncertainty; 10 s at 1 kHz.

    Raises
    ------
    ConfigError
        For an unknown robot, a missing or unreadable file, an unknown tip frame or joint, a chain with fewer
        joints than the task has axes, a locked position outside its limits, or when no circle is found.
    """
    from edrm.scenarios import UR5_MOTORS, horizontal_circle_preset

    path, key, label = _source(robot, urdf)
    tree = read_urdf_tree(path, key)
    tip = _tip(tree, robot, tip_frame, label)
    chain = tree.chain(tip)
    if task is None:
        task = "pose" if len(chain) == 6 else "position"
    if task not in ("position", "pose"):
        raise ConfigError(f"task (--task): {task!r} is not allowed; use 'position' or 'pose'")
    task_kind: Literal["position", "pose"] = "pose" if task == "pose" else "position"
    size = _TASK_SIZES[task]
    if len(chain) < size:
        raise ConfigError(
            f"urdf: {label} has {len(chain)} movable joints between its root and tip frame {tip!r} "
            f"({', '.join(chain) or 'none'}), too few for task {task!r} ({size} axes): edrm needs as many actuated "
            "joints as task axes" + ("; try --task position" if task == "pose" and len(chain) >= 3 else "")
        )
    given = dict(locked or {})
    for joint in given:
        if joint not in tree.joints:
            raise ConfigError(
                f"locked (--lock): {joint!r} is not a movable joint of {label}; movable joints: "
                f"{', '.join(tree.joints)}"
            )
    limits = dict(zip(tree.joints, zip(tree.lower, tree.upper, strict=True), strict=True))
    for joint, value in given.items():
        lower, upper = limits[joint]
        if not lower <= value <= upper:
            raise ConfigError(
                f"locked (--lock): {joint} = {value!r} is outside the joint's limits [{lower:.6g}, {upper:.6g}] "
                f"in {label}"
            )
    if joints is not None:
        wrong = [joint for joint in joints if joint not in chain or joint in given]
        if wrong or len(set(joints)) != len(joints) or len(joints) != size:
            raise ConfigError(
                f"joints (--joints): {', '.join(joints)} is not allowed; {size} different joints for task {task!r} "
                f"({size} axes), none of them locked, from those between the root and tip frame {tip!r}: "
                f"{', '.join(chain)}" + (f" ({', '.join(wrong)} is not one of them or is locked)" if wrong else "")
            )
    locks = {joint: given.get(joint, lock_position(*limits[joint])) for joint in tree.joints}
    if joints is None:
        free = tuple(joint for joint in chain if joint not in given)
        if len(free) < size:
            raise ConfigError(
                f"locked (--lock): {len(chain) - len(free)} of the {len(chain)} joints between the root and tip frame "
                f"{tip!r} are locked, which leaves {len(free)}, too few for task {task!r} ({size} axes)"
            )
        actuated = well_conditioned_joints(path, tip, free, locks, task_kind, label=label, key=key)
    else:
        actuated = tuple(joints)
    locks = {joint: value for joint, value in locks.items() if joint not in actuated}
    arm = UrdfArm(urdf=path, tip_frame=tip, joints=actuated, locked=tuple(locks.items()), task=task_kind, label=label,
                  key=key)  # fmt: skip
    circle = _find_circle(arm)

    source = {"robot": robot} if robot is not None else {"urdf": path}
    stem = robot if robot is not None else label.rsplit(".", 1)[0]
    description = (
        f"Starter scenario (edrm scenario new) for {label}: tip frame {tip!r}, {task} task, actuated joints "
        f"{', '.join(actuated)}" + (f", the others locked ({_plain_locks(locks)})" if locks else "")
        + f"; a horizontal circle of radius {circle.radius:g} m about {_point(circle.center)} m at pi rad/s, "
        f"sigma_min / sigma_max >= {circle.smallest_ratio:.2f} along it; the ur5 preset's drives (101:1), gains "
        "and 30 % uncertainty."
    )  # fmt: skip
    orientation = None
    if circle.rotation is not None:
        orientation = {"start": [[float(v) for v in row] for row in circle.rotation], "rate": 0.0}
    return horizontal_circle_preset(
        name if name is not None else f"{stem}-{task}",
        description=description,
        arm={**source, "tip_frame": tip, "joints": list(actuated), "locked": locks},
        motors=UR5_MOTORS,
        center=[float(v) for v in circle.center],
        radius=circle.radius,
        q_guess=[round(float(v), 4) for v in circle.q_start],
        task={"kind": task},
        orientation=orientation,
    )


def _plain_locks(locks: dict[str, float]) -> str:
    return ", ".join(f"{joint} = {value:.4g}" for joint, value in locks.items())


def _point(point: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.3g}" for v in point) + ")"


def check_scenario(scenario: Scenario, *, duration: float = 0.2) -> float:
    """Build ``scenario`` and simulate its first ``duration`` s (the readable loop: nothing to compile).

    Returns
    -------
    float
        The largest task-space position error against the reference model in that run, m.

    Raises
    ------
    EdrmError
        If the scenario does not build or the run stops early (diverges, meets a singularity).
    """
    from edrm.simulation import simulate_closed_loop

    short = scenario.with_({"simulation.duration": duration})
    built = short.build()
    result = simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, name=built.name, engine="readable",
    )  # fmt: skip
    error = float(result.metrics().max_task_error_m)
    if not math.isfinite(error):
        raise EdrmError(f"the {duration:g} s check run of {scenario.name!r} gave a task error that is not finite")
    return error


def starter_toml(scenario: Scenario) -> str:
    """The scenario as TOML, after comments that state where its choices come from."""
    header = [
        f"# {scenario.name}: written by edrm scenario new (docs/howto/urdf-arms.md states each rule).",
        "# arm: the tip frame given, else the robot's tool frame, else the end of the URDF's serial chain; the",
        "#   actuated joints (as many as the task has axes) given, else the chain's set with the largest median",
        "#   smallest singular value of the task Jacobian; every other joint locked at the middle of its limits.",
        "# path: a horizontal circle every point of which inverse kinematics reaches with sigma_min / sigma_max",
        f"#   >= {MANIPULABILITY_MARGIN:g} and each joint {_LIMIT_MARGIN:.0%} of its range from its limits.",
        "# motors: the ur5 preset's drive on every joint (edrm.scenarios.ur5, docs/howto/urdf-arms.md): a 101:1",
        "#   harmonic drive (r = 1/101) and a frameless motor, Km = Kb = 0.13 N m/A, R = 0.5 ohm, Jm = 4e-5 kg m^2.",
        "#   Replace them with your arm's drives. controller, nominal, uncertainty: the ur5 preset's too.",
        "",
    ]
    return "\n".join(header) + scenario.to_toml()
