"""The tube and the executed path as shapes for the web view (numpy only, no viser).

- :func:`ellipsoids`: the tube's covariance ellipsoids at its boundary (Mahalanobis distance
  ``boundary``, sqrt(chi2_3(0.95)) = 2.80 by default, the executor's ``inside`` test), every
  ``every``-th step, as one triangle mesh;
- :func:`mean_segments`: the tube's mean as line segments;
- :func:`distance_colours`: the colour of a point of the executed path by its Mahalanobis
  distance: green well inside, yellow at the boundary, red at twice the boundary and beyond;
- :class:`Path`: the tool's executed path, thinned (a point every ``spacing`` metres), with
  each point's distance.

A 2-D tube (LASA shapes) is drawn in the plane z = 0.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

BOUNDARY_95: Final = 2.7954834829151074
"""sqrt(chi2_3(0.95)): the tube's boundary in Mahalanobis distance (executor alpha 0.95)."""


def as_3d(points: FloatArray) -> FloatArray:
    """Points (N, 2) or (N, 3) as (N, 3) (a 2-D point gets z = 0)."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points of shape {p.shape}, expected (N, 2) or (N, 3)")
    if p.shape[1] == 2:
        return np.column_stack([p, np.zeros(len(p))])
    return p


def _cov_3d(cov: FloatArray) -> FloatArray:
    c = np.asarray(cov, dtype=float)
    if c.shape[1:] == (2, 2):
        out = np.zeros((len(c), 3, 3))
        out[:, :2, :2] = c
        out[:, 2, 2] = 1e-8
        return out
    return c


def _unit_sphere(subdivisions: int = 1) -> tuple[FloatArray, NDArray[np.int64]]:
    """An icosphere of radius 1: (vertices (V, 3), faces (F, 3))."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    f = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    vertices = [np.array(p, dtype=float) / np.linalg.norm(p) for p in v]
    faces = list(f)
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def middle(a: int, b: int, cache: dict[tuple[int, int], int] = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = vertices[a] + vertices[b]
                vertices.append(m / np.linalg.norm(m))
                cache[key] = len(vertices) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(vertices), np.array(faces, dtype=np.int64)


def ellipsoid_steps(n_steps: int, count: int = 40) -> NDArray[np.int64]:
    """About ``count`` step indices spread evenly over a tube of ``n_steps``, first and last."""
    if n_steps <= 0:
        return np.zeros(0, dtype=np.int64)
    k = max(2, min(count, n_steps))
    return np.unique(np.round(np.linspace(0, n_steps - 1, k)).astype(np.int64))


def ellipsoids(
    mean: FloatArray,
    covariance: FloatArray,
    steps: NDArray[np.int64],
    boundary: float = BOUNDARY_95,
    subdivisions: int = 1,
) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """The tube's ellipsoids ``(p - mu)^T Sigma^-1 (p - mu) = boundary^2`` at ``steps``.

    Args:
        mean: tube mean, shape (N, d) [m], d in {2, 3}.
        covariance: tube covariance, shape (N, d, d) [m^2].
        steps: the steps to draw, indices into N.
        boundary: the Mahalanobis radius drawn.
        subdivisions: icosphere refinement (1: 80 triangles per ellipsoid).

    Returns:
        One mesh of every ellipsoid: vertices (V, 3) float32 [m], faces (F, 3) uint32.
    """
    mu = as_3d(mean)
    cov = _cov_3d(covariance)
    sphere, tri = _unit_sphere(subdivisions)
    vs, fs = [], []
    for k, step in enumerate(steps):
        w, u = np.linalg.eigh(cov[int(step)])
        a = u * (boundary * np.sqrt(np.clip(w, 0.0, None)))  # columns: semi-axes
        vs.append(sphere @ a.T + mu[int(step)])
        fs.append(tri + k * len(sphere))
    if not vs:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


def mean_segments(mean: FloatArray) -> FloatArray:
    """The mean as line segments, shape (N - 1, 2, 3) [m]."""
    mu = as_3d(mean)
    return np.stack([mu[:-1], mu[1:]], axis=1)


def distance_colours(distance: FloatArray, boundary: float = BOUNDARY_95) -> NDArray[np.uint8]:
    """Colours (N, 3), sRGB, of Mahalanobis distances (N,): green, yellow at ``boundary``, red.

    From green (0, 170, 60) at 0 to yellow (240, 200, 0) at the boundary to red (220, 30, 30)
    at twice the boundary and beyond; an unknown distance (NaN) is grey.
    """
    d = np.asarray(distance, dtype=float)
    green = np.array([0.0, 170.0, 60.0])
    yellow = np.array([240.0, 200.0, 0.0])
    red = np.array([220.0, 30.0, 30.0])
    x = np.clip(np.nan_to_num(d / boundary, nan=0.0), 0.0, 2.0)[:, None]
    out = np.where(x <= 1.0, green + (yellow - green) * x, yellow + (red - yellow) * (x - 1.0))
    out[~np.isfinite(d)] = (150.0, 150.0, 150.0)
    return np.round(out).astype(np.uint8)


def dashed(segments: FloatArray, dashes: int = 80) -> FloatArray:
    """Every other stretch of a polyline's segments (N, 2, 3): about ``dashes`` dashes.

    The tube's mean is drawn dashed so that the executed path, which follows it closely,
    shows between the dashes instead of being hidden under it.
    """
    n = len(segments)
    if n == 0:
        return segments
    per = max(1, n // (2 * dashes))
    keep = (np.arange(n) // per) % 2 == 0
    return segments[keep]


def colour_bins(
    distance: FloatArray, boundary: float = BOUNDARY_95, bins: int = 8
) -> NDArray[np.int64]:
    """The colour bin (0 .. bins, ``bins`` for unknown) of each Mahalanobis distance.

    Bins split [0, 2 * boundary] evenly; a distance beyond is in the last bin.
    """
    d = np.asarray(distance, dtype=float)
    x = np.clip(np.nan_to_num(d / boundary, nan=0.0), 0.0, 2.0)
    out = np.minimum((x / 2.0 * bins).astype(np.int64), bins - 1)
    out[~np.isfinite(d)] = bins
    return out


def bin_colour(k: int, boundary: float = BOUNDARY_95, bins: int = 8) -> tuple[int, int, int]:
    """The colour of bin ``k`` of :func:`colour_bins`: that of the distance at its middle."""
    if k >= bins:
        return (150, 150, 150)
    d = (k + 0.5) / bins * 2.0 * boundary
    r, g, b = (int(c) for c in distance_colours(np.array([d]), boundary)[0])
    return (r, g, b)


class Path:
    """The tool's executed path: points at least ``spacing`` apart, each with its distance.

    Args:
        spacing: the smallest distance between kept points [m], > 0.
        max_points: the oldest points are dropped beyond this many.
    """

    def __init__(self, spacing: float = 0.003, max_points: int = 20_000) -> None:
        self.spacing = float(spacing)
        self.max_points = int(max_points)
        self.points: list[FloatArray] = []
        self.distances: list[float] = []
        self.version = 0
        """Incremented whenever a point is added or the path is cleared."""

    def add(self, point: FloatArray, distance: float) -> bool:
        """Add the tool's position (3,) [m] and its Mahalanobis distance; True when kept."""
        p = np.asarray(point, dtype=float).reshape(3)
        if self.points and float(np.linalg.norm(p - self.points[-1])) < self.spacing:
            return False
        self.points.append(p)
        self.distances.append(float(distance))
        if len(self.points) > self.max_points:
            del self.points[0], self.distances[0]
        self.version += 1
        return True

    def clear(self) -> None:
        """Forget every point."""
        self.points.clear()
        self.distances.clear()
        self.version += 1

    def binned(
        self, boundary: float = BOUNDARY_95, bins: int = 8
    ) -> list[tuple[tuple[int, int, int], FloatArray]]:
        """The segments grouped by colour: (colour, segments (M, 2, 3)) per non-empty bin.

        One colour per group lets the page draw each group in exactly its colour (a browser
        shades per-vertex colours of lines differently from a line's single colour).
        """
        if len(self.points) < 2:
            return []
        p = np.array(self.points)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        k = colour_bins(np.array(self.distances[1:]), boundary, bins)
        return [
            (bin_colour(b, boundary, bins), seg[k == b]) for b in range(bins + 1) if np.any(k == b)
        ]

    def segments(self, boundary: float = BOUNDARY_95) -> tuple[FloatArray, NDArray[np.uint8]]:
        """Segments (M, 2, 3) [m] between consecutive points and their colours (M, 2, 3).

        Each segment takes the colour of its end point's distance (:func:`distance_colours`).
        """
        if len(self.points) < 2:
            return np.zeros((0, 2, 3)), np.zeros((0, 2, 3), np.uint8)
        p = np.array(self.points)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        c = distance_colours(np.array(self.distances[1:]), boundary)
        return seg, np.stack([c, c], axis=1)
