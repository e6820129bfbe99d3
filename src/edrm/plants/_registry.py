"""The registry of plant engines: one entry per engine (``simulation.plant_engine``'s values)."""

from __future__ import annotations

from edrm.errors import ConfigError
from edrm.plants._base import PlantEngine
from edrm.plants._edrm_engine import edrm_stepper, edrm_unsupported_reason
from edrm.plants._mujoco_engine import mujoco_stepper, mujoco_unsupported_reason

#: The plant engines by name (the values ``simulation.plant_engine`` allows).
PLANT_ENGINES: dict[str, PlantEngine] = {
    engine.name: engine
    for engine in (
        PlantEngine(
            name="edrm",
            description="edrm's model of the arm and motors (eq. 4-5), RK4; compiled where the run allows",
            unsupported_reason=edrm_unsupported_reason,
            stepper=edrm_stepper,
            compiled=True,
        ),
        PlantEngine(
            name="mujoco",
            description="the arm and motors as a MuJoCo model, MuJoCo's RK4 (an independent plant)",
            unsupported_reason=mujoco_unsupported_reason,
            stepper=mujoco_stepper,
        ),
    )
}


def plant_engine(name: str) -> PlantEngine:
    """The engine called ``name``; ConfigError naming ``simulation.plant_engine`` for any other value."""
    engine = PLANT_ENGINES.get(name) if isinstance(name, str) else None
    if engine is None:
        raise ConfigError(
            f"simulation.plant_engine: {name!r} is not allowed; use one of {', '.join(map(repr, PLANT_ENGINES))}"
        )
    return engine
