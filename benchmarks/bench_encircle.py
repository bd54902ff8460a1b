"""The Fig. 6 comparison: clockwise against counter-clockwise encircling, 5 seeds.

Per seed, 50 scripted demonstrations of each direction (:mod:`learner.demonstrators.sim2d`), 30 for
training and 20 held out; every held-out case is classified by the PFT recogniser and the GMM
baseline (:func:`learner.experiments.classification.run_encircle`). The margin of a case is the PFT
score of its true direction minus that of the other one [nats per tube step]; positive means right.
The paper: PFT "recognized the direction of motion in all test cases", the GMM "only slightly
better than random chance".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import print_table, write_json
from learner.experiments.classification import ENCIRCLE_MOTIONS, run_encircle

SEEDS = (0, 1, 2, 3, 4)
WORKERS = 2


def main(out_dir: Path) -> dict[str, Any]:
    runs: list[dict[str, Any]] = []
    for seed in SEEDS:
        r = run_encircle(seed=seed, workers=WORKERS)
        margins = []
        for c in r.cases:
            other = next(m for m in ENCIRCLE_MOTIONS if m != c.label)
            own, alt = c.pft_scores[c.label], c.pft_scores[other]
            margins.append(
                -np.inf if own is None else (np.inf if alt is None else float(own - alt))
            )
        runs.append(
            {
                "seed": seed,
                "n_cases": len(r.cases),
                "pft_wrong": int(len(r.cases) - np.trace(r.pft.counts)),
                "gmm_wrong": int(len(r.cases) - np.trace(r.gmm.counts)),
                "pft_accuracy": r.pft.accuracy,
                "gmm_accuracy": r.gmm.accuracy,
                "pft_min_margin": float(min(margins)),
                "pft_median_margin": float(np.median(margins)),
                "seconds": r.seconds,
            }
        )
    rows: list[list[object]] = [
        [x["seed"], x["n_cases"], x["pft_wrong"], f"{x['pft_min_margin']:.1f}",
         f"{x['pft_median_margin']:.1f}", f"{100 * x['gmm_accuracy']:.1f}",
         f"{x['seconds']:.1f}"]
        for x in runs
    ]  # fmt: skip
    print_table(
        f"encircle CW vs CCW, 30 train / 20 test per direction, {WORKERS} workers",
        ["seed", "cases", "PFT wrong", "PFT min margin", "PFT median margin", "GMM %",
         "wall s"],
        rows,
    )  # fmt: skip
    result = {
        "seeds": list(SEEDS),
        "runs": runs,
        "pft_wrong_total": sum(x["pft_wrong"] for x in runs),
        "cases_total": sum(x["n_cases"] for x in runs),
        "gmm_mean_accuracy": float(np.mean([x["gmm_accuracy"] for x in runs])),
    }
    write_json(out_dir, "bench_encircle", result)
    return result
