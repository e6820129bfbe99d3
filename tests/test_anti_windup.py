"""Anti-windup: voltage limits that hold, a limit that never binds changes nothing, bounded states under saturation."""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.config._build import build_scenario
from edrm.control import AntiWindup
from edrm.control._anti_windup import back_calculation_gains
from edrm.control._uncertainty_model import corrective_filter_matrices
from edrm.errors import ConfigError, SimulationError, SingularityError
from edrm.simulation import simulate_closed_loop

PAPER = edrm.scenarios.paper()
#: The stateful controllers, with what gives each one states to wind up.
STATEFUL = {
    "proposed": {},
    "inverse-dynamics-pd": {"controllers.inverse-dynamics-pd.integral_gain": 20.0},
    "adrc": {},
    "tde": {},
    "fourier-adaptive": {},
}


def readable(scenario):
    built = build_scenario(scenario)
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine="readable",
    )  # fmt: skip


def readable_partial(scenario):
    """The run, or what it computed before it stopped."""
    try:
        return readable(scenario)
    except SimulationError as error:
        return error.partial_result


def test_paper_at_12_volts_keeps_tracking_with_the_default_anti_windup():
    unlimited = readable(PAPER).metrics()
    limited = PAPER.with_({"simulation.voltage_limit": 12.0})
    assert limited.controller.anti_windup == "back-calculation"
    result = readable(limited)
    metrics = result.metrics()
    assert result.t[-1] == pytest.approx(10.0)  # it reaches the horizon
    assert np.max(np.abs(result.u)) <= 12.0
    assert metrics.saturated_fraction > 0.0  # the limit binds (in the start-up transient)
    assert metrics.rms_path_error_m <= 2.0 * unlimited.rms_path_error_m
    compiled = edrm.simulate(limited).metrics()  # the compiled core: the same run
    for key, value in metrics.items():
        assert compiled[key] == pytest.approx(value, rel=1e-9, abs=1e-300), key
    # after the transient it tracks as the unlimited run does
    late = result.t >= 2.0
    late_error = np.linalg.norm(result.h[late] - result.hd[late], axis=1)
    assert np.max(late_error) < 1e-3
    # without anti-windup the corrective filter winds up and the run ends at a singularity
    with pytest.raises(SingularityError):
        readable(limited.with_({"controller.anti_windup": "none"}))


@pytest.mark.parametrize("mode", ["back-calculation", "conditional"])
@pytest.mark.parametrize("kind", list(STATEFUL))
def test_every_stateful_controller_tracks_at_12_volts(kind, mode):
    scenario = PAPER.with_({
        "controller.kind": kind, **STATEFUL[kind], "simulation.voltage_limit": 12.0, "controller.anti_windup": mode,
        "simulation.duration": 4.0,
    })  # fmt: skip
    result = readable(scenario)
    assert result.t[-1] == pytest.approx(4.0)
    late = result.t >= 2.0
    assert np.max(np.linalg.norm(result.h[late] - result.hd[late], axis=1)) < 1e-3


@pytest.mark.parametrize("kind", [*STATEFUL, "smc-boundary-layer"])
def test_a_limit_that_never_binds_changes_nothing_bit_for_bit(kind):
    base = PAPER.with_({"controller.kind": kind, **STATEFUL.get(kind, {}), "simulation.duration": 0.5})
    free = readable(base)
    bound = readable(base.with_({"simulation.voltage_limit": 1e6}))
    assert np.max(np.abs(free.u)) < 1e6
    for name in ("u", "h", "q", "qd", "controller_state"):
        assert np.array_equal(getattr(free, name), getattr(bound, name)), name


#: Corrective filters of order 1 and 2, with a(s) stable (alpha = 0) and unstable (alpha_1 > 0), gains placed.
FILTERS = {
    "p=1, alpha=0": {
        "controller.alpha": [0.0], "controller.gains": {"method": "place", "poles": [[-60, 0], [-70, 0], [-80, 0]]},
    },
    "p=1, alpha=2 (unstable)": {
        "controller.alpha": [2.0], "controller.gains": {"method": "place", "poles": [[-60, 0], [-70, 0], [-80, 0]]},
    },
    "p=2, alpha=0": {
        "controller.alpha": [0.0, 0.0],
        "controller.gains": {"method": "place", "poles": [[-60, 0], [-70, 0], [-80, 0], [-90, 0]]},
    },
    "p=2, alpha=(2, -1) (unstable)": {
        "controller.alpha": [2.0, -1.0],
        "controller.gains": {"method": "place", "poles": [[-60, 0], [-70, 0], [-80, 0], [-90, 0]]},
    },
}  # fmt: skip
#: A long saturation: 3 V leaves the paper's arm saturated on nearly every sample of 3 s.
SATURATED = {"simulation.voltage_limit": 3.0, "simulation.duration": 3.0}


def growth(result, columns=slice(None)) -> float:
    """Max |state| over the second half of the run over max |state| over the first half (``columns`` of it)."""
    states = np.abs(result.controller_state[:, columns])
    half = states.shape[0] // 2
    return float(states[half:].max() / states[:half].max())


@pytest.mark.parametrize("mode", ["back-calculation", "conditional"])
@pytest.mark.parametrize("case", list(FILTERS))
def test_the_corrective_filter_stays_bounded_under_a_long_saturation(case, mode):
    scenario = PAPER.with_({**FILTERS[case], **SATURATED, "controller.anti_windup": mode})
    result = readable_partial(scenario)
    saturated = np.mean(np.any(np.abs(result.u) >= 3.0, axis=1))
    assert saturated > 0.9
    assert growth(result) < 2.0
    if "unstable" in case:  # without anti-windup the unstable filter's states grow without bound
        assert growth(readable_partial(scenario.with_({"controller.anti_windup": "none"}))) > 5.0


@pytest.mark.parametrize("kind", [k for k in STATEFUL if k != "proposed"])
def test_the_other_controllers_states_stay_bounded_under_a_long_saturation(kind):
    scenario = PAPER.with_({"controller.kind": kind, **STATEFUL[kind], **SATURATED})
    result = readable_partial(scenario)
    assert np.mean(np.any(np.abs(result.u) >= 3.0, axis=1)) > 0.9
    assert np.all(np.isfinite(result.controller_state))
    # TDE's history holds h_(k-1), h_(k-2) (bounded by the arm's reach) beside the remembered command v'_(k-1),
    # the part that can wind up: only that part is measured
    columns = slice(4, 6) if kind == "tde" else slice(None)
    assert growth(result, columns) < 2.0


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("alpha_1", [0.0, 2.0])
def test_back_calculation_places_every_saturated_pole_at_minus_one_over_the_tracking_time(p, alpha_1):
    alpha = np.zeros(p)
    alpha[0] = alpha_1
    a_f, _ = corrective_filter_matrices(alpha)
    mu_f = np.linspace(200.0, 50.0, p)
    gains = back_calculation_gains(a_f, mu_f, 0.02)
    # a p-fold eigenvalue is ill-conditioned to compute; the characteristic polynomial is not: (s + 50)^p
    characteristic = np.poly(a_f - np.outer(gains, mu_f))
    assert np.allclose(characteristic, np.poly(np.full(p, -50.0)), rtol=1e-9)


def test_back_calculation_without_observed_states_is_refused():
    a_f, _ = corrective_filter_matrices([0.0, 0.0])
    with pytest.raises(ConfigError, match=r"use controller\.anti_windup = 'conditional'"):
        back_calculation_gains(a_f, np.array([0.0, 0.0]), 0.01)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"controller.anti_windup": "clamp"}, "controller.anti_windup"),
        ({"controller.anti_windup_time": 0.0}, "controller.anti_windup_time"),
        ({"controller.anti_windup_time": -1.0}, "controller.anti_windup_time"),
        ({"simulation.voltage_limit": 0.0}, "simulation.voltage_limit"),
        ({"simulation.voltage_limit": -12.0}, "simulation.voltage_limit"),
    ],
)
def test_bad_anti_windup_input_is_a_clear_error(overrides, message):
    with pytest.raises(ConfigError, match=message):
        PAPER.with_(overrides)


def test_anti_windup_object_rejects_bad_values():
    with pytest.raises(ConfigError, match="'clamp' is not allowed; use one of 'back-calculation', 'conditional'"):
        AntiWindup("clamp")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="anti_windup_time: nan"):
        AntiWindup("conditional", float("nan"))


def test_the_compiled_cores_run_anti_windup():
    from edrm.simulation._compiled import unsupported_reason
    from edrm.simulation._compiled_chain import chain_unsupported_reason

    built = build_scenario(PAPER.with_({"simulation.voltage_limit": 12.0}))
    assert unsupported_reason(
        plant=built.plant, controller=built.controller, path=built.path, options=built.options
    ) is None  # fmt: skip
    chain = build_scenario(edrm.scenarios.ur5().with_({"simulation.voltage_limit": 6.0}))
    assert chain_unsupported_reason(
        plant=chain.plant, controller=chain.controller, path=chain.path, options=chain.options
    ) is None  # fmt: skip


def test_the_independent_mujoco_plant_keeps_tracking_at_12_volts_too():
    pytest.importorskip("mujoco")
    limited = PAPER.with_({"simulation.voltage_limit": 12.0, "simulation.plant_engine": "mujoco"})
    result = edrm.simulate(limited)
    assert result.t[-1] == pytest.approx(10.0)
    unlimited = edrm.simulate(PAPER.with_({"simulation.plant_engine": "mujoco"})).metrics()
    assert result.metrics().rms_path_error_m <= 2.0 * unlimited.rms_path_error_m
    with pytest.raises(SingularityError):  # and winds up without anti-windup, as on edrm's plant
        edrm.simulate(limited.with_({"controller.anti_windup": "none"}))
