"""The Gaussian-mixture baseline of Muhlig et al. as Dong & Williams ran it (Section V.B).

The paper compares probabilistic flow tubes with the task-space GMMs of Muhlig et al.: the
demonstrations are aligned in time with dynamic time warping and summarised by a Gaussian
mixture fitted by expectation maximisation, the number of components chosen by the Bayesian
information criterion. Muhlig's method assumes the kind of motion is known; for the comparison
the paper used its own motion-variable identification and normalised every trajectory to the
right start and end points before fitting the GMM. This module does exactly that:

1. the training demonstrations of a label are normalised to the test's environment by the
   tube maker itself (:func:`learner.construction.build_pft`) with the label analysis of the PFT
   :class:`~learner.recognition.Recognizer` (motion variables of Algorithm 2, pattern groups
   of :mod:`learner.multimodel`), then the similar initial conditions and the segment-wise
   scale/rotate of Algorithm 3, lines 1-3, with the test's first effector sample as the pinned
   start: both methods see exactly the same normalised demonstrations;
2. the normalised effector paths are aligned in time like Muhlig: each is warped by DTW onto
   the running DTW mean of Algorithm 3 (lines 4-11, :attr:`learner.construction.PftBuild.aligned`),
   which gives every demonstration the same N samples, so every demonstration weighs the
   same (at most :attr:`GMMConfig.max_steps` evenly spaced steps of each enter the fit);
3. a full-covariance GMM is fitted by EM (:func:`fit_gmm`: k-means++ start, covariance
   regularisation, log-sum-exp responsibilities, a fixed seed) on the *spatial* coordinates
   of all aligned samples, for every number of components in
   :attr:`GMMConfig.components` (default 1..8), and the one of lowest BIC is kept
   (:func:`select_gmm`);
4. a test demonstration is scored under each label's GMM by the mean log-likelihood per
   sample of its effector path (a label split into patterns takes its best pattern); the
   label of highest score wins (:class:`GMMRecognizer`).

For reproducing a motion (the LASA reproduction error), a GMM over (aligned time, position)
is fitted the same way and Gaussian mixture regression gives the expected position at every
step (:meth:`GMMRecognizer.reproduce`, :func:`gmr`), which is how Muhlig et al. reproduce.

EM, per iteration, for data ``x`` (n, d) and K components:

- E step: ``log r_ik = log w_k + log N(x_i; mu_k, Sigma_k) - logsumexp_k(...)``, with the
  normal density evaluated through the Cholesky factor of ``Sigma_k``;
- M step: ``N_k = sum_i r_ik``, ``w_k = N_k / n``, ``mu_k = sum_i r_ik x_i / N_k``,
  ``Sigma_k = sum_i r_ik (x_i - mu_k)(x_i - mu_k)^T / N_k + reg I`` with
  ``reg = reg_covar * trace(cov(x)) / d`` (a floor relative to the data's own spread); a
  component left with no weight is restarted on the sample the mixture explains worst;
- stop when the mean log-likelihood per sample improves by less than ``tol``.

The E and M steps are compiled with numba (``cache=True``, like :mod:`learner.dtw`).

BIC = ``-2 log L + p ln n`` with ``p = (K - 1) + K d + K d (d + 1) / 2`` free parameters.

What a density over space cannot see (Fig. 6), why the floor is relative and how fast a BIC
sweep is: ``docs/learner.md`` (The GMM baseline).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from learner.construction import PftBuild, build_pft
from learner.covariance import check_covariances
from learner.demonstration import Demonstration, Environment, FloatArray
from learner.errors import LearnerError, UnknownLabel
from learner.keytimes import key_times
from learner.motion_vars import DEFAULT_RELEVANCE, MotionVariable
from learner.recognition import LabelModel as RecognizerModel
from learner.recognition import Recognizer, Score, scene_key, structure_mismatch

__all__ = [
    "BICSelection",
    "EMFit",
    "GMMConfig",
    "GMMError",
    "GMMRecognizer",
    "GaussianMixture",
    "GroupModel",
    "fit_gmm",
    "gmr",
    "select_gmm",
]

_LOG_2PI = float(np.log(2.0 * np.pi))


class GMMError(LearnerError):
    """Invalid input to the GMM baseline (shapes, values, too little data)."""


def _as_data(x: ArrayLike, name: str = "x") -> FloatArray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GMMError(f"{name} is not a numeric array: {exc}") from exc
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise GMMError(f"{name} has shape {arr.shape}, expected (n, d) with n, d >= 1")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise GMMError(
            f"{name} (shape {arr.shape}) holds a non-finite value at sample {bad[0]}, "
            f"coordinate {bad[1]}"
        )
    return arr


@dataclass(frozen=True)
class GaussianMixture:
    """A mixture of K full-covariance Gaussians in d dimensions.

    Attributes:
        weights: mixing weights, shape (K,), positive, summing to 1.
        means: component means, shape (K, d).
        covariances: component covariances, shape (K, d, d), symmetric positive definite
            (:func:`learner.covariance.check_covariances`).
    """

    weights: FloatArray
    means: FloatArray
    covariances: FloatArray
    _chol: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=np.float64)
        mu = np.asarray(self.means, dtype=np.float64)
        cov = np.asarray(self.covariances, dtype=np.float64)
        if mu.ndim != 2:
            raise GMMError(f"means has shape {mu.shape}, expected (K, d)")
        k, d = mu.shape
        if w.shape != (k,):
            raise GMMError(f"weights has shape {w.shape}, expected ({k},)")
        if cov.shape != (k, d, d):
            raise GMMError(f"covariances has shape {cov.shape}, expected ({k}, {d}, {d})")
        if not (np.isfinite(w).all() and np.isfinite(mu).all() and np.isfinite(cov).all()):
            raise GMMError("weights, means and covariances must be finite")
        if (w <= 0).any() or abs(w.sum() - 1.0) > 1e-8:
            raise GMMError(f"weights must be positive and sum to 1, got {w.tolist()}")
        check_covariances(cov, "covariances", GMMError)
        chol = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", mu)
        object.__setattr__(self, "covariances", cov)
        object.__setattr__(self, "_chol", chol)

    @property
    def n_components(self) -> int:
        """Number of components K."""
        return int(self.means.shape[0])

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.means.shape[1])

    @property
    def n_parameters(self) -> int:
        """Free parameters: (K - 1) weights, K d means, K d (d + 1) / 2 covariance entries."""
        k, d = self.n_components, self.dim
        return (k - 1) + k * d + k * d * (d + 1) // 2

    def component_log_pdf(self, x: ArrayLike) -> FloatArray:
        """``log w_k + log N(x_i; mu_k, Sigma_k)`` for every sample and component.

        Args:
            x: samples, shape (n, d).

        Returns:
            Shape (n, K).
        """
        data = _as_data(x)
        if data.shape[1] != self.dim:
            raise GMMError(f"x has shape {data.shape}, expected (n, {self.dim})")
        return _weighted_log_pdf(data, self.weights, self.means, self._chol)

    def log_pdf(self, x: ArrayLike) -> FloatArray:
        """Log density of the mixture at every sample, shape (n,), for x of shape (n, d)."""
        return _logsumexp(self.component_log_pdf(x))

    def mean_log_likelihood(self, x: ArrayLike) -> float:
        """Mean log density per sample of x, shape (n, d)."""
        return float(np.mean(self.log_pdf(x)))

    def bic(self, x: ArrayLike) -> float:
        """Bayesian information criterion ``-2 log L + p ln n`` on data x, shape (n, d)."""
        lp = self.log_pdf(x)
        return float(-2.0 * lp.sum() + self.n_parameters * np.log(lp.shape[0]))


@dataclass(frozen=True)
class EMFit:
    """The result of one EM fit.

    Attributes:
        model: the fitted mixture.
        log_likelihood: total log-likelihood of the data under ``model``.
        n_iter: EM iterations run.
        converged: the improvement fell below the tolerance before ``max_iter``.
        bic: the model's BIC on the data it was fitted to.
    """

    model: GaussianMixture
    log_likelihood: float
    n_iter: int
    converged: bool
    bic: float


@njit(cache=True, nogil=True)
def _logsumexp(a: FloatArray) -> FloatArray:
    """Row-wise log-sum-exp of a, shape (n, K) -> (n,)."""
    n, k = a.shape
    out = np.empty(n)
    for i in range(n):
        m = a[i, 0]
        for j in range(1, k):
            m = max(m, a[i, j])
        s = 0.0
        for j in range(k):
            s += np.exp(a[i, j] - m)
        out[i] = m + np.log(s)
    return out


@njit(cache=True, nogil=True)
def _weighted_log_pdf(x: FloatArray, w: FloatArray, mu: FloatArray, chol: FloatArray) -> FloatArray:
    """``log w_k + log N(x_i; mu_k, L_k L_k^T)`` for x (n, d), chol (K, d, d) -> (n, K).

    The Mahalanobis distance is ``|z|^2`` with ``L z = x - mu`` solved by forward substitution.
    """
    n, d = x.shape
    k = mu.shape[0]
    out = np.empty((n, k))
    z = np.empty(d)
    for j in range(k):
        half_logdet = 0.0
        for r in range(d):
            half_logdet += np.log(chol[j, r, r])
        c0 = np.log(w[j]) - 0.5 * d * _LOG_2PI - half_logdet
        for i in range(n):
            maha = 0.0
            for r in range(d):
                v = x[i, r] - mu[j, r]
                for c in range(r):
                    v -= chol[j, r, c] * z[c]
                z[r] = v / chol[j, r, r]
                maha += z[r] * z[r]
            out[i, j] = c0 - 0.5 * maha
    return out


@njit(cache=True, nogil=True)
def _e_step(
    x: FloatArray, w: FloatArray, mu: FloatArray, chol: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Responsibilities (n, K) and per-sample log density (n,) (log-sum-exp of the joint)."""
    comp = _weighted_log_pdf(x, w, mu, chol)
    lse = _logsumexp(comp)
    n, k = comp.shape
    for i in range(n):
        for j in range(k):
            comp[i, j] = np.exp(comp[i, j] - lse[i])
    return comp, lse


@njit(cache=True, nogil=True)
def _m_step(
    x: FloatArray, resp: FloatArray, reg: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weights (K,), means (K, d) and covariances (K, d, d) + reg I from responsibilities."""
    n, d = x.shape
    k = resp.shape[1]
    nk = np.zeros(k)
    mu = np.zeros((k, d))
    for i in range(n):
        for j in range(k):
            nk[j] += resp[i, j]
            for r in range(d):
                mu[j, r] += resp[i, j] * x[i, r]
    for j in range(k):
        for r in range(d):
            mu[j, r] /= nk[j]
    cov = np.zeros((k, d, d))
    diff = np.empty(d)
    for i in range(n):
        for j in range(k):
            for r in range(d):
                diff[r] = x[i, r] - mu[j, r]
            for r in range(d):
                for c in range(r + 1):
                    cov[j, r, c] += resp[i, j] * diff[r] * diff[c]
    for j in range(k):
        for r in range(d):
            for c in range(r + 1):
                v = cov[j, r, c] / nk[j]
                cov[j, r, c] = v
                cov[j, c, r] = v
            cov[j, r, r] += reg
    return nk / n, mu, cov


def _kmeans_pp(x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
    """k-means++ seeding: k centres, each drawn with probability ~ squared distance."""
    n = x.shape[0]
    centres = np.empty((k, x.shape[1]))
    centres[0] = x[rng.integers(n)]
    d2 = ((x - centres[0]) ** 2).sum(axis=1)
    for j in range(1, k):
        total = d2.sum()
        idx = int(rng.integers(n)) if total <= 0.0 else int(rng.choice(n, p=d2 / total))
        centres[j] = x[idx]
        d2 = np.minimum(d2, ((x - centres[j]) ** 2).sum(axis=1))
    return centres


def fit_gmm(
    x: ArrayLike,
    n_components: int,
    *,
    seed: int = 0,
    max_iter: int = 300,
    tol: float = 1e-3,
    reg_covar: float = 1e-3,
    n_init: int = 1,
) -> EMFit:
    """Fit a full-covariance Gaussian mixture by expectation maximisation.

    Args:
        x: data, shape (n, d), finite, n >= n_components.
        n_components: K >= 1.
        seed: seed of the k-means++ start (the fit is deterministic per seed).
        max_iter: maximum EM iterations per start.
        tol: stop when the mean log-likelihood per sample improves by less than this.
        reg_covar: covariance floor relative to the data's mean variance
            (``reg = reg_covar * trace(cov(x)) / d`` is added to every diagonal).
        n_init: number of k-means++ starts; the fit of highest likelihood is kept.

    Returns:
        The fit (model, log-likelihood, iterations, convergence, BIC).

    Raises:
        GMMError: bad data or arguments.
    """
    data = _as_data(x)
    n, d = data.shape
    if isinstance(n_components, bool) or not isinstance(n_components, int | np.integer):
        raise GMMError(f"n_components must be an int, got {n_components!r}")
    if n_components < 1 or n_components > n:
        raise GMMError(f"n_components must be in [1, n = {n}], got {n_components}")
    if max_iter < 1 or n_init < 1:
        raise GMMError(f"max_iter and n_init must be >= 1, got {max_iter} and {n_init}")
    if not (tol > 0 and reg_covar > 0):
        raise GMMError(f"tol and reg_covar must be > 0, got {tol} and {reg_covar}")
    spread = float(np.trace(np.atleast_2d(np.cov(data.T, bias=True)))) / d if n > 1 else 0.0
    reg = reg_covar * (spread if spread > 0 else 1.0)
    rng = np.random.default_rng(seed)
    best: EMFit | None = None
    k = int(n_components)
    for _ in range(n_init):
        centres = _kmeans_pp(data, k, rng)
        labels = np.argmin(((data[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
        resp = np.zeros((n, k))
        resp[np.arange(n), labels] = 1.0
        resp = _fix_empty(data, resp, None)
        w, mu, cov = _m_step(data, resp, reg)
        prev = -np.inf
        converged = False
        n_iter = 0
        for n_iter in range(1, max_iter + 1):  # noqa: B007 (the count is reported)
            chol = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
            resp, lse = _e_step(data, w, mu, chol)
            mean_ll = float(lse.mean())
            resp = _fix_empty(data, resp, lse)
            w, mu, cov = _m_step(data, resp, reg)
            if mean_ll - prev < tol:
                converged = True
                break
            prev = mean_ll
        model = GaussianMixture(w / w.sum(), mu, cov)
        ll = float(model.log_pdf(data).sum())
        fit = EMFit(model, ll, n_iter, converged, -2.0 * ll + model.n_parameters * np.log(n))
        if best is None or fit.log_likelihood > best.log_likelihood:
            best = fit
    if best is None:  # unreachable: n_init >= 1 was checked
        raise GMMError("no EM start was run")
    return best


def _fix_empty(x: FloatArray, resp: FloatArray, lse: FloatArray | None) -> FloatArray:
    """Restart components that hold (almost) no responsibility on the worst-explained samples."""
    nk = resp.sum(axis=0)
    empty = np.flatnonzero(nk < 1e-6 * x.shape[0] + 1e-12)
    if empty.size == 0:
        return resp
    resp = resp.copy()
    # samples ordered from worst explained (lowest density) or, at the start, far from the mean
    score = lse if lse is not None else -((x - x.mean(axis=0)) ** 2).sum(axis=1)
    order = np.argsort(score, kind="stable")
    per = max(1, x.shape[0] // (4 * resp.shape[1]))
    for slot, j in enumerate(empty):
        take = order[slot * per : (slot + 1) * per]
        resp[take] = 0.0
        resp[take, j] = 1.0
    return resp


@dataclass(frozen=True)
class BICSelection:
    """The mixture chosen by BIC and the criterion of every candidate.

    Attributes:
        best: the fit of lowest BIC.
        bic: number of components -> BIC (only counts that could be fitted).
    """

    best: EMFit
    bic: dict[int, float]


def select_gmm(
    x: ArrayLike,
    components: Sequence[int] = tuple(range(1, 9)),
    *,
    seed: int = 0,
    max_iter: int = 300,
    tol: float = 1e-3,
    reg_covar: float = 1e-3,
    n_init: int = 1,
) -> BICSelection:
    """Fit one GMM per number of components and keep the one of lowest BIC.

    Args:
        x: data, shape (n, d).
        components: the numbers of components to try (each >= 1; counts above n are skipped).
        seed: seed of every fit (see :func:`fit_gmm`).
        max_iter: see :func:`fit_gmm`.
        tol: see :func:`fit_gmm`.
        reg_covar: see :func:`fit_gmm`.
        n_init: see :func:`fit_gmm`.

    Returns:
        The selection.

    Raises:
        GMMError: bad data, or no count in ``components`` that fits the data.
    """
    data = _as_data(x)
    counts = sorted({int(k) for k in components})
    if not counts or counts[0] < 1:
        raise GMMError(f"components must be positive integers, got {list(components)}")
    fits: dict[int, EMFit] = {}
    for k in counts:
        if k > data.shape[0]:
            continue
        fits[k] = fit_gmm(
            data, k, seed=seed, max_iter=max_iter, tol=tol, reg_covar=reg_covar, n_init=n_init
        )
    if not fits:
        raise GMMError(f"no count in {counts} is <= the {data.shape[0]} samples")
    best_k = min(fits, key=lambda k: (fits[k].bic, k))
    return BICSelection(fits[best_k], {k: f.bic for k, f in fits.items()})


def gmr(model: GaussianMixture, inputs: ArrayLike, n_in: int) -> FloatArray:
    """Gaussian mixture regression: the conditional mean of the last dims given the first.

    For a mixture over ``z = (u, v)`` with ``u`` the first ``n_in`` coordinates, returns
    ``E[v | u] = sum_k h_k(u) (mu_v,k + S_vu,k S_uu,k^-1 (u - mu_u,k))`` with ``h_k(u)`` the
    posterior of component k given ``u`` alone.

    Args:
        model: mixture of dimension d > n_in.
        inputs: values of ``u``, shape (n, n_in).
        n_in: number of input coordinates (>= 1).

    Returns:
        Conditional means of ``v``, shape (n, d - n_in).

    Raises:
        GMMError: ``n_in`` out of range or inputs of the wrong shape.
    """
    d = model.dim
    if not 1 <= n_in < d:
        raise GMMError(f"n_in must be in [1, {d - 1}] for a {d}-D mixture, got {n_in}")
    u = _as_data(inputs, "inputs")
    if u.shape[1] != n_in:
        raise GMMError(f"inputs have shape {u.shape}, expected (n, {n_in})")
    mu_u = model.means[:, :n_in]
    s_uu = model.covariances[:, :n_in, :n_in]
    s_vu = model.covariances[:, n_in:, :n_in]
    marginal = GaussianMixture(model.weights, mu_u, s_uu)
    comp = marginal.component_log_pdf(u)  # (n, K)
    h = np.exp(comp - _logsumexp(comp)[:, None])
    gain = np.linalg.solve(s_uu, np.swapaxes(s_vu, 1, 2))  # (K, n_in, d - n_in): S_uu^-1 S_uv
    out = np.zeros((u.shape[0], d - n_in))
    for k in range(model.n_components):
        cond = model.means[k, n_in:] + (u - mu_u[k]) @ gain[k]
        out += h[:, k : k + 1] * cond
    return out


@dataclass(frozen=True)
class GMMConfig:
    """Settings of the GMM baseline.

    The motion-variable and normalisation settings are handed to the PFT
    :class:`~learner.recognition.Recognizer` whose label analysis (variables, key structure,
    pattern groups) the baseline shares, so both methods see the same normalised data.

    Attributes:
        components: numbers of components tried; BIC picks one (default 1..8).
        seed: seed of every EM fit.
        reg_covar: covariance floor relative to the data's mean variance (see :func:`fit_gmm`).
        tol: EM stopping tolerance on the mean log-likelihood per sample.
        max_iter: EM iterations per fit.
        n_init: k-means++ starts per fit.
        max_steps: at most this many aligned steps per demonstration enter a fit, evenly
            spaced over the tube (all N when N is smaller); every demonstration keeps the same
            weight, and EM's cost stays bounded on long demonstrations (LASA has 1000 samples).
        relevance: motion-variable threshold, as a fraction of the scene scale (the PFT's).
        n_similar: similarly initialised demonstrations per model (None: the number the PFT
            recogniser chose for the label by cross-validation, else the tube maker's
            default ``min(D, 10)``).
        split: split a label into patterns (:mod:`learner.multimodel`) and score it by its
            best pattern, as the PFT recogniser does.
        pin_start: normalise to the test's first effector sample as well as its scene (as the
            PFT recogniser does), so the model starts where the test starts.
        cache_size: number of (label, scene, start) normalisations kept for re-use.
    """

    components: tuple[int, ...] = tuple(range(1, 9))
    seed: int = 0
    reg_covar: float = 1e-3
    tol: float = 1e-3
    max_iter: int = 300
    n_init: int = 1
    max_steps: int = 60
    relevance: float = DEFAULT_RELEVANCE
    n_similar: int | None = None
    split: bool = True
    pin_start: bool = True
    cache_size: int = 64


@dataclass(frozen=True)
class GroupModel:
    """The GMM of one pattern group of a label for one scene, with what it was made from.

    Attributes:
        label: the motion label.
        group: index of the pattern group (0 when the label is one pattern).
        build: the tube maker's normalisation and DTW alignment of the group's demonstrations
            (``build.aligned``, shape (k, N, d), holds the samples the GMM was fitted to).
        selection: the BIC selection; ``selection.best.model`` is the GMM.
    """

    label: str
    group: int
    build: PftBuild
    selection: BICSelection

    @property
    def gmm(self) -> GaussianMixture:
        """The mixture of lowest BIC."""
        return self.selection.best.model


class GMMRecognizer:
    """Recognise a demonstration by its likelihood under each label's GMM (Section V.B).

    Same interface as the PFT :class:`~learner.recognition.Recognizer`: construct with the
    training sets, then :meth:`scores` (a list of :class:`~learner.recognition.Score`, best
    first) or :meth:`classify` a demonstration. Models are made for the test's own scene (and
    start), as the tubes are; a test whose contact structure differs from a label's scores
    ``-inf`` for it, with the reason.

    Args:
        train: label -> its training demonstrations.
        config: the baseline's settings.
        analysis: a PFT recogniser already trained on the same sets with the same settings,
            whose label analysis is reused (saves identifying variables and splitting
            patterns twice); made here when None.

    Raises:
        LearnerError: no labels, an empty set, or ``analysis`` trained on other labels.
    """

    def __init__(
        self,
        train: Mapping[str, Sequence[Demonstration]],
        config: GMMConfig | None = None,
        *,
        analysis: Recognizer | None = None,
    ) -> None:
        self.config = config or GMMConfig()
        c = self.config
        if analysis is None:
            analysis = Recognizer(
                train,
                relevance=c.relevance,
                n_similar=c.n_similar,
                split=c.split,
                pin_start=c.pin_start,
            )
        elif sorted(analysis.labels) != sorted(train):
            raise GMMError(
                f"the analysis recogniser has labels {sorted(analysis.labels)}, the training "
                f"sets {sorted(train)}"
            )
        self._models: dict[str, RecognizerModel] = dict(analysis.models)
        self._cache: OrderedDict[tuple[object, ...], list[PftBuild | LearnerError]] = OrderedDict()

    @property
    def labels(self) -> list[str]:
        """The labels, in training-set order."""
        return list(self._models)

    def variables(self, label: str) -> list[MotionVariable]:
        """The motion variables identified for ``label``."""
        return list(self._label(label).variables)

    def _label(self, label: str) -> RecognizerModel:
        if label not in self._models:
            raise UnknownLabel(label, sorted(self._models), known="trained labels")
        m = self._models[label]
        if m.error:
            raise GMMError(f"label {label!r} is unusable: {m.error}")
        return m

    def _fit(self, x: FloatArray) -> BICSelection:
        c = self.config
        return select_gmm(
            x, c.components, seed=c.seed, max_iter=c.max_iter, tol=c.tol,
            reg_covar=c.reg_covar, n_init=c.n_init,
        )  # fmt: skip

    def _cache_key(
        self, m: RecognizerModel, env: Environment, start: ArrayLike | None
    ) -> tuple[object, ...]:
        """A build depends on the label, its relevant objects' initial states and the start."""
        return scene_key(m.label, m.variables, env, start, m.frames)

    def _builds(
        self, label: str, env: Environment, start: ArrayLike | None
    ) -> list[PftBuild | LearnerError]:
        """Per pattern group, the tube maker's build for the scene (an LRU cache of them)."""
        m = self._label(label)
        key = self._cache_key(m, env, start)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        out: list[PftBuild | LearnerError] = []
        chosen = self.config.n_similar
        if chosen is None and m.settings is not None:
            chosen = m.settings.n_similar  # the PFT's cross-validated choice
        for g in m.groups:
            k = None if chosen is None else min(chosen, len(g))
            try:
                out.append(
                    build_pft(
                        g, env, m.variables, k, start=start, scale=m.scale, label=label,
                        min_demos=1, frames=m.frames or None,
                    )
                )  # fmt: skip
            except LearnerError as exc:
                out.append(exc)
        self._cache[key] = out
        while len(self._cache) > self.config.cache_size:
            self._cache.popitem(last=False)
        return out

    def _steps(self, n_steps: int) -> NDArray[np.intp]:
        if n_steps <= self.config.max_steps:
            return np.arange(n_steps)
        return np.linspace(0, n_steps - 1, self.config.max_steps).round().astype(np.intp)

    def models(
        self, label: str, env: Environment, start: ArrayLike | None = None
    ) -> list[GroupModel | LearnerError]:
        """Normalise each pattern group of ``label`` to ``env`` (and ``start``), align, fit.

        Args:
            label: a trained label.
            env: the scene to normalise to.
            start: the effector start to pin, shape (d,), or None.

        Returns:
            Per pattern group, its model, or the error that prevented it.

        Raises:
            UnknownLabel: ``label`` was not trained.
            GMMError: the label's own demonstrations could not be analysed.
        """
        out: list[GroupModel | LearnerError] = []
        for g, b in enumerate(self._builds(label, env, start)):
            if isinstance(b, LearnerError):
                out.append(b)
                continue
            aligned = b.aligned[:, self._steps(b.aligned.shape[1])]
            out.append(GroupModel(label, g, b, self._fit(aligned.reshape(-1, aligned.shape[2]))))
        return out

    def reproduce(
        self, label: str, env: Environment, start: ArrayLike | None = None, group: int = 0
    ) -> FloatArray:
        """The baseline's reproduction of a motion: Muhlig's GMM + GMR over aligned time.

        A GMM is fitted (BIC over :attr:`GMMConfig.components`) to ``(s, x)`` where ``x`` are
        the aligned, normalised samples of the group and ``s = L n / (N - 1)`` is the tube step
        ``n`` scaled to the scene scale ``L`` (so time and space weigh alike); the path is the
        regression ``E[x | s]`` at every step.

        Args:
            label: a trained label.
            env: the scene.
            start: the pinned start, shape (d,), or None.
            group: the pattern group.

        Returns:
            The reproduced path, shape (N, d).

        Raises:
            GMMError: unknown group, or the group's model could not be made.
        """
        builds = self._builds(label, env, start)
        if not 0 <= group < len(builds):
            raise GMMError(f"label {label!r} has {len(builds)} pattern group(s), not {group}")
        b = builds[group]
        if isinstance(b, LearnerError):
            raise GMMError(f"label {label!r}, group {group}: {b}") from b
        k, n_steps, d = b.aligned.shape
        steps = self._steps(n_steps)
        s = b.scale * steps / max(n_steps - 1, 1)
        x = b.aligned[:, steps].reshape(-1, d)
        z = np.column_stack([np.tile(s, k), x])
        model = self._fit(z).best.model
        s_all = b.scale * np.arange(n_steps) / max(n_steps - 1, 1)
        return gmr(model, s_all[:, None], 1)

    def _score_label(self, label: str, demo: Demonstration, n_keys: int) -> Score:
        why = structure_mismatch(self._models[label], demo, n_keys)
        if why:
            return Score(label, -np.inf, why)
        start = demo.effector[0] if self.config.pin_start else None
        best = Score(label, -np.inf, "no model could be made")
        reasons = []
        for gm in self.models(label, demo.initial_environment(), start):
            if isinstance(gm, LearnerError):
                reasons.append(str(gm))
                continue
            ll = gm.gmm.mean_log_likelihood(demo.effector)
            if ll > best.log_likelihood:
                best = Score(label, ll, "", gm.group)
        if best.log_likelihood == -np.inf and reasons:
            best = Score(label, -np.inf, "; ".join(dict.fromkeys(reasons)))
        return best

    def scores(self, demo: Demonstration) -> list[Score]:
        """Every label's score for a test demonstration, best first.

        The score is the mean log-likelihood per sample of the test's effector path under the
        label's GMM made for the test's scene [log of 1/units^d]; a label with several
        patterns takes its best.

        Args:
            demo: the test demonstration.

        Returns:
            One :class:`~learner.recognition.Score` per label, by decreasing score (ties and
            ``-inf`` in training-set order).
        """
        try:
            n_keys = len(key_times(demo))
        except LearnerError as exc:
            return [Score(k, -np.inf, f"test unusable: {exc}") for k in self._models]
        out = [self._score_label(k, demo, n_keys) for k in self._models]
        order = sorted(range(len(out)), key=lambda i: (-out[i].log_likelihood, i))
        return [out[i] for i in order]

    def classify(self, demo: Demonstration) -> str:
        """The best label for a test demonstration.

        Raises:
            LearnerError: no label can explain the test (every score is ``-inf``).
        """
        ranked = self.scores(demo)
        if ranked[0].log_likelihood == -np.inf:
            why = "; ".join(f"{r.label}: {r.reason}" for r in ranked)
            raise GMMError(f"no label explains demonstration {demo.name!r}: {why}")
        return ranked[0].label
