"""Scenario config: TOML files read into typed, validated models.

Requirement: "A scenario is a TOML file read into typed models: unknown keys, wrong types and
out-of-range values are errors that name the key, the value and what is allowed."

Every error test checks, by substring, that the single :class:`edrm.ConfigError` raised names
the dotted key, the offending value (its repr) where there is one, and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pydantic
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import edrm
from edrm.config import scenario_from_toml
from edrm.control import lqr_gains, uncertainty_model_matrices

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    file = tmp_path / name
    file.write_text(text, encoding="utf-8")
    return file


def load_text(tmp_path: Path, text: str) -> edrm.Scenario:
    return edrm.load_scenario(write(tmp_path, text))


def config_error(tmp_path: Path, text: str) -> edrm.ConfigError:
    """The ConfigError that loading ``text`` from a file raises (and nothing else)."""
    with pytest.raises(edrm.ConfigError) as info:
        load_text(tmp_path, text)
    return info.value


def with_error(changes: dict) -> edrm.ConfigError:
    with pytest.raises(edrm.ConfigError) as info:
        edrm.scenarios.paper().with_(changes)
    return info.value


def assert_mentions(message: str, *parts: str) -> None:
    missing = [part for part in parts if part not in message]
    assert not missing, f"message lacks {missing!r}:\n{message}"


def assert_clean(error: BaseException) -> None:
    """Only a ConfigError, with no chained numpy/pydantic exception and no internals in the text."""
    assert type(error) is edrm.ConfigError
    assert isinstance(error, ValueError)
    assert isinstance(error, edrm.EdrmError)
    assert not isinstance(error, pydantic.ValidationError)
    assert error.__cause__ is None
    assert error.__context__ is None or error.__suppress_context__
    message = str(error)
    for leak in ("Traceback", "np.float64", "np.complex128", "array(", "dtype", "pydantic", "errors.pydantic.dev"):
        assert leak not in message, f"{leak!r} leaks into the message:\n{message}"


PAPER_SECTIONS = ("arm", "motors", "friction", "load", "nominal", "controller", "path", "initial", "simulation")


# --------------------------------------------------------------------------------------------
# 1. the paper preset and its TOML round trip
# --------------------------------------------------------------------------------------------


def test_paper_round_trips_through_a_file(tmp_path):
    original = edrm.scenarios.paper()
    file = write(tmp_path, original.to_toml())
    loaded = edrm.load_scenario(file)
    assert loaded == original
    assert loaded.to_toml() == original.to_toml()
    # str paths are accepted too
    assert edrm.load_scenario(str(file)) == original


def test_paper_toml_holds_the_papers_values():
    data = tomllib.loads(edrm.scenarios.paper().to_toml())
    arm, motors, controller, path, sim = (
        data["arm"],
        data["motors"],
        data["controller"],
        data["path"],
        data["simulation"],
    )
    assert data["name"] == "paper"
    assert arm["kind"] == "two-link-planar"
    assert (arm["l1"], arm["l2"], arm["m1"], arm["m2"]) == (0.4318, 0.6491, 3, 1)
    assert motors["B"] == 1e-4
    assert motors["R"] == 1
    assert motors["Jm"] == 1e-6
    assert motors["Km"] == motors["Kb"] == 0.03
    assert motors["r"] == 0.01
    assert motors["L"] == 0
    assert controller["kind"] == "proposed"
    assert (controller["a0"], controller["a1"]) == (8000, 80)
    assert controller["alpha"] == [0]
    assert controller["corrective"] is True
    assert controller["gains"] == {"method": "given", "mu": [236.465, 5.6916, 0.0245]}
    assert path["kind"] == "circle"
    assert path["center"] == [0.35, 0.35]
    assert path["radius"] == 0.15
    assert path["angular_rate"] == pytest.approx(math.pi, rel=1e-15)
    assert sim["duration"] == 10
    assert sim["control_rate"] == 1000
    assert sim["control_mode"] == "sampled"
    assert "voltage_limit" not in sim  # no limit: TOML has no null
    assert data["nominal"]["factors"] == {name: 0.7 for name in ("m1", "m2", "B", "R", "Jm", "Km", "Kb")}
    assert data["load"] == {"kind": "none"}


def test_paper_builds_the_papers_plant_and_nominal_model():
    built = edrm.scenarios.paper().build()
    plant, nominal = built.plant, built.nominal
    assert plant.arm.l1 == 0.4318 and plant.arm.m1 == 3.0
    np.testing.assert_allclose(plant.R, [1.0, 1.0])
    np.testing.assert_allclose(nominal.R, [0.7, 0.7])
    np.testing.assert_allclose(nominal.Km, [0.021, 0.021])
    assert nominal.arm.m1 == pytest.approx(2.1) and nominal.arm.m2 == pytest.approx(0.7)
    assert nominal.arm.l1 == plant.arm.l1  # not scaled
    np.testing.assert_allclose(built.controller.mu, [[236.465, 5.6916, 0.0245]] * 2)
    assert built.options.duration == 10.0 and built.options.control_rate == 1000.0


#: A file with a value other than the paper's for every key the built objects take (so a key a builder ignored
#: would leave the paper's value and fail below).
EVERY_VALUE = """
[arm]
l1 = 0.5
l2 = 0.55
m1 = 2.5
m2 = 1.25
[motors]
R = [1.5, 2.0]
L = [1e-3, 2e-3]
Km = [0.04, 0.05]
Kb = [0.045, 0.055]
Jm = [2e-6, 3e-6]
B = [2e-4, 3e-4]
r = [0.02, 0.025]
[friction]
viscous = [0.1, 0.2]
coulomb = [0.01, 0.02]
velocity_scale = 0.05
[load]
kind = "sinusoid"
amplitude = [0.1, 0.2]
frequency = 2.5
phase = 0.3
[nominal.factors]
R = 0.5
m2 = 0.8
[controller]
a0 = [9000.0, 7000.0]
a1 = [90.0, 70.0]
[controller.gains]
mu = [200.0, 5.0, 0.02]
[path]
center = [0.4, 0.3]
radius = 0.1
angular_rate = 2.0
phase = 0.25
[initial]
qd = [0.1, -0.2]
current = [0.5, -0.5]
[simulation]
duration = 0.5
control_rate = 2000
substeps = 3
voltage_limit = 30.0
max_joint_speed = 40.0
singularity_threshold = 0.002
"""


def test_every_value_of_a_file_reaches_the_built_objects(tmp_path):
    built = load_text(tmp_path, EVERY_VALUE).build()
    plant, nominal, controller, options = built.plant, built.nominal, built.controller, built.options
    assert (plant.arm.l1, plant.arm.l2, plant.arm.m1, plant.arm.m2) == (0.5, 0.55, 2.5, 1.25)
    motors = {"R": [1.5, 2.0], "L": [1e-3, 2e-3], "Km": [0.04, 0.05], "Kb": [0.045, 0.055], "Jm": [2e-6, 3e-6],
              "B": [2e-4, 3e-4], "r": [0.02, 0.025]}  # fmt: skip
    for name, values in motors.items():
        assert [getattr(motor, name) for motor in plant.motors] == values, name
    np.testing.assert_array_equal(plant.friction.viscous, [0.1, 0.2])
    np.testing.assert_array_equal(plant.friction.coulomb, [0.01, 0.02])
    assert plant.friction.velocity_scale == 0.05
    # the load's frequency is in Hz: amplitude sin(2 pi frequency t + phase)
    np.testing.assert_allclose(plant.load.torque(0.1), np.array([0.1, 0.2]) * np.sin(2 * np.pi * 2.5 * 0.1 + 0.3))
    # the nominal model scales the named parameters only; the others are the plant's
    np.testing.assert_allclose([motor.R for motor in nominal.motors], [0.75, 1.0])
    assert nominal.arm.m2 == pytest.approx(1.0) and nominal.arm.m1 == 2.5
    assert [motor.Km for motor in nominal.motors] == motors["Km"]
    np.testing.assert_array_equal(controller.a0, [9000.0, 7000.0])
    np.testing.assert_array_equal(controller.a1, [90.0, 70.0])
    np.testing.assert_array_equal(built.reference_model.a0, [9000.0, 7000.0])
    np.testing.assert_array_equal(built.reference_model.a1, [90.0, 70.0])
    np.testing.assert_array_equal(controller.mu, [[200.0, 5.0, 0.02]] * 2)
    path = built.path
    assert (path.radius, path.angular_rate, path.phase) == (0.1, 2.0, 0.25)
    np.testing.assert_allclose(path.position(0.5), [0.4 + 0.1 * np.cos(1.25), 0.3 + 0.1 * np.sin(1.25)])
    # the start: on the path, at the given joint speeds and currents (the state is q, q', i with inductance)
    np.testing.assert_allclose(plant.arm.forward_kinematics(built.initial_state[:2]), path.position(0.0), atol=1e-12)
    np.testing.assert_array_equal(built.initial_state[2:], [0.1, -0.2, 0.5, -0.5])
    assert (options.duration, options.control_rate, options.period, options.substeps) == (0.5, 2000.0, 5e-4, 3)
    assert (options.voltage_limit, options.max_joint_speed, options.singularity_threshold) == (30.0, 40.0, 0.002)


ROUND_TRIP_CHANGES = [
    {"path": {"kind": "point", "target": [0.5, 0.3]}},
    {"load": {"kind": "step", "level": [0.1, 0.2], "start_time": 0.5}},
    {"load": {"kind": "sinusoid", "amplitude": 0.1, "frequency": 2.0, "phase": 0.3}},
    {"controller.gains": {"method": "lqr", "q_diagonal": [1.0, 1.0, 1.0], "r_weight": 2.0}},
    {"controller.gains": {"method": "place", "poles": [[-10.0, 2.0], [-10.0, -2.0], [-30.0, 0.0]]}},
    {"simulation.voltage_limit": 24.0, "simulation.control_mode": "continuous", "simulation.substeps": 4},
    {"initial.q": [0.1, 1.2], "initial.elbow": "q2-negative"},
    {"motors.R": [1.0, 1.5], "motors.L": [1e-3, 2e-3], "friction.viscous": [0.1, 0.2]},
    {"controller.a0": [8000.0, 4000.0], "controller.corrective": False},
    {"nominal.factors": {}},
    {"name": "custom", "description": 'quotes " and \\ and unicode: µ'},
]


@pytest.mark.parametrize("changes", ROUND_TRIP_CHANGES, ids=lambda c: ",".join(c))
def test_modified_scenarios_round_trip(tmp_path, changes):
    scenario = edrm.scenarios.paper().with_(changes)
    assert edrm.load_scenario(write(tmp_path, scenario.to_toml())) == scenario


# --------------------------------------------------------------------------------------------
# 2. partial files take the paper's defaults; tagged sections; designed gains
# --------------------------------------------------------------------------------------------


def test_empty_file_is_the_paper_scenario(tmp_path):
    loaded = load_text(tmp_path, "")
    paper = edrm.scenarios.paper()
    assert loaded.name == "scenario"  # a file without a name is named after itself (scenario.toml)
    assert loaded.model_dump(exclude={"description", "name"}) == paper.model_dump(exclude={"description", "name"})


@pytest.mark.parametrize(
    ("text", "section", "expected"),
    [
        ("[simulation]\nduration = 0.05\n", "simulation", {"duration": 0.05}),
        ("[motors]\nR = 2.0\n", "motors", {"R": 2.0}),
        ("[arm]\nm2 = 1.5\n", "arm", {"m2": 1.5}),
        ('[initial]\nelbow = "q2-negative"\n', "initial", {"elbow": "q2-negative"}),
        ("[controller]\na1 = 60.0\n", "controller", {"a1": 60.0}),
        ("[nominal.factors]\nR = 0.5\n", "nominal", {"factors": {"R": 0.5}}),
    ],
)
def test_partial_file_takes_paper_defaults_for_the_rest(tmp_path, text, section, expected):
    loaded = load_text(tmp_path, 'name = "partial"\n' + text)
    paper = edrm.scenarios.paper()
    assert loaded.name == "partial"
    dumped = getattr(loaded, section).model_dump()
    for key, value in expected.items():
        assert dumped[key] == value
    untouched = {key: value for key, value in getattr(paper, section).model_dump().items() if key not in expected}
    assert {key: dumped[key] for key in untouched} == untouched
    for other in PAPER_SECTIONS:
        if other != section:
            assert getattr(loaded, other) == getattr(paper, other), other


def test_path_without_kind_is_a_circle(tmp_path):
    loaded = load_text(tmp_path, "[path]\nradius = 0.2\n")
    assert loaded.path.kind == "circle"
    assert loaded.path.radius == 0.2
    assert loaded.path.center == [0.35, 0.35]
    assert loaded.path.angular_rate == pytest.approx(math.pi)
    np.testing.assert_allclose(loaded.build().path.position(0.0), [0.55, 0.35])


def test_point_path(tmp_path):
    loaded = load_text(tmp_path, '[path]\nkind = "point"\ntarget = [0.5, 0.3]\n')
    built = loaded.build()
    np.testing.assert_allclose(built.path.position(0.0), [0.5, 0.3])
    np.testing.assert_allclose(built.plant.arm.forward_kinematics(built.initial_state[:2]), [0.5, 0.3], atol=1e-12)


@pytest.mark.parametrize(
    ("level_text", "level"), [("[0.1, 0.2]", [0.1, 0.2]), ("0.1", [0.1, 0.1]), ("[-0.1, 0]", [-0.1, 0.0])]
)
def test_step_load(tmp_path, level_text, level):
    loaded = load_text(tmp_path, f'[load]\nkind = "step"\nlevel = {level_text}\n')
    assert loaded.load.kind == "step"
    assert loaded.load.start_time == 0.0
    load = loaded.build().plant.load
    np.testing.assert_allclose(load.torque(0.0), level)


def test_sinusoid_load(tmp_path):
    loaded = load_text(tmp_path, '[load]\nkind = "sinusoid"\namplitude = [0.1, 0.2]\nfrequency = 0.25\n')
    load = loaded.build().plant.load
    np.testing.assert_allclose(load.torque(1.0), [0.1, 0.2], atol=1e-12)  # sin(pi/2)


def test_per_joint_lists(tmp_path):
    loaded = load_text(tmp_path, "[motors]\nR = [1.0, 1.5]\nL = [1e-3, 2e-3]\n[controller]\na0 = [8000.0, 4000.0]\n")
    built = loaded.build()
    np.testing.assert_allclose(built.plant.R, [1.0, 1.5])
    np.testing.assert_allclose(built.plant.L, [1e-3, 2e-3])
    assert built.plant.has_inductance
    assert built.initial_state.size == 6  # q, q', currents
    np.testing.assert_allclose(built.controller.a0, [8000.0, 4000.0])


def _closed_loop_eigenvalues(a0, a1, alpha, mu):
    lam, psi = uncertainty_model_matrices(a0, a1, alpha)
    return np.linalg.eigvals(lam - psi @ np.asarray(mu, dtype=float).reshape(1, -1))


def _sorted(values):
    values = np.asarray(values, dtype=complex)
    return values[np.lexsort((values.imag, values.real))]


@pytest.mark.parametrize(
    ("alpha", "q_diagonal", "r_weight"),
    [([0.0], [1.0, 1.0, 1.0], 1.0), ([0.0], [100.0, 1.0, 0.0], 0.5), ([0.5, 0.1], [1.0, 2.0, 3.0, 4.0], 1.0)],
)
def test_lqr_gains_from_toml(tmp_path, alpha, q_diagonal, r_weight):
    text = (
        f"[controller]\nalpha = {alpha}\n"
        f'[controller.gains]\nmethod = "lqr"\nq_diagonal = {q_diagonal}\nr_weight = {r_weight}\n'
    )
    loaded = load_text(tmp_path, text)
    assert loaded.controller.gains.method == "lqr"
    analyses = edrm.analyze(loaded)
    assert len(analyses) == 2
    lam, psi = uncertainty_model_matrices(8000.0, 80.0, alpha)
    _, _, designed = control.lqr(lam, psi, np.diag(q_diagonal), np.array([[r_weight]]))
    expected_mu = lqr_gains(8000.0, 80.0, alpha, state_weight=q_diagonal, input_weight=r_weight)
    mu = loaded.build().controller.mu
    for axis, analysis in enumerate(analyses):
        assert analysis.is_stable
        np.testing.assert_allclose(mu[axis], expected_mu, rtol=1e-9)
        np.testing.assert_allclose(_sorted(analysis.eigenvalues), _sorted(designed), rtol=1e-6)


@pytest.mark.parametrize(
    ("alpha", "poles"),
    [
        ([0.0], [[-10.0, 0.0], [-20.0, 0.0], [-30.0, 0.0]]),
        ([0.0], [[-15.0, 10.0], [-15.0, -10.0], [-40.0, 0.0]]),
        ([0.0], [[-20.0, 0.0], [-20.0, 0.0], [-20.0, 0.0]]),  # repeated
        ([0.3, 0.1], [[-5.0, 0.0], [-6.0, 0.0], [-7.0, 1.0], [-7.0, -1.0]]),
    ],
)
def test_place_gains_from_toml_give_the_designed_eigenvalues(tmp_path, alpha, poles):
    text = f'[controller]\nalpha = {alpha}\n[controller.gains]\nmethod = "place"\npoles = {poles}\n'
    loaded = load_text(tmp_path, text)
    wanted = _sorted([complex(re, im) for re, im in poles])
    for analysis in edrm.analyze(loaded):
        assert analysis.is_stable
        np.testing.assert_allclose(_sorted(analysis.eigenvalues), wanted, rtol=1e-4, atol=1e-4)


def test_per_axis_mu_rows(tmp_path):
    loaded = load_text(tmp_path, "[controller.gains]\nmu = [[236.465, 5.6916, 0.0245], [200.0, 5.0, 0.02]]\n")
    np.testing.assert_allclose(loaded.build().controller.mu, [[236.465, 5.6916, 0.0245], [200.0, 5.0, 0.02]])
    eigenvalues = [analysis.eigenvalues for analysis in edrm.analyze(loaded)]
    np.testing.assert_allclose(
        _sorted(eigenvalues[1]), _sorted(_closed_loop_eigenvalues(8000.0, 80.0, [0.0], [200.0, 5.0, 0.02]))
    )


# --------------------------------------------------------------------------------------------
# 6. integers where floats are expected
# --------------------------------------------------------------------------------------------


def test_integers_are_accepted_where_floats_are_expected(tmp_path):
    text = (
        "[arm]\nm1 = 3\nm2 = 1\n"
        "[motors]\nR = 1\nL = 0\nr = [1, 1]\n"
        "[controller]\na0 = 8000\na1 = 80\nalpha = [0]\n"
        '[controller.gains]\nmethod = "given"\nmu = [236, 5, 1]\n'
        "[simulation]\nduration = 10\ncontrol_rate = 1000\nsingularity_threshold = 0.001\n"
    )
    loaded = load_text(tmp_path, text)
    assert loaded.controller.a0 == 8000.0 and isinstance(loaded.controller.a0, float)
    assert loaded.controller.a1 == 80.0 and isinstance(loaded.controller.a1, float)
    assert loaded.arm.m1 == 3.0 and isinstance(loaded.arm.m1, float)
    assert loaded.motors.R == 1.0 and isinstance(loaded.motors.R, float)
    assert loaded.motors.r == [1.0, 1.0]
    assert loaded.simulation.duration == 10.0 and isinstance(loaded.simulation.duration, float)
    assert loaded.controller.alpha == [0.0]
    assert loaded.controller.gains.mu == [236.0, 5.0, 1.0]
    paper = edrm.scenarios.paper()
    assert loaded.arm == paper.arm
    assert loaded.simulation == paper.simulation
    built = loaded.build()
    assert built.plant.arm.m1 == 3.0 and built.plant.arm.m2 == 1.0 and built.options.duration == 10.0
    assert built.options.period == 1e-3  # 1 / control_rate, s
    for name, value in (("a0", 8000.0), ("a1", 80.0)):
        array = getattr(built.controller, name)
        assert array.dtype == np.float64 and np.all(array == value), name
    np.testing.assert_array_equal(built.controller.mu, [[236.0, 5.0, 1.0]] * 2)
    assert built.controller.mu.dtype == np.float64
    assert [motor.R for motor in built.plant.motors] == [1.0, 1.0] and built.plant.motors[0].L == 0.0


# --------------------------------------------------------------------------------------------
# 3. error paths
# --------------------------------------------------------------------------------------------

UNKNOWN_KEY_CASES = [
    # (id, toml, key named, allowed keys)
    ("top-level", "bogus = 1\n", "(top level)", (*PAPER_SECTIONS, "name", "description")),
    ("arm", "[arm]\nfoo = 1\n", "arm", ("kind", "l1", "l2", "m1", "m2", "gravity")),
    ("motors", "[motors]\nfoo = 1\n", "motors", ("R", "L", "Km", "Kb", "Jm", "B", "r")),
    ("friction", "[friction]\nfoo = 1\n", "friction", ("viscous", "coulomb", "velocity_scale")),
    ("load-default-kind", "[load]\nfoo = 1\n", "load", ("kind",)),
    ("load-step", '[load]\nkind = "step"\nlevel = 0.1\nfoo = 1\n', "load", ("kind", "level", "start_time")),
    ("load-sinusoid", '[load]\nkind = "sinusoid"\namplitude = 0.1\nfrequency = 1.0\nfoo = 1\n', "load",
     ("kind", "amplitude", "frequency", "phase")),
    ("nominal", "[nominal]\nfoo = 1\n", "nominal", ("factors",)),
    ("controller", "[controller]\nfoo = 1\n", "controller", ("kind", "a0", "a1", "alpha", "corrective", "gains")),
    ("gains-default-method", "[controller.gains]\nfoo = 1\n", "controller.gains", ("method", "mu")),
    ("gains-given", '[controller.gains]\nmethod = "given"\nfoo = 1\n', "controller.gains", ("method", "mu")),
    ("gains-lqr", '[controller.gains]\nmethod = "lqr"\nq_diagonal = [1.0, 1.0, 1.0]\nfoo = 1\n', "controller.gains",
     ("method", "q_diagonal", "r_weight")),
    ("gains-place", '[controller.gains]\nmethod = "place"\npoles = [[-1.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]]\nfoo = 1\n',
     "controller.gains", ("method", "poles")),
    ("path-default-kind", "[path]\nfoo = 1\n", "path", ("kind", "center", "radius", "angular_rate", "phase")),
    ("path-circle", '[path]\nkind = "circle"\nfoo = 1\n', "path",
     ("kind", "center", "radius", "angular_rate", "phase")),
    ("path-point", '[path]\nkind = "point"\ntarget = [0.5, 0.3]\nfoo = 1\n', "path", ("kind", "target")),
    ("initial", "[initial]\nfoo = 1\n", "initial", ("elbow", "q", "qd", "current")),
    ("simulation", "[simulation]\nfoo = 1\n", "simulation",
     ("duration", "control_rate", "substeps", "control_mode", "voltage_limit", "max_joint_speed",
      "singularity_threshold")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "key", "allowed"), [c[1:] for c in UNKNOWN_KEY_CASES], ids=[c[0] for c in UNKNOWN_KEY_CASES]
)
def test_unknown_key_is_named_with_the_allowed_keys(tmp_path, text, key, allowed):
    error = config_error(tmp_path, text)
    assert_clean(error)
    message = str(error)
    assert_mentions(message, f"{key}:", "unknown key", "'foo'" if key != "(top level)" else "'bogus'", *allowed)
    assert "missing" not in message


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("bogus = 1\nother = 2\n", ("'bogus'", "'other'")),
        ("[motors]\nR = 1.0\nfoo = 2\nbar = 3\n", ("motors:", "'foo'", "'bar'")),
    ],
    ids=["top-level", "motors"],
)
def test_several_unknown_keys_are_all_named(tmp_path, text, names):
    assert_mentions(str(config_error(tmp_path, text)), *names)


WRONG_TYPE_CASES = [
    # (id, toml, dotted key, value repr, what is allowed)
    ("string-for-number", '[motors]\nR = "1"\n', "motors.R", "'1'", "number"),
    ("string-for-float", '[simulation]\nduration = "10"\n', "simulation.duration", "'10'", "number"),
    ("string-for-int", '[simulation]\nsubsteps = "1"\n', "simulation.substeps", "'1'", "integer"),
    ("float-for-int", "[simulation]\nsubsteps = 1.0\n", "simulation.substeps", "1.0", "integer"),
    ("fraction-for-int", "[simulation]\nsubsteps = 2.5\n", "simulation.substeps", "2.5", "integer"),
    ("bool-for-int", "[simulation]\nsubsteps = true\n", "simulation.substeps", "True", "integer"),
    ("int-for-bool", "[controller]\ncorrective = 1\n", "controller.corrective", "1", "boolean"),
    ("string-for-bool", '[controller]\ncorrective = "yes"\n', "controller.corrective", "'yes'", "boolean"),
    ("bool-for-number", "[motors]\nR = true\n", "motors.R", "True", "number"),
    ("bool-for-float", "[simulation]\nduration = true\n", "simulation.duration", "True", "number"),
    ("list-for-scalar", "[arm]\nl1 = [0.4, 0.5]\n", "arm.l1", "[0.4, 0.5]", "number"),
    ("list-for-duration", "[simulation]\nduration = [1.0]\n", "simulation.duration", "[1.0]", "number"),
    ("scalar-for-list", '[path]\nkind = "point"\ntarget = 0.5\n', "path.target", "0.5", "list"),
    ("scalar-for-alpha", "[controller]\nalpha = 0.0\n", "controller.alpha", "0.0", "list"),
    ("int-for-string", "name = 3\n", "name", "3", "string"),
    ("int-for-description", "description = 5\n", "description", "5", "string"),
    ("scalar-for-section", "arm = 3\n", "arm", "3", "a table"),
    ("list-for-section", "motors = [1, 2]\n", "motors", "[1, 2]", "a table"),
    ("scalar-for-factors", "[nominal]\nfactors = 0.7\n", "nominal.factors", "0.7", "a table"),
    ("int-for-elbow", "[initial]\nelbow = 1\n", "initial.elbow", "1", "'q2-positive'"),
    ("scalar-for-pole", '[controller.gains]\nmethod = "place"\npoles = [-1.0, -2.0, -3.0]\n',
     "controller.gains.poles[0]", "-1.0", "list"),
    ("string-in-step-level", '[load]\nkind = "step"\nlevel = "a"\n', "load.level", "'a'", "number"),
    ("string-in-list", "[motors]\nR = [1.0, \"a\"]\n", "motors.R[1]", "'a'", "number"),
    # tagged sections whose tag is left to its default
    ("string-in-default-circle", '[path]\nradius = "big"\n', "path.radius", "'big'", "number"),
    ("string-for-default-mu", '[controller.gains]\nmu = "x"\n', "controller.gains.mu", "'x'", "list"),
    ("string-in-default-mu", '[controller.gains]\nmu = [1.0, "a", 3.0]\n', "controller.gains.mu[1]", "'a'", "number"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "key", "value", "allowed"), [c[1:] for c in WRONG_TYPE_CASES], ids=[c[0] for c in WRONG_TYPE_CASES]
)
def test_wrong_type_names_key_value_and_allowed(tmp_path, text, key, value, allowed):
    error = config_error(tmp_path, text)
    assert_clean(error)
    message = str(error)
    assert_mentions(message, f"{key}:", value, allowed)
    assert "missing" not in message


OUT_OF_RANGE_CASES = [
    # (toml, dotted key, value repr, what is allowed)
    ("[motors]\nR = -1.0\n", "motors.R", "-1.0", "greater than 0"),
    ("[motors]\nR = 0.0\n", "motors.R", "0.0", "greater than 0"),
    ("[motors]\nR = 0\n", "motors.R", "0", "greater than 0"),
    ("[motors]\nL = -1e-3\n", "motors.L", "-0.001", "greater than or equal to 0"),
    ("[motors]\nKm = 0.0\n", "motors.Km", "0.0", "greater than 0"),
    ("[motors]\nKb = -0.03\n", "motors.Kb", "-0.03", "greater than 0"),
    ("[motors]\nJm = -1e-6\n", "motors.Jm", "-1e-06", "greater than or equal to 0"),
    ("[motors]\nB = -1.0\n", "motors.B", "-1.0", "greater than or equal to 0"),
    ("[motors]\nr = 0.0\n", "motors.r", "0.0", "greater than 0"),
    ("[motors]\nR = [1.0, -1.0]\n", "motors.R[1]", "-1.0", "greater than 0"),
    ("[arm]\nl1 = 0.0\n", "arm.l1", "0.0", "greater than 0"),
    ("[arm]\nm1 = -3.0\n", "arm.m1", "-3.0", "greater than 0"),
    ("[arm]\ngravity = -9.81\n", "arm.gravity", "-9.81", "greater than or equal to 0"),
    ("[friction]\nviscous = -0.1\n", "friction.viscous", "-0.1", "greater than or equal to 0"),
    ("[friction]\ncoulomb = [0.0, -1.0]\n", "friction.coulomb[1]", "-1.0", "greater than or equal to 0"),
    ("[friction]\nvelocity_scale = 0.0\n", "friction.velocity_scale", "0.0", "greater than 0"),
    ("[simulation]\nduration = 0.0\n", "simulation.duration", "0.0", "greater than 0"),
    ("[simulation]\nduration = -1.0\n", "simulation.duration", "-1.0", "greater than 0"),
    ("[simulation]\ncontrol_rate = 0.0\n", "simulation.control_rate", "0.0", "greater than 0"),
    ("[simulation]\ncontrol_rate = -1000.0\n", "simulation.control_rate", "-1000.0", "greater than 0"),
    ("[simulation]\nsubsteps = 0\n", "simulation.substeps", "0", "greater than or equal to 1"),
    ("[simulation]\nsubsteps = -3\n", "simulation.substeps", "-3", "greater than or equal to 1"),
    ("[simulation]\nsubsteps = 100001\n", "simulation.substeps", "100001", "less than or equal to 100000"),
    ("[simulation]\nsingularity_threshold = 1.0\n", "simulation.singularity_threshold", "1.0", "less than 1"),
    ("[simulation]\nsingularity_threshold = 1.5\n", "simulation.singularity_threshold", "1.5", "less than 1"),
    ("[simulation]\nsingularity_threshold = 0.0\n", "simulation.singularity_threshold", "0.0", "greater than 0"),
    ("[simulation]\nvoltage_limit = 0.0\n", "simulation.voltage_limit", "0.0", "greater than 0"),
    ("[simulation]\nvoltage_limit = -5.0\n", "simulation.voltage_limit", "-5.0", "greater than 0"),
    ("[simulation]\nmax_joint_speed = 0.0\n", "simulation.max_joint_speed", "0.0", "greater than 0"),
    ("[controller]\na0 = -8000.0\n", "controller.a0", "-8000.0", "greater than 0"),
    ("[controller]\na1 = 0.0\n", "controller.a1", "0.0", "greater than 0"),
    ("[nominal.factors]\nR = -0.5\n", "nominal.factors.R", "-0.5", "greater than 0"),
    ("[nominal.factors]\nm1 = 0.0\n", "nominal.factors.m1", "0.0", "greater than 0"),
    ('[load]\nkind = "step"\nlevel = 0.1\nstart_time = -1.0\n', "load.start_time", "-1.0",
     "greater than or equal to 0"),
    ('[load]\nkind = "sinusoid"\namplitude = 0.1\nfrequency = -1.0\n', "load.frequency", "-1.0",
     "greater than or equal to 0"),
    ('[path]\nkind = "circle"\nradius = -0.2\n', "path.radius", "-0.2", "greater than 0"),
    ("[path]\nradius = -0.2\n", "path.radius", "-0.2", "greater than 0"),  # kind left to its default
    ("[path]\nradius = 0.0\n", "path.radius", "0.0", "greater than 0"),
    ('[controller.gains]\nmethod = "lqr"\nq_diagonal = [1.0, 1.0, -1.0]\n', "controller.gains.q_diagonal[2]", "-1.0",
     "greater than or equal to 0"),
    ('[controller.gains]\nmethod = "lqr"\nq_diagonal = [1.0, 1.0, 1.0]\nr_weight = 0.0\n',
     "controller.gains.r_weight", "0.0", "greater than 0"),
    ('[path]\nkind = "point"\ntarget = [0.5]\n', "path.target", "[0.5]", "at least 2"),
    ("[initial]\nq = [0.0, 0.0, 0.0]\n", "initial.q", "[0.0, 0.0, 0.0]", "2 joint positions are required"),
    ("[controller]\nalpha = []\n", "controller.alpha", "[]", "at least 1"),
    ('[controller.gains]\nmethod = "place"\npoles = [[-1.0, 0.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]]\n',
     "controller.gains.poles[0]", "[-1.0, 0.0, 0.0]", "at most 2"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "key", "value", "allowed"), OUT_OF_RANGE_CASES, ids=[f"{c[1]}={c[2]}" for c in OUT_OF_RANGE_CASES]
)
def test_out_of_range_names_key_value_and_allowed(tmp_path, text, key, value, allowed):
    error = config_error(tmp_path, text)
    assert_clean(error)
    assert_mentions(str(error), f"{key}: {value}", allowed)


NON_FINITE_CASES = [
    ("[motors]\nR = nan\n", "motors.R", "nan"),
    ("[motors]\nR = inf\n", "motors.R", "inf"),
    ("[motors]\nL = -inf\n", "motors.L", "-inf"),
    ("[motors]\nR = [1.0, nan]\n", "motors.R[1]", "nan"),
    ("[arm]\nl1 = nan\n", "arm.l1", "nan"),
    ("[arm]\ngravity = inf\n", "arm.gravity", "inf"),
    ("[friction]\nviscous = nan\n", "friction.viscous", "nan"),
    ("[simulation]\nduration = inf\n", "simulation.duration", "inf"),
    ("[simulation]\ncontrol_rate = nan\n", "simulation.control_rate", "nan"),
    ("[simulation]\nvoltage_limit = inf\n", "simulation.voltage_limit", "inf"),
    ("[simulation]\nmax_joint_speed = inf\n", "simulation.max_joint_speed", "inf"),
    ("[controller]\na0 = nan\n", "controller.a0", "nan"),
    ("[controller]\nalpha = [nan]\n", "controller.alpha[0]", "nan"),
    ("[nominal.factors]\nR = inf\n", "nominal.factors.R", "inf"),
    ('[load]\nkind = "step"\nlevel = nan\n', "load.level", "nan"),
    ('[load]\nkind = "sinusoid"\namplitude = 1.0\nfrequency = inf\n', "load.frequency", "inf"),
    ("[initial]\nqd = [nan, 0.0]\n", "initial.qd[0]", "nan"),
    ('[path]\nkind = "circle"\ncenter = [nan, 0.35]\n', "path.center[0]", "nan"),
    ('[path]\nkind = "point"\ntarget = [0.5, inf]\n', "path.target[1]", "inf"),
    ("[path]\nangular_rate = inf\n", "path.angular_rate", "inf"),  # kind left to its default
    ('[controller.gains]\nmethod = "given"\nmu = [236.465, nan, 0.0245]\n', "controller.gains.mu[1]", "nan"),
    ("[controller.gains]\nmu = [236.465, nan, 0.0245]\n", "controller.gains.mu[1]", "nan"),  # method left to default
    ('[controller.gains]\nmethod = "place"\npoles = [[-1.0, 0.0], [-2.0, 0.0], [nan, 0.0]]\n',
     "controller.gains.poles[2][0]", "nan"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "key", "value"), NON_FINITE_CASES, ids=[f"{c[1]}={c[2]}" for c in NON_FINITE_CASES])
def test_nan_and_inf_are_rejected(tmp_path, text, key, value):
    error = config_error(tmp_path, text)
    assert_clean(error)
    assert_mentions(str(error), f"{key}: {value}", "finite")


def test_nan_substeps_is_rejected(tmp_path):
    error = config_error(tmp_path, "[simulation]\nsubsteps = nan\n")
    assert_clean(error)
    assert_mentions(str(error), "simulation.substeps: nan", "integer")


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[motors]\nR = [1.0, -1.0]\n", "motors.R"),
        ("[motors]\nR = [1.0, nan]\n", "motors.R"),
        ("[controller]\na0 = [1.0, -1.0]\n", "controller.a0"),
        ('[controller.gains]\nmethod = "given"\nmu = [236.465, nan, 0.0245]\n', "controller.gains.mu"),
    ],
    ids=["motors.R-negative-entry", "motors.R-nan-entry", "controller.a0-negative-entry", "gains.mu-nan-entry"],
)
def test_bad_list_entry_gives_no_misleading_type_alternative(tmp_path, text, key):
    """A per-joint / per-axis list with one bad entry: the message should blame the entry only,
    not also claim that the list should have been a number (or that its numbers should be lists).
    """
    message = str(config_error(tmp_path, text))
    assert_mentions(message, f"{key}[")
    assert "should be a valid number" not in message, message
    assert "should be a valid list" not in message, message


BAD_TAG_CASES = [
    ('[path]\nkind = "square"\n', "path.kind", "'square'", ("'circle'", "'point'")),
    ('[load]\nkind = "ramp"\n', "load.kind", "'ramp'", ("'none'", "'step'", "'sinusoid'")),
    ('[controller.gains]\nmethod = "magic"\n', "controller.gains.method", "'magic'", ("'given'", "'lqr'", "'place'")),
    ('[controller]\nkind = "pid"\n', "controller.kind", "'pid'", ("'proposed'",)),
    ('[arm]\nkind = "scara"\n', "arm.kind", "'scara'", ("'two-link-planar'",)),
    ('[simulation]\ncontrol_mode = "fast"\n', "simulation.control_mode", "'fast'", ("'sampled'", "'continuous'")),
    ('[initial]\nelbow = "up"\n', "initial.elbow", "'up'", ("'q2-positive'", "'q2-negative'")),
]


@pytest.mark.parametrize(
    ("text", "key", "value", "tags"), BAD_TAG_CASES, ids=[c[1] + "=" + c[2] for c in BAD_TAG_CASES]
)
def test_bad_tag_lists_the_allowed_tags(tmp_path, text, key, value, tags):
    error = config_error(tmp_path, text)
    assert_clean(error)
    assert_mentions(str(error), f"{key}: {value}", *tags)


def test_non_string_tag_is_shown_as_written(tmp_path):
    """``kind = 3`` is an integer in the file; the message should not show it as the string '3'."""
    message = str(config_error(tmp_path, "[load]\nkind = 3\n"))
    assert "load.kind: 3 is not allowed" in message, message


MISSING_CASES = [
    ('[path]\nkind = "point"\n', "path.target"),
    ('[load]\nkind = "step"\n', "load.level"),
    ('[load]\nkind = "sinusoid"\nfrequency = 1.0\n', "load.amplitude"),
    ('[load]\nkind = "sinusoid"\namplitude = 1.0\n', "load.frequency"),
    ('[controller.gains]\nmethod = "lqr"\n', "controller.gains.q_diagonal"),
    ('[controller.gains]\nmethod = "place"\n', "controller.gains.poles"),
]


@pytest.mark.parametrize(("text", "key"), MISSING_CASES, ids=[c[1] for c in MISSING_CASES])
def test_missing_required_key_is_named(tmp_path, text, key):
    error = config_error(tmp_path, text)
    assert_clean(error)
    assert_mentions(str(error), f"{key}:", "missing")


INCONSISTENT_CASES = [
    # (id, toml, parts the message must contain)
    ("motors-R-3-joints", "[motors]\nR = [1.0, 2.0, 3.0]\n", ("motors.R", "[1.0, 2.0, 3.0]", "2 values")),
    ("motors-Jm-1-joint", "[motors]\nJm = [1e-6]\n", ("motors.Jm", "[1e-06]", "2 values")),
    ("friction-3-joints", "[friction]\nviscous = [0.1, 0.2, 0.3]\n",
     ("friction.viscous", "[0.1, 0.2, 0.3]", "2 values")),
    ("a0-3-axes", "[controller]\na0 = [1.0, 2.0, 3.0]\n", ("controller.a0", "[1.0, 2.0, 3.0]", "2 values")),
    ("step-level-3", '[load]\nkind = "step"\nlevel = [0.1, 0.2, 0.3]\n', ("load.level", "[0.1, 0.2, 0.3]", "2 values")),
    ("sinusoid-amplitude-3", '[load]\nkind = "sinusoid"\namplitude = [0.1, 0.2, 0.3]\nfrequency = 1.0\n',
     ("load.amplitude", "[0.1, 0.2, 0.3]", "2 values")),
    ("mixed-inductance", "[motors]\nL = [0.0, 1e-3]\n", ("motors.L", "[0.0, 0.001]", "all zero", "all > 0")),
    ("mu-length-for-p2", "[controller]\nalpha = [0.1, 0.2]\n[controller.gains]\nmu = [1.0, 2.0, 3.0]\n",
     ("controller.gains.mu", "[1.0, 2.0, 3.0]", "p + 2 = 4")),
    ("default-mu-for-p2", "[controller]\nalpha = [0.0, 0.0]\n",
     ("controller.gains.mu", "[236.465, 5.6916, 0.0245]", "p + 2 = 4")),
    ("mu-too-short", "[controller.gains]\nmu = [1.0, 2.0]\n", ("controller.gains.mu", "[1.0, 2.0]", "p + 2 = 3")),
    ("mu-3-rows", "[controller.gains]\nmu = [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]\n",
     ("controller.gains.mu", "[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]", "2 rows")),
    ("poles-too-few", '[controller.gains]\nmethod = "place"\npoles = [[-1.0, 0.0], [-2.0, 0.0]]\n',
     ("controller.gains.poles", "[[-1.0, 0.0], [-2.0, 0.0]]", "p + 2 = 3")),
    ("poles-for-p2", '[controller]\nalpha = [0.0, 0.0]\n[controller.gains]\nmethod = "place"\n'
     'poles = [[-1.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]]\n',
     ("controller.gains.poles", "[[-1.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]]", "p + 2 = 4")),
    ("poles-not-conjugate", '[controller.gains]\nmethod = "place"\npoles = [[-1.0, 1.0], [-2.0, 0.0], [-3.0, 0.0]]\n',
     ("controller.gains.poles", "conjugate")),
    ("q-diagonal-length", '[controller.gains]\nmethod = "lqr"\nq_diagonal = [1.0, 1.0]\n',
     ("controller.gains.q_diagonal", "[1.0, 1.0]", "3")),
    ("circle-outside-workspace", "[path]\ncenter = [3.0, 3.0]\n", ("path", "workspace", "(3.15, 3)", "1.0809")),
    ("circle-too-big", "[path]\nradius = 1.0\n", ("path", "workspace", "(1.35, 0.35)", "1.0809")),
    ("point-outside-workspace", '[path]\nkind = "point"\ntarget = [2.0, 2.0]\n',
     ("path", "workspace", "(2, 2)", "1.0809")),
    ("point-too-near-base", '[path]\nkind = "point"\ntarget = [0.0, 0.0]\n', ("path", "workspace", "(0, 0)", "0.2173")),
    ("unknown-nominal-factor", "[nominal.factors]\nfoo = 0.5\n", ("nominal.factors", "'foo'", "m1", "Kb", "gravity")),
]  # fmt: skip


@pytest.mark.parametrize(("text", "parts"), [c[1:] for c in INCONSISTENT_CASES], ids=[c[0] for c in INCONSISTENT_CASES])
def test_inconsistent_values(tmp_path, text, parts):
    error = config_error(tmp_path, text)
    assert_clean(error)
    assert_mentions(str(error), *parts)


def test_errors_name_their_source(tmp_path):
    file = write(tmp_path, "[motors]\nR = -1.0\n", name="bad motors.toml")
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(file)
    assert_mentions(str(info.value), str(file), "motors.R: -1.0")
    with pytest.raises(edrm.ConfigError) as info:
        scenario_from_toml("[motors]\nR = -1.0\n", source="my-text")
    assert_mentions(str(info.value), "my-text", "motors.R: -1.0")
    # a consistency error (raised while building) names the source as well
    file = write(tmp_path, "[motors]\nR = [1.0, 2.0, 3.0]\n", name="three.toml")
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(file)
    assert_mentions(str(info.value), str(file), "motors.R")


def test_all_problems_are_reported_together(tmp_path):
    message = str(config_error(tmp_path, "[motors]\nR = -1.0\nKm = 0.0\n[simulation]\nduration = 0.0\nsubsteps = 0\n"))
    assert_mentions(message, "motors.R: -1.0", "motors.Km: 0.0", "simulation.duration: 0.0", "simulation.substeps: 0")


@pytest.mark.parametrize(
    "text",
    [
        "[simulation\nduration = 1.0\n",
        "[simulation]\nduration = = 1.0\n",
        "[simulation]\nduration = 1.0 2.0\n",
        '[path]\nkind = "point\n',
        "[motors]\nR = 1.0\nR = 2.0\n",
        "[motors]\n[motors]\n",
    ],
)
def test_invalid_toml_syntax(tmp_path, text):
    file = write(tmp_path, text)
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(file)
    assert_clean(info.value)
    assert_mentions(str(info.value), str(file), "not valid TOML")


def test_invalid_toml_syntax_gives_the_line(tmp_path):
    message = str(config_error(tmp_path, "[motors]\nR = 1.0\n[simulation\nduration = 1.0\n"))
    assert_mentions(message, "line 3")


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(missing)
    assert_clean(info.value)
    assert_mentions(str(info.value), repr(str(missing)), "does not exist")
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(str(missing))
    assert_mentions(str(info.value), repr(str(missing)))


def test_directory_is_not_a_scenario_file(tmp_path):
    with pytest.raises(edrm.ConfigError) as info:
        edrm.load_scenario(tmp_path)
    assert_mentions(str(info.value), repr(str(tmp_path)), "it is a folder", "a TOML file is required")


def test_preset_lookup_lists_the_presets():
    from edrm.scenarios import preset

    assert preset("paper") == edrm.scenarios.paper()
    with pytest.raises(edrm.ConfigError) as info:
        preset("papr")
    assert_mentions(str(info.value), "'papr'", "paper")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[motors]\nR = -1.0\n", ["motors.R: -1.0 is not allowed", "greater than 0"]),
        ("[simulation]\nfoo = 1\n", ["simulation: unknown key 'foo'", "allowed keys: duration, control_rate"]),
        ('[path]\nkind = "square"\n', ["path.kind: 'square' is not allowed", "'circle', 'point'"]),
        (
            "[controller]\nalpha = [0.1, 0.2]\n",
            ["controller.gains.mu: [236.465, 5.6916, 0.0245] is not allowed", "p + 2 = 4 gains"],
        ),
        ("[path]\nradius = -0.2\n", ["path.radius: -0.2 is not allowed", "greater than 0"]),
    ],
)
def test_messages_name_the_key_the_value_and_what_is_allowed(tmp_path, text, expected):
    with pytest.raises(edrm.ConfigError) as info:
        load_text(tmp_path, text)
    message = str(info.value)
    assert message.startswith("invalid scenario (")
    assert len(message.splitlines()) == 2, message  # one problem, one line
    for part in expected:
        assert part in message, (part, message)


# --------------------------------------------------------------------------------------------
# 4. Scenario.with_ and immutability
# --------------------------------------------------------------------------------------------


def test_with_changes_dotted_keys_and_leaves_the_original():
    original = edrm.scenarios.paper()
    before = original.model_dump()
    changed = original.with_({"motors.R": 2.0, "simulation.duration": 0.05, "controller.alpha": [0.0, 0.0],
                              "controller.gains.mu": [1.0, 2.0, 3.0, 4.0], "nominal.factors.R": 0.5})  # fmt: skip
    assert changed.motors.R == 2.0
    assert changed.simulation.duration == 0.05
    assert changed.controller.alpha == [0.0, 0.0]
    assert changed.controller.gains.mu == [1.0, 2.0, 3.0, 4.0]
    assert changed.nominal.factors["R"] == 0.5
    assert changed.nominal.factors["m1"] == 0.7  # the rest of the dict is kept
    assert changed.motors.Km == original.motors.Km
    assert original.model_dump() == before
    assert original == edrm.scenarios.paper()


def test_with_keyword_sections():
    base = edrm.scenarios.paper().with_({"simulation.control_rate": 2000.0})
    changed = base.with_(name="mine", simulation={"duration": 0.05})
    assert changed.name == "mine"
    assert changed.simulation.duration == 0.05
    assert changed.simulation.control_rate == 2000.0  # a table merges into its section: the rest is kept


def test_a_section_table_merges_and_keeps_keys_set_before():
    base = edrm.scenarios.paper().with_({"controller.a1": 90.0, "controller.gains.mu": [200.0, 5.0, 0.02]})
    for merged in (base.with_(controller={"a0": 9000.0}), base.with_({"controller": {"a0": 9000.0}})):
        assert merged.controller.a0 == 9000.0
        assert merged.controller.a1 == 90.0 and merged.controller.gains.mu == [200.0, 5.0, 0.02]
        assert merged == base.with_({"controller.a0": 9000.0})
    # deeper: a table inside a table merges too
    deeper = base.with_(controller={"gains": {"mu": [100.0, 4.0, 0.01]}})
    assert deeper.controller.a1 == 90.0 and deeper.controller.gains.method == "given"
    assert deeper.controller.gains.mu == [100.0, 4.0, 0.01]


def test_what_replaces_lists_named_entries_and_another_tag():
    base = edrm.scenarios.paper().with_({"motors.R": [1.0, 2.0], "nominal.factors": {"m1": 0.5, "R": 0.9}})
    assert base.with_({"motors": {"R": [3.0, 4.0]}}).motors.R == [3.0, 4.0]  # a list is given whole
    assert base.with_({"nominal": {"factors": {"m2": 0.8}}}).nominal.factors == {"m2": 0.8}  # the set of entries
    point = base.with_({"path": {"radius": 0.25}}).with_(path={"kind": "point", "target": [0.5, 0.3]})
    assert point.path.kind == "point" and point.path.target == [0.5, 0.3]  # the circle's keys do not apply


_MERGE_KEYS = {
    ("controller", "a0"): st.floats(1000.0, 9000.0),
    ("controller", "a1"): st.floats(20.0, 150.0),
    ("controller", "corrective"): st.booleans(),
    ("controller", "gains", "mu"): st.lists(st.floats(0.01, 300.0), min_size=3, max_size=3),
    ("simulation", "duration"): st.floats(0.1, 5.0),
    ("simulation", "control_rate"): st.sampled_from([500.0, 1000.0, 2000.0]),
    ("motors", "R"): st.floats(0.1, 5.0) | st.lists(st.floats(0.1, 5.0), min_size=2, max_size=2),
    ("path", "radius"): st.floats(0.05, 0.3),
}


@given(
    st.dictionaries(st.sampled_from(sorted(_MERGE_KEYS)), st.none(), min_size=1).flatmap(
        lambda chosen: st.fixed_dictionaries({key: _MERGE_KEYS[key] for key in chosen})
    )
)
@settings(max_examples=60, deadline=None)
def test_nested_tables_set_what_the_dotted_keys_set(values):
    base = edrm.scenarios.paper().with_({"controller.a1": 90.0, "simulation.substeps": 3})
    dotted = {".".join(keys): value for keys, value in values.items()}
    nested: dict = {}
    for keys, value in values.items():
        table = nested
        for key in keys[:-1]:
            table = table.setdefault(key, {})
        table[keys[-1]] = value
    expected = base.changed_data(dotted)
    assert base.changed_data(nested) == expected
    # one section per keyword argument, as with_(controller={...}) reads
    assert base.changed_data({section: table for section, table in nested.items()}) == expected
    assert expected["controller"]["a1"] == values.get(("controller", "a1"), 90.0)  # set before, kept
    assert expected["simulation"]["substeps"] == 3


@pytest.mark.parametrize(
    ("changes", "check"),
    [
        (
            {"path": {"kind": "point", "target": [0.5, 0.3]}},
            lambda s: s.path.kind == "point" and s.path.target == [0.5, 0.3],
        ),
        (
            {"path": {"radius": 0.2}},
            lambda s: (
                s.path.kind == "circle"
                and s.path.radius == 0.2
                and s.path.center == [0.35, 0.35]
                and np.allclose(s.build().path.position(0.0), [0.55, 0.35])
            ),
        ),
        (
            {"load": {"kind": "step", "level": [0.1, 0.2]}},
            lambda s: (
                s.load.kind == "step"
                and s.load.level == [0.1, 0.2]
                and s.load.start_time == 0.0
                and np.allclose(s.build().plant.load.torque(0.0), [0.1, 0.2])
            ),
        ),
        (
            {"controller.gains": {"method": "lqr", "q_diagonal": [1.0, 1.0, 1.0]}},
            lambda s: (
                s.controller.gains.method == "lqr"
                and s.controller.gains.q_diagonal == [1.0, 1.0, 1.0]
                and s.controller.gains.r_weight == 1.0  # the section's default, not a value kept from before
                and np.allclose(
                    s.build().controller.mu, lqr_gains(8000.0, 80.0, [0.0], state_weight=[1.0] * 3, input_weight=1.0)
                )
            ),
        ),
        ({"controller.gains": {"mu": [200.0, 5.0, 0.02]}}, lambda s: s.controller.gains.mu == [200.0, 5.0, 0.02]),
        ({"motors": {}}, lambda s: s.motors == edrm.scenarios.paper().motors),
        ({"nominal": {"factors": {}}}, lambda s: s.nominal.factors == {}),
    ],
    ids=["point-path", "circle-default", "step-load", "lqr", "given-default", "empty-motors", "no-factors"],
)
def test_with_a_whole_section_as_a_table(changes, check):
    original = edrm.scenarios.paper()
    changed = original.with_(changes)
    assert check(changed)
    assert original == edrm.scenarios.paper()


WITH_ERROR_CASES = [
    ({"motors.R": -1.0}, ("motors.R: -1.0", "greater than 0")),
    ({"motors.R": "1"}, ("motors.R: '1'", "number")),
    ({"simulation.substeps": 1.5}, ("simulation.substeps: 1.5", "integer")),
    ({"controller.corrective": 1}, ("controller.corrective: 1", "boolean")),
    ({"simulation.duration": float("nan")}, ("simulation.duration: nan", "finite")),
    ({"simulation.singularity_threshold": 1.0}, ("simulation.singularity_threshold: 1.0", "less than 1")),
    ({"motors.foo": 1.0}, ("motors:", "'foo'", "Km", "Kb")),
    ({"foo.bar": 1.0}, ("'foo'", "simulation", "controller")),
    ({"path.kind": "square"}, ("path.kind: 'square'", "'circle'", "'point'")),
    ({"controller.gains.method": "magic"}, ("controller.gains.method: 'magic'", "'lqr'")),
    ({"path": {"kind": "point"}}, ("path.target:", "missing")),
    ({"path": {"radius": -0.2}}, ("path.radius: -0.2", "greater than 0")),
    ({"load": {"level": 0.1}}, ("load:", "'level'", "kind")),
    ({"controller.alpha": [0.0, 0.0]}, ("controller.gains.mu", "p + 2 = 4")),
    ({"motors.R": [1.0, 2.0, 3.0]}, ("motors.R", "[1.0, 2.0, 3.0]", "2 values")),
    ({"path.center": [3.0, 3.0]}, ("path", "workspace")),
    ({"nominal.factors.foo": 0.5}, ("nominal.factors", "'foo'")),
    ({"motors.R": np.array([1.0, 2.0])}, ("motors.R",)),
    ({"motors.R.x": 1.0}, ("motors.R",)),
    ({"arm": 3}, ("arm: 3",)),
]


@pytest.mark.parametrize(
    ("changes", "parts"),
    WITH_ERROR_CASES,
    ids=[",".join(c[0]) + f"={next(iter(c[0].values()))!r}" for c in WITH_ERROR_CASES],
)
def test_with_validates_like_a_file(changes, parts):
    error = with_error(changes)
    assert type(error) is edrm.ConfigError
    message = str(error)
    assert_mentions(message, "with_()", *parts)
    for leak in ("Traceback", "np.float64", "constrained-float", "pydantic"):
        assert leak not in message, message


def test_with_unknown_keyword_section():
    with pytest.raises(edrm.ConfigError) as info:
        edrm.scenarios.paper().with_(bogus=1)
    assert_mentions(str(info.value), "with_()", "'bogus'", "simulation")


def test_with_a_dotted_key_below_a_scalar_names_that_key():
    message = str(with_error({"motors.R.x": 1.0}))
    assert_mentions(message, "motors.R: ")
    assert "required key is missing" not in message, message
    assert "constrained-float" not in message, message


def test_with_rejects_numpy_values_cleanly():
    # numpy float scalars are floats; arrays are not lists: a clear error, not a crash
    assert edrm.scenarios.paper().with_({"motors.R": np.float64(2.0)}).motors.R == 2.0
    message = str(with_error({"motors.R": np.array([1.0, 2.0])}))
    assert_mentions(message, "motors.R")


@pytest.mark.parametrize(
    ("target", "attribute", "value"),
    [
        (lambda s: s, "name", "other"),
        (lambda s: s, "motors", None),
        (lambda s: s.motors, "R", 2.0),
        (lambda s: s.simulation, "duration", 1.0),
        (lambda s: s.controller.gains, "mu", [1.0, 2.0, 3.0]),
        (lambda s: s.path, "radius", 0.2),
        (lambda s: s.nominal, "factors", {}),
    ],
    ids=["name", "motors", "motors.R", "simulation.duration", "gains.mu", "path.radius", "nominal.factors"],
)
def test_assigning_an_attribute_raises(target, attribute, value):
    scenario = edrm.scenarios.paper()
    obj = target(scenario)
    before = getattr(obj, attribute)
    with pytest.raises((pydantic.ValidationError, TypeError, AttributeError)):
        setattr(obj, attribute, value)
    assert getattr(obj, attribute) == before
    assert scenario == edrm.scenarios.paper()


@pytest.mark.parametrize(
    "mutate",
    [
        lambda s: s.controller.alpha.append(0.0),
        lambda s: s.controller.gains.mu.__setitem__(0, -1.0),
        lambda s: s.path.center.__setitem__(0, 3.0),
        lambda s: s.nominal.factors.__setitem__("R", -1.0),
    ],
    ids=["alpha.append", "mu[0]=", "center[0]=", "factors['R']="],
)
def test_scenario_nested_values_are_not_mutable(mutate):
    """The Scenario docstring says "A scenario is immutable"; in-place changes to its lists and
    dicts would bypass validation.
    """
    scenario = edrm.scenarios.paper()
    try:
        mutate(scenario)
    except (TypeError, AttributeError, ValueError):
        pass
    assert scenario == edrm.scenarios.paper(), "an in-place change to a nested list/dict went through unvalidated"


def test_with_result_shares_no_lists_with_the_original():
    original = edrm.scenarios.paper()
    changed = original.with_({"name": "copy"})
    assert changed.controller.alpha is not original.controller.alpha
    assert changed.nominal.factors is not original.nominal.factors
    assert changed.path.center is not original.path.center


# --------------------------------------------------------------------------------------------
# 5. simulate / analyze accept only a Scenario
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "not_a_scenario",
    [None, "paper", "scenario.toml", Path("scenario.toml"), {"name": "paper"}, 3, edrm.scenarios.paper().build()],
    ids=["None", "str", "file-name", "Path", "dict", "int", "BuiltScenario"],
)
@pytest.mark.parametrize("function", [edrm.simulate, edrm.analyze], ids=["simulate", "analyze"])
def test_entry_points_reject_a_non_scenario(function, not_a_scenario):
    with pytest.raises(edrm.ConfigError) as info:
        function(not_a_scenario)
    assert_clean(info.value)
    assert_mentions(str(info.value), "scenario", "Scenario", type(not_a_scenario).__name__, "load_scenario")


def test_a_loaded_scenario_simulates_what_its_file_says(tmp_path):
    scenario = load_text(tmp_path, "[simulation]\nduration = 0.02\ncontrol_rate = 500\n[path]\nphase = 0.5\n")
    result = edrm.simulate(scenario)
    np.testing.assert_allclose(result.t, np.arange(11) * 2e-3, atol=1e-15)  # 500 Hz: a sample every 2 ms, to 20 ms
    start = np.array([0.35, 0.35]) + 0.15 * np.array([np.cos(0.5), np.sin(0.5)])  # the paper's circle at phase 0.5
    np.testing.assert_allclose(result.h[0], start, atol=1e-12)
    angle = np.pi * result.t + 0.5  # the paper's angular rate, pi rad/s
    np.testing.assert_allclose(result.path, [0.35, 0.35] + 0.15 * np.column_stack((np.cos(angle), np.sin(angle))))
    # the file's run is the run of the same values given in Python
    same = edrm.simulate(
        edrm.scenarios.paper().with_({"simulation.duration": 0.02, "simulation.control_rate": 500.0, "path.phase": 0.5})
    )
    np.testing.assert_array_equal(result.u, same.u)
    np.testing.assert_array_equal(result.h, same.h)


def test_a_urdf_scenarios_path_is_followed_once_per_content(monkeypatch):
    pytest.importorskip("pinocchio")
    from edrm.config import _build as build_module
    from edrm.config._build import build_scenario
    from edrm.models import UrdfArm

    followed = []
    original = UrdfArm.workspace_violation

    def counting(self, path, **kwargs):
        followed.append(kwargs["duration"])
        return original(self, path, **kwargs)

    monkeypatch.setattr(UrdfArm, "workspace_violation", counting)
    monkeypatch.setattr(build_module, "_REACHABLE_PATHS", {})  # what earlier tests followed is forgotten
    base = edrm.scenarios.ur5_position()
    followed.clear()
    scenario = base.with_({"simulation.duration": 0.4})  # validated: followed once
    assert followed == [0.4]
    build_scenario(scenario)  # the same content: not again (a Monte Carlo study builds what was validated)
    assert followed == [0.4]
    scenario.with_({"simulation.duration": 0.3})  # another horizon: followed
    assert followed == [0.4, 0.3]
    # gains, motors, payload and limits do not move the path: not again (the design page, a tuner's candidates)
    scenario.with_({"controller.a1": 90.0, "motors.R": 1.2, "payload.mass": 0.5, "simulation.voltage_limit": 30.0})
    assert followed == [0.4, 0.3]
    scenario.with_({"path.radius": 0.05})  # another path: followed
    assert followed == [0.4, 0.3, 0.4]
    far = {"simulation.duration": 0.2, "path.center": [2.0, 0.0, 0.2]}
    for _ in range(2):  # a path that leaves the workspace is refused every time (failures are not remembered)
        with pytest.raises(edrm.errors.ConfigError, match=r"outside the workspace|unreachable"):
            base.with_(far)
