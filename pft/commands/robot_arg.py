"""The ``--robot NAME_OR_FILE`` of the commands: a shipped robot's name or a robot file.

``pft executor``, ``pft sim``, ``pft recovery``, ``pft demo`` and ``pft show-robot`` load the
robot once (:func:`load_robot`, which is :func:`robot_models.load`): a value ending in
``.toml`` is a robot file, anything else the name of a shipped robot (``pft robots`` lists
them). The robot's ``name`` (the file's ``name`` key, not the string given) is the chunk of
its key expressions, ``pft/<name>/...``, so two files of the same model under two names run
side by side on one bus.

``pft learner`` and ``pft router`` need no model, only the key chunk (:func:`key_name`): a
robot file's ``name``, or the value itself.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Final

from pft.errors import PftError

if TYPE_CHECKING:
    from robot_models import Robot

HELP: Final = (
    "robot: a shipped robot's name (see `pft robots`) or a robot file FILE.toml; its name is "
    "the key chunk of pft/<name>/... (default %(default)s)"
)
"""The help text of ``--robot`` (for ``add_argument(..., help=HELP)``)."""


class RobotArgumentError(PftError):
    """A ``--robot`` value that is neither a robot file nor a shipped robot's name.

    Attributes:
        value: the value given.
    """

    def __init__(self, value: str, reason: str) -> None:
        self.value = value
        super().__init__(f"{value}: --robot: {reason}")


def is_robot_file(value: str | Path) -> bool:
    """Whether ``value`` names a robot file (a Path, or a string ending in ``.toml``).

    The rule of :func:`robot_models.robot_file.is_file_argument`, without importing the
    model libraries (the router and the learner need none).
    """
    return isinstance(value, Path) or str(value).endswith(".toml")


def _check(value: str) -> None:
    """Refuse a path that is not a robot file before it is looked up as a name."""
    if is_robot_file(value):
        return
    if os.sep in value or "/" in value or Path(value).is_file():
        raise RobotArgumentError(value, "not a robot file (a robot file's name ends in .toml)")


def load_robot(value: str, *, fixed_base: bool = False) -> Robot:
    """The robot of a ``--robot`` value, loaded once.

    Args:
        value: a shipped robot's name (e.g. "panda") or a robot file ("my_arm.toml").
        fixed_base: bolt a floating-base robot's base down (``pft show-robot --fixed-base``).

    Returns:
        The robot; its ``name`` is the key chunk.

    Raises:
        RobotArgumentError: ``value`` is a path to a file that is not a robot file.
        robot_models.RobotModelError: the file is wrong (RobotFileError, UnknownFrame,
            ConfigurationError, ModelFileError), or no shipped robot has that name
            (UnknownRobot).
    """
    import robot_models

    _check(value)
    return robot_models.load(value, fixed_base=fixed_base)


def key_name(value: str) -> str:
    """The key chunk of a ``--robot`` value: a robot file's ``name``, else the value itself.

    A robot file is read and checked on its own (:func:`robot_models.robot_file.read_robot_file`;
    the model is not built); a plain name is taken as it is, so a service that needs no model
    (the learner, the router) can serve a robot whose model it does not have.

    Raises:
        RobotArgumentError: ``value`` is a path to a file that is not a robot file.
        robot_models.RobotFileError: the robot file is missing or wrong.
    """
    _check(value)
    if is_robot_file(value):
        from robot_models.robot_file import read_robot_file, resolve

        return read_robot_file(resolve(value)).name
    return value
