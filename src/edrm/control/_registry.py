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

    from edrm.control._anti_windup import AntiWindup
    from edrm.control._base import Controller
    from edrm.control._scenario_view import ControlTiming, ScenarioSections
    from edrm.control._search_space import SearchSpace
    from edrm.models import ElectricallyDrivenArm


@dataclass(frozen=True, kw_only=True)
class ControllerContext:
    """What a kind's ``build_controller`` gets: the scenario and what every controller shares.

    Attributes
    ----------
    scenario : ScenarioSections
        Its ``[controllers.NAME]`` section holds the kind's gains.
    nominal : ElectricallyDrivenArm
        The controller's model (the hats of eq. 11).
    options : SimulationOptions
    a0, a1 : numpy.ndarray, shape (m,)
        The reference model's (and the paper's outer loop's) gains per task axis, 1/s² and 1/s (eq. 14, 16).
    anti_windup : AntiWindup
        ``controller.anti_windup`` and ``controller.anti_windup_time``.
    """

    scenario: ScenarioSections
    nominal: ElectricallyDrivenArm
    options: ControlTiming
    a0: np.ndarray
    a1: np.ndarray
    anti_windup: AntiWindup


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind: its name, its module and the names of the module's builder and search space.

    A kind written as a :class:`~edrm.control.ControlLaw` names its class in ``law`` instead (``builder`` and
    ``space`` are then unused): it is built and tuned like a user's law, with its parameters in
    ``[controller.parameters]``, and runs compiled in the cores made around a law.
    """

    name: str
    module: str
    colour: str
    builder: str = "build_controller"
    space: str = "search_space"
    law: str = ""

    def _attribute(self, name: str) -> Any:
        return getattr(importlib.import_module(self.module), name)

    @property
    def is_law(self) -> bool:
        """Whether the kind is a ``ControlLaw`` (its parameters in ``[controller.parameters]``)."""
        return bool(self.law)

    def _law_kind(self) -> LawKind:
        return LawKind(self.name, _import_law(f"{self.module}:{self.law}", self.name), self.colour)

    def build(self, context: ControllerContext) -> Controller:
        """The controller with the scenario's gains (its module's ``build_controller``, or its law's parameters)."""
        if self.is_law:
            return self._law_kind().build(context)
        controller: Controller = self._attribute(self.builder)(context)
        return controller

    def search_space(self, scenario: ScenarioSections) -> SearchSpace:
        """The gains ``edrm tune`` changes (its module's ``search_space``, or its law's)."""
        if self.is_law:
            return self._law_kind().search_space(scenario)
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

#: The controller kinds' names (``controller.kind``) as edrm ships them; code reads :func:`controller_names`.
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLER_KINDS)


def controller_names() -> tuple[str, ...]:
    """The built-in controller kinds' names, in the order ``edrm compare`` runs them (read from the registry)."""
    return tuple(CONTROLLER_KINDS)


def takes_parameters(name: str) -> bool:
    """Whether kind ``name`` reads ``[controller.parameters]``: a ``ControlLaw``, built in or not."""
    kind = CONTROLLER_KINDS.get(name)
    return kind is None or kind.is_law


#: The entry point group an installed package registers its controllers in (name = ``module:ClassName``).
ENTRY_POINT_GROUP = "edrm.controllers"


@dataclass(frozen=True)
class LawKind:
    """A controller written as a :class:`~edrm.control.ControlLaw`, named by ``module:ClassName`` or an entry point.

    Attributes
    ----------
    name : str
        What ``controller.kind`` says.
    law : type
        The ``ControlLaw`` subclass.
    registry_colour : str
        A built-in law's colour in :data:`CONTROLLER_KINDS` (empty for a user's law).
    """

    name: str
    law: type
    registry_colour: str = ""

    @property
    def colour(self) -> str:
        """The registry's colour for a built-in law, else the law's ``colour`` (olive by default)."""
        return self.registry_colour or str(getattr(self.law, "colour", "tab:olive"))

    @property
    def module(self) -> str:
        return str(self.law.__module__)

    def build(self, context: ControllerContext) -> Controller:
        """A :class:`~edrm.control.LawController` with ``[controller.parameters]`` validated by the law's model."""
        from edrm.control._law import LawController, law_parameters

        parameters = law_parameters(self.law, dict(context.scenario.controller.parameters), self.name)
        controller = LawController(
            law=self.law, kind=self.name, parameters=parameters, model=context.nominal, period=context.options.period
        )
        controller.require_control_mode(context.options.control_mode)  # when the scenario is built, not only run
        return controller

    def search_space(self, scenario: ScenarioSections) -> SearchSpace:
        """The law's ``search_space(kind)``."""
        space: SearchSpace = self.law.search_space(self.name)  # type: ignore[attr-defined]
        return space


def entry_point_names() -> tuple[str, ...]:
    """The controllers installed packages register in :data:`ENTRY_POINT_GROUP` (sorted)."""
    from importlib.metadata import entry_points

    return tuple(sorted(point.name for point in entry_points(group=ENTRY_POINT_GROUP)))


def _allowed() -> str:
    installed = entry_point_names()
    return (
        f"allowed: {', '.join(map(repr, controller_names()))}"
        + (f", the installed {', '.join(map(repr, installed))}" if installed else "")
        + ", or 'package.module:ClassName' of a ControlLaw"
    )


def is_law_reference(name: str) -> bool:
    """Whether ``name`` has the form ``package.module:ClassName`` (dotted identifiers, one colon)."""
    module, _, attribute = name.partition(":")
    return bool(module and attribute) and all(
        part.isidentifier() for part in (*module.split("."), *attribute.split("."))
    )


def check_kind_name(name: str) -> str:
    """``name`` if it can name a controller (built in, an installed entry point or ``module:Class``), without importing.

    Raises
    ------
    ValueError
        Naming the allowed forms (pydantic turns it into the scenario's error for ``controller.kind``).
    """
    if name in CONTROLLER_KINDS or is_law_reference(name) or name in entry_point_names():
        return name
    raise ValueError(f"{name!r} is not a controller; {_allowed()}")


def resolve_kind(name: str) -> ControllerKind | LawKind:
    """The controller kind ``controller.kind`` names: built in, an installed entry point, or ``module:ClassName``.

    A ``module:ClassName`` imports that module (which runs its code, as unpickling does); the folder edrm runs
    in is searched after ``sys.path``.

    Raises
    ------
    ConfigError
        For a name of no form, a module that does not import (with the import's error), a missing class, or a
        class that is not a ``ControlLaw`` with a ``voltages`` function.
    """
    from edrm.errors import ConfigError

    kind = CONTROLLER_KINDS.get(name)
    if kind is not None:
        return kind._law_kind() if kind.is_law else kind
    reference = name
    if not is_law_reference(name):
        from importlib.metadata import entry_points

        points = [point for point in entry_points(group=ENTRY_POINT_GROUP) if point.name == name]
        if not points:
            raise ConfigError(f"controller.kind: {name!r} is not a controller; {_allowed()}")
        reference = points[0].value
    law = _import_law(reference, name)
    return LawKind(name, law)


_LAWS: dict[str, type] = {}


def _import_law(reference: str, name: str) -> type:
    from edrm.control._law import ControlLaw
    from edrm.errors import ConfigError

    cached = _LAWS.get(reference)
    if cached is not None:
        return cached
    module_name, _, attribute = reference.partition(":")
    try:
        module = _import_module(module_name)
    except Exception as error:  # the user's module: any error it raises on import is reported, not raised
        raise ConfigError(
            f"controller.kind: {name!r}: importing module {module_name!r} failed: {type(error).__name__}: {error}"
        ) from None
    target: Any = module
    for part in attribute.split("."):
        target = getattr(target, part, None)
        if target is None:
            raise ConfigError(f"controller.kind: {name!r}: module {module_name!r} has no {attribute!r}")
    if not (isinstance(target, type) and issubclass(target, ControlLaw)):
        raise ConfigError(
            f"controller.kind: {name!r} is a {type(target).__name__}, not a subclass of edrm.control.ControlLaw"
        )
    if target.voltages is ControlLaw.voltages:
        raise ConfigError(f"controller.kind: {name!r} does not define the law's voltages(...) function")
    _LAWS[reference] = target
    return target


def _import_module(module_name: str) -> Any:
    """``importlib.import_module``, trying the current folder last when the module is not found on ``sys.path``."""
    import os
    import sys

    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name is None or not module_name.startswith(error.name) or os.getcwd() in sys.path:
            raise
        sys.path.append(os.getcwd())
        return importlib.import_module(module_name)
