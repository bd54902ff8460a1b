"""Split a demonstration set that one tube does not fit into several patterns.

One label may hold demonstrations of several different patterns (LASA's ``Multi_Models_1``
mixes strokes that start on the right, on the left and at the top). One tube averaged over
them describes none. This module decides whether a set is one pattern and, if not, splits it
into groups, each of which gets its own tube; the recogniser scores a label by its best
sub-tube (:mod:`learner.recognition`).

**Pattern distance** (:func:`pattern_distances`). For every ordered pair (a, b), ``b`` is
normalised onto ``a``'s relevant initial environment -- the key targets its motion variables
give there, in the motion's segment frames; keys without a variable (a free start) keep
``b``'s own displacements, so *where* a stroke starts and how it goes on are compared as
demonstrated -- both paths are resampled to :data:`DISTANCE_POINTS` = 100 samples by index,
and the DTW cost is divided by the path length and by the scene scale ``L``: the mean
distance between matched points as a fraction of the scene. The matrix is symmetrised by
averaging (a, b) and (b, a). (The start is *not* pinned to ``a``'s: patterns that differ in
where they start, like LASA's ``Multi_Models``, would be pulled together by it.)

**Split criterion** (:func:`split_patterns`). Single-linkage hierarchical clustering of the
distances proposes the cuts; a cut is admissible only if it leaves at least two groups of two
or more demonstrations and at most one demonstration alone. For each admissible cut the
*separation* is the mean distance between demonstrations of different groups over the mean
distance between demonstrations of one group. The set is split at the *coarsest* admissible
cut (fewest groups) whose separation is at least ``split_ratio`` (default
:data:`DEFAULT_SPLIT_RATIO` = 6): demonstrations of different patterns are on average at least
six times as far apart as those of one pattern, and a pattern is not cut further into its
own variations (a finer cut always looks more separated, as its groups get tighter).

**Small groups** (:func:`make_multi_pft`). A group with fewer than ``d + 2`` demonstrations is
shrunk towards the label's *pooled* covariance: ``Sigma_pool`` is the average over steps and
over the groups of two or more demonstrations, weighted by ``n_g - 1``; a group of ``n_g``
demonstrations uses ``((n_g - 1) Sigma_g + nu Sigma_pool) / (n_g - 1 + nu)`` with
``nu = d + 2 - n_g`` pseudo-observations (a single demonstration gets ``Sigma_pool``).

Why this separation, which cuts are admissible, and the measurements behind the default
ratio (every ``Multi_Models`` set and every single-pattern set): ``docs/learner.md`` (Several
patterns per label).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from learner.construction import DEFAULT_FLOOR_RATIO, PftBuild, build_pft, resample
from learner.covariance import regularize_covariances
from learner.demonstration import Demonstration, Environment, FloatArray
from learner.dtw import dtw
from learner.errors import LearnerError, TubeConstructionError
from learner.frames import SegmentFrame
from learner.keytimes import key_time_table
from learner.motion_vars import MotionVariable, scene_scale
from learner.normalize import normalize_demo
from learner.similar import (
    extract_relevant_states,
    initial_condition_distances,
    key_targets,
)
from learner.tube import Tube

__all__ = [
    "DEFAULT_SPLIT_RATIO",
    "DISTANCE_POINTS",
    "PatternSplit",
    "make_multi_pft",
    "nearest_group",
    "pattern_distances",
    "split_patterns",
]


DEFAULT_SPLIT_RATIO = 6.0
"""Smallest separation (between-pattern over within-pattern mean distance) that splits a set."""

DISTANCE_POINTS = 100
"""Samples each path is resampled to for the pattern distance."""


@dataclass(frozen=True)
class PatternSplit:
    """How a demonstration set splits into patterns.

    Attributes:
        groups: indices into the demonstration list, one list per pattern, each sorted, the
            groups ordered by their first index; a single group when the set is one pattern.
        distances: symmetric pattern distances, shape (D, D), dimensionless (fraction of L).
        heights: single-linkage merge heights of the whole set, shape (D - 1,).
        ratio: the separation of the cut made; when the set stays whole, the largest
            separation of any admissible cut (0 when none).
        split_ratio: the threshold used.
    """

    groups: list[list[int]]
    distances: FloatArray
    heights: FloatArray
    ratio: float
    split_ratio: float

    @property
    def n_groups(self) -> int:
        """Number of patterns."""
        return len(self.groups)


def pattern_distances(
    demos: Sequence[Demonstration],
    variables: Sequence[MotionVariable],
    *,
    scale: float | None = None,
    points: int = DISTANCE_POINTS,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> FloatArray:
    """Pairwise pattern distances of a demonstration set (module docstring).

    Args:
        demos: D demonstrations of one label (same number of key times).
        variables: their motion variables.
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.
        points: samples per path for the comparison (>= 2).
        frames: the segment frames (:mod:`learner.frames`), default the paper's ``keys``.

    Returns:
        Symmetric distances, shape (D, D), zero diagonal, dimensionless.

    Raises:
        TubeConstructionError: a demonstration lacks an object the variables need.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    n = len(demos)
    out = np.zeros((n, n))
    if n < 2:
        return out
    big_l = scene_scale(demos) if scale is None else float(scale)
    table = key_time_table(demos)
    k_count = table.shape[1]
    own = [resample(d.effector, points) for d in demos]
    for a in range(n):
        env = demos[a].initial_environment()
        rel = extract_relevant_states(env, variables, frames)
        pos, _ = key_targets(k_count, variables, rel, None, None)
        for b in range(n):
            if a == b:
                continue
            nb = normalize_demo(
                demos[b],
                pos,
                degenerate_tol=0.02 * big_l,
                keys=[int(x) for x in table[b]],
                frames=frames,
                scene=rel,
            )
            w = dtw(own[a], resample(nb.effector, points))
            out[a, b] = w.cost / len(w) / big_l
    return np.asarray(0.5 * (out + out.T), dtype=np.float64)


def _best_cut(
    dist: FloatArray, split_ratio: float = DEFAULT_SPLIT_RATIO
) -> tuple[float, list[list[int]], FloatArray]:
    """The coarsest admissible single-linkage cut that separates (module docstring).

    Returns:
        The separation of that cut -- or, when no admissible cut reaches ``split_ratio``, the
        largest separation of any (0 when no cut is admissible) --, the groups of that cut
        (one group when none separates), and the merge heights, shape (D - 1,).
    """
    n = dist.shape[0]
    z = linkage(squareform(dist, checks=False), method="single")
    heights = np.asarray(z[:, 2], dtype=np.float64)
    largest = 0.0
    off_diagonal = ~np.eye(n, dtype=bool)
    for groups_wanted in range(2, n):  # the coarsest cut first
        labels = fcluster(z, t=groups_wanted, criterion="maxclust")
        groups = [np.flatnonzero(labels == c).tolist() for c in np.unique(labels)]
        sizes = [len(g) for g in groups]
        if len(groups) != groups_wanted:
            continue  # tied heights: no cut of the tree leaves this many groups
        if sum(1 for m in sizes if m >= 2) < 2 or sum(1 for m in sizes if m == 1) > 1:
            continue
        same = labels[:, None] == labels[None, :]
        within = float(dist[same & off_diagonal].mean())
        between = float(dist[~same].mean())
        ratio = between / within if within > 0 else float("inf")
        if ratio >= split_ratio:
            return ratio, [[int(i) for i in g] for g in groups], heights
        largest = max(largest, ratio)
    return largest, [list(range(n))], heights


def split_patterns(
    demos: Sequence[Demonstration],
    variables: Sequence[MotionVariable],
    *,
    split_ratio: float = DEFAULT_SPLIT_RATIO,
    scale: float | None = None,
    distances: ArrayLike | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> PatternSplit:
    """Decide whether a set is one pattern, and split it if not (module docstring).

    Args:
        demos: D demonstrations of one label.
        variables: their motion variables.
        split_ratio: threshold on the separation (> 1).
        scale: the scene scale L [data units]; default from ``demos``.
        distances: precomputed :func:`pattern_distances`, shape (D, D), or None.
        frames: the segment frames, default ``keys``.

    Returns:
        The groups and the evidence.

    Raises:
        TubeConstructionError: ``split_ratio <= 1``, or distances of the wrong shape.
    """
    if not (np.isfinite(split_ratio) and split_ratio > 1.0):
        raise TubeConstructionError(f"split_ratio must be a number > 1, got {split_ratio!r}")
    n = len(demos)
    dist = (
        pattern_distances(demos, variables, scale=scale, frames=frames)
        if distances is None
        else np.asarray(distances, dtype=np.float64)
    )
    if dist.shape != (n, n):
        raise TubeConstructionError(f"distances have shape {dist.shape}, expected ({n}, {n})")
    if n < 4:  # two groups of two is the smallest split
        heights = np.zeros(max(n - 1, 0))
        if n >= 2:
            heights = linkage(squareform(dist, checks=False), method="single")[:, 2]
        return PatternSplit([list(range(n))], dist, heights, 0.0, float(split_ratio))
    ratio, groups, heights = _best_cut(dist, split_ratio)
    groups = sorted((sorted(g) for g in groups), key=lambda g: g[0])
    return PatternSplit(groups, dist, heights, ratio, float(split_ratio))


def nearest_group(
    groups: Sequence[Sequence[Demonstration]],
    env_new: Environment,
    variables: Sequence[MotionVariable],
    *,
    start: ArrayLike | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> int:
    """Index of the group holding the demonstration most similar to the new scene.

    Uses :func:`learner.similar.initial_condition_distances` (with the pinned ``start``, which
    is what tells the patterns of a shape apart when there are no objects).

    Raises:
        TubeConstructionError: no groups, or a missing object.
    """
    if not groups:
        raise TubeConstructionError("no groups to choose from")
    best = [
        float(
            np.min(
                initial_condition_distances(list(g), env_new, variables, start=start, frames=frames)
            )
        )
        for g in groups
    ]
    return int(np.argmin(best))


def make_multi_pft(
    groups: Sequence[Sequence[Demonstration]],
    env_new: Environment,
    variables: Sequence[MotionVariable | Mapping[str, Any]],
    *,
    start: ArrayLike | None = None,
    n_similar: int | None = None,
    scale: float | None = None,
    floor_ratio: float = DEFAULT_FLOOR_RATIO,
    length: int | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> list[Tube | LearnerError]:
    """One tube per pattern group, small groups shrunk towards the pooled covariance.

    Args:
        groups: demonstration groups of one label (from :func:`split_patterns`).
        env_new: the new environment.
        variables: the label's motion variables.
        start: pinned tube start, shape (d,), or None.
        n_similar: similarly initialised demonstrations per group (default as make_pft).
        scale: the label's scene scale L [data units]; default from all the groups.
        floor_ratio: smallest tube standard deviation as a fraction of L.
        length: number of tube steps N; default each group's median demonstration length.
        frames: the segment frames, default ``keys``.

    Returns:
        Per group, its tube, or the :class:`~learner.errors.LearnerError` that prevented it
        (so that one unusable group does not hide the others).
    """
    everyone = [d for g in groups for d in g]
    if not everyone:
        raise TubeConstructionError("no demonstrations in any group")
    big_l = scene_scale(everyone) if scale is None else float(scale)
    builds: list[PftBuild | LearnerError] = []
    for g in groups:
        try:
            k = None if n_similar is None else min(n_similar, len(g))
            builds.append(
                build_pft(
                    list(g),
                    env_new,
                    variables,
                    k,
                    start=start,
                    length=length,
                    scale=big_l,
                    floor_ratio=floor_ratio,
                    min_demos=1,
                    frames=frames,
                )
            )
        except LearnerError as exc:
            builds.append(exc)
    dim = everyone[0].dim
    weights, pooled = 0.0, np.zeros((dim, dim))
    for b in builds:
        if isinstance(b, PftBuild) and b.aligned.shape[0] >= 2:
            dev = b.aligned - b.aligned.mean(axis=0)
            per = np.einsum("knd,kne->de", dev, dev) / dev.shape[1]  # sum over demos, mean steps
            pooled += per
            weights += b.aligned.shape[0] - 1
    out: list[Tube | LearnerError] = []
    floor = float((floor_ratio * big_l) ** 2)
    for b in builds:
        if not isinstance(b, PftBuild):
            out.append(b)
            continue
        n_g = b.aligned.shape[0]
        if n_g >= dim + 2 or weights == 0.0:
            out.append(b.tube)
            continue
        sigma_pool = pooled / weights
        nu = float(dim + 2 - n_g)
        if n_g >= 2:
            dev = b.aligned - b.aligned.mean(axis=0)
            own = np.einsum("knd,kne->nde", dev, dev) / (n_g - 1)
        else:
            own = np.zeros((b.tube.n_steps, dim, dim))
        cov = ((n_g - 1) * own + nu * sigma_pool[None]) / (n_g - 1 + nu)
        cov = regularize_covariances(cov, floor)
        out.append(dataclasses.replace(b.tube, covariance=cov))
    return out
