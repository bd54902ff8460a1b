"""Forward kinematics plus the six tool-frame Jacobians of ATHLETE, per call from Python.

What the executor does every tick for ATHLETE: one :meth:`Kinematics.update` (forward
kinematics, joint Jacobians, frame placements) and the translational Jacobians of the six
limb tool frames (the tool and the five stance wheels). Measured side by side with the same
work written directly against Pinocchio, the reference for the wrapper's overhead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from benchmarks.common import print_table, summary_ms, time_calls, write_json
from robot_models import Kinematics, load

REPEAT = 3000
WHEELS = tuple(f"limb{i}_tool" for i in range(1, 7))


def _cases(fixed_base: bool) -> dict[str, Any]:
    robot = load("athlete", fixed_base=fixed_base)
    q = robot.configuration("manipulate")
    kin = Kinematics(robot)
    model, data = robot.model, robot.create_data()
    ids = [robot.frame_id(f) for f in WHEELS]

    def wrapped() -> None:
        kin.update(q)
        for f in WHEELS:
            kin.jacobian(f)

    def raw() -> None:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for fid in ids:
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]

    def update_only() -> None:
        kin.update(q)

    def jacobians_only() -> None:
        for f in WHEELS:
            kin.jacobian(f)

    return {
        "Kinematics: update + 6 jacobians": wrapped,
        "raw Pinocchio: same work": raw,
        "Kinematics.update only": update_only,
        "Kinematics: 6 jacobians only": jacobians_only,
    }


def main(out_dir: Path) -> dict[str, Any]:
    results: dict[str, Any] = {}
    rows = []
    for fixed_base in (False, True):
        base = "fixed base (nv 36)" if fixed_base else "floating base (nv 42)"
        cases = _cases(fixed_base)
        timings = {name: time_calls(fn, REPEAT, warmup=100) for name, fn in cases.items()}
        reference = float(np.median(timings["raw Pinocchio: same work"]))
        for name, samples in timings.items():
            stats = summary_ms(samples)
            stats["ratio_to_raw"] = float(np.median(samples)) / reference
            results[f"{base}: {name}"] = stats
            rows.append(
                [
                    base,
                    name,
                    1e3 * stats["median_ms"],
                    1e3 * stats["p99_ms"],
                    f"{stats['ratio_to_raw']:.2f}",
                ]
            )
    print_table(
        "ATHLETE forward kinematics + six tool-frame Jacobians, per call",
        ["model", "case", "median [us]", "p99 [us]", "x raw"],
        rows,
    )
    write_json(out_dir, "bench_kinematics", {"repeat": REPEAT, "results": results})
    return results


if __name__ == "__main__":
    main(Path("bench_out"))
