"""Controllers side by side: the same plant, uncertainty and path, measured the same way."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

from edrm.analysis import METRIC_KEYS, Metrics
from edrm.analysis._metrics import ORIENTATION_METRIC_KEYS, shown_metric_keys
from edrm.config import Scenario
from edrm.control._registry import controller_names
from edrm.errors import ConfigError, SimulationError, StudyInterrupted
from edrm.simulation import SimulationResult
from edrm.studies._dask import check_engine_arguments, open_engine
from edrm.studies._montecarlo import MonteCarloResult, _csv_value, monte_carlo

if TYPE_CHECKING:
    from edrm.studies._objective import Constraint, Objective
    from edrm.studies._tune import TuningResult

#: How comparison.md heads each metric: (title, scale, format).
_MARKDOWN_COLUMNS = {
    "rms_task_error_m": ("rms ‖h − h_d‖ (mm)", 1e3, "{:.4g}"),
    "max_task_error_m": ("max ‖h − h_d‖ (mm)", 1e3, "{:.4g}"),
    "rms_path_error_m": ("rms ‖h − V_d‖ (mm)", 1e3, "{:.4g}"),
    "max_path_error_m": ("max ‖h − V_d‖ (mm)", 1e3, "{:.4g}"),
    "rms_orientation_error_rad": ("rms ∠(R_dᵀR) (mrad)", 1e3, "{:.4g}"),
    "max_orientation_error_rad": ("max ∠(R_dᵀR) (mrad)", 1e3, "{:.4g}"),
    "max_abs_voltage_V": ("max \\|u\\| (V)", 1.0, "{:.4g}"),
    "rms_voltage_V": ("rms u (V)", 1.0, "{:.4g}"),
    "voltage_total_variation_V": ("TV(u) (V)", 1.0, "{:.4g}"),
    "saturated_fraction": ("at the limit (%)", 100.0, "{:.4g}"),
    "final_time_s": ("t_end (s)", 1.0, "{:g}"),
    "steps": ("steps", 1, "{:d}"),
}


def _markdown_column(key: str) -> tuple[str, float, str]:
    """(title, scale, format) of a metric in comparison.md; a metric without an entry shows as it is."""
    return _MARKDOWN_COLUMNS.get(key, (key, 1.0, "{:.4g}"))


def parse_controller_names(names: str | Sequence[str] | None) -> tuple[str, ...]:
    """Validated controller names (default: all), in the order given.

    Raises
    ------
    ConfigError
        For an empty list, an unknown or a repeated name; the message lists what is allowed.
    """
    if names is None:
        return controller_names()
    if isinstance(names, str):
        parts = [n.strip() for n in names.split(",")]
    elif isinstance(names, Sequence) and all(isinstance(n, str) for n in names):
        parts = [n.strip() for n in names]
    else:
        raise ConfigError(
            f"controllers: {names!r} is not allowed; a comma-separated string or a list of names is required "
            f"(allowed names: {', '.join(controller_names())})"
        )
    parts = [n for n in parts if n]
    if not parts:
        raise ConfigError(f"controllers: no controller given; allowed: {', '.join(controller_names())}")
    unknown = [n for n in parts if not _is_kind_name(n)]
    if unknown:
        raise ConfigError(
            f"controllers: {', '.join(repr(n) for n in unknown)} {'is' if len(unknown) == 1 else 'are'} not a "
            f"controller; allowed: {', '.join(controller_names())}, an installed edrm.controllers entry point or "
            "'package.module:ClassName' of a ControlLaw"
        )
    if len(set(parts)) != len(parts):
        raise ConfigError(f"controllers: {parts} names a controller twice")
    return tuple(parts)


def _is_kind_name(name: str) -> bool:
    from edrm.control._registry import check_kind_name

    try:
        check_kind_name(name)
    except ValueError:
        return False
    return True


def controller_variant(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` with ``controller.kind = name``, without ``[controller.parameters]`` unless it is the same kind.

    Raises
    ------
    ConfigError
        For a kind that does not resolve (a module that does not import, a class that is no ControlLaw).
    """
    from edrm.control._registry import resolve_kind

    resolve_kind(name)  # imports a ControlLaw's module: its errors now, before any work
    if name != scenario.controller.kind and scenario.controller.parameters:  # they are the scenario's kind's
        controller = scenario.controller.model_copy(update={"parameters": {}})
        scenario = scenario.model_copy(update={"controller": controller})
    return scenario.with_({"controller.kind": name})


@dataclass(frozen=True, kw_only=True, eq=False)
class ComparisonResult:
    """The outcome of :func:`compare`.

    Attributes
    ----------
    scenario : Scenario
        The scenario (its ``controller.kind`` is replaced by each name in turn).
    controllers : tuple of str
    results : dict of str to SimulationResult
        Each controller's run; for a run that stopped early, what it computed until then.
    failures : dict of str to str
        Why a run stopped early (only for those that did).
    monte_carlo : dict of str to MonteCarloResult, or None
        With ``trials``: each controller on the same sampled plants.
    interrupted : bool
        True for the partial result of an interrupted comparison (:class:`edrm.errors.StudyInterrupted`):
        ``results`` then holds the runs that finished, ``monte_carlo`` the finished studies and the
        interrupted one's finished trials.
    tuning : dict of str to TuningResult, or None
        With ``tune_budget``: each controller's tuning; its runs and studies then use the tuned gains, and the
        studies run on the held-out plants.
    """

    scenario: Scenario
    controllers: tuple[str, ...]
    results: dict[str, SimulationResult]
    failures: dict[str, str]
    monte_carlo: dict[str, MonteCarloResult] | None
    interrupted: bool = False
    tuning: dict[str, TuningResult] | None = None

    def metrics(self) -> dict[str, Metrics]:
        """Each controller's metrics (of what was computed, for a run that stopped early)."""
        return {name: result.metrics() for name, result in self.results.items() if result.t.size > 1}

    def to_csv(self, path: Any) -> None:
        """``comparison.csv``: header ``controller`` followed by the metric keys; one row per controller.

        A controller without a run to measure has empty cells, and so has a metric its task lacks (the
        orientation errors but for a pose task).
        """
        metrics = self.metrics()
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["controller", *METRIC_KEYS])
            for name in self.controllers:
                row = metrics.get(name)
                cells = ("" if row is None or row[key] is None else repr(row[key]) for key in METRIC_KEYS)
                writer.writerow([name, *cells])

    def monte_carlo_to_csv(self, path: Any) -> None:
        """``comparison_mc.csv``: one row per controller and trial.

        Header ``controller`` followed by the columns of :meth:`MonteCarloResult.columns` (trial,
        seed, status, reason, failure_time_s, the sampled parameters, the metric keys); the
        controllers in the order compared, each one's trials in trial order.

        Raises
        ------
        ConfigError
            If the comparison has no Monte Carlo studies (``trials = 0``).
        """
        if not self.monte_carlo:
            raise ConfigError(
                "trials: this comparison has no Monte Carlo studies; run compare(..., trials=N) with N > 0"
            )
        tables = {name: study.columns() for name, study in self.monte_carlo.items()}
        header = list(next(iter(tables.values())))
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["controller", *header])
            for name, table in tables.items():
                for row in zip(*(table[column] for column in header), strict=True):
                    writer.writerow([name, *(_csv_value(value) for value in row)])

    def to_markdown(self) -> str:
        """``comparison.md``: the same table, formatted to paste into a paper.

        The orientation errors (a pose task's angle of ``R_d^T R``) are columns only when a run has them.
        """
        metrics = self.metrics()
        keys = shown_metric_keys([metrics.get(name) for name in self.controllers])
        headers = ["controller", *(_markdown_column(key)[0] for key in keys)]
        pose = any(key in keys for key in ORIENTATION_METRIC_KEYS)
        lines = [
            f"Scenario `{self.scenario.name}`: {self.scenario.simulation.duration:g} s at "
            f"{self.scenario.simulation.control_rate:g} Hz; errors against the reference-model output h_d (eq. 16) "
            "and the path V_d; TV(u) is the total variation of the voltages (a chattering measure)."
            + (" Pose task: ‖·‖ over the position; ∠(R_dᵀR), the angle from h_d's orientation to h's." if pose else ""),
            "",
            "| " + " | ".join(headers) + " |",
            "|" + "|".join(["---"] + ["---:"] * len(keys)) + "|",
        ]
        for name in self.controllers:
            row = metrics.get(name)
            label = f"`{name}`" + (f" (stopped: {self.failures[name]})" if name in self.failures else "")
            cells = []
            for key in keys:
                _, scale, fmt = _markdown_column(key)
                if row is None:
                    cells.append("–")
                elif row[key] is None:
                    cells.append("")
                else:
                    cells.append(fmt.format(row[key] * scale if scale != 1 else row[key]))
            lines.append("| " + " | ".join([label, *cells]) + " |")
        if self.monte_carlo:
            first = next(iter(self.monte_carlo.values()))
            heading = (
                f"Monte Carlo, the same {first.requested} sampled plants for every controller: median (95th percentile)"
            )
            if any(study.interrupted for study in self.monte_carlo.values()):
                heading += " (interrupted: over the trials each controller finished)"
            summaries = {name: study.summary()["metrics"] for name, study in self.monte_carlo.items()}
            angle = any(summary["rms_orientation_error_rad"]["median"] is not None for summary in summaries.values())
            extra = (" rms ∠(R_dᵀR) (mrad) |", "---:|") if angle else ("", "")
            lines += ["", heading, "",
                      f"| controller | rms ‖h − h_d‖ (mm) |{extra[0]} max \\|u\\| (V) | TV(u) (V) | failed |",
                      f"|---|---:|{extra[1]}---:|---:|---:|"]  # fmt: skip
            for name, study in self.monte_carlo.items():
                summary = summaries[name]
                orientation = f" {median_p95_text(summary, 'rms_orientation_error_rad', 1e3)} |"
                lines.append(
                    f"| `{name}` | {median_p95_text(summary, 'rms_task_error_m', 1e3)} |{orientation if angle else ''} "
                    f"{median_p95_text(summary, 'max_abs_voltage_V')} | "
                    f"{median_p95_text(summary, 'voltage_total_variation_V')} | {study.failures} |"
                )
        if self.tuning:
            lines += self._tuning_markdown()
        return "\n".join(lines) + "\n"

    def _tuning_markdown(self) -> list[str]:
        """The tuned comparison's settings and, per controller, its gains and its objective before and after."""
        tuning = cast("dict[str, TuningResult]", self.tuning)
        first = next(iter(tuning.values()))
        constraints = ", ".join(f"`{c.text}`" for c in first.constraints) or "none"
        lines = [
            "",
            f"Tuned gains: each controller tuned by CMA-ES for `{first.objective.text}` with {first.budget} "
            f"evaluations on the same {first.trials} training plants (seed {first.seed}); constraints: {constraints} "
            f"and no failed trial. The Monte Carlo table above is on {first.holdout_trials} held-out plants (seed "
            f"{first.holdout_seed}); the objective there, the scenario's gains against the tuned ones (feasible: on "
            "the training plants; infeasible: a constraint not met on the held-out plants):",
            "",
            "| controller | tuned gains | feasible | held-out objective: scenario's gains | tuned |",
            "|---|---|---|---:|---:|",
        ]
        for name, result in tuning.items():
            gains = ", ".join(f"{key} = {value:.4g}" for key, value in result.tuned_gains.items())
            held = [result.holdout.get(which) for which in ("default", "tuned")]
            cells = ["–" if a is None else f"{a.objective:.4g}" + ("" if a.feasible else " (infeasible)") for a in held]
            feasible = "yes" if result.feasible else "no (least violation)"
            lines.append(f"| `{name}` | {gains} | {feasible} | {cells[0]} | {cells[1]} |")
        return lines


def median_p95_text(statistics: dict[str, Any], key: str, scale: float = 1.0, *, missing: str = "–") -> str:
    """``median (p95)`` of ``key`` times ``scale`` from a Monte Carlo summary's ``"metrics"``; ``missing`` without."""
    values = statistics.get(key, {})
    if values.get("median") is None:
        return missing
    return f"{values['median'] * scale:.4g} ({values['p95'] * scale:.4g})"


def _study_progress(progress: Callable[[str, int, int], None] | None, name: str) -> Callable[[int, int], None] | None:
    """``progress`` of compare() as a Monte Carlo study's ``progress(done, total)``, labelled "NAME Monte Carlo"."""
    if progress is None:
        return None
    return lambda done, total: progress(f"{name} Monte Carlo", done, total)


def _tuning_progress(
    progress: Callable[[str, int, int], None] | None, name: str
) -> Callable[[int, int, str], None] | None:
    """``progress`` of compare() as a tuning's ``progress(done, budget, best)``, labelled "tuning NAME"."""
    if progress is None:
        return None
    return lambda done, budget, _best: progress(f"tuning {name}", done, budget)


def compare(
    scenario: Scenario,
    *,
    controllers: str | Sequence[str] | None = None,
    trials: int = 0,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout: float = 10.0,
    progress: Callable[[str, int, int], None] | None = None,
    tune_budget: int | None = None,
    objective: str | Objective = "p95:rms_task_error_m",
    constraints: Sequence[str | Constraint] = (),
    holdout_seed: int | None = None,
) -> ComparisonResult:
    """Run each controller on the scenario's plant, path and nominal model.

    Parameters
    ----------
    scenario : Scenario
    controllers : str or sequence of str, optional
        Names (comma-separated or a list); default: every registered kind (``edrm.control._registry.controller_names``).
    trials : int
        With ``trials > 0``, also a Monte Carlo study per controller over the same sampled plants.
    seed, workers, scheduler, connect_timeout
        As for :func:`edrm.monte_carlo` (``scheduler``: each controller's study runs on that Dask cluster).
    progress : callable, optional
        ``progress(label, done, total)``.
    tune_budget : int, optional
        A fair comparison: first tune every controller (:func:`edrm.tune`) with this budget, ``objective`` and
        ``constraints`` on the same ``trials`` training plants (``seed``), then run each with its tuned gains, and
        its Monte Carlo study on the held-out plants (``holdout_seed``, default ``seed + 1``). Needs ``trials > 0``.
    objective, constraints, holdout_seed
        Of the tuning (as for :func:`edrm.tune`).

    Raises
    ------
    StudyInterrupted
        On Ctrl-C: ``partial`` is a :class:`ComparisonResult` (``interrupted=True``) of the single
        runs that finished, the finished Monte Carlo studies and the interrupted one's finished trials.
    """
    from edrm._api import simulate

    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
    names = parse_controller_names(controllers)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 0:
        raise ConfigError(f"trials: {trials!r} is not allowed; a whole number >= 0 is required")
    check_engine_arguments(workers, scheduler, connect_timeout, in_process=False)
    variants = {name: controller_variant(scenario, name) for name in names}  # validates every controller first
    tuning: dict[str, TuningResult] | None = None
    if tune_budget is not None:
        from edrm.studies._tune import tuning_setup

        if not trials:
            raise ConfigError("trials: a tuned comparison needs trials > 0 (the training and held-out plants)")
        for name in names:  # the budget, every objective, constraint and search space are checked before any work
            tuning_setup(scenario, name, objective, constraints, None, tune_budget)
        tuning = {}
        holdout_seed = seed + 1 if holdout_seed is None else holdout_seed
    # with tuning, the Monte Carlo studies run on the held-out plants
    study_seed = seed if holdout_seed is None or tuning is None else int(holdout_seed)
    results: dict[str, SimulationResult] = {}
    failures: dict[str, str] = {}
    studies: dict[str, MonteCarloResult] | None = {} if trials else None

    def outcome(interrupted: bool) -> ComparisonResult:
        return ComparisonResult(
            scenario=scenario, controllers=names, results=results, failures=failures, monte_carlo=studies,
            interrupted=interrupted, tuning=tuning,
        )  # fmt: skip

    # an unreachable scheduler is refused before any work; one connection serves every study
    engine = open_engine(None, scheduler, connect_timeout) if trials and scheduler is not None else None
    try:
        if tuning is not None and tune_budget is not None:
            from edrm.studies._tune import tune

            for name in names:
                try:
                    tuning[name] = tune(
                        variants[name], trials=trials, budget=tune_budget, seed=seed, objective=objective,
                        constraints=constraints, holdout_seed=holdout_seed, workers=workers, scheduler=scheduler,
                        connect_timeout=connect_timeout, _engine=engine, progress=_tuning_progress(progress, name),
                    )  # fmt: skip
                except StudyInterrupted as interrupt:
                    if interrupt.partial is not None:
                        tuning[name] = interrupt.partial
                    raise
                variants[name] = tuning[name].tuned_scenario
        for index, (name, variant) in enumerate(variants.items()):
            if progress is not None:
                progress(name, index, len(names))
            try:
                results[name] = simulate(variant)
            except SimulationError as error:
                results[name] = error.partial_result
                failures[name] = str(error).split("; state =")[0]
        if studies is not None:
            for name, variant in variants.items():
                try:
                    studies[name] = monte_carlo(
                        variant, trials=trials, seed=study_seed, workers=workers, scheduler=scheduler,
                        connect_timeout=connect_timeout, progress=_study_progress(progress, name), _engine=engine,
                    )  # fmt: skip
                except StudyInterrupted as interrupt:  # keep the trials it finished
                    studies[name] = interrupt.partial
                    raise
    except KeyboardInterrupt:
        text = f"{len(results)} of {len(names)} single runs"
        if tuning is not None:
            text = f"{sum(not t.interrupted for t in tuning.values())} of {len(names)} controllers tuned, " + text
        if studies:
            complete = sum(not study.interrupted for study in studies.values())
            text += f", {complete} of {len(names)} Monte Carlo studies finished"
        raise StudyInterrupted(f"comparison interrupted: {text}", partial=outcome(interrupted=True)) from None
    finally:
        if engine is not None:
            engine.close()
    return outcome(interrupted=False)
