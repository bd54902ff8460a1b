"""Multi-dimensional dynamic time warping (Section IV.B of the paper), compiled with numba.

Two sequences ``R`` (``a``, shape (m, d)) and ``S`` (``b``, shape (n, d)) are matched by the
minimal cumulative cost (1-based, as in the paper)::

    c_ij = |R_i - S_j|                                   Euclidean norm of the difference
    C_ij = c_ij + min(C_{i-1,j-1}, C_{i-1,j}, C_{i,j-1}),  C_11 = c_11,  C = inf outside

``C_mn`` is the minimal total cost and the path that attains it, ``w`` (p x 2 index pairs from
(1, 1) to (m, n)), is the best matching. This module uses 0-based indices: the path runs from
(0, 0) to (m - 1, n - 1) and every step is one of (1, 1), (1, 0), (0, 1).

Tie-breaking (deterministic): when several predecessors of a cell have the same cumulative
cost, the path prefers the diagonal (i - 1, j - 1), then (i - 1, j) (a step in ``a`` only),
then (i, j - 1) (a step in ``b`` only). The choice is recorded when the cell is filled, so the
backtrack reads one byte per cell and never compares floats again.

Cost: O(m n) time. ``dtw`` keeps one byte per cell for the backtrack (O(m n) memory: 1 MB for
two 1000-sample sequences) plus two rows of costs; ``dtw_cost`` keeps only two rows of
min(m, n) + 1 floats.

The kernels are compiled by numba on first use and cached on disk (``cache=True``), so a
second process loads machine code instead of compiling; :func:`warm_up` triggers that once,
cheaply, e.g. when a service starts.

Optional Sakoe-Chiba band (``window``): only cells with ``|i - j| <= max(window, |m - n|)``
are allowed. Widening the band to ``|m - n|`` keeps the corner (m - 1, n - 1) reachable for
sequences of different lengths, so every window gives a path; ``window=None`` is unbounded.

The mean of two matched sequences, ``0.5 (R(w_i1) + S(w_i2))`` (Section IV.B), is
:func:`dtw_mean`; the running mean of Algorithm 3, lines 4-7, is :func:`dtw_weighted_mean`
with ``weight_mean = d - 1`` for the d-th sequence.

Why the tie-breaking and the widened band: ``docs/learner.md`` (Dynamic time warping).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from learner.demonstration import FloatArray
from learner.errors import LearnerError

__all__ = [
    "DTWError",
    "Metric",
    "WarpingPath",
    "dtw",
    "dtw_cost",
    "dtw_mean",
    "dtw_weighted_mean",
    "warm_up",
]


Metric = Literal["euclidean", "sqeuclidean"]
"""Local cost: ``"euclidean"`` is the paper's ``|R_i - S_j|``; ``"sqeuclidean"`` is
``|R_i - S_j|^2`` (the local cost of dtaidistance and tslearn, whose reported distance is the
square root of this module's ``C_mn``)."""

_METRICS: tuple[str, ...] = ("euclidean", "sqeuclidean")

_DIAG = 0
_UP = 1  # predecessor (i - 1, j): a step in ``a`` only
_LEFT = 2  # predecessor (i, j - 1): a step in ``b`` only


class DTWError(LearnerError):
    """Invalid input to dynamic time warping.

    Attributes:
        argument: name of the offending argument (``"a"``, ``"b"``, ``"path"``, ...), or
            None.
        shape: shape of the offending array, or None when the fault is not about an array.
    """

    def __init__(
        self, message: str, *, argument: str | None = None, shape: tuple[int, ...] | None = None
    ) -> None:
        self.argument = argument
        self.shape = shape
        super().__init__(message)


@dataclass(frozen=True)
class WarpingPath:
    """The optimal matching of two sequences.

    Attributes:
        path: 0-based index pairs (i into ``a``, j into ``b``), shape (p, 2), dtype intp,
            max(m, n) <= p <= m + n - 1; starts at (0, 0), ends at (m - 1, n - 1), every step
            is (1, 1), (1, 0) or (0, 1).
        cost: the minimal total cost ``C_mn`` [units of the inputs; squared units for the
            ``"sqeuclidean"`` metric].
    """

    path: NDArray[np.intp]
    cost: float

    def __len__(self) -> int:
        """Number of matched pairs p."""
        return int(self.path.shape[0])


# --------------------------------------------------------------------------- numba kernels


@njit(cache=True, nogil=True)
def _radius(m: int, n: int, window: int) -> int:
    """Half-width of the band in cells; a negative ``window`` means unbounded."""
    if window < 0:
        return max(m, n)
    return max(window, abs(m - n))


@njit(cache=True, nogil=True)
def _cost_path_kernel(
    a: FloatArray, b: FloatArray, window: int, squared: bool
) -> tuple[float, NDArray[np.intp]]:
    """Fill the cumulative cost row by row, record the chosen step per cell, backtrack.

    Args:
        a: first sequence, shape (m, d), C-contiguous float64, finite.
        b: second sequence, shape (n, d), C-contiguous float64, finite.
        window: band half-width in cells, or -1 for no band.
        squared: use the squared Euclidean local cost.

    Returns:
        ``C_mn`` and the path, shape (p, 2).
    """
    m, d = a.shape
    n = b.shape[0]
    r = _radius(m, n, window)
    inf = np.inf
    # Row buffers hold C for columns -1 .. n - 1 at indices 0 .. n.
    prev = np.full(n + 1, inf)
    cur = np.full(n + 1, inf)
    prev[0] = 0.0  # the virtual C_{-1,-1} = 0 makes C_{0,0} = c_{0,0} without a branch
    steps = np.empty((m, n), dtype=np.uint8)
    for i in range(m):
        lo = max(0, i - r)
        hi = min(n - 1, i + r)
        # Column lo - 1 is outside the band, but the buffer may still hold row i - 2's value
        # there; the next row reads it as its diagonal. Columns right of hi were never
        # written (the band only moves right), so they still hold the initial inf.
        cur[lo] = inf
        ai = a[i]
        left = inf
        for j in range(lo, hi + 1):
            bj = b[j]
            s = 0.0
            for k in range(d):
                t = ai[k] - bj[k]
                s += t * t
            c = s if squared else np.sqrt(s)
            diag = prev[j]
            up = prev[j + 1]
            # Branch-free selection (docs/learner.md): the diagonal wins ties against both,
            # (i - 1, j) wins ties against (i, j - 1).
            take_up = up < diag
            best = up if take_up else diag
            step = _UP if take_up else _DIAG
            take_left = left < best
            best = left if take_left else best
            step = _LEFT if take_left else step
            left = c + best
            cur[j + 1] = left
            steps[i, j] = step
        prev, cur = cur, prev
    cost = float(prev[n])

    p_max = m + n - 1
    path = np.empty((p_max, 2), dtype=np.intp)
    i = m - 1
    j = n - 1
    k = p_max - 1
    path[k, 0] = i
    path[k, 1] = j
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            step = steps[i, j]
            if step == _DIAG:
                i -= 1
                j -= 1
            elif step == _UP:
                i -= 1
            else:
                j -= 1
        k -= 1
        path[k, 0] = i
        path[k, 1] = j
    return cost, path[k:].copy()


@njit(cache=True, nogil=True)
def _cost_kernel(a: FloatArray, b: FloatArray, window: int, squared: bool) -> float:
    """``C_mn`` only, with two rows of n + 1 floats (same arguments as the path kernel)."""
    m, d = a.shape
    n = b.shape[0]
    r = _radius(m, n, window)
    inf = np.inf
    prev = np.full(n + 1, inf)
    cur = np.full(n + 1, inf)
    prev[0] = 0.0
    for i in range(m):
        lo = max(0, i - r)
        hi = min(n - 1, i + r)
        cur[lo] = inf  # see the path kernel
        ai = a[i]
        left = inf
        for j in range(lo, hi + 1):
            bj = b[j]
            s = 0.0
            for k in range(d):
                t = ai[k] - bj[k]
                s += t * t
            c = s if squared else np.sqrt(s)
            best = min(prev[j], prev[j + 1], left)
            left = c + best
            cur[j + 1] = left
        prev, cur = cur, prev
    return float(prev[n])


# --------------------------------------------------------------------------- validation


def _as_sequence(x: ArrayLike, name: str) -> FloatArray:
    """Return ``x`` as a finite C-contiguous float64 array of shape (length, d)."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DTWError(f"{name} is not a numeric array: {exc}", argument=name) from exc
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise DTWError(
            f"{name} has shape {arr.shape}, expected (length, d) or (length,)",
            argument=name,
            shape=tuple(arr.shape),
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise DTWError(
            f"{name} has shape {arr.shape}: a sequence needs at least one sample and one "
            "coordinate",
            argument=name,
            shape=tuple(arr.shape),
        )
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DTWError(
            f"{name} (shape {arr.shape}) holds a non-finite value {arr[tuple(bad)]} at "
            f"sample {bad[0]}, coordinate {bad[1]}",
            argument=name,
            shape=tuple(arr.shape),
        )
    return np.ascontiguousarray(arr)


def _pair(
    a: ArrayLike, b: ArrayLike, names: tuple[str, str] = ("a", "b")
) -> tuple[FloatArray, FloatArray]:
    """Validate two sequences of the same dimension d."""
    x = _as_sequence(a, names[0])
    y = _as_sequence(b, names[1])
    if x.shape[1] != y.shape[1]:
        raise DTWError(
            f"{names[0]} has shape {x.shape} and {names[1]} has shape {y.shape}: "
            "their dimensions d differ",
            argument=names[1],
            shape=tuple(y.shape),
        )
    return x, y


def _window_arg(window: int | np.integer[Any] | None) -> int:
    """Map ``window`` to the kernels' convention (-1 = no band)."""
    if window is None:
        return -1
    if isinstance(window, bool) or not isinstance(window, int | np.integer):
        raise DTWError(f"window must be an int >= 0 or None, got {window!r}", argument="window")
    if window < 0:
        raise DTWError(f"window must be >= 0, got {window}", argument="window")
    return int(window)


def _metric_arg(metric: str) -> bool:
    """Return True for the squared Euclidean local cost."""
    if metric not in _METRICS:
        raise DTWError(f"unknown metric {metric!r}; choose one of {_METRICS}", argument="metric")
    return metric == "sqeuclidean"


def _check_cost(cost: float, x: FloatArray, y: FloatArray) -> float:
    if not np.isfinite(cost):
        raise DTWError(
            f"the DTW cost of a {x.shape} and a {y.shape} sequence overflows float64 "
            f"(cost = {cost}); rescale the inputs",
            argument="a",
            shape=tuple(x.shape),
        )
    return float(cost)


def _path_arg(
    path: WarpingPath | ArrayLike, m: int, n: int, names: tuple[str, str]
) -> NDArray[np.intp]:
    """Validate a warping path against sequences of lengths m and n."""
    raw = path.path if isinstance(path, WarpingPath) else path
    arr = np.asarray(raw)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise DTWError(
            f"path has shape {arr.shape}, expected (p, 2) with p >= 1",
            argument="path",
            shape=tuple(arr.shape),
        )
    if not np.issubdtype(arr.dtype, np.integer):
        raise DTWError(
            f"path has dtype {arr.dtype}, expected integer indices",
            argument="path",
            shape=tuple(arr.shape),
        )
    for col, (name, length) in enumerate(zip(names, (m, n), strict=True)):
        idx = arr[:, col]
        if idx.min() < 0 or idx.max() >= length:
            raise DTWError(
                f"path column {col} holds indices in [{idx.min()}, {idx.max()}] but {name} has "
                f"{length} samples",
                argument="path",
                shape=tuple(arr.shape),
            )
    return arr.astype(np.intp, copy=False)


# --------------------------------------------------------------------------- public API


def dtw(
    a: ArrayLike,
    b: ArrayLike,
    *,
    window: int | np.integer[Any] | None = None,
    metric: Metric = "euclidean",
) -> WarpingPath:
    """Optimal warping path and minimal total cost of two sequences.

    Args:
        a: first sequence R, shape (m, d) or (m,) (treated as (m, 1)).
        b: second sequence S, shape (n, d) or (n,).
        window: Sakoe-Chiba band half-width [samples], widened to |m - n|; None for no band.
        metric: local cost, ``"euclidean"`` (the paper) or ``"sqeuclidean"``.

    Returns:
        The path, shape (p, 2), from (0, 0) to (m - 1, n - 1), and ``C_mn``.

    Raises:
        DTWError: wrong number of dimensions, empty input, different d, non-finite values,
            an invalid window or metric, or a cost that overflows float64.
    """
    x, y = _pair(a, b)
    w = _window_arg(window)
    squared = _metric_arg(metric)
    cost, path = _cost_path_kernel(x, y, w, squared)
    return WarpingPath(path=path, cost=_check_cost(cost, x, y))


def dtw_cost(
    a: ArrayLike,
    b: ArrayLike,
    *,
    window: int | np.integer[Any] | None = None,
    metric: Metric = "euclidean",
) -> float:
    """Minimal total cost ``C_mn`` only, with O(min(m, n)) memory.

    Equal to ``dtw(a, b, window=window, metric=metric).cost`` bit for bit (the recurrence is
    symmetric, so the shorter sequence runs along the two row buffers).

    Args:
        a: first sequence, shape (m, d) or (m,).
        b: second sequence, shape (n, d) or (n,).
        window: Sakoe-Chiba band half-width [samples], widened to |m - n|; None for no band.
        metric: local cost, ``"euclidean"`` or ``"sqeuclidean"``.

    Returns:
        ``C_mn`` [units of the inputs; squared units for ``"sqeuclidean"``].

    Raises:
        DTWError: as :func:`dtw`.
    """
    x, y = _pair(a, b)
    w = _window_arg(window)
    squared = _metric_arg(metric)
    if y.shape[0] > x.shape[0]:
        x, y = y, x
    return _check_cost(_cost_kernel(x, y, w, squared), x, y)


def dtw_mean(a: ArrayLike, b: ArrayLike, path: WarpingPath | ArrayLike) -> FloatArray:
    """Mean of two sequences matched by a warping path: ``0.5 * (a[w0] + b[w1])``.

    Args:
        a: first sequence, shape (m, d) or (m,).
        b: second sequence, shape (n, d) or (n,).
        path: a :class:`WarpingPath` or index pairs, shape (p, 2), into ``a`` and ``b``.

    Returns:
        The mean sequence, shape (p, d).

    Raises:
        DTWError: invalid sequences, or a path of the wrong shape, dtype or out of range.
    """
    x, y = _pair(a, b)
    w = _path_arg(path, x.shape[0], y.shape[0], ("a", "b"))
    return np.asarray(0.5 * (x[w[:, 0]] + y[w[:, 1]]), dtype=np.float64)


def dtw_weighted_mean(
    mean: ArrayLike, weight_mean: float, s: ArrayLike, path: WarpingPath | ArrayLike
) -> FloatArray:
    """Running mean update of Algorithm 3, line 7, generalised to any weight.

    ``(weight_mean * mean[w0] + s[w1]) / (weight_mean + 1)``; with ``weight_mean = d - 1``
    this is the paper's ``s_eff <- (1/d) [(d - 1) s_eff(w0) + S''(d).s_eff(w1)]``.

    Args:
        mean: the current mean sequence, shape (m, d) or (m,).
        weight_mean: how many sequences ``mean`` already averages (>= 0, finite).
        s: the sequence to add, shape (n, d) or (n,).
        path: a :class:`WarpingPath` or index pairs, shape (p, 2), into ``mean`` and ``s``.

    Returns:
        The updated mean, shape (p, d).

    Raises:
        DTWError: invalid sequences or path, or a negative or non-finite weight.
    """
    x, y = _pair(mean, s, names=("mean", "s"))
    try:
        wm = float(weight_mean)
    except (TypeError, ValueError) as exc:
        raise DTWError(
            f"weight_mean must be a number, got {weight_mean!r}", argument="weight_mean"
        ) from exc
    if not np.isfinite(wm) or wm < 0.0:
        raise DTWError(
            f"weight_mean must be finite and >= 0, got {weight_mean!r}", argument="weight_mean"
        )
    w = _path_arg(path, x.shape[0], y.shape[0], ("mean", "s"))
    return np.asarray((wm * x[w[:, 0]] + y[w[:, 1]]) / (wm + 1.0), dtype=np.float64)


def warm_up() -> float:
    """Compile (or load from numba's on-disk cache) every kernel on tiny inputs.

    Cheap to call more than once; a service calls it at start-up so that its first real
    alignment is not charged with compilation.

    Returns:
        Wall time of the call [s].
    """
    t0 = time.perf_counter()
    x = np.zeros((2, 1))
    y = np.ones((3, 1))
    for squared in (False, True):
        _cost_path_kernel(x, y, -1, squared)
        _cost_kernel(x, y, -1, squared)
    return time.perf_counter() - t0
