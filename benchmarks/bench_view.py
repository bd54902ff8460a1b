"""The web view's cost to the control loop: executor tick p99 with and without a viewer.

What runs, all on this machine's loopback (scouting off), per phase: a fresh ``pft sim``
(ATHLETE, real time, 50 Hz, the box-to-platform scene) and ``pft executor`` (the MPC daemon),
the task's tube put on ``pft/athlete/tube`` as the learner sends it; figures are taken from the
executor's statuses for ``seconds`` once it tracks. The phases:

1. ``none``: no viewer;
2. ``view``: ``pft view`` runs (drawing into its server at 25 frames a second), no browser;
3. ``view+browser``: the same with Debian's headless Chromium showing the page (software
   WebGL: on this 2-core machine the browser's rendering competes with the controller for the
   CPU, which is what a viewer on the robot's own computer costs);
4. ``none again``: no viewer, to show how much the figures drift between phases.

The machine's 1-minute load average at the start and end of each phase is in the JSON: other
work on the machine moves these figures as much as the viewer does.

Figures per phase: the controller's tick time (``tick_time_ms``: linearise, update, solve,
check) and the daemon's time from a state's arrival to its command (``extra.daemon_ms``), each
median / p99 / max, and commands per second; with a browser, the frames the view drew per
second and the states it skipped (from its panel).

    python -m benchmarks bench_view                      # 30 s per phase
    PFT_VIEW_SECONDS=10 python -m benchmarks bench_view  # a quick look
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any, Final

import numpy as np

from benchmarks.common import print_table, run_timed, write_json
from pft import codec
from pft.launcher import LoopbackSystem

DEFAULT_SECONDS: Final = 30.0
ROBOT: Final = "athlete"
CHROMIUM: Final = Path("/usr/bin/chromium")
PHASES: Final = ("none", "view", "view+browser", "none again")


def _scene(folder: Path) -> tuple[Path, bytes]:
    """The task's environment file and its tube (learned here, as the learner would)."""
    from learner.io.environment_file import write_environment
    from learner.io.tube_file import tube_to_json
    from pft.services.learner import MotionModels
    from pft.sim import box_task

    box_task.write_set(folder / "demos", 5, 3, ROBOT)
    env = box_task.random_environment(np.random.default_rng([3, 17]), ROBOT)
    write_environment(folder / "env.json", env)
    models = MotionModels.learn(folder / "demos", progress=False)
    return folder / "env.json", tube_to_json(models.tube(models.labels[0], env))


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"median_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan"), "n": 0}
    return {
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
        "n": int(a.size),
    }


def _drawn(page: Any) -> tuple[int, int] | None:
    """(states received, states drawn) from the view's panel."""
    match = re.search(r"states (\d+), drawn (\d+)", page.inner_text("body"))
    return None if match is None else (int(match.group(1)), int(match.group(2)))


def _phase(
    system: LoopbackSystem, phase: str, env: Path, tube: bytes, seconds: float
) -> dict[str, Any]:
    session = system.session
    statuses: list[bytes] = []
    sub = session.declare_subscriber(
        f"pft/{ROBOT}/status", lambda s: statuses.append(s.payload.to_bytes())
    )

    def answer(query: Any) -> None:  # as the learner answers the executor's start-up query
        query.reply(f"pft/{ROBOT}/tube", tube)
        query.drop()

    queryable = session.declare_queryable(f"pft/{ROBOT}/tube", answer)
    tag = phase.replace(" ", "_").replace("+", "_")
    names = [f"sim_{tag}", f"executor_{tag}"]
    system.start(names[0], system.client("sim", "--robot", ROBOT, "--environment", str(env)))
    system.start(names[1], system.client("executor", "--robot", ROBOT))
    playwright = browser = page = None
    out: dict[str, Any] = {"phase": phase}
    try:
        if phase.startswith("view"):
            names.append(f"view_{tag}")
            system.start(names[2], system.client("view", "--robot", ROBOT, "--port", "0"))
            system.wait_for_output(names[2], "pft view: http", timeout=120.0)
            url = next(
                line.split()[2]
                for line in system.output(names[2]).splitlines()
                if line.startswith("pft view: http")
            )
            if phase == "view+browser":
                from playwright.sync_api import sync_playwright

                playwright = sync_playwright().start()
                browser = playwright.chromium.launch(executable_path=str(CHROMIUM))
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                page.get_by_text("robot up").wait_for(timeout=60_000)
        system.wait_alive(["robot", "executor"], robot=ROBOT, timeout=120.0)
        session.put(f"pft/{ROBOT}/tube", tube)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            if statuses and codec.decode_status(statuses[-1]).status.mode == "tracking":
                break
            time.sleep(0.05)
        else:
            raise RuntimeError(f"phase {phase}: the executor did not track within 60 s")
        out["load_average_1min_start"] = os.getloadavg()[0]
        time.sleep(2.0)  # settle
        first = len(statuses)
        drawn0 = _drawn(page) if page is not None else None
        t0 = time.monotonic()
        time.sleep(seconds)
        elapsed = time.monotonic() - t0
        drawn1 = _drawn(page) if page is not None else None
        window = [codec.decode_status(raw) for raw in statuses[first:]]
        ticks = [m.status.tick_time_ms for m in window if m.status.iterations > 0]
        daemon = [float(m.extra["daemon_ms"]) for m in window if "daemon_ms" in m.extra]
        out["tick"] = _stats(ticks)
        out["daemon"] = _stats(daemon)
        out["commands_per_s"] = len(daemon) / elapsed
        out["modes"] = sorted({m.status.mode for m in window})
        out["load_average_1min_end"] = os.getloadavg()[0]
        if drawn0 is not None and drawn1 is not None:
            states = drawn1[0] - drawn0[0]
            frames = drawn1[1] - drawn0[1]
            out["view_frames_per_s"] = frames / elapsed
            out["view_states_skipped"] = max(0, states - frames) / max(states, 1)
    finally:
        if browser is not None:
            browser.close()
        if playwright is not None:
            playwright.stop()
        sub.undeclare()
        queryable.undeclare()
        for name in reversed(names):
            system.stop(name)
    return out


def main(out_dir: Path, seconds: float | None = None) -> dict[str, Any]:
    """Run the four phases; print the table and write ``bench_view.json``."""
    if seconds is None:
        seconds = float(os.environ.get("PFT_VIEW_SECONDS", DEFAULT_SECONDS))
    if not CHROMIUM.exists():
        raise RuntimeError("bench_view needs Debian's chromium (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="bench_view_") as tmp:
        folder = Path(tmp)
        env, tube = _scene(folder)
        with LoopbackSystem(folder / "logs") as system:
            phases = [_phase(system, p, env, tube, seconds) for p in PHASES]
    rows = []
    for p in phases:
        rows.append(
            [
                p["phase"],
                p["tick"]["median_ms"],
                p["tick"]["p99_ms"],
                p["tick"]["max_ms"],
                p["daemon"]["median_ms"],
                p["daemon"]["p99_ms"],
                p["commands_per_s"],
                p.get("view_frames_per_s", "-"),
                p["tick"]["n"],
            ]
        )
    print_table(
        f"executor with and without the web view (ATHLETE, 50 Hz, {seconds:g} s per phase)",
        [
            "phase",
            "tick p50 ms",
            "tick p99 ms",
            "tick max ms",
            "daemon p50 ms",
            "daemon p99 ms",
            "commands/s",
            "view frames/s",
            "ticks",
        ],
        rows,
    )
    result = {"robot": ROBOT, "seconds_per_phase": seconds, "phases": phases}
    write_json(out_dir, "bench_view", result)
    return result


if __name__ == "__main__":
    run_timed("bench_view", main, f"{DEFAULT_SECONDS:g} s per phase")
