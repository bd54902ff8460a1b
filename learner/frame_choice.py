"""Which frame each segment of a motion is about: chosen from the demonstrations.

Beyond the key-time relations of Algorithm 2, every segment (from one key time to the next) is
given the frame in which the demonstrations agree best, as task-parameterised models do
(:mod:`learner.frames`): the paper's key-target normalisation ``keys``, the ``world``, the
segment's ``start``, or an ``object`` of the scene.

**Candidates.** For segment ``s``: ``keys``, ``world`` and ``start``, and ``object(o)`` for
every object ``o`` present in every demonstration that has not moved from the first sample
up to the segment's start (so its position in a new scene is where the segment starts from)
and is farther than the degenerate tolerance from the segment's start (so the bearing from
it is defined; the object in the hand is not a candidate).

**Criterion** (:func:`analyze_frames`). Segments are taken in order. For each candidate,
every demonstration is normalised with segment ``s`` in that frame (the earlier segments in
the frames chosen for them, the later ones ``keys``) onto the scene of each of
:data:`FRAME_REFERENCES` reference demonstrations, spread evenly over the set: its objects and
its first effector sample as the pinned start, which is what making a tube for that scene
does (:func:`learner.normalize.normalize_demo`). The normalised segments are resampled to
:data:`FRAME_POINTS` samples by index, aligned in time by DTW onto their running DTW mean
(Algorithm 3, lines 4-11) and their *spread* is ``V = mean over the aligned steps of
trace(sample covariance)`` [data units^2], averaged over the references. ``V_world`` is the
spread of the segment as demonstrated (in the world frame); every candidate is reported as
``V / V_world``.

**Rule.** The paper's ``keys`` frame is kept unless some candidate spreads *significantly*
less: the candidate of the smallest spread wins when ``V_f / V_keys < 1 / F(1 - alpha; D - 1,
D - 1)``, the critical ratio of an F-test of two variances estimated from D demonstrations
each, at the level ``alpha`` = :data:`FRAME_SIGNIFICANCE` = 0.001. A spread is a sum over many
strongly correlated steps, so ``D - 1`` degrees of freedom each is the cautious count. The
margin this asks for shrinks as the evidence grows: a frame must spread less than 1/3.3 of
``keys``'s with 30 demonstrations, less than 1/20 with 7 (LASA). It keeps the paper's own
cases as they were when another frame is only about as good, and chooses a frame only when the
segment really is about it: the measurements are in ``docs/learner.md`` (Segment frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import f as f_distribution

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.dtw import _cost_path_kernel
from learner.errors import MotionVariableError
from learner.frames import KEYS_FRAME, SegmentFrame
from learner.keytimes import key_time_table
from learner.motion_vars import MotionVariable, scene_scale
from learner.normalize import frame_origins, resolve_frame_targets, segment_in_frame
from learner.similar import extract_relevant_states, key_targets

__all__ = [
    "DEFAULT_FRAME_DEGENERATE_RATIO",
    "FRAME_POINTS",
    "FRAME_REFERENCES",
    "FRAME_SIGNIFICANCE",
    "FrameAnalysis",
    "FrameCandidate",
    "aligned_spread",
    "analyze_frames",
    "choose_frames",
    "critical_ratio",
]

FRAME_SIGNIFICANCE = 0.001
"""Level of the F-test a frame other than ``keys`` must pass."""

FRAME_REFERENCES = 5
"""Number of reference scenes the spread is averaged over."""

FRAME_POINTS = 40
"""Samples each segment is resampled to before the alignment."""

DEFAULT_FRAME_DEGENERATE_RATIO = 0.02
"""Distances below this fraction of L have no bearing (the tube maker's degenerate ratio)."""


@dataclass(frozen=True)
class FrameCandidate:
    """One candidate frame of one segment with its spread.

    Attributes:
        frame: the frame.
        spread: ``V``, mean over aligned steps of the trace of the covariance of the
            normalised segments [data units^2].
        ratio: ``V / V_world`` (dimensionless).
    """

    frame: SegmentFrame
    spread: float
    ratio: float

    def to_obj(self) -> dict[str, Any]:
        """JSON object ``{"frame", "spread", "ratio_to_world"}``."""
        return {
            "frame": self.frame.describe(),
            "spread": self.spread,
            "ratio_to_world": self.ratio,
        }


@dataclass(frozen=True)
class FrameAnalysis:
    """The frame of every segment and the evidence.

    Attributes:
        frames: the chosen frame per segment, shape (K - 1,) as a list.
        candidates: per segment, every candidate with its spread, in candidate order
            (``keys``, ``world``, ``start``, objects by name).
        critical_ratio: a frame other than ``keys`` is chosen when its spread is below this
            fraction of ``keys``'s (:func:`critical_ratio`).
    """

    frames: list[SegmentFrame]
    candidates: list[list[FrameCandidate]]
    critical_ratio: float

    def to_obj(self) -> list[dict[str, Any]]:
        """Per segment: ``{"segment", "keys": [s, s + 1], "frame", "candidates"}``."""
        return [
            {
                "segment": s,
                "keys": [s, s + 1],
                "frame": f.describe(),
                "candidates": [c.to_obj() for c in self.candidates[s]],
            }
            for s, f in enumerate(self.frames)
        ]


def critical_ratio(n_demos: int, significance: float = FRAME_SIGNIFICANCE) -> float:
    """The largest spread ratio ``V_f / V_keys`` that chooses frame f (module docstring).

    Args:
        n_demos: D >= 2 demonstrations.
        significance: the test's level alpha, in (0, 1).

    Returns:
        ``1 / F(1 - alpha; D - 1, D - 1)``, in (0, 1).
    """
    dof = n_demos - 1
    return float(1.0 / f_distribution.ppf(1.0 - significance, dof, dof))


def _resample_all(segments: Sequence[FloatArray], n: int) -> FloatArray:
    """Every path resampled to ``n`` samples by index (linear), shape (D, n, d)."""
    out = np.empty((len(segments), n, np.asarray(segments[0]).shape[1]))
    for j, seq in enumerate(segments):
        x = np.asarray(seq, dtype=np.float64)
        p = x.shape[0]
        if p == 1:
            out[j] = x[0]
            continue
        u = np.linspace(0.0, p - 1.0, n)
        lo = np.minimum(u.astype(np.intp), p - 2)
        frac = (u - lo)[:, None]
        out[j] = (1.0 - frac) * x[lo] + frac * x[lo + 1]
    return out


def aligned_spread(segments: Sequence[FloatArray], points: int = FRAME_POINTS) -> float:
    """Spread of a set of paths after DTW alignment onto their running mean.

    The paths are resampled to ``points`` samples by index, the paper's running DTW mean of
    them is formed (Algorithm 3, lines 4-7) and resampled to ``points`` too, and every path is
    matched to it by DTW; a mean step takes the average of the samples matched to it.

    Args:
        segments: D >= 2 paths, shape (n_j, d) each, finite.
        points: samples each path is resampled to (by index) first.

    Returns:
        Mean over the ``points`` aligned steps of the trace of the sample covariance across
        the paths [data units^2].
    """
    paths = _resample_all(segments, points)
    mean = paths[0]
    for j in range(1, len(paths)):
        _, w = _cost_path_kernel(mean, paths[j], -1, False)
        mean = (j * mean[w[:, 0]] + paths[j][w[:, 1]]) / (j + 1.0)
    mean = np.ascontiguousarray(_resample_all([mean], points)[0])
    aligned = np.empty_like(paths)
    for j in range(len(paths)):
        _, w = _cost_path_kernel(mean, paths[j], -1, False)
        counts = np.bincount(w[:, 0], minlength=points).astype(np.float64)
        for c in range(paths.shape[2]):
            aligned[j, :, c] = np.bincount(w[:, 0], weights=paths[j][w[:, 1], c], minlength=points)
        aligned[j] /= counts[:, None]
    dev = aligned - aligned.mean(axis=0)
    return float(np.sum(dev * dev) / (len(paths) - 1) / points)


def _eligible_objects(
    demos: Sequence[Demonstration], table: NDArray[np.intp], s: int, tol: float
) -> list[str]:
    names = set(demos[0].objects)
    for d in demos[1:]:
        names &= set(d.objects)
    out = []
    for o in sorted(names):
        ok = True
        for k, d in enumerate(demos):
            p = d.positions[o]
            a = int(table[k, s])
            if float(np.max(np.linalg.norm(p[: a + 1] - p[0], axis=1))) > tol:
                ok = False  # moved before the segment starts
                break
            if float(np.linalg.norm(d.effector[a] - p[a])) < tol:
                ok = False  # at the segment's start: no bearing (e.g. the object in the hand)
                break
        if ok:
            out.append(o)
    return out


def _light(demo: Demonstration, objects: Sequence[str]) -> Demonstration:
    """The effector and the named objects only (what the criterion normalises)."""
    return Demonstration(
        name=demo.name,
        label=demo.label,
        t=demo.t,
        positions={EFFECTOR: demo.effector, **{o: demo.positions[o] for o in objects}},
        contact=demo.contact,
    )


def analyze_frames(
    demos: Sequence[Demonstration],
    variables: Sequence[MotionVariable],
    *,
    scale: float | None = None,
    significance: float = FRAME_SIGNIFICANCE,
    references: int = FRAME_REFERENCES,
    points: int = FRAME_POINTS,
    degenerate_ratio: float = DEFAULT_FRAME_DEGENERATE_RATIO,
) -> FrameAnalysis:
    """Measure every candidate frame of every segment and choose (module docstring).

    Args:
        demos: D >= 2 demonstrations of one motion (same number of key times).
        variables: their motion variables (Algorithm 2).
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.
        significance: the level of the rule's F-test, in (0, 1).
        references: number of reference scenes (>= 1).
        points: samples per segment for the alignment (>= 2).
        degenerate_ratio: distances below this fraction of L are degenerate.

    Returns:
        The chosen frames and the spreads behind them.

    Raises:
        MotionVariableError: fewer than two demonstrations, or bad settings.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    if len(demos) < 2:
        raise MotionVariableError(
            f"choosing segment frames needs at least 2 demonstrations, got {len(demos)}"
        )
    if not (np.isfinite(significance) and 0.0 < significance < 1.0):
        raise MotionVariableError(f"the frame significance must be in (0, 1), got {significance!r}")
    if references < 1 or points < 2:
        raise MotionVariableError(
            f"references must be >= 1 and points >= 2, got {references} and {points}"
        )
    table = key_time_table(demos)
    n_seg = table.shape[1] - 1
    limit = critical_ratio(len(demos), significance)
    big_l = scene_scale(demos) if scale is None else float(scale)
    tol = degenerate_ratio * big_l
    per_seg_objects = [_eligible_objects(demos, table, s, tol) for s in range(n_seg)]
    all_objects = sorted({o for objs in per_seg_objects for o in objs})
    light = [_light(d, all_objects) for d in demos]
    refs = sorted({int(i) for i in np.linspace(0, len(demos) - 1, min(references, len(demos)))})
    scenes = []
    for r in refs:
        env = demos[r].initial_environment()
        rel = extract_relevant_states(env, variables)
        rel = Environment({**rel.positions, **{o: env.positions[o] for o in all_objects}})
        pos, _ = key_targets(table.shape[1], variables, rel, demos[r].effector[0], None)
        scenes.append((rel, pos))
    frames: list[SegmentFrame] = []
    candidates: list[list[FrameCandidate]] = []
    key_rows = [[int(x) for x in table[k]] for k in range(len(demos))]
    for s in range(n_seg):
        cands = [KEYS_FRAME, SegmentFrame("world"), SegmentFrame("start")]
        cands += [SegmentFrame("object", o) for o in per_seg_objects[s]]
        prefix: list[SegmentFrame | None] = [*frames] + [None] * (n_seg - s)
        totals = np.zeros(len(cands))
        for rel, pos in scenes:
            segs: list[list[FloatArray]] = [[] for _ in cands]
            for k, d in enumerate(light):
                ks = key_rows[k]
                own = d.effector[ks]
                own_o, new_o = frame_origins(d, ks, prefix, rel)
                base, _ = resolve_frame_targets(
                    own, pos, prefix, own_o, new_o, tol=tol, demo=d.name
                )
                for c, f in enumerate(cands):
                    o_own = d.positions[f.object][ks[s]] if f.object is not None else None
                    o_new = rel.positions[f.object] if f.object is not None else None
                    segs[c].append(
                        segment_in_frame(
                            d.effector,
                            ks,
                            base,
                            s,
                            f,
                            end_free=pos[s + 1] is None,
                            own_origin=o_own,
                            new_origin=o_new,
                            degenerate_tol=tol,
                        )
                    )
            totals += [aligned_spread(g, points) for g in segs]
        spreads = (totals / len(scenes)).tolist()
        v_world = max(spreads[1], 1e-300)
        row = [FrameCandidate(f, v, v / v_world) for f, v in zip(cands, spreads, strict=True)]
        candidates.append(row)
        best = int(np.argmin(spreads))
        frames.append(cands[best] if spreads[best] < limit * spreads[0] else KEYS_FRAME)
    return FrameAnalysis(frames, candidates, limit)


def choose_frames(
    demos: Sequence[Demonstration],
    variables: Sequence[MotionVariable],
    *,
    scale: float | None = None,
    significance: float = FRAME_SIGNIFICANCE,
) -> list[SegmentFrame]:
    """The frame of every segment (:func:`analyze_frames`), one per segment."""
    return analyze_frames(demos, variables, scale=scale, significance=significance).frames
