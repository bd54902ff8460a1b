"""The QP's cost, one term per concern (each returns ``Objective(P, q)``).

OSQP minimises ``1/2 x^T P x + q^T x``; a term ``w |D x - b|^2`` contributes
``P = 2 w D^T D`` and ``q = -2 w D^T b``. The terms, for nodes k = 1..N (see
:mod:`executor.horizon` for the decision vector):

- :class:`TrackingObjective`: ``w_track sum_k |L_k^-1 (p_k - mu_k)|^2 / r^2``, the tool's
  squared Mahalanobis distance to the tube mean in units of the tube radius (1 on the tube's
  surface), with ``p_k`` the linearised tool position: the tube's precision ``Sigma_k^-1``
  weighs the directions, so the tool is held hardest where the demonstrations agreed most.
  Far from the mean the term is a Huber loss (quadratic up to ``track_huber`` radii, linear
  beyond): the controller passes ``track_scale = min(1, track_huber r / d)`` for the tool's
  measured distance d, the iteratively reweighted least-squares form of the Huber loss at
  the current point. A tool thrown far out is then pulled back with a bounded effort instead of
  a quadratic one, which keeps the QP's solution off its acceleration limits (and OSQP fast).
- :class:`BrakingObjective`: ``w_brake`` times the same squared distance for the point where
  the tool would stop if it braked at the horizon's end, ``p_N + J_N C (v_N - b_N)``: joint j,
  moving at ``v`` relative to the feed-forward ``b``, stops within ``v^2 / (2 a_max) + lag |v|
  <= c_j |v|`` with ``c_j = v_max_j / (2 a_max_j) + lag`` (``C = diag(c)``, ``lag`` the
  servos' lag ``servo_lag``; ATHLETE's limb: 0.30 s, the Panda's 0.12 to 0.20 s: its servo
  lag is most of it). Ten nodes at 20 ms see 0.2 s ahead, less than the time a joint needs to stop
  from speed, so a tool coming back from a push at speed only starts to brake once the tube is
  within the horizon, and then crosses it and leaves on the other side; this term is the cost
  of what comes after the horizon, and makes the return brake in time (ATHLETE, seed 0, trial
  12, a large joint impulse: without the term the tool came back at 0.86 m/s, crossed the tube
  and left it again for 44 ticks; with it the tool came in at 0.47 m/s and stayed).
- :class:`SmoothnessObjective`: ``w_acc`` times the squared joint accelerations [rad/s^2]
  plus ``w_vel`` times the squared joint velocities [rad/s], over every node, plus ``w_base_vel``
  times the squared base twist. The tool chain's velocities are measured from
  ``HorizonProblem.v_track``, the velocities that carry the tool along with the tube's mean
  (the controller's feed-forward). A velocity term towards zero fights the tube's own motion:
  in a one-dimensional model of a mean moving at speed c in a direction of standard deviation
  sigma, the plan's steady lag is ``2 w c sigma^2 chi2_3(alpha) / (w_track dt (N + 1))`` (w:
  the velocity weight in that direction's units), so in standard deviations it grows with
  sigma. On the Panda's box-to-platform tubes (6 mm along the motion, 36 to 55 mm across it)
  that lag reached 2.3 standard deviations across the motion and took the undisturbed tool out
  of the tube (seed 0, trial 36: largest Mahalanobis distance 2.95, the radius is 2.80); with
  the feed-forward the largest was 1.06.
- :class:`PostureObjective`: ``w_posture`` times the squared distance of the joints from their
  posture targets [rad] at every node, plus ``w_base`` times that of the base from its posture
  (tangent displacement [m, rad]). It settles the redundancy of the tool chain (six joints for
  a three-dimensional task) and brings the chassis back after a push.
- :class:`SlackObjective`: ``slack_penalty sum_k s_k``, the L1 penalty that makes the tube
  slack zero whenever an in-tube plan exists (an exact penalty once it exceeds the tube rows'
  multipliers). It is scaled by the same Huber factor as the tracking term: with the tool
  thrown out of the tube (where no plan can be in the tube at the first nodes anyway) a full
  L1 penalty asks for a bang-bang return at every acceleration limit, which is both harsh on
  the robot and slow for ADMM; scaled, the acceleration cost shapes the return.

Every term's sparsity pattern is fixed in its constructor (upper triangle only, duplicates
summed by :class:`executor.qp.QP`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from executor.constraints.constraint import SparseBlock
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.structure import IntArray, RobotStructure
from robot_models import FloatArray


class Objective(NamedTuple):
    """A cost term ``1/2 x^T P x + q^T x``.

    Attributes:
        P: upper-triangle entries of the Hessian block (duplicates are summed).
        q: linear part, shape (n,).
    """

    P: SparseBlock
    q: FloatArray


class ObjectiveTerm(ABC):
    """A cost term with a fixed Hessian pattern.

    Attributes:
        name: a short name for messages and tests.
        n: size of the decision vector.
        rows: row of every Hessian pattern entry (row <= col), shape (nnz,).
        cols: column of every Hessian pattern entry, shape (nnz,).
    """

    name: str = "objective"

    def __init__(self, n: int, rows: IntArray, cols: IntArray) -> None:
        self.n = int(n)
        r = np.asarray(rows, dtype=np.int64)
        c = np.asarray(cols, dtype=np.int64)
        self.rows = np.minimum(r, c)
        self.cols = np.maximum(r, c)
        self.rows.setflags(write=False)
        self.cols.setflags(write=False)

    def block(self, data: FloatArray) -> SparseBlock:
        """Wrap values given in pattern order as this term's Hessian block."""
        return SparseBlock(self.rows, self.cols, data, (self.n, self.n))

    @abstractmethod
    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """The term's Hessian values (pattern order) and linear part for one tick."""


def _upper(mat: sp.spmatrix) -> tuple[IntArray, IntArray, FloatArray]:
    """Upper-triangle COO entries of a symmetric sparse matrix."""
    coo = sp.triu(sp.coo_matrix(mat)).tocoo()
    return coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(np.float64)


class TrackingObjective(ObjectiveTerm):
    """Track the tube mean, weighted by the tube's precision.

    Args:
        layout: the decision vector's layout.
        weight: ``w_track``.
        chi2: ``r^2 = chi2_3(alpha)``.
    """

    name = "tracking"

    def __init__(self, layout: Layout, weight: float, chi2: float) -> None:
        self.layout = layout
        self.weight = float(weight)
        self.chi2 = float(chi2)
        n_t, n_b = layout.n_tool, layout.n_base
        width = n_t + n_b
        iu, ju = np.triu_indices(width)
        self._iu, self._ju = iu, ju
        rows, cols = [], []
        self._node_cols = np.empty((layout.horizon, width), dtype=np.int64)
        for k in range(1, layout.horizon + 1):
            c = np.array(
                [layout.tool_col(k, j) for j in range(n_t)]
                + list(range(layout.nu.start, layout.nu.stop)),
                dtype=np.int64,
            )
            self._node_cols[k - 1] = c
            rows.append(c[iu])
            cols.append(c[ju])
        self._flat_cols = self._node_cols.ravel()
        super().__init__(layout.n, np.concatenate(rows), np.concatenate(cols))

    def jacobians(self, lin: Linearization) -> FloatArray:
        """The tool Jacobian of every node w.r.t. its decision columns, shape (N, 3, width)."""
        lay = self.layout
        if not lay.n_base:
            return lin.tool_jac_joints
        jb = lay.node_times[:, None, None] * lin.tool_jac_base
        out: FloatArray = np.concatenate([lin.tool_jac_joints, jb], axis=2)
        return out

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """``P_k = 2 w J_k^T M_k J_k``, ``q_k = 2 w J_k^T M_k e_k``, ``M = Sigma^-1 / r^2``."""
        jac = self.jacobians(lin)
        chol_inv = problem.precision_factors()
        x_bar = lin.x_bar[self._node_cols]  # (N, width)
        e = lin.tool_position - problem.means - np.einsum("kij,kj->ki", jac, x_bar)
        # J^T M J = (L^-1 J)^T (L^-1 J) with M = L^-T L^-1 / r^2
        lj = chol_inv @ jac  # (N, 3, width)
        le = np.einsum("kij,kj->ki", chol_inv, e)  # (N, 3)
        w = 2.0 * self.weight * problem.track_scale / self.chi2
        hess = np.swapaxes(lj, 1, 2) @ lj  # (N, width, width)
        grad = np.einsum("kij,ki->kj", lj, le)  # (N, width)
        # the base columns are shared by every node: bincount sums them
        q = np.bincount(self._flat_cols, weights=w * grad.ravel(), minlength=self.layout.n)
        q_out = np.asarray(q, dtype=np.float64)  # (bincount of float weights: no copy)
        return Objective(self.block(w * hess[:, self._iu, self._ju].ravel()), q_out)


class BrakingObjective(ObjectiveTerm):
    """Keep the tool's stopping point after the horizon near the tube mean.

    The residual is ``L_N^-1 (p_N + J_N C (v_N - b_N) - mu_N) / r`` with ``v_N = (dq_N -
    dq_{N-1}) / dt`` the tool chain's velocity over the last interval, ``b_N`` its
    feed-forward (``HorizonProblem.v_track``, zero when None), ``C = diag(v_max / (2 a_max) +
    lag)`` and ``J_N`` the linearised tool Jacobian; weighted by ``w_brake * track_scale`` like
    the tracking term (so far outside the tube it is a Huber loss as well).

    Args:
        structure: the robot's structure (the tool chain's limits).
        layout: the decision vector's layout.
        weight: ``w_brake``.
        chi2: ``r^2 = chi2_3(alpha)``.
        lag: the servos' lag behind their commands (``ExecutorConfig.servo_lag``) [s].
    """

    name = "braking"

    def __init__(
        self,
        structure: RobotStructure,
        layout: Layout,
        weight: float,
        chi2: float,
        lag: float = 0.0,
    ) -> None:
        self.layout = layout
        self.weight = float(weight)
        self.chi2 = float(chi2)
        t = structure.tool
        self.stop_time = structure.v_max[t] / (2.0 * structure.a_max[t]) + float(lag)
        """``c``: per tool-chain joint, a bound on its stopping distance per unit speed [s]."""
        n_t, horizon = layout.n_tool, layout.horizon
        self._cols = np.array(
            [layout.tool_col(horizon - 1, j) for j in range(n_t)]
            + [layout.tool_col(horizon, j) for j in range(n_t)]
            + list(range(layout.nu.start, layout.nu.stop)),
            dtype=np.int64,
        )
        self._iu, self._ju = np.triu_indices(self._cols.size)
        super().__init__(layout.n, self._cols[self._iu], self._cols[self._ju])
        # the stopping point's rows are [J_t | J_t | J_b] times these, on columns
        # (dq_{N-1}, dq_N, nu): -c / dt, 1 + c / dt, and the last node's time
        k = self.stop_time / layout.dt
        self._scale = np.concatenate(
            [-k, 1.0 + k, np.full(layout.n_base, layout.horizon * layout.dt)]
        )

    def stop_displacement(self, x: FloatArray, v_track: FloatArray | None) -> FloatArray:
        """The tool chain's travel after the horizon, ``C (v_N - b_N)`` [rad], shape (n_tool,).

        Args:
            x: a decision vector, shape (n,).
            v_track: the feed-forward (``HorizonProblem.v_track``), shape (N, n_tool), or None.
        """
        d = self.layout.tool_block(x)
        v = (d[-1] - d[-2]) / self.layout.dt
        if v_track is not None:
            v = v - v_track[-1]
        out: FloatArray = self.stop_time * v
        return out

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """``P = 2 w D^T M D``, ``q = 2 w D^T M e`` for the stopping point ``D x + e``.

        The stopping point is linearised at ``x_bar``'s own stopping configuration when the
        linearisation has it (:attr:`Linearization.stop_position`), else at the last node's.
        """
        lay = self.layout
        if (
            lin.stop_position is not None
            and lin.stop_jac_joints is not None
            and lin.stop_jac_base is not None
        ):
            p_bar, jt, jb = lin.stop_position, lin.stop_jac_joints, lin.stop_jac_base
        else:
            jt, jb = lin.tool_jac_joints[-1], lin.tool_jac_base[-1]
            p_bar = lin.tool_position[-1] + jt @ self.stop_displacement(lin.x_bar, problem.v_track)
        # p_stop(x) = p_bar + d (x - x_bar) on the columns, d = [J_t | J_t | J_b] diag(scale)
        # (the feed-forward's share of the stopping travel is constant)
        jac = np.concatenate([jt, jt, jb], axis=1)
        chol_inv = problem.precision_factors()[-1]
        ld = (chol_inv @ jac) * self._scale  # L^-1 d
        e = p_bar - problem.means[-1] - jac @ (self._scale * lin.x_bar[self._cols])
        w = 2.0 * self.weight * problem.track_scale / self.chi2
        hess = w * (ld.T @ ld)
        q = np.zeros(lay.n)
        q[self._cols] = w * (ld.T @ (chol_inv @ e))
        return Objective(self.block(hess[self._iu, self._ju]), q)


class SmoothnessObjective(ObjectiveTerm):
    """Penalise joint accelerations and velocities (and the base twist).

    Args:
        structure: the robot's structure.
        layout: the decision vector's layout.
        w_acc: weight of squared accelerations [per (rad/s^2)^2].
        w_vel: weight of squared velocities [per (rad/s)^2].
        w_base_vel: weight of the squared base twist.
    """

    name = "smoothness"

    def __init__(
        self,
        structure: RobotStructure,
        layout: Layout,
        w_acc: float,
        w_vel: float,
        w_base_vel: float,
    ) -> None:
        self.layout = layout
        self.structure = structure
        n, n_t, horizon, dt = layout.n, layout.n_tool, layout.horizon, layout.dt
        acc = sp.lil_matrix((horizon * n_t, n))
        vel = sp.lil_matrix((horizon * n_t, n))
        for k in range(1, horizon + 1):
            for j in range(n_t):
                r = (k - 1) * n_t + j
                for back, coef in ((0, 1.0), (1, -2.0), (2, 1.0)):
                    if k - back >= 1:
                        acc[r, layout.tool_col(k - back, j)] = coef / dt**2
                vel[r, layout.tool_col(k, j)] = 1.0 / dt
                if k > 1:
                    vel[r, layout.tool_col(k - 1, j)] = -1.0 / dt
        self._acc = sp.csr_matrix(acc)
        # only node 1's rows have a v_ref offset: d q / d v_ref is these rows' transpose
        self._acc_first_t = self._acc[: layout.n_tool].toarray().T  # (n, n_tool)
        hess = 2.0 * (w_acc * (self._acc.T @ self._acc) + w_vel * (vel.T @ vel))
        diag = np.zeros(n)
        diag[layout.omega] = 2.0 * (w_acc / dt**2 + w_vel * horizon)
        diag[layout.nu] = 2.0 * w_base_vel * horizon
        hess = sp.csr_matrix(hess) + sp.diags(diag)
        rows, cols, data = _upper(hess)
        super().__init__(n, rows, cols)
        self._data = data
        self._data.setflags(write=False)
        self._w_acc = float(w_acc)
        self._w_vel = float(w_vel)

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """Constant Hessian; the linear part from the starting and the feed-forward velocities.

        The velocity residual of node k is ``(dq_k - dq_{k-1}) / dt - b_k`` with
        ``b = problem.v_track`` (zero when None); its gradient with respect to ``dq_k`` is
        ``2 w_vel (r_k - r_{k+1}) / dt``, so ``b`` enters the linear part as
        ``-2 w_vel (b_k - b_{k+1}) / dt`` (``b_{N+1} = 0``).
        """
        lay, s = self.layout, self.structure
        dt = lay.dt
        # a_1 = dq_1 / dt^2 - v_ref / dt: the residual's offset sits on node 1's rows
        q = (-2.0 * self._w_acc / dt) * (self._acc_first_t @ problem.v_ref[s.tool])
        q[lay.omega] += -2.0 * self._w_acc * problem.v_ref[s.other] / dt**2
        if problem.v_track is not None:
            b = np.asarray(problem.v_track, dtype=np.float64)
            g = b.copy()
            g[:-1] -= b[1:]
            q[: lay.horizon * lay.n_tool] -= (2.0 * self._w_vel / dt) * g.ravel()
        return Objective(self.block(self._data), q)


class PostureObjective(ObjectiveTerm):
    """Hold the joints near their posture targets and the base near its posture.

    The tool-chain and other joints' weight is ``problem.w_posture`` (it changes with the
    mode); the base's is fixed.

    Args:
        structure: the robot's structure.
        layout: the decision vector's layout.
        w_base: weight of the base's return to its posture.
    """

    name = "posture"

    def __init__(self, structure: RobotStructure, layout: Layout, w_base: float) -> None:
        self.layout = layout
        self.structure = structure
        horizon, dt = layout.horizon, layout.dt
        self._s1 = horizon * (horizon + 1) / 2.0
        self._s2 = horizon * (horizon + 1) * (2 * horizon + 1) / 6.0
        idx = np.concatenate(
            [
                np.arange(horizon * layout.n_tool),
                np.arange(layout.omega.start, layout.omega.stop),
                np.arange(layout.nu.start, layout.nu.stop),
            ]
        )
        super().__init__(layout.n, idx, idx)
        self._n_tool_cols = horizon * layout.n_tool
        self._w_base = float(w_base)
        self._base_diag = np.full(layout.n_base, 2.0 * w_base * dt**2 * self._s2)

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """Diagonal Hessian scaled by ``problem.w_posture``; targets in the linear part."""
        lay, s = self.layout, self.structure
        dt, w = lay.dt, problem.w_posture
        q0j = problem.q0[s.joint_q]
        data = np.concatenate(
            [
                np.full(self._n_tool_cols, 2.0 * w),
                np.full(lay.n_other, 2.0 * w * dt**2 * self._s2),
                self._base_diag,
            ]
        )
        q = np.zeros(lay.n)
        q[: self._n_tool_cols] = -2.0 * w * (problem.posture_tool - q0j[s.tool][None, :]).ravel()
        q[lay.omega] = -2.0 * w * dt * self._s1 * (problem.posture_other - q0j[s.other])
        q[lay.nu] = -2.0 * self._w_base * dt * self._s1 * problem.base_target
        return Objective(self.block(data), q)


class SlackObjective(ObjectiveTerm):
    """The L1 penalty on the tube slack (linear: no Hessian entries).

    Args:
        layout: the decision vector's layout.
        penalty: ``slack_penalty`` per unit slack per node.
    """

    name = "slack"

    def __init__(self, layout: Layout, penalty: float) -> None:
        super().__init__(layout.n, np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._q = np.zeros(layout.n)
        self._q[layout.slack] = float(penalty)
        self._q.setflags(write=False)

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """No Hessian; ``q = penalty * track_scale`` on the slacks."""
        q = self._q if problem.track_scale == 1.0 else self._q * problem.track_scale
        return Objective(self.block(np.zeros(0)), q)
