"""The drives' current limit (motors.current_limit): currents that hold, anti-windup, both paths, bad input.

With L = 0 the limit bounds the voltage the drive applies; with L > 0 it is a hard limit on the current state.
"""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.config._build import build_scenario
from edrm.errors import ConfigError, SimulationError
from edrm.simulation import simulate_closed_loop

PAPER = edrm.scenarios.paper()


def run(scenario, engine):
    built = build_scenario(scenario)
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine=engine,
    )  # fmt: skip


def applied_currents(scenario, result) -> np.ndarray:
    """I = (u - Kb q' / r) / R at each sample (L = 0), shape (K, n), A."""
    plant = build_scenario(scenario).plant
    return (result.u - plant.Kb * result.qd / plant.r) / plant.R


@pytest.mark.parametrize("engine", ["compiled", "readable"])
def test_the_current_stays_within_the_limit_and_the_run_tracks(engine):
    scenario = PAPER.with_({"motors.current_limit": [8.0, 6.0], "simulation.duration": 3.0})
    result = run(scenario, engine)
    currents = applied_currents(scenario, result)
    assert np.all(np.abs(currents) <= np.array([8.0, 6.0]) * (1 + 1e-12))
    unlimited = run(PAPER.with_({"simulation.duration": 3.0}), engine)
    unlimited_currents = applied_currents(PAPER, unlimited)
    assert np.max(np.abs(unlimited_currents[:, 0])) > 8.0  # the limit binds
    late = result.t >= 2.0
    assert np.max(np.linalg.norm(result.h[late] - result.hd[late], axis=1)) < 1e-4


def test_without_anti_windup_a_binding_current_limit_winds_the_filter_up():
    with pytest.raises(SimulationError):
        edrm.simulate(PAPER.with_({"motors.current_limit": 8.0, "controller.anti_windup": "none"}))
    edrm.simulate(PAPER.with_({"motors.current_limit": 8.0}))  # the default anti-windup reaches 10 s


def test_saturated_fraction_counts_the_samples_at_the_current_limit():
    scenario = PAPER.with_({"motors.current_limit": 8.0, "simulation.duration": 1.0})
    result = run(scenario, "readable")
    currents = applied_currents(scenario, result)
    by_hand = np.count_nonzero(np.any(np.abs(np.abs(currents) - 8.0) <= 8.0 * 1e-9, axis=1)) / result.t.size
    assert result.metrics().saturated_fraction == pytest.approx(by_hand)
    assert by_hand > 0.0
    compiled = run(scenario, "compiled").metrics()
    assert compiled.saturated_fraction == result.metrics().saturated_fraction


@pytest.mark.parametrize("engine", ["compiled", "readable"])
def test_a_current_limit_that_never_binds_changes_nothing_bit_for_bit(engine):
    base = PAPER.with_({"simulation.duration": 0.5})
    free, bound = run(base, engine), run(base.with_({"motors.current_limit": 1e6}), engine)
    for name in ("u", "h", "q", "qd", "controller_state"):
        assert np.array_equal(getattr(free, name), getattr(bound, name)), name
    assert bound.metrics().saturated_fraction == 0.0


@pytest.mark.parametrize("engine", ["compiled", "readable"])
def test_with_inductance_the_current_state_never_exceeds_the_limit(engine):
    scenario = PAPER.with_({"motors.L": 1e-3, "motors.current_limit": [8.0, 6.0], "simulation.duration": 3.0})
    result = run(scenario, engine)
    assert result.currents is not None
    assert np.all(np.abs(result.currents) <= np.array([8.0, 6.0]))
    assert np.max(np.abs(result.currents[:, 0])) == pytest.approx(8.0)  # it reaches the limit and holds there
    late = result.t >= 2.0
    assert np.max(np.linalg.norm(result.h[late] - result.hd[late], axis=1)) < 1e-4
    assert result.metrics().saturated_fraction == pytest.approx(
        np.count_nonzero(np.any(np.abs(result.currents) >= np.array([8.0, 6.0]) * (1 - 1e-9), axis=1)) / result.t.size
    )


def test_continuous_time_control_holds_the_current_limit_too():
    for changes in ({"motors.current_limit": 8.0}, {"motors.current_limit": 8.0, "motors.L": 1e-3}):
        scenario = PAPER.with_({"simulation.control_mode": "continuous", "simulation.duration": 0.5, **changes})
        result = run(scenario, "auto")
        currents = result.currents if result.currents is not None else applied_currents(scenario, result)
        assert np.max(np.abs(currents)) <= 8.0 * (1 + 1e-12)


def test_the_mujoco_plant_refuses_a_current_limit_with_inductance():
    pytest.importorskip("mujoco")
    with pytest.raises(ConfigError, match=r"motors\.current_limit with L > 0"):
        PAPER.with_({"simulation.plant_engine": "mujoco", "motors.L": 1e-3, "motors.current_limit": 5.0})
    # with L = 0 the limit bounds the voltage, which the loop applies before MuJoCo steps
    PAPER.with_({"simulation.plant_engine": "mujoco", "motors.current_limit": 5.0})


CASES = {
    "paper, L > 0": (edrm.scenarios.paper, {"motors.L": 1e-3, "motors.current_limit": 6.0}),
    "paper, L > 0, conditional, fourier": (edrm.scenarios.paper, {
        "motors.L": 1e-3, "motors.current_limit": [5.0, 7.0], "controller.kind": "fourier-adaptive",
        "controller.anti_windup": "conditional",
    }),
    "ur5-position, L > 0": (edrm.scenarios.ur5_position, {"motors.L": 1e-3, "motors.current_limit": 3.0}),
    "paper, back-calculation": (edrm.scenarios.paper, {"motors.current_limit": 6.0}),
    "paper, conditional, voltage limit too": (edrm.scenarios.paper, {
        "motors.current_limit": [5.0, 7.0], "simulation.voltage_limit": 12.0, "controller.anti_windup": "conditional",
    }),
    "paper, adrc": (edrm.scenarios.paper, {"motors.current_limit": 5.0, "controller.kind": "adrc"}),
    "ur5-position": (edrm.scenarios.ur5_position, {"motors.current_limit": 3.0}),
    "ur5, pose, tde": (edrm.scenarios.ur5, {"motors.current_limit": 3.0, "controller.kind": "tde"}),
}  # fmt: skip


@pytest.mark.parametrize("name", CASES)
def test_compiled_matches_readable_under_a_current_limit(name):
    make, changes = CASES[name]
    scenario = make().with_({"simulation.duration": 1.0, **changes})
    compiled, readable = run(scenario, "compiled"), run(scenario, "readable")
    np.testing.assert_allclose(compiled.h, readable.h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.u, readable.u, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(readable.u))))
    scale = max(1.0, np.max(np.abs(readable.controller_state)))
    np.testing.assert_allclose(compiled.controller_state, readable.controller_state, rtol=0, atol=1e-9 * scale)
    for key, value in readable.metrics().items():
        assert compiled.metrics()[key] == pytest.approx(value, rel=1e-9, abs=1e-300), key


def test_monte_carlo_counts_the_current_limit_as_the_runs_do():
    from edrm.studies import resimulate_trial

    scenario = PAPER.with_({"motors.current_limit": 7.0, "simulation.duration": 0.5})
    study = edrm.monte_carlo(scenario, trials=4, seed=1, workers=1)
    column = study.metric("saturated_fraction")
    assert np.all(column > 0.0)
    for row in range(study.trials):
        again = resimulate_trial(scenario, seed=int(study.trial_seeds[row])).metrics()
        assert again.saturated_fraction == pytest.approx(column[row], rel=1e-12)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"motors.current_limit": 0.0}, "motors.current_limit"),
        ({"motors.current_limit": -2.0}, "motors.current_limit"),
        ({"motors.current_limit": [1.0, 2.0, 3.0]}, "motors.current_limit"),
        ({"motors.current_limit": 5.0, "simulation.computation_delay": True}, "simulation.computation_delay"),
    ],
)
def test_bad_current_limits_are_clear_errors(overrides, message):
    with pytest.raises(ConfigError, match=message):
        build_scenario(PAPER.with_(overrides))
