"""``edrm scenario new`` and :func:`edrm.new_scenario`: a starter scenario for any serial arm.

Evidence: for the UR5, the Panda (7 joints: position and pose), the Z1, the Kinova (continuous joints) and a
hand-written URDF with a continuous joint, the written TOML loads, its locked joints lie within their limits,
inverse kinematics follows its whole circle (finer than the starter sampled it) with sigma_min / sigma_max above
the margin and every joint inside its limits, and a short run tracks it; bad input exits 2 with a message
naming the option, a failed check exits 1 and writes nothing; the seven-joint hint's positions build; a UR5
point inside the shoulder's hole names the inner limit.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from typer.testing import CliRunner

import edrm
from edrm._starter import MANIPULABILITY_MARGIN, check_scenario, new_scenario, starter_toml
from edrm.cli import app
from edrm.errors import ConfigError, EdrmError
from edrm.models._robots import robot_urdf
from edrm.models._urdf import UrdfArm, read_urdf_tree

runner = CliRunner()

#: A three-joint arm: a continuous base joint (no limit element), a shoulder and an elbow about y.
SMALL_ARM = """<?xml version="1.0"?>
<robot name="small">
  <link name="base"/>
  <joint name="turn" type="continuous">
    <parent link="base"/><child link="column"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
  </joint>
  <link name="column"><inertial><mass value="2.0"/><origin xyz="0 0 0.05"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute">
    <parent link="column"/><child link="upper"/><origin xyz="0 0.05 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="50" velocity="3"/>
  </joint>
  <link name="upper"><inertial><mass value="1.5"/><origin xyz="0.15 0 0"/>
    <inertia ixx="0.002" iyy="0.012" izz="0.012" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.2" upper="2.6" effort="30" velocity="3"/>
  </joint>
  <link name="fore"><inertial><mass value="1.0"/><origin xyz="0.12 0 0"/>
    <inertia ixx="0.001" iyy="0.006" izz="0.006" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool_joint" type="fixed"><parent link="fore"/><child link="tool"/><origin xyz="0.25 0 0"/></joint>
  <link name="tool"/>
</robot>
"""


@pytest.fixture(scope="module")
def small_urdf(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("urdf") / "small_arm.urdf"
    path.write_text(SMALL_ARM)
    return str(path)


def _urdf_of(scenario: edrm.Scenario) -> str:
    arm = scenario.arm
    return robot_urdf(arm.robot) if arm.robot is not None else str(arm.urdf)


def check_starter(scenario: edrm.Scenario, tmp_path: Path, *, task: str, joints: int, run: bool) -> None:
    """The written TOML loads; locks within limits; the whole circle reached away from singularities and limits."""
    file = tmp_path / "starter.toml"
    file.write_text(starter_toml(scenario))
    loaded = edrm.load_scenario(file)
    assert loaded == scenario
    assert loaded.task.kind == task and len(loaded.arm.joints) == joints
    tree = read_urdf_tree(_urdf_of(loaded))
    limits = dict(zip(tree.joints, zip(tree.lower, tree.upper, strict=True), strict=True))
    for joint, value in loaded.arm.locked.items():
        lower, upper = limits[joint]
        assert lower <= value <= upper, joint
    built = loaded.build()
    arm, path = built.plant.arm, built.path
    assert isinstance(arm, UrdfArm)
    lower, upper = arm.joint_limits
    q = built.initial_state[: arm.n_joints]
    period = 2.0 * math.pi / loaded.path.angular_rate
    for t in np.linspace(0.0, period, 241):  # every 1.5 degrees: finer than the starter's 5
        q = arm.inverse_kinematics(path.position(float(t)), q_guess=q)
        values = np.linalg.svd(arm.singularity_jacobian(q), compute_uv=False)
        assert values[-1] / values[0] >= MANIPULABILITY_MARGIN, t
        assert np.all(q > lower) and np.all(q < upper), t
    if run:
        error = check_scenario(loaded)
        assert error < 0.02 * loaded.path.radius


# -- the robots ---------------------------------------------------------------------------------------
def test_ur5_position_keeps_shoulder_and_elbow(tmp_path: Path) -> None:
    scenario = new_scenario(robot="ur5", task="position")
    assert scenario.arm.joints == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
    assert scenario.arm.tip_frame == "tool0"
    assert scenario.motors.r == pytest.approx(1.0 / 101.0)  # the ur5 preset's drives
    check_starter(scenario, tmp_path, task="position", joints=3, run=True)


def test_panda_position_locks_joints_within_their_limits(tmp_path: Path) -> None:
    scenario = new_scenario(robot="panda")  # seven joints: position by default, four locked
    locked = scenario.arm.locked
    assert len(locked) == 4 + 2  # four arm joints and the two fingers
    check_starter(scenario, tmp_path, task="position", joints=3, run=True)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("robot", "task"), [("panda", "pose"), ("ur5", None), ("z1", None), ("kinova", None)]
)  # fmt: skip
def test_pose_starters(robot: str, task: str | None, tmp_path: Path) -> None:
    scenario = new_scenario(robot=robot, task=task)
    check_starter(scenario, tmp_path, task="pose", joints=6, run=True)
    # the desired orientation is the tip's at the start, fixed
    built = scenario.build()
    q0 = built.initial_state[:6]
    rotation = np.asarray(scenario.orientation.start)
    tip = built.plant.arm.tip_rotation(q0)
    assert np.allclose(tip, rotation, atol=1e-6)


def test_a_hand_written_urdf_with_a_continuous_joint(small_urdf: str, tmp_path: Path) -> None:
    scenario = new_scenario(urdf=small_urdf)
    assert scenario.arm.tip_frame == "tool"  # the end of the serial chain
    assert scenario.arm.joints == ["turn", "shoulder", "elbow"]
    check_starter(scenario, tmp_path, task="position", joints=3, run=True)


def test_the_user_names_the_joints_and_the_locks(tmp_path: Path) -> None:
    scenario = new_scenario(
        robot="panda", joints=["panda_joint1", "panda_joint2", "panda_joint4"], locked={"panda_joint6": 1.5}
    )
    assert scenario.arm.locked["panda_joint6"] == 1.5
    check_starter(scenario, tmp_path, task="position", joints=3, run=False)


# -- the command --------------------------------------------------------------------------------------
def test_the_command_writes_a_file_that_runs_and_never_replaces_one(small_urdf: str, tmp_path: Path) -> None:
    out = tmp_path / "mine.toml"
    result = runner.invoke(app, ["scenario", "new", "--urdf", small_urdf, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "largest task error" in result.output and "wrote" in result.output
    loaded = edrm.load_scenario(out)
    assert loaded.arm.joints == ["turn", "shoulder", "elbow"]
    text = out.read_text()
    out.write_text(text + "# my edit\n")
    again = runner.invoke(app, ["scenario", "new", "--urdf", small_urdf, "--out", str(out)])
    assert again.exit_code == 2
    assert "--out" in again.output and "exists" in again.output
    assert out.read_text().endswith("# my edit\n")


def test_a_failed_check_writes_nothing(small_urdf: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def failing(scenario: edrm.Scenario, *, duration: float = 0.2) -> float:
        raise EdrmError("the run diverged at t = 0.1 s")

    monkeypatch.setattr("edrm._starter.check_scenario", failing)
    out = tmp_path / "failed.toml"
    result = runner.invoke(app, ["scenario", "new", "--urdf", small_urdf, "--out", str(out)])
    assert result.exit_code == 1
    assert "check run" in result.output and "failed, nothing was written" in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--robot", "nao"], r"--robot.*'nao' is not a robot .*ur5"),
        (["--urdf", "missing.urdf"], r"--urdf.*no such file"),
        (["--robot", "ur5", "--tip", "nowhere"], r"--tip.*'nowhere' is not a frame of ur5; frames: .*tool0"),
        (["--robot", "ur5", "--task", "planar"], r"--task.*'planar' is not allowed"),
        (["--robot", "ur5", "--lock", "elbow_joint"], r"--lock: 'elbow_joint' is not allowed; JOINT=VALUE"),
        (["--robot", "ur5", "--lock", "knee=0"], r"--lock.*'knee' is not a movable joint"),
        (["--robot", "ur5", "--urdf", "x.urdf"], r"give exactly one"),
        (["--robot", "ur5", "--joints", "elbow_joint,knee"], r"--joints.*6 different joints .*knee is not one"),
        (["--robot", "ur5", "--task", "position", "--joints", "a,b"], r"--joints.*3 different joints"),
        (["--robot", "panda", "--lock", "panda_joint4=0"], r"--lock.*panda_joint4 = 0.0 is outside .*\[-3.07"),
        ([], r"--robot, --urdf: give one"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(arguments: list[str], message: str, tmp_path: Path) -> None:
    out = tmp_path / "never.toml"
    result = runner.invoke(app, ["scenario", "new", *arguments, "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert re.search(message, " ".join(result.output.split())), result.output
    assert "Traceback" not in result.output and not out.exists()


def test_a_urdf_with_too_few_joints_exits_2(tmp_path: Path) -> None:
    from edrm.models._robots import paper_two_link_urdf

    result = runner.invoke(app, ["scenario", "new", "--urdf", paper_two_link_urdf(), "--out", str(tmp_path / "a.toml")])
    assert result.exit_code == 2
    text = " ".join(result.output.split())
    assert "2 movable joints" in text and "too few for task 'position' (3 axes)" in text


def test_robots_lists_the_kinova() -> None:
    result = runner.invoke(app, ["scenario", "robots"])
    assert result.exit_code == 0 and "kinova: " in result.output


# -- the messages this part changed -------------------------------------------------------------------
def _hinted_arm(task: str) -> tuple[UrdfArm, dict[str, float]]:
    """The Panda built as the hint of its joint-count error says (joints and locked positions)."""
    with pytest.raises(ConfigError) as error:
        UrdfArm(urdf=robot_urdf("panda"), tip_frame="panda_hand_tcp", task=task)
    text = str(error.value)
    joints = re.findall(r"'(\w+)'", text.split("arm.joints = [", 1)[1].split("]", 1)[0])
    locks = {name: float(value) for name, value in re.findall(r"(\w+) = (-?[\d.]+)", text.split("arm.locked = {")[1])}
    arm = UrdfArm(urdf=robot_urdf("panda"), tip_frame="panda_hand_tcp", task=task, joints=tuple(joints),
                  locked=tuple(locks.items()))  # fmt: skip
    return arm, locks


def test_the_seven_joint_hint_suggests_joints_and_locks_that_build_and_move() -> None:
    tree = read_urdf_tree(robot_urdf("panda"))
    limits = dict(zip(tree.joints, zip(tree.lower, tree.upper, strict=True), strict=True))
    for task, size in (("pose", 6), ("position", 3)):
        arm, locks = _hinted_arm(task)
        assert arm.n_joints == size and len(locks) == 9 - size
        assert all(limits[joint][0] <= value <= limits[joint][1] for joint, value in locks.items())
        # a regular Jacobian where inverse kinematics starts (the first three joints meet in the shoulder:
        # with them alone the tip keeps its distance from it, and the Jacobian is singular everywhere)
        values = np.linalg.svd(arm.singularity_jacobian(arm.start_guess()), compute_uv=False)
        assert values[-1] / values[0] > 1e-3
    others = {**{joint: value for joint, value in locks.items() if joint != "panda_joint3"}, "panda_joint4": -1.5}
    three = ("panda_joint1", "panda_joint2", "panda_joint3")
    shoulder = UrdfArm(urdf=robot_urdf("panda"), tip_frame="panda_hand_tcp", task="position", joints=three,
                       locked=tuple(others.items()))  # fmt: skip
    rng = np.random.default_rng(0)
    for q in rng.uniform(-1.0, 1.0, size=(5, 3)):
        values = np.linalg.svd(shoulder.singularity_jacobian(q), compute_uv=False)
        assert values[-1] / values[0] < 1e-9


def test_a_point_in_the_shoulder_hole_names_the_inner_limit() -> None:
    with pytest.raises(ConfigError) as error:
        edrm.scenarios.ur5_position().with_({"path.center": [0.0, 0.05, 0.4], "path.radius": 0.03})
    text = str(error.value)
    assert "inner limit" in text and "from the axis of joint 'shoulder_pan_joint'" in text
    assert "outer limit: 1.017 m" in text
    with pytest.raises(ConfigError) as error:
        edrm.scenarios.ur5_position().with_({"path.center": [2.0, 0.0, 0.2], "path.radius": 0.03})
    assert "inner limit" not in str(error.value) and "stays within 1.017 m" in str(error.value)


@pytest.mark.slow
def test_a_real_ctrl_c_exits_130_and_writes_nothing(tmp_path: Path) -> None:
    """SIGINT while the starter searches (the UR5's pose circle takes seconds): exit 130, no file, no traceback."""
    import os
    import signal
    import subprocess
    import sys

    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]
    out = tmp_path / "ur5.toml"
    process = subprocess.Popen(
        [*launcher, "scenario", "new", "--robot", "ur5", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as a terminal's foreground job
    )  # fmt: skip
    try:
        assert process.stdout is not None
        first = process.stdout.readline()  # printed once the command has started its search
        assert first.startswith("choosing joints"), first
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "interrupted: no scenario written" in stderr
    assert not out.exists() and not list(tmp_path.iterdir())
