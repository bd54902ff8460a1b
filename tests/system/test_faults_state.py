"""State messages delayed, dropped, reordered and stalled between the robot and the executor.

Real processes on a Zenoh router in this test: the simulated ATHLETE (``pft sim``, real time,
50 Hz) runs in the Zenoh namespace ``raw``, so it reaches the executor daemon only through the
relay of ``tests/system/faultnet.py``, which for eight seconds drops 20 % of the states, delays
each by 0-30 ms (the period is 20 ms: states arrive out of order), re-sends now and then a state of
up to a second ago, and twice holds every state for 200 ms and releases them in one burst.

The executor must brake within its limits while the stream is stalled, resume when it returns,
never answer a state older than one it already answered, and never send a command outside the
joint limits (acceleration included, across the brake and the resume).
"""

import json
import time

import faultnet as fn
import numpy as np
import pytest

import robot_models
from executor.state import RobotState
from pft import codec

STALLS = (2.0, 5.0)
"""Offsets of the 200 ms stalls from the start of the faults [s]."""
FAULT_SECONDS = 8.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("state_scene"))


@pytest.fixture(scope="module")
def robot():
    return robot_models.load("athlete")


def test_lossy_jittery_stalled_state_stream(scene, robot, system, tmp_path):
    port = system.port
    report = tmp_path / "relay.json"
    relay = fn.helper(
        "relay", "--port", str(port), "--loss", "0.2", "--jitter-ms", "30", "--replay", "0.03",
        "--stall-at", ",".join(str(s) for s in STALLS), "--stall-ms", "200",
        "--duration", str(FAULT_SECONDS), "--seed", "7", "--report", str(report),
    )  # fmt: skip
    rec = fn.Recorder(system.session)
    fn.serve_tube(system.session, scene.tube_bytes)
    system.start("sim", fn.sim_argv(port, scene, config=fn.namespace_config(tmp_path)))
    system.start("relay", relay)
    system.start("executor", fn.executor_argv(port))
    system.wait_alive(["robot", "executor"], timeout=60.0)
    rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
    time.sleep(1.0)
    t0 = time.monotonic()
    system.session.put(fn.CONTROL_KEY, b"start")
    time.sleep(FAULT_SECONDS + 2.0)  # the faults, then two seconds of a clean link
    t_end = time.monotonic()
    facts = fn.sim_facts(system.session, f"{fn.RAW}/{fn.KEYS.sim}")
    assert system.stop("relay").code == 0
    assert system.running("executor") and system.running("sim")
    relayed = json.loads(report.read_text())

    # the faults happened as specified
    held = sum(s["held"] for s in relayed["stalls"])
    loss = relayed["dropped"] / (relayed["faulted"] - held)
    assert 0.12 <= loss <= 0.28, loss  # 20 % +- 4 sigma over about 400 states
    assert relayed["published_out_of_order"] >= 5 and relayed["replayed"] >= 3
    assert [s["held"] for s in relayed["stalls"]] >= [8, 8]

    statuses = [(t, m) for t, m in rec.status_messages(t0) if t < t_end]
    commands = rec.command_list(t0, t_end)
    # no command ever answers a state older than one already answered
    check = fn.check_commands(commands, robot.limits)
    assert check.stamps_backwards == 0, f"{check.stamps_backwards} commands answer older states"
    # every command within the joint limits, acceleration included
    assert check.within_limits(), check.worst
    assert facts["metrics"]["max_command_excess"] == 0.0
    assert facts["metrics"]["max_position_excess"] == 0.0

    for stall in relayed["stalls"]:
        begin = relayed["start"] + stall["offset"]
        released = stall["released"]
        # while stalled (the newest state older than 100 ms): braking, and saying why
        during = [m.status for t, m in statuses if begin + 0.15 <= t <= released]
        assert during, stall
        assert {s.mode for s in during} == {"decelerating"}, {s.mode for s in during}
        assert all((s.last_error or "").startswith("state stale: newest is ") for s in during)
        braking = rec.command_list(begin + 0.15, released)
        speeds = np.abs(np.array([c.v_target for c in braking]))
        assert np.all(speeds[1:] <= speeds[:-1] + 1e-12)
        # once the stream returns: tracking again within 0.3 s
        back = [m.status for t, m in statuses if released < t <= released + 0.3]
        assert any(s.mode in ("tracking", "recovering") for s in back), [s.mode for s in back]

    # the task went on through the faults, and the stale stamps were counted, not answered
    first = statuses[0][1].status
    last = statuses[-1][1]
    assert last.status.mode in ("tracking", "recovering")
    assert last.status.progress > first.progress + 0.05
    assert last.extra.get("states_out_of_order", 0) >= 1, last.extra
    hz = fn.rate_windows(rec.command_times(t0, t_end), t0, t_end)
    print(
        f"FIGURE state faults: {relayed['dropped']} of {relayed['faulted'] - held} states "
        f"dropped ({100 * loss:.0f} %), "
        f"{relayed['published_out_of_order']} out of order, {relayed['replayed']} replayed, "
        f"stalls held {[s['held'] for s in relayed['stalls']]}; commands per second {hz}; "
        f"largest velocity step {check.accel_ratio:.2f} x a_max dt; progress "
        f"{first.progress:.3f} -> {last.status.progress:.3f}"
    )


def test_states_from_the_past_are_ignored_and_one_from_the_future_does_not_lock_out(
    scene, robot, system
):
    """Old stamps are ignored; a stamp far ahead and a state no robot is in are rejected."""
    session = system.session
    rec = fn.Recorder(session, states=True)
    fn.serve_tube(session, scene.tube_bytes)
    system.start("sim", fn.sim_argv(system.port, scene))
    system.start("executor", fn.executor_argv(system.port))
    system.wait_alive(["robot", "executor"], timeout=60.0)
    rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
    time.sleep(1.0)
    real = rec.state_list()[-1]

    # a state from the past (a robot's clock glitch, a replay): ignored, never answered
    old = RobotState(real.stamp - 0.5, real.q, real.v)
    t_old = time.monotonic()
    for _ in range(5):
        session.put(fn.KEYS.state, codec.encode_state(old))
        time.sleep(0.01)
    time.sleep(0.5)
    answered_old = [c for c in rec.command_list(t_old) if c.stamp == old.stamp]
    assert answered_old == [], "a state from the past was answered"
    msg = rec.newest_status()
    assert msg.extra.get("states_out_of_order", 0) >= 1, msg.extra

    # one state 1000 s in the future: rejected, not adopted; the real stream goes on
    future = RobotState(real.stamp + 1000.0, real.q, real.v)
    t_future = time.monotonic()
    session.put(fn.KEYS.state, codec.encode_state(future))
    _, msg = rec.wait_status(
        lambda m: (m.extra.get("state_rejected") or "").startswith("stamp "),
        timeout=5.0,
        since=t_future,
        what="the future state rejected",
    )
    assert "s ahead of the last state's" in msg.extra["state_rejected"]
    time.sleep(1.0)
    newest_real = rec.state_list()[-1]
    back = rec.wait_status(
        lambda m: m.status.mode == "tracking" and abs(m.status.stamp - newest_real.stamp) < 0.5,
        timeout=1.0,
        since=t_future + 0.5,
        what="tracking on the real stream again",
    )
    assert back[1].status.stamp < future.stamp
    commands = rec.command_list(t_future + 0.5)
    assert commands and all(c.stamp < future.stamp for c in commands)
    assert all(c.stamp != future.stamp for c in rec.command_list(t_future))

    # states no robot can be in (a joint 3 rad past its limit, velocities of 1e300, a base
    # 1e6 m away): rejected with the reason, never answered
    newest = rec.state_list()[-1]
    q_far = np.array(newest.q)
    q_far[7 + 4] = robot.limits.q_max[4] + 3.0
    v_fast = np.array(newest.v)
    v_fast[6 + 2] = 1e300
    q_away = np.array(newest.q)
    q_away[0] = 1e6
    t_bad = time.monotonic()
    bad = [
        (RobotState(newest.stamp + 0.001, q_far, newest.v), "q[11] = "),
        (RobotState(newest.stamp + 0.002, newest.q, v_fast), "v[8] = 1e+300"),
        (RobotState(newest.stamp + 0.003, q_away, newest.v), "base position 1e+06 m"),
    ]
    for state, reason in bad:
        session.put(fn.KEYS.state, codec.encode_state(state))
        _, msg = rec.wait_status(
            lambda m, r=reason: r in (m.extra.get("state_rejected") or ""),
            timeout=5.0,
            since=t_bad,
            what=f"the state with {reason} rejected",
        )
        assert msg.extra["state_rejected"].startswith("not a physical state: ")
    time.sleep(0.5)
    answered = {c.stamp for c in rec.command_list(t_bad)}
    assert not answered & {s.stamp for s, _ in bad}
    check = fn.check_commands(rec.command_list(t_old), robot.limits)
    assert check.within_limits(), check.worst
    assert system.running("executor")
