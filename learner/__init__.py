"""The PFT learner: Dong & Williams (ICRA 2011), Algorithms 1-3, recognition, experiments."""

from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.errors import LearnerError

__all__ = ["EFFECTOR", "Demonstration", "Environment", "LearnerError"]
