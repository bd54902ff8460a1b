"""pft's values as ROS 2 messages (pft.ros2.messages), checked through an independent rosbags
type store: every message round-trips as CDR, with its numbers, names and stamps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

import robot_models
from executor.state import Command, RobotState, Status
from learner.demonstration import Environment
from learner.tube import Tube
from pft.ros2 import messages as m

STORE = get_typestore(Stores.ROS2_JAZZY)
UR5 = robot_models.load("ur5")
ATHLETE = robot_models.load("athlete")


def through_rosbags(msg):
    """Encode with pft, decode with an independent type store, encode back, decode with pft."""
    data = m.encode(msg)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR, little endian, no options
    other = STORE.deserialize_cdr(data, m.typename_of(msg))
    again = bytes(STORE.serialize_cdr(other, m.typename_of(msg), little_endian=True))
    assert again == data
    return m.decode(again, m.typename_of(msg))


def test_the_type_hashes_are_ros2_jazzys() -> None:
    # std_msgs/msg/String's hash as rmw_zenoh's design document prints it in its key examples
    assert (
        m.type_hash("std_msgs/msg/String")
        == "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    for typename in m.TYPES:
        assert m.type_hash(typename) == STORE.hash_rihs01(typename)
        assert m.type_hash(typename).startswith("RIHS01_") and len(m.type_hash(typename)) == 71
    with pytest.raises(m.MessageError, match="not a type of the ROS 2 Jazzy type store"):
        m.type_hash("my_msgs/msg/Nothing")


def test_a_fixed_base_state_is_a_joint_state_and_back() -> None:
    q = UR5.configuration("ready")
    v = np.arange(6) * 0.1 - 0.2
    state = RobotState(12.345678901, q, v)
    msg = through_rosbags(m.joint_state(state, UR5.limits.names, floating_base=False))
    assert list(msg.name) == list(UR5.limits.names)
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 345678901
    np.testing.assert_array_equal(msg.position, q)
    np.testing.assert_array_equal(msg.velocity, v)
    assert len(msg.effort) == 0
    back = m.robot_state(msg, UR5.limits.names, floating_base=False)
    assert back.stamp == pytest.approx(12.345678901, abs=1e-9)
    np.testing.assert_array_equal(back.q, q)
    np.testing.assert_array_equal(back.v, v)


def test_a_floating_base_state_is_a_joint_state_and_an_odometry() -> None:
    q = ATHLETE.configuration("manipulate").copy()
    q[0:3] = (0.5, -0.25, 1.0)
    q[3:7] = Rotation.from_euler("z", 0.3).as_quat()
    v = np.linspace(-0.5, 0.5, ATHLETE.nv)
    state = RobotState(3.0, q, v)
    names = ATHLETE.limits.names
    js = through_rosbags(m.joint_state(state, names, floating_base=True))
    odom = through_rosbags(m.odometry(state, "odom", "base_link"))
    assert len(js.name) == 36 and len(js.position) == 36
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    np.testing.assert_array_equal([p.x, p.y, p.z, o.x, o.y, o.z, o.w], q[:7])
    t = odom.twist.twist
    np.testing.assert_array_equal(
        [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z], v[:6]
    )
    back = m.robot_state(js, names, floating_base=True, odom=odom)
    np.testing.assert_array_equal(back.q, q)
    np.testing.assert_array_equal(back.v, v)
    with pytest.raises(m.MessageError, match="needs odometry; none received yet"):
        m.robot_state(js, names, floating_base=True)


def test_a_broadcasters_joint_state_in_another_order_with_extra_joints_is_read() -> None:
    names = list(UR5.limits.names)
    order = [3, 0, 5, 1, 4, 2]
    q = UR5.configuration("ready") + 0.01
    msg = m._JointState(
        header=m.header(1.0),
        name=[names[i] for i in order] + ["finger_joint"],
        position=np.array([q[i] for i in order] + [0.04]),
        velocity=np.zeros(0),  # a broadcaster may send no velocities
        effort=np.zeros(0),
    )
    state = m.robot_state(through_rosbags(msg), names, floating_base=False)
    np.testing.assert_array_equal(state.q, q)
    np.testing.assert_array_equal(state.v, np.zeros(6))


def test_a_joint_state_missing_joints_says_which() -> None:
    names = list(UR5.limits.names)
    msg = m._JointState(
        header=m.header(1.0),
        name=names[:4],
        position=np.zeros(4),
        velocity=np.zeros(4),
        effort=np.zeros(0),
    )
    with pytest.raises(m.MessageError) as err:
        m.robot_state(msg, names, floating_base=False)
    assert str(err.value) == (
        "sensor_msgs/msg/JointState: lacks 2 of the robot's 6 joints: wrist_2_joint, wrist_3_joint"
    )
    bad = m._JointState(
        header=m.header(1.0),
        name=names,
        position=np.zeros(5),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )
    with pytest.raises(m.MessageError, match="has 6 names but 5 positions"):
        m.robot_state(bad, names, floating_base=False)
    nan = m._JointState(
        header=m.header(1.0),
        name=names,
        position=np.full(6, np.nan),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )
    with pytest.raises(m.MessageError, match=r"position holds NaN or infinite numbers at \[0"):
        m.robot_state(nan, names, floating_base=False)


def test_a_command_is_a_one_point_joint_trajectory_and_back() -> None:
    names = UR5.limits.names
    cmd = Command(2.5, np.linspace(-1, 1, 6), np.linspace(0.1, 0.6, 6), gripper_closed=True)
    msg = through_rosbags(m.joint_trajectory(cmd, names, time_from_start=0.02))
    assert list(msg.joint_names) == list(names) and len(msg.points) == 1
    assert msg.header.stamp.sec == 2 and msg.header.stamp.nanosec == 500_000_000
    point = msg.points[0]
    assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 20_000_000
    np.testing.assert_array_equal(point.positions, cmd.q_target)
    np.testing.assert_array_equal(point.velocities, cmd.v_target)
    back = m.command_from_trajectory(msg, names, gripper_closed=True)
    assert back.stamp == 2.5 and back.gripper_closed is True
    np.testing.assert_array_equal(back.q_target, cmd.q_target)
    np.testing.assert_array_equal(back.v_target, cmd.v_target)
    empty = m._JointTrajectory(header=m.header(0.0), joint_names=list(names), points=[])
    with pytest.raises(m.MessageError, match="has no points"):
        m.command_from_trajectory(empty, names, False)


def test_a_command_is_a_float64_multi_array_of_positions_or_velocities() -> None:
    cmd = Command(1.0, np.linspace(-1, 1, 6), np.linspace(0.1, 0.6, 6), gripper_closed=False)
    pos = through_rosbags(m.float64_multi_array(cmd, "position"))
    vel = through_rosbags(m.float64_multi_array(cmd, "velocity"))
    np.testing.assert_array_equal(pos.data, cmd.q_target)
    np.testing.assert_array_equal(vel.data, cmd.v_target)
    assert pos.layout.dim[0].label == "position" and pos.layout.dim[0].size == 6
    q_now = np.zeros(6)
    held = m.command_from_array(pos, "position", q_now, 0.02, 1.0, False)
    np.testing.assert_array_equal(held.q_target, cmd.q_target)
    np.testing.assert_array_equal(held.v_target, np.zeros(6))
    moved = m.command_from_array(vel, "velocity", q_now, 0.02, 1.0, True)
    np.testing.assert_allclose(moved.q_target, 0.02 * cmd.v_target)
    np.testing.assert_array_equal(moved.v_target, cmd.v_target)
    with pytest.raises(m.MessageError, match="holds 6 values, the robot has 7 joints"):
        m.command_from_array(pos, "position", np.zeros(7), 0.02, 1.0, False)
    assert through_rosbags(m.gripper_bool(True)).data is True


def test_a_status_is_a_diagnostic_array() -> None:
    status = Status(4.0, "recovering", "abc123", 0.5, 12.0, 3.5, False, 0.2, 1.25, 17, "out")
    msg = through_rosbags(m.diagnostic_array(status, "ur5", {"state_age_ms": 2.5}))
    assert msg.header.stamp.sec == 4
    (diag,) = msg.status
    assert diag.level == 1  # WARN while recovering
    assert diag.name == "pft executor: ur5" and diag.hardware_id == "ur5"
    assert diag.message == "recovering: out"
    values = m.status_fields(msg)
    assert values["mode"] == "recovering" and values["tube_id"] == "abc123"
    assert float(values["mahalanobis"]) == 3.5 and values["inside"] == "false"
    assert values["iterations"] == "17" and float(values["state_age_ms"]) == 2.5
    levels = {
        mode: m.diagnostic_array(Status(0.0, mode, "", 0, 0, math.nan, False, 0, 0, 0, None), "r")
        .status[0]
        .level
        for mode in ("idle", "tracking", "done", "decelerating", "unreachable")
    }
    assert levels == {"idle": 0, "tracking": 0, "done": 0, "decelerating": 1, "unreachable": 2}
    assert (
        m.status_fields(
            m.diagnostic_array(Status(0.0, "idle", "", 0, 0, math.nan, False, 0, 0, 0, None), "r")
        )["mahalanobis"]
        == ""
    )


def tilted_tube(n: int = 11) -> tuple[Tube, np.ndarray, np.ndarray]:
    rot = Rotation.from_euler("xyz", (0.3, -0.5, 1.1)).as_matrix()
    sig = np.array([0.01, 0.02, 0.04])
    cov = rot @ np.diag(sig**2) @ rot.T
    s = np.linspace(0.0, 1.0, n)[:, None]
    tube = Tube(
        label="tilted",
        dt=0.1,
        frame="world",
        mean=np.array([0.4, 0.0, 0.3]) + s * np.array([0.0, 0.2, 0.0]),
        covariance=np.repeat(cov[None], n, axis=0),
        contact=np.array([0] * 5 + [1] * (n - 5), np.int8),
        key_steps=[0, 5, n - 1],
        variables=[],
        environment=Environment(
            positions={"box": np.array([0.4, 0.1, 0.3]), "platform": np.array([0.4, 0.2, 0.1])}
        ),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )
    return tube, cov, sig


def test_a_tube_is_a_marker_array_of_its_mean_ellipsoids_and_objects() -> None:
    tube, cov, _ = tilted_tube()
    msg = through_rosbags(
        m.tube_markers(tube, every=4, scale=2.0, object_sizes={"platform": (0.3, 0.2, 0.02)})
    )
    kinds = [(mk.ns, mk.id, mk.type, mk.action) for mk in msg.markers]
    assert kinds[0][3] == 3  # DELETEALL first: a new tube replaces the old markers
    mean = msg.markers[1]
    assert (mean.ns, mean.type) == ("pft/tube/mean", 4)  # LINE_STRIP
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in mean.points], tube.mean)
    ellipsoids = [mk for mk in msg.markers if mk.ns == "pft/tube/ellipsoids"]
    assert [mk.type for mk in ellipsoids] == [2, 2, 2, 2]  # SPHERE at steps 0, 4, 8, 10
    centres = [[mk.pose.position.x, mk.pose.position.y, mk.pose.position.z] for mk in ellipsoids]
    np.testing.assert_allclose(centres, tube.mean[[0, 4, 8, 10]])
    for mk in ellipsoids:
        assert mk.header.frame_id == "world"
        o = mk.pose.orientation
        rot = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()
        half = np.array([mk.scale.x, mk.scale.y, mk.scale.z]) / 2.0 / 2.0  # diameters, 2 sigma
        np.testing.assert_allclose(rot @ np.diag(half**2) @ rot.T, cov, atol=1e-12)
    assert ellipsoids[0].color.r < ellipsoids[-1].color.r  # red where the box is held
    objects = {mk.text: mk for mk in msg.markers if mk.ns == "pft/environment"}
    assert set(objects) == {"box", "platform"}
    assert objects["box"].type == 2 and objects["box"].scale.x == m.DEFAULT_OBJECT_SIZE
    assert objects["platform"].type == 1 and objects["platform"].scale.x == 0.3  # CUBE
    assert objects["platform"].pose.position.z == pytest.approx(0.1)


def test_markers_of_the_default_level_are_the_executors_95_percent_ellipsoid() -> None:
    tube, _, sig = tilted_tube()
    msg = m.tube_markers(tube)
    first = next(mk for mk in msg.markers if mk.ns == "pft/tube/ellipsoids")
    radius = math.sqrt(7.814727903251178)  # chi2_3(0.95)
    np.testing.assert_allclose(
        sorted([first.scale.x, first.scale.y, first.scale.z]), 2 * radius * sig, rtol=1e-9
    )
    with pytest.raises(m.MessageError, match="every = 0 must be >= 1"):
        m.tube_markers(tube, every=0)


def test_bytes_that_are_no_message_of_the_type_are_rejected_with_the_reason() -> None:
    state = RobotState(1.0, UR5.configuration("ready"), np.zeros(6))
    data = m.encode(m.joint_state(state, UR5.limits.names, False))
    with pytest.raises(m.MessageError, match=r"JointState: .* bytes are not a CDR message"):
        m.decode(data[: len(data) // 2], m.JOINT_STATE)
    with pytest.raises(m.MessageError, match="Invalid or unsupported CDR encapsulation"):
        m.decode(b"\x07\x07" + data[2:], m.JOINT_STATE)
    with pytest.raises(m.MessageError, match=r"Odometry: .* not a CDR message"):
        m.decode(data, m.ODOMETRY)
    with pytest.raises(m.MessageError, match="not a CDR message"):
        m.decode(b"", m.BOOL)
    with pytest.raises(m.MessageError, match="not a ROS 2 message"):
        m.encode(state)
    with pytest.raises(m.MessageError, match="got a std_msgs/msg/Bool"):
        m.robot_state(m.gripper_bool(True), UR5.limits.names, False)
