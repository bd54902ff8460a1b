"""Oversized tube payloads on Zenoh with real processes: the cap, then the transport limit.

The simulated ATHLETE (real time, 50 Hz) and the executor daemon follow the tube; this test is
the router. Its own receive limit is raised to 64 MiB by a configuration file (which
:func:`pft.bus.make_config` leaves alone), so that a message beyond the daemon's limit is
forwarded to the daemon and meets the daemon's own transport.

1. A payload one byte over the tube cap (16 MiB + 1), below the transport limit (17 MiB):
   delivered, rejected by the cap before decoding, the reason on the status.
2. A 20 MiB payload, beyond the transport limit: the daemon's Zenoh stops reassembling it at
   the limit and drops it. The daemon never sees it (nothing counted), the link stays up (the
   daemon's liveliness token is never withdrawn) and the control loop runs on.
3. A valid tube after that is switched to, and the commands never stopped: at least 45 in
   every second, none more than 150 ms apart (or a period more than the robot's states, which
   this process, the router, also carries), every one within the joint limits.

The daemon takes its tubes on a session of its own (a link of its own), so its liveliness
token, on the control session, says the control link stayed up; the valid tube arriving says
the tube link did.

A second test is the bar of issue 14: the largest *valid* tube (10,000 steps with an
orientation per step, padded to just under the cap), put every 0.5 s by another process
while the executor runs: switched to, every state answered (within three periods), and no gap
between commands of more than two periods (or, when the loaded machine holds the simulated
robot back for longer, than the robot's own largest gap between states plus a period).
"""

import json
import time

import faultnet as fn
import numpy as np
import pytest
import zenoh

import robot_models
from pft import bus
from pft.launcher import LoopbackSystem

LIMIT = 64 * 1024 * 1024
"""The test router's receive limit [bytes]."""


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp("oversize_scenes")
    return fn.write_scene(root / "first", seed=1), fn.write_scene(root / "second", seed=2)


def test_payloads_beyond_the_cap_and_beyond_the_transport_limit(scenes, tmp_path):
    first, second = scenes
    assert first.tube.id() != second.tube.id()
    robot = robot_models.load("athlete")
    cap = bus.PAYLOAD_CAPS["tube"]
    assert cap < cap + 1 < bus.max_message_size() < 20 * 2**20 < LIMIT
    config = tmp_path / "router.json5"
    config.write_text(json.dumps({"transport": {"link": {"rx": {"max_message_size": LIMIT}}}}))
    withdrawn: list[float] = []

    def on_alive(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            withdrawn.append(time.monotonic())

    block = zenoh.CongestionControl.BLOCK  # the router's own queue must not drop it first
    with LoopbackSystem(tmp_path / "logs", config_file=config) as system:
        session = system.session
        rec = fn.Recorder(session, states=True)
        session.liveliness().declare_subscriber(fn.KEYS.alive("executor"), on_alive)
        fn.serve_tube(session, first.tube_bytes)
        system.start("sim", fn.sim_argv(system.port, first))
        system.start("executor", fn.executor_argv(system.port))
        system.wait_alive(["robot", "executor"], timeout=60.0)
        t0, start = rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
        assert start.status.tube_id == first.tube.id()

        # 1. over the cap, under the transport limit: rejected by the cap, reason on status
        t = time.monotonic()
        session.put(fn.KEYS.tube, b" " * (cap + 1), congestion_control=block)
        _, msg = rec.wait_status(
            lambda m: m.extra["tubes_rejected"] == 1, timeout=20.0, since=t, what="cap rejection"
        )
        reason = f"tube payload of {cap + 1} bytes exceeds the cap of {cap} bytes"
        assert msg.extra["tube_rejected"] == reason
        assert msg.status.tube_id == first.tube.id()

        # 2. over the transport limit: dropped by the daemon's Zenoh, nothing else happens
        t = time.monotonic()
        session.put(fn.KEYS.tube, b"{" * (20 * 2**20), congestion_control=block)
        time.sleep(3.0)
        after_big = rec.newest_status()
        assert system.running("executor")
        assert after_big.extra["tubes_rejected"] == 1 and after_big.extra["tubes"] == 1
        assert after_big.status.tube_id == first.tube.id()

        # 3. a valid tube still arrives and is switched to
        t_valid = time.monotonic()
        session.put(fn.KEYS.tube, second.tube_bytes, congestion_control=block)
        t_switch, switched = rec.wait_status(
            lambda m: m.status.tube_id == second.tube.id(),
            timeout=10.0,
            since=t_valid,
            what="the switch to the valid tube",
        )
        time.sleep(1.0)
        t_end = time.monotonic()
        assert system.running("executor") and system.running("sim")
        assert withdrawn == []  # the daemon's link was never closed
        system.stop_cleanly("executor", within=2.0)
    assert switched.extra["tubes"] == 2 and switched.extra["tubes_rejected"] == 1
    # the control loop never stopped
    times = rec.command_times(t0, t_end)
    hz = fn.rate_windows(times, t0, t_end)
    gap = max(fn.gaps(times))
    with rec.lock:
        state_times = [s.arrival for s in rec.states if t0 <= s.arrival < t_end]
    state_gap = max(fn.gaps(state_times))
    assert min(hz) >= 45, hz
    # this process is the router and puts the 20 MiB itself: while it moves them it may hold
    # back the robot's states as well, and then there is nothing to answer; the executor must
    # add no more than a period to the states' own largest gap
    assert gap <= max(0.15, state_gap + fn.DT), (
        f"a gap of {1e3 * gap:.0f} ms between commands (states {1e3 * state_gap:.0f} ms)"
    )
    stale = [
        m.status.last_error
        for _, m in rec.status_messages(t0)
        if m.status.mode == "decelerating" and "state stale" in (m.status.last_error or "")
    ]
    assert stale == []
    check = fn.check_commands(rec.command_list(t0, t_end), robot.limits)
    assert check.within_limits(), check.worst
    print(
        f"FIGURE oversize: {cap + 1}-byte tube rejected by the cap ('{reason}'); 20 MiB tube "
        f"dropped by the daemon's transport (limit {bus.max_message_size()} bytes), link kept; "
        f"valid tube switched to {t_switch - t_valid:.2f} s after its put; commands per 1-s "
        f"window {min(hz)}-{max(hz)}, largest gap {1e3 * gap:.0f} ms (states {1e3 * state_gap:.0f} "
        "ms)"
    )


def largest_tube(tube, offset=0.0):
    """``tube`` resampled to the most steps the format allows, with an orientation per step,
    padded with spaces to just under the tube cap: the most a valid tube can cost a reader."""
    from learner.io.tube_file import tube_to_json
    from learner.tube import MAX_STEPS, Tube

    n = MAX_STEPS
    u = np.linspace(0.0, tube.n_steps - 1.0, n)
    i0 = np.minimum(u.astype(np.int64), tube.n_steps - 2)
    f = u - i0
    mean = (1 - f)[:, None] * tube.mean[i0] + f[:, None] * tube.mean[i0 + 1]
    mean[:, 0] += offset
    cov = (1 - f)[:, None, None] * tube.covariance[i0] + f[:, None, None] * tube.covariance[i0 + 1]
    contact = tube.contact[np.rint(u).astype(np.int64)]
    keys = sorted({0, n - 1, *(k for k in range(1, n) if contact[k] != contact[k - 1])})
    angle = np.linspace(0.0, 0.5, n)
    quat = np.stack([np.cos(angle / 2), np.zeros(n), np.zeros(n), np.sin(angle / 2)], axis=1)
    big = Tube(
        label=tube.label, dt=tube.duration / (n - 1), frame=tube.frame, mean=mean,
        covariance=cov, contact=contact, key_steps=keys, variables=[],
        environment=tube.environment, n_demonstrations=tube.n_demonstrations,
        created=tube.created,
        orientation={
            "kind": "quaternion", "mean": quat.tolist(),
            "covariance": np.repeat((1e-3 * np.eye(3))[None], n, axis=0).tolist(),
        },
    )  # fmt: skip
    payload = tube_to_json(big)
    return big, payload + b" " * (bus.PAYLOAD_CAPS["tube"] - len(payload) - 1024)


def test_the_largest_valid_tube_does_not_starve_the_control_loop(scenes, tmp_path):
    """The bar of issue 14: the largest tube the caps allow, put every 0.5 s while the
    executor runs, is switched to, and the commands keep their period."""
    first, _ = scenes
    robot = robot_models.load("athlete")
    big = [largest_tube(first.tube), largest_tube(first.tube, 0.001)]
    ids = [t.id() for t, _ in big]
    assert len(big[0][1]) <= bus.PAYLOAD_CAPS["tube"] and ids[0] != ids[1]
    files = []
    for k, (_, payload) in enumerate(big):
        files.append(tmp_path / f"big{k}.json")
        files[-1].write_bytes(payload)
    report = tmp_path / "flood.json"
    with LoopbackSystem(tmp_path / "logs") as system:
        session = system.session
        rec = fn.Recorder(session, states=True)
        fn.serve_tube(session, first.tube_bytes)
        # the tubes come from a process of their own (a put of 16 MiB holds this process's
        # interpreter for tens of ms, which would delay the recorder, not the executor), with
        # congestion control DROP as the learner puts them
        flood = fn.helper(
            "flood", "--port", str(system.port), "--rate", "2", "--seconds", "8",
            "--report", str(report), *map(str, files),
        )  # fmt: skip
        system.start("sim", fn.sim_argv(system.port, first))
        system.start("flood", flood)
        system.start("executor", fn.executor_argv(system.port))
        system.wait_alive(["robot", "executor", "operator"], timeout=60.0)
        rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
        time.sleep(1.0)
        t_quiet = time.monotonic()
        time.sleep(4.0)
        t0 = time.monotonic()
        session.put(fn.CONTROL_KEY, b"start")
        assert system.wait_exit("flood", timeout=30.0) == 0
        puts = json.loads(report.read_text())["puts"]
        _, switched = rec.wait_status(
            lambda m: m.status.tube_id in ids, timeout=30.0, since=t0, what="a switch"
        )
        time.sleep(1.0)
        t_end = time.monotonic()
        assert system.running("executor") and system.running("sim")
        system.stop_cleanly("executor", within=2.0)
    quiet_gap = max(fn.gaps(rec.command_times(t_quiet, t0)))
    times = rec.command_times(t0, t_end)
    gap = max(fn.gaps(times))
    with rec.lock:
        state_times = [s.arrival for s in rec.states if t0 <= s.arrival < t_end]
    state_gap = max(fn.gaps(state_times))
    hz = fn.rate_windows(times, t0, t_end)
    messages = [m for _, m in rec.status_messages(t0)]
    daemon = max(m.extra["daemon_ms"] for m in messages if "daemon_ms" in m.extra)
    assert switched.extra["tubes_rejected"] == 0
    assert max(m.extra["tubes"] for m in messages) >= 2
    # the bar: no gap of more than two periods between commands. On a loaded machine the
    # simulated robot itself may fall silent for longer (its states reach this router with
    # gaps), and there is then nothing to answer: the executor must add no more than a period
    # to the states' own largest gap (two answers' latencies differ by up to that on a loaded
    # machine), and answer every state it answers within three periods (two, when the machine
    # is quiet: benchmarks/bench_flood.py measures it).
    assert gap <= max(2 * fn.DT, state_gap + fn.DT), (gap, state_gap, quiet_gap)
    assert daemon <= 3e3 * fn.DT, f"a state answered after {daemon:.0f} ms"
    # the commands of each second keep up with the states of that second (a tick late on a
    # loaded machine skips a state: at most a quarter of them here)
    states_hz = fn.rate_windows(state_times, t0, t_end)
    answered = [c / max(n, 1) for n, c in zip(states_hz, hz, strict=True)]
    assert min(answered) >= 0.75, (states_hz, hz)
    # braking for a stale state only when the robot itself fell silent that long
    stale = [m for m in messages if "state stale" in (m.status.last_error or "")]
    assert not stale or state_gap > 0.09, (len(stale), state_gap)
    check = fn.check_commands(rec.command_list(t0, t_end), robot.limits)
    assert check.within_limits(), check.worst
    print(
        f"FIGURE largest tube: {len(big[0][1])} bytes, 10,000 steps, put {puts} times every "
        f"0.5 s; switched to {switched.status.tube_id} (prepared in "
        f"{switched.extra.get('tube_prepare_ms', float('nan')):.0f} ms); largest gap between "
        f"commands {1e3 * gap:.0f} ms (between the robot's states {1e3 * state_gap:.0f} ms; "
        f"between commands before the tubes {1e3 * quiet_gap:.0f} ms), slowest answer "
        f"{daemon:.0f} ms, commands per 1-s window {min(hz)}-{max(hz)} (states {min(states_hz)}-"
        f"{max(states_hz)}; answered {100 * min(answered):.0f} % in the worst second)"
    )
