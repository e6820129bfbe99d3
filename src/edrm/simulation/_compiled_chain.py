"""Dispatch to the compiled core for URDF arms: export the chains, run the loop, unpack the result.

The loop (:func:`edrm.simulation._chain_loop_kernels.run_chain`) covers every built-in controller on an
electrically driven URDF arm, quasi-static or with inductance, with joint friction, step or sinusoidal load
torques (on the plant and in the controller's model), a voltage limit, computation delay and the sensor
models (encoder quantisation, measurement noise), on any path (the reference model's solution, the path and
the noise are computed here, as the readable path computes them). Continuous-time control, user-written
controllers, loads and arms run on the readable path with a notice.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from edrm.actuators import DCMotor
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
from edrm.models import ElectricallyDrivenArm, JointFriction, NoLoad, SinusoidalLoad, StepLoad
from edrm.plants import plant_engine
from edrm.simulation._compile_notice import announce_compilation
from edrm.simulation._options import SINGLE_RUN_USE_FACTOR, SimulationOptions, require_memory
from edrm.simulation._result import SimulationResult
from edrm.trajectories import Path

#: The controllers the compiled core for URDF arms runs (exact types: a subclass may change the law).
_CONTROLLERS = (
    TaskSpaceRobustController, InverseDynamicsPD, SlidingModeController, TimeDelayEstimationController,
    ActiveDisturbanceRejectionController, FourierAdaptiveController,
)  # fmt: skip


def chain_unsupported_reason(
    *, plant: ElectricallyDrivenArm, controller: Any, path: Path, options: SimulationOptions
) -> str | None:
    """Why this closed loop cannot run on the compiled core for URDF arms, or None if it can."""
    from edrm.models import UrdfArm

    if type(plant) is not ElectricallyDrivenArm or type(plant.arm) is not UrdfArm:
        return "the plant's arm is not a URDF arm"
    from edrm.control._law import LawController

    if type(controller) not in _CONTROLLERS and type(controller) is not LawController:
        return (
            f"the controller is a {type(controller).__name__} (a Controller subclass runs on the readable path; a "
            "ControlLaw runs compiled)"
        )
    model = controller.model
    if type(model) is not ElectricallyDrivenArm or type(model.arm) is not UrdfArm:
        return "the controller's model is not a URDF arm"
    if model.has_inductance:
        return "the controller's model has inductance"
    for side, arm in (("plant", plant), ("controller's model", model)):
        if type(arm.friction) is not JointFriction:
            return f"the {side}'s friction is a {type(arm.friction).__name__}"
        if type(arm.load) not in (NoLoad, StepLoad, SinusoidalLoad):
            return f"the {side}'s load is a {type(arm.load).__name__} (user code runs on the readable path)"
    if not plant_engine(options.plant_engine).compiled:  # the registry says which engines the cores integrate
        return f"simulation.plant_engine = {options.plant_engine!r} (the compiled cores integrate edrm's plant)"
    if options.control_mode != "sampled":
        return "continuous-time control runs on the readable path"
    if _geometry(plant.arm) != _geometry(model.arm):
        return "the controller's model has another geometry than the plant (the compiled core shares it)"
    return None


def _geometry(arm: Any) -> tuple:
    """What the plant and the controller's model must share: everything but masses, gravity and the payload."""
    return (arm.urdf, arm.tip_frame, arm.joints, arm.locked, arm.task, arm.plane, arm.reference_orientation)


#: The last few reference trajectories, by what determines them: a Monte Carlo study's trials share one
#: (the path object is kept in the value, so its id cannot be reused by another path while it is cached).
_REFERENCE_CACHE: dict[tuple, tuple[Path, np.ndarray, np.ndarray]] = {}


def _reference(reference_model: ReferenceModel, path: Path, times: np.ndarray, h0: np.ndarray) -> tuple:
    """``[hd, hd']`` (N + 1, 2 m) and ``Vd`` (N + 1, m) on the control grid, as the readable path computes them."""
    key = (id(path), reference_model.a0.tobytes(), reference_model.a1.tobytes(), times.size, times[-1], h0.tobytes())
    cached = _REFERENCE_CACHE.get(key)
    if cached is not None and cached[0] is path:
        return cached[1], cached[2]
    m = h0.size
    reference = np.ascontiguousarray(reference_model.solve(path, times, np.concatenate((h0, np.zeros(m)))))
    samples = np.ascontiguousarray(path.positions(times))
    reference.setflags(write=False)
    samples.setflags(write=False)
    if len(_REFERENCE_CACHE) >= 4:
        _REFERENCE_CACHE.pop(next(iter(_REFERENCE_CACHE)))
    _REFERENCE_CACHE[key] = (path, reference, samples)
    return reference, samples


def _disturbance_arrays(arm: ElectricallyDrivenArm) -> tuple[np.ndarray, int, np.ndarray]:
    """The arm's friction (3, n) and load (kind, parameters) as the loop reads them (``add_joint_disturbances``)."""
    from edrm.simulation._chain_plant_kernels import LOAD_NONE, LOAD_SINUSOID, LOAD_STEP

    n = arm.n_joints
    friction = arm._joint_friction
    frictions = np.zeros((3, max(n, 2)))
    frictions[0, :n], frictions[1, :n] = friction.viscous, friction.coulomb
    frictions[2, 0], frictions[2, 1] = friction.velocity_scale, 0.0 if friction.is_zero else 1.0
    load = arm.load
    parameters = np.zeros(n + 2)
    if isinstance(load, StepLoad):
        parameters[:n], parameters[n] = load.level, load.start_time
        return frictions, LOAD_STEP, parameters
    if isinstance(load, SinusoidalLoad):
        parameters[:n], parameters[n], parameters[n + 1] = load.amplitude, load.frequency, load.phase
        return frictions, LOAD_SINUSOID, parameters
    return frictions, LOAD_NONE, parameters


def _motor_arrays(plant: ElectricallyDrivenArm) -> np.ndarray:
    """The motors' parameters and the drives' current limits per joint, shape (8, n).

    Rows: R, L, Km, Kb, Jm, B, r (:meth:`DCMotor.parameter_names` order), then the current limit (A; inf: none).
    """
    names = DCMotor.parameter_names()
    assert names == ("R", "L", "Km", "Kb", "Jm", "B", "r"), names  # the loop reads the rows in this order
    limit = np.full(plant.n_joints, np.inf) if plant.current_limit is None else plant.current_limit
    return np.ascontiguousarray(np.array([*(getattr(plant, name) for name in names), limit], dtype=float))


def _exported(arm: Any) -> Any:
    """``export_chain(arm)``, kept on the (frozen) arm: a run or a study exports each arm once (about 0.4 ms).

    The copy is not one of the arm's dataclass fields, so it does not travel when the arm is pickled.
    """
    from edrm.simulation._chain import export_chain

    chain = arm.__dict__.get("_exported_chain")
    if chain is None:
        chain = export_chain(arm)
        object.__setattr__(arm, "_exported_chain", chain)
    return chain


def _side(arm: ElectricallyDrivenArm) -> tuple:
    """``(ChainModel, motors, friction, load kind, load)`` of a plant or a controller's model for the loop."""
    return (_exported(arm.arm), _motor_arrays(arm), *_disturbance_arrays(arm))


def chain_control(controller: Controller, period: float, reference_model: ReferenceModel) -> tuple[tuple, np.ndarray]:
    """The ``control`` tuple of :mod:`edrm.simulation._chain_control_kernels` and the controller's initial state.

    Raises
    ------
    ConfigError
        For a time-delay estimation controller whose period is not the simulator's (as the readable path).
    """
    from edrm.simulation import _kernels as kernels
    from edrm.simulation._compiled import controller_arrays, windup_arrays
    from edrm.simulation._compiled import per_axis as _per_axis

    m = reference_model.n_task
    a0, a1, mu, a_d, b_d, corrective = controller_arrays(controller, period, reference_model)
    gains, extra, matrices = np.zeros((4, m)), np.zeros(2), np.zeros((m, 3, 5))
    kind = kernels.KIND_PROPOSED
    if isinstance(controller, SlidingModeController):
        kind = kernels.KIND_SMC
        layer = 0.0 if controller.boundary_layer is None else controller.boundary_layer
        for row, value in enumerate((controller.surface_slope, controller.bound, controller.linear_gain, layer)):
            gains[row] = _per_axis(value, m)
    elif isinstance(controller, TimeDelayEstimationController):
        controller.require_period(period)
        kind = kernels.KIND_TDE
        gains[0], gains[1], extra[0] = _per_axis(controller.kp, m), _per_axis(controller.kd, m), controller.period
    elif isinstance(controller, ActiveDisturbanceRejectionController):
        kind = kernels.KIND_ADRC
        kp, kd = controller.controller_gains
        gains[0], gains[1] = _per_axis(kp, m), _per_axis(kd, m)
        matrices = controller.discrete_observer(period)
    elif isinstance(controller, FourierAdaptiveController):
        kind = kernels.KIND_FOURIER
        gains[0], gains[1] = _per_axis(controller.surface_slope, m), _per_axis(controller.gain, m)
        gains[2] = _per_axis(controller.adaptation_rate, m)
        matrices[:, 0, 0], matrices[:, 0, 1] = controller.leakage_factors(period)  # the leaky law's exact update
        extra[0], extra[1] = controller.base_frequency, controller.harmonics
    control = (
        int(kind), *(np.ascontiguousarray(array, dtype=float) for array in (a0, a1, mu, a_d, b_d)), bool(corrective),
        np.ascontiguousarray(gains), extra, np.ascontiguousarray(matrices, dtype=float),
        *windup_arrays(controller, period, m),
    )  # fmt: skip
    if kind == kernels.KIND_PROPOSED:
        return control, np.zeros(0)
    return control, np.ascontiguousarray(controller.initial_state(), dtype=float)


def builtin_law_state(control: tuple, state0: np.ndarray, m: int, n: int) -> tuple:
    """The built-in law's state and work arrays (``edrm.simulation._chain_control_kernels.builtin_voltages``)."""
    p = control[4].shape[0]
    return (
        np.zeros(m * p), np.ascontiguousarray(state0, dtype=float).copy(), np.zeros(m), np.zeros(m),
        np.zeros(max(p, 1)), np.zeros(n), np.zeros((n, n)), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(m),
    )  # fmt: skip


def _law_inputs(controller: Controller, period: float, reference_model: ReferenceModel, m: int, n: int) -> tuple:
    """``(core, gains, law state)`` of the compiled loop for ``controller`` (a built-in or a ``LawController``)."""
    from edrm.control._law import LawController

    if isinstance(controller, LawController):
        from edrm.simulation._law_core import law_core, needs_refcounting

        state = controller.initial_state()
        core = law_core(controller.law, refcounting=needs_refcounting(controller))
        return core, controller.gains, (state.copy(), np.zeros(state.size))
    from edrm.simulation._chain_loop_kernels import run_chain

    control, state0 = chain_control(controller, period, reference_model)
    return run_chain, control, builtin_law_state(control, state0, m, n)


def _run(
    plant: ElectricallyDrivenArm, controller: Controller, path: Path, reference_model: ReferenceModel,
    x0: np.ndarray, options: SimulationOptions, logs: tuple | None,
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Run the loop: ``(status, samples done, sums, final state, [hd, hd'], Vd)``; ``logs`` None: no time series."""
    from edrm.simulation._chain_loop_kernels import N_CHAIN_SUMS
    from edrm.simulation._compiled import per_axis, substeps_for

    n = plant.n_joints
    periods = options.control_periods
    times = np.arange(periods + 1) * options.period
    h0 = plant.arm.forward_kinematics(x0[:n])
    reference, path_samples = _reference(reference_model, path, times, h0)
    m = h0.size
    core, gains, law_state = _law_inputs(controller, options.period, reference_model, m, n)
    sensing = options.has_sensor_model
    noise = options.measurement_noise(n) if sensing else np.zeros((0, 2 * n))
    empty = np.zeros((0, 1))
    log_x, log_h, log_u, log_z = (empty, empty, empty, empty) if logs is None else logs
    sums, final = np.zeros(N_CHAIN_SUMS), np.zeros(x0.size)
    arm = plant.arm
    scale = float(arm.max_reach) if arm.task == "pose" else 1.0  # type: ignore[attr-defined]
    reference_gains = tuple(np.ascontiguousarray(per_axis(value, m), dtype=float)
                            for value in (reference_model.a0, reference_model.a1))  # fmt: skip
    status, done = _call_core(
        core, controller, _side(plant), _side(controller.model), gains, law_state,  # type: ignore[attr-defined]
        (bool(sensing), float(options.encoder_resolution), np.ascontiguousarray(noise, dtype=float)), reference,
        path_samples, reference_gains, options.period, substeps_for(plant, options),
        np.inf if options.voltage_limit is None else float(options.voltage_limit), float(options.max_joint_speed),
        float(options.singularity_threshold), scale, bool(options.computation_delay), x0, logs is not None,
        log_x, log_h, log_u, log_z, sums, final,
    )  # fmt: skip
    return int(status), int(done), sums, final, reference, path_samples


def _call_core(core: Any, controller: Controller, *arguments: Any) -> tuple[int, int]:
    """``core(*arguments)``; for a ControlLaw, numba's compile error becomes a ConfigError naming the law's lines."""
    from edrm.control._law import LawController

    if not isinstance(controller, LawController):
        return core(*arguments)
    from numba.core.errors import NumbaError

    try:
        return core(*arguments)
    except NumbaError as error:
        raise law_compile_error(controller, error) from None


def law_compile_error(controller: Any, error: Exception) -> Exception:
    """The ConfigError for a ControlLaw (``controller``, a LawController) that numba cannot compile: its lines."""
    from edrm.errors import ConfigError
    from edrm.simulation._law_core import compile_error_summary

    return ConfigError(
        f"controller.kind: {controller.kind!r}: numba cannot compile the law: "
        f"{compile_error_summary(error, controller.law)}"
    )


def require_first_sample(
    controller: Any, plant: ElectricallyDrivenArm, path: Path, reference_model: ReferenceModel, x0: np.ndarray
) -> None:
    """A ConfigError naming the law when its voltages on the first sample are of the wrong shape or not finite."""
    from edrm.errors import ConfigError
    from edrm.simulation._law_core import first_sample_error

    problem = first_sample_error(controller, plant, path, reference_model, x0)
    if problem is not None:
        raise ConfigError(f"controller.kind: {controller.kind!r}: {problem}")


def preflight(
    *, plant: ElectricallyDrivenArm, controller: Controller, path: Path, reference_model: ReferenceModel,
    initial_state: np.ndarray, options: SimulationOptions,
) -> None:  # fmt: skip
    """Before a ControlLaw's run or study: its first sample checked, its loop compiled (here, once, not per worker).

    Raises
    ------
    ConfigError
        For voltages of the wrong shape or not finite on the first sample, or a law numba cannot compile.
    """
    from edrm.control._law import LawController

    if not isinstance(controller, LawController):
        return
    x0 = np.ascontiguousarray(initial_state, dtype=float)
    require_first_sample(controller, plant, path, reference_model, x0)
    announce_core(controller)
    short = dataclasses.replace(options, duration=2.0 * options.period)
    _run(plant, controller, path, reference_model, x0, short, None)


def announce_core(controller: Controller) -> None:
    """The compile notice of the loop ``controller`` runs in (the built-ins' or its ControlLaw's), if not cached."""
    from edrm.control._law import LawController

    if isinstance(controller, LawController):
        from edrm.simulation._law_core import law_core, needs_refcounting

        core = law_core(controller.law, refcounting=needs_refcounting(controller))
        announce_compilation(core, law=controller.kind)
        return
    from edrm.simulation._chain_loop_kernels import run_chain

    announce_compilation(run_chain)


def chain_trial_metrics(
    *, plant: ElectricallyDrivenArm, controller: Controller, path: Path, reference_model: ReferenceModel,
    initial_state: np.ndarray, options: SimulationOptions,
) -> tuple[int, float, np.ndarray]:  # fmt: skip
    """One run without time series (a Monte Carlo trial): ``(status code, failure time (s), metric sums)``.

    The sums are those of :func:`edrm.simulation._chain_loop_kernels.run_chain`; the failure time is NaN for a
    run that finished. Arguments as :func:`simulate_chain`'s (checked by the caller).
    """
    from edrm.simulation._kernels import STATUS_OK

    x0 = np.ascontiguousarray(initial_state, dtype=float)
    status, done, sums, _, _, _ = _run(plant, controller, path, reference_model, x0, options, None)
    return status, np.nan if status == STATUS_OK else done * options.period, sums


def simulate_chain(
    *,
    plant: ElectricallyDrivenArm,
    controller: Controller,
    path: Path,
    reference_model: ReferenceModel,
    initial_state: np.ndarray,
    options: SimulationOptions,
    name: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """``simulate_closed_loop`` on the compiled core for URDF arms (same arguments, same result and errors)."""
    from edrm.simulation._kernels import STATUS_NONFINITE_VOLTAGE, STATUS_OK
    from edrm.simulation._simulator import SINGLE_RUN_MEMORY_HINT, compiled_failure, readable_columns

    require_memory(
        options, columns=readable_columns(plant, controller, options), what="the run's logged arrays",
        hint=SINGLE_RUN_MEMORY_HINT, use_factor=SINGLE_RUN_USE_FACTOR,
    )  # fmt: skip
    announce_core(controller)
    preflight(
        plant=plant, controller=controller, path=path, reference_model=reference_model, initial_state=initial_state,
        options=options,
    )  # fmt: skip
    n, m = plant.n_joints, plant.arm.n_task
    samples = options.control_periods + 1
    x0 = np.ascontiguousarray(initial_state, dtype=float)
    log_x, log_h = np.zeros((samples, x0.size)), np.zeros((samples, m))
    log_u, log_z = np.zeros((samples, n)), np.zeros((samples, controller.n_states))
    status, filled, _, final, reference, path_samples = _run(
        plant, controller, path, reference_model, x0, options, (log_x, log_h, log_u, log_z)
    )
    arm = plant.arm
    times = np.arange(samples) * options.period
    result = SimulationResult(
        t=times[:filled], q=log_x[:filled, :n], qd=log_x[:filled, n : 2 * n], h=log_h[:filled],
        hd=reference[:filled, :m], path=path_samples[:filled], u=log_u[:filled],
        currents=log_x[:filled, 2 * n : 3 * n] if plant.has_inductance else None, controller_state=log_z[:filled],
        name=name, voltage_limit=options.voltage_limit, task_axes=arm.task_axis_names, joint_names=arm.joint_names,
        at_limit=None if plant.current_limit is None else plant.at_drive_limit(
            log_x[:filled, n : 2 * n], log_u[:filled], options.voltage_limit, log_x[:filled, 2 * n : 3 * n]
        ),
    )  # fmt: skip
    if status != STATUS_OK:
        failure = compiled_failure(
            nonfinite_voltage=status == STATUS_NONFINITE_VOLTAGE, plant=plant, options=options,
            t=filled * options.period, state=final, otherwise="a linear solve failed (singular Jacobian)",
        )  # fmt: skip
        raise type(failure)(failure.reason, time=failure.time, state=failure.state, partial_result=result)
    if progress is not None:
        progress(options.control_periods, options.control_periods)
    return result
