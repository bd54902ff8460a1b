"""One ``pft demo --ros2`` run that several system tests read (``conftest.py``'s ``demo_run``).

The demo is the longest thing the suite runs; the tests of the task (``test_demo.py``), of
ROS 2 on the wire (``test_ros2_demo.py``) and of the recording (``test_record_run.py``) each
check their part of the same run instead of running it three times.

While the demo runs, a subscriber written here with plain Zenoh and ``rosbags`` (nothing of
pft) takes its live ``joint_states``: the key is rmw_zenoh's
``<domain>/<topic>/<mangled type>/<RIHS01 hash>``.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from rosbags.typesys import Stores, get_typestore

JOINT_STATES = "0/joint_states/sensor_msgs::msg::dds_::JointState_/*"
"""rmw_zenoh's key of ``/joint_states`` in domain 0, any type hash."""

WANTED = 50
"""Joint states the subscriber takes before it lets go."""


@dataclass
class DemoRun:
    """What one demo run left.

    Attributes:
        out: its output folder (report, figures, tube, ``run.mcap``).
        returncode: the demo's exit status.
        stdout: everything it printed (stderr included).
        wall: its wall time [s].
        joint_states: the ``sensor_msgs/msg/JointState`` messages the plain subscriber decoded.
        keys: the key expressions they came on.
    """

    out: Path
    returncode: int
    stdout: str
    wall: float
    joint_states: list[Any] = field(default_factory=list)
    keys: set[str] = field(default_factory=set)


def run_demo(out: Path, timeout: float = 170.0) -> DemoRun:
    """Run ``pft demo --ros2 --out OUT`` (recording into ``OUT/run.mcap``) to its end.

    Raises:
        AssertionError: the demo never said where its bus is.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    argv = ["demo", "--ros2", "--out", str(out), "--no-progress", "--timeout", str(timeout)]
    t0 = time.monotonic()
    demo = subprocess.Popen(
        [sys.executable, "-m", "pft", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    run = DemoRun(out, -1, "", 0.0)
    lines: list[str] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        msg = store.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
        with lock:
            run.joint_states.append(msg)
            run.keys.add(str(sample.key_expr))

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
            subscriber = session.declare_subscriber(JOINT_STATES, on_sample)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and demo.poll() is None:
                with lock:
                    if len(run.joint_states) >= WANTED:
                        break
                time.sleep(0.05)
            subscriber.undeclare()
        lines.extend(demo.stdout)
        run.returncode = demo.wait(timeout=timeout + 30.0)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    run.wall = time.monotonic() - t0
    run.stdout = "".join(lines)
    return run
