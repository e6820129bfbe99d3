"""What a plant engine is: the code that moves the true plant over one control period, the voltages held."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from edrm.models import ElectricallyDrivenArm


class StepOptions(Protocol):
    """The simulation options as a plant engine reads them (``edrm.simulation.SimulationOptions`` has these).

    A protocol, so that the plant engines, which the simulation package uses, do not import it.
    """

    @property
    def period(self) -> float:
        """The control period, s."""
        ...

    @property
    def control_mode(self) -> str:
        """``"sampled"`` or ``"continuous"``."""
        ...

    def integration_substeps(self, fastest_time_constant: float) -> int:
        """RK4 steps per control period for a plant whose fastest time constant is this (s)."""
        ...


class PlantStepper(Protocol):
    """One run's true plant as an engine integrates it (made by :attr:`PlantEngine.stepper` for each run)."""

    def advance(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state one control period after ``x`` (time ``t``, s), the voltages ``u`` (V, shape (n,)) held.

        ``x`` is edrm's state, ``[q, q']`` (2 n) or ``[q, q', i]`` (3 n) in the arm's joint order; the
        result has the same layout. ``x`` is not changed.
        """
        ...


@dataclass(frozen=True)
class PlantEngine:
    """A registered plant engine (``simulation.plant_engine``).

    Attributes
    ----------
    name : str
        The key's value, e.g. ``"edrm"``.
    description : str
        One line for the docs and ``--help``.
    unsupported_reason : callable
        ``(plant, options) -> str | None``: why this engine cannot represent the run's plant exactly (a sentence
        naming the option), or None. Called when a scenario is built, so that a CLI command refuses it (exit 2)
        before any work.
    stepper : callable
        ``(plant, options) -> PlantStepper`` for one run; it raises :class:`~edrm.errors.ConfigError` for a plant
        the engine cannot build (a URDF MuJoCo cannot import). A scenario's build makes one too, to refuse that early.
    compiled : bool
        Whether edrm's compiled cores integrate this plant themselves (only edrm's own engine): other engines
        run on the readable loop, the controller in Python at the control rate.
    """

    name: str
    description: str
    unsupported_reason: Callable[[ElectricallyDrivenArm, StepOptions], str | None]
    stepper: Callable[[ElectricallyDrivenArm, StepOptions], PlantStepper]
    compiled: bool = False
