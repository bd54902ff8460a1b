"""Is the tube within the robot's reach: a bound checked once, and a watch while recovering.

A tube is unreachable, and the robot holds still, when a tube mean lies beyond the tool
chain's reach from its first joint (plus ``reach_margin``; :func:`out_of_reach`), when the
approach finds no way to the first node (:mod:`executor.approach`), or when the tool stays
outside the tube, at rest and no closer, for ``unreachable_time`` (:class:`ProgressWatch`).
Rationale: ``docs/tube_clock.md`` (unreachable).
"""

from __future__ import annotations

import math

import numpy as np

from executor.config import ExecutorConfig
from executor.structure import RobotStructure
from executor.tube import TubeData
from robot_models import FloatArray, Kinematics

MOVING = 0.05
"""The joints move when one is faster than this fraction of its velocity limit."""

CLOSER = 0.05
"""The tool gets closer when its Mahalanobis distance drops by this fraction of the radius."""


def out_of_reach(
    structure: RobotStructure,
    tube: TubeData,
    kin: Kinematics,
    tool: FloatArray,
    margin: float,
) -> str | None:
    """A reason the tube is certainly out of reach, or None.

    Args:
        structure: the robot's structure (the tool chain's root frame and reach bound).
        tube: the tube.
        kin: the kinematics, updated at the measured configuration.
        tool: the measured tool position [m], shape (3,).
        margin: ``reach_margin`` [m].

    Returns:
        The reason naming the farthest step, when its mean is farther from the tool chain's
        first joint than its reach plus ``margin`` (twice the reach from the tool when the
        model has no frame at that joint).
    """
    s = structure
    if s.chain_root_frame is not None:
        origin = kin.position(s.chain_root_frame)
        reach = s.chain_reach + margin
    else:  # no frame at the chain's root: bound the reach from the tool instead
        origin = tool
        reach = 2.0 * s.chain_reach + margin
    dist = np.linalg.norm(tube.mean - origin[None, :], axis=1)
    k = int(np.argmax(dist))
    if dist[k] > reach:
        return (
            f"unreachable: tube step {k} is {dist[k]:.3f} m from the tool chain's first "
            f"joint, beyond its reach {reach:.3f} m"
        )
    return None


class ProgressWatch:
    """Watches a tool outside the tube for progress back towards it.

    Args:
        config: the configuration (``unreachable_time``, the tube radius).
        structure: the robot's structure (the velocity limits).
    """

    def __init__(self, config: ExecutorConfig, structure: RobotStructure) -> None:
        self.config = config
        self.structure = structure
        self._best = math.inf  # the closest Mahalanobis distance since the last progress
        self._since = 0.0  # when that progress was made [s]

    def reset(self) -> None:
        """Forget the progress (the tool is inside, or a new tube)."""
        self._best = math.inf

    def update(
        self, outside: bool, d: float, v_ref: FloatArray, time: float, step: float
    ) -> str | None:
        """One tick's watch; the reason the tube is unreachable once it is, else None.

        Args:
            outside: the tool is outside the tube (mode ``recovering``).
            d: its Mahalanobis distance to the tube at the clock.
            v_ref: the last command's joint velocities [rad/s], shape (n_joints,).
            time: the state's stamp [s].
            step: the clock [tube steps] (for the message).
        """
        cfg = self.config
        if not outside:
            self._best = math.inf
            return None
        moving = self.structure.speed_fraction(v_ref) > MOVING
        if moving or d < self._best - CLOSER * cfg.radius:
            self._best = d  # progress is measured from here on
            self._since = time
            return None
        if time - self._since >= cfg.unreachable_time:
            return (
                f"unreachable: the tool stayed {d:.2f} Mahalanobis units from the tube at step "
                f"{step:.1f} for {cfg.unreachable_time:.1f} s without getting closer"
            )
        return None
