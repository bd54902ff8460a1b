"""``pft learn DEMOS/<label> --env ENV.json -o TUBE.json``: make the tube for a new scene.

Algorithm 1 of the paper (:func:`learner.construction.learn_pft`): identify the motion variables of
the set, then make the tube for the environment in ``ENV.json`` and write it atomically as
``pft.tube/1`` JSON. ``--start X Y [Z]`` pins the tube's first step (the robot's current
effector position). ``--split`` first splits a set of several patterns
(:mod:`learner.multimodel`) and uses the pattern whose demonstrations start most like the new
scene. Prints one summary line.

**Segment frames.** Every segment is normalised in the frame its demonstrations agree best in
(:func:`learner.frame_choice.choose_frames`: the paper's key-target normalisation unless
another frame spreads significantly less); the summary line lists them.

**Via-points and a goal.** ``--via T,X,Y[,Z]`` (repeatable; commas or spaces: ``--via 0.5 1 2``)
makes the tube pass through the point (X, Y[, Z]) [the environment's units, m] at phase T in
[0, 1] (0 the tube's first step, 1 its last); ``--goal X,Y[,Z]`` makes it end there (the
via-point at T = 1). The tube is conditioned on them with the demonstrations' temporal
correlation (:mod:`learner.conditioning`). The environment file may carry via-points too (its
``"via"`` member, :mod:`learner.io.environment_request`); they are taken first, then the
flags'. A via-point the tube cannot pass -- a phase outside [0, 1], the wrong number of
values, or a point outside the demonstrations' support at its phase
(:func:`learner.conditioning.check_support`) -- is an error naming the flag and its value
(exit status 2), and no tube is written.

A demonstration that looks cut short (:func:`learner.io.demo_files.truncation_warnings`: no
final line break, or far fewer samples or a far shorter duration than the others of its set)
is reported on stderr, one line each, and the tube is made anyway; with ``--strict`` such a
set is refused (exit status 2) and no tube is written.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from learner.conditioning import ViaPoint, check_support, condition_build
from learner.construction import DEFAULT_FLOOR_RATIO, build_pft
from learner.errors import DemonstrationError, LearnerError, TubeConstructionError
from learner.frame_choice import choose_frames
from learner.frames import KEYS_FRAME
from learner.io.demo_files import read_demo_set, truncation_warnings
from learner.io.environment_request import read_request
from learner.io.tube_file import write_tube
from learner.motion_vars import DEFAULT_RELEVANCE, identify_motion_variables, scene_scale
from learner.multimodel import make_multi_pft, nearest_group, split_patterns


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pft learn``."""
    parser.add_argument("demos", type=Path, metavar="DEMOS/<label>", help="a demonstration set")
    parser.add_argument(
        "--env",
        type=Path,
        required=True,
        metavar="ENV.json",
        help='the new environment (a "via" member adds via-points; docs/formats.md)',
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
        "--via",
        action="append",
        nargs="+",
        default=None,
        metavar="T,X,Y[,Z]",
        help="pass through (X, Y[, Z]) at phase T in [0, 1] of the tube (repeatable)",
    )
    parser.add_argument(
        "--goal",
        nargs="+",
        default=None,
        metavar="X,Y[,Z]",
        help="end the tube at (X, Y[, Z]) (a via-point at phase 1)",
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
    request = read_request(args.env)
    env = request.environment
    start = None if args.start is None else np.asarray(args.start, dtype=np.float64)
    if start is not None and start.shape != (demos[0].dim,):
        raise TubeConstructionError(
            f"--start has {start.shape[0]} numbers; the demonstrations are {demos[0].dim}-D"
        )
    via, names = _via_points(args, demos[0].dim, request.via, str(args.env))
    scale = scene_scale(demos)
    variables = identify_motion_variables(demos, args.relevance, scale=scale)
    frames = choose_frames(demos, variables, scale=scale) if len(demos) >= 2 else None
    note = ""
    group = demos
    if args.split:
        split = split_patterns(demos, variables, scale=scale, frames=frames)
        groups = [[demos[i] for i in g] for g in split.groups]
        g = nearest_group(groups, env, variables, start=start, frames=frames)
        made = make_multi_pft(
            groups,
            env,
            variables,
            start=start,
            n_similar=args.n_similar,
            scale=scale,
            floor_ratio=args.floor_ratio,
            length=args.length,
            frames=frames,
        )[g]
        if isinstance(made, LearnerError):
            raise made
        tube = made
        group = groups[g]
        note = f", pattern {g + 1} of {len(groups)} ({len(groups[g])} demonstrations)"
    else:
        build = build_pft(
            demos,
            env,
            variables,
            args.n_similar,
            start=start,
            length=args.length,
            floor_ratio=args.floor_ratio,
            scale=scale,
            frames=frames,
        )
        tube = build.tube
    if via:
        check_support(tube, via, names)
        if args.split:
            n_similar = None if args.n_similar is None else min(args.n_similar, len(group))
            build = build_pft(
                group,
                env,
                variables,
                n_similar,
                start=start,
                length=args.length,
                floor_ratio=args.floor_ratio,
                scale=scale,
                min_demos=1,
                frames=frames,
            )
            # the pattern's own tube (a small pattern's covariance is shrunk to the pool)
            build = dataclasses.replace(build, tube=tube)
        conditioned = condition_build(build, via)
        tube = conditioned.tube
        worst = max(conditioned.residuals)
        note += (
            f", conditioned on {len(via)} via-point{'s' if len(via) > 1 else ''} "
            f"(largest miss {worst:.2g})"
        )
    write_tube(args.out, tube)
    kinds = ", ".join(
        f"{v['kind']}({v['object']})" if v["object"] else str(v["kind"]) for v in tube.variables
    )
    shown = ", ".join((f or KEYS_FRAME).describe() for f in frames) if frames else "keys"
    print(
        f"{args.out}: tube {tube.label!r}, {tube.n_steps} steps of {tube.dt:.4g} s, "
        f"{tube.n_demonstrations} demonstrations, variables [{kinds}], frames [{shown}]{note}"
    )
    return 0


def _numbers(flag: str, tokens: list[str]) -> tuple[str, list[float]]:
    """The numbers of one ``--via``/``--goal`` occurrence (commas or spaces) and its text."""
    text = ",".join(tokens)
    parts = [p for t in tokens for p in t.replace(",", " ").split()]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise TubeConstructionError(f"{flag} {text}: expected numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise TubeConstructionError(f"{flag} {text}: expected finite numbers")
    return text, values


def _via_points(
    args: argparse.Namespace, dim: int, from_file: list[ViaPoint], env_name: str
) -> tuple[list[ViaPoint], list[str]]:
    """The via-points of the environment file, ``--via`` and ``--goal``, and their names.

    Raises:
        TubeConstructionError: a value count that is not d + 1 (``--via``) or d
            (``--goal``), a phase outside [0, 1], or a file via-point of another dimension;
            the message names the flag and its value.
    """
    via: list[ViaPoint] = []
    names: list[str] = []
    for i, v in enumerate(from_file):
        name = f"{env_name}: via[{i}]"
        if np.asarray(v.point).shape != (dim,):
            raise TubeConstructionError(
                f"{name}: point has {np.asarray(v.point).size} numbers; the demonstrations "
                f"are {dim}-D"
            )
        via.append(v)
        names.append(name)
    for tokens in args.via or []:
        text, values = _numbers("--via", tokens)
        name = f"--via {text}"
        if len(values) != dim + 1:
            raise TubeConstructionError(
                f"{name}: expected T and {dim} coordinates (T,X,Y{',Z' if dim == 3 else ''}; "
                f"the demonstrations are {dim}-D), got {len(values)} numbers"
            )
        if not 0.0 <= values[0] <= 1.0:
            raise TubeConstructionError(
                f"{name}: the phase T = {values[0]:g} is outside the tube: T is in [0, 1] "
                "(0 the tube's first step, 1 its last)"
            )
        via.append(ViaPoint(values[0], np.asarray(values[1:])))
        names.append(name)
    if args.goal is not None:
        text, values = _numbers("--goal", args.goal)
        name = f"--goal {text}"
        if len(values) != dim:
            raise TubeConstructionError(
                f"{name}: expected {dim} coordinates (the demonstrations are {dim}-D), got "
                f"{len(values)} numbers"
            )
        via.append(ViaPoint(1.0, np.asarray(values)))
        names.append(name)
    phases = sorted(
        ((float(v.phase), n) for v, n in zip(via, names, strict=True)), key=lambda p: p[0]
    )
    for (a, name_a), (b, name_b) in itertools.pairwise(phases):
        if b - a <= 0.0:
            raise TubeConstructionError(
                f"{name_b}: at the same phase {b:g} as {name_a}; give one point per phase"
            )
    return via, names
