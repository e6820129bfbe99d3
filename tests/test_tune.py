"""Gain tuning: edrm tune / edrm.tune, the search spaces, objectives and constraints, compare --tuned.

Tuning's speed is a benchmark (docs/benchmarks.md), not a test: these runs use small budgets and check properties.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.cli import app
from edrm.config import load_scenario, scenario_from_toml
from edrm.control import closed_loop_matrix, search_space
from edrm.control._registry import CONTROLLER_NAMES
from edrm.errors import ConfigError, StudyInterrupted
from edrm.studies import Assessment, monte_carlo, parse_constraint, parse_objective, tune
from edrm.studies import _tune as tuning

runner = CliRunner()

#: Two seconds of the paper's run: the start transient (where the voltage peaks) and some circling.
SHORT = edrm.scenarios.paper().with_({"simulation.duration": 2.0})
VOLTAGE = "p95:max_abs_voltage_V<=30"


def _p95(study, key="rms_task_error_m"):
    return float(np.percentile(study.metric(key)[study.status == "ok"], 95))


@pytest.fixture(scope="module")
def tuned():
    """A small tuning of the paper's controller under a voltage constraint that the paper's gains violate."""
    return tune(SHORT, trials=24, budget=22, seed=3, constraints=[VOLTAGE], workers=2)


# -- the search spaces ---------------------------------------------------------------------------------------------
def test_every_controller_declares_a_search_space_holding_its_own_defaults():
    for name in CONTROLLER_NAMES:
        space = search_space(SHORT, name)
        assert space.controller == name
        current = space.current(SHORT)
        assert set(current) == set(space.names)
        for gain in space.gains:
            assert gain.lower <= current[gain.name] <= gain.upper, (name, gain.name)
        assert not any("a0" in str(g.key) or "a1" in str(g.key) for g in space.gains)


def test_the_paper_gains_are_a_point_of_the_pole_space():
    space = search_space(SHORT, "proposed")
    assert space.names == ("pole", "omega_1", "zeta_1")
    design = SHORT.with_(space.changes(space.current(SHORT))).build().controller
    np.testing.assert_allclose(design.mu, np.tile(SHORT.controller.gains.mu, (2, 1)), rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5), st.sampled_from([[0.0], [0.0, -50.0], [10.0, 0.0, 1.0]]))
def test_every_point_of_the_pole_space_is_a_stable_design_with_those_poles(unit, alpha):
    degree = len(alpha) + 2  # any p: p + 2 poles, as (s + pole) and quadratic factors
    scenario = SHORT.with_(
        {"controller.alpha": alpha, "controller.gains": {"method": "lqr", "q_diagonal": [1.0] * degree}}
    )
    space = search_space(scenario, "proposed")
    assert len(space.gains) == degree and ("pole" in space.names) == bool(degree % 2)
    values = {g.name: g.from_unit(x) for g, x in zip(space.gains, unit, strict=False)}
    changes = space.changes(values)
    poles = np.array([complex(re, im) for re, im in changes["controller.gains"]["poles"]])
    assert poles.size == degree and np.all(poles.real < 0)
    mu = scenario.with_(changes).build().controller.mu[0]
    # the characteristic polynomial, not sorted eigenvalues: a repeated pole (a bound of the box) splits at round-off
    wanted = np.poly(poles).real
    np.testing.assert_allclose(np.poly(closed_loop_matrix(8000.0, 80.0, alpha, mu)), wanted, rtol=1e-7, atol=0)
    # and the design read back from the scenario is the same design (with three real poles the factors are not unique)
    back = space.changes(space.current(scenario.with_(changes)))["controller.gains"]["poles"]
    np.testing.assert_allclose(np.poly([complex(re, im) for re, im in back]).real, wanted, rtol=1e-7, atol=0)


def test_a_unit_position_maps_back_to_its_value_on_both_scales():
    for name in ("tde", "inverse-dynamics-pd"):
        for gain in search_space(SHORT, name).gains:
            for value in (gain.lower, 0.5 * (gain.lower + gain.upper), gain.upper):
                assert gain.from_unit(gain.to_unit(value)) == pytest.approx(value, rel=1e-12)


# -- objectives and constraints -------------------------------------------------------------------------------------
def test_objective_and_constraint_values_are_the_statistics_of_the_ok_trials():
    rng = np.random.default_rng(0)
    metrics = rng.uniform(1.0, 2.0, (50, len(METRIC_KEYS)))
    ok = np.ones(50, dtype=bool)
    ok[:5] = False
    metrics[:5] = np.nan
    rms, volts = (metrics[ok, METRIC_KEYS.index(k)] for k in ("rms_task_error_m", "max_abs_voltage_V"))
    objective = parse_objective("p95:rms_task_error_m + 0.5*max:max_abs_voltage_V")
    assert objective.value(metrics, ok) == pytest.approx(np.percentile(rms, 95) + 0.5 * volts.max())
    assert parse_objective("median:rms_task_error_m").value(metrics, ok) == pytest.approx(np.median(rms))
    assert parse_objective("1e+0*p50:rms_task_error_m").value(metrics, ok) == pytest.approx(np.median(rms))
    limit = parse_constraint("p95:max_abs_voltage_V<=1.5")
    value = limit.statistic.of(metrics, ok)
    assert limit.violation(value) == pytest.approx(max(0.0, value - 1.5) / 1.5)
    assert parse_constraint("min:max_abs_voltage_V>=0.5").violation(1.0) == 0.0
    assert parse_constraint("min:max_abs_voltage_V>=2").violation(1.0) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("p95:rms_error", "'rms_error' in 'p95:rms_error' is not a metric"),
        ("q95:rms_task_error_m", "is not allowed; STAT:KEY"),
        ("p150:rms_task_error_m", "0 <= NN <= 100"),
        ("-1*p95:rms_task_error_m", "weight"),
        ("", "objective"),
    ],
)
def test_a_malformed_objective_is_refused_with_the_rule(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_objective(text)


@pytest.mark.parametrize(
    "text", ["p95:max_abs_voltage_V<24", "p95:max_abs_voltage_V<=", "max_abs_voltage_V<=24", "p95:volts<=24"]
)
def test_a_malformed_constraint_is_refused(text):
    with pytest.raises(ConfigError, match="constraint"):
        parse_constraint(text)


def test_infeasible_candidates_rank_behind_feasible_ones_by_their_violation():
    feasible = [Assessment(0.3, (), 0, 10, 0.0), Assessment(0.1, (), 0, 10, 0.0)]
    infeasible = [Assessment(0.01, (), 2, 10, 0.2), Assessment(0.001, (), 0, 10, 0.05)]
    values = tuning._fitness([*infeasible, *feasible], [*feasible, *infeasible])
    order = np.argsort(values)
    assert list(order) == [3, 2, 1, 0]  # feasible by objective, then infeasible by violation


def test_a_candidate_with_failed_trials_never_outranks_one_without_whatever_its_violation():
    runs = Assessment(7e-5, (40.0,), 0, 4, 39216.0)  # the scenario's own gains: they run, far beyond the bound
    fails = Assessment(math.nan, (math.nan,), 4, 4, 2.0)  # fails on every plant: a smaller violation
    one_failure = Assessment(1e-5, (0.001,), 1, 4, 0.25)
    assert tuning._better(runs, fails) and not tuning._better(fails, runs)
    assert tuning._better(one_failure, fails) and tuning._better(runs, one_failure)
    values = tuning._fitness([fails, one_failure, runs], [fails, one_failure, runs])
    assert list(np.argsort(values)) == [2, 1, 0]  # CMA-ES ranks them the same way


#: Bounds whose every point diverges on the paper's 2 s run at 1 kHz (poles far beyond the sampling's reach).
DIVERGING_BOUNDS = {"pole": (2000.0, 3000.0), "omega_1": (2000.0, 3000.0)}
#: A voltage bound no gain set can meet (the arm cannot follow its path at a millivolt).
UNMEETABLE = "max:max_abs_voltage_V<=0.001"


@pytest.fixture(scope="module")
def diverging_scenario():
    """SHORT with its own gains placed inside DIVERGING_BOUNDS: every evaluation of a tuning fails."""
    return SHORT.with_(search_space(SHORT, "proposed").changes({"pole": 2500.0, "omega_1": 2500.0, "zeta_1": 1.0}))


def test_an_unmeetable_constraint_keeps_the_gains_that_run_over_those_that_fail():
    # every candidate diverges (violation 2.0); the scenario's gains run but violate the bound by ~40,000 times
    result = tune(SHORT, trials=4, budget=5, seed=0, constraints=[UNMEETABLE], bounds=DIVERGING_BOUNDS, workers=1)
    assert all(a.failures == a.trials for a in result.history[1:])  # the case: only evaluation 0 runs
    assert result.history[0].failures == 0 and result.history[0].violation > result.history[1].violation
    assert result.best == 0 and result.failed_trials == 0 and not result.feasible
    assert result.tuned_changes == {}


def test_a_tuning_whose_every_evaluation_fails_says_so(diverging_scenario):
    result = tune(diverging_scenario, trials=4, budget=3, seed=0, bounds=DIVERGING_BOUNDS, workers=1)
    assert result.failed_trials == 4
    assert "no result to run" in result.summary()["failed"]


# -- the tuner ------------------------------------------------------------------------------------------------------
def test_the_best_value_never_gets_worse_and_the_result_is_the_best_feasible_evaluation(tuned):
    best = tuned.best_objective
    assert best.shape == (22,)
    seen = best[~np.isnan(best)]
    assert seen.size and np.all(np.diff(seen) <= 0)
    feasible = [i for i, a in enumerate(tuned.history) if a.feasible]
    assert tuned.best == min(feasible, key=lambda i: tuned.history[i].objective)
    assert best[-1] == tuned.history[tuned.best].objective
    for i in range(best.size):  # the best so far is the smallest feasible objective up to there
        upto = [tuned.history[j].objective for j in range(i + 1) if tuned.history[j].feasible]
        assert (math.isnan(best[i]) and not upto) or best[i] == min(upto)


def test_the_reported_result_meets_the_constraints_on_the_training_plants(tuned):
    assert tuned.feasible
    chosen = tuned.history[tuned.best]
    assert chosen.failures == 0 and chosen.constraints[0] <= 30.0
    # the paper's own gains violate it: the tuner had to move
    assert not tuned.history[0].feasible and tuned.history[0].constraints[0] > 30.0


def test_evaluation_zero_is_the_scenario_itself_and_agrees_with_monte_carlo(tuned):
    study = monte_carlo(SHORT, trials=24, seed=3, workers=1)
    assert tuned.history[0].objective == _p95(study)
    assert tuned.history[0].constraints[0] == _p95(study, "max_abs_voltage_V")


def test_the_held_out_report_is_a_monte_carlo_study_of_another_seed(tuned):
    assert tuned.holdout_seed == 4
    for which, scenario in (("tuned", tuned.tuned_scenario), ("default", SHORT)):
        study = monte_carlo(scenario, trials=24, seed=4, workers=2)
        assert tuned.holdout[which].objective == _p95(study)
        assert tuned.holdout[which].failures == study.failures
    assert tuned.holdout["tuned"].objective != tuned.training["tuned"].objective  # other plants


def test_the_tuned_scenario_keeps_a0_a1_alpha_and_has_the_tuned_poles(tuned):
    config = tuned.tuned_scenario.controller
    assert (config.a0, config.a1, list(config.alpha)) == (8000.0, 80.0, [0.0])
    poles = np.array([complex(re, im) for re, im in config.gains.poles])
    mu = tuned.tuned_scenario.build().controller.mu[0]
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(closed_loop_matrix(8000.0, 80.0, [0.0], mu))),
        np.sort_complex(poles),
        rtol=1e-6,
    )
    assert scenario_from_toml(tuned.tuned_scenario.to_toml()) == tuned.tuned_scenario


def test_the_same_seed_gives_the_same_gains_whatever_the_workers(tuned):
    # one worker: the trials of each gain set run in one chunk, not two as with two workers
    again = tune(SHORT, trials=24, budget=22, seed=3, constraints=[VOLTAGE], workers=1)
    np.testing.assert_array_equal(again.gains, tuned.gains)
    assert again.tuned_gains == tuned.tuned_gains
    other = tune(SHORT, trials=24, budget=8, seed=5, constraints=[VOLTAGE], workers=1)
    assert not np.array_equal(other.gains[1:], tuned.gains[1 : other.gains.shape[0]])
    # in this process the plants of seed 3 are kept from the run above: seed 5 must get its own
    assert other.history[0].objective == _p95(monte_carlo(SHORT, trials=24, seed=5, workers=1))


def test_a_space_holding_the_paper_gains_finds_no_worse_on_the_training_plants():
    result = tune(SHORT, controller="proposed", trials=16, budget=8, seed=0, workers=2)
    assert result.history[0].feasible
    assert result.history[result.best].objective <= result.history[0].objective
    assert result.training["tuned"].objective <= result.training["default"].objective


def test_a_baseline_is_tuned_in_its_own_gains_only():
    result = tune(SHORT, controller="adrc", trials=12, budget=7, seed=1, workers=2)
    assert set(result.tuned_gains) == {"observer_bandwidth", "controller_bandwidth"}
    changed = result.tuned_scenario.controllers.adrc
    assert changed.observer_bandwidth == pytest.approx(result.tuned_gains["observer_bandwidth"])
    assert result.tuned_scenario.controller.kind == "adrc"
    assert result.tuned_scenario.controller.a0 == SHORT.controller.a0


def test_an_infeasible_constraint_reports_the_least_violation_not_a_crash():
    result = tune(SHORT, trials=8, budget=9, seed=0, constraints=["max:max_abs_voltage_V<=0.5"], workers=1)
    assert not result.feasible
    fewest = min(a.failures for a in result.history)
    violations = [a.violation for a in result.history if a.failures == fewest]
    assert result.history[result.best].failures == fewest  # before any violation
    assert result.history[result.best].violation == min(violations) > 0
    summary = result.summary()
    assert summary["feasible"] is False and "smallest violation" in summary["infeasible"]
    assert np.all(np.isnan(result.best_objective))


def test_tuning_runs_under_the_scenario_voltage_limit():
    limited = SHORT.with_({"simulation.voltage_limit": 24.0})
    result = tune(limited, trials=12, budget=8, seed=0, constraints=["max:max_abs_voltage_V<=24"], workers=2)
    assert all(a.constraints[0] <= 24.0 + 1e-9 for a in result.history if not a.error and a.failures < a.trials)
    assert result.tuned_scenario.simulation.voltage_limit == 24.0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"controller": "pid"}, "'pid' is not a controller"),
        ({"objective": "p95:nope"}, "not a metric"),
        ({"constraints": ["p95:max_abs_voltage_V=24"]}, "constraint"),
        ({"budget": 0}, "budget: 0 is not allowed"),
        ({"trials": 0}, "trials: 0 is not allowed"),
        ({"bounds": {"omega_1": (500.0, 10.0)}}, "lower < upper"),
        ({"bounds": {"omega_1": (0.0, 10.0)}}, "lower > 0"),
        ({"bounds": {"kp": (1.0, 10.0)}}, "'kp' is not a gain of proposed's search space"),
        ({"holdout_seed": 0}, "must differ from seed"),
        ({"objective": "p95:rms_orientation_error_rad"}, "pose tasks only"),
        ({"controller": "proposed", "scenario": SHORT.with_({"controller.corrective": False})}, "no gains to tune"),
    ],
)
def test_bad_input_is_refused_before_any_work(monkeypatch, arguments, message):
    def no_work(*_args, **_kwargs):
        raise AssertionError("an evaluation started")

    monkeypatch.setattr(tuning, "_Evaluator", no_work)
    scenario = arguments.pop("scenario", SHORT)
    with pytest.raises(ConfigError, match=message):
        tune(scenario, **{"trials": 4, "budget": 3, **arguments})


def test_ctrl_c_keeps_the_evaluations_that_finished():
    calls = []

    def progress(done, budget, best):
        calls.append(done)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted) as caught:
        tune(SHORT, trials=8, budget=30, seed=0, workers=2, progress=progress)
    partial = caught.value.partial
    assert partial.interrupted and len(partial.history) == calls[-1] < 30 and not partial.holdout
    assert partial.summary()["interrupted"] is True and partial.summary()["stop_reason"] == "interrupted"


# -- the command line -----------------------------------------------------------------------------------------------
def test_edrm_tune_writes_a_runnable_tuned_toml_history_figure_and_summary(tmp_path):
    out = tmp_path / "tune"
    result = runner.invoke(
        app,
        ["tune", "paper", "--trials", "10", "--budget", "9", "--seed", "2", "--constraint", VOLTAGE, "--out", str(out),
         "--bound", "pole=5:500"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} >= {"tuned.toml", "history.csv", "fig_tune_history.png", "summary.json"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "proposed" and summary["evaluations"] == 9
    assert summary["search_space"][0] == {
        "name": "pole", "lower": 5.0, "upper": 500.0, "scale": "log", "unit": "1/s", "key": None
    }  # fmt: skip
    with open(out / "history.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 9 and float(rows[0]["pole"]) == pytest.approx(43.585, rel=1e-4)
    tuned_file = out / "tuned.toml"
    assert load_scenario(tuned_file).controller.gains.method == "place"
    run = runner.invoke(app, ["run", str(tuned_file), "--out", str(tmp_path / "run")])
    assert run.exit_code == 0, run.output


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--budget", "0"], "budget: 0 is not allowed"),
        (["--bound", "omega_1=9"], "NAME=LOWER:UPPER"),
        (["--bound", "omega_1=50:5"], "lower < upper"),
        (["--objective", "p95:nope"], "not a metric"),
        (["--controller", "pid"], "not a controller"),
        (["--constraint", "p95:max_abs_voltage_V"], "constraint"),
    ],
)
def test_edrm_tune_refuses_bad_input_with_exit_2(tmp_path, arguments, message):
    result = runner.invoke(app, ["tune", "paper", "--out", str(tmp_path / "t"), *arguments])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())
    assert not (tmp_path / "t").exists()


def test_edrm_tune_reports_an_infeasible_constraint_and_exits_0(tmp_path):
    result = runner.invoke(
        app,
        ["tune", "paper", "--trials", "4", "--budget", "3", "--constraint", "max:max_abs_voltage_V<=0.5", "--out",
         str(tmp_path / "t")],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "infeasible" in result.output and "smallest violation" in " ".join(result.output.split())


def test_edrm_tune_writes_no_tuned_toml_when_every_evaluation_fails_and_exits_1(tmp_path, diverging_scenario):
    source = tmp_path / "diverging.toml"
    source.write_text(diverging_scenario.to_toml(), encoding="utf-8")
    out = tmp_path / "t"
    result = runner.invoke(
        app,
        ["tune", str(source), "--trials", "4", "--budget", "3", "--workers", "1", "--constraint", UNMEETABLE,
         "--bound", "pole=2000:3000", "--bound", "omega_1=2000:3000", "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 1, result.output
    text = " ".join(result.output.split())
    assert "Traceback" not in text and "every evaluation failed" in text and "no tuned.toml written" in text
    assert not (out / "tuned.toml").exists()
    assert {"history.csv", "summary.json", "fig_tune_history.png"} <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed_training_trials"] == 4 and "no tuned.toml" in summary["failed"]


def test_compare_tuned_tunes_each_controller_and_compares_on_held_out_plants(tmp_path):
    comparison = edrm.compare(SHORT, controllers="proposed,adrc", trials=8, seed=0, tune_budget=5, workers=2)
    assert set(comparison.tuning) == {"proposed", "adrc"}
    for name in ("proposed", "adrc"):
        study = comparison.monte_carlo[name]
        assert study.seed == 1  # the held-out plants
        assert study.scenario.model_dump() == comparison.tuning[name].tuned_scenario.model_dump()
        assert _p95(study) == comparison.tuning[name].holdout["tuned"].objective
    assert "Tuned gains" in comparison.to_markdown()
    out = tmp_path / "cmp"
    result = runner.invoke(
        app,
        ["compare", "paper", "--controllers", "proposed,tde", "--trials", "6", "--tuned", "--budget", "4", "--out",
         str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (out / "tuning.json").exists() and (out / "tuned" / "tde" / "tuned.toml").exists()
    assert (out / "comparison_mc.csv").exists() and (out / "fig_compare_mc.png").exists()


def test_compare_tuned_needs_trials(tmp_path):
    result = runner.invoke(app, ["compare", "paper", "--tuned", "--out", str(tmp_path / "c")])
    assert result.exit_code == 2 and "--trials" in result.output


def test_edrm_tune_interrupted_writes_the_evaluations_that_finished(tmp_path, monkeypatch):
    import edrm.studies

    real = edrm.studies.tune

    def interrupted(*args, progress=None, **kwargs):
        def stop(done, budget, best):
            progress(done, budget, best)
            if done > 1:  # after the first CMA-ES generation
                raise KeyboardInterrupt

        return real(*args, progress=stop, **kwargs)

    monkeypatch.setattr(edrm.studies, "tune", interrupted)
    out = tmp_path / "t"
    result = runner.invoke(
        app, ["tune", "paper", "--trials", "4", "--budget", "40", "--workers", "1", "--out", str(out)]
    )
    assert result.exit_code == 130, result.output
    assert "Traceback" not in result.output and "interrupted" in result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 1 < summary["evaluations"] < 40 and summary["holdout"] == {}
    assert summary["stop_reason"] == "interrupted"
    with open(out / "history.csv", newline="") as handle:
        assert len(list(csv.DictReader(handle))) == summary["evaluations"]
    assert load_scenario(out / "tuned.toml").controller.kind == "proposed"


def test_a_pose_task_is_tuned_for_a_weighted_sum_of_position_and_orientation_errors():
    pytest.importorskip("pinocchio", reason="URDF arms need pin (pip install 'edrm[urdf]')")
    ur5 = edrm.scenarios.preset("ur5").with_({"simulation.duration": 0.2})
    objective = "p95:rms_task_error_m + 0.1*p95:rms_orientation_error_rad"
    result = tune(ur5, trials=3, budget=3, seed=0, objective=objective, popsize=2, workers=1)
    study = monte_carlo(ur5, trials=3, seed=0, workers=1)
    expected = _p95(study) + 0.1 * _p95(study, "rms_orientation_error_rad")
    assert result.history[0].objective == pytest.approx(expected, rel=1e-12)
    assert "p95:rms_orientation_error_rad" in result.history[0].statistics


def test_a_budget_of_one_keeps_the_scenario_exactly_and_reports_its_poles():
    result = tune(SHORT, trials=4, budget=1, seed=0, workers=1)
    assert result.best == 0 and result.tuned_changes == {}
    assert result.tuned_scenario.model_dump(exclude={"name"}) == SHORT.model_dump(exclude={"name"})
    poles = np.array([complex(re, im) for re, im in result.summary()["tuned_poles"]])
    paper = np.linalg.eigvals(closed_loop_matrix(8000.0, 80.0, [0.0], SHORT.controller.gains.mu))
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(paper), rtol=1e-9)


def test_compare_tuned_refuses_a_bad_budget_before_any_run(monkeypatch):
    def no_run(*_args, **_kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(edrm, "simulate", no_run)
    with pytest.raises(ConfigError, match="budget: 0 is not allowed"):
        edrm.compare(SHORT, controllers="proposed,tde", trials=4, tune_budget=0)


@pytest.mark.parametrize(
    ("arguments", "named"),
    [(["--trials", "1000000000000"], "--trials: 1,000,000,000,000 is not allowed"),
     (["--trials", "4", "--budget", "1000000000000"], "--budget: 1,000,000,000,000 is not allowed"),
     (["--trials", "4", "--holdout-trials", "1000000000000"], "--holdout-trials: 1,000,000,000,000 is not allowed")],
)  # fmt: skip
def test_edrm_tune_too_large_for_memory_is_refused_up_front(tmp_path, monkeypatch, arguments, named):
    from edrm.simulation import _options

    monkeypatch.setattr(_options, "available_memory_bytes", lambda: 2**30)  # the budget: 512 MiB
    monkeypatch.setattr(tuning, "_Evaluator", lambda *a: pytest.fail("an evaluation started"))
    out = tmp_path / "t"
    result = runner.invoke(app, ["tune", "paper", *arguments, "--out", str(out)])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert named in text and "512 MiB" in text and "at most" in text, text
    assert not out.exists()


def test_edrm_tune_refuses_connect_timeout_without_scheduler(tmp_path):
    result = runner.invoke(app, ["tune", "paper", "--connect-timeout", "3", "--out", str(tmp_path / "t")])
    assert result.exit_code == 2
    assert "--connect-timeout 3.0: ignored without --scheduler" in " ".join(result.output.split())
