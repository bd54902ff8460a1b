"""Via-points on the bus: the learner service, a real process on a real Zenoh bus on loopback,
conditions its tube on the environment message's ``"via"`` and rejects a malformed one."""

import json
import time

import numpy as np
import pytest
from processes import Samples, query

from learner.io.environment_file import environment_to_obj, write_environment
from learner.io.tube_file import tube_from_json
from pft.sim import box_task


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("learner_via")
    box_task.write_set(root / "demos", 5, seed=1)
    env = box_task.random_environment(np.random.default_rng(5))
    write_environment(root / "env.json", env)
    return root, env


def _sd(tube):
    return np.sqrt(np.linalg.eigvalsh(tube.covariance)[:, -1])


def test_via_points_on_the_bus(scene, system):
    root, env = scene
    session = system.session
    tubes = Samples(session, "pft/athlete/tube")
    argv = system.client("learner", "--demos", str(root / "demos"), "--no-progress",
                         "--environment", str(root / "env.json"))  # fmt: skip
    system.start("learner", argv)
    system.wait_alive(["learner"], timeout=60.0)
    plain = tube_from_json(tubes.wait(1, timeout=30.0)[0], "published")
    floor = float(np.sqrt(np.min(np.linalg.eigvalsh(plain.covariance))))
    sd = _sd(plain)
    s = int(np.argmax(sd))
    assert sd[s] > 3 * floor
    w, v = np.linalg.eigh(plain.covariance[s])
    point = plain.mean[s] + 1.5 * np.sqrt(w[-1]) * v[:, -1]
    phase = s / (plain.n_steps - 1)
    obj = environment_to_obj(env)

    # 1. an environment with a via-point: the tube is conditioned on it and re-published
    obj["via"] = [{"phase": phase, "point": point.tolist()}]
    session.put("pft/athlete/environment", json.dumps(obj).encode())
    got = tubes.wait(2, timeout=30.0)
    via = tube_from_json(got[1], "conditioned")
    np.testing.assert_allclose(via.mean[s], point, atol=1e-3 * floor)
    assert _sd(via)[s] == pytest.approx(floor, rel=1e-6)
    assert np.all(_sd(via) <= sd * (1 + 1e-9))
    assert via.key_steps == plain.key_steps and via.label == plain.label

    # 2. a query may carry via-points too; the current tube stays the conditioned one
    obj["via"] = [{"phase": 1.0, "point": plain.mean[-1].tolist()}]
    answer = query(session, "pft/athlete/tube", json.dumps(obj).encode())
    assert answer[0][0] == "ok"
    goal = tube_from_json(answer[0][1], "answer")
    np.testing.assert_allclose(goal.mean[-1], plain.mean[-1], atol=1e-3 * floor)
    assert query(session, "pft/athlete/tube") == [("ok", got[1])]
    obj["via"] = [{"phase": 0.5, "point": [1, 2]}]
    bad = query(session, "pft/athlete/tube", json.dumps(obj).encode())
    assert bad == [("err", "query payload: via[0]: point is [1.0, 2.0], expected 3 finite "
                    "numbers (the tube is 3-D)")]  # fmt: skip

    # 3. a malformed via is rejected with the reason; the service keeps the tube and serves
    obj["via"] = [{"phase": 2, "point": point.tolist()}]
    session.put("pft/athlete/environment", json.dumps(obj).encode())
    system.wait_for_output(
        "learner", "pft/athlete/environment: via[0]: phase must be in [0, 1], got 2", timeout=10.0
    )
    time.sleep(1.2)  # past the rejection log's one line a second
    far = (plain.mean[s] + 100 * sd[s] * v[:, -1]).tolist()
    obj["via"] = [{"phase": phase, "point": far}]
    session.put("pft/athlete/environment", json.dumps(obj).encode())
    system.wait_for_output(
        "learner", "pft/athlete/environment: via[0]: outside the demonstrations' support",
        timeout=10.0,
    )  # fmt: skip
    assert len(tubes.items) == 2
    assert query(session, "pft/athlete/tube") == [("ok", got[1])]
    assert system.running("learner")

    # 4. and it still adapts: the environment without via gives back the plain tube's path
    del obj["via"]
    session.put("pft/athlete/environment", json.dumps(obj).encode())
    again = tube_from_json(tubes.wait(3, timeout=30.0)[2], "plain again")
    np.testing.assert_allclose(again.mean, plain.mean, atol=1e-9)
    system.stop_cleanly("learner", within=2.0)
    assert "environment rejected, the current tube stays" in system.output("learner")
