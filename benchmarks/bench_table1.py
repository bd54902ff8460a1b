"""Table I of the paper on the simulated 2D motions: PFT against the GMM baseline, 5 seeds.

Every seed scripts 50 demonstrations of each of ``to_bin``, ``left_one`` and ``to_x``
(:mod:`learner.demonstrators.sim2d`), trains on a random 30 of each and classifies the other 20
with the PFT recogniser and the GMM baseline
(:func:`learner.experiments.classification.run_table1`). The paper reports 93 % (PFT) and 55 %
(GMM) on one such split of its own human demonstrations. The wall time of each seed is the time
``pft experiment table1`` takes with two worker processes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.common import print_table, write_json
from learner.experiments.classification import format_classification, run_table1

SEEDS = (0, 1, 2, 3, 4)
WORKERS = 2


def main(out_dir: Path) -> dict[str, Any]:
    runs: list[dict[str, Any]] = []
    for seed in SEEDS:
        r = run_table1(seed=seed, workers=WORKERS)
        if seed == SEEDS[0]:
            print(format_classification(r))
        runs.append(
            {
                "seed": seed,
                "pft_accuracy": r.pft.accuracy,
                "gmm_accuracy": r.gmm.accuracy,
                "pft_label_accuracy": r.pft.label_accuracy(),
                "gmm_label_accuracy": r.gmm.label_accuracy(),
                "pft_confusion": r.pft.counts.tolist(),
                "gmm_confusion": r.gmm.counts.tolist(),
                "seconds": r.seconds,
            }
        )
    n = len(runs)
    pft_mean = sum(x["pft_accuracy"] for x in runs) / n
    gmm_mean = sum(x["gmm_accuracy"] for x in runs) / n
    rows: list[list[object]] = [
        [x["seed"], f"{100 * x['pft_accuracy']:.1f}", f"{100 * x['gmm_accuracy']:.1f}",
         f"{x['seconds']:.1f}"]
        for x in runs
    ]  # fmt: skip
    rows.append(["mean", f"{100 * pft_mean:.1f}", f"{100 * gmm_mean:.1f}", ""])
    print_table(
        f"Table I, 30 train / 20 test per motion, {WORKERS} workers",
        ["seed", "PFT %", "GMM %", "wall s"],
        rows,
    )
    result = {
        "seeds": list(SEEDS),
        "workers": WORKERS,
        "runs": runs,
        "pft_mean_accuracy": pft_mean,
        "gmm_mean_accuracy": gmm_mean,
        "pft_min_accuracy": min(x["pft_accuracy"] for x in runs),
        "target_pft_accuracy": 0.95,
    }
    write_json(out_dir, "bench_table1", result)
    return result
