"""Search spaces for gain tuning: which gains of a controller a tuner may change, and within which bounds.

Each controller module declares its own space next to the controller (its ``search_space(scenario)``);
:func:`search_space` finds it by the controller's name through the controller registry. ``a0`` and ``a1`` set
the reference model (eq. 16) that every controller tracks, so no space contains them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.control._scenario_view import ScenarioSections

Scale = Literal["log", "linear"]


@dataclass(frozen=True)
class TunedGain:
    """One coordinate of a search space.

    Attributes
    ----------
    name : str
        Short name (``--bound NAME=LOWER:UPPER``), e.g. ``"observer_bandwidth"`` or ``"omega_1"``.
    lower, upper : float
        Bounds, in the gain's unit; ``lower < upper`` (both > 0 on a log scale).
    scale : {"log", "linear"}
        How the tuner moves between the bounds: in log(value) or in value.
    unit : str
        SI unit of the value, "" for none.
    key : str or None
        The dotted scenario key the value is written to, or None where the space maps its values to keys
        itself (the paper's controller: poles to ``controller.gains``).
    """

    name: str
    lower: float
    upper: float
    scale: Scale
    unit: str = ""
    key: str | None = None

    def __post_init__(self) -> None:
        lower, upper = float(self.lower), float(self.upper)
        if not (math.isfinite(lower) and math.isfinite(upper)) or lower >= upper:
            raise ConfigError(
                f"bound of {self.name}: [{self.lower!r}, {self.upper!r}] is not allowed; finite lower < upper "
                "is required"
            )
        if self.scale == "log" and lower <= 0:
            raise ConfigError(
                f"bound of {self.name}: [{self.lower!r}, {self.upper!r}] is not allowed; {self.name} is searched "
                "on a log scale, so lower > 0 is required"
            )
        if self.scale not in ("log", "linear"):
            raise ConfigError(f"scale of {self.name}: {self.scale!r} is not allowed; use 'log' or 'linear'")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    def to_unit(self, value: float) -> float:
        """``value`` as a position in [0, 1] between the bounds (clipped into them)."""
        value = min(max(float(value), self.lower), self.upper)
        if self.scale == "log":
            return (math.log(value) - math.log(self.lower)) / (math.log(self.upper) - math.log(self.lower))
        return (value - self.lower) / (self.upper - self.lower)

    def from_unit(self, position: float) -> float:
        """The value at a position in [0, 1] (clipped into it)."""
        position = min(max(float(position), 0.0), 1.0)
        if self.scale == "log":
            return math.exp(math.log(self.lower) + position * (math.log(self.upper) - math.log(self.lower)))
        return self.lower + position * (self.upper - self.lower)


def _scalar(value: Any) -> float:
    """One value of a gain given per task axis: the number, or the geometric mean of a list (one value is tuned)."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    return float(np.exp(np.mean(np.log(values)))) if np.all(values > 0) else float(np.mean(values))


@dataclass(frozen=True)
class SearchSpace:
    """The gains a tuner changes for one controller.

    Attributes
    ----------
    controller : str
        The controller's name (``controller.kind``).
    gains : tuple of TunedGain
    to_changes : callable or None
        ``to_changes(values) -> {dotted key: value}`` for :meth:`edrm.Scenario.with_`; None: each gain's ``key``
        takes its value. A module-level function, so that the space pickles.
    from_scenario : callable or None
        ``from_scenario(scenario) -> {name: value}``: the scenario's own gains in this space's coordinates; None:
        each gain's ``key`` is read (a per-axis list gives its geometric mean: one value serves every axis).
    """

    controller: str
    gains: tuple[TunedGain, ...]
    to_changes: Callable[[Mapping[str, float]], dict[str, Any]] | None = None
    from_scenario: Callable[[ScenarioSections], dict[str, float]] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The gains' names, in order."""
        return tuple(gain.name for gain in self.gains)

    def changes(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The scenario changes (dotted keys) that set these gain values."""
        if self.to_changes is not None:
            return self.to_changes(values)
        return {str(gain.key): float(values[gain.name]) for gain in self.gains}

    def current(self, scenario: ScenarioSections) -> dict[str, float]:
        """The scenario's own gains in this space's coordinates (they may lie outside the bounds)."""
        if self.from_scenario is not None:
            return self.from_scenario(scenario)
        data = cast(Any, scenario).model_dump(mode="json", by_alias=True)  # a pydantic Scenario
        values = {}
        for gain in self.gains:
            values[gain.name] = _scalar(_value_at(scenario, data, str(gain.key)))
        return values

    def with_bounds(self, bounds: Mapping[str, tuple[float, float]] | None) -> SearchSpace:
        """A copy with some gains' bounds replaced, ``{name: (lower, upper)}``.

        Raises
        ------
        ConfigError
            A name the space does not have, or bounds that are not ``lower < upper``.
        """
        if not bounds:
            return self
        unknown = [name for name in bounds if name not in self.names]
        if unknown:
            raise ConfigError(
                f"bound: {', '.join(map(repr, unknown))} is not a gain of {self.controller}'s search space; "
                f"its gains: {', '.join(self.names)}"
            )
        gains = []
        for gain in self.gains:
            if gain.name in bounds:
                pair = bounds[gain.name]
                if not isinstance(pair, (tuple, list)) or len(pair) != 2:
                    raise ConfigError(f"bound of {gain.name}: {pair!r} is not allowed; (lower, upper) is required")
                gain = replace(gain, lower=pair[0], upper=pair[1])
            gains.append(gain)
        return replace(self, gains=tuple(gains))

    def describe(self) -> list[dict[str, Any]]:
        """The gains as rows (name, lower, upper, scale, unit, key) for summaries and docs."""
        return [
            {"name": g.name, "lower": g.lower, "upper": g.upper, "scale": g.scale, "unit": g.unit, "key": g.key}
            for g in self.gains
        ]


def search_space(scenario: ScenarioSections, controller: str | None = None) -> SearchSpace:
    """The search space of ``controller`` (default: ``scenario.controller.kind``) for this scenario.

    The space each controller module declares, found through the controller registry
    (:data:`edrm.control._registry.CONTROLLER_KINDS`). The paper's controller's space depends on the scenario (the
    order p of its uncertainty model).

    Raises
    ------
    ConfigError
        An unknown controller, or one with nothing to tune in this scenario.
    """
    from edrm.control._registry import resolve_kind

    name = scenario.controller.kind if controller is None else controller
    space: SearchSpace = resolve_kind(name).search_space(scenario)  # a ControlLaw's: its search_space(kind)
    return space


def _value_at(scenario: ScenarioSections, data: dict[str, Any], key: str) -> Any:
    """The scenario's value of dotted ``key``; a ControlLaw's parameter left out of the table is its default."""
    target: Any = data
    parts = key.split(".")
    for index, part in enumerate(parts):
        if isinstance(target, dict) and part in target:
            target = target[part]
            continue
        if parts[:2] == ["controller", "parameters"] and index == 2:
            from edrm.control._registry import resolve_kind

            kind: Any = resolve_kind(scenario.controller.kind)
            law = getattr(kind, "law", None)
            if law is not None:
                model = law.Parameters.model_validate(dict(scenario.controller.parameters))
                return getattr(model, part)
        raise ConfigError(f"{key}: the scenario has no such key (the search space names it)")
    return target
