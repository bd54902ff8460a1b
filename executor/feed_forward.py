"""The feed-forward: tool-chain joint velocities that carry the tool along with the reference.

The horizon's nodes sample the tube (or the approach reference) ahead of the clock; the joint
velocities that move the tool with those samples, through the damped least-squares inverse
of the tool chain's Jacobian at the measured configuration, are what the QP's velocity term
is measured from (``HorizonProblem.v_track``). The same Jacobian's singular values bound the
tool's speed and stopping travel for the tube clock (:mod:`executor.clock`). Rationale:
``docs/mpc.md`` (feed-forward).
"""

from __future__ import annotations

import numpy as np

from executor.structure import RobotStructure
from executor.tube import TASK_DIM
from robot_models import FloatArray

FEED_FORWARD_DAMPING = 0.01
"""Damping lambda of the feed-forward's least-squares inverse [m]: a tool velocity along a
direction where the tool chain's Jacobian has singular value sigma is followed with the gain
``sigma^2 / (sigma^2 + lambda^2)`` (near a singularity, less than fully)."""


class FeedForward:
    """The tool chain's Jacobian at this tick's state, and the feed-forward it gives.

    Call :meth:`observe` once a tick with the Jacobian, then :meth:`velocities` for the
    horizon's reference.

    Args:
        structure: the robot's structure (the tool chain and its velocity limits).
        dt: node spacing of the horizon [s].

    Attributes:
        svd: ``(U (3, r), singular values (r,), V^T (r, n_tool))`` of the tool chain's
            Jacobian at the last observed state, singular values in descending order
            (zeros before the first tick).
        now: the feed-forward of the last horizon's first interval [rad/s], shape (n_tool,)
            (zeros before the first).
        v_max: the tool chain's velocity limits [rad/s], shape (n_tool,).
    """

    def __init__(self, structure: RobotStructure, dt: float) -> None:
        self.dt = float(dt)
        self.v_max: FloatArray = structure.v_max[structure.tool]
        self.svd: tuple[FloatArray, FloatArray, FloatArray] = np.linalg.svd(
            np.zeros((TASK_DIM, structure.n_tool)), full_matrices=False
        )
        self.now: FloatArray = np.zeros(structure.n_tool)

    def observe(self, jacobian: FloatArray) -> None:
        """Take this tick's tool Jacobian w.r.t. the tool chain [m/rad], shape (3, n_tool)."""
        self.svd = np.linalg.svd(jacobian, full_matrices=False)

    def velocities(self, means: FloatArray) -> FloatArray:
        """Tool-chain joint velocities that move the tool with the reference, shape (N, n_tool).

        The reference's velocity over each interval, ``(means[k] - means[k-1]) / dt``, mapped
        by the damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1`` of the tool
        chain's Jacobian (:data:`FEED_FORWARD_DAMPING`), and clipped to the velocity limits
        [rad/s]. The first interval's becomes :attr:`now`.

        Args:
            means: the reference now and at the nodes [m], shape (N + 1, 3).
        """
        u, sv, vt = self.svd
        vel = (means[1:] - means[:-1]) / self.dt  # (N, 3) [m/s]
        out: FloatArray = ((vel @ u) * (sv / (sv * sv + FEED_FORWARD_DAMPING**2))) @ vt
        v_max = self.v_max
        out = np.minimum(np.maximum(out, -v_max), v_max)
        self.now = out[0]
        return out
