"""The hand-written solve_ivp closed loop (benchmark path c) and the bench command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm.benchmark import solve_ivp_closed_loop
from edrm.cli import app
from edrm.cli._app import format_ratio


def test_solve_ivp_agrees_with_continuous_time_control():
    # another implementation of the same continuous closed loop: scipy's DOP853 at tight
    # tolerances against edrm's RK4 with the controller evaluated at every stage
    scenario = edrm.scenarios.paper().with_(
        {"simulation.duration": 0.5, "simulation.control_mode": "continuous", "simulation.substeps": 4}
    )
    built = scenario.build()
    reference = solve_ivp_closed_loop(built, method="DOP853", max_step=1e-3, rtol=1e-11, atol=1e-13)
    assert reference.success
    result = edrm.simulate(scenario)
    np.testing.assert_allclose(result.q, reference.y[:2].T, atol=1e-8)
    np.testing.assert_allclose(result.hd, reference.y[-4:-2].T, atol=1e-10)
    np.testing.assert_allclose(result.controller_state, reference.y[4:6].T, atol=1e-10)


def test_bench_command_writes_the_keys(tmp_path):
    out = tmp_path / "bench.json"
    arguments = [
        "bench",
        "--repeats",
        "2",
        "--slow-repeats",
        "1",
        "--trials",
        "4",
        "--ur5-trials",
        "2",
        "--workers",
        "1",
    ]
    arguments += ["--json", str(out)]
    result = CliRunner().invoke(app, arguments)
    assert result.exit_code == 0, result.output
    numbers = json.loads(out.read_text())
    measured = (
        "single_compiled_median_s", "single_readable_median_s", "single_solve_ivp_median_s", "mc_4_compiled_s",
        "ur5_position_readable_median_s", "ur5_readable_median_s", "ur5_position_compiled_median_s",
        "ur5_compiled_median_s", "mc_2_ur5_compiled_s", "ur5_pinocchio_loop_median_s", "paper_urdf_compiled_median_s",
        "paper_urdf_beside_compiled_median_s", "single_mujoco_plant_median_s", "ur5_mujoco_plant_median_s",
        "warm_run_paper_median_s", "imports_beside_warm_run_median_s", "warm_run_paper_cpu_s",
        "imports_beside_warm_run_cpu_s",
    )  # fmt: skip
    for key in (*measured, "cpu_count"):
        assert numbers[key] > 0, key
    assert numbers["interrupted"] is False
    ratio = numbers["single_readable_median_s"] / numbers["single_compiled_median_s"]
    assert numbers["readable_over_compiled"] == ratio
    compiled_row = next(line for line in result.output.splitlines() if "(a) compiled core" in line)
    assert compiled_row.split("│")[-2].strip() == "1.0"  # the ratio column, two significant digits
    readable_row = next(line for line in result.output.splitlines() if "(b) readable" in line)
    assert readable_row.split("│")[-2].strip() == format_ratio(numbers["readable_over_compiled"])
    for label, key in (
        ("ur5-position, 3-joint URDF arm (readable", "ur5_position_readable_over_compiled"),
        ("ur5, 6-joint pose task (compiled", "ur5_compiled_over_compiled"),
        ("paper-urdf over the two-link core", "paper_urdf_compiled_over_compiled"),
        ("ur5: the peer over", "ur5_pinocchio_loop_over_ur5_compiled"),
        ("paper on the MuJoCo plant", "single_mujoco_plant_over_compiled"),
        ("ur5 on the MuJoCo plant", "ur5_mujoco_plant_over_compiled"),
        ("edrm run paper, warm, over", "warm_run_over_imports"),
        ("the same in CPU time", "warm_run_over_imports_cpu"),
    ):
        row = next(line for line in result.output.splitlines() if label in line)
        assert row.split("│")[-2].strip() == format_ratio(numbers[key])
    # a ratio of two times measured in turn: positive and finite (its size is a measurement, not a test)
    warm_ratio = numbers["warm_run_paper_median_s"] / numbers["imports_beside_warm_run_median_s"]
    assert numbers["warm_run_over_imports"] == warm_ratio and 0 < warm_ratio < float("inf")
    # paper-urdf's ratio is over the two-link core timed in turn with it, not over row (a)
    side_by_side = numbers["paper_urdf_compiled_median_s"] / numbers["paper_urdf_beside_compiled_median_s"]
    assert numbers["paper_urdf_compiled_over_compiled"] == side_by_side
    assert f"wrote {out}" in result.output


@pytest.mark.parametrize(
    ("ratio", "shown"),
    [(1.0, "1.0"), (1.23, "1.2"), (0.853, "0.85"), (9.96, "10"), (12.4, "12"), (1299.0, "1300"), (3149.0, "3100"),
     (31_490.0, "31000"), (float("nan"), "-")],
)  # fmt: skip
def test_bench_ratios_have_two_significant_digits(ratio, shown):
    assert format_ratio(ratio) == shown


@pytest.mark.parametrize("option", ["--trials", "--repeats", "--slow-repeats"])
def test_bench_rejects_bad_counts(option):
    result = CliRunner().invoke(app, ["bench", option, "0"])
    assert result.exit_code == 2
    text = " ".join(result.output.replace("│", " ").split())  # the message may wrap inside rich's box
    assert f"Invalid value for '{option}'" in text
    assert "greater than or equal to 1" in text
    assert "Traceback" not in result.output


def test_bench_sweep_times_a_sweep_beside_a_monte_carlo(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    import functools

    import edrm.benchmark
    from edrm.benchmark._sweep_overhead import run_sweep_benchmark

    small = functools.partial(run_sweep_benchmark, cells=2, trials_per_cell=6, large_trials=10, repeats=1)
    monkeypatch.setattr(edrm.benchmark, "run_sweep_benchmark", small)
    out = tmp_path / "sweep.json"
    result = CliRunner().invoke(app, ["bench", "--sweep", "--workers", "2", "--json", str(out)])
    assert result.exit_code == 0, result.output
    numbers = json.loads(out.read_text())
    assert numbers["trials"] == 12 and numbers["workers"] == 2 and len(numbers["runs"]) == 1
    run = numbers["runs"][0]
    assert numbers["sweep_over_montecarlo"] == pytest.approx(run["montecarlo_s"] / run["sweep_s"])
    assert numbers["sweep_trials_per_s"] == pytest.approx(12 / run["sweep_s"])
    assert numbers["large_sweep_trials"] == 10
    assert numbers["large_sweep_peak_memory_mib"] > 50  # this process alone holds more than that
    text = " ".join(result.output.split())
    assert "sweep over montecarlo" in text and "2 cells x 6 trials" in text


@pytest.mark.parametrize(
    ("arguments", "message"),
    [({"cells": 0}, "cells: 0"), ({"trials_per_cell": 1.5}, "trials_per_cell: 1.5"), ({"large_trials": -1}, "large_")],
)
def test_bench_sweep_rejects_bad_sizes(arguments, message):
    from edrm.benchmark import run_sweep_benchmark

    with pytest.raises(edrm.ConfigError, match=message):
        run_sweep_benchmark(**arguments)
