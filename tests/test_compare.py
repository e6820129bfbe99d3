"""edrm compare: every controller on the same plant, the table, the figures, bad names."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.cli import app
from edrm.control import InverseDynamicsPD, TaskSpaceRobustController
from edrm.control._registry import CONTROLLER_NAMES
from edrm.errors import StudyInterrupted
from edrm.simulation import simulate_closed_loop
from edrm.studies import compare, parse_controller_names

SHORT = edrm.scenarios.paper().with_({"simulation.duration": 1.0})


def test_controller_names_are_the_documented_ones():
    assert CONTROLLER_NAMES == (
        "proposed",
        "inverse-dynamics-pd",
        "smc",
        "smc-boundary-layer",
        "tde",
        "adrc",
        "fourier-adaptive",
    )
    assert parse_controller_names(None) == CONTROLLER_NAMES
    assert parse_controller_names("smc, proposed") == ("smc", "proposed")


@pytest.mark.parametrize(
    ("names", "message"), [("pid", "'pid' is not a controller"), ("", "no controller"), ("smc,smc", "twice")]
)
def test_bad_controller_names_list_what_is_allowed(names, message):
    with pytest.raises(edrm.ConfigError, match=message) as caught:
        parse_controller_names(names)
    if "allowed" in str(caught.value):
        assert all(name in str(caught.value) for name in CONTROLLER_NAMES)


def test_every_controller_runs_on_the_same_plant_and_path():
    comparison = compare(SHORT)
    assert comparison.controllers == CONTROLLER_NAMES
    assert not comparison.failures
    reference = comparison.results["proposed"]
    for name, result in comparison.results.items():
        np.testing.assert_array_equal(result.t, reference.t)
        # the same reference model and path (compiled and readable paths solve it alike to round-off)
        np.testing.assert_allclose(result.hd, reference.hd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.h[0], reference.h[0], rtol=0, atol=1e-15)  # the same start
        assert result.metrics().rms_task_error_m < 5e-3, name  # each one tracks (bounded, small)


def test_inverse_dynamics_pd_is_the_ablation():
    # two implementations: the InverseDynamicsPD class on the readable path, and the paper's controller
    # with the corrective term off (mu = 0) on the compiled core
    by_kind = SHORT.with_({"controller.kind": "inverse-dynamics-pd"}).build()
    by_flag = SHORT.with_({"controller.corrective": False}).build()
    assert type(by_kind.controller) is InverseDynamicsPD and type(by_flag.controller) is TaskSpaceRobustController
    runs = [
        simulate_closed_loop(
            plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine=engine,
        )
        for built, engine in ((by_kind, "readable"), (by_flag, "compiled"))
    ]  # fmt: skip
    np.testing.assert_allclose(runs[0].u, runs[1].u, rtol=0, atol=1e-9)  # V; measured 1.2e-12
    np.testing.assert_allclose(runs[0].h, runs[1].h, rtol=0, atol=1e-9)  # m
    proposed = edrm.simulate(SHORT)  # and the corrective term does change the voltages
    assert np.max(np.abs(proposed.u - runs[1].u)) > 0.1
    # compare() runs the named controller on the same plant: the same numbers as the by-kind build
    compared = compare(SHORT, controllers="inverse-dynamics-pd").results["inverse-dynamics-pd"]
    np.testing.assert_allclose(compared.u, runs[0].u, rtol=0, atol=1e-9)


def test_table_files(tmp_path):
    comparison = compare(SHORT, controllers=["proposed", "inverse-dynamics-pd"])
    comparison.to_csv(tmp_path / "comparison.csv")
    rows = list(csv.reader((tmp_path / "comparison.csv").open()))
    assert rows[0] == ["controller", *METRIC_KEYS]
    assert [row[0] for row in rows[1:]] == ["proposed", "inverse-dynamics-pd"]
    metrics = comparison.metrics()
    assert float(rows[1][1]) == metrics["proposed"].rms_task_error_m
    markdown = comparison.to_markdown()
    table = [line for line in markdown.splitlines() if line.startswith("|")]
    assert len(table) == 2 + 2  # header, rule, two controllers
    assert f"{1e3 * metrics['inverse-dynamics-pd'].rms_task_error_m:.4g}" in table[3]


def test_monte_carlo_comparison_uses_the_same_plants():
    comparison = compare(
        SHORT.with_({"simulation.duration": 0.3}),
        controllers="proposed,inverse-dynamics-pd",
        trials=4,
        seed=3,
        workers=1,
    )
    studies = comparison.monte_carlo
    np.testing.assert_array_equal(studies["proposed"].parameters, studies["inverse-dynamics-pd"].parameters)
    np.testing.assert_array_equal(studies["proposed"].trial_seeds, studies["inverse-dynamics-pd"].trial_seeds)
    assert "Monte Carlo" in comparison.to_markdown()


def test_cli_compare_writes_everything(tmp_path):
    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text(SHORT.with_({"simulation.duration": 0.3}).to_toml())
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app,
        [
            "compare",
            str(scenario_file),
            "--out",
            str(out),
            "--controllers",
            "proposed,inverse-dynamics-pd",
            "--trials",
            "3",
            "--workers",
            "1",
        ],
    )
    assert result.exit_code == 0, result.output
    for name in (
        "comparison.csv",
        "comparison.md",
        "fig_compare_error.png",
        "fig_compare_voltage.png",
        "fig_compare_mc.png",
    ):
        assert (out / name).is_file(), name
    bad = CliRunner().invoke(app, ["compare", "paper", "--out", str(out), "--controllers", "pid"])
    assert bad.exit_code == 2 and "not a controller" in bad.output


def test_inverse_dynamics_pd_on_the_exact_model_tracks_hd():
    # with the true model the inner loop cancels everything: what is left is the zero-order hold of
    # the voltages (measured 8.8e-5 m peak in the start-up, 1.6e-5 m rms), far below the 30 %
    # error case (7e-4 m rms)
    exact = SHORT.with_({"nominal.factors": {}, "controller.kind": "inverse-dynamics-pd"})
    metrics = edrm.simulate(exact).metrics()
    assert metrics.max_task_error_m < 2e-4 and metrics.rms_task_error_m < 3e-5
    paper_case = edrm.simulate(SHORT.with_({"controller.kind": "inverse-dynamics-pd"})).metrics()
    assert paper_case.rms_task_error_m > 10 * metrics.rms_task_error_m


@pytest.mark.parametrize("name", ["smc", "tde", "adrc", "fourier-adaptive"])
def test_run_command_with_a_baseline(tmp_path, name):
    scenario_file = tmp_path / "s.toml"
    scenario_file.write_text(SHORT.with_({"simulation.duration": 0.2, "controller.kind": name}).to_toml())
    result = CliRunner().invoke(app, ["run", str(scenario_file), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert edrm.load_scenario(tmp_path / "out" / "scenario.toml").controller.kind == name


def test_tde_refuses_continuous_control():
    with pytest.raises(edrm.ConfigError, match="tde"):
        SHORT.with_({"controller.kind": "tde", "simulation.control_mode": "continuous"})


def test_monte_carlo_csv_has_a_row_per_controller_and_trial(tmp_path):
    short = SHORT.with_({"simulation.duration": 0.3})
    comparison = compare(short, controllers="proposed,tde", trials=3, seed=2, workers=1)
    comparison.monte_carlo_to_csv(tmp_path / "comparison_mc.csv")
    rows = list(csv.reader((tmp_path / "comparison_mc.csv").open()))
    columns = comparison.monte_carlo["proposed"].columns()
    assert rows[0] == ["controller", *columns]
    assert [row[:2] for row in rows[1:]] == [[name, str(i)] for name in ("proposed", "tde") for i in range(3)]
    header = rows[0]
    for row in rows[1:]:
        study = comparison.monte_carlo[row[0]]
        trial = int(row[1])
        assert int(row[header.index("seed")]) == int(study.trial_seeds[trial])
        assert row[header.index("status")] == "ok"
        assert float(row[header.index("R_2")]) == study.parameters[trial, study.parameter_names.index("R_2")]
        for key in METRIC_KEYS:
            value = study.metric(key)[trial]  # NaN (a planar task's orientation errors) is an empty cell
            assert (row[header.index(key)] == "") if np.isnan(value) else float(row[header.index(key)]) == value, key
    with pytest.raises(ValueError, match="no Monte Carlo studies"):
        compare(short, controllers="proposed").monte_carlo_to_csv(tmp_path / "x.csv")


def test_ctrl_c_in_a_comparison_keeps_what_finished():
    short = SHORT.with_({"simulation.duration": 0.3})
    calls = []

    def interrupt_second_study(label: str, done: int, total: int) -> None:
        calls.append(label)
        if label == "inverse-dynamics-pd Monte Carlo" and done == 2:  # after its second trial (chunks of 1)
            raise KeyboardInterrupt

    names = "proposed,inverse-dynamics-pd,smc"
    with pytest.raises(StudyInterrupted, match="3 of 3 single runs, 1 of 3 Monte Carlo studies finished") as caught:
        compare(short, controllers=names, trials=6, seed=1, workers=1, progress=interrupt_second_study)
    partial = caught.value.partial
    assert partial.interrupted and partial.controllers == ("proposed", "inverse-dynamics-pd", "smc")
    assert set(partial.results) == {"proposed", "inverse-dynamics-pd", "smc"}
    assert list(partial.monte_carlo) == ["proposed", "inverse-dynamics-pd"]
    finished, interrupted = partial.monte_carlo["proposed"], partial.monte_carlo["inverse-dynamics-pd"]
    assert not finished.interrupted and finished.trials == 6
    assert interrupted.interrupted and interrupted.requested == 6 and 0 < interrupted.trials < 6
    alone = compare(short, controllers="inverse-dynamics-pd", trials=6, seed=1, workers=1)
    full = alone.monte_carlo["inverse-dynamics-pd"]
    rows = interrupted.trial_indices
    np.testing.assert_array_equal(interrupted.metrics, full.metrics[rows])
    np.testing.assert_array_equal(interrupted.trial_seeds, full.trial_seeds[rows])
    assert "interrupted" in partial.to_markdown()

    def interrupt_second_run(label: str, done: int, total: int) -> None:
        if label == "inverse-dynamics-pd":
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted, match="1 of 3 single runs") as caught:
        compare(short, controllers=names, trials=6, workers=1, progress=interrupt_second_run)
    assert list(caught.value.partial.results) == ["proposed"] and not caught.value.partial.monte_carlo


def test_the_controller_registry_agrees_with_the_schema_and_builds_every_kind():
    from edrm.config._schema import ControllerConfig, ControllersConfig
    from edrm.control import Controller
    from edrm.control._registry import CONTROLLER_KINDS

    # the schema's kind is checked by the registry: every built-in name passes, another plain name does not
    assert CONTROLLER_NAMES == tuple(CONTROLLER_KINDS)
    for name in CONTROLLER_NAMES:
        assert ControllerConfig(kind=name).kind == name
    with pytest.raises(ValueError, match="'proposed'"):
        ControllerConfig(kind="pid")
    sections = {field.alias or name for name, field in ControllersConfig.model_fields.items()}
    assert sections == set(CONTROLLER_NAMES) - {"proposed"}  # the paper's controller is [controller] itself
    for name in CONTROLLER_NAMES:
        built = SHORT.with_({"controller.kind": name}).build().controller
        assert isinstance(built, Controller)
        assert CONTROLLER_KINDS[name].search_space(SHORT).controller == name


@pytest.mark.parametrize(
    ("arguments", "named"),
    [
        (["--budget", "5"], ["--budget", "--tuned"]),
        (["--objective", "max:rms_task_error_m"], ["--objective", "--tuned"]),
        (["--constraint", "p95:max_abs_voltage_V<=24", "--holdout-seed", "4"], ["--constraint", "--holdout-seed"]),
        (["--seed", "3"], ["--seed", "--trials"]),
        (["--workers", "2"], ["--workers", "--trials"]),
        (["--trials", "2", "--connect-timeout", "3"], ["--connect-timeout", "--scheduler"]),
    ],
)
def test_compare_refuses_options_it_would_ignore(tmp_path, monkeypatch, arguments, named):
    import edrm.studies

    def no_work(*_args, **_kwargs):
        raise AssertionError("the comparison started")

    monkeypatch.setattr(edrm.studies, "compare", no_work)
    out = tmp_path / "cmp"
    result = CliRunner().invoke(app, ["compare", "paper", "--out", str(out), *arguments])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "ignored without" in text and all(name in text for name in named), text
    assert not out.exists()
