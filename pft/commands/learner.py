"""``pft learner``: the learner service on Zenoh (see :mod:`pft.services.learner`)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from pft import bus
from pft.commands.progress import add_progress_argument, show_progress
from pft.commands.robot_arg import key_name
from pft.recording.topics import add_record_argument, open_bus_recorder
from pft.ros2.topics import add_ros2_arguments, ros2_from_args
from pft.services.learner import LearnerSettings, run_learner


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the service's flags and the shared Zenoh flags."""
    parser.add_argument(
        "--demos", type=Path, required=True, help="demonstration sets DEMOS/<label>/*.csv"
    )
    parser.add_argument("--label", help="motion label to publish (default: the only set)")
    parser.add_argument(
        "--environment",
        type=Path,
        metavar="FILE.json",
        help="initial environment (default: wait for one on pft/<robot>/environment)",
    )
    add_progress_argument(parser)
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    bus.add_bus_arguments(parser)
    add_ros2_arguments(parser)
    add_record_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the learner service until SIGTERM/SIGINT; returns the exit status.

    ``--robot`` gives only the key chunk: a robot file's ``name`` (the file is validated), or
    the value itself (any name, no model needed).
    """
    logging.basicConfig(
        level=str(args.log_level).upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    settings = LearnerSettings(
        demos=args.demos,
        robot=key_name(args.robot),
        label=args.label,
        environment=args.environment,
        progress=show_progress(args),
        ros2=ros2_from_args(args),
    )
    if args.record is None:
        return run_learner(bus.options_from_args(args), settings)
    with open_bus_recorder(args.record, None, "learner", args.robot) as recording:
        return run_learner(bus.options_from_args(args), settings, recording=recording)
