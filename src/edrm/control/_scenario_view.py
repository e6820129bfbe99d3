"""What the control package reads of a scenario and of the simulation options, as structural types.

The scenario (``edrm.config.Scenario``) and the options (``edrm.simulation.SimulationOptions``) live in packages
above this one; the controller modules name these protocols instead, which both satisfy, so that the control
package imports neither (not even for type checking).
"""

from __future__ import annotations

from typing import Any, Protocol


class ScenarioSections(Protocol):
    """A scenario as a controller module reads it: ``[controller]`` and the ``[controllers.NAME]`` sections."""

    @property
    def controller(self) -> Any:
        """``[controller]``: kind, a0, a1, alpha, gains, anti-windup, a ControlLaw's parameters."""

    @property
    def controllers(self) -> Any:
        """``[controllers.NAME]``: each baseline's gains."""


class ControlTiming(Protocol):
    """The simulation options as a controller's builder reads them."""

    @property
    def period(self) -> float:
        """The control period, s."""

    @property
    def control_mode(self) -> str:
        """``"sampled"`` or ``"continuous"``."""
