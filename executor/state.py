"""What goes into and out of the executor every control tick.

- :class:`RobotState`: the measured state, in Pinocchio's conventions (``q`` a configuration,
  ``v`` a tangent vector; for a floating base ``q`` starts with the base position and unit
  quaternion ``x, y, z, qx, qy, qz, qw`` and ``v`` with the base twist in the base frame).
- :class:`Command`: joint targets for the robot's servos and the gripper.
- :class:`Status`: what the executor is doing and how well (mode, tube clock, distance, solver).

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
class Command:
    """The executor's output for one tick.

    Attributes:
        stamp: the stamp of the state it answers [s].
        q_target: joint position targets, shape (n_joints,) [rad], in the order of
            ``robot.limits.names``; always within the position limits.
        v_target: joint velocity targets, shape (n_joints,) [rad/s]; always within the
            velocity limits.
        gripper_closed: True to close (or keep closed) the gripper.
    """

    stamp: float
    q_target: FloatArray
    v_target: FloatArray
    gripper_closed: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp", float(self.stamp))
        object.__setattr__(self, "q_target", _frozen_vector(self.q_target, "q_target"))
        object.__setattr__(self, "v_target", _frozen_vector(self.v_target, "v_target"))
        object.__setattr__(self, "gripper_closed", bool(self.gripper_closed))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (lists of floats)."""
        return {
            "stamp": self.stamp,
            "q_target": self.q_target.tolist(),
            "v_target": self.v_target.tolist(),
            "gripper_closed": self.gripper_closed,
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
