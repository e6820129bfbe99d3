"""The paper's two-link arm (eq. 38-39) as a URDF arm: the same point masses, lengths, gravity and payload.

The compiled loop that runs a user's :class:`~edrm.control.ControlLaw` is the core for URDF arms; a law on the
two-link arm runs there on this equivalent :class:`~edrm.models.UrdfArm` (Pinocchio's dynamics of the same
point masses give the closed form of eq. (38) to round-off: ``paper-urdf`` is that test). The URDF holds the
geometry only (the joints' placements, l1 and l2; a unit mass per link); the masses are the arm's
``link_masses`` and its payload the URDF arm's payload at the tip, so that a plant and a controller's model
with the same lengths share one file (the compiled loop requires one geometry).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from edrm.models._two_link import TwoLinkPlanarArm
    from edrm.models._urdf import UrdfArm

_LIMIT = 'lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"'


def _urdf_text(l1: float, l2: float, joints: tuple[str, str]) -> str:
    """Joint 1 about z at the origin, joint 2 about z at (l1, 0, 0) of link 1, the tip at (l2, 0, 0) of link 2."""
    first, second = joints
    return f"""<?xml version="1.0"?>
<!-- edrm: the paper's two-link arm (l1 = {l1!r} m, l2 = {l2!r} m) for the compiled core for URDF arms -->
<robot name="two_link_planar">
  <link name="base"/>
  <joint name="{first}" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit {_LIMIT}/></joint>
  <link name="link1"><inertial><origin xyz="{l1!r} 0 0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="{second}" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="{l1!r} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit {_LIMIT}/></joint>
  <link name="link2"><inertial><origin xyz="{l2!r} 0 0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/>
    <origin xyz="{l2!r} 0 0" rpy="0 0 0"/></joint>
  <link name="tip"/>
</robot>
"""


def _written(text: str) -> str:
    """The path of a file holding ``text`` (written once, atomically, in edrm's folder under the temp folder)."""
    folder = Path(tempfile.gettempdir()) / "edrm-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"two-link-{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        part = folder / f".{path.name}.{os.getpid()}.part"
        part.write_text(text, encoding="utf-8")
        os.replace(part, path)
    return str(path)


def two_link_as_urdf_arm(arm: TwoLinkPlanarArm) -> UrdfArm:
    """The :class:`UrdfArm` with ``arm``'s lengths, point masses, payload and gravity, its joints named alike.

    Raises
    ------
    ImportError
        Without Pinocchio (the ``edrm[urdf]`` extra).
    """
    from edrm.models._urdf import UrdfArm

    joints = tuple(arm.joint_names)
    path = _written(_urdf_text(float(arm.l1), float(arm.l2), (joints[0], joints[1])))
    return UrdfArm(
        urdf=path, tip_frame="tip", gravity=(0.0, -float(arm.gravity), 0.0), task="planar", plane="xy",
        link_masses=(("link1", float(arm.m1)), ("link2", float(arm.m2))), payload_mass=float(arm.payload_mass),
        label="two-link-planar",
    )  # fmt: skip
