"""Robots of the installed example-robot-data package: Franka Panda, UR5, UR10.

example-robot-data is installed as a wheel without its Python module; its URDF and SRDF files
are found through the installed distribution's file list
(``importlib.metadata.distribution("example-robot-data").files``), never through a path of a
particular machine. Models are built with ``pin.buildModelFromUrdf`` (kinematics and inertias;
no meshes are read). Named configurations come from the SRDF's ``<group_state>`` entries where
the SRDF has them.

- ``panda``: ``panda_description/urdf/panda.urdf``. The arm only: the two finger joints are
  locked closed (0 m) with ``pin.buildReducedModel``, leaving 7 joints. Tool frame
  ``panda_hand_tcp`` (the SRDF's end effector). Configuration ``ready`` = the SRDF's
  ``default`` group state. Acceleration limits: Franka's published joint limits for the Panda
  (15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2).
- ``ur5`` / ``ur10``: ``ur_description/urdf/ur5_robot.urdf`` / ``ur10_robot.urdf``, 6 joints,
  tool frame ``tool0``. The SRDFs hold no group state. Configurations: ``ready`` = (0, -pi/2,
  pi/2, -pi/2, -pi/2, 0), upper arm vertical, forearm horizontal, tool pointing down (chosen
  here, away from every singularity); ``neutral`` = all zeros, ``pin.neutral``, which
  example-robot-data's own loader uses when the SRDF has no state (the arm stretched out: a
  wrist singularity). Acceleration limits: Universal Robots publish none (the controller limits
  torques); 5 rad/s^2 on every joint is an estimate [E], a conservative value of the kind
  MoveIt configurations of UR arms use.

Velocity, position and effort limits are the URDFs' own.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Final

import numpy as np
import pinocchio as pin

from robot_models.errors import ModelFileError, RobotModelError
from robot_models.robot import FloatArray, Robot, joint_limits_from_model

DISTRIBUTION: Final = "example-robot-data"
_ROBOTS_DIR: Final = ("share", "example-robot-data", "robots")

PANDA_A_MAX: Final = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka's published joint acceleration limits of the Panda [rad/s^2]."""

UR_A_MAX: Final = 5.0
"""Estimated joint acceleration limit of the UR arms [rad/s^2] (none published)."""

UR_READY: Final = (0.0, -0.5 * math.pi, 0.5 * math.pi, -0.5 * math.pi, -0.5 * math.pi, 0.0)
"""The ``ready`` configuration of the UR arms [rad]."""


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
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(str(path), f"cannot parse SRDF: {exc}") from exc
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


def _build(urdf: Path) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as exc:
        raise ModelFileError(str(urdf), f"Pinocchio cannot parse it: {exc}") from exc


def _configuration(model: pin.Model, values: dict[str, float], what: str) -> FloatArray:
    """A configuration of ``model`` from joint name -> value (joints not in the model ignored)."""
    q = pin.neutral(model)
    missing = [model.names[j] for j in range(1, model.njoints) if model.names[j] not in values]
    if missing:
        raise RobotModelError(f"{what} gives no value for joints {missing}")
    for j in range(1, model.njoints):
        q[model.idx_qs[j]] = values[model.names[j]]
    return np.asarray(q, dtype=np.float64)


def load_panda(fixed_base: bool = True) -> Robot:
    """The Franka Panda arm (7 joints, fingers locked); ``fixed_base`` is ignored."""
    del fixed_base  # an arm is always fixed-base
    urdf = robot_file("panda_description/urdf/panda.urdf")
    srdf = robot_file("panda_description/srdf/panda.srdf")
    full = _build(urdf)
    fingers = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    if any(j >= full.njoints for j in fingers):
        raise ModelFileError(str(urdf), "has no panda_finger_joint1/2 to lock")
    model = pin.buildReducedModel(full, fingers, pin.neutral(full))
    model.name = "panda"
    states = srdf_group_states(srdf)
    if "default" not in states:
        raise ModelFileError(str(srdf), f"no group_state 'default' (has {sorted(states)})")
    ready = _configuration(model, states["default"], f"{srdf} group_state 'default'")
    return Robot(
        name="panda",
        model=model,
        floating_base=False,
        tool_frame="panda_hand_tcp",
        stance_frames=(),
        limits=joint_limits_from_model(model, False, PANDA_A_MAX),
        configurations={"ready": ready},
        urdf=urdf,
    )


def _load_ur(name: str) -> Robot:
    urdf = robot_file(f"ur_description/urdf/{name}_robot.urdf")
    model = _build(urdf)
    model.name = name
    if model.nq != 6:
        raise ModelFileError(str(urdf), f"expected 6 joints, the model has nq = {model.nq}")
    return Robot(
        name=name,
        model=model,
        floating_base=False,
        tool_frame="tool0",
        stance_frames=(),
        limits=joint_limits_from_model(model, False, np.full(6, UR_A_MAX)),
        configurations={"ready": np.array(UR_READY), "neutral": pin.neutral(model)},
        urdf=urdf,
    )


def load_ur5(fixed_base: bool = True) -> Robot:
    """The Universal Robots UR5 (6 joints); ``fixed_base`` is ignored."""
    del fixed_base
    return _load_ur("ur5")


def load_ur10(fixed_base: bool = True) -> Robot:
    """The Universal Robots UR10 (6 joints); ``fixed_base`` is ignored."""
    del fixed_base
    return _load_ur("ur10")
