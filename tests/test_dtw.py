"""Tests of learner.dtw: the paper's DTW recurrence, its path, the means of Algorithm 3."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Iterable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import ArrayLike

from learner.dtw import (
    DTWError,
    Metric,
    WarpingPath,
    dtw,
    dtw_cost,
    dtw_mean,
    dtw_weighted_mean,
    warm_up,
)
from learner.errors import LearnerError

STEPS = {(1, 1), (1, 0), (0, 1)}

Pair = tuple[np.ndarray, np.ndarray]


# ------------------------------------------------------------------ independent references


def local_cost(a: np.ndarray, b: np.ndarray, i: int, j: int, squared: bool = False) -> float:
    s = 0.0
    for k in range(a.shape[1]):
        t = float(a[i, k]) - float(b[j, k])
        s += t * t
    return s if squared else math.sqrt(s)


def reference_cumulative(
    a: np.ndarray, b: np.ndarray, squared: bool = False, radius: int | None = None
) -> np.ndarray:
    """The paper's recurrence written out in plain Python (0-based, inf outside/off band)."""
    m, n = a.shape[0], b.shape[0]
    C = np.full((m, n), math.inf)
    for i in range(m):
        for j in range(n):
            if radius is not None and abs(i - j) > radius:
                continue
            c = local_cost(a, b, i, j, squared)
            if i == 0 and j == 0:
                C[i, j] = c
                continue
            diag = C[i - 1, j - 1] if i > 0 and j > 0 else math.inf
            up = C[i - 1, j] if i > 0 else math.inf
            left = C[i, j - 1] if j > 0 else math.inf
            C[i, j] = c + min(diag, up, left)
    return C


def reference_backtrack(C: np.ndarray) -> list[tuple[int, int]]:
    """Backtrack with the documented tie rule: diagonal, then (i-1, j), then (i, j-1)."""
    i, j = C.shape[0] - 1, C.shape[1] - 1
    path = [(i, j)]
    while (i, j) != (0, 0):
        options = []
        if i > 0 and j > 0:
            options.append((C[i - 1, j - 1], (i - 1, j - 1)))
        if i > 0:
            options.append((C[i - 1, j], (i - 1, j)))
        if j > 0:
            options.append((C[i, j - 1], (i, j - 1)))
        best = min(v for v, _ in options)
        i, j = next(cell for v, cell in options if v == best)  # first in the preference order
        path.append((i, j))
    return path[::-1]


@cache
def all_monotone_paths(m: int, n: int) -> tuple[tuple[tuple[int, int], ...], ...]:
    """Every path from (0, 0) to (m-1, n-1) with steps (1,0), (0,1), (1,1)."""
    if m == 1 and n == 1:
        return (((0, 0),),)
    out: list[tuple[tuple[int, int], ...]] = []
    for di, dj in STEPS:
        pm, pn = m - di, n - dj
        if pm >= 1 and pn >= 1:
            out.extend((*p, (m - 1, n - 1)) for p in all_monotone_paths(pm, pn))
    return tuple(out)


def path_cost(
    a: np.ndarray, b: np.ndarray, path: Iterable[tuple[int, int]], squared: bool = False
) -> float:
    return sum(local_cost(a, b, int(i), int(j), squared) for i, j in path)


def check_path_shape(w: WarpingPath, m: int, n: int) -> None:
    p = w.path
    assert p.dtype == np.intp
    assert p.ndim == 2 and p.shape[1] == 2
    assert max(m, n) <= p.shape[0] <= m + n - 1
    assert tuple(p[0]) == (0, 0)
    assert tuple(p[-1]) == (m - 1, n - 1)
    assert {tuple(s) for s in np.diff(p, axis=0).tolist()} <= STEPS


# ------------------------------------------------------------------ strategies

# Integer-valued coordinates: local costs are sqrt of integers (correctly rounded), sums are
# formed in the same order as in the kernel, so comparisons with the references are exact,
# and equal costs (ties) are frequent, which exercises the tie rule.
int_elems = st.integers(min_value=-4, max_value=4).map(float)
float_elems = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False, width=64)


@st.composite
def int_pairs(draw: st.DrawFn, max_len: int = 7) -> Pair:
    d = draw(st.integers(1, 3))
    m = draw(st.integers(1, max_len))
    n = draw(st.integers(1, max_len))
    a = draw(hnp.arrays(np.float64, (m, d), elements=int_elems))
    b = draw(hnp.arrays(np.float64, (n, d), elements=int_elems))
    return a, b


@st.composite
def float_pairs(draw: st.DrawFn, max_len: int = 30) -> Pair:
    d = draw(st.integers(1, 3))
    m = draw(st.integers(1, max_len))
    n = draw(st.integers(1, max_len))
    a = draw(hnp.arrays(np.float64, (m, d), elements=float_elems))
    b = draw(hnp.arrays(np.float64, (n, d), elements=float_elems))
    return a, b


# ------------------------------------------------------------------ hand-computed examples


def test_hand_computed_1d_example() -> None:
    # a = [0, 1, 2] (rows i), b = [0, 2] (columns j); c_ij = |a_i - b_j|:
    #         j=0  j=1                 C_ij = c_ij + min(diag, up, left):
    #   i=0 [  0    2 ]                  i=0 [ 0            2 + 0 = 2       ]
    #   i=1 [  1    1 ]                  i=1 [ 1 + 0 = 1    1 + min(0,2,1) = 1 ]
    #   i=2 [  2    0 ]                  i=2 [ 2 + 1 = 3    0 + min(1,1,3) = 1 ]
    # C_mn = 1. At (2,1) the diagonal (1,0) and (1,1) tie at 1: the diagonal wins, so the
    # path is (0,0) -> (1,0) -> (2,1) (cost 0 + 1 + 0), not (0,0) -> (1,1) -> (2,1).
    w = dtw([0.0, 1.0, 2.0], [0.0, 2.0])
    assert w.cost == 1.0
    assert w.path.tolist() == [[0, 0], [1, 0], [2, 1]]
    assert len(w) == 3
    assert dtw_cost([0.0, 1.0, 2.0], [0.0, 2.0]) == 1.0


def test_hand_computed_2d_example() -> None:
    # a = [(0,0), (3,4)], b = [(0,0), (0,4), (3,4)]; c = [[0, 4, 5], [5, 3, 0]]
    # C = [[0, 4, 9], [5, 3, 3]]: (1,1) takes the diagonal (0), (1,2) takes (1,1) = 3.
    a = [[0.0, 0.0], [3.0, 4.0]]
    b = [[0.0, 0.0], [0.0, 4.0], [3.0, 4.0]]
    w = dtw(a, b)
    assert w.cost == 3.0
    assert w.path.tolist() == [[0, 0], [1, 1], [1, 2]]
    w2 = dtw(a, b, metric="sqeuclidean")
    # squared: c = [[0, 16, 25], [25, 9, 0]], C = [[0, 16, 41], [25, 9, 9]]
    assert w2.cost == 9.0
    assert w2.path.tolist() == [[0, 0], [1, 1], [1, 2]]


def test_single_samples() -> None:
    w = dtw([[1.0, 2.0]], [[4.0, 6.0]])
    assert w.cost == 5.0
    assert w.path.tolist() == [[0, 0]]
    w = dtw([[0.0]], [[1.0], [3.0]])
    assert w.cost == 4.0
    assert w.path.tolist() == [[0, 0], [0, 1]]


def test_one_dimensional_input_is_a_column() -> None:
    a = np.array([0.0, 2.0, 3.0, 3.0, 7.0])
    b = np.array([1.0, 3.0, 6.0])
    w1 = dtw(a, b)
    w2 = dtw(a[:, None], b[:, None])
    assert w1.cost == w2.cost
    np.testing.assert_array_equal(w1.path, w2.path)


def test_accepts_lists_and_non_contiguous_arrays() -> None:
    base = np.arange(24.0).reshape(6, 4)
    a = base[::2, 1:3]  # strided view, shape (3, 2)
    b = np.asfortranarray(base[:, :2])
    w = dtw(a, b)
    ref = dtw(a.tolist(), np.ascontiguousarray(b).tolist())
    assert w.cost == ref.cost
    np.testing.assert_array_equal(w.path, ref.path)


# ------------------------------------------------------------------ properties


@settings(max_examples=150, deadline=None)
@given(int_pairs())
def test_matches_reference_recurrence_and_tie_rule(pair: Pair) -> None:
    a, b = pair
    cases: tuple[tuple[bool, Metric], ...] = ((False, "euclidean"), (True, "sqeuclidean"))
    for squared, metric in cases:
        C = reference_cumulative(a, b, squared)
        w = dtw(a, b, metric=metric)
        assert w.cost == C[-1, -1]
        assert [tuple(p) for p in w.path.tolist()] == reference_backtrack(C)


@settings(max_examples=100, deadline=None)
@given(int_pairs(max_len=5))
def test_cost_is_brute_force_minimum_over_all_monotone_paths(pair: Pair) -> None:
    a, b = pair
    paths = all_monotone_paths(a.shape[0], b.shape[0])
    best = min(path_cost(a, b, p) for p in paths)
    w = dtw(a, b)
    assert w.cost == pytest.approx(best, rel=1e-12, abs=1e-12)
    best_sq = min(path_cost(a, b, p, squared=True) for p in paths)
    assert dtw_cost(a, b, metric="sqeuclidean") == pytest.approx(best_sq, rel=1e-12)


@settings(max_examples=100, deadline=None)
@given(float_pairs())
def test_path_is_monotone_and_cost_is_sum_along_it(pair: Pair) -> None:
    a, b = pair
    w = dtw(a, b)
    check_path_shape(w, a.shape[0], b.shape[0])
    along = np.linalg.norm(a[w.path[:, 0]] - b[w.path[:, 1]], axis=1).sum()
    assert w.cost == pytest.approx(along, rel=1e-12, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(float_pairs())
def test_symmetric_cost(pair: Pair) -> None:
    a, b = pair
    assert dtw(a, b).cost == dtw(b, a).cost
    assert dtw_cost(a, b) == dtw_cost(b, a)


@settings(max_examples=100, deadline=None)
@given(float_pairs(), st.one_of(st.none(), st.integers(0, 8)))
def test_cost_only_equals_path_cost(pair: Pair, window: int | None) -> None:
    a, b = pair
    metrics: tuple[Metric, ...] = ("euclidean", "sqeuclidean")
    for metric in metrics:
        assert dtw_cost(a, b, window=window, metric=metric) == (
            dtw(a, b, window=window, metric=metric).cost
        )


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 3).flatmap(
        lambda d: hnp.arrays(
            np.float64, st.tuples(st.integers(1, 25), st.just(d)), elements=float_elems
        )
    )
)
def test_identical_sequences_give_zero_cost_and_the_diagonal(a: np.ndarray) -> None:
    w = dtw(a, a.copy())
    assert w.cost == 0.0
    m = a.shape[0]
    np.testing.assert_array_equal(w.path, np.stack([np.arange(m), np.arange(m)], axis=1))


def test_repeated_samples_still_give_the_diagonal() -> None:
    a = np.zeros((4, 2))
    w = dtw(a, a)
    assert w.cost == 0.0
    assert w.path.tolist() == [[0, 0], [1, 1], [2, 2], [3, 3]]


# ------------------------------------------------------------------ Sakoe-Chiba band


def test_window_zero_on_equal_lengths_is_the_euclidean_matching() -> None:
    a = np.array([0.0, 1.0, 5.0, 2.0])
    b = np.array([1.0, 5.0, 2.0, 2.0])
    w = dtw(a, b, window=0)
    assert w.path.tolist() == [[0, 0], [1, 1], [2, 2], [3, 3]]
    assert w.cost == 1.0 + 4.0 + 3.0 + 0.0
    assert dtw_cost(a, b, window=0) == 8.0
    # unbounded: a is b shifted by one sample, almost free: 1 + 0 + 0 + 0 + 0
    assert dtw(a, b).cost == 1.0


def test_window_is_widened_to_the_length_difference() -> None:
    a = np.arange(3.0)
    b = np.arange(6.0)
    w = dtw(a, b, window=0)
    check_path_shape(w, 3, 6)
    assert np.all(np.abs(w.path[:, 0] - w.path[:, 1]) <= 3)


@settings(max_examples=100, deadline=None)
@given(int_pairs(max_len=5), st.integers(0, 5))
def test_window_is_brute_force_minimum_over_band_paths(pair: Pair, window: int) -> None:
    a, b = pair
    m, n = a.shape[0], b.shape[0]
    radius = max(window, abs(m - n))
    band = [p for p in all_monotone_paths(m, n) if all(abs(i - j) <= radius for i, j in p)]
    w = dtw(a, b, window=window)
    assert w.cost == pytest.approx(min(path_cost(a, b, p) for p in band), rel=1e-12, abs=1e-12)
    assert np.all(np.abs(w.path[:, 0] - w.path[:, 1]) <= radius)
    C = reference_cumulative(a, b, radius=radius)
    assert w.cost == C[-1, -1]
    assert [tuple(p) for p in w.path.tolist()] == reference_backtrack(C)
    assert w.cost >= dtw(a, b).cost


def test_wide_window_equals_no_window() -> None:
    rng = np.random.default_rng(3)
    a = rng.standard_normal((40, 2))
    b = rng.standard_normal((31, 2))
    w = dtw(a, b, window=40)
    ref = dtw(a, b)
    assert w.cost == ref.cost
    np.testing.assert_array_equal(w.path, ref.path)


# ------------------------------------------------------------------ means (Algorithm 3)


def test_dtw_mean_hand_example() -> None:
    a = [0.0, 1.0, 2.0]
    b = [0.0, 2.0]
    w = dtw(a, b)  # path (0,0), (1,0), (2,1)
    mean = dtw_mean(a, b, w)
    np.testing.assert_array_equal(mean, [[0.0], [0.5], [2.0]])
    np.testing.assert_array_equal(dtw_mean(a, b, w.path), mean)


def test_dtw_mean_2d() -> None:
    a = np.array([[0.0, 0.0], [2.0, 2.0]])
    b = np.array([[0.0, 2.0], [4.0, 2.0], [4.0, 4.0]])
    path = np.array([[0, 0], [1, 1], [1, 2]])
    np.testing.assert_array_equal(dtw_mean(a, b, path), [[0.0, 1.0], [3.0, 2.0], [3.0, 3.0]])


def test_weighted_mean_weights() -> None:
    mean = np.array([[0.0, 0.0], [3.0, 3.0]])
    s = np.array([[3.0, 0.0], [6.0, 0.0], [6.0, 6.0]])
    path = np.array([[0, 0], [1, 1], [1, 2]])
    # weight 2 (the mean of two sequences plus a third): (2 * mean[w0] + s[w1]) / 3
    np.testing.assert_array_equal(
        dtw_weighted_mean(mean, 2.0, s, path), [[1.0, 0.0], [4.0, 2.0], [4.0, 4.0]]
    )
    np.testing.assert_array_equal(dtw_weighted_mean(mean, 0.0, s, path), s[path[:, 1]])
    np.testing.assert_array_equal(dtw_weighted_mean(mean, 1, s, path), dtw_mean(mean, s, path))


def test_iterated_weighted_mean_of_identical_sequences_is_the_sequence() -> None:
    seq = np.column_stack([np.linspace(0.0, 1.0, 11), np.linspace(0.0, 1.0, 11) ** 2])
    mean = seq.copy()
    for k in range(2, 5):  # Algorithm 3, lines 4-7, with d = k
        w = dtw(mean, seq)
        mean = dtw_weighted_mean(mean, k - 1, seq, w)
    np.testing.assert_allclose(mean, seq, rtol=0, atol=1e-15)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("a", "b", "fragment"),
    [
        (np.zeros((2, 2, 2)), np.zeros((2, 2)), "a has shape (2, 2, 2)"),
        (np.float64(1.0), np.zeros((2, 1)), "a has shape ()"),
        (np.zeros((3, 2)), np.zeros((0, 2)), "b has shape (0, 2)"),
        (np.zeros((3, 0)), np.zeros((3, 0)), "a has shape (3, 0)"),
        (np.zeros((3, 2)), np.zeros((4, 3)), "a has shape (3, 2) and b has shape (4, 3)"),
        (np.array([[0.0, 1.0], [np.nan, 0.0]]), np.zeros((2, 2)), "sample 1, coordinate 0"),
        (np.zeros((2, 2)), np.array([[0.0, np.inf]]), "b (shape (1, 2)) holds a non-finite"),
        (["x", "y"], [1.0, 2.0], "a is not a numeric array"),
        ([[1.0, 2.0], [3.0]], [1.0], "a is not a numeric array"),
    ],
)
def test_invalid_sequences(a: ArrayLike, b: ArrayLike, fragment: str) -> None:
    for fn in (dtw, dtw_cost):
        with pytest.raises(DTWError) as info:
            fn(a, b)
        assert fragment in str(info.value)
    assert issubclass(DTWError, LearnerError)


def test_error_carries_argument_and_shape() -> None:
    with pytest.raises(DTWError) as info:
        dtw(np.zeros((3, 2)), np.zeros((4, 3)))
    assert info.value.argument == "b"
    assert info.value.shape == (4, 3)


@pytest.mark.parametrize(
    ("window", "fragment"),
    [(-1, "window must be >= 0, got -1"), (2.5, "got 2.5"), (True, "got True")],
)
def test_invalid_window(window: Any, fragment: str) -> None:
    with pytest.raises(DTWError, match="window") as info:
        dtw([0.0, 1.0], [0.0], window=window)
    assert fragment in str(info.value)
    with pytest.raises(DTWError, match="window"):
        dtw_cost([0.0, 1.0], [0.0], window=window)


def test_numpy_integer_window_is_accepted() -> None:
    assert dtw([0.0, 1.0], [0.0, 1.0], window=np.int64(0)).cost == 0.0


def test_invalid_metric() -> None:
    with pytest.raises(DTWError, match=r"unknown metric 'cityblock'"):
        dtw([0.0], [1.0], metric="cityblock")  # type: ignore[arg-type]


def test_overflow_is_reported() -> None:
    with pytest.raises(DTWError, match="overflows float64"):
        dtw([[1e308]], [[-1e308]])
    with pytest.raises(DTWError, match="overflows float64"):
        dtw_cost([[1e200]], [[0.0]], metric="sqeuclidean")


@pytest.mark.parametrize(
    ("path", "fragment"),
    [
        (np.array([0, 0]), "path has shape (2,)"),
        (np.zeros((0, 2), dtype=int), "path has shape (0, 2)"),
        (np.zeros((2, 3), dtype=int), "path has shape (2, 3)"),
        (np.zeros((2, 2)), "path has dtype float64"),
        (np.array([[0, 0], [3, 1]]), "column 0 holds indices in [0, 3] but a has 3 samples"),
        (np.array([[0, -1]]), "column 1 holds indices in [-1, -1] but b has 2 samples"),
    ],
)
def test_invalid_path(path: np.ndarray, fragment: str) -> None:
    with pytest.raises(DTWError) as info:
        dtw_mean([0.0, 1.0, 2.0], [0.0, 2.0], path)
    assert fragment in str(info.value)


def test_invalid_weighted_mean_inputs() -> None:
    path = np.array([[0, 0]])
    with pytest.raises(DTWError, match=r"weight_mean must be finite and >= 0, got -1"):
        dtw_weighted_mean([0.0], -1.0, [1.0], path)
    with pytest.raises(DTWError, match="weight_mean must be finite"):
        dtw_weighted_mean([0.0], math.nan, [1.0], path)
    with pytest.raises(DTWError, match="weight_mean must be a number"):
        dtw_weighted_mean([0.0], "two", [1.0], path)  # type: ignore[arg-type]
    with pytest.raises(DTWError, match=r"mean has shape \(1, 1\) and s has shape \(1, 2\)"):
        dtw_weighted_mean([[0.0]], 1.0, [[1.0, 2.0]], path)
    with pytest.raises(DTWError, match="but s has 1 samples"):
        dtw_weighted_mean([0.0, 1.0], 1.0, [1.0], np.array([[1, 1]]))


# ------------------------------------------------------------------ compilation cache


def test_warm_up_and_second_process_loads_the_cache(tmp_path: Path) -> None:
    assert warm_up() >= 0.0
    code = (
        "from learner.dtw import warm_up, _cost_path_kernel, _cost_kernel\n"
        "warm_up()\n"
        "s = [_cost_path_kernel.stats, _cost_kernel.stats]\n"
        "print(sum(sum(x.cache_hits.values()) for x in s),"
        " sum(sum(x.cache_misses.values()) for x in s))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = []
    for _ in range(2):
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
        runs.append(tuple(int(v) for v in proc.stdout.split()))
    assert runs[0] == (0, 2)  # empty cache: both kernels compiled
    assert runs[1] == (2, 0)  # second process: both loaded from disk, nothing compiled
