"""The ``edrm`` command: outputs, their exact formats, and its error paths."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm._output import MANIFEST_NAME
from edrm.analysis import METRIC_KEYS
from edrm.analysis._metrics import ORIENTATION_METRIC_KEYS
from edrm.cli import app

runner = CliRunner()

EXPECTED_HEADER = "t_s,h_x_m,h_y_m,hd_x_m,hd_y_m,Vd_x_m,Vd_y_m,u1_V,u2_V,q1_rad,q2_rad,qdot1_rad_s,qdot2_rad_s"
EXPECTED_METRIC_KEYS = {
    "rms_task_error_m", "max_task_error_m", "rms_path_error_m", "max_path_error_m", "max_abs_voltage_V",
    "rms_voltage_V", "voltage_total_variation_V", "saturated_fraction", "final_time_s", "steps",
}  # fmt: skip


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    result = runner.invoke(app, ["run", "paper", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_run_paper_writes_every_output(paper_run):
    out, output = paper_run
    figures = ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png")
    for name in (*figures, "metrics.json", "timeseries.csv", "scenario.toml"):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "rms_task_error_m" in output  # the summary table
    assert "warning" not in output  # the paper's run is not flagged as useless
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert manifest["command"] == "edrm run"
    assert manifest["arguments"] == {"scenario": "paper", "no_corrective": False, "plant": None}
    assert manifest["files"] == sorted(p.name for p in out.iterdir() if p.name != MANIFEST_NAME)


def test_metrics_json_has_exactly_the_keys_and_matches_the_api(paper_run):
    out, _ = paper_run
    metrics = json.loads((out / "metrics.json").read_text())
    # every metric but a pose task's orientation errors, which a planar run leaves out
    assert set(metrics) == EXPECTED_METRIC_KEYS == set(METRIC_KEYS) - set(ORIENTATION_METRIC_KEYS)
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
    total_variation = np.sum(np.abs(np.diff(rows[:, 7:9], axis=0)))
    assert total_variation == pytest.approx(metrics["voltage_total_variation_V"], rel=1e-9)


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


def test_ablation_figure_overlays_the_proposed_controller(tmp_path, monkeypatch):
    import edrm.plotting

    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text('name = "short"\n[simulation]\nduration = 0.5\n')
    drawn = []
    original = edrm.plotting.plot_ablation_overlay

    def spy(proposed, ablation, **options):
        drawn.append((proposed, ablation))
        return original(proposed, ablation, **options)

    monkeypatch.setattr(edrm.plotting, "plot_ablation_overlay", spy)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out), "--no-corrective"])
    assert result.exit_code == 0, result.output
    assert len(drawn) == 1
    proposed, ablation = drawn[0]
    scenario = edrm.load_scenario(scenario_file)
    np.testing.assert_array_equal(proposed.u, edrm.simulate(scenario).u)  # the scenario as written
    rows = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(ablation.u, rows[:, 7:9], rtol=1e-15)  # the run that was logged
    assert (out / "fig2_task_error.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # without --no-corrective there is nothing to overlay
    drawn.clear()
    assert runner.invoke(app, ["run", str(scenario_file), "--out", str(tmp_path / "plain")]).exit_code == 0
    assert drawn == []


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
    for text in ("a,b", "1,1", "1,0,1", "1,nan,1"):  # not numbers, the wrong length, not positive
        bad = runner.invoke(app, ["analyze", "paper", "--q-diagonal", text])
        assert bad.exit_code == 2, bad.output
        assert f"--q-diagonal: {text!r} is not allowed; 3 comma-separated numbers > 0" in bad.output
        assert "Traceback" not in bad.output


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_analyze_refuses_a_bad_xi_norm(value):
    result = runner.invoke(app, ["analyze", "paper", "--xi-norm", value])
    assert result.exit_code == 2, result.output
    assert "--xi-norm:" in result.output and "a finite number >= 0 is required" in result.output


@pytest.mark.parametrize(
    ("arguments", "expected"),
    [
        (["run", "nosuchpreset"], "neither a preset"),
        (["run", "missing.toml"], "does not exist"),
        (["scenario", "show", "nosuchpreset"], "neither a preset"),
        (["analyze", "missing.toml"], "does not exist"),
        (["run", ""], "scenario: '' is not allowed; a preset name (paper, "),  # not the current folder
        (["analyze", " "], "scenario: ' ' is not allowed; a preset name (paper, "),
    ],
)
def test_bad_scenario_names_are_clear_errors(arguments, expected):
    result = runner.invoke(app, arguments)
    assert result.exit_code == 2
    assert expected in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize("command", [["run"], ["analyze"], ["scenario", "show"], ["montecarlo"], ["app"]])
def test_a_folder_as_the_scenario_says_it_is_a_folder_and_what_is_allowed(tmp_path, command):
    folder = tmp_path / "scenarios.toml"  # a folder, even with a file's ending
    folder.mkdir()
    result = runner.invoke(app, [*command, str(folder)])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert f"scenario: {str(folder)!r} is not allowed: it is a folder" in text and "does not exist" not in text
    assert "a preset name (paper, " in text and "or a scenario TOML file is required" in text
    with pytest.raises(edrm.ConfigError, match="is not allowed: it is a folder; a TOML file is required"):
        edrm.load_scenario(folder)
    with pytest.raises(edrm.ConfigError, match="scenario file: '' is not allowed; a path to a TOML file is required"):
        edrm.load_scenario("")


def _plant_refused(tmp_path, toml: str, plant: str) -> str:
    scenario_file = tmp_path / "mine.toml"
    scenario_file.write_text(toml)
    result = runner.invoke(app, ["run", str(scenario_file), "--plant", plant, "--out", str(tmp_path / "out")])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert "with_()" not in text and "Traceback" not in text  # a call the user never made
    assert not (tmp_path / "out").exists()
    return text


def test_plant_option_errors_name_the_option_and_the_file(tmp_path):
    text = _plant_refused(tmp_path, "", "nosuch")
    assert "--plant: 'nosuch' is not allowed; one of 'edrm', 'mujoco' is required" in text
    pytest.importorskip("mujoco")
    # valid as a file, not with the MuJoCo plant: the message names the file and the option
    text = _plant_refused(tmp_path, '[simulation]\ncontrol_mode = "continuous"\n', "mujoco")
    assert f"invalid scenario ({tmp_path / 'mine.toml'} with --plant mujoco)" in text
    assert "simulation.control_mode" in text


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
        '[path]\nkind = "point"\ntarget = [1.0809, 0.0]\n[initial]\nq = [0.0, 0.6]\n[simulation]\nduration = 2.0\n'
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert "t =" in result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    rows = list(csv.reader((out / "timeseries.csv").open()))
    assert rows[0] == EXPECTED_HEADER.split(",")
    assert len(rows) > 2
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged"
    assert "max_joint_speed" in metrics["reason"]
    # the failure is at the sample after the last one logged
    assert metrics["failure_time_s"] == pytest.approx(float(rows[-1][0]) + 1e-3, abs=1e-12)
    assert set(metrics) == {"status", "reason", "failure_time_s"} | EXPECTED_METRIC_KEYS
    assert metrics["steps"] == len(rows) - 2
    for name in ("scenario.toml", "fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        assert (out / name).is_file(), name


@pytest.mark.parametrize(
    ("toml", "status", "reason"),
    [
        ("[initial]\nq = [0.3, 0.0]\n", "singular", "near singular"),  # q2 = 0: the arm is stretched out
        ("[initial]\nqd = [5.0, 0.0]\n[simulation]\nmax_joint_speed = 1.0\n", "diverged", "max_joint_speed"),
    ],
    ids=["start-at-singularity", "runaway-limit-below-start"],
)
def test_run_failing_at_its_first_sample_writes_the_failure(tmp_path, toml, status, reason):
    scenario_file = tmp_path / "first.toml"
    scenario_file.write_text(toml)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    assert "stopped at its first sample, nothing was simulated" in result.output
    assert "at t = 0 s" in result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == status
    assert reason in metrics["reason"]
    assert metrics["failure_time_s"] == 0.0
    assert set(metrics) == {"status", "reason", "failure_time_s"} | EXPECTED_METRIC_KEYS
    assert all(metrics[key] is None for key in EXPECTED_METRIC_KEYS)  # nothing to measure
    assert edrm.load_scenario(out / "scenario.toml") == edrm.load_scenario(scenario_file)
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "metrics.json", "scenario.toml"]


def test_run_at_the_voltage_limit_says_its_results_are_useless(tmp_path):
    # a 1 V limit holds both motors at the limit throughout: the arm falls away from the circle
    scenario_file = tmp_path / "limited.toml"
    scenario_file.write_text("[simulation]\nvoltage_limit = 1\nduration = 2.0\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario_file), "--out", str(out)])
    assert result.exit_code == 0, result.output  # the run completed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["saturated_fraction"] == 1.0
    assert metrics["max_task_error_m"] > 0.5
    assert "warning: the voltages were at the limit (simulation.voltage_limit = 1 V) on 100 % of samples" in (
        result.output
    )
    assert "warning: the arm lost its reference: max ||h - h_d|| = " in result.output
    assert "exceeds 30 mm (10 % of the path's 0.3 m diameter)" in result.output
    assert "the run completed, but its results are likely useless" in result.output


def _metrics(**changes):
    values = edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 0.05})).metrics().as_dict()
    values.update(changes)
    return values


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({}, []),
        ({"saturated_fraction": 0.37}, ["the voltages were at the limit on 37 % of samples"]),
        ({"saturated_fraction": 0.05}, ["the voltages were at the limit on 5.0 % of samples"]),
        ({"saturated_fraction": 0.0499}, []),
        ({"saturated_fraction": float("nan")}, []),
        (
            {"max_task_error_m": 0.0301},
            ["the arm lost its reference: max ||h - h_d|| = 30.1 mm exceeds 30 mm (10 % of the path's 0.3 m diameter)"],
        ),
        ({"max_task_error_m": 0.0299}, []),
    ],
)
def test_result_warnings_thresholds_on_the_paper_circle(changes, expected):
    from edrm.analysis import result_warnings

    assert result_warnings(_metrics(**changes), edrm.scenarios.paper()) == expected


def test_result_warnings_thresholds_scale_with_the_path():
    from edrm.analysis._warnings import lost_path_threshold_m, result_warnings

    paper = edrm.scenarios.paper()
    assert lost_path_threshold_m(paper) == pytest.approx(0.03)  # 10 % of the 0.3 m diameter
    small = paper.with_({"path.radius": 0.05})
    assert lost_path_threshold_m(small) == pytest.approx(0.01)
    large = paper.with_({"path.radius": 0.27})
    assert lost_path_threshold_m(large) == 0.05  # the absolute cap
    point = paper.with_({"path": {"kind": "point", "target": [0.5, 0.3]}})
    assert lost_path_threshold_m(point) == 0.05  # a set point has no size
    assert result_warnings({"max_task_error_m": 0.06}, point) == [
        "the arm lost its reference: max ||h - h_d|| = 60 mm exceeds 50 mm (the absolute threshold)"
    ]
    limited = paper.with_({"simulation.voltage_limit": 12.0})
    assert result_warnings({"saturated_fraction": 0.5}, limited) == [
        "the voltages were at the limit (simulation.voltage_limit = 12 V) on 50 % of samples"
    ]


_HELP_COMMANDS = [
    [], ["run"], ["analyze"], ["montecarlo"], ["compare"], ["bench"],
    ["scenario"], ["scenario", "show"], ["scenario", "list"],
]  # fmt: skip


@pytest.mark.parametrize("columns", ["80", "200"])
@pytest.mark.parametrize("command", _HELP_COMMANDS, ids=lambda c: " ".join(c) or "edrm")
def test_help_shows_no_type_marker_beside_flags(command, columns):
    # typer's rich help printed "<bool>" beside every flag (also --help), as if it took a value
    result = runner.invoke(app, [*command, "--help"], env={"COLUMNS": columns, "TERMINAL_WIDTH": columns})
    assert result.exit_code == 0, result.output
    assert "--help" in result.output
    for marker in ("<bool>", "BOOLEAN", "<BOOLEAN>"):
        assert marker not in result.output, (command, marker)


def test_help_flags_are_listed_without_markers():
    for command, flag in ((["run"], "--no-corrective"), (["montecarlo"], "--compare-ablation")):
        output = runner.invoke(app, [*command, "--help"]).output
        line = next(line for line in output.splitlines() if flag in line)
        # the flag is followed directly by its help text: no value type between them
        assert line.split(flag, 1)[1].split()[0] in ("Switch", "Also"), line
    run_help = runner.invoke(app, ["run", "--help"]).output
    assert "DIR" in run_help and "SCENARIO" in run_help
    # the argument's name says what it is: no "<str>" after it
    line = next(line for line in run_help.splitlines() if "SCENARIO" in line and "preset" in line)
    assert "<str>" not in line, line


def test_help_in_a_real_terminal_has_no_type_markers():
    """``edrm run --help`` and ``edrm montecarlo --help`` on a pseudo-terminal 100 columns wide."""
    import fcntl
    import os
    import pty
    import re
    import struct
    import subprocess
    import sys
    import termios
    from pathlib import Path

    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]

    for command in ("run", "montecarlo"):
        leader, follower = pty.openpty()
        fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 100, 0, 0))
        environment = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES", "TERMINAL_WIDTH")}
        environment["TERM"] = "xterm-256color"
        process = subprocess.Popen(
            [*launcher, command, "--help"],
            stdin=follower, stdout=follower, stderr=follower, env=environment, close_fds=True,
        )  # fmt: skip
        os.close(follower)
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # EIO: the terminal closed
                break
            if not chunk:
                break
            chunks.append(chunk)
        os.close(leader)
        assert process.wait(timeout=60) == 0
        output = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", b"".join(chunks).decode("utf-8", "replace"))  # colours off
        assert "--help" in output and "Usage: edrm" in output, output
        assert "<bool>" not in output and "BOOLEAN" not in output, output


def test_a_crash_inside_the_simulator_is_not_hidden(tmp_path, monkeypatch):
    """A bug in edrm's own code must reach the user as a traceback, not as a tidy message."""
    from edrm.simulation import _compiled

    def broken(**kwargs):
        raise RuntimeError("injected")

    monkeypatch.setattr(_compiled, "simulate_compiled", broken)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", "paper", "--out", str(out)])
    assert result.exit_code == 1
    assert isinstance(result.exception, RuntimeError) and str(result.exception) == "injected"
    assert not out.exists()  # nothing half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temporary folder, no lock file left


def test_a_crash_prints_a_traceback_in_a_real_process(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from edrm.simulation import _compiled\n"
        "def broken(**kwargs):\n"
        "    raise RuntimeError('injected')\n"
        "_compiled.simulate_compiled = broken\n"
        "from edrm.cli import main\n"
        "sys.argv = ['edrm', 'run', 'paper', '--out', sys.argv[1]]\n"
        "main()\n"
    )
    process = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "out")], capture_output=True, text=True, timeout=120
    )
    assert process.returncode == 1
    assert "Traceback" in process.stderr and "RuntimeError: injected" in process.stderr


def test_montecarlo_table_shows_every_metric_by_name_and_unit(tmp_path):
    from edrm.analysis import METRIC_LABELS

    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text('name = "short"\n[simulation]\nduration = 0.3\n')
    out = tmp_path / "mc"
    arguments = ["montecarlo", str(scenario_file), "--trials", "3", "--workers", "1", "--out", str(out)]
    result = runner.invoke(app, arguments)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())["metrics"]
    rows = {line.split("│")[1].strip(): line for line in result.output.splitlines() if line.count("│") == 5}
    # final_time_s and steps are constant over finished trials; a planar task has no orientation errors
    shown = [key for key in METRIC_KEYS if key not in ("final_time_s", "steps", *ORIENTATION_METRIC_KEYS)]
    assert sorted(rows) == sorted(METRIC_LABELS[key][0] for key in shown)
    for key in shown:
        label, scale = METRIC_LABELS[key]
        cells = [cell.strip() for cell in rows[label].split("│")[2:5]]
        assert cells == [f"{scale * summary[key][column]:.4g}" for column in ("median", "p95", "max")], key
    assert METRIC_LABELS["rms_task_error_m"] == ("rms task error (mm)", 1e3)
    assert not any(key in result.output for key in METRIC_KEYS)  # no raw keys


def test_compare_prints_warnings_and_its_monte_carlo_table(tmp_path):
    scenario_file = tmp_path / "limited.toml"
    scenario_file.write_text('name = "limited"\n[simulation]\nduration = 0.3\nvoltage_limit = 1\n')
    out = tmp_path / "cmp"
    arguments = ["compare", str(scenario_file), "--controllers", "proposed,inverse-dynamics-pd", "--trials", "3"]
    result = runner.invoke(app, [*arguments, "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("proposed", "inverse-dynamics-pd"):
        limit = "the voltages were at the limit (simulation.voltage_limit = 1 V) on 100 % of samples"
        assert f"warning: {name}: {limit}" in result.output
    assert "Monte Carlo, 3 sampled plants (the same for each controller): median (p95)" in result.output
    table = {line.split("│")[1].strip(): line for line in result.output.splitlines() if line.count("│") == 6}
    mc_rows = {name: line for name, line in table.items() if line.rstrip().endswith("0 of 3 │")}
    assert sorted(mc_rows) == ["inverse-dynamics-pd", "proposed"]
    with open(out / "comparison_mc.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    assert header[:6] == ["controller", "trial", "seed", "status", "reason", "failure_time_s"]
    assert header[-len(METRIC_KEYS) :] == list(METRIC_KEYS)
    assert "m1" in header and "R_2" in header  # the sampled parameters
    assert [(row[0], row[1]) for row in rows[1:]] == [
        ("proposed", "0"), ("proposed", "1"), ("proposed", "2"),
        ("inverse-dynamics-pd", "0"), ("inverse-dynamics-pd", "1"), ("inverse-dynamics-pd", "2"),
    ]  # fmt: skip
    study = edrm.monte_carlo(edrm.load_scenario(scenario_file), trials=3, seed=0, workers=1)
    rms = header.index("rms_task_error_m")
    assert [float(row[rms]) for row in rows[1:4]] == study.metric("rms_task_error_m").tolist()
