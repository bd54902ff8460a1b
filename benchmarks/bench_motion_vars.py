"""Motion variables found on fresh simulated demonstration sets: how often exactly right.

For every motion of :mod:`learner.demonstrators.sim2d`, 100 independent draws of 30 fresh
demonstrations (seeds 10000..10099) go through
:func:`learner.motion_vars.identify_motion_variables`, and a draw counts as right when the relevant
variables are *exactly* the intended ones, no more, no fewer (key 1 is the grasp, key 2 the
release; position variables only):

- ``to_bin``: effector at the box at the grasp, at the bin at the release;
- ``left_one``: at the box at the grasp, displaced by (-1, 0) from the grasp at the release;
- ``to_x``: at the box at the grasp, at the fixed point (5, 5) at the release (an ``abs``
  variable; ``relobj`` to the landmark x with a zero offset says the same and also counts);
- ``encircle_cw`` / ``encircle_ccw``: at the box at the grasp, at (0, -2) from the bin at the
  release.

A variable's mean must lie within :data:`MEAN_TOL` of the intended value.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import print_table, write_json
from learner.demonstrators import sim2d
from learner.motion_vars import MotionVariable, identify_motion_variables

N_DRAWS = 100
N_DEMOS = 30
SEED0 = 10000
MEAN_TOL = 0.15

# per motion: alternatives, each a set of (kind, key, ref_key, object, mean)
Spec = tuple[str, int, int | None, str | None, tuple[float, float]]
_BOX = ("relobj", 1, None, "box", (0.0, 0.0))
INTENDED: dict[str, list[list[Spec]]] = {
    "to_bin": [[_BOX, ("relobj", 2, None, "bin", (0.0, 0.0))]],
    "left_one": [[_BOX, ("relmot", 2, 1, None, (-1.0, 0.0))]],
    "to_x": [
        [_BOX, ("abs", 2, None, None, (5.0, 5.0))],
        [_BOX, ("relobj", 2, None, "x", (0.0, 0.0))],
    ],
    "encircle_cw": [[_BOX, ("relobj", 2, None, "bin", (0.0, -2.0))]],
    "encircle_ccw": [[_BOX, ("relobj", 2, None, "bin", (0.0, -2.0))]],
}


def _matches(found: list[MotionVariable], spec: list[Spec]) -> bool:
    if len(found) != len(spec):
        return False
    for v, (kind, key, ref, obj, mean) in zip(
        sorted(found, key=lambda v: v.key), sorted(spec, key=lambda s: s[1]), strict=True
    ):
        if (v.kind, v.quantity, v.key, v.ref_key, v.object) != (kind, "position", key, ref, obj):
            return False
        if float(np.linalg.norm(v.mean - np.array(mean))) > MEAN_TOL:
            return False
    return True


def main(out_dir: Path) -> dict[str, Any]:
    per_motion: dict[str, Any] = {}
    rows = []
    for motion in sim2d.MOTIONS:
        t0 = time.perf_counter()
        right = 0
        failures = []
        for k in range(N_DRAWS):
            demos = sim2d.generate(motion, N_DEMOS, SEED0 + k)
            found = identify_motion_variables(demos)
            if any(_matches(found, spec) for spec in INTENDED[motion]):
                right += 1
            else:
                failures.append({"seed": SEED0 + k, "found": [v.describe() for v in found]})
        seconds = time.perf_counter() - t0
        per_motion[motion] = {
            "right": right,
            "draws": N_DRAWS,
            "fraction": right / N_DRAWS,
            "failures": failures[:10],
            "seconds": seconds,
        }
        rows.append([motion, f"{right}/{N_DRAWS}", f"{100 * right / N_DRAWS:.0f}",
                     f"{seconds:.1f}"])  # fmt: skip
    print_table(
        f"motion variables exactly right, {N_DRAWS} draws of {N_DEMOS} demonstrations",
        ["motion", "right", "%", "s"],
        rows,
    )
    result = {
        "draws": N_DRAWS,
        "demos_per_draw": N_DEMOS,
        "mean_tolerance": MEAN_TOL,
        "motions": per_motion,
        "target_fraction": 0.95,
    }
    write_json(out_dir, "bench_motion_vars", result)
    return result
