"""Config: scenarios as typed, validated TOML."""

from edrm.config._build import BuiltScenario, build_scenario
from edrm.config._schema import Scenario
from edrm.config._toml import load_scenario, scenario_from_toml, scenario_to_toml

__all__ = ["BuiltScenario", "Scenario", "build_scenario", "load_scenario", "scenario_from_toml", "scenario_to_toml"]
