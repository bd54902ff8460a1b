"""What goes into and out of the executor every control tick.

- :class:`RobotState`: the measured state, in Pinocchio's conventions (``q`` a configuration,
  ``v`` a tangent vector; for a floating base ``q`` starts with the base position and unit
  quaternion ``x, y, z, qx, qy, qz, qw`` and ``v`` with the base twist in the base frame).
- :class:`Command`: joint targets for the robot's servos and the gripper, with the stamp of the
  state it answers and, once a daemon sends it, its sequence number.
- :class:`Status`: what the executor is doing and how well (mode, tube clock, distance, solver).

:func:`check_state` checks a state's shapes and numbers against a robot; :func:`implausible`
says whether a well-formed state is physically possible at all (:class:`StateBounds`), so a
receiver can refuse a state no robot could be in before it acts on it.

All three are frozen; arrays are copied to read-only float64 on construction, so nobody can
change a state after the executor has checked it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Final, Literal

import numpy as np

from executor.errors import StateError
from executor.structure import RobotStructure
from executor.tube import nonfinite_indices
from robot_models import FloatArray

Mode = Literal["idle", "approach", "tracking", "recovering", "done", "decelerating", "unreachable"]

MODES: Final[tuple[str, ...]] = (
    "idle",
    "approach",
    "tracking",
    "recovering",
    "done",
    "decelerating",
    "unreachable",
)
"""Every value :attr:`Status.mode` takes:

- ``idle``: no tick has run yet;
- ``approach``: bringing the tool to the tube's first node (the tube clock has not started);
- ``tracking``: the tool is inside the tube and the clock advances;
- ``recovering``: the tool is outside the tube; the clock is stopped until it is back;
- ``done``: the clock reached the tube's last step and the tool is inside it;
- ``decelerating``: the last solve failed or was late; the joints brake within their limits;
- ``unreachable``: the robot cannot reach the tube; it holds still.
"""


def _frozen_vector(value: object, field: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise StateError(field, f"not a numeric vector ({exc})") from exc
    if arr.ndim != 1:
        raise StateError(field, f"has shape {arr.shape}, expected a 1-D vector")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class RobotState:
    """A measured robot state.

    Attributes:
        stamp: measurement time [s].
        q: Pinocchio configuration, shape (nq,): for a floating base the base position [m],
            the base orientation as a unit quaternion (x, y, z, w), then the joint angles [rad].
        v: Pinocchio velocity, shape (nv,): for a floating base the base twist (linear [m/s],
            angular [rad/s]) in the base frame, then the joint velocities [rad/s].

    Shapes against a given robot, finiteness and the quaternion's norm are checked by
    :func:`check_state` (every :meth:`executor.controller.Executor.step`), which knows the
    model.
    """

    stamp: float
    q: FloatArray
    v: FloatArray

    def __post_init__(self) -> None:
        if not isinstance(self.stamp, int | float) or not math.isfinite(self.stamp):
            raise StateError("stamp", f"expected a finite number of seconds, got {self.stamp!r}")
        object.__setattr__(self, "stamp", float(self.stamp))
        object.__setattr__(self, "q", _frozen_vector(self.q, "q"))
        object.__setattr__(self, "v", _frozen_vector(self.v, "v"))


QUATERNION_TOL = 1e-3
"""Largest accepted | |base quaternion| - 1 | of a measured state (renormalised below it)."""


def check_state(
    state: RobotState, structure: RobotStructure, robot: str
) -> tuple[FloatArray, FloatArray]:
    """A measured state checked against a robot: writable copies of ``q`` and ``v``.

    Args:
        state: the state.
        structure: the robot's structure (``nq``, ``nv``, whether the base floats).
        robot: the robot's name (for the messages).

    Returns:
        ``(q (nq,), v (nv,))``, the base quaternion renormalised.

    Raises:
        StateError: for a state of the wrong size, with NaN or infinite numbers, or with a
            base quaternion farther than :data:`QUATERNION_TOL` from unit norm.
    """
    s = structure
    q = np.array(state.q, dtype=np.float64)
    v = np.array(state.v, dtype=np.float64)
    if q.shape != (s.nq,):
        raise StateError("q", f"has shape {q.shape}, expected ({s.nq},) for {robot}")
    if v.shape != (s.nv,):
        raise StateError("v", f"has shape {v.shape}, expected ({s.nv},) for {robot}")
    for arr, name in ((q, "q"), (v, "v")):
        bad = nonfinite_indices(arr)
        if bad:
            raise StateError(name, f"holds NaN or infinite numbers at indices {bad}")
    if s.n_base:
        norm = float(np.linalg.norm(q[3:7]))
        if abs(norm - 1.0) > QUATERNION_TOL:
            raise StateError(
                "q", f"base quaternion q[3:7] = {q[3:7].tolist()} has norm {norm:.6g}, not 1"
            )
        q[3:7] /= norm
    return q, v


@dataclass(frozen=True)
class StateBounds:
    """How far a measured state may lie beyond the robot's limits and still be believed.

    A state beyond these bounds is not a robot's (a glitch, a unit error, a forged payload) and
    is rejected by the daemon before it reaches the controller (:func:`implausible`).

    Attributes:
        position_margin: a joint may read at most this far beyond its position limits [rad or
            m] (a servo overshoots its soft limit; its hard stop is near).
        velocity_factor: a joint may move at most this multiple of its velocity limit (a push
            may throw it past the limit, not by a factor).
        workspace_radius: a floating base lies within this distance of the world origin [m].
        base_speed: a floating base moves at most this fast [m/s].
        base_rate: a floating base turns at most this fast [rad/s].
    """

    position_margin: float = 0.3
    velocity_factor: float = 3.0
    workspace_radius: float = 100.0
    base_speed: float = 10.0
    base_rate: float = 10.0


def implausible(
    state: RobotState,
    limits: Any,
    joint_q: slice,
    joint_v: slice,
    floating_base: bool,
    bounds: StateBounds | None = None,
) -> str | None:
    """Why a well-formed state is not physically possible, or None when it is.

    Args:
        state: the state, of the robot's sizes and finite (:func:`check_state`'s checks).
        limits: the joints' limits, ``q_min``, ``q_max``, ``v_max`` [rad, rad/s] of shape
            (n_joints,) in the order of ``q[joint_q]`` (``robot.limits``).
        joint_q: where the joints are in ``q`` (``robot.joint_slice_q``).
        joint_v: where the joints are in ``v`` (``robot.joint_slice_v``).
        floating_base: ``q`` starts with a base pose and ``v`` with a base twist.
        bounds: the bounds (default :class:`StateBounds`).

    Returns:
        The first violation, naming the joint (by its index) or the base, the value and the
        bound, e.g. ``"q[12] = 4.1 rad is 2.6 beyond its limits [-1.5, 1.5] (margin 0.3)"``.
    """
    b = bounds if bounds is not None else StateBounds()
    q = np.asarray(state.q, dtype=np.float64)
    v = np.asarray(state.v, dtype=np.float64)
    qj, vj = q[joint_q], v[joint_v]
    q_min, q_max = np.asarray(limits.q_min), np.asarray(limits.q_max)
    beyond = np.maximum(q_min - qj, qj - q_max)
    bad = np.flatnonzero(beyond > b.position_margin)
    if bad.size:
        k = int(bad[0])
        return (
            f"q[{joint_q.start + k}] = {qj[k]:.6g} is {beyond[k]:.3g} beyond its limits "
            f"[{q_min[k]:.6g}, {q_max[k]:.6g}] (margin {b.position_margin:g})"
        )
    v_max = np.asarray(limits.v_max)
    bad = np.flatnonzero(np.abs(vj) > b.velocity_factor * v_max)
    if bad.size:
        k = int(bad[0])
        return (
            f"v[{joint_v.start + k}] = {vj[k]:.6g} is beyond {b.velocity_factor:g} x its "
            f"velocity limit {v_max[k]:.6g}"
        )
    if floating_base:
        checks = (
            (
                "base position",
                float(np.linalg.norm(q[:3])),
                b.workspace_radius,
                "m from the origin",
            ),
            ("base speed", float(np.linalg.norm(v[:3])), b.base_speed, "m/s"),
            ("base turn rate", float(np.linalg.norm(v[3:6])), b.base_rate, "rad/s"),
        )
        for what, value, bound, unit in checks:
            if value > bound:
                return f"{what} {value:.6g} {unit} is beyond the bound {bound:g}"
    return None


@dataclass(frozen=True)
class Command:
    """The executor's output for one tick.

    Attributes:
        stamp: the stamp of the state it answers [s].
        q_target: joint position targets, shape (n_joints,) [rad], in the order of
            ``robot.limits.names``; always within the position limits.
        v_target: joint velocity targets, shape (n_joints,) [rad/s]; always within the
            velocity limits.
        gripper_closed: True to close (or keep closed) the gripper.
        seq: the sender's sequence number, from 1 up by one per command it sends; 0 for a
            command no daemon has numbered (one made by the executor itself, or decoded from
            an unnumbered ``pft.command/1`` payload).
        epoch: the sender's run, a number drawn when it starts (so a restarted sender's
            numbers do not collide with its last run's); 0 with ``seq`` 0.
    """

    stamp: float
    q_target: FloatArray
    v_target: FloatArray
    gripper_closed: bool
    seq: int = 0
    epoch: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp", float(self.stamp))
        object.__setattr__(self, "q_target", _frozen_vector(self.q_target, "q_target"))
        object.__setattr__(self, "v_target", _frozen_vector(self.v_target, "v_target"))
        object.__setattr__(self, "gripper_closed", bool(self.gripper_closed))
        for name in ("seq", "epoch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise StateError(name, f"expected an integer >= 0, got {value!r}")
            object.__setattr__(self, name, int(value))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (lists of floats)."""
        return {
            "stamp": self.stamp,
            "q_target": self.q_target.tolist(),
            "v_target": self.v_target.tolist(),
            "gripper_closed": self.gripper_closed,
            "seq": self.seq,
            "epoch": self.epoch,
        }


@dataclass(frozen=True)
class Status:
    """What the executor is doing, after a tick.

    Attributes:
        stamp: the stamp of the state of the tick [s].
        mode: one of :data:`MODES`.
        tube_id: the id of the tube being executed.
        progress: the tube clock as a fraction of the tube, in [0, 1].
        step: the tube clock in tube steps, in [0, n_steps - 1].
        mahalanobis: the tool's Mahalanobis distance to the tube at the clock (measured tool,
            true forward kinematics); NaN before the first tick.
        inside: True when ``mahalanobis**2 <= chi2_3(alpha)``.
        slack: the largest tube slack of the last solved horizon (0 when an in-tube plan
            exists), in units of the ellipsoid's radius.
        solve_time_ms: wall time of the last tick's solve [ms] (0 when no QP ran).
        iterations: OSQP iterations of the last solve (0 when no QP ran).
        last_error: the last problem met (failed solve, late solve, grasp), or None.
        gripper_closed: the gripper command of the tick.
        tick_time_ms: wall time of the whole tick (linearise, update, solve, check) [ms].
    """

    stamp: float
    mode: Mode
    tube_id: str
    progress: float
    step: float
    mahalanobis: float
    inside: bool
    slack: float
    solve_time_ms: float
    iterations: int
    last_error: str | None
    gripper_closed: bool = False
    tick_time_ms: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN distances become None)."""
        out = asdict(self)
        if not math.isfinite(self.mahalanobis):
            out["mahalanobis"] = None
        return out
