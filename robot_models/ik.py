"""Numerical position inverse kinematics: damped least squares on Pinocchio Jacobians.

Solves for a configuration that puts several frames' origins at target points at once, e.g.
ATHLETE's five stance wheels and its tool, or an arm's tool. Each iteration stacks the
translational Jacobians, takes the damped least-squares step
``dv = J^T (J J^T + lambda^2 I)^-1 e`` (e: stacked position errors), integrates it on the
configuration manifold and clips the actuated joints into their position limits. A floating
base may move (``move_base=True``) or stay where ``q0`` puts it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robot_models.errors import IKError
from robot_models.kinematics import Kinematics
from robot_models.robot import FloatArray


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_positions`; check ``converged`` before using ``q``.

    Attributes:
        q: the last configuration, shape (nq,), within the joint position limits.
        converged: True when every frame is within ``tol`` of its target.
        iterations: iterations run.
        error: largest distance of a frame from its target at ``q`` [m].
    """

    q: FloatArray
    converged: bool
    iterations: int
    error: float


def solve_positions(
    kin: Kinematics,
    targets: Mapping[str, ArrayLike],
    q0: ArrayLike,
    *,
    move_base: bool = True,
    tol: float = 1e-8,
    max_iterations: int = 200,
    damping: float = 1e-3,
) -> IKResult:
    """Find q with ``kin.position(frame) == target`` for every target (least squares).

    Args:
        kin: kinematics of the robot; it is left updated at the returned q.
        targets: frame name -> target position in the world frame [m], shape (3,) each.
        q0: initial configuration, shape (nq,).
        move_base: for a floating-base robot, let the base move (else it stays at q0's pose).
        tol: convergence threshold on the largest position error [m].
        max_iterations: iteration limit.
        damping: lambda of the damped least-squares step [m].

    Returns:
        The result; ``converged`` is False when the targets were not met within the limits.

    Raises:
        IKError: when ``targets`` is empty or a target is not a finite (3,) vector.
        UnknownFrame: for a frame the robot does not have.
    """
    if not targets:
        raise IKError("no frame", "targets is empty")
    frames = list(targets)
    goal = np.zeros((len(frames), 3))
    for k, frame in enumerate(frames):
        t = np.asarray(targets[frame], dtype=np.float64)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise IKError(f"{frame}", f"target must be a finite (3,) vector, got {t!r}")
        goal[k] = t
        kin.frame_id(frame)
    robot = kin.robot
    sq = robot.joint_slice_q
    lo, hi = robot.limits.q_min, robot.limits.q_max
    columns = np.ones(robot.nv, dtype=bool)
    if robot.floating_base and not move_base:
        columns[:6] = False
    q = np.array(kin.check_configuration(q0), dtype=np.float64)
    q[sq] = np.clip(q[sq], lo, hi)
    eye = np.eye(3 * len(frames))
    error = np.inf
    for iteration in range(max_iterations + 1):
        kin.update(q)
        residual = goal - np.array([kin.position(f) for f in frames])
        error = float(np.max(np.linalg.norm(residual, axis=1)))
        if error <= tol:
            return IKResult(q=q, converged=True, iterations=iteration, error=error)
        if iteration == max_iterations:
            break
        jac = np.vstack([kin.jacobian(f) for f in frames])
        jac[:, ~columns] = 0.0
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * eye, residual.ravel())
        q = kin.integrate(q, step)
        q[sq] = np.clip(q[sq], lo, hi)
    return IKResult(q=q, converged=False, iterations=max_iterations, error=error)
