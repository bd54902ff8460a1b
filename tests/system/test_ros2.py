"""ROS 2 on the wire: ``pft sim --ros2`` and ``pft executor --ros2`` as real processes on a real
Zenoh bus on loopback, talking only ROS 2 topics the way rmw_zenoh sends them.

The simulated UR5 publishes ``sensor_msgs/msg/JointState`` on ``joint_states``; the executor
takes its state from there (not from ``pft/ur5/state``) and commands the robot through a
``trajectory_msgs/msg/JointTrajectory`` (not ``pft/ur5/command``) until the tube is done. A
subscriber written here with plain Zenoh and ``rosbags`` (no ``pft.ros2``) reads the live
joint states; the key, the tokens and the attachment are checked against rmw_zenoh's
documented format, typed out here. Garbage on the ROS 2 topics is rejected, counted and
logged while both processes keep running.
"""

from __future__ import annotations

import json
import struct
import threading
import time

import numpy as np
import pytest
from processes import Samples
from rosbags.typesys import Stores, get_typestore

import robot_models
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import codec
from pft.launcher import LoopbackSystem

UR5_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
JOINT_STATES_KEY = f"0/joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}"
TRAJECTORY_HASH = "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"
TRAJECTORY_KEY = (
    "0/joint_trajectory_controller/joint_trajectory/"
    f"trajectory_msgs::msg::dds_::JointTrajectory_/{TRAJECTORY_HASH}"
)
DIAGNOSTICS_PREFIX = "0/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/"


class Ros2Listener:
    """A ROS 2 subscriber the way a third party would write one: Zenoh + rosbags only."""

    def __init__(self, session, key: str, typename: str) -> None:
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typename = typename
        self.messages: list = []
        self.attachments: list[bytes] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample) -> None:
        msg = self.typestore.deserialize_cdr(sample.payload.to_bytes(), self.typename)
        with self._lock:
            self.messages.append(msg)
            self.attachments.append(sample.attachment.to_bytes() if sample.attachment else b"")

    def wait(self, n: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.messages) >= n:
                    return
            time.sleep(0.02)
        raise AssertionError(f"{n} messages expected, got {len(self.messages)}")


def line_tube(start: np.ndarray, path: np.ndarray, n: int = 30) -> Tube:
    """A straight tube from ``start`` along ``path`` [m], 3 s long, sigma 2 cm."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return Tube(
        label="line",
        dt=0.1,
        frame="world",
        mean=start[None, :] + s * path[None, :],
        covariance=np.repeat((0.02**2 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


def facts(session) -> dict:
    for reply in session.get("pft/ur5/sim", timeout=5.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    raise AssertionError("no facts on pft/ur5/sim")


def tokens(session) -> list[str]:
    return [
        str(r.ok.key_expr)
        for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0)
        if r.ok is not None
    ]


def test_sim_and_executor_complete_a_tube_over_ros2_topics_only(system: LoopbackSystem) -> None:
    robot = robot_models.load("ur5")
    kin = robot_models.Kinematics(robot)
    kin.update(robot.configuration("ready"))
    tool = np.asarray(kin.position("tool0"))
    tube = line_tube(tool + np.array([0.0, 0.0, -0.02]), np.array([0.0, 0.06, 0.0]))
    session = system.session

    joint_states = Ros2Listener(session, JOINT_STATES_KEY, "sensor_msgs/msg/JointState")
    trajectories = Ros2Listener(session, TRAJECTORY_KEY, "trajectory_msgs/msg/JointTrajectory")
    diagnostics = Ros2Listener(
        session, DIAGNOSTICS_PREFIX + "*", "diagnostic_msgs/msg/DiagnosticArray"
    )
    statuses = Samples(session, "pft/ur5/status")
    system.start("sim", system.client("sim", "--robot", "ur5", "--ros2"))
    system.start("executor", system.client("executor", "--robot", "ur5", "--ros2"))
    system.wait_alive(["robot", "executor"], timeout=90.0, robot="ur5")

    # the live joint states, decoded by rosbags from the documented key
    joint_states.wait(10, timeout=30.0)
    first = joint_states.messages[0]
    assert list(first.name) == UR5_JOINTS
    np.testing.assert_allclose(first.position, robot.configuration("ready"), atol=1e-9)
    assert len(first.velocity) == 6 and len(first.effort) == 0
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in joint_states.messages]
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(np.diff(stamps[:5]), 0.02, atol=1e-9)

    # the attachment: int64 sequence number, int64 source timestamp [ns], 0x10, 16-byte GID
    att = joint_states.attachments[:5]
    assert all(len(a) == 33 and a[16] == 16 for a in att)
    seqs = [struct.unpack_from("<q", a, 0)[0] for a in att]
    assert seqs[0] >= 1 and seqs == sorted(set(seqs))
    now_ns = time.time_ns()
    for a in att:
        assert 0 < now_ns - struct.unpack_from("<q", a, 8)[0] < 120e9
    assert len({a[17:] for a in att}) == 1  # one publisher, one GID

    # every entity's liveliness token, in rmw_zenoh's layout
    live = tokens(session)
    pubs = [t for t in live if "/MP/" in t and "%joint_states/" in t]
    assert len(pubs) == 1, live
    parts = pubs[0].split("/")
    assert parts[0] == "@ros2_lv" and parts[1] == "0" and len(parts) == 13
    assert parts[5:] == [
        "MP",
        "%",
        "%",
        "pft_sim",
        "%joint_states",
        "sensor_msgs::msg::dds_::JointState_",
        JOINT_STATE_HASH,
        "::,10:,:,:,,",
    ]
    node = f"@ros2_lv/0/{parts[2]}/{parts[3]}/{parts[3]}/NN/%/%/pft_sim"
    assert node in live
    subs = [t for t in live if "/MS/" in t and "/pft_executor/%joint_states/" in t]
    assert len(subs) == 1, live

    # the tube: the executor follows it from the ROS 2 state, commanding through ROS 2 only
    payload = tube_to_json(tube)
    queryable = session.declare_queryable(
        "pft/ur5/tube", lambda q: q.reply("pft/ur5/tube", payload)
    )
    session.put("pft/ur5/tube", payload)
    try:

        def done() -> bool:
            if not statuses.items:
                return False
            return codec.decode_status(statuses.items[-1]).status.mode == "done"

        system.wait_for(done, 60.0, "the executor reports done")
    finally:
        queryable.undeclare()
    last = codec.decode_status(statuses.items[-1])
    assert last.status.tube_id == tube.id() and last.status.inside
    assert last.extra["state_source"] == "ros2" and last.extra["states_rejected"] == 0
    f = facts(session)
    assert f["command_source"] == "ros2" and f["commands_applied"] > 50
    assert f["commands_rejected"] == 0
    # the tool is at the tube's end
    q_now = np.asarray(joint_states.messages[-1].position)
    kin.update(q_now)
    assert np.linalg.norm(np.asarray(kin.position("tool0")) - tube.mean[-1]) < 0.02

    trajectories.wait(50, timeout=5.0)
    traj = trajectories.messages[-1]
    assert list(traj.joint_names) == UR5_JOINTS and len(traj.points) == 1
    assert len(traj.points[0].positions) == 6 and len(traj.points[0].velocities) == 6
    diagnostics.wait(5, timeout=5.0)
    diag = diagnostics.messages[-1].status[0]
    assert diag.name == "pft executor: ur5" and diag.hardware_id == "ur5"
    values = {kv.key: kv.value for kv in diag.values}
    assert values["mode"] in {"tracking", "done"} and values["tube_id"] == tube.id()

    # the pft keys are unused: garbage there is read by nobody (nothing is rejected)
    session.put("pft/ur5/state", b"garbage")
    session.put("pft/ur5/command", b"garbage")
    # garbage on the ROS 2 topics: a truncated JointState, another type's CDR, a command
    # missing joints; each is rejected, counted and logged, and both processes keep running
    good = joint_states.typestore.serialize_cdr(first, "sensor_msgs/msg/JointState")
    session.put(JOINT_STATES_KEY, bytes(good[: len(good) // 2]))
    session.put(JOINT_STATES_KEY, b"\x00\x01\x00\x00" + b"\x07" * 3)
    ts = joint_states.typestore
    short = ts.types["trajectory_msgs/msg/JointTrajectory"](
        header=first.header,
        joint_names=UR5_JOINTS[:2],
        points=[
            ts.types["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=np.zeros(2),
                velocities=np.zeros(2),
                accelerations=np.zeros(0),
                effort=np.zeros(0),
                time_from_start=ts.types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            )
        ],
    )
    short_cdr = ts.serialize_cdr(short, "trajectory_msgs/msg/JointTrajectory")
    session.put(TRAJECTORY_KEY, bytes(short_cdr))
    time.sleep(1.0)
    n0 = len(statuses.items)
    time.sleep(0.5)
    assert len(statuses.items) > n0  # still answering
    last = codec.decode_status(statuses.items[-1])
    assert last.extra["states_rejected"] == 2
    f = facts(session)
    assert f["commands_rejected"] == 1
    assert "lacks 4 of the robot's 6 joints: elbow_joint" in f["last_error"]
    assert system.running("sim") and system.running("executor")
    system.stop_cleanly("executor", within=2.0)
    system.stop_cleanly("sim", within=2.0)
    executor_log = system.output("executor")
    assert "/joint_states: sensor_msgs/msg/JointState:" in executor_log
    assert "not a CDR message" in executor_log
    sim_log = system.output("sim")
    assert "/joint_trajectory_controller/joint_trajectory" in sim_log
    # pft/ur5/state and pft/ur5/command garbage was never read
    assert "state payload" not in executor_log and "command payload" not in sim_log


def test_position_commands_in_lockstep_complete_the_tube(system: LoopbackSystem) -> None:
    """``--ros2-command position``: Float64MultiArray positions, the sim in lockstep."""
    robot = robot_models.load("ur5")
    kin = robot_models.Kinematics(robot)
    kin.update(robot.configuration("ready"))
    tool = np.asarray(kin.position("tool0"))
    tube = line_tube(tool + np.array([0.0, 0.0, -0.02]), np.array([0.0, -0.05, 0.0]))
    session = system.session
    hash_ = "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f"
    arrays = Ros2Listener(
        session,
        f"0/forward_position_controller/commands/std_msgs::msg::dds_::Float64MultiArray_/{hash_}",
        "std_msgs/msg/Float64MultiArray",
    )
    statuses = Samples(session, "pft/ur5/status")
    flags = ("--robot", "ur5", "--ros2", "--ros2-command", "position")
    system.start("sim", system.client("sim", *flags, "--lockstep", "--time-scale", "2"))
    system.start("executor", system.client("executor", *flags))
    system.wait_alive(["robot", "executor"], timeout=90.0, robot="ur5")
    payload = tube_to_json(tube)
    queryable = session.declare_queryable(
        "pft/ur5/tube", lambda q: q.reply("pft/ur5/tube", payload)
    )
    session.put("pft/ur5/tube", payload)
    try:

        def done() -> bool:
            return bool(statuses.items) and (
                codec.decode_status(statuses.items[-1]).status.mode == "done"
            )

        system.wait_for(done, 60.0, "the executor reports done")
    finally:
        queryable.undeclare()
    f = facts(session)
    assert f["command_source"] == "ros2" and f["commands_applied"] > 50
    assert f["commands_rejected"] == 0
    arrays.wait(50, timeout=5.0)
    assert all(len(a.data) == 6 for a in arrays.messages)
    assert arrays.messages[-1].layout.dim[0].label == "position"
    system.stop_cleanly("executor", within=2.0)
    system.stop_cleanly("sim", within=2.0)


def test_a_floating_base_sim_publishes_joint_states_and_odometry(system: LoopbackSystem) -> None:
    """ATHLETE's simulated robot: its 36 joints on joint_states, its chassis on odom, in the
    namespace and domain given; the same numbers as its pft/athlete/state."""
    robot = robot_models.load("athlete")
    session = system.session
    js_hash = JOINT_STATE_HASH
    odom_hash = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
    joint_states = Ros2Listener(
        session,
        f"7/rover/joint_states/sensor_msgs::msg::dds_::JointState_/{js_hash}",
        "sensor_msgs/msg/JointState",
    )
    odom = Ros2Listener(
        session, f"7/rover/odom/nav_msgs::msg::dds_::Odometry_/{odom_hash}", "nav_msgs/msg/Odometry"
    )
    states = Samples(session, "pft/athlete/state")
    argv = ("--ros2", "--ros-domain", "7", "--ros-namespace", "/rover")
    system.start("sim", system.client("sim", "--robot", "athlete", *argv))
    system.wait_alive(["robot"], timeout=60.0, robot="athlete")
    joint_states.wait(5, timeout=30.0)
    odom.wait(5, timeout=30.0)
    states.wait(5, timeout=30.0)
    time.sleep(0.3)  # the odometry and pft state of the newest joint states have arrived too

    def stamp_of(msg) -> float:
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    pft_states = {round(s.stamp, 9): s for s in (codec.decode_state(b) for b in states.items)}
    odoms = {round(stamp_of(o), 9): o for o in odom.messages}
    common = [
        m
        for m in joint_states.messages
        if round(stamp_of(m), 9) in odoms.keys() & pft_states.keys()
    ]
    assert len(common) >= 3
    js = common[-1]
    assert list(js.name) == list(robot.limits.names)
    od = odoms[round(stamp_of(js), 9)]
    pft_state = pft_states[round(stamp_of(js), 9)]
    np.testing.assert_allclose(js.position, pft_state.q[7:], atol=1e-12)
    p, o = od.pose.pose.position, od.pose.pose.orientation
    np.testing.assert_allclose([p.x, p.y, p.z, o.x, o.y, o.z, o.w], pft_state.q[:7], atol=1e-12)
    assert od.header.frame_id == "odom" and od.child_frame_id != ""
    live = tokens_in(session, 7)
    assert any("/NN/%/%rover/pft_sim" in t for t in live), live
    assert any(
        "/MP/%/%rover/pft_sim/%rover%odom/nav_msgs::msg::dds_::Odometry_/" in t for t in live
    ), live
    system.stop_cleanly("sim", within=2.0)


def tokens_in(session, domain: int) -> list[str]:
    return [
        str(r.ok.key_expr)
        for r in session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0)
        if r.ok is not None
    ]


def test_the_learner_latches_its_tube_as_markers_for_late_joiners(
    system: LoopbackSystem, tmp_path
) -> None:
    """``pft learner --ros2``: the tube's MarkerArray on pft/tube_markers reaches a subscriber
    that joins after it was published (transient local, as rmw_zenoh's advanced subscriber
    asks for it), and a new environment replaces it."""
    import zenoh.ext

    from learner.io.environment_file import environment_to_json, write_environment
    from learner.io.tube_file import tube_from_json
    from pft.sim import box_task

    box_task.write_set(tmp_path / "demos", 5, seed=1)
    rng = np.random.default_rng(5)
    first, second = box_task.random_environment(rng), box_task.random_environment(rng)
    write_environment(tmp_path / "env.json", first)
    session = system.session
    tubes = Samples(session, "pft/athlete/tube")
    argv = ("--demos", str(tmp_path / "demos"), "--no-progress", "--ros2")
    system.start(
        "learner", system.client("learner", *argv, "--environment", str(tmp_path / "env.json"))
    )
    system.wait_alive(["learner"], timeout=60.0)
    tube = tube_from_json(tubes.wait(1, timeout=30.0)[0], "published")
    time.sleep(0.5)

    # a late joiner, written with Zenoh's advanced subscriber and rosbags only
    store = get_typestore(Stores.ROS2_JAZZY)
    key = (
        "0/pft/tube_markers/visualization_msgs::msg::dds_::MarkerArray_/"
        "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf"
    )
    arrays: list = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        msg = store.deserialize_cdr(sample.payload.to_bytes(), "visualization_msgs/msg/MarkerArray")
        with lock:
            arrays.append(msg)

    sub = zenoh.ext.declare_advanced_subscriber(
        session,
        key,
        on_sample,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
    )
    try:
        deadline = time.monotonic() + 10.0
        while not arrays and time.monotonic() < deadline:
            time.sleep(0.05)
        assert arrays, "no markers for a late joiner"
        markers = arrays[0].markers
        mean = next(mk for mk in markers if mk.ns == "pft/tube/mean")
        assert mean.type == 4 and len(mean.points) == tube.n_steps
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in mean.points], tube.mean, atol=1e-12)
        ellipsoids = [mk for mk in markers if mk.ns == "pft/tube/ellipsoids"]
        assert len(ellipsoids) == len(range(0, tube.n_steps, 5)) + ((tube.n_steps - 1) % 5 != 0)
        names = {mk.text for mk in markers if mk.ns == "pft/environment"}
        assert names == set(tube.environment.positions)
        assert all(mk.header.frame_id == tube.frame for mk in markers[1:])

        # a new environment: a new tube, and its markers follow
        session.put("pft/athlete/environment", environment_to_json(second))
        second_tube = tube_from_json(tubes.wait(2, timeout=30.0)[1], "published")
        deadline = time.monotonic() + 10.0
        while len(arrays) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(arrays) == 2
        mean2 = next(mk for mk in arrays[1].markers if mk.ns == "pft/tube/mean")
        np.testing.assert_allclose(
            [[p.x, p.y, p.z] for p in mean2.points], second_tube.mean, atol=1e-12
        )
    finally:
        sub.undeclare()
    live = tokens(session)
    assert any(
        "/MP/%/%/pft_learner/%pft%tube_markers/visualization_msgs::msg::dds_::MarkerArray_/" in t
        and t.endswith("/:1:,1:,:,:,,")
        for t in live
    ), live
    system.stop_cleanly("learner", within=2.0)


@pytest.mark.slow
def test_athlete_tracks_its_tube_from_joint_states_and_odometry(
    system: LoopbackSystem, tmp_path
) -> None:
    """The floating base end to end: ATHLETE's executor builds its state from joint_states
    and odom (paired by stamp) and tracks the learned box-to-platform tube."""
    import faultnet as fn

    scene = fn.write_scene(tmp_path / "scene")
    rec = fn.Recorder(system.session)
    served = fn.serve_tube(system.session, scene.tube_bytes)
    try:
        system.start("sim", fn.sim_argv(system.port, scene, "--ros2"))
        system.start("executor", fn.executor_argv(system.port, "--ros2"))
        system.wait_alive(["robot", "executor"], timeout=60.0)
        _, first = rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
        _, later = rec.wait_status(
            lambda m: m.status.progress > first.status.progress + 0.05,
            timeout=60.0,
            what="the tube clock advancing",
        )
    finally:
        served.undeclare()
    assert later.extra["state_source"] == "ros2"
    assert later.extra["states_rejected"] == 0 and later.extra["states"] > 50
    assert later.status.mode in ("tracking", "recovering") and later.status.inside
    f = fn.sim_facts(system.session)
    assert f["command_source"] == "ros2" and f["commands_rejected"] == 0
    system.stop_cleanly("executor", within=2.0)
    system.stop_cleanly("sim", within=2.0)
