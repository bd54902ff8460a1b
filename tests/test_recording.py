"""pft/recording: the rosbag2 layout of a recording, the recorder's queue, the reader."""

import threading

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML

import robot_models
from executor.state import Command, RobotState
from pft import codec
from pft.recording import Recorder, RecordingError, Track, layout
from pft.recording.reader import open_bag
from pft.recording.topics import open_bus_recorder
from pft.ros2 import messages
from pft.ros2.messages import TYPESTORE

String = TYPESTORE.types["std_msgs/msg/String"]


def panda_recording(path, n=30):
    robot = robot_models.load("panda")
    rec = open_bus_recorder(path, robot, "test", "panda")
    q0 = robot.configuration(robot.default_configuration)
    for k in range(n):
        rec.state(codec.encode_state(RobotState(0.02 * (k + 1), q0, np.zeros(robot.nv))))
        command = Command(0.02 * (k + 1), q0, np.zeros(robot.n_joints), gripper_closed=k > 10)
        rec.command(codec.encode_command(command))
    return robot, rec.close()


def test_a_recording_has_rosbag2s_mcap_layout(tmp_path):
    path = tmp_path / "a.mcap"
    _, summary = panda_recording(path)
    assert summary.closed and summary.messages == 90 and summary.dropped == 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        s = reader.get_summary()
        schemas = {x.name: x for x in s.schemas.values()}
        js = schemas["sensor_msgs/msg/JointState"]
        assert js.encoding == "ros2msg"
        text = js.data.decode()
        assert text.startswith("std_msgs/Header header\nstring[] name\n")
        assert "=" * 80 + "\nMSG: std_msgs/msg/Header\n" in text
        assert "=" * 80 + "\nMSG: builtin_interfaces/msg/Time\n" in text
        for channel in s.channels.values():
            assert channel.message_encoding == "cdr"
            msgtype = s.schemas[channel.schema_id].name
            assert channel.metadata["topic_type_hash"] == messages.type_hash(msgtype)
            qos = YAML(typ="safe").load(channel.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    info = YAML(typ="safe").load(meta.metadata["serialized_metadata"])
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy" and info["message_count"] == 90
    assert info["relative_file_paths"] == ["a.mcap"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {
        "/joint_states": 30,
        "/joint_trajectory_controller/joint_trajectory": 30,
        "/pft/gripper": 30,
    }
    assert info["custom_data"]["pft_robot"] == "panda"

    with Reader(path) as bag:  # rosbags: every message, decoded
        got = {c.topic: c.msgcount for c in bag.connections}
        assert got == counts
        conns = [c for c in bag.connections if c.topic == "/pft/gripper"]
        held = [TYPESTORE.deserialize_cdr(raw, c.msgtype).data for c, _, raw in bag.messages(conns)]
        assert held == [k > 10 for k in range(30)]


def test_the_definitions_in_the_file_alone_decode_it_and_hash_as_jazzy(tmp_path):
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = tmp_path / "b.mcap"
    robot, _ = panda_recording(path, n=5)
    empty = get_typestore(Stores.EMPTY)
    with AnyReader([Path(path)], default_typestore=empty) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                assert list(msg.name) == list(robot.limits.names)
        for msgtype in ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory"):
            assert reader.typestore.hash_rihs01(msgtype) == messages.type_hash(msgtype)


def test_a_full_queue_drops_and_counts_never_blocks(tmp_path):
    gate = threading.Event()
    entered = threading.Event()

    def slow(payload):
        entered.set()
        gate.wait(10)
        return String(data=payload)

    track = Track("/slow", "std_msgs/msg/String", slow)
    rec = Recorder(tmp_path / "c.mcap", queue_size=4)
    rec.put(track, "first")
    assert entered.wait(5)  # the writer thread is stuck in the first conversion
    accepted = [rec.put(track, f"m{k}") for k in range(10)]
    assert accepted == [True] * 4 + [False] * 6
    assert rec.dropped == 6
    gate.set()
    summary = rec.close()
    assert summary.messages == 5 and summary.dropped == 6 and summary.closed
    bag = open_bag(tmp_path / "c.mcap")
    assert [bag.decode(m).data for m in bag.messages] == ["first", "m0", "m1", "m2", "m3"]
    assert bag.custom_data["pft_dropped"] == "6"
    assert not rec.put(track, "after close")


def test_a_payload_that_does_not_convert_is_counted_and_skipped(tmp_path):
    robot = robot_models.load("panda")
    rec = open_bus_recorder(tmp_path / "d.mcap", robot, "test")
    rec.state(b"not a state")
    rec.state(codec.encode_state(RobotState(0.5, robot.configuration("ready"), np.zeros(7))))
    summary = rec.close()
    assert summary.failed == 1 and summary.counts["/joint_states"] == 1
    assert open_bag(tmp_path / "d.mcap").custom_data["pft_failed"] == "1"


def test_log_times_never_go_backwards_across_threads(tmp_path):
    track = Track("/t", "std_msgs/msg/String", lambda p: String(data=p))
    rec = Recorder(tmp_path / "e.mcap")

    def feed(k):
        for i in range(200):
            rec.put(track, f"{k}-{i}")

    threads = [threading.Thread(target=feed, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rec.put(track, "late", log_time_ns=1)  # a time from the past is raised to the last one
    rec.close()
    with open(tmp_path / "e.mcap", "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert len(times) == 801 and times == sorted(times)


def test_yaml_of_the_layout_reads_back_as_written():
    value = {"a": [{"b": 1, "c": "x: y"}, {"d": []}], "e": {}, "f": None, "g": True, "h": 0.5}
    assert YAML(typ="safe").load(layout.to_yaml(value)) == value


def test_reader_errors_name_the_file(tmp_path):
    with pytest.raises(RecordingError, match=r"nope\.mcap: no such file or folder"):
        open_bag(tmp_path / "nope.mcap")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello, not an mcap file")
    with pytest.raises(RecordingError, match=r"bad\.mcap: not an MCAP file"):
        open_bag(bad)
    other = tmp_path / "x.txt"
    other.write_text("x")
    with pytest.raises(RecordingError, match=r"x\.txt: not a recording"):
        open_bag(other)


def CUTS(sizes):
    """Cut points: a chunk's end, inside the next chunk's record, inside its message index
    (the chunk is whole), at the next chunk's end, inside the summary."""
    inside = sizes[0] + 40
    index = sizes[1] - 5
    return ((sizes[0], 10), (inside, 10), (index, 20), (sizes[1], 20), (sizes[2] + 3, 30))


def test_a_file_cut_anywhere_reads_up_to_its_last_complete_chunk(tmp_path):
    from pft.recording.writer import McapWriter

    path = tmp_path / "f.mcap"
    w = McapWriter(path)
    w.add_topic("/s", "std_msgs/msg/String")
    sizes = []
    for k in range(30):
        w.write_message("/s", String(data=f"m{k}"), 1000 + k)
        if k % 10 == 9:
            w.flush()  # a chunk of ten messages
            sizes.append(path.stat().st_size)
    w.close()
    data = path.read_bytes()
    for cut, expected in CUTS(sizes):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        bag = open_bag(part)
        assert bag.truncated
        assert [bag.decode(m).data for m in bag.messages] == [f"m{k}" for k in range(expected)]
    assert not open_bag(path).truncated


def test_bag_require_names_the_topic_and_what_is_there(tmp_path):
    path = tmp_path / "g.mcap"
    panda_recording(path, n=2)
    bag = open_bag(path)
    with pytest.raises(RecordingError, match=r"g\.mcap: /tf: no such topic in the bag \(it has: "):
        bag.require("/tf")
    with pytest.raises(
        RecordingError,
        match=r"/pft/gripper: holds std_msgs/msg/Bool, expected geometry_msgs/msg/PoseStamped",
    ):
        bag.require("/pft/gripper", "geometry_msgs/msg/PoseStamped")
