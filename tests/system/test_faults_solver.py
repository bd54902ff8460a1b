"""The solver made to fail or to run out of time on every tick for a while, with real processes.

The simulated ATHLETE (``pft sim``, real time, 50 Hz) and the executor daemon run as processes
on a Zenoh router in this test. The daemon is ``python tests/system/faultnet.py daemon``: the real
daemon loop with the real MPC executor, whose solver misbehaves on every tick of three windows
of 1 s (offsets from the first tick in mode ``tracking``):

1. ``fail``: OSQP is capped at one iteration and its answer refused, so every solve fails (the
   executor's own braking path);
2. ``timeout``: the deadline is 1 us, so every tick is late (the same path, "late tick");
3. ``raise``: the controller raises an ExecutorError (the daemon's braking path).

In each window every status says ``decelerating`` with the reason, every joint slows down at
no more than its acceleration limit until it is at rest; within half a second after the window the
executor tracks again with no error left on the status; the states are answered throughout.
"""

import collections
import json

import faultnet as fn
import numpy as np
import pytest

import robot_models

FAULTS = (
    ("fail", 5.0, 1.0, ("QP maximum iterations reached",)),
    ("raise", 7.5, 1.0, ("controller failed: ExecutorError: injected fault",)),
    # a late tick discards a solved plan, so now and then the next solve also fails for real
    # (its iteration cap or its run-time limit)
    ("timeout", 10.0, 1.0, ("late tick", "QP ")),
)
"""(kind, start [s] after tracking began, length [s], the reasons the status may give)."""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("solver_scene"))


@pytest.fixture(scope="module")
def robot():
    return robot_models.load("athlete")


def test_solver_faults_decelerate_within_limits_then_recover(scene, robot, system, tmp_path):
    report = tmp_path / "daemon.json"
    faults = [
        a for kind, start, length, _ in FAULTS for a in ("--fault", f"{kind}:{start}:{length}")
    ]
    daemon = fn.helper("daemon", "--port", str(system.port), *faults, "--report", str(report))
    rec = fn.Recorder(system.session, states=True)
    fn.serve_tube(system.session, scene.tube_bytes)
    system.start("sim", fn.sim_argv(system.port, scene))
    system.start("executor", daemon)
    system.wait_alive(["robot", "executor"], timeout=60.0)
    t_track, first = rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
    end_stamp = first.status.stamp + FAULTS[-1][1] + FAULTS[-1][2] + 2.0
    t_end, _ = rec.wait_status(lambda m: m.status.stamp >= end_stamp, timeout=40.0)
    facts = fn.sim_facts(system.session)
    system.stop_cleanly("executor", within=2.0)
    windows = json.loads(report.read_text())["windows"]
    statuses = [m.status for _, m in rec.status_messages(t_track)]
    commands = rec.command_list(t_track, t_end)
    stamps = np.array([c.stamp for c in commands])
    speeds = np.abs(np.array([c.v_target for c in commands]))
    a_dt = np.asarray(robot.limits.a_max) * fn.DT

    assert len(windows) == len(FAULTS)
    for (kind, _, length, reasons), w in zip(FAULTS, windows, strict=True):
        assert w["kind"] == kind and w["ticks"] >= 0.5 * length / fn.DT, w
        inside = [s for s in statuses if w["first_stamp"] <= s.stamp <= w["last_stamp"]]
        assert len(inside) >= 0.5 * length / fn.DT, (kind, len(inside))
        assert {s.mode for s in inside} == {"decelerating"}, (kind, {s.mode for s in inside})
        errors = collections.Counter(s.last_error for s in inside)
        unexplained = [e for e in errors if not (e or "").startswith(reasons)]
        assert not unexplained, (kind, unexplained)
        # every joint slows down, by at most a_max dt a tick, and is at rest before the end
        sel = (stamps >= w["first_stamp"]) & (stamps <= w["last_stamp"])
        v = speeds[sel]
        assert v.shape[0] >= 0.5 * length / fn.DT
        assert np.all(v[1:] <= v[:-1] + 1e-12), kind
        assert np.all(v[:-1] - v[1:] <= a_dt + 1e-9), kind
        assert np.all(v[-1] == 0.0), (kind, v[-1].max())
        # recovery: within half a second of the window's end it tracks again, no error left on
        # the status (a late tick on a busy machine may brake for a tick on the way)
        after = [s for s in statuses if w["last_stamp"] < s.stamp <= w["last_stamp"] + 0.5]
        back = [s for s in after if s.mode in ("tracking", "recovering")]
        assert back, (kind, [(s.mode, s.last_error) for s in after[:3]])
        assert back[0].last_error is None, (kind, back[0].last_error)
        stale = [s.last_error for s in after[after.index(back[0]) :] if s.mode != "decelerating"]
        assert not any((e or "").startswith(reasons) for e in stale), (kind, stale)
        hit = speeds[stamps < w["first_stamp"]][-1]  # the joints' speeds when the fault hit
        assert np.all(v[0] <= hit + 1e-12) and np.all(hit - v[0] <= a_dt + 1e-9), kind
        print(
            f"FIGURE solver {kind}: {w['ticks']} ticks, fastest joint {hit.max():.4f} rad/s when "
            f"it hit, at rest after {1 + int(np.argmax(v.max(axis=1) == 0.0))} ticks, "
            f"{back[0].mode} {after.index(back[0]) + 1} ticks after"
        )

    # never a command outside the limits, including from braking back to the solver's plan
    check = fn.check_commands(commands, robot.limits)
    assert check.stamps_backwards == 0
    assert check.within_limits(), check.worst
    assert facts["metrics"]["max_command_excess"] == 0.0
    assert facts["metrics"]["max_position_excess"] == 0.0
    # the control rate held while the solver failed: states answered in every second
    times = rec.command_times(t_track, t_end)
    windows_hz = fn.rate_windows(times, t_track, t_end)
    with rec.lock:
        state_times = [s.arrival for s in rec.states if t_track <= s.arrival < t_end]
    states_hz = fn.rate_windows(state_times, t_track, t_end)
    answered = [c / max(s, 1) for s, c in zip(states_hz, windows_hz, strict=True)]
    assert min(answered) >= 0.9, (states_hz, windows_hz)
    assert min(windows_hz) >= 45, windows_hz
    # and the task went on
    at_first_fault = next(s for s in statuses if s.stamp >= windows[0]["first_stamp"])
    assert statuses[-1].progress > at_first_fault.progress
    # (a solve late on a loaded machine brakes for a tick: the last half second, not the last)
    assert {s.mode for s in statuses[-25:]} & {"tracking", "recovering"}
    print(
        f"FIGURE solver: commands per 1-s window {min(windows_hz)}-{max(windows_hz)}, states "
        f"{min(states_hz)}-{max(states_hz)}"
    )


def test_a_slow_solve_keeps_the_brakes_and_statuses_at_their_rate(scene, robot, system, tmp_path):
    """Ticks of 0.3 s for 2 s: the daemon's guard brakes and reports every period meanwhile."""
    report = tmp_path / "daemon.json"
    start, length = 3.0, 2.0
    daemon = fn.helper(
        "daemon", "--port", str(system.port), "--fault", f"slow:{start}:{length}",
        "--report", str(report),
    )  # fmt: skip
    rec = fn.Recorder(system.session)
    fn.serve_tube(system.session, scene.tube_bytes)
    system.start("sim", fn.sim_argv(system.port, scene))
    system.start("executor", daemon)
    system.wait_alive(["robot", "executor"], timeout=60.0)
    t_track, first = rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
    end_stamp = first.status.stamp + start + length + 2.0
    t_end, _ = rec.wait_status(lambda m: m.status.stamp >= end_stamp, timeout=40.0)
    facts = fn.sim_facts(system.session)
    system.stop_cleanly("executor", within=2.0)
    window = json.loads(report.read_text())["windows"][0]
    assert window["kind"] == "slow" and window["ticks"] >= 3, window

    statuses = rec.status_messages(t_track)
    # the slow ticks' window, by the stamps of their states
    inside = [(t, m.status) for t, m in statuses
              if window["first_stamp"] <= m.status.stamp <= window["last_stamp"]]  # fmt: skip
    assert any("the controller has run" in (s.last_error or "") for _, s in inside)
    t0, t1 = inside[0][0], inside[-1][0]
    assert t1 - t0 >= 0.8 * length - fn.SLOW_TICK, (t0, t1)
    # while the ticks were slow: a braking command and a decelerating status every period
    times = rec.command_times(t0, t1)
    status_times = [t for t, _ in statuses if t0 <= t <= t1]
    hz = (len(times) - 1) / (t1 - t0)
    status_hz = (len(status_times) - 1) / (t1 - t0)
    assert hz >= 40 and status_hz >= 40, (hz, status_hz)
    gap = max(fn.gaps(rec.command_times(t0 - 0.1, t1 + 0.1)))
    assert gap <= 0.06, f"a gap of {1e3 * gap:.0f} ms between commands"
    assert {s.mode for _, s in inside} == {"decelerating"}
    assert all((s.last_error or "").startswith(("late tick", "state stale")) for _, s in inside)
    # every joint slowed down within its limits and came to rest; the robot took them
    commands = rec.command_list(t0, t1)
    speeds = np.abs(np.array([c.v_target for c in commands]))
    a_dt = np.asarray(robot.limits.a_max) * fn.DT
    assert np.all(speeds[1:] <= speeds[:-1] + 1e-12)
    assert np.all(speeds[:-1] - speeds[1:] <= a_dt + 1e-9)
    assert np.all(speeds[-1] == 0.0)
    check = fn.check_commands(rec.command_list(t_track, t_end), robot.limits)
    assert check.within_limits(), check.worst
    assert facts["metrics"]["max_command_excess"] == 0.0
    # the robot took the braking commands: they answer the newest state it sent
    assert facts["commands_stale"] <= 2, facts
    # and control came back after the window
    after = [m.status for t, m in statuses if t > t1 + 0.5]
    assert any(s.mode in ("tracking", "recovering") for s in after)
    print(
        f"FIGURE slow solve: {window['ticks']} ticks of {1e3 * fn.SLOW_TICK:.0f} ms; braking "
        f"commands {hz:.1f}/s and statuses {status_hz:.1f}/s meanwhile, largest gap "
        f"{1e3 * gap:.0f} ms; sim watchdog trips {facts['watchdog_trips']}, commands refused as "
        f"stale {facts['commands_stale']}"
    )
