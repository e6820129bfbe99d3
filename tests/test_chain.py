"""The compiled chain model (edrm.simulation._chain) equals the arm's own Pinocchio methods.

D, C q' + g, g, h, J and J' q' at many random states, for the shipped URDF presets, a payload, locked joints,
a joint order other than the model's, prismatic and unaligned joints, planar planes, pose tasks near 0,
pi/2 and pi - 0.15 from R_ref, and kinematic trees (a URDF arm is a chain; a tree comes from a bare Pinocchio
model); the canonical frames of the export reproduce Pinocchio's data; the exported model pickles, and one
compilation serves every robot.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pickle
import types
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from edrm import scenarios  # noqa: E402
from edrm._rotations import right_jacobian_inverse, right_jacobian_inverse_rate  # noqa: E402
from edrm.errors import ConfigError  # noqa: E402
from edrm.models._robots import robot_urdf  # noqa: E402
from edrm.models._urdf import UrdfArm  # noqa: E402
from edrm.simulation._chain import (  # noqa: E402
    JOINT_ROW,
    TIP_ROW,
    ChainModel,
    chain_dynamics_at,
    chain_gravity,
    chain_task_size,
    chain_terms,
    chain_terms_work,
    chain_workspace,
    export_chain,
    log_rotation,
)

RTOL, ATOL = 1e-10, 1e-12
SHUFFLED_UR5 = (
    "wrist_2_joint",
    "elbow_joint",
    "shoulder_pan_joint",
    "wrist_3_joint",
    "shoulder_lift_joint",
    "wrist_1_joint",
)
PAYLOAD = {
    "payload_mass": 0.7,
    "payload_com": (0.02, -0.01, 0.05),
    "payload_inertia": (0.003, 0.004, 0.005, 0.0002, -0.0001, 0.0003),
}

# a chain with an unaligned revolute axis and an unaligned prismatic joint in its middle, and a tip offset
_CHAIN_URDF = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.05 0.01 0.2" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.03" iyy="0.04" izz="0.02" ixy="0.001" ixz="-0.002" iyz="0.003"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 -0.02 0.03" rpy="-0.2 0.1 0.0"/><mass value="1.2"/>
    <inertia ixx="0.01" iyy="0.012" izz="0.015" ixy="0.0005" ixz="0.0" iyz="-0.001"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.15 0.0 -0.01" rpy="0.0 0.3 -0.1"/><mass value="0.8"/>
    <inertia ixx="0.004" iyy="0.006" izz="0.005" ixy="0.0" ixz="0.0002" iyz="0.0"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="10" velocity="5"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0.05 0.4" rpy="0.3 -0.2 0.5"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-0.2" upper="0.3" effort="10" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.2 0 0" rpy="0.4 0.1 -0.3"/>
    <axis xyz="0 0.8 0.6"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.25 0.03 -0.04" rpy="0.2 0.3 0.1"/></joint>
</robot>
"""


# a tree: a side branch off l1 (revolute, then prismatic), a second joint on the base, and the tip on l3
_TREE_URDF = """<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.02 0.01 0.15" rpy="0.2 -0.1 0.3"/><mass value="1.5"/>
    <inertia ixx="0.02" iyy="0.03" izz="0.015" ixy="0.001" ixz="0.0" iyz="0.002"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.12 0.0 0.02"/><mass value="1.0"/>
    <inertia ixx="0.004" iyy="0.01" izz="0.012" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.1 -0.01 0.0" rpy="0.3 0.2 0.1"/><mass value="0.6"/>
    <inertia ixx="0.002" iyy="0.003" izz="0.004" ixy="0.0001" ixz="-0.0002" iyz="0.0"/></inertial></link>
  <link name="s1"><inertial><origin xyz="0.0 0.08 0.01"/><mass value="0.7"/>
    <inertia ixx="0.003" iyy="0.001" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="s2"><inertial><origin xyz="0.0 0.05 0.0" rpy="0.0 0.0 0.4"/><mass value="0.3"/>
    <inertia ixx="0.0008" iyy="0.0005" izz="0.0009" ixy="0.00005" ixz="0" iyz="0"/></inertial></link>
  <link name="r1"><inertial><origin xyz="0.0 -0.1 0.05"/><mass value="0.9"/>
    <inertia ixx="0.004" iyy="0.002" izz="0.005" ixy="0" ixz="0" iyz="0.0003"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="side1" type="revolute"><parent link="l1"/><child link="s1"/><origin xyz="0 0.1 0.3" rpy="0.1 0 0.2"/>
    <axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="side2" type="prismatic"><parent link="s1"/><child link="s2"/><origin xyz="0 0.15 0"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-0.1" upper="0.2" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.05 0 0.35" rpy="0 0.3 0"/>
    <axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="10" velocity="5"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.25 0 0" rpy="0.2 -0.1 0.3"/>
    <axis xyz="0.36 0.48 0.8"/><limit lower="-2.5" upper="2.5" effort="10" velocity="5"/></joint>
  <joint name="root2" type="revolute"><parent link="base"/><child link="r1"/><origin xyz="0.3 0 0.1" rpy="0 0 0.5"/>
    <axis xyz="0 -1 0"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.2 0.02 -0.03" rpy="0.1 0.2 0.3"/></joint>
</robot>
"""


@functools.cache
def preset_arm(name: str) -> UrdfArm:
    """The plant's arm of a preset (built once: a scenario's build takes a second or more)."""
    return scenarios.preset(name).build().plant.arm


def ur5(**changes) -> UrdfArm:
    settings = {"urdf": robot_urdf("ur5"), "tip_frame": "tool0", "label": "ur5", "key": "arm.robot"}
    return UrdfArm(**{**settings, **changes})


def panda(**changes) -> UrdfArm:
    # panda_joint4's limits exclude 0: it is locked at -1.5 rad
    settings = {"urdf": robot_urdf("panda"), "locked": {"panda_joint4": -1.5}, "label": "panda", "key": "arm.robot"}
    return UrdfArm(**{**settings, **changes})


def slider(tmp_path_factory: pytest.TempPathFactory) -> UrdfArm:
    path = tmp_path_factory.mktemp("chain") / "slider.urdf"
    path.write_text(_CHAIN_URDF)
    return UrdfArm(urdf=str(path), tip_frame="tip", gravity=(0.3, -1.2, -9.7))


ARMS = {
    "ur5 (pose, 6 joints)": lambda _: preset_arm("ur5"),
    "ur5-position": lambda _: preset_arm("ur5-position"),
    "paper-urdf": lambda _: preset_arm("paper-urdf"),
    "z1-position": lambda _: preset_arm("z1-position"),
    "ur5 pose, payload": lambda _: dataclasses.replace(preset_arm("ur5"), **PAYLOAD),
    "ur5 position, payload, locked wrist": lambda _: ur5(
        joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"),
        locked={"wrist_1_joint": 0.4, "wrist_2_joint": -1.1, "wrist_3_joint": 2.0},
        **PAYLOAD,
    ),
    "ur5, joints out of model order": lambda _: ur5(
        joints=("elbow_joint", "shoulder_pan_joint", "shoulder_lift_joint")
    ),
    "ur5 pose, joints out of model order": lambda _: ur5(
        task="pose",
        joints=SHUFFLED_UR5,
        reference_orientation=(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0),
        **PAYLOAD,
    ),
    "ur5 planar yz": lambda _: ur5(joints=("shoulder_lift_joint", "elbow_joint"), task="planar", plane="yz"),
    "ur5 planar xz": lambda _: ur5(joints=("elbow_joint", "shoulder_lift_joint"), task="planar", plane="xz"),
    "panda, prismatic finger (PY)": lambda _: panda(
        tip_frame="panda_leftfinger", joints=("panda_joint1", "panda_finger_joint1", "panda_joint2")
    ),
    "panda, prismatic finger (unaligned)": lambda _: panda(
        tip_frame="panda_rightfinger", joints=("panda_joint2", "panda_joint3", "panda_finger_joint2")
    ),
    "panda pose, prismatic finger": lambda _: panda(
        tip_frame="panda_leftfinger",
        task="pose",
        joints=("panda_joint1", "panda_joint2", "panda_joint3", "panda_joint5", "panda_joint6", "panda_finger_joint1"),
    ),
    "finger_edu (unaligned revolute)": lambda _: UrdfArm(urdf=robot_urdf("finger_edu"), tip_frame="finger_tip_link"),
    "urdf with unaligned prismatic and revolute joints": slider,
}


@pytest.fixture(scope="module", params=list(ARMS))
def arm(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> UrdfArm:
    return ARMS[request.param](tmp_path_factory)


def joint_axes(arm: UrdfArm) -> np.ndarray:
    """The unit axis of each joint of the arm's reduced Pinocchio model, in its joint frame, shape (n, 3)."""
    axes = []
    for joint in list(arm._model.joints)[1:]:
        kind = str(joint.shortname())
        if kind in ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY", "JointModelPZ"):
            axes.append(np.eye(3)["XYZ".index(kind[-1])])
        else:  # RevoluteUnaligned, PrismaticUnaligned
            axis = np.array(joint.extract().axis, dtype=float)
            axes.append(axis / np.linalg.norm(axis))
    return np.array(axes)


def random_states(arm: UrdfArm, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """States: q uniform within the joint limits (or +/- pi without them), q' ~ N(0, 1)."""
    rng = np.random.default_rng(seed)
    lower, upper = arm._lower, arm._upper
    limited = np.isfinite(lower) & np.isfinite(upper) & (lower < upper)
    low = np.where(limited, lower, -math.pi)
    high = np.where(limited, upper, math.pi)
    return [(rng.uniform(low, high), rng.normal(size=arm.n_joints)) for _ in range(count)]


def terms(model: ChainModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
    n, m = model.parent.shape[0], chain_task_size(model)
    D, bias, h, J, jdqd = np.empty((n, n)), np.empty(n), np.empty(m), np.empty((m, n)), np.empty(m)
    chain_terms(model, q, qd, True, D, bias, h, J, jdqd)
    return D, bias, h, J, jdqd


def reference_terms(arm: UrdfArm, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
    return (
        arm.mass_matrix(q),
        arm.bias_torque(q, qd),
        arm.forward_kinematics(q),
        arm.jacobian(q),
        arm.jacobian_dot_times_qd(q, qd),
    )


def assert_terms_equal(arm: UrdfArm, model: ChainModel, q: np.ndarray, qd: np.ndarray) -> None:
    names = ("D", "C q' + g", "h", "J", "J' q'")
    for name, got, expected in zip(names, terms(model, q, qd), reference_terms(arm, q, qd), strict=True):
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL, err_msg=f"{name} at q = {q!r}, q' = {qd!r}")


def pose_angle(arm: UrdfArm, q: np.ndarray) -> float:
    return float(np.linalg.norm(arm.forward_kinematics(q)[3:])) if arm.task == "pose" else 0.0


# -- agreement with Pinocchio ------------------------------------------------------------------------
def test_export_matches_the_arm(arm: UrdfArm) -> None:
    model = export_chain(arm)
    n = arm.n_joints
    assert chain_task_size(model) == arm.n_task
    assert model.parent.shape == (n,) and model.order.shape == (n,)
    assert sorted(model.order.tolist()) == list(range(n))
    assert all(model.parent[i] < i for i in range(n))
    for field, value in zip(ChainModel._fields, model, strict=True):
        assert isinstance(value, np.ndarray) and value.flags.c_contiguous, field
        assert value.dtype == (np.int64 if field in ("parent", "prismatic", "tip", "task", "order") else np.float64)
    np.testing.assert_allclose(model.gravity, arm.gravity, rtol=0.0, atol=0.0)
    np.testing.assert_allclose(model.frame_rotation[:, :, 2], joint_axes(arm), rtol=0.0, atol=1e-15)


def test_canonical_frames_reproduce_pinocchio(arm: UrdfArm) -> None:
    # the kernels' data: every joint frame turned by C_i (C_i e_z = axis), placements, bodies and the tip with it
    model = export_chain(arm)
    n = arm.n_joints
    assert model.joint_rows.shape == (n, JOINT_ROW) and model.tip_row.shape == (TIP_ROW,)
    pinocchio = arm._model
    for i in range(n):
        c = model.frame_rotation[i]
        np.testing.assert_allclose(c.T @ c, np.eye(3), rtol=0.0, atol=1e-15)
        assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-15)
        if np.array_equal(joint_axes(arm)[i], [0.0, 0.0, 1.0]):
            np.testing.assert_array_equal(c, np.eye(3))  # +z joints keep Pinocchio's frame exactly
        outer = model.frame_rotation[model.parent[i]] if model.parent[i] >= 0 else np.eye(3)
        row = model.joint_rows[i]
        placement, body = pinocchio.jointPlacements[i + 1], pinocchio.inertias[i + 1]
        np.testing.assert_allclose(row[:9].reshape(3, 3), outer.T @ placement.rotation @ c, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(row[9:12], outer.T @ placement.translation, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(row[12:15], c.T @ body.lever, rtol=0.0, atol=1e-15)
        rotated = c.T @ body.inertia @ c
        inertia = [rotated[0, 0], rotated[1, 1], rotated[2, 2], rotated[0, 1], rotated[0, 2], rotated[1, 2]]
        np.testing.assert_allclose(row[15:21], inertia, rtol=1e-15, atol=1e-18)
        assert row[21] == body.mass
    frame = pinocchio.frames[arm._frame].placement
    c = model.frame_rotation[model.tip[0]]
    np.testing.assert_allclose(model.tip_row[:9].reshape(3, 3), c.T @ frame.rotation, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(model.tip_row[9:], c.T @ frame.translation, rtol=0.0, atol=1e-15)


def test_terms_equal_pinocchio_at_random_states(arm: UrdfArm) -> None:
    model = export_chain(arm)
    checked = 0
    for q, qd in random_states(arm, 200, seed=7):
        if pose_angle(arm, q) > math.pi - 0.1:  # the pose coordinate is cut at pi: paths stay below pi - 0.1
            continue
        assert_terms_equal(arm, model, q, qd)
        checked += 1
    assert checked >= 100


def test_gravity_equals_pinocchio(arm: UrdfArm) -> None:
    model = export_chain(arm)
    out = np.empty(arm.n_joints)
    for q, _ in random_states(arm, 50, seed=8):
        chain_gravity(model, q, out)
        np.testing.assert_allclose(out, arm.gravity_torque(q), rtol=RTOL, atol=ATOL)


def test_workspace_variant_and_without_task(arm: UrdfArm) -> None:
    model = export_chain(arm)
    n, m = arm.n_joints, arm.n_task
    work = chain_workspace(model)
    (q, qd), *_ = random_states(arm, 1, seed=9)
    expected = terms(model, q, qd)
    D, bias, h, J, jdqd = np.empty((n, n)), np.empty(n), np.empty(m), np.empty((m, n)), np.empty(m)
    chain_terms_work(model, q, qd, True, D, bias, h, J, jdqd, work)
    for got, want in zip((D, bias, h, J, jdqd), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    # without the task, h, J and J' q' are left as they are (here: nan), and D and the bias are the same
    h, J, jdqd = np.full(m, np.nan), np.full((m, n), np.nan), np.full(m, np.nan)
    chain_terms(model, q, qd, False, D, bias, h, J, jdqd)
    np.testing.assert_array_equal(D, expected[0])
    np.testing.assert_array_equal(bias, expected[1])
    assert np.all(np.isnan(h)) and np.all(np.isnan(J)) and np.all(np.isnan(jdqd))


def other_bodies(model: ChainModel, seed: int) -> ChainModel:
    """``model`` with other masses, centres of mass, inertias and gravity: the same geometry, other dynamics."""
    rng = np.random.default_rng(seed)
    rows = model.joint_rows.copy()
    rows[:, 12:15] += rng.normal(scale=0.05, size=(rows.shape[0], 3))  # com
    rows[:, 15:21] *= rng.uniform(0.5, 1.5, size=(rows.shape[0], 6))  # inertia (products of inertia scaled too)
    rows[:, 21] *= rng.uniform(0.5, 1.5, size=rows.shape[0])  # mass
    return model._replace(joint_rows=rows, gravity=np.array([0.2, -0.1, -9.5]))


def check_dynamics_from_other_pass(model: ChainModel, q: np.ndarray, qd: np.ndarray, seed: int) -> None:
    """chain_dynamics_at from a pass over ``model`` equals a pass over ``other_bodies(model)``, bit for bit."""
    other = other_bodies(model, seed)
    n, m = q.size, chain_task_size(model)
    D, bias, h, J, jdqd = np.empty((n, n)), np.empty(n), np.empty(m), np.empty((m, n)), np.empty(m)
    kinematics = chain_workspace(model)
    chain_terms_work(model, q, qd, True, D, bias, h, J, jdqd, kinematics)
    got_d, got_bias = np.full((n, n), np.nan), np.full(n, np.nan)
    chain_dynamics_at(other, kinematics, got_d, got_bias, chain_workspace(model))
    want_d, want_bias = np.empty((n, n)), np.empty(n)
    chain_terms_work(other, q, qd, False, want_d, want_bias, h, J, jdqd, chain_workspace(model))
    np.testing.assert_array_equal(got_d, want_d)
    np.testing.assert_array_equal(got_bias, want_bias)
    assert not np.allclose(got_d, D) and not np.allclose(got_bias, bias)  # other dynamics indeed


def test_dynamics_from_another_pass(arm: UrdfArm) -> None:
    # the closed loop's first RK4 stage: the true arm's D and C q' + g from the controller's pass over its model
    model = export_chain(arm)
    for seed, (q, qd) in enumerate(random_states(arm, 5, seed=21)):
        check_dynamics_from_other_pass(model, q, qd, seed)


# -- kinematic trees (the general path: a parent that is not the previous joint) -----------------------
def tree_arm(tmp_path_factory: pytest.TempPathFactory, task: str, joints: tuple[str, ...]) -> types.SimpleNamespace:
    """The full Pinocchio model of _TREE_URDF as the parts of a UrdfArm that export_chain reads (no locking)."""
    path = tmp_path_factory.mktemp("tree") / "tree.urdf"
    path.write_text(_TREE_URDF)
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.3, -0.4, -9.7])
    reference = pin.exp3(np.array([0.4, -0.2, 0.9]))
    rows = {"planar": (0, 2), "position": (0, 1, 2), "pose": (0, 1, 2)}[task]
    return types.SimpleNamespace(
        _model=model, _name="tree.urdf", _frame=model.getFrameId("tip"), tip_frame="tip", task=task,
        _rows=rows, _reference_t=reference.T, joint_names=joints,
    )  # fmt: skip


def tree_reference(arm: types.SimpleNamespace, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pinocchio's D, C q' + g, h, J and J' q' of a tree_arm, in model order (the formulas of UrdfArm's)."""
    model, frame = arm._model, arm._frame
    data = model.createData()
    mass = np.array(pin.crba(model, data, q))
    mass = np.triu(mass) + np.triu(mass, 1).T
    bias = np.array(pin.nonLinearEffects(model, data, q, qd))
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, qd, np.zeros_like(qd))
    placement = pin.updateFramePlacement(model, data, frame)
    local = np.array(pin.getFrameJacobian(model, data, frame, pin.LOCAL))
    linear = np.array(pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear)
    rows = list(arm._rows)
    h, jac, jdqd = placement.translation[rows], (placement.rotation @ local[:3])[rows], linear[rows]
    if arm.task == "pose":
        phi = np.array(pin.log3(arm._reference_t @ placement.rotation))
        inverse = right_jacobian_inverse(phi)
        omega = pin.getFrameVelocity(model, data, frame, pin.LOCAL).angular
        alpha = pin.getFrameAcceleration(model, data, frame, pin.LOCAL).angular
        rate = right_jacobian_inverse_rate(phi, inverse @ omega) @ omega + inverse @ alpha
        h, jac, jdqd = np.concatenate((h, phi)), np.vstack((jac, inverse @ local[3:])), np.concatenate((jdqd, rate))
    return mass, bias, h, jac, jdqd


@pytest.mark.parametrize(
    ("task", "joints"),
    [
        ("pose", ("side2", "j3", "root2", "j1", "side1", "j2")),  # all six: a branch, a second root, arm order
        ("position", ("j1", "side1", "side2", "j2", "j3", "root2")),
        ("planar", ("root2", "j1", "j2", "j3", "side1", "side2")),
    ],
)
def test_trees_equal_pinocchio(tmp_path_factory: pytest.TempPathFactory, task: str, joints: tuple[str, ...]) -> None:
    arm = tree_arm(tmp_path_factory, task, joints)
    model = export_chain(arm)
    n = model.parent.shape[0]
    assert n == 6 and any(model.parent[i] != i - 1 for i in range(n))  # the general path, not the chain's
    assert int((model.parent < 0).sum()) == 2  # two joints on the base
    order = model.order  # arm position k is model joint order[k]
    rng = np.random.default_rng(13)
    names = ("D", "C q' + g", "h", "J", "J' q'")
    checked = 0
    for _ in range(150):
        q_model, qd_model = rng.uniform(-2.0, 2.0, n), rng.normal(size=n)
        q_model[model.prismatic == 1] *= 0.05
        mass, bias, h, jac, jdqd = tree_reference(arm, q_model, qd_model)
        if task == "pose" and float(np.linalg.norm(h[3:])) > math.pi - 0.1:  # as in the random-state test
            continue
        expected = (mass[np.ix_(order, order)], bias[order], h, jac[:, order], jdqd)
        for name, got, want in zip(names, terms(model, q_model[order], qd_model[order]), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, err_msg=f"{name} at q = {q_model!r}")
        checked += 1
    assert checked >= 100
    check_dynamics_from_other_pass(model, rng.uniform(-2.0, 2.0, n) * 0.1, rng.normal(size=n), seed=5)
    # the joints that do not move the tip (the branch, the second root) have zero columns
    _, _, _, jac, _ = terms(model, np.full(n, 0.3), np.zeros(n))
    for k, name in enumerate(joints):
        assert np.any(jac[:, k] != 0.0) == (name in ("j1", "j2", "j3")), name


# -- pose tasks near 0, pi/2 and pi - 0.15 from the reference orientation ---------------------------------
@pytest.mark.parametrize("offset", [0.0, 1e-9, 1e-6, 1e-3, 0.05, 0.3, math.pi / 2, math.pi - 0.15])
def test_pose_terms_near_the_reference(offset: float) -> None:
    base = preset_arm("ur5")
    rng = np.random.default_rng(11)
    q0 = rng.uniform(-math.pi, math.pi, 6)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    reference = base.tip_rotation(q0) @ pin.exp3(-offset * axis)  # R(q0) = R_ref exp([offset axis])
    arm = dataclasses.replace(base, reference_orientation=tuple(reference.reshape(-1)))
    model = export_chain(arm)
    assert float(np.linalg.norm(arm.forward_kinematics(q0)[3:])) == pytest.approx(offset, abs=1e-12)
    assert_terms_equal(arm, model, q0, rng.normal(size=6))
    for scale in (1e-8, 1e-5, 1e-3):  # states around q0: angles within about that much of ``offset``
        for _ in range(10):
            assert_terms_equal(arm, model, q0 + scale * rng.normal(size=6), rng.normal(size=6))


def test_log_rotation_is_accurate_from_0_to_pi() -> None:
    rng = np.random.default_rng(12)
    for angle in [0.0, 1e-12, 1e-8, 1e-4, 1e-3, 0.1, 1.0, 2.0, 2.09, 2.1, 3.0, math.pi - 1e-3, math.pi - 1e-6]:
        for _ in range(20):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            phi = angle * axis
            got = np.array(log_rotation(*pin.exp3(phi).reshape(-1)))
            np.testing.assert_allclose(got, phi, rtol=0.0, atol=4e-16 * max(angle, 1e-300) + 1e-15 * angle**2)


# -- the exported model: pickles; one compilation for every robot; errors ---------------------------------
def test_exported_model_pickles() -> None:
    arm = preset_arm("ur5")
    model = export_chain(arm)
    copy = pickle.loads(pickle.dumps(model))
    assert type(copy) is ChainModel
    for field, a, b in zip(ChainModel._fields, model, copy, strict=True):
        np.testing.assert_array_equal(a, b, err_msg=field)
        assert a.dtype == b.dtype, field
    q, qd = np.full(6, 0.4), np.full(6, -0.7)
    for a, b in zip(terms(model, q, qd), terms(copy, q, qd), strict=True):
        np.testing.assert_array_equal(a, b)


def test_one_compilation_serves_every_robot() -> None:
    six = export_chain(preset_arm("ur5"))
    two = export_chain(preset_arm("paper-urdf"))
    terms(six, np.zeros(6), np.zeros(6))
    before = list(chain_terms.signatures)
    terms(two, np.zeros(2), np.zeros(2))  # another robot, other sizes: the same argument types
    assert list(chain_terms.signatures) == before
    assert len(set(before)) == len(before)


def test_export_rejects_other_joint_types() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelHZ(0.01), pin.SE3.Identity(), "screw")  # one coordinate, but helical
    with pytest.raises(ConfigError, match=r"'screw'.*JointModelHZ.*revolute and prismatic"):
        export_chain(types.SimpleNamespace(_model=model, _name="stub"))


def test_the_cases_have_what_their_names_say(tmp_path_factory: pytest.TempPathFactory) -> None:
    def model(name: str) -> ChainModel:
        return export_chain(ARMS[name](tmp_path_factory))

    assert model("panda, prismatic finger (PY)").prismatic.tolist() == [0, 0, 1]
    assert model("panda pose, prismatic finger").prismatic.tolist() == [0, 0, 0, 0, 0, 1]
    unaligned = model("panda, prismatic finger (unaligned)")
    assert unaligned.prismatic.tolist() == [0, 0, 1]
    slider_model = model("urdf with unaligned prismatic and revolute joints")
    assert slider_model.prismatic.tolist() == [0, 1, 0]
    np.testing.assert_allclose(
        slider_model.frame_rotation[1:, :, 2], [[0.6, 0.0, 0.8], [0.0, 0.8, 0.6]], rtol=0.0, atol=1e-15
    )
    for name in ("ur5, joints out of model order", "ur5 pose, joints out of model order", "ur5 planar xz"):
        assert model(name).order.tolist() != list(range(len(model(name).order))), name
    assert model("ur5 planar yz").task.tolist() == [0, 1, 2]
    mass = JOINT_ROW - 1  # the last entry of a joint's row
    assert model("ur5 pose, payload").joint_rows[-1, mass] == pytest.approx(
        model("ur5 (pose, 6 joints)").joint_rows[-1, mass] + 0.7
    )


def test_ur5_tip_and_order_fields() -> None:
    arm = ur5(joints=("elbow_joint", "shoulder_pan_joint", "shoulder_lift_joint"))
    model = export_chain(arm)
    assert model.order.tolist() == [2, 0, 1]
    assert model.tip.tolist() == [2]
    assert model.task.tolist() == [1, 0, 1]
    np.testing.assert_array_equal(model.reference, np.eye(3))
    assert Path(arm.urdf).name == "ur5_robot.urdf"


def test_lu_factor_and_solve_equal_numpy() -> None:
    # the closed loop's one factorisation of J: |det J| for the singularity bound, then the controller's solve
    from edrm.simulation._chain_control_kernels import lu_factor, lu_solve_factored

    rng = np.random.default_rng(3)
    for m in (2, 3, 6):
        for _ in range(20):
            matrix, rhs = rng.normal(size=(m, m)), rng.normal(size=m)
            matrix[0] *= 1e-3  # a small first row: partial pivoting swaps rows
            factored, pivots, out = matrix.copy(), np.zeros(m), np.zeros(m)
            det = lu_factor(factored, pivots)
            assert det == pytest.approx(abs(np.linalg.det(matrix)), rel=1e-12)
            assert pivots[0] != 0.0
            lu_solve_factored(factored, pivots, rhs.copy(), out)
            # backward stable: the residual is round-off of |A| |x|
            residual = np.abs(matrix @ out - rhs).max()
            assert residual <= 1e-14 * np.abs(matrix).max() * np.abs(out).sum()
            np.testing.assert_allclose(out, np.linalg.solve(matrix, rhs), rtol=1e-12 * np.linalg.cond(matrix))
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]])
    assert lu_factor(singular.copy(), np.zeros(3)) == 0.0  # a zero pivot: the loop stops as singular


def test_unrolled_ldl_solves_are_the_generators_and_solve() -> None:
    import importlib.util

    from edrm.simulation import _chain_unrolled_ldl
    from edrm.simulation._chain_plant_kernels import ldl_solve

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("generate_unrolled_ldl", root / "tools" / "generate_unrolled_ldl.py")
    assert spec is not None and spec.loader is not None
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    assert Path(_chain_unrolled_ldl.__file__).read_text() == generator.module_source()  # regenerate if this fails
    rng = np.random.default_rng(4)
    for n in range(1, _chain_unrolled_ldl.MAX_UNROLLED + 2):
        factor = rng.normal(size=(n, n))
        matrix, rhs = factor @ factor.T + 0.1 * np.eye(n), rng.normal(size=n)
        upper = np.triu(matrix, 1)
        matrix_lower = np.tril(matrix) + np.triu(np.full((n, n), np.nan), 1)  # only the lower triangle is read
        out = np.full(n, np.nan)
        done = _chain_unrolled_ldl.unrolled_ldl_solve(matrix_lower.copy(), rhs, out)
        want = np.linalg.solve(matrix, rhs)
        if n > _chain_unrolled_ldl.MAX_UNROLLED:
            assert not done and np.all(np.isnan(out))  # larger arms: the loop version
            continue
        assert done
        np.testing.assert_allclose(out, want, rtol=1e-10 * np.linalg.cond(matrix))
        looped = np.empty(n)
        ldl_solve(np.tril(matrix) + upper, rhs.copy(), looped)
        np.testing.assert_allclose(out, looped, rtol=1e-12 * np.linalg.cond(matrix), atol=0.0)
