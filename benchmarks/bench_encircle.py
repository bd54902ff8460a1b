"""The Fig. 6 comparison and loops about the bin: clockwise against counter-clockwise, 5 seeds.

Two experiments, each per seed with 50 scripted demonstrations of each direction, 30 for
training and 20 held out; every held-out case is classified by the PFT recogniser and the GMM
baseline:

* ``encircle`` (:func:`learner.experiments.classification.run_encircle`): the paper's Fig. 6,
  :mod:`learner.demonstrators.sim2d`'s spiral about the bin;
* ``loops`` (:func:`learner.experiments.classification.run_loops`): loops about the bin from
  :mod:`learner.demonstrators.loops`, whose radius, entry bearing, number of turns (1-2),
  release point and speed vary, so that no key time is on the loop.

The margin of a case is the PFT score of its true direction minus that of the other one [nats
per tube step]; positive means right. The paper: PFT "recognized the direction of motion in all
test cases", the GMM "only slightly better than random chance".
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import print_table, write_json
from learner.experiments.classification import (
    ENCIRCLE_MOTIONS,
    LOOP_MOTIONS,
    ClassificationResult,
    run_encircle,
    run_loops,
)

SEEDS = (0, 1, 2, 3, 4)
WORKERS = 2
EXPERIMENTS: tuple[tuple[str, Callable[..., ClassificationResult], tuple[str, ...]], ...] = (
    ("encircle", run_encircle, ENCIRCLE_MOTIONS),
    ("loops", run_loops, LOOP_MOTIONS),
)


def _runs(run: Callable[..., ClassificationResult], motions: tuple[str, ...]) -> list[Any]:
    runs: list[dict[str, Any]] = []
    for seed in SEEDS:
        r = run(seed=seed, workers=WORKERS)
        margins = []
        for c in r.cases:
            other = next(m for m in motions if m != c.label)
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
    return runs


def main(out_dir: Path) -> dict[str, Any]:
    result: dict[str, Any] = {"seeds": list(SEEDS)}
    for name, run, motions in EXPERIMENTS:
        runs = _runs(run, motions)
        rows: list[list[object]] = [
            [x["seed"], x["n_cases"], x["pft_wrong"], f"{x['pft_min_margin']:.1f}",
             f"{x['pft_median_margin']:.1f}", f"{100 * x['gmm_accuracy']:.1f}",
             f"{x['seconds']:.1f}"]
            for x in runs
        ]  # fmt: skip
        print_table(
            f"{name} CW vs CCW, 30 train / 20 test per direction, {WORKERS} workers",
            ["seed", "cases", "PFT wrong", "PFT min margin", "PFT median margin", "GMM %",
             "wall s"],
            rows,
        )  # fmt: skip
        result[name] = {
            "runs": runs,
            "pft_wrong_total": sum(x["pft_wrong"] for x in runs),
            "cases_total": sum(x["n_cases"] for x in runs),
            "gmm_mean_accuracy": float(np.mean([x["gmm_accuracy"] for x in runs])),
        }
    write_json(out_dir, "bench_encircle", result)
    return result
