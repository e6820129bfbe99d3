"""The ``edrm`` command: a thin layer that parses, loads scenarios and calls the public API.

Every command that writes a folder (or ``bench --json`` its file) goes through :mod:`edrm._output`:
the location is checked and locked before any work, each file is put in place as soon as it is whole (the
manifest says whether the set is complete), and only a folder edrm wrote itself is ever replaced. Exit codes:
0 done, 1 a simulation stopped early (its partial results are written) or a file could not be written (a full
disk: the message says what was written), 2 bad input or a bad output location, 130 interrupted (Ctrl-C or
SIGTERM; what was finished is written).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from typer.core import TyperCommand, TyperGroup

from edrm._output import MANIFEST_NAME, OutputFile, OutputFolder, OutputWriteError

if TYPE_CHECKING:
    from rich.progress import TaskID

    from edrm.config import Scenario
    from edrm.errors import SimulationError
    from edrm.simulation import SimulationResult
    from edrm.studies import MonteCarloResult

#: Exit code of a command stopped by Ctrl-C or SIGTERM (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130
#: Exit code of a command whose files could not be written (a full disk, a quota, a file-size limit).
EXIT_WRITE_FAILED = 1


def _without_flag_types(params: list) -> list:
    # typer's rich help prints a value type beside every flag (``--no-corrective <bool>``, even ``--help``),
    # as if the flag took a value; an empty metavar prints nothing there and changes nothing else.
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
        elif getattr(param, "param_type_name", "") == "argument" and param.metavar is not None:
            # an argument with a metavar (SCENARIO) says what it is; typer would add ``<str>`` after it
            param.display_type_rich = lambda ctx: None
    return params


@contextlib.contextmanager
def _sigterm_as_ctrl_c() -> Any:
    """While a command runs, SIGTERM does what Ctrl-C does: the SIGINT handler of the moment runs.

    Usually that raises KeyboardInterrupt: the command stops cleanly and keeps what it finished, instead of
    dying mid-write.
    """
    import signal

    def terminate(signum: int, frame: Any) -> None:
        handler = signal.getsignal(signal.SIGINT)
        if not callable(handler):  # Ctrl-C ignored or left to the system: SIGTERM still stops the command
            raise KeyboardInterrupt
        handler(signal.SIGINT, frame)

    try:
        previous = signal.signal(signal.SIGTERM, terminate)
    except ValueError:  # not the main thread (an embedding application): signals stay as they are
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _Command(TyperCommand):
    """A command whose help shows no value type for flags; SIGTERM is Ctrl-C, a failed write a clear error."""

    def get_params(self, ctx: Any) -> list:
        return _without_flag_types(super().get_params(ctx))

    def invoke(self, ctx: Any) -> Any:
        with _sigterm_as_ctrl_c():
            try:
                return super().invoke(ctx)
            except OutputWriteError as error:  # raised by the output's writing methods: what was written, what not
                raise _fail(error, EXIT_WRITE_FAILED) from None
            except KeyboardInterrupt as interrupt:  # not caught by the command (e.g. while drawing figures)
                _say(str(interrupt) or "interrupted", stderr=True)
                raise typer.Exit(EXIT_INTERRUPTED) from None


class _Group(TyperGroup):
    """A command group whose help shows no value type for flags."""

    def get_params(self, ctx: Any) -> list:
        return _without_flag_types(super().get_params(ctx))


app = typer.Typer(
    name="edrm",
    help="Simulate and analyse robust task-space control of electrically driven robot manipulators.",
    no_args_is_help=True,
    add_completion=False,
    cls=_Group,
)
scenario_app = typer.Typer(
    help="Inspect scenario presets; write a starter scenario for a robot.", no_args_is_help=True, cls=_Group
)
app.add_typer(scenario_app, name="scenario")

# Piped output (files, CI logs) gets a fixed, wide layout instead of rich's 80-column default.
console = Console() if sys.stdout.isatty() else Console(width=120)
error_console = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=120)

ScenarioArgument = Annotated[
    str, typer.Argument(metavar="SCENARIO", help="A preset name (e.g. 'paper') or a scenario TOML file.")
]


def _out_option(default: str) -> Any:
    return typer.Option(
        "--out", "-o", metavar="DIR",
        help="Output folder: created if missing; an existing one must be empty or written by edrm (it is replaced).",
    )  # fmt: skip


#: Metrics the Monte Carlo table leaves out: over the trials that finished they equal the horizon.
_MC_TABLE_SKIPPED = ("final_time_s", "steps")


def _say_imported_module(file: str) -> None:
    """Before a scenario file is read: which module its ``controller.kind`` imports (that runs the module's code)."""
    import tomllib

    from edrm.control._registry import CONTROLLER_KINDS, ENTRY_POINT_GROUP, is_law_reference

    try:
        kind = tomllib.loads(Path(file).read_text(encoding="utf-8")).get("controller", {}).get("kind")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, AttributeError):
        return  # load_scenario reports what is wrong with the file
    if not isinstance(kind, str) or kind in CONTROLLER_KINDS:  # built in: edrm's own modules
        return
    module = kind.partition(":")[0] if is_law_reference(kind) else f"the {ENTRY_POINT_GROUP} entry point {kind!r}"
    _say(f"controller.kind = {kind!r}: importing {module if ':' not in kind else repr(module)} (this runs its code)")


def _load(scenario: str) -> Scenario:
    from edrm.config import load_scenario
    from edrm.errors import ConfigError
    from edrm.scenarios import PRESETS, preset

    if scenario in PRESETS:
        return preset(scenario)
    allowed = f"a preset name ({', '.join(PRESETS)}) or a scenario TOML file is required"
    if not scenario.strip():  # Path("") is the current folder
        raise ConfigError(f"scenario: {scenario!r} is not allowed; {allowed}")
    if Path(scenario).is_dir():
        raise ConfigError(f"scenario: {scenario!r} is not allowed: it is a folder; {allowed}")
    if scenario.endswith(".toml") or Path(scenario).exists():
        _say_imported_module(scenario)
        return load_scenario(scenario)
    raise ConfigError(f"scenario: {scenario!r} is neither a preset ({', '.join(PRESETS)}) nor a TOML file")


def _with_plant(loaded: Scenario, plant: str | None, scenario: str) -> Scenario:
    """``loaded`` (read from the SCENARIO argument ``scenario``) with ``--plant``'s engine; unchanged for None."""
    if plant is None:
        return loaded
    from edrm.config._errors import validate_scenario_data
    from edrm.errors import ConfigError
    from edrm.plants import PLANT_ENGINES

    if plant not in PLANT_ENGINES:
        names = ", ".join(f"'{name}'" for name in PLANT_ENGINES)
        raise ConfigError(f"--plant: {plant!r} is not allowed; one of {names} is required")
    # Scenario.with_ would label its errors "with_()", a call the user never made
    data = loaded.changed_data({"simulation.plant_engine": plant})
    return validate_scenario_data(data, source=f"{scenario} with --plant {plant}")


def _plant_option() -> Any:
    from edrm.plants import PLANT_ENGINES

    names = ", ".join(f"'{name}'" for name in PLANT_ENGINES)
    return typer.Option(
        "--plant", metavar="ENGINE",
        help=f"The true plant's engine ({names}; default: the scenario's simulation.plant_engine).",
    )  # fmt: skip


def _fail(error: Exception, code: int) -> typer.Exit:
    error_console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def _commit(output: OutputFolder) -> list[str]:
    """Mark the folder complete (its files are in place already); the files written, sorted."""
    return output.commit()


def _say(message: str, *, stderr: bool = False) -> None:
    """Print plain text (no rich markup interpretation, no highlighting)."""
    (error_console if stderr else console).print(escape(message), highlight=False, soft_wrap=True)


def _warn(message: str) -> None:
    console.print(f"[bold yellow]warning:[/] {escape(message)}", highlight=False, soft_wrap=True)


def _listing(files: list[str]) -> str:
    """``a, b, c`` for the top-level files written (a subfolder once, as ``name/``)."""
    shown: list[str] = []
    for name in files:
        top = name.split("/", 1)[0] + ("/" if "/" in name else "")
        if top not in shown:
            shown.append(top)
    return ", ".join(shown)


def _metrics_table(metrics: dict, title: str) -> Table:
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in metrics.items():
        table.add_row(key, f"{value:.6g}" if isinstance(value, float) else str(value))
    return table


def _write_run_files(
    output: OutputFolder,
    result: SimulationResult | None,
    scenario: Scenario | None = None,
    *,
    failure: SimulationError | None = None,
    under: str = "",
) -> None:
    """A run's files in ``output`` (in its folder ``under``), each in place once written.

    metrics.json, scenario.toml (with ``scenario``), timeseries.csv, then the figures.

    A run that stopped early (``failure``, a :class:`~edrm.errors.SimulationError`) gets the extra keys
    ``status`` ("diverged", "singular"), ``reason`` and ``failure_time_s`` in metrics.json, and null metric
    values when it stopped before its first sample; timeseries.csv needs one sample, the figures two.
    """
    from edrm.analysis._metrics import metric_keys
    from edrm.errors import SingularityError

    prefix = f"{under}/" if under else ""
    samples = 0 if result is None else int(result.t.size)
    metrics: dict[str, Any] = {}
    if failure is not None:
        metrics = {
            "status": "singular" if isinstance(failure, SingularityError) else "diverged",
            "reason": failure.reason,
            "failure_time_s": failure.time,
        }
    if result is not None and samples:
        metrics.update(result.metrics().as_dict())
    else:  # the keys of this task (the orientation errors for a pose), each null
        metrics.update(dict.fromkeys(metric_keys(None if result is None else result.task_axes)))
    if scenario is not None and scenario.task.reference_orientation is not None:  # a pose task's R_ref
        metrics["reference_orientation"] = [list(row) for row in scenario.task.reference_orientation]
    output.write_json(f"{prefix}metrics.json", metrics)
    if scenario is not None:
        output.write_text(f"{prefix}scenario.toml", scenario.to_toml())
    if result is not None and samples >= 1:
        with output.writing(f"{prefix}timeseries.csv") as path:
            result.to_csv(path)
    if result is not None and samples >= 2:
        from edrm.plotting import save_paper_figures

        with output.staged(under) as folder:  # the figures land together when the last one is drawn
            save_paper_figures(result, folder)


def _overlay_ablation(
    output: OutputFolder, scenario: str, ablation: SimulationResult, plant: str | None = None
) -> None:
    """Replace the ablation's Fig. 2 by the ablation and the proposed controller on the same axes.

    The proposed run is the scenario as written (a short simulation on the compiled core for built-in
    parts); if it stops early, the ablation's own Fig. 2 stays.
    """
    import matplotlib.pyplot as plt

    from edrm import simulate
    from edrm.errors import SimulationError
    from edrm.plotting import plot_ablation_overlay

    proposed_scenario = _with_plant(_load(scenario), plant, scenario)
    if not proposed_scenario.controller.corrective or ablation.t.size < 2:
        return  # the file already switches the corrective term off: nothing to compare against
    try:
        proposed = simulate(proposed_scenario)
    except SimulationError:
        return
    figure = plot_ablation_overlay(proposed, ablation)
    with output.writing("fig2_task_error.png") as path:
        figure.savefig(path)
    plt.close(figure)


@app.command(cls=_Command)
def run(
    scenario: ScenarioArgument,
    out: Annotated[str, _out_option("out")] = "out",
    no_corrective: Annotated[
        bool, typer.Option("--no-corrective", help="Switch the corrective term off (mu = 0): the ablation baseline.")
    ] = False,
    plant: Annotated[str | None, _plant_option()] = None,
    animate: Annotated[
        bool, typer.Option("--animate", help="Then render the arm's motion into OUT/animation, as edrm animate OUT.")
    ] = False,
) -> None:
    """Simulate a scenario; write figures, metrics.json, timeseries.csv and scenario.toml into OUT.

    A run that stops early (divergence, singularity) writes what it computed,
    with status, reason and failure_time_s added to metrics.json: exit code 1.
    A run that completes with likely useless results (voltages at the limit on
    many samples, the arm off its reference) says so: exit code 0.
    """
    from edrm.analysis import result_warnings
    from edrm.errors import ConfigError, EdrmError, SimulationError, WorkspaceError

    with contextlib.ExitStack() as stack:
        try:
            from edrm.config._build import with_resolved_orientation

            loaded = _with_plant(_load(scenario), plant, scenario)
            if no_corrective:
                loaded = loaded.with_({"controller.corrective": False})
            loaded = with_resolved_orientation(loaded)  # a pose run's scenario.toml names the R_ref it used
            arguments = {"scenario": scenario, "no_corrective": no_corrective, "plant": plant}
            output = stack.enter_context(OutputFolder(out, option="--out", command="edrm run", arguments=arguments))
        except EdrmError as error:
            raise _fail(error, 2) from None
        from edrm import simulate

        label = f"{loaded.name}{' (no corrective term)' if no_corrective else ''}"
        with Progress(
            TextColumn("[bold]simulating[/] " + escape(label)), BarColumn(), TextColumn("{task.percentage:>5.1f} %"),
            TimeElapsedColumn(), console=console, transient=True,
        ) as progress:  # fmt: skip
            task = progress.add_task("simulate", total=1.0)
            try:
                result = simulate(loaded, progress=lambda done, total: progress.update(task, completed=done / total))
            except (ConfigError, WorkspaceError) as error:
                progress.stop()
                raise _fail(error, 2) from None
            except SimulationError as error:
                progress.stop()
                partial = error.partial_result
                _write_run_files(output, partial, loaded, failure=error)
                files = _commit(output)
                samples = 0 if partial is None else int(partial.t.size)
                if samples:
                    message = f"partial results up to t = {partial.t[-1]:.6g} s written to {out}: {_listing(files)}"
                else:
                    message = (
                        f"the run stopped at its first sample, nothing was simulated; wrote {_listing(files)} to {out}"
                    )
                _say(message, stderr=True)
                if animate and samples >= 2:
                    _render_animation(output.target, out)
                raise _fail(error, 1) from None
        _write_run_files(output, result, loaded)
        if no_corrective:
            _overlay_ablation(output, scenario, result, plant)
        files = _commit(output)
    metrics = result.metrics()
    console.print(_metrics_table(metrics.as_dict(), f"edrm run {escape(label)}"))
    warnings = result_warnings(metrics, loaded)
    for warning in warnings:
        _warn(warning)
    if warnings:
        _say("the run completed, but its results are likely useless")
    _say(f"wrote {_listing(files)} to {out}")
    if animate:
        _render_animation(output.target, out)


def _render_animation(
    run_dir: str | Path, shown: str, *, fps: float | None = None, speed: float | None = None, gif: bool = False
) -> None:
    """Render ``run_dir``'s animation under a progress bar and say where it went; bad input exits 2, Ctrl-C 130."""
    from edrm.errors import AnimationError, ConfigError
    from edrm.plotting import animate_run

    # None: animate_run's own defaults, kept in one place
    rates = {name: value for name, value in (("fps", fps), ("speed", speed)) if value is not None}
    try:
        with _progress_bar(f"[bold]rendering[/] {escape(shown)}, frames") as progress:
            task = progress.add_task("render", total=1)

            def advance(done: int, total: int) -> None:
                progress.update(task, completed=done, total=total)

            written = animate_run(run_dir, fmt="gif" if gif else None, progress=advance, **rates)
    except ConfigError as error:
        raise _fail(error, 2) from None
    except AnimationError as error:  # the encoder failed: a run that failed, nothing written
        raise _fail(error, 1) from None
    except KeyboardInterrupt:
        _say(f"interrupted: no animation written to {shown}", stderr=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    _say(f"wrote {written.parent.name}/{written.name} to {shown}")


@app.command(cls=_Command)
def animate(
    run_dir: Annotated[str, typer.Argument(metavar="RUN_DIR", help="A folder written by edrm run.")],
    fps: Annotated[float | None, typer.Option("--fps", help="Frames per second of the clip (default 25).")] = None,
    speed: Annotated[
        float | None, typer.Option("--speed", help="Simulated seconds per second of the clip (default 1: real time).")
    ] = None,
    gif: Annotated[
        bool, typer.Option("--gif", help="Write a GIF (Pillow) even where ffmpeg can write an mp4.")
    ] = False,
) -> None:
    """Render the arm's motion in a run folder: RUN_DIR/animation/animation.mp4 (or .gif).

    The arm at each frame's time, the path, the reference and the trace of the
    end effector so far. An mp4 needs ffmpeg (imageio-ffmpeg, installed with
    edrm, or ffmpeg on PATH); without one, or with --gif, a GIF. The run's own
    files are not touched: animation/ has a manifest of its own.
    """
    _render_animation(run_dir, run_dir, fps=fps, speed=speed, gif=gif)


@app.command(cls=_Command)
def analyze(
    scenario: ScenarioArgument,
    q_diagonal: Annotated[
        str | None,
        typer.Option("--q-diagonal", help="Diagonal of Q in eq. (34) as comma-separated numbers (default: identity)."),
    ] = None,
    xi_norm: Annotated[
        float | None,
        typer.Option("--xi-norm", help="||Xi||, the size of the approximation error: prints the bound (37)."),
    ] = None,
) -> None:
    """Closed-loop eigenvalues of Lambda - Psi mu, extreme eigenvalues of P and the ultimate-bound factor."""
    from edrm import analyze as analyze_scenario
    from edrm.analysis._closed_loop import eigenvalues_text
    from edrm.errors import ConfigError

    try:
        loaded = _load(scenario)
        q_matrix = None
        if q_diagonal is not None:
            size = len(loaded.controller.alpha) + 2
            allowed = f"{size} comma-separated numbers > 0 (p + 2 for p = {size - 2}) are required"
            try:
                diagonal = [float(v) for v in q_diagonal.split(",")]
            except ValueError:
                raise ConfigError(f"--q-diagonal: {q_diagonal!r} is not allowed; {allowed}") from None
            if len(diagonal) != size or not all(np.isfinite(v) and v > 0 for v in diagonal):
                raise ConfigError(f"--q-diagonal: {q_diagonal!r} is not allowed; {allowed}")
            q_matrix = np.diag(diagonal)
        axes = analyze_scenario(loaded, q_matrix=q_matrix)
        if xi_norm is not None and not (np.isfinite(xi_norm) and xi_norm >= 0):
            raise ConfigError(f"--xi-norm: {xi_norm!r} is not allowed; a finite number >= 0 is required")
    except ConfigError as error:
        raise _fail(error, 2) from None
    q_text = f"diag({q_diagonal})" if q_diagonal else "I"
    console.print(
        f"[bold]edrm analyze {escape(loaded.name)}[/]: Z' = (Lambda - Psi mu) Z, eq. (33)-(37), Q = {escape(q_text)}"
    )
    table = Table(header_style="bold")
    table.add_column("axis")
    table.add_column("eigenvalues of Lambda - Psi mu (1/s)", no_wrap=True)
    table.add_column("λmin(P)", justify="right")
    table.add_column("λmax(P)", justify="right")
    table.add_column("bound factor", justify="right")
    from edrm.config._build import build_arm

    axis_names = build_arm(loaded).task_axis_names
    for name, axis in zip(axis_names, axes, strict=True):
        table.add_row(
            name, eigenvalues_text(axis.eigenvalues), f"{axis.p_eigenvalue_min:.3g}",
            f"{axis.p_eigenvalue_max:.3g}", f"{axis.ultimate_bound_factor:.3g}",
        )  # fmt: skip
    console.print(table)
    if xi_norm is not None:
        for name, axis in zip(axis_names, axes, strict=True):
            bound = axis.ultimate_bound(xi_norm)
            console.print(f"axis {name}: ||Z|| <= {bound:.6g} ultimately, for ||Xi|| = {xi_norm:g}")
    console.print("bound factor = 2 λmax(P) / λmin(Q): ||Z|| is ultimately bounded by it times ||Xi|| (eq. 37).")


def _scheduler_option() -> Any:
    return typer.Option(
        "--scheduler", metavar="ADDRESS",
        help="Run the trials on this running Dask scheduler's workers, e.g. tcp://10.0.0.5:8786 (see docs: sweeps).",
    )  # fmt: skip


def _connect_timeout_option() -> Any:
    return typer.Option("--connect-timeout", help="Seconds to wait for --scheduler.")


def _refuse_unused(ctx: typer.Context, names: tuple[str, ...], needs: str, why: str) -> None:
    """Refuse (exit 2) the options among ``names`` (parameter names) given on the command line but ignored.

    ``needs`` is the option they need (e.g. ``--tuned``), ``why`` what they set without it.
    """
    from edrm.errors import ConfigError

    # by the source's name: typer carries its own copy of click, whose ParameterSource is not click's
    given = [
        (max(param.opts, key=len), ctx.params.get(param.name))
        for param in ctx.command.params
        if param.name in names and getattr(ctx.get_parameter_source(param.name), "name", "") == "COMMANDLINE"
    ]
    if given:
        shown = ", ".join(f"{flag} {value!r}" if not isinstance(value, list) else flag for flag, value in given)
        raise ConfigError(
            f"{shown}: ignored without {needs} ({why}); add {needs} or leave {'them' if len(given) > 1 else 'it'} out"
        )


def _progress_bar(label: str) -> Progress:
    return Progress(
        TextColumn(label), BarColumn(), TextColumn("{task.completed:>7.0f}/{task.total:.0f}"),
        TextColumn("{task.percentage:>5.1f} %"), TimeElapsedColumn(), console=console, transient=True,
    )  # fmt: skip


def _ok_trials(study: MonteCarloResult) -> int:
    return int(np.count_nonzero(study.status == "ok"))


@app.command(cls=_Command)
def montecarlo(
    ctx: typer.Context,
    scenario: ScenarioArgument,
    trials: Annotated[int, typer.Option("--trials", "-n", min=1, help="Number of sampled plants.")] = 1000,
    seed: Annotated[
        int, typer.Option("--seed", min=0, help="The study's seed; trial i uses SeedSequence(seed).spawn(trials)[i].")
    ] = 0,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", min=1, help="Processes (default: all cores).")
    ] = None,
    out: Annotated[str, _out_option("out/montecarlo")] = "out/montecarlo",
    compare_ablation: Annotated[
        bool, typer.Option("--compare-ablation", help="Also run the same plants without the corrective term.")
    ] = False,
    spread: Annotated[
        float | None,
        typer.Option("--spread", help="Override the spread of every uncertain parameter (0.3 = +/-30 %)."),
    ] = None,
    plant: Annotated[str | None, _plant_option()] = None,
    scheduler: Annotated[str | None, _scheduler_option()] = None,
    connect_timeout: Annotated[float, _connect_timeout_option()] = 10.0,
) -> None:
    """Monte Carlo robustness study: trials.csv, summary.json, fig_mc_hist.png and the worst trial's figures.

    Ctrl-C writes the finished trials (trials.csv, summary.json with
    "interrupted": true, the histogram; no worst_trial folder): exit code 130.
    """
    from edrm.errors import ConfigError, SimulationError, StudyError, StudyInterrupted, WorkspaceError

    arguments = {
        "scenario": scenario, "trials": trials, "seed": seed, "workers": workers, "compare_ablation": compare_ablation,
        "spread": spread, "plant": plant, "scheduler": scheduler, "connect_timeout": connect_timeout,
    }  # fmt: skip
    with contextlib.ExitStack() as stack:
        try:
            if scheduler is None:
                _refuse_unused(ctx, ("connect_timeout",), "--scheduler", "it is how long to wait for the scheduler")
            loaded = _with_plant(_load(scenario), plant, scenario)
            output = stack.enter_context(
                OutputFolder(out, option="--out", command="edrm montecarlo", arguments=arguments)
            )
            from edrm.studies import monte_carlo as run_study

            studies = [("proposed", None)] + ([("ablation", False)] if compare_ablation else [])
            results = {}
            interrupted: str | None = None
            for label, corrective in studies:
                with _progress_bar(f"[bold]{escape(loaded.name)}[/] {label}") as progress:
                    task = progress.add_task(label, total=trials)

                    def advance(done: int, total: int, task: TaskID = task) -> None:
                        progress.update(task, completed=done)

                    try:
                        results[label] = run_study(
                            loaded, trials=trials, seed=seed, workers=workers, corrective=corrective, spread=spread,
                            scheduler=scheduler, connect_timeout=connect_timeout, progress=advance,
                        )  # fmt: skip
                    except StudyInterrupted as interrupt:
                        interrupted = label
                        if interrupt.partial is not None:
                            results[label] = interrupt.partial
                if interrupted:
                    break
        except (ConfigError, WorkspaceError) as error:
            raise _fail(error, 2) from None
        except StudyError as error:  # a chunk failed on the scheduler's workers
            raise _fail(error, 1) from None
        if "proposed" not in results:
            _say(f"interrupted before any trial finished; nothing written to {out}", stderr=True)
            raise typer.Exit(EXIT_INTERRUPTED)

        main = results["proposed"]
        with output.writing("trials.csv") as path:
            main.to_csv(path)
        summary = main.summary()  # with "interrupted" and "requested"
        if "ablation" in results:
            with output.writing("trials_ablation.csv") as path:
                results["ablation"].to_csv(path)
            summary["ablation"] = results["ablation"].summary()
        output.write_json("summary.json", summary)
        if _ok_trials(main):
            import matplotlib.pyplot as plt

            from edrm.plotting import plot_monte_carlo_histograms

            figure = plot_monte_carlo_histograms(main, results.get("ablation"))
            with output.writing("fig_mc_hist.png") as path:
                figure.savefig(path)
            plt.close(figure)

        worst_line = ""
        if interrupted is None:
            from edrm.studies import resimulate_trial

            worst = main.worst_trial()
            worst_seed = int(main.trial_seeds[worst])
            worst_number = int(main.columns()["trial"][worst])
            trial_record = {
                "trial": worst_number, "seed": worst_seed, "status": str(main.status[worst]),
                "reason": str(main.reason[worst]),
                "parameters": dict(zip(main.parameter_names, map(float, main.parameters[worst]), strict=True)),
            }  # fmt: skip
            worst_failure: SimulationError | None = None
            try:
                worst_result = resimulate_trial(main.scenario, seed=worst_seed)
            except SimulationError as error:
                worst_result, worst_failure = error.partial_result, error
            if worst_result is not None and worst_result.t.size > 1:
                # no scenario.toml: the sampled plant is not a scenario file; trial.json says what it is
                _write_run_files(output, worst_result, failure=worst_failure, under="worst_trial")
            output.write_json("worst_trial/trial.json", trial_record)
            worst_line = f"worst trial: #{worst_number} (seed {worst_seed}), figures in {Path(out) / 'worst_trial'}; "
        files = _commit(output)

    count = f"{trials} trials" if interrupted is None else f"{trials} trials requested"
    console.print(_monte_carlo_table(results, f"edrm montecarlo {loaded.name}: {count}, seed {seed}"))
    for label, study in results.items():
        study_summary = study.summary()
        reasons = f": {study_summary['failure_reasons']}" if study.failures else ""
        _say(f"{label}: {study.failures} of {study.trials} trials failed{reasons}")
    if interrupted:
        finished = results[interrupted].trials if interrupted in results else 0
        _say(
            f"interrupted: {finished} of {trials} trials finished ({interrupted}); wrote {_listing(files)} to {out}",
            stderr=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED)
    _say(f"{worst_line}wrote {_listing(files)} to {out}")


def _monte_carlo_table(results: dict, title: str) -> Table:
    """Median, 95th percentile and max of every metric (readable names, mm for lengths) per study."""
    from edrm.analysis import METRIC_KEYS, METRIC_LABELS
    from edrm.analysis._metrics import ORIENTATION_METRIC_KEYS

    summaries = {label: study.summary()["metrics"] for label, study in results.items()}
    # the orientation errors only where a trial has them (a pose task); every other table is as it was
    shown = {
        key for key in ORIENTATION_METRIC_KEYS for s in summaries.values() if s.get(key, {}).get("median") is not None
    }
    pose = " over the position; orientation error: the angle of R_d^T R" if shown else ""
    table = Table(
        title=escape(title), header_style="bold",
        caption=(
            f"task error: ||h - h_d|| (h_d: reference model, eq. 16); path error: ||h - V_d||{pose}; "
            "over the trials that finished"
        ),
    )  # fmt: skip
    table.add_column("metric", no_wrap=True)
    for label in results:
        for column in ("median", "p95", "max"):
            table.add_column(f"{label} {column}", justify="right")
    for key in METRIC_KEYS:
        if key in _MC_TABLE_SKIPPED or (key in ORIENTATION_METRIC_KEYS and key not in shown):
            continue
        name, scale = METRIC_LABELS.get(key, (key, 1.0))
        cells = []
        for statistics in summaries.values():
            values = statistics.get(key, {})
            cells += ["-" if values.get(c) is None else f"{scale * values[c]:.4g}" for c in ("median", "p95", "max")]
        table.add_row(name, *cells)
    return table


def _sweep_out(out: str) -> tuple[Path, list[Path]]:
    """Check ``--out`` of ``edrm sweep`` before any work; returns the folder and the folders this created.

    A sweep's folder is written in place (it must survive Ctrl-C and resume), so it is no
    :class:`OutputFolder`; the checks are the same: an empty value, the root, a path below a file, an existing
    file, a location that cannot be written (probed by creating the folder and a file in it), and the one
    rule of every command: the folder is new, empty or the command's own -- here a sweep's (its sweep.json,
    summary.csv, chunks/ and figures/ only), so ``.``, a run folder or a user's folder is refused.
    """
    import tempfile

    from edrm._output import _cannot_write, _check_ancestors, _refuse_foreign, _resolve, present_files
    from edrm.errors import ConfigError
    from edrm.studies._sweep import is_sweep_file

    target = _resolve(out, "--out", "folder")
    _check_ancestors(target, "--out", out)
    if target.exists() and not target.is_dir():
        raise ConfigError(
            f"--out: {out!r} is not allowed: {target} is an existing file; a folder is required (a new one, or "
            "one holding this sweep to resume it)"
        )
    foreign = [name for name in present_files(target) if not (is_sweep_file(name) or _is_sweep_figure(name))]
    if foreign:
        allowed = ("edrm sweep writes only into a new or empty folder or a sweep's own (sweep.json, summary.csv, "
                   "chunks/, figures/)")  # fmt: skip
        raise _refuse_foreign("--out", out, target, foreign, what="that are not a sweep's", allowed=allowed)
    created = [folder for folder in (target, *target.parents) if not folder.exists()]
    try:
        target.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=target):  # the chunks are written here as they arrive
            pass
    except OSError as error:
        _remove_empty(created)
        nearest = next((a for a in target.parents if a.exists()), target)
        raise _cannot_write("--out", out, nearest, error, "a folder edrm can create and write in is required") from None
    return target, created


def _is_sweep_figure(name: str) -> bool:
    """A sweep's figure (``figures/sweep_METRIC.png``, or one being written), relative to its folder."""
    folder, _, file = name.rpartition("/")
    return folder == "figures" and file.lstrip(".").startswith("sweep_") and file.endswith((".png", ".partial"))


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders ``_sweep_out`` created, innermost first, while they are empty (a refused sweep)."""
    for folder in folders:
        with contextlib.suppress(OSError):
            folder.rmdir()


def _stored_trials(target: Path, trials: int) -> tuple[int, int]:
    """Trials and complete cells already stored in ``target`` (a resumed sweep's bar starts there)."""
    stored: dict[int, int] = {}
    for path in (target / "chunks").glob("cell-*-trials-*-*.parquet"):
        parts = path.name.removesuffix(".parquet").split("-")  # cell CCCC trials SSSSSS EEEEEE
        with contextlib.suppress(ValueError, IndexError):
            stored[int(parts[1])] = stored.get(int(parts[1]), 0) + int(parts[4]) - int(parts[3])
    return sum(stored.values()), sum(1 for count in stored.values() if count >= trials)


def _sweep_progress() -> Progress:
    """One bar over every trial of the sweep: trials, cells done, trials per second, time left."""
    from rich.progress import ProgressColumn, TimeRemainingColumn
    from rich.text import Text

    class Counts(ProgressColumn):
        """Trials and cells done; the totals are "?" until the sweep has built its grid (the first chunk)."""

        def render(self, task: Any) -> Text:
            total = "?" if task.total is None else f"{task.total:.0f}"
            cells = task.fields.get("cells", 0)
            return Text(f"{task.completed:>7.0f}/{total} trials, cells done {cells}/{task.fields.get('cells_total')}")

    class TrialsPerSecond(ProgressColumn):
        """The trials per second of this run (rich's estimate over the recent chunks; a resume's start excluded)."""

        def render(self, task: Any) -> Text:
            speed = task.finished_speed or task.speed
            return Text("- trials/s" if speed is None else f"{speed:.3g} trials/s", style="progress.data.speed")

    return Progress(
        TextColumn("{task.description}"), BarColumn(), Counts(), TrialsPerSecond(), TextColumn("left"),
        TimeRemainingColumn(), TimeElapsedColumn(), console=console, transient=True,
    )  # fmt: skip


def _sweep_interrupted_text(stored: int, total: int | None, out: str, *, summary: bool) -> str:
    """What an interrupted sweep left in ``out``: ``stored`` of ``total`` trials (None: not known yet)."""
    if total is not None and stored >= total:
        written = "and summary.csv; the figures were not drawn" if summary else "but not summary.csv or the figures"
        return (f"interrupted: every trial ({stored} of {total}) is stored in {out}, {written}; run the same command "
                "again to write them (nothing is recomputed)")  # fmt: skip
    return (f"interrupted: {stored} of {'?' if total is None else total} trials are stored in {out}; run the same "
            "command again to resume (the stored chunks are kept and skipped)")  # fmt: skip


def _sweep_table(result: Any, title: str) -> Table:
    """Per cell: the varied values, ok and failed trials, the median rms task error (mm)."""
    table = Table(title=escape(title), header_style="bold", caption="task error: ||h - h_d|| (mm), over the ok trials")
    keys = [axis.key for axis in result.grid.axes]
    table.add_column("cell", justify="right")
    for key in keys:
        table.add_column(escape(key), justify="right")
    for column in ("ok", "failed", "median rms task error (mm)"):
        table.add_column(column, justify="right")
    for row in result.summary():
        if row["metric"] != "rms_task_error_m":
            continue
        median = "-" if row["median"] is None else f"{1e3 * row['median']:.4g}"
        # booleans as --vary takes them (true, false), the rest as stored
        values = [escape(json.dumps(row[key]) if isinstance(row[key], bool) else str(row[key])) for key in keys]
        table.add_row(str(row["cell"]), *values, str(row["ok"]), str(row["failures"]), median)
    return table


@app.command(cls=_Command)
def sweep(
    ctx: typer.Context,
    scenario: ScenarioArgument,
    vary: Annotated[
        list[str] | None,
        typer.Option(
            "--vary",
            metavar="KEY=V1,V2,...",
            help="A scenario key and its values (repeatable): every combination is a cell, e.g. "
            "--vary simulation.control_rate=500,1000 --vary controller.corrective=true,false.",
        ),
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", "-n", help="Sampled plants per cell (the same in every cell).")
    ] = 1000,
    seed: Annotated[
        int,
        typer.Option(
            "--seed", help="The sweep's seed; trial i of every cell: the i-th of SeedSequence(seed).spawn(trials)."
        ),
    ] = 0,
    out: Annotated[
        str,
        typer.Option(
            "--out",
            "-o",
            metavar="DIR",
            help="The sweep's folder, written in place: rerun the same command to resume; another sweep there is "
            "refused unless --overwrite.",
        ),
    ] = "out/sweep",
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-j",
            help="Local Dask worker processes (default: all cores; 0: every chunk in this process, no Dask).",
        ),
    ] = None,
    scheduler: Annotated[str | None, _scheduler_option()] = None,
    connect_timeout: Annotated[float, _connect_timeout_option()] = 10.0,
    chunk_size: Annotated[
        int | None, typer.Option("--chunk-size", help="Trials per chunk (default: about a second of work each).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace another sweep stored in DIR (its sweep files only).")
    ] = False,
) -> None:
    """Parameter sweep: a Monte Carlo study on the same sampled plants in every cell of a grid of scenario keys.

    Writes DIR/chunks/*.parquet (as they finish), sweep.json, summary.csv
    (median, p95, max, failures per cell and metric) and DIR/figures/. Rerun
    the same command to resume: stored chunks are skipped. Ctrl-C keeps every
    completed chunk: exit code 130.
    """
    from edrm.errors import ConfigError, StudyInterrupted, SweepError, WorkspaceError

    created: list[Path] = []
    try:
        if isinstance(trials, bool) or trials <= 0:
            raise ConfigError(f"--trials: {trials!r} is not allowed; a whole number > 0 is required")
        if seed < 0:
            raise ConfigError(f"--seed: {seed!r} is not allowed; a whole number >= 0 is required")
        if not vary:
            raise ConfigError("--vary: none given; give at least one --vary KEY=V1,V2,... (e.g. --vary "
                              "simulation.control_rate=500,1000)")  # fmt: skip
        if scheduler is None:
            _refuse_unused(ctx, ("connect_timeout",), "--scheduler", "it is how long to wait for the scheduler")
        loaded = _load(scenario)
        target, created = _sweep_out(out)
    except (ConfigError, WorkspaceError) as error:
        raise _fail(error, 2) from None
    from edrm._output import _Lock

    lock: _Lock | None = _Lock(target.parent / f".{target.name}.edrm-lock")  # one sweep at a time writes a folder
    try:
        locked = lock.acquire() if lock is not None else True
    except OSError:
        locked, lock = True, None  # edrm cannot write beside the folder: no lock, the folder itself is writable
    if not locked:
        _remove_empty(created)
        raise _fail(ConfigError(f"--out: {out!r} is in use: another edrm command is writing {target} now; wait for "
                                "it to finish or choose another --out"), 2)  # fmt: skip
    try:
        from edrm.studies import sweep as run_sweep

        done, cells_done = (0, 0) if overwrite else _stored_trials(target, trials)
        interrupted: StudyInterrupted | None = None
        result: Any = None
        known_total: list[int] = []  # the sweep's trials in all, once its grid is built
        try:
            with _sweep_progress() as progress:
                # the cell count is known once the sweep has built its grid: the first stored chunk tells it
                task = progress.add_task(f"[bold]{escape(loaded.name)}[/] sweep", total=None, completed=done,
                                         cells=cells_done, cells_total="?")  # fmt: skip

                def advance(trials_done: int, trials_total: int, cells: int) -> None:
                    known_total[:] = [trials_total]
                    progress.update(task, completed=trials_done, total=trials_total, cells=cells,
                                    cells_total=trials_total // trials)  # fmt: skip

                try:
                    result = run_sweep(
                        loaded, vary, trials=trials, seed=seed, out=target, workers=workers, scheduler=scheduler,
                        connect_timeout=connect_timeout, chunk_size=chunk_size, overwrite=overwrite,
                        progress=advance,
                    )  # fmt: skip
                except StudyInterrupted as interrupt:
                    interrupted = interrupt
        except (ConfigError, WorkspaceError) as error:
            _remove_empty([target / "chunks", *created])  # a refused sweep leaves no folder it made
            raise _fail(error, 2) from None
        except SweepError as error:
            raise _fail(error, 1) from None
        except OSError as error:
            if isinstance(error, (ConnectionError, TimeoutError)):  # a scheduler's, not the folder's
                raise
            raise _fail(_sweep_write_error(error, target), EXIT_WRITE_FAILED) from None
        except KeyboardInterrupt:  # outside the sweep's own handler: before its grid is built, or after it returned
            stored = _stored_trials(target, trials)[0] if (target / "chunks").is_dir() else 0
            if not stored:
                _remove_empty([target / "chunks", *created])
                _say(f"interrupted before any chunk was stored; nothing new in {out}", stderr=True)
                raise typer.Exit(EXIT_INTERRUPTED) from None
            total = known_total[0] if known_total else None
            _say(_sweep_interrupted_text(stored, total, out, summary=(target / "summary.csv").is_file()), stderr=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        if interrupted is not None:
            partial = interrupted.partial
            stored = 0 if partial is None else partial.table.num_rows
            total = None if partial is None else trials * len(partial.grid.cells)
            _say(_sweep_interrupted_text(stored, total, out, summary=False), stderr=True)
            raise typer.Exit(EXIT_INTERRUPTED)
        try:
            from edrm.plotting import save_sweep_figures

            figures = save_sweep_figures(result, target / "figures")
        except OSError as error:
            raise _fail(_sweep_write_error(error, target), EXIT_WRITE_FAILED) from None
        except KeyboardInterrupt:
            _say(f"interrupted while drawing the figures: every trial is stored in {out} (summary.csv too); run the "
                 "same command again to draw them", stderr=True)  # fmt: skip
            raise typer.Exit(EXIT_INTERRUPTED) from None
    finally:
        if lock is not None:
            lock.release()
    cells = len(result.grid.cells)
    chunks = len(list((target / "chunks").glob("*.parquet")))
    console.print(_sweep_table(result, f"edrm sweep {loaded.name}: {cells} cells x {trials} trials, seed {seed}"))
    failures = sum(row["failures"] for row in result.summary() if row["metric"] == "rms_task_error_m")
    if failures:
        _say(f"{failures} of {cells * trials} trials failed (summary.csv has them per cell)")
    _say(f"computed {result.computed} of {chunks} chunks ({chunks - result.computed} were stored already)")
    drawn = f", figures/ ({len(figures)} figures)" if figures else ""
    _say(f"wrote chunks/, sweep.json, summary.csv{drawn} to {out}")


def _sweep_write_error(error: OSError, target: Path) -> OutputWriteError:
    """A failed write of a sweep (a full disk): the reason and what stays stored for a resume."""
    chunks = len(list((target / "chunks").glob("*.parquet")))
    where = f" ({error.filename})" if error.filename else ""
    return OutputWriteError(
        error.errno or 0,
        f"cannot write the sweep's files in {target}: {error.strerror or error}{where}; {chunks} completed chunks "
        "are stored in chunks/ and kept: make room and run the same command again to resume",
    )


def _parse_bounds(texts: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--bound NAME=LOWER:UPPER`` options as ``{name: (lower, upper)}``."""
    from edrm.errors import ConfigError

    bounds: dict[str, tuple[float, float]] = {}
    for text in texts or []:
        name, _, pair = text.partition("=")
        lower, _, upper = pair.partition(":")
        try:
            bounds[name.strip()] = (float(lower), float(upper))
        except ValueError:
            raise ConfigError(
                f"--bound: {text!r} is not allowed; NAME=LOWER:UPPER with numbers is required, e.g. omega_1=10:500"
            ) from None
    return bounds


def _objective_option() -> Any:
    return typer.Option(
        "--objective", metavar="TEXT",
        help="What to minimise over the trials: [W*]STAT:KEY joined by '+', STAT median, mean, max, min or pNN, "
        "KEY a metric (e.g. p95:rms_task_error_m).",
    )  # fmt: skip


def _constraint_option() -> Any:
    return typer.Option(
        "--constraint", metavar="TEXT",
        help="STAT:KEY<=NUMBER or >=, e.g. 'p95:max_abs_voltage_V<=24' (repeat for more); no failed trial always "
        "applies.",
    )  # fmt: skip


def _tuning_table(results: dict[str, Any], title: str) -> Table:
    """Per controller: the objective and each constraint of its own and the tuned gains, training and held-out."""
    from edrm.analysis import METRIC_LABELS

    first = next(iter(results.values()))
    table = Table(
        title=escape(title), header_style="bold",
        caption="objective and constraints in SI units (m, V); the p95 columns for context, whatever the objective",
    )  # fmt: skip
    reported = list(first.history[0].statistics)
    shown = {text: METRIC_LABELS.get(text.split(":")[1], (text, 1.0)) for text in reported}
    columns = ("controller", "gains", "plants", "objective", *(c.text for c in first.constraints))
    for column in (*columns, *(f"p95 {label}" for label, _ in shown.values()), "failed"):
        table.add_column(escape(column), justify="left" if column in ("controller", "gains", "plants") else "right")
    for name, result in results.items():
        for which in ("default", "tuned"):
            for plants, assessments in (("training", result.training), ("held-out", result.holdout)):
                if which not in assessments:
                    continue
                a = assessments[which]
                table.add_row(
                    escape(name), "scenario's" if which == "default" else "tuned", plants,
                    "-" if math.isnan(a.objective) else f"{a.objective:.4g}",
                    *("-" if math.isnan(v) else f"{v:.4g}" for v in a.constraints),
                    *("-" if math.isnan(a.statistics[t]) else f"{shown[t][1] * a.statistics[t]:.4g}" for t in reported),
                    f"{a.failures} of {a.trials}",
                )  # fmt: skip
    return table


def _gains_text(result: Any) -> str:
    return ", ".join(f"{name} = {value:.4g}" for name, value in result.tuned_gains.items())


@app.command(cls=_Command)
def compare(
    ctx: typer.Context,
    scenario: ScenarioArgument,
    out: Annotated[str, _out_option("out/compare")] = "out/compare",
    controllers: Annotated[
        str | None, typer.Option("--controllers", help="Comma-separated names (default: all).")
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", min=0, help="Also a Monte Carlo comparison over this many sampled plants.")
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the Monte Carlo comparison.")] = 0,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", min=1, help="Monte Carlo processes (default: all cores).")
    ] = None,
    plant: Annotated[str | None, _plant_option()] = None,
    scheduler: Annotated[str | None, _scheduler_option()] = None,
    connect_timeout: Annotated[float, _connect_timeout_option()] = 10.0,
    tuned: Annotated[
        bool,
        typer.Option(
            "--tuned",
            help="A fair comparison: tune every controller first (as edrm tune, on the --trials plants of "
            "--seed), then compare them on held-out plants (seed + 1).",
        ),
    ] = False,
    budget: Annotated[int, typer.Option("--budget", help="With --tuned: evaluations per controller.")] = 300,
    objective: Annotated[str, _objective_option()] = "p95:rms_task_error_m",
    constraint: Annotated[list[str] | None, _constraint_option()] = None,
    holdout_seed: Annotated[
        int | None, typer.Option("--holdout-seed", min=0, help="With --tuned: seed of the held-out plants.")
    ] = None,
) -> None:
    """Run the controllers on the same plant and path: comparison.csv, comparison.md and overlay figures.

    With --trials N also comparison_mc.csv (one row per controller and trial)
    and fig_compare_mc.png. With --tuned also tuned/NAME/ per controller (as
    edrm tune writes) and tuning.json. Ctrl-C writes what finished: exit 130.
    """
    from edrm.analysis import result_warnings
    from edrm.errors import ConfigError, StudyError, StudyInterrupted, WorkspaceError

    arguments = {
        "scenario": scenario, "controllers": controllers, "trials": trials, "seed": seed, "workers": workers,
        "plant": plant, "scheduler": scheduler, "connect_timeout": connect_timeout, "tuned": tuned, "budget": budget,
        "objective": objective, "constraint": constraint, "holdout_seed": holdout_seed,
    }  # fmt: skip
    interrupted = ""  # the interrupt's message when Ctrl-C stopped the comparison
    with contextlib.ExitStack() as stack:
        try:
            loaded = _with_plant(_load(scenario), plant, scenario)
            if tuned and not trials:
                raise ConfigError("--tuned: the tuning needs --trials N > 0 (its training and held-out plants)")
            if not tuned:
                _refuse_unused(ctx, ("budget", "objective", "constraint", "holdout_seed"), "--tuned", "they set the "
                               "tuning, which only --tuned runs")  # fmt: skip
            if not trials:
                _refuse_unused(ctx, ("seed", "workers", "scheduler"), "--trials N", "they set the Monte Carlo "
                               "comparison, which only --trials N > 0 runs")  # fmt: skip
            if scheduler is None:
                _refuse_unused(ctx, ("connect_timeout",), "--scheduler", "it is how long to wait for the scheduler")
            output = stack.enter_context(OutputFolder(out, option="--out", command="edrm compare", arguments=arguments))
            from edrm.studies import compare as run_comparison

            with _progress_bar(f"[bold]{escape(loaded.name)}[/] comparing") as progress:
                task = progress.add_task("compare", total=1)

                def report(label: str, done: int, total: int) -> None:
                    progress.update(task, description=label, completed=done, total=total)

                try:
                    comparison = run_comparison(
                        loaded, controllers=controllers, trials=trials, seed=seed, workers=workers,
                        scheduler=scheduler, connect_timeout=connect_timeout, progress=report,
                        tune_budget=budget if tuned else None, objective=objective, constraints=constraint or [],
                        holdout_seed=holdout_seed,
                    )  # fmt: skip
                except StudyInterrupted as interrupt:
                    comparison, interrupted = interrupt.partial, str(interrupt)
        except (ConfigError, WorkspaceError) as error:
            raise _fail(error, 2) from None
        except StudyError as error:  # a chunk failed on the scheduler's workers
            raise _fail(error, 1) from None
        if comparison is not None and comparison.tuning:
            _write_tunings(output, comparison.tuning)
        if comparison is None or not comparison.results:
            if comparison is not None and comparison.tuning:
                files = _commit(output)
                _say(f"{interrupted}; wrote {_listing(files)} to {out}", stderr=True)
                raise typer.Exit(EXIT_INTERRUPTED)
            _say(f"interrupted before any controller finished; nothing written to {out}", stderr=True)
            raise typer.Exit(EXIT_INTERRUPTED)
        if interrupted:  # only the controllers that ran: the figures and tables index their results
            import dataclasses

            ran = tuple(name for name in comparison.controllers if name in comparison.results)
            comparison = dataclasses.replace(comparison, controllers=ran)
        import matplotlib.pyplot as plt

        from edrm.plotting import plot_compare_error, plot_compare_monte_carlo, plot_compare_voltage

        with output.writing("comparison.csv") as path:
            comparison.to_csv(path)
        output.write_text("comparison.md", comparison.to_markdown())
        figures = {"fig_compare_error.png": plot_compare_error, "fig_compare_voltage.png": plot_compare_voltage}
        if comparison.monte_carlo:
            with output.writing("comparison_mc.csv") as path:
                comparison.monte_carlo_to_csv(path)
            figures["fig_compare_mc.png"] = plot_compare_monte_carlo
        for file_name, plot in figures.items():
            figure = plot(comparison)
            with output.writing(file_name) as path:
                figure.savefig(path)
            plt.close(figure)
        files = _commit(output)

    from edrm.analysis._metrics import shown_metric_keys

    table = Table(title=escape(f"edrm compare {loaded.name}"), header_style="bold")
    metrics = comparison.metrics()
    # a pose task adds the orientation error (angle of R_d^T R), after the position errors; none other has it
    angle = "rms_orientation_error_rad" in shown_metric_keys([metrics.get(name) for name in comparison.controllers])
    orientation = ("rms angle (mrad)", "max angle (mrad)") if angle else ()
    for column in ("controller", "rms error (mm)", "max error (mm)", *orientation, "max |u| (V)", "TV(u) (V)",
                   "stopped"):  # fmt: skip
        table.add_column(column, justify="left" if column in ("controller", "stopped") else "right")
    for name in comparison.controllers:
        row = metrics.get(name)
        if row is None:
            cells = ["-"] * (4 + len(orientation))
        else:
            angles = [_scaled(row[key], 1e3) for key in ("rms_orientation_error_rad", "max_orientation_error_rad")]
            cells = [
                f"{1e3 * row.rms_task_error_m:.4g}", f"{1e3 * row.max_task_error_m:.4g}", *(angles if angle else []),
                f"{row.max_abs_voltage_V:.4g}", f"{row.voltage_total_variation_V:.4g}",
            ]  # fmt: skip
        table.add_row(escape(name), *cells, escape(comparison.failures.get(name, "")))
    console.print(table)
    for name in comparison.controllers:
        if name in metrics and name not in comparison.failures:
            for warning in result_warnings(metrics[name], comparison.scenario):
                _warn(f"{name}: {warning}")
    if comparison.monte_carlo:
        console.print(_compare_monte_carlo_table(comparison.monte_carlo))
    if comparison.tuning:
        console.print(_tuning_table(comparison.tuning, "tuning: each controller's own and tuned gains"))
    if interrupted:
        _say(f"{interrupted}; wrote {_listing(files)} to {out}", stderr=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    _say(f"wrote {_listing(files)} to {out}")


def _write_tunings(output: OutputFolder, tunings: dict[str, Any]) -> None:
    """tuned/NAME/ (tuned.toml, history.csv, summary.json, fig_tune_history.png) per controller, and tuning.json."""
    import matplotlib.pyplot as plt

    from edrm.plotting import plot_tune_history

    summaries = {}
    for name, result in tunings.items():
        folder = f"tuned/{name}"
        if not result.failed_trials:  # as edrm tune: gains that fail on a training plant are no result to run
            output.write_text(f"{folder}/tuned.toml", result.tuned_scenario.to_toml())
        with output.writing(f"{folder}/history.csv") as path:
            result.to_csv(path)
        summaries[name] = result.summary()
        output.write_json(f"{folder}/summary.json", summaries[name])
        figure = plot_tune_history(result)
        with output.writing(f"{folder}/fig_tune_history.png") as path:
            figure.savefig(path)
        plt.close(figure)
    output.write_json("tuning.json", summaries)


def _compare_monte_carlo_table(studies: dict[str, MonteCarloResult]) -> Table:
    from edrm.studies._compare import median_p95_text

    first = next(iter(studies.values()))
    table = Table(
        title=f"Monte Carlo, {first.requested} sampled plants (the same for each controller): median (p95)",
        header_style="bold",
    )
    summaries = {name: study.summary()["metrics"] for name, study in studies.items()}
    # a pose task adds the orientation error (angle of R_d^T R); none other has it
    angle = any(s.get("rms_orientation_error_rad", {}).get("median") is not None for s in summaries.values())
    orientation = ("rms angle (mrad)",) if angle else ()
    for column in ("controller", "rms error (mm)", *orientation, "max |u| (V)", "TV(u) (V)", "failed"):
        table.add_column(column, justify="left" if column == "controller" else "right")
    for name, study in studies.items():
        statistics = summaries[name]
        angles = [median_p95_text(statistics, "rms_orientation_error_rad", 1e3, missing="-")] if angle else []
        table.add_row(
            escape(name), median_p95_text(statistics, "rms_task_error_m", 1e3, missing="-"), *angles,
            median_p95_text(statistics, "max_abs_voltage_V", missing="-"),
            median_p95_text(statistics, "voltage_total_variation_V", missing="-"),
            f"{study.failures} of {study.trials}" + (" (partial)" if study.interrupted else ""),
        )  # fmt: skip
    return table


def _scaled(value: float | None, scale: float) -> str:
    """``scale * value`` to four digits, or an empty cell for a metric the run does not have (None)."""
    return "" if value is None else f"{scale * value:.4g}"


def format_ratio(value: float) -> str:
    """A ratio with two significant digits: 1.0, 1.2, 0.85, 13, 1300, 3100."""
    if not math.isfinite(value) or value <= 0:
        return "-"
    rounded = float(f"{value:.2g}")
    if rounded >= 10:
        return f"{rounded:.0f}"
    if rounded >= 1:
        return f"{rounded:.1f}"
    return f"{rounded:.2g}"


def _seconds(value: float) -> str:
    return f"{value * 1e3:.2f} ms" if value < 1 else f"{value:.3f} s"


def _bench_table(numbers: dict[str, Any]) -> Table:
    """The rows measured so far (all of them unless the bench was interrupted)."""
    table = Table(
        title=escape(
            f"edrm bench: paper scenario, 10 s at 1 kHz ({numbers.get('cpu_count', '?')} CPUs, "
            f"{numbers.get('machine', '')})"
        ),
        header_style="bold",
    )
    table.add_column("path")
    table.add_column("median wall time", justify="right")
    table.add_column("x compiled", justify="right")
    compiled = numbers.get("single_compiled_median_s")

    def ratio(seconds: float) -> str:
        return format_ratio(seconds / compiled) if compiled else "-"

    for key, label in (
        ("single_compiled_median_s", "(a) compiled core (numba)"),
        ("single_readable_median_s", "(b) readable Python path"),
        ("single_solve_ivp_median_s", "(c) scipy solve_ivp RK45, max_step 1 ms"),
    ):
        if key in numbers:
            table.add_row(label, _seconds(numbers[key]), ratio(numbers[key]))
    for name, row in numbers.get("controllers", {}).items():
        label = escape(f"controller {name} ({row['path']} path)")
        table.add_row(label, _seconds(row["median_s"]), ratio(row["median_s"]))
    for name, rows in numbers.get("extra_controllers", {}).items():  # --controller: beside the built-in ID-PD
        for key, what in (
            ("paper", "paper run"),
            ("paper_urdf", "paper-urdf run"),
            ("ur5", "ur5 run"),
            ("mc_ur5", "ur5 Monte Carlo"),
        ):
            seconds = rows.get(f"{key}_median_s", rows.get(f"{key}_s"))
            if seconds is not None:
                label = escape(f"{name}: {what}, {rows[f'{key}_over_pd']:.2f} x inverse-dynamics-pd's")
                table.add_row(label, _seconds(seconds), ratio(seconds))
    for key, label in (
        ("paper_urdf_compiled_median_s", "paper-urdf, the paper's arm from a URDF (compiled core for URDF arms)"),
        ("ur5_position_compiled_median_s", "ur5-position, 3-joint URDF arm (compiled core for URDF arms)"),
        ("ur5_position_readable_median_s", "ur5-position, 3-joint URDF arm (readable path)"),
        ("ur5_compiled_median_s", "ur5, 6-joint pose task (compiled core for URDF arms)"),
        ("ur5_readable_median_s", "ur5, 6-joint pose task (readable path)"),
        ("ur5_pinocchio_loop_median_s", "ur5, a lean Pinocchio-from-Python RK4 loop (the peer)"),
        ("single_mujoco_plant_median_s", "paper on the MuJoCo plant (controller in Python, MuJoCo steps the arm)"),
        ("ur5_mujoco_plant_median_s", "ur5 on the MuJoCo plant (controller in Python, MuJoCo steps the arm)"),
    ):
        if key in numbers:
            table.add_row(label, _seconds(numbers[key]), ratio(numbers[key]))
    if "paper_urdf_compiled_over_compiled" in numbers:
        table.add_row(
            "paper-urdf over the two-link core, the two timed in turn", "",
            format_ratio(numbers["paper_urdf_compiled_over_compiled"]),
        )  # fmt: skip
    if "warm_run_over_imports" in numbers:
        table.add_row(
            'edrm run paper, warm, over python -c "import matplotlib.pyplot, edrm" (new processes, in turn)',
            _seconds(numbers["warm_run_paper_median_s"]), format_ratio(numbers["warm_run_over_imports"]),
        )  # fmt: skip
        table.add_row(
            "the same in CPU time (less moved by the machine's load)", _seconds(numbers["warm_run_paper_cpu_s"]),
            format_ratio(numbers["warm_run_over_imports_cpu"]),
        )  # fmt: skip
    if "ur5_pinocchio_loop_over_ur5_compiled" in numbers:
        table.add_row(
            "ur5: the peer over edrm's compiled core for URDF arms", "",
            format_ratio(numbers["ur5_pinocchio_loop_over_ur5_compiled"]),
        )  # fmt: skip
    trials = numbers.get("mc_trials")
    mc_key = f"mc_{trials}_compiled_s"
    if mc_key in numbers:
        table.add_row(f"Monte Carlo, {trials} trials, {numbers['workers']} workers", f"{numbers[mc_key]:.2f} s", "")
    ur5_trials = numbers.get("mc_ur5_trials")
    ur5_key = f"mc_{ur5_trials}_ur5_compiled_s"
    if ur5_key in numbers:
        table.add_row(
            f"Monte Carlo of ur5, {ur5_trials} trials, {numbers['workers']} workers", f"{numbers[ur5_key]:.2f} s", ""
        )
    return table


def _sweep_bench_table(numbers: dict[str, Any]) -> Table:
    """The rows of ``edrm bench --sweep`` measured so far."""
    table = Table(
        title=escape(f"edrm bench --sweep: paper, 10 s at 1 kHz ({numbers.get('cpu_count', '?')} CPUs, "
                     f"{numbers.get('machine', '')})"),
        header_style="bold",
    )  # fmt: skip
    table.add_column("study")
    table.add_column("median wall time", justify="right")
    table.add_column("trials/s", justify="right")
    trials, cells, per_cell = numbers.get("trials"), numbers.get("cells"), numbers.get("trials_per_cell")
    workers = numbers.get("workers")
    if "montecarlo_s" in numbers:
        table.add_row(
            f"edrm montecarlo, {trials} trials, {workers} worker processes", _seconds(numbers["montecarlo_s"]),
            f"{numbers['montecarlo_trials_per_s']:.0f}",
        )  # fmt: skip
        table.add_row(
            f"edrm sweep, {cells} cells x {per_cell} trials, local Dask cluster of {workers} (chunks of "
            f"{numbers.get('sweep_chunk_size')})", _seconds(numbers["sweep_s"]), f"{numbers['sweep_trials_per_s']:.0f}",
        )  # fmt: skip
        table.add_row("sweep over montecarlo, trials per second", "", f"{numbers['sweep_over_montecarlo']:.0%}")
    if "large_sweep_s" in numbers:
        table.add_row(
            f"edrm sweep, {numbers['large_sweep_trials']} trials (peak memory, all processes: "
            f"{numbers['large_sweep_peak_memory_mib']:.0f} MiB)", _seconds(numbers["large_sweep_s"]),
            f"{numbers['large_sweep_trials_per_s']:.0f}",
        )  # fmt: skip
    return table


@app.command(cls=_Command)
def tune(
    ctx: typer.Context,
    scenario: ScenarioArgument,
    controller: Annotated[
        str | None,
        typer.Option("--controller", metavar="NAME", help="The controller to tune (default: the scenario's)."),
    ] = None,
    trials: Annotated[int, typer.Option("--trials", "-n", min=1, help="Training plants (sampled true plants).")] = 200,
    budget: Annotated[int, typer.Option("--budget", help="Evaluations, the scenario's own gains included.")] = 300,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the training plants and of CMA-ES.")] = 0,
    objective: Annotated[str, _objective_option()] = "p95:rms_task_error_m",
    constraint: Annotated[list[str] | None, _constraint_option()] = None,
    bound: Annotated[
        list[str] | None,
        typer.Option("--bound", metavar="NAME=LOWER:UPPER", help="Replace a gain's bounds (repeat for more)."),
    ] = None,
    holdout_seed: Annotated[
        int | None, typer.Option("--holdout-seed", min=0, help="Seed of the held-out plants (default: seed + 1).")
    ] = None,
    holdout_trials: Annotated[
        int | None, typer.Option("--holdout-trials", min=1, help="Held-out plants (default: --trials).")
    ] = None,
    popsize: Annotated[
        int | None, typer.Option("--popsize", min=2, help="CMA-ES population (default: 4 + 3 ln(gains)).")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", min=1, help="Processes (default: all cores).")
    ] = None,
    out: Annotated[str, _out_option("out/tune")] = "out/tune",
    scheduler: Annotated[str | None, _scheduler_option()] = None,
    connect_timeout: Annotated[float, _connect_timeout_option()] = 10.0,
) -> None:
    """Tune a controller's gains over sampled plants (CMA-ES): tuned.toml, history.csv, summary.json, a figure.

    Every evaluation runs one gain set on the same training plants; the best
    (fewest failed trials, then smallest violation, then lowest objective) and
    the scenario's own are then run on held-out plants. A run in which no
    evaluation meets the constraints writes the least infeasible one (exit 0);
    one in which every evaluation fails on some training plant writes no
    tuned.toml (exit 1). Ctrl-C writes the evaluations so far: exit 130.
    """
    from edrm.errors import ConfigError, StudyError, StudyInterrupted, WorkspaceError

    arguments = {
        "scenario": scenario, "controller": controller, "trials": trials, "budget": budget, "seed": seed,
        "objective": objective, "constraint": constraint, "bound": bound, "holdout_seed": holdout_seed,
        "holdout_trials": holdout_trials, "popsize": popsize, "workers": workers, "scheduler": scheduler,
        "connect_timeout": connect_timeout,
    }  # fmt: skip
    interrupted = ""
    with contextlib.ExitStack() as stack:
        try:
            if scheduler is None:
                _refuse_unused(ctx, ("connect_timeout",), "--scheduler", "it is how long to wait for the scheduler")
            loaded = _load(scenario)
            from edrm.studies import tune as run_tuning
            from edrm.studies._tune import tuning_setup

            bounds = _parse_bounds(bound)
            _, space, _, _ = tuning_setup(loaded, controller, objective, constraint or [], bounds, budget)
            output = stack.enter_context(OutputFolder(out, option="--out", command="edrm tune", arguments=arguments))
            label = f"[bold]{escape(loaded.name)}[/] tuning {escape(space.controller)}"
            with _progress_bar(label) as progress:
                task = progress.add_task("tune", total=budget)

                def report(done: int, total: int, best: str) -> None:
                    progress.update(task, completed=done, description=f"{label}: best {escape(best)}")

                try:
                    result = run_tuning(
                        loaded, controller=controller, trials=trials, budget=budget, seed=seed, objective=objective,
                        constraints=constraint or [], bounds=bounds, holdout_seed=holdout_seed,
                        holdout_trials=holdout_trials, popsize=popsize, workers=workers, scheduler=scheduler,
                        connect_timeout=connect_timeout, progress=report,
                    )  # fmt: skip
                except StudyInterrupted as interrupt:
                    result, interrupted = interrupt.partial, str(interrupt)
        except (ConfigError, WorkspaceError) as error:
            raise _fail(error, 2) from None
        except StudyError as error:
            raise _fail(error, 1) from None
        if result is None:
            _say(f"interrupted before any evaluation finished; nothing written to {out}", stderr=True)
            raise typer.Exit(EXIT_INTERRUPTED)
        import matplotlib.pyplot as plt

        from edrm.plotting import plot_tune_history

        if not result.failed_trials:  # gains that fail on a training plant are no result to run
            output.write_text("tuned.toml", result.tuned_scenario.to_toml())
        with output.writing("history.csv") as path:
            result.to_csv(path)
        output.write_json("summary.json", result.summary())
        figure = plot_tune_history(result)
        with output.writing("fig_tune_history.png") as path:
            figure.savefig(path)
        plt.close(figure)
        files = _commit(output)

    console.print(
        _tuning_table(
            {result.controller: result},
            f"edrm tune {loaded.name} --controller {result.controller}: {len(result.history)} evaluations, "
            f"{trials} training plants (seed {seed}), {result.holdout_trials} held-out (seed {result.holdout_seed})",
        )
    )
    best = result.history[result.best]
    if result.failed_trials:
        _say(
            f"failed: every evaluation failed on some training plant; the best, evaluation {result.best} "
            f"({_gains_text(result)}), fails on {result.failed_trials} of {trials}; no tuned.toml written "
            "(summary.json and history.csv say what each evaluation did)", stderr=True,
        )  # fmt: skip
    else:
        _say(f"tuned gains (evaluation {result.best}): {_gains_text(result)}")
        if not result.feasible:
            _warn(
                f"infeasible: no evaluation met every constraint; the smallest violation found is "
                f"{best.violation:.4g} (evaluation {result.best}: {_gains_text(result)}), written to tuned.toml"
            )
    if interrupted:
        _say(f"{interrupted}; wrote {_listing(files)} to {out}", stderr=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    _say(f"wrote {_listing(files)} to {out}")
    if result.failed_trials:
        raise typer.Exit(1)


@app.command(cls=_Command)
def bench(
    json_file: Annotated[
        str | None, typer.Option("--json", metavar="FILE", help="Also write the numbers to this JSON file.")
    ] = None,
    repeats: Annotated[int, typer.Option("--repeats", min=1, help="Runs of the compiled path (median).")] = 20,
    slow_repeats: Annotated[
        int, typer.Option("--slow-repeats", min=1, help="Runs of the readable and solve_ivp paths.")
    ] = 3,
    trials: Annotated[int, typer.Option("--trials", min=1, help="Monte Carlo trials of paper.")] = 10_000,
    ur5_trials: Annotated[int, typer.Option("--ur5-trials", min=1, help="Monte Carlo trials of ur5.")] = 1000,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", min=1, help="Monte Carlo processes (default: all cores).")
    ] = None,
    extra_controllers: Annotated[
        list[str] | None,
        typer.Option(
            "--controller",
            metavar="KIND",
            help="Also time this controller (a built-in or 'package.module:ClassName' of a ControlLaw) beside the "
            "built-in inverse-dynamics PD on paper, paper-urdf, ur5 and a ur5 Monte Carlo; repeatable.",
        ),
    ] = None,
    sweep_overhead: Annotated[
        bool,
        typer.Option(
            "--sweep",
            help="Instead: a sweep on the local Dask cluster beside edrm montecarlo (10 x 2000 trials of paper, in "
            "turn), then a 100,000-trial sweep's time and peak memory (a few minutes).",
        ),
    ] = False,
) -> None:
    """Time the paper scenario through the compiled core, the readable path and solve_ivp, and a Monte Carlo study.

    With --sweep, the overhead of a sweep on Dask instead. Ctrl-C prints the
    rows measured so far (and writes them to FILE with "interrupted": true):
    exit code 130.
    """
    from edrm.errors import ConfigError, StudyInterrupted

    with contextlib.ExitStack() as stack:
        try:
            output = None if json_file is None else stack.enter_context(OutputFile(json_file, option="--json"))
        except ConfigError as error:
            raise _fail(error, 2) from None
        from edrm.benchmark import run_benchmark, run_sweep_benchmark

        interrupted = False
        try:
            with console.status("benchmarking") as status:
                say = lambda message: status.update(f"benchmarking: {escape(message)}")  # noqa: E731
                if sweep_overhead:
                    numbers = run_sweep_benchmark(workers=workers, report=say)
                else:
                    numbers = run_benchmark(
                        repeats=repeats, slow_repeats=slow_repeats, trials=trials, ur5_trials=ur5_trials,
                        workers=workers, report=say, controllers=tuple(extra_controllers or ()),
                    )  # fmt: skip
        except StudyInterrupted as interrupt:
            numbers, interrupted = dict(interrupt.partial or {}), True
            numbers["interrupted"] = True
        except ConfigError as error:
            raise _fail(error, 2) from None
        unwritten: OutputWriteError | None = None
        if output is not None:
            try:
                output.write_text(json.dumps(numbers, indent=2) + "\n")
            except OutputWriteError as error:  # the numbers are still printed below
                unwritten = error
    console.print(_sweep_bench_table(numbers) if sweep_overhead else _bench_table(numbers))
    if unwritten is not None:
        raise _fail(unwritten, EXIT_WRITE_FAILED)
    if "real_time_over_compiled" in numbers:
        _say(f"compiled core: {numbers['real_time_over_compiled']:.0f} x faster than real time")
    written = f"; wrote {json_file}" if json_file is not None else ""
    if interrupted:
        _say(f"interrupted: the rows above are what was measured{written}", stderr=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    if json_file is not None:
        _say(f"wrote {json_file}")


@app.command("app", cls=_Command)
def design_app(
    scenario: Annotated[
        str, typer.Argument(metavar="SCENARIO", help="A preset name or a scenario TOML file (default: paper).")
    ] = "paper",
    port: Annotated[int, typer.Option("--port", "-p", help="TCP port; 0 picks a free one.")] = 5006,
    address: Annotated[
        str, typer.Option("--address", help="Interface to listen on (default: this machine only).")
    ] = "127.0.0.1",
    show: Annotated[bool, typer.Option("--show", help="Also open the page in the default browser.")] = False,
) -> None:
    """Serve the live design page: change a gain, see the run again (docs: the design page).

    Every change re-simulates the scenario on the compiled core and updates the
    path, task error and voltage plots, the metrics and, for the paper's
    controller, the eigenvalues of Lambda - Psi mu and the bound of eq. (37).
    A button runs a quick Monte Carlo study, another downloads the settings as
    a scenario TOML. Ctrl-C stops the server.
    """
    import importlib.util

    from edrm.errors import ConfigError

    if importlib.util.find_spec("panel") is None:
        raise _fail(ConfigError('edrm app needs Panel: pip install "edrm[app]"'), 2)
    from edrm.app import serve_app
    from edrm.app._server import listen_port

    try:
        port = listen_port(address, port, names=("--address", "--port"))  # the options' own names, before work
        loaded = _load(scenario)

        def ready(url: str) -> None:
            console.print(f"edrm app: serving {escape(loaded.name)} at {url} (Ctrl-C stops)", highlight=False)
            sys.stdout.flush()

        serve_app(loaded, port=port, address=address, show=show, ready=ready)
    except ConfigError as error:
        raise _fail(error, 2) from None
    _say("edrm app: stopped")


@app.command(name="check-controller", cls=_Command)
def check_controller_command(
    kind: Annotated[
        str,
        typer.Argument(
            metavar="KIND",
            help="A built-in controller (e.g. 'tde'), an installed entry point, or 'package.module:ClassName' of a "
            "ControlLaw (that module is imported: its code runs).",
        ),
    ],
    scenario: Annotated[
        str | None,
        typer.Option(
            "--scenario",
            metavar="SCENARIO",
            help="A preset name or a scenario TOML file to run it on (default: ur5-position, a URDF arm, where a "
            "ControlLaw runs compiled).",
        ),
    ] = None,
    duration: Annotated[
        float, typer.Option("--duration", metavar="S", help="Simulated seconds of the runs compared.")
    ] = 0.05,
) -> None:
    """Check that a controller keeps edrm's controller contract: a table of checks, each PASS, FAIL or SKIP.

    It imports, its parameters and state are valid, the first sample gives
    finite voltages, it changes none of its inputs, two runs are identical,
    it pickles, its search space is valid, and the compiled loop agrees with
    the readable simulator to 1e-9 (a ControlLaw's loop compiles for about a
    minute the first time). Exit code 0: every check passed; 1: a check
    failed; 2: bad input (an unknown kind, a module that does not import, a
    bad scenario or duration).
    """
    from rich.text import Text

    from edrm._check import check_controller, check_status
    from edrm.control._registry import CONTROLLER_KINDS, ENTRY_POINT_GROUP, is_law_reference, resolve_kind
    from edrm.errors import ConfigError

    def say(message: str) -> None:  # plain text: a kind's "module:Name:" is no emoji code
        console.print(Text(message), highlight=False, soft_wrap=True, emoji=False)

    try:
        loaded = _load(scenario) if scenario is not None else None
        if not math.isfinite(duration) or duration <= 0:
            raise ConfigError(f"--duration: {duration!r} is not allowed; a number of seconds > 0 is required")
        if kind not in CONTROLLER_KINDS:
            if is_law_reference(kind):
                say(f"{kind}: importing module {kind.partition(':')[0]!r} (this runs its code)")
            else:
                say(f"{kind}: importing the {ENTRY_POINT_GROUP} entry point {kind!r} (this runs its code)")
        resolve_kind(kind)  # a kind that does not resolve is bad input here (the API reports a failed check)
        with console.status(Text(f"checking {kind}")):
            result = check_controller(kind, scenario=loaded, duration=duration)
    except ConfigError as error:
        raise _fail(error, 2) from None
    table = Table(
        title=Text(f"edrm check-controller {kind} on {result.scenario} ({duration:g} s)", style="italic"),
        header_style="bold",
    )
    table.add_column("check", no_wrap=True)
    table.add_column("result", no_wrap=True)
    table.add_column("detail", overflow="fold")
    styles = {"PASS": "green", "FAIL": "bold red", "SKIP": "dim"}
    for name, passed, detail in result.checks:
        status = check_status(passed, detail)
        table.add_row(name, Text(status, style=styles[status]), Text(detail))
    console.print(table)
    say(result.summary())
    if not result.passed:
        raise typer.Exit(1)


@scenario_app.command("show", cls=_Command)
def scenario_show(name: ScenarioArgument) -> None:
    """Print a preset (or a file, validated) as TOML: a starting point for your own scenario."""
    from edrm.errors import ConfigError

    try:
        loaded = _load(name)
    except ConfigError as error:
        raise _fail(error, 2) from None
    typer.echo(loaded.to_toml(), nl=False)


def _parse_locks(texts: list[str] | None) -> dict[str, float]:
    """``--lock NAME=VALUE`` options as ``{NAME: VALUE}`` (rad, or m for a prismatic joint)."""
    from edrm.errors import ConfigError

    locks: dict[str, float] = {}
    for text in texts or []:
        name, sep, value = text.partition("=")
        try:
            number = float(value) if sep and name.strip() else math.nan
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise ConfigError(
                f"--lock: {text!r} is not allowed; JOINT=VALUE with a finite VALUE (rad or m) is required"
            )
        if name.strip() in locks:
            raise ConfigError(f"--lock: joint {name.strip()!r} is given more than once")
        locks[name.strip()] = number
    return locks


@scenario_app.command("new", cls=_Command)
def scenario_new(
    robot: Annotated[
        str | None,
        typer.Option("--robot", metavar="NAME", help="A robot of example-robot-data (edrm scenario robots)."),
    ] = None,
    urdf: Annotated[str | None, typer.Option("--urdf", metavar="FILE", help="A URDF file of a serial arm.")] = None,
    tip: Annotated[
        str | None,
        typer.Option(
            "--tip",
            metavar="FRAME",
            help="The controlled frame (default: the robot's tool frame, else the chain's end).",
        ),
    ] = None,
    task: Annotated[
        str | None,
        typer.Option(
            "--task", metavar="TASK", help="'position' or 'pose' (default: pose for six joints, else position)."
        ),
    ] = None,
    joints: Annotated[
        str | None,
        typer.Option("--joints", metavar="J1,J2,...", help="The actuated joints, comma separated (default: chosen)."),
    ] = None,
    lock: Annotated[
        list[str] | None,
        typer.Option(
            "--lock",
            metavar="JOINT=VALUE",
            help="Lock a joint at VALUE (rad or m), repeatable (default: the others at the middle of their limits).",
        ),
    ] = None,
    out: Annotated[
        str | None,
        typer.Option(
            "--out", "-o", metavar="FILE", help="The TOML file to write (default: NAME.toml); never replaced."
        ),
    ] = None,
) -> None:
    """Write a starter scenario for a serial arm: joints, tip, a reachable circle, checked by a short run.

    Bad input exits 2 before any work; a scenario whose 0.2 s check run fails is not written: exit 1;
    Ctrl-C: exit 130, nothing written.
    """
    try:
        _write_starter(robot=robot, urdf=urdf, tip=tip, task=task, joints=joints, lock=lock, out=out)
    except KeyboardInterrupt:
        _say("interrupted: no scenario written", stderr=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None


def _write_starter(
    *,
    robot: str | None,
    urdf: str | None,
    tip: str | None,
    task: str | None,
    joints: str | None,
    lock: list[str] | None,
    out: str | None,
) -> None:
    """``edrm scenario new``'s work (the command adds Ctrl-C): check, make, run 0.2 s, write."""
    from edrm._starter import check_scenario, new_scenario, starter_toml
    from edrm.errors import ConfigError, EdrmError

    try:
        if robot is None and urdf is None:
            raise ConfigError("--robot, --urdf: give one (a robot of edrm scenario robots, or a URDF file)")
        names = None if joints is None else [name.strip() for name in joints.split(",") if name.strip()]
        if names is not None and not names:
            raise ConfigError(f"--joints: {joints!r} is not allowed; joint names separated by commas are required")
        locks = _parse_locks(lock)
        stem = robot if robot is not None else Path(str(urdf)).stem
        target = out if out is not None else f"{stem}.toml"
        with OutputFile(target, option="--out", new=True):  # checked before any work, and again when writing
            pass
        _say(f"choosing joints, tip and a reachable circle for {robot or urdf} (a few seconds)")
        scenario = new_scenario(robot=robot, urdf=urdf, tip_frame=tip, task=task, joints=names, locked=locks)
    except ConfigError as error:
        raise _fail(error, 2) from None
    _say(f"checking {scenario.name}: {scenario.description}")
    try:
        error_m = check_scenario(scenario)
    except EdrmError as error:
        _say(f"the check run of {scenario.name} failed, nothing was written: {error}", stderr=True)
        raise typer.Exit(1) from None
    radius = float(scenario.path.radius)  # type: ignore[union-attr]  # the starter's path is a circle
    if not error_m < radius:
        _say(
            f"the check run of {scenario.name} does not track its path (largest task error {error_m:.3g} m, as large "
            f"as the circle's radius {radius:g} m), nothing was written",
            stderr=True,
        )
        raise typer.Exit(1)
    try:
        with OutputFile(target, option="--out", new=True) as output:
            output.write_text(starter_toml(scenario))
    except ConfigError as error:
        raise _fail(error, 2) from None
    except FileExistsError:
        raise _fail(ConfigError(f"--out: {target!r} appeared while the scenario was made; it is kept"), 2) from None
    _say(f"check run: 0.2 s, largest task error {error_m * 1e3:.3g} mm; wrote {target} (edrm run {target})")


@scenario_app.command("list", cls=_Command)
def scenario_list() -> None:
    """List the presets."""
    from edrm.errors import ConfigError
    from edrm.scenarios import PRESETS, preset

    for name in PRESETS:
        try:
            description = preset(name).description
        except ConfigError as error:  # a URDF preset without edrm[urdf] installed: say why, list the rest
            description = f"(not available here: {error})"
        typer.echo(f"{name}: {description}")


@scenario_app.command("robots", cls=_Command)
def scenario_robots() -> None:
    """List the robots of example-robot-data that arm.robot accepts, with their default tip frames."""
    from edrm.errors import ConfigError
    from edrm.models._robots import ROBOTS, default_tip_frame

    for name in ROBOTS:
        try:
            tip = default_tip_frame(name)
        except ConfigError as error:
            raise _fail(error, 2) from None
        typer.echo(f"{name}: {ROBOTS[name]} (tip frame {tip})")


def main() -> None:
    """Entry point of the ``edrm`` console script."""
    from edrm.simulation._compile_notice import set_compile_listener

    set_compile_listener(lambda notice: _say(f"edrm: {notice}", stderr=True))  # before a core's first compilation
    try:
        app()
    except SystemExit as done:
        if done.code == EXIT_INTERRUPTED:  # ending: a further Ctrl-C (threads and processes stopping) changes nothing
            import signal

            signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise


__all__ = ["EXIT_INTERRUPTED", "MANIFEST_NAME", "app", "format_ratio", "main"]
