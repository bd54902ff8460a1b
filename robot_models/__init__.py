"""robot_models: the 36-joint ATHLETE in Pinocchio and robots of example-robot-data.

- :func:`load` (a name of :func:`available`, or the path of a robot file) returns a
  :class:`Robot`: the Pinocchio model, tool and stance frames, joint limits and named
  configurations. Robot files (TOML, ``docs/robots.md``) are read by
  :mod:`robot_models.robot_file`; the built-in robots are the files in ``robot_models/robots/``.
- :class:`Kinematics` owns a robot's ``pin.Data``: forward kinematics, frame Jacobians, centre
  of mass, integration on the configuration manifold.
- :func:`solve_positions`: damped least-squares position IK of several frames at once.
- :mod:`robot_models.athlete_params` is the table ATHLETE is made from, with provenance;
  :mod:`robot_models.athlete_urdf` writes ``urdf/athlete.urdf`` from it.
"""

from robot_models.errors import (
    ConfigurationError,
    IKError,
    ModelFileError,
    RobotFileError,
    RobotModelError,
    UnknownConfiguration,
    UnknownFrame,
    UnknownRobot,
)
from robot_models.ik import IKResult, solve_positions
from robot_models.kinematics import Kinematics
from robot_models.robot import FloatArray, JointLimits, Robot
from robot_models.robot_file import available, load
from robot_models.support import com_margin, convex_hull, polygon_margin

__all__ = [
    "ConfigurationError",
    "FloatArray",
    "IKError",
    "IKResult",
    "JointLimits",
    "Kinematics",
    "ModelFileError",
    "Robot",
    "RobotFileError",
    "RobotModelError",
    "UnknownConfiguration",
    "UnknownFrame",
    "UnknownRobot",
    "available",
    "com_margin",
    "convex_hull",
    "load",
    "polygon_margin",
    "solve_positions",
]
