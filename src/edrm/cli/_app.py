"""The ``edrm`` command: a thin layer that parses, loads scenarios and calls the public API."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

app = typer.Typer(
    name="edrm",
    help="Simulate and analyse robust task-space control of electrically driven robot manipulators.",
    no_args_is_help=True,
    add_completion=False,
)
scenario_app = typer.Typer(help="Inspect scenario presets.", no_args_is_help=True)
app.add_typer(scenario_app, name="scenario")

# Piped output (files, CI logs) gets a fixed, wide layout instead of rich's 80-column default.
console = Console() if sys.stdout.isatty() else Console(width=120)
error_console = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=120)

ScenarioArgument = Annotated[str, typer.Argument(help="A preset name (e.g. 'paper') or a scenario TOML file.")]


def _load(scenario: str):
    from edrm.config import load_scenario
    from edrm.scenarios import PRESETS, preset

    if scenario in PRESETS:
        return preset(scenario)
    if scenario.endswith(".toml") or Path(scenario).exists():
        return load_scenario(scenario)
    from edrm.errors import ConfigError

    raise ConfigError(f"scenario: {scenario!r} is neither a preset ({', '.join(PRESETS)}) nor a TOML file")


def _fail(error: Exception, code: int) -> typer.Exit:
    error_console.print(f"[bold red]error:[/] {error}", highlight=False)
    return typer.Exit(code)


def _metrics_table(metrics: dict, title: str) -> Table:
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in metrics.items():
        table.add_row(key, f"{value:.6g}" if isinstance(value, float) else str(value))
    return table


def _write_outputs(result, scenario, out: Path) -> None:
    from edrm.plotting import save_paper_figures

    out.mkdir(parents=True, exist_ok=True)
    metrics = result.metrics().as_dict()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
    result.to_csv(out / "timeseries.csv")
    (out / "scenario.toml").write_text(scenario.to_toml(), encoding="utf-8")
    save_paper_figures(result, out)


@app.command()
def run(
    scenario: ScenarioArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created if missing).")] = Path("out"),
    no_corrective: Annotated[
        bool, typer.Option("--no-corrective", help="Switch the corrective term off (mu = 0): the ablation baseline.")
    ] = False,
) -> None:
    """Simulate a scenario; write figures, metrics.json, timeseries.csv and scenario.toml into OUT."""
    from edrm import simulate
    from edrm.errors import ConfigError, EdrmError, SimulationError

    try:
        loaded = _load(scenario)
        if no_corrective:
            loaded = loaded.with_({"controller.corrective": False})
    except (ConfigError, EdrmError) as error:
        raise _fail(error, 2) from None
    label = f"{loaded.name}{' (no corrective term)' if no_corrective else ''}"
    with Progress(
        TextColumn("[bold]simulating[/] " + label), BarColumn(), TextColumn("{task.percentage:>5.1f} %"),
        TimeElapsedColumn(), console=console, transient=True,
    ) as progress:  # fmt: skip
        task = progress.add_task("simulate", total=1.0)
        try:
            result = simulate(loaded, progress=lambda done, total: progress.update(task, completed=done / total))
        except SimulationError as error:
            progress.stop()
            if error.partial_result is not None and error.partial_result.t.size > 1:
                _write_outputs(error.partial_result, loaded, out)
                error_console.print(f"partial results up to t = {error.partial_result.t[-1]:.6g} s written to {out}")
            raise _fail(error, 1) from None
    _write_outputs(result, loaded, out)
    console.print(_metrics_table(result.metrics().as_dict(), f"edrm run {label}"))
    console.print(f"wrote fig1_path.png, fig2_task_error.png, fig3_voltages.png, metrics.json, timeseries.csv, scenario.toml to [bold]{out}[/]")


def _format_eigenvalues(values: np.ndarray) -> str:
    """Real eigenvalues as numbers, conjugate pairs once as ``a +/- bj``, in ascending |value|."""
    parts = []
    for value in sorted(values, key=lambda v: (abs(v), v.imag)):
        if abs(value.imag) < 1e-9 * max(1.0, abs(value.real)):
            parts.append(f"{value.real:.4f}")
        elif value.imag > 0:
            parts.append(f"{value.real:.4f} ± {value.imag:.4f}j")
    return ", ".join(parts)


@app.command()
def analyze(
    scenario: ScenarioArgument,
    q_diagonal: Annotated[
        Optional[str],
        typer.Option("--q-diagonal", help="Diagonal of Q in eq. (34) as comma-separated numbers (default: identity)."),
    ] = None,
    xi_norm: Annotated[
        Optional[float], typer.Option("--xi-norm", help="||Xi||, the size of the approximation error: prints the bound (37).")
    ] = None,
) -> None:
    """Closed-loop eigenvalues of Lambda - Psi mu, extreme eigenvalues of P and the ultimate-bound factor."""
    from edrm import analyze as analyze_scenario
    from edrm.errors import ConfigError

    try:
        loaded = _load(scenario)
        q_matrix = None
        if q_diagonal is not None:
            try:
                q_matrix = np.diag([float(v) for v in q_diagonal.split(",")])
            except ValueError:
                raise ConfigError(f"--q-diagonal: {q_diagonal!r} is not allowed; comma-separated numbers are required") from None
        axes = analyze_scenario(loaded, q_matrix=q_matrix)
        if xi_norm is not None:
            axes[0].ultimate_bound(xi_norm)  # validates ||Xi||
    except ConfigError as error:
        raise _fail(error, 2) from None
    console.print(f"[bold]edrm analyze {loaded.name}[/]: Z' = (Lambda - Psi mu) Z, eq. (33)-(37), Q = {'diag(' + q_diagonal + ')' if q_diagonal else 'I'}")
    table = Table(header_style="bold")
    table.add_column("axis")
    table.add_column("eigenvalues of Lambda - Psi mu (1/s)", no_wrap=True)
    table.add_column("λmin(P)", justify="right")
    table.add_column("λmax(P)", justify="right")
    table.add_column("bound factor", justify="right")
    for name, axis in zip("xyzabc", axes):
        table.add_row(
            name, _format_eigenvalues(axis.eigenvalues), f"{axis.p_eigenvalue_min:.3g}",
            f"{axis.p_eigenvalue_max:.3g}", f"{axis.ultimate_bound_factor:.3g}",
        )  # fmt: skip
    console.print(table)
    if xi_norm is not None:
        for name, axis in zip("xyzabc", axes):
            console.print(f"axis {name}: ||Z|| <= {axis.ultimate_bound(xi_norm):.6g} ultimately, for ||Xi|| = {xi_norm:g}")
    console.print("bound factor = 2 λmax(P) / λmin(Q): ||Z|| is ultimately bounded by it times ||Xi|| (eq. 37).")


def _progress_bar(label: str) -> Progress:
    return Progress(
        TextColumn(label), BarColumn(), TextColumn("{task.completed:>7.0f}/{task.total:.0f}"),
        TextColumn("{task.percentage:>5.1f} %"), TimeElapsedColumn(), console=console, transient=True,
    )  # fmt: skip


@app.command()
def montecarlo(
    scenario: ScenarioArgument,
    trials: Annotated[int, typer.Option("--trials", "-n", help="Number of sampled plants.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="The study's seed; trial i uses SeedSequence(seed).spawn(trials)[i].")] = 0,
    workers: Annotated[Optional[int], typer.Option("--workers", "-j", help="Processes (default: all cores).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created if missing).")] = Path("out/montecarlo"),
    compare_ablation: Annotated[
        bool, typer.Option("--compare-ablation", help="Also run the same plants without the corrective term.")
    ] = False,
    spread: Annotated[
        Optional[float], typer.Option("--spread", help="Override the spread of every uncertain parameter (0.3 = +/-30 %).")
    ] = None,
) -> None:
    """Monte Carlo robustness study: trials.csv, summary.json, fig_mc_hist.png and the worst trial's figures."""
    from edrm.errors import ConfigError, SimulationError
    from edrm.plotting import plot_monte_carlo_histograms
    from edrm.studies import monte_carlo as run_study
    from edrm.studies import resimulate_trial

    try:
        loaded = _load(scenario)
        studies = [("proposed", None)] + ([("ablation", False)] if compare_ablation else [])
        results = {}
        for label, corrective in studies:
            with _progress_bar(f"[bold]{loaded.name}[/] {label}") as progress:
                task = progress.add_task(label, total=trials)
                results[label] = run_study(
                    loaded, trials=trials, seed=seed, workers=workers, corrective=corrective, spread=spread,
                    progress=lambda done, total: progress.update(task, completed=done),
                )  # fmt: skip
    except ConfigError as error:
        raise _fail(error, 2) from None
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    main = results["proposed"]
    main.to_csv(out / "trials.csv")
    summary = main.summary()
    if "ablation" in results:
        results["ablation"].to_csv(out / "trials_ablation.csv")
        summary["ablation"] = results["ablation"].summary()
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    figure = plot_monte_carlo_histograms(main, results.get("ablation"))
    figure.savefig(out / "fig_mc_hist.png")
    plt.close(figure)

    worst = main.worst_trial()
    worst_seed = int(main.trial_seeds[worst])
    worst_dir = out / "worst_trial"
    trial_record = {
        "trial": worst, "seed": worst_seed, "status": str(main.status[worst]), "reason": str(main.reason[worst]),
        "parameters": dict(zip(main.parameter_names, map(float, main.parameters[worst]))),
    }  # fmt: skip
    try:
        worst_result = resimulate_trial(main.scenario, seed=worst_seed)
    except SimulationError as error:
        worst_result = error.partial_result
    if worst_result is not None and worst_result.t.size > 1:
        _write_outputs(worst_result, main.scenario, worst_dir)
        (worst_dir / "scenario.toml").unlink()  # the sampled plant is not a scenario file; trial.json says what it is
    worst_dir.mkdir(parents=True, exist_ok=True)
    (worst_dir / "trial.json").write_text(json.dumps(trial_record, indent=2) + "\n", encoding="utf-8")

    table = Table(title=f"edrm montecarlo {loaded.name}: {trials} trials, seed {seed}", header_style="bold")
    table.add_column("metric")
    for label in results:
        for column in ("median", "p95", "max"):
            table.add_column(f"{label} {column}", justify="right")
    for key in ("rms_task_error_m", "max_task_error_m", "max_abs_voltage_V", "rms_voltage_V", "voltage_total_variation_V"):
        cells = []
        for label, study in results.items():
            statistics = study.summary()["metrics"][key]
            cells += ["-" if statistics[c] is None else f"{statistics[c]:.4g}" for c in ("median", "p95", "max")]
        table.add_row(key, *cells)
    console.print(table)
    for label, study in results.items():
        failures = study.summary()
        console.print(f"{label}: {failures['failures']} of {failures['count']} trials failed" + (f": {failures['failure_reasons']}" if failures["failures"] else ""))
    console.print(f"worst trial: #{worst} (seed {worst_seed}), figures in [bold]{worst_dir}[/]; wrote trials.csv, summary.json, fig_mc_hist.png to [bold]{out}[/]")


@app.command()
def compare(
    scenario: ScenarioArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created if missing).")] = Path("out/compare"),
    controllers: Annotated[
        Optional[str], typer.Option("--controllers", help="Comma-separated names (default: all).")
    ] = None,
    trials: Annotated[int, typer.Option("--trials", help="Also a Monte Carlo comparison over this many sampled plants.")] = 0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the Monte Carlo comparison.")] = 0,
    workers: Annotated[Optional[int], typer.Option("--workers", "-j", help="Monte Carlo processes (default: all cores).")] = None,
) -> None:
    """Run the controllers on the same plant and path: comparison.csv, comparison.md and overlay figures."""
    import matplotlib.pyplot as plt

    from edrm.errors import ConfigError
    from edrm.plotting import plot_compare_error, plot_compare_monte_carlo, plot_compare_voltage
    from edrm.studies import compare as run_comparison

    try:
        loaded = _load(scenario)
        with _progress_bar(f"[bold]{loaded.name}[/] comparing") as progress:
            task = progress.add_task("compare", total=1)

            def report(label: str, done: int, total: int) -> None:
                progress.update(task, description=label, completed=done, total=total)

            comparison = run_comparison(loaded, controllers=controllers, trials=trials, seed=seed, workers=workers, progress=report)
    except ConfigError as error:
        raise _fail(error, 2) from None
    out.mkdir(parents=True, exist_ok=True)
    comparison.to_csv(out / "comparison.csv")
    markdown = comparison.to_markdown()
    (out / "comparison.md").write_text(markdown, encoding="utf-8")
    figures = {"fig_compare_error.png": plot_compare_error, "fig_compare_voltage.png": plot_compare_voltage}
    if comparison.monte_carlo:
        figures["fig_compare_mc.png"] = plot_compare_monte_carlo
    for file_name, plot in figures.items():
        figure = plot(comparison)
        figure.savefig(out / file_name)
        plt.close(figure)
    table = Table(title=f"edrm compare {loaded.name}", header_style="bold")
    for column in ("controller", "rms error (mm)", "max error (mm)", "max |u| (V)", "TV(u) (V)", "stopped"):
        table.add_column(column, justify="left" if column in ("controller", "stopped") else "right")
    metrics = comparison.metrics()
    for name in comparison.controllers:
        row = metrics.get(name)
        cells = ["-"] * 4 if row is None else [
            f"{1e3 * row.rms_task_error_m:.4g}", f"{1e3 * row.max_task_error_m:.4g}", f"{row.max_abs_voltage_V:.4g}",
            f"{row.voltage_total_variation_V:.4g}",
        ]  # fmt: skip
        table.add_row(name, *cells, comparison.failures.get(name, ""))
    console.print(table)
    console.print(f"wrote comparison.csv, comparison.md, {', '.join(figures)} to [bold]{out}[/]")


@app.command()
def bench(
    json_file: Annotated[Optional[Path], typer.Option("--json", help="Also write the numbers to this JSON file.")] = None,
    repeats: Annotated[int, typer.Option("--repeats", help="Runs of the compiled path (median).")] = 20,
    slow_repeats: Annotated[int, typer.Option("--slow-repeats", help="Runs of the readable and solve_ivp paths.")] = 3,
    trials: Annotated[int, typer.Option("--trials", help="Monte Carlo trials.")] = 10_000,
    workers: Annotated[Optional[int], typer.Option("--workers", "-j", help="Monte Carlo processes (default: all cores).")] = None,
) -> None:
    """Time the paper scenario through the compiled core, the readable path and solve_ivp, and a Monte Carlo study."""
    from edrm.benchmark import run_benchmark
    from edrm.errors import ConfigError

    if repeats < 1 or slow_repeats < 1 or trials < 1:
        raise _fail(ConfigError(f"--repeats, --slow-repeats and --trials must be >= 1 (got {repeats}, {slow_repeats}, {trials})"), 2)
    try:
        with console.status("benchmarking") as status:
            numbers = run_benchmark(
                repeats=repeats, slow_repeats=slow_repeats, trials=trials, workers=workers,
                report=lambda message: status.update(f"benchmarking: {message}"),
            )  # fmt: skip
    except ConfigError as error:
        raise _fail(error, 2) from None
    compiled = numbers["single_compiled_median_s"]
    table = Table(title=f"edrm bench: paper scenario, 10 s at 1 kHz ({numbers['cpu_count']} CPUs, {numbers['machine']})", header_style="bold")
    table.add_column("path")
    table.add_column("median wall time", justify="right")
    table.add_column("x compiled", justify="right")
    table.add_row("(a) compiled core (numba)", f"{compiled * 1e3:.2f} ms", "1")
    table.add_row("(b) readable Python path", f"{numbers['single_readable_median_s']:.3f} s", f"{numbers['readable_over_compiled']:.0f}")
    table.add_row("(c) scipy solve_ivp RK45, max_step 1 ms", f"{numbers['single_solve_ivp_median_s']:.3f} s", f"{numbers['solve_ivp_over_compiled']:.0f}")
    for name, row in numbers["controllers"].items():
        seconds = row["median_s"]
        shown = f"{seconds * 1e3:.2f} ms" if seconds < 1 else f"{seconds:.3f} s"
        table.add_row(f"controller {name} ({row['path']} path)", shown, f"{seconds / compiled:.0f}")
    mc_key = f"mc_{trials}_compiled_s"
    table.add_row(f"Monte Carlo, {trials} trials, {numbers['workers']} workers", f"{numbers[mc_key]:.2f} s", "")
    console.print(table)
    console.print(f"compiled core: {numbers['real_time_over_compiled']:.0f} x faster than real time")
    if json_file is not None:
        json_file.write_text(json.dumps(numbers, indent=2) + "\n", encoding="utf-8")
        console.print(f"wrote {json_file}")


@scenario_app.command("show")
def scenario_show(name: ScenarioArgument) -> None:
    """Print a preset (or a file, validated) as TOML: a starting point for your own scenario."""
    from edrm.errors import ConfigError

    try:
        loaded = _load(name)
    except ConfigError as error:
        raise _fail(error, 2) from None
    typer.echo(loaded.to_toml(), nl=False)


@scenario_app.command("list")
def scenario_list() -> None:
    """List the presets."""
    from edrm.scenarios import PRESETS, preset

    for name in PRESETS:
        typer.echo(f"{name}: {preset(name).description}")


def main() -> None:
    """Entry point of the ``edrm`` console script."""
    app()
