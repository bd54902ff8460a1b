"""LEARNPFT and MAKEPFT, Algorithms 1 and 3 of Dong & Williams (ICRA 2011).

``learn_pft(demos, env_new)`` is Algorithm 1: identify the motion variables
(:mod:`learner.motion_vars`), then make the probabilistic flow tube for the new environment.
``make_pft(demos, env_new, variables)`` is Algorithm 3:

1. *Relevant states* (line 1, :func:`learner.similar.extract_relevant_states`): the objects the
   variables refer to; a missing one is a :class:`~learner.errors.TubeConstructionError`.
2. *Similar initial conditions* (line 2, :mod:`learner.similar`): the ``n_similar`` closest
   demonstrations (default ``min(D, 10)``, at least ``d + 2``).
3. *Normalisation* (line 3, :mod:`learner.normalize`): per demonstration, every key gets the
   target its variable gives in the new scene -- ``abs``: the variable's mean; ``relobj``: the
   object's position in the new scene plus the mean offset; ``relmot``: the target of the
   earlier key plus the mean displacement; a free key keeps its own displacement from the
   neighbouring constrained key. ``start`` (e.g. the robot's current effector position) pins
   the first key. Orientation targets likewise, when the effector carries an orientation.
4. *DTW mean* (lines 4-7), exactly the paper's running mean:
   ``s_eff <- ((d - 1) s_eff(w[:, 0]) + S''(d)(w[:, 1])) / d`` with ``w`` the DTW path
   (:func:`learner.dtw.dtw_weighted_mean`). The final mean is **resampled** to ``N`` = the
   median length of the demonstrations used, by linear interpolation over its own sample index
   (:func:`resample`).
5. *Re-alignment and interpolation* (lines 8-11): every normalised demonstration is aligned to
   the resampled mean by DTW, and ``INTERPOLATE`` is: the value at mean step ``n`` is the
   average of the demonstration's samples matched to ``n`` (every step is matched at least
   once), which gives exactly ``N`` values.
6. *Covariance* (lines 12-13): the unbiased sample covariance across the demonstrations at each
   step, then :func:`learner.covariance.regularize_covariances` lifts eigenvalues below
   ``(floor_ratio * L)^2`` -- ``L`` the scene scale of :func:`learner.motion_vars.scene_scale`,
   default ``floor_ratio`` 0.02 -- so steps where every normalised demonstration passes through
   the same target (the key points) stay SPD.

The tube's clock: ``dt = median demonstration duration / (N - 1)``. Contact: at each step,
the fraction of the samples matched to it that are in contact, per demonstration, then the
majority over demonstrations; ``key_steps`` are the first step, every change of that schedule
and the last step. If the majority schedule does not have exactly the demonstrations' number
of key times (a flicker where the demonstrations disagree), the key steps are instead the
median over demonstrations of the step their key sample is matched to, and the contact is made
piecewise constant between them.

Orientation (when every demonstration's effector has one of the same kind): the normalised
orientations are matched to the steps through the same DTW paths (circular mean of yaw, or
chordal mean of quaternions, of the samples at a step), and the tube carries their mean and
tangent-space covariance per step, floored at ``orientation_floor`` [rad^2].

Why the mean is resampled, the floor is 0.02 of L and similarity ignores the pinned start:
``docs/learner.md`` (Making the tube, Similar initial conditions).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from learner.covariance import regularize_covariances
from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.dtw import dtw, dtw_weighted_mean
from learner.errors import LearnerError, TubeConstructionError
from learner.frame_choice import choose_frames
from learner.frames import SegmentFrame
from learner.keytimes import key_time_table
from learner.motion_vars import (
    DEFAULT_ORIENTATION_THRESHOLD,
    DEFAULT_RELEVANCE,
    MotionVariable,
    identify_motion_variables,
    scene_scale,
)
from learner.normalize import normalize_demo
from learner.rotations import quat_conjugate, quat_log, quat_mean, quat_multiply, wrap_angle
from learner.similar import (
    default_n_similar,
    extract_relevant_states,
    key_targets,
    similar_initial_condition_demos,
)
from learner.tube import Tube, utc_now_iso

__all__ = [
    "DEFAULT_DEGENERATE_RATIO",
    "DEFAULT_FLOOR_RATIO",
    "DEFAULT_ORIENTATION_FLOOR",
    "PftBuild",
    "build_pft",
    "learn_pft",
    "make_pft",
    "resample",
]


DEFAULT_FLOOR_RATIO = 0.02
"""Smallest tube standard deviation as a fraction of the scene scale L."""

DEFAULT_DEGENERATE_RATIO = 0.02
"""Segments shorter than this fraction of L are translated, not scaled and rotated."""

DEFAULT_ORIENTATION_FLOOR = float(np.deg2rad(1.0) ** 2)
"""Smallest orientation variance of a tube step [rad^2] (1 degree standard deviation)."""


@dataclass(frozen=True)
class PftBuild:
    """A tube with what it was made from (for plots, diagnostics and split tubes).

    Attributes:
        tube: the tube.
        used: names of the demonstrations used, most similar first.
        normalized: those demonstrations after normalisation to the new scene.
        aligned: the normalised effector paths matched to the tube steps, shape (k, N, d).
        scale: the scene scale L used [data units].
        frames: the frame each segment was normalised in (:mod:`learner.frames`); None
            entries are the paper's ``keys``.
    """

    tube: Tube
    used: list[str]
    normalized: list[Demonstration]
    aligned: FloatArray
    scale: float
    frames: list[SegmentFrame | None] | None = None


def _as_variables(variables: Sequence[MotionVariable | Mapping[str, Any]]) -> list[MotionVariable]:
    return [v if isinstance(v, MotionVariable) else MotionVariable.from_obj(v) for v in variables]


def _check_inputs(demos: Sequence[Demonstration], env_new: Environment) -> int:
    if not demos:
        raise TubeConstructionError("no demonstrations: a tube needs at least one")
    dims = {d.dim for d in demos}
    if len(dims) != 1:
        raise TubeConstructionError(f"demonstrations mix position dimensions {sorted(dims)}")
    dim = dims.pop()
    if env_new.positions and env_new.dim != dim:
        raise TubeConstructionError(
            f"the new environment is {env_new.dim}-D but the demonstrations are {dim}-D"
        )
    for name, p in env_new.positions.items():
        if np.asarray(p).shape != (dim,) or not np.isfinite(p).all():
            raise TubeConstructionError(
                f"environment position {name!r} is {np.asarray(p).tolist()}, expected {dim} "
                "finite numbers"
            )
    return dim


def _mean_per_step(values: FloatArray, steps: NDArray[np.intp], n: int) -> FloatArray:
    """Average of ``values`` (p, q) grouped by ``steps`` (p,) in [0, n), shape (n, q)."""
    counts = np.bincount(steps, minlength=n).astype(np.float64)
    out = np.empty((n, values.shape[1]))
    for c in range(values.shape[1]):
        out[:, c] = np.bincount(steps, weights=values[:, c], minlength=n)
    return np.asarray(out / counts[:, None], dtype=np.float64)


def resample(seq: FloatArray, n: int) -> FloatArray:
    """Linear interpolation of a sequence over its sample index to ``n`` samples.

    Args:
        seq: the sequence, shape (p, d), p >= 1.
        n: number of samples wanted, >= 1.

    Returns:
        Shape (n, d): the first and last samples of ``seq`` and ``n - 2`` evenly spaced in
        index between them (a copy of ``seq`` when p == n; ``seq[0]`` repeated when p == 1).
    """
    p = seq.shape[0]
    if p == n:
        return seq.copy()
    if p == 1:
        return np.repeat(seq, n, axis=0)
    u = np.linspace(0.0, p - 1.0, n)
    lo = np.minimum(np.floor(u).astype(np.intp), p - 2)
    frac = (u - lo)[:, None]
    return np.asarray((1.0 - frac) * seq[lo] + frac * seq[lo + 1], dtype=np.float64)


def build_pft(
    demos: Sequence[Demonstration],
    env_new: Environment,
    variables: Sequence[MotionVariable | Mapping[str, Any]],
    n_similar: int | None = None,
    *,
    start: ArrayLike | None = None,
    length: int | None = None,
    floor_ratio: float = DEFAULT_FLOOR_RATIO,
    degenerate_ratio: float = DEFAULT_DEGENERATE_RATIO,
    orientation_floor: float = DEFAULT_ORIENTATION_FLOOR,
    scale: float | None = None,
    min_demos: int | None = None,
    label: str | None = None,
    frame: str = "world",
    frames: Sequence[SegmentFrame | None] | None = None,
) -> PftBuild:
    """MAKEPFT (Algorithm 3) with its intermediate results; see :func:`make_pft`.

    Args:
        demos: D demonstrations of one motion (same number of key times).
        env_new: the new environment.
        variables: the motion variables (:class:`MotionVariable` or their JSON objects).
        n_similar: how many similarly initialised demonstrations to use; default
            ``min(D, 10)``, never below ``min_demos``.
        start: pin the tube's first step here, shape (d,) (e.g. the robot's effector).
        length: number of tube steps N; default the median length of the demonstrations used.
        floor_ratio: smallest tube standard deviation as a fraction of L (> 0).
        degenerate_ratio: segments shorter than this fraction of L are only translated.
        orientation_floor: smallest orientation variance [rad^2] (> 0).
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.
        min_demos: fewest demonstrations accepted; default d + 2.
        label: the tube's label; default the demonstrations' label.
        frame: the frame name written into the tube.
        frames: the frame of every segment (:mod:`learner.frames`, e.g. from
            :func:`learner.frame_choice.choose_frames`); None or None entries: ``keys``, the
            paper's normalisation. The tube itself is in world coordinates whatever they are.

    Returns:
        The tube, the demonstrations used, their normalised and aligned paths, and L.

    Raises:
        TubeConstructionError: no or too few demonstrations, mixed dimensions, an object or
            orientation missing from ``env_new``, a variable whose key is out of range, a bad
            ``start``, ``length`` or ratio.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    vars_ = _as_variables(variables)
    dim = _check_inputs(demos, env_new)
    need = dim + 2 if min_demos is None else int(min_demos)
    if need < 1:
        raise TubeConstructionError(f"min_demos must be >= 1, got {min_demos!r}")
    if len(demos) < need:
        raise TubeConstructionError(
            f"{len(demos)} demonstration(s) given; a {dim}-D tube needs at least {need} "
            "(d + 2) for a well-defined covariance"
        )
    if n_similar is None:
        k = min(max(default_n_similar(len(demos), dim), need), len(demos))
    else:
        if isinstance(n_similar, bool) or not isinstance(n_similar, int | np.integer):
            raise TubeConstructionError(f"n_similar must be an integer, got {n_similar!r}")
        if n_similar < need:
            raise TubeConstructionError(
                f"n_similar = {n_similar} is below the minimum of {need} demonstrations (d + 2)"
            )
        k = min(int(n_similar), len(demos))
    for name, value in (
        ("floor_ratio", floor_ratio),
        ("degenerate_ratio", degenerate_ratio),
        ("orientation_floor", orientation_floor),
    ):
        if not (np.isfinite(value) and value > 0):
            raise TubeConstructionError(f"{name} must be a positive number, got {value!r}")
    table = key_time_table(demos)
    k_count = table.shape[1]
    for v in vars_:
        if not 0 <= v.key < k_count or (v.ref_key is not None and not 0 <= v.ref_key < v.key):
            raise TubeConstructionError(
                f"motion variable {v.describe()} refers to a key outside the demonstrations' "
                f"{k_count} key times"
            )
        if v.quantity == "position" and v.mean.shape != (dim,):
            raise TubeConstructionError(
                f"motion variable {v.describe()} has a mean of shape {v.mean.shape}, "
                f"expected ({dim},)"
            )
    s0: FloatArray | None = None
    if start is not None:
        s0 = np.asarray(start, dtype=np.float64).reshape(-1)
        if s0.shape != (dim,) or not np.isfinite(s0).all():
            raise TubeConstructionError(
                f"start is {np.asarray(start).tolist()}, expected {dim} finite numbers"
            )
    seg_frames = None if frames is None else list(frames)
    if seg_frames is not None and len(seg_frames) != k_count - 1:
        raise TubeConstructionError(
            f"{len(seg_frames)} segment frames given; the demonstrations have {k_count - 1} "
            "segments"
        )
    relevant = extract_relevant_states(env_new, vars_, seg_frames)
    big_l = scene_scale(demos) if scale is None else float(scale)
    if not (np.isfinite(big_l) and big_l > 0):
        raise TubeConstructionError(f"scale must be a positive length, got {scale!r}")

    row_of = {id(d): r for r, d in enumerate(demos)}
    chosen = similar_initial_condition_demos(
        demos,
        env_new,
        vars_,
        k,
        start=None,  # similarity on the relevant scene only (docs/learner.md)
        degenerate_tol=degenerate_ratio * big_l,
        keys=[[int(x) for x in row] for row in table],
        frames=seg_frames,
    )
    kinds = {d.orientation_kind(EFFECTOR) for d in chosen}
    o_kind = kinds.pop() if len(kinds) == 1 else None
    pos_t, ori_t = key_targets(k_count, vars_, relevant, s0, o_kind)
    normalized = [
        normalize_demo(
            d,
            pos_t,
            orientation_targets=ori_t,
            degenerate_tol=degenerate_ratio * big_l,
            keys=[int(x) for x in table[row_of[id(d)]]],
            frames=seg_frames,
            scene=relevant,
        )
        for d in chosen
    ]

    # Lines 4-7: the running DTW mean, exactly as the paper.
    paths = [nd.effector for nd in normalized]
    mean = paths[0]
    for j in range(1, len(paths)):
        w = dtw(mean, paths[j])
        mean = dtw_weighted_mean(mean, float(j), paths[j], w)
    n_steps = int(np.median([p.shape[0] for p in paths])) if length is None else int(length)
    if n_steps < 2:
        raise TubeConstructionError(f"a tube needs at least 2 steps, got length {n_steps}")
    mean = resample(mean, n_steps)

    # Lines 8-11: re-align and interpolate (average of the samples matched to a step).
    aligned = np.empty((len(paths), n_steps, dim))
    contact_frac = np.empty((len(paths), n_steps))
    key_step = np.empty((len(paths), k_count), dtype=np.intp)
    matched: list[NDArray[np.intp]] = []
    for j, (nd, p) in enumerate(zip(normalized, paths, strict=True)):
        wp = dtw(mean, p).path
        matched.append(wp)
        aligned[j] = _mean_per_step(p[wp[:, 1]], wp[:, 0], n_steps)
        c = nd.contact.astype(np.float64)[wp[:, 1]].reshape(-1, 1)
        contact_frac[j] = _mean_per_step(c, wp[:, 0], n_steps)[:, 0]
        keys = table[row_of[id(chosen[j])]]
        # first mean step each key sample is matched to
        first_step = np.full(p.shape[0], n_steps, dtype=np.intp)
        np.minimum.at(first_step, wp[:, 1], wp[:, 0])
        key_step[j] = first_step[keys]

    # Lines 12-13: per-step covariance, regularised.
    if len(paths) > 1:
        dev = aligned - aligned.mean(axis=0)
        cov = np.einsum("knd,kne->nde", dev, dev) / (len(paths) - 1)
    else:
        cov = np.zeros((n_steps, dim, dim))
    cov = regularize_covariances(cov, float((floor_ratio * big_l) ** 2))

    contact, key_steps = _contact_schedule(contact_frac, key_step, k_count, n_steps)
    durations = [float(d.t[-1] - d.t[0]) for d in chosen]
    duration = float(np.median(durations))
    if not duration > 0:
        raise TubeConstructionError(
            f"the demonstrations used have a median duration of {duration} s; need > 0"
        )
    orientation = _orientation_tube(normalized, matched, n_steps, o_kind, orientation_floor)
    try:
        tube = Tube(
            label=label or demos[0].label or "motion",
            dt=duration / (n_steps - 1),
            frame=frame,
            mean=mean,
            covariance=cov,
            contact=contact,
            key_steps=key_steps,
            variables=[v.to_obj() for v in vars_],
            environment=env_new,
            n_demonstrations=len(chosen),
            created=utc_now_iso(),
            orientation=orientation,
        )
    except LearnerError as exc:
        raise TubeConstructionError(f"the tube made is not valid: {exc}") from exc
    return PftBuild(
        tube=tube,
        used=[d.name for d in chosen],
        normalized=normalized,
        aligned=aligned,
        scale=big_l,
        frames=seg_frames,
    )


def _contact_schedule(
    frac: FloatArray, key_step: NDArray[np.intp], k_count: int, n_steps: int
) -> tuple[NDArray[np.int8], list[int]]:
    """Majority contact per step and the key steps (module docstring)."""
    per_demo = (frac >= 0.5).astype(np.int8)  # (k, N)
    contact = (per_demo.mean(axis=0) > 0.5).astype(np.int8)
    changes = (np.flatnonzero(contact[1:] != contact[:-1]) + 1).tolist()
    keys = sorted({0, n_steps - 1, *changes})
    if len(keys) == k_count:
        return contact, keys
    # Fallback: median matched step of every key sample, made strictly increasing.
    med = np.median(key_step, axis=0).astype(np.intp)
    med[0], med[-1] = 0, n_steps - 1
    out = [0]
    for i in range(1, k_count - 1):
        out.append(int(min(max(med[i], out[-1] + 1), n_steps - 1 - (k_count - 1 - i))))
    out.append(n_steps - 1)
    if k_count == 1:
        out = [0, n_steps - 1]
    # contact between keys: the demonstrations' majority on each segment
    seg_contact = np.zeros(n_steps, dtype=np.int8)
    for i in range(len(out) - 1):
        lo, hi = out[i], out[i + 1]
        seg_contact[lo:hi] = np.int8(np.mean(per_demo[:, lo:hi]) > 0.5) if hi > lo else 0
    seg_contact[-1] = seg_contact[-2] if n_steps > 1 else 0
    return seg_contact, out


def _orientation_tube(
    normalized: Sequence[Demonstration],
    matched: Sequence[NDArray[np.intp]],
    n_steps: int,
    kind: str | None,
    floor: float,
) -> dict[str, Any] | None:
    """Per-step orientation mean and covariance through the same DTW matches, or None."""
    if kind is None or any(EFFECTOR not in d.orientations for d in normalized):
        return None
    k = len(normalized)
    if kind == "yaw":
        per = np.empty((k, n_steps))
        for j, (d, w) in enumerate(zip(normalized, matched, strict=True)):
            yaw = d.orientations[EFFECTOR][w[:, 1]]
            cs = np.column_stack([np.cos(yaw), np.sin(yaw)])
            m = _mean_per_step(cs, w[:, 0], n_steps)
            per[j] = np.arctan2(m[:, 1], m[:, 0])
        mu = np.arctan2(np.sin(per).sum(axis=0), np.cos(per).sum(axis=0))
        dev = wrap_angle(per - mu)
        var = (dev**2).sum(axis=0) / max(k - 1, 1)
        cov = regularize_covariances(var.reshape(n_steps, 1, 1), floor)
        return {"kind": "yaw", "mean": mu.reshape(n_steps, 1), "covariance": cov}
    per_q = np.empty((k, n_steps, 4))
    for j, (d, w) in enumerate(zip(normalized, matched, strict=True)):
        q = d.orientations[EFFECTOR][w[:, 1]]
        # align signs with the first sample of each step before averaging (chordal mean)
        ref = np.empty((n_steps, 4))
        ref[w[::-1, 0]] = q[::-1]
        sign = np.sign(np.sum(q * ref[w[:, 0]], axis=1))
        sign[sign == 0] = 1.0
        m = _mean_per_step(q * sign[:, None], w[:, 0], n_steps)
        per_q[j] = m / np.linalg.norm(m, axis=1, keepdims=True)
    mean_q = np.stack([quat_mean(per_q[:, n]) for n in range(n_steps)])
    dev = quat_log(quat_multiply(quat_conjugate(mean_q)[None], per_q))  # (k, N, 3)
    dev = dev - dev.mean(axis=0)
    cov = np.einsum("knd,kne->nde", dev, dev) / max(k - 1, 1)
    cov = regularize_covariances(cov, floor)
    return {"kind": "quaternion", "mean": mean_q, "covariance": cov}


def make_pft(
    demos: Sequence[Demonstration],
    env_new: Environment,
    variables: Sequence[MotionVariable | Mapping[str, Any]],
    n_similar: int | None = None,
    *,
    start: ArrayLike | None = None,
    length: int | None = None,
    floor_ratio: float = DEFAULT_FLOOR_RATIO,
    scale: float | None = None,
    label: str | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> Tube:
    """MAKEPFT (Algorithm 3): the probabilistic flow tube of a motion in a new environment.

    Args:
        demos: D demonstrations of one motion (same number of key times).
        env_new: the new environment (must hold every object a ``relobj`` variable names).
        variables: the motion variables (:class:`MotionVariable` or their JSON objects).
        n_similar: number of similarly initialised demonstrations used; default
            ``min(D, 10)`` and at least d + 2.
        start: pin the tube's first step here, shape (d,) (the robot's effector), or None.
        length: number of tube steps N; default the median demonstration length.
        floor_ratio: smallest tube standard deviation as a fraction of the scene scale L.
        scale: the scene scale L [data units]; default from ``demos``.
        label: the tube's label; default the demonstrations' label.
        frames: the frame of every segment (see :func:`build_pft`); default ``keys``.

    Returns:
        The tube (mean shape (N, d) [data units], covariance (N, d, d) SPD, contact, key
        steps, variables, ``env_new``, ``dt`` [s]).

    Raises:
        TubeConstructionError: see :func:`build_pft`.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    return build_pft(
        demos,
        env_new,
        variables,
        n_similar,
        start=start,
        length=length,
        floor_ratio=floor_ratio,
        scale=scale,
        label=label,
        frames=frames,
    ).tube


def learn_pft(
    demos: Sequence[Demonstration],
    env_new: Environment,
    *,
    relevance: float = DEFAULT_RELEVANCE,
    orientation_threshold: float = DEFAULT_ORIENTATION_THRESHOLD,
    n_similar: int | None = None,
    start: ArrayLike | None = None,
    length: int | None = None,
    floor_ratio: float = DEFAULT_FLOOR_RATIO,
    frames: bool = False,
) -> Tube:
    """LEARNPFT (Algorithm 1): identify the motion variables, then make the tube.

    Args:
        demos: D >= d + 2 demonstrations of one motion.
        env_new: the new environment.
        relevance: motion-variable threshold as a fraction of the scene scale.
        orientation_threshold: orientation threshold [rad].
        n_similar: number of similarly initialised demonstrations (default min(D, 10)).
        start: pin the tube's first step here, shape (d,), or None.
        length: number of tube steps N; default the median demonstration length.
        floor_ratio: smallest tube standard deviation as a fraction of the scene scale.
        frames: also choose the frame of every segment from the demonstrations
            (:func:`learner.frame_choice.choose_frames`); default False, the paper's ``keys``
            only. The choice depends on the demonstrations alone: a caller that makes many
            tubes from one set chooses the frames once and passes them to :func:`make_pft`.

    Returns:
        The tube.

    Raises:
        MotionVariableError: the variables cannot be identified (incl. KeyTimeMismatch).
        TubeConstructionError: the tube cannot be made for ``env_new``.
    """
    big_l = scene_scale(demos)
    variables = identify_motion_variables(
        demos, relevance, orientation_threshold=orientation_threshold, scale=big_l
    )
    seg_frames: list[SegmentFrame] | None = None
    if frames and len(demos) >= 2:
        seg_frames = choose_frames(demos, variables, scale=big_l)
    return make_pft(
        demos,
        env_new,
        variables,
        n_similar,
        start=start,
        length=length,
        floor_ratio=floor_ratio,
        scale=big_l,
        frames=seg_frames,
    )
