"""The executor daemon's logic without the bus (``pft.services.executor.DaemonCore``).

A UR5 (and ATHLETE for the floating base) with the real MPC executor and the real plant:

- states no robot can be in, and states whose stamp jumps ahead of the arrival clock, are
  rejected with the reason on the status, and not adopted;
- a tube beyond the format's bounds (steps, covariance) is rejected naming the bound;
- a solver that cannot be set up is answered on the first tick (a braking command, the
  reason on the status) and never tried again for that tube;
- the guard brakes every period while a tick is stuck, and the stuck tick's own command is
  dropped for a braking command;
- the tube preparer process gives what preparing in this process gives, answers garbage with
  the reason, and survives being killed.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from typing import Any

import numpy as np
import pytest

import robot_models
from executor.config import ExecutorConfig
from executor.controller import Executor
from executor.state import RobotState, implausible
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import codec
from pft.services.executor import DaemonCore, DaemonSettings
from pft.sim.plant import Plant
from pft.tubes import TubePreparer, data_spec, prepare_tube

DT = 0.02


def line_tube(start: np.ndarray, n: int = 200, sigma: float = 0.02) -> Tube:
    """A tube from ``start`` 6 cm along x, round of standard deviation ``sigma`` [m]."""
    mean = start[None, :] + np.linspace(0.0, 1.0, n)[:, None] * np.array([0.06, 0.0, 0.0])
    return Tube(
        label="line",
        dt=0.05,
        frame="world",
        mean=mean,
        covariance=np.repeat((sigma**2 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


@pytest.fixture(scope="module")
def ur5() -> Any:
    return robot_models.load("ur5")


@pytest.fixture(scope="module")
def tube(ur5: Any) -> Tube:
    kin = robot_models.Kinematics(ur5)
    kin.update(ur5.configuration("ready"))
    return line_tube(np.asarray(kin.position(ur5.tool_frame)))


def plant_hold(robot: Any, plant: Plant) -> Any:
    """A command holding the plant where it is."""
    from executor.state import Command

    q = plant.state.q[robot.joint_slice_q]
    return Command(plant.time, q, np.zeros(robot.n_joints), False)


def wire(state: RobotState) -> bytes:
    return codec.encode_state(state)


def status_of(data: bytes) -> codec.StatusMessage:
    return codec.decode_status(data)


# ------------------------------------------------------------------------------ states


def test_states_no_robot_can_be_in_are_rejected_with_the_reason(ur5: Any) -> None:
    core = DaemonCore(ur5, DaemonSettings(robot="ur5"))
    q = ur5.configuration("ready")
    v = np.zeros(ur5.model.nv)
    assert core.offer_state(wire(RobotState(1.0, q, v)), 0.0) is not None
    far = q.copy()
    far[2] = ur5.limits.q_max[2] + 3.0
    assert core.offer_state(wire(RobotState(1.02, far, v)), 0.02) is None
    assert core.state_rejected.startswith("not a physical state: q[2] = ")
    assert "beyond its limits" in core.state_rejected
    fast = v.copy()
    fast[4] = 1e300
    assert core.offer_state(wire(RobotState(1.04, q, fast)), 0.04) is None
    assert "v[4] = 1e+300 is beyond 3 x its velocity limit" in core.state_rejected
    assert core.counts["states_rejected"] == 2 and core.last_state.stamp == 1.0
    extra = json.loads(core.idle_status(1.0))["extra"]
    assert extra["states_rejected"] == 2 and extra["state_rejected"] == core.state_rejected


def test_a_floating_base_far_away_is_rejected() -> None:
    athlete = robot_models.load("athlete")
    q = athlete.configuration("manipulate")
    v = np.zeros(athlete.model.nv)
    state = RobotState(0.0, q, v)
    lim, sq, sv = athlete.limits, athlete.joint_slice_q, athlete.joint_slice_v
    assert implausible(state, lim, sq, sv, True) is None
    away = q.copy()
    away[0] = 1e6
    reason = implausible(RobotState(0.0, away, v), lim, sq, sv, True)
    assert reason == "base position 1e+06 m from the origin is beyond the bound 100"
    spun = v.copy()
    spun[3:6] = 20.0
    assert implausible(RobotState(0.0, q, spun), lim, sq, sv, True).startswith(
        "base turn rate 34.641 rad/s"
    )


def test_a_stamp_ahead_of_the_arrival_clock_is_rejected_and_not_adopted(ur5: Any) -> None:
    core = DaemonCore(ur5, DaemonSettings(robot="ur5"))
    q, v = ur5.configuration("ready"), np.zeros(ur5.model.nv)
    assert core.offer_state(wire(RobotState(10.0, q, v)), 100.0) is not None
    assert core.offer_state(wire(RobotState(1e9, q, v)), 100.01) is None
    assert core.state_rejected.startswith("stamp 1e+09 s jumps 1e+09 s ahead of the last")
    # the real stream goes on: nothing of the forged stamp was adopted
    for k in range(1, 6):
        assert core.offer_state(wire(RobotState(10.0 + 0.02 * k, q, v)), 100.0 + 0.02 * k)
    assert core.counts["states"] == 6 and core.counts["states_rejected"] == 1
    # a robot clock running faster than the daemon's (lockstep) is not a jump
    assert core.offer_state(wire(RobotState(10.3, q, v)), 100.13) is not None
    # after a stale spell any stamp re-anchors
    assert core.offer_state(wire(RobotState(5000.0, q, v)), 101.0) is not None


# ------------------------------------------------------------------------------ tubes


def test_tubes_beyond_the_bounds_are_rejected_naming_them(ur5: Any, tube: Tube) -> None:
    core = DaemonCore(ur5, DaemonSettings(robot="ur5"))
    obj = json.loads(tube_to_json(tube))
    tiny = dict(obj, covariance=[[[x * 1e-290 for x in r] for r in c] for c in obj["covariance"]])
    assert not core.offer_tube(json.dumps(tiny).encode(), "test")
    assert "covariance[0] has standard deviations 2e-147 to 2e-147 m, outside the bounds" in (
        core.tube_rejected
    )
    long = dict(obj, mean=obj["mean"] * 51, covariance=obj["covariance"] * 51)
    long["contact"] = obj["contact"] * 51
    assert not core.offer_tube(json.dumps(long).encode(), "test")
    assert core.tube_rejected == "test: $.mean: 10200 items, more than the limit of 10000"
    assert core.controller is None and core.counts["tubes_rejected"] == 2
    assert core.offer_tube(tube_to_json(tube), "test")
    assert core.tube_id == tube.id()


def test_a_solver_set_up_failure_is_answered_on_the_first_tick(ur5: Any, tube: Tube) -> None:
    config = ExecutorConfig(dt=DT)
    made: list[Executor] = []

    def factory(robot: Any, data: Any) -> Executor:
        executor = Executor(robot, data_spec(data), config)
        executor.mpc.qp.update_settings(max_iter=0)  # OSQP refuses this at its set-up
        made.append(executor)
        return executor

    core = DaemonCore(ur5, DaemonSettings(robot="ur5"), factory=factory)
    assert core.offer_tube(tube_to_json(tube), "test")
    plant = Plant(ur5, ur5.configuration("ready"))
    sent: list[tuple[bytes | None, bytes]] = []
    core.emit = lambda c, s: sent.append((c, s))
    # no command before this one: the first answer brakes with nothing to brake from
    command, status = core.answer(plant.state, time.monotonic())
    assert command is None
    first = status_of(status).status
    assert first.mode == "decelerating"
    assert first.last_error.startswith(f"solver set-up failed for tube {tube.id()}: OSQP")
    assert first.last_error.endswith("braking and holding until a new tube")
    assert core.failed_tube == tube.id()
    steps = made[0].status
    for _ in range(60):  # longer than the approach's stall time: the planner never runs
        _, status = core.answer(plant.state, time.monotonic())
        assert status_of(status).status.mode == "decelerating"
    assert made[0].status is steps  # the controller was not stepped again
    assert made[0].approach_plan is None
    assert len(sent) == 61
    # a new tube is tried again
    other = line_tube(tube.mean[0] + 0.001)
    made[0].mpc.qp.settings["max_iter"] = 4000
    assert core.offer_tube(tube_to_json(other), "test")
    assert core.failed_tube is None and core.problem is None
    after = []
    for _ in range(20):  # (a solve may be late on a loaded machine, and brake for a tick)
        command, status = core.answer(plant.state, time.monotonic())
        assert command is not None
        after.append(status_of(status).status)
    assert {"approach", "tracking"} & {st.mode for st in after}, [st.mode for st in after]
    assert not any("solver set-up" in (st.last_error or "") for st in after)


class SlowController:
    """The real executor, whose ticks in ``slow`` (indices) take ``seconds`` of Python work."""

    def __init__(self, executor: Executor, slow: set[int], seconds: float) -> None:
        self.executor = executor
        self.slow = slow
        self.seconds = seconds
        self.ticks = 0

    def step(self, state: RobotState) -> Any:
        self.ticks += 1
        if self.ticks in self.slow:
            end = time.perf_counter() + self.seconds
            while time.perf_counter() < end:  # holds the interpreter between its switches
                sum(range(1000))
        return self.executor.step(state)

    def set_tube(self, data: Any) -> None:
        self.executor.set_tube(data)

    def note_command(self, command: Any) -> None:
        self.executor.note_command(command)


def test_the_guard_brakes_every_period_while_a_tick_is_stuck(ur5: Any, tube: Tube) -> None:
    config = ExecutorConfig(dt=DT)

    def factory(robot: Any, data: Any) -> SlowController:
        return SlowController(Executor(robot, data_spec(data), config), {12}, 0.3)

    core = DaemonCore(ur5, DaemonSettings(robot="ur5", dt=DT), factory=factory)
    assert core.offer_tube(tube_to_json(tube), "test")
    plant = Plant(ur5, ur5.configuration("ready"))
    plant.step(plant_hold(ur5, plant), DT)  # the plant's first step is slow: not in the run
    sent: list[tuple[float, bytes | None, bytes]] = []
    core.emit = lambda c, s: sent.append((time.monotonic(), c, s))
    stop = threading.Event()
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.001)  # as the daemon does

    def guard() -> None:
        while not stop.wait(DT / 4):
            core.guard(time.monotonic())

    thread = threading.Thread(target=guard, daemon=True)
    thread.start()
    try:
        for _ in range(20):
            t = time.monotonic()
            core.answer(plant.state, t)
            assert core.last_command is not None
            plant.step(core.last_command, DT)
            time.sleep(max(0.0, t + DT - time.monotonic()))
    finally:
        stop.set()
        thread.join()
        sys.setswitchinterval(switch)
    statuses = [status_of(s).status for _, _, s in sent]
    late = [k for k, st in enumerate(statuses) if (st.last_error or "").startswith("late tick")]
    # the stuck tick (0.3 s) was covered by the guard's brakes, one a period
    guard_brakes = [k for k in late if "the controller has run" in statuses[k].last_error]
    assert len(guard_brakes) >= 6, [st.last_error for st in statuses]
    # from the command before the stuck tick to the one after it, none more than 2 periods
    # apart (3 here: the guard thread waits for the interpreter on a loaded machine)
    window = [t for t, c, _ in sent[guard_brakes[0] - 1 : guard_brakes[-1] + 2] if c is not None]
    assert np.diff(window).max() < 3 * DT, np.diff(window)
    # then the stuck tick's own command was dropped for a braking command
    after = guard_brakes[-1] + 1
    assert statuses[after].mode == "decelerating"
    assert statuses[after].last_error.startswith("late tick: ")
    assert "from the state to its answer" in statuses[after].last_error
    commands = [codec.decode_command(c) for _, c, _ in sent if c is not None]
    seqs = [c.seq for c in commands]
    assert seqs == list(range(1, len(seqs) + 1))
    speeds = np.abs(np.array([c.v_target for c in commands]))
    a_dt = np.asarray(ur5.limits.a_max) * DT
    assert np.all(np.abs(np.diff(speeds, axis=0)) <= a_dt + 1e-9)
    # and control came back
    assert statuses[-1].mode in ("approach", "tracking", "recovering")
    assert statuses[-1].last_error is None


# ------------------------------------------------------------------------------ preparer


def test_the_preparer_process_prepares_what_this_process_does(tube: Tube) -> None:
    payload = tube_to_json(tube)
    got: list[Any] = []
    ready = threading.Event()

    def on_ready(prepared: Any) -> None:
        got.append(prepared)
        ready.set()

    here = prepare_tube(payload, "here")
    with TubePreparer(on_ready) as preparer:
        preparer.submit(payload, "there")
        assert ready.wait(60.0)
        ready.clear()
        there = got[-1]
        assert there.error is None and there.tube_id == here.tube_id == tube.id()
        assert (there.n_steps, there.duration) == (here.n_steps, here.duration)
        for name in ("mean", "covariance", "precision", "sigma_min", "speed"):
            np.testing.assert_array_equal(getattr(there.data, name), getattr(here.data, name))
        assert not there.data.mean.flags.writeable and not there.data.precision.flags.writeable
        preparer.submit(b'{"schema": "pft.tube/1"', "garbage")
        assert ready.wait(60.0)
        ready.clear()
        assert got[-1].data is None and got[-1].error.startswith("garbage: invalid JSON")
        pid = preparer.pid
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 30.0
        while preparer.restarts == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert preparer.restarts == 1 and preparer.pid != pid
        preparer.submit(payload, "restarted")
        assert ready.wait(60.0)
        assert got[-1].tube_id == tube.id()
