"""The ``ready`` configuration of a robot: its tool chain away from singularities and joint limits.

A pick-and-place ready pose holds the tool where every direction of motion is easy (far from a
singularity), every joint far from its limits, and the tool above the work in front of the
robot, pointing down. :func:`choose_ready` finds one by optimisation; the shipped robot files
state in a comment that their ``ready`` comes from it and with which arguments.

**Variables.** The joints of the tool chain (:meth:`Robot.chain_joints` of the tool frame), less
the ones given in ``fixed``. Every other joint (legs, a floating base's pose) keeps its value in
the robot's default configuration (or the value in ``fixed``).

**Joint margins (hard).** Each variable stays at least ``margin`` of its range from both limits.
A range wider than 2 pi (a continuous joint, a UR joint's +-2 pi) is first clipped to
[-pi, pi]: the range a ready pose needs, centred on the joint's zero.

**Dexterity (maximised).** The smallest singular value ``sigma_min`` of the tool frame's
normalised Jacobian over the variables,

    J_n = [ J_lin / L ; w J_ang ]     (6 x k, Pinocchio's LOCAL_WORLD_ALIGNED)

where ``L`` [m] is the tool chain's length (the summed distances between successive joint
origins of the chain, from the first to the tool frame's origin: the same at every
configuration) and ``w`` = :data:`ANGULAR_WEIGHT`. ``J_lin / L`` is the tool's speed in chain
lengths per radian, ``J_ang`` its turn rate [rad/rad]; both are dimensionless, so
``sigma_min`` is too. The executor follows a position tube, so the position rows carry the
full weight and the orientation rows half: a wrist singularity (two wrist axes aligned) still
lowers ``sigma_min``, but a pose is not traded for one with a weaker position Jacobian to make
the wrist slightly more dexterous. With k < 6 joints it is the k-th singular value.

**Pick-and-place preferences (penalties).** In the base frame (the world for a fixed base, the
root body for a floating one; x forward, z up), with ``p`` the tool, ``r`` the first chain
joint's origin and ``s`` the shoulder (the origin of the first chain joint whose axis is more
than 45 degrees from vertical in the default configuration):

- pointing down: the tool axis within :data:`DOWN_CONE` of straight down. The tool axis is the
  direction from the tool frame's parent joint to the tool frame's origin when they are more
  than 5 mm apart, else that joint's axis (an end flange on a roll joint), unless given;
- in front: ``p - r`` at least :data:`FRONT_MIN` ``L`` forward and within
  :data:`FRONT_HALF_ANGLE` of straight ahead, and for a legged robot ``p`` ahead of its
  foremost stance frame (the box is in front of the feet, not between them);
- height: ``p`` at least :data:`FLOOR_CLEARANCE` ``L`` above the floor, and below the shoulder
  (or, when the shoulder is lower than :data:`LOW_SHOULDER` ``L`` above the floor, as for an arm
  standing on its base, no higher than that). The floor is the stance frames' mean height for a
  legged robot and the mounting plane z = 0 for a fixed base, unless given (``floor=-inf``
  drops it, for an arm hanging from its mount);
- the tool is the chain's lowest point: no joint past the shoulder (an elbow) below it, so the
  arm does not sweep through the work under it.

Each unmet preference adds ``PENALTY * violation**2`` (violations in chain lengths, or in the
cosine for the cone) to the objective ``-sigma_min``; a met one adds nothing, so where the
preferences can be met the result is the most dexterous pose that meets them. Two weak pulls
pick among poses of (nearly) equal ``sigma_min``: :data:`CENTRE_WEIGHT` towards the tool
straight ahead of ``r``, :data:`MIDDLE_WEIGHT` towards the middle of every variable's range.

**Search.** ``starts`` points drawn uniformly inside the margins (``numpy.random.default_rng
(seed)``) and the middle of the margins, each improved by L-BFGS-B (bounds = the margins,
finite-difference gradients); the :data:`POLISHED` best are improved further by Powell's
derivative-free method (L-BFGS-B stops early at the kinks of ``sigma_min``, where two singular
values cross) and the best is kept. The values are then rounded to ``decimals``
(0.01 rad in the shipped files), moving a value that would cross a margin one step inwards,
and the pose is evaluated again at the rounded values.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from robot_models.errors import ConfigurationError, RobotModelError
from robot_models.robot import FloatArray, Robot

ANGULAR_WEIGHT: Final = 0.5
"""Weight ``w`` of the Jacobian's angular rows against the position rows divided by ``L``."""

DOWN_CONE: Final = math.radians(20.0)
"""Largest preferred angle between the tool axis and straight down [rad]."""

FRONT_MIN: Final = 0.25
"""Least preferred forward distance of the tool from the first chain joint [chain lengths]."""

FRONT_HALF_ANGLE: Final = math.radians(30.0)
"""Largest preferred angle of the tool's horizontal offset from straight ahead [rad]."""

FLOOR_CLEARANCE: Final = 0.25
"""Least preferred height of the tool above the floor [chain lengths]."""

LOW_SHOULDER: Final = 0.5
"""A shoulder lower than this above the floor [chain lengths] caps the tool here instead."""

CENTRE_WEIGHT: Final = 0.01
"""Weight of the tool's squared sideways offset [chain lengths^2], a weak pull to straight ahead
(the first joint of most arms turns the whole arm about a vertical axis without changing
``sigma_min``; this picks the turn that faces forward)."""

MIDDLE_WEIGHT: Final = 1e-3
"""Weight of the variables' mean squared offset from the middle of their (clipped) ranges
[ranges^2], a weak pull that fixes the joints ``sigma_min`` does not depend on (a roll joint
turning the tool about its own axis) at the middle of their ranges."""

PENALTY: Final = 1000.0
"""Weight of a squared preference violation against ``sigma_min``."""

POLISHED: Final = 4
"""How many of the best local minima :func:`choose_ready` polishes with Powell's method."""

_TOOL_OFFSET_MIN: Final = 5e-3  # [m] a shorter tool offset gives no direction
_SHOULDER_TILT: Final = math.radians(45.0)  # a shoulder axis is further than this from vertical


@dataclass(frozen=True)
class ReadyPose:
    """A ready configuration and how good it is.

    Attributes:
        joints: the tool chain's joint values [rad or m], name -> value, base to tool (the
            fixed ones included).
        q: the whole configuration, shape (nq,).
        sigma_min: smallest singular value of the normalised tool Jacobian ``J_n`` [-].
        margin: the worst distance of a tool-chain joint from its limits, as a fraction of its
            (clipped) range [-].
        tool_position: the tool frame's origin in the base frame, shape (3,) [m].
        down_angle: angle between the tool axis and straight down [rad].
        penalty: the preferences' penalty (0 when every preference is met) plus the weak pulls
            to straight ahead and to mid-range [-].
        objective: ``penalty - sigma_min``, what the search minimises [-].
        violations: each preference's violation (0 when met) [-]: ``down`` (cosine short of
            the cone), ``front``, ``side``, ``feet``, ``floor``, ``lowest``, ``top`` (chain
            lengths).
    """

    joints: dict[str, float]
    q: FloatArray
    sigma_min: float
    margin: float
    tool_position: FloatArray
    down_angle: float
    penalty: float
    objective: float
    violations: dict[str, float]


class ReadyProblem:
    """The optimisation problem of :func:`choose_ready` for one robot.

    Args:
        robot: the robot; its tool frame's chain is optimised.
        margin: least distance of every variable from its limits, a fraction of its range, in
            [0, 0.5).
        fixed: joint name -> value [rad or m] held fixed (tool-chain joints so fixed are no
            variables; other joints replace the default configuration's value).
        floor: height of the floor in the base frame [m]; None for the default (the stance
            frames' mean height, or 0 for a fixed base); ``-math.inf`` for none.
        tool_axis: the tool's pointing direction in the tool frame, shape (3,); None for the
            default (see the module docstring).

    Attributes:
        robot: the robot.
        names: the variables' joint names, base to tool.
        lower: the variables' lower bounds (limit plus margin) [rad or m], shape (k,).
        upper: the variables' upper bounds [rad or m], shape (k,).
        length: the tool chain's length ``L`` [m].

    Raises:
        ConfigurationError: a ``fixed`` joint the robot lacks or a value outside its limits, or a
            margin outside [0, 0.5).
        RobotModelError: a tool chain without joints left to vary, or of zero length.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        margin: float = 0.25,
        fixed: Mapping[str, float] | None = None,
        floor: float | None = None,
        tool_axis: ArrayLike | None = None,
    ) -> None:
        if not 0.0 <= margin < 0.5:
            raise ConfigurationError(f"margin must be in [0, 0.5), got {margin}")
        self.robot = robot
        self._model = robot.model
        self._data = robot.create_data()
        lim = robot.limits
        index = {name: k for k, name in enumerate(lim.names)}
        fixed = dict(fixed or {})
        q0 = robot.configuration(robot.default_configuration)
        sq = robot.joint_slice_q
        for name, value in fixed.items():
            if name not in index:
                raise ConfigurationError(
                    f"fixed joint {name!r} is not a joint of {robot.name!r}; it has "
                    + ", ".join(lim.names)
                )
            k = index[name]
            if not lim.q_min[k] - 1e-9 <= value <= lim.q_max[k] + 1e-9:
                raise ConfigurationError(
                    f"fixed joint {name} = {value:.6g} is outside its limits "
                    f"[{lim.q_min[k]:.6g}, {lim.q_max[k]:.6g}]"
                )
            q0[sq.start + k] = value
        self._q0 = q0
        self._tool = robot.frame_id(robot.tool_frame)
        self.chain = robot.chain_joints(robot.tool_frame)
        self.chain_names = [lim.names[k] for k in self.chain]
        self._columns = [k for k in self.chain if lim.names[k] not in fixed]
        if not self._columns:
            raise RobotModelError(
                f"robot {robot.name!r}: the tool chain of {robot.tool_frame!r} has no joint left "
                "to vary"
            )
        self.names = [lim.names[k] for k in self._columns]
        self._iq = np.array([sq.start + k for k in self._columns])
        self._iv = np.array([robot.joint_slice_v.start + k for k in self._columns])
        lo, hi = self.clipped_range(self._columns)
        self._middle, self._span = 0.5 * (lo + hi), hi - lo
        self.lower = lo + margin * (hi - lo)
        self.upper = hi - margin * (hi - lo)
        self._chain_lo, self._chain_hi = self.clipped_range(self.chain)
        self._chain_iq = np.array([sq.start + k for k in self.chain])

        self._pinocchio_joints = [self._model.getJointId(n) for n in self.chain_names]
        self._forward(q0)
        origins = [self._data.oMi[j].translation for j in self._pinocchio_joints]
        origins.append(self._data.oMf[self._tool].translation)
        self.length = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(origins)))
        if self.length <= 0.0:
            raise RobotModelError(f"robot {robot.name!r}: the tool chain has zero length")
        self._shoulder = self._shoulder_joint()
        past = self._pinocchio_joints.index(self._shoulder) + 1
        self._past_shoulder = self._pinocchio_joints[past:]
        self._axis = self._tool_axis(tool_axis)
        self._stance = [robot.frame_id(f) for f in robot.stance_frames]
        base = self._base()
        stance_b = np.array(
            [base.actInv(self._data.oMf[f]).translation for f in self._stance]
        ).reshape(-1, 3)
        self._front_stance = float(stance_b[:, 0].max()) if len(stance_b) else -math.inf
        if floor is None:
            floor = float(stance_b[:, 2].mean()) if len(stance_b) else 0.0
        self.floor = float(floor)

    # ----------------------------------------------------------------------------------------
    # set-up

    def clipped_range(self, joints: Sequence[int]) -> tuple[FloatArray, FloatArray]:
        """The joints' ranges, a range wider than 2 pi clipped to [-pi, pi] [rad or m].

        Args:
            joints: indices into the robot's limits.

        Returns:
            Lower and upper ends, shape (len(joints),) each.
        """
        lo = np.array(self.robot.limits.q_min, dtype=float)[list(joints)]
        hi = np.array(self.robot.limits.q_max, dtype=float)[list(joints)]
        wide = hi - lo > 2.0 * math.pi
        lo[wide] = np.maximum(lo[wide], -math.pi)
        hi[wide] = np.minimum(hi[wide], math.pi)
        return lo, hi

    def _forward(self, q: FloatArray) -> None:
        pin.forwardKinematics(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)

    def _base(self) -> pin.SE3:
        """The base frame's pose in the world (after :meth:`_forward`)."""
        if self.robot.floating_base:
            return pin.SE3(self._data.oMi[1])
        return pin.SE3.Identity()

    def _shoulder_joint(self) -> int:
        base = self._base()
        for j in self._pinocchio_joints:
            axis = _joint_axis(self._model, j)
            world = base.rotation.T @ self._data.oMi[j].rotation @ axis
            if abs(float(world[2])) < math.cos(_SHOULDER_TILT):
                return j
        return self._pinocchio_joints[0]

    def _tool_axis(self, given: ArrayLike | None) -> FloatArray:
        if given is not None:
            axis = np.asarray(given, dtype=float).reshape(3)
        else:
            frame = self._model.frames[self._tool]
            offset = np.asarray(frame.placement.translation, dtype=float)
            rot = np.asarray(frame.placement.rotation, dtype=float)
            if np.linalg.norm(offset) > _TOOL_OFFSET_MIN:
                axis = rot.T @ offset
            else:
                axis = rot.T @ _joint_axis(self._model, int(frame.parentJoint))
        norm = float(np.linalg.norm(axis))
        if not norm > 0.0:
            raise ConfigurationError(f"tool_axis must be a non-zero vector, got {given!r}")
        return axis / norm

    # ----------------------------------------------------------------------------------------
    # evaluation

    def configuration(self, x: ArrayLike) -> FloatArray:
        """The whole configuration with the variables at ``x`` (shape (k,)), shape (nq,)."""
        q = self._q0.copy()
        q[self._iq] = np.asarray(x, dtype=float)
        return q

    def variables(self, q: ArrayLike) -> FloatArray:
        """The variables' values in the configuration ``q`` (shape (nq,)), shape (k,)."""
        return np.asarray(q, dtype=float)[self._iq].copy()

    def evaluate(self, x: ArrayLike) -> ReadyPose:
        """The pose with the variables at ``x`` (shape (k,)) and its figures of merit."""
        q = self.configuration(x)
        sigma, violations, p_b, down, regular = self._terms(q)
        penalty = self._penalty(violations, regular)
        values = q[self._chain_iq]
        span = self._chain_hi - self._chain_lo
        worst = float(np.min(np.minimum(values - self._chain_lo, self._chain_hi - values) / span))
        q.setflags(write=False)
        p_b.setflags(write=False)
        return ReadyPose(
            joints={n: float(v) for n, v in zip(self.chain_names, values, strict=True)},
            q=q,
            sigma_min=sigma,
            margin=worst,
            tool_position=p_b,
            down_angle=down,
            penalty=penalty,
            objective=penalty - sigma,
            violations=violations,
        )

    def objective(self, x: ArrayLike) -> float:
        """What the search minimises at ``x`` (shape (k,)): ``penalty - sigma_min`` [-]."""
        sigma, violations, _, _, regular = self._terms(self.configuration(x))
        return self._penalty(violations, regular) - sigma

    def _terms(self, q: FloatArray) -> tuple[float, dict[str, float], FloatArray, float, float]:
        """sigma_min, violations, tool position (base frame), down angle, regularisation."""
        model, data = self._model, self._data
        jac = pin.computeFrameJacobian(model, data, q, self._tool, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(model, data, self._tool)
        jn = np.asarray(jac, dtype=float)[:, self._iv]
        jn = np.vstack([jn[:3] / self.length, ANGULAR_WEIGHT * jn[3:]])
        sigma = float(np.linalg.svd(jn, compute_uv=False)[-1])

        base = self._base()
        tool = base.actInv(data.oMf[self._tool])
        p = np.asarray(tool.translation, dtype=float)
        s = np.asarray(base.actInv(data.oMi[self._shoulder]).translation, dtype=float)
        root = np.asarray(base.actInv(data.oMi[self._pinocchio_joints[0]]).translation)
        axis = np.asarray(tool.rotation, dtype=float) @ self._axis
        cos_down = float(-axis[2])
        ell = self.length
        d = (p - root) / ell
        out = {
            "down": max(0.0, math.cos(DOWN_CONE) - cos_down),
            "front": max(0.0, FRONT_MIN - d[0]),
            "side": max(0.0, abs(d[1]) - math.tan(FRONT_HALF_ANGLE) * max(d[0], 0.0)),
            "feet": max(0.0, self._front_stance - p[0]) / ell,
        }
        heights = [float(base.actInv(data.oMi[j]).translation[2]) for j in self._past_shoulder]
        out["lowest"] = max([0.0] + [(p[2] - z) / ell for z in heights])
        top = s[2]
        if math.isfinite(self.floor):
            out["floor"] = max(0.0, self.floor + FLOOR_CLEARANCE * ell - p[2]) / ell
            if s[2] - self.floor < LOW_SHOULDER * ell:
                top = self.floor + LOW_SHOULDER * ell
        out["top"] = max(0.0, p[2] - top) / ell
        down = math.acos(max(-1.0, min(1.0, cos_down)))
        x = q[self._iq]
        middle = float(np.mean(((x - self._middle) / self._span) ** 2))
        regular = CENTRE_WEIGHT * float(d[1]) ** 2 + MIDDLE_WEIGHT * middle
        return sigma, out, p, down, regular

    @staticmethod
    def _penalty(violations: Mapping[str, float], regular: float) -> float:
        return PENALTY * float(sum(v * v for v in violations.values())) + regular

    # ----------------------------------------------------------------------------------------
    # search

    def local(self, x0: ArrayLike) -> FloatArray:
        """A local minimum of :meth:`objective` from ``x0`` (shape (k,)), inside the margins."""
        start = np.clip(np.asarray(x0, dtype=float), self.lower, self.upper)
        result = minimize(
            self.objective,
            start,
            method="L-BFGS-B",
            bounds=list(zip(self.lower, self.upper, strict=True)),
            options={"maxiter": 500, "ftol": 1e-10, "gtol": 1e-7, "eps": 1e-6},
        )
        return np.clip(np.asarray(result.x, dtype=float), self.lower, self.upper)

    def polish(self, x0: ArrayLike) -> FloatArray:
        """A local minimum of :meth:`objective` from ``x0`` (shape (k,)) by Powell's method.

        Derivative-free, so it also moves along the kinks of ``sigma_min`` (where two singular
        values cross) at which :meth:`local`'s line search stops early.
        """
        start = np.clip(np.asarray(x0, dtype=float), self.lower, self.upper)
        result = minimize(
            self.objective,
            start,
            method="Powell",
            bounds=list(zip(self.lower, self.upper, strict=True)),
            options={"xtol": 1e-4, "ftol": 1e-10, "maxfev": 20000},
        )
        return np.clip(np.asarray(result.x, dtype=float), self.lower, self.upper)

    def rounded(self, x: ArrayLike, decimals: int) -> FloatArray:
        """``x`` (shape (k,)) rounded to ``decimals``, a value crossing a margin moved inwards."""
        step = 10.0**-decimals
        r = np.round(np.asarray(x, dtype=float), decimals)
        r = np.where(r < self.lower, r + step, r)
        r = np.where(r > self.upper, r - step, r)
        return np.asarray(np.round(r, decimals), dtype=float)


def _joint_axis(model: pin.Model, joint: int) -> FloatArray:
    """The axis of a one-DOF joint in its own frame, shape (3,).

    Its motion subspace's angular part (a revolute joint), else its linear part (prismatic).
    """
    jmodel = model.joints[joint]
    jdata = jmodel.createData()
    jmodel.calc(jdata, pin.neutral(model))
    motion = np.asarray(jdata.S, dtype=float).reshape(6, -1)[:, 0]
    axis = motion[3:] if np.linalg.norm(motion[3:]) > 0.0 else motion[:3]
    return axis / float(np.linalg.norm(axis))


def choose_ready(
    robot: Robot,
    *,
    margin: float = 0.25,
    starts: int = 64,
    seed: int = 0,
    fixed: dict[str, float] | None = None,
    floor: float | None = None,
    tool_axis: ArrayLike | None = None,
    decimals: int | None = 2,
) -> ReadyPose:
    """A ready configuration of ``robot``'s tool chain (the procedure: the module docstring).

    Args:
        robot: the robot.
        margin: least distance of every varied joint from its limits, a fraction of its
            (clipped) range.
        starts: random starts of the local search (the middle of the margins is one more).
        seed: seed of the random starts.
        fixed: joint name -> value [rad or m] held fixed.
        floor: the floor's height in the base frame [m]; None for the default, ``-math.inf``
            for none.
        tool_axis: the tool's pointing direction in the tool frame, shape (3,); None for the
            default.
        decimals: the joint values are rounded to this many decimals [rad or m]; None keeps
            them exact.

    Returns:
        The best pose found.

    Raises:
        ConfigurationError: bad ``margin`` or ``fixed``.
        RobotModelError: a tool chain with no joint to vary.
    """
    problem = ReadyProblem(robot, margin=margin, fixed=fixed, floor=floor, tool_axis=tool_axis)
    rng = np.random.default_rng(seed)
    k = len(problem.names)
    candidates = [0.5 * (problem.lower + problem.upper)]
    candidates += list(rng.uniform(problem.lower, problem.upper, size=(starts, k)))
    found = sorted(
        ((problem.objective(x), tuple(x)) for x in map(problem.local, candidates)),
        key=lambda item: item[0],
    )
    polished = [problem.polish(np.array(x)) for _, x in found[:POLISHED]]
    best_x = min(polished, key=problem.objective)
    if decimals is not None:
        best_x = problem.rounded(best_x, decimals)
    return problem.evaluate(best_x)
