"""The L1 penalty on the tube slack.

``slack_penalty sum_k s_k``: exact (the slack is zero whenever an in-tube plan exists) once the
penalty exceeds the tube rows' multipliers. The controller scales it by the same Huber factor
as the tracking term. Rationale: ``docs/mpc.md`` (slack).
"""

from __future__ import annotations

import numpy as np

from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives.objective import Objective, ObjectiveTerm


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
