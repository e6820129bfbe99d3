"""Trajectories: desired task-space paths ``Vd(t)`` (imported on first use, PEP 562)."""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_base": ["Path"],
        "_circle": ["CirclePath"],
        "_function": ["FunctionPath"],
        "_point": ["PointPath"],
        "_pose": ["PosePath"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.trajectories._base import Path
    from edrm.trajectories._circle import CirclePath
    from edrm.trajectories._function import FunctionPath
    from edrm.trajectories._point import PointPath
    from edrm.trajectories._pose import PosePath
