"""Nominal (controller-side) models made from the true one by per-parameter factors."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from edrm.actuators import DCMotor
from edrm.errors import ConfigError
from edrm.models._electric_arm import ElectricallyDrivenArm
from edrm.models._load import NoLoad

#: The paper's "30% uncertainties in the system parameters" as the ``paper`` preset reads it
#: (docs/design.md section 4): the controller's model has 0.7 x the true value of these parameters;
#: link lengths and the gear ratio are known.
PAPER_NOMINAL_FACTORS: Mapping[str, float] = {
    "m1": 0.7,
    "m2": 0.7,
    "B": 0.7,
    "R": 0.7,
    "Jm": 0.7,
    "Km": 0.7,
    "Kb": 0.7,
}


def scalable_parameters(plant: ElectricallyDrivenArm) -> tuple[str, ...]:
    """Names a factor may scale: the arm's parameters, then the motors' (applied to every joint)."""
    return tuple(plant.arm.parameter_names()) + DCMotor.parameter_names()


def scale_parameters(plant: ElectricallyDrivenArm, factors: Mapping[str, float]) -> ElectricallyDrivenArm:
    """A copy of ``plant`` with each named parameter multiplied by its factor.

    Parameters
    ----------
    plant : ElectricallyDrivenArm
        The model to start from (not modified).
    factors : mapping of str to float
        ``{"m1": 0.7, "R": 0.7, ...}``; motor parameters apply to every joint's motor.

    Raises
    ------
    ConfigError
        For an unknown parameter name or a factor that is not finite and > 0.
    """
    allowed = scalable_parameters(plant)
    arm_changes: dict[str, float] = {}
    motor_changes: dict[str, float] = {}
    for name, factor in factors.items():
        if name not in allowed:
            raise ConfigError(f"factors.{name}: unknown parameter; allowed: {', '.join(allowed)}")
        if isinstance(factor, bool) or not (isinstance(factor, (int, float)) and 0 < factor < float("inf")):
            raise ConfigError(f"factors.{name}: {factor!r} is not allowed; a factor must be finite and > 0")
        if name in DCMotor.parameter_names():
            motor_changes[name] = float(factor)
        else:
            arm_changes[name] = getattr(plant.arm, name) * float(factor)
    arm = dataclasses.replace(plant.arm, **arm_changes) if arm_changes else plant.arm
    motors = tuple(
        dataclasses.replace(motor, **{name: getattr(motor, name) * f for name, f in motor_changes.items()})
        for motor in plant.motors
    )
    return dataclasses.replace(plant, arm=arm, motors=motors)


def nominal_model(plant: ElectricallyDrivenArm, factors: Mapping[str, float]) -> ElectricallyDrivenArm:
    """The controller's model of ``plant``: scaled parameters, quasi-static, no friction, no load.

    The paper's controller (eq. 11) is built on the quasi-static model (4), so the nominal
    model has ``L = 0``; joint friction and external load torques are not known to the
    controller and are part of the lumped uncertainty eta (eq. 13).
    """
    scaled = scale_parameters(plant, factors)
    motors = tuple(dataclasses.replace(motor, L=0.0) for motor in scaled.motors)
    return dataclasses.replace(scaled, motors=motors, friction=None, load=NoLoad(n_joints=plant.n_joints))
