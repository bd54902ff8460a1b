"""ATHLETE: the table, forward kinematics by hand, limits, limb IK and the named configurations."""

import dataclasses
import math

import numpy as np
import pytest

from robot_models import IKError, Kinematics, load
from robot_models.athlete import (
    ALL_WHEELS,
    STANCE_FRAMES,
    base_pose,
    limb_ik,
    manipulate_configuration,
    table_limits,
)
from robot_models.athlete_params import PARAMS, SOURCES, field_names
from robot_models.support import com_margin

HP_AXIS = 1.375 + 0.18  # radial distance of every hip-pitch axis [m]
FULL = 1.375 + 0.18 + 0.59 + 0.55 + 0.50  # radial distance of a straight limb's tool [m]


@pytest.fixture(scope="module")
def robot():
    return load("athlete")


@pytest.fixture(scope="module")
def fixed():
    return load("athlete", fixed_base=True)


def identity_base(robot, joints=None):
    q = np.zeros(robot.nq)
    q[6] = 1.0  # quaternion (x, y, z, w) = identity
    if joints is not None:
        q[7:] = joints
    return q


def azimuth(i):
    return math.radians(30.0 + 60.0 * (i - 1))


# ---------------------------------------------------------------- the table


def test_every_parameter_has_a_source():
    assert set(SOURCES) == set(field_names())
    for name, text in SOURCES.items():
        assert any(tag in text for tag in ("[S", "[E", "[D")), name


def test_table_holds_the_athlete_md_values():
    p = PARAMS
    assert p.hip_radius == 1.375 and p.hip_offset == 0.18 and p.wheel_radius == 0.25
    assert [round(math.degrees(p.hip_angle(i)), 9) for i in range(1, 7)] == [
        30.0,
        90.0,
        150.0,
        210.0,
        270.0,
        330.0,
    ]
    assert [s.mass for s in p.segments] + [p.wheel_mass] == [10, 14, 6, 10, 5, 27, 14]
    assert p.chassis_mass == 300.0
    limits = {j.kind: (j.lower, j.upper) for j in p.joints}
    assert limits == {
        "hy": (-math.pi, math.pi),
        "hp": (-1.920, 1.571),
        "kp": (-1.920, math.pi),
        "kr": (-math.pi, math.pi),
        "ap": (-2.094, 2.094),
        "ar": (-math.pi, math.pi),
    }
    assert {j.kind: j.effort for j in p.joints} == {
        "hy": 2700,
        "hp": 7500,
        "kp": 2700,
        "kr": 900,
        "ap": 1350,
        "ar": 900,
    }
    for j in p.joints:
        pitch = j.axis == "y"
        assert j.velocity == (0.3 if pitch else 0.5)
        assert j.acceleration == (0.6 if pitch else 1.0)


def test_changed_lengths_are_documented_and_reach_just_over_2_m():
    for name, old in (("thigh_length", "0.43"), ("shin_length", "0.40"), ("foot_length", "0.37")):
        assert "changed" in SOURCES[name] and old in SOURCES[name]
    # the first estimate's lengths (half the second generation's) cannot lift the deck above
    # 0.25 + 1.20 + 0.15 = 1.60 m
    old = dataclasses.replace(PARAMS, thigh_length=0.43, shin_length=0.40, foot_length=0.37)
    assert old.max_standing_height == pytest.approx(1.60)
    # the scaled lengths: T12 / TriATHLETE segments x 1.375 / 1.998
    ratio = 1.375 / 1.998
    assert PARAMS.thigh_length == pytest.approx(0.8627 * ratio, abs=0.005)
    assert PARAMS.shin_length == pytest.approx(0.7982 * ratio, abs=0.005)
    assert PARAMS.foot_length == pytest.approx(0.732 * ratio, abs=0.005)
    assert PARAMS.max_standing_height == pytest.approx(2.04)


# ---------------------------------------------------------------- forward kinematics by hand


def test_zero_pose_positions_by_hand(robot):
    kin = Kinematics(robot)
    kin.update(identity_base(robot))
    for i in range(1, 7):
        c, s = math.cos(azimuth(i)), math.sin(azimuth(i))
        for frame, r in (
            (f"limb{i}_hy", 1.375),
            (f"limb{i}_hp", HP_AXIS),
            (f"limb{i}_kp", HP_AXIS + 0.59),
            (f"limb{i}_kr", HP_AXIS + 0.59),
            (f"limb{i}_ap", HP_AXIS + 0.59 + 0.55),
            (f"limb{i}_ar", HP_AXIS + 0.59 + 0.55),
            (f"limb{i}_tool", FULL),
        ):
            assert kin.position(frame) == pytest.approx([r * c, r * s, 0.0], abs=1e-12), frame
        # zero pose: every link frame has x radially out, z up
        assert kin.rotation(f"limb{i}_tool") == pytest.approx(
            np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), abs=1e-12
        )
    assert kin.position("limb1_tool") == pytest.approx([2.766951, 1.5975, 0.0], abs=1e-6)


def test_joint_signs_by_hand(robot):
    kin = Kinematics(robot)
    joints = np.zeros(36)
    joints[1] = math.pi / 2  # limb 1 HP: positive lowers the thigh, here straight down
    joints[6] = math.pi / 2  # limb 2 HY: turns the limb counter-clockwise (about +z)
    kin.update(identity_base(robot, joints))
    c, s = math.cos(azimuth(1)), math.sin(azimuth(1))
    assert kin.position("limb1_kp") == pytest.approx([HP_AXIS * c, HP_AXIS * s, -0.59])
    assert kin.position("limb1_tool") == pytest.approx([HP_AXIS * c, HP_AXIS * s, -1.64])
    # limb 2 sits at 90 deg; a quarter turn points it along -x from its hip (0, 1.375)
    assert kin.position("limb2_tool") == pytest.approx([-(FULL - 1.375), 1.375, 0.0], abs=1e-12)


def test_centre_of_mass_by_hand(robot):
    kin = Kinematics(robot)
    kin.update(identity_base(robot))
    assert kin.com() == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)  # six-fold symmetry, z = 0
    # every thigh straight down: the links below each HP axis sit at depths (m, z):
    # thigh 14 kg -0.295, knee 6 kg -0.59, shin 10 kg -0.865, ankle 5 kg -1.14,
    # foot 27 kg -1.39, wheel 14 kg -1.64 -> 6 x 82.51 kg m / 816 kg = 0.60669 m below
    joints = np.zeros(36)
    joints[1::6] = math.pi / 2
    kin.update(identity_base(robot, joints))
    assert kin.com() == pytest.approx([0.0, 0.0, -6 * 82.51 / 816], abs=1e-9)


# ---------------------------------------------------------------- limits


def test_limits_equal_the_table(robot, fixed):
    table = table_limits()
    for r in (robot, fixed):
        assert r.limits.names == table.names
        for attr in ("q_min", "q_max", "v_max", "a_max", "effort"):
            assert getattr(r.limits, attr) == pytest.approx(getattr(table, attr), abs=1e-15)
    assert robot.limits.q_max[1] == 1.571 and robot.limits.effort[1] == 7500.0
    assert robot.limits.a_max[:6].tolist() == [1.0, 0.6, 0.6, 1.0, 0.6, 1.0]


# ---------------------------------------------------------------- limb IK


def test_limb_ik_round_trip(robot):
    kin = Kinematics(robot)
    target = np.array([2.3, 1.6, -0.7])  # chassis frame, in front of limb 1 and a bit sideways
    joints = limb_ik(target, 1, math.radians(60.0))
    q = identity_base(robot)
    q[7:13] = joints
    kin.update(q)
    assert kin.position("limb1_tool") == pytest.approx(target, abs=1e-12)
    foot = kin.rotation("limb1_tool")[:, 0]  # the foot's long axis
    assert math.degrees(math.asin(-foot[2])) == pytest.approx(60.0)
    assert joints[2] > 0  # knee bent the documented way
    assert joints[3] == 0.0 and joints[5] == 0.0  # KR and AR


def test_limb_ik_errors_name_the_problem():
    with pytest.raises(IKError, match=r"reachable 0\.0400\.\.1\.1400 m"):
        limb_ik([6.0, 0.0, 0.0], 1, 0.0)
    with pytest.raises(IKError, match=r"limb1_ap = .* outside \[-2.094, 2.094\]"):
        limb_ik([2.1651, 1.25, -0.35], 1, math.radians(-60.0))
    with pytest.raises(IKError, match=r"limb must be 1\.\.6"):
        limb_ik([2.0, 0.0, 0.0], 7, 0.0)


# ---------------------------------------------------------------- named configurations


def assert_on_ground(kin, frames):
    for f in frames:
        assert kin.position(f)[2] == pytest.approx(0.25, abs=1e-9), f  # wheel centre at r
        axle = kin.rotation(f)[:, 1]
        assert abs(axle[2]) < 1e-9, f  # horizontal axle: the wheel's lowest point is on z = 0


def assert_level(kin):
    assert kin.rotation("chassis")[:, 2] == pytest.approx([0, 0, 1], abs=1e-12)


def test_stand(robot):
    q = robot.configuration("stand")
    assert robot.limits.violations(q[7:]) == []
    kin = Kinematics(robot)
    kin.update(q)
    assert_on_ground(kin, ALL_WHEELS)
    assert_level(kin)
    deck = kin.position("chassis")[2] + 0.5 * PARAMS.chassis_height
    assert deck == pytest.approx(2.01)
    assert 2.0 < deck < PARAMS.max_standing_height  # "just over 2 m", knees still bent
    assert np.all(q[9::6] > 0.2)  # every KP bent by more than 0.2 rad (11 deg)
    margin = com_margin(kin, ALL_WHEELS)
    assert margin == pytest.approx(1.755 * math.cos(math.radians(30.0)))  # CoM at the centre


def test_manipulate(robot):
    q = robot.configuration("manipulate")
    assert robot.default_configuration == "manipulate"
    assert robot.limits.violations(q[7:]) == []
    kin = Kinematics(robot)
    kin.update(q)
    assert_on_ground(kin, STANCE_FRAMES)
    assert_level(kin)
    assert kin.position("chassis")[:2] == pytest.approx([0.0, 0.0], abs=1e-12)  # world origin
    assert kin.position("limb1_tool") == pytest.approx([2.50, 0.0, 1.20], abs=1e-12)
    assert kin.position("limb1_tool")[2] > 0.25 + 0.5  # lifted well clear of the ground
    margin = com_margin(kin, STANCE_FRAMES)
    print(f"manipulate: CoM margin in the five-wheel support polygon = {margin:.3f} m")
    assert margin >= PARAMS.min_com_margin
    assert margin == pytest.approx(0.973, abs=0.001)


def limb1_sigma_min(robot, q):
    kin = Kinematics(robot)
    kin.update(q)
    return np.linalg.svd(kin.jacobian("limb1_tool")[:, 6:12], compute_uv=False)[-1]


def test_manipulate_tool_has_near_best_manipulability(robot):
    chosen = limb1_sigma_min(robot, robot.configuration("manipulate"))
    best = 0.0
    for deg in range(-90, 181, 5):  # every foot pitch that reaches the same tool position
        try:
            q = manipulate_configuration(tool_pitch=math.radians(deg))
        except IKError:
            continue
        best = max(best, limb1_sigma_min(robot, q))
    assert chosen >= 0.95 * best
    assert chosen > 0.5  # m/rad: >= 0.5 m/s of tool speed in every direction per rad/s


def test_fixed_base_is_the_floating_robot_bolted_at_manipulate(robot, fixed):
    assert (fixed.nq, fixed.nv, fixed.n_joints) == (36, 36, 36)
    assert not fixed.floating_base
    assert list(fixed.configurations) == ["manipulate"]
    assert fixed.stance_frames == STANCE_FRAMES
    a, b = Kinematics(robot), Kinematics(fixed)
    a.update(robot.configuration("manipulate"))
    b.update(fixed.configuration("manipulate"))
    for frame in ALL_WHEELS:
        assert b.position(frame) == pytest.approx(a.position(frame), abs=1e-12)
    # Pinocchio counts no mass fixed to the world: the fixed robot's CoM is that of the limbs
    chassis = a.position("chassis")
    limbs = (816.0 * a.com() - 300.0 * chassis) / 516.0
    assert b.com() == pytest.approx(limbs, abs=1e-12)


def test_base_pose_is_level_and_yawed():
    pose = base_pose(2.01)
    assert pose[:3] == pytest.approx([0.0, 0.0, 1.86])
    assert pose[3:] == pytest.approx(
        [0, 0, math.sin(math.radians(-15)), math.cos(math.radians(-15))]
    )
