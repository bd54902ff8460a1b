"""Generators of the numbers and names inside fuzzed documents, shared by the decoders' modules.

Finite floats at their edges, float arrays in several styles, SPD covariance stacks,
quaternions (and the unit quaternion a reader must return for one), strictly increasing
times, ISO 8601 creation times, point names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from datetime import datetime

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

finite = st.floats(allow_nan=False, allow_infinity=False)
"""Any finite float64, subnormals and -0.0 included."""
moderate = st.floats(-1e6, 1e6, allow_nan=False)
"""Finite floats within +-10^6."""
point_names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,7}", fullmatch=True).filter(
    lambda s: s != "effector"
)
"""Names of points of interest (``effector`` is the demonstrator's own point)."""


SPECIAL_FLOATS = (
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e-300,
    1.0,
    -1.0,
    0.1,
    9007199254740993.0,
)
"""Finite doubles at the edges: signed zeros, subnormals, the largest, 2^53 + 1."""

FLOAT_STYLES = ("drawn", "normal", "wide", "integers", "special")


@st.composite
def float_arrays(draw: st.DrawFn, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 array of finite numbers in one of :data:`FLOAT_STYLES`.

    ``drawn`` draws every element through hypothesis (its own edge cases, shrinkable);
    the other styles draw a seed and fill the array with a numpy generator, which keeps
    large documents fast to make: ``normal`` N(0, 1), ``wide`` N(0, 1) times 10^-300..10^299,
    ``integers`` -1000..1000, ``special`` picks from :data:`SPECIAL_FLOATS`.
    """
    size = math.prod(shape)
    style = draw(st.sampled_from(FLOAT_STYLES))
    if style == "drawn" or size == 0:
        values = draw(st.lists(finite, min_size=size, max_size=size))
        return np.array(values, dtype=np.float64).reshape(shape)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if style == "normal":
        out = rng.standard_normal(size)
    elif style == "wide":
        out = rng.standard_normal(size) * 10.0 ** rng.integers(-300, 300, size)
    elif style == "integers":
        out = rng.integers(-1000, 1001, size).astype(np.float64)
    else:
        out = rng.choice(np.array(SPECIAL_FLOATS), size)
    return out.reshape(shape)


@st.composite
def spd_stacks(draw: st.DrawFn, n: int, k: int) -> np.ndarray:
    """n symmetric positive definite k x k matrices ``s (A A^T + e I)``, exactly symmetric.

    Entries of A in [-10, 10], e in [1e-3, 10], scales s from 1e-4 to 1e3: every standard
    deviation stays inside the tube format's bounds [1e-4, 1e3] m (``executor.tube.MIN_STD``,
    ``MAX_STD``), so a stack is valid unless a mutation makes it otherwise.
    """
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.uniform(-10.0, 10.0, (n, k, k))
    eps = rng.uniform(1e-3, 10.0, n)
    scale = 10.0 ** rng.integers(-4, 4, n)
    m = (a @ np.swapaxes(a, 1, 2) + eps[:, None, None] * np.eye(k)) * scale[:, None, None]
    return 0.5 * (m + np.swapaxes(m, 1, 2))


@st.composite
def quaternion_arrays(draw: st.DrawFn, n: int) -> np.ndarray:
    """n quaternions (w, x, y, z) to be normalised by a reader, norms above 1e-3.

    One in eight has components in any :data:`FLOAT_STYLES` (up to the largest double, whose
    norm overflows a naive computation); the others are N(0, 1).
    """
    if draw(st.integers(0, 7)) == 0:
        q = draw(float_arrays((n, 4)))
    else:
        q = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).standard_normal((n, 4))
    assume(bool(np.all(true_norms(q) > 1e-3)))
    return q


def unit_rows(q: np.ndarray) -> np.ndarray:
    """Quaternions scaled to unit norm without overflow (the value a reader must return).

    Rows within 1e-12 of unit norm are kept (the readers keep them bit for bit).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    scaled = q / np.abs(q).max(axis=1, keepdims=True)
    unit = scaled / np.linalg.norm(scaled, axis=1, keepdims=True)
    with np.errstate(over="ignore"):
        direct = np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(np.abs(direct - 1.0) <= 1e-12, q, unit)


def true_norms(q: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of ``q`` without underflow (inf past the largest double)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    big = np.abs(q).max(axis=1)
    safe = np.where(big > 0, big, 1.0)
    with np.errstate(over="ignore"):
        return np.linalg.norm(q / safe[:, None], axis=1) * big


def same_orientations(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> bool:
    """Equal orientations of the same points, shapes exactly, values to 1e-12.

    Readers normalise quaternions, so a decoded one may differ from :func:`unit_rows`'s in
    the last bits.
    """
    return set(a) == set(b) and all(
        a[k].shape == b[k].shape and np.allclose(a[k], b[k], rtol=1e-12, atol=1e-15) for k in a
    )


@st.composite
def psd_matrices(draw: st.DrawFn, k: int) -> list[list[float]]:
    """A k x k symmetric positive semi-definite matrix (possibly zero or rank-deficient)."""
    rank = draw(st.integers(0, k))
    b = np.array(draw(st.lists(st.floats(-10, 10), min_size=k * rank, max_size=k * rank)))
    m = b.reshape(k, rank) @ b.reshape(k, rank).T if rank else np.zeros((k, k))
    m = 0.5 * (m + m.T)
    return [[float(x) for x in row] for row in m]


@st.composite
def increasing_times(draw: st.DrawFn, n: int, start: float = 0.0) -> np.ndarray:
    """n strictly increasing times [s] from ``start``, steps from 1 ms to 100 s."""
    if draw(st.booleans()):
        steps = np.array(draw(st.lists(st.floats(1e-3, 100.0), min_size=n - 1, max_size=n - 1)))
    else:
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        steps = 10.0 ** rng.uniform(-3.0, 2.0, n - 1)
    t = start + np.concatenate([[0.0], np.cumsum(steps)])
    assume(bool(np.all(np.diff(t) > 0)))
    return t


@st.composite
def iso_times(draw: st.DrawFn) -> str:
    """A creation time in the tube's ISO 8601 UTC form."""
    when = draw(st.datetimes(datetime(1970, 1, 1), datetime(9999, 12, 31)))
    text = when.strftime("%Y-%m-%dT%H:%M:%S")
    digits = draw(st.sampled_from([0, 3, 6]))
    if digits:
        text += "." + f"{when.microsecond:06d}"[:digits]
    return text + draw(st.sampled_from(["Z", "+00:00"]))
