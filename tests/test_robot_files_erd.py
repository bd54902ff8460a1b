"""The shipped robot files of example-robot-data's arms and legged manipulators.

Each loads by name, has the joints, tool frame and stance frames its comment documents, starts
from a ``ready`` inside the limits, and a legged one stands: base level, every foot's collision
sphere touching the ground, the centre of mass well inside the feet.
"""

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pytest

import robot_models
from robot_models import Kinematics, com_margin, load
from robot_models.robot_file import ROBOTS_DIR


@dataclass(frozen=True)
class Expected:
    urdf: str  # the URDF's path under example-robot-data's robots/
    joints: tuple[str, ...]  # the actuated joints, model order
    tool_frame: str
    arm: tuple[str, ...]  # the tool chain's joints, base to tool
    stance_frames: tuple[str, ...] = ()
    locked: tuple[str, ...] = ()  # joints of the URDF the file locks


def _legs(names: tuple[str, ...], joints: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{leg}_{j}" for leg in names for j in joints)


UR = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")
UR += ("wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
JACO = tuple(f"j2s6s200_joint_{k}" for k in range(1, 7))
Z1 = tuple(f"joint{k}" for k in range(1, 7))
ANYMAL_LEGS = _legs(("LF", "LH", "RF", "RH"), ("HAA", "HFE", "KFE"))
B1_LEGS = _legs(("FL", "FR", "RL", "RR"), ("hip_joint", "thigh_joint", "calf_joint"))

EXPECTED = {
    "ur3": Expected("ur_description/urdf/ur3_robot.urdf", UR, "tool0", UR),
    "kinova_gen2": Expected(
        "kinova_description/robots/kinova.urdf", JACO, "j2s6s200_end_effector", JACO
    ),
    "xarm7": Expected(
        "xarm_description/urdf/xarm7.urdf",
        tuple(f"joint{k}" for k in range(1, 8)),
        "link_eef",
        tuple(f"joint{k}" for k in range(1, 8)),
    ),
    "z1": Expected(
        "z1_description/urdf/z1.urdf", Z1, "gripperStator", Z1, locked=("jointGripper",)
    ),
    "so101": Expected(
        "so_arm_description/urdf/so101.urdf",
        ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"),
        "gripper_frame_link",
        ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"),
        locked=("gripper",),
    ),
    "talos_left_arm": Expected(
        "talos_data/robots/talos_left_arm.urdf",
        tuple(f"arm_left_{k}_joint" for k in range(2, 8)),
        "wrist_left_ft_tool_link",
        tuple(f"arm_left_{k}_joint" for k in range(2, 8)),
        locked=("gripper_left_joint",),
    ),
    "anymal_kinova": Expected(
        "anymal_b_simple_description/robots/anymal-kinova.urdf",
        ANYMAL_LEGS + JACO,
        "j2s6s200_end_effector",
        JACO,
        stance_frames=("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"),
    ),
    "b1_z1": Expected(
        "b1_description/urdf/b1-z1.urdf",
        B1_LEGS + Z1,
        "gripperStator",
        Z1,
        stance_frames=("FL_foot", "FR_foot", "RL_foot", "RR_foot"),
        locked=("jointGripper",),
    ),
}
LEGGED = sorted(name for name, e in EXPECTED.items() if e.stance_frames)


@pytest.fixture(scope="module", params=sorted(EXPECTED))
def robot(request):
    return load(request.param)


def test_every_file_is_shipped_and_listed():
    names = robot_models.available()
    for name in EXPECTED:
        assert name in names
        assert (ROBOTS_DIR / f"{name}.toml").is_file()


def test_file_loads_by_name_with_its_documented_structure(robot):
    e = EXPECTED[robot.name]
    assert robot.source is not None and robot.source.name == f"{robot.name}.toml"
    assert robot.urdf is not None and robot.urdf.as_posix().endswith(e.urdf)
    assert robot.limits.names == e.joints
    assert robot.tool_frame == e.tool_frame
    assert robot.stance_frames == e.stance_frames
    assert robot.floating_base == bool(e.stance_frames)
    chain = [robot.limits.names[k] for k in robot.chain_joints(robot.tool_frame)]
    assert tuple(chain) == e.arm
    assert len(e.arm) >= 5
    for joint in e.locked:
        assert joint not in robot.limits.names
    assert robot.default_configuration == "ready"


def test_ready_is_inside_the_limits(robot):
    q = robot.configuration("ready")[robot.joint_slice_q]
    assert robot.limits.violations(q) == []
    assert np.all(q > robot.limits.q_min) and np.all(q < robot.limits.q_max)


def test_kinova_continuous_joints_become_revolute_over_four_pi():
    robot = load("kinova_gen2")
    for k in (0, 3, 5):  # joints 1, 4 and 6 are continuous in the URDF
        assert robot.limits.q_min[k] == pytest.approx(-2 * math.pi)
        assert robot.limits.q_max[k] == pytest.approx(2 * math.pi)
    assert robot.nq == robot.nv == 6


def _foot_sphere(urdf: str, link: str) -> tuple[np.ndarray, float]:
    """The collision sphere of ``link``: centre in the link frame [m], radius [m]."""
    root = ET.parse(urdf).getroot()
    for element in root.iter("link"):
        if element.get("name") == link:
            collision = element.find("collision")
            assert collision is not None
            sphere = collision.find("geometry/sphere")
            assert sphere is not None
            origin = collision.find("origin")
            xyz = "0 0 0" if origin is None else origin.get("xyz", "0 0 0")
            return np.array([float(v) for v in xyz.split()]), float(sphere.get("radius", "nan"))
    raise AssertionError(f"no link {link} in {urdf}")


@pytest.mark.parametrize("name", LEGGED)
def test_legged_robot_stands_on_its_feet(name):
    robot = load(name)
    q = robot.configuration("ready")
    np.testing.assert_allclose(q[3:7], [0.0, 0.0, 0.0, 1.0], atol=1e-12)  # base level
    kin = Kinematics(robot)
    kin.update(q)
    assert robot.urdf is not None
    for frame in robot.stance_frames:
        assert kin.position(frame)[2] == pytest.approx(robot.stance_height, abs=1e-6)
        centre, radius = _foot_sphere(str(robot.urdf), frame)
        lowest = (kin.position(frame) + kin.rotation(frame) @ centre)[2] - radius
        assert abs(lowest) < 1e-3, f"{frame}: collision sphere's lowest point at {lowest:.4f} m"
    assert com_margin(kin, robot.stance_frames) > 0.1  # [m] inside the feet's polygon


@pytest.mark.parametrize("name", LEGGED)
def test_legged_robot_reaches_in_front_of_its_feet(name):
    robot = load(name)
    kin = Kinematics(robot)
    feet_x = max(kin.position(f)[0] for f in robot.stance_frames)
    tool = kin.position(robot.tool_frame)
    assert tool[0] > feet_x
    base_height = float(robot.configuration("ready")[2])
    assert 0.0 < tool[2] < base_height + 0.5  # above the ground, near the body
    # the arm's other configuration from the SRDF (ANYmal) stands on the ground too
    for cname, cq in robot.configurations.items():
        kin.update(cq)
        z = [kin.position(f)[2] for f in robot.stance_frames]
        assert np.mean(z) == pytest.approx(robot.stance_height, abs=1e-6), cname
