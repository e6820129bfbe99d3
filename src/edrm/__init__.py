"""edrm: simulation and robust task-space control of electrically driven robot manipulators.

Quick use::

    import edrm
    result = edrm.simulate(edrm.scenarios.paper())
    print(result.metrics())

The public names are imported on first use (PEP 562), so ``import edrm`` and ``edrm --help`` do
not load python-control, numba or matplotlib; ``from edrm import simulate`` works as usual.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach
from edrm._version import __version__ as __version__

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_api": ["analyze", "simulate"],
        "_check": ["ControllerCheck", "check_controller"],
        "_starter": ["new_scenario"],
        "config": ["Scenario", "load_scenario"],
        "errors": [
            "ConfigError", "DivergenceError", "EdrmError", "SimulationError", "SingularityError", "WorkspaceError",
        ],
        "simulation": ["SimulationResult"],
        "studies": [
            "ComparisonResult", "MonteCarloResult", "TuningResult", "compare", "monte_carlo", "monte_carlo_trial",
            "sweep", "tune",
        ],
    },
    submodules=["plotting", "scenarios"],
)  # fmt: skip

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm import plotting, scenarios
    from edrm._api import analyze, simulate
    from edrm._check import ControllerCheck, check_controller
    from edrm._starter import new_scenario
    from edrm.config import Scenario, load_scenario
    from edrm.errors import ConfigError, DivergenceError, EdrmError, SimulationError, SingularityError, WorkspaceError
    from edrm.simulation import SimulationResult
    from edrm.studies import (
        ComparisonResult,
        MonteCarloResult,
        TuningResult,
        compare,
        monte_carlo,
        monte_carlo_trial,
        sweep,
        tune,
    )
