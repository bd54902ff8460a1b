"""pft replay of a recording without a demo's report: figures, a rebuilt summary, --publish."""

import threading

import numpy as np
import pytest

import robot_models
from executor.state import Command, RobotState, Status
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import bus, codec
from pft.cli import main
from pft.recording.topics import open_bus_recorder
from pft.sim import disturbance


def line_tube(start, n=40):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return Tube(
        label="line",
        dt=0.1,
        frame="world",
        mean=start[None, :] + s * np.array([0.0, 0.08, 0.0])[None, :],
        covariance=np.repeat((0.02**2 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={"box": np.array([0.4, 0.0, 0.2])}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


def record_run(path, steps=100):
    """A fake executor run of the UR5: states, commands, statuses, a tube, one push."""
    robot = robot_models.load("ur5")
    q0 = robot.configuration(robot.default_configuration)
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    tube = line_tube(np.asarray(kin.position(robot.tool_frame)))
    rec = open_bus_recorder(path, robot, "executor", "ur5")
    rec.tube(tube_to_json(tube))
    for k in range(steps):
        t = 0.02 * (k + 1)
        q = q0.copy()
        q[0] += 0.1 * np.sin(t)
        rec.state(codec.encode_state(RobotState(t, q, np.zeros(robot.nv))))
        rec.command(codec.encode_command(Command(t, q, np.zeros(6), gripper_closed=False)))
        pushed = 40 <= k < 45
        status = Status(
            stamp=t,
            mode="done" if k == steps - 1 else "tracking",
            tube_id=tube.id(),
            progress=k / steps,
            step=float(k),
            mahalanobis=4.0 if pushed else 0.5,
            inside=not pushed,
            slack=0.0,
            solve_time_ms=1.0,
            iterations=5,
            last_error=None,
            gripper_closed=False,
        )
        rec.status(codec.encode_status(status))
        if k == 40:
            push = disturbance.JointImpulse(joints=("shoulder_pan_joint",), delta_v=(0.5,))
            rec.disturb(disturbance.encode(push))
    rec.close()
    return robot


def test_replay_of_an_executor_recording_rebuilds_the_summary(tmp_path, capsys):
    path = tmp_path / "executor.mcap"
    record_run(path)
    assert main(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    figures = tmp_path / "executor_replay"
    for name in ("tube_path.png", "mahalanobis.png", "joints.png"):
        assert (figures / name).stat().st_size > 10_000
    assert "result: " in out and "final mode done" in out
    # the push: the status stamp when it was recorded; out of the tube 5 ticks (0.10 s)
    assert (
        "push: 1 slices from t=0.82 s to 0.82 s, peak distance 4.00; back inside after 0.10 s"
        in out
    )
    assert f"figures: {figures}/" in out


def test_replay_of_a_recording_without_its_robot_is_one_line(tmp_path, capsys):
    from pft.recording.recorder import Recorder

    path = tmp_path / "anon.mcap"
    Recorder(path).close()
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert (
        err == f"pft replay: error: {path}: names no robot (custom_data pft_robot); give --robot\n"
    )
    assert main(["replay", str(path), "--robot", "ur5"]) == 2
    assert "holds neither /joint_states nor /pft/status (it has: none)" in capsys.readouterr().err


def test_publish_puts_the_recorded_states_back_on_the_bus(tmp_path, capsys):
    path = tmp_path / "executor.mcap"
    record_run(path, steps=30)
    port = bus.free_tcp_port()
    received = []
    done = threading.Event()

    def on(sample):
        received.append(codec.decode_state(sample.payload.to_bytes()).stamp)
        if len(received) == 30:
            done.set()

    with bus.open_session(bus.loopback(port, mode="router", listen=True)) as session:
        sub = session.declare_subscriber("pft/ur5/state", on)
        args = ["replay", str(path), "--publish", "--speed", "5", "--mode", "client",
                "--connect", f"tcp/127.0.0.1:{port}", "--no-multicast"]  # fmt: skip
        assert main(args) == 0
        done.wait(5.0)
        sub.undeclare()
    assert "published 30 of 30 states on pft/ur5/state" in capsys.readouterr().out
    assert received == pytest.approx([0.02 * (k + 1) for k in range(30)])
