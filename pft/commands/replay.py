"""``pft replay FILE.mcap``: the figures and summary of a recorded run, or its states on the bus.

Draws the demo's three figures (``tube_path.png``, ``mahalanobis.png``, ``joints.png``) from a
recording into ``--out`` (default: ``<FILE's folder>/<FILE's stem>_replay/``) and prints the
run's summary; see :mod:`pft.recording.replay`. With ``--publish`` it instead puts the
recorded states back on ``pft/<robot>/state`` at the pace they were recorded (``--speed``
times faster), for a viewer or a controller to follow. A recording cut short (its writer was
killed) is read up to its last complete chunk, with a warning.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from pft import bus

if TYPE_CHECKING:
    from pft.recording.replay import Run


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the replay's flags."""
    parser.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    parser.add_argument(
        "--robot",
        metavar="NAME_OR_FILE",
        help="the robot (default: the one the recording names)",
    )
    parser.add_argument("--out", type=Path, help="folder of the figures")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="put the recorded states back on pft/<robot>/state at their recorded pace",
    )
    parser.add_argument(
        "--speed", type=float, default=1.0, help="with --publish: this many times faster"
    )
    bus.add_bus_arguments(parser, robot=False)


def run(args: argparse.Namespace) -> int:
    """Replay a recording; 0 on success, 2 for a bad file (printed as one line)."""
    from pft.demo_report import summary_lines, write_figures
    from pft.recording import replay
    from pft.recording.reader import open_bag

    if not (args.speed > 0):
        print(f"pft replay: error: --speed must be > 0, got {args.speed}", file=sys.stderr)
        return 2
    bag = open_bag(args.file)
    if bag.truncated:
        print(
            f"pft replay: warning: {args.file}: cut short (no summary): read up to its last "
            f"complete chunk, {len(bag.messages)} messages",
            file=sys.stderr,
        )
    run_ = replay.load_run(bag, args.robot)
    if args.publish:
        return _publish(run_, args)
    out = args.out or args.file.parent / f"{args.file.stem}_replay"
    out.mkdir(parents=True, exist_ok=True)
    settings = replay.replay_settings(run_, out)
    push = replay.push_timeline(run_)
    report = replay.run_report(run_, push, settings)
    write_figures(settings, run_.record, push, report)
    for line in summary_lines(report):
        print(line)
    print(f"figures: {out}/")
    return 0


def _publish(run_: Run, args: argparse.Namespace) -> int:
    """Put the recorded states on the bus at their recorded pace (``--speed`` times faster)."""
    from pft import codec

    keys = bus.Keys(str(run_.robot.name))
    states = run_.record.states
    if not states:
        print(f"pft replay: {args.file}: no states to publish", file=sys.stderr)
        return 2
    flag = bus.StopFlag().install()
    with bus.open_session(bus.options_from_args(args)) as session:
        pub = bus.declare_stream_publisher(session, keys.state, codec.STATE_ENCODING)
        t0_rec = run_.state_times[0]
        t0 = time.monotonic()
        sent = 0
        for (_, payload), t_ns in zip(states, run_.state_times, strict=True):
            due = t0 + (t_ns - t0_rec) / 1e9 / args.speed
            delay = due - time.monotonic()
            if delay > 0 and flag.wait(delay):
                break
            if flag.is_set():
                break
            pub.put(payload)
            sent += 1
        pub.undeclare()
    print(f"published {sent} of {len(states)} states on {keys.state}")
    return 0
