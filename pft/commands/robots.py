"""``pft robots [NAME_OR_FILE]``: the shipped robots, or one robot described.

Without an argument: one table row per shipped robot (:func:`robot_models.available`), with
its joint count, base (fixed or floating), tool frame, number of stance frames, named
configurations (the default first) and robot file. With a shipped robot's name or a robot file
(``FILE.toml``): that robot loaded (so a file is validated, and a wrong one is reported in one
line with status 2) and described: joints, tool chain, stance frames, configurations and where
the tool is at each. ``--json`` prints the same facts as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pft.commands.robot_arg import load_robot

if TYPE_CHECKING:
    from robot_models import Robot


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pft robots``."""
    parser.add_argument(
        "robot",
        nargs="?",
        default=None,
        metavar="NAME_OR_FILE",
        help="describe this robot (a shipped robot's name or a robot file FILE.toml)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def _configurations(robot: Robot) -> list[str]:
    """The robot's configuration names, its default first."""
    return list(robot.configurations)


def summary(robot: Robot) -> dict[str, Any]:
    """The facts of one row of the listing (JSON-ready).

    Keys: ``name``, ``joints`` (count), ``base`` ("fixed" or "floating"), ``tool_frame``,
    ``stance_frames`` (names), ``configurations`` (default first), ``default_configuration``,
    ``source`` (the robot file, or None).
    """
    source = robot.source
    return {
        "name": robot.name,
        "joints": robot.n_joints,
        "base": "floating" if robot.floating_base else "fixed",
        "tool_frame": robot.tool_frame,
        "stance_frames": list(robot.stance_frames),
        "configurations": _configurations(robot),
        "default_configuration": str(robot.default_configuration),
        "source": None if source is None else str(source),
    }


def details(robot: Robot) -> dict[str, Any]:
    """:func:`summary` and more: joint names and limits, the tool chain, the tool's positions.

    Added keys: ``model`` (the URDF, or None), ``joint_names``, ``q_min``/``q_max`` [rad or m],
    ``v_max`` [rad/s or m/s], ``a_max`` [rad/s^2 or m/s^2], ``tool_chain`` (the actuated joints
    from the base to the tool frame), ``tool_position`` (configuration name -> tool position in
    the world frame [m], shape (3,)).
    """
    from robot_models import Kinematics

    lim = robot.limits
    kin = Kinematics(robot)
    tool: dict[str, list[float]] = {}
    for name in _configurations(robot):
        kin.update(robot.configuration(name))
        tool[name] = [round(float(x), 4) for x in kin.position(robot.tool_frame)]
    urdf = getattr(robot, "urdf", None)
    return {
        **summary(robot),
        "model": None if urdf is None else str(urdf),
        "joint_names": list(lim.names),
        "q_min": [float(x) for x in lim.q_min],
        "q_max": [float(x) for x in lim.q_max],
        "v_max": [float(x) for x in lim.v_max],
        "a_max": [float(x) for x in lim.a_max],
        "tool_chain": [lim.names[k] for k in robot.chain_joints(robot.tool_frame)],
        "tool_position": tool,
    }


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for k, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return lines


def listing_lines(facts: list[dict[str, Any]]) -> list[str]:
    """The text table of :func:`summary` rows, and the folder of their robot files."""
    header = ["name", "joints", "base", "tool frame", "stance", "configurations", "robot file"]
    rows = [header]
    folders = {str(Path(f["source"]).parent) for f in facts if f["source"]}
    for f in facts:
        source = f["source"]
        shown = "-" if source is None else (Path(source).name if len(folders) == 1 else source)
        rows.append(
            [
                f["name"],
                str(f["joints"]),
                f["base"],
                f["tool_frame"],
                str(len(f["stance_frames"])),
                ", ".join(f["configurations"]),
                shown,
            ]
        )
    lines = _table(rows)
    if len(folders) == 1:
        lines.append(f"robot files in {folders.pop()}")
    return lines


def detail_lines(facts: dict[str, Any]) -> list[str]:
    """The text description of one robot (:func:`details`)."""
    joints = facts["joint_names"]
    stance = facts["stance_frames"]
    lines = [
        f"name: {facts['name']}",
        f"robot file: {facts['source'] or '-'}",
        f"model: {facts['model'] or '(built in code)'}",
        f"base: {facts['base']}",
        f"joints: {len(joints)}",
        f"tool frame: {facts['tool_frame']}, tool chain of {len(facts['tool_chain'])} joints: "
        + ", ".join(facts["tool_chain"]),
        f"stance frames: {len(stance)}" + (f": {', '.join(stance)}" if stance else ""),
        "configurations (tool position [m]):",
    ]
    for name in facts["configurations"]:
        mark = " (default)" if name == facts["default_configuration"] else ""
        x, y, z = facts["tool_position"][name]
        lines.append(f"  {name}{mark}: tool at ({x:.3f}, {y:.3f}, {z:.3f})")
    lines.append("joint limits [rad or m; rad/s or m/s; rad/s^2 or m/s^2]:")
    rows = [["joint", "q_min", "q_max", "v_max", "a_max"]]
    for k, name in enumerate(joints):
        rows.append(
            [name] + [f"{facts[key][k]:.4g}" for key in ("q_min", "q_max", "v_max", "a_max")]
        )
    lines.extend("  " + line for line in _table(rows))
    return lines


def run(args: argparse.Namespace) -> int:
    """List the shipped robots or describe one; returns 0.

    Raises:
        robot_models.RobotModelError, RobotArgumentError: the robot file is wrong, or no
            shipped robot has that name (one line, status 2).
    """
    import robot_models

    if args.robot is None:
        facts = [summary(load_robot(name)) for name in robot_models.available()]
        text = json.dumps(facts, indent=2) if args.json else "\n".join(listing_lines(facts))
    else:
        one = details(load_robot(args.robot))
        text = json.dumps(one, indent=2) if args.json else "\n".join(detail_lines(one))
    print(text)
    return 0
