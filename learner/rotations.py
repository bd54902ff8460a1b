"""Rotation maths of the learner: angles, unit quaternions and the rotation of a segment.

Conventions: yaw in radians, wrapped to (-pi, pi]; quaternions (w, x, y, z), unit, Hamilton
product; a relative rotation is represented by its rotation vector (axis * angle [rad], shape
(3,)). :func:`segment_rotation` is the rotation NORMALIZESCALEROTATE
(:mod:`learner.normalize`) turns a segment by; the reasons for its yaw-then-tilt form are in
``docs/learner.md`` (Normalisation).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from learner.demonstration import FloatArray
from learner.errors import NormalizationError

__all__ = [
    "HEADING_TOL",
    "quat_conjugate",
    "quat_exp",
    "quat_from_matrix",
    "quat_log",
    "quat_mean",
    "quat_multiply",
    "rotation_between",
    "segment_rotation",
    "wrap_angle",
]


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to (-pi, pi].

    Args:
        a: angles, any shape.

    Returns:
        The wrapped angles, same shape.
    """
    x = np.asarray(a, dtype=np.float64)
    out = np.pi - np.mod(np.pi - x, 2.0 * np.pi)
    return np.asarray(out, dtype=np.float64)


def quat_multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p q`` of quaternions (w, x, y, z), broadcast over leading axes.

    Args:
        p: shape (..., 4).
        q: shape (..., 4).

    Returns:
        The product, shape (..., 4).
    """
    a = np.asarray(p, dtype=np.float64)
    b = np.asarray(q, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate (the inverse of a unit quaternion), shape (..., 4)."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 1:] *= -1.0
    return out


def quat_log(q: ArrayLike) -> FloatArray:
    """Rotation vector (axis * angle [rad], angle in [0, pi]) of unit quaternions.

    Args:
        q: unit quaternions (w, x, y, z), shape (..., 4); q and -q give the same result.

    Returns:
        Rotation vectors, shape (..., 3).
    """
    a = np.asarray(q, dtype=np.float64)
    a = np.where(a[..., :1] < 0.0, -a, a)  # the short way round
    v = a[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, a[..., 0])
    # angle / s -> 2 / w as s -> 0 (w -> 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return np.asarray(v * k[..., None], dtype=np.float64)


def quat_exp(v: ArrayLike) -> FloatArray:
    """Unit quaternion (w, x, y, z) of rotation vectors (axis * angle [rad]).

    Args:
        v: rotation vectors, shape (..., 3).

    Returns:
        Unit quaternions with w >= 0 for angles <= pi, shape (..., 4).
    """
    r = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(r, axis=-1)
    half = 0.5 * angle
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half)[..., None], r * k[..., None]], axis=-1)


def quat_from_matrix(r: ArrayLike) -> FloatArray:
    """Unit quaternion (w, x, y, z), w >= 0, of a 3x3 rotation matrix.

    Args:
        r: rotation matrix, shape (3, 3).

    Returns:
        Shape (4,).
    """
    m = np.asarray(r, dtype=np.float64)
    # Shepperd's method: pick the largest of the four diagonal combinations for stability.
    tr = float(np.trace(m))
    cand = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(cand))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s])  # fmt: skip
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s,
                      (m[0, 2] + m[2, 0]) / s])  # fmt: skip
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s,
                      (m[1, 2] + m[2, 1]) / s])  # fmt: skip
    else:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s,
                      (m[1, 2] + m[2, 1]) / s, 0.25 * s])  # fmt: skip
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def quat_mean(q: ArrayLike) -> FloatArray:
    """Average rotation of unit quaternions (Markley et al. 2007, chordal L2 mean).

    The eigenvector of the largest eigenvalue of ``sum q q^T``; insensitive to the sign of
    each quaternion.

    Args:
        q: unit quaternions (w, x, y, z), shape (n, 4), n >= 1.

    Returns:
        The mean, unit, w >= 0, shape (4,).
    """
    a = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    _, vecs = np.linalg.eigh(a.T @ a)
    m = vecs[:, -1]
    m = m / np.linalg.norm(m)
    return np.asarray(m if m[0] >= 0.0 else -m, dtype=np.float64)


def _unit_directions(u: ArrayLike, v: ArrayLike, caller: str) -> tuple[FloatArray, FloatArray]:
    """``u / |u|`` and ``v / |v|`` after checking their shapes, for ``caller``'s messages."""
    a = np.asarray(u, dtype=np.float64)
    b = np.asarray(v, dtype=np.float64)
    if a.shape != b.shape or a.shape not in ((2,), (3,)):
        raise NormalizationError(
            f"{caller} needs two directions of shape (2,) or (3,), got {a.shape} and {b.shape}"
        )
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if not (np.isfinite(na) and np.isfinite(nb)) or na == 0.0 or nb == 0.0:
        raise NormalizationError(
            f"{caller} needs finite non-zero directions, got {a.tolist()} and {b.tolist()}"
        )
    return a / na, b / nb


def rotation_between(u: ArrayLike, v: ArrayLike) -> FloatArray:
    """The rotation taking direction ``u`` onto direction ``v`` (2D, or minimal in 3D).

    This is the 3D normalisation's tilt and its fallback when a heading is undefined; a
    segment as a whole is turned by :func:`segment_rotation`.

    Args:
        u: source direction, shape (2,) or (3,), non-zero.
        v: target direction, same shape, non-zero.

    Returns:
        Rotation matrix R, shape (d, d), with ``R u / |u| = v / |v|``. In 3D it turns about
        ``u x v`` (identity when parallel; when opposite, a half turn about the axis
        perpendicular to ``u`` closest to the vertical).

    Raises:
        NormalizationError: wrong shapes or a zero direction.
    """
    a, b = _unit_directions(u, v, "rotation_between")
    if a.shape == (2,):
        th = float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))
        c, s = np.cos(th), np.sin(th)
        return np.array([[c, -s], [s, c]])
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(a @ b)
    if s < 1e-12:
        if c > 0.0:
            return np.eye(3)
        # half turn about the axis perpendicular to u that is closest to the vertical
        axis = np.array([0.0, 0.0, 1.0]) - a[2] * a
        if np.linalg.norm(axis) < 1e-9:
            axis = np.array([1.0, 0.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.asarray(2.0 * np.outer(axis, axis) - np.eye(3), dtype=np.float64)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + s * kx + (1.0 - c) * (kx @ kx), dtype=np.float64)


HEADING_TOL = 0.1
"""Horizontal fraction ``|u_xy| / |u|`` of a 3D direction below which it has no heading.

Below it (a direction within 5.7 degrees of the vertical) :func:`segment_rotation` does not yaw;
from twice it (11.5 degrees) on it yaws by the full heading difference; in between the yaw is
scaled linearly, so the rotation is continuous in the data.
"""


def segment_rotation(u: ArrayLike, v: ArrayLike, heading_tol: float = HEADING_TOL) -> FloatArray:
    """The rotation of a segment whose end-point displacement ``u`` must become ``v``.

    2D: the rotation by the angle from ``u`` to ``v`` (:func:`rotation_between`). 3D:
    ``R = R_tilt @ R_yaw``, where ``R_yaw`` turns about the world vertical (z) by the angle
    from the horizontal projection of ``u`` to that of ``v``, and ``R_tilt`` is the minimal
    rotation from ``R_yaw u`` onto ``v``: both then have the same heading, so it turns about
    the horizontal axis perpendicular to that heading, by the difference of their elevations.
    Up stays up apart from that elevation change, so a lifted stroke stays lifted in any
    heading. A heading needs a horizontal part: with ``f = min(|u_xy| / |u|, |v_xy| / |v|)``
    the yaw angle is scaled by ``clip(f / heading_tol - 1, 0, 1)``, so a near-vertical segment
    (a straight lift, whose heading is noise) gets ``R_yaw = I``, i.e. the minimal rotation,
    which is near the identity for two near-vertical directions.

    Args:
        u: source displacement, shape (2,) or (3,), non-zero [data units].
        v: target displacement, same shape, non-zero [data units].
        heading_tol: horizontal fraction below which a 3D direction has no heading, in
            (0, 0.5] (see :data:`HEADING_TOL`).

    Returns:
        Rotation matrix R, shape (d, d), with ``R u / |u| = v / |v|``.

    Raises:
        NormalizationError: wrong shapes, a zero direction, or ``heading_tol`` out of range.
    """
    a, b = _unit_directions(u, v, "segment_rotation")
    if not 0.0 < heading_tol <= 0.5:
        raise NormalizationError(f"heading_tol must be in (0, 0.5], got {heading_tol}")
    if a.shape == (2,):
        return rotation_between(u, v)
    f = min(float(np.hypot(a[0], a[1])), float(np.hypot(b[0], b[1])))
    weight = min(max(f / heading_tol - 1.0, 0.0), 1.0)
    if weight == 0.0:
        return rotation_between(a, b)
    yaw = weight * float(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))
    c, s = np.cos(yaw), np.sin(yaw)
    r_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(rotation_between(r_yaw @ a, b) @ r_yaw, dtype=np.float64)
