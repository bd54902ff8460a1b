"""The web view (``pft view``) in a real headless Chromium, against real processes on loopback.

Debian's ``chromium`` (``/usr/bin/chromium``, software WebGL) is driven by Playwright; no
browser is downloaded. The page must load from the view alone (every request it makes goes to
the view's own address), draw the UR5 and the tube (screenshot pixel statistics against a
reference taken once and looked at), and its buttons must act through the bus: "Push the arm"
reaches the simulator, "Pause" puts the pause key.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from processes import Samples

ROBOT = "ur5"
VIEWPORT = {"width": 1280, "height": 800}
CHROMIUM = Path("/usr/bin/chromium")

# Measured once on a screenshot of this scene (looked at: the UR5 at its ready pose over the
# box, the tube's dashed blue mean and its ellipsoids from the box to the platform). Per colour
# class: the fraction of the image's pixels left of the panel, and their centroid as fractions
# of the image's width and height.
REFERENCE = {
    "tube": (0.0070, (0.467, 0.506)),
    "robot": (0.0301, (0.389, 0.420)),
    "box": (0.0129, (0.445, 0.679)),
}


def pixel_classes(png: bytes) -> dict[str, tuple[float, tuple[float, float] | None]]:
    """Fraction and centroid of the tube's blue, the robot's grey and the box's brown pixels."""
    import io

    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = a.shape
    a = a[:, : int(w * 0.72)]  # left of the panel
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    spread = a.max(-1) - a.min(-1)
    mean = a.mean(-1)
    classes = {
        "tube": (b > r + 50) & (b > g + 20),
        "robot": (spread < 30) & (mean > 60) & (mean < 200),
        "box": (r > g + 25) & (g > b + 15) & (r < 230),
    }
    out: dict[str, tuple[float, tuple[float, float] | None]] = {}
    for name, mask in classes.items():
        ys, xs = np.nonzero(mask)
        centroid = (float(xs.mean() / w), float(ys.mean() / h)) if len(xs) else None
        out[name] = (float(mask.mean()), centroid)
    return out


def near_reference(stats: dict[str, tuple[float, tuple[float, float] | None]]) -> list[str]:
    """What differs from :data:`REFERENCE` (empty: the picture matches)."""
    wrong = []
    for name, (fraction, centroid) in REFERENCE.items():
        got, where = stats[name]
        if not 0.5 * fraction <= got <= 2.0 * fraction:
            wrong.append(f"{name}: {got:.4f} of the pixels, reference {fraction:.4f}")
        elif where is None or max(abs(where[0] - centroid[0]), abs(where[1] - centroid[1])) > 0.06:
            wrong.append(f"{name}: centroid {where}, reference {centroid}")
    return wrong


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The UR5's box-to-platform demonstrations, a scene and the learner's tube for it."""
    from learner.io.environment_file import write_environment
    from learner.io.tube_file import write_tube
    from pft.services.learner import MotionModels
    from pft.sim import box_task

    out = tmp_path_factory.mktemp("ur5_scene")
    box_task.write_set(out / "demos", 5, 3, ROBOT)
    env = box_task.random_environment(np.random.default_rng([3, 17]), ROBOT)
    write_environment(out / "env.json", env)
    models = MotionModels.learn(out / "demos", progress=False)
    write_tube(out / "tube.json", models.tube(models.labels[0], env))
    return out


def view_url(system, name: str = "view", timeout: float = 60.0) -> str:
    """The address ``pft view`` prints once it serves."""
    system.wait_for_output(name, "pft view: http", timeout=timeout)
    for line in system.output(name).splitlines():
        if line.startswith("pft view: http"):
            return line.split()[2]
    raise AssertionError("no address in the view's output")


def sim_facts(session) -> dict:
    for reply in session.get(f"pft/{ROBOT}/sim", timeout=5.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    raise AssertionError("no facts from pft sim")


def launch(playwright):
    if not CHROMIUM.exists():
        pytest.fail("this test needs Debian's chromium (apt-get install -y chromium)")
    return playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True)


@pytest.mark.slow
def test_page_draws_robot_and_tube_and_its_push_reaches_the_simulator(system, scene, tmp_path):
    from playwright.sync_api import sync_playwright

    session = system.session
    tube = (scene / "tube.json").read_bytes()

    def answer(query):  # the learner's queryable: a view that asks at start gets the tube
        query.reply(f"pft/{ROBOT}/tube", tube)
        query.drop()

    learner = session.declare_queryable(f"pft/{ROBOT}/tube", answer)
    env = str(scene / "env.json")
    system.start("sim", system.client("sim", "--robot", ROBOT, "--environment", env))
    system.start("view", system.client("view", "--robot", ROBOT, "--port", "0"))
    system.wait_alive(["robot"], robot=ROBOT, timeout=60.0)
    url = view_url(system)
    session.put(f"pft/{ROBOT}/tube", tube)  # as the learner puts it
    pauses = Samples(session, f"pft/{ROBOT}/pause")

    with sync_playwright() as playwright:
        browser = launch(playwright)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            requests: list[str] = []
            page.on("request", lambda request: requests.append(request.url))
            page.goto(url)
            page.get_by_text("robot up").wait_for(timeout=90_000)
            page.get_by_text("tube ").first.wait_for(timeout=90_000)

            # the robot and the tube are drawn: the picture settles to the reference
            deadline = time.monotonic() + 60.0
            wrong = ["no screenshot yet"]
            while wrong and time.monotonic() < deadline:
                time.sleep(1.0)
                shot = page.screenshot(timeout=90_000)
                wrong = near_reference(pixel_classes(shot))
            (tmp_path / "view.png").write_bytes(shot)
            assert not wrong, f"screenshot {tmp_path / 'view.png'} differs: {wrong}"

            # the push button reaches the simulator through the bus
            assert sim_facts(session)["pushes_applied"] == 0
            page.get_by_role("button", name="Push the arm").click()
            deadline = time.monotonic() + 10.0
            while sim_facts(session)["pushes_applied"] < 1 and time.monotonic() < deadline:
                time.sleep(0.2)
            assert sim_facts(session)["pushes_applied"] == 1
            assert "applied push tool_force" in system.output("sim")

            # pause puts the pause key (no executor runs here: nobody is paused yet)
            page.get_by_role("button", name="Pause").click()
            (payload,) = pauses.wait(1, timeout=10.0)
            assert json.loads(payload) == {"schema": "pft.pause/1", "paused": True}
        finally:
            browser.close()

    # the page came from the view alone: nothing was fetched from anywhere else
    learner.undeclare()
    foreign = [u for u in requests if not u.startswith((url, "blob:" + url, "data:"))]
    assert not foreign, f"the page fetched {foreign}"
    system.stop_cleanly("view", within=2.0)
