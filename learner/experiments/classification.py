"""The paper's experiments (Section V), end to end: Table I and encircle.

- :func:`run_table1` (Table I, Fig. 4): 50 scripted demonstrations per motion (``to_bin``,
  ``left_one``, ``to_x``, :mod:`learner.demonstrators.sim2d`), a random 30 of each for training and
  the other 20 for testing; every test is classified by the PFT
  :class:`~learner.recognition.Recognizer` and by the GMM baseline
  (:class:`~learner.experiments.gmm.GMMRecognizer`); both confusion matrices and the overall
  accuracy.
- :func:`run_encircle` (Fig. 6): the same for ``encircle_cw`` against ``encircle_ccw``, where
  a density over space alone cannot tell the direction.
- :func:`run_loops`: loops about the bin, ``loop_cw`` against ``loop_ccw``, from the loop
  demonstrator :mod:`learner.demonstrators.loops` (radius, entry bearing, one to two turns,
  release point and speed all vary), the same way; a figure like Fig. 6 per motion.

Every experiment is deterministic per seed; its tests are independent and spread over
``workers`` processes by :func:`learner.experiments.runner.run_tasks`. The LASA experiment is
:mod:`learner.experiments.lasa`.

Split for Table I: ``numpy.random.default_rng([seed, 7919]).permutation`` of each motion's
demonstrations; the first ``n_train`` train, the next ``n_test`` test.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learner.demonstration import Demonstration, FloatArray
from learner.demonstrators import loops, sim2d
from learner.errors import ExperimentError, LearnerError
from learner.experiments.gmm import GMMConfig, GMMRecognizer, GroupModel
from learner.experiments.runner import WORKER_STATE, run_tasks, write_json
from learner.recognition import Recognizer, Score

__all__ = [
    "DISPLAY_NAMES",
    "ENCIRCLE_MOTIONS",
    "EXPERIMENTS",
    "LOOP_MOTIONS",
    "CaseResult",
    "ClassificationResult",
    "Confusion",
    "FigureData",
    "best_label",
    "classify_tests",
    "format_classification",
    "format_seeds",
    "run_classification",
    "run_encircle",
    "run_loops",
    "run_seeds",
    "run_table1",
    "split_train_test",
]

DISPLAY_NAMES = {
    "to_bin": "Move to bin",
    "left_one": "Move left",
    "to_x": "Move to x",
    "encircle_cw": "Encircle CW",
    "encircle_ccw": "Encircle CCW",
    "loop_cw": "Loop CW",
    "loop_ccw": "Loop CCW",
}
"""Row and column names of the printed tables (the paper's Table I wording)."""

ENCIRCLE_MOTIONS = ("encircle_cw", "encircle_ccw")
"""The two motions of the Fig. 6 comparison."""

LOOP_MOTIONS = loops.MOTIONS
"""The loops about the bin (:mod:`learner.demonstrators.loops`)."""

EXPERIMENTS = ("table1", "encircle", "loops")
"""The classification experiments."""


def generate_motion(motion: str, n: int, seed: int) -> list[Demonstration]:
    """``n`` demonstrations of a motion, by seed, from whichever demonstrator knows it.

    The motions are those of :mod:`~learner.demonstrators.sim2d` and of
    :mod:`~learner.demonstrators.loops`.

    Raises:
        UnknownMotion: a motion neither demonstrator knows (the message lists all of them).
    """
    if motion in loops.MOTIONS:
        return loops.generate(motion, n, seed)
    if motion in sim2d.MOTIONS:
        return sim2d.generate(motion, n, seed)
    raise sim2d.UnknownMotion(motion, (*sim2d.MOTIONS, *loops.MOTIONS))


_SPLIT_SALT = 7919  # second word of the train/test split seed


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


def best_label(scores: Sequence[Score]) -> str | None:
    """The label of the best of ``scores`` (sorted best first), None when none is finite."""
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

    mean: FloatArray
    covariance: FloatArray
    gmm_means: FloatArray
    gmm_covariances: FloatArray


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


def _init_classifier(
    train: Mapping[str, Sequence[Demonstration]], gmm_config: GMMConfig | None
) -> None:
    c = gmm_config or GMMConfig()
    pft = Recognizer(
        train, relevance=c.relevance, n_similar=c.n_similar, split=c.split, pin_start=c.pin_start
    )
    WORKER_STATE["pft"] = pft
    WORKER_STATE["gmm"] = GMMRecognizer(train, gmm_config, analysis=pft)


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
    pft: Recognizer = WORKER_STATE["pft"]
    gmm: GMMRecognizer = WORKER_STATE["gmm"]
    ps = pft.scores(demo)
    gs = gmm.scores(demo)
    return CaseResult(
        name=demo.name,
        label=demo.label,
        pft=best_label(ps),
        gmm=best_label(gs),
        pft_scores={s.label: _finite_or_none(s.log_likelihood) for s in ps},
        gmm_scores={s.label: _finite_or_none(s.log_likelihood) for s in gs},
        figure=_figure_data(pft, gmm, demo) if with_figure else None,
    )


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
    return run_tasks(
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
        experiment: "table1" (Fig. 4 figure), "encircle" (Fig. 6 figure) or "loops" (a Fig. 6
            figure per motion).
        motions: the motions of :mod:`learner.demonstrators.sim2d` or
            :mod:`learner.demonstrators.loops` to compare.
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
    if experiment not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment {experiment!r}; one of {', '.join(EXPERIMENTS)}")
    for m in motions:
        generate_motion(m, 0, seed)  # checks the name
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, _SPLIT_SALT])
    train: dict[str, list[Demonstration]] = {}
    tests: list[Demonstration] = []
    for m in motions:
        demos = generate_motion(m, n_train + n_test, seed)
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
    write_json(files[-1], result.to_obj())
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
    stem = "encircle_fig6" if result.experiment == "encircle" else result.experiment
    for case, fig in panels:
        label = case.demo.label
        files.append(
            plot_encircle_case(
                case, fig.gmm_means, fig.gmm_covariances, out / f"{stem}_{label}.png"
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


def run_loops(
    *,
    seed: int = 0,
    n_train: int = 30,
    n_test: int = 20,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
) -> ClassificationResult:
    """Loops about the bin, clockwise against counter-clockwise (:func:`run_classification`)."""
    return run_classification(
        "loops", LOOP_MOTIONS, seed=seed, n_train=n_train, n_test=n_test,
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


def run_seeds(
    experiment: str,
    seeds: Sequence[int],
    *,
    n_train: int = 30,
    n_test: int = 20,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = False,
) -> list[ClassificationResult]:
    """One classification experiment over several seeds (demonstrations and split each).

    Args:
        experiment: one of :data:`EXPERIMENTS`.
        seeds: the seeds, at least one, no repeats.
        n_train: training demonstrations per motion.
        n_test: test demonstrations per motion.
        out_dir: folder for every seed's files (``seed<s>/``) and ``<experiment>_seeds.json``,
            or None.
        workers: processes (see :func:`classify_tests`).
        progress: show progress on stderr.

    Returns:
        The result of every seed, in the order of ``seeds``.

    Raises:
        ExperimentError: an unknown experiment, no seeds or a repeated one.
    """
    motions = {"table1": sim2d.TABLE1_MOTIONS, "encircle": ENCIRCLE_MOTIONS,
               "loops": LOOP_MOTIONS}  # fmt: skip
    if experiment not in motions:
        raise ExperimentError(f"unknown experiment {experiment!r}; one of {', '.join(EXPERIMENTS)}")
    if not seeds or len(set(seeds)) != len(seeds):
        raise ExperimentError(f"seeds: expected one or more different seeds, got {list(seeds)}")
    results = []
    for seed in seeds:
        sub = None if out_dir is None else Path(out_dir) / f"seed{seed}"
        result = run_classification(
            experiment, motions[experiment], seed=seed, n_train=n_train, n_test=n_test,
            out_dir=sub, workers=workers, progress=progress,
        )  # fmt: skip
        results.append(result)
    if out_dir is not None:
        path = Path(out_dir) / f"{experiment}_seeds.json"
        obj = {
            "experiment": experiment,
            "seeds": list(seeds),
            "pft": _pooled(results, "pft").to_obj(),
            "gmm": _pooled(results, "gmm").to_obj(),
            "runs": [
                {"seed": r.seed, "pft": r.pft.to_obj(), "gmm": r.gmm.to_obj(),
                 "seconds": r.seconds, "files": r.files}
                for r in results
            ],
        }  # fmt: skip
        write_json(path, obj)
        results[-1] = dataclasses.replace(results[-1], files=[*results[-1].files, str(path)])
    return results


def _pooled(results: Sequence[ClassificationResult], which: str) -> Confusion:
    """The confusion matrices of several runs added up."""
    confs = [getattr(r, which) for r in results]
    return Confusion(
        confs[0].labels,
        np.sum([c.counts for c in confs], axis=0).astype(np.int64),
        np.sum([c.rejected for c in confs], axis=0).astype(np.int64),
    )


def format_seeds(results: Sequence[ClassificationResult]) -> str:
    """Several seeds of one experiment, PFT and the GMM baseline side by side.

    The confusion matrices added up over the seeds (the layout of
    :func:`format_classification`), then one row per seed.
    """
    first = results[0]
    pooled = dataclasses.replace(
        first, pft=_pooled(results, "pft"), gmm=_pooled(results, "gmm"),
        cases=[c for r in results for c in r.cases],
    )  # fmt: skip
    seeds = ", ".join(str(r.seed) for r in results)
    table = format_classification(pooled).splitlines()
    table[0] = (
        f"{first.experiment}: seeds {seeds}, {first.n_train} training and {first.n_test} test "
        "demonstrations per motion and seed (counts added over the seeds)"
    )
    rows = [
        "",
        f"{'seed':>6} | {'PFT correct':>12} {'PFT %':>7} | {'GMM correct':>12} {'GMM %':>7}",
        "-" * 53,
    ]
    for r in results:
        n = r.pft.n_tests
        p_ok, g_ok = int(np.trace(r.pft.counts)), int(np.trace(r.gmm.counts))
        rows.append(
            f"{r.seed:>6} | {f'{p_ok}/{n}':>12} {100 * r.pft.accuracy:>7.1f} | "
            f"{f'{g_ok}/{r.gmm.n_tests}':>12} {100 * r.gmm.accuracy:>7.1f}"
        )
    p_acc = [100 * r.pft.accuracy for r in results]
    g_acc = [100 * r.gmm.accuracy for r in results]
    rows.append(
        f"PFT per seed {min(p_acc):.1f}-{max(p_acc):.1f} %, GMM per seed "
        f"{min(g_acc):.1f}-{max(g_acc):.1f} %"
    )
    return "\n".join(table + rows)
