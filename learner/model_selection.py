"""The tube's covariance floor and its number of demonstrations, chosen by cross-validation.

The tube maker has two settings the paper leaves open: the covariance floor (the smallest
standard deviation of a step, as a fraction ``f`` of the scene scale L) and how many similarly
initialised demonstrations it averages (the paper's ``n`` most similar). Both are chosen per
motion from its own demonstrations, by how well a tube made from the others explains a
held-out one (:func:`select_tube_settings`):

1. **Folds.** Up to :data:`CV_FOLDS` demonstrations, spread evenly over the set, are held out
   in turn (every one when the set is that small: leave-one-out).
2. **Tubes.** For each held-out demonstration ``h`` and each candidate number of
   demonstrations, the tube of the others is made for ``h``'s own scene with its start pinned
   at ``h``'s first sample -- exactly what recognition asks -- in the motion's segment frames
   and pattern groups (:func:`learner.multimodel.make_multi_pft`), at the smallest floor of the
   grid.
3. **Score.** ``h`` is scored under that tube by the recogniser's own score
   (:func:`learner.recognition.tube_log_likelihood`: the DTW-matched mean log-density per tube
   step, the best pattern group) for every floor of :data:`FLOOR_GRID` at once: lifting the
   eigenvalues of an already floored covariance to a higher floor is the same as flooring the
   sample covariance there, and the DTW match does not depend on the floor.
4. **Choice.** The candidate pair with the highest mean held-out score wins (the first of
   equals: the smaller number of demonstrations, the smaller floor).

Candidates for the number of demonstrations: the paper's default ``min(D - 1, 10)`` (at least
d + 2) and all ``D - 1`` others, when they differ; sets of at most 11 demonstrations have only
one. The grid of floors: :data:`FLOOR_GRID`, 0.0025 to 0.08 of L in steps of a factor sqrt(2)
(the old fixed floor, 0.02, in the middle of its upper half). Why cross-validation and what it
chooses on the paper's cases, LASA and the loops: ``docs/learner.md`` (Choosing the floor and
the demonstrations).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learner.demonstration import Demonstration, FloatArray
from learner.dtw import dtw
from learner.errors import LearnerError, TubeConstructionError
from learner.frames import SegmentFrame
from learner.motion_vars import MotionVariable, scene_scale
from learner.multimodel import make_multi_pft
from learner.similar import DEFAULT_N_SIMILAR, extract_relevant_states
from learner.tube import Tube

__all__ = [
    "CV_FOLDS",
    "FLOOR_GRID",
    "TubeSettings",
    "floor_scores",
    "select_tube_settings",
]

CV_FOLDS = 8
"""Most held-out demonstrations per motion."""

FLOOR_GRID: tuple[float, ...] = tuple(float(0.0025 * 2.0 ** (k / 2)) for k in range(11))
"""Candidate floors as fractions of the scene scale L: 0.0025 to 0.08, factor sqrt(2)."""

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class TubeSettings:
    """The settings chosen for one motion, with the evidence.

    Attributes:
        floor_ratio: the chosen floor, a fraction of L.
        n_similar: the chosen number of similarly initialised demonstrations, or None for
            the tube maker's default ``min(D, 10)``.
        all_demos: whether the choice is "every demonstration" (then ``n_similar`` = D).
        floors: the floors tried, shape (F,).
        candidates: the numbers of demonstrations tried (of the D - 1 in a fold).
        scores: mean held-out score per (candidate, floor), shape (C, F) [nats per step];
            ``-inf`` where no tube could be made.
        folds: names of the held-out demonstrations.
    """

    floor_ratio: float
    n_similar: int | None
    all_demos: bool
    floors: FloatArray
    candidates: list[int]
    scores: FloatArray
    folds: list[str]

    def to_obj(self) -> dict[str, Any]:
        """JSON object of the choice and its evidence."""
        return {
            "floor_ratio": self.floor_ratio,
            "n_similar": self.n_similar,
            "all_demonstrations": self.all_demos,
            "floors": self.floors.tolist(),
            "candidates": list(self.candidates),
            "scores": [
                [None if not np.isfinite(v) else float(v) for v in row] for row in self.scores
            ],
            "folds": list(self.folds),
        }


def floor_scores(tube: Tube, path: FloatArray, floors: ArrayLike) -> FloatArray:
    """The recogniser's score of a path under a tube for several covariance floors at once.

    Args:
        tube: the tube, floored at most at the smallest of ``floors``.
        path: the path, shape (n, d).
        floors: floors as variances [data units^2], each at least the tube's own floor.

    Returns:
        Per floor, the mean over tube steps of the average log-density of the DTW-matched
        samples [nats per step], shape (F,) (as :func:`learner.recognition.tube_log_likelihood`
        with the covariance floored there).
    """
    x = np.asarray(path, dtype=np.float64)
    mean = np.asarray(tube.mean)
    w = dtw(mean, x).path
    n_steps, d = mean.shape
    eig, vec = np.linalg.eigh(np.asarray(tube.covariance))
    steps = w[:, 0]
    diff = x[w[:, 1]] - mean[steps]
    proj = np.einsum("pji,pj->pi", vec[steps], diff) ** 2  # (p, d) squared coordinates
    counts = np.bincount(steps, minlength=n_steps)
    grid = np.asarray(floors, dtype=np.float64).reshape(-1)
    out = np.empty(grid.size)
    for i, f in enumerate(grid):
        lam = np.maximum(eig[steps], f)
        logpdf = -0.5 * (np.sum(proj / lam + np.log(lam), axis=1) + d * _LOG_2PI)
        out[i] = float(np.mean(np.bincount(steps, weights=logpdf, minlength=n_steps) / counts))
    return out


def _candidates(n_train: int, dim: int) -> list[int]:
    low = max(min(n_train, DEFAULT_N_SIMILAR), dim + 2)
    return [min(low, n_train)] if low >= n_train else [low, n_train]


def select_tube_settings(
    demos: Sequence[Demonstration],
    variables: Sequence[MotionVariable],
    *,
    groups: Sequence[Sequence[int]] | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
    scale: float | None = None,
    floors: Sequence[float] = FLOOR_GRID,
    folds: int = CV_FOLDS,
) -> TubeSettings:
    """Choose the floor and the number of demonstrations by cross-validation (module docstring).

    Args:
        demos: D >= 3 demonstrations of one motion.
        variables: their motion variables.
        groups: their pattern groups, indices into ``demos`` (default one group).
        frames: their segment frames (default ``keys``).
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.
        floors: the candidate floors, fractions of L, increasing, > 0.
        folds: most held-out demonstrations (>= 1).

    Returns:
        The choice and its evidence. With fewer than 3 demonstrations, or when no held-out
        demonstration can be scored, the paper's defaults (floor 0.02, default number).

    Raises:
        TubeConstructionError: bad floors or folds.
    """
    grid = np.asarray(list(floors), dtype=np.float64)
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
        raise TubeConstructionError(f"floors must be positive numbers, got {list(floors)!r}")
    if np.any(np.diff(grid) <= 0):
        raise TubeConstructionError("floors must be increasing")
    if folds < 1:
        raise TubeConstructionError(f"folds must be >= 1, got {folds}")
    n = len(demos)
    big_l = scene_scale(demos) if scale is None else float(scale)
    group_of = [list(range(n))] if groups is None else [list(g) for g in groups]
    dim = demos[0].dim
    cands = _candidates(n - 1, dim)
    default = TubeSettings(0.02, None, False, grid, cands, np.full((len(cands), grid.size),
                           -np.inf), [])  # fmt: skip
    if n < 3:
        return default
    held = sorted({int(i) for i in np.linspace(0, n - 1, min(folds, n))})
    total = np.zeros((len(cands), grid.size))
    counted = np.zeros(len(cands))
    variances = (grid * big_l) ** 2
    for h in held:
        sub_groups = [[demos[i] for i in g if i != h] for g in group_of]
        sub_groups = [g for g in sub_groups if g]
        test = demos[h]
        try:
            env = extract_relevant_states(test.initial_environment(), variables, frames)
        except LearnerError:
            continue
        for c, k in enumerate(cands):
            tubes = make_multi_pft(
                sub_groups, env, variables, start=test.effector[0], n_similar=k, scale=big_l,
                floor_ratio=float(grid[0]), frames=frames,
            )  # fmt: skip
            best = np.full(grid.size, -np.inf)
            for t in tubes:
                if isinstance(t, Tube):
                    best = np.maximum(best, floor_scores(t, test.effector, variances))
            if np.all(np.isfinite(best)):
                total[c] += best
                counted[c] += 1
    if not np.any(counted):
        return default
    scores = np.where(counted[:, None] > 0, total / np.maximum(counted, 1)[:, None], -np.inf)
    c_best, f_best = np.unravel_index(int(np.argmax(scores)), scores.shape)
    k = cands[int(c_best)]
    every = k == n - 1 and len(cands) > 1
    return TubeSettings(
        floor_ratio=float(grid[int(f_best)]),
        n_similar=n if every else None,
        all_demos=every,
        floors=grid,
        candidates=cands,
        scores=scores,
        folds=[demos[h].name for h in held],
    )
