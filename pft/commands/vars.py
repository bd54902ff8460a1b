"""``pft vars DEMOS/<label>``: print the motion variables of a demonstration set as JSON.

Runs Algorithm 2 (:mod:`learner.motion_vars`) and prints one JSON object::

    {"label": ..., "n_demonstrations": D, "key_times": [[...], ...], "contact_at_keys": [...],
     "scale": L, "position_threshold": ..., "orientation_threshold": ...,
     "variables": [{"kind", "quantity", "key", "ref_key", "object", "mean", "covariance",
                    "spread"}, ...],
     "frames": [{"segment": s, "keys": [s, s + 1], "frame": "keys" | "world" | "start" |
                 "object(<name>)", "ratio_to_world": V / V_world}, ...],
     "frame_critical_ratio": ...}

``key``/``ref_key`` index the key times (0-based columns of ``key_times``, whose entries are
0-based sample indices). ``frames`` is the frame each segment (from key s to key s + 1) is
normalised in, chosen by :mod:`learner.frame_choice`: the spread of the time-aligned segment
in each candidate frame, and the chosen one's ratio to the world frame's. ``--all`` adds every
candidate variable with its verdict (``relevant``, ``wide``, ``trivial``, ``redundant``) and
the reason, and every candidate frame of every segment with its spread.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from learner.frame_choice import analyze_frames
from learner.io.demo_files import read_demo_set
from learner.motion_vars import (
    DEFAULT_ORIENTATION_THRESHOLD,
    DEFAULT_RELEVANCE,
    Candidate,
    MotionVariable,
    analyze_motion_variables,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pft vars``."""
    parser.add_argument("demos", type=Path, metavar="DEMOS/<label>", help="a demonstration set")
    parser.add_argument(
        "--relevance",
        type=float,
        default=DEFAULT_RELEVANCE,
        metavar="R",
        help="position threshold as a fraction of the scene scale (default %(default)s)",
    )
    parser.add_argument(
        "--orientation-threshold",
        type=float,
        default=math.degrees(DEFAULT_ORIENTATION_THRESHOLD),
        metavar="DEG",
        help="orientation threshold [degrees] (default %(default).0f)",
    )
    parser.add_argument(
        "--all",
        action="store_true",
        help="also list every candidate variable with its verdict and every candidate frame",
    )


def _variable(v: MotionVariable) -> dict[str, Any]:
    return {**v.to_obj(), "spread": v.spread}


def _candidate(c: Candidate) -> dict[str, Any]:
    return {**_variable(c.variable), "status": c.status, "note": c.note}


def run(args: argparse.Namespace) -> int:
    """Identify and print the variables. Returns 0.

    Raises:
        DemonstrationError: the set cannot be read.
        MotionVariableError: the variables cannot be identified (e.g. key-time mismatch).
    """
    demos = read_demo_set(args.demos)
    analysis = analyze_motion_variables(
        demos, args.relevance, orientation_threshold=math.radians(args.orientation_threshold)
    )
    out: dict[str, Any] = {
        "label": demos[0].label,
        "n_demonstrations": len(demos),
        "key_times": analysis.key_times.tolist(),
        "contact_at_keys": analysis.contact.tolist(),
        "scale": analysis.scale,
        "position_threshold": analysis.position_threshold,
        "orientation_threshold": analysis.orientation_threshold,
        "variables": [_variable(v) for v in analysis.variables],
    }
    if len(demos) >= 2:
        frames = analyze_frames(demos, analysis.variables, scale=analysis.scale)
        per_segment = frames.to_obj()
        out["frames"] = [
            {
                "segment": seg["segment"],
                "keys": seg["keys"],
                "frame": seg["frame"],
                "ratio_to_world": next(
                    c["ratio_to_world"] for c in seg["candidates"] if c["frame"] == seg["frame"]
                ),
            }
            for seg in per_segment
        ]
        out["frame_critical_ratio"] = frames.critical_ratio
    if args.all:
        out["candidates"] = [_candidate(c) for c in analysis.candidates]
        if len(demos) >= 2:
            out["frame_candidates"] = per_segment
    print(_render(out))
    return 0


def _render(obj: dict[str, Any]) -> str:
    """JSON with one member per line and one variable (or candidate) per line."""
    parts = []
    for key, value in obj.items():
        if isinstance(value, list) and value and isinstance(value[0], dict | list):
            rows = ",\n".join("    " + json.dumps(v) for v in value)
            text = f"[\n{rows}\n  ]"
        else:
            text = json.dumps(value)
        parts.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(parts) + "\n}"
