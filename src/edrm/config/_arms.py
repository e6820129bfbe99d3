"""The arm registry: each ``[arm] kind`` is a config model and a factory, registered in :data:`ARM_KINDS`.

Adding an arm kind is one model class (a :class:`~edrm.config._schema.Section` with a ``kind`` tag), one
factory ``build(config, task, payload) -> RigidArm`` and one entry in :data:`ARM_KINDS`; the schema's
``[arm]`` union, the builder and the config reference read the registry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from edrm.config._sections import FiniteFloat, NonNegativeFloat, PositiveFloat, Section, key_doc
from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.config._schema import PayloadConfig, TaskConfig
    from edrm.models import RigidArm


class TwoLinkArmConfig(Section):
    """``[arm] kind = "two-link-planar"``: the paper's planar two-link arm (eq. 38); lengths in m, masses in kg."""

    kind: Annotated[Literal["two-link-planar"], key_doc("", "", "the arm")] = "two-link-planar"
    l1: Annotated[PositiveFloat, key_doc("m", "", "length of link 1")] = 0.4318
    l2: Annotated[PositiveFloat, key_doc("m", "", "length of link 2")] = 0.6491
    m1: Annotated[PositiveFloat, key_doc("kg", "", "mass of link 1 (a point mass at the link's end)")] = 3.0
    m2: Annotated[PositiveFloat, key_doc("kg", "", "mass of link 2 (a point mass at the link's end)")] = 1.0
    gravity: Annotated[NonNegativeFloat, key_doc("m/s²", "", "gravitational acceleration, along −y")] = 9.81


def _build_two_link(config: TwoLinkArmConfig, task: TaskConfig, payload: PayloadConfig) -> RigidArm:
    from edrm.models import TwoLinkPlanarArm

    if task.kind != "planar" or task.plane != "xy":
        raise ConfigError(
            f"task: kind = {task.kind!r}, plane = {task.plane!r} is not allowed for arm.kind = 'two-link-planar', "
            "which moves in the x-y plane: use task.kind = 'planar' with task.plane = 'xy' (the default)"
        )
    if any(value != 0.0 for value in payload.com) or payload.inertia is not None:
        raise ConfigError(
            f"payload: com = {list(payload.com)!r}, inertia = {payload.inertia!r} is not allowed for arm.kind = "
            "'two-link-planar', whose payload is a point mass at the tip: give payload.mass only (or use a URDF arm)"
        )
    return TwoLinkPlanarArm(
        l1=config.l1, l2=config.l2, m1=config.m1, m2=config.m2, gravity=config.gravity, payload_mass=payload.mass
    )


class UrdfArmConfig(Section):
    """``[arm] kind = "urdf"``: any non-redundant serial arm from a URDF file, modelled by Pinocchio.

    Give ``urdf`` (a file; a relative path is read from the scenario file's folder) or ``robot`` (a robot
    shipped by the ``example-robot-data`` package). Needs ``pip install "edrm[urdf]"``.
    """

    kind: Annotated[Literal["urdf"], key_doc("", "", "the arm")]
    urdf: Annotated[
        str | None,
        key_doc(
            "",
            "a path; relative paths are read from the scenario file's folder and written back absolute; "
            "give urdf or robot",
            "the URDF file of the arm",
        ),
    ] = None
    robot: Annotated[
        str | None,
        key_doc("", "a name from `edrm scenario robots`; give urdf or robot", "a robot of example-robot-data"),
    ] = None
    joints: Annotated[
        Annotated[list[str], Field(min_length=1)] | None,
        key_doc(
            "",
            "joint names; default: every movable joint from the base to tip_frame",
            "the actuated joints, in the order of the motors and of q",
        ),
    ] = None
    locked: Annotated[
        dict[str, FiniteFloat],
        key_doc(
            "rad or m",
            "a table joint = position; default 0 for every other movable joint (where 0 is within its limits)",
            "positions of the movable joints that are not actuated",
        ),
    ] = Field(default_factory=dict)
    tip_frame: Annotated[
        str | None,
        key_doc("", "a frame of the URDF; default for a robot: its tool frame", "the controlled frame"),
    ] = None
    gravity: Annotated[
        FiniteFloat | Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)],
        key_doc(
            "m/s²",
            "a number (along −z of the URDF's world, the URDF convention) or a 3-vector",
            "gravitational acceleration",
        ),
    ] = 9.81

    @field_validator("urdf")
    @classmethod
    def _absolute(cls, value: str | None) -> str | None:
        # a relative path from a file was joined to the file's folder by load_scenario; here it is the cwd's
        return None if value is None else str(Path(value).expanduser().resolve())

    @model_validator(mode="after")
    def _one_source(self) -> UrdfArmConfig:
        if (self.urdf is None) == (self.robot is None):
            raise ValueError(
                "give exactly one of urdf (a URDF file) and robot (a robot of example-robot-data), "
                f"got urdf = {self.urdf!r}, robot = {self.robot!r}"
            )
        if self.urdf is not None and self.tip_frame is None:
            raise ValueError("tip_frame is required with urdf (the name of the controlled frame)")
        return self

    def gravity_vector(self) -> tuple[float, float, float]:
        """``arm.gravity`` as a world vector, m/s^2."""
        if isinstance(self.gravity, list):
            x, y, z = (float(v) for v in self.gravity)
            return (x, y, z)
        return (0.0, 0.0, -float(self.gravity))


def _build_urdf(config: UrdfArmConfig, task: TaskConfig, payload: PayloadConfig) -> RigidArm:
    from edrm.models._robots import default_tip_frame, robot_urdf
    from edrm.models._urdf import UrdfArm

    if config.robot is not None:
        path, key, label = robot_urdf(config.robot), "arm.robot", config.robot
        tip = config.tip_frame if config.tip_frame is not None else default_tip_frame(config.robot)
    else:
        assert config.urdf is not None  # _one_source
        path, key, label = config.urdf, "arm.urdf", Path(config.urdf).name
        tip = str(config.tip_frame)
    inertia = payload.inertia if payload.inertia is not None else [0.0] * 6
    return UrdfArm(
        urdf=path, tip_frame=tip, joints=None if config.joints is None else tuple(config.joints),
        locked=tuple((name, float(value)) for name, value in config.locked.items()), gravity=config.gravity_vector(),
        task=task.kind, plane=task.plane, payload_mass=payload.mass,
        payload_com=(float(payload.com[0]), float(payload.com[1]), float(payload.com[2])),
        payload_inertia=tuple(float(v) for v in inertia), label=label, key=key,
    )  # fmt: skip


@dataclass(frozen=True)
class ArmKind:
    """One registered arm kind.

    Attributes
    ----------
    config : type
        Its ``[arm]`` section model (a Section with a ``kind`` tag).
    build : callable
        ``build(config, task, payload) -> RigidArm``.
    uncertain : tuple of str
        The parameters a scenario of this kind declares uncertain by default (nominal factor 0.7,
        Monte Carlo spread 30 %: the paper's "30 % uncertainty").
    """

    config: type[Section]
    build: Callable[[Any, Any, Any], RigidArm]
    uncertain: tuple[str, ...]


ARM_KINDS: dict[str, ArmKind] = {
    "two-link-planar": ArmKind(
        config=TwoLinkArmConfig, build=_build_two_link, uncertain=("m1", "m2", "B", "R", "Jm", "Km", "Kb")
    ),
    "urdf": ArmKind(config=UrdfArmConfig, build=_build_urdf, uncertain=("mass", "B", "R", "Jm", "Km", "Kb")),
}


def arm_kind(data: Any) -> str:
    """The ``[arm] kind`` of raw scenario data (the default kind when it is left out)."""
    arm = data.get("arm") if isinstance(data, dict) else None
    kind = arm.get("kind") if isinstance(arm, dict) else None
    return kind if isinstance(kind, str) and kind in ARM_KINDS else "two-link-planar"
