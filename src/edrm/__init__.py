"""edrm: simulation and robust task-space control of electrically driven robot manipulators.

Quick use::

    import edrm
    result = edrm.simulate(edrm.scenarios.paper())
    print(result.metrics())
"""

from edrm import scenarios
from edrm._api import analyze, simulate
from edrm.config import Scenario, load_scenario
from edrm.errors import ConfigError, DivergenceError, EdrmError, SimulationError, SingularityError, WorkspaceError
from edrm.simulation import SimulationResult
from edrm.studies import ComparisonResult, MonteCarloResult, compare, monte_carlo, monte_carlo_trial

__version__ = "0.1.0"

__all__ = [
    "ComparisonResult",
    "ConfigError",
    "DivergenceError",
    "EdrmError",
    "MonteCarloResult",
    "Scenario",
    "SimulationError",
    "SimulationResult",
    "SingularityError",
    "WorkspaceError",
    "analyze",
    "compare",
    "load_scenario",
    "monte_carlo",
    "monte_carlo_trial",
    "scenarios",
    "simulate",
]
