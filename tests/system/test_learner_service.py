"""The learner service as a real process on a real Zenoh bus on loopback."""

import json
import time

import numpy as np
import pytest
from processes import Samples, query

from learner.io.environment_file import environment_to_json, write_environment
from learner.io.tube_file import tube_from_json
from pft import bus
from pft.sim import box_task


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("learner_service")
    box_task.write_set(root / "demos", 5, seed=1)
    rng = np.random.default_rng(5)
    first = box_task.random_environment(rng)
    second = box_task.random_environment(rng)
    write_environment(root / "env.json", first)
    return root, first, second


def start_learner(system, root, *extra):
    """``pft learner`` of the demonstrations in ``root``, a client of the system's router."""
    argv = system.client("learner", "--demos", str(root / "demos"), "--no-progress", *extra)
    system.start("learner", argv)


def test_publishes_adapts_answers_and_stops(scene, system):
    root, first, second = scene
    session = system.session
    tubes = Samples(session, "pft/athlete/tube")
    start_learner(system, root, "--environment", str(root / "env.json"))
    system.wait_alive(["learner"], timeout=30.0)
    # 1. the tube for the initial environment is published once
    got = tubes.wait(1, timeout=20.0)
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
    got = tubes.wait(2, timeout=20.0)
    new = tube_from_json(got[1], "republished")
    np.testing.assert_allclose(new.environment.positions["box"], second.positions["box"])

    # 6. a malformed environment is rejected; the service keeps serving the last tube
    session.put("pft/athlete/environment", b'{"box": "here"}')
    time.sleep(0.5)
    assert query(session, "pft/athlete/tube") == [("ok", got[1])]
    assert len(tubes.items) == 2
    assert system.running("learner")
    system.stop_cleanly("learner", within=2.0)
    assert "environment rejected, the current tube stays" in system.output("learner")


def test_waits_for_an_environment_then_publishes(scene, system):
    root, first, _ = scene
    session = system.session
    tubes = Samples(session, "pft/athlete/tube")
    start_learner(system, root)

    def error_reply():
        answer = query(session, "pft/athlete/tube")
        return answer if answer and answer[0][0] == "err" else None

    answer = system.wait_for(error_reply, timeout=30.0, what="an error reply", interval=0.2)
    assert answer == [("err", "no tube yet: no environment has been received")]
    # not "alive" before it serves a tube
    assert "learner" not in bus.alive_roles(session, "athlete", 0.3)
    session.put("pft/athlete/environment", environment_to_json(first))
    got = tubes.wait(1, timeout=20.0)
    obj = json.loads(got[0])
    assert obj["schema"] == "pft.tube/1"
    system.wait_alive(["learner"], timeout=10.0)
    system.stop_cleanly("learner", within=2.0)


def test_stops_on_sigterm_while_learning(scene, system):
    root, _, _ = scene
    start_learner(system, root, "--environment", str(root / "env.json"))
    # the signal handler is in place once this line is logged
    system.wait_for_output("learner", "learning the motion models", timeout=30.0)
    system.stop_cleanly("learner", within=2.0)
