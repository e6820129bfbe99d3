"""Trajectories: desired task-space paths ``Vd(t)``."""

from edrm.trajectories._base import Path
from edrm.trajectories._circle import CirclePath
from edrm.trajectories._function import FunctionPath
from edrm.trajectories._point import PointPath

__all__ = ["CirclePath", "FunctionPath", "Path", "PointPath"]
