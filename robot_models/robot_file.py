"""Robot files: a robot described in TOML, turned into a :class:`~robot_models.robot.Robot`.

A robot file names a URDF (or, for ATHLETE, a generator that builds the model in code), the base
(fixed or floating), the tool frame, the stance frames, joints to lock, named configurations and
limit overrides. :func:`read_robot_file` parses and checks the file on its own (:class:`RobotFile`);
:func:`build_robot` builds the Pinocchio model and checks the file against it; :func:`load_file`
does both. Every problem is a :class:`~robot_models.errors.RobotFileError` naming the file, the
key and what is wrong. The format, with a commented example: ``docs/robots.md``.

Built-in robots are robot files shipped in ``robot_models/robots/`` (:data:`ROBOTS_DIR`), one per
name; :func:`resolve` turns a name or a path into the file to read.
"""

from __future__ import annotations

import difflib
import importlib
import math
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import pinocchio as pin

from robot_models import erd
from robot_models.errors import ModelFileError, RobotFileError, RobotModelError, UnknownRobot
from robot_models.robot import FloatArray, JointLimits, Robot

ROBOTS_DIR: Final = Path(__file__).resolve().parent / "robots"
"""The robot files shipped with the package, ``NAME.toml`` each."""

SUFFIX: Final = ".toml"
"""What a robot file's name ends with; a robot argument ending so is a path, not a name."""

ERD_PREFIX: Final = "erd:"
"""A ``urdf`` / ``srdf`` value starting so is relative to example-robot-data's ``robots/``."""

DEFAULT_ACCELERATION: Final = 5.0
"""Joint acceleration limit when the file gives none [rad/s^2] (URDF has no acceleration limits;
a conservative value of the kind MoveIt configurations of industrial arms use)."""

CONTINUOUS_RANGE: Final = 2.0 * math.pi
"""A continuous URDF joint is read as revolute with limits ``[-CONTINUOUS_RANGE,
CONTINUOUS_RANGE]`` [rad]: the executor needs one coordinate per joint and finite limits."""

GENERATORS: Final[dict[str, tuple[str, str]]] = {
    "athlete": ("robot_models.athlete", "load_athlete"),
}
"""Models built in code: generator name -> (module, function(fixed_base: bool) -> Robot)."""

NAME_PATTERN: Final = re.compile(r"^[A-Za-z0-9_\-]+$")
"""What a robot's name may be: one chunk of a Zenoh key expression."""

_KEYS: Final = frozenset(
    {
        "name",
        "description",
        "urdf",
        "generator",
        "package_dirs",
        "srdf",
        "base",
        "tool_frame",
        "stance_frames",
        "stance_height",
        "locked_joints",
        "default_configuration",
        "configurations",
        "limits",
    }
)
_LIMIT_KEYS: Final = frozenset({"acceleration", "velocity", "velocity_scale"})
BASE_POSE: Final = "base_pose"
"""Key of a configuration table holding a floating base's pose ``[x, y, z, qx, qy, qz, qw]``."""

Value = float | list[float]


@dataclass(frozen=True)
class RobotFile:
    """The checked content of a robot file (before the model is built).

    Attributes:
        path: the file.
        name: the robot's name (a Zenoh key chunk).
        description: free text, "" when absent.
        urdf: the URDF file, or None for a generated model.
        generator: the generator's name (:data:`GENERATORS`), or None.
        package_dirs: directories for ``package://`` URIs.
        srdf: the SRDF file, or None.
        floating: True for ``base = "floating"``.
        tool_frame: the frame that follows the tube.
        stance_frames: frames held still (floating base).
        stance_height: height of the stance frames above the ground [m].
        locked_joints: joint name -> value it is locked at [rad or m].
        default_configuration: the configuration to start from, or None for the first one.
        configurations: name -> {joint name: value [rad or m], ``base_pose``: 7 floats}.
        acceleration: one acceleration limit for every joint, or joint name -> limit [rad/s^2];
            None for the default (the generator's, else :data:`DEFAULT_ACCELERATION`).
        velocity: joint name -> velocity limit overriding the URDF's [rad/s].
        velocity_scale: factor on every velocity limit, in (0, 1].
    """

    path: Path
    name: str
    description: str = ""
    urdf: Path | None = None
    generator: str | None = None
    package_dirs: tuple[Path, ...] = ()
    srdf: Path | None = None
    floating: bool = False
    tool_frame: str = ""
    stance_frames: tuple[str, ...] = ()
    stance_height: float = 0.0
    locked_joints: dict[str, float] = field(default_factory=dict)
    default_configuration: str | None = None
    configurations: dict[str, dict[str, Value]] = field(default_factory=dict)
    acceleration: float | dict[str, float] | None = None
    velocity: dict[str, float] = field(default_factory=dict)
    velocity_scale: float = 1.0

    def error(self, key: str, reason: str) -> RobotFileError:
        """A :class:`RobotFileError` about ``key`` of this file."""
        return RobotFileError(self.path, key, reason)


# --------------------------------------------------------------------------------------------
# names and paths


def shipped() -> dict[str, Path]:
    """The shipped robot files: name -> path, sorted by name."""
    return {p.stem: p for p in sorted(ROBOTS_DIR.glob(f"*{SUFFIX}"))}


def is_file_argument(name_or_file: str | Path) -> bool:
    """True when a robot argument is a path (a :class:`Path`, or a string ending in ``.toml``)."""
    return isinstance(name_or_file, Path) or str(name_or_file).endswith(SUFFIX)


def resolve(name_or_file: str | Path) -> Path:
    """The robot file a robot argument means.

    Args:
        name_or_file: a built-in name (``"athlete"``, ``"panda"``, ...) or a path to a robot file.

    Raises:
        UnknownRobot: a name that no shipped file has; the message lists them.
        RobotFileError: a path that does not exist.
    """
    if is_file_argument(name_or_file):
        path = Path(name_or_file)
        if not path.is_file():
            raise RobotFileError(path, "-", "no such robot file")
        return path
    files = shipped()
    try:
        return files[str(name_or_file)]
    except KeyError:
        raise UnknownRobot(str(name_or_file), files) from None


def near(name: str, choices: Iterable[str], n: int = 6) -> str:
    """Words for the choices nearest to ``name``: ``"near names: a, b"`` (or the first few)."""
    options = list(dict.fromkeys(choices))
    close = difflib.get_close_matches(name, options, n=n, cutoff=0.5)
    if close:
        return "near names: " + ", ".join(close)
    shown = ", ".join(options[:n]) + (", ..." if len(options) > n else "")
    return f"none is near; it has {len(options)}: {shown}"


# --------------------------------------------------------------------------------------------
# reading the file


def read_robot_file(path: str | Path) -> RobotFile:
    """Parse and check a robot file on its own (the model is not built).

    Args:
        path: the TOML file.

    Returns:
        Its content, with paths resolved relative to the file (``erd:`` against
        example-robot-data).

    Raises:
        RobotFileError: for an unreadable file, bad TOML, an unknown key or a value of the wrong
            type or range; names the file and the key.
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RobotFileError(path, "-", f"cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise RobotFileError(path, "-", f"not UTF-8 text: {exc.reason}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(path, "-", f"not valid TOML: {exc}") from exc
    reader = _Reader(path, raw)
    return reader.robot_file()


class _Reader:
    """Typed access to a parsed TOML table, every failure a :class:`RobotFileError`."""

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        self.path = path
        self.raw = raw

    def error(self, key: str, reason: str) -> RobotFileError:
        return RobotFileError(self.path, key, reason)

    def string(self, key: str, *, required: bool = True, default: str = "") -> str:
        value = self.raw.get(key)
        if value is None:
            if required:
                raise self.error(key, "missing (a string is required)")
            return default
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"must be a non-empty string, got {value!r}")
        return value

    def strings(self, key: str) -> tuple[str, ...]:
        value = self.raw.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.error(key, f"must be a list of non-empty strings, got {value!r}")
        if len(set(value)) != len(value):
            raise self.error(key, f"names a frame twice: {value}")
        return tuple(value)

    def number(self, key: str, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(key, f"must be finite, got {value!r}")
        return x

    def numbers(self, key: str, value: object) -> dict[str, float]:
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table of joint name = number, got {value!r}")
        return {str(k): self.number(f"{key}.{k}", v) for k, v in value.items()}

    def file(self, key: str, value: str) -> Path:
        if value.startswith(ERD_PREFIX):
            try:
                return erd.robot_file(value[len(ERD_PREFIX) :])
            except ModelFileError as exc:
                raise self.error(key, exc.reason) from exc
        target = Path(value)
        if not target.is_absolute():
            target = self.path.parent / target
        if not target.is_file():
            raise self.error(key, f"no such file: {target}")
        return target

    def robot_file(self) -> RobotFile:
        unknown = sorted(set(self.raw) - _KEYS)
        if unknown:
            raise self.error(unknown[0], f"unknown key; the keys are {', '.join(sorted(_KEYS))}")
        name = self.string("name")
        if not NAME_PATTERN.match(name):
            raise self.error("name", f"{name!r} must be letters, digits, '_' or '-' only")
        urdf_s = self.raw.get("urdf")
        gen = self.raw.get("generator")
        if (urdf_s is None) == (gen is None):
            raise self.error("urdf", "give exactly one of 'urdf' and 'generator'")
        urdf = self.file("urdf", self.string("urdf")) if urdf_s is not None else None
        generator = None
        if gen is not None:
            generator = self.string("generator")
            if generator not in GENERATORS:
                raise self.error("generator", f"{generator!r} unknown; known: {sorted(GENERATORS)}")
        package_dirs = []
        for d in self.strings("package_dirs"):
            p = Path(d) if Path(d).is_absolute() else self.path.parent / d
            if not p.is_dir():
                raise self.error("package_dirs", f"no such directory: {p}")
            package_dirs.append(p)
        if not package_dirs and str(urdf_s).startswith(ERD_PREFIX):
            package_dirs.extend(erd.package_dirs())  # its meshes, by default
        srdf = self.file("srdf", self.string("srdf")) if "srdf" in self.raw else None
        base = self.string("base")
        if base not in ("fixed", "floating"):
            raise self.error("base", f"must be 'fixed' or 'floating', got {base!r}")
        floating = base == "floating"
        stance = self.strings("stance_frames")
        if floating and not stance:
            raise self.error("stance_frames", "a floating base needs at least one stance frame")
        if not floating and stance:
            raise self.error("stance_frames", "a fixed base has no stance frames; give []")
        stance_height = self.number("stance_height", self.raw.get("stance_height", 0.0))
        if stance_height < 0.0:
            raise self.error("stance_height", f"must be >= 0, got {stance_height}")
        tool = self.string("tool_frame")
        if tool in stance:
            raise self.error("tool_frame", f"{tool!r} is also a stance frame")
        locked = self.numbers("locked_joints", self.raw.get("locked_joints", {}))
        configurations = self._configurations(floating)
        default = self.raw.get("default_configuration")
        if default is not None:
            default = self.string("default_configuration")
        acceleration, velocity, scale = self._limits()
        return RobotFile(
            path=self.path,
            name=name,
            description=self.string("description", required=False),
            urdf=urdf,
            generator=generator,
            package_dirs=tuple(package_dirs),
            srdf=srdf,
            floating=floating,
            tool_frame=tool,
            stance_frames=stance,
            stance_height=stance_height,
            locked_joints=locked,
            default_configuration=default,
            configurations=configurations,
            acceleration=acceleration,
            velocity=velocity,
            velocity_scale=scale,
        )

    def _configurations(self, floating: bool) -> dict[str, dict[str, Value]]:
        tables = self.raw.get("configurations", {})
        if not isinstance(tables, dict):
            raise self.error("configurations", "must be a table of [configurations.NAME] tables")
        out: dict[str, dict[str, Value]] = {}
        for cname, table in tables.items():
            key = f"configurations.{cname}"
            if not isinstance(table, dict):
                raise self.error(key, f"must be a table of joint name = value, got {table!r}")
            values: dict[str, Value] = {}
            for jname, value in table.items():
                if jname == BASE_POSE:
                    values[jname] = self._base_pose(f"{key}.{jname}", value, floating)
                else:
                    values[str(jname)] = self.number(f"{key}.{jname}", value)
            out[str(cname)] = values
        return out

    def _base_pose(self, key: str, value: object, floating: bool) -> list[float]:
        if not floating:
            raise self.error(key, "only a floating base has a base pose")
        if not isinstance(value, list) or len(value) != 7:
            raise self.error(key, f"must be [x, y, z, qx, qy, qz, qw], got {value!r}")
        pose = [self.number(key, v) for v in value]
        norm = math.sqrt(sum(v * v for v in pose[3:]))
        if abs(norm - 1.0) > 1e-3:
            raise self.error(key, f"the quaternion (qx, qy, qz, qw) has norm {norm:.6g}, not 1")
        return pose[:3] + [v / norm for v in pose[3:]]

    def _limits(self) -> tuple[float | dict[str, float] | None, dict[str, float], float]:
        table = self.raw.get("limits", {})
        if not isinstance(table, dict):
            raise self.error("limits", f"must be a table, got {table!r}")
        unknown = sorted(set(table) - _LIMIT_KEYS)
        if unknown:
            raise self.error(
                f"limits.{unknown[0]}",
                f"unknown key; the keys are {', '.join(sorted(_LIMIT_KEYS))}",
            )
        acceleration: float | dict[str, float] | None = None
        if "acceleration" in table:
            raw = table["acceleration"]
            if isinstance(raw, dict):
                acceleration = self.numbers("limits.acceleration", raw)
                values = list(acceleration.values())
            else:
                acceleration = self.number("limits.acceleration", raw)
                values = [acceleration]
            if not all(v > 0.0 for v in values):
                raise self.error("limits.acceleration", f"must be > 0, got {raw!r}")
        velocity = self.numbers("limits.velocity", table.get("velocity", {}))
        if not all(v > 0.0 for v in velocity.values()):
            raise self.error("limits.velocity", f"must be > 0, got {velocity}")
        scale = self.number("limits.velocity_scale", table.get("velocity_scale", 1.0))
        if not 0.0 < scale <= 1.0:
            raise self.error("limits.velocity_scale", f"must be in (0, 1], got {scale}")
        return acceleration, velocity, scale


# --------------------------------------------------------------------------------------------
# building the robot


def load_file(path: str | Path, *, fixed_base: bool = False) -> Robot:
    """Read a robot file and build its robot (:func:`read_robot_file`, :func:`build_robot`)."""
    return build_robot(read_robot_file(path), fixed_base=fixed_base)


def build_robot(spec: RobotFile, *, fixed_base: bool = False) -> Robot:
    """Build the robot a checked robot file describes.

    Args:
        spec: the file's content.
        fixed_base: True bolts a floating base to the world at the default configuration's base
            pose (for analysis and tests; a generator builds its own fixed variant).

    Raises:
        RobotFileError: for a URDF that does not parse, a frame or joint the model lacks (with
            near names), a configuration outside the joint limits, a limit the model does not
            give; names the file and the key.
    """
    if spec.generator is not None:
        return _from_generator(spec, fixed_base)
    if spec.urdf is None:  # pragma: no cover - read_robot_file guarantees one of them
        raise spec.error("urdf", "missing")
    model = _urdf_model(spec, spec.urdf)
    model = _lock(spec, model)
    model.name = spec.name
    limits = _limits(spec, model, spec.floating, None)
    configurations = _configurations(spec, model, limits, _srdf_states(spec))
    robot = _robot(spec, model, limits, configurations, stance_height=spec.stance_height)
    return _bolted(spec, robot) if fixed_base and spec.floating else robot


def _urdf_model(spec: RobotFile, urdf: Path) -> pin.Model:
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise spec.error("urdf", f"{urdf} does not parse as XML: {exc}") from exc
    if root.tag != "robot":
        raise spec.error("urdf", f"{urdf} is not a URDF (root element <{root.tag}>, not <robot>)")
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", repr(-CONTINUOUS_RANGE))
            limit.set("upper", repr(CONTINUOUS_RANGE))
    xml = ET.tostring(root, encoding="unicode")
    try:
        if spec.floating:
            return pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
        return pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as exc:
        raise spec.error("urdf", f"Pinocchio cannot build {urdf}: {exc}") from exc


def _joint_names(model: pin.Model, floating: bool) -> list[str]:
    return [str(n) for n in list(model.names)[2 if floating else 1 :]]


def _lock(spec: RobotFile, model: pin.Model) -> pin.Model:
    if not spec.locked_joints:
        return model
    names = _joint_names(model, spec.floating)
    q = pin.neutral(model)
    ids = []
    for jname, value in spec.locked_joints.items():
        key = f"locked_joints.{jname}"
        if jname not in names:
            raise spec.error(key, f"no joint {jname!r} in the model; {near(jname, names)}")
        j = model.getJointId(jname)
        if model.nqs[j] != 1:
            raise spec.error(key, f"joint {jname!r} has {model.nqs[j]} coordinates, not 1")
        lo, hi = (
            model.lowerPositionLimit[model.idx_qs[j]],
            model.upperPositionLimit[model.idx_qs[j]],
        )
        if not lo - 1e-9 <= value <= hi + 1e-9:
            raise spec.error(key, f"{value:.6g} is outside the joint's limits [{lo:.6g}, {hi:.6g}]")
        q[model.idx_qs[j]] = value
        ids.append(j)
    try:
        return pin.buildReducedModel(model, ids, q)
    except (RuntimeError, ValueError) as exc:
        names_ = ", ".join(spec.locked_joints)
        raise spec.error("locked_joints", f"Pinocchio cannot lock {names_}: {exc}") from exc


def _limits(
    spec: RobotFile, model: pin.Model, floating: bool, default_a: FloatArray | None
) -> JointLimits:
    names = _joint_names(model, floating)
    for j in range(2 if floating else 1, model.njoints):
        if model.nqs[j] != 1 or model.nvs[j] != 1:
            raise spec.error(
                "urdf",
                f"joint {model.names[j]!r} has nq = {model.nqs[j]}, nv = {model.nvs[j]}; only "
                "revolute, continuous and prismatic joints are supported (lock it)",
            )
    n = len(names)
    if n == 0:
        raise spec.error("urdf", "the model has no actuated joint")
    a = np.full(n, DEFAULT_ACCELERATION) if default_a is None else np.array(default_a)
    if isinstance(spec.acceleration, float):
        a[:] = spec.acceleration
    elif isinstance(spec.acceleration, dict):
        _check_joints(spec, "limits.acceleration", spec.acceleration, names)
        missing = [nm for nm in names if nm not in spec.acceleration]
        if missing:
            raise spec.error("limits.acceleration", f"gives no value for joints {missing}")
        a = np.array([spec.acceleration[nm] for nm in names])
    sq = slice(7 if floating else 0, model.nq)
    sv = slice(6 if floating else 0, model.nv)
    lower = np.array(model.lowerPositionLimit[sq], dtype=float)
    upper = np.array(model.upperPositionLimit[sq], dtype=float)
    v = np.array(model.velocityLimit[sv], dtype=float)
    _check_joints(spec, "limits.velocity", spec.velocity, names)
    for k, nm in enumerate(names):
        if nm in spec.velocity:
            v[k] = spec.velocity[nm]
        if not (math.isfinite(lower[k]) and math.isfinite(upper[k]) and lower[k] < upper[k]):
            raise spec.error(
                "urdf", f"joint {nm!r} has position limits [{lower[k]}, {upper[k]}]; lock it"
            )
        if not (math.isfinite(v[k]) and v[k] > 0.0):
            raise spec.error(
                "limits.velocity",
                f"joint {nm!r} has no velocity limit in the URDF (got {v[k]}); give one here",
            )
    return JointLimits(
        names=tuple(names),
        q_min=lower,
        q_max=upper,
        v_max=v * spec.velocity_scale,
        a_max=a,
        effort=np.array(model.effortLimit[sv], dtype=float),
    )


def _check_joints(spec: RobotFile, key: str, table: Mapping[str, object], names: list[str]) -> None:
    for jname in table:
        if jname not in names:
            raise spec.error(
                f"{key}.{jname}", f"no joint {jname!r} in the model; {near(jname, names)}"
            )


def _srdf_states(spec: RobotFile) -> dict[str, dict[str, float]]:
    if spec.srdf is None:
        return {}
    try:
        return erd.srdf_group_states(spec.srdf)
    except ModelFileError as exc:
        raise spec.error("srdf", exc.reason) from exc


def _configurations(
    spec: RobotFile,
    model: pin.Model,
    limits: JointLimits,
    srdf: dict[str, dict[str, float]],
    generated: Mapping[str, FloatArray] | None = None,
) -> dict[str, FloatArray]:
    """The named configurations (generated, then the SRDF's, then the file's), default first."""
    names = list(limits.names)
    out: dict[str, FloatArray] = dict(generated or {})
    for cname, values in srdf.items():  # the SRDF's joints outside the model are locked ones
        if cname not in spec.configurations:
            q_joints = np.array([values.get(nm, 0.0) for nm in names])
            _check_limits(spec, f"srdf: group_state {cname!r}", q_joints, limits, values)
            out[cname] = _placed(spec, model, q_joints, None)
    for cname, table in spec.configurations.items():
        key = f"configurations.{cname}"
        q_joints = np.zeros(len(names))
        pose = None
        for jname, value in table.items():
            if jname == BASE_POSE:
                pose = np.asarray(value, dtype=float)
                continue
            if jname in spec.locked_joints:
                raise spec.error(
                    f"{key}.{jname}", "the joint is locked (locked_joints); leave it out"
                )
            if jname not in names:
                raise spec.error(
                    f"{key}.{jname}", f"no joint {jname!r} in the model; {near(jname, names)}"
                )
            q_joints[names.index(jname)] = float(value)  # type: ignore[arg-type]
        _check_limits(spec, key, q_joints, limits, table)
        out[cname] = _placed(spec, model, q_joints, pose)
    if not out:
        raise spec.error("configurations", "none given (and no SRDF group_state)")
    default = spec.default_configuration
    if default is None:
        default = next(iter(spec.configurations), next(iter(out)))
    if default not in out:
        raise spec.error(
            "default_configuration", f"{default!r} is not a configuration; have {sorted(out)}"
        )
    return {default: out[default], **{k: v for k, v in out.items() if k != default}}


def _check_limits(
    spec: RobotFile,
    key: str,
    q_joints: FloatArray,
    limits: JointLimits,
    given: Mapping[str, object],
) -> None:
    for k, jname in enumerate(limits.names):
        lo, hi, x = limits.q_min[k], limits.q_max[k], q_joints[k]
        if not lo - 1e-9 <= x <= hi + 1e-9:
            raise spec.error(
                f"{key}.{jname}",
                f"{x:.6g} is outside the joint's limits [{lo:.6g}, {hi:.6g}]"
                + ("" if jname in given else " (an unnamed joint is 0: give a value)"),
            )


def _placed(
    spec: RobotFile, model: pin.Model, q_joints: FloatArray, pose: FloatArray | None
) -> FloatArray:
    """A full configuration; a floating base level with its stance frames at their height."""
    if not spec.floating:
        return np.asarray(q_joints, dtype=float)
    q = np.concatenate([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], q_joints])
    if pose is not None:
        q[:7] = pose
        return q
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    heights = []
    for frame in spec.stance_frames:
        fid = model.getFrameId(frame)
        if fid < model.nframes:
            heights.append(float(data.oMf[fid].translation[2]))
    if heights:
        q[2] = spec.stance_height - float(np.mean(heights))
    return q


def _robot(
    spec: RobotFile,
    model: pin.Model,
    limits: JointLimits,
    configurations: dict[str, FloatArray],
    *,
    stance_height: float,
    urdf: Path | None = None,
    floating: bool | None = None,
) -> Robot:
    frames = [f.name for f in model.frames]
    for key, frame in [("tool_frame", spec.tool_frame)] + [
        (f"stance_frames[{k}]", f) for k, f in enumerate(spec.stance_frames)
    ]:
        if frame not in frames:
            raise spec.error(key, f"no frame {frame!r} in the model; {near(frame, frames)}")
    try:
        return Robot(
            name=spec.name,
            model=model,
            floating_base=spec.floating if floating is None else floating,
            tool_frame=spec.tool_frame,
            stance_frames=spec.stance_frames,
            limits=limits,
            configurations=configurations,
            stance_height=stance_height,
            urdf=spec.urdf if urdf is None else urdf,
            source=spec.path,
            description=spec.description,
            package_dirs=spec.package_dirs,
            srdf=spec.srdf,
            disabled_collisions=_disabled_collisions(spec),
        )
    except RobotModelError as exc:
        raise spec.error("-", str(exc)) from exc


def _disabled_collisions(spec: RobotFile) -> tuple[tuple[str, str], ...]:
    if spec.srdf is None:
        return ()
    try:
        return erd.srdf_disabled_collisions(spec.srdf)
    except ModelFileError as exc:
        raise spec.error("srdf", exc.reason) from exc


def _bolted(spec: RobotFile, robot: Robot) -> Robot:
    """The floating robot with its free flyer locked at the default configuration's base pose."""
    q = robot.configurations[robot.default_configuration]
    model = pin.buildReducedModel(robot.model, [1], q)
    model.name = spec.name
    configurations = {k: v[7:] for k, v in robot.configurations.items()}
    return replace(robot, model=model, floating_base=False, configurations=configurations)


def _from_generator(spec: RobotFile, fixed_base: bool) -> Robot:
    module, function = GENERATORS[str(spec.generator)]
    made = getattr(importlib.import_module(module), function)(fixed_base)
    if not isinstance(made, Robot):
        raise spec.error("generator", f"{module}.{function} returned {type(made).__name__}")
    if made.floating_base != spec.floating and not fixed_base:
        raise spec.error(
            "base", f"the generator builds a {'floating' if made.floating_base else 'fixed'} base"
        )
    model = made.model
    file_spec = replace(spec, floating=made.floating_base)
    default_a = None if spec.acceleration is not None else made.limits.a_max
    limits = made.limits
    if spec.acceleration is not None or spec.velocity or spec.velocity_scale != 1.0:
        limits = _limits(file_spec, model, made.floating_base, default_a)
        limits = replace(limits, effort=made.limits.effort)
    configurations = _configurations(file_spec, model, limits, {}, made.configurations)
    return _robot(
        file_spec,
        model,
        limits,
        configurations,
        stance_height=made.stance_height,
        urdf=made.urdf,
        floating=made.floating_base,
    )


# --------------------------------------------------------------------------------------------
# the entry points


def available() -> list[str]:
    """Names that :func:`load` accepts: the shipped robot files, sorted."""
    return list(shipped())


def load(name_or_file: str | Path, *, fixed_base: bool = False) -> Robot:
    """Load a robot by name or from a robot file.

    Args:
        name_or_file: a built-in name (:func:`available`: ``"athlete"``, ``"panda"``, ...;
            each is a robot file shipped in ``robot_models/robots/``) or the path of a robot
            file (a :class:`~pathlib.Path`, or a string ending in ``.toml``; format:
            ``docs/robots.md``).
        fixed_base: True bolts a floating base to the world at its default configuration's
            base pose (ATHLETE: nq = nv = 36 instead of nq = 43, nv = 42). Fixed-base robots
            ignore it.

    Returns:
        A new :class:`Robot` (each call parses the files again).

    Raises:
        UnknownRobot: for a name not in :func:`available`; the message lists them.
        RobotFileError: for anything wrong in the robot file or its URDF / SRDF, naming the
            file and the key.
    """
    return load_file(resolve(name_or_file), fixed_base=fixed_base)
