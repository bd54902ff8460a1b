"""``pft status`` and ``pft send`` as real processes against a real sim and executor on loopback.

The UR5 runs its box-to-platform tube: ``pft send tube`` hands the executor the learner's tube,
``pft status --once`` prints the mode of the running executor, ``pft send pause`` brakes it and
``pft send resume`` lets it go on, ``pft send push`` reaches the simulator, and a message nobody
subscribes to is not sent.
"""

from __future__ import annotations

import itertools
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from pft import codec
from pft.launcher import pft_command

ROBOT = "ur5"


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


def pft(system, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run ``pft ARGS`` as a client of the test's router; its exit status and output."""
    return subprocess.run(
        system.client(*args), capture_output=True, text=True, timeout=timeout, check=False
    )


def newest_status(statuses) -> codec.StatusMessage:
    return codec.decode_status(statuses.items[-1])


def wait_status(statuses, predicate, timeout: float) -> codec.StatusMessage:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if statuses.items and predicate(newest_status(statuses)):
            return newest_status(statuses)
        time.sleep(0.05)
    last = newest_status(statuses) if statuses.items else None
    raise AssertionError(f"no such status within {timeout} s; last: {last}")


@pytest.mark.slow
def test_status_send_tube_pause_resume_and_push(system, scene):
    from processes import Samples

    session = system.session
    statuses = Samples(session, f"pft/{ROBOT}/status")
    env = str(scene / "env.json")
    system.start("sim", system.client("sim", "--robot", ROBOT, "--environment", env))
    system.start("executor", system.client("executor", "--robot", ROBOT))
    system.wait_alive(["robot", "executor"], robot=ROBOT, timeout=60.0)

    # before any tube: the status line says so, and who is alive
    idle = pft(system, "status", "--robot", ROBOT, "--once")
    assert idle.returncode == 0, idle.stderr
    (line,) = idle.stdout.splitlines()
    assert line.startswith(f"{ROBOT} t=") and " idle " in line
    assert "error=waiting for a tube" in line
    assert line.endswith("| learner DOWN, executor up, robot up")

    sent = pft(system, "send", "--robot", ROBOT, "tube", str(scene / "tube.json"))
    assert sent.returncode == 0, sent.stderr
    assert sent.stdout.startswith(f"sent tube to pft/{ROBOT}/tube (")
    moving = wait_status(statuses, lambda m: m.status.mode in ("approach", "tracking"), 30.0)
    assert moving.status.tube_id

    running = pft(system, "status", "--robot", ROBOT, "--once")
    assert running.returncode == 0, running.stderr
    (line,) = running.stdout.splitlines()
    mode = line.split()[3]
    # moving along the tube (or braking one tick after a late solve on a loaded machine)
    assert mode in ("approach", "tracking", "recovering", "decelerating"), line
    assert " progress " in line and " d=" in line and " solve=" in line

    # pause: the executor brakes and says so; resume: it goes on from the measured state
    assert pft(system, "send", "--robot", ROBOT, "pause").returncode == 0
    paused = wait_status(statuses, lambda m: m.extra.get("paused") is True, 10.0)
    assert paused.status.mode == "decelerating"
    assert paused.status.last_error.startswith("paused by an operator")
    progress = paused.status.progress
    time.sleep(1.0)
    still = newest_status(statuses)
    assert still.extra["paused"] is True and still.status.progress == pytest.approx(progress)
    line = pft(system, "status", "--robot", ROBOT, "--once").stdout
    assert " decelerating (paused) " in line
    assert pft(system, "send", "--robot", ROBOT, "resume").returncode == 0
    resumed = wait_status(
        statuses,
        lambda m: m.extra.get("paused") is False and m.status.mode != "decelerating",
        10.0,
    )
    # the clock stood still while paused and goes on from where the tool stopped braking
    assert progress <= resumed.status.progress < progress + 0.05
    assert "resumed by an operator" in system.output("executor")

    # a push reaches the simulator
    push = pft(
        system, "send", "--robot", ROBOT, "push", "tool_force", "--force", "0", "20", "0",
        "--duration", "0.2",
    )  # fmt: skip
    assert push.returncode == 0, push.stderr
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and "applied push tool_force" not in system.output("sim"):
        time.sleep(0.1)
    assert "applied push tool_force" in system.output("sim")

    # --follow prints a line per status until stopped
    follow = subprocess.Popen(
        system.client("status", "--robot", ROBOT, "--follow", "--interval", "0"),
        stdout=subprocess.PIPE,
        text=True,
    )
    time.sleep(6.0)  # start-up (imports, joining the bus), then 50 statuses a second
    follow.terminate()
    out, _ = follow.communicate(timeout=10)
    lines = out.splitlines()
    assert len(lines) >= 20 and all(x.startswith(f"{ROBOT} t=") for x in lines)
    stamps = [float(x.split()[1][2:]) for x in lines]
    assert all(b > a for a, b in itertools.pairwise(stamps))

    # nobody subscribes to the environment (no learner): nothing is sent, status 1
    lonely = pft(system, "send", "--robot", ROBOT, "--wait", "1", "environment", env)
    assert lonely.returncode == 1
    assert "nobody subscribes to pft/ur5/environment (is the learner running" in lonely.stderr
    for name in ("executor", "sim"):
        system.stop_cleanly(name, within=2.0)


def test_status_once_without_an_executor_says_who_is_missing(system):
    done = subprocess.run(
        system.client("status", "--robot", ROBOT, "--once", "--timeout", "1"),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.strip() == (
        f"pft status: no status on pft/{ROBOT}/status within 1 s (is the executor running?) "
        "| learner DOWN, executor DOWN, robot DOWN"
    )


def test_send_checks_files_and_options_before_joining_the_bus(tmp_path):
    bad_tube = tmp_path / "tube.json"
    bad_tube.write_text('{"schema": "pft.tube/1"}')
    bad_env = tmp_path / "env.json"
    bad_env.write_text('{"box": [1, 2], "bin": [1, 2, 3]}')
    bad_via = tmp_path / "via.json"
    bad_via.write_text('{"box": [1, 2], "via": [{"phase": 2.0, "point": [0, 0]}]}')
    cases = [
        (["tube", str(tmp_path / "missing.json")], "missing.json: cannot read the file"),
        (["tube", str(bad_tube)], str(bad_tube)),
        (["environment", str(bad_env)], str(bad_env)),
        (["environment", str(bad_via)], "via"),
        (["push", "tool_force", "--force", "0", "nan", "0", "--duration", "1"], "force[1]"),
        (["push", "joint_impulse", "--joints", "a", "b", "--delta-v", "1"], "delta_v"),
    ]
    for args, named in cases:
        # no router: a file or option at fault stops the command before it joins a bus
        done = subprocess.run(
            pft_command("send", "--connect", "tcp/127.0.0.1:9", "--connect-timeout", "0", *args),
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert done.returncode == 2, (args, done.stderr)
        (line,) = done.stderr.splitlines()
        assert line.startswith("pft send: error: ") and named in line, line


def test_an_environment_with_via_points_is_sent_as_written(tmp_path):
    """What the learner takes (``"via"`` too) is what ``pft send environment`` sends."""
    import argparse

    from pft.commands.send import message

    env = tmp_path / "env.json"
    text = '{"box": [1.0, 2.0], "via": [{"phase": 0.5, "point": [0.5, 1.0]}]}'
    env.write_text(text)
    topic, key, payload, encoding = message(argparse.Namespace(what="environment", file=env), "ur5")
    assert (topic, key, encoding) == ("environment", "pft/ur5/environment", "application/json")
    assert payload == text.encode()
