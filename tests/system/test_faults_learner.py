"""The learner killed in the middle of a task, with real processes.

The learner service (``pft learner``), the simulated ATHLETE (``pft sim``, in lockstep with the
controller at up to 2.5 times real time) and the executor daemon run on a Zenoh router in this
test, as in ``pft demo``. At 30 % of the tube the learner is killed (SIGKILL: no goodbye).

The executor must finish the tube it has (the box ends on the platform, the status says
``done``), without braking or leaving its limits, and report on its status that the learner is
gone (``extra.learner_alive``, from the learner's liveliness token), while the robot goes on.
"""

import itertools
import time

import faultnet as fn
import pytest

import robot_models
from pft import bus, launcher


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return fn.write_scene(tmp_path_factory.mktemp("learner_scene"))


@pytest.mark.slow
def test_learner_killed_mid_task_the_executor_finishes_and_reports_it_gone(scene, system):
    robot = robot_models.load("athlete")
    learner = launcher.pft_command(
        "learner", "--demos", str(scene.demos), "--environment", str(scene.env_path),
        "--no-progress", *launcher.client_args(system.port, fn.CONNECT_TIMEOUT),
    )  # fmt: skip
    session = system.session
    rec = fn.Recorder(session)
    system.start("learner", learner)
    system.start("sim", fn.sim_argv(system.port, scene, "--lockstep", "--time-scale", "2.5"))
    system.wait_alive(["learner", "robot"], timeout=60.0)
    # the executor starts after the learner published: it gets the tube by its query
    system.start("executor", fn.executor_argv(system.port))
    t_track, tracking = rec.wait_status(fn.tracking, timeout=60.0, what="tracking")
    tube_id = tracking.status.tube_id
    assert tube_id
    t_kill, at_kill = rec.wait_status(lambda m: m.status.progress >= 0.3, timeout=60.0)
    system.kill("learner")
    t_killed = time.monotonic()
    # the router sees a killed process go when its link drops (at once on loopback, at the
    # latest when the lease runs out): poll rather than expect it within one query
    system.wait_for(
        lambda: "learner" not in bus.alive_roles(session, fn.ROBOT, timeout=1.0),
        timeout=10.0,
        what="the learner's liveliness token gone after the kill",
        interval=0.0,
    )
    t_done, done = rec.wait_status(
        lambda m: m.status.mode == "done" and not m.status.gripper_closed,
        timeout=120.0,
        since=t_killed,
        what="done with the gripper open",
    )
    facts = fn.sim_facts(session)
    system.stop_cleanly("executor", within=2.0)

    # the executor finished the tube it had: same tube, the box on the platform, no braking
    after = [m for t, m in rec.status_messages(t_killed) if t <= t_done]
    assert {m.status.tube_id for m in after} == {tube_id}
    # no braking for the learner's death; a late tick of the solver on a busy machine brakes
    # for a tick now and then (the learner's loss must not be one of its reasons)
    braking = [m.status for m in after if m.status.mode == "decelerating"]
    late = ("late tick", "QP run time limit reached")  # a solve out of its time: late too
    unexplained = [s.last_error for s in braking if not (s.last_error or "").startswith(late)]
    assert not unexplained, unexplained[:3]
    assert len(braking) <= 0.02 * len(after), f"{len(braking)} of {len(after)} ticks braked"
    assert {m.status.mode for m in after} <= {"tracking", "recovering", "done", "decelerating"}
    progress = [m.status.progress for m in after]
    assert all(b >= a for a, b in itertools.pairwise(progress))
    assert done.status.progress >= 0.999
    assert facts["metrics"]["box_state"] == "platform"
    assert facts["metrics"]["max_command_excess"] == 0.0
    check = fn.check_commands(rec.command_list(t_track, t_done + 0.1), robot.limits)
    assert check.within_limits(), check.worst
    # and it said the learner was there, then gone (within 5 s of the kill), to the end
    before = [m for t, m in rec.status_messages(t_track) if t < t_kill]
    assert before and all(m.extra.get("learner_alive") is True for m in before), before[-1].extra
    reported = [
        t for t, m in rec.status_messages(t_killed) if m.extra.get("learner_alive") is False
    ]
    assert reported and reported[0] - t_killed < 5.0, "the learner's loss was not reported in 5 s"
    gone = [m for t, m in rec.status_messages(reported[0]) if t <= t_done]
    assert gone and all(m.extra.get("learner_alive") is False for m in gone), gone[0].extra
    print(
        f"FIGURE learner killed at progress {at_kill.status.progress:.2f}: the executor went on "
        f"and finished {t_done - t_killed:.1f} s later (simulated {done.status.stamp:.1f} s), "
        f"box {facts['metrics']['box_state']}, modes after the kill "
        f"{sorted({m.status.mode for m in after})}"
    )
