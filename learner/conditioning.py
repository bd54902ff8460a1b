"""Condition a tube on via-points and a goal, with the demonstrations' temporal correlation.

A tube holds a Gaussian per step (mean ``mu_n``, covariance ``C_n``). The demonstrations it was
made from, aligned to its steps (:attr:`learner.construction.PftBuild.aligned`, shape
(k, N, d)), also show how the steps vary *together*: a demonstration that passes high at one
step tends to pass high at the next. Conditioning uses that, as probabilistic movement
primitives condition on via-points (Paraschos et al., 2013): the whole path is one Gaussian
over the N x d numbers and a via-point is an observation of it.

**The joint covariance.** Between steps m and n (shape d x d blocks)::

    Sigma_mn = rho(|m - n|) (S_mn + G_m G_n),   rho(l) = exp(-l^2 / (2 ell^2))

where ``S`` is the sample covariance of the aligned demonstrations over all steps (rank at most
k - 1) and ``G_n`` the square root of what the tube maker's floor added at step n (``G_n^2 =
C_n - S_nn``), so the diagonal blocks are the tube's own ``C_n`` exactly. ``rho`` tapers the
correlations between steps (a Schur product, so ``Sigma`` stays positive semi-definite, as the
localisation of ensemble Kalman filters): k demonstrations cannot tell small correlations far
apart from noise, and the floor, which no demonstration measured, is given the same smoothness.
``ell`` is the **correlation length the demonstrations show** (:func:`correlation_length`):
the smallest lag at which the mean sample correlation of the aligned deviations between steps
n and n + lag (over steps and axes) falls below ``exp(-1/2)``, the taper's own value at
``ell``; no taper when it never does (demonstrations that vary as a whole keep their
correlation along the whole tube). So a via-point moves and narrows the tube over the stretch
the demonstrations vary together, and not far from it without reason.

**A via-point** ``(T, x)``: the path at phase ``T`` in [0, 1] (step ``T (N - 1)``, linearly
interpolated between the two nearest steps) is ``x``, observed with a standard deviation of
:data:`OBSERVATION_RATIO` times the tolerance, so the conditioned mean passes through ``x``
to within a thousandth of the tolerance. A **goal** is the via-point at ``T = 1``. All
via-points condition jointly:

    mu'  = mu + Sigma H^T (H Sigma H^T + R)^-1 (x - H mu)
    C'_n = C_n - Sigma_n H^T (H Sigma H^T + R)^-1 H Sigma_n^T

and every ``C'_n`` is then floored at ``tolerance^2``
(:func:`learner.covariance.regularize_covariances`), so the tube is the tolerance ball at a
via-point and never narrower anywhere. The default tolerance is the tube's own smallest
standard deviation (its floor). Only the columns of ``Sigma`` at the observed steps are
formed: O(k N d) memory.

The result is an ordinary tube (schema ``pft.tube/1``, same label, steps, key steps, contact
and variables), which the executor follows like any other.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learner.construction import PftBuild, build_pft
from learner.covariance import regularize_covariances
from learner.demonstration import Demonstration, Environment, FloatArray
from learner.errors import TubeConstructionError
from learner.motion_vars import MotionVariable
from learner.tube import Tube

__all__ = [
    "OBSERVATION_RATIO",
    "SUPPORT_SIGNIFICANCE",
    "ConditionedTube",
    "ViaPoint",
    "check_support",
    "condition_build",
    "condition_pft",
    "correlation_length",
    "support_distances",
    "support_radius",
    "via_points_from_obj",
]

OBSERVATION_RATIO = 1e-3
"""Standard deviation of a via-point observation as a fraction of its tolerance."""

SUPPORT_SIGNIFICANCE = 1e-3
"""A via-point farther from the tube than the (1 - this) quantile is outside its support."""


@dataclass(frozen=True)
class ViaPoint:
    """The tube passes through ``point`` at ``phase``.

    Attributes:
        phase: T in [0, 1]: 0 the tube's first step, 1 its last (a goal).
        point: the position, shape (d,) [m or data units].
        tolerance: the tube's standard deviation there [same units], or None for the
            default (the tube's smallest standard deviation).
    """

    phase: float
    point: FloatArray
    tolerance: float | None = None

    def to_obj(self) -> dict[str, Any]:
        """JSON object ``{"phase": T, "point": [...]}`` (and ``"tolerance"`` when set)."""
        obj: dict[str, Any] = {"phase": float(self.phase), "point": [float(v) for v in self.point]}
        if self.tolerance is not None:
            obj["tolerance"] = float(self.tolerance)
        return obj


def _check_via(v: ViaPoint, dim: int, where: str) -> ViaPoint:
    phase = v.phase
    if isinstance(phase, bool) or not isinstance(phase, int | float | np.floating):
        raise TubeConstructionError(f"{where}: phase must be a number in [0, 1], got {phase!r}")
    if not (np.isfinite(phase) and 0.0 <= float(phase) <= 1.0):
        raise TubeConstructionError(f"{where}: phase must be in [0, 1], got {phase!r}")
    p = np.asarray(v.point, dtype=np.float64).reshape(-1)
    if p.shape != (dim,) or not np.isfinite(p).all():
        raise TubeConstructionError(
            f"{where}: point is {np.asarray(v.point).tolist()}, expected {dim} finite numbers "
            f"(the tube is {dim}-D)"
        )
    tol = v.tolerance
    if tol is not None and (
        isinstance(tol, bool)
        or not isinstance(tol, int | float | np.floating)
        or not (np.isfinite(tol) and tol > 0)
    ):
        raise TubeConstructionError(f"{where}: tolerance must be a positive length, got {tol!r}")
    return ViaPoint(float(phase), p, None if tol is None else float(tol))


def via_points_from_obj(obj: object, dim: int, source: str = "via") -> list[ViaPoint]:
    """Parse a JSON list of via-points ``[{"phase": T, "point": [x, y(, z)]}, ...]``.

    Args:
        obj: the parsed JSON value.
        dim: the tube's dimension (2 or 3).
        source: names the input in messages.

    Returns:
        The via-points, in order.

    Raises:
        TubeConstructionError: not a list, an entry without ``phase`` or ``point``, an unknown
            key, or a value out of range; the message names the entry.
    """
    if not isinstance(obj, list):
        raise TubeConstructionError(
            f"{source}: via-points must be a list, got {type(obj).__name__}"
        )
    out = []
    for i, entry in enumerate(obj):
        where = f"{source}[{i}]"
        if not isinstance(entry, Mapping):
            raise TubeConstructionError(f"{where}: must be an object with 'phase' and 'point'")
        unknown = sorted(str(k) for k in entry if k not in ("phase", "point", "tolerance"))
        missing = [k for k in ("phase", "point") if k not in entry]
        if unknown or missing:
            raise TubeConstructionError(
                f"{where}: needs 'phase' and 'point' (and at most 'tolerance'); missing "
                f"{missing}, unknown {unknown}"
            )
        raw = entry["point"]
        if not isinstance(raw, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in raw
        ):
            raise TubeConstructionError(
                f"{where}: point must be a list of {dim} numbers, got {raw!r:.60}"
            )
        try:
            point = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise TubeConstructionError(f"{where}: point is not a list of numbers") from exc
        out.append(_check_via(ViaPoint(entry["phase"], point, entry.get("tolerance")), dim, where))
    return out


@dataclass(frozen=True)
class ConditionedTube:
    """A conditioned tube with what it was conditioned on.

    Attributes:
        tube: the conditioned tube.
        via: the via-points (the goal last, at phase 1, when given).
        correlation_length: ``ell``, the taper's length [steps] (inf: no taper).
        residuals: distance of the conditioned mean from each via-point at its phase
            [data units].
    """

    tube: Tube
    via: list[ViaPoint]
    correlation_length: float
    residuals: list[float]


def correlation_length(aligned: ArrayLike) -> float:
    """The correlation length of demonstrations aligned to a tube's steps (module docstring).

    The correlation at a lag is weighted by the variation, so the stretches where the
    demonstrations really differ decide, not the steps where they agree to within tremor::

        c(lag) = sum_{n, a} S_{n a, n+lag a} / sum_{n, a} sqrt(S_{n a, n a} S_{n+lag a, n+lag a})

    Args:
        aligned: the demonstrations matched to the tube's steps, shape (k, N, d).

    Returns:
        The smallest lag [steps] >= 1 with ``c(lag) < exp(-1/2)``; ``inf`` when there is none,
        with fewer than 3 demonstrations, or when they do not differ anywhere.
    """
    x = np.asarray(aligned, dtype=np.float64)
    k, n = x.shape[0], x.shape[1]
    if k < 3 or n < 2:
        return float("inf")
    dev = x - x.mean(axis=0)
    var = np.sum(dev * dev, axis=0) / (k - 1)  # (N, d)
    if not float(var.max()) > 0.0:
        return float("inf")
    sd = np.sqrt(var)
    level = float(np.exp(-0.5))
    for lag in range(1, n):
        cov = float(np.einsum("tna,tna->", dev[:, :-lag], dev[:, lag:])) / (k - 1)
        norm = float(np.sum(sd[:-lag] * sd[lag:]))
        if norm > 0.0 and cov / norm < level:
            return float(lag)
    return float("inf")


def _sqrt_psd(a: FloatArray) -> FloatArray:
    """Symmetric square roots of a stack of symmetric matrices, negative parts dropped."""
    w, v = np.linalg.eigh(0.5 * (a + np.swapaxes(a, 1, 2)))
    root = np.sqrt(np.clip(w, 0.0, None))
    return np.asarray(np.einsum("nij,nj,nkj->nik", v, root, v), dtype=np.float64)


def _weights(phase: float, n_steps: int) -> list[tuple[int, float]]:
    u = phase * (n_steps - 1)
    lo = min(int(np.floor(u)), n_steps - 2)
    a = u - lo
    out = [(lo, 1.0 - a), (lo + 1, a)]
    return [(s, w) for s, w in out if w > 0.0]


def condition_build(
    build: PftBuild, via: Sequence[ViaPoint], *, tolerance: float | None = None
) -> ConditionedTube:
    """Condition the tube of a build on via-points (module docstring).

    Args:
        build: a tube with its aligned demonstrations (:func:`learner.construction.build_pft`).
        via: the via-points (a goal is the via-point at phase 1); at least one.
        tolerance: the default standard deviation at a via-point [data units]; None: the
            tube's smallest standard deviation.

    Returns:
        The conditioned tube, the shrinkage used and the residuals.

    Raises:
        TubeConstructionError: no via-point, a bad one (phase outside [0, 1], wrong
            dimension), a bad tolerance, or two via-points less than one tube step apart.
    """
    tube = build.tube
    n_steps, dim = tube.mean.shape
    if not via:
        raise TubeConstructionError("conditioning needs at least one via-point or a goal")
    vias = [_check_via(v, dim, f"via-point {i}") for i, v in enumerate(via)]
    order = sorted(range(len(vias)), key=lambda i: vias[i].phase)
    for i, j in itertools.pairwise(order):
        if (vias[j].phase - vias[i].phase) * (n_steps - 1) < 1.0:
            raise TubeConstructionError(
                f"via-points {i} and {j} (phases {vias[i].phase:g} and {vias[j].phase:g}) are "
                f"less than one of the tube's {n_steps} steps apart: they contradict each "
                "other or say one thing twice"
            )
    cov = np.asarray(tube.covariance)
    if tolerance is None:
        tolerance = float(np.sqrt(np.min(np.linalg.eigvalsh(cov))))
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise TubeConstructionError(f"tolerance must be a positive length, got {tolerance!r}")
    aligned = np.asarray(build.aligned, dtype=np.float64)
    k = aligned.shape[0]
    ell = correlation_length(aligned)
    dev = aligned - aligned.mean(axis=0) if k >= 2 else np.zeros_like(aligned)
    s_nn = np.einsum("knd,kne->nde", dev, dev) / max(k - 1, 1)
    g = _sqrt_psd(cov - s_nn)  # (N, d, d): the floor's share of every step
    steps = sorted({s for v in vias for s, _ in _weights(v.phase, n_steps)})
    col = {s: c for c, s in enumerate(steps)}
    # Sigma[:, U], shape (N, d, |U|, d): rho(|n - s|) (S_ns + G_n G_s); C_s at n = s
    lag = np.abs(np.arange(n_steps)[:, None] - np.asarray(steps)[None, :]).astype(float)
    rho = np.exp(-0.5 * (lag / ell) ** 2) if np.isfinite(ell) else np.ones_like(lag)
    cross = np.einsum("knd,kue->ndue", dev, dev[:, steps]) / max(k - 1, 1)
    cross += np.einsum("nab,ubc->nauc", g, g[steps])
    cross *= rho[:, None, :, None]
    for s, c in col.items():
        cross[s, :, c, :] = cov[s]
    m = len(vias)
    h = np.zeros((len(steps), m))  # observation weights: step column -> via-point
    for i, v in enumerate(vias):
        for s, w in _weights(v.phase, n_steps):
            h[col[s], i] = w
    # Sigma H^T: (N, d, m, d);  H Sigma H^T: (m, d, m, d)
    sig_h = np.einsum("ndue,ui->ndie", cross, h)
    obs = np.einsum("uj,udie->jdie", h, sig_h[steps])
    tols = [v.tolerance if v.tolerance is not None else tolerance for v in vias]
    r = np.zeros((m, dim, m, dim))
    for i, t in enumerate(tols):
        r[i, :, i, :] = (OBSERVATION_RATIO * t) ** 2 * np.eye(dim)
    big = (obs + r).reshape(m * dim, m * dim)
    big = 0.5 * (big + big.T)
    mean = np.asarray(tube.mean, dtype=np.float64)
    predicted = np.stack([sum(w * mean[s] for s, w in _weights(v.phase, n_steps)) for v in vias])
    innovation = (np.stack([v.point for v in vias]) - predicted).reshape(-1)
    try:
        chol = np.linalg.cholesky(big)
    except np.linalg.LinAlgError as exc:
        raise TubeConstructionError(
            "the via-points contradict each other (two at one phase?): their joint "
            "covariance is singular"
        ) from exc
    cond = float(np.linalg.cond(big))
    if not np.isfinite(cond) or cond > 1e12:
        raise TubeConstructionError(
            "the via-points contradict each other (two at one phase?): their joint "
            f"covariance has condition number {cond:.3g}"
        )
    sh = sig_h.reshape(n_steps, dim, m * dim)
    gain_t = np.linalg.solve(chol, sh.reshape(-1, m * dim).T)  # L^-1 (Sigma H^T)^T
    alpha = np.linalg.solve(chol.T, np.linalg.solve(chol, innovation))
    new_mean = mean + (sh.reshape(-1, m * dim) @ alpha).reshape(n_steps, dim)
    g = gain_t.T.reshape(n_steps, dim, m * dim)
    new_cov = cov - np.einsum("nak,nbk->nab", g, g)
    floor = min(tols) ** 2
    new_cov = regularize_covariances(0.5 * (new_cov + np.swapaxes(new_cov, 1, 2)), floor)
    try:
        out = dataclasses.replace(tube, mean=new_mean, covariance=new_cov)
    except Exception as exc:  # a TubeError names what is wrong
        raise TubeConstructionError(f"the conditioned tube is not valid: {exc}") from exc
    residuals = []
    for v in vias:
        at = sum(w * new_mean[s] for s, w in _weights(v.phase, n_steps))
        residuals.append(float(np.linalg.norm(np.asarray(at) - v.point)))
    return ConditionedTube(out, vias, ell, residuals)


def condition_pft(
    demos: Sequence[Demonstration],
    env_new: Environment,
    variables: Sequence[MotionVariable | Mapping[str, Any]],
    via: Sequence[ViaPoint],
    *,
    goal: ArrayLike | None = None,
    tolerance: float | None = None,
    **build_kwargs: Any,
) -> ConditionedTube:
    """Make the tube (:func:`learner.construction.build_pft`) and condition it.

    Args:
        demos: the demonstrations.
        env_new: the new environment.
        variables: the motion variables.
        via: via-points (may be empty when ``goal`` is given).
        goal: where the tube must end, shape (d,), or None.
        tolerance: see :func:`condition_build`.
        **build_kwargs: passed to :func:`~learner.construction.build_pft` (``start``,
            ``frames``, ``n_similar``, ...).

    Returns:
        The conditioned tube.

    Raises:
        TubeConstructionError: see :func:`build_pft` and :func:`condition_build`.
    """
    vias = list(via)
    if goal is not None:
        vias.append(ViaPoint(1.0, np.asarray(goal, dtype=np.float64)))
    build = build_pft(demos, env_new, variables, **build_kwargs)
    return condition_build(build, vias, tolerance=tolerance)


def support_radius(dim: int, significance: float = SUPPORT_SIGNIFICANCE) -> float:
    """The largest Mahalanobis distance of a point inside the tube's support.

    Args:
        dim: the tube's dimension d (2 or 3).
        significance: the tail probability left outside, in (0, 1).

    Returns:
        ``sqrt(chi2(1 - significance; d))`` [standard deviations]: 3.72 for d = 2 and 4.03
        for d = 3 at the default level.
    """
    from scipy.stats import chi2

    return float(np.sqrt(chi2.ppf(1.0 - significance, dim)))


def support_distances(tube: Tube, via: Sequence[ViaPoint]) -> list[float]:
    """The Mahalanobis distance of every via-point from the unconditioned tube at its phase.

    The tube's Gaussian at phase ``T`` is the linear interpolation of the two nearest steps'
    means and covariances (the same weights conditioning uses).

    Args:
        tube: the tube, before conditioning.
        via: the via-points (phases in [0, 1], points of the tube's dimension).

    Returns:
        Per via-point, ``sqrt((x - mu_T)^T C_T^-1 (x - mu_T))`` [standard deviations].

    Raises:
        TubeConstructionError: a via-point's phase or dimension is wrong.
    """
    n_steps, dim = tube.mean.shape
    mean = np.asarray(tube.mean, dtype=np.float64)
    cov = np.asarray(tube.covariance, dtype=np.float64)
    out = []
    for i, v in enumerate(via):
        v = _check_via(v, dim, f"via-point {i}")
        ws = _weights(v.phase, n_steps)
        mu = sum(w * mean[s] for s, w in ws)
        c = sum(w * cov[s] for s, w in ws)
        diff = v.point - np.asarray(mu)
        out.append(float(np.sqrt(diff @ np.linalg.solve(np.asarray(c), diff))))
    return out


def check_support(
    tube: Tube,
    via: Sequence[ViaPoint],
    names: Sequence[str] | None = None,
    *,
    significance: float = SUPPORT_SIGNIFICANCE,
) -> None:
    """Refuse via-points the demonstrations never came near.

    Conditioning can pull a tube through any point, but a point far outside the tube at its
    phase is one no demonstration showed: the conditioned tube would be an extrapolation,
    not the motion. A via-point is inside the support when its Mahalanobis distance from the
    unconditioned tube at its phase (:func:`support_distances`) is at most
    :func:`support_radius` (the ``1 - significance`` quantile of the distance of a point
    drawn from the tube there).

    Args:
        tube: the tube, before conditioning.
        via: the via-points.
        names: how each via-point is named in the message (e.g. ``--via 0.5,1,2``);
            default ``via-point i``.
        significance: see :func:`support_radius`.

    Raises:
        TubeConstructionError: naming the first via-point outside the support, its distance,
            the limit, and the tube's mean and standard deviation at that phase.
    """
    n_steps, dim = tube.mean.shape
    labels = list(names) if names is not None else [f"via-point {i}" for i in range(len(via))]
    limit = support_radius(dim, significance)
    for i, dist in enumerate(support_distances(tube, via)):
        if dist <= limit:
            continue
        ws = _weights(float(via[i].phase), n_steps)
        mu = sum(w * np.asarray(tube.mean)[s] for s, w in ws)
        c = sum(w * np.asarray(tube.covariance)[s] for s, w in ws)
        sd = float(np.sqrt(np.max(np.linalg.eigvalsh(np.asarray(c)))))
        where = ", ".join(f"{x:.4g}" for x in np.asarray(mu))
        raise TubeConstructionError(
            f"{labels[i]}: outside the demonstrations' support: the point is {dist:.3g} "
            f"standard deviations from the tube at phase {float(via[i].phase):g} (mean "
            f"[{where}], largest standard deviation {sd:.3g}); at most {limit:.3g} pass"
        )
