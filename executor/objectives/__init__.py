"""The QP's cost, one term per module (each returns ``Objective(P, q)``).

- :mod:`executor.objectives.objective`: the contract, :class:`Objective` and
  :class:`ObjectiveTerm`;
- :mod:`executor.objectives.tracking`: the tool near the tube mean, weighted by the tube's
  precision (Huber-reweighted);
- :mod:`executor.objectives.braking`: the tool's stopping point after the horizon near the
  mean;
- :mod:`executor.objectives.smoothness`: joint accelerations and velocities (from the
  feed-forward), the base twist;
- :mod:`executor.objectives.posture`: the joints and the base near their posture;
- :mod:`executor.objectives.slack`: the L1 penalty on the tube slack.

The decision vector is :mod:`executor.horizon`'s; the formulation and its rationale are in
``docs/mpc.md``.
"""

from executor.objectives.braking import BrakingObjective
from executor.objectives.objective import Objective, ObjectiveTerm
from executor.objectives.posture import PostureObjective
from executor.objectives.slack import SlackObjective
from executor.objectives.smoothness import SmoothnessObjective
from executor.objectives.tracking import TrackingObjective

__all__ = [
    "BrakingObjective",
    "Objective",
    "ObjectiveTerm",
    "PostureObjective",
    "SlackObjective",
    "SmoothnessObjective",
    "TrackingObjective",
]
