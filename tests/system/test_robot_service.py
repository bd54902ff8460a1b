"""The simulated robot as a real process on a real Zenoh bus on loopback."""

import json
import time

import numpy as np
from processes import Samples

import robot_models
from executor.state import Command
from pft import codec
from pft.sim import disturbance


def newest(states):
    """The newest state of the simulated ATHLETE."""
    return codec.decode_state(states.items[-1], nq=43, nv=42)


def facts(session):
    for reply in session.get("pft/athlete/sim", timeout=5.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    raise AssertionError("no facts")


def test_sim_process_steps_commands_pushes_and_watchdog(system):
    robot = robot_models.load("athlete")
    sq = robot.joint_slice_q
    session = system.session
    states = Samples(session, "pft/athlete/state")
    system.start("sim", system.client("sim"))
    system.wait_alive(["robot"], timeout=30.0)
    states.wait(5, timeout=30.0)
    first = newest(states)
    q0 = np.asarray(robot.configurations["manipulate"])
    # before any command the robot holds its initial configuration
    np.testing.assert_allclose(first.q[sq], q0[sq], atol=1e-9)
    stamps = [codec.decode_state(b).stamp for b in states.items[:5]]
    np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-12)

    # a command moves limb 1's hip pitch 0.05 rad; the others stay
    target = q0[sq].copy()
    target[1] += 0.05
    deadline = time.monotonic() + 3.0
    seq = 0
    while time.monotonic() < deadline:
        stamp = newest(states).stamp
        seq += 1
        cmd = Command(stamp, target, np.zeros(36), gripper_closed=False, seq=seq, epoch=7)
        session.put("pft/athlete/command", codec.encode_command(cmd))
        time.sleep(0.02)
    now = newest(states)
    assert abs(now.q[sq][1] - target[1]) < 2e-3
    np.testing.assert_allclose(np.delete(now.q[sq], 1), np.delete(q0[sq], 1), atol=5e-3)

    # commands stop: the watchdog holds position after 0.2 s
    time.sleep(0.6)
    f = facts(session)
    assert f["schema"] == "pft.sim/1"
    assert f["watchdog_trips"] == 1 and f["holding"] is True
    assert f["commands_applied"] > 50

    # a malformed command and a malformed push are counted, never applied
    short = Command(0.0, np.zeros(3), np.zeros(3), gripper_closed=True, seq=seq + 1, epoch=7)
    session.put("pft/athlete/command", codec.encode_command(short))
    session.put("pft/athlete/disturb", b'{"schema": "pft.disturbance/1", "type": "kick"}')
    push = disturbance.ChassisPush(linear=(0.05, 0, 0), angular=(0, 0, 0), duration=0.2)
    session.put("pft/athlete/disturb", disturbance.encode(push))
    time.sleep(0.5)
    f = facts(session)
    assert f["commands_rejected"] == 1
    assert f["pushes_rejected"] == 1 and f["pushes_applied"] == 1
    assert system.running("sim")
    system.stop_cleanly("sim", within=2.0)
    log = system.output("sim")
    assert "command rejected: command payload, q_target: has 3 joints, the robot has 36" in log
    assert "applied push chassis_push" in log


def test_sim_of_another_robot_starts_at_its_robot_files_default(system):
    panda = robot_models.load("panda")
    states = Samples(system.session, "pft/panda/state")
    system.start("sim", system.client("sim", "--robot", "panda"))
    system.wait_alive(["robot"], timeout=30.0, robot="panda")
    states.wait(3, timeout=30.0)
    state = codec.decode_state(states.items[-1], nq=panda.nq, nv=panda.nv)
    np.testing.assert_allclose(state.q, panda.configuration(panda.default_configuration), atol=1e-9)
    system.stop_cleanly("sim", within=2.0)
    assert "simulated panda (ready, from " in system.output("sim")


def test_replayed_and_reordered_commands_are_not_applied(system):
    """The bar of issue 14: a replayed old command does not move the simulated robot."""
    robot = robot_models.load("athlete")
    sq = robot.joint_slice_q
    session = system.session
    states = Samples(session, "pft/athlete/state")
    system.start("sim", system.client("sim"))
    system.wait_alive(["robot"], timeout=30.0)
    states.wait(5, timeout=30.0)
    q0 = newest(states).q[sq].copy()
    away = q0.copy()
    away[1] += 0.05

    def put(stamp, target, seq, epoch=9):
        cmd = Command(stamp, target, np.zeros(36), gripper_closed=False, seq=seq, epoch=epoch)
        session.put("pft/athlete/command", codec.encode_command(cmd))

    # a numbered command answering the newest state, captured, then held at q0 for a second
    captured = newest(states).stamp
    put(captured, away, 1)
    seq = 1
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        seq += 1
        put(newest(states).stamp, q0, seq)
        time.sleep(0.02)
    before = newest(states).q[sq].copy()
    # the captured command, replayed every 0.1 s for 2 s; an unnumbered one and one answering
    # a state 1 s old (a new epoch) alongside: none is applied, the watchdog holds position
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        put(captured, away, 1)
        put(newest(states).stamp - 1.0, away, 5, epoch=10)
        put(newest(states).stamp, away, 0, epoch=0)
        time.sleep(0.1)
    after = newest(states).q[sq]
    f = facts(session)
    assert abs(after[1] - before[1]) < 1e-6, after[1] - before[1]
    np.testing.assert_allclose(after, before, atol=1e-6)
    assert f["commands_replayed"] >= 15, f
    assert f["commands_stale"] >= 15, f
    assert f["commands_rejected"] >= 15, f
    assert f["watchdog_trips"] == 1 and f["holding"] is True
    assert f["command_epoch"] == 9 and f["command_seq"] == seq
    assert f["last_refusal"].startswith(("replayed", "stale")), f["last_refusal"]
    # and a numbered command answering a recent state moves it again
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        seq += 1
        put(newest(states).stamp, away, seq)
        time.sleep(0.02)
    assert newest(states).q[sq][1] > before[1] + 0.01
    system.stop_cleanly("sim", within=2.0)
    print(
        f"FIGURE replay: {f['commands_replayed']} replayed, {f['commands_stale']} stale and "
        f"{f['commands_rejected']} unnumbered commands not applied; joint moved "
        f"{abs(after[1] - before[1]):.2e} rad while replayed; watchdog trips "
        f"{f['watchdog_trips']}"
    )
