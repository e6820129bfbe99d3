"""Ctrl-C during montecarlo, compare --trials and bench: what finished is written, exit code 130."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import edrm
import edrm.studies
from edrm._output import MANIFEST_NAME
from edrm.cli import app
from edrm.errors import StudyInterrupted

runner = CliRunner()


def _interrupting(real, *, after: int, when=lambda kwargs: True):
    """``real`` (a study function) whose progress callback raises KeyboardInterrupt (Ctrl-C) once ``after`` trials
    are done, for the calls ``when(kwargs)`` selects: the study's own interrupt handling then runs.
    """

    def study(*args, progress=None, **kwargs):
        def stop(*report):
            if progress is not None:
                progress(*report)
            if when(kwargs) and report[-2] >= after:
                raise KeyboardInterrupt

        return real(*args, progress=stop, **kwargs)

    return study


def _lines_with(output: str, word: str) -> list[str]:
    return [line for line in output.splitlines() if word in line]


def _rows(path: Path) -> list[list[str]]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.reader(handle))


def test_montecarlo_interrupted_writes_the_finished_trials(tmp_path, short, monkeypatch):
    full = tmp_path / "full.csv"  # an uninterrupted study of the same trials, for reference
    edrm.monte_carlo(edrm.load_scenario(short), trials=16, seed=0, workers=1).to_csv(full)
    monkeypatch.setattr(edrm.studies, "monte_carlo", _interrupting(edrm.studies.monte_carlo, after=4))
    out = tmp_path / "mc"
    result = runner.invoke(app, ["montecarlo", str(short), "--trials", "16", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 130, result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    rows = _rows(out / "trials.csv")
    summary = json.loads((out / "summary.json").read_text())
    finished = len(rows) - 1
    assert 4 <= finished < 16
    assert summary["interrupted"] is True
    assert summary["count"] == finished and summary["requested"] == 16
    wrote = "fig_mc_hist.png, summary.json, trials.csv"
    assert _lines_with(result.output, "interrupted") == [
        f"interrupted: {finished} of 16 trials finished (proposed); wrote {wrote} to {out}"
    ]
    assert (out / "fig_mc_hist.png").read_bytes()[:4] == b"\x89PNG"
    assert not (out / "worst_trial").exists()  # not re-simulated after Ctrl-C
    assert json.loads((out / MANIFEST_NAME).read_text())["files"] == ["fig_mc_hist.png", "summary.json", "trials.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full.csv", "mc", "short.toml"]
    # the rows kept are those of the uninterrupted study, trial for trial
    complete = {row[0]: row for row in _rows(full)[1:]}
    assert rows[0] == _rows(full)[0]
    assert [row for row in rows[1:]] == [complete[row[0]] for row in rows[1:]]


def test_montecarlo_interrupted_in_the_ablation_keeps_the_finished_study(tmp_path, short, monkeypatch):
    interrupt_ablation = _interrupting(
        edrm.studies.monte_carlo, after=2, when=lambda kwargs: kwargs.get("corrective") is False
    )
    monkeypatch.setattr(edrm.studies, "monte_carlo", interrupt_ablation)
    out = tmp_path / "mc"
    result = runner.invoke(
        app, ["montecarlo", str(short), "--trials", "8", "--workers", "1", "--compare-ablation", "--out", str(out)]
    )  # fmt: skip
    assert result.exit_code == 130, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is False and summary["count"] == 8
    assert summary["ablation"]["interrupted"] is True
    assert 2 <= summary["ablation"]["count"] < 8
    assert len(_rows(out / "trials.csv")) == 1 + 8
    assert len(_rows(out / "trials_ablation.csv")) == 1 + summary["ablation"]["count"]
    assert len(_lines_with(result.output, "interrupted")) == 1
    assert "(ablation)" in _lines_with(result.output, "interrupted")[0]


def test_montecarlo_interrupted_before_anything_finished_writes_nothing(tmp_path, short, monkeypatch):
    def nothing_yet(*args, **kwargs):
        raise StudyInterrupted("interrupted at once", partial=None)

    monkeypatch.setattr(edrm.studies, "monte_carlo", nothing_yet)
    out = tmp_path / "mc"
    result = runner.invoke(app, ["montecarlo", str(short), "--trials", "8", "--out", str(out)])
    assert result.exit_code == 130
    lines = _lines_with(result.output, "interrupted")
    assert lines == [f"interrupted before any trial finished; nothing written to {out}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.toml"]  # no folder, temporary folder or lock


def test_compare_interrupted_writes_what_finished(tmp_path, short, monkeypatch):
    real = edrm.studies.compare

    def interrupted_compare(*args, progress=None, **kwargs):
        def stop(label, done, total):
            if progress is not None:
                progress(label, done, total)
            if label == "inverse-dynamics-pd Monte Carlo" and done >= 2:
                raise KeyboardInterrupt

        return real(*args, progress=stop, **kwargs)

    monkeypatch.setattr(edrm.studies, "compare", interrupted_compare)
    out = tmp_path / "cmp"
    controllers = ["--controllers", "proposed,inverse-dynamics-pd"]
    arguments = ["compare", str(short), *controllers, "--trials", "8", "--workers", "1", "--out", str(out)]
    result = runner.invoke(app, arguments)
    assert result.exit_code == 130, result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    assert [row[0] for row in _rows(out / "comparison.csv")] == ["controller", "proposed", "inverse-dynamics-pd"]
    mc = _rows(out / "comparison_mc.csv")
    controllers = [row[0] for row in mc[1:]]
    assert controllers.count("proposed") == 8
    assert 2 <= controllers.count("inverse-dynamics-pd") < 8
    for name in ("comparison.md", "fig_compare_error.png", "fig_compare_voltage.png", "fig_compare_mc.png"):
        assert (out / name).is_file(), name
    lines = _lines_with(result.output, "interrupted")
    assert len(lines) == 1 and lines[0].startswith("comparison interrupted") and str(out) in lines[0]


def test_bench_interrupted_prints_and_writes_what_was_measured(tmp_path, monkeypatch):
    from edrm.benchmark import _bench

    real = _bench.simulate_closed_loop

    def until_the_readable_path(**kwargs):
        if kwargs.get("engine") == "readable":
            raise KeyboardInterrupt  # Ctrl-C while path (b) is being timed
        return real(**kwargs)

    monkeypatch.setattr(_bench, "simulate_closed_loop", until_the_readable_path)
    out = tmp_path / "bench.json"
    result = runner.invoke(app, ["bench", "--repeats", "1", "--slow-repeats", "1", "--trials", "2", "--json", str(out)])
    assert result.exit_code == 130, result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    assert "(a) compiled core (numba)" in result.output
    assert "(b) readable" not in result.output
    numbers = json.loads(out.read_text())
    assert numbers["interrupted"] is True
    assert numbers["single_compiled_median_s"] > 0
    assert "single_readable_median_s" not in numbers and "controllers" not in numbers
    lines = _lines_with(result.output, "interrupted")
    assert lines == [f"interrupted: the rows above are what was measured; wrote {out}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]


def test_run_benchmark_raises_study_interrupted_with_the_numbers(monkeypatch):
    from edrm.benchmark import _bench, run_benchmark

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(_bench, "solve_ivp_closed_loop", interrupted)
    with pytest.raises(StudyInterrupted) as caught:
        run_benchmark(repeats=1, slow_repeats=1, trials=2, workers=1)
    partial = caught.value.partial
    assert partial["interrupted"] is True
    ratio = partial["single_readable_median_s"] / partial["single_compiled_median_s"]
    assert partial["readable_over_compiled"] == pytest.approx(ratio)
    assert "single_solve_ivp_median_s" not in partial
    assert partial["workers"] == 1 and partial["mc_trials"] == 2


def _children(pid: int) -> set[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return set()
    return {int(p) for p in text.split()}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads worker processes from Linux's /proc")
@pytest.mark.skipif(
    "interrupted" not in getattr(edrm.studies.MonteCarloResult, "__dataclass_fields__", {}),
    reason="the studies' Ctrl-C handling (MonteCarloResult.interrupted) has not landed",
)
def test_a_real_ctrl_c_stops_a_montecarlo_study(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it, while two workers run."""
    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]
    out = tmp_path / "mc"
    process = subprocess.Popen(
        [*launcher, "montecarlo", "paper", "--trials", "20000", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # as a terminal's foreground job: a test run started in the background by a non-interactive shell
        # inherits SIGINT ignored, and Python would then keep it ignored in the child
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        workers: set[int] = set()
        while len(workers) < 2 and time.monotonic() < deadline and process.poll() is None:
            workers = _children(process.pid)
            time.sleep(0.1)
        assert len(workers) >= 2, "the study did not start its workers"
        time.sleep(4.0)  # let them finish some trials
        assert process.poll() is None, "the study finished before it could be interrupted"
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    output = stdout + stderr
    assert process.returncode == 130, output
    assert "Traceback" not in output
    assert len(_lines_with(output, "interrupted")) == 1, output
    summary = json.loads((out / "summary.json").read_text())
    rows = _rows(out / "trials.csv")
    assert summary["interrupted"] is True and summary["requested"] == 20000
    assert summary["count"] == len(rows) - 1 < 20000
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in workers), "worker processes were left running"


def _sweep_stage(out: Path, pid: int, stage: str) -> bool:
    """Whether a sweep into ``out`` by process ``pid`` has reached ``stage``."""
    if stage == "workers starting":  # the local cluster's processes exist (they import edrm and Dask)
        import psutil

        try:  # the nanny starts them from its own thread: not in /proc's children of the main thread
            commands = [" ".join(child.cmdline()) for child in psutil.Process(pid).children(recursive=True)]
        except psutil.Error:
            return False
        return sum("spawn_main" in command for command in commands) >= 2
    return any((out / "chunks").glob("*.parquet")) if (out / "chunks").is_dir() else False  # "chunks stored"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads worker processes from Linux's /proc")
@pytest.mark.parametrize(
    ("stage", "presses"), [("workers starting", 1), ("chunks stored", 1), ("chunks stored", 3)],
    ids=["while the workers start", "half-way", "three presses half-way"],
)  # fmt: skip
def test_a_real_ctrl_c_of_a_sweep_on_the_local_cluster_prints_no_traceback(tmp_path, stage, presses):
    """SIGINT to the whole process group (the local cluster's workers get it too), as a terminal's Ctrl-C."""
    pytest.importorskip("distributed")
    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\n[simulation]\nduration = 0.2\n', encoding="utf-8")
    out = tmp_path / "sweep"
    process = subprocess.Popen(
        [*launcher, "sweep", str(scenario), "--vary", "simulation.control_rate=500,1000", "--trials", "2000",
         "--chunk-size", "50", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as a terminal's foreground job
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        while not _sweep_stage(out, process.pid, stage) and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)
        assert process.poll() is None, "the sweep ended before it could be interrupted"
        assert _sweep_stage(out, process.pid, stage), f"the sweep did not reach '{stage}'"
        for _ in range(presses):
            os.killpg(process.pid, signal.SIGINT)
            time.sleep(0.3)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    stored = len(list((out / "chunks").glob("*.parquet")))
    lines = _lines_with(stderr, "interrupted")
    assert len(lines) == 1 and f"{stored * 50} of 4000 trials are stored" in lines[0], stderr
