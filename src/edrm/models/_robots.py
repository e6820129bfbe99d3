"""Robots shipped by ``example-robot-data``, by name, for ``[arm] kind = "urdf"`` with ``robot = NAME``.

``example-robot-data`` (6.x) has no Python module: its URDFs are data files under the package's
``cmeel.prefix/share/example-robot-data/robots`` folder, found here through :mod:`importlib.metadata`.
Nothing heavy is imported: ``import edrm`` stays light, and the package is looked up on first use.
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
from pathlib import Path

from edrm.errors import ConfigError

#: How to get the optional dependencies of URDF arms (Pinocchio and example-robot-data).
INSTALL_HINT = 'install them with pip install "edrm[urdf]" (Pinocchio and example-robot-data)'

#: Robot name -> URDF file, relative to example-robot-data's ``robots`` folder. Each loads with Pinocchio
#: with every movable joint a one-degree-of-freedom joint (revolute, prismatic, or continuous, which
#: :class:`~edrm.models._urdf.UrdfArm` reads as revolute without limits); checked for example-robot-data 6.0.0
#: with Pinocchio 4.1. Left out: robots with free-flyer joints or several arms (the legged and humanoid robots).
ROBOTS: dict[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    # the Kinova JACO2 j2s6s200 (six joints, three of them continuous; its fingers are fixed)
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum_simple.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
}

#: Robot name -> its tool frame (the default ``tip_frame``): the frame at the end of the arm proper.
TIP_FRAMES: dict[str, str] = {
    "ur3": "tool0",
    "ur5": "tool0",
    "ur10": "tool0",
    # the gripper's fixed half, 51 mm beyond the wrist flange link06; the moving jaw is jointGripper's
    "z1": "gripperStator",
    "panda": "panda_hand_tcp",
    "kinova": "j2s6s200_end_effector",
    "xarm7": "link_eef",
    # so100 has no tool frame: the gripper body (on wrist_roll; the jaw is the gripper joint's)
    "so100": "gripper",
    "so101": "gripper_frame_link",
    "finger_edu": "finger_tip_link",
    "double_pendulum": "link3",
    "asr_twodof": "Tip",
}


def _unknown_robot(name: str) -> ConfigError:
    return ConfigError(f"arm.robot: {name!r} is not a robot shipped by example-robot-data; robots: {', '.join(ROBOTS)}")


def robots_folder() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` package.

    Raises
    ------
    ConfigError
        If the package is not installed (the message says how to install it).
    """
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ConfigError(f"arm.robot: the package example-robot-data is not installed; {INSTALL_HINT}") from None
    folder = Path(str(distribution.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not folder.is_dir():
        raise ConfigError(
            f"arm.robot: example-robot-data {distribution.version} has no robots folder at {folder}; "
            f"edrm expects the layout of example-robot-data 6 ({INSTALL_HINT})"
        )
    return folder


def robot_urdf(name: str) -> str:
    """Absolute path of the URDF file of robot ``name`` (a key of :data:`ROBOTS`).

    Raises
    ------
    ConfigError
        For an unknown name (the message lists the robots), or if example-robot-data is not installed.
    """
    if name not in ROBOTS:
        raise _unknown_robot(name)
    path = robots_folder() / ROBOTS[name]
    if not path.is_file():
        raise ConfigError(f"arm.robot: {name!r}: the installed example-robot-data has no file {path}")
    return str(path)


def default_tip_frame(name: str) -> str:
    """The tool frame of robot ``name`` (the default ``arm.tip_frame``).

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    if name not in TIP_FRAMES:
        raise _unknown_robot(name)
    return TIP_FRAMES[name]


def paper_two_link_urdf() -> str:
    """Absolute path of ``paper_two_link.urdf``, the paper's two-link arm as a URDF (shipped with edrm).

    With ``tip_frame = "tip"``, ``task = "planar"``, ``plane = "xy"`` and gravity ``(0, -9.81, 0)`` m/s^2 it
    is the same arm as :class:`~edrm.models.TwoLinkPlanarArm` with its defaults.
    """
    return str(importlib.resources.files("edrm").joinpath("data", "paper_two_link.urdf"))
