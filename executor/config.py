"""The executor's configuration: one frozen dataclass, validated on construction.

Units are SI throughout (s, m, rad). Cost weights are dimensionless multipliers of terms that
are each written in natural units (see :mod:`executor.objectives`). The control period ``dt``
is also the spacing of the horizon's nodes, so the previous solution shifts by exactly one node
every tick. How the defaults were chosen (horizon length, tuning): ``docs/mpc.md``; the clock's
and the approach's fields: ``docs/tube_clock.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import Literal

from executor.errors import ConfigError

ApproachPlanner = Literal["auto", "always", "never"]

POLYTOPE_FACES = (6, 12, 32, 42)
"""Face counts of the tube polytope that :mod:`executor.constraints.tube` can build."""


@functools.cache
def chi2_quantile(alpha: float, dof: int = 3) -> float:
    """The alpha-quantile of the chi-square distribution with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(alpha, dof))


@dataclass(frozen=True)
class ExecutorConfig:
    """Every tunable of the tube-following MPC.

    Attributes:
        dt: control period and spacing of the horizon nodes [s].
        horizon: number of horizon nodes N.
        alpha: tube confidence level; the tube at a step is the ellipsoid
            ``(p - mu)^T Sigma^-1 (p - mu) <= chi2_3(alpha)``.
        tube_faces: faces of the polytope inscribed in each node's ellipsoid (one of
            :data:`POLYTOPE_FACES`; more faces hug the ellipsoid closer and cost more rows).
        tube_margin: extra shrink of the inscribed polytope, as a fraction of the ellipsoid
            radius, so that a solution within OSQP's tolerance is still inside.
        w_track: weight of the tube-mean tracking term (Mahalanobis distance squared over
            chi2_3(alpha), summed over nodes).
        w_brake: weight of the tool's stopping point after the horizon (its squared
            Mahalanobis distance over chi2_3(alpha), as one node of ``w_track``; see
            :class:`executor.objectives.BrakingObjective`); 0 turns it off.
        tube_rows_off: the tube rows are switched off while the tool is more than this many
            tube radii from the mean (thrown far out, the tracking term alone brings it back;
            the rows come back on as it approaches).
        track_huber: the tracking term is quadratic up to this many tube radii from the mean
            and linear beyond (Huber).
        w_acc: weight of the joint acceleration term [per (rad/s^2)^2].
        w_vel: weight of the joint velocity term [per (rad/s)^2].
        w_posture: weight of the joint posture term [per rad^2].
        w_base: weight of the floating base's return to its posture [per m^2 or rad^2].
        w_base_vel: weight of the base twist [per (m/s)^2 or (rad/s)^2].
        slack_penalty: L1 penalty on the tube slack (exact: the slack is zero whenever an
            in-tube plan exists and the penalty exceeds the constraint's multiplier).
        clock_full_speed: the tube clock runs at full speed while the tool's Mahalanobis
            distance is below this fraction of the tube radius, slows linearly to a stop at the
            radius, and stays stopped outside.
        clock_speed_fraction: the clock also slows where the tube's mean runs faster than
            this fraction of the speed the tool can surely reach (``sigma_min(J)`` times the
            tool chain's smallest velocity limit); 0 turns that off.
        servo_lag: the servos' lag behind their commands [s]. The clock slows where the
            tube's mean moves so fast that the tool would trail it by more than half the
            tube's radius in its narrowest direction (0 turns that off), and a joint moving
            at v travels about ``v * servo_lag`` beyond its braking distance before it stops
            (the stopping points of :class:`executor.objectives.BrakingObjective` and of the
            clock, :mod:`executor.clock`); the joint-limit rows keep each joint's rest point
            ``q + servo_lag * v`` (measured position and velocity) inside its limits, where a
            servo with this first-order lag comes to rest
            (:class:`executor.constraints.JointLimitConstraint`). Set it to the robot's own
            servos' time constant; 0.05 s matches the simulator (``pft sim``).
        approach_speed: cruise speed of the straight approach to the tube's first node [m/s].
        approach_accel: acceleration of the straight approach [m/s^2].
        approach_tolerance: the approach ends when the tool's Mahalanobis distance to the first
            node is below this fraction of the tube radius.
        approach_stall_time: the direct approach is judged stuck when the joints are at rest
            and the tool has not come 1 mm closer to the first node for this long after its
            reference arrived [s].
        approach_planner: "auto" plans the approach with CasADi only when the direct approach
            is stuck, "always" plans it first, "never" only moves directly.
        approach_waypoints: waypoints of a planned approach.
        w_posture_approach: posture weight while following a planned approach (the planned
            joint path is the posture target) [per rad^2].
        grasp_tolerance: the gripper closes only when the tool is this close to the grasp
            point [m].
        grasp_timeout: the clock waits at most this long at a grasp for the tool to reach the
            object, then goes on with the gripper open and an error on status [s].
        deadline_ms: a tick that takes longer than this is late: the joints brake instead [ms].
        stance_gain: rate at which a stance wheel's drift from its anchor is corrected [1/s].
        stance_max_speed: cap on the drift-correction speed of a stance wheel [m/s].
        reach_margin: slack added to the tool chain's reach in the quick reachability test [m].
        unreachable_time: the tube is declared unreachable when the tool stays outside it, at
            rest and no closer, for this long [s].
        posture: name of a robot configuration used as the posture target, or None for the
            configuration of the first tick.
        osqp_eps_abs: OSQP absolute tolerance.
        osqp_eps_rel: OSQP relative tolerance.
        osqp_max_iter: OSQP iteration cap per tick. A capped solve whose iterate meets
            every row's bounds to ``osqp_accept_residual`` is used (the next tick's warm start
            carries on); otherwise it counts as failed.
        osqp_accept_residual: see ``osqp_max_iter`` (in the rows' units: rad, rad/s,
            rad/s^2, mm/s, tube radii).
        osqp_rho: OSQP's initial ADMM step size.
    """

    dt: float = 0.02
    horizon: int = 10
    alpha: float = 0.95
    tube_faces: int = 12
    tube_margin: float = 0.02
    w_track: float = 1.0
    w_brake: float = 30.0
    track_huber: float = 1.0
    tube_rows_off: float = 2.0
    w_acc: float = 0.1
    w_vel: float = 1.0
    w_posture: float = 1e-3
    w_base: float = 1e-1
    w_base_vel: float = 100.0
    slack_penalty: float = 20.0
    clock_full_speed: float = 0.8
    clock_speed_fraction: float = 0.7
    servo_lag: float = 0.05
    approach_speed: float = 0.1
    approach_accel: float = 0.2
    approach_tolerance: float = 0.5
    approach_stall_time: float = 1.0
    approach_planner: ApproachPlanner = "auto"
    approach_waypoints: int = 8
    w_posture_approach: float = 1.0
    grasp_tolerance: float = 0.05
    grasp_timeout: float = 3.0
    deadline_ms: float = 10.0
    stance_gain: float = 1.0
    stance_max_speed: float = 0.002
    reach_margin: float = 0.05
    unreachable_time: float = 4.0
    posture: str | None = None
    osqp_eps_abs: float = 1e-4
    osqp_eps_rel: float = 1e-4
    osqp_max_iter: int = 300
    osqp_accept_residual: float = 1e-2
    osqp_rho: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f.name, value, "must be finite")
        positive = (
            "dt",
            "approach_speed",
            "approach_accel",
            "deadline_ms",
            "osqp_eps_abs",
            "osqp_rho",
            "grasp_tolerance",
            "stance_max_speed",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(name, getattr(self, name), "must be > 0")
        non_negative = (
            "w_acc",
            "w_vel",
            "w_posture",
            "w_base",
            "w_base_vel",
            "w_posture_approach",
            "w_brake",
            "grasp_timeout",
            "approach_stall_time",
            "stance_gain",
            "clock_speed_fraction",
            "servo_lag",
            "reach_margin",
            "unreachable_time",
            "osqp_eps_rel",
            "osqp_accept_residual",
        )
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ConfigError(name, getattr(self, name), "must be >= 0")
        if not self.tube_rows_off >= 1.0:
            raise ConfigError("tube_rows_off", self.tube_rows_off, "must be >= 1")
        if not self.track_huber > 0:
            raise ConfigError("track_huber", self.track_huber, "must be > 0")
        if not self.w_track > 0:
            raise ConfigError("w_track", self.w_track, "must be > 0")
        if not self.slack_penalty > 0:
            raise ConfigError("slack_penalty", self.slack_penalty, "must be > 0")
        if not isinstance(self.horizon, int) or not 2 <= self.horizon <= 100:
            raise ConfigError("horizon", self.horizon, "must be an integer in [2, 100]")
        if not 0.0 < self.alpha < 1.0:
            raise ConfigError("alpha", self.alpha, "must be in (0, 1)")
        if self.tube_faces not in POLYTOPE_FACES:
            raise ConfigError("tube_faces", self.tube_faces, f"must be one of {POLYTOPE_FACES}")
        if not 0.0 <= self.tube_margin < 0.5:
            raise ConfigError("tube_margin", self.tube_margin, "must be in [0, 0.5)")
        if not 0.0 <= self.clock_full_speed < 1.0:
            raise ConfigError("clock_full_speed", self.clock_full_speed, "must be in [0, 1)")
        if not 0.0 < self.approach_tolerance <= 1.0:
            raise ConfigError("approach_tolerance", self.approach_tolerance, "must be in (0, 1]")
        if self.approach_planner not in ("auto", "always", "never"):
            raise ConfigError(
                "approach_planner", self.approach_planner, "must be 'auto', 'always' or 'never'"
            )
        if not isinstance(self.approach_waypoints, int) or not 1 <= self.approach_waypoints <= 50:
            raise ConfigError(
                "approach_waypoints", self.approach_waypoints, "must be an integer in [1, 50]"
            )
        if not isinstance(self.osqp_max_iter, int) or self.osqp_max_iter < 10:
            raise ConfigError("osqp_max_iter", self.osqp_max_iter, "must be an integer >= 10")
        if self.posture is not None and not isinstance(self.posture, str):
            raise ConfigError("posture", self.posture, "must be a configuration name or None")

    @property
    def chi2(self) -> float:
        """The ellipsoid level chi2_3(alpha) (squared Mahalanobis radius of the tube)."""
        return chi2_quantile(self.alpha)

    @property
    def radius(self) -> float:
        """The tube's Mahalanobis radius sqrt(chi2_3(alpha))."""
        return math.sqrt(self.chi2)
