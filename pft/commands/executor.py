"""``pft executor [--robot NAME_OR_FILE]``: the executor daemon on Zenoh.

See :mod:`pft.services.executor`; its keys are ``pft/<name>/...`` with the robot's name.
"""

from __future__ import annotations

import argparse
import logging

from pft import bus
from pft.commands.robot_arg import load_robot
from pft.recording.topics import add_record_argument, open_bus_recorder
from pft.ros2.topics import add_ros2_arguments, ros2_from_args
from pft.services.executor import DaemonSettings, run_daemon


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the daemon's flags and the shared Zenoh flags."""
    parser.add_argument(
        "--dt", type=float, default=0.02, help="control period [s] (default 0.02, 50 Hz)"
    )
    parser.add_argument(
        "--max-state-age",
        type=float,
        default=0.1,
        metavar="SECONDS",
        help="a state older than this is stale: decelerate and report (default 0.1)",
    )
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    bus.add_bus_arguments(parser)
    add_ros2_arguments(parser, command=True)
    add_record_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the executor daemon until SIGTERM/SIGINT; returns the exit status.

    The robot (``--robot NAME_OR_FILE``) is loaded before the bus is joined: a wrong robot
    file ends the command at once with one line and status 2.
    """
    logging.basicConfig(
        level=str(args.log_level).upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    robot = load_robot(args.robot)
    settings = DaemonSettings(
        robot=args.robot,
        dt=args.dt,
        max_state_age=args.max_state_age,
        ros2=ros2_from_args(args),
    )
    if args.record is None:
        return run_daemon(bus.options_from_args(args), settings, robot=robot)
    with open_bus_recorder(args.record, robot, "executor", args.robot, args.dt) as recording:
        return run_daemon(bus.options_from_args(args), settings, robot=robot, recording=recording)
