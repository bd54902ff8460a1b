"""Exceptions of :mod:`robot_models`: one root, one subclass per failure.

Errors about names carry the offending name and the valid choices, so a message such as
``unknown frame 'tool': available frames of 'ur5' are base_link, ..., tool0`` tells the user
what to type instead.
"""

from __future__ import annotations

from collections.abc import Iterable


class RobotModelError(Exception):
    """Root of every error raised by :mod:`robot_models`."""


class UnknownRobot(RobotModelError):
    """A robot name that no loader knows.

    Attributes:
        name: the requested name.
        available: the names that :func:`robot_models.load` accepts, sorted.
    """

    def __init__(self, name: str, available: Iterable[str]) -> None:
        self.name = name
        self.available = sorted(available)
        super().__init__(f"unknown robot {name!r}; available robots: {', '.join(self.available)}")


class UnknownFrame(RobotModelError):
    """A frame name that the robot's Pinocchio model does not have.

    Attributes:
        name: the requested frame name.
        available: the frame names of the model, in model order.
        robot: the robot's name, or "" when unknown.
    """

    def __init__(self, name: str, available: Iterable[str], robot: str = "") -> None:
        self.name = name
        self.available = list(available)
        self.robot = robot
        owner = f" of {robot!r}" if robot else ""
        super().__init__(
            f"unknown frame {name!r}; available frames{owner}: {', '.join(self.available)}"
        )


class UnknownConfiguration(RobotModelError):
    """A named configuration that the robot does not define.

    Attributes:
        name: the requested configuration name.
        available: the robot's configuration names.
        robot: the robot's name.
    """

    def __init__(self, name: str, available: Iterable[str], robot: str) -> None:
        self.name = name
        self.available = list(available)
        self.robot = robot
        super().__init__(
            f"unknown configuration {name!r} of {robot!r}; available: {', '.join(self.available)}"
        )


class ConfigurationError(RobotModelError):
    """A configuration vector (or a velocity/tangent vector) is malformed.

    Raised for a wrong shape, a non-finite entry, a non-unit base quaternion, or a named
    configuration outside the joint limits.
    """


class ModelFileError(RobotModelError):
    """A robot description file (URDF, SRDF) is missing, unreadable or malformed.

    Attributes:
        path: the file.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class RobotFileError(RobotModelError):
    """A robot file is wrong: unreadable, bad TOML, a bad key, or at odds with its model.

    Attributes:
        path: the robot file.
        key: the key at fault (``"configurations.ready.elbow_joint"``), ``"-"`` for the whole
            file.
        reason: what is wrong, in words (with near names where a name is unknown).
    """

    def __init__(self, path: object, key: str, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        where = self.path if key == "-" else f"{self.path}: {key}"
        super().__init__(f"{where}: {' '.join(reason.split())}")


class IKError(RobotModelError):
    """Inverse kinematics found no configuration for a target.

    Attributes:
        target: what was asked for, in words (frame and position).
        reason: why it failed (out of reach, joint limit, no convergence).
    """

    def __init__(self, target: str, reason: str) -> None:
        self.target = target
        self.reason = reason
        super().__init__(f"inverse kinematics for {target}: {reason}")
