"""The paper's experiments (Section V), the LASA experiment and the GMM baseline they compare to.

- :mod:`learner.experiments.classification`: Table I, encircle (Fig. 6) and loops about the
  bin, PFT against GMM;
- :mod:`learner.experiments.lasa`: the LASA leave-one-out experiment;
- :mod:`learner.experiments.gmm`: the GMM/GMR baseline (EM with BIC);
- :mod:`learner.experiments.figures`: the figures of both;
- :mod:`learner.experiments.runner`: how an experiment's cases run and its JSON is written.
"""

from learner.errors import ExperimentError
from learner.experiments.classification import (
    ClassificationResult,
    classify_tests,
    format_classification,
    format_seeds,
    run_classification,
    run_encircle,
    run_loops,
    run_seeds,
    run_table1,
    split_train_test,
)
from learner.experiments.lasa import LasaResult, format_lasa, run_lasa, subsample

__all__ = [
    "ClassificationResult",
    "ExperimentError",
    "LasaResult",
    "classify_tests",
    "format_classification",
    "format_lasa",
    "format_seeds",
    "run_classification",
    "run_encircle",
    "run_lasa",
    "run_loops",
    "run_seeds",
    "run_table1",
    "split_train_test",
    "subsample",
]
