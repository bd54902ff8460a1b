"""``pft demo [--robot NAME_OR_FILE]``: the whole system on the box-to-platform task.

See :mod:`pft.demo`.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from pft import bus
from pft.commands.progress import add_progress_argument, show_progress
from pft.commands.robot_arg import load_robot
from pft.demo import DemoSettings, run_demo
from pft.demo_report import summary_lines
from pft.ros2.topics import add_ros2_arguments, ros2_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the demo's flags."""
    parser.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    parser.add_argument("--seed", type=int, default=DemoSettings.seed, help="scene seed")
    parser.add_argument(
        "--time-scale",
        type=float,
        default=DemoSettings.time_scale,
        help="run the simulation at most this many times faster than real time",
    )
    parser.add_argument(
        "--push-at",
        type=float,
        default=DemoSettings.push_at,
        help="tube progress in [0, 1] at which the push starts",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"wall-clock limit [s] (default {DemoSettings.timeout:g}; with --external none: "
        "until the task ends)",
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="start the live web view (pft view) with the system, on http://127.0.0.1:PORT",
    )
    parser.add_argument(
        "--view-port",
        type=int,
        default=8080,
        metavar="PORT",
        help="the web view's port with --view (default 8080)",
    )
    add_progress_argument(parser)
    parser.add_argument(
        "--external",
        action="store_true",
        help="start nothing: watch and push the system on the bus given by the Zenoh flags",
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE.mcap",
        help="record the run to this MCAP file (default OUT/run.mcap; docs/recording.md)",
    )
    parser.add_argument("--no-record", action="store_true", help="record nothing")
    bus.add_bus_arguments(parser)
    add_ros2_arguments(parser, command=True)


def _timeout(given: float | None, external: bool) -> float:
    """The wall-clock limit [s]: the one given, else 58 s, or none (inf) with ``--external``."""
    if given is not None:
        return float(given)
    return math.inf if external else DemoSettings.timeout


def run(args: argparse.Namespace) -> int:
    """Run the demo; exit status 0 only when the task succeeded."""
    load_robot(args.robot)  # a wrong robot file: one line and status 2 before anything starts
    settings = DemoSettings(
        out=args.out,
        robot=args.robot,
        seed=args.seed,
        time_scale=args.time_scale,
        push_at=args.push_at,
        timeout=_timeout(args.timeout, args.external),
        progress=show_progress(args),
        external=args.external,
        ros2=ros2_from_args(args),
    )
    recording = False if args.no_record else (args.record or True)
    report = run_demo(
        settings,
        bus.options_from_args(args) if args.external else None,
        recording,
        view_port=args.view_port if args.view else None,
    )
    for line in summary_lines(report):
        print(line)
    print(f"report and figures: {settings.out}/")
    if "recording" in report:
        print(f"recording: {report['recording']['path']} (pft replay FILE draws it again)")
    return 0 if report["success"] else 1
