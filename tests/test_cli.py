"""The ``edrm`` command: outputs, their exact formats, and its error paths."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.cli import app

runner = CliRunner()

EXPECTED_HEADER = "t_s,h_x_m,h_y_m,hd_x_m,hd_y_m,Vd_x_m,Vd_y_m,u1_V,u2_V,q1_rad,q2_rad,qdot1_rad_s,qdot2_rad_s"
EXPECTED_METRIC_KEYS = {
    "rms_task_error_m", "max_task_error_m", "rms_path_error_m", "max_path_error_m", "max_abs_voltage_V",
    "rms_voltage_V", "voltage_total_variation_V", "final_time_s", "steps",
}  # fmt: skip


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    result = runner.invoke(app, ["run", "paper", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_run_paper_writes_every_output(paper_run):
    out, output = paper_run
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png", "metrics.json", "timeseries.csv", "scenario.toml"):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "rms_task_error_m" in output  # the summary table


def test_metrics_json_has_exactly_the_keys_and_matches_the_api(paper_run):
    out, _ = paper_run
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == EXPECTED_METRIC_KEYS == set(METRIC_KEYS)
    assert metrics["steps"] == 10_000
    assert metrics["final_time_s"] == pytest.approx(10.0)
    api = edrm.simulate(edrm.scenarios.paper()).metrics().as_dict()
    for key in EXPECTED_METRIC_KEYS:
        assert metrics[key] == pytest.approx(api[key], rel=1e-12), key


def test_timeseries_csv_header_and_rows(paper_run):
    out, _ = paper_run
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert lines[0] == EXPECTED_HEADER
    assert len(lines) == 1 + 10_001  # one row per control sample, t = 0 .. 10 s
    rows = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.diff(rows[:, 0]), 1e-3, rtol=1e-9)
    # the recorded metrics follow from the recorded series
    metrics = json.loads((out / "metrics.json").read_text())
    task_error = np.hypot(rows[:, 1] - rows[:, 3], rows[:, 2] - rows[:, 4])
    assert np.sqrt(np.mean(task_error**2)) == pytest.approx(metrics["rms_task_error_m"], rel=1e-9)
    assert np.max(np.abs(rows[:, 7:9])) == pytest.approx(metrics["max_abs_voltage_V"], rel=1e-12)
    assert np.sum(np.abs(np.diff(rows[:, 7:9], axis=0))) == pytest.approx(metrics["voltage_total_variation_V"], rel=1e-9)


def test_scenario_toml_is_the_scenario_that_ran(paper_run):
    out, _ = paper_run
    assert edrm.load_scenario(out / "scenario.toml") == edrm.scenarios.paper()


def test_run_file_with_ablation(tmp_path):
    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text('name = "short"\n[simulation]\nduration = 0.5\n')
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out), "--no-corrective"])
    assert result.exit_code == 0, result.output
    ran = edrm.load_scenario(out / "scenario.toml")
    assert ran.controller.corrective is False
    assert ran.simulation.duration == 0.5
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 500
    direct = edrm.simulate(ran).metrics()
    assert metrics["rms_task_error_m"] == pytest.approx(direct.rms_task_error_m, rel=1e-12)


def test_scenario_show_prints_loadable_toml(tmp_path):
    result = runner.invoke(app, ["scenario", "show", "paper"])
    assert result.exit_code == 0, result.output
    file = tmp_path / "shown.toml"
    file.write_text(result.output)
    assert edrm.load_scenario(file) == edrm.scenarios.paper()


def test_analyze_prints_the_paper_eigenvalues():
    result = runner.invoke(app, ["analyze", "paper"])
    assert result.exit_code == 0, result.output
    assert result.output.count("-43.5850") == 2
    assert result.output.count("-116.2075 ± 172.9127j") == 2
    assert "bound factor" in result.output


def test_analyze_with_q_matrix_changes_the_bound():
    default = runner.invoke(app, ["analyze", "paper"]).output
    weighted = runner.invoke(app, ["analyze", "paper", "--q-diagonal", "10,10,10"])
    assert weighted.exit_code == 0, weighted.output
    assert weighted.output != default
    bad = runner.invoke(app, ["analyze", "paper", "--q-diagonal", "a,b"])
    assert bad.exit_code == 2
    assert "--q-diagonal" in bad.output


@pytest.mark.parametrize(
    ("arguments", "expected"),
    [
        (["run", "nosuchpreset"], "neither a preset"),
        (["run", "missing.toml"], "does not exist"),
        (["scenario", "show", "nosuchpreset"], "neither a preset"),
        (["analyze", "missing.toml"], "does not exist"),
    ],
)
def test_bad_scenario_names_are_clear_errors(arguments, expected):
    result = runner.invoke(app, arguments)
    assert result.exit_code == 2
    assert expected in result.output
    assert "Traceback" not in result.output


def test_invalid_file_reports_key_value_and_allowed(tmp_path):
    scenario_file = tmp_path / "bad.toml"
    scenario_file.write_text("[motors]\nR = -1.0\n")
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "motors.R" in result.output and "-1.0" in result.output and "greater than 0" in result.output


def test_failed_run_keeps_partial_results(tmp_path):
    # a set point at full reach swings the arm violently: the run stops (runaway speed) early
    scenario_file = tmp_path / "singular.toml"
    scenario_file.write_text(
        "[path]\nkind = \"point\"\ntarget = [1.0809, 0.0]\n[initial]\nq = [0.0, 0.6]\n[simulation]\nduration = 2.0\n"
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert "t =" in result.output
    rows = list(csv.reader((out / "timeseries.csv").open()))
    assert rows[0] == EXPECTED_HEADER.split(",")
    assert len(rows) > 2
