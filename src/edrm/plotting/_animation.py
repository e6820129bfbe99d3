"""Animations of a run folder: the arm moving along its path, as an mp4 (ffmpeg) or a GIF (Pillow).

:func:`animate_run` reads what ``edrm run`` wrote (``timeseries.csv`` and ``scenario.toml``), rebuilds the arm from
the scenario and draws it at the logged joint positions. The figure is drawn on an Agg canvas of its own (no
pyplot, no backend switch): an animation renders the same with or without a display.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

from edrm.errors import AnimationError, ConfigError
from edrm.plotting._figures import _STYLE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from edrm.models import RigidArm

__all__ = [
    "ANIMATION_FOLDER",
    "DEFAULT_DPI",
    "DEFAULT_FPS",
    "DEFAULT_SPEED",
    "MAX_FRAMES",
    "animate_run",
    "ffmpeg_executable",
]

#: Frames per second of the clip: smooth motion, and the paper's 10 s run is 251 frames.
DEFAULT_FPS = 25.0
#: Simulated seconds per second of the clip (1: real time; the paper's run plays in 10 s).
DEFAULT_SPEED = 1.0
#: The most frames a clip may have: 4 h at 25 fps (drawing them takes longer than that).
MAX_FRAMES = 360_000
#: Resolution of the frames, dots per inch of the 6.4 x 6.4 in figure (100: 640 x 640 pixels).
DEFAULT_DPI = 100.0
#: The sub-folder of the run folder the animation is written into (with its own manifest).
ANIMATION_FOLDER = "animation"

_FIGURE_SIZE = (6.4, 6.4)  # in: at any whole dpi an even number of pixels when dpi is a multiple of 5 (h264)
_NEEDS = "edrm animate needs a folder written by edrm run"
_WORLD_AXES = ("x", "y", "z")
_PATH_STYLE: dict[str, Any] = dict(color="0.55", lw=1.0, label=r"path $V_d$")
_REFERENCE_STYLE: dict[str, Any] = dict(color="tab:blue", lw=1.2, ls="--", label=r"reference $h_d$")
_TRACE_STYLE: dict[str, Any] = dict(color="tab:red", lw=1.2, label=r"actual $h$ so far")
_ARM_STYLE: dict[str, Any] = dict(
    color="0.15", lw=3.0, marker="o", ms=6.0, mfc="white", mec="0.15", mew=1.5, label="arm", zorder=4
)
_BASE_STYLE: dict[str, Any] = dict(color="0.15", marker="s", ms=9.0, ls="none", zorder=5)


@dataclass(frozen=True)
class _Run:
    """What a run folder holds for an animation: the samples, and the scenario's name and arm."""

    name: str
    t: np.ndarray  # (K,), s
    q: np.ndarray  # (K, n), rad (or m)
    h: np.ndarray  # (K, 3): the task's position columns in world axes, m (a missing axis: NaN)
    hd: np.ndarray
    path: np.ndarray
    arm: RigidArm


def ffmpeg_executable() -> str | None:
    """The ffmpeg program an mp4 is encoded with: imageio-ffmpeg's, else ``ffmpeg`` on PATH; None without one."""
    imageio_ffmpeg: Any
    try:  # by name: the package ships no type information
        imageio_ffmpeg = importlib.import_module("imageio_ffmpeg")
    except ImportError:
        imageio_ffmpeg = None
    if imageio_ffmpeg is not None:
        with contextlib.suppress(RuntimeError, OSError):  # a platform it ships no binary for
            executable = imageio_ffmpeg.get_ffmpeg_exe()
            if executable and os.path.isfile(executable):
                return str(executable)
    return shutil.which("ffmpeg")


def animate_run(
    run_dir: str | os.PathLike[str],
    *,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    fmt: str | None = None,
    dpi: float = DEFAULT_DPI,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render a run folder's motion into ``run_dir/animation/animation.mp4`` (or ``animation.gif``).

    Each frame shows the arm (links as lines, joints as markers, the base as a square) at the frame's time, the
    path ``V_d`` (whole, thin), the reference ``h_d`` (dashed, whole), the trace of ``h`` up to that time, a clock
    and the scenario's name. The paper's planar arm is drawn in 2-D axes on equal scales; a URDF arm in 3-D axes
    on an equal box (a pose task by its position, a planar task in its plane at the tip's start). The limits are
    fixed for the whole clip: the extent of the arm over the frames and of the path and reference.

    Frame ``k`` shows the sample nearest ``t_0 + k speed / fps``, for every such time up to the last sample: a
    10 s run at 25 fps and speed 1 is 251 frames, a 10 s clip. A run that stopped early plays up to its last
    sample.

    The folder ``animation/`` is written whole or not at all, with its own manifest (as every edrm output
    folder): the run's own files stay as they were, and a later ``edrm run`` into the run folder may replace it.

    Parameters
    ----------
    run_dir : str or path-like
        A folder written by ``edrm run``: it must hold ``timeseries.csv`` (two samples or more) and
        ``scenario.toml``.
    fps : float
        Frames per second of the clip, finite and > 0.
    speed : float
        Simulated seconds per second of the clip (2: twice as fast as real time), finite and > 0.
    fmt : {None, "mp4", "gif"}
        ``"mp4"``: H.264 through ffmpeg (:func:`ffmpeg_executable`: imageio-ffmpeg's binary, else ``ffmpeg`` on
        PATH); ``"gif"``: Pillow (no encoder needed; larger files, 256 colours). None: mp4 where an ffmpeg
        exists, else gif.
    dpi : float
        Resolution of the 6.4 x 6.4 in frames, finite and > 0 (100: 640 x 640 pixels).
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame.

    Returns
    -------
    pathlib.Path
        The file written (absolute).

    Raises
    ------
    ConfigError
        If ``run_dir`` is missing or lacks ``timeseries.csv`` or ``scenario.toml``, the CSV cannot be read (or
        has fewer than two samples, or columns that do not fit the scenario's arm), ``fps``, ``speed`` or
        ``dpi`` is not a finite number > 0, the clip would have more than :data:`MAX_FRAMES` frames (or, for a
        GIF, frames that do not fit in half the memory available), ``fmt`` is none of the above, ``fmt="mp4"``
        without an ffmpeg, or
        ``run_dir/animation`` cannot be written (a folder holding files edrm did not write, say).
    AnimationError
        If ffmpeg cannot be started, fails or is killed while it encodes (the message holds what it said).
    """
    fps, speed, dpi = (_positive(name, value) for name, value in (("fps", fps), ("speed", speed), ("dpi", dpi)))
    if fmt not in (None, "mp4", "gif"):
        raise ConfigError(f"fmt: {fmt!r} is not allowed; 'mp4', 'gif' or None (mp4 where ffmpeg exists) is required")
    executable = None if fmt == "gif" else ffmpeg_executable()
    if fmt == "mp4" and executable is None:
        raise ConfigError(
            "fmt: 'mp4' needs ffmpeg, and there is none: install imageio-ffmpeg (pip install imageio-ffmpeg) or put "
            "ffmpeg on PATH; or choose fmt='gif'"
        )
    from edrm._output import OutputFolder

    folder = _run_folder(run_dir)
    extension = "gif" if executable is None else "mp4"
    arguments = {"run_dir": str(folder), "fps": fps, "speed": speed, "format": extension, "dpi": dpi}
    # entered first: a folder that cannot be written is refused before the work (as every edrm output is)
    with OutputFolder(folder / ANIMATION_FOLDER, option="RUN_DIR", command="edrm animate", arguments=arguments) as out:
        run = _read_run(folder)
        _check_clip_size(run.t, fps=fps, speed=speed, dpi=dpi, gif=executable is None)
        times = frame_times(run.t, fps=fps, speed=speed)
        samples = nearest_samples(run.t, times)
        target = out.path / f"animation.{extension}"
        with matplotlib.rc_context(_STYLE):
            _render(run, times, samples, target, fps=fps, speed=speed, dpi=dpi, ffmpeg=executable, progress=progress)
        out.commit()
    return out.target / f"animation.{extension}"


def frame_times(t: np.ndarray, *, fps: float, speed: float) -> np.ndarray:
    """The simulated time of each frame, s: ``t_0 + k speed / fps`` up to the last sample (a float tolerance on)."""
    step = speed / fps
    count = int(math.floor(float(t[-1] - t[0]) / step * (1.0 + 1e-12) + 1e-9)) + 1
    return float(t[0]) + step * np.arange(count)


def _check_clip_size(t: np.ndarray, *, fps: float, speed: float, dpi: float, gif: bool) -> None:
    """Refuse, before drawing, a clip longer than :data:`MAX_FRAMES` or a GIF whose frames would not fit in memory."""
    from edrm.simulation._options import available_memory_bytes

    frames = float(t[-1] - t[0]) * fps / speed  # as frame_times counts, in floats (it may overflow an int)
    count = math.floor(frames * (1.0 + 1e-12) + 1e-9) + 1 if math.isfinite(frames) else math.inf
    clip = f"{fps:g} frames per second at speed {speed:g} make {count:.4g} frames of {float(t[-1] - t[0]):g} s of run"
    if count > MAX_FRAMES:
        raise ConfigError(
            f"speed: {speed!r} is not allowed with fps {fps!r}: {clip}; at most {MAX_FRAMES} frames "
            f"({MAX_FRAMES / DEFAULT_FPS / 3600:g} h at {DEFAULT_FPS:g} fps) are allowed: raise speed or lower fps"
        )
    available = available_memory_bytes()
    frame_bytes = round(_FIGURE_SIZE[0] * dpi) * round(_FIGURE_SIZE[1] * dpi)  # a GIF frame: 1 byte a pixel
    if gif and available is not None and count * frame_bytes > available / 2:
        raise ConfigError(
            f"speed: {speed!r} is not allowed with fps {fps!r} and dpi {dpi!r} for a GIF: {clip}, held in memory "
            f"until the file is written ({count * frame_bytes / 2**30:.3g} GiB; at most half of the "
            f"{available / 2**30:.3g} GiB available); raise speed, lower fps or dpi, or write an mp4"
        )


def nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the sample nearest each of ``times`` in the increasing sample times ``t`` (ties: the earlier)."""
    after = np.clip(np.searchsorted(t, times), 1, t.size - 1)
    before = after - 1
    return np.where(times - t[before] <= t[after] - times, before, after)


def _positive(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number > 0.0):
        raise ConfigError(f"{name}: {value!r} is not allowed; a finite number > 0 is required")
    return number


def _run_folder(run_dir: str | os.PathLike[str]) -> Path:
    """The run folder, resolved; a missing one, a file, or one without the run's files is a ConfigError."""
    text = os.fspath(run_dir)
    if not text.strip():
        raise ConfigError(f"RUN_DIR: {text!r} is not allowed; {_NEEDS} (e.g. edrm animate out)")
    folder = Path(text).expanduser().resolve()
    if not folder.exists():
        raise ConfigError(f"RUN_DIR: {folder} does not exist; {_NEEDS}")
    if not folder.is_dir():
        raise ConfigError(f"RUN_DIR: {folder} is a file, not a folder; {_NEEDS}")
    for name in ("timeseries.csv", "scenario.toml"):
        if not (folder / name).is_file():
            raise ConfigError(f"RUN_DIR: {folder} has no {name}; {_NEEDS}")
    return folder


def _read_run(folder: Path) -> _Run:
    """The samples of ``folder/timeseries.csv`` and the arm of ``folder/scenario.toml``."""
    from edrm.config import load_scenario
    from edrm.config._build import build_scenario

    csv = folder / "timeseries.csv"
    header, table = _read_csv(csv)
    column = {name: index for index, name in enumerate(header)}
    unreadable = f"RUN_DIR: {csv} cannot be read"
    if header[:1] != ["t_s"]:
        raise ConfigError(f"{unreadable}: its first column is {header[:1]}, not t_s; {_NEEDS}")
    axes = [name[2:].rsplit("_", 1)[0] for name in header if name.startswith("h_")]
    joints = sum(1 for name in header if name.startswith("q") and name.endswith("_rad") and name[1:-4].isdigit())
    wanted = [
        f"{prefix}_{axis}_{'rad' if axis.startswith('r') else 'm'}" for prefix in ("h", "hd", "Vd") for axis in axes
    ]
    wanted += [f"q{j}_rad" for j in range(1, joints + 1)]
    missing = [name for name in wanted if name not in column]
    if not axes or not joints or missing:
        raise ConfigError(
            f"{unreadable}: its header lacks {', '.join(missing) or 'the task and joint columns'}; {_NEEDS}"
        )
    t = table[:, 0]
    if t.size < 2:
        raise ConfigError(f"RUN_DIR: {csv} has {t.size} sample(s); an animation needs two or more")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise ConfigError(f"{unreadable}: its times t_s do not increase; {_NEEDS}")

    scenario = load_scenario(folder / "scenario.toml")
    # the run was checked when it ran: no inverse kinematics along the path again
    arm = build_scenario(scenario, check_workspace=False).plant.arm
    if arm.n_joints != joints:
        raise ConfigError(
            f"RUN_DIR: {csv} has {joints} joint columns, but the arm of {folder / 'scenario.toml'} has "
            f"{arm.n_joints} joints; {_NEEDS} (its two files belong together)"
        )
    if not callable(getattr(arm, "skeleton", None)):
        raise ConfigError(f"RUN_DIR: the arm of {folder / 'scenario.toml'} ({type(arm).__name__}) has no skeleton()")

    def world(prefix: str) -> np.ndarray:
        """The position columns of ``prefix`` in world axes x, y, z (NaN for an axis the task has not)."""
        points = np.full((t.size, 3), np.nan)
        for axis in axes:
            if axis in _WORLD_AXES:
                points[:, _WORLD_AXES.index(axis)] = table[:, column[f"{prefix}_{axis}_m"]]
        return points

    q = table[:, [column[f"q{j}_rad"] for j in range(1, joints + 1)]]
    return _Run(scenario.name, t, q, world("h"), world("hd"), world("Vd"), arm)


def _read_csv(csv: Path) -> tuple[list[str], np.ndarray]:
    """Header and rows (K, columns) of a CSV of numbers; anything else is a ConfigError naming the file."""
    try:
        with open(csv, encoding="utf-8") as handle:
            header = handle.readline().strip().split(",")
            with warnings.catch_warnings():  # a file without rows: numpy warns, the sample count below says it
                warnings.simplefilter("ignore", UserWarning)
                table = np.loadtxt(handle, delimiter=",", ndmin=2, dtype=float)
    except (OSError, UnicodeDecodeError, ValueError) as error:
        text = str(error).strip()
        reason = getattr(error, "strerror", None) or (text.splitlines()[0] if text else type(error).__name__)
        raise ConfigError(f"RUN_DIR: {csv} cannot be read ({reason}); {_NEEDS}") from None
    if table.size and table.shape[1] != len(header):
        raise ConfigError(
            f"RUN_DIR: {csv} cannot be read: {table.shape[1]} values a row under a header of {len(header)}; {_NEEDS}"
        )
    return header, table.reshape(-1, len(header))


def _skeletons(run: _Run, samples: np.ndarray) -> np.ndarray:
    """The arm's skeleton at each frame's sample, shape (frames, k, 3), m."""
    arm: Any = run.arm
    return np.array([arm.skeleton(run.q[index]) for index in samples], dtype=float)


def _fill_plane(run: _Run, first_tip: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``h``, ``hd`` and ``path`` with an axis the task has not (a planar task) at the tip's first position."""
    filled = []
    for points in (run.h, run.hd, run.path):
        points = points.copy()
        for axis in range(3):
            if np.all(np.isnan(points[:, axis])):
                points[:, axis] = first_tip[axis]
        filled.append(points)
    return filled[0], filled[1], filled[2]


def _box(points: np.ndarray, dims: int) -> tuple[np.ndarray, float]:
    """Centre and half side of a square (cube) around the finite ``points`` (first ``dims`` columns), m."""
    finite = points[np.all(np.isfinite(points[:, :dims]), axis=1), :dims]
    if finite.size == 0:
        return np.zeros(dims), 1.0
    low, high = finite.min(axis=0), finite.max(axis=0)
    return 0.5 * (low + high), 0.5 * max(float(np.max(high - low)), 1e-3) * 1.1


def _render(
    run: _Run,
    times: np.ndarray,
    samples: np.ndarray,
    target: Path,
    *,
    fps: float,
    speed: float,
    dpi: float,
    ffmpeg: str | None,
    progress: Callable[[int, int], None] | None,
) -> None:
    """Draw the frames and encode them into ``target`` (mp4 through ``ffmpeg``, or a GIF when it is None)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    skeletons = _skeletons(run, samples)
    planar = _is_planar(run.arm)
    h, hd, path = _fill_plane(run, skeletons[0, -1]) if not planar else (run.h, run.hd, run.path)
    figure = Figure(figsize=_FIGURE_SIZE)
    FigureCanvasAgg(figure)
    dims = 2 if planar else 3
    centre, half = _box(np.concatenate([skeletons.reshape(-1, 3), path, hd]), dims)
    if planar:
        update = _planar_frame(figure, run, h, hd, path, skeletons, centre, half)
    else:
        update = _space_frame(figure, run, h, hd, path, skeletons, centre, half)
    figure.suptitle(run.name, fontsize=11, fontweight="bold")
    clock = figure.text(0.03, 0.95, "", fontsize=11, family="monospace", va="top")
    handles, labels = figure.axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    speed_note = "" if speed == 1.0 else f" ({speed:g}x)"
    with _writer(target, fps=fps, dpi=dpi, ffmpeg=ffmpeg, title=run.name).saving(figure, str(target), dpi) as writer:
        for frame, (time, index) in enumerate(zip(times, samples, strict=True)):
            clock.set_text(f"t = {time:.2f} s{speed_note}")
            update(frame, int(index))
            writer.grab_frame()
            if progress is not None:
                progress(frame + 1, times.size)


def _is_planar(arm: RigidArm) -> bool:
    from edrm.models import TwoLinkPlanarArm

    return isinstance(arm, TwoLinkPlanarArm)


def _planar_frame(
    figure: Figure,
    run: _Run,
    h: np.ndarray,
    hd: np.ndarray,
    path: np.ndarray,
    skeletons: np.ndarray,
    centre: np.ndarray,
    half: float,
) -> Callable[[int, int], None]:
    """The 2-D axes (x, y, equal scales) with the static curves; returns the per-frame update."""
    ax = figure.add_axes((0.13, 0.13, 0.8, 0.76))
    ax.plot(path[:, 0], path[:, 1], **_PATH_STYLE)
    ax.plot(hd[:, 0], hd[:, 1], **_REFERENCE_STYLE)
    (trace,) = ax.plot([], [], **_TRACE_STYLE)
    (arm,) = ax.plot([], [], **_ARM_STYLE)
    ax.plot([skeletons[0, 0, 0]], [skeletons[0, 0, 1]], **_BASE_STYLE)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")

    def update(frame: int, index: int) -> None:
        trace.set_data(h[: index + 1, 0], h[: index + 1, 1])
        arm.set_data(skeletons[frame, :, 0], skeletons[frame, :, 1])

    return update


def _space_frame(
    figure: Figure,
    run: _Run,
    h: np.ndarray,
    hd: np.ndarray,
    path: np.ndarray,
    skeletons: np.ndarray,
    centre: np.ndarray,
    half: float,
) -> Callable[[int, int], None]:
    """The 3-D axes (an equal box) with the static curves; returns the per-frame update."""
    ax: Any = figure.add_axes((0.02, 0.08, 0.96, 0.84), projection="3d")  # an Axes3D
    ax.plot(path[:, 0], path[:, 1], path[:, 2], **_PATH_STYLE)
    ax.plot(hd[:, 0], hd[:, 1], hd[:, 2], **_REFERENCE_STYLE)
    (trace,) = ax.plot([], [], [], **_TRACE_STYLE)
    (arm,) = ax.plot([], [], [], **_ARM_STYLE)
    base = skeletons[0, 0]
    ax.plot([base[0]], [base[1]], [base[2]], **_BASE_STYLE)
    for axis, (setter, name) in enumerate(zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), _WORLD_AXES, strict=True)):
        setter(centre[axis] - half, centre[axis] + half)
        getattr(ax, f"set_{name}label")(f"{name} (m)")
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.view_init(elev=25.0, azim=-60.0)

    def update(frame: int, index: int) -> None:
        trace.set_data_3d(h[: index + 1, 0], h[: index + 1, 1], h[: index + 1, 2])
        arm.set_data_3d(skeletons[frame, :, 0], skeletons[frame, :, 1], skeletons[frame, :, 2])

    return update


def _writer(target: Path, *, fps: float, dpi: float, ffmpeg: str | None, title: str) -> Any:
    """The movie writer: ffmpeg's H.264 for an mp4, else the GIF writer below."""
    if ffmpeg is None:
        return _GifWriter(fps=fps)
    return _Mp4Writer(ffmpeg, fps=fps, title=title)


class _Mp4Writer:
    """Pipes each frame's RGBA pixels into an ffmpeg child that encodes them as H.264.

    Not matplotlib's FFMpegWriter: the child runs in a session of its own, so a terminal's Ctrl-C reaches Python
    alone (which then kills the child: a half-encoded file is never finished), and a child that fails is an
    :class:`~edrm.errors.AnimationError` with ffmpeg's own message instead of a ``CalledProcessError``.
    """

    def __init__(self, executable: str, *, fps: float, title: str) -> None:
        self.executable, self.fps, self.title = executable, fps, title
        self._figure: Figure | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._log: Any = None

    @contextlib.contextmanager
    def saving(self, figure: Figure, outfile: str, dpi: float) -> Iterator[_Mp4Writer]:
        figure.set_dpi(dpi)
        canvas: Any = figure.canvas
        width, height = canvas.get_width_height(physical=True)
        rate = f"{self.fps:.12g}"  # ffmpeg reads a decimal frame rate as well as a fraction
        command = [
            self.executable, "-nostdin", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
            "-s", f"{width}x{height}", "-framerate", rate, "-i", "pipe:0",
            # H.264 in yuv420p (what every player reads) needs even sides: pad an odd one with a white line
            "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white", "-c:v", "h264", "-pix_fmt", "yuv420p",
            # line art on white stays sharp at crf 23 in a small file
            "-preset", "veryfast", "-crf", "23", "-metadata", f"title={self.title}", "-y", outfile,
        ]  # fmt: skip
        with tempfile.TemporaryFile() as log:
            self._figure, self._log = figure, log
            try:
                self._process = subprocess.Popen(
                    command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log, start_new_session=True
                )
            except OSError as error:
                raise AnimationError(f"ffmpeg ({self.executable}) could not be started: {error}") from None
            try:
                yield self
                with contextlib.suppress(BrokenPipeError):  # a child that died: its status below says how
                    self._process.stdin.close()  # type: ignore[union-attr]  # the end of the frames: ffmpeg finishes
                returncode = self._process.wait()
            except BaseException:  # Ctrl-C or a failed frame: the clip is not finished
                self._process.kill()
                self._process.wait()
                raise
            if returncode != 0:
                raise AnimationError(self._failure(returncode))

    def grab_frame(self) -> None:
        assert self._figure is not None and self._process is not None and self._process.stdin is not None
        canvas: Any = self._figure.canvas
        canvas.draw()
        try:
            self._process.stdin.write(canvas.buffer_rgba())
        except BrokenPipeError:  # ffmpeg has stopped reading: it failed or was killed
            raise AnimationError(self._failure(self._process.wait())) from None

    def _failure(self, returncode: int) -> str:
        self._log.seek(0)
        said = self._log.read().decode(errors="replace").strip().splitlines()[-5:]
        how = f"was killed by signal {-returncode}" if returncode < 0 else f"exited with status {returncode}"
        return f"ffmpeg ({self.executable}) {how} while encoding the mp4" + (f": {' / '.join(said)}" if said else "")


class _GifWriter:
    """A GIF writer that keeps each frame as 256 colours (1 byte a pixel, not 3) until it writes the file.

    matplotlib's PillowWriter holds every frame as RGB: 300 MB for the paper's 251 frames at 640 x 640.
    """

    def __init__(self, *, fps: float) -> None:
        self.fps = fps
        self._frames: list[Any] = []
        self._figure: Figure | None = None
        self._outfile = ""

    @contextlib.contextmanager
    def saving(self, figure: Figure, outfile: str, dpi: float) -> Iterator[_GifWriter]:
        self._figure, self._outfile, self._frames = figure, outfile, []
        figure.set_dpi(dpi)
        yield self
        self._finish()

    def grab_frame(self) -> None:
        from PIL import Image

        assert self._figure is not None
        canvas: Any = self._figure.canvas
        canvas.draw()
        width, height = canvas.get_width_height(physical=True)
        image = Image.frombuffer("RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        # an adaptive palette per frame (GIF allows one per frame), not dithered: line art on white has few colours
        palette = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        self._frames.append(palette)

    def _finish(self) -> None:
        if not self._frames:
            return
        first, *rest = self._frames
        # GIF counts in hundredths of a second; Pillow rounds the milliseconds given
        first.save(self._outfile, format="GIF", save_all=True, append_images=rest, duration=1000.0 / self.fps,
                   loop=0, optimize=False, disposal=1)  # fmt: skip
