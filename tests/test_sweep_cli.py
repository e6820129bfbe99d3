"""``edrm sweep``: its files, resume, refusals, bad input, Ctrl-C, and the sweep figures."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest
from typer.testing import CliRunner

from edrm.cli import app
from edrm.studies import _sweep as sweep_module

matplotlib.use("Agg")

runner = CliRunner()
TRIALS = 8
VARY = ["--vary", "simulation.control_rate=500,1000", "--vary", "controller.corrective=true,false"]
FIGURES = {"sweep_rms_task_error_m.png", "sweep_max_task_error_m.png", "sweep_rms_voltage_V.png",
           "sweep_max_abs_voltage_V.png"}  # fmt: skip


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    """The paper scenario, 0.2 s long: a trial takes milliseconds."""
    file = tmp_path_factory.mktemp("scenario") / "short.toml"
    file.write_text('name = "short"\n[simulation]\nduration = 0.2\n', encoding="utf-8")
    return file


def invoke(scenario_file: Path, out: Path, *extra: str, vary: list[str] | None = None, workers: str | None = "0"):
    arguments = ["sweep", str(scenario_file), *(VARY if vary is None else vary), "--trials", str(TRIALS),
                 "--seed", "1", "--out", str(out), "--chunk-size", "4", *extra]  # fmt: skip
    if workers is not None:
        arguments += ["--workers", workers]
    return runner.invoke(app, arguments)


@pytest.fixture(scope="module")
def swept(scenario_file, tmp_path_factory) -> Path:
    """A finished 2x2 sweep of 8 trials a cell, run in this process (--workers 0)."""
    out = tmp_path_factory.mktemp("sweeps") / "sweep"
    result = invoke(scenario_file, out)
    assert result.exit_code == 0, result.output
    return out


def chunk_names(out: Path) -> list[str]:
    return sorted(path.name for path in (out / "chunks").iterdir())


def test_writes_chunks_json_summary_and_figures(swept):
    assert chunk_names(swept) == [
        f"cell-{cell:04d}-trials-{start:06d}-{start + 4:06d}.parquet" for cell in range(4) for start in (0, 4)
    ]
    assert (swept / "sweep.json").is_file()
    summary = (swept / "summary.csv").read_text(encoding="utf-8").splitlines()
    assert summary[0].startswith("cell,simulation.control_rate,controller.corrective,metric,ok,failures,median")
    assert {path.name for path in (swept / "figures").iterdir()} == FIGURES
    assert all((swept / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for name in FIGURES)


def test_prints_the_table_and_where_it_wrote(scenario_file, tmp_path):
    result = invoke(scenario_file, tmp_path / "out")
    assert result.exit_code == 0, result.output
    assert "median rms task error (mm)" in result.output
    assert "simulation.control_rate" in result.output and "controller.corrective" in result.output
    assert "computed 8 of 8 chunks" in result.output
    assert "wrote chunks/, sweep.json, summary.csv, figures/ (4 figures)" in result.output


def test_resume_computes_only_the_missing_chunk(scenario_file, tmp_path):
    out = tmp_path / "sweep"
    assert invoke(scenario_file, out).exit_code == 0
    kept = {name: (out / "chunks" / name).stat().st_mtime_ns for name in chunk_names(out)}
    removed = "cell-0002-trials-000004-000008.parquet"
    (out / "chunks" / removed).unlink()
    again = invoke(scenario_file, out)
    assert again.exit_code == 0, again.output
    assert "computed 1 of 8 chunks (7 were stored already)" in again.output
    assert chunk_names(out) == sorted(kept)
    for name, mtime in kept.items():
        if name != removed:
            assert (out / "chunks" / name).stat().st_mtime_ns == mtime  # not rewritten
    # a third run has nothing to do
    assert "computed 0 of 8 chunks" in invoke(scenario_file, out).output


def test_local_cluster_run(scenario_file, swept, tmp_path):
    out = tmp_path / "dask"
    result = invoke(scenario_file, out, workers="2")
    assert result.exit_code == 0, result.output
    assert chunk_names(out) == chunk_names(swept)
    for name in chunk_names(out):  # the same rows, bit for bit, as in this process
        assert (out / "chunks" / name).read_bytes() == (swept / "chunks" / name).read_bytes()


def test_another_sweep_is_refused_unless_overwrite(scenario_file, tmp_path):
    out = tmp_path / "sweep"
    assert invoke(scenario_file, out).exit_code == 0
    other = ["--vary", "simulation.control_rate=500,2000"]
    refused = invoke(scenario_file, out, vary=other)
    assert refused.exit_code == 2
    assert "error:" in refused.output and "holds another sweep" in refused.output
    assert "or --overwrite to replace it" in " ".join(refused.output.split())  # the flag, as typed
    assert "Traceback" not in refused.output
    assert len(chunk_names(out)) == 8  # untouched
    replaced = invoke(scenario_file, out, "--overwrite", vary=other)
    assert replaced.exit_code == 0, replaced.output
    assert len(chunk_names(out)) == 4  # two cells of two chunks


BAD_INPUT = {
    "unknown key": (["--vary", "simulation.control_rte=500,1000"], "did you mean 'simulation.control_rate'"),
    "wrong type": (["--vary", "simulation.control_rate=fast,slow"], "simulation.control_rate"),
    "empty values": (["--vary", "simulation.control_rate="], "no value"),
    "key twice": (["--vary", "simulation.control_rate=500", "--vary", "simulation.control_rate=1000"], "twice"),
    "no vary": ([], "--vary"),
    "trials": (["--vary", "simulation.control_rate=500", "--trials", "0"], "--trials"),
    "seed": (["--vary", "simulation.control_rate=500", "--seed", "-1"], "--seed"),
    "workers": (["--vary", "simulation.control_rate=500", "--workers", "-1"], "--workers"),
    "chunk size": (["--vary", "simulation.control_rate=500", "--chunk-size", "0"], "--chunk-size"),
}


@pytest.mark.parametrize(("arguments", "message"), BAD_INPUT.values(), ids=BAD_INPUT.keys())
def test_bad_input_exits_2_with_a_message(scenario_file, tmp_path, arguments, message):
    out = tmp_path / "out"
    # the options after invoke's own win (--trials, --seed, --workers, --chunk-size): click keeps the last
    base = ["sweep", str(scenario_file), "--out", str(out), "--trials", "4", "--workers", "0"]
    result = runner.invoke(app, [*base, *arguments])
    assert result.exit_code == 2, result.output
    assert "error:" in result.output and message in result.output, result.output
    assert "Traceback" not in result.output
    assert not out.exists()  # a refused sweep leaves no folder behind


def test_unreachable_scheduler(scenario_file, tmp_path):
    out = tmp_path / "out"
    result = invoke(scenario_file, out, "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1", workers=None)
    assert result.exit_code == 2, result.output
    assert "error:" in result.output and "cannot connect within 1 s" in result.output
    assert "Traceback" not in result.output


def test_scheduler_and_workers_together_are_refused(scenario_file, tmp_path):
    result = invoke(scenario_file, tmp_path / "out", "--scheduler", "tcp://127.0.0.1:1", workers="2")
    assert result.exit_code == 2 and "--workers" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("where", ["below a file", "a file", "unwritable"])
def test_unusable_out_is_refused_before_any_work(scenario_file, tmp_path, where, monkeypatch):
    file = tmp_path / "file.txt"
    file.write_text("mine", encoding="utf-8")
    out = {"below a file": file / "out", "a file": file, "unwritable": tmp_path / "locked" / "out"}[where]
    if where == "unwritable":
        (tmp_path / "locked").mkdir()
        if os.geteuid() == 0:  # root writes anywhere: /proc refuses even root
            out = Path("/proc/edrm-sweep-test")
        else:
            (tmp_path / "locked").chmod(0o500)
    started = []
    monkeypatch.setattr(sweep_module, "sweep_grid", lambda *a, **k: started.append(1))
    result = invoke(scenario_file, out)
    assert result.exit_code == 2, result.output
    assert "error:" in result.output and "--out" in result.output and "Traceback" not in result.output
    assert not started  # checked before the grid is built
    assert file.read_text(encoding="utf-8") == "mine"


def test_ctrl_c_keeps_the_stored_chunks_and_the_same_command_resumes(scenario_file, tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    write = sweep_module._write_chunk
    calls = []

    def interrupted_after_three(folder, chunk, table):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(chunk)
        write(folder, chunk, table)

    monkeypatch.setattr(sweep_module, "_write_chunk", interrupted_after_three)
    result = invoke(scenario_file, out)
    assert result.exit_code == 130, result.output
    assert "interrupted: 12 of 32 trials are stored" in result.output and "resume" in result.output
    assert "Traceback" not in result.output
    assert len(chunk_names(out)) == 3 and not (out / "summary.csv").exists()
    monkeypatch.setattr(sweep_module, "_write_chunk", write)
    again = invoke(scenario_file, out)
    assert again.exit_code == 0, again.output
    assert "computed 5 of 8 chunks (3 were stored already)" in again.output


# -- the figures ------------------------------------------------------------------------------------------------------


def test_line_figure(swept):
    from edrm.plotting import plot_sweep
    from edrm.studies import read_sweep

    figure = plot_sweep(read_sweep(swept), "rms_task_error_m")
    axes = [ax for ax in figure.axes if ax.get_xlabel()]
    assert len(axes) == 1  # one numeric key: one panel
    ax = axes[0]
    assert ax.get_xlabel() == "simulation.control_rate"
    assert ax.get_ylabel() == "rms task error (mm)"
    lines = ax.get_lines()
    assert len(lines) == 4  # median and p95 for corrective true and false
    assert [line.get_linestyle() for line in lines] == ["-", "--", "-", "--"]
    assert list(lines[0].get_xdata()) == [500, 1000]
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == ["controller.corrective = true", "controller.corrective = false"]
    # the median of the ablation lies above that of the proposed controller
    assert all(off > on for on, off in zip(lines[0].get_ydata(), lines[2].get_ydata(), strict=True))


def test_heat_map_figure(scenario_file, tmp_path):
    from edrm.plotting import plot_sweep

    out = tmp_path / "heat"
    vary = ["--vary", "controller.a0=9000,8000", "--vary", "simulation.control_rate=500,1000,2000"]
    result = runner.invoke(app, ["sweep", str(scenario_file), *vary, "--trials", "4", "--workers", "0", "--out",
                                 str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    figure = plot_sweep(sweep_module.read_sweep(out), "max_abs_voltage_V")
    ax = figure.axes[0]
    assert len(ax.get_images()) == 1
    image = ax.get_images()[0].get_array()
    assert image.shape == (2, 3)
    assert ax.get_ylabel() == "controller.a0" and ax.get_xlabel() == "simulation.control_rate"
    assert [t.get_text() for t in ax.get_yticklabels()] == ["8000", "9000"]  # sorted, whatever the order given
    assert [t.get_text() for t in ax.get_xticklabels()] == ["500", "1000", "2000"]
    assert "max |u| (V)" in figure.axes[1].get_ylabel()  # the colour bar
    assert len(ax.texts) == 6  # every cell annotated
    assert {p.name for p in (out / "figures").iterdir()} == FIGURES


def test_bar_figure_without_a_numeric_key(scenario_file, tmp_path):
    from edrm.plotting import plot_sweep

    out = tmp_path / "bars"
    result = runner.invoke(app, ["sweep", str(scenario_file), "--vary", "controller.corrective=true,false",
                                 "--trials", "4", "--workers", "0", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    figure = plot_sweep(sweep_module.read_sweep(out))
    ax = figure.axes[0]
    assert len(ax.patches) == 4  # median and p95 for each of two cells
    assert [t.get_text() for t in ax.get_xticklabels()] == ["controller.corrective = true",
                                                           "controller.corrective = false"]  # fmt: skip


def test_ctrl_c_after_the_last_chunk_says_every_trial_is_stored(scenario_file, tmp_path, monkeypatch):
    out = tmp_path / "sweep"

    def interrupted(self):  # Ctrl-C while summary.csv is written, every chunk stored
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module.SweepResult, "_write_summary", interrupted)
    result = invoke(scenario_file, out)
    assert result.exit_code == 130, result.output
    text = " ".join(result.output.split())
    assert "every trial (32 of 32) is stored" in text and "not summary.csv" in text, text
    assert "before any chunk" not in text and "Traceback" not in text
    assert len(chunk_names(out)) == 8 and not (out / "summary.csv").exists()
    monkeypatch.undo()
    again = invoke(scenario_file, out)
    assert again.exit_code == 0 and "computed 0 of 8 chunks" in again.output and (out / "summary.csv").is_file()


def test_ctrl_c_after_the_sweep_returned_counts_what_is_stored(scenario_file, tmp_path, monkeypatch):
    import edrm.studies

    real = edrm.studies.sweep

    def returned_then_interrupted(*args, **kwargs):
        real(*args, **kwargs)
        raise KeyboardInterrupt  # as a Ctrl-C arriving just after the sweep's own handler ended

    monkeypatch.setattr(edrm.studies, "sweep", returned_then_interrupted)
    out = tmp_path / "sweep"
    result = invoke(scenario_file, out)
    assert result.exit_code == 130, result.output
    text = " ".join(result.output.split())
    assert "every trial (32 of 32) is stored" in text and "and summary.csv" in text, text
    assert "before any chunk" not in text and "Traceback" not in text
    assert (out / "summary.csv").is_file()


def test_ctrl_c_before_the_grid_is_built_says_nothing_was_stored(scenario_file, tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "sweep_grid", interrupted)
    out = tmp_path / "sweep"
    result = invoke(scenario_file, out)
    assert result.exit_code == 130, result.output
    assert "interrupted before any chunk was stored" in result.output and not out.exists()


def test_a_sweep_too_large_for_memory_is_refused_before_any_work(scenario_file, tmp_path, monkeypatch):
    from edrm.simulation import _options

    monkeypatch.setattr(_options, "available_memory_bytes", lambda: 2**30)  # 1 GiB: the budget is 512 MiB
    out = tmp_path / "sweep"
    result = runner.invoke(app, ["sweep", str(scenario_file), *VARY, "--trials", "1000000000000", "--workers", "0",
                                 "--out", str(out)])  # fmt: skip
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "--trials: 1,000,000,000,000 is not allowed" in text and "512 MiB" in text and "at most" in text, text
    assert "stored chunks" in text and not out.exists()
    many = runner.invoke(app, ["sweep", str(scenario_file), *VARY, "--trials", "4", "--workers", "100000", "--out",
                               str(out)])  # fmt: skip
    assert many.exit_code == 2 and "--workers: 100,000 is not allowed" in " ".join(many.output.split())
    assert not out.exists()
