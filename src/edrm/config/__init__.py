"""Config: scenarios as typed, validated TOML (imported on first use, PEP 562)."""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_build": ["BuiltScenario", "build_scenario"],
        "_schema": ["Scenario"],
        "_toml": ["load_scenario", "scenario_from_toml", "scenario_to_toml"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.config._build import BuiltScenario, build_scenario
    from edrm.config._schema import Scenario
    from edrm.config._toml import load_scenario, scenario_from_toml, scenario_to_toml
