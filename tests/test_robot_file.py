"""Robot files: every key read, every mistake a user makes named by file and key.

The files are written here, in a temporary directory, the way a user writes one for their own
robot; the URDFs are example-robot-data's (through ``erd:``) or written by the test.
"""

from __future__ import annotations

import math
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

import robot_models
from robot_models import Kinematics, RobotFileError, UnknownRobot, erd, load
from robot_models.erd import robot_file
from robot_models.robot_file import CONTINUOUS_RANGE, DEFAULT_ACCELERATION, read_robot_file

UR5 = """
name = "my_ur5"
urdf = "erd:ur_description/urdf/ur5_robot.urdf"
base = "fixed"
tool_frame = "tool0"
default_configuration = "ready"
[configurations.ready]
shoulder_lift_joint = -1.5708
elbow_joint = 1.5708
wrist_1_joint = -1.5708
wrist_2_joint = -1.5708
"""


def write(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error_of(path: Path) -> RobotFileError:
    with pytest.raises(RobotFileError) as info:
        load(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    return info.value


# ---------------------------------------------------------------- what a file gives


def test_a_user_file_for_an_arm_loads_with_its_name_and_defaults(tmp_path):
    robot = load(str(write(tmp_path, UR5)))
    assert robot.name == "my_ur5" and robot.model.name == "my_ur5"
    assert robot.source == tmp_path / "robot.toml"
    assert robot.n_joints == 6 and not robot.floating_base and robot.tool_frame == "tool0"
    q = robot.configuration("ready")
    assert q.tolist() == [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]  # unnamed joints are 0
    assert robot.limits.a_max.tolist() == [DEFAULT_ACCELERATION] * 6
    assert robot.package_dirs == erd.package_dirs()  # its meshes resolve
    assert robot.limits.v_max == pytest.approx([3.15] * 3 + [3.2] * 3)  # the URDF's
    # the same model as the shipped UR5
    kin_a, kin_b = Kinematics(robot), Kinematics(load("ur5"))
    kin_a.update(q)
    kin_b.update(q)
    assert kin_a.position("tool0") == pytest.approx(kin_b.position("tool0"), abs=1e-12)


def test_relative_urdf_limits_and_locked_joints(tmp_path):
    shutil.copy(robot_file("panda_description/urdf/panda.urdf"), tmp_path / "arm.urdf")
    path = write(
        tmp_path,
        """
        name = "arm"
        urdf = "arm.urdf"
        package_dirs = ["."]
        base = "fixed"
        tool_frame = "panda_hand_tcp"
        locked_joints = { panda_finger_joint1 = 0.02, panda_finger_joint2 = 0.02 }
        [configurations.home]
        panda_joint4 = -2.0
        panda_joint6 = 1.5
        [limits]
        velocity = { panda_joint7 = 1.0 }
        velocity_scale = 0.5
        [limits.acceleration]
        panda_joint1 = 1
        panda_joint2 = 2
        panda_joint3 = 3
        panda_joint4 = 4
        panda_joint5 = 5
        panda_joint6 = 6
        panda_joint7 = 7
        """,
    )
    robot = load(path)
    assert robot.limits.names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert robot.limits.a_max.tolist() == [1, 2, 3, 4, 5, 6, 7]
    assert robot.limits.v_max.tolist() == [1.0875] * 4 + [1.305] * 2 + [0.5]
    assert robot.default_configuration == "home"  # the first table when none is named
    assert robot.package_dirs == (tmp_path,)
    # the fingers are locked open at 2 cm: the TCP is where the full model puts it
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(tmp_path / "arm.urdf"))
    data = full.createData()
    q_full = np.r_[robot.configuration("home"), 0.02, 0.02]
    pin.framesForwardKinematics(full, data, q_full)
    kin = Kinematics(robot)
    kin.update(robot.configuration("home"))
    tcp = data.oMf[full.getFrameId("panda_hand_tcp")].translation
    assert kin.position("panda_hand_tcp") == pytest.approx(tcp, abs=1e-12)


def test_srdf_group_states_become_configurations_and_disabled_pairs_are_kept(tmp_path):
    path = write(
        tmp_path,
        """
        name = "p"
        urdf = "erd:panda_description/urdf/panda.urdf"
        srdf = "erd:panda_description/srdf/panda.srdf"
        base = "fixed"
        tool_frame = "panda_hand_tcp"
        locked_joints = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }
        default_configuration = "default"
        """,
    )
    robot = load(path)
    assert list(robot.configurations) == ["default"]
    assert robot.configuration("default")[3] == pytest.approx(-2.35619)
    assert ("panda_link0", "panda_link1") in robot.disabled_collisions
    assert len(robot.disabled_collisions) > 10


def test_continuous_joints_become_revolute_with_a_stated_range(tmp_path):
    path = write(
        tmp_path,
        """
        name = "jaco"
        urdf = "erd:kinova_description/robots/kinova.urdf"
        base = "fixed"
        tool_frame = "j2s6s200_end_effector"
        [configurations.ready]
        j2s6s200_joint_2 = 3.0
        j2s6s200_joint_3 = 3.0
        j2s6s200_joint_5 = 3.0
        """,
    )
    robot = load(path)
    assert (robot.nq, robot.nv) == (6, 6)  # continuous joints take one coordinate, not two
    continuous = [0, 3, 5]
    assert robot.limits.q_min[continuous].tolist() == [-CONTINUOUS_RANGE] * 3
    assert robot.limits.q_max[continuous].tolist() == [CONTINUOUS_RANGE] * 3
    assert robot.limits.v_max[continuous] == pytest.approx([0.6283, 0.8378, 0.8378], abs=1e-4)


def test_floating_base_stands_on_its_stance_frames(tmp_path):
    path = write(
        tmp_path,
        """
        name = "dog"
        urdf = "erd:b1_description/urdf/b1-z1.urdf"
        base = "floating"
        tool_frame = "gripperStator"
        stance_frames = ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]
        stance_height = 0.03
        locked_joints = { jointGripper = 0.0 }
        [configurations.stand]
        FL_thigh_joint = 0.8
        FR_thigh_joint = 0.8
        RL_thigh_joint = 0.8
        RR_thigh_joint = 0.8
        FL_calf_joint = -1.5
        FR_calf_joint = -1.5
        RL_calf_joint = -1.5
        RR_calf_joint = -1.5
        joint2 = 1.0
        joint3 = -1.0
        [configurations.posed]
        base_pose = [1.0, 2.0, 0.5, 0.0, 0.0, 0.0, 1.0002]
        FL_calf_joint = -1.5
        FR_calf_joint = -1.5
        RL_calf_joint = -1.5
        RR_calf_joint = -1.5
        """,
    )
    robot = load(path)
    assert robot.floating_base and robot.n_joints == 18 and robot.stance_height == 0.03
    q = robot.configuration("stand")
    assert q[3:7].tolist() == [0.0, 0.0, 0.0, 1.0]  # level
    kin = Kinematics(robot)
    kin.update(q)
    feet = np.array([kin.position(f) for f in robot.stance_frames])
    assert feet[:, 2] == pytest.approx([0.03] * 4, abs=1e-9)  # symmetric stance: all down
    assert robot.configuration("posed")[:7].tolist() == [1.0, 2.0, 0.5, 0.0, 0.0, 0.0, 1.0]
    err = error_of(write(tmp_path, path.read_text().replace("1.0002]", "2.0]"), "bad.toml"))
    assert err.key == "configurations.posed.base_pose" and "has norm 2, not 1" in err.reason
    bolted = load(path, fixed_base=True)
    assert (bolted.nq, bolted.nv, bolted.floating_base) == (18, 18, False)
    kin_b = Kinematics(bolted)
    kin_b.update(bolted.configuration("stand"))
    kin.update(q)
    assert kin_b.position("gripperStator") == pytest.approx(kin.position("gripperStator"))


def test_the_generator_file_gives_athlete_and_may_add_configurations(tmp_path):
    path = write(
        tmp_path,
        """
        name = "athlete_b"
        generator = "athlete"
        base = "floating"
        tool_frame = "limb1_tool"
        stance_frames = ["limb2_tool", "limb3_tool", "limb4_tool", "limb5_tool", "limb6_tool"]
        default_configuration = "stand"
        [limits]
        velocity_scale = 0.5
        """,
    )
    robot = load(path)
    shipped = load("athlete")
    assert robot.name == "athlete_b" and robot.n_joints == 36
    assert list(robot.configurations) == ["stand", "manipulate"]
    assert robot.limits.v_max == pytest.approx(0.5 * shipped.limits.v_max)
    assert robot.limits.a_max.tolist() == shipped.limits.a_max.tolist()  # the generator's
    assert robot.stance_height == 0.25


def test_every_shipped_file_loads_under_its_own_name():
    for name in robot_models.available():
        robot = load(name)
        assert robot.name == name and robot.source is not None and robot.source.stem == name
        spec = read_robot_file(robot.source)
        assert spec.name == name


# ---------------------------------------------------------------- mistakes


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (("base = \"fixed\"", "base = \"fixd\""), "base", "must be 'fixed' or 'floating'"),
        (("tool_frame = \"tool0\"", "tool_frame = \"tool_0\""), "tool_frame", "near names: tool0"),
        (("elbow_joint = 1.5708", "elbow = 1.5708"), "configurations.ready.elbow", "near names:"),
        (("elbow_joint = 1.5708", "elbow_joint = 4.0"), "configurations.ready.elbow_joint",
         "4 is outside the joint's limits [-3.14159, 3.14159]"),
        (("name = \"my_ur5\"", "name = \"my ur5\""), "name", "letters, digits"),
        (("name = \"my_ur5\"", "name = \"my_ur5\"\nreach = 1"), "reach", "unknown key"),
        (("ur5_robot.urdf", "ur6_robot.urdf"), "urdf", "not found in the installed"),
        (("default_configuration = \"ready\"", "default_configuration = \"home\""),
         "default_configuration", "'home' is not a configuration; have ['ready']"),
        (("base = \"fixed\"", "base = \"floating\""), "stance_frames", "needs at least one"),
        (("elbow_joint = 1.5708", "elbow_joint = \"up\""), "configurations.ready.elbow_joint",
         "must be a number"),
        (("[configurations.ready]", "[limits]\nvelocity_scale = 2.0\n[configurations.ready]"),
         "limits.velocity_scale", "must be in (0, 1]"),
    ],
)  # fmt: skip
def test_a_mistake_names_the_file_and_the_key(tmp_path, edit, key, words):
    old, new = edit
    assert old in UR5
    err = error_of(write(tmp_path, UR5.replace(old, new)))
    assert err.key == key
    assert words in err.reason
    assert str(err).startswith(f"{tmp_path / 'robot.toml'}: {key}: ")


def test_a_stance_frame_the_model_lacks(tmp_path):
    text = UR5.replace('base = "fixed"', 'base = "floating"\nstance_frames = ["foot"]')
    err = error_of(write(tmp_path, text))
    assert err.key == "stance_frames[0]" and "no frame 'foot' in the model" in err.reason


def test_a_urdf_that_does_not_parse(tmp_path):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'>", encoding="utf-8")
    err = error_of(
        write(tmp_path, UR5.replace("erd:ur_description/urdf/ur5_robot.urdf", "broken.urdf"))
    )
    assert err.key == "urdf" and "does not parse as XML" in err.reason
    (tmp_path / "other.urdf").write_text("<sdf version='1.6'/>", encoding="utf-8")
    err = error_of(
        write(tmp_path, UR5.replace("erd:ur_description/urdf/ur5_robot.urdf", "other.urdf"))
    )
    assert err.key == "urdf" and "not a URDF" in err.reason
    err = error_of(
        write(tmp_path, UR5.replace("erd:ur_description/urdf/ur5_robot.urdf", "none.urdf"))
    )
    assert err.key == "urdf" and "no such file" in err.reason


def test_a_joint_without_limits_is_named(tmp_path):
    (tmp_path / "slider.urdf").write_text(
        """<robot name="s">
          <link name="base"/><link name="cart"/><link name="tip"/>
          <joint name="slide" type="prismatic"><parent link="base"/><child link="cart"/>
            <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="10" velocity="0"/></joint>
          <joint name="tip_joint" type="fixed"><parent link="cart"/><child link="tip"/></joint>
        </robot>""",
        encoding="utf-8",
    )
    text = """
        name = "s"
        urdf = "slider.urdf"
        base = "fixed"
        tool_frame = "tip"
        [configurations.zero]
        """
    err = error_of(write(tmp_path, text))
    assert err.key == "limits.velocity" and "joint 'slide' has no velocity limit" in err.reason
    robot = load(write(tmp_path, text + "[limits]\nvelocity = { slide = 0.5 }\n"))
    assert robot.limits.v_max.tolist() == [0.5]


def test_not_toml_and_unknown_names(tmp_path):
    err = error_of(write(tmp_path, "name = [unclosed\n"))
    assert err.key == "-" and "not valid TOML" in err.reason
    with pytest.raises(RobotFileError, match="no such robot file"):
        load(tmp_path / "missing.toml")
    with pytest.raises(UnknownRobot, match=r"available robots: .*athlete"):
        load("my_arm")
    locked = UR5.replace(
        'tool_frame = "tool0"', 'tool_frame = "tool0"\nlocked_joints = { wrist_3 = 0.0 }'
    )
    err = error_of(write(tmp_path, locked))
    assert err.key == "locked_joints.wrist_3" and "near names: wrist_3_joint" in err.reason
    assert math.isfinite(DEFAULT_ACCELERATION)


def test_a_lock_pinocchio_refuses_is_named(tmp_path):
    # SO-100: its gripper joint and a link are both named "gripper", so locking it is ambiguous
    text = """
        name = "so100"
        urdf = "erd:so_arm_description/urdf/so100.urdf"
        base = "fixed"
        tool_frame = "Fixed_Jaw"
        locked_joints = { gripper = 0.0 }
        [configurations.zero]
        """
    err = error_of(write(tmp_path, text))
    assert err.key == "locked_joints" and "Pinocchio cannot lock gripper" in err.reason
