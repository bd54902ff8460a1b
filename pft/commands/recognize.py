"""``pft recognize TRAIN_DIR --demo FILE [FILE...]``: recognise demonstrations.

Every subfolder of ``TRAIN_DIR`` is a labelled demonstration set. Each test file is scored
against every label (:class:`learner.recognition.Recognizer`: the label's tube made for the
test's own scene and start, mean log-density per tube step) and one JSON object is printed
per test, one per line::

    {"demo": "path.csv", "label": "to_bin",
     "scores": [{"label": "to_bin", "log_likelihood": 1.23}, ...,
                {"label": "x", "log_likelihood": null, "reason": "..."}]}

sorted best first; a label that cannot explain the test has ``log_likelihood`` null and a
reason, and ``label`` is null when no label can.

The covariance floor: by default the one cross-validation on the training sets chooses, one
for every label (:func:`learner.recognition.common_floor`); ``--floor-ratio F`` gives it
instead. One line on stderr says which floor the tubes use.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from learner.construction import DEFAULT_FLOOR_RATIO
from learner.errors import LearnerError
from learner.io.demo_files import read_demo_sets, read_demonstration
from learner.motion_vars import DEFAULT_RELEVANCE
from learner.recognition import Recognizer, Score


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pft recognize``."""
    parser.add_argument(
        "train", type=Path, metavar="TRAIN_DIR", help="folder of labelled demonstration sets"
    )
    parser.add_argument(
        "--demo",
        type=Path,
        nargs="+",
        required=True,
        metavar="FILE",
        help="demonstration CSV files to recognise",
    )
    parser.add_argument("--n-similar", type=int, default=None, metavar="K")
    parser.add_argument(
        "--relevance",
        type=float,
        default=DEFAULT_RELEVANCE,
        metavar="R",
        help="motion-variable threshold as a fraction of the scene scale (default %(default)s)",
    )
    parser.add_argument(
        "--floor-ratio",
        type=float,
        default=None,
        metavar="F",
        help="smallest tube standard deviation as a fraction of the scene scale (default: "
        "chosen by cross-validation on the training sets, one floor for every label)",
    )
    parser.add_argument(
        "--no-split", action="store_true", help="one tube per label (no pattern split)"
    )
    parser.add_argument(
        "--free-start",
        action="store_true",
        help="do not pin the tubes' start to the test's first sample",
    )


def _score(s: Score) -> dict[str, Any]:
    if math.isinf(s.log_likelihood):
        return {"label": s.label, "log_likelihood": None, "reason": s.reason}
    return {"label": s.label, "log_likelihood": s.log_likelihood}


def run(args: argparse.Namespace) -> int:
    """Score every test file; print one JSON line each. Returns 0.

    Raises:
        DemonstrationError: the training sets or a test file cannot be read.
    """
    if args.floor_ratio is not None and not (
        math.isfinite(args.floor_ratio) and args.floor_ratio > 0.0
    ):
        raise LearnerError(
            f"--floor-ratio {args.floor_ratio!r}: expected a positive fraction of the scene scale"
        )
    train = read_demo_sets(args.train)
    tests = [read_demonstration(p) for p in args.demo]
    recognizer = Recognizer(
        train,
        relevance=args.relevance,
        n_similar=args.n_similar,
        split=not args.no_split,
        pin_start=not args.free_start,
        floor_ratio=args.floor_ratio,
    )
    if args.floor_ratio is not None:
        how = "given by --floor-ratio"
        floor = float(args.floor_ratio)
    elif recognizer.chosen_floor is not None:
        how = "chosen by cross-validation on the training sets"
        floor = recognizer.chosen_floor
    else:
        how = "the default: no label has enough demonstrations to cross-validate"
        floor = DEFAULT_FLOOR_RATIO
    print(
        f"pft recognize: covariance floor {floor:.6g} of the scene scale ({how})",
        file=sys.stderr,
    )
    for path, demo in zip(args.demo, tests, strict=True):
        ranked = recognizer.scores(demo)
        best = ranked[0].label if not math.isinf(ranked[0].log_likelihood) else None
        line = {"demo": str(path), "label": best, "scores": [_score(s) for s in ranked]}
        print(json.dumps(line), flush=True)
    return 0
