"""The controller registry: a controller kind is one module plus one entry in :data:`CONTROLLER_KINDS`.

The module defines the controller, how it is built from a scenario (``build_controller(context)``, its gains from
``[controllers.NAME]``) and what ``edrm tune`` may change (``search_space(scenario)``). This module imports none of
them until a kind is used, so that ``import edrm`` stays light. The scenario schema names the kinds in its
``controller.kind`` type and has one ``[controllers.NAME]`` section per baseline (pydantic needs both spelled
out; a test checks they agree with this registry). The compiled cores support the kinds they have kernels for;
any other runs on the readable path.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from edrm.config import Scenario
    from edrm.control._anti_windup import AntiWindup
    from edrm.control._base import Controller
    from edrm.control._search_space import SearchSpace
    from edrm.models import ElectricallyDrivenArm
    from edrm.simulation import SimulationOptions


@dataclass(frozen=True, kw_only=True)
class ControllerContext:
    """What a kind's ``build_controller`` gets: the scenario and what every controller shares.

    Attributes
    ----------
    scenario : Scenario
        Its ``[controllers.NAME]`` section holds the kind's gains.
    nominal : ElectricallyDrivenArm
        The controller's model (the hats of eq. 11).
    options : SimulationOptions
    a0, a1 : numpy.ndarray, shape (m,)
        The reference model's (and the paper's outer loop's) gains per task axis, 1/s² and 1/s (eq. 14, 16).
    anti_windup : AntiWindup
        ``controller.anti_windup`` and ``controller.anti_windup_time``.
    """

    scenario: Scenario
    nominal: ElectricallyDrivenArm
    options: SimulationOptions
    a0: np.ndarray
    a1: np.ndarray
    anti_windup: AntiWindup


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind: its name, its module and the names of the module's builder and search space."""

    name: str
    module: str
    colour: str
    builder: str = "build_controller"
    space: str = "search_space"

    def _attribute(self, name: str) -> Any:
        return getattr(importlib.import_module(self.module), name)

    def build(self, context: ControllerContext) -> Controller:
        """The controller with the scenario's gains (its module's ``build_controller``)."""
        controller: Controller = self._attribute(self.builder)(context)
        return controller

    def search_space(self, scenario: Scenario) -> SearchSpace:
        """The gains ``edrm tune`` changes (its module's ``search_space``)."""
        space: SearchSpace = self._attribute(self.space)(scenario)
        return space


#: Every controller kind, in the order ``edrm compare`` runs them.
CONTROLLER_KINDS: dict[str, ControllerKind] = {
    kind.name: kind
    for kind in (
        ControllerKind("proposed", "edrm.control._proposed", "tab:blue"),
        ControllerKind("inverse-dynamics-pd", "edrm.control._inverse_dynamics_pd", "tab:gray"),
        ControllerKind("smc", "edrm.control._sliding_mode", "tab:red", "build_smc", "smc_search_space"),
        ControllerKind(
            "smc-boundary-layer",
            "edrm.control._sliding_mode",
            "tab:orange",
            "build_smc_boundary_layer",
            "smc_boundary_layer_search_space",
        ),
        ControllerKind("tde", "edrm.control._time_delay", "tab:green"),
        ControllerKind("adrc", "edrm.control._adrc", "tab:purple"),
        ControllerKind("fourier-adaptive", "edrm.control._fourier_adaptive", "tab:brown"),
    )
}

#: The controller kinds' names (``controller.kind``).
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLER_KINDS)
