"""One typed object for every robot: its Pinocchio model, frames, limits and named configurations.

:func:`load` is the entry point::

    robot = robot_models.load("athlete")        # floating base: nq = 43, nv = 42
    q = robot.configuration("manipulate")       # (nq,) copy
    kin = robot_models.Kinematics(robot)        # the one owner of a pin.Data

Configuration layout: for a floating-base robot ``q = [base xyz [m], base quaternion (x, y, z,
w), joints [rad]]`` with ``nq = 7 + n`` and ``v = [base linear, base angular (local frame),
joints]`` with ``nv = 6 + n`` (Pinocchio's free-flyer convention); for a fixed-base robot q and v
are the joints only. :attr:`Robot.joint_slice_q` and :attr:`Robot.joint_slice_v` say where the
actuated joints sit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from robot_models.errors import (
    ConfigurationError,
    RobotModelError,
    UnknownConfiguration,
    UnknownFrame,
)

FloatArray = NDArray[np.float64]


def _frozen(values: ArrayLike, what: str, n: int) -> FloatArray:
    """A read-only float copy of ``values``, checked to have shape (n,)."""
    arr = np.array(values, dtype=np.float64)
    if arr.shape != (n,):
        raise RobotModelError(f"{what} has shape {arr.shape}, expected ({n},)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Limits of the actuated joints, in model order.

    Arrays are read-only; copy them before changing them.

    Attributes:
        names: joint names, shape (n,).
        q_min: lower position limits [rad], shape (n,).
        q_max: upper position limits [rad], shape (n,).
        v_max: velocity limits [rad/s], shape (n,), symmetric (|v| <= v_max).
        a_max: acceleration limits [rad/s^2], shape (n,), symmetric.
        effort: torque limits [N m], shape (n,), symmetric.
    """

    names: tuple[str, ...]
    q_min: FloatArray
    q_max: FloatArray
    v_max: FloatArray
    a_max: FloatArray
    effort: FloatArray

    def __post_init__(self) -> None:
        n = len(self.names)
        object.__setattr__(self, "names", tuple(self.names))
        for attr in ("q_min", "q_max", "v_max", "a_max", "effort"):
            object.__setattr__(self, attr, _frozen(getattr(self, attr), f"limits.{attr}", n))
        bad = [nm for nm, lo, hi in zip(self.names, self.q_min, self.q_max, strict=True) if lo > hi]
        if bad:
            raise RobotModelError(f"joints {bad} have q_min > q_max")
        for attr in ("v_max", "a_max"):
            values = getattr(self, attr)
            if not np.all(np.isfinite(values) & (values > 0)):
                raise RobotModelError(f"limits.{attr} must be finite and > 0, got {values}")

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.names)

    def violations(self, q_joints: ArrayLike, tol: float = 0.0) -> list[str]:
        """Joints whose position is outside ``[q_min - tol, q_max + tol]``.

        Args:
            q_joints: joint positions [rad], shape (n,).
            tol: tolerance [rad].

        Returns:
            One ``"name = value not in [lo, hi]"`` per violating joint; empty when all hold.
        """
        q = np.asarray(q_joints, dtype=np.float64)
        if q.shape != (self.n,):
            raise ConfigurationError(f"joint positions have shape {q.shape}, expected ({self.n},)")
        out = []
        for k in np.flatnonzero((q < self.q_min - tol) | (q > self.q_max + tol)):
            out.append(
                f"{self.names[k]} = {q[k]:.6g} not in [{self.q_min[k]:.6g}, {self.q_max[k]:.6g}]"
            )
        return out


@dataclass(frozen=True, eq=False)
class Robot:
    """A robot model ready for kinematics, the executor and drawing.

    Build one with :func:`load`. The Pinocchio model is never mutated after load; make a data
    object per user with :meth:`create_data` (or use :class:`robot_models.Kinematics`, which
    owns one).

    Attributes:
        name: the robot's name (its robot file's ``name``): the key chunk of its Zenoh keys.
        model: the Pinocchio model.
        floating_base: True when the root joint is a free flyer: ``q = [base xyz, base
            quaternion (x, y, z, w), joints]``, ``nq = 7 + n``, ``nv = 6 + n``.
        tool_frame: the frame the executor keeps in the tube.
        stance_frames: frames that stand on the ground and are held still; () for arms.
        limits: limits of the actuated joints.
        configurations: name -> configuration q, shape (nq,), read-only. The first entry is
            the configuration to start from (:attr:`default_configuration`).
        stance_height: height of the stance frames above the ground when they touch it [m]
            (a wheel's or a foot's radius: the stance frames are wheel or foot centres); 0 for
            a fixed base.
        urdf: the URDF file the model was built from, if any (for geometry and drawing).
        source: the robot file the robot was loaded from, if any.
        description: free text from the robot file.
        package_dirs: directories for the URDF's ``package://`` URIs (for geometry).
        srdf: the SRDF file, if any.
        disabled_collisions: link pairs the SRDF says never collide (or need not be checked).
    """

    name: str
    model: pin.Model = field(repr=False)
    floating_base: bool
    tool_frame: str
    stance_frames: tuple[str, ...]
    limits: JointLimits = field(repr=False)
    configurations: dict[str, FloatArray] = field(repr=False)
    stance_height: float = 0.0
    urdf: Path | None = None
    source: Path | None = None
    description: str = ""
    package_dirs: tuple[Path, ...] = ()
    srdf: Path | None = None
    disabled_collisions: tuple[tuple[str, str], ...] = ()
    _frame_ids: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        ids: dict[str, int] = {}
        for k, frame in enumerate(self.model.frames):
            ids.setdefault(frame.name, k)
        object.__setattr__(self, "_frame_ids", ids)
        object.__setattr__(self, "stance_frames", tuple(self.stance_frames))
        expected_nq = self.limits.n + (7 if self.floating_base else 0)
        expected_nv = self.limits.n + (6 if self.floating_base else 0)
        if (self.model.nq, self.model.nv) != (expected_nq, expected_nv):
            raise RobotModelError(
                f"robot {self.name!r}: model has nq = {self.model.nq}, nv = {self.model.nv}; "
                f"{self.limits.n} joints with floating_base={self.floating_base} need "
                f"nq = {expected_nq}, nv = {expected_nv}"
            )
        for frame in (self.tool_frame, *self.stance_frames):
            self.frame_id(frame)
        if not self.configurations:
            raise RobotModelError(f"robot {self.name!r} has no named configuration")
        frozen = {}
        for cname, q in self.configurations.items():
            arr = np.array(q, dtype=np.float64)
            if arr.shape != (self.model.nq,) or not np.all(np.isfinite(arr)):
                raise ConfigurationError(
                    f"configuration {cname!r} of {self.name!r} has shape {arr.shape} or "
                    f"non-finite entries, expected finite ({self.model.nq},)"
                )
            bad = self.limits.violations(arr[self.joint_slice_q], tol=1e-9)
            if bad:
                raise ConfigurationError(
                    f"configuration {cname!r} of {self.name!r} is outside the joint limits: "
                    + "; ".join(bad)
                )
            arr.setflags(write=False)
            frozen[cname] = arr
        object.__setattr__(self, "configurations", frozen)

    def create_data(self) -> pin.Data:
        """A new Pinocchio data object for :attr:`model`."""
        return self.model.createData()

    @property
    def n_joints(self) -> int:
        """Number of actuated joints n (36 for ATHLETE)."""
        return self.limits.n

    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of a velocity (tangent) vector v."""
        return int(self.model.nv)

    @property
    def joint_slice_q(self) -> slice:
        """Where the actuated joints sit in q: ``slice(7, 7 + n)`` or ``slice(0, n)``."""
        start = 7 if self.floating_base else 0
        return slice(start, start + self.n_joints)

    @property
    def joint_slice_v(self) -> slice:
        """Where the actuated joints sit in v: ``slice(6, 6 + n)`` or ``slice(0, n)``."""
        start = 6 if self.floating_base else 0
        return slice(start, start + self.n_joints)

    @property
    def frame_names(self) -> list[str]:
        """Names of the model's frames, in model order (first occurrence of each)."""
        return list(self._frame_ids)

    def frame_id(self, name: str) -> int:
        """Index of frame ``name`` in ``model.frames``.

        Raises:
            UnknownFrame: when the model has no such frame; lists the available ones.
        """
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownFrame(name, self._frame_ids, robot=self.name) from None

    def chain_joints(self, frame: str) -> list[int]:
        """The actuated joints between the base and ``frame``: the ones that move it.

        Args:
            frame: a frame of the model (e.g. :attr:`tool_frame` or a stance frame).

        Returns:
            Their indices into :attr:`limits` (``0..n_joints-1``), from the base to the frame
            (a new list). For ATHLETE's tool frame these are limb 1's six joints; for an arm's,
            all of its joints. The free-flyer root is not an actuated joint and is never listed.

        Raises:
            UnknownFrame: when the model has no such frame; lists the available ones.
        """
        joint = int(self.model.frames[self.frame_id(frame)].parentJoint)
        index = {name: k for k, name in enumerate(self.limits.names)}
        names = self.model.names
        chain = (index.get(str(names[int(j)])) for j in self.model.supports[joint])
        return [k for k in chain if k is not None]

    @property
    def default_configuration(self) -> str:
        """Name of the configuration to start from: the first of :attr:`configurations`."""
        return next(iter(self.configurations))

    def configuration(self, name: str) -> FloatArray:
        """A writable copy of the named configuration, shape (nq,).

        Raises:
            UnknownConfiguration: when the robot has no such configuration.
        """
        try:
            return self.configurations[name].copy()
        except KeyError:
            raise UnknownConfiguration(name, self.configurations, self.name) from None


def joint_limits_from_model(model: pin.Model, floating_base: bool, a_max: ArrayLike) -> JointLimits:
    """The limits of a model's actuated joints, read from the model (i.e. from its URDF).

    Args:
        model: a model whose actuated joints are all one-DOF (nq = nv = 1).
        floating_base: True when joint 1 is a free flyer (skipped).
        a_max: acceleration limits [rad/s^2], shape (n,) (URDF has none).

    Returns:
        Limits in model order.

    Raises:
        RobotModelError: for a multi-DOF actuated joint.
    """
    first = 2 if floating_base else 1
    names = []
    for j in range(first, model.njoints):
        if model.nqs[j] != 1 or model.nvs[j] != 1:
            raise RobotModelError(
                f"joint {model.names[j]!r} has nq = {model.nqs[j]}, nv = {model.nvs[j]}; only "
                "one-DOF joints are supported"
            )
        names.append(str(model.names[j]))
    sq = slice(7 if floating_base else 0, model.nq)
    sv = slice(6 if floating_base else 0, model.nv)
    return JointLimits(
        names=tuple(names),
        q_min=np.array(model.lowerPositionLimit[sq]),
        q_max=np.array(model.upperPositionLimit[sq]),
        v_max=np.array(model.velocityLimit[sv]),
        a_max=np.asarray(a_max, dtype=np.float64),
        effort=np.array(model.effortLimit[sv]),
    )
