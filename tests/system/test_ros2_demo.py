"""The bar of ROS 2 on the wire: ``pft demo --ros2`` runs the task over ROS 2 topics, and a
subscriber written here with plain Zenoh and ``rosbags`` (nothing of pft) decodes its live
``joint_states``: the key is rmw_zenoh's ``<domain>/<topic>/<mangled type>/<RIHS01 hash>``."""

import subprocess
import sys
import threading
import time

import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

import robot_models

JOINT_STATES = "0/joint_states/sensor_msgs::msg::dds_::JointState_/*"


@pytest.mark.slow
def test_a_plain_zenoh_subscriber_decodes_the_live_joint_states_of_pft_demo_ros2(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    names = list(robot_models.load("athlete").limits.names)
    argv = ["demo", "--ros2", "--out", str(tmp_path / "out"), "--no-progress", "--no-record"]
    demo = subprocess.Popen(
        [sys.executable, "-m", "pft", *argv, "--timeout", "170"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    messages: list = []
    keys: set[str] = set()
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        msg = store.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
        with lock:
            messages.append(msg)
            keys.add(str(sample.key_expr))

    try:
        assert demo.stdout is not None
        endpoint = None
        for line in demo.stdout:
            lines.append(line)
            if line.startswith("demo: bus on "):
                endpoint = line.split()[3]
                break
        assert endpoint is not None, "".join(lines)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        with zenoh.open(conf) as session:
            session.declare_subscriber(JOINT_STATES, on_sample)
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline:
                with lock:
                    if len(messages) >= 50:
                        break
                time.sleep(0.05)
        lines.extend(demo.stdout)
        assert demo.wait(timeout=200) == 0, "".join(lines)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    with lock:
        assert len(messages) >= 50, f"{len(messages)} joint states seen"
        assert all(list(m.name) == names for m in messages)
        assert all(len(m.position) == 36 and len(m.velocity) == 36 for m in messages)
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
        assert stamps == sorted(stamps)
        (key,) = keys
    assert key.startswith("0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_")
    assert "result: SUCCESS" in "".join(lines)
