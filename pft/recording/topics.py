"""What a service records, and under which ROS 2 topic: :class:`BusRecorder`.

Every pft payload a process sends or receives is recorded as the ROS 2 message ROS 2 tools
know it by (the converters of :mod:`pft.ros2.messages`), and the payloads that carry more than
any ROS 2 message holds are recorded whole as well, as their pft JSON inside a
``std_msgs/msg/String`` (so every reader that understands ROS 2 reads every topic):

=================================================  ========================================
topic and type                                     from
=================================================  ========================================
``/joint_states`` ``sensor_msgs/msg/JointState``    ``pft/<robot>/state``
``/odom`` ``nav_msgs/msg/Odometry``                 ``pft/<robot>/state`` (floating base)
``/joint_trajectory_controller/joint_trajectory``  ``pft/<robot>/command``
``trajectory_msgs/msg/JointTrajectory``
``/pft/gripper`` ``std_msgs/msg/Bool``              ``pft/<robot>/command``
``/diagnostics`` ``diagnostic_msgs/msg/DiagnosticArray``  ``pft/<robot>/status``
``/pft/status`` ``std_msgs/msg/String``             the status JSON
``/pft/tube_markers`` (latched) ``MarkerArray``     ``pft/<robot>/tube``
``/pft/tube`` (latched) ``std_msgs/msg/String``     the tube JSON
``/pft/environment`` ``std_msgs/msg/String``        the environment JSON
``/pft/disturb`` ``std_msgs/msg/String``            the push JSON
``/pft/sim`` ``std_msgs/msg/String``                the simulator's facts
``/pft/report`` ``std_msgs/msg/String``             ``pft demo``'s report
=================================================  ========================================

The names are those the services use with ``--ros2`` (:mod:`pft.ros2.topics`) without a
namespace: a recording names the robot in its ``custom_data`` instead.

The conversion happens in the recorder's thread (:class:`pft.recording.recorder.Recorder`);
the services only hand over the bytes they already have.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from pft.recording import layout
from pft.recording.recorder import Recorder, RecordingSummary, Track
from pft.ros2 import topics as ros2_topics

# the ROS 2 topics as pft.ros2 names them (relative), recorded at the root of the namespace
JOINT_STATES: Final = "/" + ros2_topics.JOINT_STATES
ODOM: Final = "/" + ros2_topics.ODOM
JOINT_TRAJECTORY: Final = "/" + ros2_topics.COMMAND_TOPICS["trajectory"]
GRIPPER: Final = "/" + ros2_topics.GRIPPER
DIAGNOSTICS: Final = "/" + ros2_topics.DIAGNOSTICS
TUBE_MARKERS: Final = "/" + ros2_topics.TUBE_MARKERS
# pft's own payloads, recorded as std_msgs/msg/String
STATUS: Final = "/pft/status"
TUBE: Final = "/pft/tube"
ENVIRONMENT: Final = "/pft/environment"
DISTURB: Final = "/pft/disturb"
SIM: Final = "/pft/sim"
REPORT: Final = "/pft/report"

STRING: Final = "std_msgs/msg/String"

ROBOT_KEY: Final = "pft_robot"
"""``custom_data`` key: the robot as the recording process was given it (name or file)."""
NAME_KEY: Final = "pft_robot_name"
"""``custom_data`` key: the robot's name (the key chunk ``pft/<name>/...``)."""
ROLE_KEY: Final = "pft_role"
"""``custom_data`` key: which process recorded (``demo``, ``executor``, ``sim``, ``learner``)."""


def _string(payload: bytes) -> Any:
    from pft.ros2.messages import TYPESTORE

    text = bytes(payload).decode("utf-8")
    return TYPESTORE.types[STRING](data=text)


class BusRecorder:
    """Records a process's pft payloads as ROS 2 messages (the table of the module docstring).

    Args:
        recorder: the open recorder.
        robot: the loaded robot model (joint names, floating base), or None for a process
            without one (the learner): it records no state or command then.
        command_period: ``time_from_start`` of the recorded ``JointTrajectory`` points: the
            control period [s].
    """

    def __init__(self, recorder: Recorder, robot: Any = None, command_period: float = 0.02) -> None:
        self.recorder = recorder
        self.robot = robot
        self._names: list[str] = [] if robot is None else list(robot.limits.names)
        self._floating = bool(robot is not None and robot.floating_base)
        self._base = "base_link" if robot is None else _base_frame(robot)
        self._name = "" if robot is None else str(robot.name)
        self._nq = None if robot is None else int(robot.model.nq)
        self._nv = None if robot is None else int(robot.model.nv)
        self._dt = float(command_period)
        self.tracks = {
            JOINT_STATES: Track(JOINT_STATES, "sensor_msgs/msg/JointState", self._joint_state),
            ODOM: Track(ODOM, "nav_msgs/msg/Odometry", self._odometry),
            JOINT_TRAJECTORY: Track(
                JOINT_TRAJECTORY, "trajectory_msgs/msg/JointTrajectory", self._trajectory
            ),
            GRIPPER: Track(GRIPPER, "std_msgs/msg/Bool", self._gripper),
            DIAGNOSTICS: Track(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", self._diag),
            STATUS: Track(STATUS, STRING, _string),
            TUBE_MARKERS: Track(
                TUBE_MARKERS, "visualization_msgs/msg/MarkerArray", self._markers, layout.LATCHED
            ),
            TUBE: Track(TUBE, STRING, _string, layout.LATCHED),
            ENVIRONMENT: Track(ENVIRONMENT, STRING, _string),
            DISTURB: Track(DISTURB, STRING, _string),
            SIM: Track(SIM, STRING, _string),
            REPORT: Track(REPORT, STRING, _string, layout.LATCHED),
        }

    # -------------------------------------------------------------- what the services call

    def state(self, payload: bytes) -> None:
        """A ``pft.state/1`` payload: ``/joint_states`` (and ``/odom`` on a floating base)."""
        if self.robot is None:
            return
        data = bytes(payload)
        self.recorder.put(self.tracks[JOINT_STATES], data)
        if self._floating:
            self.recorder.put(self.tracks[ODOM], data)

    def command(self, payload: bytes) -> None:
        """A ``pft.command/2`` payload: ``/joint_trajectory`` and ``/gripper``."""
        if self.robot is None:
            return
        data = bytes(payload)
        self.recorder.put(self.tracks[JOINT_TRAJECTORY], data)
        self.recorder.put(self.tracks[GRIPPER], data)

    def status(self, payload: bytes) -> None:
        """A ``pft.status/1`` payload: ``/diagnostics`` and ``/pft/status``."""
        data = bytes(payload)
        self.recorder.put(self.tracks[DIAGNOSTICS], data)
        self.recorder.put(self.tracks[STATUS], data)

    def tube(self, payload: bytes) -> None:
        """A ``pft.tube/1`` payload: ``/pft/tube_markers`` and ``/pft/tube``."""
        data = bytes(payload)
        self.recorder.put(self.tracks[TUBE_MARKERS], data)
        self.recorder.put(self.tracks[TUBE], data)

    def environment(self, payload: bytes) -> None:
        """An environment JSON payload: ``/pft/environment``."""
        self.recorder.put(self.tracks[ENVIRONMENT], bytes(payload))

    def disturb(self, payload: bytes) -> None:
        """A push JSON payload: ``/pft/disturb``."""
        self.recorder.put(self.tracks[DISTURB], bytes(payload))

    def sim(self, payload: bytes) -> None:
        """The simulator's facts (JSON): ``/pft/sim``."""
        self.recorder.put(self.tracks[SIM], bytes(payload))

    def report(self, payload: bytes) -> None:
        """``pft demo``'s report (JSON): ``/pft/report``."""
        self.recorder.put(self.tracks[REPORT], bytes(payload))

    def close(self) -> RecordingSummary:
        """Close the recording (see :meth:`pft.recording.recorder.Recorder.close`)."""
        return self.recorder.close()

    def __enter__(self) -> BusRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -------------------------------------------------------------- conversions (writer thread)

    def _decode_state(self, payload: bytes) -> Any:
        from pft import codec

        return codec.decode_state(payload, nq=self._nq, nv=self._nv)

    def _joint_state(self, payload: bytes) -> Any:
        from pft.ros2 import messages

        return messages.joint_state(self._decode_state(payload), self._names, self._floating)

    def _odometry(self, payload: bytes) -> Any:
        from pft.ros2 import messages

        return messages.odometry(self._decode_state(payload), child_frame_id=self._base)

    def _decode_command(self, payload: bytes) -> Any:
        from pft import codec

        return codec.decode_command(payload, n_joints=len(self._names))

    def _trajectory(self, payload: bytes) -> Any:
        from pft.ros2 import messages

        return messages.joint_trajectory(self._decode_command(payload), self._names, self._dt)

    def _gripper(self, payload: bytes) -> Any:
        from pft.ros2 import messages

        return messages.gripper_bool(self._decode_command(payload).gripper_closed)

    def _diag(self, payload: bytes) -> Any:
        from pft import codec
        from pft.ros2 import messages

        message = codec.decode_status(payload)
        return messages.diagnostic_array(message.status, self._name, message.extra)

    def _markers(self, payload: bytes) -> Any:
        from learner.io.tube_file import tube_from_json
        from pft.ros2 import messages

        return messages.tube_markers(tube_from_json(payload, TUBE))


def add_record_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--record FILE.mcap`` to a service's or the demo's flags."""
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE.mcap",
        help="record every message sent and received to an MCAP file (ROS 2 messages, "
        "rosbag2's layout; docs/recording.md)",
    )


def open_bus_recorder(
    path: str | Path,
    robot: Any,
    role: str,
    robot_arg: str | None = None,
    command_period: float = 0.02,
) -> BusRecorder:
    """Open a recording for a process.

    Args:
        path: the ``.mcap`` file.
        robot: the loaded robot model, or None (the learner).
        role: the recording process (``demo``, ``executor``, ``sim``, ``learner``).
        robot_arg: the robot as the process was given it (a name or a robot file), kept in
            ``custom_data`` so ``pft replay`` loads the same model.
        command_period: the control period [s] (see :class:`BusRecorder`).

    Raises:
        RecordingError: the file cannot be created.
    """
    from pft.ros2.messages import TYPESTORE

    custom = {ROLE_KEY: role}
    if robot_arg is not None:  # a robot file by its absolute path: replayable from anywhere
        absolute = robot_arg.endswith(".toml") and Path(robot_arg).exists()
        custom[ROBOT_KEY] = str(Path(robot_arg).resolve()) if absolute else robot_arg
    if robot is not None:
        custom[NAME_KEY] = str(robot.name)
    recorder = Recorder(path, custom_data=custom, typestore=TYPESTORE)
    return BusRecorder(recorder, robot, command_period)


def tee(callback: Callable[[Any], None], record: Callable[[bytes], None] | None) -> Any:
    """A Zenoh subscriber callback that records each sample's payload, then calls ``callback``.

    Args:
        callback: the subscriber's own callback.
        record: a :class:`BusRecorder` method (``state``, ``command``, ...), or None: then
            ``callback`` itself is returned.
    """
    if record is None:
        return callback

    def on_sample(sample: Any) -> None:
        record(sample.payload.to_bytes())
        callback(sample)

    return on_sample


def _base_frame(robot: Any) -> str:
    from pft.ros2 import messages

    return messages.base_frame(robot)
