"""Monte Carlo robustness studies: many sampled true plants, one controller, metrics only."""

from __future__ import annotations

import csv
import dataclasses
import multiprocessing
import os
import signal
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from edrm.analysis import METRIC_KEYS, Metrics
from edrm.config import Scenario
from edrm.errors import ConfigError, SimulationError, SingularityError, StudyError, StudyInterrupted
from edrm.models import ElectricallyDrivenArm, UrdfArm
from edrm.simulation import SimulationOptions, SimulationResult, simulate_closed_loop
from edrm.simulation import _compiled as compiled
from edrm.simulation import _kernels as kernels
from edrm.simulation._compile_notice import announce_compilation
from edrm.studies._dask import DaskEngine, check_engine_arguments, open_engine
from edrm.studies._memory import MemoryPart, require_study_memory, trial_bytes, worker_part

STATUS_NAMES = {
    kernels.STATUS_OK: "ok",
    kernels.STATUS_NONFINITE_STATE: "diverged",
    kernels.STATUS_RUNAWAY: "diverged",
    kernels.STATUS_SINGULAR: "singular",
    kernels.STATUS_NONFINITE_VOLTAGE: "diverged",
}
FAILURE_REASONS = {
    kernels.STATUS_OK: "",
    kernels.STATUS_NONFINITE_STATE: "the plant state became non-finite",
    kernels.STATUS_RUNAWAY: "a joint speed exceeded simulation.max_joint_speed",
    kernels.STATUS_SINGULAR: "the Jacobian became near singular (Assumption 1)",
    kernels.STATUS_NONFINITE_VOLTAGE: "the controller produced non-finite voltages",
}


def trial_seeds(seed: int, trials: int) -> np.ndarray:
    """One 64-bit seed per trial, from ``numpy.random.SeedSequence(seed).spawn(trials)``, shape (trials,)."""
    # child i of spawn() is SeedSequence(seed, spawn_key=(i,)): made one at a time, no list of children is held
    children = (np.random.SeedSequence(seed, spawn_key=(i,)) for i in range(trials))
    return np.fromiter((child.generate_state(1, dtype=np.uint64)[0] for child in children), np.uint64, trials)


#: The spawn key of a trial's measurement-noise stream below its own seed.
_NOISE_STREAM = 0


def trial_noise_seed(seed: int) -> int:
    """The measurement-noise seed of the trial whose seed is ``seed``.

    A trial's seed ``s`` roots two independent streams: its sampled parameters come from
    ``numpy.random.default_rng(s)``, i.e. ``SeedSequence(s)`` itself, and its sensor noise from the first child
    ``SeedSequence(s).spawn(1)[0]`` (``spawn_key=(0,)``): its first 64-bit state word, shifted
    to 63 bits so that it fits a TOML integer. The trial runs with ``sensors.noise_seed``
    replaced by this value, so ``SimulationOptions`` draws its noise from
    ``default_rng(trial_noise_seed(s))``, and ``edrm run`` with ``sensors.noise_seed =
    trial_noise_seed(s)`` on the trial's plant sees the same noise; a single run otherwise keeps
    ``sensors.noise_seed``.

    Parameters
    ----------
    seed : int
        A trial seed (a value of :attr:`MonteCarloResult.trial_seeds`).

    Returns
    -------
    int
        A seed in [0, 2**63).
    """
    stream = np.random.SeedSequence(int(seed), spawn_key=(_NOISE_STREAM,))
    return int(stream.generate_state(1, dtype=np.uint64)[0]) >> 1


def _trial_options(options: SimulationOptions, seed: int) -> SimulationOptions:
    """``options`` with the trial's own noise seed (unchanged when there is no noise to draw)."""
    return dataclasses.replace(options, noise_seed=trial_noise_seed(seed)) if _is_noisy(options) else options


def _is_noisy(options: SimulationOptions) -> bool:
    """Whether the controller's measurements carry random noise (encoder quantisation alone is not random)."""
    return options.position_noise > 0.0 or options.velocity_noise > 0.0


@dataclass(frozen=True)
class _Sampler:
    """The uncertain parameters of a scenario, expanded to single parameters of the plant, with their values.

    A declared name stands for one parameter or a group (``R``: ``R_1 ... R_n``; a URDF arm's ``mass``: every
    link's), each member drawn on its own. The first D labels are drawn (``normal`` ... ``uppers`` have shape
    (D,)); with ``uncertainty.tie_kb_to_km`` the labels ``Kb_1 ... Kb_n`` follow, which take the factor drawn
    for ``Km_j`` (``factor_source[i]``: which drawn factor label i uses, -1 for factor 1).
    """

    labels: tuple[str, ...]
    nominal_values: np.ndarray
    normal: np.ndarray  # True: truncated normal, False: uniform
    spreads: np.ndarray
    lowers: np.ndarray
    uppers: np.ndarray
    factor_source: np.ndarray

    @classmethod
    def from_scenario(cls, scenario: Scenario, plant: ElectricallyDrivenArm) -> _Sampler:
        values = plant.parameters()
        labels, normal, spreads, lowers, uppers = [], [], [], [], []
        for name, distribution in scenario.uncertainty.parameters.items():
            lower, upper = distribution.bounds()
            for label in plant.expand_parameter(name):  # the names were checked when the scenario was built
                labels.append(label)
                normal.append(distribution.distribution == "normal")
                spreads.append(distribution.spread)
                lowers.append(lower)
                uppers.append(upper)
        source = list(range(len(labels)))
        if scenario.uncertainty.tie_kb_to_km:  # the schema keeps Kb out of the drawn ones
            for joint in range(plant.n_joints):
                labels.append(f"Kb_{joint + 1}")
                source.append(labels.index(f"Km_{joint + 1}") if f"Km_{joint + 1}" in labels else -1)
        return cls(
            labels=tuple(labels), nominal_values=np.array([values[label] for label in labels], dtype=float),
            normal=np.array(normal, dtype=bool), spreads=np.array(spreads), lowers=np.array(lowers),
            uppers=np.array(uppers), factor_source=np.array(source, dtype=np.int64),
        )  # fmt: skip

    def sample(self, seed: int) -> np.ndarray:
        """Sampled parameter values (SI), shape (P,), from the trial's own generator."""
        factors = self._draw_factors(np.random.default_rng(int(seed)))
        # a tied Kb_j reuses Km_j's factor; index -1 picks the appended 1 (Km not declared)
        return self.nominal_values * np.append(factors, 1.0)[self.factor_source]

    def _draw_factors(self, rng: np.random.Generator) -> np.ndarray:
        """The D drawn factors (shape (D,)), in label order."""
        if not np.any(self.normal):  # one call draws the same numbers as one draw per parameter
            return rng.uniform(self.lowers, self.uppers)
        factors = np.ones(self.normal.size)
        for i in range(factors.size):
            spread = self.spreads[i]
            if spread == 0.0:
                continue
            if self.normal[i]:
                a, b = (self.lowers[i] - 1.0) / spread, (self.uppers[i] - 1.0) / spread
                import scipy.stats  # here: it takes longer to import than a worker takes to run a chunk of trials

                factors[i] = scipy.stats.truncnorm.rvs(a, b, loc=1.0, scale=spread, random_state=rng)
            else:
                factors[i] = rng.uniform(self.lowers[i], self.uppers[i])
        return factors


def sampled_plant(plant: ElectricallyDrivenArm, labels: tuple[str, ...], values: np.ndarray) -> ElectricallyDrivenArm:
    """The plant with the labelled parameters (``m1``, ``R_2``, ``mass_upper_arm_link``, ...) set to ``values``."""
    return plant.with_parameters({label: float(value) for label, value in zip(labels, values, strict=True)})


# -- the work a process does -------------------------------------------------------------------
_WORK: dict[str, Any] = {}


def _prepare(scenario: Scenario, corrective: bool | None, *, checked: bool = False) -> dict[str, Any]:
    """What a process needs to run trials of ``scenario``.

    ``checked``: the parent process has built it (and checked its path against the workspace) already.
    """
    from edrm.config._build import build_scenario

    if corrective is not None:
        scenario = scenario.with_({"controller.corrective": bool(corrective)})
    built = build_scenario(scenario, check_workspace=not checked)
    options = built.options
    if options.control_mode != "sampled":
        raise ConfigError(
            "simulation.control_mode: 'continuous' is not available for Monte Carlo studies, which run on the "
            "compiled sampled-data core; use 'sampled'"
        )
    sampler = _Sampler.from_scenario(scenario, built.plant)
    n = built.plant.n_joints
    h0 = built.plant.arm.forward_kinematics(built.initial_state[:n])
    readable_reason = compiled.unsupported_reason(
        plant=built.plant, controller=built.controller, path=built.path, options=options
    )
    if readable_reason is not None:  # not the two-link core: the core for URDF arms, or the readable path
        from edrm.simulation._compiled_chain import chain_unsupported_reason

        chain = isinstance(built.plant.arm, UrdfArm) and chain_unsupported_reason(
            plant=built.plant, controller=built.controller, path=built.path, options=options
        ) is None  # fmt: skip
        return {
            "scenario": scenario, "built": built, "sampler": sampler, "h0": h0, "readable": readable_reason,
            "chain": chain,
        }  # fmt: skip
    base_pack = compiled.pack_plant(built.plant)
    reference, path_samples = compiled.reference_trajectory(built.reference_model, built.path, options, h0)
    controller = cast("compiled.CompiledController", built.controller)  # no readable reason: the core runs its type
    nominal_pack = compiled.pack_plant(controller.model)
    baseline = compiled.baseline_arrays(built.controller, options.period)
    return {
        "scenario": scenario, "built": built, "sampler": sampler, "base_pack": base_pack, "nominal_pack": nominal_pack,
        "controller": compiled.controller_arrays(built.controller, options.period, built.reference_model),
        "baseline": baseline,
        # the kernel and its trailing arguments (flags, measurement noise) are the same for every batch; with
        # measurement noise each trial gets its own arguments (_trial_kernel)
        "kernel": kernels.kernel_for(base_pack, nominal_pack, options, baseline, compiled.law_of(built.controller)),
        "reference": reference, "path_samples": path_samples, "h0": h0,
        "limit": np.inf if options.voltage_limit is None else float(options.voltage_limit),
        "samples_logged": np.empty((0, built.plant.state_size)), "empty2": np.empty((0, 2)),
        "empty_z": np.empty((0, built.controller.n_states)), "readable": None, "chain": False,
    }  # fmt: skip


def _initial_state(work: dict[str, Any], plant: ElectricallyDrivenArm) -> np.ndarray:
    """x(0) for a sampled plant.

    The scenario's, or, where sampled parameters move the tip (link lengths), inverse kinematics of the
    sampled arm from the scenario's start, so that it starts on the path again.
    """
    built, scenario = work["built"], work["scenario"]
    x0 = built.initial_state
    n = plant.n_joints
    if scenario.initial.q is not None or np.array_equal(plant.arm.forward_kinematics(x0[:n]), work["h0"]):
        return x0
    x0 = x0.copy()
    x0[:n] = plant.arm.inverse_kinematics(built.path.position(0.0), q_guess=x0[:n])
    return x0


def _trial_reference(work: dict[str, Any], plant: ElectricallyDrivenArm, x0: np.ndarray) -> tuple[np.ndarray, ...]:
    """The compiled core's reference trajectory for a trial: the shared one unless its start h(0) differs."""
    h0 = plant.arm.forward_kinematics(x0[: plant.n_joints])
    if np.array_equal(h0, work["h0"]):
        return work["reference"], work["path_samples"]
    built = work["built"]
    return compiled.reference_trajectory(built.reference_model, built.path, built.options, h0)


_BATCH = 64  # trials simulated in lockstep by one kernel call


def _metrics_row(sums: np.ndarray, period: float, n_joints: int = 2, pose: bool = False) -> np.ndarray:
    """The metric vector (order of METRIC_KEYS) from a core's accumulators (``kernels.SUM_TASK_SQ`` ...).

    The two-link core's nine sums (n_joints = 2, a planar task: NaN orientation errors), or the core for URDF
    arms' eleven, whose last two are the orientation error's (``_chain_loop_kernels.SUM_ANGLE_SQ``,
    ``MAX_ANGLE``), used for a ``pose`` task.
    """
    count = sums[kernels.SAMPLES]
    rms_angle = max_angle = np.nan
    if pose:
        rms_angle, max_angle = np.sqrt(sums[kernels.N_METRIC_SUMS] / count), sums[kernels.N_METRIC_SUMS + 1]
    values = {
        "rms_task_error_m": np.sqrt(sums[kernels.SUM_TASK_SQ] / count), "max_task_error_m": sums[kernels.MAX_TASK],
        "rms_path_error_m": np.sqrt(sums[kernels.SUM_PATH_SQ] / count), "max_path_error_m": sums[kernels.MAX_PATH],
        "rms_orientation_error_rad": rms_angle, "max_orientation_error_rad": max_angle,
        "max_abs_voltage_V": sums[kernels.MAX_ABS_U],
        "rms_voltage_V": np.sqrt(sums[kernels.SUM_U_SQ] / (n_joints * count)),
        "voltage_total_variation_V": sums[kernels.TOTAL_VARIATION],
        "saturated_fraction": sums[kernels.SATURATED] / count,
        "final_time_s": (count - 1) * period, "steps": count - 1,
    }  # fmt: skip
    return np.array([values[key] for key in METRIC_KEYS])


def _trial_kernel(work: dict[str, Any], seed: int) -> tuple:
    """The kernel and its trailing arguments for one trial with measurement noise: its own noise (N + 1, 4)."""
    options = _trial_options(work["built"].options, seed)
    return kernels.kernel_for(
        work["base_pack"], work["nominal_pack"], options, work["baseline"], compiled.law_of(work["built"].controller)
    )


@dataclass(frozen=True, eq=False)
class TrialPlants:
    """The sampled true plants of some trials, ready for a core: what a trial's outcome needs besides the controller.

    They depend on the scenario's plant, ``[uncertainty]``, path, initial state and reference model, not on the
    controller's gains, so one set serves every gain set a tuner tries on the same trials.
    """

    values: np.ndarray  # (n, P) sampled parameter values, SI units
    packs: np.ndarray  # (n, K) the plants packed for the two-link core ((n, 0) for another core)
    initial_states: list[np.ndarray]
    reference_of: np.ndarray  # (n,) index into references, -1: the scenario's own reference trajectory
    references: list[np.ndarray]
    paths: list[np.ndarray]
    substeps: np.ndarray  # (n,) int


def sample_trial_plants(work: dict[str, Any], seeds: np.ndarray) -> TrialPlants:
    """The sampled plants of the trials with these seeds (shape (n,), uint64) for :func:`_run_trials`."""
    sampler: _Sampler = work["sampler"]
    count = seeds.size
    values = np.array([sampler.sample(int(seed)) for seed in seeds]).reshape(count, -1)
    plants: list[ElectricallyDrivenArm] = []
    initial_states: list[np.ndarray] = []
    references: list[np.ndarray] = []
    paths: list[np.ndarray] = []
    reference_of = np.full(count, -1, dtype=np.int64)
    if work["readable"] is None:  # the two-link core: the plants as the core takes them
        plants = [sampled_plant(work["built"].plant, sampler.labels, row) for row in values]
        for i in range(count):
            x0 = _initial_state(work, plants[i])
            reference, path_samples = _trial_reference(work, plants[i], x0)
            initial_states.append(x0)
            if reference is not work["reference"]:
                reference_of[i] = len(references)
                references.append(reference)
                paths.append(path_samples)
    options = work["built"].options
    substeps = np.array([compiled.substeps_for(plant, options) for plant in plants], dtype=np.int64)
    packs = np.array([compiled.pack_plant(plant) for plant in plants]) if plants else np.empty((count, 0))
    return TrialPlants(
        values=values, packs=packs, initial_states=initial_states, reference_of=reference_of, references=references,
        paths=paths, substeps=substeps,
    )  # fmt: skip


def _run_trials(
    work: dict[str, Any], seeds: np.ndarray, sampled: TrialPlants | None = None
) -> list[tuple[np.ndarray, np.ndarray, int, float]]:
    """(sampled values, metrics (len(METRIC_KEYS),), status code, failure time) per trial; no time series kept.

    Trials that share a reference trajectory and a sub-step count run together in batches of up
    to ``_BATCH``; a trial's numbers do not depend on its batch. With measurement noise every
    trial runs alone, since the core takes one noise sequence per batch and each trial draws its own.
    ``sampled``: these trials' plants, sampled before (for another gain set of the same scenario).
    """
    options = work["built"].options
    count = seeds.size
    if sampled is None:
        sampled = sample_trial_plants(work, seeds)
    values = sampled.values
    if work["readable"] is not None:
        return [_run_trial_alone(work, row, int(seed)) for row, seed in zip(values, seeds, strict=True)]
    noisy = _is_noisy(options)
    packs = sampled.packs
    initial_states, references, paths = sampled.initial_states, sampled.references, sampled.paths
    reference_of, substeps = sampled.reference_of, sampled.substeps
    outcomes: list = [None] * count
    groups: dict[tuple[int, bool], list[int]] = {}
    for i in range(count):
        groups.setdefault((int(substeps[i]), reference_of[i] < 0), []).append(i)
    size = work["built"].plant.state_size
    limit = work["limit"]
    for (group_substeps, shared), members in groups.items():
        batch_size = _BATCH if shared and not noisy else 1
        for start in range(0, len(members), batch_size):
            batch = np.array(members[start : start + batch_size])
            if shared:
                batch_references, batch_paths = work["reference"][None], work["path_samples"][None]
            else:
                batch_references, batch_paths = (
                    references[reference_of[batch[0]]][None],
                    paths[reference_of[batch[0]]][None],
                )
            sums = np.zeros((batch.size, kernels.N_METRIC_SUMS))
            status = np.zeros(batch.size, dtype=np.int64)
            samples = np.zeros(batch.size, dtype=np.int64)
            finals = np.empty((batch.size, size))
            kernel, flags = _trial_kernel(work, int(seeds[batch[0]])) if noisy else work["kernel"]
            kernel(
                (np.ascontiguousarray(packs[batch]), work["nominal_pack"][None, :]), work["controller"],
                (batch_references, batch_paths, np.zeros(batch.size, dtype=np.int64)),
                (options.period, group_substeps, limit, float(options.max_joint_speed),
                 float(options.singularity_threshold)),
                np.ascontiguousarray(np.array([initial_states[i] for i in batch])),
                (work["samples_logged"], work["empty2"], work["empty2"], work["empty_z"], sums, status, samples,
                 finals),
                *flags,
            )  # fmt: skip
            for j, index in enumerate(batch):
                if status[j] != kernels.STATUS_OK:
                    outcomes[index] = (
                        values[index],
                        np.full(len(METRIC_KEYS), np.nan),
                        int(status[j]),
                        samples[j] * options.period,
                    )
                else:
                    outcomes[index] = (values[index], _metrics_row(sums[j], options.period), kernels.STATUS_OK, np.nan)
    return outcomes


def _run_trial_alone(work: dict[str, Any], values: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, int, float]:
    """One trial that the two-link core does not run: on the core for URDF arms where it applies, else readable."""
    built = work["built"]
    sampler: _Sampler = work["sampler"]
    plant = sampled_plant(built.plant, sampler.labels, values)
    x0 = _initial_state(work, plant)
    arguments = dict(
        plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=x0, options=_trial_options(built.options, seed),
    )  # fmt: skip
    if work["chain"]:  # no time series: the core accumulates the metrics
        from edrm.simulation._compiled_chain import chain_trial_metrics

        code, failure_time, sums = chain_trial_metrics(**arguments)
        if code != kernels.STATUS_OK:
            return values, np.full(len(METRIC_KEYS), np.nan), code, failure_time
        row = _metrics_row(sums, built.options.period, plant.n_joints, pose=plant.arm.n_task == 6)
        return values, row, kernels.STATUS_OK, np.nan
    try:
        result = simulate_closed_loop(**arguments, engine="readable")
    except SimulationError as error:
        code = kernels.STATUS_SINGULAR if isinstance(error, SingularityError) else kernels.STATUS_RUNAWAY
        if "non-finite" in error.reason:
            code = kernels.STATUS_NONFINITE_STATE
        return values, np.full(len(METRIC_KEYS), np.nan), code, error.time
    metrics = result.metrics()
    return values, np.array([metrics[key] for key in METRIC_KEYS], dtype=float), kernels.STATUS_OK, np.nan


def _worker_init(scenario: Scenario, corrective: bool | None) -> None:
    """Build a worker's work from the scenario (it arrives pickled under "spawn")."""
    # Ctrl-C reaches the whole process group: the parent alone decides, and stops the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORK.clear()
    _WORK.update(_prepare(scenario, corrective, checked=True))


def _run_chunk(indices: np.ndarray, seeds: np.ndarray) -> tuple[np.ndarray, list]:
    return indices, _run_trials(_WORK, seeds)


# -- a chunk as a pure function of its arguments (a Dask task: on any worker, of any study) ---------------------
_CELL_WORK: OrderedDict[str, dict[str, Any]] = OrderedDict()
#: Scenario works a process keeps (each holds a reference trajectory: kilobytes to a few megabytes).
_CACHE_SIZE = 32


def announce_work_compilation(work: dict[str, Any]) -> None:
    """Before any trial of ``work`` (:func:`_prepare`'s) runs: the compile notice of its core, or the readable notice.

    Called in the client process, before the workers start compiling the same core.
    """
    if work["chain"]:
        from edrm.simulation._compiled_chain import announce_core, preflight

        built = work["built"]
        announce_core(built.controller)
        # a ControlLaw: its first sample checked and its loop compiled here, before the workers (which then load it)
        preflight(
            plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options,
        )  # fmt: skip
    elif work["readable"] is None:
        built = work["built"]
        if compiled.law_of(built.controller) is not None:  # as preflight above, on the two-link core
            compiled.preflight_two_link(
                work["kernel"][0], plant=built.plant, controller=built.controller, path=built.path,
                reference_model=built.reference_model, initial_state=built.initial_state, options=built.options,
            )  # fmt: skip
        else:
            announce_compilation(work["kernel"][0])
    else:
        compiled.notice_fallback(work["readable"])


def _cell_work(scenario: Scenario, corrective: bool | None, key: str | None) -> dict[str, Any]:
    """``_prepare``'s work for a scenario, built once per process (keyed by the scenario's JSON)."""
    key = f"{scenario.model_dump_json()}|{corrective}" if key is None else f"{key}|{corrective}"
    work = _CELL_WORK.get(key)
    if work is None:
        # checked=True: the client built the scenario (and checked its path) before it sent any chunk
        work = _prepare(scenario, corrective, checked=True)
        _CELL_WORK[key] = work
        while len(_CELL_WORK) > _CACHE_SIZE:  # a long sweep over many cells does not grow a worker's memory
            _CELL_WORK.popitem(last=False)
    else:
        _CELL_WORK.move_to_end(key)
    return work


def chunk_outcomes(
    scenario: Scenario, seeds: np.ndarray, corrective: bool | None = None, cache_key: str | None = None
) -> dict[str, Any]:
    """The trials of one chunk: a pure function of the scenario and the trials' seeds (shape (n,), uint64).

    Returns the column data: ``parameter_names`` (tuple of P str), ``parameters`` (n, P), ``metrics``
    (n, len(METRIC_KEYS)), ``codes`` (n,) int64 and ``failure_time`` (n,) s. ``cache_key`` is the scenario's
    JSON when the caller has it (it saves serialising the scenario again per chunk).
    """
    work = _cell_work(scenario, corrective, cache_key)
    outcomes = _run_trials(work, np.asarray(seeds, dtype=np.uint64))
    n_parameters = len(work["sampler"].labels)
    return {
        "parameter_names": tuple(work["sampler"].labels),
        "parameters": np.array([o[0] for o in outcomes], dtype=float).reshape(len(outcomes), n_parameters),
        "metrics": np.array([o[1] for o in outcomes], dtype=float).reshape(len(outcomes), len(METRIC_KEYS)),
        "codes": np.array([o[2] for o in outcomes], dtype=np.int64),
        "failure_time": np.array([o[3] for o in outcomes], dtype=float),
    }


# -- the public API ------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, eq=False)
class MonteCarloResult:
    """A Monte Carlo study: one row per trial.

    A study interrupted by Ctrl-C (:class:`edrm.errors.StudyInterrupted`) holds only the N trials
    that finished, in trial order; ``trial_indices`` says which of the ``requested`` ones they are.

    Attributes
    ----------
    scenario : Scenario
        The scenario studied (its ``[uncertainty]`` declares the sampling).
    seed : int
        The study's seed ``S``.
    trial_seeds : numpy.ndarray, shape (N,), uint64
        Each row's own seed (trial i: ``SeedSequence(S).spawn(requested)[i]``); :func:`monte_carlo_trial` re-runs one.
    parameter_names : tuple of str
        Sampled parameters, motor ones per joint (``R_1``, ``R_2``, ...).
    parameters : numpy.ndarray, shape (N, P)
        Sampled values, SI units.
    metrics : numpy.ndarray, shape (N, len(METRIC_KEYS))
        Metrics in the order of :data:`edrm.analysis.METRIC_KEYS`; NaN for failed trials, and for the
        orientation errors of a task without orientation (every task but a pose).
    status : numpy.ndarray of str, shape (N,)
        "ok", "diverged" or "singular".
    reason : numpy.ndarray of str, shape (N,)
        Why a failed trial stopped ("" for ok).
    failure_time_s : numpy.ndarray, shape (N,)
        When it stopped, s (NaN for ok).
    corrective : bool
        Whether the corrective term was on.
    interrupted : bool
        True when the study was stopped (Ctrl-C) before every trial finished.
    requested : int
        Trials asked for (default: N).
    trial_indices : numpy.ndarray, shape (N,), int
        Each row's trial number in ``0 .. requested - 1`` (default: ``0 .. N - 1``).
    """

    scenario: Scenario
    seed: int
    trial_seeds: np.ndarray
    parameter_names: tuple[str, ...]
    parameters: np.ndarray
    metrics: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    failure_time_s: np.ndarray
    corrective: bool
    interrupted: bool = False
    requested: int | None = None
    trial_indices: np.ndarray | None = None

    def __post_init__(self) -> None:
        # frozen: the defaults that depend on the rows are filled in here
        if self.trial_indices is None:
            object.__setattr__(self, "trial_indices", np.arange(self.trial_seeds.size))
        if self.requested is None:
            object.__setattr__(self, "requested", int(self.trial_seeds.size))

    @property
    def trials(self) -> int:
        """Number of rows (trials finished; all requested ones unless interrupted)."""
        return int(self.trial_seeds.size)

    @property
    def failures(self) -> int:
        """Number of trials that stopped early."""
        return int(np.count_nonzero(self.status != "ok"))

    def metric(self, key: str) -> np.ndarray:
        """One metric column, shape (N,)."""
        if key not in METRIC_KEYS:
            raise KeyError(f"{key!r} is not a metric; metrics: {', '.join(METRIC_KEYS)}")
        return self.metrics[:, METRIC_KEYS.index(key)]

    def columns(self) -> dict[str, np.ndarray]:
        """The table as named columns: trial, seed, status, reason, failure_time_s, parameters, metrics."""
        trial = cast(np.ndarray, self.trial_indices)  # never None: __post_init__ fills it in
        table: dict[str, np.ndarray] = {
            "trial": trial, "seed": self.trial_seeds, "status": self.status, "reason": self.reason,
            "failure_time_s": self.failure_time_s,
        }  # fmt: skip
        table.update({name: self.parameters[:, i] for i, name in enumerate(self.parameter_names)})
        table.update({key: self.metrics[:, i] for i, key in enumerate(METRIC_KEYS)})
        ok = self.status == "ok"
        steps = [int(v) if good else "" for v, good in zip(table["steps"], ok, strict=True)]
        table["steps"] = np.array(steps, dtype=object)
        return table

    def to_csv(self, path: Any) -> None:
        """Write one row per trial (see :meth:`columns`); a NaN (a failed trial, a metric the task lacks) is empty."""
        table = self.columns()
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(table)
            for row in zip(*table.values(), strict=True):
                writer.writerow([_csv_value(value) for value in row])

    def summary(self) -> dict[str, Any]:
        """count, failures (with their reasons) and median, 95th percentile and max of each metric over ok trials.

        ``count`` is the number of rows; ``requested`` the trials asked for and ``interrupted``
        whether the study stopped early (then ``count < requested``). A metric no ok trial has a value of (the
        orientation errors of a task without orientation: NaN in :attr:`metrics`) has None for each statistic.
        """
        ok = self.status == "ok"
        reasons: dict[str, int] = {}
        for status, reason in zip(self.status[~ok], self.reason[~ok], strict=True):
            reasons[f"{status}: {reason}"] = reasons.get(f"{status}: {reason}", 0) + 1
        statistics = {}
        for i, key in enumerate(METRIC_KEYS):
            column = self.metrics[ok, i]
            column = column[~np.isnan(column)]  # NaN: a metric the task does not have (the orientation errors)
            statistics[key] = (
                {
                    "median": float(np.median(column)),
                    "p95": float(np.percentile(column, 95)),
                    "max": float(np.max(column)),
                }
                if column.size
                else {"median": None, "p95": None, "max": None}
            )
        return {
            "scenario": self.scenario.name, "seed": self.seed, "corrective": self.corrective, "count": self.trials,
            "requested": self.requested, "interrupted": self.interrupted,
            "failures": self.failures, "failure_reasons": reasons, "metrics": statistics,
        }  # fmt: skip

    def worst_trial(self, key: str = "rms_task_error_m") -> int:
        """Row of the worst trial: the first failed one, else the largest ``key`` (trial ``trial_indices[row]``)."""
        failed = np.flatnonzero(self.status != "ok")
        if failed.size:
            return int(failed[0])
        return int(np.argmax(self.metric(key)))


def _csv_value(value: Any) -> Any:
    if isinstance(value, (float, np.floating)):
        return "" if np.isnan(value) else repr(float(value))
    return value.item() if isinstance(value, np.generic) else value


def _check_study_arguments(scenario: Any, trials: Any, seed: Any, workers: Any) -> None:
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials <= 0:
        raise ConfigError(f"trials: {trials!r} is not allowed; a whole number > 0 is required")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: {seed!r} is not allowed; a whole number >= 0 is required")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1):
        raise ConfigError(
            f"workers: {workers!r} is not allowed; a whole number >= 1 (or None for all cores) is required"
        )


def with_uncertainty(scenario: Scenario, *, spread: float | None = None, distribution: str | None = None) -> Scenario:
    """``scenario`` with every declared uncertain parameter given this spread and/or distribution."""
    if spread is None and distribution is None:
        return scenario
    table = {}
    for name, declared in scenario.uncertainty.parameters.items():
        entry: dict[str, Any] = {
            "distribution": distribution or declared.distribution,
            "spread": declared.spread if spread is None else spread,
        }
        if entry["distribution"] == "normal" and declared.distribution == "normal":
            entry.update({k: v for k, v in (("lower", declared.lower), ("upper", declared.upper)) if v is not None})
        table[name] = entry
    try:
        return scenario.with_({"uncertainty.parameters": table})
    except ConfigError as error:  # one line naming the argument, not one per parameter under "with_()"
        reasons = dict.fromkeys(line.strip().removeprefix("- ").split(" is not allowed; ", 1)[-1]
                                for line in str(error).splitlines()[1:] if line.strip())  # fmt: skip
        if distribution is None:
            given = f"spread: {spread!r}"
        elif spread is None:
            given = f"distribution: {distribution!r}"
        else:
            given = f"spread: {spread!r} with distribution {distribution!r}"
        raise ConfigError(f"{given} is not allowed; " + "; ".join(reasons)) from None


def _check_start_method(start_method: Any) -> str:
    """The start method to use: the one given (validated) or fork where available, else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if start_method is None:
        return "fork" if "fork" in methods else "spawn"
    if start_method not in methods:
        raise ConfigError(
            f"start_method: {start_method!r} is not allowed; on this platform use one of "
            f"{', '.join(map(repr, methods))} (or None for the default)"
        )
    return str(start_method)


def _check_chunk_size(chunk_size: Any) -> None:
    if chunk_size is None:
        return
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ConfigError(f"_chunk_size: {chunk_size!r} is not allowed; a whole number >= 1 (or None) is required")


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the worker processes now (not after their current chunk)."""
    # the executor has no public way to end running workers; _processes (pid -> Process) and the manager
    # thread are CPython's. shutdown(wait=False) forgets the manager thread, which also reaps the workers:
    # it is joined here, else a worker it is reaping can still look alive when this returns.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()
    if manager is not None:
        manager.join()
    pool.shutdown(wait=True)


def monte_carlo(
    scenario: Scenario,
    *,
    trials: int,
    seed: int = 0,
    workers: int | None = None,
    corrective: bool | None = None,
    spread: float | None = None,
    distribution: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    start_method: str | None = None,
    scheduler: str | None = None,
    connect_timeout: float = 10.0,
    _chunk_size: int | None = None,
    _engine: DaskEngine | None = None,
) -> MonteCarloResult:
    """Run ``trials`` closed loops, each on a true plant sampled from ``scenario.uncertainty``.

    The controller keeps the scenario's nominal model; only metrics are kept, so memory does not
    grow with the horizon. Trials run on the compiled core, spread over ``workers`` processes;
    the table is the same, bit for bit, whatever the number of workers, the start method and the
    chunking.

    Parameters
    ----------
    scenario : Scenario
    trials : int
        Number of trials N (> 0).
    seed : int
        The study's seed S (>= 0): trial i uses ``SeedSequence(S).spawn(N)[i]``, for its sampled
        plant and, with ``[sensors]`` noise, for its own measurement noise (:func:`trial_noise_seed`).
    workers : int, optional
        Processes (default: all cores).
    corrective : bool, optional
        Override ``controller.corrective`` (False: the ablation).
    spread, distribution : optional
        Override the spread (and the distribution, "uniform" or "normal") of every parameter the
        scenario declares uncertain, e.g. ``spread=0.5`` for +/-50 %; validated like the file.
    progress : callable, optional
        ``progress(done, total)`` in trials, after each finished chunk.
    start_method : str, optional
        How worker processes start: one of ``multiprocessing.get_all_start_methods()`` (default:
        "fork" where available, else "spawn"). Each worker rebuilds its work from the scenario,
        so "spawn" and "forkserver" work too.
    scheduler : str, optional
        A running Dask scheduler's address (``tcp://host:port``): the chunks run as tasks on its workers
        (then ``workers`` and ``start_method`` are not used; ``workers`` must be None).
    connect_timeout : float
        Seconds to wait for ``scheduler`` (> 0).
    _chunk_size : int, optional
        Trials per task sent to a worker (private: for tests; a kernel batch lies within a chunk).
    _engine : DaskEngine, optional
        An open connection to ``scheduler`` to use (and leave open): several studies share one (private).

    Returns
    -------
    MonteCarloResult
        A trial that diverges or reaches a singularity is recorded with its reason; the study goes on.

    Raises
    ------
    ConfigError
        Invalid arguments, or ``scheduler`` not reachable within ``connect_timeout``.
    StudyError
        With ``scheduler``: a chunk's task failed, or the workers running it kept dying.
    StudyInterrupted
        On Ctrl-C (KeyboardInterrupt): the workers are stopped at once (with ``scheduler``: the
        outstanding tasks are cancelled) and ``partial`` holds a :class:`MonteCarloResult` of the
        trials that finished (``interrupted=True``).
    """
    _check_study_arguments(scenario, trials, seed, workers)
    _check_chunk_size(_chunk_size)
    check_engine_arguments(workers, scheduler, connect_timeout, in_process=False)
    method = _check_start_method(start_method)
    scenario = with_uncertainty(scenario, spread=spread, distribution=distribution)
    work = _prepare(scenario, corrective)  # validates everything before any work starts
    count = int(trials)
    n_parameters = len(work["sampler"].labels)
    processes = min((os.cpu_count() or 1) if workers is None else int(workers), count)
    # one worker runs the trials in this process (below), which starts no worker process
    local = 0 if scheduler is not None or _engine is not None or processes == 1 else processes
    require_study_memory(
        [MemoryPart("--trials", count, trial_bytes(n_parameters), "each trial's sampled parameters and metrics"),
         worker_part(local, None if workers is None else int(workers))],
        study="a Monte Carlo study",
        hint="run fewer trials (studies of other seeds add up), or a sweep, which stores its trials on disk",
    )  # fmt: skip
    announce_work_compilation(work)
    seeds = trial_seeds(int(seed), count)
    parameters = np.empty((count, n_parameters))
    metrics = np.empty((count, len(METRIC_KEYS)))
    codes = np.empty(count, dtype=np.int64)
    failure_time = np.empty(count)
    finished = np.zeros(count, dtype=bool)
    engine = _engine
    if engine is None and scheduler is not None:
        engine = open_engine(None, scheduler, connect_timeout)
    if engine is not None:
        workers = engine.workers()
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    workers = max(1, min(workers, count))
    chunk = max(1, min(512, count // (workers * 8) or 1)) if _chunk_size is None else int(_chunk_size)
    chunks = [np.arange(start, min(start + chunk, count)) for start in range(0, count, chunk)]

    def store(indices: np.ndarray, outcomes: list) -> None:
        for index, (values, row, code, time) in zip(indices, outcomes, strict=True):
            parameters[index], metrics[index], codes[index], failure_time[index] = values, row, code, time
            finished[index] = True  # last, so that a row interrupted half-stored is not kept

    def result(rows: np.ndarray, interrupted: bool) -> MonteCarloResult:
        return MonteCarloResult(
            scenario=work["scenario"], seed=int(seed), trial_seeds=seeds[rows], parameter_names=work["sampler"].labels,
            parameters=parameters[rows], metrics=metrics[rows],
            status=np.array([STATUS_NAMES[c] for c in codes[rows]], dtype=str),
            reason=np.array([FAILURE_REASONS[c] for c in codes[rows]], dtype=str), failure_time_s=failure_time[rows],
            corrective=bool(work["scenario"].controller.corrective), interrupted=interrupted, requested=count,
            trial_indices=rows,
        )  # fmt: skip

    done = 0
    try:
        if engine is not None:
            try:
                key = work["scenario"].model_dump_json()
                jobs = [
                    (f"montecarlo-{indices[0]}-{indices[-1] + 1}", (work["scenario"], seeds[indices], None, key))
                    for indices in chunks
                ]
                for index, outcome, error in engine.run(chunk_outcomes, jobs):
                    indices = chunks[index]
                    if error is not None:
                        raise StudyError(
                            f"Monte Carlo study: the chunk of trials {indices[0]}..{indices[-1]} failed on the "
                            f"scheduler's workers: {type(error).__name__}: {error}"
                        ) from error
                    columns = (outcome[name] for name in ("parameters", "metrics", "codes", "failure_time"))
                    store(indices, [(v, m, int(c), float(t)) for v, m, c, t in zip(*columns, strict=True)])
                    done += indices.size
                    if progress is not None:
                        progress(done, count)
            finally:
                if engine is not _engine:
                    engine.close()
        elif workers == 1:
            _WORK.clear()
            _WORK.update(work)
            for indices in chunks:
                store(*_run_chunk(indices, seeds[indices]))
                done += indices.size
                if progress is not None:
                    progress(done, count)
        else:
            pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context(method), initializer=_worker_init,
                initargs=(work["scenario"], None),
            )  # fmt: skip
            try:
                futures = [pool.submit(_run_chunk, indices, seeds[indices]) for indices in chunks]
                for future in as_completed(futures):
                    indices, outcomes = future.result()
                    store(indices, outcomes)
                    done += indices.size
                    if progress is not None:
                        progress(done, count)
            except BaseException:
                _stop_pool(pool)
                raise
            pool.shutdown(wait=True)
    except KeyboardInterrupt:
        partial = result(np.flatnonzero(finished), interrupted=True)
        raise StudyInterrupted(
            f"Monte Carlo study interrupted: {partial.trials} of {count} trials finished", partial=partial
        ) from None
    return result(np.arange(count), interrupted=False)


@dataclass(frozen=True, kw_only=True)
class TrialOutcome:
    """One trial re-run alone: its sampled parameters, metrics (None if it failed) and status."""

    seed: int
    parameters: dict[str, float]
    metrics: Metrics | None
    status: str
    reason: str
    failure_time_s: float


def monte_carlo_trial(scenario: Scenario, *, seed: int, corrective: bool | None = None) -> TrialOutcome:
    """Re-run one trial from its own seed (a value of ``MonteCarloResult.trial_seeds``): gives its row.

    The same sampled plant and, with ``[sensors]`` noise, the same noise (:func:`trial_noise_seed`).
    """
    _check_study_arguments(scenario, 1, int(seed) if isinstance(seed, (int, np.integer)) else seed, 1)
    work = _prepare(scenario, corrective)
    values, row, code, time = _run_trials(work, np.array([int(seed)], dtype=np.uint64))[0]
    metrics: Metrics | None = None
    if code == kernels.STATUS_OK:
        fields: dict[str, Any] = {
            key: (int(v) if key == "steps" else float(v)) for key, v in zip(METRIC_KEYS, row, strict=True)
        }
        metrics = Metrics(**fields)
    return TrialOutcome(
        seed=int(seed), parameters=dict(zip(work["sampler"].labels, map(float, values), strict=True)), metrics=metrics,
        status=STATUS_NAMES[code], reason=FAILURE_REASONS[code], failure_time_s=float(time),
    )  # fmt: skip


def resimulate_trial(scenario: Scenario, *, seed: int, corrective: bool | None = None) -> SimulationResult:
    """The full time series of one trial (for its figures), on the same sampled plant with the same noise.

    Raises
    ------
    DivergenceError, SingularityError
        If the trial fails; ``partial_result`` holds what was computed.
    """
    work = _prepare(scenario, corrective)
    sampler: _Sampler = work["sampler"]
    values = sampler.sample(int(seed))
    built = work["built"]
    plant = sampled_plant(built.plant, sampler.labels, values)
    x0 = _initial_state(work, plant)
    return simulate_closed_loop(
        plant=plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=x0, options=_trial_options(built.options, int(seed)),
        name=f"{work['scenario'].name}, trial seed {int(seed)}",
    )  # fmt: skip


__all__ = [
    "MonteCarloResult", "TrialOutcome", "monte_carlo", "monte_carlo_trial", "resimulate_trial", "trial_noise_seed",
    "trial_seeds",
]  # fmt: skip
