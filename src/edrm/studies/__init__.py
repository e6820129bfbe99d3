"""Studies: Monte Carlo robustness over sampled true plants."""

from edrm.studies._compare import ComparisonResult, compare, parse_controller_names
from edrm.studies._montecarlo import (
    MonteCarloResult,
    TrialOutcome,
    monte_carlo,
    monte_carlo_trial,
    resimulate_trial,
    trial_seeds,
)

__all__ = ["ComparisonResult", "MonteCarloResult", "compare", "parse_controller_names", "TrialOutcome", "monte_carlo", "monte_carlo_trial", "resimulate_trial", "trial_seeds"]
