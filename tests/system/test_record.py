"""``--record`` on a real service: the file after SIGTERM (complete) and after SIGKILL (cut)."""

import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from processes import Samples
from rosbags.rosbag2 import Reader, ReaderError

import robot_models
from pft.recording.reader import open_bag
from pft.ros2.messages import TYPESTORE


def _joint_states(path):
    """(log time, header stamp [s], names) of every /joint_states, read with rosbags."""
    out = []
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        for _, t, raw in reader.messages(connections=conns):
            msg = TYPESTORE.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
            out.append((t, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, list(msg.name)))
    return out


def test_sim_recording_closed_by_sigterm_reads_with_rosbags_and_mcap(system, tmp_path):
    path = tmp_path / "sim.mcap"
    panda = robot_models.load("panda")
    system.start("sim", system.client("sim", "--robot", "panda", "--record", str(path)))
    system.wait_alive(["robot"], timeout=30.0, robot="panda")
    time.sleep(1.5)
    system.stop_cleanly("sim", within=2.0)

    states = _joint_states(path)
    assert len(states) > 20
    assert all(names == list(panda.limits.names) for _, _, names in states)
    log_times = [t for t, _, _ in states]
    assert log_times == sorted(log_times)
    np.testing.assert_allclose(np.diff([s for _, s, _ in states]), 0.02, atol=1e-6)

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        counts = {
            summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()
        }
        assert counts["/joint_states"] == len(states)
        assert "/pft/sim" in counts
        meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(meta) == 1 and "version: 9" in meta[0].metadata["serialized_metadata"]
    bag = open_bag(path)
    assert not bag.truncated
    assert bag.custom_data["pft_robot"] == "panda" and bag.custom_data["pft_role"] == "sim"
    assert bag.custom_data["pft_dropped"] == "0"


def test_sim_recording_after_sigkill_is_readable_up_to_its_last_chunk(system, tmp_path):
    path = tmp_path / "killed.mcap"
    system.start("sim", system.client("sim", "--robot", "panda", "--record", str(path)))
    system.wait_alive(["robot"], timeout=30.0, robot="panda")
    time.sleep(3.5)  # more than three flush periods: several chunks are on disk
    system.kill("sim")

    # rosbags needs the summary at the end of the file, which a killed writer never wrote
    with pytest.raises(ReaderError), Reader(path) as reader:
        list(reader.messages())

    # the mcap library's streaming reader reads every record up to where the file stops
    streamed = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                streamed += type(record).__name__ == "Message"
        except Exception:
            pass  # the file stops inside the chunk being written (or just after the last)
    assert streamed > 0

    bag = open_bag(path)
    assert bag.truncated
    states = list(bag.on("/joint_states"))
    assert len(states) >= 40  # at least the first second's chunk (50 Hz)
    assert len(bag.messages) == streamed
    stamps = [bag.decode(m).header.stamp for m in states]
    seconds = np.array([s.sec + 1e-9 * s.nanosec for s in stamps])
    np.testing.assert_allclose(np.diff(seconds), 0.02, atol=1e-6)
    assert seconds[0] == pytest.approx(0.02, abs=1e-6)


def test_executor_recording_holds_its_inputs_and_outputs_for_any_reader(system, tmp_path):
    """Decoded with rosbags from the definitions inside the file alone (an empty type store)."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from test_multi_robot import line_tube, serve

    path = tmp_path / "executor.mcap"
    robot = robot_models.load("ur5")
    kin = robot_models.Kinematics(robot)
    kin.update(robot.configuration(robot.default_configuration))
    tool = np.asarray(kin.position(robot.tool_frame))
    commands = Samples(system.session, "pft/ur5/command")
    system.start("sim", system.client("sim", "--robot", "ur5"))
    system.start("executor", system.client("executor", "--robot", "ur5", "--record", str(path)))
    system.wait_alive(["robot", "executor"], timeout=90.0, robot="ur5")
    tube = line_tube("line", tool + np.array([0.0, 0.0, -0.03]), np.array([0.0, 0.08, 0.0]))
    queryable = serve(system.session, "ur5", tube)
    try:
        commands.wait(50, timeout=60.0)
    finally:
        queryable.undeclare()
    system.stop_cleanly("executor", within=2.0)

    seen: dict[str, list] = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for conn, _, raw in reader.messages():
            seen.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert {
        "/joint_states",
        "/joint_trajectory_controller/joint_trajectory",
        "/pft/gripper",
        "/diagnostics",
        "/pft/status",
        "/pft/tube",
        "/pft/tube_markers",
    } <= set(seen)
    names = list(robot.limits.names)
    assert all(list(m.name) == names for m in seen["/joint_states"])
    trajectories = seen["/joint_trajectory_controller/joint_trajectory"]
    assert len(trajectories) >= 50
    assert all(list(m.joint_names) == names and len(m.points) == 1 for m in trajectories)
    assert {m.status[0].hardware_id for m in seen["/diagnostics"]} == {"ur5"}
    markers = seen["/pft/tube_markers"][0].markers
    strip = [m for m in markers if m.ns == "pft/tube/mean"]
    assert len(strip) == 1 and len(strip[0].points) == tube.n_steps
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in strip[0].points], tube.mean, atol=1e-12)
    assert '"schema"' in seen["/pft/tube"][0].data


def test_learner_recording_holds_the_tube_it_put(system, tmp_path):
    from learner.io.environment_file import write_environment
    from learner.io.tube_file import tube_from_json
    from pft.sim import box_task

    box_task.write_set(tmp_path / "demos", 5, 3, "athlete")
    env = box_task.random_environment(np.random.default_rng([3, 17]), "athlete")
    write_environment(tmp_path / "env.json", env)
    path = tmp_path / "learner.mcap"
    system.start(
        "learner",
        system.client(
            "learner", "--demos", str(tmp_path / "demos"), "--environment",
            str(tmp_path / "env.json"), "--no-progress", "--record", str(path),
        ),
    )  # fmt: skip
    system.wait_alive(["learner"], timeout=90.0)
    system.stop_cleanly("learner", within=2.0)
    bag = open_bag(path)
    assert not bag.truncated and bag.custom_data["pft_role"] == "learner"
    (tube_msg,) = [bag.decode(m) for m in bag.on("/pft/tube")]
    tube = tube_from_json(tube_msg.data.encode())
    (markers,) = [bag.decode(m).markers for m in bag.on("/pft/tube_markers")]
    (strip,) = [m for m in markers if m.ns == "pft/tube/mean"]
    assert len(strip.points) == tube.n_steps
