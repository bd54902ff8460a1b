"""The executor: a measured state in, a command and a status out, every control tick.

:class:`Executor` runs one tube on one robot and orchestrates the pieces that each own a part
of its state: the tube clock (:mod:`executor.clock`, which also owns the tube), the approach
(:mod:`executor.approach`), the grasp gate (:mod:`executor.grasp`), the reachability watch
(:mod:`executor.reachability`), the feed-forward (:mod:`executor.feed_forward`) and the MPC
(:mod:`executor.mpc`). Its modes are :data:`executor.state.MODES`. How the modes, the clock,
the approach, the grasp gate and braking work together, and why: ``docs/tube_clock.md``; the
MPC's formulation: ``docs/mpc.md``.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from executor import safety
from executor.approach import Approach
from executor.clock import TubeClock
from executor.config import ExecutorConfig
from executor.constraints.stance import stance_velocity_target
from executor.errors import StateError
from executor.feed_forward import FeedForward
from executor.grasp import GraspGate
from executor.horizon import HorizonProblem
from executor.mpc import MPCResult, Observation, TubeMPC
from executor.reachability import ProgressWatch, out_of_reach
from executor.state import Command, Mode, RobotState, Status, check_state
from executor.tube import TubeData, TubeSpec, check_tube
from robot_models import FloatArray, Robot

if TYPE_CHECKING:
    from executor.planner import ApproachPlan


class Executor:
    """Execute one tube on one robot.

    Each :meth:`step`:

    1. checks the state (:func:`executor.state.check_state`);
    2. runs forward kinematics once (:meth:`executor.mpc.TubeMPC.observe`) and takes the tool
       chain's Jacobian for the feed-forward;
    3. moves the mode and the tube clock on (the approach, the clock, the grasp gate, the
       reachability watch);
    4. fills the horizon (the tube's mean and covariance at the nodes' clock values, or the
       approach reference) and solves the MPC QP;
    5. turns the first node into joint targets, sets the gripper, and passes the command
       through :mod:`executor.safety`; a failed or late solve brakes instead (mode
       ``decelerating``, the reason on ``status.last_error``).

    Args:
        robot: the robot from ``robot_models.load``.
        tube: the tube to execute.
        config: the configuration.
        object_position: where the object to grasp is [m], shape (3,), or None to take it
            from the tube's environment.
        plan_in_background: plan the approach on a worker thread, so that no tick waits
            for CasADi (:class:`executor.approach.Approach`; a daemon's choice); the default
            plans in the tick, deterministic in simulated time.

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
        plan_in_background: bool = False,
    ) -> None:
        self.robot = robot
        self.config = config if config is not None else ExecutorConfig()
        cfg = self.config
        self.mpc = TubeMPC(robot, cfg)
        self.structure = s = self.mpc.structure
        self._clock = TubeClock(cfg, s, check_tube(tube))
        self._grasp = GraspGate(cfg)
        if object_position is not None:
            self._grasp.set_object_position(object_position)
        self._approach = Approach(robot, cfg, s, background=plan_in_background)
        self._watch = ProgressWatch(cfg, s)
        self._ff = FeedForward(s, cfg.dt)
        self._posture: FloatArray | None = None
        if cfg.posture is not None:
            self._posture = robot.configuration(cfg.posture)
        self._anchors: FloatArray | None = None  # the stance frames at the first tick
        self._v_cmd: FloatArray | None = None  # the velocity targets last sent
        self._v_joints: FloatArray | None = None  # the joint velocities measured this tick
        self._hold: FloatArray | None = None  # where braking holds the joints at rest
        self._mode: Mode = "idle"
        self._last_error: str | None = None
        self._time = 0.0
        self._checked_reach = False
        self._status = Status(
            stamp=0.0,
            mode="idle",
            tube_id=self._clock.tube.id,
            progress=0.0,
            step=0.0,
            mahalanobis=math.nan,
            inside=False,
            slack=0.0,
            solve_time_ms=0.0,
            iterations=0,
            last_error=None,
        )

    # -- public ------------------------------------------------------------------------------

    @property
    def status(self) -> Status:
        """The status after the last tick (mode ``idle`` before the first)."""
        return self._status

    @property
    def approach_plan(self) -> ApproachPlan | None:
        """The CasADi-planned approach being followed, or None."""
        return self._approach.plan

    @property
    def approach_planning(self) -> bool:
        """An approach plan is being computed on the worker thread (``plan_in_background``)."""
        return self._approach.planning

    @property
    def tube(self) -> TubeData:
        """The tube being executed (checked)."""
        return self._clock.tube

    @property
    def object_position(self) -> FloatArray | None:
        """Where the executor believes the object to grasp is [m], or None."""
        return self._grasp.object_position(self._clock.tube)

    def set_object_position(self, position: FloatArray | None) -> None:
        """Tell the executor where the object to grasp is (None: use the tube's environment).

        Raises:
            TubeShapeError: for a shape other than (3,).
            NonFiniteError: for NaN or infinite numbers.
        """
        self._grasp.set_object_position(position)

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
        self._last_error = None
        self._checked_reach = False
        self._watch.reset()
        self._grasp.reset()
        obs = self.mpc.observation
        if old_mode in ("idle", "approach", "unreachable") or obs is None:
            self._mode = "idle" if old_mode == "idle" else "approach"
            self._clock.set_tube(data, 0.0)
            self._approach.reset()
        else:
            self._clock.set_tube(data, float(data.nearest_step(obs.tool_position)))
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
        """Run one control tick (the list in the class docstring).

        Args:
            state: the measured state.

        Returns:
            The command (always within the joint limits) and the status.

        Raises:
            StateError: for a state of the wrong size, with NaN or infinite numbers, or with a
                base quaternion far from unit norm.
        """
        t_start = time.perf_counter()
        s = self.structure
        # 1. the state
        q0, v0 = check_state(state, s, self.robot.name)
        if self._v_cmd is None:
            self._v_cmd = np.clip(v0[s.joint_v], -s.v_max, s.v_max)
        v_ref = self._v_cmd
        self._v_joints = v0[s.joint_v]
        # 2. kinematics, once
        obs = self.mpc.observe(q0, check=False)  # checked by check_state
        self._ff.observe(self.mpc.tool_jacobian()[:, s.tool_v])
        self._begin_tick(state, q0, obs)
        # 3. mode and clock
        problem, d = self._advance(q0, obs, v_ref)
        # 4. the horizon's solve (none: brake)
        result = self.mpc.solve(problem) if problem is not None else None
        # 5. the command
        gripper = self._grasp.command(
            self._clock.tube, self._mode, self._clock.step, obs.tool_position
        )
        q_t, v_t, failure = self._targets(q0[s.joint_q], v_ref, result, t_start)
        self._v_cmd = v_t
        mode: Mode = self._mode
        if failure is not None:
            mode = "decelerating"
            self._last_error = failure
        command = Command(stamp=state.stamp, q_target=q_t, v_target=v_t, gripper_closed=gripper)
        self._status = self._report(state.stamp, mode, d, result, gripper, t_start)
        return command, self._status

    # -- the tick ----------------------------------------------------------------------------

    def _begin_tick(self, state: RobotState, q0: FloatArray, obs: Observation) -> None:
        """The tick's bookkeeping: anchors and posture on the first tick, the reach test once."""
        if self._anchors is None:
            self._anchors = obs.stance_positions.copy()
            if self._posture is None:
                self._posture = q0.copy()
        if self._mode == "idle":
            self._mode = "approach"
        self._time = state.stamp
        if self._mode != "unreachable":
            self._last_error = None
        if not self._checked_reach:
            self._checked_reach = True
            reason = out_of_reach(
                self.structure,
                self._clock.tube,
                self.mpc.kin,
                obs.tool_position,
                self.config.reach_margin,
            )
            if reason is not None:
                self._go_unreachable(reason)

    def _advance(
        self, q0: FloatArray, obs: Observation, v_ref: FloatArray
    ) -> tuple[HorizonProblem | None, float]:
        """Move the mode and the clock on; the tick's horizon (None: brake) and distance d."""
        cfg, tube = self.config, self._clock.tube
        if self._mode == "unreachable":
            return None, tube.mahalanobis(obs.tool_position, self._clock.step)
        if self._mode == "approach":
            d0 = tube.mahalanobis(obs.tool_position, 0.0)
            if d0 <= cfg.approach_tolerance * cfg.radius:  # arrived: the clock starts
                self._mode = "tracking"
                self._clock.step = 0.0
                self._approach.end()
            else:
                return self._approach_problem(q0, obs, v_ref), d0
        return self._tracking_problem(q0, obs, v_ref)

    def _approach_problem(
        self, q0: FloatArray, obs: Observation, v_ref: FloatArray
    ) -> HorizonProblem | None:
        """The horizon towards the tube's first node (tube rows off), or None: unreachable."""
        tube = self._clock.tube
        ref = self._approach.reference(
            tube, q0, obs.tool_position, v_ref, self._time, self._anchors_or(obs), self._posture
        )
        if isinstance(ref, str):
            self._go_unreachable(ref)
            return None
        covs = np.repeat(tube.covariance[0][None], self.config.horizon, axis=0)
        return self._problem(q0, obs, v_ref, ref.means, covs, False, ref.joint_path)

    def _tracking_problem(
        self, q0: FloatArray, obs: Observation, v_ref: FloatArray
    ) -> tuple[HorizonProblem | None, float]:
        """Advance the clock along the tube; the horizon ahead (None: unreachable) and d."""
        cfg, clock = self.config, self._clock
        tube, tool, radius = clock.tube, obs.tool_position, cfg.radius
        # the tool now, and where it would stop: the clock waits for both to be inside
        d = tube.mahalanobis(tool, clock.step)
        rate = clock.rate(tool, v_ref[self.structure.tool], d, self._ff)
        new_step, grasp_error = self._grasp.gate(tube, tool, clock.step, clock.advanced(rate))
        if grasp_error is not None:
            self._last_error = grasp_error
        clock.step = new_step
        inside = d <= radius
        if clock.step >= tube.n_steps - 1.0 - 1e-9 and inside:
            self._mode = "done"
        elif inside:
            self._mode = "tracking"
        else:
            self._mode = "recovering"
        reason = self._watch.update(self._mode == "recovering", d, v_ref, self._time, clock.step)
        if reason is not None:
            self._go_unreachable(reason)
            return None, d
        steps = clock.node_steps(rate, cfg.horizon)
        if self._grasp.pending(tube, clock.step):
            steps = np.minimum(steps, float(tube.contact_onset(clock.step)))
        means, covs = tube.sample(steps)
        # far outside, no plan can be in the tube at the first nodes anyway: the tube rows are
        # switched off and the (Huber) tracking term alone brings the tool back
        far = d > cfg.tube_rows_off * radius
        problem = self._problem(q0, obs, v_ref, means, covs[1:], not far, None)
        problem.track_scale = min(1.0, cfg.track_huber * radius / max(d, 1e-12))
        return problem, d

    def _targets(
        self, q_j: FloatArray, v_ref: FloatArray, result: MPCResult | None, t_start: float
    ) -> tuple[FloatArray, FloatArray, str | None]:
        """The joint targets within the limits, and why they brake (None: they follow the plan).

        Args:
            q_j: measured joint positions [rad], shape (n_joints,).
            v_ref: the last command's joint velocities [rad/s], shape (n_joints,).
            result: the tick's solve, or None when there was none (unreachable).
            t_start: when the tick started (``time.perf_counter()``) [s].
        """
        cfg, s = self.config, self.structure
        failure: str | None = None
        if result is None:
            q_t, v_t = self._brake(q_j, v_ref)
        elif result.solution.found:
            q_t, v_t = result.q_target, result.v_target
            self._hold = None
        else:
            failure = f"QP {result.solution.status} after {result.solution.iterations} it"
            q_t, v_t = self._brake(q_j, v_ref)
        elapsed_ms = (time.perf_counter() - t_start) * 1e3
        if failure is None and result is not None and elapsed_ms > cfg.deadline_ms:
            failure = f"late tick: {elapsed_ms:.2f} ms > deadline {cfg.deadline_ms:.2f} ms"
            q_t, v_t = self._brake(q_j, v_ref)
        q_t, v_t, _ = safety.enforce_limits(s, q_t, v_t, v_ref, cfg.dt)
        safety.check_command(s, q_t, v_t, v_ref, cfg.dt)
        return q_t, v_t, failure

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
            base_target = pin.difference(self.robot.model, q0, base_goal)[: s.n_base]
        else:
            base_target = np.zeros(0)
        stance_v = stance_velocity_target(
            obs.stance_positions, self._anchors_or(obs), cfg.stance_gain, cfg.stance_max_speed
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
            v_track=self._ff.velocities(means),
            v_joints=self._v_joints,
        )

    def _report(
        self,
        stamp: float,
        mode: Mode,
        d: float,
        result: MPCResult | None,
        gripper: bool,
        t_start: float,
    ) -> Status:
        """The tick's status."""
        tube = self._clock.tube
        sol = result.solution if result is not None else None
        return Status(
            stamp=stamp,
            mode=mode,
            tube_id=tube.id,
            progress=self._clock.step / (tube.n_steps - 1),
            step=self._clock.step,
            mahalanobis=d,
            inside=bool(math.isfinite(d) and d <= self.config.radius),
            slack=float(result.slack.max()) if result is not None else 0.0,
            solve_time_ms=sol.solve_time * 1e3 if sol is not None else 0.0,
            iterations=sol.iterations if sol is not None else 0,
            last_error=self._last_error,
            gripper_closed=gripper,
            tick_time_ms=(time.perf_counter() - t_start) * 1e3,
        )

    # -- helpers -------------------------------------------------------------------------------

    def _anchors_or(self, obs: Observation) -> FloatArray:
        """Where the stance frames stood at the first tick (this tick's before it)."""
        return self._anchors if self._anchors is not None else obs.stance_positions

    def _go_unreachable(self, reason: str) -> None:
        self._mode = "unreachable"
        self._last_error = reason
        self.mpc.reset()

    def _brake(self, q_j: FloatArray, v_ref: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The braking command; once at rest it holds where the joints stopped."""
        if self._hold is None and np.all(v_ref == 0.0):
            self._hold = q_j.copy()
        return safety.braking_command(self.structure, q_j, v_ref, self.config.dt, self._hold)
