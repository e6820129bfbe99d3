"""Monte Carlo workers started with "spawn": everything they get pickles, and the table is the same."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

import edrm

# some trials run away (wide Km spread, low runaway limit), the sensors are noisy and Kb is tied to
# Km: each worker must rebuild all of that from the pickled scenario
SCENARIO = edrm.scenarios.paper().with_({
    "simulation.duration": 0.3, "simulation.max_joint_speed": 2.0,
    "sensors.position_noise": 1e-4, "sensors.velocity_noise": 1e-3,
    "uncertainty.tie_kb_to_km": True,
    "uncertainty.parameters": {
        "Km": {"spread": 0.95}, "m2": {"spread": 0.9}, "R": {"distribution": "normal", "spread": 0.1},
    },
})  # fmt: skip


def assert_same_table(study, other):
    for name in ("trial_seeds", "parameters", "metrics", "status", "reason", "failure_time_s", "trial_indices"):
        np.testing.assert_array_equal(getattr(study, name), getattr(other, name), err_msg=name)


def test_spawn_gives_the_table_of_fork_and_of_one_worker():
    one = edrm.monte_carlo(SCENARIO, trials=10, seed=4, workers=1)
    assert 0 < one.failures < one.trials  # failed rows are compared too
    spawned = edrm.monte_carlo(SCENARIO, trials=10, seed=4, workers=2, start_method="spawn", _chunk_size=3)
    assert_same_table(spawned, one)
    if "fork" in multiprocessing.get_all_start_methods():
        forked = edrm.monte_carlo(SCENARIO, trials=10, seed=4, workers=2, start_method="fork", _chunk_size=3)
        assert_same_table(forked, one)
    assert multiprocessing.active_children() == []


def test_the_default_start_method_is_fork_where_there_is_one():
    from edrm.studies._montecarlo import _check_start_method

    expected = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    assert _check_start_method(None) == expected
    assert _check_start_method("spawn") == "spawn"
    with pytest.raises(edrm.ConfigError, match="start_method: 'fork-exec' is not allowed"):
        _check_start_method("fork-exec")
