"""Joint position, velocity and acceleration limits over the horizon, always feasible.

Rows, for every tool-chain joint j and node k = 1..N (``dq_0 = 0``, ``v_0 = v_ref``)::

    position      q_min - z0        <= dq_k                                <= q_max - z0
    velocity      -v_max            <= (dq_k - dq_{k-1}) / dt              <= v_max
    acceleration  -a_max            <= (v_k - v_{k-1}) / dt                <= a_max
    braking       q_min - z0        <= dq_N + c (dq_N - dq_{N-1}) / dt     <= q_max - z0

with ``c = v_max / (2 a_max)`` (meeting the braking row, the joint can brake to rest before its
limit after the horizon) and ``z0 = q0 + servo_lag * v0`` the servo's *rest point*: where the
joint, measured at ``q0`` moving at ``v0``, comes to rest behind a velocity servo with a
first-order lag ``servo_lag`` [s]. The lag's rest point moves exactly as the commanded
displacement does (``d/dt (q + lag v) = v_command``), and the joint never passes the largest
rest point of its path, so keeping ``z0 + dq_k`` inside keeps the lagging joint inside
(``docs/mpc.md``, joint limits). For an other joint (constant velocity ``omega`` over the
horizon) all of these reduce to one interval on ``omega``: ``|omega| <= v_max``,
``|omega - v_ref| <= a_max dt`` and ``q_min <= z0 + (N dt + c) omega <= q_max``.

Each position-type bound is widened, only when needed, to contain the value of the joints'
*braking profile* (:func:`braking_profile`: decelerate from ``v_ref`` at ``a_max`` to rest),
which always meets the velocity and acceleration rows; so the rows have a solution from any
state, also one outside the limits. Rows implied by the acceleration rows get infinite bounds.
Why: ``docs/mpc.md`` (joint limits, feasible from anywhere).
"""

from __future__ import annotations

import numpy as np

from executor.constraints.constraint import OSQP_INFINITY, Constraint, ConstraintTerm
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.structure import RobotStructure
from robot_models import FloatArray


def braking_profile(
    v_ref: FloatArray, a_max: FloatArray, dt: float, n: int
) -> tuple[FloatArray, FloatArray]:
    """Velocities and displacements of joints braking from ``v_ref`` at ``a_max`` to rest.

    Args:
        v_ref: initial velocities [rad/s], shape (m,).
        a_max: deceleration [rad/s^2], shape (m,), > 0.
        dt: node spacing [s].
        n: number of nodes.

    Returns:
        ``(w, b)``: velocity over each interval ``w[k-1]`` and displacement ``b[k-1]`` at node k
        [rad/s, rad], each shape (n, m); ``w_k = sign(v) max(|v| - k a dt, 0)``,
        ``b_k = dt * sum_{i<=k} w_i``.
    """
    k = np.arange(1, n + 1, dtype=np.float64)[:, None]
    w = np.sign(v_ref) * np.maximum(np.abs(v_ref)[None, :] - k * a_max[None, :] * dt, 0.0)
    b = dt * np.cumsum(w, axis=0)
    return w, b


class JointLimitConstraint(ConstraintTerm):
    """Hard limits of every actuated joint, relaxed only as far as braking needs.

    Args:
        structure: the robot's structure (limits, tool chain, other joints).
        layout: the decision vector's layout.
        servo_lag: the servos' first-order lag behind their velocity commands [s], >= 0
            (``ExecutorConfig.servo_lag``); 0 treats the joints as following their commands
            exactly.
    """

    name = "joint_limits"

    def __init__(self, structure: RobotStructure, layout: Layout, servo_lag: float = 0.0) -> None:
        self.structure = structure
        self.layout = layout
        self.servo_lag = float(servo_lag)
        n_t, n_o, horizon, dt = layout.n_tool, layout.n_other, layout.horizon, layout.dt
        rows: list[int] = []
        cols: list[int] = []
        data: list[float] = []
        r = 0
        # positions
        for k in range(1, horizon + 1):
            for j in range(n_t):
                rows.append(r)
                cols.append(layout.tool_col(k, j))
                data.append(1.0)
                r += 1
        # velocities
        for k in range(1, horizon + 1):
            for j in range(n_t):
                rows.append(r)
                cols.append(layout.tool_col(k, j))
                data.append(1.0 / dt)
                if k > 1:
                    rows.append(r)
                    cols.append(layout.tool_col(k - 1, j))
                    data.append(-1.0 / dt)
                r += 1
        # accelerations
        for k in range(1, horizon + 1):
            for j in range(n_t):
                for back, coef in ((0, 1.0), (1, -2.0), (2, 1.0)):
                    if k - back >= 1:
                        rows.append(r)
                        cols.append(layout.tool_col(k - back, j))
                        data.append(coef / dt**2)
                r += 1
        # terminal braking
        c = structure.v_max[structure.tool] / (2.0 * structure.a_max[structure.tool])
        for j in range(n_t):
            rows += [r, r]
            cols += [layout.tool_col(horizon, j), layout.tool_col(horizon - 1, j)]
            data += [1.0 + c[j] / dt, -c[j] / dt]
            r += 1
        # other joints: one interval on omega each
        for j in range(n_o):
            rows.append(r)
            cols.append(layout.omega.start + j)
            data.append(1.0)
            r += 1
        super().__init__(r, layout.n, np.array(rows), np.array(cols))
        self.values = np.array(data)
        """The rows' (constant) matrix entries, in pattern order."""
        self.values.setflags(write=False)
        self._c_tool = c
        self._c_other = structure.v_max[structure.other] / (2.0 * structure.a_max[structure.other])
        t, o = structure.tool, structure.other
        self._vmax_t = structure.v_max[t]
        self._amax_t = structure.a_max[t]
        self._vmax_tiled = np.tile(self._vmax_t, horizon)
        self._amax_tiled = np.tile(self._amax_t, horizon)
        self._kdt_amax = np.arange(1, horizon + 1, dtype=np.float64)[:, None] * self._amax_t * dt
        self._amax_o_dt = structure.a_max[o] * dt
        self._vmax_o = structure.v_max[o]
        self._t_brake_o = horizon * dt + self._c_other

    def bounds(
        self, q_joints: FloatArray, v_ref: FloatArray, v_joints: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Lower and upper bounds of the rows for the measured joint state and ``v_ref``.

        Args:
            q_joints: measured joint positions [rad], shape (n_joints,).
            v_ref: velocities the horizon starts from (the last command's) [rad/s], shape
                (n_joints,); clipped to the velocity limits here.
            v_joints: measured joint velocities [rad/s], shape (n_joints,), clipped to the
                velocity limits; the rest point is ``q_joints + servo_lag * v_joints``.
                None: ``v_ref`` stands in for them.

        Returns:
            ``(l, u)``, each shape (n_rows,).
        """
        s, dt = self.structure, self.layout.dt
        v_ref = np.minimum(np.maximum(v_ref, -s.v_max), s.v_max)
        v_now = v_ref if v_joints is None else np.minimum(np.maximum(v_joints, -s.v_max), s.v_max)
        rest = q_joints + self.servo_lag * v_now
        lo_q = s.q_min - rest
        hi_q = s.q_max - rest
        t = s.tool
        vt, lo_t, hi_t = v_ref[t], lo_q[t], hi_q[t]
        # braking profile of the tool chain (see braking_profile)
        speed_t = np.abs(vt)
        w = np.sign(vt) * np.maximum(speed_t - self._kdt_amax, 0.0)
        b = dt * np.cumsum(w, axis=0)
        pos_lo = np.minimum(lo_t, b).ravel()
        pos_hi = np.maximum(hi_t, b).ravel()
        acc_lo = -self._amax_tiled
        acc_hi = self._amax_tiled.copy()
        # the node-1 row is dq_1 / dt^2 = a_1 + v_ref / dt
        acc_lo[: t.size] += vt / dt
        acc_hi[: t.size] += vt / dt
        brake = b[-1] + self._c_tool * w[-1]
        term_lo = np.minimum(lo_t, brake)
        term_hi = np.maximum(hi_t, brake)
        # rows implied by the acceleration rows are switched off (infinite bounds): OSQP then
        # gives them no weight, which speeds ADMM up a lot and changes no feasible set
        speed = speed_t + self._kdt_amax  # bound on |v_k|, shape (N, n_tool)
        vmax_k = np.minimum(speed, self._vmax_t)
        reach = dt * np.cumsum(vmax_k, axis=0)  # bound on |dq_k|
        vel_off = (speed <= self._vmax_t).ravel()
        vel_lo = np.where(vel_off, -OSQP_INFINITY, -self._vmax_tiled)
        vel_hi = np.where(vel_off, OSQP_INFINITY, self._vmax_tiled)
        pos_lo = np.where((reach <= -lo_t).ravel(), -OSQP_INFINITY, pos_lo)
        pos_hi = np.where((reach <= hi_t).ravel(), OSQP_INFINITY, pos_hi)
        term_reach = reach[-1] + self._c_tool * vmax_k[-1]
        term_lo = np.where(term_reach <= -lo_t, -OSQP_INFINITY, term_lo)
        term_hi = np.where(term_reach <= hi_t, OSQP_INFINITY, term_hi)
        o = s.other
        if o.size:
            vo, ta = v_ref[o], self._t_brake_o
            om_lo = np.maximum(np.maximum(-self._vmax_o, vo - self._amax_o_dt), lo_q[o] / ta)
            om_hi = np.minimum(np.minimum(self._vmax_o, vo + self._amax_o_dt), hi_q[o] / ta)
            w_o = np.sign(vo) * np.maximum(np.abs(vo) - self._amax_o_dt, 0.0)
            om_lo = np.minimum(om_lo, w_o)
            om_hi = np.maximum(om_hi, w_o)
        else:
            om_lo = om_hi = np.zeros(0)
        lower = np.concatenate([pos_lo, vel_lo, acc_lo, term_lo, om_lo])
        upper = np.concatenate([pos_hi, vel_hi, acc_hi, term_hi, om_hi])
        return lower, upper

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Constraint:
        """Constant rows; bounds from the measured joint state and ``problem.v_ref``."""
        q_joints = problem.q0[self.structure.joint_q]
        lower, upper = self.bounds(q_joints, problem.v_ref, problem.v_joints)
        return Constraint(self.block(self.values), lower, upper)
