"""The bar of ROS 2 on the wire: ``pft demo --ros2`` runs the task over ROS 2 topics, and a
subscriber written with plain Zenoh and ``rosbags`` (nothing of pft: :mod:`demo_run`) decodes
its live ``joint_states``: the key is rmw_zenoh's ``<domain>/<topic>/<mangled type>/<RIHS01
hash>``."""

import pytest
from demo_run import WANTED

import robot_models


@pytest.mark.slow
def test_a_plain_zenoh_subscriber_decodes_the_live_joint_states_of_pft_demo_ros2(demo_run):
    names = list(robot_models.load("athlete").limits.names)
    messages = demo_run.joint_states
    assert demo_run.returncode == 0, demo_run.stdout
    assert len(messages) >= WANTED, f"{len(messages)} joint states seen"
    assert all(list(m.name) == names for m in messages)
    assert all(len(m.position) == 36 and len(m.velocity) == 36 for m in messages)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
    assert stamps == sorted(stamps)
    (key,) = demo_run.keys
    assert key.startswith("0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_")
    assert "result: SUCCESS" in demo_run.stdout
