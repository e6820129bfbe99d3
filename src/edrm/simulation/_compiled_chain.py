"""Dispatch to the compiled core for URDF arms: export the chains, run the loop, unpack the result.

The loop (:func:`edrm.simulation._chain_loop_kernels.run_chain`) covers the paper's controller and the
inverse-dynamics PD on an electrically driven URDF arm, quasi-static or with inductance, with joint
friction, step or sinusoidal load torques, a voltage limit and computation delay, on any path (the
reference model's solution and the path are computed here, as the readable path computes them). Anything
else (sensor models, the other baselines, continuous-time control) runs on the readable path with a notice.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from edrm.actuators import DCMotor
from edrm.control import InverseDynamicsPD, ReferenceModel, TaskSpaceRobustController
from edrm.models import ElectricallyDrivenArm, JointFriction, NoLoad, SinusoidalLoad, StepLoad
from edrm.simulation._options import SimulationOptions, require_memory
from edrm.simulation._result import SimulationResult
from edrm.trajectories import Path

_CONTROLLERS = (TaskSpaceRobustController, InverseDynamicsPD)
#: A controller the compiled core for URDF arms runs (:func:`chain_unsupported_reason` checks).
ChainController = TaskSpaceRobustController | InverseDynamicsPD


def chain_unsupported_reason(
    *, plant: ElectricallyDrivenArm, controller: Any, path: Path, options: SimulationOptions
) -> str | None:
    """Why this closed loop cannot run on the compiled core for URDF arms, or None if it can."""
    from edrm.models import UrdfArm

    if type(plant) is not ElectricallyDrivenArm or type(plant.arm) is not UrdfArm:
        return "the plant's arm is not a URDF arm"
    if type(controller) not in _CONTROLLERS:
        return (
            f"the controller is a {type(controller).__name__} (the compiled core for URDF arms has the paper's "
            "controller and the inverse-dynamics PD)"
        )
    model = controller.model
    if type(model) is not ElectricallyDrivenArm or type(model.arm) is not UrdfArm:
        return "the controller's model is not a URDF arm"
    if model.has_inductance:
        return "the controller's model has inductance"
    if type(plant.friction) is not JointFriction:
        return f"the plant's friction is a {type(plant.friction).__name__}"
    if type(plant.load) not in (NoLoad, StepLoad, SinusoidalLoad):
        return f"the plant's load is a {type(plant.load).__name__} (user code runs on the readable path)"
    if options.control_mode != "sampled":
        return "continuous-time control runs on the readable path"
    if options.has_sensor_model:
        return "sensor models on a URDF arm run on the readable path"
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


_announced = False


def _announce_chain_compilation() -> None:
    """Say so when numba compiles the core for URDF arms (first use after install); later processes load it."""
    global _announced
    if _announced:
        return
    _announced = True
    from pathlib import Path as FilePath

    from edrm.simulation import _chain_loop_kernels

    try:  # numba picks the cache folder (beside the source, or a user cache where that is read-only)
        cache = FilePath(_chain_loop_kernels.run_chain._cache._cache_path)
    except AttributeError:  # a numba without this (private) attribute: the usual place
        cache = FilePath(_chain_loop_kernels.__file__).parent / "__pycache__"
    if not any(cache.glob("_chain_loop_kernels.run_chain-*.nbi")):
        print(
            "edrm: compiling the simulation core for URDF arms with numba (first use after install; it is cached "
            "for later runs and serves every robot)...",
            file=sys.stderr,
        )


def _disturbance_arrays(plant: ElectricallyDrivenArm) -> tuple[np.ndarray, int, np.ndarray]:
    """The plant's friction (3, n) and load (kind, parameters) as the loop reads them (``_plant_derivative``)."""
    n = plant.n_joints
    friction = plant._joint_friction
    frictions = np.zeros((3, max(n, 2)))
    frictions[0, :n], frictions[1, :n] = friction.viscous, friction.coulomb
    frictions[2, 0], frictions[2, 1] = friction.velocity_scale, 0.0 if friction.is_zero else 1.0
    load = plant.load
    parameters = np.zeros(n + 2)
    if isinstance(load, StepLoad):
        parameters[:n], parameters[n] = load.level, load.start_time
        return frictions, 1, parameters
    if isinstance(load, SinusoidalLoad):
        parameters[:n], parameters[n], parameters[n + 1] = load.amplitude, load.frequency, load.phase
        return frictions, 2, parameters
    return frictions, 0, parameters


def _motor_arrays(plant: ElectricallyDrivenArm) -> np.ndarray:
    """R, L, Km, Kb, Jm, B, r per joint, shape (7, n), in :meth:`DCMotor.parameter_names` order."""
    names = DCMotor.parameter_names()
    assert names == ("R", "L", "Km", "Kb", "Jm", "B", "r"), names  # the loop reads the rows in this order
    return np.ascontiguousarray(np.array([getattr(plant, name) for name in names], dtype=float))


def simulate_chain(
    *,
    plant: ElectricallyDrivenArm,
    controller: ChainController,
    path: Path,
    reference_model: ReferenceModel,
    initial_state: np.ndarray,
    options: SimulationOptions,
    name: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """``simulate_closed_loop`` on the compiled core for URDF arms (same arguments, same result and errors)."""
    from edrm.simulation._chain import export_chain
    from edrm.simulation._chain_loop_kernels import run_chain
    from edrm.simulation._compiled import controller_arrays, substeps_for
    from edrm.simulation._kernels import STATUS_NONFINITE_VOLTAGE, STATUS_OK
    from edrm.simulation._simulator import SINGLE_RUN_MEMORY_HINT, compiled_failure, readable_columns

    require_memory(
        options, columns=readable_columns(plant, controller, options), what="the run's logged arrays",
        hint=SINGLE_RUN_MEMORY_HINT,
    )  # fmt: skip
    _announce_chain_compilation()
    n, m = plant.n_joints, plant.arm.n_task
    periods = options.control_periods
    times = np.arange(periods + 1) * options.period
    x0 = np.ascontiguousarray(initial_state, dtype=float)
    h0 = plant.arm.forward_kinematics(x0[:n])
    reference, path_samples = _reference(reference_model, path, times, h0)
    a0, a1, mu, a_d, b_d, corrective = controller_arrays(controller, options.period, reference_model)
    p = a_d.shape[0]
    samples = periods + 1
    log_x, log_h = np.zeros((samples + 1, x0.size)), np.zeros((samples, m))
    log_u, log_z = np.zeros((samples, n)), np.zeros((samples, m * p))
    arm = plant.arm
    scale = float(arm.max_reach) if arm.task == "pose" else 1.0  # type: ignore[attr-defined]
    status, filled = run_chain(
        export_chain(arm), _motor_arrays(plant), export_chain(controller.model.arm),  # type: ignore[arg-type]
        _motor_arrays(controller.model), np.ascontiguousarray(a0, dtype=float), np.ascontiguousarray(a1, dtype=float),
        np.ascontiguousarray(mu, dtype=float), np.ascontiguousarray(a_d, dtype=float),
        np.ascontiguousarray(b_d, dtype=float), bool(corrective), reference, path_samples, options.period,
        substeps_for(plant, options), np.inf if options.voltage_limit is None else float(options.voltage_limit),
        float(options.max_joint_speed), float(options.singularity_threshold), scale, bool(options.computation_delay),
        *_disturbance_arrays(plant), x0, log_x, log_h, log_u, log_z,
    )  # fmt: skip
    status, filled = int(status), int(filled)
    result = SimulationResult(
        t=times[:filled], q=log_x[:filled, :n], qd=log_x[:filled, n : 2 * n], h=log_h[:filled],
        hd=reference[:filled, :m], path=path_samples[:filled], u=log_u[:filled],
        currents=log_x[:filled, 2 * n : 3 * n] if plant.has_inductance else None, controller_state=log_z[:filled],
        name=name, voltage_limit=options.voltage_limit, task_axes=arm.task_axis_names, joint_names=arm.joint_names,
    )  # fmt: skip
    if status != STATUS_OK:
        failure = compiled_failure(
            nonfinite_voltage=status == STATUS_NONFINITE_VOLTAGE, plant=plant, options=options,
            t=filled * options.period, state=log_x[filled].copy(),
            otherwise="a linear solve failed (singular Jacobian)",
        )  # fmt: skip
        raise type(failure)(failure.reason, time=failure.time, state=failure.state, partial_result=result)
    if progress is not None:
        progress(periods, periods)
    return result
