"""Gain tuning: a controller's gains chosen by CMA-ES for an objective over sampled true plants, under constraints.

Each evaluation runs one gain set on the same N training plants (the Monte Carlo study's trials of seed S) on the
compiled core, spread over worker processes that live for the whole run (or over a Dask cluster's workers). The
result is reported on held-out plants (another seed) beside the scenario's own gains on the same plants.

Why CMA-ES (the ``cma`` package): the search spaces are small (2 to 5 continuous gains), the objective is a
deterministic but non-smooth function of them (a percentile over trials, some of which may fail), and a generation's
candidates are independent, so they run in parallel. CMA-ES is built for exactly that; it needs no gradient and is
invariant to the objective's scale, and ``cma`` is the reference implementation, seeded for reproducible runs.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import multiprocessing
import os
import signal
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from edrm.analysis import METRIC_KEYS
from edrm.config import Scenario
from edrm.control._search_space import SearchSpace, search_space
from edrm.errors import ConfigError, StudyError, StudyInterrupted
from edrm.studies._dask import DaskEngine, check_engine_arguments, open_engine
from edrm.studies._memory import (
    TUNE_EVALUATION_BYTES,
    TUNE_PLANT_BYTES,
    MemoryPart,
    require_study_memory,
    worker_part,
)
from edrm.studies._montecarlo import (
    _check_start_method,
    _prepare,
    _run_trials,
    _stop_pool,
    announce_work_compilation,
    sample_trial_plants,
    trial_seeds,
)
from edrm.studies._objective import (
    Constraint,
    Objective,
    Statistic,
    parse_constraint,
    parse_objective,
    parse_statistic,
)

DEFAULT_OBJECTIVE = "p95:rms_task_error_m"

# -- the work of one task: a gain set on some trials (a pure function of its arguments: any worker, any process) -----
_PLANT_CACHE: OrderedDict[str, Any] = OrderedDict()
_PLANT_CACHE_SIZE = 64  # plant sets a process keeps (a few kilobytes each for the two-link arm)


def tune_chunk(base: Scenario, changes: dict[str, Any], seeds: np.ndarray, plants_key: str) -> dict[str, Any]:
    """The metrics of ``base.with_(changes)`` on the trials with these seeds (shape (n,), uint64).

    Returns ``{"metrics": (n, len(METRIC_KEYS)), "codes": (n,) int64}``, or ``{"error": text}`` when the gains give
    no valid scenario (e.g. a pole placement that fails numerically). ``plants_key`` names the trials' sampled plants
    (the scenario and the seeds), which a process samples once and keeps for every later gain set (they do not
    depend on the gains).
    """
    try:
        scenario = base.with_(changes)
    except ConfigError as error:
        return {"error": str(error)}
    work = _prepare(scenario, None, checked=True)
    sampled = _PLANT_CACHE.get(plants_key)
    if sampled is None:
        sampled = sample_trial_plants(work, np.asarray(seeds, dtype=np.uint64))
        _PLANT_CACHE[plants_key] = sampled
        while len(_PLANT_CACHE) > _PLANT_CACHE_SIZE:
            _PLANT_CACHE.popitem(last=False)
    outcomes = _run_trials(work, np.asarray(seeds, dtype=np.uint64), sampled)
    return {
        "metrics": np.array([o[1] for o in outcomes], dtype=float).reshape(len(outcomes), len(METRIC_KEYS)),
        "codes": np.array([o[2] for o in outcomes], dtype=np.int64),
    }


def _digest(seeds: np.ndarray) -> str:
    """A short name for a set of trial seeds (a process keeps plant sets of several runs and seeds apart)."""
    return hashlib.sha256(np.ascontiguousarray(seeds, dtype=np.uint64).tobytes()).hexdigest()[:16]


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: the parent alone decides, and stops the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Evaluator:
    """Runs gain sets on plant sets: in this process, on a pool of processes kept for the whole run, or on Dask."""

    def __init__(self, base: Scenario, workers: int, start_method: str, engine: DaskEngine | None) -> None:
        self.base = base
        # names the plant sets in the workers' caches: the same trials of another scenario are other plants
        self.key = hashlib.sha256(base.model_dump_json().encode()).hexdigest()[:16]
        self.engine = engine
        self.workers = engine.workers() if engine is not None else workers
        self.pool: ProcessPoolExecutor | None = None
        if engine is None and workers > 1:
            self.pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context(start_method), initializer=_ignore_sigint
            )

    def close(self, *, now: bool = False) -> None:
        if self.pool is not None:
            if now:
                _stop_pool(self.pool)
            else:
                self.pool.shutdown(wait=True)
            self.pool = None

    def evaluate(self, candidates: Sequence[dict[str, Any]], seeds: np.ndarray, label: str) -> list[dict[str, Any]]:
        """Each candidate's ``{"metrics", "codes"}`` (or ``{"error"}``) on the trials of ``seeds``, in order."""
        count = seeds.size
        parts = max(1, min(self.workers, count // 16 or 1))  # each candidate in one chunk per worker
        edges = np.linspace(0, count, parts + 1).astype(int)
        chunks = [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]
        jobs = [
            (c, part, (self.base, changes, seeds[a:b], f"{self.key}|{label}|{_digest(seeds[a:b])}"))
            for c, changes in enumerate(candidates)
            for part, (a, b) in enumerate(chunks)
        ]
        results: dict[tuple[int, int], dict[str, Any]] = {}
        if self.engine is not None:
            names = [(f"tune-{label}-{c}-{part}", arguments) for c, part, arguments in jobs]
            for index, outcome, error in self.engine.run(tune_chunk, names):
                if error is not None:
                    raise StudyError(
                        f"tuning: a chunk failed on the scheduler's workers: {type(error).__name__}: {error}"
                    ) from error
                results[jobs[index][:2]] = outcome
        elif self.pool is None:
            for c, part, arguments in jobs:
                results[(c, part)] = tune_chunk(*arguments)
        else:
            futures = {self.pool.submit(tune_chunk, *arguments): (c, part) for c, part, arguments in jobs}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
        combined = []
        for c in range(len(candidates)):
            pieces = [results[(c, part)] for part in range(len(chunks))]
            errors = [piece["error"] for piece in pieces if "error" in piece]
            if errors:
                combined.append({"error": errors[0]})
            else:
                combined.append({
                    "metrics": np.concatenate([piece["metrics"] for piece in pieces]),
                    "codes": np.concatenate([piece["codes"] for piece in pieces]),
                })  # fmt: skip
        return combined


@dataclass(frozen=True)
class Assessment:
    """A gain set's objective and constraints on one set of plants.

    Attributes
    ----------
    objective : float
        The objective's value (NaN when no trial finished, or the gains gave no valid scenario).
    constraints : tuple of float
        Each constraint's statistic (the value, not the violation), in the order given.
    failures : int
        Trials that diverged or hit a singularity (each one violates "no failed trial").
    trials : int
    violation : float
        Sum of each constraint's relative violation and the fraction of failed trials; 0 when feasible;
        inf when the gains gave no valid scenario.
    error : str
        Why the gains gave no valid scenario ("" otherwise).
    statistics : dict of str to float
        For context, whatever the objective: :data:`REPORTED_STATISTICS` by their text (and the orientation
        error's for a pose task).
    """

    objective: float
    constraints: tuple[float, ...]
    failures: int
    trials: int
    violation: float
    error: str = ""
    statistics: dict[str, float] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Every constraint met and no trial failed."""
        return self.violation == 0.0 and not math.isnan(self.objective)

    @property
    def rank(self) -> tuple[int, float, float]:
        """The ranking key, smaller is better: (failed trials, violation, objective), compared in that order.

        Fewer failed trials first, whatever the constraints and the objective: a gain set that fails on some
        training plant never outranks one that runs on all of them. Among equal failures the violation decides
        (it differs from the constraints' violation by the same fraction of failed trials), then the objective
        (NaN: last). A feasible assessment is (0, 0.0, objective).
        """
        return (self.failures, self.violation, math.inf if math.isnan(self.objective) else self.objective)

    def as_dict(self, constraints: Sequence[Constraint]) -> dict[str, Any]:
        """JSON-ready: objective, constraints by their text, failures, trials, violation, feasible."""
        return {
            "objective": _json_number(self.objective),
            "constraints": {c.text: _json_number(v) for c, v in zip(constraints, self.constraints, strict=True)},
            "failures": self.failures, "trials": self.trials, "violation": _json_number(self.violation),
            "feasible": self.feasible, "statistics": {k: _json_number(v) for k, v in self.statistics.items()},
            **({"error": self.error} if self.error else {}),
        }  # fmt: skip


def _json_number(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


#: Statistics every assessment also reports, whatever the objective: the tracking error, the peak voltage and the
#: voltages' total variation (a chattering measure), each at the 95th percentile.
REPORTED_STATISTICS = ("p95:rms_task_error_m", "p95:max_abs_voltage_V", "p95:voltage_total_variation_V")


def reported_statistics(pose: bool) -> tuple[Statistic, ...]:
    """:data:`REPORTED_STATISTICS` parsed, with the orientation error's for a pose task."""
    texts = (*REPORTED_STATISTICS, "p95:rms_orientation_error_rad") if pose else REPORTED_STATISTICS
    return tuple(parse_statistic(text, field="statistic") for text in texts)


def _assess(
    outcome: dict[str, Any],
    objective: Objective,
    constraints: Sequence[Constraint],
    trials: int,
    reported: Sequence[Statistic] = (),
) -> Assessment:
    if "error" in outcome:
        nan = (math.nan,) * len(constraints)
        return Assessment(
            math.nan, nan, trials, trials, math.inf, str(outcome["error"]), {s.text: math.nan for s in reported}
        )
    metrics, codes = outcome["metrics"], outcome["codes"]
    ok = codes == 0
    values = tuple(c.statistic.of(metrics, ok) for c in constraints)
    failures = int(np.count_nonzero(~ok))
    violation = failures / trials + sum(c.violation(v) for c, v in zip(constraints, values, strict=True))
    value = objective.value(metrics, ok)
    if math.isnan(value):
        violation = max(violation, 1.0)
    statistics = {s.text: s.of(metrics, ok) for s in reported}
    return Assessment(value, values, failures, trials, float(violation), "", statistics)


def _better(a: Assessment, b: Assessment | None) -> bool:
    """Whether ``a`` beats ``b`` by :attr:`Assessment.rank` (fewer failed trials, then violation, then objective)."""
    return b is None or a.rank < b.rank


@dataclass(frozen=True, kw_only=True, eq=False)
class TuningResult:
    """The outcome of :func:`tune`.

    Attributes
    ----------
    scenario : Scenario
        The scenario tuned, with ``controller.kind`` set to the controller tuned.
    tuned_scenario : Scenario
        The same with the best gains found by :attr:`Assessment.rank`: the feasible ones of the lowest objective;
        with none feasible, the fewest failed training trials, then the smallest violation. Check
        :attr:`failed_trials` before using it: gains that fail on a training plant are no result to run.
    controller : str
    space : SearchSpace
        The search space (with any bounds the caller gave).
    objective : Objective
    constraints : tuple of Constraint
    default_gains, tuned_gains : dict of str to float
        The scenario's own gains and the best ones, in the space's coordinates.
    gains : numpy.ndarray, shape (E, G)
        Every evaluation's gains (the space's order), E evaluations; row 0 is the scenario's own gains.
    history : tuple of Assessment, length E
        Every evaluation on the training plants.
    best_objective : numpy.ndarray, shape (E,)
        The best feasible objective after each evaluation (NaN until one is feasible): never increases.
    best : int
        The row of the tuned gains.
    training, holdout : dict of str to Assessment
        ``"default"`` and ``"tuned"`` on the training plants and on the held-out plants (empty when interrupted).
    trials, holdout_trials, budget, seed, holdout_seed : int
    elapsed_s : float
    stop_reason : str
        "budget" when every evaluation ran, "interrupted" for the partial result of Ctrl-C, else why CMA-ES
        stopped earlier.
    interrupted : bool
        True for the partial result of an interrupted run (:class:`edrm.errors.StudyInterrupted`).
    """

    scenario: Scenario
    tuned_scenario: Scenario
    controller: str
    space: SearchSpace
    objective: Objective
    constraints: tuple[Constraint, ...]
    default_gains: dict[str, float]
    tuned_gains: dict[str, float]
    gains: np.ndarray
    history: tuple[Assessment, ...]
    best_objective: np.ndarray
    best: int
    training: dict[str, Assessment]
    holdout: dict[str, Assessment]
    trials: int
    holdout_trials: int
    budget: int
    seed: int
    holdout_seed: int
    elapsed_s: float
    stop_reason: str
    interrupted: bool = False

    @property
    def feasible(self) -> bool:
        """Whether the tuned gains meet every constraint on the training plants (and no trial failed)."""
        return self.history[self.best].feasible

    @property
    def failed_trials(self) -> int:
        """Training trials on which the tuned gains failed (diverged, hit a singularity, or gave no valid scenario).

        Not 0 only when every evaluation, the scenario's own gains included, failed on some training plant.
        """
        return self.history[self.best].failures

    @property
    def tuned_changes(self) -> dict[str, Any]:
        """The scenario changes (dotted keys) that set the tuned gains: none when the scenario's own gains won."""
        return _evaluation_changes(self.space, self.best, self.tuned_gains)

    def to_csv(self, path: Any) -> None:
        """``history.csv``: one row per evaluation.

        Its gains, objective, best so far, feasible, violation, failures, each constraint's value, the
        :data:`REPORTED_STATISTICS` and any error.
        """
        import csv

        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow([
                "evaluation", *self.space.names, "objective", "best_objective", "feasible", "violation", "failures",
                *(c.text for c in self.constraints), *self.history[0].statistics, "error",
            ])  # fmt: skip
            for i, assessment in enumerate(self.history):
                writer.writerow([
                    i, *(repr(float(v)) for v in self.gains[i]), _cell(assessment.objective),
                    _cell(self.best_objective[i]), assessment.feasible, _cell(assessment.violation),
                    assessment.failures, *(_cell(v) for v in assessment.constraints),
                    *(_cell(v) for v in assessment.statistics.values()), assessment.error,
                ])  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the settings, the search space and the gains, and both gain sets on both sets of plants.

        The objective and constraints of the scenario's own and the tuned gains on the training and the held-out
        plants, with the held-out objective's ratio (tuned over default).
        """
        summary: dict[str, Any] = {
            "scenario": self.scenario.name, "controller": self.controller, "objective": self.objective.text,
            "constraints": [c.text for c in self.constraints], "trials": self.trials, "budget": self.budget,
            "evaluations": len(self.history), "seed": self.seed, "holdout_seed": self.holdout_seed,
            "holdout_trials": self.holdout_trials, "elapsed_s": round(self.elapsed_s, 3),
            "stop_reason": self.stop_reason, "interrupted": self.interrupted, "feasible": self.feasible,
            "best_evaluation": self.best, "search_space": self.space.describe(),
            "default_gains": self.default_gains, "tuned_gains": self.tuned_gains,
            "tuned_changes": self.tuned_changes,
            "training": {name: a.as_dict(self.constraints) for name, a in self.training.items()},
            "holdout": {name: a.as_dict(self.constraints) for name, a in self.holdout.items()},
        }  # fmt: skip
        summary["failed_training_trials"] = self.failed_trials
        if not self.feasible:
            summary["infeasible"] = (
                "no evaluation met every constraint; the smallest violation found, "
                f"{self.history[self.best].violation:.4g}, is evaluation {self.best}'s"
            )
        if self.failed_trials:
            summary["failed"] = (
                f"every evaluation failed on some training plant; the best, evaluation {self.best}, fails on "
                f"{self.failed_trials} of {self.trials}: these gains are no result to run (edrm tune writes no "
                "tuned.toml)"
            )
        if "tuned" in self.holdout and "default" in self.holdout:
            tuned, default = self.holdout["tuned"].objective, self.holdout["default"].objective
            summary["holdout_objective_ratio"] = _json_number(tuned / default) if default else None
        if self.controller == "proposed":
            from edrm.control import closed_loop_matrix

            built: Any = self.tuned_scenario.build().controller
            mu = np.atleast_2d(built.mu)
            poles = np.linalg.eigvals(closed_loop_matrix(built.a0[0], built.a1[0], built.alpha, mu[0]))
            summary["tuned_poles"] = [[float(p.real), float(p.imag)] for p in np.sort_complex(poles)]
            summary["tuned_mu"] = mu.tolist()
        return summary


def _evaluation_changes(space: SearchSpace, row: int, gains: Mapping[str, float]) -> dict[str, Any]:
    """The scenario changes of evaluation ``row``: none for row 0, the scenario's own gains as it has them."""
    return {} if row == 0 else space.changes(gains)


def _cell(value: float) -> str:
    return "" if math.isnan(value) else repr(float(value))


def _check_whole(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{name}: {value!r} is not allowed; a whole number >= {minimum} is required")
    return int(value)


def tuning_setup(
    scenario: Scenario,
    controller: str | None,
    objective: str | Objective,
    constraints: Sequence[str | Constraint],
    bounds: Mapping[str, tuple[float, float]] | None,
    budget: Any,
) -> tuple[Scenario, SearchSpace, Objective, tuple[Constraint, ...]]:
    """The scenario with ``controller.kind`` set, its search space, the parsed objective and constraints.

    Raises
    ------
    ConfigError
        Anything malformed or unknown, a ``budget`` that is not a whole number >= 1, before any work starts.
    """
    from edrm.analysis._metrics import ORIENTATION_METRIC_KEYS

    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
    _check_whole("budget", budget, 1)
    name = scenario.controller.kind if controller is None else controller
    space = search_space(scenario, name).with_bounds(bounds)
    base = scenario.with_({"controller.kind": name})
    parsed = objective if isinstance(objective, Objective) else parse_objective(objective)
    if isinstance(constraints, str):
        constraints = [constraints]
    rules = tuple(c if isinstance(c, Constraint) else parse_constraint(c) for c in constraints)
    if base.task.kind != "pose":
        for statistic in (*parsed.statistics, *(c.statistic for c in rules)):
            if statistic.key in ORIENTATION_METRIC_KEYS:
                raise ConfigError(
                    f"objective/constraint: {statistic.text!r} is not allowed; {statistic.key} is measured for pose "
                    f"tasks only, and this scenario's task is {base.task.kind!r}"
                )
    return base, space, parsed, rules


def tune(
    scenario: Scenario,
    *,
    controller: str | None = None,
    trials: int = 200,
    budget: int = 300,
    seed: int = 0,
    objective: str | Objective = DEFAULT_OBJECTIVE,
    constraints: Sequence[str | Constraint] = (),
    bounds: Mapping[str, tuple[float, float]] | None = None,
    holdout_seed: int | None = None,
    holdout_trials: int | None = None,
    popsize: int | None = None,
    workers: int | None = None,
    start_method: str | None = None,
    scheduler: str | None = None,
    connect_timeout: float = 10.0,
    progress: Callable[[int, int, str], None] | None = None,
    _engine: DaskEngine | None = None,
) -> TuningResult:
    """Choose a controller's gains for an objective over ``trials`` sampled true plants, by CMA-ES.

    Evaluation 0 is the scenario's own gains (the search starts there); the others are CMA-ES's candidates
    in the controller's search space (:func:`edrm.control.search_space`, declared with each controller),
    ``budget`` evaluations in all. Every evaluation runs on the same training plants, trial i of a
    Monte Carlo study with ``seed``, under the scenario's voltage limit and anti-windup. Evaluations rank
    lexicographically (:attr:`Assessment.rank`): fewer failed training trials first, then a smaller violation of
    the constraints, then a lower objective. The best gains are therefore the feasible ones (every constraint met,
    no failed trial) with the lowest objective; with none feasible, those with the fewest failed trials and, among
    them, the smallest violation (so gains that run on every plant beat any that fail on one, whatever their
    constraints). Both they and the scenario's own gains are then run on held-out plants (``holdout_seed``).

    Parameters
    ----------
    scenario : Scenario
    controller : str, optional
        The controller to tune (default: ``scenario.controller.kind``).
    trials : int
        Training plants N (> 0).
    budget : int
        Evaluations (> 0), the scenario's own gains included.
    seed : int
        Seed of the training plants and of CMA-ES (>= 0): the same seed gives the same gains.
    objective : str
        ``[W*]STAT:KEY [+ ...]`` to minimise (:func:`edrm.studies.parse_objective`).
    constraints : sequence of str
        ``STAT:KEY<=NUMBER`` or ``>=`` each; "no failed trial" always applies.
    bounds : dict of str to (float, float), optional
        Replace some gains' bounds, by their names in the search space.
    holdout_seed : int, optional
        Seed of the held-out plants (default: ``seed + 1``; it must differ from ``seed``).
    holdout_trials : int, optional
        Held-out plants (default: ``trials``).
    popsize : int, optional
        CMA-ES's population (default: cma's, 4 + 3 ln(G) for G gains).
    workers, start_method, scheduler, connect_timeout
        As for :func:`edrm.monte_carlo`; the worker processes (or the Dask connection) serve the whole run.
    progress : callable, optional
        ``progress(done, budget, best)`` after each generation, ``best`` the best value so far as text.

    Returns
    -------
    TuningResult

    Raises
    ------
    ConfigError
        Before any work: an unknown controller or metric, a malformed objective or constraint, ``budget`` or
        ``trials`` <= 0, a bound with lower >= upper, an unknown gain name, equal seeds.
    StudyInterrupted
        On Ctrl-C: ``partial`` is a :class:`TuningResult` of the evaluations that finished (no held-out run).
    """
    import cma  # type: ignore[import-untyped]

    started = time.perf_counter()
    base, space, parsed, rules = tuning_setup(scenario, controller, objective, constraints, bounds, budget)
    trials = _check_whole("trials", trials, 1)
    seed = _check_whole("seed", seed, 0)
    holdout_seed = seed + 1 if holdout_seed is None else _check_whole("holdout_seed", holdout_seed, 0)
    if holdout_seed == seed:
        raise ConfigError(f"holdout_seed: {holdout_seed!r} is not allowed; it must differ from seed ({seed})")
    holdout_given = holdout_trials is not None
    holdout_trials = trials if holdout_trials is None else _check_whole("holdout_trials", holdout_trials, 1)
    if popsize is not None:
        popsize = _check_whole("popsize", popsize, 2)
    check_engine_arguments(workers, scheduler, connect_timeout, in_process=False)
    method = _check_start_method(start_method)
    announce_work_compilation(_prepare(base, None))  # validates the scenario (and that the core runs it) first
    default_gains = space.current(base)
    x0 = [gain.to_unit(default_gains[gain.name]) for gain in space.gains]  # clipped into the bounds
    count = (os.cpu_count() or 1) if workers is None else int(workers)
    local = 0 if scheduler or _engine or count <= 1 else min(count, trials)  # one worker: this process (_Evaluator)
    _require_memory(len(space.gains), trials, holdout_trials if holdout_given else None, budget, popsize, local)
    training_seeds = trial_seeds(seed, trials)
    reported = reported_statistics(base.task.kind == "pose")
    engine = _engine if _engine is not None else (open_engine(None, scheduler, connect_timeout) if scheduler else None)
    evaluator = _Evaluator(base, max(1, count), method, engine)

    points: list[np.ndarray] = []
    history: list[Assessment] = []
    best_objective: list[float] = []
    best_row: int | None = None
    stop_reason = "budget"

    def gains_of(x: Sequence[float] | np.ndarray) -> dict[str, float]:
        return {g.name: g.from_unit(v) for g, v in zip(space.gains, x, strict=True)}

    def record(xs: Sequence[np.ndarray] | None) -> list[Assessment]:
        """Evaluate CMA-ES's points ``xs`` in [0, 1]^G, or (None) the scenario's own gains, exactly as it has them."""
        nonlocal best_row
        values = [default_gains] if xs is None else [gains_of(x) for x in xs]
        candidates = [{}] if xs is None else [space.changes(v) for v in values]
        rows = [np.array([v[name] for name in space.names]) for v in values]
        outcomes = evaluator.evaluate(candidates, training_seeds, "train")
        assessed = [_assess(o, parsed, rules, trials, reported) for o in outcomes]
        for row, assessment in zip(rows, assessed, strict=True):
            points.append(row)
            history.append(assessment)
            if _better(assessment, None if best_row is None else history[best_row]):
                best_row = len(history) - 1
            previous = best_objective[-1] if best_objective else math.nan
            if assessment.feasible and not assessment.objective >= previous:
                previous = assessment.objective
            best_objective.append(previous)
        if progress is not None:
            progress(len(history), budget, _best_text(history[best_row] if best_row is not None else None))
        return assessed

    def gains_at(row: int) -> dict[str, float]:
        return dict(zip(space.names, map(float, points[row]), strict=True))

    def result(interrupted: bool, holdout: dict[str, Assessment]) -> TuningResult:
        row = 0 if best_row is None else best_row
        tuned = gains_at(row)
        changes = _evaluation_changes(space, row, tuned)
        tuned_scenario = base.with_({**changes, "name": f"{base.name}-tuned"})
        training = {"default": history[0], "tuned": history[row]} if history else {}
        return TuningResult(
            scenario=base, tuned_scenario=tuned_scenario, controller=space.controller, space=space, objective=parsed,
            constraints=rules, default_gains=default_gains, tuned_gains=tuned,
            gains=np.array(points).reshape(len(points), len(space.gains)), history=tuple(history),
            best_objective=np.array(best_objective), best=row, training=training, holdout=holdout, trials=trials,
            holdout_trials=holdout_trials, budget=budget, seed=seed, holdout_seed=holdout_seed,
            elapsed_s=time.perf_counter() - started, stop_reason="interrupted" if interrupted else stop_reason,
            interrupted=interrupted,
        )  # fmt: skip

    try:
        try:
            record(None)
            options = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9, "CMA_elitist": False}
            if popsize is not None:
                options["popsize"] = popsize
            strategy = cma.CMAEvolutionStrategy(x0, 0.3, options)
            while len(history) < budget:
                if strategy.stop():
                    stop_reason = "CMA-ES converged: " + ", ".join(map(str, strategy.stop()))
                    break
                asked = [np.asarray(x, dtype=float) for x in strategy.ask()]
                xs = asked[: budget - len(history)]
                assessed = record(xs)
                if len(xs) == len(asked):
                    strategy.tell(asked, _fitness(assessed, history))
            holdout_seeds = trial_seeds(holdout_seed, holdout_trials)
            row = best_row or 0
            tuned_changes = _evaluation_changes(space, row, gains_at(row))
            pair = evaluator.evaluate([{}, tuned_changes], holdout_seeds, f"holdout-{holdout_seed}")
            holdout = {
                name: _assess(outcome, parsed, rules, holdout_trials, reported)
                for name, outcome in zip(("default", "tuned"), pair, strict=True)
            }
        except BaseException:
            evaluator.close(now=True)
            raise
        evaluator.close()
    except KeyboardInterrupt:
        if not history:
            raise StudyInterrupted("tuning interrupted before the first evaluation finished", partial=None) from None
        partial = result(True, {})
        raise StudyInterrupted(
            f"tuning interrupted: {len(history)} of {budget} evaluations finished", partial=partial
        ) from None
    finally:
        if engine is not None and engine is not _engine:
            engine.close()
    return result(False, holdout)


def _require_memory(
    gains: int, trials: int, holdout_trials: int | None, budget: int, popsize: int | None, processes: int
) -> None:
    """Refuse a tuning whose plants, outcomes, history and worker processes would not fit in memory.

    ``gains``: the search space's size G (cma's population is 4 + 3 ln G unless ``popsize`` is given);
    ``holdout_trials``: None when it follows ``trials`` (then counted with them); ``processes``: the local worker
    processes it starts.
    """
    population = popsize if popsize is not None else 4 + int(3 * math.log(max(gains, 1)))
    outcome = 8 * (len(METRIC_KEYS) + 1)  # one trial's metrics and status code, as a generation's outcomes hold them
    training = TUNE_PLANT_BYTES + population * outcome
    held_out = TUNE_PLANT_BYTES + 2 * outcome
    require_study_memory(
        [
            MemoryPart("--trials", trials, training + (held_out if holdout_trials is None else 0),
                       "each training plant (cached in the workers) and its outcomes of a generation"
                       + (", and as many held-out plants" if holdout_trials is None else "")),
            MemoryPart("--holdout-trials", holdout_trials or 0, held_out, "each held-out plant"),
            MemoryPart("--budget", budget, TUNE_EVALUATION_BYTES, "each evaluation's gains and assessment"),
            worker_part(processes),
        ],
        study="a tuning",
        hint="tune on fewer plants or with a smaller budget",
    )  # fmt: skip


def _best_text(best: Assessment | None) -> str:
    if best is None:
        return "-"
    if best.feasible:
        return f"{best.objective:.4g}"
    return f"infeasible (violation {best.violation:.3g})"


#: Violations at most this large keep their order in CMA-ES's values (a larger one ranks as this one).
_VIOLATION_CAP = 1e6


def _fitness(assessed: Sequence[Assessment], history: Sequence[Assessment]) -> list[float]:
    """CMA-ES's values, in the order of :attr:`Assessment.rank`: a feasible candidate gets its objective.

    An infeasible one gets the worst feasible objective so far plus 1, plus its failed trials times more than any
    violation counts, plus its violation (at most :data:`_VIOLATION_CAP`): it ranks behind every feasible one,
    behind every one with fewer failed trials, and behind those with as many and a smaller violation.
    """
    feasible = [a.objective for a in history if a.feasible]
    worst = max(feasible) if feasible else 0.0
    per_failure = 2.0 * _VIOLATION_CAP
    return [
        a.objective if a.feasible else worst + 1.0 + per_failure * a.failures + min(a.violation, _VIOLATION_CAP)
        for a in assessed
    ]
