"""The executor's tube: what it is handed (:class:`TubeSpec`) and what it runs (:class:`TubeData`).

A tube is a sequence of ``n_steps`` Gaussian ellipsoids of the tool position, ``dt`` seconds
apart: at step k the tool belongs inside ``(p - mean[k])^T covariance[k]^-1 (p - mean[k]) <=
chi2_3(alpha)``. A contact flag per step says when the gripper holds the object, and named
points of the scene say where that object is.

:func:`check_tube` turns a :class:`TubeSpec` into a :class:`TubeData`, or raises a
:class:`executor.errors.TubeInputError` naming the first defect; :class:`TubeData` holds
read-only copies and the values the controller reads every tick (interpolated ellipsoids,
Mahalanobis distances, the contact schedule, the mean's speed).

A tube has at most :data:`MAX_STEPS` steps and its ellipsoids' standard deviations lie within
[:data:`MIN_STD`, :data:`MAX_STD`] metres along every axis (the bounds of the ``pft.tube/1``
schema, which the learner checks too): that bounds what a tube costs the executor, and keeps
the MPC's tube rows (scaled by the inverse standard deviations) numbers OSQP can set up.
:meth:`TubeData.precompute` computes everything the executor derives from a tube alone, so a
daemon can do it off its control thread (or in another process: a :class:`TubeData` pickles
with its precomputed values and comes back read-only).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from executor.errors import (
    CovarianceError,
    NonFiniteError,
    TubeDimensionError,
    TubeInputError,
    TubeShapeError,
)
from robot_models import FloatArray

TASK_DIM = 3
"""The executor's task space: the tool frame's position."""

TUBE_FRAMES = ("world",)
"""Tube frames the executor runs (the robot model's world frame)."""

MAX_STEPS = 10_000
"""Most steps of a tube the executor runs (the ``pft.tube/1`` schema's bound)."""

MIN_STD = 1e-4
"""Smallest standard deviation of a tube ellipsoid along any axis [m] (eigenvalue 1e-8 m^2)."""

MAX_STD = 1e3
"""Largest standard deviation of a tube ellipsoid along any axis [m] (eigenvalue 1e6 m^2)."""


def nonfinite_indices(values: ArrayLike) -> list[int]:
    """The first (at most 10) flat indices of NaN or infinite numbers in ``values``."""
    flat = np.asarray(values).ravel()
    return [int(i) for i in np.flatnonzero(~np.isfinite(flat))[:10]]


@dataclass(frozen=True, eq=False)
class TubeSpec:
    """A tube as handed to the executor, not yet checked (:func:`check_tube` checks it).

    Attributes:
        id: a short identifier of the tube's content (reported as ``Status.tube_id``).
        label: the motion label.
        dt: time per step [s], > 0.
        frame: the frame the positions are in, one of :data:`TUBE_FRAMES`.
        mean: tube centre per step [m], shape (n_steps, 3), n_steps >= 2.
        covariance: covariance per step [m^2], shape (n_steps, 3, 3), symmetric positive
            definite.
        contact: per step, non-zero while the gripper holds the object, shape (n_steps,).
        environment: named points of the scene, name -> position [m], shape (3,); the
            object to grasp is the one nearest to the mean where contact starts. Entries that
            are not finite 3-vectors are left out.
    """

    id: str
    label: str
    dt: float
    frame: str
    mean: ArrayLike
    covariance: ArrayLike
    contact: ArrayLike
    environment: Mapping[str, ArrayLike] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class TubeData:
    """A tube checked for execution, with what the executor precomputes.

    Build with :func:`check_tube`.

    Attributes:
        id: the tube's id.
        label: the motion label.
        dt: time per step [s].
        mean: tube centre, shape (n_steps, 3) [m].
        covariance: covariance per step, shape (n_steps, 3, 3) [m^2], SPD.
        contact: 1 while holding the object, shape (n_steps,).
        environment: the environment's points (name -> position (3,) [m]).
    """

    id: str
    label: str
    dt: float
    mean: FloatArray
    covariance: FloatArray
    contact: NDArray[np.int8]
    environment: dict[str, FloatArray]

    @property
    def n_steps(self) -> int:
        """Number of steps."""
        return int(self.mean.shape[0])

    @functools.cached_property
    def sigma_min(self) -> FloatArray:
        """The tube's smallest standard deviation per step [m], shape (n_steps,)."""
        out: FloatArray = np.sqrt(np.linalg.eigvalsh(self.covariance)[:, 0])
        return out

    @functools.cached_property
    def precision(self) -> FloatArray:
        """The inverse covariances [1/m^2], shape (n_steps, 3, 3), read-only."""
        inv = np.asarray(np.linalg.inv(self.covariance), dtype=np.float64)
        out: FloatArray = np.asarray(0.5 * (inv + np.swapaxes(inv, 1, 2)), dtype=np.float64)
        out.setflags(write=False)
        return out

    def precompute(self) -> TubeData:
        """Compute now every value derived from the tube alone; returns ``self``.

        :attr:`sigma_min`, :attr:`speed`, :attr:`precision` and :attr:`onsets`: later reads are
        lookups.
        """
        _ = self.sigma_min, self.speed, self.precision, self.onsets
        return self

    def __setstate__(self, state: dict[str, object]) -> None:
        """Unpickle: the arrays come back read-only, the precomputed values with them."""
        self.__dict__.update(state)
        for value in state.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    @functools.cached_property
    def speed(self) -> FloatArray:
        """Speed of the tube mean over each step [m/s], shape (n_steps - 1,)."""
        out: FloatArray = np.linalg.norm(np.diff(self.mean, axis=0), axis=1) / self.dt
        return out

    def sample(self, steps: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Mean and covariance at fractional steps (linear interpolation, SPD preserved).

        Args:
            steps: clock values in steps, shape (k,), clipped to [0, n_steps - 1].

        Returns:
            ``(means (k, 3), covariances (k, 3, 3))``.
        """
        last = self.n_steps - 1
        s = np.minimum(np.maximum(steps, 0.0), last)
        i0 = np.minimum(s.astype(np.int64), last - 1)
        f = s - i0
        g = 1.0 - f
        means = g[:, None] * self.mean[i0] + f[:, None] * self.mean[i0 + 1]
        covs = g[:, None, None] * self.covariance[i0] + f[:, None, None] * self.covariance[i0 + 1]
        return means, covs

    def mahalanobis(self, point: FloatArray, step: float) -> float:
        """Mahalanobis distance of a point to the tube at a fractional step."""
        last = self.n_steps - 1
        s = min(max(step, 0.0), float(last))
        i0 = min(int(s), last - 1)
        f = s - i0
        e = point - ((1.0 - f) * self.mean[i0] + f * self.mean[i0 + 1])
        cov = (1.0 - f) * self.covariance[i0] + f * self.covariance[i0 + 1]
        return float(math.sqrt(max(0.0, float(e @ np.linalg.solve(cov, e)))))

    def contact_at(self, step: float) -> bool:
        """The contact flag of the step the clock is in."""
        k = min(math.floor(step + 1e-9), self.n_steps - 1)
        return bool(self.contact[max(k, 0)])

    def contact_onset(self, step: float) -> int:
        """The first step of the contact segment holding ``step`` (``step`` if not in one).

        Precisely: walking back from ``floor(step)`` while the step before is in contact (a
        lookup in :attr:`onsets`).
        """
        k = min(max(math.floor(step + 1e-9), 0), self.n_steps - 1)
        return int(self.onsets[k])

    @functools.cached_property
    def onsets(self) -> NDArray[np.int64]:
        """Per step k, :meth:`contact_onset` of k, shape (n_steps,), read-only."""
        c = self.contact.astype(bool)
        idx = np.arange(self.n_steps, dtype=np.int64)
        starts = c & ~np.concatenate([[False], c[:-1]])
        run_start = np.maximum.accumulate(np.where(starts, idx, -1))  # of the run holding i
        prev_in = np.concatenate([[False], c[:-1]])  # the step before k is in contact
        before = np.concatenate([[0], run_start[:-1]])  # the run holding k - 1
        out: NDArray[np.int64] = np.where(prev_in, before, idx)
        out.setflags(write=False)
        return out

    def nearest_step(self, point: FloatArray) -> int:
        """The step whose ellipsoid is nearest (Mahalanobis) to a point.

        One pass over the steps with the inverse covariances of :attr:`precision`.
        """
        e = point[None, :] - self.mean
        d2 = np.einsum("ki,kij,kj->k", e, self.precision, e)
        return int(np.argmin(d2))


def check_covariances(cov: FloatArray) -> None:
    """Raise unless every covariance is symmetric positive definite and within the bounds.

    Symmetric means ``max |C - C^T| <= 1e-9 max |C|``; positive definite, the smallest
    eigenvalue of the symmetric part above 0; within the bounds, every eigenvalue in
    ``[MIN_STD**2, MAX_STD**2]``.

    Args:
        cov: covariances, shape (n_steps, 3, 3), finite.

    Raises:
        CovarianceError: naming the first step that is not symmetric positive definite.
        TubeInputError: naming the first step whose standard deviations leave the bounds.
    """
    asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2))
    scale = np.maximum(np.abs(cov).max(axis=(1, 2)), 1e-300)
    eig = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, 1, 2)))
    bad_steps = np.flatnonzero((asym > 1e-9 * scale) | (eig[:, 0] <= 0.0))
    if bad_steps.size:
        k = int(bad_steps[0])
        raise CovarianceError(k, float(eig[k, 0]), float(asym[k]))
    out = np.flatnonzero((eig[:, 0] < MIN_STD**2) | (eig[:, -1] > MAX_STD**2))
    if out.size:
        k = int(out[0])
        raise TubeInputError(
            f"tube covariance at step {k} has standard deviations {math.sqrt(eig[k, 0]):.3g} to "
            f"{math.sqrt(eig[k, -1]):.3g} m, outside the bounds [{MIN_STD:g}, {MAX_STD:g}] m"
        )


def check_tube(tube: TubeSpec) -> TubeData:
    """Check that a tube can be executed and precompute what the executor needs.

    Args:
        tube: the tube.

    Returns:
        The checked tube data (the covariances made exactly symmetric).

    Raises:
        TubeDimensionError: the tube is not 3-D (the tool position).
        TubeShapeError: covariance or contact shapes do not match the mean.
        NonFiniteError: NaN or infinite numbers in the mean, covariance or dt.
        CovarianceError: a covariance that is not symmetric positive definite.
        TubeInputError: an unsupported frame, fewer than 2 or more than :data:`MAX_STEPS`
            steps, standard deviations outside [:data:`MIN_STD`, :data:`MAX_STD`], or a bad dt.
    """
    mean = np.array(tube.mean, dtype=np.float64)
    if mean.ndim != 2 or mean.shape[0] < 2:
        raise TubeShapeError("mean", mean.shape, "(n_steps, 3) with n_steps >= 2")
    if mean.shape[0] > MAX_STEPS:
        raise TubeInputError(f"tube has {mean.shape[0]} steps, more than the limit of {MAX_STEPS}")
    if mean.shape[1] != TASK_DIM:
        raise TubeDimensionError(TASK_DIM, int(mean.shape[1]), mean.shape)
    n = mean.shape[0]
    bad = nonfinite_indices(mean)
    if bad:
        raise NonFiniteError("tube mean", bad)
    cov = np.array(tube.covariance, dtype=np.float64)
    if cov.shape != (n, TASK_DIM, TASK_DIM):
        raise TubeShapeError("covariance", cov.shape, f"({n}, 3, 3)")
    bad = nonfinite_indices(cov)
    if bad:
        raise NonFiniteError("tube covariance", bad)
    check_covariances(cov)
    contact = np.array(tube.contact)
    if contact.shape != (n,):
        raise TubeShapeError("contact", contact.shape, f"({n},)")
    dt = float(tube.dt)
    if not math.isfinite(dt):
        raise NonFiniteError("tube dt", [0])
    if dt <= 0:
        raise TubeInputError(f"tube dt must be > 0 [s], got {dt}")
    if tube.frame not in TUBE_FRAMES:
        raise TubeInputError(
            f"tube frame {tube.frame!r} is not supported; supported: {TUBE_FRAMES}"
        )
    env: dict[str, FloatArray] = {}
    for name, pos in tube.environment.items():
        p = np.array(pos, dtype=np.float64)
        if p.shape == (TASK_DIM,) and np.all(np.isfinite(p)):
            env[str(name)] = p
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    for arr in (mean, cov):
        arr.setflags(write=False)
    return TubeData(
        id=str(tube.id),
        label=str(tube.label),
        dt=dt,
        mean=mean,
        covariance=cov,
        contact=(contact != 0).astype(np.int8),
        environment=env,
    )
