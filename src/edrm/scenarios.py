"""Preset scenarios, registered by name in :data:`PRESET_FACTORIES` (docs/howto/urdf-arms.md states every choice).

``paper()`` is the seed paper's simulation (section 4) with the choices of docs/design.md section 4
for what the paper leaves open: nominal = 0.7 x true for m1, m2, B, R, Jm, Km, Kb; start at
rest on the path's first point with q2 > 0; 10 s at 1 kHz, zero-order hold, no voltage limit.
``paper_24v()`` limits its drives to +/-24 V; ``paper_urdf()`` is the same experiment through the general URDF
path; ``ur5_position()`` and ``z1_position()`` are real arms of ``example-robot-data`` (they need
``pip install "edrm[urdf]"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from edrm.config import Scenario
from edrm.models._robots import paper_two_link_urdf as paper_urdf_file

#: The paper's corrective gains for p = 1 (eq. 32 with alpha_1 = 0, a0 = 8000, a1 = 80).
_PAPER_MU = [236.465, 5.6916, 0.0245]


def _preset(data: dict[str, Any], name: str) -> Scenario:
    from edrm.config._errors import validate_scenario_data

    return validate_scenario_data({"name": name, **data}, source=f"preset {name}")


def paper() -> Scenario:
    """The paper's two-link arm tracking the circle (40) with 30 % parameter errors."""
    return Scenario(
        name="paper",
        description=(
            "Two-link planar arm driven by geared PMDC motors tracking the circle of eq. (40); "
            "nominal model 0.7 x true for m1, m2, B, R, Jm, Km, Kb; p = 1 uncertainty model."
        ),
    )


def paper_24v() -> Scenario:
    """``paper`` with the drives limited to +/-24 V (``simulation.voltage_limit``), anti-windup at its default.

    At the start the paper's arm needs more than 24 V on many sampled plants (the start-up transient of the
    reference model), so the limit binds there; the benchmark of ``edrm tune`` (docs: tuning) tunes this loop.
    """
    return _preset(
        {
            "description": (
                "The paper preset with the drives limited to +/-24 V (back-calculation anti-windup): the start-up "
                "transient saturates on many sampled plants."
            ),
            "simulation": {"voltage_limit": 24.0},
        },
        "paper-24v",
    )


def paper_urdf() -> Scenario:
    """``paper`` with the arm read from a URDF and modelled by Pinocchio instead of the closed form of eq. (38).

    The URDF (``paper_urdf_file()``, shipped in ``edrm/data``) has the paper's point masses at the link
    ends and the tip frame ``tip``; the task is ``planar`` in ``xy`` with gravity (0, -9.81, 0) m/s^2 as
    in the paper. Motors, gains, path, start branch (inverse kinematics from q = (0, 1) rad, the q2 > 0 solution) and
    uncertainty are ``paper``'s: the link masses ``mass_link1``, ``mass_link2`` play m1 and m2 (the
    group ``mass`` names both, in that order, so a Monte Carlo study draws the same numbers). It
    reproduces ``paper``'s metrics to round-off, which is the test of the general path.
    """
    from edrm.config._arms import ARM_KINDS

    uncertain = ARM_KINDS["urdf"].uncertain  # "mass" (both links, in order), then the motors'
    return _preset(
        {
            "description": (
                "The paper preset with its two-link arm read from a URDF and modelled by Pinocchio (the general "
                "path): it reproduces paper's metrics."
            ),
            "arm": {"kind": "urdf", "urdf": paper_urdf_file(), "tip_frame": "tip", "gravity": [0.0, -9.81, 0.0]},
            "task": {"kind": "planar", "plane": "xy"},
            "nominal": {"factors": {name: 0.7 for name in uncertain}},
            "uncertainty": {"parameters": {name: {} for name in uncertain}},
            "initial": {"q_guess": [0.0, 1.0]},
        },
        "paper-urdf",
    )


#: The UR5's motors, each joint alike (docs/howto/urdf-arms.md: a 101:1 harmonic drive and a frameless motor);
#: also the default drive of `edrm scenario new` (edrm._starter).
UR5_MOTORS = {"R": 0.5, "L": 0.0, "Km": 0.13, "Kb": 0.13, "Jm": 4e-5, "B": 1e-4, "r": 1.0 / 101.0}

#: The UR5's first three joints; the wrist is locked at 0 rad.
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")


def ur5_position() -> Scenario:
    """The UR5 of ``example-robot-data`` (``ur5_robot.urdf``): shoulder and elbow joints, tool0's position.

    Choices (docs/howto/urdf-arms.md gives the reasoning and sources):

    * joints ``shoulder_pan_joint``, ``shoulder_lift_joint``, ``elbow_joint``; ``wrist_1/2/3_joint``
      locked at 0 rad; task ``position`` of ``tool0``; gravity 9.81 m/s^2 along -z.
    * path: a circle of radius 0.1 m in the horizontal plane z = 0.2 m about (0.45, 0.2, 0.2) m, at
      pi rad/s; along it the Jacobian's sigma_min / sigma_max stays above about 0.3 (the singularity
      stop is at 1e-3), and the start is found by inverse kinematics from q = (0, -1, 1.5) rad
      (elbow up).
    * motors (per joint, all three alike): a 101:1 harmonic drive (r = 1/101) and a frameless motor with
      Km = Kb = 0.13 N m/A, R = 0.5 ohm, Jm = 4e-5 kg m^2, B = 1e-4 N m s/rad, L = 0 (quasi-static, as the
      paper): about 150 N m at the joint for 11.4 A, and a peak voltage well within a 48 V supply on this path.
    * control: the paper's a0 = 8000 1/s^2 and a1 = 80 1/s on every axis, p = 1 with alpha_1 = 0 and the
      paper's mu: eq. (33) is per task axis and does not involve the arm, so the paper's gains place the
      same closed-loop poles on each of the three axes.
    * uncertainty: 30 %: the controller's model has 0.7 x every link mass and B, R, Jm, Km, Kb; a Monte
      Carlo study draws each within +/-30 %. 10 s at 1 kHz, no voltage limit.
    """
    return horizontal_circle_preset(
        "ur5-position",
        description=(
            "UR5 (example-robot-data), shoulder and elbow joints with the wrist locked, tool0 tracking a "
            "horizontal circle of radius 0.1 m at pi rad/s; 30 % uncertainty in link masses and motors."
        ),
        arm={
            "robot": "ur5",
            "joints": list(UR5_JOINTS),
            "tip_frame": "tool0",
            "locked": {"wrist_1_joint": 0.0, "wrist_2_joint": 0.0, "wrist_3_joint": 0.0},
        },
        motors=UR5_MOTORS,
        center=[0.45, 0.2, 0.2],
        radius=0.1,
        q_guess=[0.0, -1.0, 1.5],
    )


#: The UR5 tool pointing straight down: tool0's z axis along -z of the world, its x axis along -y.
UR5_TOOL_DOWN = ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0))


def ur5() -> Scenario:
    """The UR5 of ``example-robot-data`` with all six joints: the pose (position and orientation) of ``tool0``.

    As ``ur5-position`` (motors, gains, uncertainty; docs/howto/urdf-arms.md gives the reasoning), with:

    * joints: all six, from ``shoulder_pan_joint`` to ``wrist_3_joint``; task ``pose`` of ``tool0``:
      position (m) and the rotation vector of R_ref^T R (rad), R_ref the fixed desired orientation;
    * path: the tool pointing straight down (:data:`UR5_TOOL_DOWN`, fixed) while its origin runs a circle
      of radius 0.1 m in the horizontal plane z = 0.35 m about (0.45, 0.11, 0.35) m at pi rad/s; started
      by inverse kinematics from q = (0, -1.57, 1.57, -1.57, -1.57, 0) rad (elbow up, wrist down);
    * the same six motors as ``ur5-position``'s (101:1 harmonic drives, Km = Kb = 0.13 N m/A, R = 0.5 ohm);
    * the paper's a0, a1 and mu (p = 1) on all six axes, orientation axes included (eq. 33 is per axis).
    """
    return horizontal_circle_preset(
        "ur5",
        description=(
            "UR5 (example-robot-data), all six joints, tool0 pointing down while tracking a horizontal circle of "
            "radius 0.1 m at pi rad/s (pose task); 30 % uncertainty in link masses and motors."
        ),
        arm={"robot": "ur5", "tip_frame": "tool0"},
        motors=UR5_MOTORS,
        center=[0.45, 0.11, 0.35],
        radius=0.1,
        q_guess=[0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
        task={"kind": "pose"},
        orientation={"start": [list(row) for row in UR5_TOOL_DOWN], "rate": 0.0},
    )


#: The Z1's first three joints; joints 4 to 6 and the gripper are locked at 0 rad.
Z1_JOINTS = ("joint1", "joint2", "joint3")


def z1_position() -> Scenario:
    """The Unitree Z1 of ``example-robot-data`` (``z1.urdf``): its first three joints, the position of ``link06``.

    Choices (docs/howto/urdf-arms.md gives the reasoning):

    * joints ``joint1`` ... ``joint3``; ``joint4``, ``joint5``, ``joint6`` and ``jointGripper`` locked at 0 rad
      (within their limits); task ``position`` of ``link06`` (the wrist flange); gravity 9.81 m/s^2 along -z.
    * path: a circle of radius 0.05 m in the horizontal plane about (0.35, 0.0, 0.3) m at pi rad/s,
      started by inverse kinematics from q = (0, 1.2, -1.2) rad.
    * motors: a 9.1:1 planetary gear (r = 1/9.1) and an outrunner with Km = Kb = 0.16 N m/A, R = 0.35 ohm,
      Jm = 1e-4 kg m^2, B = 2e-4 N m s/rad, L = 0: about 33 N m at the joint for 23 A, with a 24 V supply
      in mind. With this low gear ratio the link dynamics matter far more than for the UR5.
    * control and uncertainty as ``ur5-position``: the paper's a0, a1 and mu on every axis, 30 % in link
      masses and motor parameters.
    """
    return horizontal_circle_preset(
        "z1-position",
        description=(
            "Unitree Z1 (example-robot-data), first three joints with the wrist and gripper locked, the "
            "wrist flange tracking a horizontal circle of radius 0.05 m; 30 % uncertainty."
        ),
        arm={
            "robot": "z1",
            "joints": list(Z1_JOINTS),
            "tip_frame": "link06",
            "locked": {"joint4": 0.0, "joint5": 0.0, "joint6": 0.0, "jointGripper": 0.0},
        },
        motors={"R": 0.35, "L": 0.0, "Km": 0.16, "Kb": 0.16, "Jm": 1e-4, "B": 2e-4, "r": 1.0 / 9.1},
        center=[0.35, 0.0, 0.3],
        radius=0.05,
        q_guess=[0.0, 1.2, -1.2],
    )


def horizontal_circle_preset(
    name: str,
    *,
    description: str,
    arm: dict[str, Any],
    motors: dict[str, float],
    center: list[float],
    radius: float,
    q_guess: list[float],
    task: dict[str, Any] | None = None,
    orientation: dict[str, Any] | None = None,
) -> Scenario:
    """A URDF arm's task (default ``position``) on a horizontal circle at pi rad/s, paper's control, 30 % uncertainty.

    Gravity 9.81 m/s^2 along -z; the paper's a0, a1, p = 1 and mu on every axis; 10 s at 1 kHz; the URDF
    kind's default uncertain parameters (every link mass, B, R, Jm, Km, Kb: nominal 0.7 x, +/-30 %).
    """
    return _preset(
        {
            "description": description,
            "arm": {"kind": "urdf", **arm, "gravity": 9.81},
            "task": task or {"kind": "position"},
            **({"orientation": orientation} if orientation else {}),
            "motors": motors,
            "controller": {"a0": 8000.0, "a1": 80.0, "alpha": [0.0], "gains": {"method": "given", "mu": _PAPER_MU}},
            "path": {
                "kind": "circle",
                "center": center,
                "normal": [0.0, 0.0, 1.0],
                "radius": radius,
                "angular_rate": math.pi,
                "phase": 0.0,
            },
            "initial": {"q_guess": q_guess},
        },
        name,
    )


#: The presets by name: one entry per preset (``edrm scenario list`` shows them in this order).
PRESET_FACTORIES: dict[str, Callable[[], Scenario]] = {
    "paper": paper,
    "paper-24v": paper_24v,
    "paper-urdf": paper_urdf,
    "ur5": ur5,
    "ur5-position": ur5_position,
    "z1-position": z1_position,
}
PRESETS: tuple[str, ...] = tuple(PRESET_FACTORIES)


def preset(name: str) -> Scenario:
    """A preset by name.

    Raises
    ------
    ConfigError
        If there is no such preset (the message lists them), or the preset needs a package that is not
        installed (``edrm[urdf]``).
    """
    from edrm.errors import ConfigError

    if name not in PRESET_FACTORIES:
        raise ConfigError(f"scenario: {name!r} is not a preset; presets: {', '.join(PRESETS)}")
    return PRESET_FACTORIES[name]()
