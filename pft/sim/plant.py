"""The simulated plant: joint servos with lag and saturation, a chassis carried by its legs, a box.

The plant stands in for the robot in tests, the recovery harness and the Zenoh simulator.
:meth:`Plant.step` takes the executor's :class:`~executor.state.Command` every control tick and
integrates it with a fixed internal step (:attr:`PlantConfig.substep`) for the tick's duration;
:attr:`Plant.state` is the measured :class:`~executor.state.RobotState` and :class:`PlantMetrics`
what was measured on the way (limit excesses, wheel drift, the box's state).

- **Joints**: every joint has a velocity servo with a first-order lag (``tau``) and rate
  saturation at its acceleration limit, a proportional position term (``kp``), targets clipped to
  the joint limits and no hard stops against the servo (any excess the commands cause is
  visible in the metrics).
- **Chassis** (a floating base): the stance wheels stay on their ground points; the chassis
  moves so that the legs' joint rates keep them there, and what they cannot is the wheel drift.
- **Pushes** (:mod:`pft.sim.disturbance`): a joint velocity impulse, a force on the tool through
  a joint-space admittance, a chassis push absorbed by the stance legs. The rates a force or a
  chassis push adds stop at a joint's position limit (its hard stop takes the load).
- **Box**: held while the gripper is closed near its grasp point; released near the platform it
  rests on it, elsewhere it drops to the ground (the surface it stood on, ``ground``).

The model, its equations and the reasons for the defaults: ``docs/simulation.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin
from numba import njit

from executor.state import Command, RobotState
from pft.errors import PftError
from pft.sim.disturbance import ChassisPush, Disturbance, JointImpulse, ToolForce
from robot_models import FloatArray, Kinematics, Robot

BoxState = Literal["none", "ground", "held", "platform", "dropped"]


class PlantError(PftError):
    """The plant was given something it cannot simulate (shape, NaN, unknown joint, ...)."""


class UnknownJoint(PlantError):
    """A push names a joint the robot does not have.

    Attributes:
        joint: the name asked for.
        available: the robot's joint names.
    """

    def __init__(self, joint: str, available: Sequence[str]) -> None:
        self.joint = joint
        self.available = list(available)
        super().__init__(f"unknown joint {joint!r}; available: {', '.join(self.available)}")


class UnsupportedDisturbance(PlantError):
    """A push the robot cannot take (a chassis push on a fixed-base arm)."""


@dataclass(frozen=True)
class PlantConfig:
    """Parameters of the simulated plant (see the module docstring for the model).

    Attributes:
        substep: internal integration step [s], > 0.
        kinematics_period: how often the Jacobians, the wheel drift and the push rates are
            evaluated [s], > 0; they are held over the sub-steps in between.
        tau: time constant of the joints' first-order velocity response [s], > 0.
        kp: position gain of the servo [1/s], >= 0; None means ``1 / (4 tau)`` (critically
            damped position loop).
        admittance_scale: scale of the joint-space admittance ``v_max / effort`` under a
            tool force [-], >= 0.
        drift_gain: fraction of the wheels' offset from their ground points removed per
            sub-step by the chassis solve [-], in [0, 1].
        grasp_tolerance: largest tool-to-grasp-point distance at which closing the gripper
            grasps the box [m].
        place_tolerance: largest horizontal distance of the released box from the platform's
            top centre for the box to rest on the platform [m].
        place_height_tolerance: how far below the platform top the box's bottom may be at
            release and still count as placed [m].
        max_drop: how far above the platform top the box's bottom may be at release and still
            land on it [m].
    """

    substep: float = 0.001
    kinematics_period: float = 0.01
    tau: float = 0.05
    kp: float | None = None
    admittance_scale: float = 1.0
    drift_gain: float = 1.0
    grasp_tolerance: float = 0.05
    place_tolerance: float = 0.10
    place_height_tolerance: float = 0.03
    max_drop: float = 0.15

    def __post_init__(self) -> None:
        for name in ("substep", "kinematics_period", "tau"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise PlantError(f"PlantConfig.{name} must be a positive number [s], got {value}")
        for name in (
            "admittance_scale",
            "grasp_tolerance",
            "place_tolerance",
            "place_height_tolerance",
            "max_drop",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise PlantError(f"PlantConfig.{name} must be >= 0, got {value}")
        if self.kp is not None and not (math.isfinite(self.kp) and self.kp >= 0.0):
            raise PlantError(f"PlantConfig.kp must be >= 0 [1/s] or None, got {self.kp}")
        if not (0.0 <= self.drift_gain <= 1.0):
            raise PlantError(f"PlantConfig.drift_gain must be in [0, 1], got {self.drift_gain}")

    @property
    def position_gain(self) -> float:
        """The servo's position gain in use [1/s]."""
        return 1.0 / (4.0 * self.tau) if self.kp is None else float(self.kp)


@dataclass
class PlantMetrics:
    """What the plant measured since the last :meth:`Plant.reset`.

    Attributes:
        time: simulated time [s].
        max_position_excess: largest distance of any joint beyond its position limits [rad].
        max_command_excess: largest distance of any commanded position target beyond the
            joint limits [rad] (the servo clips the target; this says the command was wrong).
        wheel_drift: current largest distance of a stance wheel from its ground point [m].
        max_wheel_drift: largest ``wheel_drift`` so far [m].
        commands: number of commands stepped.
        box_state: ``"none"`` (no box), ``"ground"``, ``"held"``, ``"platform"`` or
            ``"dropped"``.
        grasps: number of times the box was grasped.
        failed_grasps: gripper closings that found no box within tolerance.
    """

    time: float = 0.0
    max_position_excess: float = 0.0
    max_command_excess: float = 0.0
    wheel_drift: float = 0.0
    max_wheel_drift: float = 0.0
    commands: int = 0
    box_state: BoxState = "none"
    grasps: int = 0
    failed_grasps: int = 0


@dataclass
class _ActivePush:
    """A tool force or chassis push still acting: what it is and when it stops [s]."""

    push: ToolForce | ChassisPush
    until: float


@dataclass
class _Box:
    position: FloatArray  # grasp point (top centre), shape (3,) [m]
    height: float  # [m]
    platform: FloatArray | None  # platform top centre, shape (3,) [m]
    ground: float = 0.0  # height of the surface the box falls to [m]
    state: BoxState = "ground"
    offset: FloatArray = field(default_factory=lambda: np.zeros(3))  # box - tool while held


class Plant:
    """The simulated robot: steps commands, takes pushes, carries a box.

    Args:
        robot: the robot model (:func:`robot_models.load`).
        q0: initial configuration, shape (nq,) (free-flyer ``[xyz, quat xyzw, joints]`` for a
            floating base); the stance wheels' ground points are where they are in ``q0``.
        config: plant parameters.
        box: the box's grasp point (top centre) in world coordinates, shape (3,) [m], or None
            for no box.
        platform: the platform's top centre, shape (3,) [m], or None.
        box_height: the box's height [m] (its bottom is this far below the grasp point).
        ground: height of the surface the box stands on and falls to when released off the
            platform [m] (the ground, or the top of the scene's support).

    Raises:
        PlantError: ``q0`` of the wrong shape or not finite, bad box or platform.
    """

    def __init__(
        self,
        robot: Robot,
        q0: FloatArray,
        config: PlantConfig | None = None,
        *,
        box: FloatArray | None = None,
        platform: FloatArray | None = None,
        box_height: float = 0.0,
        ground: float = 0.0,
    ) -> None:
        self.robot = robot
        self.config = PlantConfig() if config is None else config
        self._kin = Kinematics(robot)
        model = robot.model
        self._nq, self._nv = int(model.nq), int(model.nv)
        self._sq, self._sv = robot.joint_slice_q, robot.joint_slice_v
        lim = robot.limits
        self._q_min = np.asarray(lim.q_min, dtype=float)
        self._q_max = np.asarray(lim.q_max, dtype=float)
        self._v_max = np.asarray(lim.v_max, dtype=float)
        self._a_max = np.asarray(lim.a_max, dtype=float)
        self._admittance = (
            self.config.admittance_scale
            * self._v_max
            / np.maximum(np.asarray(lim.effort, dtype=float), 1e-9)
        )
        self._names = list(lim.names)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._stance = tuple(robot.stance_frames) if robot.floating_base else ()
        self._tool_chain = robot.chain_joints(robot.tool_frame)
        self.reset(q0, box=box, platform=platform, box_height=box_height, ground=ground)

    # ------------------------------------------------------------------ state

    def reset(
        self,
        q0: FloatArray,
        *,
        box: FloatArray | None = None,
        platform: FloatArray | None = None,
        box_height: float = 0.0,
        ground: float = 0.0,
    ) -> RobotState:
        """Put the robot at rest at ``q0``, fix the stance wheels' ground points, place the box.

        Args:
            q0: configuration, shape (nq,).
            box: the box's grasp point, shape (3,) [m], or None.
            platform: the platform's top centre, shape (3,) [m], or None.
            box_height: the box's height [m].
            ground: height of the surface the box falls to off the platform [m].

        Returns:
            The state at time 0.
        """
        q = np.array(q0, dtype=float).reshape(-1)
        if q.shape != (self._nq,):
            raise PlantError(f"q0 has shape {np.shape(q0)}, expected ({self._nq},)")
        if not np.all(np.isfinite(q)):
            raise PlantError("q0 has NaN or infinite entries")
        if self.robot.floating_base:
            quat = q[3:7]
            norm = float(np.linalg.norm(quat))
            if norm < 1e-9:
                raise PlantError("q0's base quaternion is zero")
            q[3:7] = quat / norm
        self._q = q
        self._u = np.zeros(self.robot.n_joints)  # actuator velocity state [rad/s]
        self._v = np.zeros(self._nv)
        self._pushes: list[_ActivePush] = []
        self._push_plan: list[tuple[float, FloatArray]] = []
        self._base_map = np.zeros((6, self.robot.n_joints))
        self._base_bias = np.zeros(6)
        self._gripper_closed = False
        self._time = 0.0
        self.metrics = PlantMetrics()
        self._kin.update(self._q)
        self._anchors = np.array([self._kin.position(f) for f in self._stance]).reshape(-1, 3)
        self._box: _Box | None = None
        if box is not None:
            b = _point(box, "box")
            if not (math.isfinite(box_height) and box_height >= 0.0):
                raise PlantError(f"box_height must be >= 0 [m], got {box_height}")
            if not math.isfinite(ground):
                raise PlantError(f"ground must be a finite height [m], got {ground}")
            self._box = _Box(
                position=b,
                height=float(box_height),
                platform=None if platform is None else _point(platform, "platform"),
                ground=float(ground),
            )
            self.metrics.box_state = "ground"
        self._record_limits()
        return self.state

    @property
    def state(self) -> RobotState:
        """The measured state now (copies): configuration (nq,), velocity (nv,)."""
        return RobotState(stamp=self._time, q=self._q.copy(), v=self._v.copy())

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset` [s]."""
        return self._time

    @property
    def gripper_closed(self) -> bool:
        """Whether the gripper is closed."""
        return self._gripper_closed

    @property
    def box_position(self) -> FloatArray | None:
        """The box's grasp point now, shape (3,) [m], or None without a box."""
        return None if self._box is None else self._box.position.copy()

    @property
    def box_state(self) -> BoxState:
        """``"none"``, ``"ground"``, ``"held"``, ``"platform"`` or ``"dropped"``."""
        return "none" if self._box is None else self._box.state

    @property
    def box_placed(self) -> bool:
        """True when the box rests on the platform."""
        return self.box_state == "platform"

    def tool_position(self) -> FloatArray:
        """The tool frame's origin in world coordinates, shape (3,) [m]."""
        self._kin.update(self._q)
        return np.array(self._kin.position(self.robot.tool_frame), dtype=float)

    def wheel_offsets(self) -> FloatArray:
        """Each stance wheel's offset from its ground point, shape (n_stance, 3) [m]."""
        if not self._stance:
            return np.zeros((0, 3))
        self._kin.update(self._q)
        return np.array([self._kin.position(f) for f in self._stance]) - self._anchors

    # ------------------------------------------------------------------ pushes

    def apply(self, disturbance: Disturbance) -> None:
        """Apply a push now (see the module docstring for what each kind does).

        Args:
            disturbance: the push.

        Raises:
            UnknownJoint: a joint impulse names a joint the robot does not have.
            UnsupportedDisturbance: a chassis push on a robot without stance wheels.
        """
        if isinstance(disturbance, JointImpulse):
            idx = []
            for name in disturbance.joints:
                if name not in self._index:
                    raise UnknownJoint(name, self._names)
                idx.append(self._index[name])
            self._u[idx] += np.asarray(disturbance.delta_v)
            np.clip(self._u, -self._v_max, self._v_max, out=self._u)
        elif isinstance(disturbance, ToolForce):
            self._pushes.append(_ActivePush(disturbance, self._time + disturbance.duration))
        elif isinstance(disturbance, ChassisPush):
            if not self._stance:
                raise UnsupportedDisturbance(
                    f"a chassis push needs a floating base with stance wheels; "
                    f"{self.robot.name!r} has none"
                )
            self._pushes.append(_ActivePush(disturbance, self._time + disturbance.duration))
        else:
            raise PlantError(f"not a disturbance: {type(disturbance).__name__}")

    def tool_force_rates(self, force: FloatArray) -> FloatArray:
        """Joint rates a tool force would add now (see :class:`ToolForce`), shape (n_joints,).

        Args:
            force: force on the tool frame's origin in world axes [N], shape (3,).

        Returns:
            ``K J_tool_j^T force`` on the tool limb's joints, 0 elsewhere [rad/s].
        """
        f = _point(force, "force")
        self._kin.update(self._q)
        return self._push_rates(ToolForce(force=(f[0], f[1], f[2]), duration=1.0), None)

    def chassis_push_rates(self, linear: FloatArray, angular: FloatArray) -> FloatArray:
        """Joint rates a chassis push would add now (see :class:`ChassisPush`), (n_joints,).

        Args:
            linear: chassis velocity in world axes [m/s], shape (3,).
            angular: chassis angular velocity in world axes [rad/s], shape (3,).

        Returns:
            The stance legs' rates that carry the chassis at that twist with the wheels fixed,
            0 on the other joints [rad/s].

        Raises:
            UnsupportedDisturbance: the robot has no stance wheels.
        """
        if not self._stance:
            raise UnsupportedDisturbance(
                f"a chassis push needs a floating base with stance wheels; "
                f"{self.robot.name!r} has none"
            )
        lin, ang = _point(linear, "linear"), _point(angular, "angular")
        push = ChassisPush(linear=(lin[0], lin[1], lin[2]), angular=(ang[0], ang[1], ang[2]),
                           duration=1.0)  # fmt: skip
        self._kin.update(self._q)
        return self._push_rates(push, self._stance_jacobian())

    # ------------------------------------------------------------------ stepping

    def step(self, command: Command, dt: float) -> RobotState:
        """Carry out ``command`` for ``dt`` seconds and return the measured state.

        Args:
            command: joint targets (n_joints,) [rad], feed-forward rates (n_joints,) [rad/s]
                and the gripper.
            dt: duration [s], > 0; integrated in sub-steps of at most ``config.substep``.

        Returns:
            The state at the end of the interval.

        Raises:
            PlantError: a command of the wrong shape or with NaN/infinite entries, or a bad dt.
        """
        n = self.robot.n_joints
        q_target = np.asarray(command.q_target, dtype=float)
        v_target = np.asarray(command.v_target, dtype=float)
        if q_target.shape != (n,) or v_target.shape != (n,):
            raise PlantError(
                f"command has q_target {q_target.shape} and v_target {v_target.shape}, "
                f"expected ({n},) each"
            )
        if not (np.all(np.isfinite(q_target)) and np.all(np.isfinite(v_target))):
            raise PlantError("command has NaN or infinite entries")
        if not (math.isfinite(dt) and dt > 0.0):
            raise PlantError(f"dt must be a positive number [s], got {dt}")
        excess = np.maximum(q_target - self._q_max, self._q_min - q_target)
        self.metrics.max_command_excess = max(
            self.metrics.max_command_excess, float(np.max(excess, initial=0.0))
        )
        q_goal = np.clip(q_target, self._q_min, self._q_max)
        self._set_gripper(bool(command.gripper_closed))
        steps = max(1, math.ceil(dt / self.config.substep - 1e-9))
        h = dt / steps
        per = max(1, round(self.config.kinematics_period / h))
        start = self._time
        for k in range(0, steps, per):
            n = min(per, steps - k)
            self._refresh(n * h)
            times: FloatArray = start + h * np.arange(k, k + n, dtype=np.float64)  # sub-step starts
            self._advance(q_goal, v_target, h, times)
        self._time = start + dt
        self.metrics.time = self._time
        self._carry_box()
        self.metrics.commands += 1
        return self.state

    def _refresh(self, period: float) -> None:
        """Kinematics for the next ``period`` seconds: Jacobians, wheel drift, push rates."""
        self._kin.update(self._q)
        self._pushes = [p for p in self._pushes if p.until > self._time + 1e-12]
        j_stance = self._stance_jacobian() if self._stance else None
        self._push_plan = [(p.until, self._push_rates(p.push, j_stance)) for p in self._pushes]
        if j_stance is None:
            return
        offsets = np.array([self._kin.position(f) for f in self._stance]) - self._anchors
        drift = math.sqrt(float(np.max(np.einsum("ij,ij->i", offsets, offsets))))
        self.metrics.wheel_drift = drift
        if drift > self.metrics.max_wheel_drift:
            self.metrics.max_wheel_drift = drift
        # least squares of J_b v_b = -(J_j dq + g r / period): v_b = base_map dq + base_bias
        jb = j_stance[:, :6]
        try:
            solve = np.linalg.solve(jb.T @ jb, jb.T)
        except np.linalg.LinAlgError:  # stance wheels that cannot fix the chassis
            solve = np.linalg.pinv(jb)
        self._base_map = -solve @ j_stance[:, self._sv]
        self._base_bias = -(self.config.drift_gain / period) * (solve @ offsets.reshape(-1))

    def _advance(self, q_goal: FloatArray, v_ff: FloatArray, h: float, times: FloatArray) -> None:
        """Integrate the sub-steps starting at ``times`` (shape (k,)) with the held kinematics."""
        cfg = self.config
        extra = np.zeros((times.shape[0], self.robot.n_joints))
        for until, rates in self._push_plan:
            extra[times < until - 1e-12] += rates
        q_j = np.array(self._q[self._sq])
        rates, u_end, excess = _servo(
            q_j,
            self._u,
            q_goal,
            np.asarray(v_ff, dtype=float),
            extra,
            cfg.position_gain,
            1.0 - math.exp(-h / cfg.tau),
            h,
            self._q_min,
            self._q_max,
            self._v_max,
            self._a_max,
        )
        m = self.metrics
        m.max_position_excess = max(m.max_position_excess, excess)
        if self._stance:
            base = self._q[:7].copy()
            twists = rates @ self._base_map.T + self._base_bias
            for twist in twists:
                base = pin.integrate(_FREE_FLYER, base, twist * h)
            self._q = np.concatenate([base, q_j])
            v = np.concatenate([twists[-1], u_end])
        else:
            self._q = q_j
            v = u_end
        self._v = v
        self._time = float(times[-1] + h)

    def _stance_jacobian(self) -> FloatArray:
        """Stacked translational Jacobians of the stance wheels, shape (3 n_stance, nv)."""
        return np.vstack([self._kin.jacobian(f) for f in self._stance])

    def _push_rates(self, push: ToolForce | ChassisPush, j_stance: FloatArray | None) -> FloatArray:
        """Joint rates a still-acting push adds, shape (n_joints,) [rad/s]."""
        out = np.zeros(self.robot.n_joints)
        if isinstance(push, ToolForce):
            jac = np.asarray(self._kin.jacobian(self.robot.tool_frame), dtype=float)
            torque = jac[:, self._sv].T @ np.asarray(push.force)
            mask = np.zeros(self.robot.n_joints, dtype=bool)
            mask[self._tool_chain] = True
            out[mask] = self._admittance[mask] * torque[mask]
            return out
        if j_stance is None:
            return out
        rot = self._base_rotation()
        twist = np.concatenate([rot.T @ np.asarray(push.linear), rot.T @ np.asarray(push.angular)])
        out[:] = -np.linalg.pinv(j_stance[:, self._sv]) @ (j_stance[:, :6] @ twist)
        return out

    def _base_rotation(self) -> FloatArray:
        quat = self._q[3:7]  # x, y, z, w
        return np.asarray(pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).matrix())

    # ------------------------------------------------------------------ gripper and box

    def _set_gripper(self, closed: bool) -> None:
        box = self._box
        if closed and not self._gripper_closed:
            if box is not None and box.state != "held":
                tool = self.tool_position()
                if np.linalg.norm(tool - box.position) <= self.config.grasp_tolerance:
                    box.state = "held"
                    box.offset = box.position - tool
                    self.metrics.grasps += 1
                else:
                    self.metrics.failed_grasps += 1
            elif box is None:
                self.metrics.failed_grasps += 1
        elif not closed and self._gripper_closed and box is not None and box.state == "held":
            self._release(box)
        self._gripper_closed = closed
        if box is not None:
            self.metrics.box_state = box.state

    def _release(self, box: _Box) -> None:
        cfg = self.config
        bottom = float(box.position[2]) - box.height
        if box.platform is not None:
            horizontal = float(np.linalg.norm(box.position[:2] - box.platform[:2]))
            above = bottom - float(box.platform[2])
            if horizontal <= cfg.place_tolerance and -cfg.place_height_tolerance <= above <= (
                cfg.max_drop
            ):
                box.position = np.array(
                    [box.position[0], box.position[1], float(box.platform[2]) + box.height]
                )
                box.state = "platform"
                return
        box.position = np.array([box.position[0], box.position[1], box.ground + box.height])
        box.state = "dropped"

    def _carry_box(self) -> None:
        box = self._box
        if box is not None and box.state == "held":
            self._kin.update(self._q)
            box.position = np.asarray(self._kin.position(self.robot.tool_frame)) + box.offset

    def _record_limits(self) -> None:
        qj = self._q[self._sq]
        m = self.metrics
        excess = max(float((qj - self._q_max).max()), float((self._q_min - qj).max()))
        m.max_position_excess = max(m.max_position_excess, excess)
        m.time = self._time


_FREE_FLYER = pin.Model()
_FREE_FLYER.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")


@njit(cache=True, nogil=True)
def _servo(
    q: FloatArray,
    u: FloatArray,
    q_goal: FloatArray,
    v_ff: FloatArray,
    extra: FloatArray,
    kp: float,
    lag: float,
    h: float,
    q_min: FloatArray,
    q_max: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
) -> tuple[FloatArray, FloatArray, float]:
    """The joint servo over ``extra.shape[0]`` sub-steps of ``h`` seconds (in place).

    Args:
        q: joint positions [rad], shape (n,); advanced in place.
        u: actuator velocity states [rad/s], shape (n,); advanced in place.
        q_goal: position targets, clipped to the limits [rad], shape (n,).
        v_ff: feed-forward rates [rad/s], shape (n,).
        extra: rates added by pushes at each sub-step [rad/s], shape (k, n); a joint's push
            rate stops where it would carry the joint past a position limit (its hard stop).
        kp: position gain [1/s].
        lag: ``1 - exp(-h / tau)``.
        h: sub-step [s].
        q_min: lower position limits [rad], shape (n,).
        q_max: upper position limits [rad], shape (n,).
        v_max: velocity limits [rad/s], shape (n,).
        a_max: acceleration limits [rad/s^2], shape (n,).

    Returns:
        The joint rates used over each sub-step, shape (k, n) [rad/s]; the joint rates at the
        end of the last sub-step, shape (n,) [rad/s]; the largest position excess beyond the
        limits at the end of any sub-step [rad] (-inf when none is beyond).
    """
    k, n = extra.shape
    rates = np.empty((k, n))
    end = np.empty(n)
    worst = -np.inf
    for s in range(k):
        for i in range(n):
            w = v_ff[i] + kp * (q_goal[i] - q[i])
            w = min(max(w, -v_max[i]), v_max[i])
            du = (w - u[i]) * lag
            step = a_max[i] * h
            du = min(max(du, -step), step)
            u_new = min(max(u[i] + du, -v_max[i]), v_max[i])
            # trapezoidal rule: exact while the acceleration saturates
            own = 0.5 * (u[i] + u_new)
            # a push does not carry a joint past a position limit: its hard stop takes the load
            e = extra[s, i]
            if e > 0.0:
                e = min(e, max(0.0, (q_max[i] - q[i]) / h - own))
            elif e < 0.0:
                e = max(e, min(0.0, (q_min[i] - q[i]) / h - own))
            r = min(max(own + e, -v_max[i]), v_max[i])
            rates[s, i] = r
            end[i] = min(max(u_new + e, -v_max[i]), v_max[i])
            u[i] = u_new
            q[i] += r * h
            worst = max(worst, q[i] - q_max[i], q_min[i] - q[i])
    return rates, end, worst


def _point(value: FloatArray, what: str) -> FloatArray:
    p = np.array(value, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise PlantError(f"{what} must be 3 finite numbers [m], got {value!r}")
    return p
