"""The design page's state and page objects, without a browser (test_app_browser.py drives the real page)."""

from __future__ import annotations

import dataclasses
import re
import socket

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

import edrm
from edrm.app import DesignSession
from edrm.app._session import ORDER_KEY, Control, error_keys, format_value, parse_value
from edrm.cli import app as cli
from edrm.control._registry import CONTROLLER_NAMES
from edrm.errors import ConfigError

pn = pytest.importorskip("panel", reason="the design page needs Panel (pip install 'edrm[app]')")

MU = "controller.gains.mu"


def _metrics(scenario) -> dict:
    return dataclasses.asdict(edrm.simulate(scenario).metrics())


def test_a_session_runs_its_scenario_and_a_changed_gain_runs_the_changed_scenario():
    paper = edrm.scenarios.paper()
    session = DesignSession(paper)
    assert session.run().metrics == _metrics(paper)
    assert session.set(MU, "250, 6, 0.03")
    changed = paper.with_({MU: [250.0, 6.0, 0.03]})
    assert session.scenario == changed
    assert session.run().metrics == _metrics(changed)
    assert session.runs == 2


def test_a_refused_value_keeps_the_scenario_and_the_configs_message_by_its_control():
    session = DesignSession(edrm.scenarios.paper())
    before = session.scenario
    assert not session.set("simulation.control_rate", -5.0)
    assert session.scenario == before
    assert session.errors == {
        "simulation.control_rate": "simulation.control_rate: -5.0 is not allowed; Input should be greater than 0"
    }
    # another control still works, and a valid entry clears the message
    assert session.set("controller.a1", 90.0)
    assert session.errors == {} and session.scenario.controller.a1 == 90.0


def test_a_mu_of_the_wrong_length_is_refused_with_the_builders_message():
    session = DesignSession(edrm.scenarios.paper())
    assert not session.set(MU, "1, 2")
    assert "p + 2 = 3 gains per axis" in session.errors[MU]


@pytest.mark.parametrize(
    ("kind", "text", "allowed"),
    [
        ("rows", "1, x", "rows (one per task axis)"),
        ("poles", "-1, -2+j3k", "conjugate pairs"),
        ("numbers", "a", "commas"),
    ],
)
def test_text_fields_that_do_not_parse_name_the_key_and_what_is_allowed(kind, text, allowed):
    with pytest.raises(ConfigError, match=rf"^k\.e\.y: '{re.escape(text)}' is not allowed; .*{re.escape(allowed)}"):
        parse_value(Control("k.e.y", "label", kind), text)


def test_text_fields_parse_numbers_rows_and_complex_poles():
    assert parse_value(Control("a", "", "numbers"), "0, 1.5") == [0.0, 1.5]
    assert parse_value(Control("a", "", "rows"), "1, 2, 3") == [1.0, 2.0, 3.0]
    assert parse_value(Control("a", "", "rows"), "1, 2, 3; 4, 5, 6") == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    assert parse_value(Control("a", "", "poles"), "-40, -100+50j, -100-50i") == [[-40, 0], [-100, 50], [-100, -50]]


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False).filter(lambda v: v == 0 or abs(v) > 1e-6)


@given(values=st.lists(finite, min_size=1, max_size=5), rows=st.integers(1, 3), imag=st.lists(finite, max_size=2))
def test_what_a_text_field_shows_parses_back_to_its_value(values, rows, imag):
    for kind, value in (("numbers", values), ("rows", [values] * rows if rows > 1 else values)):
        control = Control("k", "", kind)
        np.testing.assert_allclose(parse_value(control, format_value(control, value)), value, rtol=1e-9, atol=0)
    poles = [[v, 0.0] for v in values] + [pair for w in imag for pair in ([values[0], w], [values[0], -w])]
    control = Control("k", "", "poles")
    np.testing.assert_allclose(parse_value(control, format_value(control, poles)), poles, rtol=1e-9, atol=1e-300)


def test_switching_the_gains_method_keeps_the_design():
    session = DesignSession(edrm.scenarios.paper())
    eigenvalues = edrm.analyze(session.scenario)[0].eigenvalues
    assert session.set("controller.gains.method", "place")
    poles = np.array([complex(re_, im) for re_, im in session.scenario.controller.gains.poles])
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(eigenvalues), rtol=1e-12)
    assert session.set("controller.gains.method", "given")
    np.testing.assert_allclose(session.scenario.controller.gains.mu, [236.465, 5.6916, 0.0245], rtol=1e-9)
    assert session.set("controller.gains.method", "lqr")
    assert session.scenario.controller.gains.q_diagonal == [1.0, 1.0, 1.0]


@pytest.mark.parametrize("order", [2, 3])
def test_changing_the_order_places_p_plus_2_poles_which_the_design_then_has(order):
    session = DesignSession(edrm.scenarios.paper())
    assert session.set(ORDER_KEY, order)
    controller = session.scenario.controller
    assert controller.alpha == [0.0] * order
    assert controller.gains.method == "place" and len(controller.gains.poles) == order + 2
    wanted = np.sort_complex([complex(re_, im) for re_, im in controller.gains.poles])
    for axis in session.analysis().eigenvalues:
        # repeated poles: compare the characteristic polynomials (sorted eigenvalues are ill-posed there)
        np.testing.assert_allclose(np.poly(axis), np.poly(wanted), rtol=1e-7)
    assert session.set(ORDER_KEY, 1)
    assert len(session.scenario.controller.gains.poles) == 3
    assert not session.set(ORDER_KEY, 0) and ORDER_KEY in session.errors


def test_an_alpha_of_another_length_is_another_order_and_the_gains_follow():
    session = DesignSession(edrm.scenarios.paper())
    assert session.set("controller.alpha", "0.5, -0.25")
    controller = session.scenario.controller
    assert controller.alpha == [0.5, -0.25] and len(controller.gains.poles) == 4
    assert session.value(ORDER_KEY) == 2


def test_a_run_that_cannot_start_says_why():
    session = DesignSession(edrm.scenarios.paper())
    assert session.set("simulation.control_rate", 1e9)  # valid, but its logged arrays would not fit in memory
    outcome = session.run()
    assert outcome.result is None and outcome.metrics == {} and "simulation.control_rate" in outcome.message


def test_every_registered_baseline_has_its_gains_on_the_page_and_a_change_applies():
    session = DesignSession(edrm.scenarios.paper())
    sections = {c.section for c in session.controls if c.key.startswith("controllers.")}
    assert sections == set(CONTROLLER_NAMES) - {"proposed"}
    assert session.set("controller.kind", "tde")
    assert session.set("controllers.tde.kp", 30000.0)
    assert session.scenario.controllers.tde.kp == 30000.0
    assert session.run().metrics == _metrics(
        edrm.scenarios.paper().with_({"controller.kind": "tde", "controllers.tde.kp": 30000.0})
    )


def test_a_preset_replaces_every_setting_and_brings_its_own_nominal_factors():
    session = DesignSession(edrm.scenarios.paper())
    session.set(MU, "250, 6, 0.03")
    assert session.set("preset", "paper-24v")
    assert session.scenario == edrm.scenarios.preset("paper-24v")
    assert session.value("simulation.voltage_limit") == 24.0
    assert not session.set("preset", "nosuch") and "nosuch" in session.errors["preset"]


def test_a_run_that_stops_keeps_its_partial_result_and_says_when():
    session = DesignSession(edrm.scenarios.paper().with_({"simulation.max_joint_speed": 0.5}))
    outcome = session.run()
    assert outcome.message.startswith("the run stopped: ") and "at t = " in outcome.message
    assert outcome.result is not None and outcome.result.t[-1] < 10.0


def test_an_unstable_design_is_refused_with_its_eigenvalues():
    session = DesignSession(edrm.scenarios.paper())
    assert session.set("controller.gains.method", "place")
    before = session.scenario
    assert not session.set("controller.gains.poles", "10, -1, -2")
    assert session.scenario == before
    assert "has eigenvalues 10, -1, -2" in session.errors["controller.gains.poles"]


def test_the_session_toml_loads_back_as_the_same_scenario():
    session = DesignSession(edrm.scenarios.paper())
    session.set(MU, "250, 6, 0.03")
    session.set("simulation.voltage_limit", 30.0)
    assert edrm.config.scenario_from_toml(session.toml()) == session.scenario


def test_error_keys_split_a_multi_line_message_by_key():
    message = "invalid scenario (page):\n  - a.b: 1 is not allowed; x\n  - c: 2 is not allowed; y"
    assert error_keys(message) == {"a.b": "a.b: 1 is not allowed; x", "c": "c: 2 is not allowed; y"}
    assert error_keys("something failed") == {"": "something failed"}


# ---- the Panel page, without a browser ------------------------------------------------------------------------


def test_the_page_shows_the_runs_metrics_and_a_refused_value_by_its_field():
    from edrm.app._page import DesignPage, metrics_html

    page = DesignPage(edrm.scenarios.paper())
    page.widgets[MU].value = "250, 6, 0.03"
    changed = edrm.scenarios.paper().with_({MU: [250.0, 6.0, 0.03]})
    assert page.metrics.object == metrics_html(_metrics(changed))
    assert 'data-run="2"' in page.status.object
    page.widgets["simulation.control_rate"].value = -5.0
    assert page.messages["simulation.control_rate"].visible
    assert "Input should be greater than 0" in page.messages["simulation.control_rate"].object
    assert 'data-run="2"' in page.status.object  # not re-run
    assert page.widgets["simulation.control_rate"].value == -5.0  # what the user typed stays, to be corrected


def test_a_run_that_cannot_start_empties_the_plots_and_says_why_on_the_page():
    from edrm.app._page import DesignPage

    page = DesignPage(edrm.scenarios.paper())
    page.widgets["simulation.control_rate"].value = 1e9
    assert "run 2 could not start" in page.status.object and "would take" in page.status.object
    assert len(page.error_source.data["t"]) == 0 and "data-key" not in page.metrics.object
    page.widgets["simulation.control_rate"].value = 1000.0
    assert "run 3: simulated in" in page.status.object and len(page.error_source.data["t"]) > 0


def test_the_metrics_table_carries_each_exact_value():
    from edrm.app._page import metrics_html

    metrics = _metrics(edrm.scenarios.paper())
    text = metrics_html(metrics)
    exact = dict(re.findall(r'data-key="(\w+)".*?data-value="([^"]+)"', text))
    assert {key: float(value) for key, value in exact.items()} == {
        key: value for key, value in metrics.items() if key in exact
    }
    assert "rms_task_error_m" in exact and "steps" not in exact


def test_an_error_inside_a_change_is_a_message_and_the_page_goes_on(monkeypatch, caplog):
    from edrm.app._page import DesignPage

    page = DesignPage(edrm.scenarios.paper())

    def broken(key, value):
        raise RuntimeError("boom")

    monkeypatch.setattr(page.session, "set", broken)
    page.widgets["controller.a0"].value = 9000.0  # must not raise
    assert "internal error while applying controller.a0" in page.status.object
    assert "boom" not in page.status.object and "Traceback" not in page.status.object
    monkeypatch.undo()
    page.widgets["controller.a0"].value = 9000.0 + 1
    assert 'data-run="2"' in page.status.object


def test_choosing_a_preset_rebuilds_the_controls():
    from edrm.app._page import DesignPage

    page = DesignPage(edrm.scenarios.paper())
    page.widgets["controller.kind"].value = "smc"
    assert page.cards["smc"].visible and not page.cards["proposed"].visible
    page.widgets["preset"].value = "paper-24v"
    assert page.widgets["simulation.voltage_limit"].value == 24.0
    assert page.widgets["controller.kind"].value == "proposed"


# ---- the command --------------------------------------------------------------------------------------------


def test_app_refuses_an_unknown_scenario_and_a_bad_port():
    runner = CliRunner()
    result = runner.invoke(cli, ["app", "nosuch"])
    assert result.exit_code == 2 and "neither a preset" in result.output
    result = runner.invoke(cli, ["app", "paper", "--port", "70000"])
    assert result.exit_code == 2 and "port: 70000 is not allowed" in result.output


def test_app_refuses_a_port_in_use():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ConfigError, match=rf"port: {port} is not allowed; it cannot be served"):
            edrm.app.serve_app(edrm.scenarios.paper(), port=port)


def _app_refused(*arguments: str) -> str:
    result = CliRunner().invoke(cli, ["app", "paper", *arguments])
    text = " ".join(result.output.split())  # rich wraps long lines
    assert result.exit_code == 2, text
    assert "error:" in text and "Traceback" not in text and not isinstance(result.exception, socket.gaierror)
    return text


@pytest.mark.parametrize("port", ["0", "5006"])
def test_app_refuses_an_address_that_does_not_resolve_by_its_option(port):
    text = _app_refused("--address", "999.1.1.1", "--port", port)
    assert "--address: '999.1.1.1' is not allowed; it does not resolve" in text
    assert "127.0.0.1 or localhost" in text and "0.0.0.0" in text  # what is allowed
    assert "--port" not in text  # the port is not at fault


@pytest.mark.parametrize("address", ["", " ", "192.0.2.1"], ids=["empty", "blank", "not-this-machines"])
def test_app_refuses_an_address_it_cannot_listen_on(address):
    text = _app_refused("--address", address, "--port", "0")
    assert f"--address: {address!r} is not allowed" in text and "127.0.0.1 or localhost" in text


def test_app_names_the_port_for_a_port_problem():
    assert "--port: 70000 is not allowed; an integer from 0" in _app_refused("--port", "70000")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        text = _app_refused("--port", str(port))
    assert f"--port: {port} is not allowed; it cannot be served on 127.0.0.1" in text and "--address" not in text


def test_serve_app_names_its_own_arguments():
    with pytest.raises(ConfigError, match=r"^address: '999\.1\.1\.1' is not allowed; it does not resolve"):
        edrm.app.serve_app(edrm.scenarios.paper(), port=0, address="999.1.1.1")
    from edrm.app._server import free_port

    assert 0 < free_port("::1" if socket.has_ipv6 and _has_loopback6() else "127.0.0.1") <= 65535


def _has_loopback6() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True
