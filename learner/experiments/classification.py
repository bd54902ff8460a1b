"""The paper's experiments (Section V) and a LASA recognition experiment, end to end.

- :func:`run_table1` (Table I, Fig. 4): 50 scripted demonstrations per motion (``to_bin``,
  ``left_one``, ``to_x``, :mod:`learner.demonstrators.sim2d`), a random 30 of each for training and
  the other 20 for testing; every test is classified by the PFT
  :class:`~learner.recognition.Recognizer` and by the GMM baseline
  (:class:`~learner.experiments.gmm.GMMRecognizer`); both confusion matrices and the overall
  accuracy.
- :func:`run_encircle` (Fig. 6): the same for ``encircle_cw`` against ``encircle_ccw``, where
  a density over space alone cannot tell the direction.
- :func:`run_lasa`: leave-one-demonstration-out recognition over the shapes of a folder of
  LASA ``.mat`` files (labels = file stems; ``Multi_Models_*`` hold several patterns and are
  split into sub-tubes by :mod:`learner.multimodel`), and the reproduction error of both
  methods: the DTW cost between the held-out demonstration and the tube mean (PFT) or the
  GMM/GMR path (baseline), divided by the held-out demonstration's number of samples [data
  units per sample].

Every experiment is deterministic per seed. The tests of an experiment are independent, so
they can be spread over ``workers`` processes (each builds its own recognisers once); results
do not depend on the number of workers. Progress is shown with tqdm on stderr.

Split for Table I: ``numpy.random.default_rng([seed, 7919]).permutation`` of each motion's
demonstrations; the first ``n_train`` train, the next ``n_test`` test.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from learner.demonstration import Demonstration
from learner.demonstrators import sim2d
from learner.dtw import dtw
from learner.errors import LearnerError
from learner.experiments.gmm import GMMConfig, GMMRecognizer, GroupModel
from learner.recognition import Recognizer, Score

__all__ = [
    "DISPLAY_NAMES",
    "ENCIRCLE_MOTIONS",
    "CaseResult",
    "ClassificationResult",
    "Confusion",
    "ExperimentError",
    "LasaCase",
    "LasaResult",
    "classify_tests",
    "format_classification",
    "format_lasa",
    "is_multi_pattern",
    "run_classification",
    "run_encircle",
    "run_lasa",
    "run_table1",
    "split_train_test",
    "subsample",
]

DISPLAY_NAMES = {
    "to_bin": "Move to bin",
    "left_one": "Move left",
    "to_x": "Move to x",
    "encircle_cw": "Encircle CW",
    "encircle_ccw": "Encircle CCW",
}
"""Row and column names of the printed tables (the paper's Table I wording)."""

ENCIRCLE_MOTIONS = ("encircle_cw", "encircle_ccw")
"""The two motions of the Fig. 6 comparison."""

MULTI_PATTERN_PREFIX = "Multi_Models"
"""LASA files whose stem starts with this mix several patterns."""

_SPLIT_SALT = 7919  # second word of the train/test split seed


class ExperimentError(LearnerError):
    """An experiment was asked for something it cannot do (too few demonstrations, no data)."""


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Confusion:
    """A confusion matrix: rows the true label ("User inputs"), columns the predicted one.

    Attributes:
        labels: the labels, in row/column order.
        counts: shape (L, L), ``counts[i, j]`` tests of label i classified as j.
        rejected: shape (L,), tests of label i no label could explain.
    """

    labels: tuple[str, ...]
    counts: NDArray[np.int64]
    rejected: NDArray[np.int64]

    @classmethod
    def from_pairs(
        cls, labels: Sequence[str], true: Sequence[str], predicted: Sequence[str | None]
    ) -> Confusion:
        """Count (true, predicted) pairs; a prediction of None counts as rejected.

        Raises:
            ExperimentError: a label outside ``labels`` or sequences of different lengths.
        """
        if len(true) != len(predicted):
            raise ExperimentError(f"{len(true)} true labels but {len(predicted)} predictions")
        index = {k: i for i, k in enumerate(labels)}
        counts = np.zeros((len(labels), len(labels)), dtype=np.int64)
        rejected = np.zeros(len(labels), dtype=np.int64)
        for t, p in zip(true, predicted, strict=True):
            if t not in index or (p is not None and p not in index):
                raise ExperimentError(f"label {t!r} or {p!r} is not one of {list(labels)}")
            if p is None:
                rejected[index[t]] += 1
            else:
                counts[index[t], index[p]] += 1
        return cls(tuple(labels), counts, rejected)

    @property
    def n_tests(self) -> int:
        """Number of tests counted."""
        return int(self.counts.sum() + self.rejected.sum())

    @property
    def accuracy(self) -> float:
        """Fraction classified correctly (0 when there are no tests)."""
        n = self.n_tests
        return float(np.trace(self.counts)) / n if n else 0.0

    def label_accuracy(self) -> dict[str, float]:
        """Per true label, the fraction classified correctly."""
        rows = self.counts.sum(axis=1) + self.rejected
        return {
            k: float(self.counts[i, i]) / float(rows[i]) if rows[i] else 0.0
            for i, k in enumerate(self.labels)
        }

    def to_obj(self) -> dict[str, Any]:
        """JSON object: labels, counts (rows true), rejected, accuracy, per-label accuracy."""
        return {
            "labels": list(self.labels),
            "counts": self.counts.tolist(),
            "rejected": self.rejected.tolist(),
            "accuracy": self.accuracy,
            "label_accuracy": self.label_accuracy(),
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _best(scores: Sequence[Score]) -> str | None:
    return scores[0].label if scores and math.isfinite(scores[0].log_likelihood) else None


@dataclass(frozen=True)
class FigureData:
    """What a figure needs from one test, computed where the test was scored.

    Attributes:
        mean: PFT tube mean of the true label for the test's scene, shape (N, 2).
        covariance: its covariances, shape (N, 2, 2).
        gmm_means: GMM component means of the true label, shape (K, 2).
        gmm_covariances: GMM component covariances, shape (K, 2, 2).
    """

    mean: NDArray[np.float64]
    covariance: NDArray[np.float64]
    gmm_means: NDArray[np.float64]
    gmm_covariances: NDArray[np.float64]


@dataclass(frozen=True)
class CaseResult:
    """One classified test demonstration.

    Attributes:
        name: the demonstration's name.
        label: its true label.
        pft: the PFT classification (None when no label could explain it).
        gmm: the GMM baseline's classification (None likewise).
        pft_scores: label -> PFT score [nats per tube step] (None for ``-inf``).
        gmm_scores: label -> GMM mean log-likelihood per sample (None for ``-inf``).
        figure: tube and GMM of the true label, when asked for.
    """

    name: str
    label: str
    pft: str | None
    gmm: str | None
    pft_scores: dict[str, float | None]
    gmm_scores: dict[str, float | None]
    figure: FigureData | None = field(default=None, compare=False)

    def to_obj(self) -> dict[str, Any]:
        """JSON object of the case (without figure data)."""
        return {
            "name": self.name,
            "label": self.label,
            "pft": self.pft,
            "gmm": self.gmm,
            "pft_scores": self.pft_scores,
            "gmm_scores": self.gmm_scores,
        }


@dataclass(frozen=True)
class ClassificationResult:
    """A train/test classification experiment (Table I or the encircle comparison).

    Attributes:
        experiment: "table1" or "encircle".
        seed: the seed.
        labels: the motions, in table order.
        n_train: training demonstrations per motion.
        n_test: test demonstrations per motion.
        train: motion -> names of its training demonstrations.
        cases: every test, in motion order then name.
        pft: the PFT confusion matrix.
        gmm: the GMM baseline's confusion matrix.
        seconds: wall time of the experiment [s].
        files: files written (figures, JSON).
    """

    experiment: str
    seed: int
    labels: tuple[str, ...]
    n_train: int
    n_test: int
    train: dict[str, list[str]]
    cases: list[CaseResult]
    pft: Confusion
    gmm: Confusion
    seconds: float
    files: list[str] = field(default_factory=list)

    def to_obj(self) -> dict[str, Any]:
        """JSON object of the whole result."""
        return {
            "experiment": self.experiment,
            "seed": self.seed,
            "labels": list(self.labels),
            "n_train": self.n_train,
            "n_test": self.n_test,
            "pft": self.pft.to_obj(),
            "gmm": self.gmm.to_obj(),
            "seconds": self.seconds,
            "files": list(self.files),
            "train": self.train,
            "cases": [c.to_obj() for c in self.cases],
        }


# --------------------------------------------------------------------------- classification


def split_train_test(
    demos: Sequence[Demonstration], n_train: int, n_test: int, rng: np.random.Generator
) -> tuple[list[Demonstration], list[Demonstration]]:
    """A random split of one motion's demonstrations into training and test sets.

    Args:
        demos: at least ``n_train + n_test`` demonstrations.
        n_train: size of the training set (>= 1).
        n_test: size of the test set (>= 1).
        rng: the generator (advanced by one permutation).

    Returns:
        ``(train, test)``, each in the demonstrations' original order.

    Raises:
        ExperimentError: too few demonstrations or non-positive sizes.
    """
    if n_train < 1 or n_test < 1:
        raise ExperimentError(f"n_train and n_test must be >= 1, got {n_train} and {n_test}")
    if len(demos) < n_train + n_test:
        raise ExperimentError(
            f"{len(demos)} demonstrations cannot be split into {n_train} train + {n_test} test"
        )
    perm = rng.permutation(len(demos))
    tr = sorted(perm[:n_train].tolist())
    te = sorted(perm[n_train : n_train + n_test].tolist())
    return [demos[i] for i in tr], [demos[i] for i in te]


_STATE: dict[str, Any] = {}  # per-process recognisers of the worker functions below


def _init_classifier(
    train: Mapping[str, Sequence[Demonstration]], gmm_config: GMMConfig | None
) -> None:
    c = gmm_config or GMMConfig()
    pft = Recognizer(
        train, relevance=c.relevance, n_similar=c.n_similar, split=c.split, pin_start=c.pin_start
    )
    _STATE["pft"] = pft
    _STATE["gmm"] = GMMRecognizer(train, gmm_config, analysis=pft)


def _figure_data(pft: Recognizer, gmm: GMMRecognizer, demo: Demonstration) -> FigureData | None:
    """Tube and GMM of the demonstration's true label for its scene (first pattern group)."""
    env, start = demo.initial_environment(), demo.effector[0]
    tubes = [t for t in pft.tubes(demo.label, env, start) if not isinstance(t, LearnerError)]
    models = [m for m in gmm.models(demo.label, env, start) if isinstance(m, GroupModel)]
    if not tubes or not models:
        return None
    return FigureData(
        np.asarray(tubes[0].mean),
        np.asarray(tubes[0].covariance),
        models[0].gmm.means,
        models[0].gmm.covariances,
    )


def _classify_one(demo: Demonstration, with_figure: bool) -> CaseResult:
    pft: Recognizer = _STATE["pft"]
    gmm: GMMRecognizer = _STATE["gmm"]
    ps = pft.scores(demo)
    gs = gmm.scores(demo)
    return CaseResult(
        name=demo.name,
        label=demo.label,
        pft=_best(ps),
        gmm=_best(gs),
        pft_scores={s.label: _finite_or_none(s.log_likelihood) for s in ps},
        gmm_scores={s.label: _finite_or_none(s.log_likelihood) for s in gs},
        figure=_figure_data(pft, gmm, demo) if with_figure else None,
    )


def _run_tasks(
    tasks: Sequence[tuple[Any, ...]],
    fn: Callable[..., Any],
    initializer: Callable[..., None],
    initargs: tuple[Any, ...],
    workers: int,
    progress: bool,
    desc: str,
) -> list[Any]:
    """Run ``fn(*task)`` for every task, in-process or over a process pool, in task order."""
    if workers < 1:
        raise ExperimentError(f"workers must be >= 1, got {workers}")
    bar = tqdm(total=len(tasks), desc=desc, file=sys.stderr, disable=not progress, leave=False)
    try:
        if workers == 1 or len(tasks) <= 1:
            initializer(*initargs)
            out = []
            for t in tasks:
                out.append(fn(*t))
                bar.update(1)
            return out
        with ProcessPoolExecutor(
            max_workers=min(workers, len(tasks)), initializer=initializer, initargs=initargs
        ) as pool:
            futures = [pool.submit(fn, *t) for t in tasks]
            for f in futures:
                f.add_done_callback(lambda _f: bar.update(1))
            return [f.result() for f in futures]
    finally:
        bar.close()
        _STATE.clear()


def classify_tests(
    train: Mapping[str, Sequence[Demonstration]],
    tests: Sequence[Demonstration],
    *,
    figure_for: Sequence[str] = (),
    gmm_config: GMMConfig | None = None,
    workers: int = 1,
    progress: bool = False,
    desc: str = "classify",
) -> list[CaseResult]:
    """Classify every test with the PFT recogniser and the GMM baseline.

    Args:
        train: label -> training demonstrations.
        tests: the test demonstrations (their ``label`` is the truth).
        figure_for: names of tests whose tube and GMM are kept for a figure.
        gmm_config: the baseline's settings (default :class:`~learner.experiments.gmm.GMMConfig`).
        workers: processes to spread the tests over (1: this process).
        progress: show a progress bar on stderr.
        desc: the progress bar's label.

    Returns:
        One result per test, in the order of ``tests``.
    """
    want = set(figure_for)
    tasks = [(d, d.name in want) for d in tests]
    return _run_tasks(
        tasks, _classify_one, _init_classifier, (dict(train), gmm_config), workers, progress,
        desc,
    )  # fmt: skip


def run_classification(
    experiment: str,
    motions: Sequence[str],
    *,
    seed: int = 0,
    n_train: int = 30,
    n_test: int = 20,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
    gmm_config: GMMConfig | None = None,
) -> ClassificationResult:
    """Generate, split, classify; write the figure and JSON when ``out_dir`` is given.

    Args:
        experiment: "table1" (Fig. 4 figure) or "encircle" (Fig. 6 figure).
        motions: the motions of :mod:`learner.demonstrators.sim2d` to compare.
        seed: seed of the demonstrations and of the split.
        n_train: training demonstrations per motion.
        n_test: test demonstrations per motion.
        out_dir: folder for ``<experiment>.json`` and the PNG figure, or None.
        workers: processes (see :func:`classify_tests`).
        progress: show progress on stderr.
        gmm_config: the baseline's settings.

    Returns:
        The result (with the written files listed).
    """
    if experiment not in ("table1", "encircle"):
        raise ExperimentError(f"unknown experiment {experiment!r}; one of table1, encircle")
    for m in motions:
        sim2d.check_motion(m)
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, _SPLIT_SALT])
    train: dict[str, list[Demonstration]] = {}
    tests: list[Demonstration] = []
    for m in motions:
        demos = sim2d.generate(m, n_train + n_test, seed)
        tr, te = split_train_test(demos, n_train, n_test, rng)
        train[m] = tr
        tests.extend(te)
    figure_for = [next(d.name for d in tests if d.label == m) for m in motions]
    cases = classify_tests(
        train, tests, figure_for=figure_for, gmm_config=gmm_config, workers=workers,
        progress=progress, desc=experiment,
    )  # fmt: skip
    labels = tuple(motions)
    truth = [c.label for c in cases]
    result = ClassificationResult(
        experiment=experiment,
        seed=seed,
        labels=labels,
        n_train=n_train,
        n_test=n_test,
        train={m: [d.name for d in train[m]] for m in motions},
        cases=cases,
        pft=Confusion.from_pairs(labels, truth, [c.pft for c in cases]),
        gmm=Confusion.from_pairs(labels, truth, [c.gmm for c in cases]),
        seconds=time.perf_counter() - t0,
    )
    if out_dir is None:
        return result
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = _classification_figures(result, tests, out)
    files.append(out / f"{experiment}.json")
    result = dataclasses.replace(result, files=[str(f) for f in files])
    _write_json(files[-1], result.to_obj())
    return result


def _classification_figures(
    result: ClassificationResult, tests: Sequence[Demonstration], out: Path
) -> list[Path]:
    from learner.experiments.figures import TubeCase, plot_encircle_case, plot_table1_cases

    by_name = {d.name: d for d in tests}
    panels: list[tuple[TubeCase, FigureData]] = []
    for c in result.cases:
        if c.figure is None:
            continue
        title = f"{DISPLAY_NAMES.get(c.label, c.label)} ({c.name})"
        panels.append((TubeCase(title, by_name[c.name], c.figure.mean, c.figure.covariance),
                       c.figure))  # fmt: skip
    if not panels:
        return []
    if result.experiment == "table1":
        return [plot_table1_cases([p for p, _ in panels], out / "table1_fig4.png")]
    files = []
    for case, fig in panels:
        label = case.demo.label
        files.append(
            plot_encircle_case(
                case, fig.gmm_means, fig.gmm_covariances, out / f"encircle_fig6_{label}.png"
            )
        )
    return files


def run_table1(
    *,
    seed: int = 0,
    n_train: int = 30,
    n_test: int = 20,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
) -> ClassificationResult:
    """Table I and Fig. 4: ``to_bin``, ``left_one``, ``to_x`` (see :func:`run_classification`)."""
    return run_classification(
        "table1", sim2d.TABLE1_MOTIONS, seed=seed, n_train=n_train, n_test=n_test,
        out_dir=out_dir, workers=workers, progress=progress,
    )  # fmt: skip


def run_encircle(
    *,
    seed: int = 0,
    n_train: int = 30,
    n_test: int = 20,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
) -> ClassificationResult:
    """Fig. 6: clockwise against counter-clockwise encircling (see :func:`run_classification`)."""
    return run_classification(
        "encircle", ENCIRCLE_MOTIONS, seed=seed, n_train=n_train, n_test=n_test,
        out_dir=out_dir, workers=workers, progress=progress,
    )  # fmt: skip


def format_classification(result: ClassificationResult) -> str:
    """The two confusion matrices side by side in the layout of the paper's Table I.

    Rows are the true motion ("User inputs"), columns what it was classified as, the PFT block
    first, then the GMM block; the overall accuracies follow.
    """
    names = [DISPLAY_NAMES.get(k, k) for k in result.labels]
    w = max(12, *(len(n) for n in names))
    rows_w = max(len("User inputs"), *(len(n) for n in names))
    block = len(names) * (w + 1) - 1
    lines = [
        f"{result.experiment}: seed {result.seed}, {result.n_train} training and "
        f"{result.n_test} test demonstrations per motion",
        " " * rows_w + " | " + "Classified as".center(2 * block + 3),
        " " * rows_w + " | " + "PFT".center(block) + " | " + "GMM".center(block),
        "User inputs".ljust(rows_w)
        + " | "
        + " ".join(n.rjust(w) for n in names)
        + " | "
        + " ".join(n.rjust(w) for n in names),
        "-" * (rows_w + 6 + 2 * block),
    ]
    for i, n in enumerate(names):
        p = " ".join(str(int(v)).rjust(w) for v in result.pft.counts[i])
        g = " ".join(str(int(v)).rjust(w) for v in result.gmm.counts[i])
        lines.append(n.ljust(rows_w) + " | " + p + " | " + g)
    for tag, conf in (("PFT", result.pft), ("GMM", result.gmm)):
        n_ok = int(np.trace(conf.counts))
        extra = f", {int(conf.rejected.sum())} unexplained" if conf.rejected.sum() else ""
        lines.append(f"{tag}: {n_ok}/{conf.n_tests} correct = {100 * conf.accuracy:.1f} %{extra}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- LASA


def is_multi_pattern(shape: str) -> bool:
    """Whether a LASA shape mixes several patterns (its name starts with ``Multi_Models``)."""
    return shape.startswith(MULTI_PATTERN_PREFIX)


@dataclass(frozen=True)
class LasaCase:
    """One held-out LASA demonstration.

    Attributes:
        shape: its shape (label).
        index: its index in the file (0-based).
        pft: the PFT classification (None when nothing explains it).
        gmm: the GMM baseline's classification.
        pft_error: DTW cost to the tube mean of its own shape / its samples [data units].
        gmm_error: DTW cost to the GMM/GMR reproduction / its samples [data units].
        pft_group: the pattern group of its own shape that scored best (PFT).
        figure: tube of its own shape (first panel per shape), when asked for.
    """

    shape: str
    index: int
    pft: str | None
    gmm: str | None
    pft_error: float
    gmm_error: float
    pft_group: int | None
    figure: FigureData | None = field(default=None, compare=False)

    def to_obj(self) -> dict[str, Any]:
        """JSON object of the case (without figure data)."""
        return {
            "shape": self.shape,
            "index": self.index,
            "pft": self.pft,
            "gmm": self.gmm,
            "pft_error": self.pft_error,
            "gmm_error": self.gmm_error,
            "pft_group": self.pft_group,
        }


@dataclass(frozen=True)
class LasaResult:
    """Leave-one-demonstration-out over LASA shapes.

    Attributes:
        shapes: the shapes, in file-name order.
        stride: every how many samples of the files were used.
        cases: every held-out demonstration.
        pft: PFT confusion over all shapes.
        gmm: GMM confusion over all shapes.
        seconds: wall time [s].
        files: files written.
    """

    shapes: tuple[str, ...]
    stride: int
    cases: list[LasaCase]
    pft: Confusion
    gmm: Confusion
    seconds: float
    files: list[str] = field(default_factory=list)

    def accuracy(self, method: str, multi: bool | None = None) -> float:
        """Fraction correct of ``method`` ("pft" or "gmm") over a subset of the shapes.

        Args:
            method: "pft" or "gmm".
            multi: single-pattern shapes (False), multi-pattern shapes (True) or all (None).

        Returns:
            The fraction, 0 when the subset is empty.
        """
        sel = [c for c in self.cases if multi is None or is_multi_pattern(c.shape) == multi]
        if not sel:
            return 0.0
        ok = sum(1 for c in sel if getattr(c, method) == c.shape)
        return ok / len(sel)

    def per_shape(self) -> list[dict[str, Any]]:
        """Per shape: demonstrations, correct counts and mean reproduction errors."""
        out = []
        for s in self.shapes:
            sel = [c for c in self.cases if c.shape == s]
            out.append(
                {
                    "shape": s,
                    "multi_pattern": is_multi_pattern(s),
                    "n": len(sel),
                    "pft_correct": sum(1 for c in sel if c.pft == s),
                    "gmm_correct": sum(1 for c in sel if c.gmm == s),
                    "pft_error": float(np.mean([c.pft_error for c in sel])),
                    "gmm_error": float(np.mean([c.gmm_error for c in sel])),
                }
            )
        return out

    def to_obj(self) -> dict[str, Any]:
        """JSON object of the whole result."""
        return {
            "experiment": "lasa",
            "shapes": list(self.shapes),
            "stride": self.stride,
            "accuracy": {
                m: {
                    "single_pattern": self.accuracy(m, False),
                    "multi_pattern": self.accuracy(m, True),
                    "all": self.accuracy(m, None),
                }
                for m in ("pft", "gmm")
            },
            "per_shape": self.per_shape(),
            "pft": self.pft.to_obj(),
            "gmm": self.gmm.to_obj(),
            "seconds": self.seconds,
            "files": list(self.files),
            "cases": [c.to_obj() for c in self.cases],
        }


def _init_lasa(sets: Mapping[str, Sequence[Demonstration]], gmm_config: GMMConfig | None) -> None:
    _STATE["sets"] = {k: list(v) for k, v in sets.items()}
    _STATE["gmm_config"] = gmm_config


def _lasa_one(shape: str, index: int, with_figure: bool) -> LasaCase:
    sets: dict[str, list[Demonstration]] = _STATE["sets"]
    held = sets[shape][index]
    train = {k: (v[:index] + v[index + 1 :] if k == shape else v) for k, v in sets.items()}
    pft = Recognizer(train)
    gmm = GMMRecognizer(train, _STATE["gmm_config"], analysis=pft)
    ps = pft.scores(held)
    gs = gmm.scores(held)
    env, start = held.initial_environment(), held.effector[0]
    own_p = next(s for s in ps if s.label == shape)
    own_g = next(s for s in gs if s.label == shape)
    g_p = own_p.group or 0
    g_g = own_g.group or 0
    tube = pft.tubes(shape, env, start)[g_p]
    if isinstance(tube, LearnerError):
        raise ExperimentError(f"{shape}[{index}]: its own tube cannot be made: {tube}") from tube
    n = held.n_samples
    pft_error = dtw(held.effector, tube.mean).cost / n
    gmm_error = dtw(held.effector, gmm.reproduce(shape, env, start, g_g)).cost / n
    figure = None
    if with_figure:
        models = [m for m in gmm.models(shape, env, start) if isinstance(m, GroupModel)]
        gm = models[min(g_g, len(models) - 1)] if models else None
        figure = FigureData(
            np.asarray(tube.mean),
            np.asarray(tube.covariance),
            gm.gmm.means if gm else np.zeros((0, 2)),
            gm.gmm.covariances if gm else np.zeros((0, 2, 2)),
        )
    return LasaCase(shape, index, _best(ps), _best(gs), float(pft_error), float(gmm_error),
                    own_p.group, figure)  # fmt: skip


def subsample(demo: Demonstration, stride: int) -> Demonstration:
    """Every ``stride``-th sample of a demonstration, always keeping the last one.

    Args:
        demo: the demonstration.
        stride: keep samples 0, stride, 2 stride, ... and n - 1 (>= 1; 1 returns ``demo``).

    Returns:
        The thinned demonstration (same name, label and source path).
    """
    if stride < 1:
        raise ExperimentError(f"stride must be >= 1, got {stride}")
    if stride == 1:
        return demo
    n = demo.n_samples
    idx = np.unique(np.r_[np.arange(0, n, stride), n - 1])
    return Demonstration(
        name=demo.name,
        label=demo.label,
        t=demo.t[idx],
        positions={k: v[idx] for k, v in demo.positions.items()},
        contact=demo.contact[idx],
        orientations={k: v[idx] for k, v in demo.orientations.items()},
        path=demo.path,
    )


def run_lasa(
    data_dir: Path | str,
    *,
    shapes: Sequence[str] | None = None,
    stride: int = 1,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
    gmm_config: GMMConfig | None = None,
) -> LasaResult:
    """Leave-one-demonstration-out recognition and reproduction over LASA shapes.

    For every shape and every one of its demonstrations: train on all the other
    demonstrations of every shape, classify the held-out one with the PFT recogniser and the
    GMM baseline, and measure both reproduction errors against its own shape's model.

    Args:
        data_dir: a folder of LASA ``<Shape>.mat`` files.
        shapes: the shapes (file stems) to use; default every ``.mat`` file in the folder.
        stride: use every ``stride``-th sample (and the last) of each demonstration; LASA
            strokes have 1000 samples, and DTW's cost grows with the square of that.
        out_dir: folder for ``lasa.json`` and ``lasa_cases.png``, or None.
        workers: processes to spread the held-out cases over.
        progress: show progress on stderr.
        gmm_config: the baseline's settings.

    Returns:
        The result.

    Raises:
        ExperimentError: no such folder, no ``.mat`` files, or a requested shape is missing.
        DatasetError: a file is malformed.
    """
    from learner.io.lasa import read_lasa

    folder = Path(data_dir)
    if not folder.is_dir():
        raise ExperimentError(f"LASA folder {str(folder)!r} does not exist")
    files = {p.stem: p for p in sorted(folder.glob("*.mat"))}
    if not files:
        raise ExperimentError(f"no .mat files in {str(folder)!r}")
    names = list(files) if shapes is None else list(shapes)
    missing = [s for s in names if s not in files]
    if missing:
        raise ExperimentError(f"shapes {missing} not in {str(folder)!r}; it has {list(files)}")
    if len(names) < 2:
        raise ExperimentError(f"recognition needs at least two shapes, got {names}")
    t0 = time.perf_counter()
    sets = {s: [subsample(d, stride) for d in read_lasa(files[s])] for s in names}
    tasks = [(s, i, i == 0) for s in names for i in range(len(sets[s]))]
    cases: list[LasaCase] = _run_tasks(
        tasks, _lasa_one, _init_lasa, (sets, gmm_config), workers, progress, "lasa"
    )
    truth = [c.shape for c in cases]
    result = LasaResult(
        shapes=tuple(names),
        stride=stride,
        cases=cases,
        pft=Confusion.from_pairs(names, truth, [c.pft for c in cases]),
        gmm=Confusion.from_pairs(names, truth, [c.gmm for c in cases]),
        seconds=time.perf_counter() - t0,
    )
    if out_dir is None:
        return result
    from learner.experiments.figures import TubeCase, plot_lasa_case

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    panels = [
        TubeCase(
            f"{c.shape} [{c.index}]", sets[c.shape][c.index], c.figure.mean, c.figure.covariance
        )
        for c in cases
        if c.figure is not None
    ]
    written = [plot_lasa_case(panels, out / "lasa_cases.png")] if panels else []
    written.append(out / "lasa.json")
    result = dataclasses.replace(result, files=[str(f) for f in written])
    _write_json(written[-1], result.to_obj())
    return result


def format_lasa(result: LasaResult) -> str:
    """One row per shape (correct counts, mean reproduction errors) and the accuracies."""
    rows = result.per_shape()
    w = max(len("shape"), *(len(r["shape"]) for r in rows))
    head = f"{'shape'.ljust(w)}  demos  PFT ok  GMM ok  PFT err/sample  GMM err/sample"
    title = f"LASA leave-one-demonstration-out (stride {result.stride})"
    lines = [title, head, "-" * len(head)]
    for r in rows:
        tag = " (multi)" if r["multi_pattern"] else ""
        lines.append(
            f"{r['shape'].ljust(w)}  {r['n']:5d}  {r['pft_correct']:6d}  {r['gmm_correct']:6d}"
            f"  {r['pft_error']:14.3f}  {r['gmm_error']:14.3f}{tag}"
        )
    for m in ("pft", "gmm"):
        lines.append(
            f"{m.upper()}: single-pattern {100 * result.accuracy(m, False):.1f} %, "
            f"multi-pattern {100 * result.accuracy(m, True):.1f} %, "
            f"all {100 * result.accuracy(m, None):.1f} %"
        )
    return "\n".join(lines)


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    from learner.io.atomic import atomic_write

    atomic_write(path, (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode("utf-8"))
