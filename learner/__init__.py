"""The PFT learner: Dong & Williams (ICRA 2011), Algorithms 1-3, recognition, experiments.

Beyond the paper: segment frames (:mod:`learner.frames`, :mod:`learner.frame_choice`),
settings chosen by cross-validation (:mod:`learner.model_selection`) and conditioning on
via-points and a goal (:mod:`learner.conditioning`).
"""

from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.errors import LearnerError

__all__ = ["EFFECTOR", "Demonstration", "Environment", "LearnerError"]
