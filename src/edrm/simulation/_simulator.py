"""The closed-loop simulator: sampled-data control with zero-order hold; the plant moved by its engine (RK4)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np

from edrm.control import Controller, ReferenceModel, ReferencePropagator, ReferenceSample
from edrm.errors import ConfigError, DivergenceError, SimulationError, SingularityError
from edrm.models import ElectricallyDrivenArm, UrdfArm
from edrm.plants import plant_engine as _plant_engine
from edrm.plants._edrm_engine import substeps_for
from edrm.simulation._options import SINGLE_RUN_USE_FACTOR, SimulationOptions, require_memory
from edrm.simulation._result import SimulationResult
from edrm.trajectories import Path


@dataclass
class _Log:
    """Preallocated arrays, filled sample by sample; :meth:`result` keeps what was filled."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    h: np.ndarray
    hd: np.ndarray
    path: np.ndarray
    u: np.ndarray
    currents: np.ndarray | None
    controller_state: np.ndarray
    task_axes: tuple[str, ...] = ("x", "y")
    joint_names: tuple[str, ...] | None = None

    @classmethod
    def allocate(
        cls,
        samples: int,
        n: int,
        m: int,
        n_controller: int,
        with_currents: bool,
        *,
        task_axes: tuple[str, ...] = ("x", "y"),
        joint_names: tuple[str, ...] | None = None,
    ) -> _Log:
        return cls(
            t=np.empty(samples), q=np.empty((samples, n)), qd=np.empty((samples, n)),
            h=np.empty((samples, m)), hd=np.empty((samples, m)), path=np.empty((samples, m)),
            u=np.empty((samples, n)), currents=np.empty((samples, n)) if with_currents else None,
            controller_state=np.empty((samples, n_controller)), task_axes=task_axes, joint_names=joint_names,
        )  # fmt: skip

    def result(
        self, filled: int, name: str, voltage_limit: float | None, plant: ElectricallyDrivenArm | None = None
    ) -> SimulationResult:
        at_limit = None
        if plant is not None and plant.current_limit is not None:  # which samples were at either limit
            currents = None if self.currents is None else self.currents[:filled]
            at_limit = plant.at_drive_limit(self.qd[:filled], self.u[:filled], voltage_limit, currents)
        return SimulationResult(
            t=self.t[:filled], q=self.q[:filled], qd=self.qd[:filled], h=self.h[:filled], hd=self.hd[:filled],
            path=self.path[:filled], u=self.u[:filled],
            currents=None if self.currents is None else self.currents[:filled],
            controller_state=self.controller_state[:filled], name=name, voltage_limit=voltage_limit,
            task_axes=self.task_axes, joint_names=self.joint_names, at_limit=at_limit,
        )  # fmt: skip


def state_failure(
    plant: ElectricallyDrivenArm, options: SimulationOptions, t: float, x: np.ndarray
) -> SimulationError | None:
    """The error a run must stop with at state ``x`` (time ``t``), or None if the state is fine.

    Shared by the readable and the compiled path so that both report failures alike.
    """
    if not np.all(np.isfinite(x)):
        return DivergenceError("the plant state became non-finite", time=t, state=x)
    n = plant.n_joints
    speed = float(np.max(np.abs(x[n : 2 * n])))
    if speed > options.max_joint_speed:
        return DivergenceError(
            f"a joint speed of {speed:.4g} rad/s exceeded "
            f"simulation.max_joint_speed = {options.max_joint_speed:g} rad/s",
            time=t,
            state=x,
        )
    singular_values = np.linalg.svd(plant.arm.singularity_jacobian(x[:n]), compute_uv=False)
    ratio = float(singular_values[-1] / singular_values[0])
    if ratio < options.singularity_threshold:
        return SingularityError(
            f"the Jacobian is near singular (sigma_min / sigma_max = {ratio:.3g} < "
            f"simulation.singularity_threshold = {options.singularity_threshold:g}; Assumption 1)",
            time=t,
            state=x,
        )
    return None


#: What a single run should do instead when its arrays do not fit (the message of ``require_memory``).
SINGLE_RUN_MEMORY_HINT = (
    "shorten simulation.duration or lower simulation.control_rate (a Monte Carlo study, edrm.monte_carlo, "
    "keeps only metrics and no time series)"
)


def readable_columns(plant: ElectricallyDrivenArm, controller: Controller, options: SimulationOptions) -> int:
    """float64 values the readable path allocates per control sample (see :func:`simulate_closed_loop`).

    The log (t, q, q', h, hd, Vd, u, currents with inductance, controller states), the grid and the
    reference model's solution ([hd, hd'], Vd), the path at the 6 quadrature nodes per period with
    its times and one transient copy, and the measurement noise with a sensor model.
    """
    n, m = plant.n_joints, plant.arm.n_task
    log = 1 + 3 * n + 3 * m + (n if plant.has_inductance else 0) + controller.n_states
    reference = 1 + 2 * m + m + 6 + 2 * 6 * m
    return log + reference + (2 * n if options.has_sensor_model else 0)


def compiled_failure(
    *, nonfinite_voltage: bool, plant: ElectricallyDrivenArm, options: SimulationOptions, t: float, state: np.ndarray,
    otherwise: str,
) -> SimulationError:  # fmt: skip
    """The error a compiled core's stop maps to, as the readable path would raise it.

    ``otherwise`` is the reason when :func:`state_failure` finds nothing at ``state`` (the core stopped on a test
    that round-off puts on the other side of the threshold, or on a singular solve).
    """
    if nonfinite_voltage:
        return nonfinite_voltage_failure(t, state)
    failure = state_failure(plant, options, t, state)
    return failure if failure is not None else SingularityError(otherwise, time=t, state=state)


def nonfinite_voltage_failure(t: float, x: np.ndarray) -> DivergenceError:
    """The error for a controller whose voltages are not finite."""
    return DivergenceError("the controller produced non-finite voltages", time=t, state=x)


def simulate_closed_loop(
    *,
    plant: ElectricallyDrivenArm,
    controller: Controller,
    path: Path,
    reference_model: ReferenceModel,
    initial_state: np.ndarray,
    options: SimulationOptions,
    name: str = "",
    progress: Callable[[int, int], None] | None = None,
    engine: Literal["auto", "compiled", "readable"] = "auto",
) -> SimulationResult:
    """Simulate a voltage-controlled electrically driven arm tracking ``path``.

    The reference model (16) is solved exactly on the control grid from
    ``hd(0) = h(0)``, ``hd'(0) = 0``. At each control instant the controller is evaluated on the
    measured ``(q, q')``; in ``"sampled"`` mode its voltages are held (zero-order hold) while the
    plant is integrated by RK4 over the period, in ``"continuous"`` mode the controller is
    evaluated at every RK4 stage with its states integrated beside the plant's.

    Parameters
    ----------
    plant : ElectricallyDrivenArm
        The true system.
    controller : Controller
        Any controller following the :class:`~edrm.control.Controller` contract.
    path : Path
        The desired path ``Vd``.
    reference_model : ReferenceModel
        The desired closed-loop dynamics (16).
    initial_state : numpy.ndarray, shape (plant.state_size,)
        ``x(0)`` of the plant.
    options : SimulationOptions
        Horizon, rates, limits.
    name : str
        Label carried into the result.
    progress : callable, optional
        ``progress(done, total)`` in control periods, called about a hundred times per run.
    engine : {"auto", "compiled", "readable"}
        "compiled" runs the numba core (built-in arm, motors, paths and the paper's controller,
        sampled-data mode); "readable" the Python code documented here; "auto" (default) picks the
        compiled core when every part is built in and otherwise the readable path, with a
        one-line notice on stderr saying why. Both give the same numbers (to round-off). The compiled
        cores integrate edrm's own plant: with another ``options.plant_engine`` (MuJoCo) the run takes the
        readable loop, whose controller and reference model are these, and the engine moves the plant over
        each period (:mod:`edrm.plants`).

    Returns
    -------
    SimulationResult

    Raises
    ------
    DivergenceError, SingularityError
        When the state becomes non-finite, a joint runs away, or ``J`` becomes near singular;
        the error names the time and the state and carries the samples logged so far as
        ``partial_result``.
    ConfigError
        For inconsistent arguments, and before any work when the logged arrays would not fit in
        memory (:func:`~edrm.simulation._options.require_memory`: half the memory available).
    """
    if engine not in ("auto", "compiled", "readable"):
        raise ConfigError(f"engine: {engine!r} is not allowed; use 'auto', 'compiled' or 'readable'")
    for argument, value, kind in (
        ("plant", plant, ElectricallyDrivenArm), ("controller", controller, Controller), ("path", path, Path),
        ("reference_model", reference_model, ReferenceModel), ("options", options, SimulationOptions),
    ):  # fmt: skip
        if not isinstance(value, kind):
            raise ConfigError(f"{argument}: a {kind.__name__} is required, got {type(value).__name__}")
    if progress is not None and not callable(progress):
        raise ConfigError(
            f"progress: {progress!r} is not allowed; a callable progress(done, total) or None is required"
        )
    try:
        x = np.array(initial_state, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"initial_state: {initial_state!r} is not allowed; {plant.state_size} numbers are required"
        ) from None
    if x.shape != (plant.state_size,):
        raise ConfigError(
            f"initial_state: shape {x.shape} is not allowed; the plant's state has shape ({plant.state_size},)"
        )
    n, m = plant.n_joints, plant.arm.n_task
    if path.n_task != m or reference_model.n_task != m:
        raise ConfigError(
            f"path / reference model: {path.n_task} and {reference_model.n_task} task axes; the arm has {m}"
        )
    controller.require_control_mode(options.control_mode)  # e.g. a ControlLaw's states: refused, never frozen
    plant_engine = _plant_engine(options.plant_engine)
    reason = plant_engine.unsupported_reason(plant, options)
    if reason is not None:
        raise ConfigError(reason)
    if engine == "compiled" and not plant_engine.compiled:
        raise ConfigError(
            f"engine: 'compiled' is not available here: simulation.plant_engine = {plant_engine.name!r} runs on the "
            "readable loop (the compiled cores integrate edrm's own plant)"
        )
    if engine != "readable" and plant_engine.compiled:
        from edrm.simulation import _compiled

        reason = _compiled.unsupported_reason(plant=plant, controller=controller, path=path, options=options)
        if reason is None:
            runnable = cast("_compiled.CompiledController", controller)  # no reason: the core runs its type
            return _compiled.simulate_compiled(
                plant=plant, controller=runnable, path=path, reference_model=reference_model, initial_state=x,
                options=options, name=name, progress=progress,
            )  # fmt: skip
        if isinstance(plant.arm, UrdfArm):  # the compiled core for URDF arms, where it has every part
            from edrm.simulation import _compiled_chain

            reason = _compiled_chain.chain_unsupported_reason(
                plant=plant, controller=controller, path=path, options=options
            )
            if reason is None:
                return _compiled_chain.simulate_chain(
                    plant=plant, controller=controller, path=path,
                    reference_model=reference_model, initial_state=x, options=options, name=name, progress=progress,
                )  # fmt: skip
        if engine == "compiled":
            raise ConfigError(f"engine: 'compiled' is not available here: {reason}")
        _compiled.notice_fallback(reason)

    require_memory(
        options, columns=readable_columns(plant, controller, options), what="the run's logged arrays",
        hint=SINGLE_RUN_MEMORY_HINT, use_factor=SINGLE_RUN_USE_FACTOR,
    )  # fmt: skip
    periods = options.control_periods
    period = options.period
    times = np.arange(periods + 1) * period
    h0 = plant.arm.forward_kinematics(x[:n])
    reference_states = reference_model.solve(path, times, np.concatenate((h0, np.zeros(m))))
    path_positions = path.positions(times)
    substeps = substeps_for(plant, options)
    step = period / substeps
    limit = options.voltage_limit
    continuous = options.control_mode == "continuous"
    if continuous:  # edrm's plant only (the other engines refuse this mode)
        half_step = reference_model.propagator(0.5 * step)
        full_step = reference_model.propagator(step)
    else:
        stepper = plant_engine.stepper(plant, options)

    log = _Log.allocate(
        periods + 1, n, m, controller.n_states, plant.has_inductance,
        task_axes=plant.arm.task_axis_names, joint_names=plant.arm.joint_names,
    )  # fmt: skip
    z = controller.initial_state()
    filled = 0
    t = 0.0
    report_every = max(1, periods // 100)
    resolution = options.encoder_resolution
    noise = options.measurement_noise(n) if options.has_sensor_model else None
    delayed = np.zeros(n)
    try:
        for k in range(periods + 1):
            t = float(times[k])
            failure = state_failure(plant, options, t, x)
            if failure is not None:
                raise failure
            reference = ReferenceSample(
                path_positions[k], reference_states[k, :m], reference_states[k, m:],
                reference_model.acceleration(reference_states[k], path_positions[k]),
            )  # fmt: skip
            q_measured, qd_measured = x[:n], x[n : 2 * n]
            if noise is not None:  # a sensor model: the controller sees quantised, noisy joint measurements
                if resolution > 0.0:
                    q_measured = resolution * np.floor(q_measured / resolution + 0.5)
                q_measured = q_measured + noise[k, :n]
                qd_measured = qd_measured + noise[k, n:]
            evaluation = controller.evaluate(t, q_measured, qd_measured, reference, z)
            u = evaluation.voltages if limit is None else np.clip(evaluation.voltages, -limit, limit)
            applied = u
            if plant.current_limit is not None:  # the drives' current limit, at the true joint speeds (currents)
                if plant.has_inductance:  # the plant holds the current; the controller learns the holding voltage
                    applied = plant.current_limited(x[n : 2 * n], u, x[2 * n :])
                else:
                    u = applied = plant.current_limited(x[n : 2 * n], u)
            if not np.all(np.isfinite(u)):
                raise nonfinite_voltage_failure(t, x)
            # a sample at the limit: the controller's states learn what the drive applied (anti-windup)
            limited = (limit is not None or plant.current_limit is not None) and not np.array_equal(
                applied, evaluation.voltages
            )
            if options.computation_delay:  # apply what the previous sample computed
                u, delayed = delayed, u
            log.t[k], log.q[k], log.qd[k] = t, x[:n], x[n : 2 * n]
            log.h[k] = plant.arm.forward_kinematics(x[:n])
            log.hd[k], log.path[k], log.u[k] = reference.position, reference.path, u
            log.controller_state[k] = z
            if log.currents is not None:
                log.currents[k] = x[2 * n :]
            filled = k + 1
            if k == periods:
                break
            if progress is not None and k % report_every == 0:
                progress(k, periods)
            if continuous:
                x, z = _continuous_period(
                    plant,
                    controller,
                    path,
                    reference_model,
                    limit,
                    t,
                    x,
                    z,
                    reference_states[k],
                    substeps,
                    step,
                    half_step,
                    full_step,
                )
            else:
                if limited:
                    z = controller.limited_update(z, evaluation, period, applied)
                else:
                    z = controller.sampled_update(z, evaluation, period)
                x = stepper.advance(t, x, u)  # the voltages held over the period
    except SimulationError as error:
        partial = log.result(filled, name, limit, plant)
        raise type(error)(error.reason, time=error.time, state=error.state, partial_result=partial) from None
    except np.linalg.LinAlgError as error:
        raise SingularityError(
            f"a linear solve failed ({error})", time=t, state=x, partial_result=log.result(filled, name, limit, plant)
        ) from None
    if progress is not None:
        progress(periods, periods)
    return log.result(filled, name, limit, plant)


def _continuous_period(
    plant: ElectricallyDrivenArm,
    controller: Controller,
    path: Path,
    reference_model: ReferenceModel,
    limit: float | None,
    t0: float,
    x: np.ndarray,
    z: np.ndarray,
    reference_state: np.ndarray,
    substeps: int,
    step: float,
    half_step: ReferencePropagator,
    full_step: ReferencePropagator,
) -> tuple[np.ndarray, np.ndarray]:
    """One control period with the controller evaluated at every RK4 stage."""
    n, m = plant.n_joints, plant.arm.n_task
    size = x.size

    def reference_at(t: float, state: np.ndarray) -> ReferenceSample:
        vd = path.position(t)
        return ReferenceSample(vd, state[:m], state[m:], reference_model.acceleration(state, vd))

    def dynamics(t: float, y: np.ndarray, reference: ReferenceSample) -> np.ndarray:
        xx, zz = y[:size], y[size:]
        evaluation = controller.evaluate(t, xx[:n], xx[n : 2 * n], reference, zz)
        u = evaluation.voltages if limit is None else np.clip(evaluation.voltages, -limit, limit)
        applied = u
        if plant.current_limit is not None:
            if plant.has_inductance:
                applied = plant.current_limited(xx[n : 2 * n], u, xx[2 * n : 3 * n])
            else:
                u = applied = plant.current_limited(xx[n : 2 * n], u)
        if (limit is not None or plant.current_limit is not None) and not np.array_equal(applied, evaluation.voltages):
            rate = controller.limited_state_rate(evaluation, applied)  # anti-windup
        else:
            rate = evaluation.state_derivative
        return np.concatenate((plant.derivative(t, xx, u), rate))

    y = np.concatenate((x, z))
    r = reference_state
    for s in range(substeps):
        t = t0 + s * step
        r_mid, r_end = half_step.step(r, t, path), full_step.step(r, t, path)
        start, mid, end = reference_at(t, r), reference_at(t + 0.5 * step, r_mid), reference_at(t + step, r_end)
        k1 = dynamics(t, y, start)
        k2 = dynamics(t + 0.5 * step, y + 0.5 * step * k1, mid)
        k3 = dynamics(t + 0.5 * step, y + 0.5 * step * k2, mid)
        k4 = dynamics(t + step, y + step * k3, end)
        y = y + (step / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        y[:size] = plant.limit_currents(y[:size])
        r = r_end
    return y[:size], y[size:]
