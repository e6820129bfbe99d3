"""From a validated :class:`~edrm.config.Scenario` to model objects."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, cast, overload

import numpy as np

from edrm._validation import as_vector
from edrm.actuators import DCMotor
from edrm.control import (
    AntiWindup,
    Controller,
    ReferenceModel,
    TaskSpaceRobustController,
)
from edrm.control._registry import controller_names
from edrm.errors import ConfigError, WorkspaceError
from edrm.models import (
    ElectricallyDrivenArm,
    JointFriction,
    LoadTorque,
    NoLoad,
    RigidArm,
    SinusoidalLoad,
    StepLoad,
    TwoLinkPlanarArm,
    nominal_model,
)
from edrm.plants import plant_engine
from edrm.simulation import SimulationOptions
from edrm.trajectories import CirclePath, Path, PointPath

if TYPE_CHECKING:
    from edrm.config._schema import (
        CirclePathConfig,
        MotorsConfig,
        NoLoadConfig,
        PointPathConfig,
        Scenario,
        SinusoidLoadConfig,
        StepLoadConfig,
    )
    from edrm.trajectories import PosePath


@dataclass(frozen=True, kw_only=True, eq=False)
class BuiltScenario:
    """The objects a scenario describes, ready for :func:`edrm.simulation.simulate_closed_loop`.

    Attributes
    ----------
    name : str
    plant : ElectricallyDrivenArm
        The true system.
    nominal : ElectricallyDrivenArm
        The controller's model.
    controller : Controller
        The one ``controller.kind`` names.
    path : Path
    reference_model : ReferenceModel
    initial_state : numpy.ndarray, shape (plant.state_size,)
    options : SimulationOptions
    """

    name: str
    plant: ElectricallyDrivenArm
    nominal: ElectricallyDrivenArm
    controller: Controller
    path: Path
    reference_model: ReferenceModel
    initial_state: np.ndarray
    options: SimulationOptions


def _motors(config: MotorsConfig, n: int) -> tuple[DCMotor, ...]:
    values = {name: as_vector(f"motors.{name}", getattr(config, name), n) for name in DCMotor.parameter_names()}
    return tuple(DCMotor(**{name: float(values[name][j]) for name in values}) for j in range(n))


def _load(config: NoLoadConfig | StepLoadConfig | SinusoidLoadConfig, n: int) -> LoadTorque:
    if config.kind == "step":
        return StepLoad(level=as_vector("load.level", config.level, n), start_time=config.start_time)
    if config.kind == "sinusoid":
        return SinusoidalLoad(
            amplitude=as_vector("load.amplitude", config.amplitude, n), frequency=config.frequency, phase=config.phase
        )
    return NoLoad(n_joints=n)


def _path(config: CirclePathConfig | PointPathConfig) -> Path:
    if config.kind == "point":
        return PointPath(target=np.array(config.target))
    if config.normal is not None:  # a circle in space (the schema allows a normal with 3 centre coordinates only)
        return CirclePath(
            center=np.array(config.center), normal=np.array(config.normal), radius=config.radius,
            angular_rate=config.angular_rate, phase=config.phase,
        )  # fmt: skip
    return CirclePath(
        center=np.array(config.center), radius=config.radius, angular_rate=config.angular_rate, phase=config.phase
    )


def build_arm(scenario: Scenario) -> RigidArm:
    """The true plant's rigid arm: the registered arm kind's factory (``edrm.config._arms.ARM_KINDS``)."""
    from edrm.config._arms import ARM_KINDS

    return ARM_KINDS[scenario.arm.kind].build(scenario.arm, scenario.task, scenario.payload)


def _vector_of(key: str, value: object, n: int, what: str) -> np.ndarray:
    """A per-joint list of ``initial`` as a vector of ``n`` entries (0 when left out)."""
    if value is None:
        return np.zeros(n)
    values = np.array(value, dtype=float)
    if values.shape != (n,):
        raise ConfigError(
            f"{key}: {_plain(value)!r} has {values.size} values; the arm has {n} actuated joints, so {n} {what} "
            "are required"
        )
    return values


def _ik_guess(scenario: Scenario, arm: RigidArm) -> np.ndarray | None:
    """Where inverse kinematics starts: ``initial.q_guess``, or the built-in arm's ``elbow`` branch."""
    initial = scenario.initial
    n = arm.n_joints
    if initial.elbow is not None and not isinstance(arm, TwoLinkPlanarArm):
        raise ConfigError(
            f"initial.elbow: {initial.elbow!r} is not allowed for arm.kind = {scenario.arm.kind!r}: it names a branch "
            "of the built-in arm's closed form; give initial.q_guess (the start of inverse kinematics) instead"
        )
    if initial.q_guess is not None:
        return _vector_of("initial.q_guess", initial.q_guess, n, "joint positions")
    if isinstance(arm, TwoLinkPlanarArm):
        return np.array([0.0, -1.0 if initial.elbow == "q2-negative" else 1.0])
    return None


def _check_path_dimension(path_config: CirclePathConfig | PointPathConfig, arm: RigidArm, task: str) -> None:
    key, values = (
        ("path.target", path_config.target) if path_config.kind == "point" else ("path.center", path_config.center)
    )
    axes = [axis for axis in arm.task_axis_names if not axis.startswith("r")]  # a pose's position part
    if len(values) != len(axes):
        raise ConfigError(
            f"{key}: {_plain(values)!r} has {len(values)} coordinates; the task (task.kind = {task!r}) has "
            f"{len(axes)} position coordinates ({', '.join(axes)}), one per axis"
        )


#: How far below pi the angle of R_ref^T R_d must stay along a pose path, rad: the coordinate is cut at pi,
#: and the arm's own orientation, which lags or overshoots R_d a little, must not reach the cut either.
ORIENTATION_MARGIN = 0.1


def _pose_task(scenario: Scenario, arm: RigidArm, horizon: float) -> tuple[RigidArm, Path]:
    """A pose task's arm (with its reference orientation R_ref) and path (position and orientation).

    ``R_start`` is ``orientation.start``, else the tip frame's orientation at ``initial.q``, ``initial.q_guess`` or
    the middle of the joints' ranges; ``R_ref`` is ``task.reference_orientation``, else ``R_start``.

    Raises
    ------
    ConfigError
        For a matrix that is not a rotation, or an orientation path whose angle away from R_ref reaches
        pi - ORIENTATION_MARGIN within the horizon.
    """
    from edrm._rotations import require_rotation
    from edrm.trajectories import PosePath

    config = scenario.orientation
    if config.start is not None:
        start = require_rotation("orientation.start", config.start)
    else:
        initial = scenario.initial
        q = initial.q if initial.q is not None else initial.q_guess
        key = "initial.q" if initial.q is not None else "initial.q_guess"
        pose_q = arm.start_guess() if q is None else _vector_of(key, q, arm.n_joints, "joint positions")  # type: ignore[attr-defined]
        start = arm.tip_rotation(pose_q)  # type: ignore[attr-defined]
    reference = start
    if scenario.task.reference_orientation is not None:
        reference = require_rotation("task.reference_orientation", scenario.task.reference_orientation)
    arm = dataclasses.replace(arm, reference_orientation=tuple(float(v) for v in reference.ravel()))
    path = PosePath(
        position_path=_path(scenario.path),
        start=start,
        axis=np.array(config.axis),
        rate=config.rate,
        reference=reference,
    )
    angle, at = path.max_angle(horizon)
    if angle >= np.pi - ORIENTATION_MARGIN:
        raise ConfigError(
            f"orientation: the desired orientation turns {angle:.6g} rad away from task.reference_orientation "
            f"(at t = {at:.6g} s; orientation.rate = {config.rate!r} rad/s about orientation.axis = "
            f"{_plain(config.axis)!r}); it must stay below pi - {ORIENTATION_MARGIN:g} = "
            f"{np.pi - ORIENTATION_MARGIN:.6g} rad along the whole run, where the orientation coordinate (the "
            "rotation vector of R_ref^T R) is defined: lower the rate, shorten simulation.duration, or choose a "
            "reference orientation in the middle of the motion"
        )
    return arm, path


def with_resolved_orientation(scenario: Scenario) -> Scenario:
    """A pose scenario with ``orientation.start`` and ``task.reference_orientation`` written out, else ``scenario``.

    Their defaults depend on the arm (the tip's orientation at the start guess); a run's ``scenario.toml``
    holds the matrices that were used, so that its logged orientation coordinates can be read back.
    """
    if scenario.task.kind != "pose" or (
        scenario.task.reference_orientation is not None and scenario.orientation.start is not None
    ):
        return scenario
    sim = scenario.simulation
    _, path = _pose_task(scenario, build_arm(scenario), round(sim.duration * sim.control_rate) / sim.control_rate)
    pose = cast("PosePath", path)
    return scenario.with_({
        "task.reference_orientation": pose.reference.tolist(), "orientation.start": pose.start.tolist(),
    })  # fmt: skip


def _refuse_orientation_keys(scenario: Scenario) -> None:
    """Orientation keys are for pose tasks only: anything else would be silently unused."""
    # compared with the defaults, not model_fields_set: a scenario.toml written by edrm spells out every default
    defaults = type(scenario.orientation)()
    given = [
        f"orientation.{name}"
        for name in type(scenario.orientation).model_fields
        if getattr(scenario.orientation, name) != getattr(defaults, name)
    ]
    if scenario.task.reference_orientation is not None:
        given.append("task.reference_orientation")
    if given:
        raise ConfigError(
            f"{', '.join(given)}: not allowed with task.kind = {scenario.task.kind!r}; orientation keys apply to "
            "task.kind = 'pose'"
        )


def build_scenario(scenario: Scenario, *, check_workspace: bool = True) -> BuiltScenario:
    """Build the model objects of ``scenario`` (a validated :class:`~edrm.config.Scenario`).

    ``check_workspace=False`` leaves out the check that the path stays in the workspace (inverse kinematics
    along it), for a process that builds a scenario its parent has built and checked (a study's workers).

    Raises
    ------
    ConfigError
        For values valid one by one but inconsistent together (list lengths, gains that do not
        match ``p``, a start point outside the workspace, ...).
    """
    arm = build_arm(scenario)
    n = arm.n_joints
    sim = scenario.simulation
    horizon = round(sim.duration * sim.control_rate) / sim.control_rate  # whole control periods, as simulated
    _check_path_dimension(scenario.path, arm, scenario.task.kind)
    if scenario.task.kind == "pose":
        arm, path = _pose_task(scenario, arm, horizon)
    else:
        _refuse_orientation_keys(scenario)
        path = _path(scenario.path)
    friction_config = scenario.friction
    friction = JointFriction(
        viscous=as_vector("friction.viscous", friction_config.viscous, n),
        coulomb=as_vector("friction.coulomb", friction_config.coulomb, n),
        velocity_scale=friction_config.velocity_scale,
    )
    current_limit = scenario.motors.current_limit
    plant = ElectricallyDrivenArm(
        arm=arm, motors=_motors(scenario.motors, n), friction=friction, load=_load(scenario.load, n),
        current_limit=None if current_limit is None else as_vector("motors.current_limit", current_limit, n),
    )  # fmt: skip
    if current_limit is not None and sim.computation_delay:
        raise ConfigError(
            "motors.current_limit: a current limit with simulation.computation_delay = true is not available yet "
            "(the drive would bound a voltage computed a sample earlier); leave one of them out"
        )
    nominal = nominal_model(plant, scenario.nominal.factors)
    for name in scenario.uncertainty.parameters:  # the names a study samples: checked when the scenario is read
        if name not in plant.scalable_names():
            raise ConfigError(
                f"uncertainty.parameters.{name}: unknown parameter {name!r}; allowed parameters: "
                f"{', '.join(plant.scalable_names())}"
            )

    control_config = scenario.controller
    a0 = as_vector("controller.a0", control_config.a0, arm.n_task, positive=True)
    a1 = as_vector("controller.a1", control_config.a1, arm.n_task, positive=True)
    initial = scenario.initial
    guess = _ik_guess(scenario, arm)
    if isinstance(arm, TwoLinkPlanarArm):  # the closed-form workspace: the exact test, before inverse kinematics
        _check_path_in_workspace(arm, path, scenario.path, duration=horizon, period=1.0 / sim.control_rate)
    if initial.q is not None:
        q0 = _vector_of("initial.q", initial.q, n, "joint positions")
    else:
        start = path.position(0.0)
        try:
            q0 = arm.inverse_kinematics(start, q_guess=guess)
        except WorkspaceError as error:
            raise ConfigError(f"path: the start point is unreachable: {error}") from None
    if check_workspace and not isinstance(arm, TwoLinkPlanarArm):
        # a scenario is immutable: one whose path passed (validated, then built for a study) is not followed again;
        # only the kinematics, the task and the path decide it, so other changes (gains, motors, payload, limits:
        # a tuner's candidates, the design page's edits) reuse the answer
        kinematic = ("arm", "task", "orientation", "path", "initial")
        key = (scenario.model_dump_json(include=set(kinematic)), q0.tobytes(), horizon, sim.control_rate)
        if key not in _REACHABLE_PATHS:
            _check_path_reachable(arm, path, scenario.path, duration=horizon, period=1.0 / sim.control_rate, q0=q0)
            if len(_REACHABLE_PATHS) >= 16:
                _REACHABLE_PATHS.pop(next(iter(_REACHABLE_PATHS)))
            _REACHABLE_PATHS[key] = None
    if not np.all(np.abs(q0) <= _MAX_ANGLE):
        raise ConfigError(
            f"initial.q: {_plain(initial.q)!r} is not allowed; angles are in rad and must lie within +/-{_MAX_ANGLE:g} "
            "(beyond, a float64 angle loses the fraction of a turn)"
        )
    state = [q0, _vector_of("initial.qd", initial.qd, n, "joint speeds")]
    if plant.has_inductance:
        state.append(_vector_of("initial.current", initial.current, n, "currents"))
    options = SimulationOptions(
        duration=sim.duration, control_rate=sim.control_rate, substeps=sim.substeps, control_mode=sim.control_mode,
        voltage_limit=sim.voltage_limit, max_joint_speed=sim.max_joint_speed,
        singularity_threshold=sim.singularity_threshold, computation_delay=sim.computation_delay,
        encoder_counts=scenario.sensors.encoder_counts, position_noise=scenario.sensors.position_noise,
        velocity_noise=scenario.sensors.velocity_noise, noise_seed=scenario.sensors.noise_seed,
        plant_engine=sim.plant_engine,
    )  # fmt: skip
    if plant.has_inductance:  # refuses a time constant that would need more RK4 steps than allowed
        options.integration_substeps(float(np.min(plant.L / plant.R)))
    engine = plant_engine(options.plant_engine)
    reason = engine.unsupported_reason(plant, options)
    if reason is not None:  # an option the engine does not model: refused before any work, never a silent difference
        raise ConfigError(reason)
    engine.stepper(plant, options)  # an engine's own model that cannot be built (a URDF MuJoCo refuses) fails here
    controller = build_controller(scenario, control_config.kind, nominal=nominal, options=options)
    if isinstance(controller, TaskSpaceRobustController):
        require_stable_design(controller, method=control_config.gains.method)
    return BuiltScenario(
        name=scenario.name, plant=plant, nominal=nominal, controller=controller, path=path,
        reference_model=ReferenceModel(a0=a0, a1=a1), initial_state=np.concatenate(state), options=options,
    )  # fmt: skip


#: Largest |initial.q|, rad: float64 still resolves such an angle to 1e-10 rad.
_MAX_ANGLE = 1e6


def _point_text(point: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in point) + ")"


#: The arms, tasks and paths (with start and horizon) that this process has followed by inverse kinematics
#: without leaving the workspace: about a second each for a six-joint arm.
_REACHABLE_PATHS: dict[tuple, None] = {}


def _check_path_reachable(
    arm: RigidArm,
    path: Path,
    config: CirclePathConfig | PointPathConfig,
    *,
    duration: float,
    period: float,
    q0: np.ndarray,
) -> None:
    """Refuse a path that an arm without a closed-form workspace cannot follow (``RigidArm.workspace_violation``)."""
    violation = arm.workspace_violation(path, duration=duration, period=period, q_guess=q0)
    if violation is None:
        return
    t, point = violation
    keys = "path.target" if config.kind == "point" else "path.center, path.radius, path.normal"
    raise ConfigError(
        f"path: V_d = {_point_text(point)} m at t = {t:.6g} s is outside the workspace ({keys}): "
        f"{arm.describe_workspace(point)}"
    )


def _check_path_in_workspace(
    arm: TwoLinkPlanarArm, path: Path, config: CirclePathConfig | PointPathConfig, *, duration: float, period: float
) -> None:
    """Refuse a path that leaves the arm's workspace anywhere in ``[0, duration]`` (not only at its start).

    Raises
    ------
    ConfigError
        Naming ``path`` and its keys, the time and point where the path first leaves the workspace, and
        the workspace (:meth:`TwoLinkPlanarArm.describe_workspace`).
    """
    violation = arm.workspace_violation(path, duration=duration, period=period)
    if violation is None:
        return
    t, point = violation
    distance = float(np.hypot(*point))
    if config.kind == "point":
        where = f"path.target = {_plain(config.target)!r} is outside the workspace: {_point_text(point)} m is"
    elif t == 0.0:
        where = f"the circle starts outside the workspace: V_d(0) = {_point_text(point)} m is"
    else:
        where = f"the circle leaves the workspace at t = {t:.6g} s: V_d = {_point_text(point)} m is"
    hint = ""
    if config.kind == "circle":
        center_x, center_y = config.center  # two coordinates (the schema checks the length)
        center = float(np.hypot(center_x, center_y))
        hint = (
            f"; its points lie {abs(center - config.radius):.6g} to {center + config.radius:.6g} m from the base "
            f"(path.center = {_plain(config.center)!r}, path.radius = {config.radius!r})"
        )
    raise ConfigError(f"path: {where} {distance:.6g} m from the base; {arm.describe_workspace()}{hint}")


def _eigenvalues_text(values: np.ndarray) -> str:
    """Real eigenvalues as numbers, conjugate pairs once as ``a ± bj``, the least stable first."""
    parts = []
    for value in sorted(values, key=lambda v: (-v.real, -v.imag)):
        if abs(value.imag) <= 1e-9 * max(1.0, abs(value.real)):
            parts.append(f"{value.real:.6g}")
        elif value.imag > 0:
            parts.append(f"{value.real:.6g} ± {value.imag:.6g}j")
    return ", ".join(parts)


def require_stable_design(
    controller: TaskSpaceRobustController, *, method: str = "given", analysis: bool = False
) -> None:
    """Refuse corrective gains whose error system (eq. 33) is not asymptotically stable.

    With the corrective term on, every eigenvalue of ``Lambda - Psi mu`` must have a negative real
    part (Hurwitz): else no Lyapunov matrix P exists (eq. 34), the bound (37) does not hold and the
    controller does not track. Numpy's eigenvalues of the (p + 2) x (p + 2) matrix per axis are
    enough, so every command that builds the scenario checks it. The ablation
    (``controller.corrective = false``, mu = 0) is not checked: its gains are not used. With
    ``analysis`` (``edrm.analyze``, which analyses the design in ``controller.gains`` whether or not
    the corrective term is on) the ablation is checked too.

    Raises
    ------
    ConfigError
        Naming ``controller.gains`` (and the key that set them), the axis and its eigenvalues.
    """
    if not controller.corrective and not analysis:
        return
    from edrm.control import closed_loop_matrix

    source = {"given": "controller.gains.mu", "lqr": "controller.gains.q_diagonal", "place": "controller.gains.poles"}
    for axis in range(controller.a0.size):
        mu = controller.mu[axis]
        closed = closed_loop_matrix(controller.a0[axis], controller.a1[axis], controller.alpha, mu)
        eigenvalues = np.linalg.eigvals(closed)
        if np.all(eigenvalues.real < 0.0):
            continue
        raise ConfigError(
            f"controller.gains: the corrective design is not stable on axis {'xyzabc'[axis]}: Lambda - Psi mu (eq. 33) "
            f"has eigenvalues {_eigenvalues_text(eigenvalues)} (1/s), and every real part must be < 0; "
            f"mu = {[float(f'{v:.6g}') for v in mu]!r} from {source.get(method, 'controller.gains')} "
            "(method = " + repr(method) + "); choose gains that place every eigenvalue in the left half-plane "
            "(e.g. method = 'place' with poles of negative real part)"
            + ("" if analysis else ", or set controller.corrective = false for the ablation")
        )


def _plain(value: object) -> object:
    """A scenario value as plain Python (lists, not frozen lists), so that messages show it as written."""
    return list(value) if isinstance(value, list) else value


@overload
def build_controller(
    scenario: Scenario, name: Literal["proposed"], *, nominal: ElectricallyDrivenArm, options: SimulationOptions
) -> TaskSpaceRobustController: ...
@overload
def build_controller(
    scenario: Scenario, name: str, *, nominal: ElectricallyDrivenArm, options: SimulationOptions
) -> Controller: ...
def build_controller(
    scenario: Scenario, name: str, *, nominal: ElectricallyDrivenArm, options: SimulationOptions
) -> Controller:
    """The controller ``name`` (a registered kind or a ControlLaw's name) with the scenario's gains.

    Raises
    ------
    ConfigError
        For an unknown name (listing the allowed ones) or options the controller cannot work with.
    """
    from edrm.control._registry import resolve_kind

    if name not in controller_names():
        return resolve_kind(name).build(_controller_context(scenario, nominal=nominal, options=options))
    try:
        return _build_controller(scenario, name, nominal=nominal, options=options)
    except ConfigError as error:
        if name in ("proposed", "inverse-dynamics-pd") or str(error).startswith("controller.kind"):
            raise
        raise ConfigError(f"controllers.{name}: {error}") from None


def _build_controller(
    scenario: Scenario, name: str, *, nominal: ElectricallyDrivenArm, options: SimulationOptions
) -> Controller:
    from edrm.control._registry import CONTROLLER_KINDS

    return CONTROLLER_KINDS[name].build(_controller_context(scenario, nominal=nominal, options=options))


def _controller_context(scenario: Scenario, *, nominal: ElectricallyDrivenArm, options: SimulationOptions) -> Any:
    from edrm.control._registry import ControllerContext

    control_config = scenario.controller
    n_task = nominal.arm.n_task
    return ControllerContext(
        scenario=scenario, nominal=nominal, options=options,
        a0=as_vector("controller.a0", control_config.a0, n_task, positive=True),
        a1=as_vector("controller.a1", control_config.a1, n_task, positive=True),
        anti_windup=AntiWindup(control_config.anti_windup, control_config.anti_windup_time),
    )  # fmt: skip


def check_consistency(scenario: Scenario, *, source: str) -> None:
    """Build ``scenario`` once so that inconsistent values are reported when it is read.

    This includes the path inside the workspace over the whole horizon and, when the paper's
    controller runs with its corrective term, a stable design (:func:`require_stable_design`). The
    proposed gains are built (lengths, designs) whichever controller runs, but an unstable design
    does not block another controller, which does not use it; ``edrm analyze`` and
    ``edrm compare`` (which run the proposed controller) refuse it.
    """
    try:
        built = build_scenario(scenario)
        if scenario.controller.kind != "proposed":  # its gains are checked whichever controller runs
            build_controller(scenario, "proposed", nominal=built.nominal, options=built.options)
    except ConfigError as error:
        raise ConfigError(f"invalid scenario ({source}):\n  - {error}") from None
