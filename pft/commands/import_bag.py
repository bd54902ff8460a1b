"""``pft import-bag BAG ... -o DEMOS/<label>/``: demonstrations from rosbag2 bags or MCAP files.

Each BAG (a rosbag2 folder with sqlite3 or MCAP storage, its ``.db3`` file, or an MCAP file
such as a pft recording) is one take: one demonstration CSV ``DEMOS/<label>/<BAG's stem>.csv``
of the tool, the objects and the contact the flags name (:mod:`pft.recording.demos`).
Every bag is read and checked before anything is written, and each file is written
atomically: a bag without a named topic, a frame never seen, a topic of the wrong type, an
MCAP file cut short (unless ``--truncated``) is one line naming the file, the topic and what
is wrong, with exit status 2, and no file is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pft.recording.demos import add_demo_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the import's flags."""
    parser.add_argument("bags", type=Path, nargs="+", metavar="BAG", help="bags or MCAP files")
    add_demo_arguments(parser)
    parser.add_argument(
        "--truncated",
        action="store_true",
        help="import an MCAP file cut short (its writer killed) up to its last complete chunk",
    )


def run(args: argparse.Namespace) -> int:
    """Import the bags; 0 when every demonstration was written."""
    from learner.io.demo_files import write_demonstration
    from pft.recording.demos import spec_from_args, take_from_bag
    from pft.recording.errors import RecordingError
    from pft.recording.reader import open_bag

    spec, robot = spec_from_args(args)
    out: Path = args.out
    label = out.resolve().name
    stems: dict[str, Path] = {}
    demos = []
    for path in args.bags:
        stem = path.stem if path.suffix in (".mcap", ".db3") else path.name
        if stem in stems:
            raise RecordingError(path, f"same name as {stems[stem]}: both would be {stem}.csv")
        stems[stem] = path
        bag = open_bag(path)
        if bag.truncated and not args.truncated:
            raise RecordingError(
                path,
                "cut short: the file ends before its summary (its writer did not close it); "
                f"its complete chunks hold {len(bag.messages)} messages, --truncated imports "
                "them",
            )
        demos.append((out / f"{stem}.csv", take_from_bag(bag, spec, robot, label, stem)))
    for target, demo in demos:
        write_demonstration(target, demo)
        print(f"{target}: {demo.n_samples} rows, {demo.t[-1]:.2f} s, objects {demo.objects}")
    return 0
