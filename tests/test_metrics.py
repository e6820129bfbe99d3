"""The metrics, in particular ``saturated_fraction``: closed forms, hand counts, readable = compiled."""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.analysis import METRIC_KEYS, compute_metrics
from edrm.simulation import simulate_closed_loop


def _run(scenario, engine):
    built = scenario.build()
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine=engine,
    )  # fmt: skip


def test_saturated_fraction_sits_between_total_variation_and_final_time():
    index = METRIC_KEYS.index("saturated_fraction")
    assert METRIC_KEYS[index - 1] == "voltage_total_variation_V"
    assert METRIC_KEYS[index + 1] == "final_time_s"


def test_compute_metrics_counts_samples_with_any_motor_at_the_limit():
    u = np.array([[1.0, 0.0], [2.0, -2.0], [0.5, 0.5], [-2.0, 1.0], [1.999, -1.5]])
    t = np.arange(5) * 1e-3
    zeros = np.zeros((5, 2))
    # samples 1 and 3 have a motor at |u| = 2 (sample 1 both, counted once)
    assert compute_metrics(t=t, h=zeros, hd=zeros, path=zeros, u=u, voltage_limit=2.0).saturated_fraction == 2 / 5
    assert compute_metrics(t=t, h=zeros, hd=zeros, path=zeros, u=u).saturated_fraction == 0.0
    assert compute_metrics(t=t, h=zeros, hd=zeros, path=zeros, u=u, voltage_limit=0.5).saturated_fraction == 1.0


@pytest.mark.parametrize("engine", ["compiled", "readable"])
def test_no_limit_gives_zero(engine):
    result = _run(edrm.scenarios.paper().with_({"simulation.duration": 0.2}), engine)
    assert result.voltage_limit is None
    assert result.metrics().saturated_fraction == 0.0


@pytest.mark.parametrize("engine", ["compiled", "readable"])
def test_a_limit_below_the_gravity_load_saturates_every_sample(engine):
    # 1 mV cannot hold the arm against gravity: the controller asks for volts at every sample
    scenario = edrm.scenarios.paper().with_(
        {"simulation.duration": 0.05, "simulation.voltage_limit": 1e-3, "controller.anti_windup": "none"}
    )
    result = _run(scenario, engine)
    assert result.t.size == 51
    assert result.metrics().saturated_fraction == 1.0
    # with one sample of delay nothing is applied at t = 0: every sample but the first is at the limit
    delayed = _run(scenario.with_({"simulation.computation_delay": True}), engine)
    np.testing.assert_array_equal(delayed.u[0], [0.0, 0.0])
    assert delayed.metrics().saturated_fraction == 50 / 51


CASES = {
    "15 V": {"simulation.voltage_limit": 15.0, "controller.anti_windup": "none"},
    "15 V, delay": {
        "simulation.voltage_limit": 15.0,
        "controller.anti_windup": "none",
        "simulation.computation_delay": True,
    },
    "20 V, inductance": {"simulation.voltage_limit": 20.0, "controller.anti_windup": "none", "motors.L": 1e-3},
    "18 V, adrc": {"simulation.voltage_limit": 18.0, "controller.anti_windup": "none", "controller.kind": "adrc"},
}


@pytest.mark.parametrize("changes", CASES.values(), ids=CASES.keys())
def test_saturated_fraction_is_the_hand_count_and_the_same_on_both_paths(changes):
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 1.0, **changes})
    limit = changes["simulation.voltage_limit"]
    compiled, readable = _run(scenario, "compiled"), _run(scenario, "readable")
    for result in (compiled, readable):
        # clipping gives exactly +/- the limit: count those samples from the logged (applied) voltages
        at_limit = np.count_nonzero(np.any(np.abs(result.u) == limit, axis=1))
        assert result.metrics().saturated_fraction == at_limit / result.t.size
    assert compiled.metrics().saturated_fraction == readable.metrics().saturated_fraction
    assert 0.0 < compiled.metrics().saturated_fraction < 1.0  # some samples clipped, some not: the count is a real test


def test_monte_carlo_rows_carry_the_saturated_fraction_of_each_trial():
    from edrm.studies import resimulate_trial

    scenario = edrm.scenarios.paper().with_(
        {"simulation.duration": 0.5, "simulation.voltage_limit": 16.0, "controller.anti_windup": "none"}
    )
    study = edrm.monte_carlo(scenario, trials=3, seed=4, workers=1)
    column = study.metric("saturated_fraction")
    for trial in range(3):
        rerun = resimulate_trial(scenario, seed=int(study.trial_seeds[trial])).metrics()
        assert column[trial] == rerun.saturated_fraction  # a count over the same samples: exact
        # the study sums on the fly, the rerun averages its logged arrays: the same up to round-off
        assert study.metric("rms_task_error_m")[trial] == pytest.approx(rerun.rms_task_error_m, rel=1e-12)
    assert len(set(column)) == 3  # each trial's own count (here 0.124, 0.0998 and 0: the third plant stays below 16 V)
