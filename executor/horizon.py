"""The horizon's decision variables and data: what the QP and its CasADi reference share.

**Who moves how.** Of the robot's three groups of degrees of freedom
(:class:`executor.structure.RobotStructure`), the *tool chain* gets a free position at every
horizon node; the *floating base* moves with one twist ``nu`` held over the horizon; the *other
joints* each move with one velocity ``omega`` held over the horizon (*move blocking*; why:
``docs/mpc.md``).

**Decision vector** ``x`` (:class:`Layout`), for nodes k = 1..N at times ``k * dt``::

    x = [ dq_1 | dq_2 | ... | dq_N | nu | omega | s_1 ... s_N ]

- ``dq_k``: tool-chain joint displacement at node k from the measured configuration [rad],
  shape (n_tool,);
- ``nu``: base twist (Pinocchio's local-frame convention, linear [m/s] then angular [rad/s]),
  shape (6,) or (0,); the base displacement at node k is ``k * dt * nu``;
- ``omega``: velocities of the other joints [rad/s], shape (n_other,); displacement
  ``k * dt * omega``;
- ``s_k >= 0``: tube slack at node k, in units of the ellipsoid's radius (the tool may be up to
  ``1 + s_k`` radii from the mean).

The full tangent displacement of node k (Pinocchio's ``v`` layout times time) is
:meth:`Layout.tangent`; the configuration at node k is ``integrate(q0, tangent_k)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from executor.structure import RobotStructure
from robot_models import FloatArray


@dataclass(frozen=True)
class Layout:
    """Where each block sits in the decision vector x (see the module docstring).

    Attributes:
        horizon: number of nodes N.
        dt: node spacing [s].
        n_tool: tool-chain joints per node.
        n_base: base twist size (6 or 0).
        n_other: other joints.
    """

    horizon: int
    dt: float
    n_tool: int
    n_base: int
    n_other: int

    @property
    def n(self) -> int:
        """Size of x."""
        return self.horizon * self.n_tool + self.n_base + self.n_other + self.horizon

    @property
    def nu(self) -> slice:
        """The base twist block."""
        start = self.horizon * self.n_tool
        return slice(start, start + self.n_base)

    @property
    def omega(self) -> slice:
        """The other joints' velocity block."""
        start = self.horizon * self.n_tool + self.n_base
        return slice(start, start + self.n_other)

    @property
    def slack(self) -> slice:
        """The tube slack block, one per node."""
        start = self.horizon * self.n_tool + self.n_base + self.n_other
        return slice(start, start + self.horizon)

    def tool_col(self, node: int, joint: int) -> int:
        """Column of tool-chain joint ``joint`` at node ``node`` (1-based node)."""
        return (node - 1) * self.n_tool + joint

    def tool_block(self, x: FloatArray) -> FloatArray:
        """The tool-chain displacements of ``x`` as shape (N, n_tool) (a view)."""
        return x[: self.horizon * self.n_tool].reshape(self.horizon, self.n_tool)

    @property
    def node_times(self) -> FloatArray:
        """Times of the nodes k * dt, k = 1..N [s], shape (N,)."""
        return self.dt * np.arange(1, self.horizon + 1, dtype=np.float64)

    def tangent(
        self, x: FloatArray, structure: RobotStructure, out: FloatArray | None = None
    ) -> FloatArray:
        """Tangent displacements of every node from q0, shape (N, nv).

        Args:
            x: decision vector, shape (n,).
            structure: the robot's structure (for the v indices).
            out: an array of shape (N, nv) to write into (its columns of the joints not
                moved by x must be zero), or None for a new one.

        Returns:
            Row k-1 is node k's displacement in Pinocchio's v layout.
        """
        if out is None:
            out = np.zeros((self.horizon, structure.nv))
        out[:, structure.tool_v] = self.tool_block(x)
        t = self.node_times[:, None]
        if self.n_base:
            out[:, : self.n_base] = t * x[self.nu]
        if self.n_other:
            out[:, structure.other_v] = t * x[self.omega]
        return out


@dataclass
class HorizonProblem:
    """Everything one tick's horizon depends on besides the linearisation.

    The MPC fills one every tick; the CasADi reference solves the same one exactly.

    Attributes:
        q0: measured configuration, shape (nq,).
        v_ref: joint velocities the horizon starts from (the last command's targets) [rad/s],
            shape (n_joints,), within the velocity limits.
        means: tube centre at every node [m], shape (N, 3).
        covariances: tube covariance at every node [m^2], shape (N, 3, 3), SPD.
        tube_active: False switches the tube rows off (the approach uses tracking only).
        posture_tool: posture target of the tool-chain joints at every node [rad],
            shape (N, n_tool).
        posture_other: posture target of the other joints [rad], shape (n_other,).
        base_target: tangent displacement from the measured base pose to the base's posture
            [m, rad], shape (n_base,).
        stance_velocity: target velocity of each stance frame (drift correction) [m/s],
            shape (n_stance, 3).
        w_posture: posture weight of this tick (larger while following a planned approach).
        track_scale: multiplier of the tracking weight and of the slack penalty this tick
            (the Huber reweighting of :class:`executor.objectives.TrackingObjective`), in
            (0, 1].
        v_track: tool-chain joint velocities that carry the tool along with the horizon's
            means over each interval [rad/s], shape (N, n_tool): the velocity term of
            :class:`executor.objectives.SmoothnessObjective` penalises the deviation from
            them. None: from zero (the joints' own speed is penalised).
        v_joints: measured joint velocities [rad/s], shape (n_joints,): with the servos' lag
            they give the joints' rest points the joint-limit rows keep inside
            (:class:`executor.constraints.JointLimitConstraint`). None: ``v_ref``.
    """

    q0: FloatArray
    v_ref: FloatArray
    means: FloatArray
    covariances: FloatArray
    tube_active: bool
    posture_tool: FloatArray
    posture_other: FloatArray
    base_target: FloatArray
    stance_velocity: FloatArray
    w_posture: float
    track_scale: float = 1.0
    v_track: FloatArray | None = None
    v_joints: FloatArray | None = None
    _chol_inv: FloatArray | None = None

    def precision_factors(self) -> FloatArray:
        """``L_k^-1`` for the Cholesky factors ``Sigma_k = L_k L_k^T``, shape (N, 3, 3).

        Computed once per problem (the tube rows and the tracking term both need it).
        """
        if self._chol_inv is None:
            self._chol_inv = np.linalg.inv(np.linalg.cholesky(self.covariances))
        return self._chol_inv


@dataclass
class Linearization:
    """Kinematics of the tool at the linearisation points, and of the stance frames at q0.

    Attributes:
        x_bar: the decision vector the kinematics were evaluated at, shape (n,).
        tool_position: tool position at every node's linearisation point [m], shape (N, 3).
        tool_jac_joints: d(tool position)/d(tool-chain joints) at every node, shape
            (N, 3, n_tool) [m/rad].
        tool_jac_base: d(tool position)/d(base tangent) at every node, shape (N, 3, n_base).
        stance_jac_base: d(stance frame position)/d(base tangent) at q0, shape
            (n_stance, 3, n_base).
        stance_jac_tool: d(stance position)/d(tool-chain joints) at q0,
            shape (n_stance, 3, n_tool).
        stance_jac_other: d(stance position)/d(other joints) at q0,
            shape (n_stance, 3, n_other).
        stance_jac: the stance frames' full translational Jacobians at q0, shape
            (n_stance, 3, nv) (the three blocks above are its columns).
        stop_position: the tool's stopping point after the horizon at ``x_bar`` (see
            :class:`executor.objectives.BrakingObjective`) [m], shape (3,); None: the last
            node's linearisation stands in for it.
        stop_jac_joints: the tool Jacobian at the stopping configuration w.r.t. the
            tool-chain joints, shape (3, n_tool).
        stop_jac_base: ... w.r.t. the base tangent, shape (3, n_base).
    """

    x_bar: FloatArray
    tool_position: FloatArray
    tool_jac_joints: FloatArray
    tool_jac_base: FloatArray
    stance_jac_base: FloatArray
    stance_jac_tool: FloatArray
    stance_jac_other: FloatArray
    stance_jac: FloatArray
    stop_position: FloatArray | None = None
    stop_jac_joints: FloatArray | None = None
    stop_jac_base: FloatArray | None = None

    def predicted_tool(self, x: FloatArray, layout: Layout) -> FloatArray:
        """The linearised tool position at every node for a decision vector ``x`` [m].

        Args:
            x: decision vector, shape (n,).
            layout: the layout of x.

        Returns:
            Shape (N, 3): ``p_bar_k + J_k (x_k - x_bar_k)``.
        """
        d_tool = layout.tool_block(x) - layout.tool_block(self.x_bar)
        out = self.tool_position + np.einsum("kij,kj->ki", self.tool_jac_joints, d_tool)
        if layout.n_base:
            d_nu = x[layout.nu] - self.x_bar[layout.nu]
            out += layout.node_times[:, None] * (self.tool_jac_base @ d_nu)
        return out
