"""The approach: bringing the tool to the tube's first node before the clock starts.

Straight there at ``approach_speed`` (:class:`StraightApproach`: the QP tracks a reference
point moving along the segment, the tube rows off), or, when that gets stuck or
``approach_planner="always"``, along a joint path planned by CasADi
(:class:`executor.planner.ApproachPlanner`). Stuck means: the reference has arrived, the joints
are at rest and the tool has come no millimetre closer to the first node for
``approach_stall_time``. A stuck planned approach, a stuck straight one that may not plan
(``approach_planner="never"``, or planned once already), and a planner that finds no path all
make the tube unreachable. Rationale: ``docs/tube_clock.md`` (approach).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from executor.config import ExecutorConfig
from executor.errors import PlanningError, ReferenceSolveError
from executor.structure import RobotStructure
from executor.tube import TubeData
from robot_models import FloatArray, Robot

if TYPE_CHECKING:
    from executor.planner import ApproachPlan, ApproachPlanner

STILL = 0.05
"""The joints are at rest when none moves faster than this fraction of its velocity limit."""

CLOSER = 1e-3
"""The tool gets closer when its distance to the first node drops by this much [m]."""


class StraightApproach:
    """A point moving from ``start`` to ``goal`` with a trapezoidal speed profile.

    Args:
        start: where the point starts [m], shape (3,).
        goal: where it ends [m], shape (3,).
        speed: cruise speed [m/s], > 0.
        accel: acceleration and deceleration [m/s^2], > 0.

    Attributes:
        length: the segment's length [m].
        duration: time to run it [s].
    """

    def __init__(self, start: FloatArray, goal: FloatArray, speed: float, accel: float) -> None:
        self.start = start.copy()
        self.goal = goal.copy()
        d = goal - start
        self.length = float(np.linalg.norm(d))
        self.direction = d / self.length if self.length > 0 else np.zeros(3)
        self.speed = speed
        self.accel = accel
        ramp = speed / accel
        if self.length >= speed * ramp:
            self.t_ramp = ramp
            self.duration = self.length / speed + ramp
            self.peak = speed
        else:
            self.t_ramp = math.sqrt(self.length / accel)
            self.duration = 2.0 * self.t_ramp
            self.peak = accel * self.t_ramp

    def distance(self, t: FloatArray) -> FloatArray:
        """Distance along the segment at times t [m]."""
        t = np.clip(t, 0.0, self.duration)
        a, tr, vp, T = self.accel, self.t_ramp, self.peak, self.duration
        up = 0.5 * a * t**2
        cruise = 0.5 * a * tr**2 + vp * (t - tr)
        down = self.length - 0.5 * a * (T - t) ** 2
        out: FloatArray = np.where(t < tr, up, np.where(t <= T - tr, cruise, down))
        return np.minimum(out, self.length)

    def points(self, t: FloatArray) -> FloatArray:
        """Reference points at times t, shape (len(t), 3)."""
        out: FloatArray = self.start[None, :] + self.distance(t)[:, None] * self.direction
        return out


@dataclass(frozen=True)
class ApproachReference:
    """The approach's reference for one tick's horizon.

    Attributes:
        means: the tool reference now and at the nodes [m], shape (N + 1, 3).
        joint_path: planned configurations at the nodes, shape (N, nq), or None on a
            straight approach.
    """

    means: FloatArray
    joint_path: FloatArray | None


class Approach:
    """The approach to the first node of the tube: straight, planned, or stuck.

    Args:
        robot: the robot (for the planner, made on first use).
        config: the configuration (``dt``, ``horizon``, the ``approach_*`` fields).
        structure: the robot's structure (the velocity limits).
    """

    def __init__(self, robot: Robot, config: ExecutorConfig, structure: RobotStructure) -> None:
        self.robot = robot
        self.config = config
        self.structure = structure
        self._path: StraightApproach | ApproachPlan | None = None
        self._planner: ApproachPlanner | None = None
        self._t = 0.0  # time since the path started [s]
        self._best = math.inf  # the tool's closest distance to the first node [m]
        self._best_t = 0.0  # when it got that close, or last moved [s]
        self._planned_once = False

    @property
    def plan(self) -> ApproachPlan | None:
        """The CasADi-planned approach being followed, or None."""
        return None if isinstance(self._path, StraightApproach) else self._path

    def end(self) -> None:
        """The tool has arrived: drop the path."""
        self._path = None

    def reset(self) -> None:
        """Start over (a new tube): drop the path, and the planner may plan again."""
        self._path = None
        self._planned_once = False

    def reference(
        self,
        tube: TubeData,
        q0: FloatArray,
        tool: FloatArray,
        v_ref: FloatArray,
        time: float,
        anchors: FloatArray,
        posture: FloatArray | None,
    ) -> ApproachReference | str:
        """This tick's reference towards the tube's first node, or why there is none.

        Args:
            tube: the tube.
            q0: the measured configuration, shape (nq,).
            tool: the measured tool position [m], shape (3,).
            v_ref: the last command's joint velocities [rad/s], shape (n_joints,).
            time: the state's stamp [s].
            anchors: where the stance frames must stay [m], shape (n_stance, 3).
            posture: the posture a planned path should end near, shape (nq,).

        Returns:
            The reference, or the reason the tube is unreachable.
        """
        cfg = self.config
        goal = tube.mean[0]
        path = self._path
        if path is None:
            self._t = 0.0
            self._best = math.inf
            self._best_t = time
            if cfg.approach_planner == "always":
                planned = self._plan_path(tube, q0, time, anchors, posture)
                if isinstance(planned, str):
                    return planned
                path = planned
            else:
                path = StraightApproach(tool, goal, cfg.approach_speed, cfg.approach_accel)
                self._path = path
        else:
            self._t += cfg.dt
        dist = float(np.linalg.norm(tool - goal))
        if dist < self._best - CLOSER:
            self._best = dist
            self._best_t = time
        arrived = self._t >= path.duration
        at_rest = self.structure.speed_fraction(v_ref) < STILL
        if not at_rest:
            self._best_t = max(self._best_t, time - cfg.dt)
        if arrived and at_rest and time - self._best_t > cfg.approach_stall_time:
            may_plan = cfg.approach_planner != "never" and not self._planned_once
            if not (isinstance(path, StraightApproach) and may_plan):
                return f"unreachable: the approach stalled {dist:.3f} m from the tube's first node"
            planned = self._plan_path(tube, q0, time, anchors, posture)
            if isinstance(planned, str):
                return planned
            path = planned
        times = self._t + cfg.dt * np.arange(cfg.horizon + 1, dtype=np.float64)  # now, nodes
        if isinstance(path, StraightApproach):
            return ApproachReference(path.points(times), None)
        return ApproachReference(path.tool_at(times), path.q_at(times[1:]))

    def _plan_path(
        self,
        tube: TubeData,
        q0: FloatArray,
        time: float,
        anchors: FloatArray,
        posture: FloatArray | None,
    ) -> ApproachPlan | str:
        """Plan the approach with CasADi and follow it; the reason when no plan exists."""
        from executor.planner import ApproachPlanner

        self._planned_once = True
        try:
            if self._planner is None:
                self._planner = ApproachPlanner(self.robot, self.config)
            plan = self._planner.plan(
                q0, tube.mean[0], tube.covariance[0], anchors, posture=posture
            )
        except (PlanningError, ReferenceSolveError) as exc:
            return f"unreachable: {exc}"
        self._path = plan
        self._t = 0.0
        self._best = math.inf
        self._best_t = time
        return plan
