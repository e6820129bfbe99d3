"""The Pinocchio-based URDF arm (edrm.models._urdf) and the robot registry (edrm.models._robots).

The paper's arm as a URDF equals the closed form; rigid-body properties on UR5 and Z1; a payload equals the same
body written into the URDF; inverse kinematics; pickling; every bad input is a ConfigError naming key and value.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import pickle
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from edrm._rotations import exp_so3, log_so3  # noqa: E402
from edrm.errors import ConfigError, WorkspaceError  # noqa: E402
from edrm.models._robots import ROBOTS, TIP_FRAMES, default_tip_frame, paper_two_link_urdf, robot_urdf  # noqa: E402
from edrm.models._two_link import TwoLinkPlanarArm  # noqa: E402
from edrm.models._urdf import UrdfArm, _full_model, import_pinocchio  # noqa: E402

PAPER_URDF = str(Path(__file__).resolve().parents[1] / "src" / "edrm" / "data" / "paper_two_link.urdf")
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")
Z1_JOINTS = ("joint1", "joint2", "joint3")
PAYLOAD = {
    "payload_mass": 0.7,
    "payload_com": (0.02, -0.01, 0.05),
    "payload_inertia": (0.003, 0.004, 0.005, 0.0002, -0.0001, 0.0003),
}


def paper_arm(**changes):
    settings = {"urdf": PAPER_URDF, "tip_frame": "tip", "task": "planar", "plane": "xy", "gravity": (0.0, -9.81, 0.0)}
    return UrdfArm(**{**settings, **changes})


def ur5_arm(**changes):
    settings = {
        "urdf": robot_urdf("ur5"),
        "tip_frame": "tool0",
        "joints": UR5_JOINTS,
        "label": "ur5",
        "key": "arm.robot",
    }
    return UrdfArm(**{**settings, **changes})


def z1_arm(**changes):
    # joint1-3 actuated; the wrist (joint4-6) and the gripper locked at 0, within their limits
    settings = {
        "urdf": robot_urdf("z1"),
        "tip_frame": "gripperStator",
        "joints": Z1_JOINTS,
        "label": "z1",
        "key": "arm.robot",
    }
    return UrdfArm(**{**settings, **changes})


def states(count: int, n: int, seed: int, spread: float = 3.0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-spread, spread, n), rng.uniform(-2.0, 2.0, n)) for _ in range(count)]


def close(a: np.ndarray | float, b: np.ndarray | float, tol: float = 1e-12) -> bool:
    return bool(np.allclose(a, b, rtol=0.0, atol=tol))


# -- the paper's arm as a URDF is TwoLinkPlanarArm ----------------------------------------------------
def assert_same_arm(urdf_arm: UrdfArm, reference: TwoLinkPlanarArm, seed: int) -> None:
    for q, qd in states(100, 2, seed):
        assert close(urdf_arm.mass_matrix(q), reference.mass_matrix(q))
        assert close(urdf_arm.coriolis_matrix(q, qd), reference.coriolis_matrix(q, qd))
        assert close(urdf_arm.gravity_torque(q), reference.gravity_torque(q))
        assert close(urdf_arm.potential_energy(q), reference.potential_energy(q))
        assert close(urdf_arm.forward_kinematics(q), reference.forward_kinematics(q))
        assert close(urdf_arm.jacobian(q), reference.jacobian(q))
        assert close(urdf_arm.jacobian_dot(q, qd), reference.jacobian_dot(q, qd))
        assert close(urdf_arm.jacobian_dot_times_qd(q, qd), reference.jacobian_dot(q, qd) @ qd)
        assert close(urdf_arm.bias_torque(q, qd), reference.coriolis_matrix(q, qd) @ qd + reference.gravity_torque(q))


def test_paper_urdf_is_the_two_link_arm() -> None:
    arm = paper_arm()
    assert (arm.n_joints, arm.n_task) == (2, 2)
    assert arm.joint_names == ("joint1", "joint2")
    assert arm.task_axis_names == ("x", "y")
    assert arm.parameters() == {"mass_link1": 3.0, "mass_link2": 1.0, "gravity": 9.81, "payload_mass": 0.0}
    assert arm.parameter_groups() == {"mass": ("mass_link1", "mass_link2")}
    assert_same_arm(arm, TwoLinkPlanarArm(), seed=1)


def test_paper_urdf_with_parameters_and_payload() -> None:
    assert_same_arm(paper_arm().with_parameters({"mass_link1": 2.1}), TwoLinkPlanarArm(m1=2.1), seed=2)
    scaled = paper_arm().with_parameters({"mass_link2": 1.7, "gravity": 4.0})
    assert scaled.gravity == pytest.approx((0.0, -4.0, 0.0))
    assert_same_arm(scaled, TwoLinkPlanarArm(m2=1.7, gravity=4.0), seed=3)
    loaded = paper_arm(payload_mass=0.5)
    assert_same_arm(loaded, TwoLinkPlanarArm(m2=1.5), seed=4)
    assert loaded.parameters()["mass_link2"] == 1.0  # the payload is not the link's
    assert_same_arm(loaded.with_parameters({"payload_mass": 1.0}), TwoLinkPlanarArm(m2=2.0), seed=5)
    assert loaded.without_payload() == paper_arm()


def test_shipped_paper_urdf_is_the_source_file() -> None:
    assert Path(paper_two_link_urdf()).read_text() == Path(PAPER_URDF).read_text()


# -- rigid-body properties on UR5 and Z1 ---------------------------------------------------------------
ARMS = {
    "ur5": ur5_arm,
    "z1": z1_arm,
    "ur5-payload": lambda: ur5_arm(**PAYLOAD),
    "z1-payload": lambda: z1_arm(**PAYLOAD),
}


@pytest.fixture(scope="module", params=list(ARMS))
def arm(request: pytest.FixtureRequest) -> UrdfArm:
    return ARMS[request.param]()


def ur5_pose_arm(**changes):
    """The UR5 with all six joints actuated and a pose task at tool0."""
    return ur5_arm(**{"joints": None, "task": "pose", **changes})


# the dynamics properties also on the six-joint UR5 (a pose task: the dynamics do not depend on the task)
@pytest.fixture(scope="module", params=[*ARMS, "ur5-6-pose"])
def rigid_arm(request: pytest.FixtureRequest) -> UrdfArm:
    return ur5_pose_arm() if request.param == "ur5-6-pose" else ARMS[request.param]()


def test_mass_matrix_symmetric_positive_definite_and_skew_property(rigid_arm: UrdfArm) -> None:
    arm, step = rigid_arm, 1e-6
    for q, qd in states(15, arm.n_joints, seed=6):
        mass = arm.mass_matrix(q)
        assert np.array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass)[0] > 0.0
        mass_dot = (arm.mass_matrix(q + step * qd) - arm.mass_matrix(q - step * qd)) / (2.0 * step)
        skew = mass_dot - 2.0 * arm.coriolis_matrix(q, qd)
        assert close(skew, -skew.T, 1e-8 * max(1.0, float(np.abs(mass_dot).max())))


def test_gravity_is_the_gradient_of_the_potential_and_bias_is_c_qd_plus_g(rigid_arm: UrdfArm) -> None:
    arm, step = rigid_arm, 1e-6
    for q, qd in states(15, arm.n_joints, seed=7):
        gradient = [
            (arm.potential_energy(q + step * e) - arm.potential_energy(q - step * e)) / (2.0 * step)
            for e in np.eye(arm.n_joints)
        ]
        assert close(arm.gravity_torque(q), gradient, 1e-7)
        expected = arm.coriolis_matrix(q, qd) @ qd + arm.gravity_torque(q)
        assert close(arm.bias_torque(q, qd), expected, 1e-12 * max(1.0, float(np.abs(expected).max())))


def test_jacobian_and_its_derivative_against_finite_differences(arm: UrdfArm) -> None:
    step = 1e-6
    for q, qd in states(15, 3, seed=8):
        jac = np.column_stack(
            [
                (arm.forward_kinematics(q + step * e) - arm.forward_kinematics(q - step * e)) / (2.0 * step)
                for e in np.eye(3)
            ]
        )
        assert close(arm.jacobian(q), jac, 1e-8)
        jac_dot = (arm.jacobian(q + step * qd) - arm.jacobian(q - step * qd)) / (2.0 * step)
        assert close(arm.jacobian_dot(q, qd), jac_dot, 1e-8)
        # J' q' is the task acceleration at q'' = 0: the second derivative of h along q(t) = q + t q'
        accel = (
            arm.forward_kinematics(q + 1e-4 * qd)
            - 2 * arm.forward_kinematics(q)
            + arm.forward_kinematics(q - 1e-4 * qd)
        ) / 1e-8
        assert close(arm.jacobian_dot_times_qd(q, qd), accel, 1e-5)
        assert close(arm.jacobian_dot_times_qd(q, qd), arm.jacobian_dot(q, qd) @ qd, 1e-13)


def attach_payload_link(source: str, parent_link: str, offset: tuple[float, float, float], tmp_path: Path) -> str:
    """The URDF ``source`` with the payload written in: a fixed child link of ``parent_link`` with its inertial.

    ``offset``: the tip frame's origin in ``parent_link`` (the axes are the same).
    """
    tree = ET.parse(source)
    robot = tree.getroot()
    com = " ".join(repr(v + o) for v, o in zip(PAYLOAD["payload_com"], offset, strict=True))
    ixx, iyy, izz, ixy, ixz, iyz = PAYLOAD["payload_inertia"]
    link = ET.SubElement(robot, "link", name="payload_body")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=com, rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(PAYLOAD["payload_mass"]))
    values = {"ixx": ixx, "iyy": iyy, "izz": izz, "ixy": ixy, "ixz": ixz, "iyz": iyz}
    ET.SubElement(inertial, "inertia", {name: repr(value) for name, value in values.items()})
    joint = ET.SubElement(robot, "joint", name="payload_fixed_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent_link)
    ET.SubElement(joint, "child", link="payload_body")
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    path = tmp_path / f"with_payload_{Path(source).name}"
    tree.write(path)
    return str(path)


# z1: the payload link goes on link06, 51 mm behind gripperStator (the fixed joint and the link gripperStator share
# their name, and Pinocchio's buildReducedModel then finds the payload link's parent frame ambiguous)
@pytest.mark.parametrize(
    ("make", "parent", "offset"), [(ur5_arm, "tool0", (0.0, 0.0, 0.0)), (z1_arm, "link06", (0.051, 0.0, 0.0))]
)
def test_payload_equals_the_same_body_in_the_urdf(make, parent: str, offset, tmp_path: Path) -> None:
    loaded = make(**PAYLOAD)
    written = make(urdf=attach_payload_link(loaded.urdf, parent, offset, tmp_path))
    unloaded = make()
    for q, qd in states(10, 3, seed=9):
        assert close(loaded.mass_matrix(q), written.mass_matrix(q))
        assert close(loaded.gravity_torque(q), written.gravity_torque(q))
        assert close(loaded.coriolis_matrix(q, qd), written.coriolis_matrix(q, qd))
        assert not close(loaded.mass_matrix(q), unloaded.mass_matrix(q), 1e-6)
    assert loaded.without_payload() == unloaded


def test_joint_order_is_the_users() -> None:
    model_order = ur5_arm()
    order = [2, 0, 1]
    shuffled = ur5_arm(joints=tuple(UR5_JOINTS[i] for i in order))
    assert shuffled.joint_names == ("elbow_joint", "shoulder_pan_joint", "shoulder_lift_joint")
    for q, qd in states(5, 3, seed=10):
        qs, qds = q[order], qd[order]
        assert close(shuffled.mass_matrix(qs), model_order.mass_matrix(q)[np.ix_(order, order)])
        assert close(shuffled.coriolis_matrix(qs, qds), model_order.coriolis_matrix(q, qd)[np.ix_(order, order)])
        assert close(shuffled.gravity_torque(qs), model_order.gravity_torque(q)[order])
        assert close(shuffled.bias_torque(qs, qds), model_order.bias_torque(q, qd)[order])
        assert close(shuffled.forward_kinematics(qs), model_order.forward_kinematics(q))
        assert close(shuffled.jacobian(qs), model_order.jacobian(q)[:, order])
        assert close(shuffled.jacobian_dot(qs, qds), model_order.jacobian_dot(q, qd)[:, order])


def test_planar_task_rows_and_locked_joint_positions() -> None:
    full = ur5_arm()
    planar = ur5_arm(joints=UR5_JOINTS[1:], locked=(("shoulder_pan_joint", 0.0),), task="planar", plane="xz")
    assert planar.task_axis_names == ("x", "z")
    q = np.array([-0.7, 1.1])
    assert close(planar.forward_kinematics(q), full.forward_kinematics(np.r_[0.0, q])[[0, 2]])
    assert close(planar.jacobian(q), full.jacobian(np.r_[0.0, q])[[0, 2], 1:])
    bent = ur5_arm(locked=(("wrist_1_joint", 0.4),))
    assert not close(bent.forward_kinematics(np.zeros(3)), full.forward_kinematics(np.zeros(3)), 1e-3)


# -- inverse kinematics -----------------------------------------------------------------------------
def test_inverse_kinematics_reaches_the_point() -> None:
    arm = ur5_arm()
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-2.5, -0.5), rng.uniform(0.4, 2.5)])
        target = arm.forward_kinematics(q)
        for guess in (None, q + 0.05):
            solution = arm.inverse_kinematics(target, q_guess=guess)
            assert close(arm.forward_kinematics(solution), target)
        # a converged solution does not depend on the guess within its basin
        first = arm.inverse_kinematics(target, q_guess=q + 0.03)
        second = arm.inverse_kinematics(target, q_guess=q - 0.02)
        assert close(first, second)
        assert close(first, q, 1e-9)


def test_inverse_kinematics_of_the_paper_arm_is_the_closed_form() -> None:
    arm, reference = paper_arm(), TwoLinkPlanarArm()
    for target in ([0.5, 0.3], [-0.2, 0.7], [0.9, -0.1]):
        for elbow in ("q2-positive", "q2-negative"):
            exact = reference.inverse_kinematics(np.array(target), elbow=elbow)
            solution = arm.inverse_kinematics(np.array(target), q_guess=exact + 0.1)
            assert close(solution, exact)
    assert close(arm.forward_kinematics(arm.inverse_kinematics(np.array([0.4, 0.2]))), [0.4, 0.2])


@pytest.mark.parametrize(
    ("make", "target"),
    [(ur5_arm, [2.0, 0.0, 0.0]), (paper_arm, [1.2, 0.0]), (paper_arm, [0.0, 0.1]), (paper_arm, [0.4318 + 0.6491, 0.0])],
)
def test_unreachable_point_is_a_workspace_error(make: type[UrdfArm], target: list[float]) -> None:
    arm = make()
    with pytest.raises(WorkspaceError) as error:
        arm.inverse_kinematics(np.array(target))
    assert repr(arm.tip_frame) in str(error.value)
    assert arm.tip_frame in arm.describe_workspace()


def test_max_reach_bounds_the_tip() -> None:
    assert paper_arm().max_reach == pytest.approx(0.4318 + 0.6491, abs=1e-15)
    arm = ur5_arm()
    shoulder = pin.buildModelFromUrdf(arm.urdf).jointPlacements[1].translation  # shoulder_pan_joint's origin
    distances = [np.linalg.norm(arm.forward_kinematics(q) - shoulder) for q, _ in states(200, 3, seed=12)]
    assert max(distances) <= arm.max_reach
    assert "tool0" in arm.describe_workspace() and "shoulder_pan_joint" in arm.describe_workspace()


# -- pickling, replace, equality ------------------------------------------------------------------
def test_pickle_round_trip_and_replace() -> None:
    arm = z1_arm(**PAYLOAD)
    copy = pickle.loads(pickle.dumps(arm))
    assert copy == arm and hash(copy) == hash(arm)
    q, qd = states(1, 3, seed=13)[0]
    assert np.array_equal(copy.mass_matrix(q), arm.mass_matrix(q))
    assert np.array_equal(copy.bias_torque(q, qd), arm.bias_torque(q, qd))
    lighter = dataclasses.replace(arm, payload_mass=0.2)
    assert lighter.payload_mass == 0.2 and lighter != arm
    assert not close(lighter.mass_matrix(q), arm.mass_matrix(q), 1e-9)
    assert arm.with_parameters({"mass_link02": 2.0}).parameters()["mass_link02"] == 2.0


def test_link_mass_scales_the_whole_inertia() -> None:
    arm = ur5_arm()
    heavier = arm.with_parameters({"mass_upper_arm_link": 2.0 * arm.parameters()["mass_upper_arm_link"]})
    assert heavier.link_masses == (("upper_arm_link", 2.0 * 8.393),)
    # the link's share of D doubles: D(heavier) - D = D(arm) - D(arm without that link's inertia)
    q = np.array([0.2, -0.9, 1.3])
    lighter = arm.with_parameters({"mass_upper_arm_link": 1e-9 * 8.393})
    assert close(heavier.mass_matrix(q) - arm.mass_matrix(q), arm.mass_matrix(q) - lighter.mass_matrix(q), 1e-8)


# -- the robot registry -----------------------------------------------------------------------------
def test_registered_robots_load_with_one_dof_joints_and_their_tip_frame() -> None:
    assert {"ur5", "z1"} <= set(ROBOTS)
    assert set(TIP_FRAMES) == set(ROBOTS)
    for name in ROBOTS:
        model = _full_model(pin, robot_urdf(name), "arm.robot").model  # continuous joints read as revolute
        assert model.nq == model.nv == model.njoints - 1, name
        assert model.existFrame(default_tip_frame(name)), name
    assert default_tip_frame("ur5") == "tool0"
    # the kinova as shipped has continuous joints, which Pinocchio alone stores as (cos, sin)
    shipped = pin.buildModelFromUrdf(robot_urdf("kinova"))
    assert shipped.nq > shipped.nv


def test_import_stays_light() -> None:
    code = "import sys, edrm, edrm.models._urdf, edrm.models._robots; assert 'pinocchio' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_dependencies_say_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pinocchio", None)
    with pytest.raises(ConfigError, match=r'arm\.urdf: .*pip install "edrm\[urdf\]"'):
        import_pinocchio("arm.urdf")
    monkeypatch.undo()

    def missing(name: str) -> object:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(ConfigError, match=r'arm\.robot: .*example-robot-data.*pip install "edrm\[urdf\]"'):
        robot_urdf("ur5")


# -- bad input ----------------------------------------------------------------------------------------
def two_link_urdf(tmp_path: Path, *, mass1: str = "3.0", inertia1: str = 'ixx="0" iyy="0" izz="0"') -> str:
    text = (
        Path(PAPER_URDF)
        .read_text()
        .replace('<mass value="3.0"/>', f'<mass value="{mass1}"/>')
        .replace('<inertia ixx="0" iyy="0" izz="0" ixy="0"', f'<inertia {inertia1} ixy="0"', 1)
    )
    path = tmp_path / "small.urdf"
    path.write_text(text)
    return str(path)


def raises_config(match: str, make: object, *args: object, **kwargs: object) -> str:
    with pytest.raises(ConfigError, match=match) as error:
        make(*args, **kwargs)
    return str(error.value)


def test_file_errors(tmp_path: Path) -> None:
    missing = str(tmp_path / "nope.urdf")
    raises_config(rf"^arm\.urdf: .*{missing}.*does not exist", UrdfArm, urdf=missing, tip_frame="tip")
    raises_config(r"^arm\.robot: .*does not exist", UrdfArm, urdf=missing, tip_frame="tip", key="arm.robot")
    garbage = tmp_path / "garbage.urdf"
    garbage.write_text("this is not <xml")
    message = raises_config(r"^arm\.urdf: garbage\.urdf .*not a URDF", UrdfArm, urdf=str(garbage), tip_frame="tip")
    assert "does not contain a valid URDF model" in message and "\n" not in message
    folder = tmp_path / "folder.urdf"
    folder.mkdir()
    raises_config(r"^arm\.urdf: .*is not a file", UrdfArm, urdf=str(folder), tip_frame="tip")


def test_registry_errors() -> None:
    message = raises_config(r"^arm\.robot: 'xyz' is not a robot shipped by example-robot-data", robot_urdf, "xyz")
    assert "ur5" in message and "z1" in message
    raises_config(r"^arm\.robot: 'xyz'", default_tip_frame, "xyz")


def test_frame_and_joint_errors() -> None:
    message = raises_config(r"^arm\.tip_frame: 'foo' is not a frame of ur5", ur5_arm, tip_frame="foo")
    assert "tool0" in message and "wrist_3_link" in message
    message = raises_config(r"^arm\.joints: 'foo' is not a movable joint of ur5", ur5_arm, joints=("foo", "a", "b"))
    assert "shoulder_pan_joint" in message
    raises_config(r"^arm\.locked\.foo: 'foo' is not a movable joint", ur5_arm, locked=(("foo", 0.0),))
    raises_config(
        r"^arm\.locked\.elbow_joint: .*actuated .* cannot also be locked", ur5_arm, locked=(("elbow_joint", 0.1),)
    )
    raises_config(
        r"^arm\.joints: joint 'elbow_joint' is listed more than once", ur5_arm, joints=UR5_JOINTS[1:] + UR5_JOINTS[2:]
    )
    raises_config(
        r"^arm\.joints: 'jointGripper' does not move arm\.tip_frame",
        z1_arm,
        joints=("joint1", "joint2", "jointGripper"),
    )


def test_continuous_joints_are_revolute_joints_without_limits(tmp_path: Path) -> None:
    # the paper's arm with its two revolute joints made continuous, one without a <limit> element: the same arm
    text = Path(PAPER_URDF).read_text()
    continuous = text.replace('type="revolute"', 'type="continuous"')
    assert continuous.count('type="continuous"') == 2
    root = ET.fromstring(continuous)
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") == "joint2" and limit is not None:
            joint.remove(limit)
    path = tmp_path / "continuous.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    revolute = UrdfArm(urdf=PAPER_URDF, tip_frame="tip", task="planar", gravity=(0.0, -9.81, 0.0))
    arm = UrdfArm(urdf=str(path), tip_frame="tip", task="planar", gravity=(0.0, -9.81, 0.0))
    lower, upper = arm.joint_limits
    assert np.all(np.isneginf(lower)) and np.all(np.isposinf(upper))
    q, qd = np.array([0.3, 1.1]), np.array([-0.4, 0.7])
    assert close(arm.mass_matrix(q), revolute.mass_matrix(q), 1e-14)
    assert close(arm.bias_torque(q, qd), revolute.bias_torque(q, qd), 1e-14)
    assert close(arm.forward_kinematics(q), revolute.forward_kinematics(q), 1e-14)
    # the example-robot-data double pendulum with continuous joints builds too (Pinocchio alone: nq = 2 per joint)
    robots = Path(
        str(
            importlib.metadata.distribution("example-robot-data").locate_file(
                "cmeel.prefix/share/example-robot-data/robots"
            )
        )
    )
    pendulum = robots / "double_pendulum_description" / "urdf" / "double_pendulum_continuous.urdf"
    assert UrdfArm(urdf=str(pendulum), tip_frame="link2", task="planar", plane="yz").joint_names == ("joint1", "joint2")


def test_joint_count_must_match_the_task() -> None:
    message = raises_config(r"^arm\.joints .*task\.kind: 6 actuated joints .* 3 coordinates", ur5_arm, joints=None)
    assert "arm.joints = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint']" in message
    assert "or choose task.kind = 'pose' (6 coordinates)" in message
    raises_config(r"task\.kind = 'planar' has 2 coordinates", ur5_arm, task="planar")
    # a pose task on three joints
    message = raises_config(
        r"^arm\.joints and task\.kind: 3 actuated joints .* 'pose' has 6 coordinates", ur5_arm, task="pose"
    )
    assert "'wrist_3_joint']" in message and "or choose task.kind = 'position' (3 coordinates)" in message
    raises_config(
        r"^task\.kind: 'orientation' is not allowed; use 'position', 'planar' or 'pose'", ur5_arm, task="orientation"
    )
    raises_config(r"^task\.plane: 'xx' is not allowed", ur5_arm, task="planar", plane="xx")


def test_locked_positions_outside_limits() -> None:
    raises_config(
        r"^arm\.locked\.joint4: 2\.0 is outside the joint's limits \[-1\.51844, 1\.51844\]",
        z1_arm,
        locked=(("joint4", 2.0),),
    )
    panda = robot_urdf("panda")
    message = raises_config(
        r"^arm\.locked\.panda_joint4: .*by default at 0, .*outside its limits",
        UrdfArm, urdf=panda, tip_frame="panda_hand_tcp", joints=("panda_joint1", "panda_joint2", "panda_joint3"),
    )  # fmt: skip
    assert "arm.locked" in message
    arm = UrdfArm(
        urdf=panda, tip_frame="panda_hand_tcp", joints=("panda_joint1", "panda_joint2", "panda_joint3"),
        locked=(("panda_joint4", -1.5),),
    )  # fmt: skip
    assert arm.n_joints == 3


def test_non_physical_links(tmp_path: Path) -> None:
    for mass in ("-1.0", "0.0"):
        path = two_link_urdf(tmp_path, mass1=mass)
        raises_config(rf"^arm\.urdf: .*link 'link1' .*has mass {mass[:-2]} kg", paper_arm, urdf=path)
    path = two_link_urdf(tmp_path, inertia1='ixx="1" iyy="1" izz="5"')
    raises_config(r"^arm\.urdf: .*link 'link1'.*\(1, 1, 5\).*triangle inequality", paper_arm, urdf=path)
    path = two_link_urdf(tmp_path, inertia1='ixx="-1" iyy="1" izz="1"')
    raises_config(r"^arm\.urdf: .*link 'link1'.*not positive semi-definite", paper_arm, urdf=path)


def test_bad_payload_and_parameters() -> None:
    raises_config(r"^payload\.mass: -0\.1 is not allowed", paper_arm, payload_mass=-0.1)
    raises_config(
        r"^payload\.inertia: .*triangle inequality", paper_arm, payload_mass=1.0, payload_inertia=(1, 1, 5, 0, 0, 0)
    )
    raises_config(r"^payload\.inertia: .*payload\.mass = 0", paper_arm, payload_inertia=(1, 1, 1, 0, 0, 0))
    raises_config(r"^payload\.com: ", paper_arm, payload_com=(0.0, 0.0))
    raises_config(r"^arm\.gravity: ", paper_arm, gravity=(0.0, float("nan"), 0.0))
    arm = paper_arm()
    message = raises_config(
        r"^mass_link3: not a parameter of paper_two_link\.urdf", arm.with_parameters, {"mass_link3": 1.0}
    )
    assert "mass_link1, mass_link2, gravity, payload_mass" in message
    raises_config(r"^mass_link1: 0\.0 is not allowed; it must be > 0", arm.with_parameters, {"mass_link1": 0.0})
    raises_config(r"^mass_link1: -2\.0 is not allowed", arm.with_parameters, {"mass_link1": -2.0})
    raises_config(r"^arm\.link_masses\.link9: 'link9' is not a moving link", paper_arm, link_masses=(("link9", 1.0),))
    raises_config(r"^gravity: .*no direction", paper_arm(gravity=(0.0, 0.0, 0.0)).with_parameters, {"gravity": 9.81})


# -- pose tasks on the six-joint UR5 -----------------------------------------------------------------
def derivative(f, x: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    """d/dt f(x + t direction) at t = 0: the fourth-order central difference."""
    near = f(x + step * direction) - f(x - step * direction)
    far = f(x + 2 * step * direction) - f(x - 2 * step * direction)
    return (8.0 * near - far) / (12.0 * step)


def second_derivative(f, x: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    """d^2/dt^2 f(x + t direction) at t = 0: the fourth-order central difference."""
    near = f(x + step * direction) + f(x - step * direction)
    far = f(x + 2 * step * direction) + f(x - 2 * step * direction)
    return (16.0 * near - far - 30.0 * f(x)) / (12.0 * step**2)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    return exp_so3(angle * np.asarray(axis) / np.linalg.norm(axis))


# R_ref for the state q: the relative rotation phi(q) is ~0, ~1e-4 rad (R_ref of a state 1e-4 rad away), pi/2, 3 rad
REFERENCES = {
    "zero": lambda arm, q, rng: arm.tip_rotation(q),
    "near-zero": lambda arm, q, rng: arm.tip_rotation(q + 1e-4 * rng.choice([-1.0, 1.0], 6)),
    "quarter-turn": lambda arm, q, rng: arm.tip_rotation(q) @ rotation_about(rng.normal(size=3), np.pi / 2),
    "three-rad": lambda arm, q, rng: arm.tip_rotation(q) @ rotation_about(rng.normal(size=3), 3.0),
}


@pytest.mark.parametrize("reference", list(REFERENCES))
def test_pose_jacobian_and_its_derivative_against_finite_differences(reference: str) -> None:
    base = ur5_pose_arm()
    assert (base.n_joints, base.n_task) == (6, 6)
    assert base.task_axis_names == ("x", "y", "z", "rx", "ry", "rz")
    rng = np.random.default_rng(14)
    angles = []
    for q, qd in states(6, 6, seed=15):
        arm = dataclasses.replace(base, reference_orientation=REFERENCES[reference](base, q, rng))
        h = arm.forward_kinematics(q)
        angles.append(float(np.linalg.norm(h[3:])))
        # phi is the lead's log of R_ref^T R(q) (Pinocchio's log3 here)
        relative = np.array(arm.reference_orientation).reshape(3, 3).T @ arm.tip_rotation(q)
        assert close(h[3:], log_so3(relative), 1e-13)
        assert close(h[:3], base.forward_kinematics(q)[:3], 0.0)  # R_ref moves no position
        jac = arm.jacobian(q)
        numeric = np.column_stack([derivative(arm.forward_kinematics, q, e, 1e-3) for e in np.eye(6)])
        assert close(jac, numeric, 1e-10)
        jac_dot = arm.jacobian_dot(q, qd)
        assert close(jac_dot, derivative(arm.jacobian, q, qd, 1e-3), 1e-9)
        # J' q' is the task acceleration at q'' = 0: the second derivative of h along q(t) = q + t q'
        accel = second_derivative(arm.forward_kinematics, q, qd, 3e-3)
        assert close(arm.jacobian_dot_times_qd(q, qd), accel, 5e-8 * max(1.0, float(np.abs(accel).max())))
        assert close(arm.jacobian_dot_times_qd(q, qd), jac_dot @ qd, 1e-12)
    expected = {
        "zero": (0.0, 1e-12),
        "near-zero": (1e-5, 1e-3),
        "quarter-turn": (1.57, 1.58),
        "three-rad": (2.99, 3.01),
    }
    low, high = expected[reference]
    assert low <= min(angles) and max(angles) <= high


def test_pose_task_rotation_reference_and_pickling() -> None:
    arm = ur5_pose_arm()
    q = np.array([0.3, -1.1, 1.4, -0.6, 0.9, 0.2])
    rotation = arm.tip_rotation(q)
    assert close(rotation.T @ rotation, np.eye(3), 1e-15) and np.linalg.det(rotation) > 0.0
    assert close(exp_so3(arm.forward_kinematics(q)[3:]), rotation, 1e-14)  # R_ref = I
    # a 3 x 3 reference is stored as its 9 numbers, row-major
    nested = ur5_pose_arm(reference_orientation=rotation.tolist())
    assert nested.reference_orientation == tuple(rotation.reshape(-1))
    assert nested == ur5_pose_arm(reference_orientation=tuple(rotation.reshape(-1)))
    assert close(nested.forward_kinematics(q)[3:], np.zeros(3), 1e-15)
    copy = pickle.loads(pickle.dumps(nested))
    assert copy == nested and np.array_equal(copy.jacobian(q), nested.jacobian(q))
    loaded = nested.with_parameters({"payload_mass": 0.5})
    assert loaded.reference_orientation == nested.reference_orientation and loaded.task == "pose"
    assert close(loaded.jacobian(q), nested.jacobian(q), 0.0)


def test_singularity_jacobian_scales_the_orientation_rows_by_the_reach() -> None:
    arm = ur5_pose_arm(reference_orientation=rotation_about([1.0, 2.0, -0.5], 0.8))
    reach = arm.max_reach
    assert 0.5 < reach < 2.0
    for q, _ in states(5, 6, seed=16):
        jac, scaled = arm.jacobian(q), arm.singularity_jacobian(q)
        assert np.array_equal(scaled[:3], jac[:3])
        assert np.array_equal(scaled[3:], jac[3:] * reach)
    q = np.array([0.2, -0.9, 1.3])
    assert np.array_equal(ur5_arm().singularity_jacobian(q), ur5_arm().jacobian(q))


def test_inverse_kinematics_reaches_a_pose() -> None:
    base = ur5_pose_arm()
    rng = np.random.default_rng(17)
    for _ in range(6):
        q = rng.uniform(-3.0, 3.0, 6)
        reference = base.tip_rotation(q) @ rotation_about(rng.normal(size=3), rng.uniform(0.0, 2.8))
        arm = dataclasses.replace(base, reference_orientation=reference)
        target = arm.forward_kinematics(q)
        for guess in (None, q + 0.05):
            solution = arm.inverse_kinematics(target, q_guess=guess)
            assert close(arm.forward_kinematics(solution), target)
        assert close(arm.inverse_kinematics(target, q_guess=q + 0.03), q, 1e-9)
    # phi beyond pi is outside the coordinate's range: not reached, and said so
    direction = target[3:] / np.linalg.norm(target[3:])
    outside = np.r_[target[:3], direction * (np.linalg.norm(target[3:]) - 2.0 * np.pi)]
    with pytest.raises(WorkspaceError, match=r"phi = .* rad is not reachable .*not below pi"):
        arm.inverse_kinematics(outside)
    with pytest.raises(WorkspaceError, match=r"is not reachable by tip frame 'tool0'"):
        arm.inverse_kinematics(np.r_[2.0, 0.0, 0.0, target[3:]])
    raises_config(r"^h: .*6 finite coordinates \(m, then rad\)", arm.inverse_kinematics, target[:3])


def test_bad_reference_orientation() -> None:
    key = r"^task\.reference_orientation: "
    raises_config(key + r".*not a rotation matrix", ur5_pose_arm, reference_orientation=(1.0, 0.1, 0, 0, 1, 0, 0, 0, 1))
    raises_config(key + r".*det R = -1", ur5_pose_arm, reference_orientation=np.diag([1.0, 1.0, -1.0]))
    raises_config(key + r".*3 x 3 rotation matrix", ur5_pose_arm, reference_orientation=(1.0, 0.0, 0.0))
    raises_config(key + r".*3 x 3 rotation matrix", ur5_pose_arm, reference_orientation=[[1, 0, 0], [0, 1]])
    raises_config(key, ur5_arm, reference_orientation=(float("nan"),) * 9)  # checked for every task
