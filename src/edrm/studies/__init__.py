"""Studies: Monte Carlo robustness over sampled true plants, controller comparisons (imported on first use).

Importing a study module loads the compiled core (numba); the package itself does not.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_compare": ["ComparisonResult", "compare", "parse_controller_names"],
        "_montecarlo": [
            "MonteCarloResult", "TrialOutcome", "monte_carlo", "monte_carlo_trial", "resimulate_trial",
            "trial_noise_seed", "trial_seeds",
        ],
        "_sweep": ["SweepResult", "read_sweep", "sweep"],
        "_tune": ["Assessment", "TuningResult", "tune"],
        "_objective": ["Constraint", "Objective", "Statistic", "parse_constraint", "parse_objective"],
    },
)  # fmt: skip

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.studies._compare import ComparisonResult, compare, parse_controller_names
    from edrm.studies._montecarlo import (
        MonteCarloResult,
        TrialOutcome,
        monte_carlo,
        monte_carlo_trial,
        resimulate_trial,
        trial_noise_seed,
        trial_seeds,
    )
    from edrm.studies._objective import Constraint, Objective, Statistic, parse_constraint, parse_objective
    from edrm.studies._sweep import SweepResult, read_sweep, sweep
    from edrm.studies._tune import Assessment, TuningResult, tune
