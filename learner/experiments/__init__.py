"""The paper's experiments (Section V), the LASA experiment and the GMM baseline they compare to.

- :mod:`learner.experiments.classification`: Table I and encircle (Fig. 6), PFT against GMM;
  the LASA leave-one-out experiment;
- :mod:`learner.experiments.gmm`: the GMM/GMR baseline (EM with BIC);
- :mod:`learner.experiments.figures`: the figures of both.
"""

from learner.experiments.classification import (
    ClassificationResult,
    ExperimentError,
    LasaResult,
    classify_tests,
    format_classification,
    format_lasa,
    run_classification,
    run_encircle,
    run_lasa,
    run_table1,
    split_train_test,
    subsample,
)

__all__ = [
    "ClassificationResult",
    "ExperimentError",
    "LasaResult",
    "classify_tests",
    "format_classification",
    "format_lasa",
    "run_classification",
    "run_encircle",
    "run_lasa",
    "run_table1",
    "split_train_test",
    "subsample",
]
