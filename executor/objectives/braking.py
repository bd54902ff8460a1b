"""The tool's stopping point after the horizon, kept near the tube mean.

``w_brake`` times the squared Mahalanobis distance (in tube radii, as one node of the tracking
term) of the point where the tool would stop if it braked at the horizon's end,
``p_N + J_N C (v_N - b_N)``: joint j, moving at ``v`` relative to the feed-forward ``b``, stops
within ``v^2 / (2 a_max) + lag |v| <= c_j |v|`` with ``c_j = v_max_j / (2 a_max_j) + lag``
(``C = diag(c)``, ``lag`` the servos' lag ``servo_lag``). It is the cost of what comes after
the horizon. Rationale and measurements: ``docs/mpc.md`` (stopping-point cost).
"""

from __future__ import annotations

import numpy as np

from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives.objective import Objective, ObjectiveTerm
from executor.structure import RobotStructure
from robot_models import FloatArray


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
