"""Output locations: checked before any work, each file in place once whole, never over a user's files, one writer."""

from __future__ import annotations

import errno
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
from edrm._output import MANIFEST_NAME, OutputFile, OutputFolder, foreign_files
from edrm.cli import app
from edrm.errors import ConfigError

runner = CliRunner()


def _clean_exit(result, code: int) -> None:
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    # a clean exit (typer's SystemExit carrying the code), never an exception from inside edrm
    if code:
        assert isinstance(result.exception, SystemExit), result.exception
    else:
        assert result.exception is None, result.exception


def _no_work(monkeypatch) -> None:
    """Make every piece of work fail loudly: a bad output location must be refused before any of it."""

    def forbidden(*args, **kwargs):
        raise AssertionError("work started although the output location is bad")

    # modules that bind these names at import are imported first, so that none of them keeps a patched one
    import edrm._api
    import edrm.benchmark
    import edrm.benchmark._bench
    import edrm.studies
    import edrm.studies._compare

    monkeypatch.setattr(edrm, "simulate", forbidden)
    monkeypatch.setattr(edrm.studies, "monte_carlo", forbidden)
    monkeypatch.setattr(edrm.studies, "compare", forbidden)
    monkeypatch.setattr(edrm.benchmark, "run_benchmark", forbidden)


def _bad_locations(tmp_path: Path) -> dict[str, tuple[str, str]]:
    """name: (the --out value, a phrase the message must contain)."""
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("mine\n")
    return {
        "existing-file": (str(a_file), "is an existing file; a folder is required"),
        "unwritable": ("/proc/edrm-out", "cannot write in /proc"),
        "below-a-file": (str(a_file / "out"), f"{a_file} is a file, not a folder"),
        "empty": ("", "a folder path is required"),
    }


@pytest.mark.parametrize("location", ["existing-file", "unwritable", "below-a-file", "empty"])
@pytest.mark.parametrize("command", [["run"], ["montecarlo", "--trials", "2"], ["compare"]], ids=lambda c: c[0])
def test_bad_out_is_refused_before_any_work(tmp_path, monkeypatch, short, command, location):
    _no_work(monkeypatch)
    value, phrase = _bad_locations(tmp_path)[location]
    result = runner.invoke(app, [command[0], str(short), *command[1:], "--out", value])
    _clean_exit(result, 2)
    assert f"--out: {value!r}" in result.output
    assert phrase in result.output
    if location == "existing-file":
        assert (tmp_path / "a_file.txt").read_text() == "mine\n"


@pytest.mark.parametrize("location", ["existing-folder", "missing-parent", "empty", "unwritable"])
def test_bad_bench_json_is_refused_before_any_work(tmp_path, monkeypatch, location):
    _no_work(monkeypatch)
    (tmp_path / "folder.json").mkdir()
    value, phrase = {
        "existing-folder": (str(tmp_path / "folder.json"), "is a folder; a file path is required"),
        "missing-parent": (
            str(tmp_path / "missing" / "bench.json"),
            "does not exist; a file in an existing folder is required",
        ),
        "empty": ("", "a file path is required"),
        "unwritable": ("/proc/bench.json", "cannot write in /proc"),
    }[location]
    result = runner.invoke(app, ["bench", "--trials", "1", "--json", value])
    _clean_exit(result, 2)
    assert f"--json: {value!r}" in result.output
    assert phrase in result.output


def test_a_bad_out_loads_none_of_the_heavy_modules():
    # checked in a fresh interpreter: the refusal comes before numba, matplotlib or python-control load
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from edrm.cli import app\n"
        "result = CliRunner().invoke(app, ['run', 'paper', '--out', '/proc/edrm-out'])\n"
        "heavy = ('numba', 'matplotlib', 'control', 'scipy.signal', 'edrm.simulation._kernels')\n"
        "print(result.exit_code, sorted(m for m in heavy if m in sys.modules))\n"
    )
    process = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr
    assert process.stdout.split("\n")[-2] == "2 []"


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _manifest(out: Path) -> dict:
    return json.loads((out / MANIFEST_NAME).read_text())


def _files_present(out: Path) -> list[str]:
    """Every file below ``out`` but the manifests (relative, sorted)."""
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST_NAME)


def _assert_png(path: Path) -> None:
    """A PNG a reader can open: the signature, and an image of nonzero size that matplotlib decodes."""
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, (path, image.shape)
    assert image.std() > 0, f"{path} is blank"


def test_run_files_hold_the_simulation(tmp_path, short):
    """metrics.json is the simulation's metrics, timeseries.csv its samples, scenario.toml the scenario run."""
    import numpy as np

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    scenario = edrm.load_scenario(short)
    result = edrm.simulate(scenario)
    assert json.loads((out / "metrics.json").read_text()) == result.metrics().as_dict()
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    columns = result.timeseries_columns()
    assert header == list(columns)
    table = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert table.shape == (result.t.size, len(columns))
    np.testing.assert_array_equal(table, np.column_stack(list(columns.values())))  # %.17g: every bit
    assert edrm.load_scenario(out / "scenario.toml") == scenario
    for name in ("fig1_path.png", "fig2_task_error.png", "fig3_voltages.png"):
        _assert_png(out / name)
    manifest = _manifest(out)
    assert manifest["files"] == _files_present(out) == [
        "fig1_path.png", "fig2_task_error.png", "fig3_voltages.png", "metrics.json", "scenario.toml", "timeseries.csv",
    ]  # fmt: skip
    assert manifest["complete"] is True and manifest["command"] == "edrm run"
    assert manifest["arguments"] == {"scenario": str(short), "no_corrective": False, "plant": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # no temporary, lock or leftover


def test_a_rerun_replaces_the_folder_edrm_wrote(tmp_path, short):
    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    first = _manifest(out)
    assert set(first) == {"command", "arguments", "edrm_version", "written_utc", "complete", "files"}
    # a file an earlier edrm run wrote (listed in the manifest) that this run does not write
    (out / "stale.csv").write_text("old\n")
    first["files"].append("stale.csv")
    (out / MANIFEST_NAME).write_text(json.dumps(first))
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"]), 0)
    assert not (out / "stale.csv").exists()
    assert _manifest(out)["arguments"]["no_corrective"] is True
    assert _manifest(out)["files"] == _files_present(out)
    assert edrm.load_scenario(out / "scenario.toml").controller.corrective is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # no temporary file or lock left


def test_montecarlo_rerun_without_ablation_leaves_no_ablation_file(tmp_path, short):
    import csv

    out = tmp_path / "mc"
    arguments = ["montecarlo", str(short), "--trials", "3", "--workers", "1", "--out", str(out)]
    _clean_exit(runner.invoke(app, [*arguments, "--compare-ablation"]), 0)
    assert (out / "trials_ablation.csv").is_file()
    assert "ablation" in json.loads((out / "summary.json").read_text())
    _clean_exit(runner.invoke(app, arguments), 0)
    assert not (out / "trials_ablation.csv").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert "ablation" not in summary and summary["count"] == 3 and summary["interrupted"] is False
    with open(out / "trials.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(row["trial"]) for row in rows] == [0, 1, 2]
    trial = json.loads((out / "worst_trial" / "trial.json").read_text())
    worst = max(rows, key=lambda row: float(row["rms_task_error_m"] or "inf"))
    assert trial["trial"] == int(worst["trial"]) and trial["seed"] == int(worst["seed"])
    _assert_png(out / "fig_mc_hist.png")
    manifest = _manifest(out)
    assert "worst_trial/trial.json" in manifest["files"] and "worst_trial/metrics.json" in manifest["files"]
    assert manifest["files"] == _files_present(out) and manifest["complete"] is True


def test_compare_rerun_without_trials_leaves_no_monte_carlo_files(tmp_path, short):
    import csv

    out = tmp_path / "cmp"
    arguments = ["compare", str(short), "--controllers", "proposed", "--out", str(out)]
    _clean_exit(runner.invoke(app, [*arguments, "--trials", "2", "--workers", "1"]), 0)
    assert (out / "comparison_mc.csv").is_file()
    _assert_png(out / "fig_compare_mc.png")
    _clean_exit(runner.invoke(app, [*arguments, "--trials", "0"]), 0)
    assert not (out / "fig_compare_mc.png").exists()
    assert not (out / "comparison_mc.csv").exists()
    with open(out / "comparison.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["controller"] for row in rows] == ["proposed"]
    expected = edrm.simulate(edrm.load_scenario(short)).metrics().as_dict()
    assert float(rows[0]["rms_task_error_m"]) == pytest.approx(expected["rms_task_error_m"], rel=1e-12)
    assert "proposed" in (out / "comparison.md").read_text()
    for name in ("fig_compare_error.png", "fig_compare_voltage.png"):
        _assert_png(out / name)
    assert _manifest(out)["files"] == _files_present(out)


def test_a_folder_with_a_users_file_is_never_emptied(tmp_path, short):
    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "notes.txt").write_text("my notes\n")
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(result, 2)
    assert f"the folder {out} holds files edrm did not write (notes.txt)" in result.output
    assert (out / "notes.txt").read_text() == "my notes\n"
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != "notes.txt"} == before


def test_out_dot_in_a_users_project_is_refused(tmp_path, short, monkeypatch):
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    for name in ("README.md", "a.py", "b.py", "c.py", "d.py", "e.py", "src/f.py"):
        (project / name).write_text("x\n")
    monkeypatch.chdir(project)
    result = runner.invoke(app, ["run", str(short), "--out", "."])
    _clean_exit(result, 2)
    assert "--out: '.'" in result.output
    listed = "README.md, a.py, b.py, c.py, d.py and 2 more"
    assert f"the folder {project} holds files edrm did not write ({listed})" in result.output
    assert sorted(p.relative_to(project).as_posix() for p in project.rglob("*")) == [
        "README.md", "a.py", "b.py", "c.py", "d.py", "e.py", "src", "src/f.py",
    ]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["project", "short.toml"]  # no lock left beside it


def test_an_empty_existing_folder_is_used(tmp_path, short):
    out = tmp_path / "empty"
    out.mkdir()
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    assert _manifest(out)["files"] == _files_present(out) and "metrics.json" in _files_present(out)


def test_a_second_writer_is_refused_at_once(tmp_path, short):
    out = tmp_path / "out"
    with OutputFolder(out, option="--out", command="test") as held:
        held.write_text("mine.txt", "held\n")
        started = time.monotonic()
        result = runner.invoke(app, ["run", str(short), "--out", str(out)])
        assert time.monotonic() - started < 30  # refused, not waiting for the lock
        _clean_exit(result, 2)
        assert f"--out: {str(out)!r} is in use: another edrm command is writing {out} now" in result.output
        assert (out / "mine.txt").read_text() == "held\n"  # the holder's work is untouched
        held.commit()
    # released: the next run goes ahead and replaces what the holder wrote
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    assert not (out / "mine.txt").exists() and (out / "metrics.json").is_file()


def test_output_folder_puts_each_file_in_place_and_lists_it_first(tmp_path):
    """Each file under its final name only when whole; the manifest lists it before it lands."""
    out = tmp_path / "out"
    with OutputFolder(out, option="--out", command="test", arguments={"a": 1}) as output:
        assert not out.exists()  # nothing is touched before the first file
        with output.writing("sub/data.csv") as path:
            path.write_text("partial")
            assert not (out / "sub" / "data.csv").exists()  # under a temporary name while it is written
            assert path.parent == out / "sub" and path.name.endswith("data.csv")
        assert (out / "sub" / "data.csv").read_text() == "partial"
        assert _manifest(out)["files"] == ["sub/data.csv"] and _manifest(out)["complete"] is False
        output.write_json("summary.json", {"x": 1.5})
        assert json.loads((out / "summary.json").read_text()) == {"x": 1.5}
        with output.staged("figures") as folder:
            (folder / "a.png").write_bytes(b"png")
            assert not (out / "figures").exists()
        assert output.commit() == ["figures/a.png", "sub/data.csv", "summary.json"]
    manifest = _manifest(out)
    assert manifest["complete"] is True and manifest["arguments"] == {"a": 1}
    assert manifest["files"] == _files_present(out) == ["figures/a.png", "sub/data.csv", "summary.json"]
    assert sorted(os.listdir(out)) == [MANIFEST_NAME, "figures", "sub", "summary.json"]  # no temporary left


def test_each_file_is_in_place_while_the_next_is_written(tmp_path, short, monkeypatch):
    """While the figures are drawn the new metrics.json, scenario.toml and timeseries.csv are in place, listed."""
    import edrm.plotting

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"]), 0)
    real = edrm.plotting.save_paper_figures
    seen = {}

    def observing(result, directory):
        seen["present"] = sorted(p.name for p in out.iterdir() if not p.name.startswith(".edrm-staging-"))
        seen["manifest"] = _manifest(out)
        seen["metrics"] = json.loads((out / "metrics.json").read_text())
        return real(result, directory)

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", observing)
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    # the earlier run's figures are gone before the new files are written; the new files are in place
    assert seen["present"] == [MANIFEST_NAME, "metrics.json", "scenario.toml", "timeseries.csv"]
    assert seen["manifest"]["complete"] is False and seen["manifest"]["arguments"]["no_corrective"] is False
    assert seen["manifest"]["files"] == ["metrics.json", "scenario.toml", "timeseries.csv"]
    assert seen["metrics"] == json.loads((out / "metrics.json").read_text())
    assert _manifest(out)["complete"] is True and len(_manifest(out)["files"]) == 6


def test_a_crash_while_writing_keeps_what_was_written(tmp_path, short, monkeypatch):
    import edrm.plotting

    out = tmp_path / "out"

    def broken(result, directory):
        (Path(directory) / "fig1_path.png").write_bytes(b"half")
        raise RuntimeError("injected while writing")

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", broken)
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    assert result.exit_code == 1 and isinstance(result.exception, RuntimeError)  # a bug is not hidden
    assert sorted(os.listdir(out)) == [MANIFEST_NAME, "metrics.json", "scenario.toml", "timeseries.csv"]
    assert _manifest(out)["complete"] is False and _manifest(out)["files"] == _files_present(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # its own temporaries removed


def _driver(out: Path, short: Path, hold: str) -> subprocess.Popen:
    """``edrm run short --out out`` in a fresh process that says "holding" and waits at ``hold``.

    ``hold``: "figures" (in save_paper_figures, the run's first three files in place) or "csv" (inside the
    write of timeseries.csv, half of it written under its temporary name).
    """
    code = (
        "import sys, time\n"
        "import numpy as np\n"
        "import edrm.plotting, edrm.simulation\n"
        "from edrm.cli._app import main\n"
        "def hold(*args, **kwargs):\n"
        "    print('holding', flush=True)\n"
        "    time.sleep(120)\n"
        "if sys.argv[3] == 'figures':\n"
        "    edrm.plotting.save_paper_figures = hold\n"
        "else:\n"
        "    def half(self, path):\n"
        "        with open(path, 'w') as handle:\n"
        "            handle.write('t_s,half\\n0.0,')\n"
        "            handle.flush()\n"
        "            hold()\n"
        "    edrm.simulation.SimulationResult.to_csv = half\n"
        "sys.argv = ['edrm', 'run', sys.argv[1], '--out', sys.argv[2]]\n"
        "main()\n"
    )
    env = {**os.environ, "MPLBACKEND": "Agg"}
    process = subprocess.Popen(
        [sys.executable, "-c", code, str(short), str(out), hold], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env,
    )  # fmt: skip
    seen = []
    for line in process.stdout:  # the run prints its progress before it holds
        seen.append(line)
        if line.strip() == "holding":
            return process
    process.kill()
    raise AssertionError(f"the run ended before it held: {seen} {process.communicate(timeout=60)}")


def test_a_killed_run_keeps_its_finished_files_and_the_next_run_reports_the_rest(tmp_path, short):
    out = tmp_path / "out"
    process = _driver(out, short, "figures")
    process.kill()  # SIGKILL: no cleanup runs
    process.communicate(timeout=60)
    simulated = edrm.simulate(edrm.load_scenario(short))
    assert json.loads((out / "metrics.json").read_text()) == simulated.metrics().as_dict()  # whole, under its name
    assert edrm.load_scenario(out / "scenario.toml") == edrm.load_scenario(short)
    assert (out / "timeseries.csv").read_text().count("\n") == 1 + simulated.t.size  # the header and every sample
    manifest = _manifest(out)
    assert manifest["complete"] is False and manifest["files"] == ["metrics.json", "scenario.toml", "timeseries.csv"]
    staging = [p for p in out.iterdir() if p.name.startswith(".edrm-staging-")]
    assert len(staging) == 1  # the figures' folder it was drawing into
    # the next run into the folder: it is edrm's own (the manifest lists every file), the leftover is reported
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(result, 0)
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("out.edrm-leftovers-")]
    assert len(aside) == 1 and (aside[0] / staging[0].name.lstrip(".")).is_dir()  # moved, not deleted
    assert f"{staging[0]} was left by an edrm command that was killed while writing {out}" in result.output
    assert f"moved to {aside[0] / staging[0].name.lstrip('.')}" in result.output
    assert _manifest(out)["complete"] is True and _manifest(out)["files"] == _files_present(out)


def test_a_half_written_file_of_a_killed_run_is_reported_and_kept(tmp_path, short):
    out = tmp_path / "out"
    process = _driver(out, short, "csv")
    process.kill()
    process.communicate(timeout=60)
    assert not (out / "timeseries.csv").exists()  # never under its final name while half-written
    half = [p for p in out.iterdir() if p.name.startswith(".edrm-part-")]
    assert len(half) == 1 and half[0].name.endswith("timeseries.csv")
    assert sorted(_manifest(out)["files"]) == ["metrics.json", "scenario.toml"]
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(result, 0)
    moved = next(tmp_path.glob("out.edrm-leftovers-*")) / half[0].name.lstrip(".")
    assert moved.read_text() == "t_s,half\n0.0,"  # kept as it was
    assert f"{half[0]} was left by an edrm command that was killed while writing {out} (a half-written file" in (
        result.output
    )
    assert [p.name for p in out.iterdir() if p.name.startswith(".edrm-")] == [MANIFEST_NAME]


def test_sigterm_stops_like_ctrl_c_and_keeps_the_finished_files(tmp_path, short):
    out = tmp_path / "out"
    process = _driver(out, short, "figures")
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert f"interrupted while writing {out}; written to {out}: metrics.json, scenario.toml, timeseries.csv" in (
        " ".join(stderr.split())
    )
    manifest = _manifest(out)
    assert manifest["complete"] is False and manifest["files"] == _files_present(out)
    assert manifest["files"] == ["metrics.json", "scenario.toml", "timeseries.csv"]
    assert sorted(os.listdir(out)) == [MANIFEST_NAME, *manifest["files"]]  # its own unfinished folder removed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # and its lock


def test_leftovers_of_the_old_scheme_are_reported_and_kept(tmp_path, short):
    out = tmp_path / "out"
    old = tmp_path / ".out.edrm-tmp-123-abcd"  # a killed run of an edrm that wrote whole folders beside out
    old.mkdir()
    (old / "metrics.json").write_text('{"rms_task_error_m": 1.0}\n')
    (old / "timeseries.csv").write_text("t_s\n0.0\n")
    aside_old = tmp_path / ".out.edrm-old-77-beef"
    aside_old.mkdir()
    (aside_old / "metrics.json").write_text("{}\n")
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(result, 0)
    text = " ".join(result.output.split())
    moved = next(tmp_path.glob("out.edrm-leftovers-*"))
    assert f"{old} was left by an edrm command that was killed while writing {out} (a folder of 2 files" in text
    assert "metrics.json, timeseries.csv" in text and f"moved to {moved / 'out.edrm-tmp-123-abcd'}" in text
    assert f"{aside_old} was left by" in text
    assert (moved / "out.edrm-tmp-123-abcd" / "metrics.json").read_text() == '{"rms_task_error_m": 1.0}\n'
    assert (moved / "out.edrm-old-77-beef" / "metrics.json").read_text() == "{}\n"
    assert not old.exists() and not aside_old.exists()
    # a later run finds nothing to report: the visible folder is the user's to look at
    again = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(again, 0)
    assert "was left by" not in again.output and moved.is_dir()


def _disk_full_after(monkeypatch, files: int) -> list[str]:
    """The file after the first ``files`` fails with ENOSPC, as on a full disk; returns the names put in place."""
    import edrm._output

    real = edrm._output._put_in_place
    landed: list[str] = []

    def put_in_place(temporary, final):
        if len(landed) >= files:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(temporary, final)
        landed.append(Path(final).name)

    monkeypatch.setattr(edrm._output, "_put_in_place", put_in_place)
    return landed


@pytest.mark.parametrize(
    "command",
    [
        ["run"],
        ["montecarlo", "--trials", "2", "--workers", "1"],
        ["compare", "--controllers", "proposed"],
        ["tune", "--trials", "2", "--budget", "4", "--popsize", "4", "--workers", "1"],
    ],
    ids=lambda command: command[0],
)
@pytest.mark.parametrize("files", [0, 2])
def test_a_full_disk_is_a_clear_error_saying_what_was_written(tmp_path, short, monkeypatch, command, files):
    out = tmp_path / "out"
    landed = _disk_full_after(monkeypatch, files)
    result = runner.invoke(app, [command[0], str(short), *command[1:], "--out", str(out)])
    _clean_exit(result, 1)
    text = " ".join(result.output.split())
    assert "error: cannot write " in text and "No space left on device" in text
    if files:
        assert f"written to {out}: {', '.join(landed)}" in text and '"complete": false' in text
    else:
        assert f"nothing was written to {out}" in text
    assert _manifest(out)["files"] == _files_present(out) == sorted(landed)
    assert _manifest(out)["complete"] is False
    assert not [p for p in out.rglob(".edrm-*") if p.name != MANIFEST_NAME]  # no temporary file left


def test_a_file_size_limit_while_writing_is_a_clear_error(tmp_path, short):
    """A real failed write: RLIMIT_FSIZE makes write() fail with EFBIG once timeseries.csv grows past 20 kB."""
    import resource

    out = tmp_path / "out"

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the kernel's signal would kill the process instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    code = "import sys\nfrom edrm.cli._app import main\nsys.argv = ['edrm', *sys.argv[1:]]\nmain()\n"
    process = subprocess.run(
        [sys.executable, "-c", code, "run", str(short), "--out", str(out)], capture_output=True, text=True,
        timeout=300, preexec_fn=limit, env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    assert process.returncode == 1, process.stderr
    assert "Traceback" not in process.stderr
    text = " ".join(process.stderr.split())
    assert f"error: cannot write {out / 'timeseries.csv'}: File too large" in text
    assert f"written to {out}: metrics.json, scenario.toml" in text
    assert sorted(os.listdir(out)) == [MANIFEST_NAME, "metrics.json", "scenario.toml"]
    assert _manifest(out)["complete"] is False


def test_a_full_disk_in_animate_is_a_clear_error(tmp_path, short, monkeypatch):
    run_dir = tmp_path / "run"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(run_dir)]), 0)
    _disk_full_after(monkeypatch, 0)
    result = runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "5"])
    _clean_exit(result, 1)
    text = " ".join(result.output.split())
    assert f"cannot write {run_dir / 'animation' / 'animation.gif'}: No space left on device" in text
    assert _manifest(run_dir)["complete"] is True  # the run's own files are untouched


def test_a_full_disk_in_bench_json_prints_the_numbers_and_says_so(tmp_path, monkeypatch):
    import edrm._output
    import edrm.benchmark

    monkeypatch.setattr(edrm.benchmark, "run_benchmark", lambda **kwargs: {"cpu_count": 2, "machine": "test"})

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(edrm._output, "open", full, raising=False)
    target = tmp_path / "bench.json"
    result = runner.invoke(app, ["bench", "--json", str(target)])
    _clean_exit(result, 1)
    assert f"cannot write {target}: No space left on device; {target} was not written" in " ".join(
        result.output.split()
    )
    assert "edrm bench: paper scenario" in result.output  # the numbers measured are still shown
    assert sorted(os.listdir(tmp_path)) == []  # no temporary file, no lock


def test_a_full_disk_in_sweep_is_a_clear_error(tmp_path, short, monkeypatch):
    import edrm.studies._sweep

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(edrm.studies._sweep.pq, "write_table", full)
    out = tmp_path / "sweep"
    arguments = ["sweep", str(short), "--vary", "controller.corrective=true,false", "--trials", "2", "--workers", "0"]
    result = runner.invoke(app, [*arguments, "--out", str(out)])
    _clean_exit(result, 1)
    text = " ".join(result.output.split())
    assert f"cannot write the sweep's files in {out}: No space left on device; 0 completed chunks" in text
    assert "run the same command again to resume" in text


@pytest.mark.parametrize("where", ["dot-in-a-project", "run-folder", "users-folder", "sweep-in-a-run-folder"])
def test_sweep_out_follows_the_rule_of_every_command(tmp_path, short, monkeypatch, where):
    import edrm.studies

    monkeypatch.setattr(edrm.studies, "sweep", lambda *a, **k: pytest.fail("work started on a refused --out"))
    folder = tmp_path / "folder"
    folder.mkdir()
    if where == "run-folder":  # what edrm run wrote: its manifest lists its files
        (folder / "metrics.json").write_text("{}\n")
        (folder / MANIFEST_NAME).write_text(json.dumps({"command": "edrm run", "files": ["metrics.json"]}))
        expected = f"{MANIFEST_NAME}, metrics.json"
    elif where == "sweep-in-a-run-folder":  # a sweep's files mixed with a user's
        (folder / "chunks").mkdir()
        (folder / "sweep.json").write_text("{}\n")
        (folder / "notes.txt").write_text("mine\n")
        expected = "notes.txt"
    else:
        (folder / "README.md").write_text("x\n")
        (folder / "src").mkdir()
        (folder / "src" / "a.py").write_text("x\n")
        expected = "README.md, src/a.py"
    value = "." if where == "dot-in-a-project" else str(folder)
    monkeypatch.chdir(folder)
    before = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
    result = runner.invoke(app, ["sweep", str(short), "--vary", "controller.corrective=true,false", "--out", value])
    _clean_exit(result, 2)
    assert f"--out: {value!r} is not allowed: the folder {folder} holds files that are not a sweep's ({expected})" in (
        " ".join(result.output.split())
    )
    assert sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")) == before


def test_foreign_files_reads_the_manifest(tmp_path):
    folder = tmp_path / "f"
    assert foreign_files(folder) == []  # absent
    (folder / "sub" / "deeper").mkdir(parents=True)
    assert foreign_files(folder) == []  # only empty folders
    (folder / "a.txt").write_text("a")
    (folder / "sub" / "b.txt").write_text("b")
    assert foreign_files(folder) == ["a.txt", "sub/b.txt"]  # no manifest: all foreign
    (folder / MANIFEST_NAME).write_text(json.dumps({"files": ["a.txt"]}))
    assert foreign_files(folder) == ["sub/b.txt"]
    (folder / MANIFEST_NAME).write_text(json.dumps({"files": ["a.txt", "sub/b.txt"]}))
    assert foreign_files(folder) == []
    (folder / MANIFEST_NAME).write_text("{not json")
    assert foreign_files(folder) == [MANIFEST_NAME, "a.txt", "sub/b.txt"]


def test_output_file_is_replaced_in_one_rename(tmp_path):
    target = tmp_path / "bench.json"
    target.write_text("old\n")
    with OutputFile(target, option="--json") as output:
        assert target.read_text() == "old\n"
        output.write_text('{"new": true}\n')
    assert target.read_text() == '{"new": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]
    with pytest.raises(ConfigError, match="is in use"):
        with OutputFile(target, option="--json"):
            with OutputFile(target, option="--json"):
                pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]


def test_output_folder_refuses_the_root():
    with pytest.raises(ConfigError, match="--out: '/' is not allowed; a folder below the file-system root is required"):
        OutputFolder("/", option="--out", command="test")


def test_the_folder_keeps_the_users_permissions(tmp_path, short):
    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # as mkdir makes it, not private like a tempfile


def test_a_file_added_during_the_run_is_kept_and_a_later_run_is_refused(tmp_path, short, monkeypatch):
    import edrm.plotting

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    real = edrm.plotting.save_paper_figures

    def user_meanwhile(result, directory):
        (out / "added.txt").write_text("mine\n")  # the user saves a file into the folder while edrm runs
        return real(result, directory)

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", user_meanwhile)
    result = runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"])
    _clean_exit(result, 0)
    assert f"{out} now also holds files edrm did not write (added.txt)" in " ".join(result.output.split())
    assert (out / "added.txt").read_text() == "mine\n"
    assert edrm.load_scenario(out / "scenario.toml").controller.corrective is False  # this run's results
    assert "added.txt" not in _manifest(out)["files"]
    monkeypatch.setattr(edrm.plotting, "save_paper_figures", real)
    refused = runner.invoke(app, ["run", str(short), "--out", str(out)])
    _clean_exit(refused, 2)
    assert (out / "added.txt").read_text() == "mine\n"


def test_sigterm_of_a_montecarlo_study_writes_the_finished_trials(tmp_path, short):
    """SIGTERM to the command (not to its workers, as Ctrl-C in a terminal would) stops the study as Ctrl-C does."""
    out = tmp_path / "mc"
    code = (
        "import sys\n"
        "import edrm.studies\n"
        "from edrm.cli._app import main\n"
        "real = edrm.studies.monte_carlo\n"
        "def study(*args, progress=None, **kwargs):\n"
        "    def report(done, total):\n"
        "        progress(done, total)\n"
        "        if done >= 4:\n"
        "            print('holding', flush=True)\n"
        "    return real(*args, progress=report, **kwargs)\n"
        "edrm.studies.monte_carlo = study\n"
        "sys.argv = ['edrm', 'montecarlo', sys.argv[1], '--trials', '100000', '--workers', '1', '--out', sys.argv[2]]\n"
        "main()\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", code, str(short), str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    try:
        for line in process.stdout:
            if line.strip() == "holding":
                break
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 4 <= summary["count"] < 100_000
    assert (out / "trials.csv").read_text().count("\n") == 1 + summary["count"]
    assert _manifest(out)["files"] == _files_present(out) == ["fig_mc_hist.png", "summary.json", "trials.csv"]
