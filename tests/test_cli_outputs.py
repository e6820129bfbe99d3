"""Output locations: checked before any work, written whole, never over a user's files, one writer at a time."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import edrm
from edrm.cli import app
from edrm.cli._output import MANIFEST_NAME, OutputFile, OutputFolder, foreign_files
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


def test_a_rerun_replaces_the_folder_edrm_wrote(tmp_path, short):
    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    first = json.loads((out / MANIFEST_NAME).read_text())
    assert first["files"] == [
        "fig1_path.png", "fig2_task_error.png", "fig3_voltages.png", "metrics.json", "scenario.toml", "timeseries.csv",
    ]  # fmt: skip
    assert set(first) == {"command", "arguments", "edrm_version", "written_utc", "files"}
    # a file an earlier edrm run wrote (listed in the manifest) that this run does not write
    (out / "stale.csv").write_text("old\n")
    first["files"].append("stale.csv")
    (out / MANIFEST_NAME).write_text(json.dumps(first))
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"]), 0)
    assert not (out / "stale.csv").exists()
    assert json.loads((out / MANIFEST_NAME).read_text())["arguments"]["no_corrective"] is True
    assert edrm.load_scenario(out / "scenario.toml").controller.corrective is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # no temporary folder or lock left


def test_montecarlo_rerun_without_ablation_leaves_no_ablation_file(tmp_path, short):
    out = tmp_path / "mc"
    arguments = ["montecarlo", str(short), "--trials", "3", "--workers", "1", "--out", str(out)]
    _clean_exit(runner.invoke(app, [*arguments, "--compare-ablation"]), 0)
    assert (out / "trials_ablation.csv").is_file()
    assert "ablation" in json.loads((out / "summary.json").read_text())
    _clean_exit(runner.invoke(app, arguments), 0)
    assert not (out / "trials_ablation.csv").exists()
    assert "ablation" not in json.loads((out / "summary.json").read_text())
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    # the worst trial's folder was written inside the same temporary folder and is listed with it
    assert "worst_trial/trial.json" in manifest["files"]
    assert sorted(manifest["files"]) == sorted(
        p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST_NAME
    )


def test_compare_rerun_without_trials_leaves_no_monte_carlo_files(tmp_path, short):
    out = tmp_path / "cmp"
    arguments = ["compare", str(short), "--controllers", "proposed", "--out", str(out)]
    _clean_exit(runner.invoke(app, [*arguments, "--trials", "2", "--workers", "1"]), 0)
    assert (out / "fig_compare_mc.png").is_file() and (out / "comparison_mc.csv").is_file()
    _clean_exit(runner.invoke(app, [*arguments, "--trials", "0"]), 0)
    assert not (out / "fig_compare_mc.png").exists()
    assert not (out / "comparison_mc.csv").exists()
    assert (out / "comparison.csv").is_file()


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
    assert (out / "metrics.json").is_file() and (out / MANIFEST_NAME).is_file()


def test_a_second_writer_is_refused_at_once(tmp_path, short):
    out = tmp_path / "out"
    with OutputFolder(out, option="--out", command="test") as held:
        started = time.monotonic()
        result = runner.invoke(app, ["run", str(short), "--out", str(out)])
        assert time.monotonic() - started < 30  # refused, not waiting for the lock
        _clean_exit(result, 2)
        assert f"--out: {str(out)!r} is in use: another edrm command is writing {out} now" in result.output
        assert held.path.is_dir()  # the holder's work is untouched
        held.commit()
    # released: the next run goes ahead and replaces what the holder wrote (an empty edrm folder)
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    assert (out / "metrics.json").is_file()


def test_a_killed_writer_does_not_block_the_next_run(tmp_path, short):
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", (
            "import sys, time\n"
            "from edrm.cli._output import OutputFolder\n"
            "with OutputFolder(sys.argv[1], option='--out', command='test') as output:\n"
            "    (output.path / 'half.csv').write_text('half')\n"
            "    print('holding', flush=True)\n"
            "    time.sleep(600)\n"
        ), str(out)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "holding"
        blocked = runner.invoke(app, ["run", str(short), "--out", str(out)])
        _clean_exit(blocked, 2)
        assert "is in use" in blocked.output
    finally:
        holder.kill()  # SIGKILL: no cleanup runs in the holder
        holder.wait(timeout=30)
    leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".out."))
    assert len(leftovers) == 2  # its lock file and its half-written temporary folder
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]  # both cleaned up
    assert not (out / "half.csv").exists()


def test_a_reader_never_sees_a_half_written_folder(tmp_path, short, monkeypatch):
    """While the files are being written the target holds the previous complete set; then the new one."""
    import edrm.plotting

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    previous = {p.name: p.read_bytes() for p in out.iterdir()}
    real = edrm.plotting.save_paper_figures
    seen = {}

    def observing(result, directory):
        seen["directory"] = Path(directory)
        seen["target"] = {p.name: p.read_bytes() for p in out.iterdir()}
        return real(result, directory)

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", observing)
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"]), 0)
    assert seen["target"] == previous  # mid-write, the target is the old complete set
    assert seen["directory"].parent == out.parent and seen["directory"] != out  # written beside it, then renamed
    assert json.loads((out / MANIFEST_NAME).read_text())["arguments"]["no_corrective"] is True


def test_a_crash_while_writing_keeps_the_previous_results(tmp_path, short, monkeypatch):
    import edrm.plotting

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    previous = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(result, directory):
        raise RuntimeError("injected while writing")

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", broken)
    result = runner.invoke(app, ["run", str(short), "--out", str(out)])
    assert result.exit_code == 1 and isinstance(result.exception, RuntimeError)  # a bug is not hidden
    assert {p.name: p.read_bytes() for p in out.iterdir()} == previous
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]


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


def test_a_file_added_during_the_run_is_kept_and_so_are_the_results(tmp_path, short, monkeypatch):
    import edrm.plotting

    out = tmp_path / "out"
    _clean_exit(runner.invoke(app, ["run", str(short), "--out", str(out)]), 0)
    real = edrm.plotting.save_paper_figures

    def user_meanwhile(result, directory):
        (out / "added.txt").write_text("mine\n")  # the user saves a file into the folder while edrm runs
        return real(result, directory)

    monkeypatch.setattr(edrm.plotting, "save_paper_figures", user_meanwhile)
    result = runner.invoke(app, ["run", str(short), "--out", str(out), "--no-corrective"])
    _clean_exit(result, 2)
    assert f"the folder {out} holds files edrm did not write (added.txt)" in result.output
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.edrm-results-")]
    assert len(kept) == 1 and f"this run's results are in {kept[0]}" in result.output
    assert json.loads((kept[0] / MANIFEST_NAME).read_text())["arguments"]["no_corrective"] is True
    assert (out / "added.txt").read_text() == "mine\n"
    assert edrm.load_scenario(out / "scenario.toml").controller.corrective is True  # the earlier results
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out", "short.toml", kept[0].name])
