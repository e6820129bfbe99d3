"""From a validated :class:`~edrm.config.Scenario` to model objects."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edrm._validation import as_vector
from edrm.actuators import DCMotor
from edrm.control import ReferenceModel, TaskSpaceRobustController, lqr_gains, place_gains
from edrm.errors import ConfigError, WorkspaceError
from edrm.models import (
    ElectricallyDrivenArm,
    JointFriction,
    LoadTorque,
    NoLoad,
    SinusoidalLoad,
    StepLoad,
    TwoLinkPlanarArm,
    nominal_model,
)
from edrm.simulation import SimulationOptions
from edrm.trajectories import CirclePath, Path, PointPath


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
    controller : TaskSpaceRobustController
    path : Path
    reference_model : ReferenceModel
    initial_state : numpy.ndarray, shape (plant.state_size,)
    options : SimulationOptions
    """

    name: str
    plant: ElectricallyDrivenArm
    nominal: ElectricallyDrivenArm
    controller: TaskSpaceRobustController
    path: Path
    reference_model: ReferenceModel
    initial_state: np.ndarray
    options: SimulationOptions


def _motors(config, n: int) -> tuple[DCMotor, ...]:
    values = {name: as_vector(f"motors.{name}", getattr(config, name), n) for name in DCMotor.parameter_names()}
    return tuple(DCMotor(**{name: float(values[name][j]) for name in values}) for j in range(n))


def _load(config, n: int) -> LoadTorque:
    if config.kind == "step":
        return StepLoad(level=as_vector("load.level", config.level, n), start_time=config.start_time)
    if config.kind == "sinusoid":
        return SinusoidalLoad(
            amplitude=as_vector("load.amplitude", config.amplitude, n), frequency=config.frequency, phase=config.phase
        )
    return NoLoad(n_joints=n)


def _path(config) -> Path:
    if config.kind == "point":
        return PointPath(target=np.array(config.target))
    return CirclePath(center=np.array(config.center), radius=config.radius, angular_rate=config.angular_rate, phase=config.phase)


def _gains(config, a0: np.ndarray, a1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    gains = config.gains
    if gains.method == "given":
        return np.array(gains.mu, dtype=float)
    if gains.method == "lqr":
        return np.array(
            [lqr_gains(a0[i], a1[i], alpha, state_weight=gains.q_diagonal, input_weight=gains.r_weight) for i in range(a0.size)]
        )
    poles = [complex(re, im) for re, im in gains.poles]
    return np.array([place_gains(a0[i], a1[i], alpha, poles=poles) for i in range(a0.size)])


def build_scenario(scenario) -> BuiltScenario:
    """Build the model objects of ``scenario`` (a validated :class:`~edrm.config.Scenario`).

    Raises
    ------
    ConfigError
        For values valid one by one but inconsistent together (list lengths, gains that do not
        match ``p``, a start point outside the workspace, ...).
    """
    arm_config = scenario.arm
    arm = TwoLinkPlanarArm(l1=arm_config.l1, l2=arm_config.l2, m1=arm_config.m1, m2=arm_config.m2, gravity=arm_config.gravity)
    n = arm.n_joints
    friction_config = scenario.friction
    friction = JointFriction(
        viscous=as_vector("friction.viscous", friction_config.viscous, n),
        coulomb=as_vector("friction.coulomb", friction_config.coulomb, n),
        velocity_scale=friction_config.velocity_scale,
    )
    plant = ElectricallyDrivenArm(arm=arm, motors=_motors(scenario.motors, n), friction=friction, load=_load(scenario.load, n))
    nominal = nominal_model(plant, scenario.nominal.factors)

    control_config = scenario.controller
    a0 = as_vector("controller.a0", control_config.a0, arm.n_task, positive=True)
    a1 = as_vector("controller.a1", control_config.a1, arm.n_task, positive=True)
    alpha = np.array(control_config.alpha, dtype=float)
    controller = TaskSpaceRobustController(
        model=nominal, a0=a0, a1=a1, alpha=alpha, mu=_gains(control_config, a0, a1, alpha),
        corrective=control_config.corrective,
    )  # fmt: skip
    path = _path(scenario.path)

    initial = scenario.initial
    if initial.q is not None:
        q0 = np.array(initial.q, dtype=float)
    else:
        start = path.position(0.0)
        try:
            q0 = arm.inverse_kinematics(start, elbow=initial.elbow)
        except WorkspaceError as error:
            raise ConfigError(f"path: the start point is unreachable: {error}") from None
    state = [q0, np.array(initial.qd, dtype=float)]
    if plant.has_inductance:
        state.append(np.array(initial.current, dtype=float))
    sim = scenario.simulation
    options = SimulationOptions(
        duration=sim.duration, control_rate=sim.control_rate, substeps=sim.substeps, control_mode=sim.control_mode,
        voltage_limit=sim.voltage_limit, max_joint_speed=sim.max_joint_speed, singularity_threshold=sim.singularity_threshold,
    )  # fmt: skip
    return BuiltScenario(
        name=scenario.name, plant=plant, nominal=nominal, controller=controller, path=path,
        reference_model=ReferenceModel(a0=a0, a1=a1), initial_state=np.concatenate(state), options=options,
    )  # fmt: skip


def check_consistency(scenario, *, source: str) -> None:
    """Build ``scenario`` once so that inconsistent values are reported when it is read."""
    try:
        build_scenario(scenario)
    except ConfigError as error:
        raise ConfigError(f"invalid scenario ({source}):\n  - {error}") from None
