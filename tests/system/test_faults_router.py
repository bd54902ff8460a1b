"""The router restarted under a running task (the multi-host set-up, on loopback).

Every process is a client of a ``pft router`` process, as on separate hosts
(``deploy/multihost``): the simulated ATHLETE (real time, 50 Hz), the executor daemon and this
test (which serves the tube, as the learner does). While the robot moves, the router is killed
(SIGKILL: a crash) and started again on the same port a second later.

Every client must reconnect by itself, the executor must resume the task where it left it (the
tube clock does not jump) and its first command after the outage must start from the robot's
measured state: within the joint limits, and no velocity step beyond ``a_max * dt`` from the
robot's measured velocity (which the robot's watchdog brought to zero during the outage).
"""

import time

import faultnet as fn
import numpy as np
import pytest

import robot_models
from pft import bus, launcher

OUTAGE = 1.0
"""Seconds between the router's crash and its restart."""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("router_scene"))


def test_router_restart_reconnects_and_resumes_without_a_jump(scene, tmp_path):
    robot = robot_models.load("athlete")
    port = bus.free_tcp_port()
    router = launcher.pft_command("router", "--listen", f"tcp/127.0.0.1:{port}", "--no-multicast")
    options = bus.BusOptions(
        mode="client",
        connect=(f"tcp/127.0.0.1:{port}",),
        multicast=False,
        connect_timeout=fn.CONNECT_TIMEOUT,
    )
    with launcher.Processes(tmp_path / "logs") as procs:
        procs.start("router", router)
        with bus.open_session(options) as session:
            rec = fn.Recorder(session, states=True)
            fn.serve_tube(session, scene.tube_bytes)
            procs.start("sim", fn.sim_argv(port, scene))
            procs.start("executor", fn.executor_argv(port))
            roles = ["router", "robot", "executor"]
            procs.wait_alive(roles, timeout=60.0, session=session)
            rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
            # wait until the tool limb moves (> 2.5 a_max dt on a joint), then crash the router
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                cmds = rec.command_list(time.monotonic() - 0.1)
                if cmds and np.max(np.abs(cmds[-1].v_target)) > 0.03:
                    break
                time.sleep(0.05)
            before = rec.newest_status().status
            t_crash = time.monotonic()
            procs.kill("router")
            time.sleep(OUTAGE)
            procs.start("router", router)
            t_restart = time.monotonic()
            # every client reconnects by itself; the executor tracks again
            procs.wait_alive(roles, timeout=20.0, session=session)
            t_back, back = rec.wait_status(
                fn.tracking, timeout=20.0, since=t_restart, what="tracking after the restart"
            )
            time.sleep(3.0)
            t_end = time.monotonic()
            facts = fn.sim_facts(session)
            assert procs.running("sim") and procs.running("executor")
            rec.close()
        for name in ("executor", "sim", "router"):
            procs.stop_cleanly(name, within=2.0)

    # the outage as the robot saw it: its watchdog held position
    assert facts["watchdog_trips"] >= 1
    # the tube clock resumed where it stopped: no jump ahead, no restart
    assert 0.0 <= back.status.progress - before.progress <= 0.01, (before, back.status)
    # the first command after the outage answers a newly measured state and starts from it
    times = rec.command_times(t_crash - 1.0, t_end)
    commands = rec.command_list(t_crash - 1.0, t_end)
    k = int(np.argmax(np.diff(times)))  # the gap of the outage
    assert times[k] < t_crash + 0.1 and times[k + 1] > t_restart
    last = commands[k]
    # the first answer to a state measured after the outage: braking commands repeat the stamp
    # of the last state they had, and the bus may deliver a state queued before the crash late
    first = next(c for c in commands[k + 1 :] if c.stamp >= last.stamp + OUTAGE)
    states = {s.stamp: s for s in rec.state_list()}
    measured = states[first.stamp]
    sq, sv = robot.joint_slice_q, robot.joint_slice_v
    lim = robot.limits
    a_dt = np.asarray(lim.a_max) * fn.DT
    q_step = np.abs(first.q_target - measured.q[sq])
    v_step = np.abs(first.v_target - measured.v[sv])
    assert np.all(q_step <= np.asarray(lim.v_max) * fn.DT + 1e-9), q_step.max()
    j = int(np.argmax(v_step / a_dt))
    assert np.all(v_step <= a_dt + 1e-9), (
        f"first command after the outage (stamp {first.stamp:.3f} s; the last before: "
        f"{last.stamp:.3f} s): joint {lim.names[j]} commanded {first.v_target[j]:+.4f} rad/s, "
        f"measured {measured.v[sv][j]:+.4f} rad/s, last command before {last.v_target[j]:+.4f} "
        f"rad/s: {v_step[j] / a_dt[j]:.2f} x a_max dt"
    )
    # and after it, every command within the limits
    check = fn.check_commands(commands[k + 1 :], lim)
    assert check.within_limits(), check.worst
    assert check.stamps_backwards == 0
    assert facts["metrics"]["max_command_excess"] == 0.0
    print(
        f"FIGURE router restart: outage {times[k + 1] - times[k]:.2f} s between commands, "
        f"tracking {t_back - t_restart:.2f} s after the restart; largest step across it: "
        f"|q_target - last q_target| {np.max(np.abs(first.q_target - last.q_target)):.5f} rad, "
        f"|q_target - measured q| {q_step.max():.5f} rad, "
        f"|v_target - measured v| {v_step.max():.4f} rad/s ({np.max(v_step / a_dt):.2f} x a_max "
        f"dt); progress {before.progress:.4f} -> {back.status.progress:.4f}"
    )
