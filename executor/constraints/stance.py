"""The stance wheels held still: linearised contact constraints on the floating base.

For every stance frame i, three equality rows on the frame's velocity over the horizon::

    J_i,base nu + J_i,other omega + J_i,tool dq_1 / dt = w_i

with the Jacobians of the frame at the measured configuration (Pinocchio,
LOCAL_WORLD_ALIGNED, so the rows are world-axis velocities [m/s], scaled by
:data:`ROW_SCALE`). Only the columns of the joints that move the frame enter (from the
kinematic tree). The target ``w_i`` is zero but for a drift correction
(:func:`stance_velocity_target`): a wheel found ``e`` away from where it stood when the
executor started is driven back at ``-stance_gain * e``, capped at ``stance_max_speed``. Move
blocking (:mod:`executor.horizon`) holds ``nu`` and ``omega`` over the horizon. Why:
``docs/mpc.md`` (the stance wheels held still).
"""

from __future__ import annotations

import numpy as np

from executor.constraints.constraint import Constraint, ConstraintTerm
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.structure import RobotStructure
from robot_models import FloatArray


def stance_velocity_target(
    positions: FloatArray, anchors: FloatArray, gain: float, max_speed: float
) -> FloatArray:
    """Drift-correcting target velocity of every stance frame.

    Args:
        positions: measured stance frame positions [m], shape (n_stance, 3).
        anchors: where they stood when the executor started [m], shape (n_stance, 3).
        gain: correction rate [1/s].
        max_speed: cap on each target's norm [m/s].

    Returns:
        ``-gain * (positions - anchors)``, each row scaled down to at most ``max_speed``
        [m/s], shape (n_stance, 3).
    """
    w = -gain * (positions - anchors)
    norm = np.linalg.norm(w, axis=1, keepdims=True)
    scale = np.minimum(1.0, max_speed / np.maximum(norm, 1e-300))
    out: FloatArray = w * scale
    return out


ROW_SCALE = 1e3
"""The stance rows' scale: they are written in mm/s (see ``docs/mpc.md`` for OSQP's tolerance)."""


class StanceConstraint(ConstraintTerm):
    """Three equality rows per stance frame (none for a robot without stance frames).

    Args:
        structure: the robot's structure (stance frames and the joints moving them).
        layout: the decision vector's layout.
    """

    name = "stance"

    def __init__(self, structure: RobotStructure, layout: Layout) -> None:
        self.structure = structure
        self.layout = layout
        rows: list[int] = []
        cols: list[int] = []
        self._tool_cols = structure.stance_tool_cols
        self._other_cols = structure.stance_other_cols
        # where every pattern entry's value sits in the stance Jacobians (n_stance, 3, nv),
        # and its scale (1, or 1 / dt for a tool-chain joint's node-1 displacement)
        nv = structure.nv
        flat: list[int] = []
        scale: list[float] = []
        for i in range(structure.n_stance):
            vcols = (
                list(range(structure.n_base))
                + [int(structure.other_v[c]) for c in self._other_cols[i]]
                + [int(structure.tool_v[c]) for c in self._tool_cols[i]]
            )
            sc = [1.0] * (structure.n_base + len(self._other_cols[i])) + [1.0 / layout.dt] * len(
                self._tool_cols[i]
            )
            for a in range(3):
                flat += [(i * 3 + a) * nv + c for c in vcols]
                scale += sc
        self._flat = np.array(flat, dtype=np.int64)
        self._scale = ROW_SCALE * np.array(scale)
        for i in range(structure.n_stance):
            block = (
                list(range(layout.nu.start, layout.nu.stop))
                + [layout.omega.start + int(c) for c in self._other_cols[i]]
                + [layout.tool_col(1, int(c)) for c in self._tool_cols[i]]
            )
            for a in range(3):
                rows += [3 * i + a] * len(block)
                cols += block
        super().__init__(3 * structure.n_stance, layout.n, np.array(rows), np.array(cols))

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Constraint:
        """Rows from the stance Jacobians at q0; both bounds the target velocity."""
        data = lin.stance_jac.reshape(-1)[self._flat] * self._scale
        target = ROW_SCALE * problem.stance_velocity.reshape(-1)
        return Constraint(self.block(data), target.copy(), target.copy())
