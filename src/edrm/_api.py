"""The top-level entry points: simulate and analyse a scenario."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from edrm.analysis import AxisAnalysis, analyze_controller
from edrm.config import Scenario
from edrm.errors import ConfigError
from edrm.simulation import SimulationResult, simulate_closed_loop


def _require_scenario(scenario: object) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            "scenario: a Scenario is required (edrm.scenarios.paper() or edrm.load_scenario(path)), "
            f"got {type(scenario).__name__}"
        )
    return scenario


def simulate(scenario: Scenario, *, progress: Callable[[int, int], None] | None = None) -> SimulationResult:
    """Simulate a scenario.

    Parameters
    ----------
    scenario : Scenario
        E.g. ``edrm.scenarios.paper()`` or ``edrm.load_scenario("my.toml")``.
    progress : callable, optional
        ``progress(done, total)`` in control periods (for progress bars).

    Returns
    -------
    SimulationResult
        Logged arrays; ``.metrics()`` gives the summary.

    Raises
    ------
    DivergenceError, SingularityError
        If the run stops early (the error carries the partial result).
    ConfigError
        Before any work, when the run's logged arrays would not fit in memory (the message names
        ``simulation.duration`` and ``simulation.control_rate`` and the estimated size; a Monte
        Carlo study, which keeps only metrics, may still run it), or for an inconsistent scenario.
    """
    built = _require_scenario(scenario).build()
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, name=built.name, progress=progress,
    )  # fmt: skip


def analyze(scenario: Scenario, *, q_matrix: np.ndarray | None = None) -> tuple[AxisAnalysis, ...]:
    """Closed-loop eigenvalues, Lyapunov ``P`` and ultimate-bound factor per task axis (eq. 33-37).

    It analyses the paper's controller with the gains of ``controller.gains``, whichever
    ``controller.kind`` the scenario runs and whether or not its corrective term is on.

    Raises
    ------
    ConfigError
        When that design is not stable (the message of a run that uses it: the axis and the
        eigenvalues of Lambda - Psi mu), or for a ``q_matrix`` that is not symmetric positive definite.
    """
    from edrm.config._build import build_controller, require_stable_design

    built = _require_scenario(scenario).build()
    proposed = build_controller(scenario, "proposed", nominal=built.nominal, options=built.options)
    require_stable_design(proposed, method=scenario.controller.gains.method, analysis=True)
    if q_matrix is not None:
        try:
            q_matrix = np.array(q_matrix, dtype=float)
        except (TypeError, ValueError):
            size = proposed.alpha.size + 2
            raise ConfigError(
                f"q_matrix: {q_matrix!r} is not allowed; a symmetric positive definite {size} x {size} matrix "
                "is required"
            ) from None
    return analyze_controller(proposed, q_matrix=q_matrix)
