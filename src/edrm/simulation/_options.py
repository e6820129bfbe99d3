"""Options of the sampled-data simulator."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Literal

import numpy as np

from edrm._validation import require_non_negative, require_positive
from edrm.errors import ConfigError

#: Most RK4 steps per control period, as ``simulation.substeps`` allows (the schema's bound).
MAX_SUBSTEPS = 100_000


@dataclass(frozen=True, kw_only=True)
class SimulationOptions:
    """How a closed loop is simulated.

    Parameters
    ----------
    duration : float
        Horizon, s (> 0). The paper: 10 s.
    control_rate : float
        Controller sampling rate, Hz (> 0). Default 1 kHz.
    substeps : int
        Minimum number of RK4 steps per control period (>= 1). With armature inductance the
        simulator uses more where needed so that each step is at most half the fastest
        electrical time constant ``L / R`` (:meth:`integration_substeps`).
    control_mode : {"sampled", "continuous"}
        "sampled": zero-order hold on the voltages between control instants (a digital
        controller). "continuous": the controller is evaluated at every integrator stage and its
        states integrated beside the plant's, which approximates the paper's continuous analysis.
    voltage_limit : float or None
        Symmetric armature-voltage limit, V (> 0), or None for no limit (the paper).
    max_joint_speed : float
        A joint speed above this (rad/s) stops the run as diverged (runaway).
    singularity_threshold : float
        The run stops when ``sigma_min(J) / sigma_max(J)`` falls below this (Assumption 1).
    encoder_counts : int or None
        Joint encoder resolution, counts per joint revolution: the controller sees ``q`` rounded
        to ``2 pi / encoder_counts``. None: exact positions.
    position_noise, velocity_noise : float
        Standard deviations of white Gaussian noise added to the measured ``q`` (rad) and ``q'``
        (rad/s), one draw per control sample, from ``numpy.random.default_rng(noise_seed)``.
    noise_seed : int
        Seed of the measurement noise (>= 0).
    computation_delay : bool
        True: the voltages computed at a sample are applied from the next sample on (one sample of
        computation delay; zero volts during the first period).
    plant_engine : str
        What moves the true plant between samples: a name of :data:`edrm.plants.PLANT_ENGINES` (``"edrm"``,
        edrm's own model; ``"mujoco"``, the arm and motors as a MuJoCo model).

    Notes
    -----
    Sensor models and the delay are sampled-data effects: they need ``control_mode = "sampled"``.
    """

    duration: float = 10.0
    control_rate: float = 1000.0
    substeps: int = 1
    control_mode: Literal["sampled", "continuous"] = "sampled"
    voltage_limit: float | None = None
    max_joint_speed: float = 100.0
    singularity_threshold: float = 1e-3
    encoder_counts: int | None = None
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    noise_seed: int = 0
    computation_delay: bool = False
    plant_engine: str = "edrm"

    def __post_init__(self) -> None:
        from edrm.plants import plant_engine  # the registry names the allowed values

        plant_engine(self.plant_engine)
        require_positive("simulation.duration", self.duration)
        require_positive("simulation.control_rate", self.control_rate)
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool) or self.substeps < 1:
            raise ConfigError(f"simulation.substeps: {self.substeps!r} is not allowed; an integer >= 1 is required")
        if self.control_mode not in ("sampled", "continuous"):
            raise ConfigError(
                f"simulation.control_mode: {self.control_mode!r} is not allowed; use 'sampled' or 'continuous'"
            )
        if self.voltage_limit is not None:
            require_positive("simulation.voltage_limit", self.voltage_limit)
        require_positive("simulation.max_joint_speed", self.max_joint_speed)
        threshold = require_positive("simulation.singularity_threshold", self.singularity_threshold)
        if threshold >= 1.0:
            raise ConfigError(f"simulation.singularity_threshold: {threshold!r} is not allowed; it must lie in (0, 1)")
        if self.encoder_counts is not None and (
            isinstance(self.encoder_counts, bool) or not isinstance(self.encoder_counts, int) or self.encoder_counts < 1
        ):
            raise ConfigError(
                f"sensors.encoder_counts: {self.encoder_counts!r} is not allowed; a whole number >= 1 is required"
            )
        require_non_negative("sensors.position_noise", self.position_noise)
        require_non_negative("sensors.velocity_noise", self.velocity_noise)
        if isinstance(self.noise_seed, bool) or not isinstance(self.noise_seed, int) or self.noise_seed < 0:
            raise ConfigError(
                f"sensors.noise_seed: {self.noise_seed!r} is not allowed; a whole number >= 0 is required"
            )
        if self.control_mode == "continuous" and (self.has_sensor_model or self.computation_delay):
            raise ConfigError(
                "simulation.control_mode: 'continuous' cannot be combined with encoder quantisation, measurement "
                "noise or a computation delay (sampled-data effects); use 'sampled'"
            )
        if self.control_periods < 1:
            raise ConfigError(
                f"simulation.duration: {self.duration!r} s is shorter than one control period ({self.period:.3g} s)"
            )

    @property
    def has_sensor_model(self) -> bool:
        """True when the controller does not see the exact joint state."""
        return self.encoder_counts is not None or self.position_noise > 0.0 or self.velocity_noise > 0.0

    @property
    def encoder_resolution(self) -> float:
        """Quantisation step of the measured angles, rad (0 for exact positions)."""
        return 0.0 if self.encoder_counts is None else 2.0 * math.pi / self.encoder_counts

    def measurement_noise(self, n_joints: int) -> np.ndarray:
        """Noise added to the measured ``[q, q']`` at each control sample, shape (N + 1, 2 n), from ``noise_seed``."""
        rng = np.random.default_rng(self.noise_seed)
        scale = np.concatenate((np.full(n_joints, self.position_noise), np.full(n_joints, self.velocity_noise)))
        return rng.standard_normal((self.control_periods + 1, 2 * n_joints)) * scale

    @property
    def period(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate

    @property
    def control_periods(self) -> int:
        """Number of control periods in the horizon (the duration rounded to whole periods)."""
        return int(round(self.duration * self.control_rate))

    def integration_substeps(self, fastest_time_constant: float) -> int:
        """RK4 steps per control period for a plant whose fastest electrical time constant is given (s).

        ``0`` means no electrical dynamics (quasi-static model). Otherwise the step is kept at or
        below half the time constant, where RK4 is stable and accurate for the current transient.

        Raises
        ------
        ConfigError
            When that takes more than :data:`MAX_SUBSTEPS` steps per period (a time constant far
            below the control period: the run would not end).
        """
        if fastest_time_constant <= 0.0:
            return self.substeps
        steps = self.period / (0.5 * fastest_time_constant) - 1e-9
        if not steps <= MAX_SUBSTEPS:  # also inf, for a subnormal time constant
            raise ConfigError(
                f"motors.L, motors.R: the fastest electrical time constant L / R = {fastest_time_constant:.3g} s needs "
                f"{steps:.3g} RK4 steps per control period of {self.period:.3g} s (a step <= L / (2 R)); at most "
                f"{MAX_SUBSTEPS:,} are allowed: raise motors.L (or set it to 0, the quasi-static model) or raise "
                "simulation.control_rate"
            )
        return max(self.substeps, math.ceil(steps))


# -- memory: refuse a run whose arrays cannot fit, before any work ---------------------------------
#: Share of the memory available when a run starts that its estimate (:func:`require_memory`) may take; the
#: rest is left to the interpreter, its libraries and the machine's other programs.
MEMORY_SHARE = 0.5
#: A single run's estimate is its arrays times this: its results are used afterwards. ``SimulationResult.to_csv``
#: stacks the logged columns into one more table, the metrics and the figures take a few temporaries per curve
#: (a figure draws at most ``plotting._envelope.MAX_CURVE_POINTS`` points per curve, however long the run). The
#: peak resident memory of a whole ``edrm run`` (simulation, metrics, CSV and figures) above that of a short run
#: measured 2.1 times the arrays on ``paper`` at 1e5 Hz (tests/test_memory_estimate.py checks it stays below).
SINGLE_RUN_USE_FACTOR = 2.5
#: The budget where the available memory cannot be read (not Linux, no ``/proc/meminfo``): 4 GiB,
#: a quarter of a common 16 GiB machine.
FALLBACK_MEMORY_BYTES = 4 * 2**30
#: Arrays this small are accepted without asking the system (its files cost more to read than a 10 s
#: paper run's arrays take): any machine that runs Python has 64 MiB to spare.
ALWAYS_AFFORDABLE_BYTES = 64 * 2**20


def _read_number(path: str) -> int | None:
    try:
        text = FilePath(path).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return None
    return int(text) if text.isdigit() else None


def available_memory_bytes() -> int | None:
    """Memory this process can still allocate without swapping, bytes; None when it cannot be read.

    ``MemAvailable`` of ``/proc/meminfo``, lowered to what the process's cgroup (a container's
    memory limit, v2 or v1) leaves.
    """
    available = None
    try:
        for line in FilePath("/proc/meminfo").read_text(encoding="ascii").splitlines():
            if line.startswith("MemAvailable:"):
                available = int(line.split()[1]) * 1024
                break
    except (OSError, UnicodeDecodeError, ValueError, IndexError):
        available = None
    for limit_file, usage_file in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        limit, usage = _read_number(limit_file), _read_number(usage_file)
        if limit is not None and usage is not None and limit < 2**60:  # v1 writes a huge number for "no limit"
            left = max(limit - usage, 0)
            available = left if available is None else min(available, left)
            break
    if available is None and hasattr(os, "sysconf"):
        try:
            available = int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError):
            available = None
    return available


def memory_budget_bytes() -> int:
    """The most a run's arrays may take: :data:`MEMORY_SHARE` of :func:`available_memory_bytes`."""
    available = available_memory_bytes()
    return FALLBACK_MEMORY_BYTES if available is None else int(MEMORY_SHARE * available)


def _bytes_text(size: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} bytes"


def estimated_bytes(options: SimulationOptions, *, columns: int, use_factor: float = 1.0) -> int:
    """The memory estimate of (N + 1) x ``columns`` float64 arrays, times ``use_factor``, bytes."""
    return int((options.control_periods + 1) * columns * 8 * use_factor)


def require_memory(options: SimulationOptions, *, columns: int, what: str, hint: str, use_factor: float = 1.0) -> None:
    """Refuse a run whose (N + 1) x ``columns`` float64 arrays would not fit in memory, before it starts.

    Parameters
    ----------
    options : SimulationOptions
        The horizon and rate give N + 1 samples.
    columns : int
        Values per sample of everything the run allocates per sample (see the callers).
    what : str
        What these arrays are, for the message.
    hint : str
        What to do instead, for the message.
    use_factor : float
        The estimate is the arrays times this: :data:`SINGLE_RUN_USE_FACTOR` for a single run, whose result
        is written and drawn afterwards; 1 for arrays that are all there is.

    Raises
    ------
    ConfigError
        Naming ``simulation.duration`` and ``simulation.control_rate``, the estimated size and the budget
        (:func:`memory_budget_bytes`).
    """
    samples = options.control_periods + 1
    size = estimated_bytes(options, columns=columns, use_factor=use_factor)
    if size <= ALWAYS_AFFORDABLE_BYTES:
        return
    budget = memory_budget_bytes()
    if size > budget:
        using = f" x {use_factor:g} for writing and drawing them" if use_factor != 1.0 else ""
        raise ConfigError(
            f"simulation.duration, simulation.control_rate: {options.duration:g} s at {options.control_rate:g} Hz "
            f"is {samples:,} samples; {what} ({samples:,} samples x {columns} values x 8 bytes{using}) would take "
            f"{_bytes_text(size)}, more than this run may use ({_bytes_text(budget)}, "
            f"{MEMORY_SHARE:.0%} of the memory available now); {hint}"
        )
