"""The executor: a measured state in, a command and a status out, every control tick.

:class:`Executor` runs one tube on one robot. Each :meth:`Executor.step`:

1. checks the state (shapes, finite numbers, unit base quaternion);
2. runs forward kinematics once (:meth:`executor.mpc.TubeMPC.observe`);
3. moves the mode and the tube clock on (below);
4. fills the horizon (tube mean and covariance at the nodes' clock values, or the approach
   reference) and solves the MPC QP;
5. turns the first node into joint targets, sets the gripper, and passes the command through
   :mod:`executor.safety`; a failed or late solve brakes instead.

**Modes** (:data:`executor.state.MODES`). ``approach`` brings the tool to the tube's first
node: straight there at ``approach_speed`` (the QP tracks a reference point moving along the
segment, the tube rows off), or, when that gets stuck (at rest and no millimetre closer for
``approach_stall_time`` after the reference arrived) or ``approach_planner="always"``, along a
joint path planned by CasADi (:mod:`executor.planner`). Once the tool is within
``approach_tolerance`` of the tube radius of the first node, the clock starts (``tracking``).
The clock advances by ``rate * dt / tube.dt`` steps per tick, ``rate`` 1 while the tool's
Mahalanobis distance d is below ``clock_full_speed * r``, falling linearly to 0 at the radius r
and 0 outside (and below 1 where the tube's mean would outrun the tool, see
``clock_speed_fraction`` and ``servo_lag``): a pushed robot (``recovering``) first returns to
the tube where it left it, then carries on, with no catch-up lunge. d is the larger of the
tool's distance and that of the point where the tool would stop if the tool chain braked now
(from its velocity relative to the feed-forward, at the acceleration limits, behind the servos'
lag): a tool that comes back fast does not restart the clock as it crosses into the tube, only
once it can stop inside. The horizon's nodes sample the tube ahead at the same rate, and the
joint velocities that carry the tool along with those samples (the least-squares inverse of
the tool chain's Jacobian, :data:`FEED_FORWARD_DAMPING`) are the feed-forward that the QP's
velocity term is measured from (``HorizonProblem.v_track``). At the last step, inside, the mode
is ``done`` (the robot keeps holding the last node).

**Gripper.** It follows the tube's contact schedule, but closes only when the tool is within
``grasp_tolerance`` of the object (the point of the tube's environment nearest to the tube
mean where contact starts, or the position given to :meth:`Executor.set_object_position`);
until then the clock waits at the contact's first step, for at most ``grasp_timeout``.

**Unreachable.** A tube is unreachable, and the robot holds still (``unreachable``), when a
tube mean lies beyond the tool chain's reach from its first joint (plus ``reach_margin``), when
the approach planner finds no way to the first node, or when the tool stays outside the tube,
at rest and no closer, for ``unreachable_time``.

**Failures.** A solve that cannot be used (OSQP reports neither solved nor an iteration-capped
plan within ``osqp_accept_residual``), or a tick longer than ``deadline_ms``, gives a braking
command (:func:`executor.safety.braking_command`) and mode ``decelerating``; the reason is on
``status.last_error``. The next tick tries the QP again, warm-started from the last plan.

The tracking term is a Huber loss in the tool's Mahalanobis distance (quadratic up to
``track_huber`` radii, linear beyond, as IRLS weights), and the slack penalty is scaled the
same way: a tool thrown far out returns with a bounded effort shaped by the acceleration
cost, rather than bang-bang at every limit (which is both harsh and slow for ADMM).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pinocchio as pin

from executor import safety
from executor.config import ExecutorConfig
from executor.constraints.stance import stance_velocity_target
from executor.errors import (
    NonFiniteError,
    PlanningError,
    ReferenceSolveError,
    StateError,
    TubeShapeError,
)
from executor.horizon import HorizonProblem
from executor.mpc import MPCResult, Observation, TubeMPC
from executor.state import Command, Mode, RobotState, Status
from executor.tube import TASK_DIM, TubeData, TubeSpec, check_tube, nonfinite_indices
from robot_models import FloatArray, Robot

QUATERNION_TOL = 1e-3
"""Largest accepted | |base quaternion| - 1 | of a measured state (renormalised below it)."""

FEED_FORWARD_DAMPING = 0.01
"""Damping lambda of the feed-forward's least-squares inverse [m]: a tool velocity along a
direction where the tool chain's Jacobian has singular value sigma is followed with the gain
``sigma^2 / (sigma^2 + lambda^2)`` (near a singularity, less than fully)."""


class _StraightApproach:
    """A point moving from ``start`` to ``goal`` with a trapezoidal speed profile."""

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


class Executor:
    """Execute one tube on one robot.

    Args:
        robot: the robot from ``robot_models.load``.
        tube: the tube to execute.
        config: the configuration.
        object_position: where the object to grasp is [m], shape (3,), or None to take it
            from the tube's environment.

    Raises:
        TubeInputError: (and subclasses) for a tube that cannot be executed.
        NonFiniteError: for NaN or infinite numbers in the tube or the object position.
        RobotModelUnsupported: for a robot the executor cannot handle.
    """

    def __init__(
        self,
        robot: Robot,
        tube: TubeSpec,
        config: ExecutorConfig | None = None,
        *,
        object_position: FloatArray | None = None,
    ) -> None:
        self.robot = robot
        self.config = config if config is not None else ExecutorConfig()
        self.mpc = TubeMPC(robot, self.config)
        self.structure = self.mpc.structure
        self._tube = check_tube(tube)
        self._object_override: FloatArray | None = None
        if object_position is not None:
            self.set_object_position(object_position)
        self._model = robot.model
        s = self.structure
        self._posture: FloatArray | None = None
        if self.config.posture is not None:
            self._posture = robot.configuration(self.config.posture)
        self._anchors: FloatArray | None = None
        self._v_cmd: FloatArray | None = None
        self._hold: FloatArray | None = None
        self._gripper = False
        self._clock = 0.0
        self._rate = 0.0
        self._ff_now = np.zeros(s.n_tool)  # the feed-forward of the last tick's first interval
        self._v_max_tool = s.v_max[s.tool]
        self._v_tool_min = float(np.min(self._v_max_tool))
        self._lag_rate = self._lag_rates()
        self._stop_gain = 1.0 / (2.0 * s.a_max[s.tool])
        self._mode: Mode = "idle"
        self._last_error: str | None = None
        self._approach: _StraightApproach | None = None
        self._plan: Any = None
        self._planner: Any = None
        self._approach_t = 0.0
        self._approach_best = math.inf
        self._approach_best_t = 0.0
        self._planned_once = False
        self._unreachable_reason: str | None = None
        self._stuck_best = math.inf
        self._stuck_since = 0.0
        self._grasp_wait = 0.0
        self._grasp_given_up = -1
        self._time = 0.0
        self._checked_reach = False
        self._status = Status(
            stamp=0.0,
            mode="idle",
            tube_id=self._tube.id,
            progress=0.0,
            step=0.0,
            mahalanobis=math.nan,
            inside=False,
            slack=0.0,
            solve_time_ms=0.0,
            iterations=0,
            last_error=None,
        )
        self._n_joints = s.n_joints
        # SVD (U, singular values, V^T) of the tool chain's Jacobian at this tick's state
        self._chain_svd: tuple[FloatArray, FloatArray, FloatArray] = np.linalg.svd(
            np.zeros((TASK_DIM, s.n_tool)), full_matrices=False
        )

    # -- public ------------------------------------------------------------------------------

    @property
    def status(self) -> Status:
        """The status after the last tick (mode ``idle`` before the first)."""
        return self._status

    @property
    def approach_plan(self) -> Any:
        """The CasADi-planned approach being followed (an ``ApproachPlan``), or None."""
        return self._plan

    @property
    def tube(self) -> TubeData:
        """The tube being executed (checked)."""
        return self._tube

    @property
    def object_position(self) -> FloatArray | None:
        """Where the executor believes the object to grasp is [m], or None."""
        if self._object_override is not None:
            return self._object_override
        return self._environment_object()

    def set_object_position(self, position: FloatArray | None) -> None:
        """Tell the executor where the object to grasp is (None: use the tube's environment).

        Raises:
            TubeShapeError: for a shape other than (3,).
            NonFiniteError: for NaN or infinite numbers.
        """
        if position is None:
            self._object_override = None
            return
        p = np.array(position, dtype=np.float64)
        if p.shape != (TASK_DIM,):
            raise TubeShapeError("object_position", p.shape, "(3,)")
        bad = nonfinite_indices(p)
        if bad:
            raise NonFiniteError("object position", bad)
        self._object_override = p

    def set_tube(self, tube: TubeSpec | TubeData) -> None:
        """Replace the tube without a jump: continue from the new tube's nearest point.

        Before the clock has started (idle, approach) the approach restarts towards the new
        first node. Otherwise the clock jumps to the step of the new tube nearest
        (Mahalanobis) to the tool's last measured position, and the robot carries on from
        there (recovering first if it is outside the new tube there).

        Raises:
            TubeInputError: (and subclasses), as for the constructor; the old tube is kept.
        """
        data = tube if isinstance(tube, TubeData) else check_tube(tube)
        old_mode = self._mode
        self._tube = data
        self._lag_rate = self._lag_rates()
        self._last_error = None
        self._unreachable_reason = None
        self._checked_reach = False
        self._stuck_best = math.inf
        self._grasp_given_up = -1
        self._grasp_wait = 0.0
        obs = self.mpc.observation
        if old_mode in ("idle", "approach", "unreachable") or obs is None:
            self._mode = "idle" if old_mode == "idle" else "approach"
            self._clock = 0.0
            self._approach = None
            self._plan = None
            self._planned_once = False
        else:
            self._clock = float(data.nearest_step(obs.tool_position))
            self._mode = "tracking"
        self._hold = None

    def note_command(self, command: Command) -> None:
        """Take ``command`` as the last one sent (a daemon's braking command, not this tick's).

        The next tick's acceleration limits start from its velocity targets, so braking by the
        daemon and resuming the plan never step a joint's velocity by more than ``a_max * dt``.

        Raises:
            StateError: ``command.v_target`` is not of shape (n_joints,).
        """
        s = self.structure
        v = np.asarray(command.v_target, dtype=np.float64)
        if v.shape != (s.n_joints,):
            raise StateError("v_target", f"has shape {v.shape}, expected ({s.n_joints},)")
        self._v_cmd = np.clip(v, -s.v_max, s.v_max)
        self._hold = None

    def step(self, state: RobotState) -> tuple[Command, Status]:
        """Run one control tick.

        Args:
            state: the measured state.

        Returns:
            The command (always within the joint limits) and the status.

        Raises:
            StateError: for a state of the wrong size, with NaN or infinite numbers, or with a
                base quaternion far from unit norm.
        """
        t_start = time.perf_counter()
        cfg, s = self.config, self.structure
        q0, v0 = self._check_state(state)
        q_j = q0[s.joint_q]
        if self._v_cmd is None:
            self._v_cmd = np.clip(v0[s.joint_v], -s.v_max, s.v_max)
        v_ref = self._v_cmd
        obs = self.mpc.observe(q0, check=False)  # checked by _check_state
        self._chain_svd = np.linalg.svd(self.mpc.tool_jacobian()[:, s.tool_v], full_matrices=False)
        first = self._anchors is None
        if first:
            self._anchors = obs.stance_positions.copy()
            if self._posture is None:
                self._posture = q0.copy()
        if self._mode == "idle":
            self._mode = "approach"
        self._time = state.stamp
        result: MPCResult | None = None
        failure: str | None = None
        self._last_error = None if self._mode != "unreachable" else self._last_error

        if not self._checked_reach:
            self._checked_reach = True
            reason = self._reach_test(obs)
            if reason is not None:
                self._go_unreachable(reason)

        d = math.nan
        if self._mode == "unreachable":
            d = self._tube.mahalanobis(obs.tool_position, self._clock)
            q_t, v_t = self._brake(q_j, v_ref)
        else:
            problem, d = self._plan_tick(q0, obs, v_ref)
            if self._mode == "unreachable" or problem is None:
                q_t, v_t = self._brake(q_j, v_ref)
            else:
                result = self.mpc.solve(problem)
                if result.solution.found:
                    q_t, v_t = result.q_target, result.v_target
                    self._hold = None
                else:
                    failure = f"QP {result.solution.status} after {result.solution.iterations} it"
                    q_t, v_t = self._brake(q_j, v_ref)
        gripper = self._gripper_command(obs)
        elapsed_ms = (time.perf_counter() - t_start) * 1e3
        if failure is None and result is not None and elapsed_ms > cfg.deadline_ms:
            failure = f"late tick: {elapsed_ms:.2f} ms > deadline {cfg.deadline_ms:.2f} ms"
            q_t, v_t = self._brake(q_j, v_ref)
        q_t, v_t, _ = safety.enforce_limits(s, q_t, v_t, v_ref, cfg.dt)
        safety.check_command(s, q_t, v_t, v_ref, cfg.dt)
        self._v_cmd = v_t
        mode: Mode = self._mode
        if failure is not None:
            mode = "decelerating"
            self._last_error = failure
        command = Command(stamp=state.stamp, q_target=q_t, v_target=v_t, gripper_closed=gripper)
        radius = cfg.radius
        sol = result.solution if result is not None else None
        self._status = Status(
            stamp=state.stamp,
            mode=mode,
            tube_id=self._tube.id,
            progress=self._clock / (self._tube.n_steps - 1),
            step=self._clock,
            mahalanobis=d,
            inside=bool(math.isfinite(d) and d <= radius),
            slack=float(result.slack.max()) if result is not None else 0.0,
            solve_time_ms=sol.solve_time * 1e3 if sol is not None else 0.0,
            iterations=sol.iterations if sol is not None else 0,
            last_error=self._last_error,
            gripper_closed=gripper,
            tick_time_ms=(time.perf_counter() - t_start) * 1e3,
        )
        return command, self._status

    # -- state -------------------------------------------------------------------------------

    def _check_state(self, state: RobotState) -> tuple[FloatArray, FloatArray]:
        s = self.structure
        q = np.array(state.q, dtype=np.float64)
        v = np.array(state.v, dtype=np.float64)
        if q.shape != (s.nq,):
            raise StateError("q", f"has shape {q.shape}, expected ({s.nq},) for {self.robot.name}")
        if v.shape != (s.nv,):
            raise StateError("v", f"has shape {v.shape}, expected ({s.nv},) for {self.robot.name}")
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

    # -- reachability ------------------------------------------------------------------------

    def _reach_test(self, obs: Observation) -> str | None:
        """A reason the tube is certainly out of reach, or None."""
        s = self.structure
        if s.chain_root_frame is not None:
            origin = self.mpc.kin.position(s.chain_root_frame)
            reach = s.chain_reach + self.config.reach_margin
        else:  # no frame at the chain's root: bound the reach from the tool instead
            origin = obs.tool_position
            reach = 2.0 * s.chain_reach + self.config.reach_margin
        dist = np.linalg.norm(self._tube.mean - origin[None, :], axis=1)
        k = int(np.argmax(dist))
        if dist[k] > reach:
            return (
                f"unreachable: tube step {k} is {dist[k]:.3f} m from the tool chain's first "
                f"joint, beyond its reach {reach:.3f} m"
            )
        return None

    def _go_unreachable(self, reason: str) -> None:
        self._mode = "unreachable"
        self._unreachable_reason = reason
        self._last_error = reason
        self.mpc.reset()

    def _brake(self, q_j: FloatArray, v_ref: FloatArray) -> tuple[FloatArray, FloatArray]:
        s = self.structure
        if self._hold is None and np.all(v_ref == 0.0):
            self._hold = q_j.copy()
        q_t, v_t = safety.braking_command(s, q_j, v_ref, self.config.dt, self._hold)
        return q_t, v_t

    # -- the tick's horizon --------------------------------------------------------------------

    def _plan_tick(
        self, q0: FloatArray, obs: Observation, v_ref: FloatArray
    ) -> tuple[HorizonProblem | None, float]:
        """Advance mode and clock; the horizon problem of this tick and the distance d."""
        cfg, tube = self.config, self._tube
        radius = cfg.radius
        n = cfg.horizon
        if self._mode == "approach":
            d0 = tube.mahalanobis(obs.tool_position, 0.0)
            if d0 <= cfg.approach_tolerance * radius:
                self._mode = "tracking"
                self._clock = 0.0
                self._approach = None
                self._plan = None
            else:
                problem = self._approach_problem(q0, obs, v_ref)
                return problem, d0
        # tracking, recovering, done
        # the tool now, and where it would stop: the clock waits for both to be inside
        d = tube.mahalanobis(obs.tool_position, self._clock)
        d_stop = self._stopping_distance(obs, v_ref, d)
        rate = min(self._clock_rate(max(d, d_stop)), self._speed_rate())
        step_rate = cfg.dt / tube.dt
        new_clock = min(self._clock + rate * step_rate, tube.n_steps - 1.0)
        new_clock = self._grasp_gate(obs, new_clock)
        self._clock = new_clock
        self._rate = rate
        inside = d <= radius
        if self._clock >= tube.n_steps - 1.0 - 1e-9 and inside:
            self._mode = "done"
        elif inside:
            self._mode = "tracking"
        else:
            self._mode = "recovering"
        self._watch_stuck(d, v_ref)
        if self._mode == "unreachable":
            return None, d
        # the clock now (node 0) and at the nodes
        steps = self._clock + rate * step_rate * np.arange(n + 1, dtype=np.float64)
        if self._grasp_pending():
            steps = np.minimum(steps, float(tube.contact_onset(self._clock)))
        means, covs = tube.sample(steps)
        # far outside, no plan can be in the tube at the first nodes anyway: the tube rows are
        # switched off and the (Huber) tracking term alone brings the tool back
        far = d > cfg.tube_rows_off * radius
        problem = self._problem(q0, obs, v_ref, means, covs[1:], not far, None)
        problem.track_scale = min(1.0, cfg.track_huber * radius / max(d, 1e-12))
        return problem, d

    def _stopping_distance(self, obs: Observation, v_ref: FloatArray, d: float) -> float:
        """Mahalanobis distance of where the tool would stop if the tool chain braked now.

        Each tool-chain joint brakes from its velocity relative to the last feed-forward
        (``v = v_ref - b``) at its acceleration limit behind the servo's lag, over
        ``v |v| / (2 a_max) + servo_lag v``; the displacements are mapped by the tool chain's
        Jacobian at the measured configuration. The distance is a norm, so it is at most
        ``d + sigma_max(J) |travel| / sigma_min(Sigma)``; when that bound cannot slow the
        clock (the usual case while tracking) it is returned instead of the exact value.

        Args:
            obs: the measured kinematics.
            v_ref: the last command's joint velocities [rad/s], shape (n_joints,).
            d: the tool's own Mahalanobis distance now.
        """
        rel = v_ref[self.structure.tool] - self._ff_now
        stop = rel * (np.abs(rel) * self._stop_gain + self.config.servo_lag)
        u, sv, vt = self._chain_svd
        tube = self._tube
        k = min(max(math.floor(self._clock), 0), tube.n_steps - 2)
        # an interpolated covariance's smallest eigenvalue is at least its ends' smaller one
        sigma = min(float(tube.sigma_min[k]), float(tube.sigma_min[k + 1]))
        bound = d + float(sv[0] * np.linalg.norm(stop)) / sigma
        if bound <= self.config.clock_full_speed * self.config.radius:
            return bound
        point = obs.tool_position + (u * sv) @ (vt @ stop)
        return tube.mahalanobis(point, self._clock)

    def _clock_rate(self, d: float) -> float:
        r, full = self.config.radius, self.config.clock_full_speed
        if d <= full * r:
            return 1.0
        if d >= r:
            return 0.0
        return (r - d) / ((1.0 - full) * r)

    def _speed_rate(self) -> float:
        """The clock rate that keeps the tube mean at a speed the tool can follow (<= 1).

        Two limits over the steps the horizon spans: (1) the tool can surely move at
        ``sigma_min(J) * min(v_max)`` in any direction (J: the tool Jacobian w.r.t. the tool
        chain at the measured configuration), and the mean may use ``clock_speed_fraction``
        of that; (2) a servo lags its command by about ``servo_lag``, so at speed v the tool
        trails by ``v * servo_lag``, which must stay within half the tube's radius in its
        narrowest direction (``0.5 r sigma_min(Sigma)``). Where the demonstrations moved
        faster than that, the robot performs that part of the motion more slowly.
        """
        tube, cfg = self._tube, self.config
        first = max(math.floor(self._clock), 0)
        last = min(math.floor(self._clock + cfg.horizon * cfg.dt / tube.dt) + 1, tube.n_steps - 1)
        if last <= first:
            return 1.0
        # (2), precomputed per step by _lag_rates
        rate = min(1.0, float(self._lag_rate[first:last].min()))
        frac = cfg.clock_speed_fraction
        top = float(tube.speed[first:last].max())
        if frac > 0.0 and top > 0.0:
            sure = float(self._chain_svd[1][-1]) * self._v_tool_min
            rate = min(rate, frac * sure / top)
        return rate

    def _lag_rates(self) -> FloatArray:
        """Per tube step, the clock rate that keeps the servos' lag within half the radius.

        ``0.5 r sigma_min / (servo_lag * speed)`` (see :meth:`_speed_rate`), infinite where
        the mean stands still or ``servo_lag`` is 0; shape (n_steps - 1,).
        """
        tube, lag = self._tube, self.config.servo_lag
        allowed = 0.5 * self.config.radius * tube.sigma_min[:-1]
        moving = tube.speed * lag
        out: FloatArray = np.full(tube.speed.shape, np.inf)
        np.divide(allowed, moving, out=out, where=moving > 0.0)
        return out

    def _watch_stuck(self, d: float, v_ref: FloatArray) -> None:
        """Declare the tube unreachable when the tool stays outside, at rest, no closer."""
        cfg = self.config
        if self._mode != "recovering":
            self._stuck_best = math.inf
            return
        moving = float(np.max(np.abs(v_ref) / self.structure.v_max)) > 0.05
        if moving or d < self._stuck_best - 0.05 * cfg.radius:
            self._stuck_best = d  # progress is measured from here on
            self._stuck_since = self._time
            return
        if self._time - self._stuck_since >= cfg.unreachable_time:
            self._go_unreachable(
                f"unreachable: the tool stayed {d:.2f} Mahalanobis units from the tube at step "
                f"{self._clock:.1f} for {cfg.unreachable_time:.1f} s without getting closer"
            )

    def _problem(
        self,
        q0: FloatArray,
        obs: Observation,
        v_ref: FloatArray,
        means: FloatArray,
        covs: FloatArray,
        tube_active: bool,
        joint_path: FloatArray | None,
    ) -> HorizonProblem:
        """The horizon problem.

        Args:
            q0: measured configuration, shape (nq,).
            obs: its kinematics.
            v_ref: the last command's joint velocities [rad/s], shape (n_joints,).
            means: the reference now and at the nodes [m], shape (N + 1, 3).
            covs: the covariances at the nodes [m^2], shape (N, 3, 3).
            tube_active: False switches the tube rows off.
            joint_path: planned configurations at the nodes, shape (N, nq), overriding the
                posture targets; None for the posture.
        """
        cfg, s = self.config, self.structure
        posture = self._posture if self._posture is not None else q0
        n = cfg.horizon
        if joint_path is None:
            post_j = posture[s.joint_q]
            posture_tool = np.repeat(post_j[s.tool][None, :], n, axis=0)
            posture_other = post_j[s.other]
            base_goal = posture
            w_post = cfg.w_posture
        else:
            posture_tool = joint_path[:, s.joint_q[s.tool]]
            posture_other = joint_path[-1, s.joint_q[s.other]]
            base_goal = joint_path[-1]
            w_post = cfg.w_posture_approach
        if s.n_base:
            base_target = pin.difference(self._model, q0, base_goal)[: s.n_base]
        else:
            base_target = np.zeros(0)
        v_track = self._track_velocity(means)
        self._ff_now = v_track[0]
        anchors = self._anchors if self._anchors is not None else obs.stance_positions
        stance_v = stance_velocity_target(
            obs.stance_positions, anchors, cfg.stance_gain, cfg.stance_max_speed
        )
        return HorizonProblem(
            q0=q0,
            v_ref=v_ref,
            means=means[1:],
            covariances=covs,
            tube_active=tube_active,
            posture_tool=posture_tool,
            posture_other=posture_other,
            base_target=base_target,
            stance_velocity=stance_v,
            w_posture=w_post,
            v_track=v_track,
        )

    def _track_velocity(self, means: FloatArray) -> FloatArray:
        """Tool-chain joint velocities that move the tool with the reference, shape (N, n_tool).

        The reference's velocity over each interval, ``(means[k] - means[k-1]) / dt``, mapped
        by the damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1`` of the tool
        chain's Jacobian at the measured configuration (:data:`FEED_FORWARD_DAMPING`), and
        clipped to the velocity limits [rad/s].
        """
        u, sv, vt = self._chain_svd
        vel = (means[1:] - means[:-1]) / self.config.dt  # (N, 3) [m/s]
        out: FloatArray = ((vel @ u) * (sv / (sv * sv + FEED_FORWARD_DAMPING**2))) @ vt
        v_max = self._v_max_tool
        return np.minimum(np.maximum(out, -v_max), v_max)

    # -- approach ------------------------------------------------------------------------------

    def _approach_problem(
        self, q0: FloatArray, obs: Observation, v_ref: FloatArray
    ) -> HorizonProblem | None:
        cfg, tube = self.config, self._tube
        goal = tube.mean[0]
        n = cfg.horizon
        if self._approach is None and self._plan is None:
            self._approach_t = 0.0
            self._approach_best = math.inf
            self._approach_best_t = self._time
            if cfg.approach_planner == "always":
                if not self._make_plan(q0, obs):
                    return None
            else:
                self._approach = _StraightApproach(
                    obs.tool_position, goal, cfg.approach_speed, cfg.approach_accel
                )
        else:
            self._approach_t += cfg.dt
        dist = float(np.linalg.norm(obs.tool_position - goal))
        if dist < self._approach_best - 1e-3:
            self._approach_best = dist
            self._approach_best_t = self._time
        if self._plan is not None:
            duration = float(self._plan.duration)
        elif self._approach is not None:
            duration = self._approach.duration
        else:
            return None
        arrived = self._approach_t >= duration
        at_rest = float(np.max(np.abs(v_ref) / self.structure.v_max)) < 0.05
        if not at_rest:
            self._approach_best_t = max(self._approach_best_t, self._time - cfg.dt)
        if arrived and at_rest and self._time - self._approach_best_t > cfg.approach_stall_time:
            if self._plan is None and cfg.approach_planner != "never" and not self._planned_once:
                if not self._make_plan(q0, obs):
                    return None
            else:
                self._go_unreachable(
                    f"unreachable: the approach stalled {dist:.3f} m from the tube's first node"
                )
                return None
        times = self._approach_t + cfg.dt * np.arange(n + 1, dtype=np.float64)  # now, nodes
        covs = np.repeat(tube.covariance[0][None], n, axis=0)
        if self._plan is not None:
            means = self._plan.tool_at(times)
            path = self._plan.q_at(times[1:])
            return self._problem(q0, obs, v_ref, means, covs, False, path)
        if self._approach is None:
            return None
        means = self._approach.points(times)
        return self._problem(q0, obs, v_ref, means, covs, False, None)

    def _make_plan(self, q0: FloatArray, obs: Observation) -> bool:
        """Plan the approach with CasADi; False (and unreachable) when no plan exists."""
        from executor.planner import ApproachPlanner

        cfg = self.config
        self._planned_once = True
        anchors = self._anchors if self._anchors is not None else obs.stance_positions
        try:
            if self._planner is None:
                self._planner = ApproachPlanner(self.robot, cfg)
            self._plan = self._planner.plan(
                q0,
                self._tube.mean[0],
                self._tube.covariance[0],
                anchors,
                posture=self._posture,
            )
        except (PlanningError, ReferenceSolveError) as exc:
            self._go_unreachable(f"unreachable: {exc}")
            return False
        self._approach = None
        self._approach_t = 0.0
        self._approach_best = math.inf
        self._approach_best_t = self._time
        return True

    # -- gripper -------------------------------------------------------------------------------

    def _environment_object(self) -> FloatArray | None:
        tube = self._tube
        if not tube.environment:
            return None
        onsets = np.flatnonzero(tube.contact)
        if onsets.size == 0:
            return None
        grasp = tube.mean[int(onsets[0])]
        names = sorted(tube.environment)
        dists = [float(np.linalg.norm(tube.environment[k] - grasp)) for k in names]
        return tube.environment[names[int(np.argmin(dists))]]

    def _can_close(self, obs: Observation) -> bool:
        obj = self.object_position
        if obj is None:
            return True
        return bool(np.linalg.norm(obs.tool_position - obj) <= self.config.grasp_tolerance)

    def _grasp_pending(self) -> bool:
        """True while the clock waits at a contact's first step for the gripper to close."""
        tube = self._tube
        return (
            tube.contact_at(self._clock)
            and not self._gripper
            and self._grasp_given_up != tube.contact_onset(self._clock)
        )

    def _grasp_gate(self, obs: Observation, new_clock: float) -> float:
        """Hold the clock at a contact's first step until the gripper can close."""
        tube, cfg = self._tube, self.config
        if not tube.contact_at(new_clock) or self._gripper:
            self._grasp_wait = 0.0
            return new_clock
        onset = tube.contact_onset(new_clock)
        if self._grasp_given_up == onset or self._can_close(obs):
            return new_clock
        self._grasp_wait += cfg.dt
        if self._grasp_wait > cfg.grasp_timeout:
            self._grasp_given_up = onset
            obj = self.object_position
            gap = float(np.linalg.norm(obs.tool_position - obj)) if obj is not None else math.nan
            self._last_error = (
                f"grasp: the tool stayed {gap:.3f} m from the object (tolerance "
                f"{cfg.grasp_tolerance} m) for {cfg.grasp_timeout} s; going on with the "
                "gripper open"
            )
            return new_clock
        return max(self._clock, min(new_clock, float(onset)))

    def _gripper_command(self, obs: Observation) -> bool:
        tube = self._tube
        if self._mode in ("idle", "unreachable"):
            return self._gripper
        want = tube.contact_at(self._clock if self._mode != "approach" else 0.0)
        if not want:
            self._gripper = False
        elif not self._gripper:
            onset = tube.contact_onset(self._clock)
            if self._grasp_given_up != onset and self._can_close(obs):
                self._gripper = True
        return self._gripper
