"""The last check before a command leaves the executor, and the one braking rule.

Every command passes :func:`enforce_limits` and then :func:`check_command`; no command outside
the joint limits ever leaves. The limits, in the order they win when they conflict:

1. position: ``q_min <= q_target <= q_max``;
2. velocity: ``|v_target| <= v_max``;
3. acceleration: ``|v_target - v_prev| <= a_max dt``, with ``v_prev`` the velocity target of the
   previous command (or the velocity the executor started from), which is itself within the
   velocity limits, so 2 and 3 never conflict.

A joint that a push threw outside its position limits gets a position target on the limit, so
its servo pulls it back; its velocity target still respects 2 and 3.

:func:`braking_command` decelerates the joints towards rest (the command after a failed or
late solve) by scaling their velocities with one common factor, as fast as the joint with the
least acceleration to spare allows. Once at rest it holds the position the joints stopped at.
It is the braking rule of the whole system: the executor brakes with it after a failed or late
solve, and the executor daemon (``pft executor``) with it when the robot's state goes stale or
the controller raises. Why one common factor: ``docs/tube_clock.md`` (braking).

:func:`enforce_limits` and :func:`braking_command` take any :class:`JointBounds` (a
:class:`executor.structure.RobotStructure`, or the robot's ``robot_models.JointLimits``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from executor.errors import CommandLimitError
from executor.structure import RobotStructure
from robot_models import FloatArray

TOLERANCE = 1e-9
"""Round-off allowed by :func:`check_command` [rad, rad/s]."""


class JointBounds(Protocol):
    """The limits of the actuated joints, in command order, each shape (n_joints,)."""

    @property
    def q_min(self) -> FloatArray:
        """Lower position limits [rad]."""
        ...

    @property
    def q_max(self) -> FloatArray:
        """Upper position limits [rad]."""
        ...

    @property
    def v_max(self) -> FloatArray:
        """Velocity limits [rad/s] (``|v| <= v_max``)."""
        ...

    @property
    def a_max(self) -> FloatArray:
        """Acceleration limits [rad/s^2] (``|dv / dt| <= a_max``)."""
        ...


def enforce_limits(
    limits: JointBounds,
    q_target: FloatArray,
    v_target: FloatArray,
    v_prev: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, bool]:
    """Clamp a command into the joint limits.

    Args:
        limits: the joint limits.
        q_target: joint position targets [rad], shape (n_joints,).
        v_target: joint velocity targets [rad/s], shape (n_joints,).
        v_prev: the previous command's velocity targets [rad/s], shape (n_joints,), within
            the velocity limits.
        dt: control period [s].

    Returns:
        ``(q_target, v_target, clamped)``: new arrays, and whether anything moved by more
        than :data:`TOLERANCE`.
    """
    s = limits
    dv = s.a_max * dt
    v = np.clip(v_target, v_prev - dv, v_prev + dv)
    v = np.clip(v, -s.v_max, s.v_max)
    q = np.clip(q_target, s.q_min, s.q_max)
    clamped = bool(
        np.any(np.abs(v - v_target) > TOLERANCE) or np.any(np.abs(q - q_target) > TOLERANCE)
    )
    return q, v, clamped


def check_command(
    structure: RobotStructure,
    q_target: FloatArray,
    v_target: FloatArray,
    v_prev: FloatArray,
    dt: float,
) -> None:
    """Raise unless a command is finite and within every joint limit.

    Args:
        structure: the robot's structure.
        q_target: joint position targets [rad], shape (n_joints,).
        v_target: joint velocity targets [rad/s], shape (n_joints,).
        v_prev: the previous command's velocity targets [rad/s], shape (n_joints,).
        dt: control period [s].

    Raises:
        CommandLimitError: naming the first offending joint, the quantity, value and bound.
    """
    s = structure
    tol = TOLERANCE
    if (
        np.all(q_target <= s.q_max + tol)
        and np.all(q_target >= s.q_min - tol)
        and np.all(np.abs(v_target) <= s.v_max + tol)
        and np.all(np.abs(v_target - v_prev) <= s.a_max * dt + tol)
    ):
        return  # also false for NaN, which the search below reports
    names = s.joint_names
    for values, quantity in ((q_target, "position"), (v_target, "velocity")):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise CommandLimitError(names[k], quantity, float(values[k]), float("nan"))
    over = np.flatnonzero(q_target > s.q_max + TOLERANCE)
    if over.size:
        k = int(over[0])
        raise CommandLimitError(names[k], "position", q_target[k], s.q_max[k])
    under = np.flatnonzero(q_target < s.q_min - TOLERANCE)
    if under.size:
        k = int(under[0])
        raise CommandLimitError(names[k], "position", q_target[k], s.q_min[k])
    fast = np.flatnonzero(np.abs(v_target) > s.v_max + TOLERANCE)
    if fast.size:
        k = int(fast[0])
        raise CommandLimitError(names[k], "velocity", v_target[k], s.v_max[k])
    acc = (v_target - v_prev) / dt
    jerk = np.flatnonzero(np.abs(acc) > s.a_max + tol / dt)
    if jerk.size:
        k = int(jerk[0])
        raise CommandLimitError(names[k], "acceleration", acc[k], s.a_max[k])


def braking_command(
    limits: JointBounds,
    q_joints: FloatArray,
    v_prev: FloatArray,
    dt: float,
    hold: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Decelerate the joints along their velocity direction; hold still once at rest.

    Args:
        limits: the joint limits.
        q_joints: joint positions to brake from [rad], shape (n_joints,): the measured ones
            (the executor), or the last command's targets (the daemon, without a fresh state).
        v_prev: the previous command's velocity targets [rad/s], shape (n_joints,).
        dt: control period [s].
        hold: positions to hold the joints at rest at [rad] (None: where they are).

    Returns:
        ``(q_target, v_target)`` within the limits (apply :func:`enforce_limits` anyway):
        ``v_target = alpha * v_prev`` with one ``alpha`` in [0, 1) for every joint, the largest
        that slows none by more than ``a_max * dt``, and ``q_target = q_joints + v_target * dt``
        clipped to the position limits.
    """
    s = limits
    v0 = np.clip(v_prev, -s.v_max, s.v_max)
    speed = np.abs(v0)
    moving = speed > 0.0
    if np.any(moving):
        # one common factor: the joints keep their velocity direction and none brakes
        # harder than its acceleration limit
        alpha = max(0.0, 1.0 - float(np.min(s.a_max[moving] * dt / speed[moving])))
    else:
        alpha = 0.0
    v = alpha * v0
    base = q_joints if hold is None else np.where(v == 0.0, hold, q_joints)
    q = np.clip(base + v * dt, s.q_min, s.q_max)
    return q, v
