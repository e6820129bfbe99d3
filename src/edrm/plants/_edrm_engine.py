"""edrm's own plant: :meth:`ElectricallyDrivenArm.derivative` (eq. 4-5) integrated by RK4, the voltages held."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from edrm._rk4 import rk4_step

if TYPE_CHECKING:
    from edrm.models import ElectricallyDrivenArm
    from edrm.plants._base import StepOptions


@dataclass(frozen=True)
class EdrmStepper:
    """``substeps`` RK4 steps of ``plant.derivative`` per control period of ``period`` s."""

    plant: ElectricallyDrivenArm
    period: float
    substeps: int

    def advance(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :meth:`edrm.plants.PlantStepper.advance`."""
        step = self.period / self.substeps
        held = np.array(u, dtype=float)

        def dynamics(tt: float, xx: np.ndarray) -> np.ndarray:
            return self.plant.derivative(tt, xx, held)

        for s in range(self.substeps):
            x = self.plant.limit_currents(rk4_step(dynamics, t + s * step, x, step))  # a drive's current limit
        return x


def substeps_for(plant: ElectricallyDrivenArm, options: StepOptions) -> int:
    """RK4 steps per control period: ``simulation.substeps``, more with inductance (a step <= L / (2 R))."""
    return options.integration_substeps(float(np.min(plant.L / plant.R)) if plant.has_inductance else 0.0)


def edrm_stepper(plant: ElectricallyDrivenArm, options: StepOptions) -> EdrmStepper:
    """The stepper of edrm's plant for one run."""
    return EdrmStepper(plant=plant, period=options.period, substeps=substeps_for(plant, options))


def edrm_unsupported_reason(plant: ElectricallyDrivenArm, options: StepOptions) -> str | None:
    """None: edrm's engine is the model itself."""
    return None
