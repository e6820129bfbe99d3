"""Plant engines: what moves the true plant between control samples (``simulation.plant_engine``).

Every engine is one module and one entry of :data:`PLANT_ENGINES` (in ``_registry``):

- ``"edrm"`` (default): edrm's own model of the arm and motors (eq. 4-5), integrated by RK4; the compiled cores
  run it too.
- ``"mujoco"``: the same arm and motors built as a MuJoCo model and stepped by MuJoCo, an independent
  implementation of the plant (needs ``pip install "edrm[mujoco]"``).

The controller, the reference model, sensors, delay and saturation are edrm's whichever engine moves the plant.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_base": ["PlantEngine", "PlantStepper"],
        "_registry": ["PLANT_ENGINES", "plant_engine"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.plants._base import PlantEngine, PlantStepper
    from edrm.plants._registry import PLANT_ENGINES, plant_engine
