"""A built-in controller written as a ControlLaw: one module and one registry line, and every part of edrm has it.

The registry entry (``ControllerKind(..., law="ClassName")``) is what CONTRIBUTING.md asks of a new built-in; these
tests add one for the test PD law (``tests/control_laws.py``) and check that the scenario schema, the builder, the
compiled path, the comparison, the tuner, the design page and the conformance check all read it from the registry.
"""

from __future__ import annotations

import numpy as np
import pytest

import edrm
from edrm.control._registry import CONTROLLER_KINDS, ControllerKind, controller_names, resolve_kind
from edrm.errors import ConfigError

NAME = "test-pd"


@pytest.fixture
def registered(monkeypatch):
    """``test-pd`` in the registry, as one line of ``CONTROLLER_KINDS`` would put it."""
    monkeypatch.setitem(CONTROLLER_KINDS, NAME, ControllerKind(NAME, "control_laws", "tab:pink", law="PD"))
    return NAME


def _paper(**changes):
    return edrm.scenarios.paper().with_({"simulation.duration": 0.3, **changes})


def test_the_registry_line_makes_it_a_kind_with_parameters(registered):
    assert registered in controller_names()
    kind = resolve_kind(registered)
    assert kind.colour == "tab:pink" and kind.name == registered
    scenario = _paper(**{"controller.kind": registered, "controller.parameters": {"kp": 3000.0}})
    assert scenario.build().controller.parameters.kp == 3000.0
    with pytest.raises(ConfigError, match=r"controller\.parameters.*stiffnes"):
        _paper(**{"controller.kind": registered, "controller.parameters": {"stiffnes": 1.0}}).build()


def test_runs_compiled_and_as_the_law_it_names(registered, capsys):
    """The registered kind and ``control_laws:PD`` are the same law: the same numbers, bit for bit, compiled."""
    from edrm.simulation import _compiled

    parameters = {"kp": 3000.0, "kd": 100.0}
    scenario = _paper(**{"controller.kind": registered, "controller.parameters": parameters})
    built = scenario.build()
    assert _compiled.unsupported_reason(
        plant=built.plant, controller=built.controller, path=built.path, options=built.options
    ) is None  # fmt: skip
    by_name = edrm.simulate(scenario)
    assert "readable" not in capsys.readouterr().err  # no fallback notice
    by_reference = edrm.simulate(_paper(**{"controller.kind": "control_laws:PD", "controller.parameters": parameters}))
    np.testing.assert_array_equal(by_name.u, by_reference.u)
    np.testing.assert_array_equal(by_name.q, by_reference.q)


def test_compare_tune_page_and_check_read_the_registry(registered):
    from edrm._check import check_controller
    from edrm.app._session import page_controls
    from edrm.control._search_space import search_space
    from edrm.studies._compare import controller_variant, parse_controller_names

    assert registered in parse_controller_names(None)  # edrm compare runs it by default
    assert parse_controller_names(f"proposed,{registered}") == ("proposed", registered)
    # a variant of another kind's scenario runs with the law's defaults, not that kind's parameters
    scenario = _paper(**{"controller.kind": "control_laws:PID", "controller.parameters": {"ki": 10.0}})
    assert dict(controller_variant(scenario, registered).controller.parameters) == {}
    space = search_space(_paper(**{"controller.kind": registered}))
    assert [gain.name for gain in space.gains] == ["kp", "kd"]
    kinds = next(control for control in page_controls(_paper()) if control.key == "controller.kind").choices
    assert registered in kinds
    report = check_controller(registered, duration=0.02)
    assert report.passed, report
