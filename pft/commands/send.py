"""``pft send tube|environment|push|pause|resume ...``: put one message on the bus.

- ``pft send tube TUBE.json``: a tube (``pft learn``'s output, the demo's) on
  ``pft/<robot>/tube``; the executor switches to it from its nearest point.
- ``pft send environment ENV.json``: an environment on ``pft/<robot>/environment``; the
  learner makes the tube for it and publishes it.
- ``pft send push KIND ...``: a push on ``pft/<robot>/disturb`` (the JSON of
  :mod:`pft.sim.disturbance`), its parameters as options:
  ``joint_impulse --joints J1 J2 --delta-v 0.3 0.3`` [rad/s],
  ``tool_force --force 0 40 0 --duration 0.3`` [N, s],
  ``chassis_push --linear 0.05 0 0 --angular 0 0 0 --duration 0.5`` [m/s, rad/s, s].
- ``pft send pause`` / ``pft send resume``: pause or resume the executor
  (``pft/<robot>/pause``).

A file is read and checked by the decoder its receiver uses (:func:`learner.io.tube_file.read_tube`,
:func:`learner.io.environment_request.read_request`, ``"via"`` too), so a wrong file is one
line naming the file and what is wrong, exit status 2, and nothing is sent. The message is
put once a receiver subscribes to the key (up to ``--wait`` seconds); when none does, nothing
is lost silently: exit status 1 and a line saying nobody listens.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pft import bus

PUSH_KINDS = ("joint_impulse", "tool_force", "chassis_push")
"""The push kinds of :mod:`pft.sim.disturbance`."""

RECEIVERS = {
    "tube": "the executor",
    "environment": "the learner",
    "disturb": "the robot (pft sim)",
    "pause": "the executor",
}
"""Who listens on each key, for the message when nobody does."""


def _common(parser: argparse.ArgumentParser) -> None:
    bus.add_bus_arguments(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=3.0,
        help="wait this long for a receiver to subscribe before giving up [s] (default 3)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the send command's subcommands and the shared Zenoh flags.

    The Zenoh flags and ``--wait`` may stand before or after ``WHAT ...`` (a flag after it
    wins).
    """
    _common(parser)
    after = argparse.ArgumentParser(add_help=False)
    _common(after)
    for action in after._actions:  # given after WHAT: must not reset what came before it
        if action.help and "%(default)s" in action.help:  # the help still names the default
            action.help = action.help.replace("%(default)s", str(action.default))
        action.default = argparse.SUPPRESS
    parents = [after]
    what = parser.add_subparsers(dest="what", metavar="WHAT", required=True)
    tube = what.add_parser(
        "tube", help="a tube file (JSON pft.tube/1) for the executor", parents=parents
    )
    tube.add_argument("file", type=Path, metavar="TUBE.json")
    env = what.add_parser(
        "environment", help="an environment file (JSON) for the learner", parents=parents
    )
    env.add_argument("file", type=Path, metavar="ENV.json")
    push = what.add_parser("push", help="a push for the simulated robot")
    kinds = push.add_subparsers(dest="kind", metavar="KIND", required=True)
    impulse = kinds.add_parser(
        "joint_impulse", help="a velocity impulse on chosen joints", parents=parents
    )
    impulse.add_argument("--joints", nargs="+", required=True, metavar="JOINT")
    impulse.add_argument(
        "--delta-v", nargs="+", type=float, required=True, metavar="RAD_S",
        help="velocity jump of each joint [rad/s]",
    )  # fmt: skip
    force = kinds.add_parser(
        "tool_force", help="a force on the tool frame, for a while", parents=parents
    )
    force.add_argument(
        "--force", nargs=3, type=float, required=True, metavar=("FX", "FY", "FZ"),
        help="force in world axes [N]",
    )  # fmt: skip
    force.add_argument("--duration", type=float, required=True, help="how long [s]")
    chassis = kinds.add_parser(
        "chassis_push", help="a velocity imposed on the chassis", parents=parents
    )
    chassis.add_argument(
        "--linear", nargs=3, type=float, required=True, metavar=("VX", "VY", "VZ"),
        help="chassis velocity in world axes [m/s]",
    )  # fmt: skip
    chassis.add_argument(
        "--angular", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("WX", "WY", "WZ"),
        help="chassis angular velocity in world axes [rad/s] (default 0 0 0)",
    )  # fmt: skip
    chassis.add_argument("--duration", type=float, required=True, help="how long [s]")
    what.add_parser("pause", help="pause the executor (it brakes and holds)", parents=parents)
    what.add_parser("resume", help="resume the executor from the measured state", parents=parents)


def _push_payload(args: argparse.Namespace) -> bytes:
    """The disturbance JSON of the push options.

    Raises:
        DisturbanceError: a value is wrong (lengths, non-finite numbers, durations).
    """
    from pft.sim import disturbance

    push: disturbance.Disturbance
    if args.kind == "joint_impulse":
        push = disturbance.JointImpulse(joints=tuple(args.joints), delta_v=tuple(args.delta_v))
    elif args.kind == "tool_force":
        push = disturbance.ToolForce(force=tuple(args.force), duration=args.duration)
    else:
        push = disturbance.ChassisPush(
            linear=tuple(args.linear), angular=tuple(args.angular), duration=args.duration
        )
    return disturbance.encode(push)


def message(args: argparse.Namespace, name: str) -> tuple[str, str, bytes, str | None]:
    """What to send: (topic, key, payload, Zenoh encoding or None).

    Raises:
        LearnerError: the tube or environment file is missing or wrong (named in the message).
        DisturbanceError: a push option is wrong.
    """
    keys = bus.Keys(name)
    if args.what == "tube":
        from learner.io.tube_file import read_tube, tube_to_json
        from pft.view.feed import TUBE_ENCODING

        return "tube", keys.tube, tube_to_json(read_tube(args.file)), TUBE_ENCODING
    if args.what == "environment":
        from learner.io.environment_request import read_request

        read_request(args.file)  # checked here: the file's own bytes go out, "via" and all
        return "environment", keys.environment, Path(args.file).read_bytes(), "application/json"
    if args.what == "push":
        return "disturb", keys.disturb, _push_payload(args), "application/json"
    from pft.services.executor import encode_pause

    return "pause", bus.Keys(name).pause, encode_pause(args.what == "pause"), "application/json"


def _matching(publisher: object) -> bool:
    """Whether a subscriber matches the publisher's key (Zenoh's ``MatchingStatus``)."""
    status = getattr(publisher, "matching_status", False)
    return bool(getattr(status, "matching", status))


def run(args: argparse.Namespace) -> int:
    """Send the message; 0 when a receiver was subscribed, 1 when none was."""
    import zenoh

    from pft.commands.robot_arg import key_name

    name = key_name(args.robot)
    topic, key, payload, encoding = message(args, name)
    if topic in bus.PAYLOAD_CAPS:
        bus.check_payload_size(topic, len(payload))
    with bus.open_session(bus.options_from_args(args)) as session:
        publisher = session.declare_publisher(
            key, encoding=zenoh.Encoding(encoding) if encoding else None
        )
        try:
            deadline = time.monotonic() + max(0.0, float(args.wait))
            while not _matching(publisher) and time.monotonic() < deadline:
                time.sleep(0.02)
            if not _matching(publisher):
                print(
                    f"pft send: nobody subscribes to {key} (is {RECEIVERS[topic]} running on "
                    f"this bus?); nothing sent",
                    file=sys.stderr,
                )
                return 1
            publisher.put(payload)
            time.sleep(0.2)  # let the put leave before the session closes
        finally:
            publisher.undeclare()
    print(f"sent {topic} to {key} ({len(payload)} bytes)")
    return 0
