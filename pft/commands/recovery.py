"""``pft recovery [--robot NAME_OR_FILE]``: the disturbance-recovery harness (:mod:`pft.recovery`).

Runs the box-to-platform task ``--trials`` times with random pushes, prints one table row per
push size class and whether each of the harness's targets (:data:`pft.recovery.TARGETS`) is
met, and writes the full report as JSON (``--json``, written atomically). The exit status is 0
after a completed run; with ``--check`` it is 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pft import recovery as harness
from pft.commands.progress import add_progress_argument, show_progress
from pft.commands.robot_arg import HELP, load_robot


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the harness's flags."""
    parser.add_argument("--robot", default="athlete", metavar="NAME_OR_FILE", help=HELP)
    parser.add_argument("--trials", type=int, default=200, help="number of trials (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--demos", type=int, default=5, help="demonstrations per tube, 5 to 30 (default 5)"
    )
    parser.add_argument(
        "--classes",
        default=",".join(harness.SIZE_CLASSES),
        help="push size classes to draw from, comma-separated (default "
        f"{','.join(harness.SIZE_CLASSES)})",
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="worker processes (default 1: this process)"
    )
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="JSON report")
    parser.add_argument(
        "--check", action="store_true", help="exit 1 when a target of the harness is missed"
    )
    add_progress_argument(parser)


def _print_table(rows: list[list[object]]) -> None:
    header = harness.TABLE_HEADER
    cells = [[str(h) for h in header]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, row in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


def run(args: argparse.Namespace) -> int:
    """Run ``pft recovery``; returns the exit status (0, or 1 for a missed target with --check)."""
    from tqdm import tqdm

    from learner.io.atomic import atomic_write

    robot = load_robot(args.robot)  # a wrong robot file: one line and status 2, before any trial
    classes = tuple(c.strip() for c in str(args.classes).split(",") if c.strip())
    config = harness.RecoveryConfig(
        robot=args.robot,
        trials=args.trials,
        seed=args.seed,
        n_demos=args.demos,
        classes=classes,
        jobs=args.jobs,
    )
    bar = tqdm(
        total=config.trials,
        desc=f"recovery {robot.name}",
        unit="trial",
        file=sys.stderr,
        disable=not show_progress(args),
    )

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    t0 = time.perf_counter()
    try:
        results = harness.run(config, progress)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    summary = harness.summarize(results)
    met = harness.check_targets(summary)
    print(
        f"pft recovery: {robot.name}, {config.trials} trials, seed {config.seed}, "
        f"{config.n_demos} demonstrations, {wall:.1f} s wall ({config.jobs} job(s))"
    )
    _print_table(harness.table_rows(summary))
    print("by push kind:")
    _print_table(harness.table_rows(harness.summarize(results, by="kind")))
    print("targets:")
    for name, ok in met.items():
        goal = harness.TARGETS.get(name, 0)
        print(f"  {'met ' if ok else 'MISS'}  {name} (target {goal})")
    if args.json is not None:
        payload = harness.report(config, results, wall)
        atomic_write(args.json, json.dumps(payload, indent=2, allow_nan=False) + "\n")
        print(f"report written to {args.json}")
    if args.check and not all(met.values()):
        return 1
    return 0
