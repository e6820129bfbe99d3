"""Actuators: the geared permanent-magnet DC motor of each joint (imported on first use, PEP 562)."""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {"_pmdc": ["DCMotor"]})

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.actuators._pmdc import DCMotor
