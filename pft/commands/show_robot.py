"""``pft show-robot [NAME_OR_FILE | --robot NAME_OR_FILE] [--config C] -o FILE.png``: draw a robot.

The robot is a shipped robot's name (``pft robots`` lists them) or a robot file
(``FILE.toml``), given as the positional argument or as ``--robot`` like every other command
(not both, unless they agree). Examples::

    pft show-robot athlete --config stand -o docs/athlete_stand.png
    pft show-robot --robot athlete --config manipulate -o docs/athlete_manipulate.png
    pft show-robot --robot my_arm.toml -o my_arm.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pft.commands.robot_arg import RobotArgumentError, load_robot


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``show-robot`` to ``parser``."""
    parser.add_argument(
        "name",
        nargs="?",
        default=None,
        metavar="NAME_OR_FILE",
        help="the robot, as --robot (either one)",
    )
    parser.add_argument(
        "--robot",
        default=None,
        metavar="NAME_OR_FILE",
        help="the robot: a shipped robot's name (see `pft robots`) or a robot file FILE.toml",
    )
    parser.add_argument(
        "--config",
        default=None,
        help="named configuration (default: the robot file's default_configuration)",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    parser.add_argument(
        "--fixed-base", action="store_true", help="a floating-base robot with its base bolted down"
    )
    parser.add_argument("--elev", type=float, default=24.0, help="camera elevation [deg]")
    parser.add_argument("--azim", type=float, default=-40.0, help="camera azimuth [deg]")
    parser.add_argument("--dpi", type=int, default=150, help="resolution [dots per inch]")


def robot_value(args: argparse.Namespace) -> str:
    """The robot asked for: the positional argument or ``--robot``.

    Raises:
        RobotArgumentError: neither is given, or both and they differ.
    """
    given = [v for v in (args.name, args.robot) if v is not None]
    if not given:
        raise RobotArgumentError("show-robot", "give the robot: NAME_OR_FILE or --robot")
    if len(set(given)) > 1:
        raise RobotArgumentError(
            given[1], f"names another robot than the positional {given[0]!r}; give one"
        )
    return given[0]


def run(args: argparse.Namespace) -> int:
    """Draw the robot; returns 0. A wrong robot or configuration raises RobotModelError."""
    from robot_models.drawing import draw_robot

    robot = load_robot(robot_value(args), fixed_base=args.fixed_base)
    config = args.config or robot.default_configuration
    q = robot.configuration(config)
    path = draw_robot(
        robot,
        q,
        args.output,
        title=f"{robot.name}: {config}",
        elev=args.elev,
        azim=args.azim,
        dpi=args.dpi,
    )
    print(f"wrote {path}")
    return 0
