"""Support polygons on flat ground and the static-stability margin of the centre of mass.

A robot standing on flat ground (z = 0) is statically stable when the ground projection of its
centre of mass lies inside the convex hull of its contact points. The margin is the distance
from that projection to the nearest edge of the hull: positive inside, negative outside.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from robot_models.errors import RobotModelError
from robot_models.kinematics import Kinematics
from robot_models.robot import FloatArray


def convex_hull(points: ArrayLike) -> FloatArray:
    """Convex hull of planar points (Andrew's monotone chain).

    Args:
        points: points [m], shape (n, 2) (or (n, 3): z is dropped), n >= 3.

    Returns:
        Hull vertices in counter-clockwise order, no repeated first vertex, shape (m, 2);
        collinear points on an edge are dropped.

    Raises:
        RobotModelError: for fewer than 3 points or a degenerate (collinear) set.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] < 3:
        raise RobotModelError(f"support points have shape {pts.shape}, expected (n >= 3, 2 or 3)")
    pts = pts[:, :2]
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    sorted_pts = [tuple(p) for p in pts[order]]

    def cross(o: tuple[float, ...], a: tuple[float, ...], b: tuple[float, ...]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, ...]] = []
    for p in sorted_pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, ...]] = []
    for p in reversed(sorted_pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    if len(hull) < 3:
        raise RobotModelError(f"support points are collinear: {pts.tolist()}")
    return np.array(hull)


def polygon_margin(point: ArrayLike, polygon: ArrayLike) -> float:
    """Signed distance from a point to the boundary of a convex polygon.

    Args:
        point: the point [m], shape (2,) (or (3,): z is dropped).
        polygon: convex polygon vertices in counter-clockwise order [m], shape (m, 2).

    Returns:
        Distance to the nearest edge line [m]: positive inside, negative outside (for a point
        outside, the most violated edge's signed distance).
    """
    p = np.asarray(point, dtype=np.float64)[:2]
    poly = np.asarray(polygon, dtype=np.float64)
    edges = np.roll(poly, -1, axis=0) - poly
    lengths = np.linalg.norm(edges, axis=1)
    rel = p - poly
    # left of a counter-clockwise edge is inside: cross(edge, rel) / |edge|
    dist = (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / lengths
    return float(np.min(dist))


def contact_points(kin: Kinematics, frames: Sequence[str]) -> FloatArray:
    """Ground contact points of wheels whose centres are ``frames``, world frame [m], (n, 3).

    The contact point of an upright wheel is straight below its centre, on z = 0.
    """
    pts = np.array([kin.position(f) for f in frames])
    pts[:, 2] = 0.0
    return pts


def com_margin(kin: Kinematics, frames: Sequence[str]) -> float:
    """Margin of the centre of mass inside the support polygon of ``frames`` [m].

    Uses the configuration of the last ``kin.update``.

    Args:
        kin: kinematics of the robot, updated.
        frames: the stance frames (wheel centres), at least 3.

    Returns:
        Signed distance of the CoM's ground projection to the nearest polygon edge [m].
    """
    hull = convex_hull(contact_points(kin, frames))
    return polygon_margin(kin.com(), hull)
