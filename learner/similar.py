"""Lines 1-2 of Algorithm 3: the relevant new states, and similarly initialised demonstrations.

:func:`extract_relevant_states` keeps the objects of the new environment that the motion
variables refer to (``relobj``), and fails clearly when one is missing.

:func:`key_targets` turns the motion variables into the targets of every key time in a scene
(the input of :func:`learner.normalize.normalize_demo`): ``abs`` -> the variable's mean;
``relobj`` -> the object's position in the scene plus the mean offset; ``relmot`` -> the
earlier key's target plus the mean displacement; no variable -> free; ``start`` pins key 0.

:func:`similar_initial_condition_demos` ranks the demonstrations by how much their *relevant
initial environment* differs from the new one *as the normalisation sees it*. Both scenes
are turned into their chain of key targets with the same variables -- the demonstration's
from its own relevant objects at its first sample (and its own first effector sample when the
new start is pinned), the new one from ``env_new`` (and ``start``); free keys keep the
demonstration's own displacements in both. The normalisation maps each segment's chord
``c_demo`` (between consecutive key targets) onto ``c_new`` by a scale ``rho = |c_new| /
|c_demo|`` and a rotation by the angle ``phi``: in 2D the angle between the chords, in 3D
the angle of the rotation the normalisation actually applies
(:func:`learner.rotations.segment_rotation`: yaw about the vertical, then tilt), so the
distance is

    dist(d) = sqrt( sum over segments of  log(rho_s)^2 + phi_s^2 )

which is dimensionless, zero when the relevant geometry is the same, and unchanged when
demonstrations and scene are scaled, translated or rotated together (in 3D, rotated about the
vertical). Segments whose chord is degenerate in both scenes count zero; in one scene only,
``rho`` uses the degenerate tolerance as length.

A segment carried in a rigid frame (:mod:`learner.frames`) is not rotated or scaled: its term
is instead the squared size of the offsets the normalisation must blend in at its two ends
(their change from the demonstration's own scene to the new one), relative to the segment's
own size -- its distance from the frame's object, or its chord for a world or start frame:
``(|dc_0|^2 + |dc_1|^2) / l^2``.

Orientation: for every object an orientation variable refers to, the squared angle between its
initial orientation in the demonstration and in the new scene [rad^2] is added. Ties keep the
input order (stable sort).

Default ``k`` (:func:`default_n_similar`): ``min(D, 10)``, but never below ``d + 2`` (d the
position dimension).

Why this distance and this default: ``docs/learner.md`` (Similar initial conditions).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from learner.demonstration import Demonstration, Environment, FloatArray
from learner.errors import TubeConstructionError
from learner.frames import RigidMap, SegmentFrame, frame_objects
from learner.keytimes import key_times
from learner.motion_vars import MotionVariable
from learner.normalize import (
    KeyTarget,
    RelativeTarget,
    frame_origins,
    resolve_frame_targets,
    resolve_key_targets,
)
from learner.rotations import (
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    segment_rotation,
    wrap_angle,
)

__all__ = [
    "DEFAULT_N_SIMILAR",
    "default_n_similar",
    "extract_relevant_states",
    "initial_condition_distances",
    "key_targets",
    "similar_initial_condition_demos",
]


DEFAULT_N_SIMILAR = 10
"""Default number of similarly initialised demonstrations a tube is made from."""


def default_n_similar(n_demos: int, dim: int) -> int:
    """``min(n_demos, 10)`` raised to at least ``dim + 2`` (may exceed ``n_demos``)."""
    return max(min(n_demos, DEFAULT_N_SIMILAR), dim + 2)


def extract_relevant_states(
    env_new: Environment,
    variables: Sequence[MotionVariable],
    frames: Sequence[SegmentFrame | None] | None = None,
) -> Environment:
    """EXTRACTRELEVANTSTATES (Algorithm 3, line 1): the objects the variables refer to.

    Args:
        env_new: the new environment.
        variables: the motion variables.
        frames: the segment frames; the objects of ``object`` frames are relevant too.

    Returns:
        An environment with only the referenced objects (positions, and orientations when an
        orientation variable refers to them).

    Raises:
        TubeConstructionError: a referenced object is missing from ``env_new`` (the message
            names it and lists the available ones), or an orientation variable refers to an
            object whose orientation ``env_new`` lacks.
    """
    positions: dict[str, FloatArray] = {}
    orientations: dict[str, FloatArray] = {}
    for v in variables:
        if v.object is None:
            continue
        if v.object not in env_new.positions:
            raise TubeConstructionError(
                f"the motion variable {v.describe()} needs object {v.object!r}, which the new "
                f"environment lacks; it has {sorted(env_new.positions) or 'no objects'}"
            )
        positions[v.object] = np.asarray(env_new.positions[v.object], dtype=np.float64)
        if v.quantity == "orientation":
            if v.object not in env_new.orientations:
                raise TubeConstructionError(
                    f"the motion variable {v.describe()} needs the orientation of "
                    f"{v.object!r}, which the new environment lacks; objects with an "
                    f"orientation: {sorted(env_new.orientations) or 'none'}"
                )
            orientations[v.object] = np.asarray(env_new.orientations[v.object], dtype=np.float64)
    for name in frame_objects(frames):
        if name not in env_new.positions:
            raise TubeConstructionError(
                f"a segment of the motion is in the frame of {name!r}, which the new "
                f"environment lacks; it has {sorted(env_new.positions) or 'no objects'}"
            )
        positions[name] = np.asarray(env_new.positions[name], dtype=np.float64)
    return Environment(positions=positions, orientations=orientations)


def key_targets(
    n_keys: int,
    variables: Sequence[MotionVariable],
    relevant: Environment,
    start: FloatArray | None,
    orientation_kind: str | None,
) -> tuple[list[KeyTarget], list[KeyTarget] | None]:
    """The position and orientation targets of every key time in a scene.

    Args:
        n_keys: number of key times K.
        variables: the motion variables; the first one of each key and quantity is used.
        relevant: the relevant states of the scene (:func:`extract_relevant_states`).
        start: pinned effector start, shape (d,), or None (then key 0 follows its variable or
            is free).
        orientation_kind: "yaw", "quaternion" or None (effector without orientation).

    Returns:
        Position targets (K entries) and orientation targets (K entries, or None when no
        orientation variable applies), as :func:`learner.normalize.normalize_demo` takes them.

    Raises:
        TubeConstructionError: a variable refers to a key outside [0, K) or to an object the
            scene lacks.
    """
    pos: list[KeyTarget] = [None] * n_keys
    ori: list[KeyTarget] = [None] * n_keys
    for v in variables:
        if not 0 <= v.key < n_keys:
            raise TubeConstructionError(
                f"motion variable {v.describe()} refers to key {v.key}, but there are only "
                f"{n_keys} key times"
            )
        mean = np.asarray(v.mean, dtype=np.float64)
        if v.object is not None and v.object not in relevant.positions:
            raise TubeConstructionError(
                f"motion variable {v.describe()} needs {v.object!r}; the scene has "
                f"{sorted(relevant.positions)}"
            )
        if v.quantity == "position":
            if pos[v.key] is not None:
                continue
            if v.kind == "relmot" and v.ref_key is not None:
                pos[v.key] = RelativeTarget(v.ref_key, mean)
            elif v.kind == "relobj" and v.object is not None:
                pos[v.key] = relevant.positions[v.object] + mean
            else:
                pos[v.key] = mean
            continue
        if orientation_kind is None or ori[v.key] is not None:
            continue
        if v.kind == "relmot" and v.ref_key is not None:
            ori[v.key] = RelativeTarget(v.ref_key, mean)
        elif orientation_kind == "yaw":
            base = 0.0
            if v.kind == "relobj" and v.object is not None:
                base = float(np.asarray(relevant.orientations[v.object]).reshape(-1)[0])
            ori[v.key] = np.array([float(wrap_angle(base + float(mean[0])))])
        else:
            q = quat_exp(mean)
            if v.kind == "relobj" and v.object is not None:
                q = quat_multiply(relevant.orientations[v.object], q)
            ori[v.key] = q
    if start is not None:
        pos[0] = np.asarray(start, dtype=np.float64)
    if all(t is None for t in ori):
        return pos, None
    return pos, ori


def _own_relevant(
    demo: Demonstration, objects: Sequence[str], oriented: Sequence[str]
) -> Environment:
    missing = [o for o in objects if o not in demo.positions]
    if missing:
        raise TubeConstructionError(
            f"demonstration {demo.name!r} lacks {missing}, which the motion variables need; "
            f"it has {demo.objects}"
        )
    return Environment(
        positions={o: demo.positions[o][0] for o in objects},
        orientations={o: demo.orientations[o][0] for o in oriented if o in demo.orientations},
    )


def _angle_between(a: FloatArray, b: FloatArray) -> float:
    if a.size == 1:
        return abs(float(wrap_angle(float(a.reshape(-1)[0]) - float(b.reshape(-1)[0]))))
    return float(np.linalg.norm(quat_log(quat_multiply(quat_conjugate(b), a))))


def _chain_terms(own_t: FloatArray, new_t: FloatArray, tol: float) -> FloatArray:
    """Per segment log(rho)^2 + phi^2 between two key-target chains (K, d), shape (K - 1,)."""
    c_own = np.diff(own_t, axis=0)
    c_new = np.diff(new_t, axis=0)
    n_own = np.linalg.norm(c_own, axis=1)
    n_new = np.linalg.norm(c_new, axis=1)
    both = (n_own >= tol) & (n_new >= tol)
    rho = np.maximum(n_new, tol) / np.maximum(n_own, tol)
    sq = np.log(rho) ** 2
    phi = np.zeros(len(c_own))
    if c_own.shape[1] == 2:
        dot = np.einsum("ij,ij->i", c_own, c_new)
        cross = np.abs(c_own[:, 0] * c_new[:, 1] - c_own[:, 1] * c_new[:, 0])
        phi = np.where(both, np.arctan2(cross, dot), 0.0)
    else:
        for s in np.flatnonzero(both):
            r = segment_rotation(c_own[s], c_new[s])
            phi[s] = np.arccos(np.clip(0.5 * (np.trace(r) - 1.0), -1.0, 1.0))
    sq = np.where(~both & (n_own < tol) & (n_new < tol), 0.0, sq + phi**2)
    return np.asarray(sq, dtype=np.float64)


def _chain_distance(own_t: FloatArray, new_t: FloatArray, tol: float) -> float:
    """Sum over segments of log(rho)^2 + phi^2 between two key-target chains (K, d)."""
    return float(np.sum(_chain_terms(own_t, new_t, tol)))


def _frame_terms(
    own: FloatArray,
    frames: Sequence[SegmentFrame | None],
    origins: Sequence[FloatArray | None],
    in_own: tuple[FloatArray, Sequence[RigidMap | None]],
    in_new: tuple[FloatArray, Sequence[RigidMap | None]],
    tol: float,
) -> FloatArray:
    """Per segment, the change of the end offsets a rigid frame must blend in (docstring)."""
    out = np.zeros(len(frames))
    for s, f in enumerate(frames):
        ma, mb = in_own[1][s], in_new[1][s]
        if f is None or f.is_keys or ma is None or mb is None:
            continue
        ends = own[[s, s + 1]]
        ca = in_own[0][[s, s + 1]] - ma.apply(ends)
        cb = in_new[0][[s, s + 1]] - mb.apply(ends)
        o = origins[s]
        if o is not None:
            size = float(np.linalg.norm(own[s] - o))
        else:
            size = float(np.linalg.norm(own[s + 1] - own[s]))
        out[s] = float(np.sum((cb - ca) ** 2)) / max(size, tol) ** 2
    return out


def initial_condition_distances(
    demos: Sequence[Demonstration],
    env_new: Environment,
    variables: Sequence[MotionVariable],
    *,
    start: ArrayLike | None = None,
    degenerate_tol: float = 1e-9,
    keys: Sequence[Sequence[int]] | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> FloatArray:
    """Distance of every demonstration's relevant initial environment to the new one.

    Args:
        demos: D demonstrations.
        env_new: the new environment (must hold every referenced object).
        variables: the motion variables.
        start: the pinned start of the effector in the new scene, shape (d,), or None.
        degenerate_tol: chords shorter than this are degenerate [data units].
        keys: the key sample indices of every demonstration (default computed).
        frames: the segment frames (:mod:`learner.frames`), default all ``keys``.

    Returns:
        Dimensionless distances, shape (D,) (module docstring).

    Raises:
        TubeConstructionError: a referenced object is missing from ``env_new`` or from a
            demonstration, or a variable's key is out of range.
    """
    rel = extract_relevant_states(env_new, variables, frames)
    objects = sorted(rel.positions)
    oriented = sorted(rel.orientations)
    s_new = None if start is None else np.asarray(start, dtype=np.float64).reshape(-1)
    out = np.zeros(len(demos))
    for k, d in enumerate(demos):
        own_env = _own_relevant(d, objects, oriented)
        ks = list(key_times(d) if keys is None else keys[k])
        own = d.effector[ks]
        t_new, _ = key_targets(len(ks), variables, rel, s_new, None)
        t_own, _ = key_targets(
            len(ks), variables, own_env, None if s_new is None else d.effector[0], None
        )
        if frames:
            own_o, at_own = frame_origins(d, ks, frames, own_env)
            _, at_new = frame_origins(d, ks, frames, rel)
            tr_own = resolve_frame_targets(own, t_own, frames, own_o, at_own, tol=degenerate_tol)
            tr_new = resolve_frame_targets(own, t_new, frames, own_o, at_new, tol=degenerate_tol)
            terms = _chain_terms(tr_own[0], tr_new[0], degenerate_tol)
            rigid = np.array([f is not None and not f.is_keys for f in frames])
            terms = np.where(rigid, 0.0, terms) + _frame_terms(
                own, frames, own_o, tr_own, tr_new, degenerate_tol
            )
            sq = float(np.sum(terms))
        else:
            sq = float(
                np.sum(
                    _chain_terms(
                        resolve_key_targets(own, t_own, demo=d.name),
                        resolve_key_targets(own, t_new, demo=d.name),
                        degenerate_tol,
                    )
                )
            )
        for o, o_new in rel.orientations.items():
            if o in own_env.orientations:
                sq += _angle_between(own_env.orientations[o], o_new) ** 2
        out[k] = np.sqrt(sq)
    return out


def similar_initial_condition_demos(
    demos: Sequence[Demonstration],
    env_new: Environment,
    variables: Sequence[MotionVariable],
    k: int | None = None,
    *,
    start: ArrayLike | None = None,
    degenerate_tol: float = 1e-9,
    keys: Sequence[Sequence[int]] | None = None,
    frames: Sequence[SegmentFrame | None] | None = None,
) -> list[Demonstration]:
    """SIMILARINITCONDSEQS (Algorithm 3, line 2): the ``k`` most similar demonstrations.

    Args:
        demos: D demonstrations.
        env_new: the new environment.
        variables: the motion variables.
        k: how many to keep (1 <= k); default :func:`default_n_similar`, capped at D.
        start: the pinned effector start in the new scene, shape (d,), or None.
        degenerate_tol: chords shorter than this are degenerate [data units].
        keys: the key sample indices of every demonstration (default computed).
        frames: the segment frames, default all ``keys``.

    Returns:
        The ``min(k, D)`` closest demonstrations, closest first (ties keep input order).

    Raises:
        TubeConstructionError: no demonstrations, ``k < 1``, or a missing object.
    """
    if not demos:
        raise TubeConstructionError("no demonstrations to choose from")
    if k is None:
        k = min(default_n_similar(len(demos), demos[0].dim), len(demos))
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise TubeConstructionError(f"the number of similar demonstrations must be >= 1, got {k!r}")
    dist = initial_condition_distances(
        demos, env_new, variables, start=start, degenerate_tol=degenerate_tol, keys=keys,
        frames=frames,
    )  # fmt: skip
    order = np.argsort(dist, kind="stable")[: int(k)]
    return [demos[int(i)] for i in order]
