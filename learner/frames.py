"""Segment frames: the frame in which one segment of a motion is expressed and normalised.

Algorithm 2 relates the effector to objects only at key times (first sample, contact changes,
last sample). A segment between two keys may be *about* something that no key shows: a loop
about the bin has no key on the loop, so nothing relates the loop to the bin. A
:class:`SegmentFrame` says in which frame a segment is carried into a new scene:

* ``keys`` -- the paper's normalisation (:mod:`learner.normalize`): the similarity transform
  that takes the segment's end points onto their key targets;
* ``world`` -- the segment stays where it was demonstrated (the world frame);
* ``start`` -- the segment moves with its start and keeps its size: its origin is the
  segment's first sample and its first axis points towards the segment's end (the paper's
  normalisation without the scaling; with a free end the two are the same);
* ``object`` -- the segment moves with an object ``o``: its origin is the object's position
  at the segment's start and its first axis points from the object towards the segment's start
  (in 3D the heading of that direction about the vertical; up stays up). The segment keeps its
  shape, size and turning sense about the object; only where it starts (the bearing) turns
  with the scene.

:func:`frame_map` is the rigid map of a segment from its demonstration into a new scene in
such a frame. The map alone does not put the segment's ends on their targets (an object frame
keeps the distance from the object, a world frame keeps everything), so
:func:`learner.normalize.normalize_demo` adds the remaining offsets at both ends, blended
linearly along the segment, which keeps the path continuous at every key. A free end key
(no motion variable) takes the place the map gives it.

Which frame each segment gets is chosen from the demonstrations by
:mod:`learner.frame_choice`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike

from learner.demonstration import FloatArray
from learner.errors import NormalizationError
from learner.rotations import rotation_between, segment_rotation

__all__ = [
    "FRAME_KINDS",
    "KEYS_FRAME",
    "FrameKind",
    "RigidMap",
    "SegmentFrame",
    "frame_map",
    "frame_objects",
]

FrameKind = Literal["keys", "world", "start", "object"]

FRAME_KINDS: tuple[str, ...] = ("keys", "world", "start", "object")
"""The kinds of segment frame, the paper's ``keys`` first."""

_OBJECT_RE = re.compile(r"object\((?P<name>[^()]+)\)")


@dataclass(frozen=True)
class SegmentFrame:
    """The frame one segment is normalised in.

    Attributes:
        kind: ``"keys"``, ``"world"``, ``"start"`` or ``"object"`` (module docstring).
        object: the object of an ``"object"`` frame, else None.
    """

    kind: FrameKind
    object: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in FRAME_KINDS:
            raise NormalizationError(
                f"unknown segment frame kind {self.kind!r}; one of {list(FRAME_KINDS)}"
            )
        if (self.kind == "object") != (self.object is not None):
            raise NormalizationError(
                f"a segment frame has an object exactly when its kind is 'object', got kind "
                f"{self.kind!r} and object {self.object!r}"
            )
        if self.object is not None and (not isinstance(self.object, str) or not self.object):
            raise NormalizationError(f"the object of a frame must be a name, got {self.object!r}")

    @property
    def is_keys(self) -> bool:
        """Whether this is the paper's key-target normalisation."""
        return self.kind == "keys"

    def describe(self) -> str:
        """``keys``, ``world``, ``start`` or ``object(<name>)``."""
        return f"object({self.object})" if self.kind == "object" else self.kind

    def to_obj(self) -> dict[str, Any]:
        """JSON object ``{"kind": ..., "object": name or null}``."""
        return {"kind": self.kind, "object": self.object}

    @classmethod
    def from_obj(cls, obj: Mapping[str, Any] | str) -> SegmentFrame:
        """Parse :meth:`to_obj`'s object or :meth:`describe`'s text.

        Raises:
            NormalizationError: not a frame.
        """
        if isinstance(obj, str):
            m = _OBJECT_RE.fullmatch(obj)
            if m is not None:
                return cls("object", m.group("name"))
            return cls(cast(FrameKind, obj))
        if not isinstance(obj, Mapping) or "kind" not in obj:
            raise NormalizationError(f"a segment frame must be an object with 'kind', got {obj!r}")
        return cls(cast(FrameKind, obj["kind"]), obj.get("object"))


KEYS_FRAME = SegmentFrame("keys")
"""The paper's normalisation."""


def frame_objects(frames: Sequence[SegmentFrame | None] | None) -> list[str]:
    """Sorted names of the objects the frames refer to."""
    if not frames:
        return []
    return sorted({f.object for f in frames if f is not None and f.object is not None})


@dataclass(frozen=True)
class RigidMap:
    """``y = target_origin + rotation @ (x - source_origin)``.

    Attributes:
        rotation: rotation matrix, shape (d, d).
        source_origin: shape (d,) [data units].
        target_origin: shape (d,) [data units].
    """

    rotation: FloatArray
    source_origin: FloatArray
    target_origin: FloatArray

    def apply(self, x: ArrayLike) -> FloatArray:
        """Map points, shape (n, d) or (d,), to the same shape."""
        p = np.asarray(x, dtype=np.float64)
        return np.asarray(
            (p - self.source_origin) @ self.rotation.T + self.target_origin, dtype=np.float64
        )


def _bearing_rotation(u: FloatArray, v: FloatArray, tol: float) -> FloatArray:
    """Rotation turning the bearing of ``u`` onto that of ``v`` (3D: about the vertical)."""
    d = u.shape[0]
    if d == 2:
        if np.linalg.norm(u) < tol or np.linalg.norm(v) < tol:
            return np.eye(2)
        return np.asarray(rotation_between(u, v), dtype=np.float64)
    uh, vh = u[:2], v[:2]
    if np.linalg.norm(uh) < tol or np.linalg.norm(vh) < tol:
        return np.eye(3)
    r2 = np.asarray(rotation_between(uh, vh), dtype=np.float64)
    out = np.eye(3)
    out[:2, :2] = r2
    return out


def frame_map(
    frame: SegmentFrame,
    own_start: ArrayLike,
    target_start: ArrayLike,
    *,
    own_end: ArrayLike | None = None,
    target_end: ArrayLike | None = None,
    own_origin: ArrayLike | None = None,
    new_origin: ArrayLike | None = None,
    tol: float = 1e-9,
) -> RigidMap:
    """The rigid map of a segment from its demonstration into a new scene in ``frame``.

    Args:
        frame: a ``world``, ``start`` or ``object`` frame.
        own_start: the segment's first effector sample in the demonstration, shape (d,).
        target_start: its target in the new scene, shape (d,).
        own_end: a ``start`` frame's last effector sample in the demonstration, shape (d,).
        target_end: its target in the new scene, shape (d,) (None: a free end, no turn).
        own_origin: an object frame's object in the demonstration at the segment's start,
            shape (d,).
        new_origin: the same object in the new scene, shape (d,).
        tol: directions shorter than this [data units] have no bearing (no rotation).

    Returns:
        The map: identity (``world``); ``own_start`` onto ``target_start`` turned so that
        the direction to ``own_end`` becomes the direction to ``target_end`` (``start``; the
        rotation of :func:`learner.rotations.segment_rotation`, none when either chord is
        shorter than ``tol``); or the map taking ``own_origin`` onto ``new_origin``
        and turning the bearing of ``own_start`` about it onto that of ``target_start``
        (``object``).

    Raises:
        NormalizationError: a ``keys`` frame (it is not rigid), or an object frame without
            its origins.
    """
    p0 = np.asarray(own_start, dtype=np.float64)
    q0 = np.asarray(target_start, dtype=np.float64)
    d = p0.shape[0]
    if frame.kind == "world":
        return RigidMap(np.eye(d), np.zeros(d), np.zeros(d))
    if frame.kind == "start":
        rot = np.eye(d)
        if own_end is not None and target_end is not None:
            u = np.asarray(own_end, dtype=np.float64) - p0
            v = np.asarray(target_end, dtype=np.float64) - q0
            if np.linalg.norm(u) >= tol and np.linalg.norm(v) >= tol:
                rot = np.asarray(segment_rotation(u, v), dtype=np.float64)
        return RigidMap(rot, p0, q0)
    if frame.kind == "object":
        if own_origin is None or new_origin is None:
            raise NormalizationError(
                f"the {frame.describe()} frame needs the object's position in the "
                "demonstration and in the new scene"
            )
        o_d = np.asarray(own_origin, dtype=np.float64)
        o_n = np.asarray(new_origin, dtype=np.float64)
        return RigidMap(_bearing_rotation(p0 - o_d, q0 - o_n, tol), o_d, o_n)
    raise NormalizationError("the keys frame is the similarity of the key targets, not rigid")
