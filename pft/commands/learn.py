"""``pft learn DEMOS/<label> --env ENV.json -o TUBE.json``: make the tube for a new scene.

Algorithm 1 of the paper (:func:`learner.construction.learn_pft`): identify the motion variables of
the set, then make the tube for the environment in ``ENV.json`` and write it atomically as
``pft.tube/1`` JSON. ``--start X Y [Z]`` pins the tube's first step (the robot's current
effector position). ``--split`` first splits a set of several patterns
(:mod:`learner.multimodel`) and uses the pattern whose demonstrations start most like the new
scene. Prints one summary line.

A demonstration that looks cut short (:func:`learner.io.demo_files.truncation_warnings`: no
final line break, or far fewer samples or a far shorter duration than the others of its set)
is reported on stderr, one line each, and the tube is made anyway; with ``--strict`` such a
set is refused (exit status 2) and no tube is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from learner.construction import DEFAULT_FLOOR_RATIO, make_pft
from learner.errors import DemonstrationError, LearnerError, TubeConstructionError
from learner.io.demo_files import read_demo_set, truncation_warnings
from learner.io.environment_file import read_environment
from learner.io.tube_file import write_tube
from learner.motion_vars import DEFAULT_RELEVANCE, identify_motion_variables, scene_scale
from learner.multimodel import make_multi_pft, nearest_group, split_patterns


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pft learn``."""
    parser.add_argument("demos", type=Path, metavar="DEMOS/<label>", help="a demonstration set")
    parser.add_argument(
        "--env", type=Path, required=True, metavar="ENV.json", help="the new environment"
    )
    parser.add_argument(
        "-o", "--out", type=Path, required=True, metavar="TUBE.json", help="tube file to write"
    )
    parser.add_argument(
        "--n-similar",
        type=int,
        default=None,
        metavar="K",
        help="similarly initialised demonstrations to use (default min(D, 10), >= d + 2)",
    )
    parser.add_argument(
        "--relevance",
        type=float,
        default=DEFAULT_RELEVANCE,
        metavar="R",
        help="motion-variable threshold as a fraction of the scene scale (default %(default)s)",
    )
    parser.add_argument(
        "--start",
        type=float,
        nargs="+",
        default=None,
        metavar="X",
        help="pin the tube's start at this effector position (2 or 3 numbers)",
    )
    parser.add_argument(
        "--length", type=int, default=None, metavar="N", help="number of tube steps"
    )
    parser.add_argument(
        "--floor-ratio",
        type=float,
        default=DEFAULT_FLOOR_RATIO,
        metavar="F",
        help="smallest tube standard deviation as a fraction of the scene scale "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--split",
        action="store_true",
        help="split a multi-pattern set and use the pattern nearest the new scene",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="refuse a set in which a demonstration looks cut short (default: warn)",
    )


def run(args: argparse.Namespace) -> int:
    """Make and write the tube. Returns 0.

    Raises:
        DemonstrationError: the set cannot be read, or (``--strict``) a demonstration looks
            cut short.
        EnvironmentFileError: the environment cannot be read.
        MotionVariableError: the variables cannot be identified.
        TubeConstructionError: the tube cannot be made (missing object, too few demos, ...).
    """
    demos = read_demo_set(args.demos)
    warnings = truncation_warnings(demos)
    if warnings and getattr(args, "strict", False):
        first = warnings[0]
        more = f" (and {len(warnings) - 1} more)" if len(warnings) > 1 else ""
        raise DemonstrationError(
            first.split(": looks truncated", 1)[0],
            f"looks truncated{first.split(': looks truncated', 1)[1]}{more}; --strict refuses "
            "the set (remove or repair the file, or leave out --strict to learn anyway)",
        )
    for warning in warnings:
        print(f"pft learn: warning: {warning}", file=sys.stderr)
    env = read_environment(args.env, allow_empty=True)
    start = None if args.start is None else np.asarray(args.start, dtype=np.float64)
    if start is not None and start.shape != (demos[0].dim,):
        raise TubeConstructionError(
            f"--start has {start.shape[0]} numbers; the demonstrations are {demos[0].dim}-D"
        )
    scale = scene_scale(demos)
    variables = identify_motion_variables(demos, args.relevance, scale=scale)
    note = ""
    if args.split:
        split = split_patterns(demos, variables, scale=scale)
        groups = [[demos[i] for i in g] for g in split.groups]
        g = nearest_group(groups, env, variables, start=start)
        made = make_multi_pft(
            groups,
            env,
            variables,
            start=start,
            n_similar=args.n_similar,
            scale=scale,
            floor_ratio=args.floor_ratio,
            length=args.length,
        )[g]
        if isinstance(made, LearnerError):
            raise made
        tube = made
        note = f", pattern {g + 1} of {len(groups)} ({len(groups[g])} demonstrations)"
    else:
        tube = make_pft(
            demos,
            env,
            variables,
            args.n_similar,
            start=start,
            length=args.length,
            floor_ratio=args.floor_ratio,
            scale=scale,
        )
    write_tube(args.out, tube)
    kinds = ", ".join(
        f"{v['kind']}({v['object']})" if v["object"] else str(v["kind"]) for v in tube.variables
    )
    print(
        f"{args.out}: tube {tube.label!r}, {tube.n_steps} steps of {tube.dt:.4g} s, "
        f"{tube.n_demonstrations} demonstrations, variables [{kinds}]{note}"
    )
    return 0
