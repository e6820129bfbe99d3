"""Nominal (controller-side) models made from the true one by per-parameter factors."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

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
    """Names a factor may scale: groups (a motor parameter such as ``R``, an arm's ``mass``), then single parameters."""
    return plant.scalable_names()


def scale_parameters(
    plant: ElectricallyDrivenArm, factors: Mapping[str, float], *, key: str = "factors"
) -> ElectricallyDrivenArm:
    """A copy of ``plant`` with each named parameter multiplied by its factor.

    Parameters
    ----------
    plant : ElectricallyDrivenArm
        The model to start from (not modified).
    factors : mapping of str to float
        ``{"m1": 0.7, "R": 0.7, "R_2": 0.9, ...}``: a group name (``R``, an arm's ``mass``) scales each of its
        members; a single name (``R_2``, ``mass_upper_arm_link``) one parameter. A parameter named twice
        (alone and through a group) is refused.
    key : str
        The config key that holds ``factors``, for messages (``"nominal.factors"``).

    Raises
    ------
    ConfigError
        For an unknown parameter name, a parameter named twice or a factor that is not finite and > 0.
    """
    scaled: dict[str, float] = {}
    source: dict[str, str] = {}
    values = plant.parameters()
    for name, factor in factors.items():
        try:
            labels = plant.expand_parameter(name)
        except KeyError:
            raise ConfigError(
                f"{key}.{name}: unknown parameter {name!r}; allowed parameters: {', '.join(scalable_parameters(plant))}"
            ) from None
        if isinstance(factor, bool) or not (isinstance(factor, (int, float)) and 0 < factor < float("inf")):
            raise ConfigError(f"{key}.{name}: {factor!r} is not allowed; a factor must be finite and > 0")
        for label in labels:
            if label in scaled:
                raise ConfigError(
                    f"{key}.{name}: {label} is also scaled by {key}.{source[label]}; name each parameter once"
                )
            scaled[label] = values[label] * float(factor)
            source[label] = name
    return plant.with_parameters(scaled) if scaled else plant


def nominal_model(plant: ElectricallyDrivenArm, factors: Mapping[str, float]) -> ElectricallyDrivenArm:
    """The controller's model of ``plant``: scaled parameters, quasi-static, no friction, no load, no payload.

    The paper's controller (eq. 11) is built on the quasi-static model (4), so the nominal
    model has ``L = 0``; joint friction, external load torques and a payload are not known to the
    controller and are part of the lumped uncertainty eta (eq. 13).
    """
    scaled = scale_parameters(plant, factors, key="nominal.factors")
    motors = tuple(dataclasses.replace(motor, L=0.0) for motor in scaled.motors)
    return dataclasses.replace(
        scaled,
        arm=scaled.arm.without_payload(),
        motors=motors,
        friction=None,
        load=NoLoad(n_joints=plant.n_joints),
        current_limit=None,  # the drives' limit is the plant's; the controller learns of it through anti-windup
    )
