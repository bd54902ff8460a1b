"""Garbage on every key the executor daemon subscribes to, with real processes.

The simulated ATHLETE (real time, 50 Hz) and the executor daemon run on a Zenoh router in this
test, the executor following the tube. The daemon subscribes to ``pft/<robot>/state``,
``pft/<robot>/tube`` and the learner's liveliness token ``pft/alive/<robot>/learner``.

1. Each kind of malformed state and tube (``tests/system/faultnet.py``: truncated, oversized, wrong
   magic, version, sizes or types, NaN and infinities, non-SPD covariances, a 2-D tube, JSON
   nested 100,000 deep, ...) put once: each is counted (``extra.states_rejected``,
   ``extra.tubes_rejected``), its reason is on the status (``extra.state_rejected``,
   ``extra.tube_rejected``: the last rejection's reason, which a late tick's error on
   ``last_error`` cannot hide), and the executor goes on with its tube.
2. All of them at 1,000 per second for five seconds, on the state and the tube keys, while the
   learner's liveliness token flaps 25 times a second: the control loop keeps its rate (at
   least 45 commands in every second, 99 % of the states answered within a period, none more
   than 150 ms apart, no braking for want of a state: garbage must not displace the robot's
   states), never sends a command outside the limits, and keeps its tube. Its log holds a few
   lines per key, not one per payload (:class:`pft.bus.RejectionLog`).
"""

import json
import time

import faultnet as fn
import numpy as np
import pytest

import robot_models

RATE = 1000.0
SECONDS = 5.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("garbage_scene"))


def _start(system, rec, scene, *extra):
    fn.serve_tube(system.session, scene.tube_bytes)
    system.start("sim", fn.sim_argv(system.port, scene))
    for name, argv in extra:
        system.start(name, argv)
    system.start("executor", fn.executor_argv(system.port))
    system.wait_alive(["robot", "executor"], timeout=60.0)
    return rec.wait_status(fn.tracking, timeout=60.0, what="tracking")


def _rejected_one_by_one(system, rec, topic, garbage):
    """Put each payload of ``garbage`` on ``topic``: each one counted once, with its reason.

    Returns the status that counted each.
    """
    counted = []
    for g in garbage:
        n = rec.newest_status().extra[f"{topic}s_rejected"]
        t = time.monotonic()
        system.session.put(fn.KEYS.topic(topic), g.payload)
        _, msg = rec.wait_status(
            lambda m, n=n: m.extra[f"{topic}s_rejected"] > n,
            timeout=5.0,
            since=t,
            what=f"the {topic} '{g.name}' rejected",
        )
        assert msg.extra[f"{topic}s_rejected"] == n + 1, g.name
        # the reason: kept in extra.state_rejected and extra.tube_rejected
        reason = msg.extra.get(f"{topic}_rejected", "")
        assert g.reason in reason, (g.name, msg.extra, msg.status.last_error)
        counted.append(msg)
    return counted


def test_every_kind_of_garbage_is_rejected_with_its_reason(scene, system):
    robot = robot_models.load("athlete")
    rng = np.random.default_rng(3)
    rec = fn.Recorder(system.session)
    t0, first = _start(system, rec, scene)
    tube_id = first.status.tube_id
    _rejected_one_by_one(system, rec, "state", fn.garbage_states(rng))
    tubes = _rejected_one_by_one(system, rec, "tube", fn.garbage_tubes(scene.tube_bytes, rng))
    assert [m.status.tube_id for m in tubes] == [tube_id] * len(tubes)
    t_end = time.monotonic()
    assert system.running("executor")
    last = rec.newest_status()
    system.stop_cleanly("executor", within=2.0)
    assert last.status.mode in ("tracking", "recovering") and last.status.tube_id == tube_id
    check = fn.check_commands(rec.command_list(t0, t_end), robot.limits)
    assert check.within_limits(), check.worst


def test_garbage_at_high_rate_keeps_the_control_loop_running_within_limits(scene, system, tmp_path):
    robot = robot_models.load("athlete")
    (tmp_path / "tube.json").write_bytes(scene.tube_bytes)
    report = tmp_path / "garbage.json"
    garbage = fn.helper(
        "garbage", "--port", str(system.port), "--keys", "state,tube,alive", "--rate", str(RATE),
        "--seconds", str(SECONDS), "--valid-tube", str(tmp_path / "tube.json"),
        "--report", str(report),
    )  # fmt: skip
    rec = fn.Recorder(system.session)
    _, first = _start(system, rec, scene, ("garbage", garbage))
    system.wait_alive(["operator"], timeout=30.0)
    time.sleep(1.0)
    t0 = time.monotonic()
    before = rec.newest_status()
    system.session.put(fn.CONTROL_KEY, b"start")
    assert system.wait_exit("garbage", timeout=SECONDS + 30.0) == 0
    t1 = time.monotonic()
    time.sleep(1.0)
    t_end = time.monotonic()
    assert system.running("executor") and system.running("sim")
    after = rec.newest_status()
    system.stop_cleanly("executor", within=2.0)
    log_lines = [line for line in system.output("executor").splitlines() if "rejected" in line]
    sent = json.loads(report.read_text())
    assert sent["puts"] == int(RATE * SECONDS)
    assert sent["end"] - sent["start"] < 1.2 * SECONDS

    during = [m for t, m in rec.status_messages(t0) if t < t1]
    # the control loop kept its rate and never had to brake for want of a state
    times = rec.command_times(t0, t_end)
    hz = fn.rate_windows(times, t0, t_end)
    gap = max(fn.gaps(times))
    modes = {m.status.mode for m in during}
    braking = [m.status for m in during if m.status.mode == "decelerating"]
    late = sorted(m.extra["daemon_ms"] for m in during if "daemon_ms" in m.extra)
    p99 = late[int(0.99 * (len(late) - 1))]
    assert min(hz) >= 45, hz
    assert p99 <= 1e3 * fn.DT, f"state-to-command p99 {p99:.1f} ms"
    assert gap <= 0.15, f"a gap of {1e3 * gap:.0f} ms between commands"
    # never braking for want of a state (garbage displacing the robot's states); a late tick
    # of the solver on this busy machine is allowed now and then
    late = ("late tick", "QP run time limit reached")  # a solve out of its time: late too
    unexplained = [s.last_error for s in braking if not (s.last_error or "").startswith(late)]
    assert not unexplained, unexplained[:3]
    assert len(braking) <= 0.02 * len(during), f"{len(braking)} of {len(during)} ticks braked"
    # the garbage was rejected, the tube kept, the task went on
    assert after.extra["states_rejected"] - before.extra["states_rejected"] >= 500
    assert after.extra["tubes_rejected"] > before.extra["tubes_rejected"]
    assert after.extra["tubes"] == before.extra["tubes"]
    assert after.status.tube_id == first.status.tube_id
    assert after.status.progress > before.status.progress
    assert after.extra.get("learner_alive") is False  # the flapping token ended undeclared
    # never a command outside the limits
    check = fn.check_commands(rec.command_list(t0, t_end), robot.limits)
    assert check.within_limits(), check.worst
    assert check.stamps_backwards == 0
    # the log: per key the first rejection, then at most one summary a second (and one at exit)
    assert len(log_lines) <= 2 * (2 + SECONDS + 2), log_lines
    print(
        f"FIGURE garbage: {sent['puts']} malformed payloads in {sent['end'] - sent['start']:.1f} s "
        f"({len(sent['kinds']) - 1} kinds, the learner's token flipped "
        f"{sent['kinds'].get('alive: learner token flipped', 0)} times), states rejected "
        f"{after.extra['states_rejected'] - before.extra['states_rejected']}, tubes rejected "
        f"{after.extra['tubes_rejected'] - before.extra['tubes_rejected']} "
        f"({len(log_lines)} log lines); commands per 1-s "
        f"window {min(hz)}-{max(hz)}, state-to-command p99 {p99:.1f} ms, largest gap "
        f"{1e3 * gap:.0f} ms, modes {sorted(modes)}"
    )
