"""``pft show-tube TUBE.json [--demos DIR] -o FILE.png``: draw a tube, and where it came from.

A 3-D tube is drawn in a 3-D view and a top view, a 2-D tube in its plane: the tube's mean
(black, dashed), its 95 % boundary (blue), its start and end, where its contact begins (grasp)
and ends (release), the points of the environment it was made for, and, with ``--demos``, the
demonstrations it was learned from (grey). A caption under the panels says what is shown
(:func:`pft.figures.tube_figure`). Examples::

    pft show-tube demo_out/tube.json --demos demo_out/demos -o tube.png
    pft learn demos/to_bin --env env.json -o tube.json && pft show-tube tube.json -o tube.png

``--demos`` is a demonstration set (a folder of CSV files) or a folder of sets (``DEMOS/``),
from which the set named like the tube's label is taken. Prints the file written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from pft.figures import FigureError

if TYPE_CHECKING:
    from learner.demonstration import Demonstration


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``show-tube`` to ``parser``."""
    parser.add_argument("tube", type=Path, metavar="TUBE.json", help="a tube file (pft.tube/1)")
    parser.add_argument(
        "--demos",
        type=Path,
        default=None,
        metavar="DIR",
        help="the demonstrations to draw with it: a set (folder of CSV files) or DEMOS/ holding "
        "a set named like the tube's label",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    parser.add_argument(
        "--units", default="m", help="unit of the tube's coordinates, for the axes (default m)"
    )
    parser.add_argument("--title", default=None, help="the figure's title")


def demos_for(folder: Path, label: str) -> list[Demonstration]:
    """The demonstrations of ``folder``: a set, or the set named ``label`` in a folder of sets.

    Raises:
        DemonstrationError: the folder or a file in it cannot be read.
        FigureError: a folder of sets without one named ``label``.
    """
    from learner.io.demo_files import read_demo_set, read_demo_sets

    if any(folder.glob("*.csv")):
        return read_demo_set(folder)
    sets = read_demo_sets(folder)
    if label not in sets:
        raise FigureError(
            f"{folder}: no demonstration set named like the tube's label {label!r} (it has "
            f"{', '.join(sorted(sets))}); give the set's folder"
        )
    return sets[label]


def run(args: argparse.Namespace) -> int:
    """Draw the tube; 0 on success (errors are one line, status 2, by the dispatcher).

    Raises:
        TubeFileError: the tube file cannot be read.
        DemonstrationError: the demonstrations cannot be read.
        FigureError: the tube cannot be drawn (not 2-D or 3-D, demonstrations of another
            dimension, no set of the tube's label).
    """
    from learner.io.tube_file import read_tube
    from pft.figures import tube_figure

    tube = read_tube(args.tube)
    demos = [] if args.demos is None else demos_for(args.demos, tube.label)
    out = tube_figure(
        tube, args.output, demos, units=args.units, title=args.title, source=str(args.tube)
    )
    extra = f" with {len(demos)} demonstrations" if demos else ""
    print(f"{out}: tube {tube.label!r} ({tube.dim}-D, {tube.n_steps} steps){extra}")
    return 0
