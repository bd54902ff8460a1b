"""``pft demo --view``: the whole demo with the web view, watched in a headless Chromium.

The demo starts the view as a fourth process and prints its address and its bus's; the page
shows the executor tracking and the tool's executed path (green while inside the tube);
``pft status --once`` on the demo's bus prints its mode; the demo still succeeds, and the view
stops cleanly with the others.
"""

from __future__ import annotations

import io
import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from executor.state import MODES
from pft.launcher import pft_command
from pft.view.app import MEAN_COLOUR

CHROMIUM = Path("/usr/bin/chromium")


def colour_pixels(png: bytes, colours, tolerance: int = 30) -> int:
    """Pixels left of the panel within ``tolerance`` of one of ``colours`` (sRGB)."""
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    a = a[:, : int(a.shape[1] * 0.72)]
    near = np.zeros(a.shape[:2], dtype=bool)
    for colour in colours:
        near |= np.all(np.abs(a - np.array(colour)) <= tolerance, axis=-1)
    return int(np.count_nonzero(near))


def path_pixels(png: bytes) -> int:
    """Pixels of the executed path's colours inside the tube (its first four bins), left of
    the panel; the gizmos' lighter green is not among them."""
    from PIL import Image

    from pft.view.tube_mesh import bin_colour

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    a = a[:, : int(a.shape[1] * 0.72)]
    inside = np.zeros(a.shape[:2], dtype=bool)
    for k in range(4):
        inside |= np.all(np.abs(a - np.array(bin_colour(k))) <= 30, axis=-1)
    return int(np.count_nonzero(inside))


@pytest.mark.slow
def test_demo_with_the_view(tmp_path: Path):
    from playwright.sync_api import sync_playwright

    if not CHROMIUM.exists():
        pytest.fail("this test needs Debian's chromium (apt-get install -y chromium)")
    out = tmp_path / "out"
    demo = subprocess.Popen(
        pft_command(
            "demo", "--view", "--view-port", "0", "--out", str(out), "--no-progress",
            "--no-record", "--timeout", "240", "--time-scale", "1",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )  # fmt: skip
    lines: list[str] = []
    try:
        assert demo.stdout is not None
        url = endpoint = None
        for line in demo.stdout:
            lines.append(line)
            if line.startswith("demo: bus on "):
                endpoint = line.split()[3]
            if line.startswith("view: http"):
                url = line.split()[1]
                break
        assert url is not None and endpoint is not None, "".join(lines)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM))
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                page.get_by_text("mode tracking").wait_for(timeout=90_000)
                page.get_by_text("learner up · executor up · robot up").wait_for(timeout=30_000)
                # while the demo runs (it may end while the page settles): pft status --once
                # prints its mode
                status = subprocess.run(
                    pft_command("status", "--once", "--connect", endpoint),
                    capture_output=True,
                    text=True,
                    timeout=60,
                    check=False,
                )
                assert status.returncode == 0, status.stderr
                (line,) = status.stdout.splitlines()
                # the mode of the running demo, whichever it is (a late tick on a loaded
                # machine makes it decelerating for a moment)
                assert line.startswith("athlete t=") and line.split()[3] in MODES, line
                assert line.endswith("| learner up, executor up, robot up")
                # until the page's lighting has settled (the mean's exact blue shows; a
                # loaded machine takes a while), then the path's own colours must show
                deadline = time.monotonic() + 90.0
                green = mean = 0
                while time.monotonic() < deadline and (green < 30 or mean < 20):
                    time.sleep(1.0)
                    shot = page.screenshot(timeout=90_000)
                    green = path_pixels(shot)
                    mean = colour_pixels(shot, [MEAN_COLOUR])
                (tmp_path / "demo_view.png").write_bytes(shot)
                assert green >= 30, f"no executed path in {tmp_path / 'demo_view.png'}"
            finally:
                browser.close()
        rest, _ = demo.communicate(timeout=200)
        lines.append(rest)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, "".join(lines)
    report = json.loads((out / "report.json").read_text())
    assert report["success"] is True
    (view,) = [p for p in report["processes"] if p["role"] == "view"]
    assert view["exit_code"] == 0 and view["stop_time_s"] <= 2.0
