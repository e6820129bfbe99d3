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
