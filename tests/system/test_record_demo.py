"""``pft record-demo`` as a real process on a real bus, takes started and stopped on its input.

The test publishes ROS 2 topics the way rmw_zenoh does (:mod:`pft.ros2.wire`): tf frames on
``/tf`` (a latched ``/tf_static`` too), the box as a ``PoseStamped``, the gripper as a
``Bool``; and, for a second run, pft's own keys (the simulated robot's state, the gripper of
its commands).
"""

import subprocess
import threading
import time

import numpy as np

from learner.io.demo_files import read_demonstration
from pft.launcher import client_args, pft_command
from pft.ros2 import wire
from pft.ros2.messages import TYPESTORE, header

T = TYPESTORE.types


def tf_message(parent, child, xyz):
    return T["tf2_msgs/msg/TFMessage"](
        transforms=[
            T["geometry_msgs/msg/TransformStamped"](
                header=header(0.0, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
        ]
    )


class Publisher(threading.Thread):
    """Publishes the tool moving along x at 0.1 m/s, the box, and the gripper, at 50 Hz."""

    def __init__(self, session):
        super().__init__(daemon=True)
        self.node = wire.Ros2Node(session, "test_teacher")
        self.tf = self.node.publisher("/tf", "tf2_msgs/msg/TFMessage")
        static = self.node.publisher(
            "/tf_static", "tf2_msgs/msg/TFMessage", wire.QoS(durability="transient_local", depth=1)
        )
        static.publish(tf_message("world", "base", (1.0, 0.0, 0.0)))
        self.box = self.node.publisher("/box_pose", "geometry_msgs/msg/PoseStamped")
        self.gripper = self.node.publisher("/gripper", "std_msgs/msg/Bool")
        self.holding = False
        self.stop = threading.Event()

    def run(self):
        t0 = time.monotonic()
        while not self.stop.is_set():
            t = time.monotonic() - t0
            self.tf.publish(tf_message("base", "tool0", (0.1 * t, 0.0, 0.3)))
            box = T["geometry_msgs/msg/PoseStamped"](
                header=header(0.0, "world"),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=1.0, y=0.5, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            self.box.publish(box)
            self.gripper.publish(T["std_msgs/msg/Bool"](data=self.holding))
            time.sleep(0.02)


def start(system, tmp_path, *args):
    log = open(tmp_path / "record_demo.log", "wb")
    proc = subprocess.Popen(
        pft_command("record-demo", *args, *client_args(system.port)),
        stdin=subprocess.PIPE,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return proc, log


def output(tmp_path):
    return (tmp_path / "record_demo.log").read_text()


def wait_for(tmp_path, text, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in output(tmp_path):
            return
        time.sleep(0.05)
    raise AssertionError(f"{text!r} not in the output:\n{output(tmp_path)}")


def test_two_takes_from_ros2_topics_started_and_stopped_on_the_input(system, tmp_path):
    publisher = Publisher(system.session)
    publisher.start()
    out = tmp_path / "demos" / "push"
    proc, log = start(
        system, tmp_path, "--tool", "tool0", "--object", "box=/box_pose",
        "--contact", "/gripper", "--rate", "10", "-o", str(out),
    )  # fmt: skip
    try:
        wait_for(tmp_path, "Enter starts a take")
        time.sleep(1.0)  # the subscriptions reach the router, the samples flow
        proc.stdin.write(b"\n")
        proc.stdin.flush()
        wait_for(tmp_path, "take_001: recording")
        time.sleep(1.0)
        publisher.holding = True
        time.sleep(1.0)
        proc.stdin.write(b"\n")
        proc.stdin.flush()
        wait_for(tmp_path, "take_001.csv:")
        proc.stdin.write(b"\n")  # a second take, ended by the end of the input
        proc.stdin.flush()
        wait_for(tmp_path, "take_002: recording")
        time.sleep(0.8)
        proc.stdin.close()
        assert proc.wait(timeout=15) == 0, output(tmp_path)
    finally:
        publisher.stop.set()
        if proc.poll() is None:
            proc.kill()
        log.close()
    text = output(tmp_path)
    assert "take_002.csv:" in text
    first = read_demonstration(out / "take_001.csv")
    assert first.label == "push" and first.objects == ["box"]
    assert 1.5 <= first.t[-1] <= 2.5
    np.testing.assert_allclose(np.diff(first.t), 0.1, atol=1e-12)
    # world->base (1, 0, 0) composed with base->tool0 (0.1 t, 0, 0.3): x grows at 0.1 m/s
    np.testing.assert_allclose(np.diff(first.effector[:, 0]), 0.01, atol=3e-3)
    np.testing.assert_allclose(first.effector[:, 1:], [[0.0, 0.3]] * first.n_samples)
    np.testing.assert_allclose(first.positions["box"], [[1.0, 0.5, 0.0]] * first.n_samples)
    assert first.contact[0] == 0 and first.contact[-1] == 1
    assert list(first.contact) == sorted(first.contact)  # released, then held
    second = read_demonstration(out / "take_002.csv")
    assert second.contact.all()  # the gripper stayed closed, carried into the take


def test_a_take_of_a_frame_never_seen_is_refused_and_the_status_is_2(system, tmp_path):
    out = tmp_path / "demos" / "push"
    proc, log = start(system, tmp_path, "--tool", "hand", "-o", str(out))
    try:
        wait_for(tmp_path, "Enter starts a take")
        proc.stdin.write(b"\n")
        proc.stdin.flush()
        wait_for(tmp_path, "take_001: recording")
        time.sleep(0.3)
        proc.stdin.close()
        assert proc.wait(timeout=15) == 2
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    assert "take_001 not written: tf frame 'hand': never seen in this take" in output(tmp_path)
    assert not out.exists()
