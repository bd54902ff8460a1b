"""LASA handwriting: leave-one-demonstration-out recognition and reproduction, PFT vs GMM.

Twelve shapes of 7 demonstrations each (11 single-pattern shapes and ``Multi_Models_1``,
which is split into pattern sub-tubes by :mod:`learner.multimodel`); every demonstration is
held out in turn, the recognisers are trained on all the others, and the held-out one is
classified among the 12 shapes (:func:`learner.experiments.classification.run_lasa`). Reproduction
error: DTW cost between the held-out demonstration and its own shape's tube mean (PFT) or GMM/GMR
path (baseline), divided by its number of samples [dataset units]. Run on the full 1000-sample
strokes and on every 4th sample.

Data: ``../shared/datasets/lasa`` next to the project (this benchmark is skipped with a
message when it is absent).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.common import print_table, write_json
from learner.experiments.lasa import format_lasa, run_lasa

LASA_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "lasa"
STRIDES = (1, 4)
WORKERS = 2


def main(out_dir: Path) -> dict[str, Any]:
    if not LASA_DIR.is_dir():
        print(f"bench_lasa: no LASA data at {LASA_DIR}; nothing measured")
        return {}
    runs: list[dict[str, Any]] = []
    for stride in STRIDES:
        r = run_lasa(LASA_DIR, stride=stride, workers=WORKERS)
        print(format_lasa(r))
        runs.append(
            {
                "stride": stride,
                "pft_single_pattern": r.accuracy("pft", False),
                "pft_multi_pattern": r.accuracy("pft", True),
                "gmm_single_pattern": r.accuracy("gmm", False),
                "gmm_multi_pattern": r.accuracy("gmm", True),
                "misclassified": [
                    {"shape": c.shape, "index": c.index, "pft": c.pft, "gmm": c.gmm}
                    for c in r.cases
                    if c.pft != c.shape or c.gmm != c.shape
                ],
                "per_shape": r.per_shape(),
                "seconds": r.seconds,
            }
        )
    rows: list[list[object]] = [
        [x["stride"], f"{100 * x['pft_single_pattern']:.1f}",
         f"{100 * x['pft_multi_pattern']:.1f}", f"{100 * x['gmm_single_pattern']:.1f}",
         f"{100 * x['gmm_multi_pattern']:.1f}", f"{x['seconds']:.1f}"]
        for x in runs
    ]  # fmt: skip
    print_table(
        f"LASA leave-one-out accuracy (%), {WORKERS} workers",
        ["stride", "PFT single", "PFT Multi_Models_1", "GMM single", "GMM Multi_Models_1",
         "wall s"],
        rows,
    )  # fmt: skip
    result = {"data": str(LASA_DIR), "workers": WORKERS, "runs": runs}
    write_json(out_dir, "bench_lasa", result)
    return result
