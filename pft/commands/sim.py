"""``pft sim [--robot NAME_OR_FILE]``: the simulated robot on Zenoh.

See :mod:`pft.services.robot`; its keys are ``pft/<name>/...`` with the robot's name, and it
starts at the robot file's ``default_configuration`` unless ``--configuration`` names another.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from pft import bus
from pft.commands.robot_arg import load_robot
from pft.recording.topics import add_record_argument, open_bus_recorder
from pft.ros2.topics import add_ros2_arguments, ros2_from_args
from pft.services.robot import SimSettings, run_sim, scene_settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the simulator's flags and the shared Zenoh flags."""
    parser.add_argument("--dt", type=float, default=0.02, help="state period [s] (default 0.02)")
    parser.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="simulated seconds per wall-clock second (default 1: real time)",
    )
    parser.add_argument(
        "--configuration",
        help="named initial configuration (default: the robot file's default_configuration)",
    )
    parser.add_argument(
        "--environment",
        type=Path,
        metavar="FILE.json",
        help="box-to-platform scene (points box, platform) to place the box and platform",
    )
    parser.add_argument(
        "--command-timeout",
        type=float,
        default=0.2,
        help="hold position after this long without a command [s] (default 0.2)",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="step when the command answering the last state arrived (at most --time-scale "
        "times real time) instead of on the wall clock",
    )
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    bus.add_bus_arguments(parser)
    add_ros2_arguments(parser, command=True)
    add_record_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the simulated robot until SIGTERM/SIGINT; returns the exit status."""
    from learner.io.environment_file import read_environment

    logging.basicConfig(
        level=str(args.log_level).upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    robot = load_robot(args.robot)
    common: dict[str, Any] = {
        "dt": args.dt,
        "time_scale": args.time_scale,
        "command_timeout": args.command_timeout,
        "lockstep": args.lockstep,
        "ros2": ros2_from_args(args),
    }
    if args.configuration:
        common["configuration"] = args.configuration
    if args.environment is not None:
        settings = scene_settings(read_environment(args.environment), args.robot, **common)
    else:
        settings = SimSettings(robot=args.robot, **common)
    if args.record is None:
        return run_sim(bus.options_from_args(args), settings, robot=robot)
    with open_bus_recorder(args.record, robot, "sim", args.robot, args.dt) as recording:
        return run_sim(bus.options_from_args(args), settings, robot=robot, recording=recording)
