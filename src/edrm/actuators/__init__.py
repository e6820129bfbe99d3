"""Actuators: the geared permanent-magnet DC motor of each joint."""

from edrm.actuators._pmdc import DCMotor

__all__ = ["DCMotor"]
