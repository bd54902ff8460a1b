"""Joint accelerations and velocities over the horizon, and the base twist.

``w_acc`` times the squared joint accelerations [rad/s^2] plus ``w_vel`` times the squared
joint velocities [rad/s], over every node, plus ``w_base_vel`` times the squared base twist.
The tool chain's velocities are measured from ``HorizonProblem.v_track``, the feed-forward
that carries the tool along with the tube's mean. Rationale: ``docs/mpc.md`` (feed-forward).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives.objective import Objective, ObjectiveTerm
from executor.structure import IntArray, RobotStructure
from robot_models import FloatArray


def _upper(mat: sp.spmatrix) -> tuple[IntArray, IntArray, FloatArray]:
    """Upper-triangle COO entries of a symmetric sparse matrix."""
    coo = sp.triu(sp.coo_matrix(mat)).tocoo()
    return coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(np.float64)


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
