"""The root of the running system's errors.

Every error that :mod:`pft` itself raises (the bus, the codecs, the services, the simulated
robot, the demo, the recovery harness) is a :class:`PftError`; each module defines the
subclasses of its own failures next to the code that raises them. Errors of the libraries keep
their own roots (:class:`learner.errors.LearnerError`, :class:`executor.errors.ExecutorError`,
:class:`robot_models.errors.RobotModelError`); the ``pft`` command line prints any of the four
as one line and exits with status 2.
"""

from __future__ import annotations


class PftError(Exception):
    """Root of every error raised by :mod:`pft` itself."""
