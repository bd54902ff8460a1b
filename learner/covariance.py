"""Covariance matrices of the learner: the one validity check and the regularisation.

:func:`check_covariances` is the test every stack of covariances the learner hands on must pass
(a tube's position and orientation covariances, the components of the GMM baseline): finite,
symmetric, positive definite and well conditioned. :func:`regularize_covariances` makes the
sample covariances of a tube pass it.
"""

from __future__ import annotations

import math

import numpy as np

from learner.demonstration import FloatArray
from learner.errors import TubeError
from learner.io.safe_json import ErrorFactory, clip_repr

__all__ = [
    "MAX_POSITION_STD",
    "MIN_EIGENVALUE_RATIO",
    "MIN_POSITION_STD",
    "SYMMETRY_RTOL",
    "check_covariances",
    "regularize_covariances",
]

SYMMETRY_RTOL = 1e-9
"""Relative tolerance of the symmetry check: ``max|C - C^T| <= SYMMETRY_RTOL * max|C|``."""

MIN_EIGENVALUE_RATIO = 1e-12
"""Conditioning floor of a tube covariance: its smallest eigenvalue must be > 0 and more than
``MIN_EIGENVALUE_RATIO`` times its largest (condition number below 10^12). Why an eigenvalue
test and not a Cholesky factorisation: ``docs/learner.md`` (Covariances)."""


MIN_POSITION_STD = 1e-4
"""Absolute floor of a tube's position spread: every eigenvalue of a position covariance is at
least ``MIN_POSITION_STD**2`` [m^2] (a standard deviation of 0.1 mm along every axis). Checked
by :func:`check_covariances` with ``std_range`` where a tube is made and where it is read; the
executor checks the same bounds (``executor.tube``)."""

MAX_POSITION_STD = 1e3
"""Absolute ceiling of a tube's position spread: every eigenvalue of a position covariance is at
most ``MAX_POSITION_STD**2`` [m^2] (a standard deviation of 1 km)."""


def regularize_covariances(cov: FloatArray, floor: float) -> FloatArray:
    """Make covariances symmetric with every eigenvalue at least ``floor``.

    Each matrix is symmetrised, ``(C + C^T) / 2``; where its smallest eigenvalue is below
    ``floor`` it is rebuilt from its eigendecomposition with the eigenvalues below ``floor``
    raised to ``floor`` (eigenvectors kept). Matrices already at or above the floor are only
    symmetrised. The tube maker uses it on the per-step sample covariances
    (``docs/learner.md``, Covariances).

    Args:
        cov: covariances, shape (N, d, d) or (d, d) [m^2]; not modified.
        floor: smallest eigenvalue to keep [m^2], finite and > 0.

    Returns:
        A new array of the shape of ``cov``, symmetric positive definite.

    Raises:
        TubeError: ``floor`` is not a positive finite number, or ``cov`` is not square or
            holds non-finite values.
    """
    if not (isinstance(floor, int | float) and math.isfinite(floor) and floor > 0):
        raise TubeError(f"regularize_covariances: floor must be a finite number > 0, got {floor}")
    c = np.asarray(cov, dtype=np.float64)
    if c.ndim not in (2, 3) or c.shape[-1] != c.shape[-2]:
        raise TubeError(
            f"regularize_covariances: cov has shape {c.shape}, expected (N, d, d) or (d, d)"
        )
    if not np.all(np.isfinite(c)):
        raise TubeError("regularize_covariances: cov holds non-finite values")
    batch = c.reshape((-1, *c.shape[-2:]))
    sym = 0.5 * (batch + np.swapaxes(batch, -1, -2))
    w, v = np.linalg.eigh(sym)
    low = w[:, 0] < floor
    if np.any(low):
        lifted = np.maximum(w[low], floor)
        rebuilt = (v[low] * lifted[:, None, :]) @ np.swapaxes(v[low], -1, -2)
        sym[low] = 0.5 * (rebuilt + np.swapaxes(rebuilt, -1, -2))
    return sym.reshape(c.shape)


def check_covariances(
    cov: FloatArray,
    name: str,
    error: ErrorFactory = TubeError,
    *,
    std_range: tuple[float, float] | None = None,
) -> None:
    """Check a stack of covariances: finite, symmetric, positive definite and well conditioned.

    A matrix passes when it is finite, ``max|C - C^T| <= SYMMETRY_RTOL * max|C|``, and its
    eigenvalues ``w_min <= ... <= w_max`` (of its lower triangle) satisfy ``w_min > 0`` and
    ``w_min > MIN_EIGENVALUE_RATIO * w_max``, and, with ``std_range = (lo, hi)``,
    ``lo**2 <= w_min`` and ``w_max <= hi**2``.

    Args:
        cov: covariances, shape (N, k, k).
        name: the field's name in messages, e.g. ``"covariance"``.
        error: makes the exception raised from its message (default :class:`TubeError`).
        std_range: absolute bounds of the standard deviation along every axis, in the units of
            the positions (a tube's: :data:`MIN_POSITION_STD`, :data:`MAX_POSITION_STD` [m]),
            or None for no absolute bound.

    Raises:
        TubeError: (by default; else what ``error`` makes) naming ``name[step]`` and what is
            wrong, e.g. ``covariance[17] is not positive definite (eigenvalues [...])`` or
            ``covariance[3] is nearly singular: ...``.
    """
    finite = np.isfinite(cov).all(axis=(1, 2))
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise error(f"{name}[{k}] holds non-finite values {clip_repr(cov[k].tolist())}")
    with np.errstate(over="ignore"):  # 1e308 - (-1e308) is inf: asymmetric, as it should be
        asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2), initial=0.0)
    scale = np.abs(cov).max(axis=(1, 2), initial=0.0)
    bad = np.flatnonzero(asym > SYMMETRY_RTOL * scale)
    if bad.size:
        k = int(bad[0])
        raise error(
            f"{name}[{k}] is not symmetric: max |C - C^T| = {asym[k]:.3g} exceeds "
            f"{SYMMETRY_RTOL:g} x max |C| = {scale[k]:.3g}"
        )
    if cov.shape[0] == 0 or cov.shape[-1] == 0:
        return
    # ascending, shape (N, k); from the lower triangle (symmetric to SYMMETRY_RTOL, checked above)
    eig = np.linalg.eigvalsh(cov)
    low, high = eig[:, 0], eig[:, -1]
    indefinite = np.flatnonzero(~(low > 0.0))
    if indefinite.size:
        k = int(indefinite[0])
        raise error(
            f"{name}[{k}] is not positive definite (eigenvalues "
            f"{np.array2string(eig[k], precision=6, separator=', ')})"
        )
    singular = np.flatnonzero(~(low > MIN_EIGENVALUE_RATIO * high))
    if singular.size:
        k = int(singular[0])
        raise error(
            f"{name}[{k}] is nearly singular: its smallest eigenvalue {low[k]:.3g} is not above "
            f"{MIN_EIGENVALUE_RATIO:g} x its largest {high[k]:.3g}"
        )
    if std_range is None:
        return
    lo, hi = std_range
    out = np.flatnonzero((low < lo * lo) | (high > hi * hi))
    if out.size:
        k = int(out[0])
        raise error(
            f"{name}[{k}] has standard deviations {math.sqrt(low[k]):.3g} to "
            f"{math.sqrt(high[k]):.3g} m, outside the bounds [{lo:g}, {hi:g}] m"
        )
