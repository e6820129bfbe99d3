"""The MuJoCo model of an electrically driven arm (edrm.plants._mujoco_model) against edrm's own model.

MuJoCo computes everything here from its own model (its URDF import, its CRBA and RNE, its actuators): the mass
matrix with armature, the bias forces, the tip site and the full state derivative must equal edrm's (Pinocchio's
or the closed form's) at random states; energy is conserved by both with the motors disconnected; every option
the MuJoCo model cannot represent is a ConfigError naming it.
"""

from __future__ import annotations

import dataclasses
import functools
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("pinocchio")

import edrm  # noqa: E402
from edrm.actuators import DCMotor  # noqa: E402
from edrm.config._build import build_scenario  # noqa: E402
from edrm.errors import ConfigError  # noqa: E402
from edrm.models import ElectricallyDrivenArm, NoLoad, RigidArm, TwoLinkPlanarArm, UrdfArm  # noqa: E402
from edrm.models._robots import paper_two_link_urdf, robot_urdf  # noqa: E402
from edrm.plants._mujoco_model import (  # noqa: E402
    PAYLOAD_BODY,
    POINT_MASS_INERTIA,
    TIP_SITE,
    MujocoArm,
    _lock,
    build_mujoco_arm,
    import_mujoco,
    mujoco_unsupported_reason,
)
from edrm.simulation._rk4 import rk4_step  # noqa: E402

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")
# a rigid payload in tool0's frame (kg, m, kg m^2 as ixx, iyy, izz, ixy, ixz, iyz)
PAYLOAD = {
    "payload.mass": 1.3,
    "payload.com": [0.01, -0.02, 0.05],
    "payload.inertia": [0.01, 0.012, 0.008, 1e-3, -5e-4, 7e-4],
}
# link masses (kg) other than the URDF's: upper_arm_link's group is one body, wrist_3_link's has ee_link and tool0
LINK_MASSES = {"mass_upper_arm_link": 12.0, "mass_forearm_link": 1.0, "mass_wrist_3_link": 0.5}


def scenario_plant(name: str, changes: dict | None = None) -> ElectricallyDrivenArm:
    scenario = edrm.scenarios.preset(name)
    return build_scenario(scenario.with_(changes) if changes else scenario).plant


def ur5_masses_payload() -> ElectricallyDrivenArm:
    # link masses are no scenario key: the arm's with_parameters sets them (UrdfArm.link_masses), as a study does
    plant = scenario_plant("ur5", PAYLOAD)
    return dataclasses.replace(plant, arm=plant.arm.with_parameters(LINK_MASSES))


def ur5_locked_off_zero() -> ElectricallyDrivenArm:
    # the wrist locked away from 0: each locked body must be turned about its joint's axis, through its origin
    arm = UrdfArm(
        urdf=robot_urdf("ur5"), tip_frame="tool0", joints=UR5_JOINTS, gravity=(0.0, 0.0, -9.81),
        locked=(("wrist_1_joint", 0.7), ("wrist_2_joint", -1.1), ("wrist_3_joint", 2.3)),
    )  # fmt: skip
    return dataclasses.replace(scenario_plant("ur5-position"), arm=arm)


def panda_slides_locked() -> ElectricallyDrivenArm:
    # prismatic fingers locked open (a slide: a translation along the axis); panda_joint2 locked at 0.4 rad (its
    # body's frame is turned about x, so the turn about the joint's z axis must be composed on the body's side);
    # the URDF's <mimic> finger coupling (an equality constraint in MuJoCo's import) must be gone. panda_link7's
    # merged body has panda_hand (0.73 kg, on fixed joints) in it: link_masses scales both MuJoCo bodies.
    arm = UrdfArm(
        urdf=robot_urdf("panda"), tip_frame="panda_hand_tcp",
        joints=("panda_joint1", "panda_joint3", "panda_joint4", "panda_joint5", "panda_joint6", "panda_joint7"),
        locked=(("panda_joint2", 0.4), ("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.035)), task="pose",
        link_masses=(("panda_link7", 2.5), ("panda_leftfinger", 0.05)), gravity=(0.0, 0.0, -9.81),
    )  # fmt: skip
    return ElectricallyDrivenArm(arm=arm, motors=(DCMotor(),) * 6, load=NoLoad(n_joints=6))


#: The rigid-body cases: the presets, a payload, link masses, joints locked at non-zero positions.
RIGID_CASES = {
    "paper": lambda: scenario_plant("paper"),
    "paper-payload": lambda: scenario_plant("paper", {"payload.mass": 0.5}),
    "paper-urdf": lambda: scenario_plant("paper-urdf"),
    "ur5": lambda: scenario_plant("ur5"),
    "ur5-position": lambda: scenario_plant("ur5-position"),
    "ur5-masses-payload": ur5_masses_payload,
    "ur5-locked-off-zero": ur5_locked_off_zero,
    "panda-slides-locked": panda_slides_locked,
}

#: The full-derivative cases with L = 0: motor damping, back EMF, viscous friction, Km != Kb (a Monte Carlo draw).
QUASI_STATIC_CASES = {
    "paper": lambda: scenario_plant("paper"),
    "paper-viscous-friction": lambda: scenario_plant("paper", {"friction.viscous": [0.05, 0.02]}),
    "paper-km-kb-drawn": lambda: scenario_plant("paper").with_parameters(
        {"Km_1": 0.0251, "Kb_1": 0.0342, "Km_2": 0.0377, "Kb_2": 0.0219, "R_2": 1.2}
    ),
    "ur5": lambda: scenario_plant("ur5"),
    "ur5-km-kb-drawn": lambda: scenario_plant("ur5").with_parameters({"Km_2": 0.11, "Kb_2": 0.15, "Kb_5": 0.1}),
}

#: The cases with inductance (L > 0, Km = Kb).
INDUCTIVE_CASES = {
    "paper-L": lambda: scenario_plant("paper", {"motors.L": 1e-3}),
    "ur5-L": lambda: scenario_plant("ur5", {"motors.L": 2e-3}),
}


@functools.cache
def plant_of(case: str) -> ElectricallyDrivenArm:
    return {**RIGID_CASES, **QUASI_STATIC_CASES, **INDUCTIVE_CASES}[case]()


def random_states(n: int, count: int = 4, seed: int = 7) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(q, q', u)`` triples: any angle, speeds up to 3 rad/s, voltages up to 20 V."""
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-20.0, 20.0, n)) for _ in range(count)
    ]


def relative_error(actual: np.ndarray, expected: np.ndarray) -> float:
    return float(np.max(np.abs(actual - expected)) / np.max(np.abs(expected)))


def forward(arm: MujocoArm, q: np.ndarray, qd: np.ndarray, u: np.ndarray, current: np.ndarray | None = None):
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos] = q
    data.qvel[arm.dof] = qd
    data.ctrl[arm.actuator] = u
    if current is not None:
        data.act[arm.act] = current
    mujoco.mj_forward(arm.model, data)
    return data


# -- the model's content --------------------------------------------------------------------------------------------
def test_quasi_static_model_content() -> None:
    plant = plant_of("ur5-position")
    arm = build_mujoco_arm(plant, timestep=2.5e-4)
    model = arm.model
    assert model.opt.timestep == 2.5e-4 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])
    # the locked wrist is gone: three joints, three actuators, no activation, in edrm's order
    assert (model.njnt, model.nv, model.nu, model.na, model.neq) == (3, 3, 3, 0, 0)
    assert [model.joint(j).name for j in range(3)] == list(plant.arm.joint_names)
    np.testing.assert_array_equal(arm.actuator, [0, 1, 2])
    assert arm.act.shape == (0,) and arm.model.site(TIP_SITE).id == arm.tip_site
    # no limits anywhere, no friction loss; the motors' armature and damping
    assert not model.jnt_limited.any() and not model.jnt_actfrclimited.any()
    assert not model.actuator_ctrllimited.any() and not model.actuator_forcelimited.any()
    assert not model.dof_frictionloss.any()
    np.testing.assert_allclose(model.dof_armature, plant.Jm / plant.r**2, rtol=1e-15)
    np.testing.assert_allclose(model.dof_damping, plant.B / plant.r**2, rtol=1e-15)
    np.testing.assert_allclose(model.actuator_gear[:, 0], 1.0 / plant.r, rtol=1e-15)
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], plant.Km / plant.R, rtol=1e-15)
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], np.outer([0, 0, -1], plant.Km * plant.Kb / plant.R).T)


def test_inductive_model_has_the_current_as_activation() -> None:
    plant = plant_of("paper-L")
    arm = build_mujoco_arm(plant, timestep=1e-5)
    model = arm.model
    assert (model.nu, model.na) == (2, 2)
    assert all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_DCMOTOR)
    np.testing.assert_array_equal(arm.act, model.actuator_actadr)
    # MuJoCo 4.1 refuses actearly = false on a dcmotor with inductance (see the module's Notes)
    assert model.actuator_actearly.all()
    # the plain voltage-driven motor: no on-board controller, current-rate limit, slew, thermal model, cogging or
    # LuGre friction, no actuator-side damping or armature (the joint has them), no limits
    np.testing.assert_array_equal(model.actuator_ctrlspec, mujoco.mjtCtrlInput.mjINPUT_VOLTAGE)
    np.testing.assert_array_equal(model.actuator_dynprm[:, 1:], 0.0)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 2:], 0.0)
    np.testing.assert_array_equal(model.actuator_biasprm, 0.0)
    np.testing.assert_array_equal(model.actuator_damping, 0.0)
    np.testing.assert_array_equal(model.actuator_armature, 0.0)
    assert not model.actuator_ctrllimited.any() and not model.actuator_forcelimited.any()
    assert not model.actuator_actlimited.any()
    np.testing.assert_allclose(model.actuator_dynprm[:, 0], plant.L / plant.R, rtol=1e-15)  # L / R, s
    np.testing.assert_allclose(model.actuator_gainprm[:, :2], np.column_stack((plant.R, plant.Km)), rtol=1e-15)


def test_disconnected_model_has_no_actuators() -> None:
    plant = plant_of("paper-L")
    arm = build_mujoco_arm(plant, timestep=1e-3, disconnected=True)
    assert (arm.model.nu, arm.model.na) == (0, 0)
    assert arm.actuator.shape == (0,) and arm.act.shape == (0,)
    data = forward(arm, np.array([0.3, 1.1]), np.array([2.0, -1.0]), np.zeros(0))
    np.testing.assert_array_equal(data.qfrc_actuator, 0.0)
    # the rotors and their damping stay
    np.testing.assert_allclose(data.qfrc_passive[arm.dof], -(plant.B / plant.r**2) * np.array([2.0, -1.0]), rtol=1e-15)


def test_payload_and_point_masses() -> None:
    arm = build_mujoco_arm(plant_of("ur5-masses-payload"), timestep=1e-3)
    body = arm.model.body(PAYLOAD_BODY)
    assert body.mass[0] == 1.3 and arm.model.body_parentid[body.id] == arm.model.body("tool0").id
    two_link = build_mujoco_arm(plant_of("paper-payload"), timestep=1e-3).model
    np.testing.assert_array_equal(two_link.body_mass[1:], [3.0, 1.5])
    np.testing.assert_array_equal(two_link.body_inertia[1:], POINT_MASS_INERTIA)


# -- rigid-body dynamics and kinematics -------------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(RIGID_CASES))
def test_mass_matrix_bias_and_tip_equal_edrm(case: str) -> None:
    plant = plant_of(case)
    arm = build_mujoco_arm(plant, timestep=1e-3)
    model = arm.model
    full = np.zeros((model.nv, model.nv))
    for q, qd, u in random_states(plant.n_joints):
        data = forward(arm, q, qd, u)
        mujoco.mj_fullM(model, data, full)
        # the mass matrix with the armature: 1e-12 of relative error is POINT_MASS_INERTIA in the point masses
        reflected = plant.reflected_inertia(q)
        assert relative_error(full[np.ix_(arm.dof, arm.dof)], reflected) < 1e-10
        assert relative_error(data.qfrc_bias[arm.dof], plant.arm.bias_torque(q, qd)) < 1e-10
        # the task's position coordinates (x, y for the planar arms; a pose task's first three)
        rows = ["xyz".index(axis) for axis in plant.arm.task_axis_names if axis in ("x", "y", "z")]
        tip = data.site_xpos[arm.tip_site][rows]
        np.testing.assert_allclose(tip, plant.arm.forward_kinematics(q)[: len(rows)], rtol=0, atol=1e-12)
        if isinstance(plant.arm, TwoLinkPlanarArm):
            assert data.site_xpos[arm.tip_site][2] == 0.0
        else:
            rotation = data.site_xmat[arm.tip_site].reshape(3, 3)
            np.testing.assert_allclose(rotation, plant.arm.tip_rotation(q), rtol=0, atol=1e-12)


def test_changed_bodies_change_the_model() -> None:
    # the payload, link masses and locked positions above are not no-ops (so their tests can fail)
    q = np.array([0.4, -0.9, 1.3, -0.5, -1.2, 0.8])
    plain, changed = plant_of("ur5"), plant_of("ur5-masses-payload")
    assert relative_error(changed.reflected_inertia(q), plain.reflected_inertia(q)) > 0.05
    at_zero = dataclasses.replace(plant_of("ur5-locked-off-zero"), arm=scenario_plant("ur5-position").arm)
    assert (
        relative_error(
            plant_of("ur5-locked-off-zero").arm.bias_torque(q[:3], q[3:]), at_zero.arm.bias_torque(q[:3], q[3:])
        )
        > 1e-3
    )


def test_a_joint_frame_as_tip_is_its_child_link() -> None:
    # Pinocchio's frame of a joint is its child link's frame: wrist_3_link-tool0_fixed_joint is tool0's
    arm = dataclasses.replace(plant_of("ur5-position").arm, tip_frame="wrist_3_link-tool0_fixed_joint")
    plant = dataclasses.replace(plant_of("ur5-position"), arm=arm)
    model = build_mujoco_arm(plant, timestep=1e-3)
    q = np.array([0.2, -1.0, 1.4])
    data = forward(model, q, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(data.site_xpos[model.tip_site], arm.forward_kinematics(q), rtol=0, atol=1e-12)
    assert model.model.site_bodyid[model.tip_site] == model.model.body("tool0").id


@pytest.mark.parametrize("kind", ["hinge", "slide"])
def test_locking_a_joint_puts_its_body_where_the_joint_does(kind: str) -> None:
    # a joint away from its body's origin, a tilted axis, a turned body, ref != 0: what no URDF import gives
    def spec_with_joint():
        spec = mujoco.MjSpec()
        parent = spec.worldbody.add_body(name="parent", pos=[0.1, -0.2, 0.3], quat=[0.9, 0.1, -0.3, 0.2])
        parent.add_joint(name="first", axis=[0.0, 1.0, 0.0])
        body = parent.add_body(name="body", pos=[0.4, 0.1, -0.2], quat=[0.5, 0.5, -0.1, 0.7], mass=1.0)
        body.inertia = [0.01, 0.02, 0.025]
        joint_type = mujoco.mjtJoint.mjJNT_HINGE if kind == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE
        body.add_joint(name="locked", type=joint_type, pos=[0.2, -0.3, 0.1], axis=[0.3, -0.5, 0.8], ref=0.15)
        body.add_body(name="child", pos=[0.0, 0.3, 0.0], mass=0.5, inertia=[0.01, 0.01, 0.01])
        parent.mass, parent.inertia = 1.0, [0.01, 0.01, 0.01]
        return spec

    value = 0.7
    moving = spec_with_joint().compile()
    data = mujoco.MjData(moving)
    data.qpos[:] = [0.25, value]
    mujoco.mj_kinematics(moving, data)
    spec = spec_with_joint()
    _lock(mujoco, spec, spec.joint("locked"), value)
    locked = spec.compile()
    assert locked.njnt == 1
    frozen = mujoco.MjData(locked)
    frozen.qpos[:] = [0.25]
    mujoco.mj_kinematics(locked, frozen)
    for name in ("body", "child"):
        np.testing.assert_allclose(frozen.body(name).xpos, data.body(name).xpos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(frozen.body(name).xmat, data.body(name).xmat, rtol=0, atol=1e-14)


# -- the full derivative ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(QUASI_STATIC_CASES))
def test_quasi_static_derivative_equals_edrm(case: str) -> None:
    plant = plant_of(case)
    n = plant.n_joints
    arm = build_mujoco_arm(plant, timestep=1e-3)
    for q, qd, u in random_states(n, seed=11):
        data = forward(arm, q, qd, u)
        expected = plant.derivative(0.0, np.concatenate((q, qd)), u)[n:]
        assert relative_error(data.qacc[arm.dof], expected) < 1e-9


@pytest.mark.parametrize("case", list(INDUCTIVE_CASES))
def test_inductive_derivative_equals_edrm_with_mujoco_current_one_step_ahead(case: str) -> None:
    """``act_dot`` is edrm's current derivative; the torque is ``Km / r`` times the current one step ahead.

    MuJoCo's dcmotor (``actearly``, which it does not let us turn off) uses ``i + i' (L / R) (1 - exp(-h R / L))``
    for the torque: with that current edrm's ``q''`` is MuJoCo's ``qacc`` to round-off, and the difference from
    ``q''`` at ``i`` itself falls in proportion to the step ``h`` (first order, docs/design.md section 6).
    """
    plant = plant_of(case)
    n = plant.n_joints
    tau = plant.L / plant.R
    rng = np.random.default_rng(5)
    for q, qd, u in random_states(n, count=3, seed=3):
        current = rng.uniform(-5.0, 5.0, n)
        x = np.concatenate((q, qd, current))
        expected = plant.derivative(0.0, x, u)
        deviation = []
        for step in (1e-5, 1e-6):
            arm = build_mujoco_arm(plant, timestep=step)
            data = forward(arm, q, qd, u, current)
            assert relative_error(data.act_dot[arm.act], expected[2 * n :]) < 1e-9
            ahead = current + expected[2 * n :] * tau * (1.0 - np.exp(-step / tau))
            at_ahead = plant.derivative(0.0, np.concatenate((q, qd, ahead)), u)[n : 2 * n]
            assert relative_error(data.qacc[arm.dof], at_ahead) < 1e-9
            deviation.append(relative_error(data.qacc[arm.dof], expected[n : 2 * n]))
        assert 9.0 < deviation[0] / deviation[1] < 11.0  # first order in the step


# -- energy -----------------------------------------------------------------------------------------------------------
#: Initial state of the energy runs (ur5, all six joints): rad and rad/s, everything moving.
Q0 = np.array([0.3, -1.2, 1.4, -0.8, -1.5, 0.4])
QD0 = np.array([1.0, -0.8, 1.2, 1.5, -1.0, 2.0])


@functools.cache
def conservative_ur5() -> ElectricallyDrivenArm:
    return scenario_plant("ur5", {"motors.B": 0.0})  # no friction by default


def mujoco_energy_drift(step: float) -> tuple[float, float]:
    """(initial energy, max |E(t) - E(0)| / E(0) over 10 s) from MuJoCo's own energy, motors disconnected."""
    arm = build_mujoco_arm(conservative_ur5(), timestep=step, disconnected=True)
    arm.model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos], data.qvel[arm.dof] = Q0, QD0
    mujoco.mj_forward(arm.model, data)
    initial = float(np.sum(data.energy))
    drift = 0.0
    for _ in range(int(round(10.0 / step))):
        mujoco.mj_step(arm.model, data)
        # after an RK4 step data.energy is that of RK4's last stage, not of the new state: mj_forward computes it
        mujoco.mj_forward(arm.model, data)
        drift = max(drift, abs(float(np.sum(data.energy)) - initial))
    return initial, drift / abs(initial)


def test_mujoco_conserves_energy_with_the_motors_disconnected() -> None:
    """10 s of RK4 at 1 ms: the energy (links and armature) drifts by 1.7e-10 of itself, RK4's truncation error.

    Measured (MuJoCo 4.1): 1.69e-10 at 1 ms and 1.07e-11 at 0.5 ms, a ratio of 15.7 = 2^4 (RK4's order): the
    drift is the integrator's, not the model's (a missing or extra force would not shrink with h^4). 1e-9 leaves a
    factor 6. MuJoCo's energy at the start is edrm's stored energy (a check of the armature in the kinetic energy).
    """
    initial, drift = mujoco_energy_drift(1e-3)
    assert abs(initial - conservative_ur5().stored_energy(np.concatenate((Q0, QD0)))) < 1e-12 * abs(initial)
    assert drift < 1e-9
    _, half = mujoco_energy_drift(5e-4)
    assert 10.0 < drift / half < 22.0


def test_edrm_conserves_energy_with_the_motors_disconnected() -> None:
    """The same 10 s for edrm's model at 1 ms by edrm's RK4: the same drift class (measured 1.69e-10, as MuJoCo's)."""
    plant = conservative_ur5()
    n = plant.n_joints

    def dynamics(t: float, x: np.ndarray) -> np.ndarray:
        q, qd = x[:n], x[n:]
        return np.concatenate((qd, np.linalg.solve(plant.reflected_inertia(q), -plant.arm.bias_torque(q, qd))))

    x = np.concatenate((Q0, QD0))
    initial = plant.stored_energy(x)
    drift = 0.0
    for k in range(10_000):
        x = rk4_step(dynamics, k * 1e-3, x, 1e-3)
        if k % 10 == 9:
            drift = max(drift, abs(plant.stored_energy(x) - initial))
    assert drift / abs(initial) < 1e-9


# -- what the model cannot represent ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class OtherArm(RigidArm):
    """An arm kind the MuJoCo model does not know (the two-link arm behind another class)."""

    inner: TwoLinkPlanarArm = dataclasses.field(default_factory=TwoLinkPlanarArm)

    @property
    def n_joints(self) -> int:
        return 2

    def mass_matrix(self, q):
        return self.inner.mass_matrix(q)

    def coriolis_matrix(self, q, qd):
        return self.inner.coriolis_matrix(q, qd)

    def gravity_torque(self, q):
        return self.inner.gravity_torque(q)

    def potential_energy(self, q):
        return self.inner.potential_energy(q)

    def forward_kinematics(self, q):
        return self.inner.forward_kinematics(q)

    def jacobian(self, q):
        return self.inner.jacobian(q)

    def jacobian_dot(self, q, qd):
        return self.inner.jacobian_dot(q, qd)

    def parameters(self):
        return self.inner.parameters()

    def with_parameters(self, values):
        return self

    def inverse_kinematics(self, h, *, q_guess=None):
        return self.inner.inverse_kinematics(h)


UNSUPPORTED = {
    "coulomb": (
        lambda: scenario_plant("paper", {"friction.coulomb": [0.1, 0.0]}),
        r"^friction\.coulomb = \[0\.1, 0\]: ",
    ),
    "step-load": (
        lambda: scenario_plant("paper", {"load": {"kind": "step", "level": [0.5, 0.0]}}),
        r"^load\.kind = 'step': ",
    ),
    "sinusoid-load": (
        lambda: scenario_plant("paper", {"load": {"kind": "sinusoid", "amplitude": [0.5, 0.1], "frequency": 2.0}}),
        r"^load\.kind = 'sinusoid': ",
    ),
    "km-kb-with-inductance": (
        lambda: scenario_plant("paper", {"motors.L": 1e-3, "motors.Kb": [0.03, 0.035]}),
        r"^motors\.Km / motors\.Kb: with L > 0 MuJoCo's dcmotor uses one constant .* on joint\(s\) q2; ",
    ),
    "other-arm": (lambda: ElectricallyDrivenArm(arm=OtherArm(), motors=(DCMotor(), DCMotor())), r"^arm: a OtherArm "),
}


@pytest.mark.parametrize("case", list(UNSUPPORTED))
def test_unsupported_options_are_config_errors_naming_the_option(case: str) -> None:
    make, pattern = UNSUPPORTED[case]
    plant = make()
    reason = mujoco_unsupported_reason(plant)
    assert reason is not None and "simulation.plant_engine = 'edrm'" in reason
    with pytest.raises(ConfigError, match=pattern) as raised:
        build_mujoco_arm(plant, timestep=1e-3)
    assert str(raised.value) == reason


def test_supported_plants_have_no_reason() -> None:
    for case in ("paper", "paper-viscous-friction", "paper-km-kb-drawn", "paper-L", "ur5-masses-payload"):
        assert mujoco_unsupported_reason(plant_of(case)) is None


@pytest.mark.parametrize("timestep", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_timestep(timestep: float) -> None:
    with pytest.raises(ConfigError, match=r"^timestep: "):
        build_mujoco_arm(plant_of("paper"), timestep=timestep)


@pytest.fixture()
def paper_copy(tmp_path: Path) -> tuple[Path, ElectricallyDrivenArm]:
    """The paper-urdf plant read from a copy of its URDF in tmp_path (which a test may then break)."""
    path = tmp_path / "paper.urdf"
    shutil.copyfile(paper_two_link_urdf(), path)
    plant = plant_of("paper-urdf")
    return path, dataclasses.replace(plant, arm=dataclasses.replace(plant.arm, urdf=str(path), label=""))


BROKEN_URDFS = {
    "truncated": ("<robot name='paper'><link name='base'/", r"it is not well-formed XML"),
    "refused": (
        "<robot name='paper'><link name='base'/><joint name='joint1' type='revolute'><parent link='base'/>"
        "<child link='nowhere'/><axis xyz='0 0 1'/></joint></robot>",
        r"URDF joint parent or child missing",
    ),
}


@pytest.mark.parametrize("case", list(BROKEN_URDFS))
def test_a_urdf_mujoco_cannot_import_is_a_config_error(case: str, paper_copy) -> None:
    path, plant = paper_copy
    build_mujoco_arm(plant, timestep=1e-3)  # the copy imports
    text, detail = BROKEN_URDFS[case]
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"^arm\.urdf: MuJoCo cannot import paper\.urdf: .*" + detail) as raised:
        build_mujoco_arm(plant, timestep=1e-3)
    assert raised.value.__cause__ is None and raised.value.__suppress_context__
    assert "\n" not in str(raised.value)


def test_a_missing_urdf_is_a_config_error(paper_copy) -> None:
    path, plant = paper_copy
    path.unlink()
    with pytest.raises(ConfigError, match=r"^arm\.urdf: MuJoCo cannot import paper\.urdf: the file cannot be read"):
        build_mujoco_arm(plant, timestep=1e-3)


def test_missing_mujoco_says_how_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    message = "simulation.plant_engine: 'mujoco' needs the mujoco package; install it with pip install \"edrm[mujoco]\""
    with pytest.raises(ConfigError) as raised:
        import_mujoco()
    assert str(raised.value) == message
    with pytest.raises(ConfigError, match=r"^simulation\.plant_engine: 'mujoco' needs"):
        build_mujoco_arm(plant_of("paper"), timestep=1e-3)
