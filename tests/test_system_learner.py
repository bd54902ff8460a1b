"""The learner service as a real process on a real Zenoh bus on loopback."""

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from learner import bus, sim3d
from learner.environment_file import environment_to_json, write_environment
from learner.tube import tube_from_json


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("learner_service")
    sim3d.write_set(root / "demos", 5, seed=1)
    rng = np.random.default_rng(5)
    first = sim3d.random_environment(rng)
    second = sim3d.random_environment(rng)
    write_environment(root / "env.json", first)
    return root, first, second


class Tubes:
    def __init__(self, session):
        self.items = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber("pft/athlete/tube", self._on)

    def _on(self, sample):
        with self.lock:
            self.items.append(sample.payload.to_bytes())

    def wait(self, n, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if len(self.items) >= n:
                    return list(self.items)
            time.sleep(0.02)
        raise AssertionError(f"{n} tubes expected, got {len(self.items)}")


def start_learner(root, port, *extra):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "learner.cli",
            "learner",
            "--demos",
            str(root / "demos"),
            "--no-progress",
            "--mode",
            "client",
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--no-multicast",
            "--connect-timeout",
            "10",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


def query(session, selector, payload=None):
    out = []
    for reply in session.get(selector, payload=payload, timeout=10.0):
        if reply.ok is not None:
            out.append(("ok", reply.ok.payload.to_bytes()))
        else:
            out.append(("err", reply.err.payload.to_string()))
    return out


def stop(proc):
    proc.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    code = proc.wait(timeout=10)
    return code, time.monotonic() - t0


def test_publishes_adapts_answers_and_stops(scene):
    root, first, second = scene
    port = bus.free_tcp_port()
    with bus.open_session(bus.loopback(port, mode="router", listen=True)) as session:
        tubes = Tubes(session)
        proc = start_learner(root, port, "--environment", str(root / "env.json"))
        try:
            assert bus.wait_alive(session, "athlete", ["learner"], timeout=30.0) == set()
            # 1. the tube for the initial environment is published once
            got = tubes.wait(1)
            tube = tube_from_json(got[0], "published")
            assert tube.label == "box_to_platform" and tube.dim == 3
            np.testing.assert_allclose(tube.environment.positions["box"], first.positions["box"])
            current_id = tube.id()

            # 2. a query answers the current tube, byte for byte
            assert query(session, "pft/athlete/tube") == [("ok", got[0])]

            # 3. a query with an environment answers that environment's tube ...
            answer = query(session, "pft/athlete/tube", environment_to_json(second))
            assert answer[0][0] == "ok"
            other = tube_from_json(answer[0][1], "answer")
            np.testing.assert_allclose(other.environment.positions["box"], second.positions["box"])
            assert other.id() != current_id
            # ... and leaves the current one unchanged
            assert query(session, "pft/athlete/tube") == [("ok", got[0])]

            # 4. errors are error replies that name the problem
            assert query(session, "pft/athlete/tube?label=wave") == [
                ("err", "unknown motion label 'wave'; available: box_to_platform")
            ]
            bad = query(session, "pft/athlete/tube", b'{"box": [1, 2]')
            assert bad[0][0] == "err" and "invalid JSON" in bad[0][1]

            # 5. a new environment on the bus: re-adapted and re-published
            session.put("pft/athlete/environment", environment_to_json(second))
            got = tubes.wait(2)
            new = tube_from_json(got[1], "republished")
            np.testing.assert_allclose(new.environment.positions["box"], second.positions["box"])

            # 6. a malformed environment is rejected; the service keeps serving the last tube
            session.put("pft/athlete/environment", b'{"box": "here"}')
            time.sleep(0.5)
            assert query(session, "pft/athlete/tube") == [("ok", got[1])]
            assert len(tubes.items) == 2
            assert proc.poll() is None
        finally:
            code, took = stop(proc)
        assert code == 0 and took < 2.0
        log = proc.stdout.read().decode()
        assert "environment rejected, the current tube stays" in log


def test_waits_for_an_environment_then_publishes(scene):
    root, first, _ = scene
    port = bus.free_tcp_port()
    with bus.open_session(bus.loopback(port, mode="router", listen=True)) as session:
        tubes = Tubes(session)
        proc = start_learner(root, port)
        try:
            deadline = time.monotonic() + 30.0
            answer = []
            while time.monotonic() < deadline:
                answer = query(session, "pft/athlete/tube")
                if answer and answer[0][0] == "err":
                    break
                time.sleep(0.2)
            assert answer == [("err", "no tube yet: no environment has been received")]
            # not "alive" before it serves a tube
            assert "learner" not in bus.alive_roles(session, "athlete", 0.3)
            session.put("pft/athlete/environment", environment_to_json(first))
            got = tubes.wait(1)
            obj = json.loads(got[0])
            assert obj["schema"] == "pft.tube/1"
            assert bus.wait_alive(session, "athlete", ["learner"], timeout=10.0) == set()
        finally:
            code, took = stop(proc)
        assert code == 0 and took < 2.0


def test_stops_on_sigterm_while_learning(scene):
    root, _, _ = scene
    port = bus.free_tcp_port()
    with bus.open_session(bus.loopback(port, mode="router", listen=True)):
        proc = start_learner(root, port, "--environment", str(root / "env.json"))
        lines = []
        for raw in proc.stdout:  # the signal handler is in place once this line is logged
            lines.append(raw.decode())
            if "learning the motion models" in lines[-1]:
                break
        code, took = stop(proc)
    assert any("learning the motion models" in line for line in lines)
    assert code == 0
    assert took < 2.0
