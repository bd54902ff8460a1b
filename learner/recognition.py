"""Recognise a demonstration by the likelihood of its path under each label's tube.

For every label of a training set, the tube is made *for the test demonstration's own scene*
(:meth:`~learner.demonstration.Demonstration.initial_environment`) with its start pinned to
the test's first effector sample, so every label is asked the same question: "had this motion
been demonstrated here, from here, how likely is this path?" (Section V.A of the paper).

**Score.** The test path is aligned to the tube mean by DTW (:func:`learner.dtw.dtw`). At each
tube step ``n`` the Gaussian log-density ``log N(x; mean_n, Sigma_n)`` of the test samples
matched to ``n`` is averaged, and the score is the *mean over the N tube steps*
(:func:`tube_log_likelihood`) [nats per step], the average log-density along the tube.

**Structure.** Contact changes are the motion's skeleton. A test whose number of key times
differs from the label's demonstrations', or whose contact flags at the key times differ,
cannot be that motion: its score is ``-inf`` with the reason. So is a label whose tube cannot
be made for the test's scene (it needs an object the test lacks) or whose own demonstrations
disagree (its variables cannot be identified); nothing raises for one bad label.

**Segment frames** (:mod:`learner.frame_choice`): with ``frames=True`` (default) each
label's segments get the frame its demonstrations agree best in, once, at construction
(:attr:`LabelModel.frames`); its tubes are made in those frames.

**Settings from the data** (:mod:`learner.model_selection`): unless given, each label's number
of similar demonstrations is chosen by cross-validation on its own demonstrations, and one
covariance floor for all labels by the sum of their cross-validated scores
(:func:`common_floor`), once, at construction (:attr:`LabelModel.settings`).

**Several patterns per label** (:mod:`learner.multimodel`): with ``split=True`` (default) each
label's set is split into patterns once, at construction; a label is scored by its best
sub-tube, and :attr:`Score.group` says which.

**Cache.** A tube depends on the label (and group), the initial states of the objects its
variables refer to, and the pinned start; tubes are cached on exactly these (an LRU of
``cache_size`` entries), so scoring several tests of the same scene and start, or re-scoring
one, makes each tube once.

Why the start is pinned and the score is a mean, not a sum: ``docs/learner.md``
(Recognition).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from learner.construction import DEFAULT_FLOOR_RATIO
from learner.demonstration import Demonstration, Environment
from learner.dtw import dtw
from learner.errors import LearnerError, UnknownLabel
from learner.frame_choice import FRAME_SIGNIFICANCE, choose_frames
from learner.frames import SegmentFrame, frame_objects
from learner.keytimes import contact_at_keys, key_time_table, key_times
from learner.model_selection import TubeSettings, select_tube_settings
from learner.motion_vars import (
    DEFAULT_ORIENTATION_THRESHOLD,
    DEFAULT_RELEVANCE,
    MotionVariable,
    identify_motion_variables,
    relevant_objects,
    scene_scale,
)
from learner.multimodel import DEFAULT_SPLIT_RATIO, make_multi_pft, split_patterns
from learner.similar import extract_relevant_states
from learner.tube import Tube

__all__ = [
    "LabelModel",
    "Recognizer",
    "Score",
    "common_floor",
    "scene_key",
    "structure_mismatch",
    "tube_log_likelihood",
]


_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class Score:
    """How well one label explains a test demonstration.

    Attributes:
        label: the label.
        log_likelihood: mean Gaussian log-density per tube step [nats], ``-inf`` when the
            label cannot explain the test.
        reason: why the score is ``-inf`` (empty otherwise).
        group: index of the best sub-tube (pattern) of the label, or None.
    """

    label: str
    log_likelihood: float
    reason: str = ""
    group: int | None = None


def tube_log_likelihood(tube: Tube, path: ArrayLike) -> float:
    """Mean over tube steps of the average log-density of the DTW-matched path samples.

    Args:
        tube: the tube (mean (N, d), covariance (N, d, d)).
        path: effector positions of the test, shape (n, d).

    Returns:
        The score [nats per step] (module docstring).

    Raises:
        LearnerError: the path's dimension differs from the tube's (DTW error).
    """
    x = np.asarray(path, dtype=np.float64)
    w = dtw(tube.mean, x).path
    n_steps, d = tube.mean.shape
    chol = np.linalg.cholesky(tube.covariance)
    log_det_half = np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)  # (N,)
    steps = w[:, 0]
    diff = x[w[:, 1]] - tube.mean[steps]  # (p, d)
    z = np.linalg.solve(chol[steps], diff[:, :, None])[:, :, 0]
    logpdf = -0.5 * (np.sum(z * z, axis=1) + d * _LOG_2PI) - log_det_half[steps]
    per_step = np.bincount(steps, weights=logpdf, minlength=n_steps) / np.bincount(
        steps, minlength=n_steps
    )
    return float(np.mean(per_step))


@dataclass(frozen=True)
class LabelModel:
    """What the recogniser knows about one label, computed once.

    Attributes:
        label: the label.
        demos: its demonstrations.
        variables: its motion variables (empty when ``error``).
        n_keys: number of key times of its demonstrations (0 when ``error``).
        contact: contact flag at each key, shape (K,).
        groups: the demonstrations of each pattern.
        scale: the scene scale L of all its demonstrations [data units].
        error: why the label cannot be used, or "".
        frames: the frame of every segment (:mod:`learner.frames`); empty: all ``keys``.
        settings: the floor and number of demonstrations chosen by cross-validation
            (:mod:`learner.model_selection`), or None.
    """

    label: str
    demos: list[Demonstration]
    variables: list[MotionVariable]
    n_keys: int
    contact: NDArray[np.int8]
    groups: list[list[Demonstration]]
    scale: float
    error: str = ""
    frames: list[SegmentFrame] = field(default_factory=list)
    settings: TubeSettings | None = None


@dataclass(frozen=True)
class _ModelOptions:
    """What a label model depends on besides its demonstrations (hashable)."""

    relevance: float
    orientation_threshold: float
    split: bool
    split_ratio: float
    frame_significance: float | None
    select: bool


def scene_key(
    label: str,
    variables: Sequence[MotionVariable],
    env: Environment,
    start: ArrayLike | None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> tuple[object, ...]:
    """A hashable key of what a label's tube depends on in a scene.

    A tube depends on the label, the initial states of the objects its motion variables and
    its segment frames refer to (not on the other objects of the scene) and the pinned start,
    so tubes for scenes that agree on those are made once.

    Args:
        label: the motion label.
        variables: the label's motion variables.
        env: the scene.
        start: the pinned effector start, shape (d,), or None.
        frames: the label's segment frames.
    """
    parts: list[object] = [label]
    for name in sorted(set(relevant_objects(variables)) | set(frame_objects(frames))):
        p = env.positions.get(name)
        o = env.orientations.get(name)
        parts.append(
            (
                name,
                None if p is None else tuple(np.asarray(p, dtype=float).ravel().tolist()),
                None if o is None else tuple(np.asarray(o, dtype=float).ravel().tolist()),
            )
        )
    parts.append(None if start is None else tuple(np.asarray(start, float).ravel().tolist()))
    return tuple(parts)


def structure_mismatch(model: LabelModel, demo: Demonstration, n_keys: int) -> str:
    """Why a test cannot be a motion of a label, whatever its path; "" when it can be.

    Args:
        model: the label.
        demo: the test demonstration.
        n_keys: its number of key times.

    Returns:
        The reason: the label is unusable, or the test's number of key times, its contact at
        the key times or its dimension differs from the label's demonstrations'; else "".
    """
    if model.error:
        return f"label unusable: {model.error}"
    if n_keys != model.n_keys:
        return (
            f"the test has {n_keys} key times (contact changes + first and last sample); "
            f"{model.label!r} demonstrations have {model.n_keys}"
        )
    test_contact = np.asarray(demo.contact, dtype=np.int8)[key_times(demo)]
    if not np.array_equal(test_contact, model.contact):
        return (
            f"contact at the key times is {test_contact.tolist()}; {model.label!r} "
            f"demonstrations have {model.contact.tolist()}"
        )
    if demo.dim != model.demos[0].dim:
        return f"the test is {demo.dim}-D, {model.label!r} is {model.demos[0].dim}-D"
    return ""


def common_floor(models: Sequence[LabelModel]) -> float | None:
    """The floor ratio that serves every label best on its own held-out demonstrations.

    Every label's cross-validation (:attr:`LabelModel.settings`) gives its mean held-out
    score for every floor of the grid, with its chosen number of demonstrations; the floor of
    the largest sum over the labels wins. One floor for all labels keeps their scores equally
    sharp: a label whose own demonstrations agree closely would otherwise get a narrow tube
    that outscores the others on any path that happens to lie near it (``docs/learner.md``,
    Choosing the floor and the demonstrations).

    Args:
        models: the label models.

    Returns:
        The floor as a fraction of each label's scene scale, or None when no label has
        cross-validated settings on a common grid.
    """
    rows = []
    grid = None
    for m in models:
        st = m.settings
        if st is None or m.error or not np.isfinite(st.scores).any():
            continue
        if grid is None:
            grid = st.floors
        elif st.floors.shape != grid.shape or not np.allclose(st.floors, grid):
            return None
        best = int(np.argmax(np.max(np.where(np.isfinite(st.scores), st.scores, -np.inf), axis=1)))
        rows.append(st.scores[best])
    if grid is None or not rows:
        return None
    total = np.sum(np.where(np.isfinite(rows), rows, -1e300), axis=0)
    return float(grid[int(np.argmax(total))])


class Recognizer:
    """Scores test demonstrations against the tubes of every label of a training set.

    Args:
        train: label -> its demonstrations.
        relevance: motion-variable threshold as a fraction of the scene scale.
        orientation_threshold: orientation threshold [rad].
        n_similar: similarly initialised demonstrations per tube; None: chosen per label by
            cross-validation (:mod:`learner.model_selection`), or ``min(D, 10)`` when
            ``cross_validate`` is False.
        split: split labels into patterns (:mod:`learner.multimodel`).
        split_ratio: split threshold (:data:`learner.multimodel.DEFAULT_SPLIT_RATIO`).
        pin_start: pin every tube's start to the test's first sample.
        floor_ratio: smallest tube standard deviation as a fraction of the scene scale; None:
            chosen by cross-validation, one floor for every label (:func:`common_floor`), or
            0.02 when ``cross_validate`` is False.
        cache_size: number of tubes kept.
        frames: choose every label's segment frames (:mod:`learner.frame_choice`); False:
            the paper's ``keys`` normalisation only.
        frame_significance: the level of the frame rule's test
            (:data:`learner.frame_choice.FRAME_SIGNIFICANCE`).
        cross_validate: choose what ``n_similar`` and ``floor_ratio`` leave open (None) by
            cross-validation on each label's own demonstrations.
        model_cache: a dict kept by the caller in which label models are looked up and
            stored, keyed by the label, the identity of its demonstration objects and the
            settings (leave-one-out experiments re-use the labels whose training set is the
            same in every fold); the caller keeps those demonstration objects alive as long
            as the dict, so that no identity is reused; None: no sharing.

    Raises:
        LearnerError: ``train`` is empty or a label has no demonstrations.
    """

    def __init__(
        self,
        train: Mapping[str, Sequence[Demonstration]],
        *,
        relevance: float = DEFAULT_RELEVANCE,
        orientation_threshold: float = DEFAULT_ORIENTATION_THRESHOLD,
        n_similar: int | None = None,
        split: bool = True,
        split_ratio: float = DEFAULT_SPLIT_RATIO,
        pin_start: bool = True,
        floor_ratio: float | None = None,
        cache_size: int = 256,
        frames: bool = True,
        frame_significance: float = FRAME_SIGNIFICANCE,
        cross_validate: bool = True,
        model_cache: dict[tuple[object, ...], LabelModel] | None = None,
    ) -> None:
        if not train:
            raise LearnerError("a recogniser needs at least one label with demonstrations")
        empty = sorted(k for k, v in train.items() if not v)
        if empty:
            raise LearnerError(f"labels without demonstrations: {empty}")
        self.n_similar = n_similar
        self.pin_start = pin_start
        self.floor_ratio = floor_ratio
        self.cross_validate = cross_validate
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[tuple[object, ...], list[Tube | LearnerError]] = OrderedDict()
        options = _ModelOptions(
            relevance, orientation_threshold, split, split_ratio,
            frame_significance if frames else None,
            cross_validate and (n_similar is None or floor_ratio is None),
        )  # fmt: skip
        self.models: dict[str, LabelModel] = {}
        for label, demos in train.items():
            key = (label, tuple(id(d) for d in demos), options)
            model = None if model_cache is None else model_cache.get(key)
            if model is None:
                model = self._model(label, list(demos), options)
                if model_cache is not None:
                    model_cache[key] = model
            self.models[label] = model
        self.chosen_floor: float | None = common_floor(list(self.models.values()))

    @staticmethod
    def _model(label: str, demos: list[Demonstration], o: _ModelOptions) -> LabelModel:
        try:
            scale = scene_scale(demos)
            table = key_time_table(demos)
            contact = contact_at_keys(demos, table)
            variables = identify_motion_variables(
                demos, o.relevance, orientation_threshold=o.orientation_threshold, scale=scale
            )
            frames: list[SegmentFrame] = []
            if o.frame_significance is not None and len(demos) >= 2:
                frames = choose_frames(
                    demos, variables, scale=scale, significance=o.frame_significance
                )
            groups = [demos]
            index_groups = [list(range(len(demos)))]
            if o.split and len(demos) >= 3:
                sp = split_patterns(
                    demos, variables, split_ratio=o.split_ratio, scale=scale, frames=frames or None
                )
                groups = [[demos[i] for i in g] for g in sp.groups]
                index_groups = sp.groups
            settings = None
            if o.select:
                settings = select_tube_settings(
                    demos, variables, groups=index_groups, frames=frames or None, scale=scale
                )
        except LearnerError as exc:
            return LabelModel(label, demos, [], 0, np.zeros(0, np.int8), [demos], 1.0, str(exc))
        return LabelModel(
            label, demos, variables, table.shape[1], contact, groups, scale, "", frames, settings
        )

    def settings_of(self, label: str) -> tuple[int | None, float]:
        """The number of similar demonstrations and the floor ratio the tubes of a label use.

        Explicit constructor arguments win; then the cross-validated choices: the label's own
        number of demonstrations and the floor common to every label
        (:attr:`chosen_floor`); then the tube maker's defaults (``min(D, 10)`` and
        :data:`~learner.construction.DEFAULT_FLOOR_RATIO`).

        Raises:
            UnknownLabel: ``label`` is not one of :attr:`labels`.
        """
        if label not in self.models:
            raise UnknownLabel(label, self.labels, known="labels")
        chosen = self.models[label].settings
        n_similar = self.n_similar
        if n_similar is None and chosen is not None:
            n_similar = chosen.n_similar
        floor = self.floor_ratio
        if floor is None:
            floor = self.chosen_floor if self.chosen_floor is not None else DEFAULT_FLOOR_RATIO
        return n_similar, float(floor)

    def clear_cache(self) -> None:
        """Forget every cached tube."""
        self._cache.clear()

    @property
    def labels(self) -> list[str]:
        """The labels, in training-set order."""
        return list(self.models)

    def tubes(
        self, label: str, env: Environment, start: ArrayLike | None
    ) -> list[Tube | LearnerError]:
        """The (cached) sub-tubes of ``label`` for a scene and start.

        Args:
            label: one of :attr:`labels`.
            env: the scene.
            start: the pinned start, shape (d,), or None.

        Returns:
            One tube (or the error that prevented it) per pattern group; a tube's
            ``environment`` holds the relevant objects only (what the cache is keyed on).

        Raises:
            UnknownLabel: ``label`` is not one of :attr:`labels`.
            LearnerError: the label itself is unusable.
        """
        if label not in self.models:
            raise UnknownLabel(label, self.labels, known="labels")
        model = self.models[label]
        if model.error:
            raise LearnerError(model.error)
        key = self._cache_key(model, env, start)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        try:
            relevant = extract_relevant_states(env, model.variables, model.frames)
        except LearnerError as exc:
            return [exc for _ in model.groups]
        n_similar, floor = self.settings_of(label)
        tubes = make_multi_pft(
            model.groups,
            relevant,
            model.variables,
            start=start,
            n_similar=n_similar,
            scale=model.scale,
            floor_ratio=floor,
            frames=model.frames or None,
        )
        self._cache[key] = tubes
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return tubes

    @staticmethod
    def _cache_key(
        model: LabelModel, env: Environment, start: ArrayLike | None
    ) -> tuple[object, ...]:
        return scene_key(model.label, model.variables, env, start, model.frames)

    def _score_label(self, model: LabelModel, demo: Demonstration, n_keys: int) -> Score:
        why = structure_mismatch(model, demo, n_keys)
        if why:
            return Score(model.label, -np.inf, why)
        start = demo.effector[0] if self.pin_start else None
        tubes = self.tubes(model.label, demo.initial_environment(), start)
        best = Score(model.label, -np.inf, "no tube could be made")
        reasons = []
        for g, t in enumerate(tubes):
            if isinstance(t, LearnerError):
                reasons.append(str(t))
                continue
            ll = tube_log_likelihood(t, demo.effector)
            if ll > best.log_likelihood:
                best = Score(model.label, ll, "", g)
        if best.log_likelihood == -np.inf and reasons:
            best = Score(model.label, -np.inf, "; ".join(dict.fromkeys(reasons)))
        return best

    def scores(self, demo: Demonstration) -> list[Score]:
        """Every label's score for a test demonstration, best first.

        Args:
            demo: the test demonstration.

        Returns:
            One :class:`Score` per label, sorted by decreasing log-likelihood (ties and
            ``-inf`` in training-set order).
        """
        try:
            n_keys = len(key_times(demo))
        except LearnerError as exc:
            return [Score(m.label, -np.inf, f"test unusable: {exc}") for m in self.models.values()]
        out = [self._score_label(m, demo, n_keys) for m in self.models.values()]
        order = sorted(range(len(out)), key=lambda i: (-out[i].log_likelihood, i))
        return [out[i] for i in order]

    def classify(self, demo: Demonstration) -> str:
        """The best label for a test demonstration.

        Raises:
            LearnerError: no label can explain the test (every score is ``-inf``); the
                message lists each label's reason.
        """
        ranked = self.scores(demo)
        if ranked[0].log_likelihood == -np.inf:
            why = "; ".join(f"{s.label}: {s.reason}" for s in ranked)
            raise LearnerError(f"no label explains demonstration {demo.name!r}: {why}")
        return ranked[0].label
