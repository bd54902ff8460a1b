"""The joints near their posture targets and the floating base near its posture.

``w_posture`` times the squared distance of the joints from their posture targets [rad] at
every node, plus ``w_base`` times that of the base from its posture (tangent displacement
[m, rad]). It settles the redundancy of the tool chain (six joints for a three-dimensional
task) and brings the chassis back after a push.
"""

from __future__ import annotations

import numpy as np

from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives.objective import Objective, ObjectiveTerm
from executor.structure import RobotStructure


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
