"""``pft show-robot NAME [--config stand] -o FILE.png``: draw a robot model to a PNG.

Examples::

    pft show-robot athlete --config stand -o docs/athlete_stand.png
    pft show-robot athlete --config manipulate -o docs/athlete_manipulate.png
    pft show-robot ur5 -o ur5.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from robot_models.drawing import draw_robot
from robot_models.robot import available, load


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``show-robot`` to ``parser``."""
    parser.add_argument("name", metavar="NAME", help=f"robot: {', '.join(available())}")
    parser.add_argument(
        "--config",
        default=None,
        help="named configuration (default: the robot's first, e.g. manipulate, ready)",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    parser.add_argument(
        "--fixed-base", action="store_true", help="ATHLETE with the chassis bolted down"
    )
    parser.add_argument("--elev", type=float, default=24.0, help="camera elevation [deg]")
    parser.add_argument("--azim", type=float, default=-40.0, help="camera azimuth [deg]")
    parser.add_argument("--dpi", type=int, default=150, help="resolution [dots per inch]")


def run(args: argparse.Namespace) -> int:
    """Draw the robot; returns 0. Unknown robot/configuration raise RobotModelError."""
    robot = load(args.name, fixed_base=args.fixed_base)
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
