"""The executor daemon as a real process on a real Zenoh bus on loopback."""

import json
import threading
import time

import numpy as np
import pytest

import robot_models
from learner.construction import learn_pft
from learner.io.tube_file import tube_to_json
from pft import codec
from pft.sim import box_task
from pft.sim.plant import Plant


class Inbox:
    """Statuses and commands the daemon puts, decoded in the test thread."""

    def __init__(self, session):
        self.lock = threading.Lock()
        self.statuses = []
        self.commands = []
        self.subs = [
            session.declare_subscriber("pft/athlete/status", self._status),
            session.declare_subscriber("pft/athlete/command", self._command),
        ]

    def _status(self, sample):
        with self.lock:
            self.statuses.append(sample.payload.to_bytes())

    def _command(self, sample):
        with self.lock:
            self.commands.append((time.monotonic(), sample.payload.to_bytes()))

    def wait_status(self, predicate, timeout=20.0):
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            with self.lock:
                batch = self.statuses[seen:]
                seen = len(self.statuses)
            for raw in batch:
                msg = codec.decode_status(raw)
                if predicate(msg):
                    return msg
            time.sleep(0.02)
        last = codec.decode_status(self.statuses[-1]) if self.statuses else None
        raise AssertionError(f"no matching status; last: {last}")


@pytest.fixture(scope="module")
def task():
    demos = box_task.generate(5, 1)
    env = box_task.random_environment(np.random.default_rng(5))
    return env, learn_pft(demos, env)


@pytest.fixture
def daemon(system):
    """The executor daemon, a client of this test's router: (session, inbox, system)."""
    inbox = Inbox(system.session)
    system.start("executor", system.client("executor"))
    system.wait_alive(["executor"], timeout=30.0)
    yield system.session, inbox, system
    system.stop_cleanly("executor", within=2.0)


def test_idle_without_a_tube(daemon):
    _, inbox, _ = daemon
    msg = inbox.wait_status(lambda m: True)
    assert msg.status.mode == "idle"
    assert msg.status.last_error == "waiting for a tube"
    assert msg.extra["tubes"] == 0


def test_malformed_tubes_are_rejected_and_the_daemon_goes_on(daemon, task):
    session, inbox, system = daemon
    _, tube = task
    # the daemon is alive once its tube subscription is declared; the router may still be taking
    # that declaration from the preparer's own session, so the first put is repeated until seen
    for _ in range(10):
        session.put("pft/athlete/tube", b'{"schema": "pft.tube/1", "label": ')
        try:
            msg = inbox.wait_status(lambda m: m.extra.get("tubes_rejected", 0) >= 1, timeout=2.0)
            break
        except AssertionError:
            continue
    else:
        raise AssertionError("the daemon counted none of 10 malformed tubes")
    first = msg.extra["tubes_rejected"]
    assert msg.status.mode == "idle"
    assert msg.status.last_error.startswith("tube rejected, keeping no tube: pft tube: ")
    assert "invalid JSON" in msg.extra["tube_rejected"]

    obj = json.loads(tube_to_json(tube))
    obj["covariance"][7] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]
    session.put("pft/athlete/tube", json.dumps(obj).encode())
    msg = inbox.wait_status(lambda m: m.extra.get("tubes_rejected") == first + 1)
    assert "covariance" in msg.extra["tube_rejected"] and "7" in msg.extra["tube_rejected"]
    assert msg.extra["tubes"] == 0 and system.running("executor")

    # a valid tube is then accepted
    session.put("pft/athlete/tube", tube_to_json(tube))
    msg = inbox.wait_status(lambda m: m.extra.get("tubes") == 1)
    assert msg.status.tube_id == tube.id()
    assert msg.status.last_error == "waiting for the robot's state"
    assert "covariance" in msg.extra["tube_rejected"]


class Loop:
    """This test as the robot: a plant in the loop, one state put per command received."""

    def __init__(self, session, inbox, env):
        self.robot = robot_models.load("athlete")
        scene = box_task.scene_for("athlete")
        self.plant = Plant(
            self.robot,
            self.robot.configurations[scene.configuration],
            box=env.positions["box"],
            platform=env.positions["platform"],
            box_height=scene.box_height,
        )
        self.session = session
        self.inbox = inbox

    def put_state(self):
        state = self.plant.state
        self.session.put("pft/athlete/state", codec.encode_state(state))
        return state

    def command_for(self, stamp, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.inbox.lock:
                batch = list(self.inbox.commands)
            for _, raw in reversed(batch):
                cmd = codec.decode_command(raw)
                if cmd.stamp >= stamp - 1e-9:
                    return cmd
            time.sleep(0.002)
        raise AssertionError(f"no command answering the state of stamp {stamp}")

    def run(self, ticks):
        commands = []
        for _ in range(ticks):
            state = self.put_state()
            command = self.command_for(state.stamp)
            commands.append(command)
            self.plant.step(command, 0.02)
        return commands


def following(daemon, task):
    """The daemon following the task's tube, and the robot's loop (no state put yet)."""
    session, inbox, _ = daemon
    env, tube = task
    session.put("pft/athlete/tube", tube_to_json(tube))
    inbox.wait_status(lambda m: m.extra.get("tubes") == 1)
    return Loop(session, inbox, env)


def test_stale_state_brakes_within_limits_and_resumes(daemon, task):
    session, inbox, system = daemon
    _, tube = task
    loop = following(daemon, task)
    loop.run(60)
    with inbox.lock:
        n_before = len(inbox.commands)
    # the robot falls silent: after 100 ms the daemon brakes and says why
    msg = inbox.wait_status(
        lambda m: (
            m.status.mode == "decelerating"
            and (m.status.last_error or "").startswith("state stale")
        )
    )
    assert msg.status.last_error.startswith("state stale: newest is ")
    age_ms = float(msg.status.last_error.split("newest is ")[1].split(" ms")[0])
    assert age_ms > 100.0
    time.sleep(1.0)  # braking from at most 0.5 rad/s at >= 0.6 rad/s^2 takes < 0.9 s
    with inbox.lock:
        braking = [codec.decode_command(raw) for _, raw in inbox.commands[n_before:]]
    assert len(braking) >= 20
    lim = loop.robot.limits
    a_dt = np.asarray(lim.a_max) * 0.02
    v = np.array([c.v_target for c in braking])
    q = np.array([c.q_target for c in braking])
    assert np.all(np.abs(np.diff(v, axis=0)) <= a_dt + 1e-12)
    assert np.all(np.abs(v[1:]) <= np.abs(v[:-1]) + 1e-12)
    assert np.all(v[-1] == 0.0)
    assert np.all((q >= np.asarray(lim.q_min)) & (q <= np.asarray(lim.q_max)))
    # a malformed state is counted and changes nothing
    session.put("pft/athlete/state", b"PFTs" + b"\x00" * 30)
    msg = inbox.wait_status(lambda m: m.extra.get("states_rejected") == 1)
    assert msg.status.mode == "decelerating" and msg.extra["states"] == 60
    # the robot speaks again: the daemon resumes from the measured state
    loop.run(5)
    msg = inbox.wait_status(lambda m: m.extra["states"] == 65)
    assert msg.status.tube_id == tube.id()
    assert msg.status.last_error is None or "stale" not in msg.status.last_error
    assert system.running("executor")


def test_a_new_tube_replaces_the_current_one_without_a_jump(daemon, task):
    session, inbox, _ = daemon
    loop = following(daemon, task)
    before = loop.run(80)
    moved = box_task.random_environment(np.random.default_rng(9))
    other = learn_pft(box_task.generate(5, 1), moved)
    session.put("pft/athlete/tube", tube_to_json(other))
    inbox.wait_status(lambda m: m.extra.get("tubes") == 2)
    after = loop.run(20)
    lim = loop.robot.limits
    step = np.abs(after[0].q_target - before[-1].q_target)
    assert np.all(step <= np.asarray(lim.v_max) * 0.02 * 1.5 + 1e-9)
    msg = inbox.wait_status(lambda m: m.status.tube_id == other.id())
    assert msg.extra["tubes"] == 2
