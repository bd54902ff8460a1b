"""The approach: bringing the tool to the tube's first node before the clock starts.

Straight there at ``approach_speed`` (:class:`StraightApproach`: the QP tracks a reference
point moving along the segment, the tube rows off), or, when that gets stuck or
``approach_planner="always"``, along a joint path planned by CasADi
(:class:`executor.planner.ApproachPlanner`). Stuck means: the reference has arrived, the joints
are at rest and the tool has come no millimetre closer to the first node for
``approach_stall_time``. A stuck planned approach, a stuck straight one that may not plan
(``approach_planner="never"``, or planned once already), and a planner that finds no path all
make the tube unreachable. Rationale: ``docs/tube_clock.md`` (approach).

With ``background=True`` (the daemon's choice) the planner is built when the approach is made
and every plan runs on a worker thread (:class:`PlanJob`; IPOPT runs without Python's
interpreter lock), so no control tick waits for it: until the plan is there the reference holds
the tool where it was when planning began, and the plan starts from that tick's configuration.
Without it (the library's default, deterministic in simulated time) the tick plans.
"""

from __future__ import annotations

import math
import threading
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


class PlanJob(threading.Thread):
    """One approach plan computed on a thread of its own.

    Args:
        planner: the planner (used by this thread only while it runs).
        q0: the configuration the plan starts from, shape (nq,).
        mean: the tube's first node [m], shape (3,).
        covariance: its covariance [m^2], shape (3, 3).
        anchors: where the stance frames must stay [m], shape (n_stance, 3).
        posture: the posture the path should end near, shape (nq,), or None.
        tool: the tool's position when planning began [m], shape (3,): where the reference
            holds it meanwhile.

    Attributes:
        result: the plan, or the reason there is none (``"unreachable: ..."``), once done.
        wanted: False once the approach no longer wants it (a new tube): its result is dropped.
    """

    def __init__(
        self,
        planner: ApproachPlanner,
        q0: FloatArray,
        mean: FloatArray,
        covariance: FloatArray,
        anchors: FloatArray,
        posture: FloatArray | None,
        tool: FloatArray,
    ) -> None:
        super().__init__(name="approach-planner", daemon=True)
        self._planner = planner
        self._args = (q0.copy(), mean.copy(), covariance.copy(), anchors.copy())
        self._posture = None if posture is None else posture.copy()
        self.tool = tool.copy()
        self.result: ApproachPlan | str | None = None
        self.wanted = True

    def run(self) -> None:
        """Plan; keep the plan or the reason in :attr:`result`."""
        try:
            self.result = self._planner.plan(*self._args, posture=self._posture)
        except (PlanningError, ReferenceSolveError) as exc:
            self.result = f"unreachable: {exc}"
        except Exception as exc:  # a bug must not vanish with the thread
            self.result = f"unreachable: the approach planner failed: {exc!r}"


class Approach:
    """The approach to the first node of the tube: straight, planned, or stuck.

    Args:
        robot: the robot (for the planner, made on first use, or here when ``background``).
        config: the configuration (``dt``, ``horizon``, the ``approach_*`` fields).
        structure: the robot's structure (the velocity limits).
        background: plan on a worker thread (:class:`PlanJob`) instead of in the tick.
    """

    def __init__(
        self,
        robot: Robot,
        config: ExecutorConfig,
        structure: RobotStructure,
        *,
        background: bool = False,
    ) -> None:
        self.robot = robot
        self.config = config
        self.structure = structure
        self.background = background
        self._path: StraightApproach | ApproachPlan | None = None
        self._planner: ApproachPlanner | None = None
        self._job: PlanJob | None = None
        if background and config.approach_planner != "never":
            from executor.planner import ApproachPlanner

            self._planner = ApproachPlanner(robot, config)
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

    @property
    def planning(self) -> bool:
        """A plan is being computed on the worker thread for this approach."""
        return self._job is not None and self._job.wanted

    def reset(self) -> None:
        """Start over (a new tube): drop the path, and the planner may plan again."""
        self._path = None
        if self._job is not None:
            self._job.wanted = False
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
        if self.planning:
            polled = self._plan_path(tube, q0, time, anchors, posture, tool)
            if polled is None or isinstance(polled, str):
                return self._waiting(polled, tool)
        path = self._path
        if path is None:
            self._t = 0.0
            self._best = math.inf
            self._best_t = time
            if cfg.approach_planner == "always":
                planned = self._plan_path(tube, q0, time, anchors, posture, tool)
                if planned is None or isinstance(planned, str):
                    return self._waiting(planned, tool)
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
            planned = self._plan_path(tube, q0, time, anchors, posture, tool)
            if planned is None or isinstance(planned, str):
                return self._waiting(planned, tool)
            path = planned
        times = self._t + cfg.dt * np.arange(cfg.horizon + 1, dtype=np.float64)  # now, nodes
        if isinstance(path, StraightApproach):
            return ApproachReference(path.points(times), None)
        return ApproachReference(path.tool_at(times), path.q_at(times[1:]))

    def _waiting(self, reason: str | None, tool: FloatArray) -> ApproachReference | str:
        """While the worker plans, hold the tool where planning began; or why no plan exists.

        ``tool``: the tool's position now [m], shape (3,), held while a dropped plan ends.
        """
        if reason is not None:
            return reason
        job = self._job
        held = job.tool if job is not None and job.wanted else tool
        means = np.repeat(held[None, :], self.config.horizon + 1, axis=0)
        return ApproachReference(means, None)

    def _plan_path(
        self,
        tube: TubeData,
        q0: FloatArray,
        time: float,
        anchors: FloatArray,
        posture: FloatArray | None,
        tool: FloatArray,
    ) -> ApproachPlan | str | None:
        """Plan the approach with CasADi and follow it; the reason when no plan exists.

        In the background: start the plan (or wait for a dropped one to end) and return None;
        on a later tick, the finished plan (followed from then on) or its reason.
        """
        from executor.planner import ApproachPlanner

        if self.background:
            job = self._job
            if job is not None and job.is_alive():
                return None
            if job is not None and job.wanted:
                self._job = None
                if isinstance(job.result, str) or job.result is None:
                    return job.result or "unreachable: the approach planner gave no result"
                return self._follow(job.result, time)
            assert self._planner is not None
            self._planned_once = True
            self._job = PlanJob(
                self._planner, q0, tube.mean[0], tube.covariance[0], anchors, posture, tool
            )
            self._job.start()
            return None
        self._planned_once = True
        try:
            if self._planner is None:
                self._planner = ApproachPlanner(self.robot, self.config)
            plan = self._planner.plan(
                q0, tube.mean[0], tube.covariance[0], anchors, posture=posture
            )
        except (PlanningError, ReferenceSolveError) as exc:
            return f"unreachable: {exc}"
        return self._follow(plan, time)

    def _follow(self, plan: ApproachPlan, time: float) -> ApproachPlan:
        """Follow ``plan`` from ``time`` [s] on."""
        self._path = plan
        self._t = 0.0
        self._best = math.inf
        self._best_t = time
        return plan
