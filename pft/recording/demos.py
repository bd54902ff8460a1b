"""Demonstrations from poses and a gripper: what ``pft record-demo`` and ``pft import-bag`` share.

A take is made of samples as they arrive (live from the bus, or from a bag in log-time order)
on the sources a :class:`DemoSpec` names:

- the tool (``--tool FRAME``): a tf frame, found in ``tf2_msgs/msg/TFMessage`` messages (on
  ``/tf`` and ``/tf_static`` unless ``--tf`` names other topics; chains of transforms are
  composed up to their root frame); or, with ``--robot``, a frame of the robot model, placed
  by forward kinematics from the robot's joint states (``/joint_states`` and ``/odom``, or
  ``pft/<robot>/state``); or, when FRAME starts with ``/``, a ``geometry_msgs/msg/PoseStamped``
  topic;
- each object (``--object NAME=SOURCE``): SOURCE a ``PoseStamped`` or ``TFMessage`` topic
  (``/box_pose``; in a ``TFMessage`` the frame NAME), a tf frame (``box_link``, looked up
  like the tool's), or ``pft``: the point NAME of the environments on ``pft/<robot>/environment``
  (``/pft/environment`` in a recording);
- the contact (``--contact SOURCE``): a ``std_msgs/msg/Bool`` topic (true: holding), a
  gripper's ``sensor_msgs/msg/JointState`` (holding while ``--gripper-joint``'s position is
  below ``--closed-below``), or ``pft``: the gripper of the commands on ``pft/<robot>/command``
  (``/pft/gripper`` in a recording). Without ``--contact`` the take never holds anything.

Every point is taken in its source's reference frame (a tf tree's root, a pose's
``header.frame_id``); all must be the same frame, or the take is refused.

:meth:`TakeBuilder.demonstration` resamples the take at ``rate`` Hz from the first instant
every source has a value to the last sample, each source held at its newest value (zero-order
hold), and gives a :class:`learner.demonstration.Demonstration` whose CSV
(:func:`learner.io.demo_files.write_demonstration`) is the format of ``docs/formats.md``.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from pft.errors import PftError

PFT: Final = "pft"
"""The SOURCE that names pft's own keys (or their topics in a recording)."""

DEFAULT_TF: Final = ("/tf", "/tf_static")
"""The tf topics looked in for frames, unless ``--tf`` names others."""

DEFAULT_RATE: Final = 20.0
"""Rows per second of a demonstration CSV [Hz]."""

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


class TakeError(PftError):
    """A take cannot become a demonstration: a source never seen, frames that disagree.

    Attributes:
        source: the topic, frame or key at fault.
        reason: what is wrong.
    """

    def __init__(self, source: str, reason: str) -> None:
        self.source = source
        self.reason = reason
        super().__init__(f"{source}: {reason}")


@dataclass(frozen=True)
class PointSource:
    """Where one point comes from.

    Attributes:
        name: the point's name in the CSV (``effector`` for the tool).
        topic: a ``PoseStamped`` or ``TFMessage`` topic, or None.
        frame: the tf frame (or robot frame) to look up, or None for a ``PoseStamped`` topic.
        pft: the point comes from pft's environments.
        robot: the tool is placed by the robot's forward kinematics.
    """

    name: str
    topic: str | None = None
    frame: str | None = None
    pft: bool = False
    robot: bool = False

    @property
    def label(self) -> str:
        """How the source is named in messages."""
        if self.pft:
            return f"pft environment point {self.name!r}"
        if self.robot:
            return f"robot frame {self.frame!r}"
        if self.topic and self.frame:
            return f"{self.topic} frame {self.frame!r}"
        return self.topic or f"tf frame {self.frame!r}"


@dataclass(frozen=True)
class ContactSource:
    """Where the contact comes from.

    Attributes:
        topic: a ``Bool`` or ``JointState`` topic, or None.
        pft: the gripper of pft's commands.
        joint: with a ``JointState``: the gripper joint (None: its first joint).
        closed_below: with a ``JointState``: holding while the joint is below this [m or rad].
    """

    topic: str | None = None
    pft: bool = False
    joint: str | None = None
    closed_below: float | None = None


@dataclass(frozen=True)
class DemoSpec:
    """What a take is made of (see the module docstring).

    Attributes:
        tool: the tool's source (name ``effector``).
        objects: the objects' sources.
        contact: the contact's source, or None (never holding).
        tf_topics: the tf topics frames are looked up in.
        rate: rows per second of the demonstration [Hz].
        orientation: write each point's orientation (quaternion) too.
    """

    tool: PointSource
    objects: tuple[PointSource, ...] = ()
    contact: ContactSource | None = None
    tf_topics: tuple[str, ...] = DEFAULT_TF
    rate: float = DEFAULT_RATE
    orientation: bool = False

    def topics(self) -> dict[str, str]:
        """Every ROS 2 topic the spec reads -> what it is for (for messages)."""
        out: dict[str, str] = {}
        for p in (self.tool, *self.objects):
            if p.topic is not None:
                out[p.topic] = p.name
        if self.contact is not None and self.contact.topic is not None:
            out[self.contact.topic] = "contact"
        return out

    @property
    def uses_tf(self) -> bool:
        """Whether a point is a tf frame looked up in :attr:`tf_topics`."""
        return any(
            p.topic is None and p.frame is not None and not p.robot and not p.pft
            for p in (self.tool, *self.objects)
        )


def parse_spec(
    tool: str,
    objects: list[str],
    contact: str | None,
    *,
    robot: Any = None,
    tf_topics: list[str] | None = None,
    gripper_joint: str | None = None,
    closed_below: float | None = None,
    rate: float = DEFAULT_RATE,
    orientation: bool = False,
) -> DemoSpec:
    """The :class:`DemoSpec` of the command-line flags.

    Args:
        tool: ``--tool``: a frame, or a ``PoseStamped`` topic (starting with ``/``).
        objects: ``--object NAME=SOURCE`` values.
        contact: ``--contact``: a topic, ``pft``, or None.
        robot: the loaded robot model (``--robot``), or None; with it a ``--tool`` frame of
            the model is placed by forward kinematics.
        tf_topics: ``--tf`` topics (default :data:`DEFAULT_TF`).
        gripper_joint: ``--gripper-joint``.
        closed_below: ``--closed-below``.
        rate: ``--rate`` [Hz].
        orientation: ``--orientation``.

    Raises:
        TakeError: a malformed value (the message names the flag).
    """
    if not (rate > 0 and np.isfinite(rate)):
        raise TakeError("--rate", f"must be a positive number of rows per second, got {rate}")
    if tool.startswith("/"):
        tool_src = PointSource("effector", topic=tool)
    elif robot is not None and robot.model.existFrame(tool):
        tool_src = PointSource("effector", frame=tool, robot=True)
    elif tool and _NAME.fullmatch(tool.replace("/", "_")):
        tool_src = PointSource("effector", frame=tool)
    else:
        raise TakeError("--tool", f"{tool!r} is neither a frame nor a topic")
    points = []
    seen = {"effector"}
    for value in objects:
        name, sep, source = value.partition("=")
        if not sep or not _NAME.fullmatch(name) or not source:
            raise TakeError("--object", f"{value!r}: expected NAME=SOURCE, NAME a point name")
        if name in seen:
            raise TakeError("--object", f"{name!r} is named twice (or is the effector)")
        seen.add(name)
        if source == PFT:
            points.append(PointSource(name, pft=True))
        elif source.startswith("/"):
            points.append(PointSource(name, topic=source))
        else:
            points.append(PointSource(name, frame=source))
    contact_src = None
    if contact == PFT:
        contact_src = ContactSource(pft=True)
    elif contact is not None:
        if not contact.startswith("/"):
            raise TakeError("--contact", f"{contact!r}: expected a topic (/name) or 'pft'")
        contact_src = ContactSource(contact, joint=gripper_joint, closed_below=closed_below)
    return DemoSpec(
        tool_src,
        tuple(points),
        contact_src,
        tuple(tf_topics) if tf_topics else DEFAULT_TF,
        float(rate),
        orientation,
    )


@dataclass
class _Series:
    """One point's samples: times [s], positions (3,), quaternions (w, x, y, z)."""

    t: list[float] = field(default_factory=list)
    p: list[np.ndarray] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    frame: str | None = None

    def add(self, t: float, p: np.ndarray, q: np.ndarray, frame: str, label: str) -> None:
        if self.frame is None:
            self.frame = frame
        if self.t and t < self.t[-1]:
            t = self.t[-1]  # out-of-order arrivals are held at the newest time
        self.t.append(t)
        self.p.append(p)
        self.q.append(q)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q`` (w, x, y, z)."""
    qv = np.concatenate([[0.0], v])
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    return _quat_mul(_quat_mul(q, qv), conj)[1:]


class TakeBuilder:
    """Collects one take's samples and makes its demonstration.

    Args:
        spec: what the take is made of.
        robot: the loaded robot model when the tool is a robot frame, else None.
    """

    def __init__(self, spec: DemoSpec, robot: Any = None) -> None:
        self.spec = spec
        self.robot = robot
        self._kin: Any = None
        if spec.tool.robot:
            from robot_models.kinematics import Kinematics

            self._kin = Kinematics(robot)
        self._series: dict[str, _Series] = {p.name: _Series() for p in (spec.tool, *spec.objects)}
        self._contact_t: list[float] = []
        self._contact: list[int] = []
        self._tf: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        self.frames_seen: set[str] = set()
        self.first: float | None = None
        self.last: float | None = None

    def _seen(self, t: float) -> None:
        self.first = t if self.first is None else min(self.first, t)
        self.last = t if self.last is None else max(self.last, t)

    @property
    def duration(self) -> float:
        """From the first sample to the newest [s]."""
        return 0.0 if self.first is None or self.last is None else self.last - self.first

    @property
    def samples(self) -> int:
        """Tool samples so far."""
        return len(self._series["effector"].t)

    # ---------------------------------------------------------------- inputs

    def tf(self, t: float, msg: Any) -> None:
        """A ``tf2_msgs/msg/TFMessage``: update the tree, sample every frame it now places."""
        for tr in msg.transforms:
            x = tr.transform.translation
            r = tr.transform.rotation
            child = str(tr.child_frame_id).lstrip("/")
            parent = str(tr.header.frame_id).lstrip("/")
            self._tf[child] = (
                parent,
                np.array([x.x, x.y, x.z], dtype=float),
                np.array([r.w, r.x, r.y, r.z], dtype=float),
            )
            self.frames_seen.update((child, parent))
        for p in (self.spec.tool, *self.spec.objects):
            if p.frame is not None and not p.robot and p.topic is None:
                self._reexpress(self._series[p.name])
                placed = self._place(p.frame)
                if placed is not None:
                    root, pos, quat = placed
                    self._series[p.name].add(t, pos, quat, root, p.label)
                    self._seen(t)

    def _reexpress(self, series: _Series) -> None:
        """Samples placed in a frame that has since got a parent, moved to the tree's new root.

        A latched transform above the old root (``/tf_static``'s ``world -> base`` reaching a
        late subscriber after the first ``base -> tool0``) is composed into the earlier samples,
        so a take never mixes roots.
        """
        if series.frame is None or series.frame not in self._tf:
            return
        placed = self._place(series.frame)
        if placed is None:
            return
        root, pos, quat = placed
        series.p = [_rotate(quat, p) + pos for p in series.p]
        series.q = [_quat_mul(quat, q) for q in series.q]
        series.frame = root

    def _place(self, frame: str) -> tuple[str, np.ndarray, np.ndarray] | None:
        """The pose of ``frame`` in its tree's root, composed up the chain, or None."""
        if frame not in self._tf:
            return None
        pos = np.zeros(3)
        quat = np.array([1.0, 0.0, 0.0, 0.0])
        node = frame
        for _ in range(64):  # deeper than any robot's tree; a loop stops here
            link = self._tf.get(node)
            if link is None:
                return node, pos, quat
            parent, p, q = link
            pos = _rotate(q, pos) + p
            quat = _quat_mul(q, quat)
            node = parent
        return None

    def tf_on(self, topic: str, t: float, msg: Any, name: str) -> None:
        """A ``TFMessage`` on an object's own topic: the frame ``name``'s pose."""
        for tr in msg.transforms:
            child = str(tr.child_frame_id).lstrip("/")
            self.frames_seen.add(child)
            if child == name:
                x, r = tr.transform.translation, tr.transform.rotation
                self._series[name].add(
                    t,
                    np.array([x.x, x.y, x.z], dtype=float),
                    np.array([r.w, r.x, r.y, r.z], dtype=float),
                    str(tr.header.frame_id).lstrip("/"),
                    topic,
                )
                self._seen(t)

    def pose(self, name: str, t: float, msg: Any) -> None:
        """A ``geometry_msgs/msg/PoseStamped`` of point ``name``."""
        x, r = msg.pose.position, msg.pose.orientation
        self._series[name].add(
            t,
            np.array([x.x, x.y, x.z], dtype=float),
            np.array([r.w, r.x, r.y, r.z], dtype=float),
            str(msg.header.frame_id).lstrip("/"),
            name,
        )
        self._seen(t)

    def robot_state(self, t: float, state: Any) -> None:
        """A robot state: the tool frame placed by forward kinematics (world frame)."""
        if self._kin is None:
            return
        frame = self.spec.tool.frame
        assert frame is not None
        self._kin.update(np.asarray(state.q))
        pos = np.asarray(self._kin.position(frame), dtype=float)
        rot = np.asarray(self._kin.rotation(frame), dtype=float)
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(rot).as_quat()
        self._series["effector"].add(t, pos, np.array([w, x, y, z]), "world", frame)
        self._seen(t)

    def environment(self, t: float, env: Any) -> None:
        """An environment (:class:`learner.demonstration.Environment`): the pft points."""
        for p in self.spec.objects:
            if p.pft and p.name in env.positions:
                pos = np.zeros(3)
                given = np.asarray(env.positions[p.name], dtype=float)
                pos[: given.shape[0]] = given
                self._series[p.name].add(t, pos, np.array([1.0, 0, 0, 0]), "world", p.label)
                self._seen(t)

    def contact(self, t: float, holding: bool) -> None:
        """The gripper holds (True) or not at ``t`` [s]."""
        if self._contact_t and t < self._contact_t[-1]:
            t = self._contact_t[-1]
        self._contact_t.append(t)
        self._contact.append(int(bool(holding)))

    def gripper_state(self, t: float, msg: Any, source: str) -> None:
        """A gripper ``sensor_msgs/msg/JointState``: holding while below ``closed_below``.

        Raises:
            TakeError: no ``closed_below``, or the joint is not in the message.
        """
        c = self.spec.contact
        assert c is not None
        if c.closed_below is None:
            raise TakeError(source, "a JointState gripper needs --closed-below VALUE")
        names = list(msg.name)
        joint = c.joint or (names[0] if names else None)
        if joint is None or joint not in names:
            raise TakeError(source, f"gripper joint {joint!r} not in the message ({names})")
        position = float(np.asarray(msg.position)[names.index(joint)])
        self.contact(t, position < c.closed_below)

    # ---------------------------------------------------------------- output

    def demonstration(self, name: str, label: str, where: str) -> Any:
        """The take as a demonstration, resampled at the spec's rate.

        Args:
            name: the demonstration's name (its file stem).
            label: the motion label (the set's folder name).
            where: names the input in messages (the bag, or "the bus").

        Raises:
            TakeError: a source never had a value, the points' frames differ, or the take is
                shorter than two rows.
        """
        from learner.demonstration import Demonstration

        spec = self.spec
        for p in (spec.tool, *spec.objects):
            if not self._series[p.name].t:
                seen = ", ".join(sorted(self.frames_seen)[:12]) or "none"
                extra = f" (frames seen: {seen})" if p.frame is not None and not p.robot else ""
                raise TakeError(p.label, f"never seen in {where}{extra}")
        frames = {p.name: self._series[p.name].frame for p in (spec.tool, *spec.objects)}
        if len(set(frames.values())) > 1:
            listed = ", ".join(f"{k} in {v!r}" for k, v in frames.items())
            raise TakeError(spec.tool.label, f"the points are in different frames: {listed}")
        start = max(self._series[p].t[0] for p in self._series)
        end = self._series["effector"].t[-1]
        n = int(np.floor((end - start) * spec.rate + 1e-9)) + 1
        if n < 2 or end <= start:
            raise TakeError(
                spec.tool.label,
                f"the take in {where} is too short: {max(0.0, end - start):.3f} s with every "
                "source seen; a demonstration needs two rows",
            )
        t = start + np.arange(n) / spec.rate
        positions = {}
        orientations = {}
        for key, s in self._series.items():
            idx = [max(0, bisect.bisect_right(s.t, ti) - 1) for ti in t]
            positions[key] = np.array([s.p[i] for i in idx], dtype=float)
            if spec.orientation:
                orientations[key] = np.array([s.q[i] for i in idx], dtype=float)
        contact = np.zeros(n, dtype=np.int8)
        if self._contact_t:
            for k, ti in enumerate(t):
                i = bisect.bisect_right(self._contact_t, ti) - 1
                contact[k] = self._contact[i] if i >= 0 else 0
        return Demonstration(
            name=name,
            label=label,
            t=np.arange(n) / spec.rate,  # t - t[0], exactly
            positions=positions,
            contact=contact,
            orientations=orientations,
        )


POSE_TYPES: Final = ("geometry_msgs/msg/PoseStamped", "tf2_msgs/msg/TFMessage")
"""The types a point's topic may hold."""
CONTACT_TYPES: Final = ("std_msgs/msg/Bool", "sensor_msgs/msg/JointState")
"""The types a contact topic may hold."""


def take_from_bag(bag: Any, spec: DemoSpec, robot: Any, label: str, name: str) -> Any:
    """The demonstration of one bag (its whole length is one take).

    Times are the messages' log times (when they were recorded), the one clock every topic
    of a bag shares.

    Args:
        bag: the bag (:func:`pft.recording.reader.open_bag`).
        spec: what the take is made of.
        robot: the loaded robot model (tool placed by kinematics, ``pft`` sources), or None.
        label: the motion label.
        name: the demonstration's name.

    Raises:
        RecordingError: a named topic is missing or holds another type, a message does not
            decode, or the take cannot be made (a source never seen, ...), naming the bag.
    """
    from learner.errors import LearnerError
    from learner.io.environment_request import request_from_json
    from pft.recording import topics as rec_topics
    from pft.recording.errors import RecordingError
    from pft.ros2 import messages

    routes: dict[str, list[tuple[str, str | None]]] = {}

    def route(topic: str, kind: str, arg: str | None = None) -> None:
        routes.setdefault(topic, []).append((kind, arg))

    for p in (spec.tool, *spec.objects):
        if p.topic is not None:
            msgtype = bag.require(p.topic, *POSE_TYPES)
            if msgtype == messages.POSE_STAMPED:
                route(p.topic, "pose", p.name)
            else:
                route(p.topic, "tf_on", p.name)
        elif p.pft:
            bag.require(rec_topics.ENVIRONMENT, rec_topics.STRING)
            route(rec_topics.ENVIRONMENT, "environment")
    if spec.tool.robot:
        bag.require(rec_topics.JOINT_STATES, messages.JOINT_STATE)
        route(rec_topics.JOINT_STATES, "joint_states")
        if robot.floating_base:
            bag.require(rec_topics.ODOM, messages.ODOMETRY)
            route(rec_topics.ODOM, "odom")
    if spec.uses_tf:
        present = [t for t in spec.tf_topics if t in bag.topics]
        if not present:
            bag.require(spec.tf_topics[0], messages.TF_MESSAGE)  # raises, listing the topics
        for t in present:
            bag.require(t, messages.TF_MESSAGE)
            route(t, "tf")
    if spec.contact is not None:
        if spec.contact.pft:
            bag.require(rec_topics.GRIPPER, messages.BOOL)
            route(rec_topics.GRIPPER, "bool")
        else:
            assert spec.contact.topic is not None
            msgtype = bag.require(spec.contact.topic, *CONTACT_TYPES)
            route(spec.contact.topic, "bool" if msgtype == messages.BOOL else "gripper")
    builder = TakeBuilder(spec, robot)
    names = [] if robot is None else list(robot.limits.names)
    odom = None
    try:
        for m in bag.on(routes):
            t = m.log_time_ns / 1e9
            msg = bag.decode(m)
            for kind, arg in routes[m.topic]:
                if kind == "pose":
                    builder.pose(str(arg), t, msg)
                elif kind == "tf_on":
                    builder.tf_on(m.topic, t, msg, str(arg))
                elif kind == "tf":
                    builder.tf(t, msg)
                elif kind == "environment":
                    try:
                        env = request_from_json(msg.data.encode(), m.topic).environment
                    except LearnerError as exc:
                        raise RecordingError(bag.path, str(exc), m.topic) from exc
                    builder.environment(t, env)
                elif kind == "odom":
                    odom = msg
                elif kind == "joint_states":
                    if robot.floating_base and odom is None:
                        continue  # the base is placed from the first odometry on
                    try:
                        state = messages.robot_state(msg, names, robot.floating_base, odom)
                    except messages.MessageError as exc:
                        raise RecordingError(bag.path, str(exc), m.topic) from exc
                    builder.robot_state(t, state)
                elif kind == "bool":
                    builder.contact(t, bool(msg.data))
                else:
                    builder.gripper_state(t, msg, m.topic)
        return builder.demonstration(name, label, str(bag.path))
    except TakeError as exc:
        raise RecordingError(bag.path, exc.reason, exc.source) from exc


def add_demo_arguments(parser: Any) -> None:
    """The flags ``pft record-demo`` and ``pft import-bag`` share (see the module docstring)."""
    parser.add_argument(
        "-o",
        "--out",
        type=Path,
        required=True,
        metavar="DEMOS/LABEL/",
        help="the demonstration set's folder (its name is the motion label)",
    )
    parser.add_argument(
        "--tool",
        required=True,
        metavar="FRAME",
        help="the tool: a tf frame, a frame of --robot (forward kinematics of its joint "
        "states), or a geometry_msgs/msg/PoseStamped topic /NAME",
    )
    parser.add_argument(
        "--object",
        action="append",
        default=[],
        metavar="NAME=SOURCE",
        help="an object: SOURCE a PoseStamped or TFMessage topic /NAME, a tf frame, or 'pft' "
        "(the point NAME of pft/<robot>/environment); repeat for each object",
    )
    parser.add_argument(
        "--contact",
        metavar="SOURCE",
        help="holding: a std_msgs/msg/Bool topic, a gripper's sensor_msgs/msg/JointState "
        "topic (with --closed-below), or 'pft' (the commands' gripper)",
    )
    parser.add_argument(
        "--robot",
        metavar="NAME_OR_FILE",
        help="the robot whose joint states place the tool frame, and whose keys 'pft' means",
    )
    parser.add_argument(
        "--tf",
        action="append",
        metavar="TOPIC",
        help="tf topics frames are looked up in (default /tf and /tf_static)",
    )
    parser.add_argument("--gripper-joint", metavar="NAME", help="the gripper joint of --contact")
    parser.add_argument(
        "--closed-below",
        type=float,
        metavar="VALUE",
        help="holding while the gripper joint is below this [m or rad]",
    )
    parser.add_argument(
        "--rate", type=float, default=DEFAULT_RATE, help="rows per second (default %(default)s)"
    )
    parser.add_argument(
        "--orientation", action="store_true", help="write every point's quaternion too"
    )


def spec_from_args(args: Any) -> tuple[DemoSpec, Any]:
    """The spec and the robot model (or None) of the flags of :func:`add_demo_arguments`.

    Raises:
        TakeError: a malformed flag.
        RobotModelError: ``--robot`` cannot be loaded.
    """
    robot = None
    if args.robot is not None:
        from pft.commands.robot_arg import load_robot

        robot = load_robot(args.robot)
    spec = parse_spec(
        args.tool,
        list(args.object),
        args.contact,
        robot=robot,
        tf_topics=args.tf,
        gripper_joint=args.gripper_joint,
        closed_below=args.closed_below,
        rate=args.rate,
        orientation=args.orientation,
    )
    needs_robot = spec.tool.robot or any(p.pft for p in spec.objects)
    if (needs_robot or (spec.contact is not None and spec.contact.pft)) and robot is None:
        raise TakeError("--robot", "the 'pft' sources need the robot (--robot NAME_OR_FILE)")
    return spec, robot


def carry_into(old: TakeBuilder, new: TakeBuilder, t: float) -> None:
    """Start ``new`` with what ``old`` knows at ``t`` [s].

    The tf tree, each point's newest sample and the newest contact, restamped ``t``: a static
    object, a latched transform, a gripper that does not move are not sent again when a take
    begins.
    """
    new._tf = dict(old._tf)
    new.frames_seen = set(old.frames_seen)
    for name, s in old._series.items():
        if s.t and name in new._series:
            new._series[name].add(t, s.p[-1], s.q[-1], s.frame or "", name)
            new._seen(t)
    if old._contact:
        new.contact(t, bool(old._contact[-1]))


def trim(builder: TakeBuilder) -> None:
    """Keep only the newest sample of each series and the newest contact (between takes)."""
    for s in builder._series.values():
        del s.t[:-1], s.p[:-1], s.q[:-1]
    del builder._contact_t[:-1], builder._contact[:-1]
    builder.first = builder.last
