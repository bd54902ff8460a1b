"""The learned tube as the executor receives it: the one conversion between the two libraries.

:mod:`learner` makes :class:`learner.tube.Tube`; :mod:`executor` runs
:class:`executor.tube.TubeSpec`. Neither knows the other, so every place in the system that
hands a learned tube to the executor (the daemon, the recovery harness, tests and benchmarks)
goes through :func:`tube_spec`.
"""

from __future__ import annotations

from executor.tube import TubeSpec
from learner.tube import Tube


def tube_spec(tube: Tube) -> TubeSpec:
    """The executor's view of a learned tube (arrays shared, not copied: both are read-only).

    Args:
        tube: the learned tube.

    Returns:
        Its id (:meth:`learner.tube.Tube.id`), label, step time, frame, mean, covariance,
        contact schedule and environment points, unchecked: :func:`executor.tube.check_tube`
        (called by the executor) checks them.
    """
    return TubeSpec(
        id=tube.id(),
        label=tube.label,
        dt=tube.dt,
        frame=tube.frame,
        mean=tube.mean,
        covariance=tube.covariance,
        contact=tube.contact,
        environment=dict(tube.environment.positions),
    )
