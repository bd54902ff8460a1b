"""The web view's controls against a real ``pft learner`` on loopback, without a browser.

The view runs in this process (its viser server on a free port, its own Zenoh session as a
client of the test's router); a gizmo's release and the "Use this set" button are driven by
calling the callbacks the page's events call. A dragged object reaches the learner as a new
environment and comes back as a new tube made for it; choosing the other demonstration set
puts that set's tube on the tube key.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from processes import Samples

import robot_models
from learner.io.environment_file import environment_from_json, write_environment
from learner.io.tube_file import tube_from_json
from pft import bus
from pft.sim import box_task
from pft.view.app import ViewApp, ViewSettings

ROBOT = "ur5"


@dataclass
class Release:
    """What viser hands a gizmo's callback when the user lets go (the fields the view reads)."""

    target: Any
    phase: str = "end"
    client: Any = None
    client_id: Any = None


def frames_until(app: ViewApp, done, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        app.frame()
        if done():
            return
        time.sleep(0.04)
    raise AssertionError(f"not within {timeout} s")


def first_tube(tubes: Samples, wanted, timeout: float):
    """The first tube put on the key that is ``wanted`` (a predicate on the decoded tube)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for raw in list(tubes.items):
            tube = tube_from_json(raw, "pft/ur5/tube")
            if wanted(tube):
                return tube
        time.sleep(0.1)
    raise AssertionError(f"no such tube among the {len(tubes.items)} put within {timeout} s")


@pytest.mark.slow
def test_drag_relearns_and_another_set_is_sent(system, tmp_path: Path):
    demos = tmp_path / "demos"
    box_task.write_set(demos, 5, 3, ROBOT)
    (label,) = [p.name for p in demos.iterdir()]
    other = f"{label}_again"
    shutil.copytree(demos / label, demos / other)
    env = box_task.random_environment(np.random.default_rng([3, 17]), ROBOT)
    write_environment(tmp_path / "env.json", env)
    tubes = Samples(system.session, f"pft/{ROBOT}/tube")
    environments = Samples(system.session, f"pft/{ROBOT}/environment")
    system.start(
        "learner",
        system.client(
            "learner", "--robot", ROBOT, "--demos", str(demos), "--label", label,
            "--environment", str(tmp_path / "env.json"), "--no-progress",
        ),
    )  # fmt: skip
    system.wait_alive(["learner"], robot=ROBOT, timeout=120.0)

    robot = robot_models.load(ROBOT)
    settings = ViewSettings(port=0, labels=(other,))
    with bus.open_session(bus.loopback(system.port)) as session:
        app = ViewApp(robot, session, settings)
        try:
            frames_until(app, lambda: app._tube is not None, 30.0)  # the start-up query
            first = app._tube
            assert first.label == label
            assert app.sets_folder.visible and set(app.set_dropdown.options) == {label, other}

            # release the box's gizmo 5 cm further along x: the learner gets the environment
            gizmo = next(h for h in app._environment_handles if h.name == "/environment/box")
            moved = np.asarray(gizmo.position, dtype=float) + np.array([0.05, 0.0, 0.0])
            gizmo.position = moved
            for callback in gizmo._impl_aux.update_cb:
                callback(Release(target=gizmo))
            (payload,) = environments.wait(1, timeout=10.0)
            sent = environment_from_json(payload, "sent")
            np.testing.assert_allclose(sent.positions["box"], moved, atol=1e-9)
            np.testing.assert_allclose(sent.positions["platform"], env.positions["platform"])
            # ... and the tube made for it comes back, and is drawn
            relearned = first_tube(
                tubes, lambda t: np.allclose(t.environment.positions["box"], moved), 60.0
            )
            assert relearned.label == label and relearned.id() != first.id()
            frames_until(app, lambda: app._tube.id() == relearned.id(), 10.0)

            # choose the other set: its tube (for the current environment) goes on the key
            app.set_dropdown.value = other
            app._use_set()
            chosen = first_tube(tubes, lambda t: t.label == other, 60.0)
            np.testing.assert_allclose(chosen.environment.positions["box"], moved, atol=1e-9)
            frames_until(app, lambda: app._tube.label == other, 10.0)
        finally:
            app.close()
    system.stop_cleanly("learner", within=2.0)
