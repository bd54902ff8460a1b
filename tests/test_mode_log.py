"""The executor daemon logs every change of mode at INFO with its reason (a real UR5 and MPC)."""

import logging
from typing import Any

import numpy as np
import pytest

import robot_models
from executor.config import ExecutorConfig
from executor.state import Status
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import codec
from pft.services.executor import DaemonCore, DaemonSettings, mode_change_reason
from pft.sim.disturbance import JointImpulse
from pft.sim.plant import Plant


def short_tube(start: np.ndarray, n: int = 20) -> Tube:
    """A 2 s tube from ``start`` [m], 5 cm along y, 2 cm wide (standard deviation)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    mean = start[None, :] + s * np.array([0.0, 0.05, 0.0])
    return Tube(
        label="short",
        dt=0.1,
        frame="world",
        mean=mean,
        covariance=np.repeat((4e-4 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


def mode_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [
        r.getMessage()
        for r in caplog.records
        if r.name == "pft.executor" and r.levelno == logging.INFO and " -> " in r.getMessage()
    ]


def test_mode_changes_of_a_run_are_logged_with_their_reasons(
    caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("pft.services.executor.MODE_LOG_INTERVAL", 0.0)
    robot = robot_models.load("ur5")
    q0 = robot.configuration("ready")
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    tube = short_tube(np.asarray(kin.position(robot.tool_frame)))
    # no deadline: a loaded machine's late ticks would brake and change the run
    core = DaemonCore(
        robot, DaemonSettings(robot="ur5"), exec_config=ExecutorConfig(deadline_ms=1e6)
    )
    caplog.set_level(logging.INFO, logger="pft.executor")
    core.idle_status(0.0)
    assert core.offer_tube(tube_to_json(tube), "test")
    plant = Plant(robot, q0)
    modes = []
    pushed = False
    for _ in range(400):
        state = codec.decode_state(codec.encode_state(plant.state))
        _, status = core.control(state, 0.0)
        mode = codec.decode_status(status).status.mode
        modes.append(mode)
        if mode == "done":
            break
        assert core.last_command is not None
        plant.step(core.last_command, 0.02)
        if mode == "tracking" and not pushed and len(modes) > 20:
            names = robot.limits.names
            plant.apply(JointImpulse(joints=(names[1], names[2]), delta_v=(2.0, 2.0)))
            pushed = True
    assert modes[-1] == "done", modes
    assert "recovering" in modes
    lines = mode_lines(caplog)
    changes = [a for a, b in zip(["start", *modes], modes, strict=False) if a != b]
    # every change of the run is one line, in order, naming the robot and the tube
    assert len(lines) == 1 + len(changes), lines  # + the idle status before the tube
    assert lines[0] == "robot ur5: start -> idle: waiting for a tube"
    done = f"robot ur5: tracking -> done: the clock reached the end of tube {tube.id()}"
    assert lines[-1].startswith(done)
    recovering = next(x for x in lines if "-> recovering" in x)
    assert f"the tool left tube {tube.id()}; its clock waits until it is back" in recovering
    assert "distance" in recovering and "progress" in recovering


def test_a_flickering_mode_is_logged_at_most_once_per_interval(
    caplog: pytest.LogCaptureFixture,
) -> None:
    robot = robot_models.load("ur5")
    core = DaemonCore(robot, DaemonSettings(robot="ur5"))
    caplog.set_level(logging.INFO, logger="pft.executor")
    status = Status(
        stamp=0.0, mode="tracking", tube_id="t1", progress=0.5, step=3.0, mahalanobis=2.7,
        inside=True, slack=0.0, solve_time_ms=1.0, iterations=5, last_error=None,
        gripper_closed=False,
    )  # fmt: skip
    out = Status(**{**status.__dict__, "mode": "recovering", "mahalanobis": 2.9, "inside": False})
    for k in range(50):
        core._log_mode(status if k % 2 == 0 else out)
    lines = mode_lines(caplog)
    assert lines == [
        "robot ur5: start -> tracking: the tool is inside tube t1 and its clock runs "
        "(distance 2.70, progress 50 %)"
    ]


def test_reasons_name_the_cause() -> None:
    base: dict[str, Any] = dict(
        stamp=0.0, tube_id="abc", progress=0.25, step=1.0, mahalanobis=1.5, inside=True,
        slack=0.0, solve_time_ms=1.0, iterations=5, gripper_closed=False,
    )  # fmt: skip
    stale = Status(mode="decelerating", last_error="state stale: 250 ms old", **base)
    assert mode_change_reason(stale) == "state stale: 250 ms old"
    far = Status(mode="unreachable", last_error="the tube's mean is 3.1 m away", **base)
    assert mode_change_reason(far) == "the tube's mean is 3.1 m away"
    braking = Status(mode="decelerating", last_error=None, **base)
    assert mode_change_reason(braking) == "braking within the joint limits"
    tracking = Status(mode="tracking", last_error="grasp waits", **base)
    assert mode_change_reason(tracking) == (
        "the tool is inside tube abc and its clock runs (distance 1.50, progress 25 %); "
        "last error: grasp waits"
    )
