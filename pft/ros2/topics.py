"""Which ROS 2 topics pft's services use, and the ``--ros2`` flags that switch them on.

Every service (``pft sim``, ``pft executor``, ``pft learner``, ``pft demo``) takes ``--ros2``,
``--ros-domain N`` (default 0, as ``ROS_DOMAIN_ID``) and ``--ros-namespace NS`` (default
none); the simulated robot and the executor also ``--ros2-command
trajectory|position|velocity`` and ``--ros2-command-topic``. Relative topic names below go
under the namespace. ``docs/ros2.md`` has the full table.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Final

from pft.ros2 import messages, wire

JOINT_STATES: Final = "joint_states"
"""``sensor_msgs/msg/JointState``: sim -> executor (a robot's ``joint_state_broadcaster``)."""
ODOM: Final = "odom"
"""``nav_msgs/msg/Odometry``: the floating base, sim -> executor."""
DIAGNOSTICS: Final = "diagnostics"
"""``diagnostic_msgs/msg/DiagnosticArray``: the executor's status."""
TUBE_MARKERS: Final = "pft/tube_markers"
"""``visualization_msgs/msg/MarkerArray``: the learner's tube, latched."""
GRIPPER: Final = "pft/gripper"
"""``std_msgs/msg/Bool``: the executor's gripper command (True: close)."""

COMMAND_TOPICS: Final = {
    "trajectory": "joint_trajectory_controller/joint_trajectory",
    "position": "forward_position_controller/commands",
    "velocity": "forward_velocity_controller/commands",
}
"""Default command topic of each ``--ros2-command`` kind (ros2_control's controller names)."""

COMMAND_TYPES: Final = {
    "trajectory": messages.JOINT_TRAJECTORY,
    "position": messages.FLOAT64_MULTI_ARRAY,
    "velocity": messages.FLOAT64_MULTI_ARRAY,
}
"""The message type of each ``--ros2-command`` kind."""


@dataclass(frozen=True)
class Ros2Settings:
    """How a service speaks ROS 2.

    Attributes:
        domain: the ROS domain id, 0..232.
        namespace: the namespace of the service's node (``/`` for none).
        command: how the executor's command travels: ``trajectory`` (one-point
            ``JointTrajectory``), ``position`` or ``velocity`` (``Float64MultiArray``).
        command_topic: the command's topic; None for :data:`COMMAND_TOPICS` of ``command``.
    """

    domain: int = 0
    namespace: str = "/"
    command: messages.CommandKind = "trajectory"
    command_topic: str | None = None

    def __post_init__(self) -> None:
        wire.check_domain(self.domain)
        object.__setattr__(self, "namespace", wire.check_namespace(self.namespace))
        if self.command not in COMMAND_TOPICS:
            raise wire.Ros2NameError(
                "--ros2-command", self.command, f"must be one of {', '.join(COMMAND_TOPICS)}"
            )
        if self.command_topic is not None:
            wire.fully_qualified_name(self.command_topic, self.namespace)

    @property
    def command_topic_name(self) -> str:
        """The command's topic (as given, relative or absolute)."""
        return self.command_topic or COMMAND_TOPICS[self.command]

    @property
    def command_type(self) -> str:
        """The command's message type."""
        return COMMAND_TYPES[self.command]

    def argv(self, command: bool = True) -> list[str]:
        """The command-line flags that give a child process these settings.

        Args:
            command: include ``--ros2-command`` (and its topic): for ``pft sim`` and ``pft
                executor``, not for ``pft learner``.
        """
        out = ["--ros2", "--ros-domain", str(self.domain), "--ros-namespace", self.namespace]
        if command:
            out += ["--ros2-command", self.command]
            if self.command_topic is not None:
                out += ["--ros2-command-topic", self.command_topic]
        return out


def add_ros2_arguments(parser: argparse.ArgumentParser, command: bool = False) -> None:
    """Add the ROS 2 flags to a parser.

    ``--ros2``, ``--ros-domain``, ``--ros-namespace``, and with ``command`` also
    ``--ros2-command`` and ``--ros2-command-topic``.
    """
    group = parser.add_argument_group("ROS 2 (rmw_zenoh's topics on the same Zenoh bus)")
    group.add_argument(
        "--ros2",
        action="store_true",
        help="also speak ROS 2 topics as rmw_zenoh does (docs/ros2.md)",
    )
    group.add_argument(
        "--ros-domain",
        type=int,
        default=0,
        metavar="N",
        help="ROS domain id, as ROS_DOMAIN_ID (default 0)",
    )
    group.add_argument(
        "--ros-namespace",
        default="/",
        metavar="NS",
        help="namespace of this process's ROS 2 node and its relative topics (default: none)",
    )
    if command:
        group.add_argument(
            "--ros2-command",
            choices=tuple(COMMAND_TOPICS),
            default="trajectory",
            help="the executor's command as a JointTrajectory, or a Float64MultiArray of "
            "positions or velocities (default trajectory)",
        )
        group.add_argument(
            "--ros2-command-topic",
            metavar="TOPIC",
            help="the command's topic (default: "
            + ", ".join(f"{k}: {v}" for k, v in COMMAND_TOPICS.items())
            + ")",
        )


def ros2_from_args(args: argparse.Namespace) -> Ros2Settings | None:
    """The :class:`Ros2Settings` of parsed flags, or None without ``--ros2``.

    Raises:
        pft.ros2.wire.Ros2NameError: a domain, namespace or topic ROS 2 would not accept.
    """
    if not getattr(args, "ros2", False):
        return None
    return Ros2Settings(
        domain=int(args.ros_domain),
        namespace=str(args.ros_namespace),
        command=getattr(args, "ros2_command", "trajectory"),
        command_topic=getattr(args, "ros2_command_topic", None),
    )
