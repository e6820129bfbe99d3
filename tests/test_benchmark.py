"""The hand-written solve_ivp closed loop (benchmark path c) and the bench command."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

import edrm
from edrm.benchmark import solve_ivp_closed_loop
from edrm.cli import app


def test_solve_ivp_agrees_with_continuous_time_control():
    # another implementation of the same continuous closed loop: scipy's DOP853 at tight
    # tolerances against edrm's RK4 with the controller evaluated at every stage
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 0.5, "simulation.control_mode": "continuous", "simulation.substeps": 4})
    built = scenario.build()
    reference = solve_ivp_closed_loop(built, method="DOP853", max_step=1e-3, rtol=1e-11, atol=1e-13)
    assert reference.success
    result = edrm.simulate(scenario)
    np.testing.assert_allclose(result.q, reference.y[:2].T, atol=1e-8)
    np.testing.assert_allclose(result.hd, reference.y[-4:-2].T, atol=1e-10)
    np.testing.assert_allclose(result.controller_state, reference.y[4:6].T, atol=1e-10)


def test_bench_command_writes_the_keys(tmp_path):
    out = tmp_path / "bench.json"
    result = CliRunner().invoke(app, ["bench", "--repeats", "2", "--slow-repeats", "1", "--trials", "4", "--workers", "1", "--json", str(out)])
    assert result.exit_code == 0, result.output
    numbers = json.loads(out.read_text())
    for key in ("single_compiled_median_s", "single_readable_median_s", "single_solve_ivp_median_s", "mc_4_compiled_s", "cpu_count"):
        assert numbers[key] > 0, key
    assert "(a) compiled core" in result.output


def test_bench_rejects_bad_counts():
    result = CliRunner().invoke(app, ["bench", "--trials", "0"])
    assert result.exit_code == 2
