"""A flood of 1,000 tubes per second at the executor daemon, with real processes.

The simulated ATHLETE (real time, 50 Hz) and the executor daemon run on a Zenoh router in this
test; the executor follows tube A. Then ``tests/faultnet.py flood`` puts valid tubes on
``pft/<robot>/tube`` at 1,000 per second for four seconds, alternating tube B (the same scene,
learned from another demonstration set) and tube A, B last.

Tube switching must be rate-limited (at most two switches per second), the newest tube must
win once the flood ends, and the control rate must hold: at least 45 commands in every second
(the robot sends 50 states a second), 99 % of the states answered within a period (20 ms:
no tick waits for a tube being parsed), no two commands more than 150 ms apart (the robot's
watchdog holds position after 200 ms), at most 2 % of the ticks late, every command within the
joint limits.
"""

import itertools
import json
import time

import faultnet as fn
import pytest

import robot_models
from learner import bus, sim3d
from learner.pft import learn_pft
from learner.tube import tube_to_json

RATE = 1000.0
SECONDS = 4.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("flood_scene"))


def test_tube_flood_is_rate_limited_and_the_control_rate_holds(scene, tmp_path):
    robot = robot_models.load("athlete")
    other = learn_pft(sim3d.generate(5, 2), scene.env)
    assert other.id() != scene.tube.id()
    (tmp_path / "a.json").write_bytes(scene.tube_bytes)
    (tmp_path / "b.json").write_bytes(tube_to_json(other))
    report = tmp_path / "flood.json"
    port = bus.free_tcp_port()
    flood = fn.helper(
        "flood", "--port", str(port), "--rate", str(RATE), "--seconds", str(SECONDS),
        "--report", str(report), str(tmp_path / "a.json"), str(tmp_path / "b.json"),
    )  # fmt: skip
    with fn.router_session(port) as session, fn.Fleet(tmp_path / "logs") as fleet:
        rec = fn.Recorder(session)
        fn.serve_tube(session, scene.tube_bytes)
        fleet.start("sim", fn.sim_argv(port, scene))
        fleet.start("flood", flood)
        fleet.start("executor", fn.executor_argv(port))
        roles = ["robot", "executor", "operator"]
        assert bus.wait_alive(session, fn.ROBOT, roles, timeout=60.0) == set()
        rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
        time.sleep(1.0)
        t0 = time.monotonic()
        session.put(fn.CONTROL_KEY, b"start")
        proc = fleet.procs["flood"]
        proc.wait(timeout=SECONDS + 20.0)
        t_flood_end = time.monotonic()
        # the newest tube wins once the flood is over
        t_final, final = rec.wait_status(
            lambda m: m.status.tube_id == other.id(),
            timeout=2.0,
            since=t_flood_end,
            what=f"the last tube of the flood ({other.id()}) current",
        )
        time.sleep(1.0)
        t_end = time.monotonic()
        assert fleet.running("executor")
        code, took = fleet.stop("executor")
        assert code == 0 and took < 2.0
    flooded = json.loads(report.read_text())
    assert flooded["puts"] == int(RATE * SECONDS)
    assert flooded["rate_hz"] >= 0.9 * RATE

    during = [m for t, m in rec.status_messages(t0) if t < t_flood_end + 0.5]
    ids = [m.status.tube_id for m in during]
    switches = sum(a != b for a, b in itertools.pairwise(ids))
    seconds = t_flood_end + 0.5 - t0
    assert 1 <= switches <= 2.0 * seconds + 1, f"{switches} tube switches in {seconds:.1f} s"
    assert final.extra["tubes_rejected"] == 0
    # the control rate held throughout
    times = rec.command_times(t0, t_end)
    hz = fn.rate_windows(times, t0, t_end)
    gap = max(fn.gaps(times))
    late = sorted(m.extra["daemon_ms"] for m in during if "daemon_ms" in m.extra)
    p99 = late[int(0.99 * (len(late) - 1))]
    assert min(hz) >= 45, hz
    assert p99 <= 1e3 * fn.DT, f"state-to-command p99 {p99:.1f} ms (ticks wait for tubes)"
    assert gap <= 0.15, f"a gap of {1e3 * gap:.0f} ms between commands"
    check = fn.check_commands(rec.command_list(t0, t_end), robot.limits)
    assert check.within_limits(), check.worst
    assert check.stamps_backwards == 0
    # no braking for want of states; a late tick right after a switch (the solver's warm start
    # is off) brakes for a tick: rare
    braking = [m.status for m in during if m.status.mode == "decelerating"]
    assert all((s.last_error or "").startswith("late tick") for s in braking), braking[:1]
    assert len(braking) <= 0.02 * len(during), f"{len(braking)} of {len(during)} ticks braked"
    assert {m.status.mode for m in during} <= {"tracking", "recovering", "decelerating"}
    print(
        f"FIGURE tube flood: {flooded['puts']} tubes at {flooded['rate_hz']:.0f}/s "
        f"({len(scene.tube_bytes)} bytes each), {switches} switches in {seconds:.1f} s, "
        f"commands per 1-s window {min(hz)}-{max(hz)}, state-to-command p99 {p99:.1f} ms, "
        f"largest gap {1e3 * gap:.0f} ms, "
        f"newest tube current {t_final - t_flood_end:.2f} s after the flood"
    )
