"""The installed example-robot-data package: where its robot files are, and what its SRDFs say.

example-robot-data is installed as a wheel without its Python module; its URDF and SRDF files
are found through the installed distribution's file list
(``importlib.metadata.distribution("example-robot-data").files``), never through a path of a
particular machine. A robot file names them as ``erd:<path under robots/>``
(:mod:`robot_models.robot_file`); the robots themselves are robot files in
``robot_models/robots/``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Final

from robot_models.errors import ModelFileError

DISTRIBUTION: Final = "example-robot-data"
_ROBOTS_DIR: Final = ("share", "example-robot-data", "robots")


@functools.lru_cache(maxsize=1)
def robots_dir() -> Path:
    """The installed ``share/example-robot-data/robots`` directory.

    Raises:
        ModelFileError: when the distribution is not installed or ships no robot files.
    """
    try:
        files = importlib.metadata.distribution(DISTRIBUTION).files or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelFileError(DISTRIBUTION, "the package is not installed") from exc
    n = len(_ROBOTS_DIR)
    for f in files:
        parts = f.parts
        for k in range(len(parts) - n):
            if parts[k : k + n] == _ROBOTS_DIR:
                located = Path(str(f.locate()))
                return located.parents[len(parts) - k - n - 1]
    raise ModelFileError(DISTRIBUTION, "the installed distribution has no robots/ directory")


def robot_file(relative: str) -> Path:
    """A file of example-robot-data's ``robots/`` directory, e.g. ``"ur_description/urdf/..."``.

    Raises:
        ModelFileError: when the file does not exist.
    """
    path = robots_dir() / relative
    if not path.is_file():
        raise ModelFileError(str(path), "not found in the installed example-robot-data")
    return path


def srdf_group_states(path: Path) -> dict[str, dict[str, float]]:
    """The ``<group_state>`` entries of an SRDF file.

    Args:
        path: the SRDF file.

    Returns:
        state name -> {joint name: value [rad or m]}, in file order.

    Raises:
        ModelFileError: for an unreadable file or a malformed entry.
    """
    root = _srdf_root(path)
    states: dict[str, dict[str, float]] = {}
    for state in root.iter("group_state"):
        name = state.get("name")
        if not name:
            raise ModelFileError(str(path), "a <group_state> has no name")
        values: dict[str, float] = {}
        for joint in state.iter("joint"):
            jname, value = joint.get("name"), joint.get("value")
            try:
                values[str(jname)] = float(str(value).split()[0])
            except ValueError as exc:
                raise ModelFileError(
                    str(path), f"group_state {name!r}: joint {jname!r} has value {value!r}"
                ) from exc
        states[name] = values
    return states


def _srdf_root(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(str(path), f"cannot parse SRDF: {exc}") from exc


def srdf_disabled_collisions(path: Path) -> tuple[tuple[str, str], ...]:
    """The ``<disable_collisions link1="..." link2="..."/>`` pairs of an SRDF file, in file order.

    Raises:
        ModelFileError: for an unreadable file or an entry without both links.
    """
    pairs = []
    for entry in _srdf_root(path).iter("disable_collisions"):
        a, b = entry.get("link1"), entry.get("link2")
        if not a or not b:
            raise ModelFileError(str(path), "a <disable_collisions> lacks link1 or link2")
        pairs.append((a, b))
    return tuple(pairs)


def package_dirs() -> tuple[Path, Path]:
    """Where the ``package://`` URIs of example-robot-data's URDFs resolve.

    Its URDFs use both ``package://example-robot-data/robots/<robot>_description/...``
    (resolved against the ``share`` directory) and ``package://<robot>_description/...``
    (resolved against ``robots/``).

    Raises:
        ModelFileError: when the distribution is not installed.
    """
    robots = robots_dir()
    return robots.parent.parent, robots
