"""A Scenario pickles and deep-copies to an equal, still immutable scenario (Monte Carlo "spawn" workers need it)."""

from __future__ import annotations

import copy
import pickle

import pydantic
import pytest

import edrm
from edrm.config._sections import FrozenDict, FrozenList

# every section away from its default
EVERYTHING = edrm.scenarios.paper().with_({
    "name": "everything", "description": "every section changed",
    "arm": {"l1": 0.5, "l2": 0.6, "m1": 2.5, "m2": 1.5, "gravity": 9.0},
    "motors": {
        "R": [1.1, 1.2], "L": [1e-3, 2e-3], "Km": [0.031, 0.032], "Kb": 0.029, "Jm": [2e-6, 3e-6], "B": 2e-4,
        "r": [0.02, 0.01],
    },
    "payload": {"mass": 0.2},
    "friction": {"viscous": [0.1, 0.2], "coulomb": 0.05, "velocity_scale": 0.02},
    "load": {"kind": "sinusoid", "amplitude": [0.1, 0.2], "frequency": 2.0, "phase": 0.3},
    "nominal": {"factors": {"m1": 0.8, "R": 1.1}},
    "controller": {
        "kind": "smc", "a0": [7000.0, 7500.0], "a1": 70.0, "alpha": [0.0, -1.0], "corrective": False,
        "gains": {"method": "place", "poles": [[-40.0, 0.0], [-60.0, 0.0], [-116.0, 170.0], [-116.0, -170.0]]},
    },
    "path": {"kind": "point", "target": [0.55, 0.3]},
    "initial": {"elbow": "q2-negative", "q": [0.1, 1.2], "qd": [0.01, -0.02], "current": [0.1, 0.2]},
    "simulation": {
        "duration": 2.0, "control_rate": 2000.0, "substeps": 2, "voltage_limit": 30.0, "max_joint_speed": 50.0,
        "singularity_threshold": 2e-3, "computation_delay": True,
    },
    "sensors": {"encoder_counts": 4096, "position_noise": 1e-4, "velocity_noise": 1e-3, "noise_seed": 8},
    "uncertainty": {
        "tie_kb_to_km": True,
        "parameters": {
            "m2": {"distribution": "normal", "spread": 0.1, "lower": 0.8, "upper": 1.3}, "Km": {"spread": 0.2},
        },
    },
    "controllers": {
        "smc": {"surface_slope": [150.0, 160.0], "bound": 25.0}, "tde": {"kp": 30000.0},
        "adrc": {"observer_bandwidth": 700.0},
    },
})  # fmt: skip


def check_frozen(scenario: edrm.Scenario) -> None:
    assert isinstance(scenario.controller.alpha, FrozenList) and isinstance(scenario.nominal.factors, FrozenDict)
    with pytest.raises(TypeError, match="immutable"):
        scenario.controller.alpha.append(1.0)
    with pytest.raises(TypeError, match="immutable"):
        scenario.nominal.factors["m2"] = 0.5
    with pytest.raises(pydantic.ValidationError):
        scenario.simulation.duration = 3.0


@pytest.mark.parametrize("scenario", [edrm.scenarios.paper(), EVERYTHING], ids=["paper", "everything"])
def test_pickle_round_trip_gives_an_equal_frozen_scenario(scenario):
    for protocol in (2, pickle.DEFAULT_PROTOCOL, pickle.HIGHEST_PROTOCOL):
        copied = pickle.loads(pickle.dumps(scenario, protocol=protocol))
        assert copied == scenario and copied is not scenario
        assert copied.to_toml() == scenario.to_toml()
        check_frozen(copied)


@pytest.mark.parametrize("scenario", [edrm.scenarios.paper(), EVERYTHING], ids=["paper", "everything"])
def test_deepcopy_gives_an_equal_frozen_scenario(scenario):
    copied = copy.deepcopy(scenario)
    assert copied == scenario and copied.to_toml() == scenario.to_toml()
    assert copied.controller.alpha is not scenario.controller.alpha
    check_frozen(copied)
    assert copy.copy(scenario) == scenario


def test_every_section_of_the_test_scenario_differs_from_the_default():
    default = edrm.scenarios.paper()
    changed = [name for name in type(default).model_fields if getattr(EVERYTHING, name) != getattr(default, name)]
    # the built-in arm has one task (planar, x-y): a [task] or [orientation] (pose tasks) that differs needs a URDF
    # arm (tests/test_any_arm.py, tests/test_pose_task.py)
    assert changed == [name for name in type(default).model_fields if name not in ("task", "orientation")]
