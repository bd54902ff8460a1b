"""IDENTIFYMOTIONVARS, Algorithm 2 of Dong & Williams (ICRA 2011): what a motion preserves.

At every key time (first sample, each contact change, last sample; :mod:`learner.keytimes`)
the candidates of Algorithm 2 are formed across the D demonstrations of one motion:

* ``abs`` (lines 11-13): the effector's position ``x_eff(alpha_i)``;
* ``relobj`` (lines 14-16): ``x_eff(alpha_i) - x_obj(alpha_i)`` for every object ``obj``
  present in every demonstration (world frame);
* ``relmot`` (lines 17-19): ``x_eff(alpha_i) - x_eff(alpha_j)`` for every earlier key j < i
  (the effector relative to itself earlier; j = i is trivial and never formed);

and "similarly for orientation" when the effector carries one: yaw differences wrapped to
(-pi, pi]; for quaternions the relative rotations ``q_obj^-1 q_eff`` and
``q_eff(beta)^-1 q_eff(alpha)`` as rotation vectors. A Gaussian is fitted to each candidate
across the demonstrations (sample mean, unbiased covariance; orientation about the circular /
chordal mean, in the tangent space there) and the candidate is *tight* when its largest
standard deviation ``sqrt(max eig(Sigma))`` is below a threshold.

**Threshold.** Positions: ``relevance * L``, where ``L`` (:func:`scene_scale`) is the RMS
distance of every recorded point of interest (effector and objects, every sample of every
demonstration) from their common centroid; the paper's ``epsilon`` on the eigenvalue is then
``(relevance * L)^2``. Default ``relevance`` = :data:`DEFAULT_RELEVANCE` = 0.15. Orientation: a
fixed angle, :data:`DEFAULT_ORIENTATION_THRESHOLD` = 10 degrees.

**Trivial candidates** are dropped before selection:

* ``relobj`` against the object *in the hand* at keys inside or at the end of its contact
  interval (the key where contact *starts* is kept). The object in hand is, in each
  demonstration, the object nearest the effector at the sample where contact starts; the
  majority across the demonstrations decides.
* ``relobj`` against an object *put down* before the key (carried in a contact interval that
  ended at an earlier key): a new scene gives where an object starts, not where the motion
  will have put it, so such a relation would send the key back to the object's start (the
  retreat after placing a box would return above the box's old place). The place it was
  put is related to what it was put on, which the other candidates of that key see.
* keys that *coincide* with an earlier key: if ``relmot(i, j)`` is tight with a mean shorter
  than the threshold, key i gets no variable of its own; it then keeps its displacement from
  the previous constrained key when the tube is made. The same holds for orientation with the
  angle threshold.

**One variable per key and quantity**, by priority, then by the smallest spread:

1. ``relobj`` to an object that *moves between demonstrations* (its own position at that key is
   not tight);
2. ``abs``;
3. ``relobj`` to a landmark whose position is the same in every demonstration;
4. ``relmot``.

Everything else tight at the same key is reported as redundant. Keys with no tight candidate
(a random start, the rest after release) are free.

Why these rules and the measurements behind the defaults: ``docs/learner.md`` (Motion
variables).

Objects are taken at the same key time as the effector (``x_obj(alpha_i)``), as in the paper.
When a tube is made, relative targets use the object's *initial* position in the new scene,
which is its position at that key because an object carried earlier is never a key's
reference (the rule above).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from learner.demonstration import EFFECTOR, Demonstration, FloatArray
from learner.errors import MotionVariableError
from learner.keytimes import contact_at_keys, key_time_table
from learner.rotations import quat_conjugate, quat_log, quat_mean, quat_multiply, wrap_angle

__all__ = [
    "DEFAULT_ORIENTATION_THRESHOLD",
    "DEFAULT_RELEVANCE",
    "Candidate",
    "MotionVariable",
    "VariableAnalysis",
    "analyze_motion_variables",
    "carried_objects",
    "identify_motion_variables",
    "relevant_objects",
    "scene_scale",
    "variables_from_obj",
]


Kind = Literal["abs", "relobj", "relmot"]
Quantity = Literal["position", "orientation"]
Status = Literal["relevant", "wide", "trivial", "redundant"]

KINDS: tuple[str, ...] = ("abs", "relobj", "relmot")
QUANTITIES: tuple[str, ...] = ("position", "orientation")

DEFAULT_RELEVANCE = 0.15
"""Default position threshold as a fraction of the scene scale :func:`scene_scale`."""

DEFAULT_ORIENTATION_THRESHOLD = float(np.deg2rad(10.0))
"""Default orientation threshold on the largest standard deviation [rad] (10 degrees)."""


@dataclass(frozen=True)
class MotionVariable:
    """One relevant (or candidate) motion variable: a Gaussian over D demonstrations.

    Attributes:
        kind: "abs", "relobj" or "relmot".
        quantity: "position" or "orientation".
        key: key-time index i (0-based column of the key-time table).
        ref_key: the earlier key index j of a "relmot", else None.
        object: the object of a "relobj", else None.
        mean: mean value, shape (q,): a position or displacement [data units] (q = d), a yaw
            or yaw difference [rad] (q = 1), or a rotation vector [rad] (q = 3).
        cov: covariance, shape (q, q) [units^2 or rad^2]; orientation about the mean in its
            tangent space.
    """

    kind: Kind
    quantity: Quantity
    key: int
    ref_key: int | None
    object: str | None
    mean: FloatArray
    cov: FloatArray

    @property
    def spread(self) -> float:
        """Largest standard deviation ``sqrt(max eig(cov))`` [data units or rad]."""
        return _spread(self.cov)

    def describe(self) -> str:
        """A short human-readable name, e.g. ``relobj(box) position @ key 1``."""
        what = {"abs": "abs", "relobj": f"relobj({self.object})", "relmot": "relmot"}[self.kind]
        keys = f"key {self.key}" if self.ref_key is None else f"keys {self.key}-{self.ref_key}"
        return f"{what} {self.quantity} @ {keys}"

    def to_obj(self) -> dict[str, Any]:
        """The JSON object of the tube contract.

        Keys: ``kind, quantity, key, ref_key, object, mean, covariance``.
        """
        return {
            "kind": self.kind,
            "quantity": self.quantity,
            "key": int(self.key),
            "ref_key": None if self.ref_key is None else int(self.ref_key),
            "object": self.object,
            "mean": [float(v) for v in self.mean],
            "covariance": [[float(v) for v in row] for row in self.cov],
        }

    @classmethod
    def from_obj(cls, obj: Mapping[str, Any]) -> MotionVariable:
        """Parse and validate the JSON object written by :meth:`to_obj`.

        Args:
            obj: a mapping with the keys of :meth:`to_obj`.

        Returns:
            The variable.

        Raises:
            MotionVariableError: a missing or ill-typed field, an unknown kind or quantity, a
                ``relmot`` without an earlier ``ref_key``, a ``relobj`` without an object, or
                a mean/covariance of inconsistent shape or non-finite values.
        """
        if not isinstance(obj, Mapping):
            raise MotionVariableError(f"a motion variable must be an object, got {obj!r}")
        missing = [k for k in ("kind", "quantity", "key", "mean", "covariance") if k not in obj]
        if missing:
            raise MotionVariableError(f"motion variable {dict(obj)!r} lacks {missing}")
        kind, quantity = obj["kind"], obj["quantity"]
        if kind not in KINDS:
            raise MotionVariableError(f"unknown motion variable kind {kind!r}; one of {KINDS}")
        if quantity not in QUANTITIES:
            raise MotionVariableError(f"unknown quantity {quantity!r}; one of {QUANTITIES}")
        key = obj["key"]
        if isinstance(key, bool) or not isinstance(key, int) or key < 0:
            raise MotionVariableError(f"motion variable key must be an int >= 0, got {key!r}")
        ref = obj.get("ref_key")
        name = obj.get("object")
        if kind == "relmot":
            if isinstance(ref, bool) or not isinstance(ref, int) or not 0 <= ref < key:
                raise MotionVariableError(
                    f"relmot at key {key} needs ref_key an int in [0, {key - 1}], got {ref!r}"
                )
        elif ref is not None:
            raise MotionVariableError(f"{kind} variable must have ref_key null, got {ref!r}")
        if kind == "relobj":
            if not isinstance(name, str) or not name:
                raise MotionVariableError(f"relobj at key {key} needs an object name, got {name!r}")
        elif name is not None:
            raise MotionVariableError(f"{kind} variable must have object null, got {name!r}")
        try:
            mean = np.asarray(obj["mean"], dtype=np.float64)
            cov = np.asarray(obj["covariance"], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MotionVariableError(
                f"{kind} at key {key}: mean/covariance are not numeric: {exc}"
            ) from exc
        q = mean.shape[0] if mean.ndim == 1 else -1
        if q < 1 or cov.shape != (q, q):
            raise MotionVariableError(
                f"{kind} at key {key}: mean has shape {mean.shape} and covariance "
                f"{cov.shape}; expected (q,) and (q, q)"
            )
        if not (np.isfinite(mean).all() and np.isfinite(cov).all()):
            raise MotionVariableError(f"{kind} at key {key}: mean/covariance are not finite")
        return cls(
            kind=cast(Kind, kind),
            quantity=cast(Quantity, quantity),
            key=int(key),
            ref_key=None if ref is None else int(ref),
            object=None if name is None else str(name),
            mean=mean,
            cov=cov,
        )


@dataclass(frozen=True)
class Candidate:
    """A candidate of Algorithm 2 with its verdict.

    Attributes:
        variable: the fitted Gaussian.
        spread: ``sqrt(max eig(cov))`` [data units or rad].
        threshold: the spread below which it is tight [data units or rad].
        status: "relevant" (kept), "wide" (spread >= threshold), "trivial" (excluded by
            construction) or "redundant" (tight, but implied by the kept variable of its key).
        note: why, in words.
    """

    variable: MotionVariable
    spread: float
    threshold: float
    status: Status
    note: str


@dataclass(frozen=True)
class VariableAnalysis:
    """Everything :func:`analyze_motion_variables` found.

    Attributes:
        key_times: 0-based key sample indices, shape (D, K).
        contact: contact flag at each key, shape (K,).
        scale: the scene scale L [data units].
        position_threshold: spread threshold for positions, ``relevance * L`` [data units].
        orientation_threshold: spread threshold for orientations [rad].
        carried: key index where a contact interval starts -> the object in the hand (None
            when the scene has no objects).
        candidates: every candidate with its verdict.
        variables: the relevant ones (status "relevant"), ordered by key, then quantity.
    """

    key_times: NDArray[np.intp]
    contact: NDArray[np.int8]
    scale: float
    position_threshold: float
    orientation_threshold: float
    carried: dict[int, str | None]
    candidates: list[Candidate]
    variables: list[MotionVariable]


def scene_scale(demos: Sequence[Demonstration]) -> float:
    """The length scale L of a demonstration set [data units].

    Args:
        demos: demonstrations (any number of points each).

    Returns:
        RMS distance of every recorded position (all points, samples and demonstrations) from
        their common centroid.

    Raises:
        MotionVariableError: no demonstrations, or every point sits at one place (L = 0).
    """
    if not demos:
        raise MotionVariableError("no demonstrations: the scene scale needs at least one")
    ref = np.asarray(demos[0].effector[0], dtype=np.float64)  # against cancellation
    count = 0
    total = np.zeros_like(ref)
    total_sq = 0.0
    for d in demos:
        for p in d.positions.values():
            x = np.asarray(p, dtype=np.float64) - ref
            count += x.shape[0]
            total += x.sum(axis=0)
            total_sq += float(np.einsum("ij,ij->", x, x))
    centroid = total / max(count, 1)
    scale = float(np.sqrt(max(total_sq / max(count, 1) - float(centroid @ centroid), 0.0)))
    if not np.isfinite(scale) or scale <= 0.0:
        raise MotionVariableError(
            f"the demonstrations ({len(demos)}) do not extend in space: scene scale is {scale}"
        )
    return scale


def relevant_objects(variables: Sequence[MotionVariable]) -> list[str]:
    """Sorted names of the objects the variables refer to."""
    return sorted({v.object for v in variables if v.object is not None})


def _contact_intervals(contact: NDArray[np.int8]) -> list[tuple[int, int]]:
    """Key-index intervals (g, r) where contact starts at key g and has ended by key r."""
    out = []
    k_count = contact.shape[0]
    for g in range(k_count):
        if contact[g] == 1 and (g == 0 or contact[g - 1] == 0):
            r = next((k for k in range(g + 1, k_count) if contact[k] == 0), k_count - 1)
            out.append((g, r))
    return out


def carried_objects(
    demos: Sequence[Demonstration], table: NDArray[np.intp], contact: NDArray[np.int8]
) -> dict[int, str | None]:
    """The object in the hand for every contact interval.

    Args:
        demos: D demonstrations.
        table: key times, shape (D, K).
        contact: contact at each key, shape (K,).

    Returns:
        Key index where contact starts -> the object nearest the effector at that sample in
        the majority of demonstrations (ties: alphabetical), or None without objects.
    """
    objects = _common_objects(demos)
    out: dict[int, str | None] = {}
    for g, _ in _contact_intervals(contact):
        if not objects:
            out[g] = None
            continue
        votes: Counter[str] = Counter()
        for k, d in enumerate(demos):
            n = int(table[k, g])
            e = d.effector[n]
            dist = [float(np.linalg.norm(d.positions[o][n] - e)) for o in objects]
            votes[objects[int(np.argmin(dist))]] += 1
        best = max(votes.values())
        out[g] = sorted(o for o, c in votes.items() if c == best)[0]
    return out


def _common_objects(demos: Sequence[Demonstration]) -> list[str]:
    names = set(demos[0].objects)
    for d in demos[1:]:
        names &= set(d.objects)
    return sorted(names)


def _fit_vector(values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Sample mean and unbiased covariance of values, shape (D, q)."""
    mean = values.mean(axis=0)
    dev = values - mean
    cov = dev.T @ dev / max(values.shape[0] - 1, 1)
    return mean, cov


def _fit_yaw(angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Circular mean and variance (about it) of angles, shape (D,)."""
    mu = float(np.arctan2(np.sin(angles).sum(), np.cos(angles).sum()))
    dev = wrap_angle(angles - mu)
    m, c = _fit_vector(dev.reshape(-1, 1))
    return wrap_angle(mu + m), c


def _fit_quat(q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Chordal mean (as a rotation vector) and tangent covariance of quaternions (D, 4)."""
    mu = quat_mean(q)
    dev = quat_log(quat_multiply(quat_conjugate(mu), q))
    _, cov = _fit_vector(dev)
    return quat_log(mu), cov


@dataclass
class _Raw:
    variable: MotionVariable
    trivial: str  # reason when trivial, else ""
    rank: int  # selection priority (lower wins)


def analyze_motion_variables(
    demos: Sequence[Demonstration],
    relevance: float = DEFAULT_RELEVANCE,
    *,
    orientation_threshold: float = DEFAULT_ORIENTATION_THRESHOLD,
    scale: float | None = None,
) -> VariableAnalysis:
    """Form, fit and judge every candidate of Algorithm 2 (rules in the module docstring).

    Args:
        demos: D >= 2 demonstrations of one motion, all with the same number of key times and
            the same position dimension.
        relevance: position threshold as a fraction of the scene scale (> 0).
        orientation_threshold: orientation threshold on the largest standard deviation [rad].
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.

    Returns:
        The analysis, with the relevant variables in ``variables``.

    Raises:
        MotionVariableError: fewer than two demonstrations, mixed dimensions, a non-positive
            threshold, or demonstrations whose contact patterns differ.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    if len(demos) < 2:
        raise MotionVariableError(
            f"motion variables need at least 2 demonstrations to compare, got {len(demos)}"
        )
    dims = {d.dim for d in demos}
    if len(dims) != 1:
        raise MotionVariableError(f"demonstrations mix position dimensions {sorted(dims)}")
    if not (np.isfinite(relevance) and relevance > 0):
        raise MotionVariableError(f"relevance must be a positive number, got {relevance!r}")
    if not (np.isfinite(orientation_threshold) and orientation_threshold > 0):
        raise MotionVariableError(
            f"orientation_threshold must be a positive angle [rad], got {orientation_threshold!r}"
        )
    table = key_time_table(demos)
    contact = contact_at_keys(demos, table)
    big_l = scene_scale(demos) if scale is None else float(scale)
    if not (np.isfinite(big_l) and big_l > 0):
        raise MotionVariableError(f"scale must be a positive length, got {scale!r}")
    thr_pos = relevance * big_l
    carried = carried_objects(demos, table, contact)
    in_hand: dict[int, str] = {}
    put_down: dict[int, set[str]] = {}
    for g, r in _contact_intervals(contact):
        obj = carried.get(g)
        if obj is not None:
            for k in range(g + 1, r + 1):
                in_hand[k] = obj
            for k in range(r + 1, table.shape[1]):
                put_down.setdefault(k, set()).add(obj)

    candidates: list[Candidate] = []
    chosen: list[MotionVariable] = []
    pos = _position_candidates(demos, table, in_hand, thr_pos, put_down)
    candidates_pos, chosen_pos = _select(pos, thr_pos, table.shape[1])
    candidates += candidates_pos
    chosen += chosen_pos
    ori = _orientation_candidates(demos, table, in_hand, orientation_threshold, put_down)
    if ori:
        candidates_ori, chosen_ori = _select(ori, orientation_threshold, table.shape[1])
        candidates += candidates_ori
        chosen += chosen_ori
    chosen.sort(key=lambda v: (v.key, QUANTITIES.index(v.quantity)))
    return VariableAnalysis(
        key_times=table,
        contact=contact,
        scale=big_l,
        position_threshold=thr_pos,
        orientation_threshold=float(orientation_threshold),
        carried=carried,
        candidates=candidates,
        variables=chosen,
    )


def identify_motion_variables(
    demos: Sequence[Demonstration],
    relevance: float = DEFAULT_RELEVANCE,
    *,
    orientation_threshold: float = DEFAULT_ORIENTATION_THRESHOLD,
    scale: float | None = None,
) -> list[MotionVariable]:
    """The relevant motion variables of a demonstration set (Algorithm 2).

    Args:
        demos: D >= 2 demonstrations of one motion.
        relevance: position threshold as a fraction of the scene scale L (default 0.15).
        orientation_threshold: orientation threshold [rad] (default 10 degrees).
        scale: the scene scale L [data units]; default :func:`scene_scale` of ``demos``.

    Returns:
        At most one position and one orientation variable per key, ordered by key.

    Raises:
        MotionVariableError: see :func:`analyze_motion_variables`.
        KeyTimeMismatch: the demonstrations have different numbers of key times.
    """
    return analyze_motion_variables(
        demos, relevance, orientation_threshold=orientation_threshold, scale=scale
    ).variables


def _trivial_relobj(
    o: str, i: int, in_hand: Mapping[int, str], put_down: Mapping[int, set[str]] | None
) -> str:
    """Why ``relobj(o)`` at key ``i`` is trivial, or "" (module docstring)."""
    if in_hand.get(i) == o:
        return f"{o!r} is in the hand at key {i} (contact interval)"
    if put_down is not None and o in put_down.get(i, set()):
        return (
            f"{o!r} was carried and put down before key {i}: a new scene gives where it "
            "starts, not where it was put"
        )
    return ""


def _position_candidates(
    demos: Sequence[Demonstration],
    table: NDArray[np.intp],
    in_hand: dict[int, str],
    thr: float,
    put_down: Mapping[int, set[str]] | None = None,
) -> list[_Raw]:
    k_count = table.shape[1]
    eff = np.stack([d.effector[table[k]] for k, d in enumerate(demos)])  # (D, K, d)
    objects = _common_objects(demos)
    obj = {o: np.stack([d.positions[o][table[k]] for k, d in enumerate(demos)]) for o in objects}
    out: list[_Raw] = []
    for i in range(k_count):
        m, c = _fit_vector(eff[:, i])
        out.append(_Raw(MotionVariable("abs", "position", i, None, None, m, c), "", 1))
        for o in objects:
            m, c = _fit_vector(eff[:, i] - obj[o][:, i])
            trivial = _trivial_relobj(o, i, in_hand, put_down)
            _, c_obj = _fit_vector(obj[o][:, i])
            moving = _spread(c_obj) >= thr
            var = MotionVariable("relobj", "position", i, None, o, m, c)
            out.append(_Raw(var, trivial, 0 if moving else 2))
        for j in range(i):
            m, c = _fit_vector(eff[:, i] - eff[:, j])
            out.append(_Raw(MotionVariable("relmot", "position", i, j, None, m, c), "", 3))
    return out


def _orientation_candidates(
    demos: Sequence[Demonstration],
    table: NDArray[np.intp],
    in_hand: dict[int, str],
    thr: float,
    put_down: Mapping[int, set[str]] | None = None,
) -> list[_Raw]:
    kinds = {d.orientation_kind(EFFECTOR) for d in demos}
    if len(kinds) != 1 or None in kinds:
        return []
    kind = kinds.pop()
    k_count = table.shape[1]
    eff = np.stack([d.orientations[EFFECTOR][table[k]] for k, d in enumerate(demos)])
    objects = [
        o for o in _common_objects(demos) if all(d.orientation_kind(o) == kind for d in demos)
    ]
    obj = {o: np.stack([d.orientations[o][table[k]] for k, d in enumerate(demos)]) for o in objects}
    out: list[_Raw] = []
    for i in range(k_count):
        if kind == "yaw":
            m, c = _fit_yaw(eff[:, i])
        else:
            m, c = _fit_quat(eff[:, i])
        out.append(_Raw(MotionVariable("abs", "orientation", i, None, None, m, c), "", 1))
        for o in objects:
            if kind == "yaw":
                m, c = _fit_yaw(wrap_angle(eff[:, i] - obj[o][:, i]))
                _, c_obj = _fit_yaw(obj[o][:, i])
            else:
                m, c = _fit_quat(quat_multiply(quat_conjugate(obj[o][:, i]), eff[:, i]))
                _, c_obj = _fit_quat(obj[o][:, i])
            trivial = _trivial_relobj(o, i, in_hand, put_down)
            moving = _spread(c_obj) >= thr
            var = MotionVariable("relobj", "orientation", i, None, o, m, c)
            out.append(_Raw(var, trivial, 0 if moving else 2))
        for j in range(i):
            if kind == "yaw":
                m, c = _fit_yaw(wrap_angle(eff[:, i] - eff[:, j]))
            else:
                m, c = _fit_quat(quat_multiply(quat_conjugate(eff[:, j]), eff[:, i]))
            out.append(_Raw(MotionVariable("relmot", "orientation", i, j, None, m, c), "", 3))
    return out


def _spread(cov: FloatArray) -> float:
    """Largest standard deviation of a covariance, ``sqrt(max eig(cov))``."""
    ev = np.linalg.eigvalsh(0.5 * (cov + cov.T))
    return float(np.sqrt(max(float(ev[-1]), 0.0)))


def _select(
    raw: list[_Raw], thr: float, k_count: int
) -> tuple[list[Candidate], list[MotionVariable]]:
    """Judge candidates of one quantity and keep at most one per key (module docstring)."""
    verdict: list[Candidate] = []
    chosen: list[MotionVariable] = []
    for i in range(k_count):
        here = [r for r in raw if r.variable.key == i]
        coincident = [
            r.variable.ref_key
            for r in here
            if r.variable.kind == "relmot"
            and not r.trivial
            and _spread(r.variable.cov) < thr
            and float(np.linalg.norm(r.variable.mean)) < thr
        ]
        tight: list[_Raw] = []
        for r in here:
            s = _spread(r.variable.cov)
            if r.trivial:
                verdict.append(Candidate(r.variable, s, thr, "trivial", r.trivial))
            elif s >= thr:
                verdict.append(Candidate(r.variable, s, thr, "wide", "spread >= threshold"))
            elif coincident:
                note = (
                    f"key {i} coincides with key {coincident[0]} (the effector has not moved): "
                    "implied by that key"
                )
                verdict.append(Candidate(r.variable, s, thr, "redundant", note))
            else:
                tight.append(r)
        if not tight:
            continue
        tight.sort(key=lambda r: (r.rank, _spread(r.variable.cov)))
        best = tight[0]
        chosen.append(best.variable)
        verdict.append(
            Candidate(best.variable, _spread(best.variable.cov), thr, "relevant", "tight")
        )
        for r in tight[1:]:
            verdict.append(
                Candidate(
                    r.variable,
                    _spread(r.variable.cov),
                    thr,
                    "redundant",
                    f"implied by {best.variable.describe()}",
                )
            )
    return verdict, chosen


def variables_from_obj(objs: Sequence[Mapping[str, Any]] | ArrayLike) -> list[MotionVariable]:
    """Parse a list of motion-variable JSON objects (see :meth:`MotionVariable.from_obj`).

    Raises:
        MotionVariableError: not a list, or an entry that does not parse.
    """
    if not isinstance(objs, Sequence) or isinstance(objs, str | bytes):
        raise MotionVariableError(f"motion variables must be a list, got {type(objs).__name__}")
    return [MotionVariable.from_obj(cast(Mapping[str, Any], o)) for o in objs]
