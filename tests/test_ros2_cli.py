"""The --ros2 flags of pft sim, executor and learner: a name ROS 2 would refuse is one line
naming the flag, status 2, before anything joins the bus."""

from __future__ import annotations

import subprocess
import sys

import pytest


def pft(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pft", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (
            ["sim", "--robot", "ur5", "--ros2", "--ros-namespace", "/1bad"],
            "pft sim: error: --ros-namespace '/1bad': part '1bad' must be letters, digits and "
            "underscores, not starting with a digit (ROS 2 name rules)",
        ),
        (
            ["executor", "--robot", "ur5", "--ros2", "--ros-domain", "300"],
            "pft executor: error: --ros-domain 300: must be an integer in [0, 232]",
        ),
        (
            ["executor", "--robot", "ur5", "--ros2", "--ros2-command-topic", "my topic"],
            "pft executor: error: topic 'my topic': part 'my topic' must be letters, digits and "
            "underscores, not starting with a digit (ROS 2 name rules)",
        ),
        (
            ["learner", "--demos", "nowhere", "--ros2", "--ros-namespace", "a//b"],
            "pft learner: error: --ros-namespace 'a//b': has an empty part or a trailing /",
        ),
    ],
)
def test_a_bad_ros2_name_is_one_line_and_status_2(argv: list[str], line: str) -> None:
    done = pft(*argv)
    assert done.returncode == 2
    assert done.stderr.strip() == line
    assert done.stdout == ""


@pytest.mark.parametrize("command", ["sim", "executor", "learner"])
def test_every_service_offers_the_ros2_flags(command: str) -> None:
    text = pft(command, "--help").stdout
    for flag in ("--ros2", "--ros-domain", "--ros-namespace"):
        assert flag in text
    assert ("--ros2-command" in text) == (command != "learner")
