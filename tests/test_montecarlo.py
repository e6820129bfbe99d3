"""Monte Carlo studies: reproducibility, reruns, per-trial noise, failures, sampling, tied Kb, Ctrl-C, input, CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.analysis._metrics import ORIENTATION_METRIC_KEYS
from edrm.cli import app
from edrm.errors import StudyInterrupted
from edrm.simulation import simulate_closed_loop
from edrm.studies import monte_carlo_trial, resimulate_trial, trial_noise_seed, trial_seeds
from edrm.studies._montecarlo import _prepare, _Sampler, sampled_plant, with_uncertainty

SHORT = edrm.scenarios.paper().with_({"simulation.duration": 0.5})


@pytest.fixture(scope="module")
def study_one_worker():
    return edrm.monte_carlo(SHORT, trials=12, seed=7, workers=1)


def test_same_seed_same_table_whatever_the_workers(study_one_worker):
    two = edrm.monte_carlo(SHORT, trials=12, seed=7, workers=2)
    np.testing.assert_array_equal(study_one_worker.trial_seeds, two.trial_seeds)
    np.testing.assert_array_equal(study_one_worker.parameters, two.parameters)
    np.testing.assert_array_equal(study_one_worker.metrics, two.metrics)  # bit for bit
    np.testing.assert_array_equal(study_one_worker.status, two.status)


def test_other_seed_other_plants(study_one_worker):
    other = edrm.monte_carlo(SHORT, trials=12, seed=8, workers=1)
    assert not np.any(np.all(other.parameters == study_one_worker.parameters, axis=1))


def test_trial_seeds_come_from_seed_sequence_spawn():
    children = np.random.SeedSequence(3).spawn(5)
    expected = [int(child.generate_state(1, dtype=np.uint64)[0]) for child in children]
    assert [int(s) for s in trial_seeds(3, 5)] == expected
    # a longer study starts with the same trials
    np.testing.assert_array_equal(trial_seeds(3, 8)[:5], trial_seeds(3, 5))


def test_a_trial_rerun_alone_gives_its_row(study_one_worker):
    for index in (0, 5, 11):
        outcome = monte_carlo_trial(SHORT, seed=int(study_one_worker.trial_seeds[index]))
        assert outcome.status == "ok"
        np.testing.assert_array_equal(list(outcome.parameters.values()), study_one_worker.parameters[index])
        row = np.array([outcome.metrics[key] for key in METRIC_KEYS], dtype=float)  # None (no orientation): NaN
        np.testing.assert_array_equal(row, study_one_worker.metrics[index])


def test_trial_metrics_agree_with_the_readable_path_on_the_sampled_plant(study_one_worker):
    built = SHORT.build()
    for index in (2, 9):
        values = study_one_worker.parameters[index]
        plant = sampled_plant(built.plant, study_one_worker.parameter_names, values)
        readable = simulate_closed_loop(
            plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine="readable",
        ).metrics()  # fmt: skip
        for key, value in readable.items():
            assert study_one_worker.metric(key)[index] == pytest.approx(value, rel=1e-9), key
        full = resimulate_trial(SHORT, seed=int(study_one_worker.trial_seeds[index])).metrics()
        for key, value in full.items():
            assert study_one_worker.metric(key)[index] == pytest.approx(value, rel=1e-12), key


def test_only_the_declared_parameters_vary(study_one_worker):
    assert study_one_worker.parameter_names == (
        "m1",
        "m2",
        "B_1",
        "B_2",
        "R_1",
        "R_2",
        "Jm_1",
        "Jm_2",
        "Km_1",
        "Km_2",
        "Kb_1",
        "Kb_2",
    )
    base = {"m1": 3.0, "m2": 1.0, "B": 1e-4, "R": 1.0, "Jm": 1e-6, "Km": 0.03, "Kb": 0.03}
    for column, name in enumerate(study_one_worker.parameter_names):
        value = base[name.split("_")[0]]
        factors = study_one_worker.parameters[:, column] / value
        assert np.all((factors >= 0.7) & (factors <= 1.3)), name
        assert np.unique(factors).size == factors.size  # independent draws


def test_uniform_sampling_statistics():
    # +/-30 % uniform: mean 1, variance 0.3^2 / 3, independent columns (20,000 draws, no simulation)
    work = _prepare(edrm.scenarios.paper(), None)
    sampler: _Sampler = work["sampler"]
    draws = np.array([sampler.sample(int(s)) for s in trial_seeds(11, 20_000)]) / sampler.nominal_values
    np.testing.assert_allclose(draws.mean(axis=0), 1.0, atol=4 * 0.3 / np.sqrt(3 * 20_000))
    np.testing.assert_allclose(draws.var(axis=0), 0.09 / 3, rtol=0.05)
    correlation = np.corrcoef(draws.T) - np.eye(draws.shape[1])
    assert np.max(np.abs(correlation)) < 0.04


def test_truncated_normal_sampling_respects_bounds():
    scenario = edrm.scenarios.paper().with_(
        {"uncertainty.parameters": {"m2": {"distribution": "normal", "spread": 0.2, "lower": 0.9, "upper": 1.5}}}
    )
    sampler: _Sampler = _prepare(scenario, None)["sampler"]
    assert sampler.labels == ("m2",)
    factors = np.array([sampler.sample(int(s))[0] for s in trial_seeds(2, 5000)]) / 1.0
    assert factors.min() >= 0.9 and factors.max() <= 1.5
    assert factors.min() < 0.92 and factors.max() > 1.4  # the support is used, not a narrow core
    # truncated normal mean from the closed form: mu + sigma (phi(a) - phi(b)) / (Phi(b) - Phi(a))
    import scipy.stats

    a, b = (0.9 - 1.0) / 0.2, (1.5 - 1.0) / 0.2
    expected_mean = scipy.stats.truncnorm.mean(a, b, loc=1.0, scale=0.2)
    assert factors.mean() == pytest.approx(expected_mean, abs=4 * 0.2 / np.sqrt(5000))


def test_link_lengths_can_be_uncertain():
    scenario = SHORT.with_({"uncertainty.parameters": {"l2": {"spread": 0.05}}})
    study = edrm.monte_carlo(scenario, trials=3, seed=1, workers=1)
    assert study.failures == 0
    index = 1
    built = scenario.build()
    plant = sampled_plant(built.plant, study.parameter_names, study.parameters[index])
    start = plant.arm.inverse_kinematics(built.path.position(0.0))
    readable = simulate_closed_loop(
        plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=np.concatenate((start, [0.0, 0.0])), options=built.options, engine="readable",
    ).metrics()  # fmt: skip
    assert study.metric("rms_task_error_m")[index] == pytest.approx(readable.rms_task_error_m, rel=1e-9)


def test_diverging_trials_are_counted_with_reasons_and_the_study_goes_on():
    # a very wide spread on the torque constant: plants with a far weaker motor than modelled
    # saturate a tight voltage limit and lose the path; with a low runaway limit they stop
    scenario = edrm.scenarios.paper().with_({
        "simulation.duration": 2.0, "simulation.max_joint_speed": 4.0,
        "uncertainty.parameters": {"Km": {"spread": 0.95}, "m2": {"spread": 0.9}},
    })  # fmt: skip
    study = edrm.monte_carlo(scenario, trials=40, seed=0, workers=2)
    assert 0 < study.failures < study.trials
    failed = study.status != "ok"
    assert set(study.status[failed]) <= {"diverged", "singular"}
    assert all(reason for reason in study.reason[failed])
    position = [i for i, key in enumerate(METRIC_KEYS) if key not in ORIENTATION_METRIC_KEYS]
    assert np.all(np.isnan(study.metrics[failed])) and np.all(np.isfinite(study.metrics[~failed][:, position]))
    assert np.all(np.isnan(study.metrics[:, [METRIC_KEYS.index(key) for key in ORIENTATION_METRIC_KEYS]]))  # planar
    assert np.all(study.failure_time_s[failed] < 2.0) and np.all(np.isnan(study.failure_time_s[~failed]))
    summary = study.summary()
    assert summary["failures"] == study.failures
    assert sum(summary["failure_reasons"].values()) == study.failures
    # a failed trial re-run alone fails the same way, at the same time
    index = int(np.flatnonzero(failed)[0])
    outcome = monte_carlo_trial(scenario, seed=int(study.trial_seeds[index]))
    assert (outcome.status, outcome.metrics) == (study.status[index], None)
    assert outcome.failure_time_s == study.failure_time_s[index]


def test_summary_statistics(study_one_worker):
    summary = study_one_worker.summary()
    assert summary["count"] == 12 and summary["failures"] == 0
    for key in ORIENTATION_METRIC_KEYS:  # a planar task has none: NaN in every row
        assert summary["metrics"][key] == {"median": None, "p95": None, "max": None}
    for key in (key for key in METRIC_KEYS if key not in ORIENTATION_METRIC_KEYS):
        column = study_one_worker.metric(key)
        assert summary["metrics"][key]["median"] == pytest.approx(np.median(column))
        assert summary["metrics"][key]["p95"] == pytest.approx(np.percentile(column, 95))
        assert summary["metrics"][key]["max"] == pytest.approx(np.max(column))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"trials": 0}, "trials: 0"),
        ({"trials": -5}, "trials: -5"),
        ({"trials": 2.5}, "trials: 2.5"),
        ({"trials": 3, "seed": -1}, "seed: -1"),
        ({"trials": 3, "workers": 0}, "workers: 0"),
        ({"trials": 3, "scheduler": "localhost:8786"}, "--scheduler: 'localhost:8786' is not allowed; a Dask"),
        ({"trials": 3, "scheduler": "tcp://127.0.0.1:1", "workers": 2}, "--workers: 2 is not allowed with --sched"),
        ({"trials": 3, "scheduler": "tcp://127.0.0.1:1", "connect_timeout": 0}, "--connect-timeout: 0 is not all"),
    ],
)
def test_bad_study_arguments(arguments, message):
    with pytest.raises(edrm.ConfigError, match=message):
        edrm.monte_carlo(SHORT, **arguments)


@pytest.mark.parametrize(
    ("uncertainty", "message"),
    [
        ({"R": {"spread": 1.0}}, "must be < 1"),
        ({"R": {"spread": 1.5}}, "must be < 1"),
        ({"R": {"spread": -0.1}}, "greater than or equal to 0"),
        ({"Km": {"distribution": "normal", "spread": 0.4}}, "give lower > 0"),
        ({"Km": {"distribution": "normal", "spread": 0.1, "lower": 0.0}}, "greater than 0"),
        ({"Km": {"distribution": "normal", "spread": 0.1, "lower": 1.2, "upper": 1.1}}, "must be below upper"),
        ({"Km": {"distribution": "uniform", "lower": 0.5}}, "apply to the normal distribution"),
        ({"Km": {"distribution": "lognormal"}}, "'uniform' or 'normal'"),
        ({"Kx": {}}, "unknown parameter 'Kx'"),
    ],
)
def test_bad_uncertainty_declarations_are_config_errors(uncertainty, message):
    with pytest.raises(edrm.ConfigError, match=message) as caught:
        SHORT.with_({"uncertainty.parameters": uncertainty})
    assert "uncertainty.parameters" in str(caught.value)


def test_cli_montecarlo_writes_every_output(tmp_path):
    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text(SHORT.to_toml())
    out = tmp_path / "mc"
    result = CliRunner().invoke(
        app,
        [
            "montecarlo",
            str(scenario_file),
            "--trials",
            "6",
            "--seed",
            "4",
            "--workers",
            "2",
            "--out",
            str(out),
            "--compare-ablation",
        ],
    )
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == 6
    assert list(rows[0])[:5] == ["trial", "seed", "status", "reason", "failure_time_s"]
    assert set(METRIC_KEYS) <= set(rows[0])
    study = edrm.monte_carlo(SHORT, trials=6, seed=4, workers=1)
    assert [int(row["seed"]) for row in rows] == [int(s) for s in study.trial_seeds]
    assert [float(row["rms_task_error_m"]) for row in rows] == list(study.metric("rms_task_error_m"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["count"] == 6 and summary["failures"] == 0
    assert set(summary["metrics"]["rms_task_error_m"]) == {"median", "p95", "max"}
    assert (
        summary["ablation"]["metrics"]["rms_task_error_m"]["median"]
        > 10 * summary["metrics"]["rms_task_error_m"]["median"]
    )
    assert (out / "trials_ablation.csv").is_file()
    assert (out / "fig_mc_hist.png").read_bytes()[:4] == b"\x89PNG"
    worst = json.loads((out / "worst_trial" / "trial.json").read_text())
    assert worst["seed"] == int(study.trial_seeds[int(np.argmax(study.metric("rms_task_error_m")))])
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png", "timeseries.csv", "metrics.json"):
        assert (out / "worst_trial" / name).is_file(), name


def test_cli_montecarlo_bad_input_exits_before_work(tmp_path):
    result = CliRunner().invoke(app, ["montecarlo", "paper", "--trials", "0", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    text = " ".join(result.output.replace("│", " ").split())  # the message may wrap inside rich's box
    assert "Invalid value for '--trials'" in text and "greater than or equal to 1" in text
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", [["montecarlo", "--trials", "2"], ["compare", "--trials", "2"]])
def test_cli_an_unreachable_scheduler_is_refused_in_bounded_time(command, tmp_path):
    pytest.importorskip("distributed")
    start = time.perf_counter()
    out = tmp_path / "x"
    arguments = [command[0], "paper", *command[1:], "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1"]
    result = CliRunner().invoke(app, [*arguments, "--out", str(out)])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.replace("│", " ").split())
    assert "--scheduler tcp://127.0.0.1:1: cannot connect within 1 s" in text
    assert time.perf_counter() - start < 10  # refused before any run: the connection waits 1 s


def test_compilation_is_announced_once_when_the_cache_is_cold(monkeypatch, capsys):
    from edrm.simulation import _compile_notice

    short = edrm.scenarios.paper().with_({"simulation.duration": 0.01})
    monkeypatch.setattr(_compile_notice, "_listener", None)  # no command line: the notice goes to stderr
    monkeypatch.setattr(_compile_notice, "_announced", set())
    monkeypatch.setattr(_compile_notice, "is_cached", lambda dispatcher: False)
    edrm.simulate(short)
    edrm.simulate(short)
    paper_core = _compile_notice.CORES["run_batch_plain"][0]
    assert capsys.readouterr().err.count(f"edrm: compiling {paper_core} with numba") == 1
    monkeypatch.setattr(_compile_notice, "_announced", set())
    monkeypatch.setattr(_compile_notice, "is_cached", lambda dispatcher: True)
    edrm.simulate(short)
    assert "compiling" not in capsys.readouterr().err


_CACHED_IN_A_NEW_PROCESS = (
    "from edrm.simulation import _kernels; from edrm.simulation._compile_notice import is_cached; "
    "core = _kernels.run_batch_plain; assert not core.overloads; print(is_cached(core))"
)


def test_the_numba_cache_is_on_disk():
    # cache=True: the first run of this process (or an earlier one) left the compiled core on disk, where a new
    # process, which has compiled nothing, finds it in numba's index
    edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 0.01}))
    done = subprocess.run([sys.executable, "-c", _CACHED_IN_A_NEW_PROCESS], capture_output=True, text=True,
                          timeout=120, check=True)  # fmt: skip
    assert done.stdout.strip() == "True", done.stderr


@pytest.mark.parametrize(("spread", "message"), [(1.0, "must be < 1"), (-0.2, "greater than or equal to 0")])
def test_spread_override_is_validated_before_work(spread, message):
    with pytest.raises(edrm.ConfigError, match=message) as info:
        edrm.monte_carlo(SHORT, trials=5, spread=spread)
    # one line naming the argument and its value, not one per parameter under "with_()" (a call never made)
    text = str(info.value)
    assert text.startswith(f"spread: {spread!r} is not allowed; ") and "\n" not in text and "with_()" not in text
    assert text.count(message) == 1


def test_spread_override_widens_the_sampling():
    study = edrm.monte_carlo(SHORT.with_({"simulation.duration": 0.05}), trials=200, seed=1, workers=1, spread=0.5)
    factors = study.parameters[:, 0] / 3.0  # m1
    assert factors.min() < 0.6 and factors.max() > 1.4 and factors.min() >= 0.5 and factors.max() <= 1.5
    with pytest.raises(edrm.ConfigError, match="'uniform' or 'normal'"):
        edrm.monte_carlo(SHORT, trials=5, distribution="beta")


# -- chunks and kernel batches ------------------------------------------------------------------
# Km spread 0.95 and a low runaway limit: some sampled plants run away, early or late in the run
FAILING = edrm.scenarios.paper().with_({
    "simulation.duration": 0.5, "simulation.max_joint_speed": 2.0,
    "uncertainty.parameters": {"Km": {"spread": 0.95}, "m2": {"spread": 0.9}},
})  # fmt: skip


def assert_same_rows(study, other, rows=slice(None)):
    """``study``'s rows equal ``other``'s rows ``rows``, bit for bit (NaN where a trial failed)."""
    np.testing.assert_array_equal(study.trial_seeds, other.trial_seeds[rows])
    np.testing.assert_array_equal(study.parameters, other.parameters[rows])
    np.testing.assert_array_equal(study.metrics, other.metrics[rows])
    np.testing.assert_array_equal(study.status, other.status[rows])
    np.testing.assert_array_equal(study.reason, other.reason[rows])
    np.testing.assert_array_equal(study.failure_time_s, other.failure_time_s[rows])


def test_the_table_does_not_depend_on_chunks_batches_or_workers():
    # chunks of 1: every kernel batch is one trial; chunks of 7, 3, 64: batches of several trials,
    # with failing trials among them (a trial that stops must not disturb the others of its batch)
    alone = edrm.monte_carlo(FAILING, trials=80, seed=3, workers=1, _chunk_size=1)
    failed = np.flatnonzero(alone.status != "ok")
    assert 3 <= failed.size <= 40
    assert np.unique(np.round(alone.failure_time_s[failed], 3)).size > 1  # not all at the same sample
    assert np.unique(failed // 64).size == 2  # failures in both chunks of 64
    for workers, chunk in ((1, 7), (2, 3), (2, 64)):
        assert_same_rows(edrm.monte_carlo(FAILING, trials=80, seed=3, workers=workers, _chunk_size=chunk), alone)


@pytest.mark.parametrize("chunk", [0, -2, 1.5, True])
def test_bad_chunk_size(chunk):
    with pytest.raises(edrm.ConfigError, match=f"_chunk_size: {chunk!r}"):
        edrm.monte_carlo(SHORT, trials=3, _chunk_size=chunk)


def test_bad_start_method_lists_what_is_allowed():
    import multiprocessing

    with pytest.raises(edrm.ConfigError, match="start_method: 'thread' is not allowed") as caught:
        edrm.monte_carlo(SHORT, trials=3, workers=2, start_method="thread")
    assert all(repr(method) in str(caught.value) for method in multiprocessing.get_all_start_methods())


# -- measurement noise per trial ----------------------------------------------------------------
NOISY = edrm.scenarios.paper().with_({
    "simulation.duration": 0.3, "sensors.position_noise": 2e-4, "sensors.velocity_noise": 2e-3,
})  # fmt: skip


@pytest.fixture(scope="module")
def noisy_study():
    # spread 0: every trial has the scenario's plant, so only the noise tells trials apart
    return edrm.monte_carlo(NOISY, trials=5, seed=6, workers=1, spread=0.0)


def test_each_trial_draws_its_own_noise(noisy_study):
    assert np.all(noisy_study.parameters == noisy_study.parameters[0])
    assert np.unique(noisy_study.metric("rms_task_error_m")).size == 5
    exact = NOISY.with_({"sensors.position_noise": 0.0, "sensors.velocity_noise": 0.0})
    quiet = edrm.monte_carlo(exact, trials=5, seed=6, workers=1, spread=0.0)
    assert all(np.array_equal(row, quiet.metrics[0], equal_nan=True) for row in quiet.metrics)  # NaN: no orientation
    # a trial's noise comes from its own seed, not from sensors.noise_seed
    other = edrm.monte_carlo(NOISY.with_({"sensors.noise_seed": 123}), trials=5, seed=6, workers=1, spread=0.0)
    np.testing.assert_array_equal(other.metrics, noisy_study.metrics)


def test_a_trials_noise_is_that_of_its_noise_seed(noisy_study):
    # the documented derivation: the single run with sensors.noise_seed = trial_noise_seed(s) on the
    # trial's plant (here the scenario's own) is that trial
    for index in (0, 3):
        noise_seed = trial_noise_seed(int(noisy_study.trial_seeds[index]))
        assert 0 <= noise_seed < 2**63  # a TOML integer
        single = edrm.simulate(NOISY.with_({"sensors.noise_seed": noise_seed})).metrics()
        for key, value in single.items():
            assert noisy_study.metric(key)[index] == pytest.approx(value, rel=1e-12), key
    stream = np.random.SeedSequence(int(noisy_study.trial_seeds[0]), spawn_key=(0,))
    assert trial_noise_seed(int(noisy_study.trial_seeds[0])) == int(stream.generate_state(1, dtype=np.uint64)[0]) >> 1


def test_a_noisy_trial_rerun_alone_gives_its_row_whatever_the_workers(noisy_study):
    fixed = with_uncertainty(NOISY, spread=0.0)  # what monte_carlo(..., spread=0.0) studied
    for index in (1, 4):
        seed = int(noisy_study.trial_seeds[index])
        outcome = monte_carlo_trial(fixed, seed=seed)
        row = np.array([outcome.metrics[key] for key in METRIC_KEYS], dtype=float)  # None (no orientation): NaN
        np.testing.assert_array_equal(row, noisy_study.metrics[index])
        full = resimulate_trial(fixed, seed=seed).metrics()
        for key, value in full.items():
            assert noisy_study.metric(key)[index] == pytest.approx(value, rel=1e-12), key
    sampled = edrm.monte_carlo(NOISY, trials=6, seed=2, workers=1)
    assert_same_rows(edrm.monte_carlo(NOISY, trials=6, seed=2, workers=2, _chunk_size=2), sampled)
    for index in (0, 5):
        outcome = monte_carlo_trial(NOISY, seed=int(sampled.trial_seeds[index]))
        np.testing.assert_array_equal(list(outcome.parameters.values()), sampled.parameters[index])
        row = np.array([outcome.metrics[key] for key in METRIC_KEYS], dtype=float)  # None (no orientation): NaN
        np.testing.assert_array_equal(row, sampled.metrics[index])


def test_parameter_draws_of_a_seed_are_the_generator_of_that_seed(study_one_worker):
    # the plants of a trial seed s: default_rng(s).uniform over the declared factor bounds, in the
    # declared order (unchanged by the noise stream, which is a child of s)
    base = np.array([3.0, 1.0, 1e-4, 1e-4, 1.0, 1.0, 1e-6, 1e-6, 0.03, 0.03, 0.03, 0.03])
    for index in (0, 7):
        rng = np.random.default_rng(int(study_one_worker.trial_seeds[index]))
        factors = rng.uniform(np.full(12, 0.7), np.full(12, 1.3))
        np.testing.assert_array_equal(study_one_worker.parameters[index], base * factors)


# -- Kb tied to Km ------------------------------------------------------------------------------
def test_tied_kb_takes_the_factor_of_km_in_every_trial():
    scenario = SHORT.with_({
        "simulation.duration": 0.2, "motors.Km": [0.03, 0.04], "motors.Kb": [0.02, 0.05],
        "uncertainty.tie_kb_to_km": True, "uncertainty.parameters": {"R": {}, "Km": {"spread": 0.3}},
    })  # fmt: skip
    study = edrm.monte_carlo(scenario, trials=10, seed=5, workers=1)
    assert study.parameter_names == ("R_1", "R_2", "Km_1", "Km_2", "Kb_1", "Kb_2")
    column = {name: study.parameters[:, i] for i, name in enumerate(study.parameter_names)}
    for joint, ratio in ((1, 0.02 / 0.03), (2, 0.05 / 0.04)):
        np.testing.assert_allclose(column[f"Kb_{joint}"] / column[f"Km_{joint}"], ratio, rtol=1e-15, atol=0)
        assert np.unique(column[f"Km_{joint}"]).size == 10  # Km is sampled, so Kb is too
    # the drawn ones are those of the same declaration without Kb: the tie only adds the Kb columns
    untied = edrm.monte_carlo(scenario.with_({"uncertainty.tie_kb_to_km": False}), trials=10, seed=5, workers=1)
    np.testing.assert_array_equal(untied.parameters, study.parameters[:, :4])
    # and the simulated plant has the tied Kb (against the readable path on that plant)
    built = scenario.build()
    plant = sampled_plant(built.plant, study.parameter_names, study.parameters[3])
    assert plant.Kb[1] / plant.Km[1] == pytest.approx(0.05 / 0.04, rel=1e-15)
    readable = simulate_closed_loop(
        plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, engine="readable",
    ).metrics()  # fmt: skip
    assert study.metric("rms_task_error_m")[3] == pytest.approx(readable.rms_task_error_m, rel=1e-9)


def test_tied_kb_without_km_declared_keeps_its_value():
    scenario = SHORT.with_({"uncertainty.tie_kb_to_km": True, "uncertainty.parameters": {"m1": {}}})
    sampler: _Sampler = _prepare(scenario, None)["sampler"]
    assert sampler.labels == ("m1", "Kb_1", "Kb_2")
    values = sampler.sample(4)
    assert values[1:].tolist() == [0.03, 0.03] and values[0] != 3.0


def test_tie_kb_to_km_from_a_file_drops_kb_from_the_default_list(tmp_path):
    file = tmp_path / "tied.toml"
    file.write_text("[uncertainty]\ntie_kb_to_km = true\n")
    scenario = edrm.load_scenario(file)
    assert list(scenario.uncertainty.parameters) == ["m1", "m2", "B", "R", "Jm", "Km"]
    file.write_text(scenario.to_toml())
    assert edrm.load_scenario(file) == scenario
    assert edrm.scenarios.paper().uncertainty.tie_kb_to_km is False


def test_tie_kb_to_km_with_kb_declared_is_a_config_error():
    with pytest.raises(edrm.ConfigError, match=r"uncertainty\.tie_kb_to_km: True is not allowed; Kb is also declared"):
        SHORT.with_({"uncertainty.tie_kb_to_km": True})  # the paper's list declares Kb
    with pytest.raises(edrm.ConfigError, match=r"uncertainty\.tie_kb_to_km: 'yes' is not allowed"):
        SHORT.with_({"uncertainty.tie_kb_to_km": "yes", "uncertainty.parameters": {"Km": {}}})


# -- Ctrl-C -------------------------------------------------------------------------------------
class InterruptAt:
    """A progress callback that raises KeyboardInterrupt at its ``call``-th call, as Ctrl-C would."""

    def __init__(self, call: int) -> None:
        self.call, self.calls = call, 0

    def __call__(self, done: int, total: int) -> None:
        self.calls += 1
        if self.calls == self.call:
            raise KeyboardInterrupt


@pytest.fixture(scope="module")
def full_twelve():
    return edrm.monte_carlo(FAILING, trials=12, seed=1, workers=1)


def check_partial(partial, full, finished):
    assert partial.interrupted and partial.requested == 12 and partial.trials == finished.size
    np.testing.assert_array_equal(partial.trial_indices, finished)
    assert_same_rows(partial, full, finished)
    columns = partial.columns()
    np.testing.assert_array_equal(columns["trial"], finished)
    np.testing.assert_array_equal(columns["seed"], full.trial_seeds[finished])
    summary = partial.summary()
    assert (summary["interrupted"], summary["requested"], summary["count"]) == (True, 12, finished.size)


def test_ctrl_c_in_the_one_worker_loop_keeps_the_finished_trials(full_twelve):
    with pytest.raises(StudyInterrupted, match="5 of 12 trials finished") as caught:
        edrm.monte_carlo(FAILING, trials=12, seed=1, workers=1, _chunk_size=5, progress=InterruptAt(1))
    check_partial(caught.value.partial, full_twelve, np.arange(5))
    with pytest.raises(StudyInterrupted) as caught:
        edrm.monte_carlo(FAILING, trials=12, seed=1, workers=1, _chunk_size=5, progress=InterruptAt(2))
    check_partial(caught.value.partial, full_twelve, np.arange(10))
    assert isinstance(caught.value, KeyboardInterrupt)  # code that does not catch it stops as on Ctrl-C
    summary = full_twelve.summary()
    assert (summary["interrupted"], summary["requested"]) == (False, 12)


def test_ctrl_c_with_workers_stops_them_and_keeps_the_finished_trials(full_twelve):
    import multiprocessing

    with pytest.raises(StudyInterrupted) as caught:
        edrm.monte_carlo(FAILING, trials=12, seed=1, workers=2, _chunk_size=3, progress=InterruptAt(2))
    partial = caught.value.partial
    assert partial.trials == 6  # the two chunks that had reported
    check_partial(partial, full_twelve, partial.trial_indices)
    assert np.all(np.diff(partial.trial_indices) > 0) and set(partial.trial_indices % 3 == 0) == {True, False}
    assert multiprocessing.active_children() == []  # no worker left behind
    # the workers are reaped by this process and by the executor's thread: repeat, as that race is rare
    for _ in range(10):
        with pytest.raises(StudyInterrupted):
            edrm.monte_carlo(FAILING, trials=12, seed=1, workers=2, _chunk_size=3, progress=InterruptAt(2))
        assert multiprocessing.active_children() == []
    # and the next study runs normally
    assert_same_rows(edrm.monte_carlo(FAILING, trials=12, seed=1, workers=2, _chunk_size=3), full_twelve)


def test_cli_worst_trial_of_a_failing_study_records_its_failure(tmp_path):
    scenario_file = tmp_path / "failing.toml"
    scenario_file.write_text(FAILING.to_toml())
    out = tmp_path / "mc"
    arguments = ["montecarlo", str(scenario_file), "--trials", "20", "--seed", "1", "--workers", "1"]
    result = CliRunner().invoke(app, [*arguments, "--out", str(out)])
    assert result.exit_code == 0, result.output
    study = edrm.monte_carlo(FAILING, trials=20, seed=1, workers=1)
    first_failed = int(np.flatnonzero(study.status != "ok")[0])  # trial 13 of this seed runs away
    trial = json.loads((out / "worst_trial" / "trial.json").read_text())
    assert (trial["trial"], trial["status"]) == (first_failed, "diverged")
    metrics = json.loads((out / "worst_trial" / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and "max_joint_speed" in metrics["reason"]
    # the re-simulated trial stops at the sample where the study's did
    assert metrics["failure_time_s"] == pytest.approx(study.failure_time_s[first_failed], rel=1e-12)


@pytest.mark.parametrize(
    ("arguments", "named"),
    [(["--trials", "1000000000000"], "--trials: 1,000,000,000,000 is not allowed"),
     (["--trials", "1000", "--workers", "100000"], "--workers: 100,000 is not allowed")],
)  # fmt: skip
def test_cli_montecarlo_too_large_for_memory_is_refused_up_front(tmp_path, monkeypatch, arguments, named):
    from edrm.simulation import _options
    from edrm.studies import _montecarlo

    monkeypatch.setattr(_options, "available_memory_bytes", lambda: 2**30)  # the budget: 512 MiB
    monkeypatch.setattr(_montecarlo, "trial_seeds", lambda *a: pytest.fail("the study started"))
    out = tmp_path / "mc"
    result = CliRunner().invoke(app, ["montecarlo", "paper", *arguments, "--out", str(out)])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.replace("│", " ").split())
    assert named in text and "512 MiB" in text and ("at most" in text or "alone take" in text), text
    assert not out.exists()


def test_trial_seeds_made_one_at_a_time_are_spawns_children():
    children = np.random.SeedSequence(11).spawn(40)
    expected = [int(child.generate_state(1, dtype=np.uint64)[0]) for child in children]
    assert [int(s) for s in trial_seeds(11, 40)] == expected
