"""``edrm animate`` and ``edrm run --animate``: the arms' skeletons, the mp4 and GIF writers, the output folder."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm._output import MANIFEST_NAME, foreign_files
from edrm.cli import app
from edrm.config._build import build_arm
from edrm.errors import ConfigError
from edrm.models import TwoLinkPlanarArm
from edrm.plotting import _animation, animate_run

runner = CliRunner()


def _scenario_file(folder: Path, preset: str, duration: float) -> Path:
    file = folder / f"{preset}.toml"
    file.write_text(edrm.scenarios.preset(preset).with_({"simulation.duration": duration}).to_toml(), encoding="utf-8")
    return file


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    """A 0.5 s paper run folder written by ``edrm run`` (copy it before changing it)."""
    folder = tmp_path_factory.mktemp("paper")
    result = runner.invoke(app, ["run", str(_scenario_file(folder, "paper", 0.5)), "--out", str(folder / "run")])
    assert result.exit_code == 0, result.output
    return folder / "run"


@pytest.fixture()
def run_dir(paper_run, tmp_path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(paper_run, target)
    return target


@pytest.fixture()
def no_encoder(monkeypatch, tmp_path):
    """Neither imageio-ffmpeg nor an ffmpeg on PATH: what a machine without either has."""
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # `import imageio_ffmpeg` raises ImportError
    empty = tmp_path / "empty-path"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    assert _animation.ffmpeg_executable() is None


def _files(folder: Path) -> dict[str, bytes]:
    return {path.relative_to(folder).as_posix(): path.read_bytes() for path in folder.rglob("*") if path.is_file()}


def _assert_mp4(path: Path, frames: int) -> None:
    data = path.read_bytes()
    assert path.suffix == ".mp4" and len(data) > 0
    assert data[4:8] == b"ftyp" and b"moov" in data and b"mdat" in data  # an ISO media file, complete
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == frames


def _gif_frames(path: Path) -> int:
    from PIL import Image

    with Image.open(path) as image:
        assert image.format == "GIF"
        return int(image.n_frames)


# -- skeletons ----------------------------------------------------------------------------------------------------


def test_two_link_skeleton_is_the_known_geometry():
    arm = TwoLinkPlanarArm()
    l1, l2 = arm.l1, arm.l2
    np.testing.assert_allclose(arm.skeleton(np.array([0.0, 0.0])), [[0, 0, 0], [l1, 0, 0], [l1 + l2, 0, 0]])
    np.testing.assert_allclose(
        arm.skeleton(np.array([math.pi / 2, -math.pi / 2])), [[0, 0, 0], [0, l1, 0], [l2, l1, 0]], atol=1e-15
    )
    rng = np.random.default_rng(1)
    for q in rng.uniform(-math.pi, math.pi, (20, 2)):
        points = arm.skeleton(q)
        assert points.shape == (3, 3)
        np.testing.assert_array_equal(points[-1, :2], arm.forward_kinematics(q))  # the same arithmetic
        assert np.all(points[:, 2] == 0.0)
        np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=0), axis=1), [l1, l2], rtol=1e-12)


@pytest.mark.parametrize("preset", ["ur5-position", "ur5", "z1-position"])
def test_urdf_skeleton_ends_at_the_tip_and_keeps_its_link_lengths(preset):
    arm = build_arm(edrm.scenarios.preset(preset))
    rng = np.random.default_rng(2)
    lengths = None
    for q in rng.uniform(-2.0, 2.0, (10, arm.n_joints)):
        points = arm.skeleton(q)
        assert points.shape == (arm.n_joints + 2, 3)
        np.testing.assert_array_equal(points[0], [0.0, 0.0, 0.0])
        np.testing.assert_allclose(points[-1], arm.forward_kinematics(q)[:3], atol=1e-15)
        segments = np.linalg.norm(np.diff(points, axis=0), axis=1)
        lengths = segments if lengths is None else lengths
        np.testing.assert_allclose(segments, lengths, atol=1e-12)  # rigid links: the same whatever q


def test_urdf_skeleton_of_the_paper_arm_is_the_two_link_one():
    urdf, planar = build_arm(edrm.scenarios.preset("paper-urdf")), TwoLinkPlanarArm()
    for q in np.random.default_rng(3).uniform(-math.pi, math.pi, (10, 2)):
        points = urdf.skeleton(q)
        np.testing.assert_allclose(points[1], [0.0, 0.0, 0.0], atol=1e-15)  # joint 1 sits at the world origin
        np.testing.assert_allclose(points[[0, 2, 3]], planar.skeleton(q), atol=1e-12)


def test_urdf_skeleton_follows_the_chain_whatever_the_order_of_q():
    arm = build_arm(edrm.scenarios.preset("ur5-position"))
    reordered = dataclasses.replace(arm, joints=tuple(reversed(arm.joint_names)))
    q = np.array([0.3, -1.0, 1.2])
    np.testing.assert_allclose(reordered.skeleton(q[::-1]), arm.skeleton(q), atol=1e-15)
    np.testing.assert_allclose(reordered.skeleton(q[::-1])[-1], reordered.forward_kinematics(q[::-1]), atol=1e-15)


# -- frames -------------------------------------------------------------------------------------------------------


def test_frames_take_the_nearest_sample_up_to_the_last():
    t = np.arange(501) * 1e-3  # 0.5 s at 1 kHz
    times = _animation.frame_times(t, fps=10.0, speed=1.0)
    np.testing.assert_allclose(times, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    np.testing.assert_array_equal(_animation.nearest_samples(t, times), [0, 100, 200, 300, 400, 500])
    assert _animation.frame_times(t, fps=25.0, speed=2.0).size == 7  # 0, 0.08, ..., 0.48
    uneven = np.array([0.0, 0.3, 1.0])
    np.testing.assert_array_equal(_animation.nearest_samples(uneven, np.array([0.0, 0.1, 0.2, 0.7, 0.9, 1.0])),
                                  [0, 0, 1, 2, 2, 2])  # fmt: skip


# -- the CLI: mp4, GIF, 3-D ---------------------------------------------------------------------------------------


def test_animate_writes_an_mp4_with_imageio_ffmpeg(run_dir):
    before = _files(run_dir)
    result = runner.invoke(app, ["animate", str(run_dir), "--fps", "10"])
    assert result.exit_code == 0, result.output
    assert "wrote animation/animation.mp4 to" in result.output
    _assert_mp4(run_dir / "animation" / "animation.mp4", frames=6)  # t = 0, 0.1, ..., 0.5 s
    # the run's own files and manifest are as they were; animation/ has a manifest of its own
    after = _files(run_dir)
    assert {name: data for name, data in after.items() if not name.startswith("animation/")} == before
    assert sorted(os.listdir(run_dir / "animation")) == [MANIFEST_NAME, "animation.mp4"]
    manifest = json.loads((run_dir / "animation" / MANIFEST_NAME).read_text())
    assert manifest["command"] == "edrm animate" and manifest["files"] == ["animation.mp4"]
    assert manifest["arguments"]["fps"] == 10.0 and manifest["arguments"]["format"] == "mp4"
    assert foreign_files(run_dir) == []
    assert not [name for name in os.listdir(run_dir) if ".edrm-" in name and name != MANIFEST_NAME]  # no leftovers


def test_without_an_encoder_animate_writes_a_gif(run_dir, no_encoder):
    result = runner.invoke(app, ["animate", str(run_dir), "--fps", "20"])
    assert result.exit_code == 0, result.output
    assert "wrote animation/animation.gif to" in result.output
    assert _gif_frames(run_dir / "animation" / "animation.gif") == 11  # 0.5 s at 20 frames per second
    assert not (run_dir / "animation" / "animation.mp4").exists()


def test_an_ffmpeg_on_path_writes_the_mp4_without_imageio_ffmpeg(run_dir, monkeypatch, tmp_path):
    import imageio_ffmpeg

    binary = tmp_path / "bin"
    binary.mkdir()
    (binary / "ffmpeg").symlink_to(imageio_ffmpeg.get_ffmpeg_exe())
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    monkeypatch.setenv("PATH", str(binary))
    assert _animation.ffmpeg_executable() == str(binary / "ffmpeg")
    written = animate_run(run_dir, fps=10.0, speed=0.5)
    assert written == run_dir.resolve() / "animation" / "animation.mp4"
    monkeypatch.undo()  # imageio-ffmpeg back, to count the frames
    _assert_mp4(written, frames=11)  # 0.5 s at half speed: a 1 s clip


def test_gif_flag_forces_a_gif_and_a_second_animation_replaces_the_first(run_dir):
    assert runner.invoke(app, ["animate", str(run_dir), "--fps", "10"]).exit_code == 0
    result = runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "10", "--speed", "2"])
    assert result.exit_code == 0, result.output
    assert sorted(os.listdir(run_dir / "animation")) == [MANIFEST_NAME, "animation.gif"]
    assert _gif_frames(run_dir / "animation" / "animation.gif") == 3  # t = 0, 0.2, 0.4 s


def test_progress_is_reported_per_frame(run_dir):
    calls: list[tuple[int, int]] = []
    animate_run(run_dir, fps=10.0, fmt="gif", progress=lambda done, total: calls.append((done, total)))
    assert calls == [(done, 6) for done in range(1, 7)]


def test_run_animate_draws_a_urdf_arm_in_3d(tmp_path, monkeypatch):
    figures = []
    real = _animation._space_frame

    def spy(figure, *args, **kwargs):
        figures.append(figure)
        return real(figure, *args, **kwargs)

    monkeypatch.setattr(_animation, "_space_frame", spy)
    out = tmp_path / "ur5"
    result = runner.invoke(
        app, ["run", str(_scenario_file(tmp_path, "ur5-position", 0.2)), "-o", str(out), "--animate"]
    )
    assert result.exit_code == 0, result.output
    assert "wrote animation/animation.mp4 to" in result.output
    _assert_mp4(out / "animation" / "animation.mp4", frames=6)  # 0.2 s at 25 frames per second
    (axes,) = figures[0].axes
    assert axes.name == "3d"
    low, high = np.array([axes.get_xlim(), axes.get_ylim(), axes.get_zlim()]).T
    np.testing.assert_allclose(high - low, (high - low)[0])  # an equal box
    assert foreign_files(out) == []


def test_a_planar_task_of_a_urdf_arm_is_drawn_in_its_plane(tmp_path):
    out = tmp_path / "paper-urdf"
    result = runner.invoke(app, ["run", str(_scenario_file(tmp_path, "paper-urdf", 0.2)), "-o", str(out)])
    assert result.exit_code == 0, result.output
    written = animate_run(out, fps=10.0, fmt="gif")
    assert _gif_frames(written) == 3


def test_run_animate_after_a_run_that_stopped_early(tmp_path):
    # as in tests/test_cli.py: a set point at full reach makes the run stop (runaway speed) after 26 ms
    scenario = tmp_path / "runaway.toml"
    scenario.write_text(
        '[path]\nkind = "point"\ntarget = [1.0809, 0.0]\n[initial]\nq = [0.0, 0.6]\n[simulation]\nduration = 2.0\n'
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario), "-o", str(out), "--animate"])
    assert result.exit_code == 1, result.output
    assert "wrote animation/animation.mp4 to" in result.output
    assert (out / "animation" / "animation.mp4").stat().st_size > 0
    assert foreign_files(out) == []


# -- the run folder stays edrm's ----------------------------------------------------------------------------------


def test_a_run_replaces_a_run_folder_that_carries_an_animation(run_dir, tmp_path):
    assert runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "4"]).exit_code == 0
    result = runner.invoke(app, ["run", str(_scenario_file(tmp_path, "paper", 0.3)), "-o", str(run_dir)])
    assert result.exit_code == 0, result.output
    assert not (run_dir / "animation").exists()  # the old run's animation went with it
    assert json.loads((run_dir / "metrics.json").read_text())["final_time_s"] == pytest.approx(0.3)


def test_a_users_file_in_animation_keeps_the_folder(run_dir, tmp_path):
    assert runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "4"]).exit_code == 0
    (run_dir / "animation" / "notes.txt").write_text("mine")
    assert foreign_files(run_dir) == ["animation/notes.txt"]
    result = runner.invoke(app, ["run", str(_scenario_file(tmp_path, "paper", 0.3)), "-o", str(run_dir)])
    assert result.exit_code == 2 and "animation/notes.txt" in result.output
    result = runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "4"])
    assert result.exit_code == 2 and "notes.txt" in result.output and "Traceback" not in result.output
    assert (run_dir / "animation" / "notes.txt").read_text() == "mine"


def test_foreign_files_counts_a_sub_folder_with_its_own_manifest_as_edrms(tmp_path):
    folder = tmp_path / "f"
    (folder / "sub").mkdir(parents=True)
    (folder / "a.txt").write_text("a")
    (folder / MANIFEST_NAME).write_text(json.dumps({"files": ["a.txt"]}))
    (folder / "sub" / "b.txt").write_text("b")
    (folder / "sub" / "c.txt").write_text("c")
    assert foreign_files(folder) == ["sub/b.txt", "sub/c.txt"]  # no manifest in sub/
    (folder / "sub" / MANIFEST_NAME).write_text(json.dumps({"files": ["b.txt"]}))
    assert foreign_files(folder) == ["sub/c.txt"]
    (folder / "sub" / MANIFEST_NAME).write_text(json.dumps({"files": ["b.txt", "c.txt", "../a.txt"]}))
    assert foreign_files(folder) == []
    (folder / "sub" / MANIFEST_NAME).write_text("{not json")
    assert foreign_files(folder) == [f"sub/{MANIFEST_NAME}", "sub/b.txt", "sub/c.txt"]
    # a sub-folder's manifest vouches for its own files only
    (folder / "sub" / MANIFEST_NAME).write_text(json.dumps({"files": ["b.txt", "c.txt"]}))
    (folder / "x.txt").write_text("x")
    (folder / "sub" / "deeper").mkdir()
    (folder / "sub" / "deeper" / "d.txt").write_text("d")
    assert foreign_files(folder) == ["x.txt", "sub/deeper/d.txt"]  # in the order os.walk finds them


# -- errors -------------------------------------------------------------------------------------------------------


def _refused(arguments: list[str], *needles: str) -> str:
    result = runner.invoke(app, ["animate", *arguments])
    assert result.exit_code == 2, result.output
    assert "error:" in result.output and "Traceback" not in result.output
    assert isinstance(result.exception, SystemExit)
    text = " ".join(result.output.split())  # rich wraps long lines
    for needle in needles:
        assert needle in text, (needle, text)
    return text


def test_a_folder_without_timeseries_is_refused(run_dir):
    (run_dir / "timeseries.csv").unlink()
    _refused([str(run_dir)], f"RUN_DIR: {run_dir.resolve()} has no timeseries.csv", "written by edrm run")
    assert not (run_dir / "animation").exists()


def test_a_folder_without_scenario_is_refused(run_dir):
    (run_dir / "scenario.toml").unlink()
    _refused([str(run_dir)], "has no scenario.toml", "written by edrm run")


def test_a_missing_folder_is_refused(tmp_path):
    _refused([str(tmp_path / "nowhere")], f"RUN_DIR: {tmp_path / 'nowhere'} does not exist")
    (tmp_path / "file").write_text("x")
    _refused([str(tmp_path / "file")], "is a file, not a folder")


@pytest.mark.parametrize(
    "text",
    ["t_s,h_x_m\nnot,numbers\n", "", "\xff\xfe", "t_s,h_x_m,h_y_m,hd_x_m,hd_y_m,Vd_x_m,Vd_y_m\n0,1,2,3,4,5,6\n"],
    ids=["not-numbers", "empty", "not-utf8", "no-joint-columns"],
)
def test_an_unreadable_timeseries_is_refused(run_dir, text):
    (run_dir / "timeseries.csv").write_bytes(text.encode("latin-1"))
    _refused([str(run_dir)], "timeseries.csv", "cannot be read")


def test_a_timeseries_of_one_sample_is_refused(run_dir):
    lines = (run_dir / "timeseries.csv").read_text().splitlines()
    (run_dir / "timeseries.csv").write_text("\n".join(lines[:2]) + "\n")
    _refused([str(run_dir)], "has 1 sample(s); an animation needs two or more")


@pytest.mark.parametrize("option", ["--fps", "--speed"])
@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_bad_rates_are_refused(run_dir, option, value):
    _refused([str(run_dir), option, value], f"{option[2:]}: ", "a finite number > 0 is required")


@pytest.mark.parametrize("speed", ["1e-300", "1e-12", "1e-6"])
def test_a_clip_of_too_many_frames_is_refused_before_drawing(run_dir, speed):
    text = _refused([str(run_dir), "--speed", speed], f"speed: {float(speed)!r} is not allowed with fps 25.0")
    assert f"at most {_animation.MAX_FRAMES} frames" in text and "raise speed or lower fps" in text
    assert not (run_dir / "animation").exists()


def test_a_gif_whose_frames_do_not_fit_in_memory_is_refused(run_dir, monkeypatch):
    import edrm.simulation._options as options

    # 0.5 s at 25 fps: 13 frames of 640 x 640 bytes, 5.3 MB, more than half of 10 MB
    monkeypatch.setattr(options, "available_memory_bytes", lambda: 10_000_000)
    text = _refused([str(run_dir), "--gif"], "for a GIF: 25 frames per second at speed 1 make 13 frames")
    assert "at most half of the" in text and "or write an mp4" in text
    monkeypatch.setattr(options, "available_memory_bytes", lambda: 20_000_000)
    assert runner.invoke(app, ["animate", str(run_dir), "--gif"]).exit_code == 0


def test_bad_api_arguments_are_config_errors(run_dir, no_encoder):
    with pytest.raises(ConfigError, match="fmt: 'webm' is not allowed"):
        animate_run(run_dir, fmt="webm")
    with pytest.raises(ConfigError, match="fmt: 'mp4' needs ffmpeg"):
        animate_run(run_dir, fmt="mp4")
    with pytest.raises(ConfigError, match="dpi: 0 is not allowed"):
        animate_run(run_dir, dpi=0)


def test_ctrl_c_while_rendering_leaves_no_animation(run_dir, monkeypatch):
    import edrm.plotting

    real = edrm.plotting.animate_run

    def interrupted(*args, progress=None, **kwargs):
        def stop(done, total):
            if done >= 2:
                raise KeyboardInterrupt

        return real(*args, progress=stop, **kwargs)

    monkeypatch.setattr(edrm.plotting, "animate_run", interrupted)
    result = runner.invoke(app, ["animate", str(run_dir), "--gif", "--fps", "10"])
    assert result.exit_code == 130, result.output
    assert "interrupted" in result.output
    assert not (run_dir / "animation").exists()
    assert not [name for name in os.listdir(run_dir) if ".edrm-" in name and name != MANIFEST_NAME]


# -- Ctrl-C and a failing encoder, in a real process ------------------------------------------------------------


def _edrm(*arguments: str) -> subprocess.Popen[str]:
    """``edrm ARGUMENTS`` as a terminal's foreground job: a process group of its own, SIGINT not ignored."""
    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]
    return subprocess.Popen(
        [*launcher, *arguments], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # a test run started in the background by a non-interactive shell inherits SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip


def _encoding_ffmpeg(process: subprocess.Popen[str]) -> int:
    """The pid of the ffmpeg child once it has been encoding for a while (the clip is far from finished)."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        for pid in Path(f"/proc/{process.pid}/task/{process.pid}/children").read_text().split():
            with contextlib.suppress(OSError):
                # the encoder, reading raw frames (not imageio-ffmpeg's check that runs ffmpeg -version)
                if b"rawvideo" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    time.sleep(1.5)  # some frames encoded
                    assert process.poll() is None, "the animation finished before it could be stopped"
                    return int(pid)
        time.sleep(0.05)
    raise AssertionError(f"no ffmpeg started: {process.communicate()}")


def _ended(pid: int) -> bool:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                return True
        except OSError:
            return True
        time.sleep(0.05)
    return False


def _stopped(process: subprocess.Popen[str], signalled: Callable[[], None]) -> str:
    try:
        signalled()
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return stdout + stderr


def _no_animation(run_dir: Path) -> None:
    assert not (run_dir / "animation").exists()
    assert not [name for name in os.listdir(run_dir) if ".edrm-" in name and name != MANIFEST_NAME]  # no partial file


needs_proc = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads child processes from /proc")


@needs_proc
def test_a_real_ctrl_c_while_ffmpeg_encodes_exits_130_and_writes_nothing(run_dir):
    # 0.5 s at speed 0.01: a 50 s clip of 1250 frames, far from done when Ctrl-C comes
    process = _edrm("animate", str(run_dir), "--speed", "0.01")
    ffmpeg = _encoding_ffmpeg(process)
    output = _stopped(process, lambda: os.killpg(process.pid, signal.SIGINT))  # the whole group, as a terminal
    assert process.returncode == 130, output
    assert "interrupted: no animation written" in output
    assert "Traceback" not in output and "CalledProcessError" not in output
    assert _ended(ffmpeg), "ffmpeg was left running"
    _no_animation(run_dir)


@needs_proc
def test_a_ctrl_c_that_reaches_ffmpeg_too_exits_130_and_writes_nothing(run_dir):
    # ffmpeg runs in a session of its own; a terminal that signalled it anyway must change nothing
    process = _edrm("animate", str(run_dir), "--speed", "0.01")
    ffmpeg = _encoding_ffmpeg(process)

    def both() -> None:
        os.killpg(process.pid, signal.SIGINT)
        with contextlib.suppress(ProcessLookupError):
            os.kill(ffmpeg, signal.SIGINT)

    output = _stopped(process, both)
    assert process.returncode == 130, output
    assert "interrupted: no animation written" in output and "Traceback" not in output
    assert _ended(ffmpeg), "ffmpeg was left running"
    _no_animation(run_dir)


@needs_proc
def test_an_ffmpeg_that_dies_mid_encode_is_a_failed_run_with_its_reason(run_dir):
    process = _edrm("animate", str(run_dir), "--speed", "0.01")
    ffmpeg = _encoding_ffmpeg(process)
    output = _stopped(process, lambda: os.kill(ffmpeg, signal.SIGKILL))
    assert process.returncode == 1, output
    assert "error: ffmpeg" in output and "killed by signal 9 while encoding the mp4" in output
    assert "Traceback" not in output
    _no_animation(run_dir)
