"""``edrm.check_controller`` and ``edrm check-controller``: the built-ins and the test laws pass, bad laws fail.

Each bad law below fails one check, with a detail that says what is wrong. They are importable as
``test_check_controller:NAME`` (pytest puts tests/ on ``sys.path``). None of them has its compiled loop compiled
(about a minute each): the loop is compiled only for a controller that passes every other check, and the law that
numba cannot compile fails when its ``voltages`` is compiled alone (a second).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field
from typer.testing import CliRunner

import edrm
from edrm import ControllerCheck, check_controller
from edrm._check import CHECK_NAMES
from edrm.control import ControlLaw, SearchSpace, TunedGain, torque_voltages
from edrm.errors import ConfigError

runner = CliRunner()


class Hold(ControlLaw):
    """Gravity compensation only (no feedback): the base of the bad laws, fine itself for 0.05 s."""

    @classmethod
    def gains(cls, p, m, n, period):
        return (np.zeros(n),)

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        torque_voltages(view, gains[0], out)


class RequiredParameters(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    stiffness: float = Field(gt=0, description="no default: a scenario must give it, N/m")


class NoDefaults(Hold):
    """A parameter without a default: ``Parameters()`` does not validate."""

    Parameters = RequiredParameters


class NaNLaw(Hold):
    """Writes NaN into the second joint's voltage."""

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        torque_voltages(view, gains[0], out)
        out[1] = np.nan


class MutatingLaw(Hold):
    """Counts its samples in ``state`` inside ``voltages`` (the update's job)."""

    @classmethod
    def state_size(cls, p, m, n):
        return m

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        state[0] += 1.0
        torque_voltages(view, gains[0], out)


class WrongInitialState(Hold):
    """Declares two states and starts with three."""

    @classmethod
    def state_size(cls, p, m, n):
        return 2

    @classmethod
    def initial_state(cls, p, m, n):
        return np.zeros(3)


class FormattingLaw(Hold):
    """Formats a string in ``voltages``: plain Python runs it, numba does not compile it."""

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        label = f"t = {t:.3f} s"
        if len(label) > 100:
            return
        torque_voltages(view, gains[0], out)


class BadBounds(Hold):
    """A search space whose only gain has lower > upper (TunedGain refuses it when the space is made)."""

    @classmethod
    def search_space(cls, kind):
        return SearchSpace(kind, (TunedGain("scale", 10.0, 1.0, "log", key="controller.parameters.scale"),))


def _details(result: ControllerCheck) -> dict[str, str]:
    return {name: detail for name, _, detail in result.checks}


@pytest.mark.parametrize("kind", ["inverse-dynamics-pd", "tde"])
def test_built_in_kinds_pass(kind) -> None:
    result = check_controller(kind)
    assert result.passed, result.report()
    assert result.kind == kind and result.scenario == "ur5-position"
    assert tuple(name for name, _, _ in result.checks) == CHECK_NAMES
    details = _details(result)
    assert details["parameters"].startswith("skipped: built in")
    assert "agree" in details["compiled = readable"]  # the URDF core ran and was compared, not skipped
    assert details["search space"].endswith("the keys resolve")


@pytest.mark.parametrize("kind", ["control_laws:PD", "control_laws:PID"])
def test_the_test_laws_pass(kind) -> None:
    result = check_controller(kind)
    assert result.passed, result.report()
    details = _details(result)
    assert not any(detail.startswith("skipped") for detail in details.values()), result.report()
    assert "agree" in details["compiled = readable"]
    assert details["state"].startswith("3 states" if kind.endswith("PID") else "0 states")
    assert result.report().splitlines()[-1] == f"all {len(CHECK_NAMES)} checks passed"


def test_a_class_is_checked_by_its_module_and_name() -> None:
    from control_laws import PD

    result = check_controller(PD, duration=0.02)
    assert result.kind == "control_laws:PD" and result.passed, result.report()


@pytest.mark.parametrize(
    ("law", "check", "words"),
    [
        (NoDefaults, "parameters", ["the defaults do not validate", "controller.parameters.stiffness"]),
        (NaNLaw, "first sample", ["u[1] (shoulder_lift_joint) = nan", "must be finite"]),
        (MutatingLaw, "no mutation", ["voltages changed state", "state[0]: 0 -> 1"]),
        (WrongInitialState, "state", ["initial_state has shape (3,)", "(2,) is required"]),
        (
            FormattingLaw,
            "compiled = readable",
            [
                "numba cannot compile FormattingLaw.voltages",
                "f-strings",
                "test_check_controller.py, line",
                'label = f"t = {t:.3f} s"',
            ],
        ),
        (BadBounds, "search space", ["bound of scale", "lower < upper"]),
    ],
    ids=lambda value: value.__name__ if isinstance(value, type) else None,
)
def test_a_bad_law_fails_the_right_check(law, check, words) -> None:
    result = check_controller(f"test_check_controller:{law.__name__}")
    assert result.failed == (check,), result.report()
    assert not result.passed
    detail = result.detail(check)
    for word in words:
        assert word in detail, detail
    if check != "compiled = readable":  # the loop was not compiled for a law that fails another check
        assert result.detail("compiled = readable").startswith("skipped:"), result.report()
    report = result.report()
    assert f"FAIL  {check}" in report and report.endswith(f"1 of {len(CHECK_NAMES)} checks failed: {check}")


def test_a_kind_that_does_not_resolve_is_a_failed_imports_check() -> None:
    from control_laws import NotALaw

    class Local(Hold):
        pass

    for given, words in (
        ("no_such_module_xyz:Law", ["no_such_module_xyz", "import"]),
        ("control_laws:NoVoltages", ["voltages"]),
        (NotALaw, ["not a subclass of edrm.control.ControlLaw"]),
        (Local, ["defined inside a function", "top level of a module"]),
    ):
        result = check_controller(given)
        assert result.failed == ("imports",), result.report()
        for word in words:
            assert word in result.detail("imports")
        assert all(detail.startswith("skipped:") for name, _, detail in result.checks if name != "imports")


def test_bad_arguments_raise() -> None:
    for arguments, words in (
        ({"duration": 0.0}, "duration"),
        ({"duration": 0.001}, "two control periods"),
        ({"scenario": 3}, "Scenario or a preset name"),
        ({"scenario": "no-such-preset"}, "not a preset"),
    ):
        with pytest.raises(ConfigError, match=words):
            check_controller("tde", **arguments)
    with pytest.raises(ConfigError, match="kind_or_class"):
        check_controller(3)  # type: ignore[arg-type]


def test_a_law_on_a_scenario_without_its_compiled_path_skips_that_check() -> None:
    on_mujoco = edrm.scenarios.paper().with_({"simulation.plant_engine": "mujoco"})  # MuJoCo: the readable loop only
    result = check_controller("control_laws:PD", scenario=on_mujoco, duration=0.02)
    assert result.passed, result.report()
    assert result.scenario == "paper"
    assert result.detail("compiled = readable").startswith("skipped: no compiled path on paper")


def test_a_law_on_the_two_link_arm_is_checked_compiled() -> None:
    """``paper``: the law runs in the two-link core, and the check compares it with the readable closed form."""
    result = check_controller("control_laws:PID", scenario=edrm.scenarios.paper(), duration=0.02)
    assert result.passed, result.report()
    assert "samples agree" in result.detail("compiled = readable")


def test_the_command_exit_codes() -> None:
    from edrm.cli import app

    passed = runner.invoke(app, ["check-controller", "control_laws:PD"])
    assert passed.exit_code == 0, passed.output
    assert "importing module 'control_laws' (this runs its code)" in passed.output
    assert f"all {len(CHECK_NAMES)} checks passed" in passed.output
    for name in CHECK_NAMES:
        assert name in passed.output

    failed = runner.invoke(app, ["check-controller", "test_check_controller:NaNLaw", "--duration", "0.02"])
    assert failed.exit_code == 1, failed.output
    assert "FAIL" in failed.output and "first sample" in failed.output and "checks failed" in failed.output

    for arguments, words in (
        (["no_such_module:X"], "no_such_module"),
        (["control_laws:NotALaw"], "not a subclass"),
        (["tde", "--duration", "0"], "--duration"),
        (["tde", "--scenario", "no-such-preset"], "no-such-preset"),
    ):
        refused = runner.invoke(app, ["check-controller", *arguments])
        assert refused.exit_code == 2, (arguments, refused.output)
        assert words in refused.output, refused.output
