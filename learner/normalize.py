"""NORMALIZESCALEROTATE of Algorithm 3 (line 3): fit each demonstration to the new scene.

A demonstration is cut at its key times (first sample, contact changes, last sample) into
segments. Every segment is mapped by its own similarity transform (uniform scale, rotation,
translation) that takes the segment's first and last effector positions exactly onto their
*targets*, the positions the relevant motion variables prescribe in the new environment::

    y = q0 + s R (x - p0),   s = |q1 - q0| / |p1 - p0|,
    R (p1 - p0) / |p1 - p0| = (q1 - q0) / |q1 - q0|

where ``p0, p1`` are the segment's source end points and ``q0, q1`` their targets. Both
neighbours of a key map its sample onto the same target, so the normalised path is continuous.

Rules where the paper is silent (the reasons are in ``docs/learner.md``, Normalisation):

* **Rotation**: :func:`learner.rotations.segment_rotation` (2D: the angle from ``p1 - p0`` to
  ``q1 - q0``; 3D: a yaw about the vertical, then the tilt).
* **Degenerate segments**: when the source or the target displacement is shorter than
  ``degenerate_tol``, the segment is translated, the translation blended linearly in sample
  index from ``q0 - p0`` at its start to ``q1 - p1`` at its end.
* **Keys without a target** (``None``) keep the demonstration's own displacement from the
  nearest constrained key: the previous one if there is one, else the next one. With no
  constrained key at all the demonstration is returned unchanged. A :class:`RelativeTarget`
  (a ``relmot`` variable) is the target of an earlier key plus a fixed offset; if that earlier
  key is itself free, it is resolved first.
* **Segment frames** (``frames``, :mod:`learner.frames`): a segment whose frame is not
  ``keys`` is carried by the frame's rigid map (world; its start, turned towards its end
  target; or an object: origin at the object, first axis towards the segment's start), and
  the offsets that remain at its two ends, ``q0 - m(p0)`` and ``q1 - m(p1)``, are blended
  linearly in sample index along it. A
  free end key of such a segment is placed where the map takes it (``q1 = m(p1)``), and later
  free keys keep their displacement from it.
* **Other points** (objects) are mapped with the same segment transforms as the effector.
* **Orientation**: yaw angles and quaternions of every point are rotated with their segment.
  With ``orientation_targets``, the effector's orientation is also corrected: at each end of a
  segment the world-frame correction onto its target is computed and interpolated linearly in
  angle (yaw) or rotation vector (quaternion) along the segment. Free keys keep the
  demonstration's own orientation relative to the nearest constrained key (body frame).

Orientation conventions are those of :mod:`learner.rotations`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.errors import NormalizationError
from learner.frames import RigidMap, SegmentFrame, frame_map
from learner.keytimes import key_times
from learner.rotations import (
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    segment_rotation,
    wrap_angle,
)

__all__ = [
    "KeyTarget",
    "RelativeTarget",
    "SimilarityTransform",
    "frame_origins",
    "normalize_demo",
    "normalize_segment",
    "resolve_frame_targets",
    "resolve_key_targets",
    "segment_in_frame",
    "segment_transform",
]

# --------------------------------------------------------------------------- segment transforms


@dataclass(frozen=True)
class SimilarityTransform:
    """``y = target_origin + scale * rotation @ (x - source_origin)``.

    Attributes:
        scale: uniform scale factor s > 0 (dimensionless).
        rotation: rotation matrix R, shape (d, d).
        source_origin: p0, shape (d,).
        target_origin: q0, shape (d,).
    """

    scale: float
    rotation: FloatArray
    source_origin: FloatArray
    target_origin: FloatArray

    def apply(self, x: ArrayLike) -> FloatArray:
        """Map points, shape (n, d) or (d,), to the same shape."""
        p = np.asarray(x, dtype=np.float64)
        y = (p - self.source_origin) @ (self.scale * self.rotation).T + self.target_origin
        return np.asarray(y, dtype=np.float64)


def segment_transform(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike, degenerate_tol: float
) -> SimilarityTransform | None:
    """The similarity taking segment end points ``p0, p1`` onto ``q0, q1``.

    Its rotation is :func:`segment_rotation` of the two displacements (yaw, then tilt, in 3D).

    Args:
        p0: source start, shape (d,).
        p1: source end, shape (d,).
        q0: target start, shape (d,).
        q1: target end, shape (d,).
        degenerate_tol: minimal length of the source and target displacements [data units].

    Returns:
        The transform, or None when either displacement is shorter than ``degenerate_tol``
        (the caller then translates; see the module docstring).
    """
    a0, a1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    b0, b1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    du, dv = a1 - a0, b1 - b0
    nu, nv = float(np.linalg.norm(du)), float(np.linalg.norm(dv))
    if nu < degenerate_tol or nv < degenerate_tol or nu == 0.0 or nv == 0.0:
        return None
    return SimilarityTransform(
        scale=nv / nu, rotation=segment_rotation(du, dv), source_origin=a0, target_origin=b0
    )


# --------------------------------------------------------------------------- key targets


@dataclass(frozen=True)
class RelativeTarget:
    """A key target given relative to the (resolved) target of an earlier key.

    Attributes:
        ref_key: index of the earlier key time (0-based key index, not a sample index).
        offset: displacement from that key's target: position shape (d,); for orientation
            a yaw difference [rad] shape (1,) or a body-frame rotation vector shape (3,).
    """

    ref_key: int
    offset: FloatArray


KeyTarget = ArrayLike | RelativeTarget | None


def resolve_key_targets(
    own: FloatArray, targets: Sequence[KeyTarget], *, demo: str = ""
) -> FloatArray:
    """Resolve position targets of every key (fixed, relative or free) to points.

    Rules (module docstring): a free key keeps its own displacement from the previous
    constrained key, else from the next one; a relative target is its reference key's
    target plus the offset. When no key is fixed, the first key is pinned where it is.

    Args:
        own: the demonstration's effector positions at its key times, shape (K, d).
        targets: one entry per key: a point shape (d,), a :class:`RelativeTarget`, or None.
        demo: name used in error messages.

    Returns:
        Resolved targets, shape (K, d).

    Raises:
        NormalizationError: wrong number of targets, wrong shapes, or a relative target that
            refers to itself, a later key or a key out of range.
    """
    k_count, d = own.shape
    if len(targets) != k_count:
        raise NormalizationError(
            f"{len(targets)} key targets given for {k_count} key times", demo=demo
        )
    fixed: dict[int, FloatArray] = {}
    relative: dict[int, RelativeTarget] = {}
    for i, t in enumerate(targets):
        if t is None:
            continue
        if isinstance(t, RelativeTarget):
            if not 0 <= t.ref_key < i:
                raise NormalizationError(
                    f"key {i}: relative target refers to key {t.ref_key}; it must refer to an "
                    f"earlier key in [0, {i - 1}]",
                    demo=demo,
                )
            off = np.asarray(t.offset, dtype=np.float64)
            if off.shape != (d,):
                raise NormalizationError(
                    f"key {i}: relative offset has shape {off.shape}, expected ({d},)", demo=demo
                )
            relative[i] = RelativeTarget(t.ref_key, off)
            continue
        p = np.asarray(t, dtype=np.float64)
        if p.shape != (d,) or not np.isfinite(p).all():
            raise NormalizationError(
                f"key {i}: target {p.tolist()} has shape {p.shape}, expected finite ({d},)",
                demo=demo,
            )
        fixed[i] = p
    if not fixed and not relative:
        return own.copy()
    if not fixed:
        fixed[0] = own[0].copy()
        relative.pop(0, None)
    constrained = sorted(set(fixed) | set(relative))
    out: dict[int, FloatArray] = dict(fixed)

    def free_ref(i: int) -> int | None:
        before = [c for c in constrained if c < i]
        if before:  # the previous constrained key, once it is resolved
            return before[-1] if before[-1] in out else None
        after = [c for c in constrained if c > i and c in out]
        return after[0] if after else None

    for _ in range(k_count + 1):
        progressed = False
        for i in range(k_count):
            if i in out:
                continue
            if i in relative:
                r = relative[i]
                if r.ref_key in out:
                    out[i] = out[r.ref_key] + r.offset
                    progressed = True
            else:
                c = free_ref(i)
                if c is not None:
                    out[i] = out[c] + (own[i] - own[c])
                    progressed = True
        if len(out) == k_count or not progressed:
            break
    if len(out) != k_count:  # pragma: no cover - the rules above always terminate resolved
        missing = sorted(set(range(k_count)) - set(out))
        raise NormalizationError(f"key targets {missing} cannot be resolved", demo=demo)
    return np.stack([out[i] for i in range(k_count)])


def frame_origins(
    demo: Demonstration,
    keys: Sequence[int],
    frames: Sequence[SegmentFrame | None] | None,
    scene: Environment | None,
) -> tuple[list[FloatArray | None], list[FloatArray | None]]:
    """The object positions that object frames need, in the demonstration and the new scene.

    Args:
        demo: the demonstration.
        keys: its key sample indices.
        frames: one frame per segment (None entries and ``keys`` frames need nothing).
        scene: the new scene (its object positions), or None when no frame is an object's.

    Returns:
        Per segment: the object at the segment's first key in ``demo`` and in ``scene``, or
        None for segments not in an object frame.

    Raises:
        NormalizationError: an object frame names an object the demonstration or the scene
            lacks.
    """
    n_seg = len(keys) - 1
    own: list[FloatArray | None] = [None] * n_seg
    new: list[FloatArray | None] = [None] * n_seg
    if not frames:
        return own, new
    if len(frames) != n_seg:
        raise NormalizationError(
            f"{len(frames)} segment frames given for {n_seg} segments", demo=demo.name
        )
    for s, f in enumerate(frames):
        if f is None or f.object is None:
            continue
        if f.object not in demo.positions:
            raise NormalizationError(
                f"segment {s} is in the frame of {f.object!r}, which the demonstration lacks; "
                f"it has {demo.objects}",
                demo=demo.name,
            )
        if scene is None or f.object not in scene.positions:
            have = [] if scene is None else sorted(scene.positions)
            raise NormalizationError(
                f"segment {s} is in the frame of {f.object!r}, which the new scene lacks; it "
                f"has {have or 'no objects'}",
                demo=demo.name,
            )
        own[s] = np.asarray(demo.positions[f.object][keys[s]], dtype=np.float64)
        new[s] = np.asarray(scene.positions[f.object], dtype=np.float64)
    return own, new


def resolve_frame_targets(
    own: FloatArray,
    targets: Sequence[KeyTarget],
    frames: Sequence[SegmentFrame | None] | None,
    own_origins: Sequence[FloatArray | None],
    new_origins: Sequence[FloatArray | None],
    *,
    tol: float = 1e-9,
    demo: str = "",
) -> tuple[FloatArray, list[RigidMap | None]]:
    """Resolve the key targets when some segments are carried by a frame (module docstring).

    Segments are taken in order; a segment in a rigid frame fixes its start key where it is
    resolved and, when its end key is free, places that key where the frame's map takes the
    demonstration's own end; the rest is :func:`resolve_key_targets`.

    Args:
        own: the demonstration's effector at its key times, shape (K, d).
        targets: one entry per key (:func:`resolve_key_targets`).
        frames: one frame per segment (K - 1), or None (all ``keys``).
        own_origins: per segment, an object frame's object in the demonstration (else None).
        new_origins: per segment, the same object in the new scene (else None).
        tol: directions shorter than this have no bearing [data units].
        demo: name for messages.

    Returns:
        The resolved targets, shape (K, d), and per segment its rigid map (None for ``keys``).

    Raises:
        NormalizationError: see :func:`resolve_key_targets`; wrong number of frames.
    """
    k_count = own.shape[0]
    inputs: list[KeyTarget] = list(targets)
    resolved = resolve_key_targets(own, inputs, demo=demo)
    maps: list[RigidMap | None] = [None] * max(k_count - 1, 0)
    if not frames:
        return resolved, maps
    if len(frames) != k_count - 1:
        raise NormalizationError(
            f"{len(frames)} segment frames given for {k_count - 1} segments", demo=demo
        )
    for s, f in enumerate(frames):
        if f is None or f.is_keys:
            continue
        end_fixed = inputs[s + 1] is not None
        m = frame_map(
            f,
            own[s],
            resolved[s],
            own_end=own[s + 1],
            target_end=resolved[s + 1] if end_fixed else None,
            own_origin=own_origins[s],
            new_origin=new_origins[s],
            tol=tol,
        )
        maps[s] = m
        if inputs[s] is None:
            inputs[s] = resolved[s].copy()
        if inputs[s + 1] is None:
            inputs[s + 1] = m.apply(own[s + 1])
            resolved = resolve_key_targets(own, inputs, demo=demo)
    return resolved, maps


def _resolve_orientation_targets(
    own: FloatArray, targets: Sequence[KeyTarget], kind: str, demo: str
) -> FloatArray | None:
    """Resolve effector orientation targets; None when no key has one.

    Args:
        own: the effector's orientation at the keys: yaw shape (K,) or quaternions (K, 4).
        targets: per key: yaw (scalar or (1,)) / quaternion (4,), a :class:`RelativeTarget`
            (yaw difference (1,) / body-frame rotation vector (3,)), or None.
        kind: "yaw" or "quaternion".
        demo: name for messages.

    Returns:
        Resolved yaw targets (K,) or quaternion targets (K, 4), or None.
    """
    k_count = own.shape[0]
    if len(targets) != k_count:
        raise NormalizationError(
            f"{len(targets)} orientation targets given for {k_count} key times", demo=demo
        )
    if all(t is None for t in targets):
        return None
    if kind == "yaw":
        # Angles are unwrapped relative to each other, so resolve them as 1-D positions.
        own_u = np.unwrap(own).reshape(-1, 1)
        pos_targets: list[KeyTarget] = []
        for i, t in enumerate(targets):
            if t is None or isinstance(t, RelativeTarget):
                if isinstance(t, RelativeTarget):
                    t = RelativeTarget(t.ref_key, np.asarray(t.offset, dtype=float).reshape(1))
                pos_targets.append(t)
            else:
                val = float(np.asarray(t, dtype=float).reshape(-1)[0])
                # the representative of the target nearest to the key's own unwrapped angle
                val = own_u[i, 0] + float(wrap_angle(val - own_u[i, 0]))
                pos_targets.append(np.array([val]))
        return resolve_key_targets(own_u, pos_targets, demo=demo)[:, 0]
    # quaternions: resolve through the same rules with rotations instead of vectors
    fixed: dict[int, FloatArray] = {}
    relative: dict[int, RelativeTarget] = {}
    for i, t in enumerate(targets):
        if t is None:
            continue
        if isinstance(t, RelativeTarget):
            if not 0 <= t.ref_key < i:
                raise NormalizationError(
                    f"key {i}: relative orientation target refers to key {t.ref_key}",
                    demo=demo,
                )
            relative[i] = RelativeTarget(t.ref_key, np.asarray(t.offset, dtype=float).reshape(3))
        else:
            q = np.asarray(t, dtype=float).reshape(-1)
            if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0.0:
                raise NormalizationError(
                    f"key {i}: orientation target {q.tolist()} is not a quaternion", demo=demo
                )
            fixed[i] = q / np.linalg.norm(q)
    if not fixed:
        fixed[0] = own[0].copy()
        relative.pop(0, None)
    constrained = sorted(set(fixed) | set(relative))
    out: dict[int, FloatArray] = dict(fixed)
    for _ in range(k_count + 1):
        progressed = False
        for i in range(k_count):
            if i in out:
                continue
            if i in relative:
                r = relative[i]
                if r.ref_key in out:
                    out[i] = quat_multiply(out[r.ref_key], quat_exp(r.offset))
                    progressed = True
                continue
            before = [c for c in constrained if c < i]
            if before:
                c = before[-1] if before[-1] in out else -1
            else:
                after = [c for c in constrained if c > i and c in out]
                c = after[0] if after else -1
            if c >= 0:
                rel = quat_multiply(quat_conjugate(own[c]), own[i])
                out[i] = quat_multiply(out[c], rel)
                progressed = True
        if len(out) == k_count or not progressed:
            break
    return np.stack([out[i] for i in range(k_count)])


# --------------------------------------------------------------------------- normalisation


def _rotate_yaw(yaw: FloatArray, rot: FloatArray) -> FloatArray:
    """Headings after rotating the world by ``rot`` (2x2, or 3x3 projected on the plane)."""
    h = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    if rot.shape == (3, 3):
        h3 = np.concatenate([h, np.zeros((*h.shape[:-1], 1))], axis=-1) @ rot.T
        return np.asarray(np.arctan2(h3[..., 1], h3[..., 0]), dtype=np.float64)
    h2 = h @ rot.T
    return np.asarray(np.arctan2(h2[..., 1], h2[..., 0]), dtype=np.float64)


def _rotate_quat(q: FloatArray, rot: FloatArray) -> FloatArray:
    """Orientations after rotating the world by ``rot`` (3x3; a 2x2 turns about z)."""
    if rot.shape == (2, 2):
        th = float(np.arctan2(rot[1, 0], rot[0, 0]))
        qr = np.array([np.cos(0.5 * th), 0.0, 0.0, np.sin(0.5 * th)])
    else:
        qr = quat_from_matrix(rot)
    return quat_multiply(qr, q)


def _segment_mapper(
    own: FloatArray,
    target: FloatArray,
    rigid: RigidMap | None,
    s: int,
    tau: FloatArray,
    degenerate_tol: float,
) -> tuple[Callable[[FloatArray], FloatArray], FloatArray]:
    """How segment ``s``'s points (at phases ``tau``) are mapped, and its rotation (d, d)."""
    dim = own.shape[1]
    if rigid is not None:
        c0 = target[s] - rigid.apply(own[s])
        c1 = target[s + 1] - rigid.apply(own[s + 1])
        shift = (1.0 - tau)[:, None] * c0 + tau[:, None] * c1

        def rigid_map(p: FloatArray) -> FloatArray:
            return rigid.apply(p) + shift

        return rigid_map, rigid.rotation
    tr = segment_transform(own[s], own[s + 1], target[s], target[s + 1], degenerate_tol)
    if tr is None:
        blend = (1.0 - tau)[:, None] * (target[s] - own[s]) + tau[:, None] * (
            target[s + 1] - own[s + 1]
        )

        def translate(p: FloatArray) -> FloatArray:
            return p + blend

        return translate, np.eye(dim)
    return tr.apply, tr.rotation


def segment_in_frame(
    effector: FloatArray,
    keys: Sequence[int],
    target: FloatArray,
    segment: int,
    frame: SegmentFrame | None,
    *,
    end_free: bool,
    own_origin: FloatArray | None = None,
    new_origin: FloatArray | None = None,
    degenerate_tol: float,
) -> FloatArray:
    """One segment of the effector mapped in a frame, from already resolved key targets.

    The same as :func:`normalize_segment` with ``frame`` at ``segment`` when ``target`` holds
    the key targets resolved with the frames of the earlier segments (the frame of a segment
    changes no earlier target, and only its own end's when that end is free), without
    resolving them again for every candidate frame.

    Args:
        effector: the demonstration's effector, shape (n, d).
        keys: its key sample indices.
        target: the resolved key targets, shape (K, d).
        segment: the segment s.
        frame: its frame (None or ``keys``: the key-target similarity).
        end_free: whether key s + 1 has no target of its own (a free key).
        own_origin: an object frame's object in the demonstration at the segment's start.
        new_origin: the same object in the new scene.
        degenerate_tol: see :func:`normalize_demo` [data units].

    Returns:
        The mapped samples ``keys[s]`` to ``keys[s + 1]`` inclusive, shape (m, d).
    """
    own = effector[list(keys)]
    a, b = keys[segment], keys[segment + 1]
    idx = np.arange(a, b + 1)
    tau = (idx - a) / float(b - a)
    rigid = None
    tgt = target
    if frame is not None and not frame.is_keys:
        rigid = frame_map(
            frame, own[segment], target[segment], own_end=own[segment + 1],
            target_end=None if end_free else target[segment + 1], own_origin=own_origin,
            new_origin=new_origin, tol=degenerate_tol,
        )  # fmt: skip
        if end_free:
            tgt = target.copy()
            tgt[segment + 1] = rigid.apply(own[segment + 1])
    mapper, _ = _segment_mapper(own, tgt, rigid, segment, tau, degenerate_tol)
    return mapper(effector[idx])


def normalize_segment(
    demo: Demonstration,
    key_targets: Sequence[KeyTarget],
    segment: int,
    *,
    degenerate_tol: float,
    keys: Sequence[int],
    frames: Sequence[SegmentFrame | None] | None = None,
    scene: Environment | None = None,
) -> FloatArray:
    """The effector of one segment as :func:`normalize_demo` maps it (and nothing else).

    Args:
        demo: the demonstration.
        key_targets: one target per key time (see :func:`normalize_demo`).
        segment: the segment index s, from key s to key s + 1.
        degenerate_tol: see :func:`normalize_demo` [data units].
        keys: the key sample indices.
        frames: one frame per segment, or None.
        scene: the new scene, for object frames.

    Returns:
        The mapped effector samples ``keys[s]`` to ``keys[s + 1]`` inclusive, shape (m, d).

    Raises:
        NormalizationError: see :func:`normalize_demo`.
    """
    ks = list(keys)
    eff = demo.effector
    own = eff[ks]
    own_o, new_o = frame_origins(demo, ks, frames, scene)
    target, maps = resolve_frame_targets(
        own, key_targets, frames, own_o, new_o, tol=degenerate_tol, demo=demo.name
    )
    a, b = ks[segment], ks[segment + 1]
    idx = np.arange(a, b + 1)
    tau = (idx - a) / float(b - a)
    mapper, _ = _segment_mapper(own, target, maps[segment], segment, tau, degenerate_tol)
    return mapper(eff[idx])


def normalize_demo(
    demo: Demonstration,
    key_targets: Sequence[KeyTarget],
    *,
    orientation_targets: Sequence[KeyTarget] | None = None,
    degenerate_tol: float | None = None,
    keys: Sequence[int] | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
    scene: Environment | None = None,
) -> Demonstration:
    """Map a demonstration segment by segment so its key positions land on their targets.

    Args:
        demo: the demonstration (2D or 3D positions).
        key_targets: one entry per key time of ``demo``: the effector's target position,
            shape (d,); a :class:`RelativeTarget`; or None (free, see the module docstring).
        orientation_targets: optional, one entry per key time: the effector's target yaw
            [rad] or quaternion (w, x, y, z), a :class:`RelativeTarget`, or None. Requires the
            effector to carry orientation.
        degenerate_tol: segments whose source or target displacement is shorter than this
            [data units] are translated instead of scaled and rotated; default 1e-6 times the
            RMS spread of the demonstration's effector path.
        keys: the key sample indices to cut at, default :func:`~learner.keytimes.key_times`.
        frames: one :class:`~learner.frames.SegmentFrame` per segment (None or ``keys``: the
            key-target similarity), default all ``keys``.
        scene: the new scene, for the objects of ``object`` frames.

    Returns:
        A new demonstration (same name, label, times and contact) with every point mapped.

    Raises:
        NormalizationError: targets of the wrong number or shape, orientation targets for an
            effector without orientation, keys that are not sorted sample indices, or a frame
            whose object the demonstration or the scene lacks.
    """
    ks = list(key_times(demo) if keys is None else keys)
    n = demo.n_samples
    increasing = all(b > a for a, b in itertools.pairwise(ks))
    if not ks or ks[0] != 0 or ks[-1] != n - 1 or not increasing:
        raise NormalizationError(
            f"keys {ks} must be strictly increasing sample indices from 0 to {n - 1}",
            demo=demo.name,
        )
    eff = demo.effector
    if degenerate_tol is None:
        spread = float(np.sqrt(np.mean(np.sum((eff - eff.mean(axis=0)) ** 2, axis=1))))
        degenerate_tol = 1e-6 * max(spread, 1e-300)
    own = eff[ks]
    own_o, new_o = frame_origins(demo, ks, frames, scene)
    target, maps = resolve_frame_targets(
        own, key_targets, frames, own_o, new_o, tol=degenerate_tol, demo=demo.name
    )

    eff_kind = demo.orientation_kind(EFFECTOR)
    o_targets = None
    if orientation_targets is not None:
        if eff_kind is None:
            if any(t is not None for t in orientation_targets):
                raise NormalizationError(
                    "orientation targets given but the effector has no orientation",
                    demo=demo.name,
                )
        else:
            o_targets = _resolve_orientation_targets(
                demo.orientations[EFFECTOR][ks], orientation_targets, eff_kind, demo.name
            )

    positions = {k: np.array(v, dtype=np.float64, copy=True) for k, v in demo.positions.items()}
    orientations = {
        k: np.array(v, dtype=np.float64, copy=True) for k, v in demo.orientations.items()
    }
    for s in range(len(ks) - 1):
        a, b = ks[s], ks[s + 1]
        lo = a if s == 0 else a + 1  # the shared key sample belongs to the earlier segment
        idx = np.arange(lo, b + 1)
        tau = (idx - a) / float(b - a)
        mapper, rot = _segment_mapper(own, target, maps[s], s, tau, degenerate_tol)
        for name, p in demo.positions.items():
            positions[name][idx] = mapper(p[idx])
        for name, o in demo.orientations.items():
            if o.ndim == 1:
                orientations[name][idx] = _rotate_yaw(o[idx], rot)
            else:
                orientations[name][idx] = _rotate_quat(o[idx], rot)
        if o_targets is not None:
            _correct_orientation(
                orientations[EFFECTOR], demo.orientations[EFFECTOR], idx, tau, a, b, rot, o_targets,
                s, str(eff_kind),
            )  # fmt: skip
    for name, o in orientations.items():
        if o.ndim == 1:
            orientations[name] = wrap_angle(o)
    return Demonstration(
        name=demo.name,
        label=demo.label,
        t=demo.t.copy(),
        positions=positions,
        contact=demo.contact.copy(),
        orientations=orientations,
        path=demo.path,
    )


def _correct_orientation(
    out: FloatArray,
    original: FloatArray,
    idx: NDArray[np.intp],
    tau: FloatArray,
    a: int,
    b: int,
    rot: FloatArray,
    targets: FloatArray,
    s: int,
    kind: str,
) -> None:
    """Blend the world-frame orientation corrections of a segment's two ends (in place)."""
    if kind == "yaw":
        ends = _rotate_yaw(original[[a, b]], rot)
        d0 = float(wrap_angle(targets[s] - ends[0]))
        d1 = float(wrap_angle(targets[s + 1] - ends[1]))
        out[idx] = out[idx] + (1.0 - tau) * d0 + tau * d1
        return
    ends = _rotate_quat(original[[a, b]], rot)
    v0 = quat_log(quat_multiply(targets[s], quat_conjugate(ends[0])))
    v1 = quat_log(quat_multiply(targets[s + 1], quat_conjugate(ends[1])))
    v = (1.0 - tau)[:, None] * v0 + tau[:, None] * v1
    q = quat_multiply(quat_exp(v), out[idx])
    out[idx] = q / np.linalg.norm(q, axis=-1, keepdims=True)
