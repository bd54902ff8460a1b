"""Two robots of one model on one bus: two robot files naming the same URDF under two names,
each with its own ``pft sim`` and ``pft executor`` process, all clients of this test's router.

The keys are the robot files' names (``pft/arm_a/...``, ``pft/arm_b/...``), so nothing crosses:
a tube for one reaches only that one's executor, only that one's simulated robot is commanded
and moves, states, statuses and facts come keyed by name.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from processes import Samples

import robot_models
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import bus, codec
from pft.launcher import LoopbackSystem

NAMES = ("arm_a", "arm_b")
ROBOT_FILE = """\
name = "{name}"
description = "a UR5 under the name {name}"
urdf = "erd:ur_description/urdf/ur5_robot.urdf"
base = "fixed"
tool_frame = "tool0"
default_configuration = "ready"
[configurations.ready]
shoulder_lift_joint = -1.5708
elbow_joint = 1.5708
wrist_1_joint = -1.5708
wrist_2_joint = -1.5708
"""


def line_tube(label: str, start: np.ndarray, path: np.ndarray, n: int = 40) -> Tube:
    """A straight tube from ``start`` along ``path`` [m], 4 s long, sigma 2 cm."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return Tube(
        label=label,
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


def facts(session, name: str) -> dict:
    for reply in session.get(f"pft/{name}/sim", timeout=5.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    raise AssertionError(f"no facts on pft/{name}/sim")


def serve(session, name: str, tube: Tube):
    """Answer ``get`` on ``pft/<name>/tube`` with ``tube`` (as the learner's queryable does)."""
    payload = tube_to_json(tube)
    key = f"pft/{name}/tube"

    def reply(query) -> None:
        query.reply(key, payload)

    queryable = session.declare_queryable(key, reply)
    session.put(key, payload)
    return queryable


def statuses(samples: Samples) -> list:
    return [codec.decode_status(raw) for raw in list(samples.items)]


def test_two_robots_of_one_model_run_side_by_side_without_crosstalk(
    system: LoopbackSystem, tmp_path: Path
) -> None:
    files = {}
    for name in NAMES:
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_text(ROBOT_FILE.format(name=name), encoding="utf-8")
    robot = robot_models.load(str(files["arm_a"]))
    q_ready = robot.configuration("ready")
    kin = robot_models.Kinematics(robot)
    kin.update(q_ready)
    tool = np.asarray(kin.position("tool0"))

    session = system.session
    watched = {
        (name, topic): Samples(session, f"pft/{name}/{topic}")
        for name in NAMES
        for topic in ("state", "command", "status")
    }
    seen: set[str] = set()  # every key a sample was put on, from start to end
    every_key = session.declare_subscriber("pft/**", lambda sample: seen.add(str(sample.key_expr)))
    for name in NAMES:
        system.start(f"sim_{name}", system.client("sim", "--robot", str(files[name])))
        system.start(f"executor_{name}", system.client("executor", "--robot", str(files[name])))
    for name in NAMES:
        system.wait_alive(["robot", "executor"], timeout=90.0, robot=name)
        watched[(name, "state")].wait(5, timeout=30.0)
        watched[(name, "status")].wait(1, timeout=30.0)
    assert bus.alive_roles(session, "ur5", timeout=0.5) == set()  # the model's name is no key
    for name in NAMES:
        assert f"executor for {name} (from {files[name]}) on pft/{name}/*" in system.output(
            f"executor_{name}"
        )

    # a tube for arm_a only: its executor follows it, arm_b's waits and commands nothing
    tube_a = line_tube("a", tool + np.array([0.0, 0.0, -0.03]), np.array([0.0, 0.08, 0.0]))
    served = [serve(session, "arm_a", tube_a)]
    try:
        watched[("arm_a", "command")].wait(50, timeout=60.0)
        a = facts(session, "arm_a")
        b = facts(session, "arm_b")
        assert a["robot"] == "arm_a" and b["robot"] == "arm_b"
        assert a["commands_applied"] > 0 and a["holding"] is False
        assert b["commands_applied"] == 0 and b["holding"] is True
        assert watched[("arm_b", "command")].items == []
        last_b = statuses(watched[("arm_b", "status")])[-1].status
        assert last_b.mode == "idle" and last_b.tube_id == ""
        assert last_b.last_error == "waiting for a tube"
        assert {m.status.tube_id for m in statuses(watched[("arm_a", "status")])} >= {tube_a.id()}

        # arm_b's simulated robot did not move; arm_a's tool went to its tube
        state_b = codec.decode_state(watched[("arm_b", "state")].items[-1])
        np.testing.assert_allclose(state_b.q, q_ready, atol=1e-9)

        def arm_a_at_tube() -> bool:
            state = codec.decode_state(watched[("arm_a", "state")].items[-1])
            kin.update(state.q)
            return float(np.linalg.norm(kin.position("tool0") - tube_a.mean[0])) < 0.02

        system.wait_for(arm_a_at_tube, 30.0, "arm_a's tool at its tube's start")

        # another tube for arm_b: each executor keeps its own
        tube_b = line_tube("b", tool + np.array([0.0, 0.0, 0.03]), np.array([0.0, -0.08, 0.0]))
        assert tube_b.id() != tube_a.id()
        served.append(serve(session, "arm_b", tube_b))
        watched[("arm_b", "command")].wait(50, timeout=60.0)
        time.sleep(0.5)
        for name, tube in (("arm_a", tube_a), ("arm_b", tube_b)):
            recent = statuses(watched[(name, "status")])[-10:]
            assert {m.status.tube_id for m in recent} == {tube.id()}, name
            assert all(m.extra["tubes_rejected"] == 0 for m in recent), name
        assert facts(session, "arm_b")["commands_applied"] > 0
    finally:
        for queryable in served:
            queryable.undeclare()

    # every key on the bus was one of the two names'
    every_key.undeclare()
    assert {f"pft/{n}/{t}" for n in NAMES for t in ("state", "command", "status", "sim")} <= seen
    assert all(k.split("/")[1] in NAMES for k in seen), seen
    for name in NAMES:
        system.stop_cleanly(f"executor_{name}", within=2.0)
        system.stop_cleanly(f"sim_{name}", within=2.0)


@pytest.mark.slow
def test_the_demo_of_a_robot_file_runs_under_its_name(tmp_path: Path) -> None:
    """``pft demo --robot FILE`` with a relative path: every process keyed by the file's name."""
    (tmp_path / "cell").mkdir()
    (tmp_path / "cell" / "left.toml").write_text(ROBOT_FILE.format(name="left_ur5"), "utf-8")
    out = tmp_path / "demo_out"
    argv = ["demo", "--robot", "cell/left.toml", "--out", str(out), "--no-progress"]
    done = subprocess.run(
        [sys.executable, "-m", "pft", *argv],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["success"] is True and all(report["checks"].values()), report["checks"]
    assert report["box_state"] == "platform"
    executor = (out / "logs" / "executor.log").read_text()
    assert f"executor for left_ur5 (from {tmp_path / 'cell' / 'left.toml'}) on pft/left_ur5/*" in (
        executor
    )
    assert "publishing pft/left_ur5/state" in (out / "logs" / "robot.log").read_text()
