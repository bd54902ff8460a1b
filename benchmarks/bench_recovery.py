"""The disturbance-recovery harness at scale: the box-to-platform task on ATHLETE, pushed.

Runs :func:`pft.recovery.run` (the same code as ``pft recovery``) for
``PFT_RECOVERY_TRIALS`` trials (default 200, the run the harness's targets are set for) on
``PFT_RECOVERY_JOBS`` worker processes (default: all cores), prints one row per push size
class, the targets (:data:`pft.recovery.TARGETS`), and the wall time, and writes everything to
``bench_out/bench_recovery.json``.

    python -m benchmarks bench_recovery
    PFT_RECOVERY_TRIALS=20 python -m benchmarks bench_recovery      # a quick look
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from benchmarks.common import print_table, write_json
from pft import recovery as harness


def main(out_dir: Path) -> dict[str, Any]:
    trials = int(os.environ.get("PFT_RECOVERY_TRIALS", "200"))
    jobs = int(os.environ.get("PFT_RECOVERY_JOBS", str(os.cpu_count() or 1)))
    robot = os.environ.get("PFT_RECOVERY_ROBOT", "athlete")
    config = harness.RecoveryConfig(robot=robot, trials=trials, seed=0, jobs=jobs)
    t0 = time.perf_counter()
    results = harness.run(config)
    wall = time.perf_counter() - t0
    summary = harness.summarize(results)
    print_table(
        f"recovery harness: {robot}, {trials} trials, {jobs} jobs, {wall:.0f} s wall",
        harness.TABLE_HEADER,
        harness.table_rows(summary),
    )
    print_table(
        "by push kind", harness.TABLE_HEADER, harness.table_rows(harness.summarize(results, "kind"))
    )
    met = harness.check_targets(summary)
    print_table(
        "targets",
        ("target", "goal", "met"),
        [(k, str(harness.TARGETS.get(k, 0)), "yes" if ok else "NO") for k, ok in met.items()],
    )
    per_trial = [r.wall_time for r in results]
    print(
        f"trial wall time: median {sorted(per_trial)[len(per_trial) // 2]:.1f} s, "
        f"max {max(per_trial):.1f} s; simulated {sum(r.sim_time for r in results):.0f} s"
    )
    payload = harness.report(config, results, wall)
    write_json(out_dir, "bench_recovery", payload)
    return payload
