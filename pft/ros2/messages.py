"""pft's values as ROS 2 messages, and back: the type store, CDR, and one converter per message.

Every message is a class of the ``rosbags`` type store of ROS 2 Jazzy Jalisco
(:data:`TYPESTORE`); :func:`encode` serialises one to CDR (the 4-byte encapsulation header,
little endian, then the body) and :func:`decode` reads CDR back, raising :class:`MessageError`
for bytes that are not a message of the type. Type hashes (``RIHS01_<64 hex>``) come from the
same store (:func:`type_hash`), so the wire (:mod:`pft.ros2.wire`) and recordings agree.

Converters (names in the robot's joint order, :attr:`robot_models.JointLimits.names`):

- :class:`executor.state.RobotState` <-> ``sensor_msgs/msg/JointState`` (+
  ``nav_msgs/msg/Odometry`` for a floating base): :func:`joint_state`, :func:`odometry`,
  :func:`robot_state`;
- :class:`executor.state.Command` <-> ``trajectory_msgs/msg/JointTrajectory`` or
  ``std_msgs/msg/Float64MultiArray`` (positions or velocities): :func:`joint_trajectory`,
  :func:`float64_multi_array`, :func:`command_from_trajectory`, :func:`command_from_array`;
  the gripper as ``std_msgs/msg/Bool`` (:func:`gripper_bool`);
- :class:`executor.state.Status` -> ``diagnostic_msgs/msg/DiagnosticArray``:
  :func:`diagnostic_array`;
- :class:`learner.tube.Tube` (+ its environment) -> ``visualization_msgs/msg/MarkerArray``:
  :func:`tube_markers`.

Units are ROS's (REP 103): metres, radians, seconds; stamps are ``builtin_interfaces/msg/Time``
made from pft's stamps in seconds (:func:`ros_time`, :func:`seconds`). See ``docs/ros2.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final, Literal

import numpy as np
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from executor.state import Command, RobotState, Status
from learner.tube import Tube
from pft.errors import PftError
from robot_models import FloatArray, Robot

ROS_DISTRO: Final = "jazzy"
"""The ROS 2 release whose message definitions and type hashes pft follows."""

TYPESTORE: Final[Typestore] = get_typestore(Stores.ROS2_JAZZY)
"""The ``rosbags`` type store of ROS 2 Jazzy: message classes, CDR, RIHS01 hashes."""

JOINT_STATE: Final = "sensor_msgs/msg/JointState"
ODOMETRY: Final = "nav_msgs/msg/Odometry"
JOINT_TRAJECTORY: Final = "trajectory_msgs/msg/JointTrajectory"
FLOAT64_MULTI_ARRAY: Final = "std_msgs/msg/Float64MultiArray"
BOOL: Final = "std_msgs/msg/Bool"
DIAGNOSTIC_ARRAY: Final = "diagnostic_msgs/msg/DiagnosticArray"
MARKER_ARRAY: Final = "visualization_msgs/msg/MarkerArray"
TF_MESSAGE: Final = "tf2_msgs/msg/TFMessage"
POSE_STAMPED: Final = "geometry_msgs/msg/PoseStamped"

TYPES: Final[tuple[str, ...]] = (
    JOINT_STATE,
    ODOMETRY,
    JOINT_TRAJECTORY,
    FLOAT64_MULTI_ARRAY,
    BOOL,
    DIAGNOSTIC_ARRAY,
    MARKER_ARRAY,
    TF_MESSAGE,
    POSE_STAMPED,
)
"""Every message type pft sends or reads."""

CommandKind = Literal["trajectory", "position", "velocity"]
COMMAND_KINDS: Final[tuple[str, ...]] = ("trajectory", "position", "velocity")
"""How the executor's command goes out (``--ros2-command``): a one-point
``JointTrajectory`` (positions and velocities), or a ``Float64MultiArray`` of positions or of
velocities (for ros2_control's forward command controllers)."""

_T: dict[str, Any] = dict(TYPESTORE.types)
_Time = _T["builtin_interfaces/msg/Time"]
_Duration = _T["builtin_interfaces/msg/Duration"]
_Header = _T["std_msgs/msg/Header"]
_JointState = _T[JOINT_STATE]
_Odometry = _T[ODOMETRY]
_Point = _T["geometry_msgs/msg/Point"]
_Quaternion = _T["geometry_msgs/msg/Quaternion"]
_Vector3 = _T["geometry_msgs/msg/Vector3"]
_Pose = _T["geometry_msgs/msg/Pose"]
_PoseWithCovariance = _T["geometry_msgs/msg/PoseWithCovariance"]
_Twist = _T["geometry_msgs/msg/Twist"]
_TwistWithCovariance = _T["geometry_msgs/msg/TwistWithCovariance"]
_JointTrajectory = _T[JOINT_TRAJECTORY]
_JointTrajectoryPoint = _T["trajectory_msgs/msg/JointTrajectoryPoint"]
_Float64MultiArray = _T[FLOAT64_MULTI_ARRAY]
_MultiArrayLayout = _T["std_msgs/msg/MultiArrayLayout"]
_MultiArrayDimension = _T["std_msgs/msg/MultiArrayDimension"]
_Bool = _T[BOOL]
_DiagnosticArray = _T[DIAGNOSTIC_ARRAY]
_DiagnosticStatus = _T["diagnostic_msgs/msg/DiagnosticStatus"]
_KeyValue = _T["diagnostic_msgs/msg/KeyValue"]
_MarkerArray = _T[MARKER_ARRAY]
_Marker = _T["visualization_msgs/msg/Marker"]
_ColorRGBA = _T["std_msgs/msg/ColorRGBA"]
_CompressedImage = _T["sensor_msgs/msg/CompressedImage"]
_MeshFile = _T["visualization_msgs/msg/MeshFile"]

_EMPTY_F64: Final = np.zeros(0, dtype=np.float64)


class MessageError(PftError):
    """Bytes or a message that cannot be read as what was expected.

    Attributes:
        typename: the ROS 2 type expected, e.g. ``sensor_msgs/msg/JointState``.
        reason: what is wrong.
    """

    def __init__(self, typename: str, reason: str) -> None:
        self.typename = typename
        self.reason = reason
        super().__init__(f"{typename}: {reason}")


# --------------------------------------------------------------------------------------------
# CDR and type hashes


def type_hash(typename: str) -> str:
    """The RIHS01 hash of a type, ``"RIHS01_" + 64 hex digits``, as ROS 2 Jazzy computes it.

    Raises:
        MessageError: for a type the store does not know.
    """
    if typename not in TYPESTORE.fielddefs:
        raise MessageError(typename, "not a type of the ROS 2 Jazzy type store")
    return TYPESTORE.hash_rihs01(typename)


def typename_of(msg: object) -> str:
    """The ROS 2 type name of a message object (``pkg/msg/Name``)."""
    name = getattr(type(msg), "__msgtype__", None)
    if not isinstance(name, str):
        raise MessageError(type(msg).__name__, "not a ROS 2 message of the type store")
    return name


def encode(msg: object) -> bytes:
    """A message as CDR: the encapsulation header ``00 01 00 00`` (CDR, little endian), body.

    Args:
        msg: a message object of :data:`TYPESTORE` (e.g. from :func:`joint_state`).

    Raises:
        MessageError: the object is not a message, or a field does not fit its type.
    """
    typename = typename_of(msg)
    try:
        return bytes(TYPESTORE.serialize_cdr(msg, typename, little_endian=True))
    except (SerdeError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise MessageError(typename, f"cannot be serialised: {exc}") from exc
    except Exception as exc:  # struct.error and friends from generated code
        raise MessageError(typename, f"cannot be serialised: {exc}") from exc


def decode(data: bytes | bytearray | memoryview, typename: str) -> Any:
    """CDR bytes as a message of ``typename``.

    Args:
        data: the bytes, starting with the 4-byte encapsulation header (either endianness).
        typename: the expected type, e.g. :data:`JOINT_STATE`.

    Returns:
        The message object (a dataclass of :data:`TYPESTORE`).

    Raises:
        MessageError: unknown type, no or another encapsulation, truncated bytes, bytes left
            over, or fields that cannot be read (the reason says which).
    """
    if typename not in TYPESTORE.fielddefs:
        raise MessageError(typename, "not a type of the ROS 2 Jazzy type store")
    raw = bytes(data)
    try:
        return TYPESTORE.deserialize_cdr(raw, typename)
    except SerdeError as exc:
        raise MessageError(typename, f"{len(raw)} bytes are not a CDR message: {exc}") from exc
    except Exception as exc:  # generated deserialisers may raise anything on garbage
        raise MessageError(
            typename, f"{len(raw)} bytes are not a CDR message: {type(exc).__name__}: {exc}"
        ) from exc


# --------------------------------------------------------------------------------------------
# stamps and small parts


def ros_time(t: float) -> Any:
    """``builtin_interfaces/msg/Time`` of ``t`` seconds (``t`` >= 0, floored to nanoseconds)."""
    if not math.isfinite(t) or t < 0:
        raise MessageError("builtin_interfaces/msg/Time", f"stamp {t!r} s is not finite and >= 0")
    ns = round(t * 1e9)
    return _Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ros_duration(t: float) -> Any:
    """``builtin_interfaces/msg/Duration`` of ``t`` seconds."""
    ns = round(t * 1e9)
    return _Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: Any) -> float:
    """A ``Time`` or ``Duration`` in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def header(t: float, frame_id: str = "") -> Any:
    """``std_msgs/msg/Header`` with stamp ``t`` [s] and ``frame_id``."""
    return _Header(stamp=ros_time(t), frame_id=frame_id)


def _f64(values: Any) -> FloatArray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float64).reshape(-1))


def _color(r: float, g: float, b: float, a: float) -> Any:
    return _ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _point(p: Sequence[float] | FloatArray) -> Any:
    z = float(p[2]) if len(p) > 2 else 0.0
    return _Point(x=float(p[0]), y=float(p[1]), z=z)


def _quaternion(xyzw: Sequence[float] | FloatArray) -> Any:
    return _Quaternion(x=float(xyzw[0]), y=float(xyzw[1]), z=float(xyzw[2]), w=float(xyzw[3]))


# --------------------------------------------------------------------------------------------
# state


def joint_state(state: RobotState, names: Sequence[str], floating_base: bool) -> Any:
    """The joints of a state as ``sensor_msgs/msg/JointState``.

    Args:
        state: the state (``q``, ``v`` in Pinocchio's layout).
        names: the robot's joint names, in model order, shape (n,).
        floating_base: True when ``q`` starts with the 7 base coordinates and ``v`` with the 6
            base velocities (those go into :func:`odometry`, not here).

    Returns:
        ``JointState`` with ``header.stamp = state.stamp``, ``name = names``, ``position`` [rad]
        and ``velocity`` [rad/s] in that order, ``effort`` empty.

    Raises:
        MessageError: the state's sizes do not match ``names``.
    """
    nq0, nv0 = (7, 6) if floating_base else (0, 0)
    n = len(names)
    if state.q.shape != (nq0 + n,) or state.v.shape != (nv0 + n,):
        raise MessageError(
            JOINT_STATE,
            f"state has q {state.q.shape}, v {state.v.shape}; expected ({nq0 + n},), "
            f"({nv0 + n},) for {n} joints",
        )
    return _JointState(
        header=header(state.stamp),
        name=list(names),
        position=_f64(state.q[nq0:]),
        velocity=_f64(state.v[nv0:]),
        effort=_EMPTY_F64,
    )


def base_frame(robot: Robot) -> str:
    """The odometry's child frame: the floating base's body (the first body on the free flyer).

    ``base_link`` for a fixed-base robot or a model without such a body.
    """
    if not robot.floating_base:
        return "base_link"
    for frame in robot.model.frames:
        if int(frame.parentJoint) == 1 and str(frame.name) != "root_joint":
            return str(frame.name)
    return "base_link"


def odometry(state: RobotState, frame_id: str = "odom", child_frame_id: str = "base_link") -> Any:
    """The floating base of a state as ``nav_msgs/msg/Odometry``.

    Args:
        state: a floating-base state: ``q[:7]`` = base position [m] and quaternion (x, y, z, w)
            in ``frame_id``; ``v[:6]`` = base twist (linear [m/s], angular [rad/s]) in the base
            frame, which is ROS's convention for ``Odometry.twist`` (in ``child_frame_id``).
        frame_id: the fixed frame of the pose.
        child_frame_id: the base frame.

    Returns:
        ``Odometry`` with zero covariances (a simulated, exact measurement).
    """
    if state.q.shape[0] < 7 or state.v.shape[0] < 6:
        raise MessageError(ODOMETRY, "the state has no floating base (q needs 7, v 6 entries)")
    q, v = state.q, state.v
    pose = _Pose(position=_point(q[0:3]), orientation=_quaternion(q[3:7]))
    twist = _Twist(
        linear=_Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2])),
        angular=_Vector3(x=float(v[3]), y=float(v[4]), z=float(v[5])),
    )
    return _Odometry(
        header=header(state.stamp, frame_id),
        child_frame_id=child_frame_id,
        pose=_PoseWithCovariance(pose=pose, covariance=np.zeros(36)),
        twist=_TwistWithCovariance(twist=twist, covariance=np.zeros(36)),
    )


def _index(msg_names: Sequence[str], names: Sequence[str], typename: str) -> list[int]:
    """Where each of ``names`` sits in ``msg_names``; MessageError listing the missing."""
    where = {name: i for i, name in enumerate(msg_names)}
    missing = [name for name in names if name not in where]
    if missing:
        more = f" and {len(missing) - 8} more" if len(missing) > 8 else ""
        shown = ", ".join(missing[:8]) + more
        raise MessageError(
            typename, f"lacks {len(missing)} of the robot's {len(names)} joints: {shown}"
        )
    return [where[name] for name in names]


def _finite(typename: str, field: str, arr: FloatArray) -> None:
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise MessageError(typename, f"{field} holds NaN or infinite numbers at {bad.tolist()}")


def robot_state(
    msg: Any, names: Sequence[str], floating_base: bool, odom: Any | None = None
) -> RobotState:
    """A :class:`RobotState` from a ``JointState`` (and, floating base, an ``Odometry``).

    The message may list the joints in any order and hold joints the robot does not have (a
    ``joint_state_broadcaster`` publishes every joint of the controller manager, grippers
    included); those are ignored. A message without velocities (allowed by ROS) gives zero
    joint velocities.

    Args:
        msg: the ``sensor_msgs/msg/JointState``.
        names: the robot's joint names in model order, shape (n,).
        floating_base: True to read the base from ``odom``.
        odom: the newest ``nav_msgs/msg/Odometry`` (required when ``floating_base``).

    Returns:
        The state, stamped with the joint state's header stamp [s].

    Raises:
        MessageError: a joint of the robot is missing, the arrays' lengths differ from the
            names', a number is not finite, or the floating base has no odometry.
    """
    if typename_of(msg) != JOINT_STATE:
        raise MessageError(JOINT_STATE, f"got a {typename_of(msg)}")
    msg_names = list(msg.name)
    pos = _f64(msg.position)
    vel = _f64(msg.velocity)
    if pos.shape[0] != len(msg_names):
        raise MessageError(JOINT_STATE, f"has {len(msg_names)} names but {pos.shape[0]} positions")
    if vel.shape[0] not in (0, len(msg_names)):
        raise MessageError(JOINT_STATE, f"has {len(msg_names)} names but {vel.shape[0]} velocities")
    idx = _index(msg_names, names, JOINT_STATE)
    q_j = pos[idx]
    v_j = vel[idx] if vel.shape[0] else np.zeros(len(names))
    _finite(JOINT_STATE, "position", q_j)
    _finite(JOINT_STATE, "velocity", v_j)
    stamp = seconds(msg.header.stamp)
    if not floating_base:
        return RobotState(stamp=stamp, q=q_j, v=v_j)
    if odom is None:
        raise MessageError(ODOMETRY, "a floating-base robot needs odometry; none received yet")
    if typename_of(odom) != ODOMETRY:
        raise MessageError(ODOMETRY, f"got a {typename_of(odom)}")
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    base_q = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=np.float64)
    base_v = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], dtype=np.float64)
    _finite(ODOMETRY, "pose", base_q)
    _finite(ODOMETRY, "twist", base_v)
    return RobotState(stamp=stamp, q=np.concatenate([base_q, q_j]), v=np.concatenate([base_v, v_j]))


# --------------------------------------------------------------------------------------------
# command


def joint_trajectory(command: Command, names: Sequence[str], time_from_start: float) -> Any:
    """A command as a one-point ``trajectory_msgs/msg/JointTrajectory``.

    Args:
        command: the executor's command.
        names: the robot's joint names in model order, shape (n,).
        time_from_start: when the point is to be reached after ``header.stamp`` [s] (the
            control period: a joint trajectory controller then interpolates to it).

    Returns:
        ``JointTrajectory`` stamped with the command's stamp (the state it answers), one
        point with ``positions`` = ``q_target`` [rad] and ``velocities`` = ``v_target``
        [rad/s].
    """
    n = len(names)
    if command.q_target.shape != (n,) or command.v_target.shape != (n,):
        raise MessageError(JOINT_TRAJECTORY, f"command does not have {n} joints")
    point = _JointTrajectoryPoint(
        positions=_f64(command.q_target),
        velocities=_f64(command.v_target),
        accelerations=_EMPTY_F64,
        effort=_EMPTY_F64,
        time_from_start=ros_duration(time_from_start),
    )
    return _JointTrajectory(header=header(command.stamp), joint_names=list(names), points=[point])


def float64_multi_array(command: Command, kind: Literal["position", "velocity"]) -> Any:
    """A command's positions [rad] or velocities [rad/s] as ``std_msgs/msg/Float64MultiArray``.

    The array is one dimension labelled ``kind``, in the robot's joint order (a forward
    command controller's ``joints`` parameter must list them in that order). It carries no
    stamp and no gripper.
    """
    data = command.q_target if kind == "position" else command.v_target
    n = int(data.shape[0])
    layout = _MultiArrayLayout(
        dim=[_MultiArrayDimension(label=kind, size=n, stride=n)], data_offset=0
    )
    return _Float64MultiArray(layout=layout, data=_f64(data))


def gripper_bool(closed: bool) -> Any:
    """``std_msgs/msg/Bool``: True to close the gripper."""
    return _Bool(data=bool(closed))


def command_from_trajectory(msg: Any, names: Sequence[str], gripper_closed: bool) -> Command:
    """A :class:`Command` from the first point of a ``JointTrajectory``.

    Joints may come in any order; joints the robot does not have are ignored. A point without
    velocities gives zero velocity targets.

    Args:
        msg: the ``trajectory_msgs/msg/JointTrajectory``.
        names: the robot's joint names in model order, shape (n,).
        gripper_closed: the gripper command (sent separately, :func:`gripper_bool`).

    Raises:
        MessageError: no point, a missing joint, lengths that differ from the names', or
            numbers that are not finite.
    """
    if typename_of(msg) != JOINT_TRAJECTORY:
        raise MessageError(JOINT_TRAJECTORY, f"got a {typename_of(msg)}")
    if not msg.points:
        raise MessageError(JOINT_TRAJECTORY, "has no points")
    point = msg.points[0]
    msg_names = list(msg.joint_names)
    pos, vel = _f64(point.positions), _f64(point.velocities)
    if pos.shape[0] != len(msg_names) or vel.shape[0] not in (0, len(msg_names)):
        raise MessageError(
            JOINT_TRAJECTORY,
            f"has {len(msg_names)} joint names but {pos.shape[0]} positions and "
            f"{vel.shape[0]} velocities in its first point",
        )
    idx = _index(msg_names, names, JOINT_TRAJECTORY)
    q = pos[idx]
    v = vel[idx] if vel.shape[0] else np.zeros(len(names))
    _finite(JOINT_TRAJECTORY, "positions", q)
    _finite(JOINT_TRAJECTORY, "velocities", v)
    return Command(
        stamp=seconds(msg.header.stamp), q_target=q, v_target=v, gripper_closed=gripper_closed
    )


def command_from_array(
    msg: Any,
    kind: Literal["position", "velocity"],
    q_now: FloatArray,
    dt: float,
    stamp: float,
    gripper_closed: bool,
) -> Command:
    """A :class:`Command` from a ``Float64MultiArray`` of positions or velocities.

    A position array holds still at its positions (zero velocity targets); a velocity array
    moves from the measured joints ``q_now`` for one period: ``q_target = q_now + v dt``.

    Args:
        msg: the ``std_msgs/msg/Float64MultiArray`` (one value per joint, model order).
        kind: ``"position"`` [rad] or ``"velocity"`` [rad/s].
        q_now: the measured joint positions, shape (n,) [rad].
        dt: the control period [s].
        stamp: the stamp to give the command [s] (the array has none).
        gripper_closed: the gripper command.

    Raises:
        MessageError: not n values, or values that are not finite.
    """
    if typename_of(msg) != FLOAT64_MULTI_ARRAY:
        raise MessageError(FLOAT64_MULTI_ARRAY, f"got a {typename_of(msg)}")
    data = _f64(msg.data)[int(msg.layout.data_offset) :]
    n = int(q_now.shape[0])
    if data.shape[0] != n:
        raise MessageError(
            FLOAT64_MULTI_ARRAY, f"holds {data.shape[0]} values, the robot has {n} joints"
        )
    _finite(FLOAT64_MULTI_ARRAY, "data", data)
    if kind == "position":
        q, v = data, np.zeros(n)
    else:
        q, v = np.asarray(q_now, dtype=np.float64) + data * dt, data
    return Command(stamp=stamp, q_target=q, v_target=v, gripper_closed=gripper_closed)


# --------------------------------------------------------------------------------------------
# status

_DIAG_OK, _DIAG_WARN, _DIAG_ERROR = 0, 1, 2  # diagnostic_msgs/msg/DiagnosticStatus levels
_LEVELS: Final[Mapping[str, int]] = {
    "idle": _DIAG_OK,
    "approach": _DIAG_OK,
    "tracking": _DIAG_OK,
    "done": _DIAG_OK,
    "recovering": _DIAG_WARN,
    "decelerating": _DIAG_WARN,
    "unreachable": _DIAG_ERROR,
}


def diagnostic_array(status: Status, robot: str, extra: Mapping[str, Any] | None = None) -> Any:
    """The executor's status as ``diagnostic_msgs/msg/DiagnosticArray`` with one status.

    Args:
        status: the status of the tick.
        robot: the robot's name (``hardware_id``; the status is named ``pft executor: ROBOT``).
        extra: further facts, one key-value each (e.g. ``state_age_ms``).

    Returns:
        One ``DiagnosticStatus``: level OK while idle, approaching, tracking or done, WARN while
        recovering or decelerating, ERROR when unreachable; ``message`` the mode (and the last
        error); ``values`` every field of :class:`Status` as text (``mahalanobis`` ``nan``
        before the first tick).
    """
    fields = status.to_dict()
    values = [_KeyValue(key=k, value=_text(v)) for k, v in fields.items()]
    for k, v in (extra or {}).items():
        values.append(_KeyValue(key=str(k), value=_text(v)))
    message = status.mode if not status.last_error else f"{status.mode}: {status.last_error}"
    diag = _DiagnosticStatus(
        level=_LEVELS.get(status.mode, _DIAG_WARN),
        name=f"pft executor: {robot}",
        message=message,
        hardware_id=robot,
        values=values,
    )
    return _DiagnosticArray(header=header(max(status.stamp, 0.0)), status=[diag])


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def status_fields(msg: Any) -> dict[str, str]:
    """The key-values of the first status of a ``DiagnosticArray`` (for tests and readers)."""
    if typename_of(msg) != DIAGNOSTIC_ARRAY:
        raise MessageError(DIAGNOSTIC_ARRAY, f"got a {typename_of(msg)}")
    if not msg.status:
        raise MessageError(DIAGNOSTIC_ARRAY, "holds no status")
    return {kv.key: kv.value for kv in msg.status[0].values}


# --------------------------------------------------------------------------------------------
# tube markers

MARKER_NS_MEAN: Final = "pft/tube/mean"
MARKER_NS_ELLIPSOIDS: Final = "pft/tube/ellipsoids"
MARKER_NS_OBJECTS: Final = "pft/environment"

DEFAULT_OBJECT_SIZE: Final = 0.05
"""Diameter of the sphere drawn at an environment point without a given size [m]."""


def ellipsoid_pose(covariance: FloatArray, scale: float) -> tuple[FloatArray, FloatArray]:
    """Orientation and diameters of the ellipsoid ``x^T Sigma^-1 x <= scale^2``.

    Args:
        covariance: a symmetric positive definite matrix, shape (3, 3) [m^2] (a 2-D one,
            shape (2, 2), is taken as flat in z).
        scale: the radius in standard deviations (``sqrt(chi2_3(alpha))`` for the tube).

    Returns:
        ``(quaternion (x, y, z, w) shape (4,), diameters shape (3,) [m])``: a ``SPHERE``
        marker rotated by the quaternion and scaled by the diameters along its own axes is
        the ellipsoid (the axes are the eigenvectors, the half-axes ``scale sqrt(lambda)``).
    """
    cov = np.asarray(covariance, dtype=np.float64)
    if cov.shape == (2, 2):
        full = np.zeros((3, 3))
        full[:2, :2] = cov
        cov = full
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    lam = np.clip(lam, 0.0, None)
    if np.linalg.det(vec) < 0:  # a rotation, not a reflection
        vec[:, 0] = -vec[:, 0]
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(vec).as_quat()  # x, y, z, w
    return np.asarray(quat, dtype=np.float64), 2.0 * scale * np.sqrt(lam)


def tube_markers(
    tube: Tube,
    *,
    every: int = 5,
    scale: float | None = None,
    stamp: float = 0.0,
    object_sizes: Mapping[str, Sequence[float]] | None = None,
) -> Any:
    """A tube (and its environment's objects) as ``visualization_msgs/msg/MarkerArray``.

    Markers, all in the tube's frame (``tube.frame``, e.g. ``world``) and never expiring:

    - ``pft/tube/mean`` id 0: the mean as a ``LINE_STRIP`` (width 5 mm), one point per step;
    - ``pft/tube/ellipsoids`` ids 0, 1, ...: the ellipsoid ``x^T Sigma_k^-1 x <= scale^2`` as
      a ``SPHERE`` at ``mean[k]`` rotated and scaled by the eigen-decomposition of
      ``Sigma_k``, at steps ``0, every, 2 every, ...`` and the last step; red where the
      effector holds an object (``contact`` 1), blue elsewhere;
    - ``pft/environment`` ids 0, 1, ... in sorted name order: each object of the environment,
      a ``CUBE`` of the given size where ``object_sizes`` names it, else a ``SPHERE`` of
      :data:`DEFAULT_OBJECT_SIZE`; its ``text`` field holds the name.

    The first marker of the array is a ``DELETEALL``, so a latched array replaces an earlier
    tube's markers in RViz.

    Args:
        tube: the tube (2-D tubes are drawn at z = 0).
        every: the step between ellipsoids, >= 1.
        scale: the ellipsoid radius in standard deviations; default ``sqrt(chi2_3(0.95))``
            (the executor's default tube level).
        stamp: the header stamp [s].
        object_sizes: name -> box size (x, y, z) [m].
    """
    if every < 1:
        raise MessageError(MARKER_ARRAY, f"every = {every} must be >= 1")
    if scale is None:
        from scipy.stats import chi2

        scale = math.sqrt(float(chi2.ppf(0.95, 3)))
    hdr = header(stamp, tube.frame)
    zero = _Duration(sec=0, nanosec=0)
    identity = _quaternion((0.0, 0.0, 0.0, 1.0))

    def marker(ns: str, ident: int, kind: int, **kw: Any) -> Any:
        fields: dict[str, Any] = {
            "header": hdr,
            "ns": ns,
            "id": ident,
            "type": kind,
            "action": _Marker.ADD,
            "pose": _Pose(position=_point((0.0, 0.0, 0.0)), orientation=identity),
            "scale": _Vector3(x=1.0, y=1.0, z=1.0),
            "color": _color(1, 1, 1, 1),
            "lifetime": zero,
            "frame_locked": False,
            "points": [],
            "colors": [],
            "texture_resource": "",
            "texture": _CompressedImage(
                header=header(0.0), format="", data=np.zeros(0, dtype=np.uint8)
            ),
            "uv_coordinates": [],
            "text": "",
            "mesh_resource": "",
            "mesh_file": _MeshFile(filename="", data=np.zeros(0, dtype=np.uint8)),
            "mesh_use_embedded_materials": False,
        }
        fields.update(kw)
        return _Marker(**fields)

    markers = [marker("", 0, _Marker.CUBE, action=_Marker.DELETEALL)]
    markers.append(
        marker(
            MARKER_NS_MEAN,
            0,
            _Marker.LINE_STRIP,
            scale=_Vector3(x=0.005, y=0.0, z=0.0),
            color=_color(0.1, 0.1, 0.1, 1.0),
            points=[_point(p) for p in tube.mean],
        )
    )
    n = tube.n_steps
    steps = list(range(0, n, every))
    if steps[-1] != n - 1:
        steps.append(n - 1)
    for ident, k in enumerate(steps):
        quat, diam = ellipsoid_pose(tube.covariance[k], scale)
        held = bool(tube.contact[k])
        markers.append(
            marker(
                MARKER_NS_ELLIPSOIDS,
                ident,
                _Marker.SPHERE,
                pose=_Pose(position=_point(tube.mean[k]), orientation=_quaternion(quat)),
                scale=_Vector3(x=float(diam[0]), y=float(diam[1]), z=float(diam[2])),
                color=_color(0.9, 0.2, 0.1, 0.25) if held else _color(0.1, 0.4, 0.9, 0.25),
            )
        )
    sizes = object_sizes or {}
    for ident, name in enumerate(sorted(tube.environment.positions)):
        pos = tube.environment.positions[name]
        if name in sizes:
            sx, sy, sz = (float(x) for x in sizes[name])
            kind, size = _Marker.CUBE, _Vector3(x=sx, y=sy, z=sz)
        else:
            d = DEFAULT_OBJECT_SIZE
            kind, size = _Marker.SPHERE, _Vector3(x=d, y=d, z=d)
        markers.append(
            marker(
                MARKER_NS_OBJECTS,
                ident,
                kind,
                pose=_Pose(position=_point(pos), orientation=identity),
                scale=size,
                color=_color(0.2, 0.7, 0.2, 0.8),
                text=name,
            )
        )
    return _MarkerArray(markers=markers)
