"""Dispatch to the compiled core: packing built-in parts into arrays, unpacking the results."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from edrm.control import (
    ActiveDisturbanceRejectionController,
    Controller,
    FourierAdaptiveController,
    InverseDynamicsPD,
    ReferenceModel,
    SlidingModeController,
    TaskSpaceRobustController,
    TimeDelayEstimationController,
)
from edrm.control._law import LawController
from edrm.models import ElectricallyDrivenArm, JointFriction, NoLoad, SinusoidalLoad, StepLoad, TwoLinkPlanarArm
from edrm.plants import plant_engine
from edrm.simulation import _kernels as kernels
from edrm.simulation._compile_notice import announce_compilation
from edrm.simulation._options import SINGLE_RUN_USE_FACTOR, SimulationOptions, require_memory
from edrm.simulation._result import SimulationResult
from edrm.trajectories import CirclePath, Path, PointPath

_LOAD_TYPES = (NoLoad, StepLoad, SinusoidalLoad)
_COMPILED_CONTROLLERS = (
    TaskSpaceRobustController, InverseDynamicsPD, SlidingModeController, TimeDelayEstimationController,
    ActiveDisturbanceRejectionController, FourierAdaptiveController, LawController,
)  # fmt: skip
#: A controller the compiled core runs: one of ``_COMPILED_CONTROLLERS``, as :func:`unsupported_reason` checks.
CompiledController = (
    TaskSpaceRobustController
    | InverseDynamicsPD
    | SlidingModeController
    | TimeDelayEstimationController
    | ActiveDisturbanceRejectionController
    | FourierAdaptiveController
    | LawController
)
_notified: set[str] = set()
#: Fewest control periods per kernel call when a run reports progress (about 100 calls per run
#: otherwise): a call costs tens of microseconds, 10,000 periods a few milliseconds.
_SEGMENT_PERIODS_MIN = 10_000
_reference_cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _unsupported_model(model: ElectricallyDrivenArm, role: str) -> str | None:
    if type(model) is not ElectricallyDrivenArm:
        return f"the {role} is a {type(model).__name__}, not an ElectricallyDrivenArm"
    if type(model.arm) is not TwoLinkPlanarArm:
        return f"the {role}'s arm is a {type(model.arm).__name__} (the compiled core has the two-link planar arm)"
    if type(model.friction) is not JointFriction:
        return f"the {role}'s friction is a {type(model.friction).__name__}"
    if type(model.load) not in _LOAD_TYPES:
        return f"the {role}'s load is a {type(model.load).__name__}"
    return None


def unsupported_reason(
    *, plant: ElectricallyDrivenArm, controller: Any, path: Path, options: SimulationOptions
) -> str | None:
    """Why this closed loop cannot run on the compiled core, or None if it can."""
    reason = _unsupported_model(plant, "plant")
    if reason:
        return reason
    if type(controller) not in _COMPILED_CONTROLLERS:
        return f"the controller is a {type(controller).__name__} (user code runs on the readable path)"
    reason = _unsupported_model(controller.model, "controller's model")
    if reason:
        return reason
    if controller.model.has_inductance:
        return "the controller's model has inductance"
    if isinstance(controller, SlidingModeController) and controller.boundary_layer is not None:
        if np.ptp(controller.boundary_layer) != 0.0:
            return "the sliding-mode controller has one boundary layer per axis (the compiled core takes one for both)"
    if type(path) not in (CirclePath, PointPath):
        return f"the path is a {type(path).__name__} (user code runs on the readable path)"
    if path.n_task != 2:
        return f"the path has {path.n_task} coordinates (the compiled core has the two-link arm's x-y task)"
    if not plant_engine(options.plant_engine).compiled:  # the registry says which engines the cores integrate
        return f"simulation.plant_engine = {options.plant_engine!r} (the compiled cores integrate edrm's plant)"
    if options.control_mode != "sampled":
        return "continuous-time control runs on the readable path"
    return None


def notice_fallback(reason: str) -> None:
    """One line on stderr, once per reason and process."""
    if reason not in _notified:
        _notified.add(reason)
        print(f"edrm: using the readable Python simulator: {reason}", file=sys.stderr)


def pack_plant(model: ElectricallyDrivenArm) -> np.ndarray:
    """The pack (see :mod:`edrm.simulation._kernels`) of a built-in electrically driven arm."""
    pack = np.zeros(kernels.PACK_SIZE)
    arm = cast(TwoLinkPlanarArm, model.arm)  # the built-in arm: unsupported_reason() refuses any other
    pack[kernels.ARM_L1 : kernels.ARM_GRAVITY + 1] = (arm.l1, arm.l2, arm.m1, arm.m2 + arm.payload_mass, arm.gravity)
    friction = model._joint_friction
    for offset, vector in (
        (kernels.MOTOR_R, model.R), (kernels.MOTOR_L, model.L), (kernels.MOTOR_KM, model.Km),
        (kernels.MOTOR_KB, model.Kb), (kernels.MOTOR_JM, model.Jm), (kernels.MOTOR_B, model.B),
        (kernels.MOTOR_GEAR, model.r),
        (kernels.FRICTION_VISCOUS, friction.viscous), (kernels.FRICTION_COULOMB, friction.coulomb),
    ):  # fmt: skip
        pack[offset : offset + 2] = vector
    pack[kernels.FRICTION_SCALE] = friction.velocity_scale
    limit = model.current_limit
    pack[kernels.MOTOR_CURRENT_LIMIT : kernels.MOTOR_CURRENT_LIMIT + 2] = np.inf if limit is None else limit
    load = model.load
    if isinstance(load, StepLoad):
        pack[kernels.LOAD_KIND] = kernels.LOAD_STEP
        pack[kernels.LOAD_PARAMETERS : kernels.LOAD_PARAMETERS + 3] = (*load.level, load.start_time)
    elif isinstance(load, SinusoidalLoad):
        pack[kernels.LOAD_KIND] = kernels.LOAD_SINUSOID
        pack[kernels.LOAD_PARAMETERS : kernels.LOAD_PARAMETERS + 4] = (*load.amplitude, load.frequency, load.phase)
    return pack


def path_code(path: Path) -> tuple[int, np.ndarray]:
    """(kind, parameters) of a built-in path for the compiled core."""
    if isinstance(path, CirclePath):
        return kernels.PATH_CIRCLE, np.array([*path.center, path.radius, path.angular_rate, path.phase])
    return kernels.PATH_POINT, np.array(cast(PointPath, path).target, dtype=float)


def reference_trajectory(
    reference_model: ReferenceModel, path: Path, options: SimulationOptions, h0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """[hd, hd'] (N + 1, 4) and Vd (N + 1, 2) on the control grid, from the compiled solver.

    Raises
    ------
    ConfigError
        Before any work, when these (N + 1) x 6 values do not fit in memory: a Monte Carlo study
        keeps them (and only metrics besides), so this is its memory check.
    """
    require_memory(
        options, columns=6, what="the reference trajectory ([hd, hd'] and Vd at every sample)",
        hint="shorten simulation.duration or lower simulation.control_rate",
    )  # fmt: skip
    period = options.period
    key = (tuple(reference_model.a0), tuple(reference_model.a1), period)
    operators = _reference_cache.get(key)
    if operators is None:
        propagator = reference_model.propagator(period)
        operators = (propagator.transition, propagator.kernels, propagator.node_offsets)
        _reference_cache[key] = operators
    kind, parameters = path_code(path)
    reference = np.empty((options.control_periods + 1, 4))
    path_samples = np.empty((options.control_periods + 1, 2))
    kernels.solve_reference(
        *operators, kind, parameters, period, np.concatenate((h0, np.zeros(2))), reference, path_samples
    )
    return reference, path_samples


def baseline_arrays(controller: Any, period: float) -> tuple:
    """(kind, gains, matrices, state size, anti-windup code, anti-windup input) of a controller for the core.

    The first four describe a baseline controller (see ``_baseline_command``); the last two its anti-windup
    (:func:`windup_arrays`). A ControlLaw's tuple has two more entries, its packed gains and its initial state
    (``_kernels.make_two_link_law_core``).
    """
    if isinstance(controller, LawController):  # its own kernel; the law handles its windup itself
        empty = (np.zeros(1), np.zeros((2, 1, 5)))
        state = np.ascontiguousarray(controller.initial_state(), dtype=float)
        return (
            kernels.KIND_LAW, *empty, controller.n_states, kernels.WINDUP_NONE, np.zeros((2, 1)), controller.gains,
            state,
        )  # fmt: skip
    return (*_baseline(controller, period), *windup_arrays(controller, period))


def windup_arrays(controller: Any, period: float, m: int = 2) -> tuple[int, np.ndarray]:
    """The core's ``WINDUP_*`` code of the controller's anti-windup, and its input matrix.

    For back-calculation of the paper's filter and the PID integral, the matrix is the zero-order-hold input
    ``G_d`` of ``-K e`` (shape (m, p), m task axes); zeros otherwise. The code is NONE where no state can wind up (no
    corrective term, ``ki = 0``, a controller without states).
    """
    if not controller.anti_windup_active:
        return kernels.WINDUP_NONE, np.zeros((m, 1))
    mode = controller.anti_windup.mode
    code = kernels.WINDUP_BACK_CALCULATION if mode == "back-calculation" else kernels.WINDUP_CONDITIONAL
    if isinstance(controller, (TaskSpaceRobustController, InverseDynamicsPD)):
        return code, np.ascontiguousarray(controller.corrective_arrays(period)[3])
    return code, np.zeros((m, 1))


def _baseline(controller: Any, period: float) -> tuple:
    empty = (np.zeros(1), np.zeros((2, 1, 5)))
    if isinstance(controller, (TaskSpaceRobustController, InverseDynamicsPD)):
        return (kernels.KIND_PROPOSED, *empty, 0)
    if isinstance(controller, SlidingModeController):
        # one boundary layer for both axes: unsupported_reason sends per-axis layers to the readable path
        phi = 0.0 if controller.boundary_layer is None else float(np.ravel(controller.boundary_layer)[0])
        gains = np.concatenate(
            (_axes(controller.surface_slope), _axes(controller.bound), _axes(controller.linear_gain), [phi])
        )
        return (kernels.KIND_SMC, gains, empty[1], 0)
    if isinstance(controller, TimeDelayEstimationController):
        controller.require_period(period)
        gains = np.concatenate((_axes(controller.kp), _axes(controller.kd), [controller.period]))
        return (kernels.KIND_TDE, gains, empty[1], controller.n_states)
    if isinstance(controller, ActiveDisturbanceRejectionController):
        kp, kd = controller.controller_gains
        return (kernels.KIND_ADRC, np.concatenate((_axes(kp), _axes(kd))), controller.discrete_observer(period), 6)
    # FourierAdaptiveController: exact update factors of its leaky adaptation law
    sigma = _axes(controller.leakage)
    matrices = np.zeros((2, 1, 5))
    matrices[:, 0, 0], matrices[:, 0, 1] = controller.leakage_factors(period)
    gains = np.concatenate((
        _axes(controller.surface_slope), _axes(controller.gain), _axes(controller.adaptation_rate), sigma,
        [controller.base_frequency, controller.harmonics],
    ))  # fmt: skip
    return (kernels.KIND_FOURIER, gains, matrices, controller.n_states)


def per_axis(value: ArrayLike, m: int) -> np.ndarray:
    """A controller's gain (scalar or shape (m,)) as a float vector of shape (m,)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (m,)).astype(float)


def _axes(value: ArrayLike) -> np.ndarray:
    return per_axis(value, 2)


def controller_arrays(controller: Controller, period: float, reference_model: ReferenceModel | None = None) -> tuple:
    """(a0, a1, mu, A_d, B_d, corrective) of the paper's controller for the core.

    :class:`InverseDynamicsPD` is the paper's controller with ``mu = [ki, 0, 0]`` and p = 1: its
    integral, updated as ``z + T xi``, is the exact zero-order-hold integrator. The arrays are always
    writable copies: numba compiles a kernel once per signature, and a read-only array (a frozen
    controller's own) is another signature than a writable one, minutes of compilation more.
    """
    a0, a1, mu, transition, input_vector, corrective = _controller_arrays(controller, period, reference_model)
    return (*(np.array(array, dtype=float, order="C") for array in (a0, a1, mu, transition, input_vector)), corrective)


def _controller_arrays(controller: Controller, period: float, reference_model: ReferenceModel | None) -> tuple:
    if isinstance(controller, InverseDynamicsPD):  # the paper's law with mu = [ki, 0, 0] and p = 1
        mu, transition, input_vector, _ = controller.corrective_arrays(period)
        corrective = bool(controller.integral_gain > 0.0)
    elif isinstance(controller, TaskSpaceRobustController):
        mu, transition, input_vector, _ = controller.corrective_arrays(period)
        corrective = bool(controller.corrective)
    else:  # a baseline: only the reference model's a0, a1 are used
        assert reference_model is not None, "a baseline controller's arrays need the reference model"
        return (
            np.ascontiguousarray(reference_model.a0), np.ascontiguousarray(reference_model.a1),
            np.zeros((reference_model.n_task, 3)),
            np.ones((1, 1)), np.array([period]), False,
        )  # fmt: skip
    return controller.a0, controller.a1, mu, transition, input_vector, corrective


def substeps_for(plant: ElectricallyDrivenArm, options: SimulationOptions) -> int:
    """RK4 steps per control period, as the readable path chooses them."""
    return options.integration_substeps(float(np.min(plant.L / plant.R)) if plant.has_inductance else 0.0)


def compiled_columns(plant: ElectricallyDrivenArm, controller: Controller, options: SimulationOptions) -> int:
    """float64 values :func:`simulate_compiled` allocates per control sample.

    The logs (state, h, u, controller states), the reference trajectory ([hd, hd'], Vd), the
    result's time vector and, with a sensor model, the measurement noise (4 per sample).
    """
    return plant.state_size + 2 + 2 + controller.n_states + 6 + 1 + (4 if options.has_sensor_model else 0)


def law_of(controller: Controller) -> LawController | None:
    """``controller`` if it is a :class:`~edrm.control.LawController`, else None (``_kernels.kernel_for``'s ``law``)."""
    return controller if isinstance(controller, LawController) else None


def preflight_two_link(
    kernel: Any, *, plant: ElectricallyDrivenArm, controller: LawController, path: Path,
    reference_model: ReferenceModel, initial_state: np.ndarray, options: SimulationOptions,
) -> None:  # fmt: skip
    """Before a ControlLaw's run or study on the two-link core: its first sample checked, its kernel compiled.

    Once per process and law (here, not in every worker); a run of two periods compiles the kernel.

    Raises
    ------
    ConfigError
        For voltages of the wrong shape or not finite on the first sample, or a law numba cannot compile.
    """
    import dataclasses

    from numba.core.errors import NumbaError

    from edrm.errors import SimulationError
    from edrm.simulation._compiled_chain import law_compile_error, require_first_sample

    x0 = np.ascontiguousarray(initial_state, dtype=float)
    require_first_sample(controller, plant, path, reference_model, x0)  # as the URDF loop's preflight
    if kernel.overloads:
        return
    announce_compilation(kernel, law=controller.kind)
    short = dataclasses.replace(options, duration=2.0 * options.period)
    try:
        simulate_compiled(
            plant=plant, controller=controller, path=path, reference_model=reference_model, initial_state=x0,
            options=short, checked=True,
        )  # fmt: skip
    except NumbaError as error:
        raise law_compile_error(controller, error) from None
    except SimulationError:  # compiled; the run itself reports why it stops
        pass


def simulate_compiled(
    *,
    plant: ElectricallyDrivenArm,
    controller: CompiledController,
    path: Path,
    reference_model: ReferenceModel,
    initial_state: np.ndarray,
    options: SimulationOptions,
    name: str = "",
    progress: Callable[[int, int], None] | None = None,
    checked: bool = False,
) -> SimulationResult:
    """``simulate_closed_loop`` on the compiled core (same arguments, same result and errors).

    ``checked``: a ControlLaw's :func:`preflight_two_link` has been done (it calls this with True).
    """
    from edrm.simulation._simulator import SINGLE_RUN_MEMORY_HINT, compiled_failure

    require_memory(
        options, columns=compiled_columns(plant, controller, options), what="the run's logged arrays",
        hint=SINGLE_RUN_MEMORY_HINT, use_factor=SINGLE_RUN_USE_FACTOR,
    )  # fmt: skip
    plant_pack, nominal_pack = pack_plant(plant), pack_plant(controller.model)
    baseline = baseline_arrays(controller, options.period)
    kernel, flags = kernels.kernel_for(plant_pack, nominal_pack, options, baseline, law_of(controller))
    if isinstance(controller, LawController) and not checked:
        preflight_two_link(kernel, plant=plant, controller=controller, path=path, reference_model=reference_model,
                           initial_state=initial_state, options=options)  # fmt: skip
    elif not isinstance(controller, LawController):
        announce_compilation(kernel)
    periods = options.control_periods
    h0 = plant.arm.forward_kinematics(initial_state[:2])
    reference, path_samples = reference_trajectory(reference_model, path, options, h0)
    samples = periods + 1
    size = plant.state_size
    n_filter = controller.n_states
    log_x, log_h, log_u, log_z = (
        np.empty((samples, size)),
        np.empty((samples, 2)),
        np.empty((samples, 2)),
        np.empty((samples, n_filter)),
    )
    sums = np.zeros((1, kernels.N_METRIC_SUMS))
    status_out, samples_out, final_states = (
        np.zeros(1, dtype=np.int64),
        np.zeros(1, dtype=np.int64),
        np.empty((1, size)),
    )
    limit = np.inf if options.voltage_limit is None else float(options.voltage_limit)
    gains = controller_arrays(controller, options.period, reference_model)
    # A long run is cut into segments so that progress can be reported between kernel calls; the
    # kernel carries its state across them, so the numbers do not depend on the cut (test_limits.py).
    segment = periods + 1 if progress is None else max(_SEGMENT_PERIODS_MIN, math.ceil(periods / 100))
    carry = np.zeros((1, kernels.carry_width(gains[3].shape[0], baseline[3])))
    start = 0
    while start <= periods:
        stop = min(start + segment, periods + 1)
        kernel(
            (plant_pack[None, :], nominal_pack[None, :]), gains,
            (reference[None], path_samples[None], np.zeros(1, dtype=np.int64)),
            (options.period, substeps_for(plant, options), limit, float(options.max_joint_speed),
             float(options.singularity_threshold)),
            np.ascontiguousarray(initial_state, dtype=float)[None, :],
            (log_x, log_h, log_u, log_z, sums, status_out, samples_out, final_states), *flags[:-1],
            (start, stop, carry),
        )  # fmt: skip
        if status_out[0] != kernels.STATUS_OK:
            break
        if progress is not None and stop < periods:  # the end is reported once, below
            progress(stop, periods)
        start = stop
    status, filled, final_state = int(status_out[0]), int(samples_out[0]), final_states[0]
    result = SimulationResult(
        t=np.arange(filled) * options.period, q=log_x[:filled, :2], qd=log_x[:filled, 2:4], h=log_h[:filled],
        hd=reference[:filled, :2], path=path_samples[:filled], u=log_u[:filled],
        currents=log_x[:filled, 4:6] if plant.has_inductance else None, controller_state=log_z[:filled], name=name,
        voltage_limit=options.voltage_limit, joint_names=plant.arm.joint_names,
        at_limit=None if plant.current_limit is None else plant.at_drive_limit(
            log_x[:filled, 2:4], log_u[:filled], options.voltage_limit, log_x[:filled, 4:6]
        ),
    )  # fmt: skip
    if status != kernels.STATUS_OK:
        failure = compiled_failure(
            nonfinite_voltage=status == kernels.STATUS_NONFINITE_VOLTAGE, plant=plant, options=options,
            t=filled * options.period, state=final_state,
            # the core's closed-form sigma ratio and numpy's SVD straddle the threshold
            otherwise=f"the Jacobian is near singular (sigma_min / sigma_max at simulation.singularity_threshold = "
            f"{options.singularity_threshold:g}; Assumption 1)",
        )  # fmt: skip
        raise type(failure)(failure.reason, time=failure.time, state=failure.state, partial_result=result)
    if progress is not None:
        progress(periods, periods)
    return result
