"""A robot file everywhere a robot is named: ``--robot NAME_OR_FILE``, ``pft robots``, the
errors a user will make (one line naming the file and the key, status 2), the robot's name as
the key chunk, the sim's default configuration, and the executor's log of an unreachable tube."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robot_models
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft.cli import main as pft
from pft.commands.robot_arg import RobotArgumentError, key_name, load_robot
from pft.services.executor import DaemonCore, DaemonSettings
from pft.services.robot import SimSettings, SimSettingsError, SimulatedRobot
from robot_models import RobotFileError

UR5 = "erd:ur_description/urdf/ur5_robot.urdf"
READY = {
    "shoulder_lift_joint": -1.5708,
    "elbow_joint": 1.5708,
    "wrist_1_joint": -1.5708,
    "wrist_2_joint": -1.5708,
}


def robot_file(
    folder: Path,
    stem: str,
    *,
    name: str | None = None,
    urdf: str = UR5,
    base: str = "fixed",
    tool_frame: str = "tool0",
    stance_frames: tuple[str, ...] = (),
    ready: dict[str, float] | None = None,
) -> Path:
    """Write a robot file ``FOLDER/STEM.toml`` (a UR5 by default) and return its path."""
    lines = [
        f'name = "{name or stem}"',
        f'urdf = "{urdf}"',
        f'base = "{base}"',
        f'tool_frame = "{tool_frame}"',
        "stance_frames = [" + ", ".join(f'"{s}"' for s in stance_frames) + "]",
        'default_configuration = "ready"',
        "[configurations.ready]",
        *(f"{joint} = {value}" for joint, value in (READY if ready is None else ready).items()),
    ]
    path = folder / f"{stem}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def bad_urdf(folder: Path) -> Path:
    (folder / "broken.urdf").write_text("<robot name='broken'><link", encoding="utf-8")
    return robot_file(folder, "bad_urdf", urdf="broken.urdf")


def bad_tool_frame(folder: Path) -> Path:
    return robot_file(folder, "bad_tool", tool_frame="tool9")


def bad_stance_frame(folder: Path) -> Path:
    return robot_file(folder, "bad_stance", base="floating", stance_frames=("left_foot",))


def bad_joint(folder: Path) -> Path:
    return robot_file(folder, "bad_joint", ready={**READY, "elbow_jiont": 1.0})


def bad_limit(folder: Path) -> Path:
    return robot_file(folder, "bad_limit", ready={**READY, "elbow_joint": 9.0})


def no_stance(folder: Path) -> Path:
    return robot_file(folder, "no_stance", base="floating")


def not_toml(folder: Path) -> Path:
    path = folder / "not_toml.toml"
    path.write_text('name = "arm" = {\n', encoding="utf-8")
    return path


# (make the file, the key the message names, words it contains)
BAD_FILES = {
    "urdf_does_not_parse": (bad_urdf, "urdf", "does not parse"),
    "tool_frame_missing": (bad_tool_frame, "tool_frame", "near names: tool0"),
    "stance_frame_missing": (bad_stance_frame, "stance_frames", "no frame 'left_foot'"),
    "configuration_names_unknown_joint": (
        bad_joint,
        "configurations.ready.elbow_jiont",
        "near names: elbow_joint",
    ),
    "configuration_outside_limits": (
        bad_limit,
        "configurations.ready.elbow_joint",
        "outside the joint's limits",
    ),
    "floating_base_without_stance_frames": (no_stance, "stance_frames", "at least one"),
    "not_toml": (not_toml, None, "not valid TOML"),
}


def one_error_line(capsys: pytest.CaptureFixture[str], command: str) -> str:
    """The one line the command printed on stderr (checked to be one)."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"pft {command}: error: ")
    return lines[0]


# ------------------------------------------------------------------ errors a user will make


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_wrong_robot_file_is_one_line_and_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    make, key, words = BAD_FILES[case]
    path = make(tmp_path)
    commands = [
        ["show-robot", "--robot", str(path), "-o", str(tmp_path / "x.png")],
        ["sim", "--robot", str(path)],
        ["executor", "--robot", str(path)],
    ]
    for argv in commands:
        assert pft(argv) == 2, argv
        line = one_error_line(capsys, argv[0])
        assert f"{path}: " in line
        if key is not None:
            assert f": {key}" in line, line
        assert words in line, line


def test_the_error_line_of_the_real_command(tmp_path: Path) -> None:
    path = bad_tool_frame(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "pft", "sim", "--robot", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"pft sim: error: {path}: tool_frame: no frame 'tool9' in the model; near names: tool0"
    ]


def test_every_command_taking_a_robot_refuses_a_wrong_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bad_tool_frame(tmp_path)
    for argv in (
        ["recovery", "--robot", str(path), "--trials", "1", "--no-progress"],
        ["demo", "--robot", str(path), "--out", str(tmp_path / "demo"), "--no-progress"],
        ["robots", str(path)],
        ["show-robot", str(path), "-o", str(tmp_path / "x.png")],
    ):
        assert pft(argv) == 2, argv
        assert f"{path}: tool_frame: no frame 'tool9'" in one_error_line(capsys, argv[0])
    assert not (tmp_path / "demo" / "logs").exists()  # nothing was started


def test_a_name_no_robot_has_and_a_path_that_is_no_robot_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert pft(["sim", "--robot", "ur6"]) == 2
    line = one_error_line(capsys, "sim")
    assert "unknown robot 'ur6'; available robots: " in line and "ur5" in line
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("<robot name='arm'/>", encoding="utf-8")
    assert pft(["executor", "--robot", str(urdf)]) == 2
    line = one_error_line(capsys, "executor")
    assert f"{urdf}: --robot: not a robot file (a robot file's name ends in .toml)" in line
    missing = tmp_path / "missing.toml"
    assert pft(["sim", "--robot", str(missing)]) == 2
    assert f"{missing}: " in one_error_line(capsys, "sim")


def test_learner_and_router_take_only_the_name(tmp_path: Path) -> None:
    path = robot_file(tmp_path, "left", name="left_arm")
    assert key_name(str(path)) == "left_arm"
    assert key_name("any_name") == "any_name"  # no model needed: the value is the key chunk
    with pytest.raises(RobotFileError, match="not valid TOML"):
        key_name(str(not_toml(tmp_path)))
    with pytest.raises(RobotArgumentError):
        key_name(str(tmp_path / "robot.urdf"))


# ------------------------------------------------------------------ pft robots


def test_robots_lists_every_shipped_robot(capsys: pytest.CaptureFixture[str]) -> None:
    assert pft(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == [
        "name", "joints", "base", "tool", "frame", "stance", "configurations", "robot", "file",
    ]  # fmt: skip
    rows = {line.split()[0]: line.split() for line in lines[2:-1]}
    assert sorted(rows) == robot_models.available()
    assert rows["athlete"][1:5] == ["36", "floating", "limb1_tool", "5"]
    assert rows["ur5"][1:5] == ["6", "fixed", "tool0", "0"]
    assert rows["ur5"][-1] == "ur5.toml"
    assert lines[-1].startswith("robot files in ") and lines[-1].endswith("robots")

    assert pft(["robots", "--json"]) == 0
    facts = {f["name"]: f for f in json.loads(capsys.readouterr().out)}
    panda = robot_models.load("panda")
    assert facts["panda"]["joints"] == panda.n_joints == 7
    assert facts["panda"]["configurations"][0] == panda.default_configuration
    assert facts["panda"]["source"] == str(panda.source)


def test_robots_describes_one_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = robot_file(tmp_path, "mine", name="my_ur5")
    assert pft(["robots", str(path), "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert facts["name"] == "my_ur5" and facts["source"] == str(path)
    assert facts["base"] == "fixed" and facts["stance_frames"] == []
    assert facts["tool_chain"] == list(robot_models.load("ur5").limits.names)
    robot = load_robot(str(path))
    kin = robot_models.Kinematics(robot)
    kin.update(robot.configuration("ready"))
    np.testing.assert_allclose(facts["tool_position"]["ready"], kin.position("tool0"), atol=1e-4)
    assert pft(["robots", str(path)]) == 0
    text = capsys.readouterr().out
    assert "name: my_ur5" in text and f"robot file: {path}" in text
    assert "ready (default): tool at (" in text


# ------------------------------------------------------------------ show-robot


def test_show_robot_takes_the_robot_positional_or_as_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot_file(tmp_path, "mine", name="my_ur5")
    out = tmp_path / "mine.png"
    assert pft(["show-robot", "--robot", str(path), "-o", str(out), "--dpi", "30"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out2 = tmp_path / "again.png"
    assert pft(["show-robot", str(path), "--robot", str(path), "-o", str(out2), "--dpi", "30"]) == 0
    capsys.readouterr()
    assert pft(["show-robot", "ur5", "--robot", "panda", "-o", str(out)]) == 2
    assert "names another robot than the positional 'ur5'" in one_error_line(capsys, "show-robot")
    assert pft(["show-robot", "-o", str(out)]) == 2
    assert "give the robot" in one_error_line(capsys, "show-robot")


# ------------------------------------------------------------------ names, keys, defaults


def test_the_sim_starts_at_the_robot_files_default_configuration(tmp_path: Path) -> None:
    panda = robot_models.load("panda")
    sim = SimulatedRobot(SimSettings(robot="panda"), panda)
    assert sim.configuration == panda.default_configuration == "ready"
    np.testing.assert_array_equal(sim.q0, panda.configuration("ready"))
    with pytest.raises(SimSettingsError, match=r"not one of \['default', 'ready'\] of 'panda'"):
        SimulatedRobot(SimSettings(robot="panda", configuration="manipulate"), panda)
    athlete = SimulatedRobot(SimSettings())
    assert athlete.configuration == "manipulate" and athlete.keys.state == "pft/athlete/state"


def test_keys_are_the_robot_files_name_not_the_value_given(tmp_path: Path) -> None:
    path = robot_file(tmp_path, "file_stem", name="left_arm")
    robot = load_robot(str(path))
    sim = SimulatedRobot(SimSettings(robot=str(path)))
    assert sim.name == "left_arm" and sim.keys.command == "pft/left_arm/command"
    assert sim.keys.alive("robot") == "pft/alive/left_arm/robot"
    assert sim.facts()["robot"] == "left_arm"
    core = DaemonCore(robot, DaemonSettings(robot=str(path)))
    assert core.keys.state == "pft/left_arm/state" and core.keys.status == "pft/left_arm/status"


# ------------------------------------------------------------------ unreachable, logged


def far_tube(start: np.ndarray, n: int = 30) -> Tube:
    """A straight tube starting 3 m beyond ``start`` [m] (out of any arm's reach here)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    mean = start[None, :] + np.array([3.0, 0.0, 0.0]) + s * np.array([0.0, 0.1, 0.0])
    return Tube(
        label="far",
        dt=0.1,
        frame="world",
        mean=mean,
        covariance=np.repeat((1e-4 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


def test_an_unreachable_tube_is_logged_once_naming_robot_tube_and_reach(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from pft import codec
    from pft.sim.plant import Plant

    path = robot_file(tmp_path, "mine", name="short_arm")
    robot = load_robot(str(path))
    q0 = robot.configuration("ready")
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    tube = far_tube(np.asarray(kin.position(robot.tool_frame)))
    core = DaemonCore(robot, DaemonSettings(robot=str(path)))
    assert core.offer_tube(tube_to_json(tube), "test")
    plant = Plant(robot, q0)
    caplog.set_level(logging.INFO, logger="pft.executor")
    modes = []
    for _ in range(5):
        state = plant.state
        _, status = core.control(codec.decode_state(codec.encode_state(state)), 0.0)
        modes.append(codec.decode_status(status).status.mode)
        assert core.last_command is not None
        plant.step(core.last_command, 0.02)
    assert modes == ["unreachable"] * 5
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1, [r.getMessage() for r in warnings]
    message = warnings[0].getMessage()
    assert message.startswith(f"robot short_arm: tube {tube.id()} is out of reach")
    assert "beyond its reach" in message and "m from the tool chain's first joint" in message
