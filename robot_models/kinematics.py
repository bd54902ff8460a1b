"""The one owner of a robot's Pinocchio data: forward kinematics, Jacobians, centre of mass.

Nobody else calls ``pin.forwardKinematics``: make a :class:`Kinematics`, call :meth:`update`
once per configuration, then ask for as many frame positions, rotations and Jacobians as you
need; they all refer to the configuration of the last update::

    kin = Kinematics(robot)
    kin.update(q)                            # FK + joint Jacobians + frame placements, once
    p = kin.position("limb1_tool")           # (3,) [m], world frame
    J = kin.jacobian("limb1_tool")           # (3, nv): dp = J @ dv

**Hot loops.** :meth:`update` checks its input (shape, finite numbers, unit quaternion), which
costs more than the kinematics of a small arm. A controller that has already checked a state
passes ``check=False``. :meth:`frame_kinematics_at` evaluates one frame at many configurations
near a given one (an MPC horizon's linearisation points), along that frame's chain only, in a
second Pinocchio data of the same object, so the state of the last :meth:`update` is left as
it was.

Jacobians are in Pinocchio's LOCAL_WORLD_ALIGNED convention: the rows are the frame origin's
velocity (and, for :meth:`jacobian6`, the frame's angular velocity) in world axes; the columns
follow the tangent vector v of :meth:`integrate` (for a floating base: base linear and angular
velocity in the base's own frame, then the joints). So for a small ``dv``,
``position(integrate(q, dv)) ~= position(q) + jacobian @ dv``.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robot_models.errors import ConfigurationError
from robot_models.robot import FloatArray, Robot

_QUAT_TOL: Final = 1e-6  # accepted | |quaternion| - 1 |


class Kinematics:
    """Kinematics of one robot, with its own Pinocchio data.

    It holds two ``pin.Data``: the one of the last :meth:`update`, which every query reads,
    and a scratch one for :meth:`frame_kinematics_at`. Not thread-safe: give every thread its
    own instance. The constructor runs :meth:`update` at the robot's default configuration, so
    every query is valid from the start.

    Args:
        robot: the robot (its model is only read).
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._model = robot.model
        self._data = robot.create_data()
        self._scratch = robot.create_data()  # frame_kinematics_at's, never read by queries
        self._ids: dict[str, int] = {}
        self._q = np.zeros(robot.nq)
        self._com_valid = False
        self._com_jacobian_valid = False
        self.update(robot.configurations[robot.default_configuration])

    @property
    def q(self) -> FloatArray:
        """The configuration of the last :meth:`update`, shape (nq,), a read-only view.

        The view follows later updates; copy it to keep a snapshot.
        """
        view = self._q.view()
        view.setflags(write=False)
        return view

    def frame_id(self, name: str) -> int:
        """Index of frame ``name`` (cached); raises UnknownFrame listing the frames."""
        fid = self._ids.get(name)
        if fid is None:
            fid = self._ids[name] = self.robot.frame_id(name)
        return fid

    def check_configuration(self, q: ArrayLike) -> FloatArray:
        """Validate a configuration: shape (nq,), finite, unit base quaternion.

        Args:
            q: configuration, shape (nq,).

        Returns:
            ``q`` as a float array (not copied when it already is one).

        Raises:
            ConfigurationError: naming the shape, the non-finite entries or the quaternion norm.
        """
        arr = np.asarray(q, dtype=np.float64)
        nq = self._model.nq
        if arr.shape != (nq,):
            raise ConfigurationError(f"q has shape {arr.shape}, expected ({nq},)")
        if not np.all(np.isfinite(arr)):
            bad = np.flatnonzero(~np.isfinite(arr)).tolist()
            raise ConfigurationError(f"q has non-finite entries at indices {bad}")
        if self.robot.floating_base:
            norm = float(np.linalg.norm(arr[3:7]))
            if abs(norm - 1.0) > _QUAT_TOL:
                raise ConfigurationError(
                    f"base quaternion q[3:7] = {arr[3:7]} has norm {norm:.9g}, expected 1"
                )
        return arr

    def update(self, q: ArrayLike, *, check: bool = True) -> None:
        """Run forward kinematics, joint Jacobians and frame placements at ``q``.

        Args:
            q: configuration, shape (nq,) (see :mod:`robot_models.robot` for the layout).
            check: validate ``q`` first (:meth:`check_configuration`). False is the fast
                path for a configuration the caller has already checked (a control loop's
                measured state): a malformed ``q`` then gives wrong numbers or a NumPy error
                instead of a :class:`ConfigurationError`.

        Raises:
            ConfigurationError: for a malformed q (see :meth:`check_configuration`), when
                ``check`` is True.
        """
        self._q[:] = self.check_configuration(q) if check else q
        pin.computeJointJacobians(self._model, self._data, self._q)
        pin.updateFramePlacements(self._model, self._data)
        self._com_valid = False
        self._com_jacobian_valid = False

    def frame_kinematics_at(
        self, q0: ArrayLike, dv: ArrayLike, frame: str, *, check: bool = True
    ) -> tuple[FloatArray, FloatArray]:
        """One frame's position and Jacobian at the configurations ``integrate(q0, dv[k])``.

        Only the joints between the root and ``frame`` are evaluated (Pinocchio's
        ``computeFrameJacobian``), in this object's second data: :attr:`q` and every query
        (:meth:`position`, :meth:`jacobian`, ...) still refer to the last :meth:`update`.

        Args:
            q0: configuration, shape (nq,).
            dv: tangent steps (velocity times time), shape (k, nv).
            frame: the frame's name.
            check: validate ``q0`` (:meth:`check_configuration`) and ``dv`` (shape, finite).
                False is the fast path for inputs the caller has already checked (an MPC's
                measured configuration and its own tangent steps).

        Returns:
            ``(positions, jacobians)``: the frame's origin in the world frame [m], shape
            (k, 3), and its translational Jacobians (as :meth:`jacobian`), shape (k, 3, nv).

        Raises:
            ConfigurationError: for a malformed ``q0`` or ``dv`` when ``check`` is True.
            UnknownFrame: when the model has no frame ``frame``.
        """
        model, data = self._model, self._scratch
        if check:
            base = self.check_configuration(q0)
            steps = np.asarray(dv, dtype=np.float64)
            if steps.ndim != 2 or steps.shape[1] != model.nv:
                raise ConfigurationError(f"dv has shape {steps.shape}, expected (k, {model.nv})")
            if not np.all(np.isfinite(steps)):
                bad = np.argwhere(~np.isfinite(steps))[:10].tolist()
                raise ConfigurationError(f"dv has non-finite entries at (row, column) {bad}")
        else:
            base, steps = np.asarray(q0), np.asarray(dv)  # no copies of float arrays
        fid = self.frame_id(frame)
        n = steps.shape[0]
        positions = np.empty((n, 3))
        jacobians = np.empty((n, 3, model.nv))
        world = pin.LOCAL_WORLD_ALIGNED
        for k in range(n):
            qk = pin.integrate(model, base, steps[k])
            jacobians[k] = pin.computeFrameJacobian(model, data, qk, fid, world)[:3]
            positions[k] = data.oMf[fid].translation
        return positions, jacobians

    def position(self, frame: str) -> FloatArray:
        """Origin of ``frame`` in the world frame [m], shape (3,) (a copy)."""
        return np.array(self._data.oMf[self.frame_id(frame)].translation)

    def rotation(self, frame: str) -> FloatArray:
        """Orientation of ``frame`` in the world frame, shape (3, 3) (a copy)."""
        return np.array(self._data.oMf[self.frame_id(frame)].rotation)

    def placement(self, frame: str) -> pin.SE3:
        """Pose of ``frame`` in the world frame (a copy)."""
        return pin.SE3(self._data.oMf[self.frame_id(frame)])

    def joint_position(self, joint: int) -> FloatArray:
        """Origin of joint number ``joint`` (index into ``model.joints``), world frame, (3,)."""
        return np.array(self._data.oMi[joint].translation)

    def joint_placement(self, joint: int) -> pin.SE3:
        """Pose of joint number ``joint``'s frame in the world frame (a copy)."""
        return pin.SE3(self._data.oMi[joint])

    def jacobian(self, frame: str) -> FloatArray:
        """Translational Jacobian of ``frame``'s origin, world axes [m per unit of v], (3, nv)."""
        return self.jacobian6(frame)[:3]

    def jacobian6(self, frame: str) -> FloatArray:
        """Jacobian of ``frame``, LOCAL_WORLD_ALIGNED, shape (6, nv): rows linear, angular."""
        return pin.getFrameJacobian(
            self._model, self._data, self.frame_id(frame), pin.LOCAL_WORLD_ALIGNED
        )

    def com(self) -> FloatArray:
        """Centre of mass in the world frame [m], shape (3,) (a copy).

        Of the whole robot for a floating base; for a fixed base, of the links that move
        (Pinocchio counts no mass attached to the world, e.g. a bolted-down chassis).
        """
        if not self._com_valid:
            pin.centerOfMass(self._model, self._data, pin.KinematicLevel.POSITION, False)
            self._com_valid = True
        return np.array(self._data.com[0])

    def com_jacobian(self) -> FloatArray:
        """Jacobian of the centre of mass, world axes, shape (3, nv) (a copy)."""
        if not self._com_jacobian_valid:
            pin.jacobianCenterOfMass(self._model, self._data, False)
            self._com_jacobian_valid = True
            self._com_valid = True  # jacobianCenterOfMass also fills data.com[0]
        return np.array(self._data.Jcom)

    def integrate(self, q: ArrayLike, dv: ArrayLike) -> FloatArray:
        """The configuration reached from ``q`` by the tangent step ``dv`` (pin.integrate).

        Args:
            q: configuration, shape (nq,).
            dv: tangent step (velocity times time), shape (nv,).

        Returns:
            New configuration, shape (nq,); the base quaternion stays unit.
        """
        arr = self.check_configuration(q)
        step = np.asarray(dv, dtype=np.float64)
        if step.shape != (self._model.nv,):
            raise ConfigurationError(f"dv has shape {step.shape}, expected ({self._model.nv},)")
        return pin.integrate(self._model, arr, step)

    def difference(self, q0: ArrayLike, q1: ArrayLike) -> FloatArray:
        """The tangent step dv with ``integrate(q0, dv) == q1`` (pin.difference), shape (nv,)."""
        return pin.difference(
            self._model, self.check_configuration(q0), self.check_configuration(q1)
        )
