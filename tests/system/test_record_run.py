"""``pft demo``'s recording read by third-party readers, drawn again by ``pft replay``, turned
into a demonstration by ``pft import-bag``; and a demo stopped by SIGTERM closes its recording."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

import robot_models
from pft.recording.reader import open_bag
from pft.ros2.messages import TYPESTORE


@pytest.fixture(scope="module")
def demo(demo_run):
    """The shared ``pft demo --ros2`` run (:mod:`demo_run`): its folder and what it printed."""
    # 1: the task did not finish in time (a loaded machine); the recording is what is tested
    assert demo_run.returncode in (0, 1), demo_run.stdout
    return demo_run.out, demo_run.stdout


@pytest.mark.slow
def test_rosbags_and_mcap_decode_the_demos_recording(demo):
    out, stdout = demo
    path = out / "run.mcap"
    assert f"recording: {path}" in stdout
    athlete = robot_models.load("athlete")
    seen: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t, msg))
    states = seen["/joint_states"]
    assert len(states) > 1000
    assert all(list(m.name) == list(athlete.limits.names) for _, m in states)
    log_times = [t for t, _ in states]
    assert log_times == sorted(log_times)
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in states])
    assert np.all(np.diff(stamps) > 0)
    assert len(seen["/odom"]) == len(states)  # ATHLETE's floating base
    markers = seen["/pft/tube_markers"][-1][1].markers
    spaces = [m.ns for m in markers]
    assert markers[0].action == 3  # DELETEALL, then the tube
    assert spaces.count("pft/tube/mean") == 1 and spaces.count("pft/tube/ellipsoids") > 5
    assert {m.text for m in markers if m.ns == "pft/environment"} == {"box", "platform"}
    (report,) = [json.loads(m.data) for _, m in seen["/pft/report"]]
    assert report["schema"] == "pft.demo/1"
    assert len(seen["/pft/disturb"]) == report["push"]["slices"]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()
    }
    assert counts["/joint_states"] == len(states)
    assert counts["/joint_trajectory_controller/joint_trajectory"] > 1000
    assert counts["/diagnostics"] == counts["/pft/status"]
    saved = json.loads((out / "report.json").read_text())
    assert saved["recording"]["closed"] is True and saved["recording"]["dropped"] == 0


@pytest.mark.slow
def test_replay_draws_the_figures_and_prints_the_demos_summary(demo, tmp_path):
    out, stdout = demo
    figures = tmp_path / "figures"
    done = subprocess.run(
        [sys.executable, "-m", "pft", "replay", str(out / "run.mcap"), "--out", str(figures)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    summary = [
        line
        for line in stdout.splitlines()
        if not line.startswith(("report", "record", "demo: bus on"))
    ]
    assert done.stdout.splitlines()[: len(summary)] == summary
    for name in ("tube_path.png", "mahalanobis.png", "joints.png"):
        assert (figures / name).stat().st_size > 10_000


@pytest.mark.slow
def test_import_bag_makes_a_demonstration_of_the_demos_tool(demo, tmp_path):
    from learner.io.demo_files import read_demonstration

    out, _ = demo
    target = tmp_path / "demos" / "box"
    done = subprocess.run(
        [sys.executable, "-m", "pft", "import-bag", str(out / "run.mcap"), "-o", str(target),
         "--robot", "athlete", "--tool", "limb1_tool", "--contact", "pft"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    demo_ = read_demonstration(target / "run.csv")
    assert demo_.contact.max() == 1 and demo_.contact[0] == 0  # the box was grasped
    assert demo_.t[-1] > 10.0


@pytest.mark.slow
def test_a_demo_stopped_by_sigterm_closes_its_recording(tmp_path):
    out = tmp_path / "demo_out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pft", "demo", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 90
        path = out / "run.mcap"
        while time.monotonic() < deadline:  # until the robot's states are being recorded
            if path.exists() and path.stat().st_size > 200_000:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 130, proc.stdout.read().decode() if proc.stdout else ""
    bag = open_bag(path)
    assert not bag.truncated
    with Reader(path) as reader:
        assert {c.topic for c in reader.connections} >= {"/joint_states", "/pft/status"}
        assert reader.message_count == len(bag.messages) > 100
