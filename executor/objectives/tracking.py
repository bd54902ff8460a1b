"""The tool's squared Mahalanobis distance to the tube mean at every node.

``w_track sum_k |L_k^-1 (p_k - mu_k)|^2 / r^2`` for nodes k = 1..N, in units of the tube
radius (1 on the tube's surface), with ``p_k`` the linearised tool position, ``Sigma_k = L_k
L_k^T`` and ``r^2 = chi2_3(alpha)``. The controller scales it by ``HorizonProblem.track_scale``,
the iteratively reweighted least-squares form of a Huber loss (quadratic up to
``track_huber`` radii, linear beyond). Rationale: ``docs/mpc.md`` (Huber tracking).
"""

from __future__ import annotations

import numpy as np

from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives.objective import Objective, ObjectiveTerm
from robot_models import FloatArray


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
