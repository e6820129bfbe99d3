"""Every script in ``examples/`` runs, with quick settings, and produces what it says it does.

The scripts are found with a glob, so a new example is run here without editing this file. The
convention (CONTRIBUTING.md): every example starts with a docstring that has a ``Run::`` section,
takes ``--duration`` (s) and ``--out`` (a folder it writes into), and one that runs a study also
takes ``--trials`` and ``--workers``. An example named in :data:`CHECKS` is also checked for what
it must produce; any other must exit 0 and write at least one file.
"""

from __future__ import annotations

import ast
import csv
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

import edrm

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
DURATION = 0.3
TRIALS = 8
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def quick_arguments(script: Path, out: Path) -> list[str]:
    """The quick settings for ``script``: 0.3 s, into ``out``; 8 trials on one worker for a study."""
    arguments = ["--duration", str(DURATION), "--out", str(out)]
    if '"--trials"' in script.read_text(encoding="utf-8"):
        arguments += ["--trials", str(TRIALS), "--workers", "1"]
    return arguments


def assert_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert path.stat().st_size > 10_000, f"{path} is too small to hold a figure"


def read_json(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def check_paper(out: Path, stdout: str) -> None:
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        assert_png(out / name)
    metrics = read_json(out / "metrics.json")
    assert metrics["final_time_s"] == pytest.approx(DURATION)
    assert metrics["steps"] == 300
    # measured: 6.9e-5 m at 0.3 s (the start-up transient dominates; 1.5e-5 m over 10 s); the ablation 8.8e-4 m
    assert 1e-6 < metrics["rms_task_error_m"] < 1e-4
    ratio = float(stdout.split("rms task error ")[1].split(" times")[0])
    assert ratio > 5  # measured 13 at 0.3 s (47 over 10 s)


def check_custom_scenario(out: Path, stdout: str) -> None:
    scenario = edrm.load_scenario(out / "scenario.toml")  # the file it wrote runs as it is
    assert scenario.name == "p2-place"  # the name it wrote, not the file's
    assert scenario.motors.L == pytest.approx(1e-3)
    assert len(scenario.controller.alpha) == 2
    assert scenario.controller.gains.method == "place"
    assert scenario.simulation.voltage_limit == pytest.approx(30.0)
    assert scenario.simulation.duration == pytest.approx(DURATION)
    assert stdout.count("-40.00") == 2  # the placed pole, on both axes
    metrics = read_json(out / "metrics.json")
    assert 1e-6 < metrics["rms_task_error_m"] < 1e-4  # measured 6.0e-5 m at 0.3 s
    assert metrics["max_abs_voltage_V"] <= 30.0
    assert metrics["saturated_fraction"] == 0.0


def check_custom_controller(out: Path, stdout: str) -> None:
    assert_png(out / "fig2_task_error.png")
    metrics = read_json(out / "metrics.json")
    assert metrics["steps"] == 300
    # measured 6.4e-3 m: the PD law tracks, within 2 cm, and far less closely than the paper's controller
    assert 1e-3 < metrics["rms_task_error_m"] < 2e-2
    assert "pd-gravity" in stdout and "proposed" in stdout


def check_monte_carlo(out: Path, stdout: str) -> None:
    with open(out / "trials.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == TRIALS
    assert {row["status"] for row in rows} == {"ok"}
    summary = read_json(out / "summary.json")
    assert summary["count"] == summary["requested"] == TRIALS
    assert summary["failures"] == 0
    rms = summary["metrics"]["rms_task_error_m"]
    assert 1e-6 < rms["median"] <= rms["p95"] <= rms["max"] < 1e-3  # measured 3.8e-5, 1.8e-4, 1.9e-4 m
    worst = max(float(row["rms_task_error_m"]) for row in rows)
    assert f"worst trial rms_task_error_m = {worst:.4g}" in stdout  # the re-run alone gives its row
    assert_png(out / "fig_mc_hist.png")
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        assert_png(out / "worst_trial" / name)


def check_compare(out: Path, stdout: str) -> None:
    names = ["proposed", "inverse-dynamics-pd", "smc-boundary-layer", "tde"]
    table = (out / "comparison.md").read_text(encoding="utf-8")
    assert table in stdout
    for name in names:
        assert f"| `{name}` |" in table
    assert f"the same {TRIALS} sampled plants" in table
    with open(out / "comparison.csv", newline="", encoding="utf-8") as handle:
        rows = {row["controller"]: row for row in csv.DictReader(handle)}
    assert list(rows) == names
    rms = {name: float(row["rms_task_error_m"]) for name, row in rows.items()}
    assert rms["proposed"] < rms["inverse-dynamics-pd"] / 5  # measured 6.9e-5 against 8.8e-4 m
    assert_png(out / "fig_compare_error.png")


CHECKS: dict[str, Callable[[Path, str], None]] = {
    "paper.py": check_paper,
    "custom_scenario.py": check_custom_scenario,
    "custom_controller.py": check_custom_controller,
    "monte_carlo.py": check_monte_carlo,
    "compare.py": check_compare,
}


def test_the_examples_are_found():
    assert {path.name for path in EXAMPLES} >= set(CHECKS)


@pytest.mark.parametrize("script", EXAMPLES, ids=[path.name for path in EXAMPLES])
def test_example_says_what_it_shows_and_how_to_run_it(script):
    docstring = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8")))
    assert docstring, f"{script.name} has no module docstring"
    assert "Run::" in docstring and f"python examples/{script.name}" in docstring


@pytest.mark.parametrize("script", EXAMPLES, ids=[path.name for path in EXAMPLES])
def test_example_runs(script, tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    process = subprocess.run(
        [sys.executable, str(script), *quick_arguments(script, out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert process.returncode == 0, f"{script.name} failed:\n{process.stdout}\n{process.stderr}"
    assert out.is_dir() and any(path.is_file() for path in out.rglob("*")), f"{script.name} wrote nothing"
    check = CHECKS.get(script.name)
    if check is not None:
        check(out, process.stdout)
