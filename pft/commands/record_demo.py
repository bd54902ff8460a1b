"""``pft record-demo --tool FRAME ... -o DEMOS/<label>/``: demonstrations from the bus, by take.

Listens on the bus for the sources the flags name (:mod:`pft.recording.demos`): ROS 2 topics
as rmw_zenoh carries them (``tf2_msgs/msg/TFMessage`` and ``geometry_msgs/msg/PoseStamped``
poses, a ``std_msgs/msg/Bool`` or gripper ``sensor_msgs/msg/JointState`` contact; domain and
namespace from ``--ros-domain`` and ``--ros-namespace``), or pft's keys (``--robot``: the tool
frame placed from ``pft/<robot>/state``, objects ``NAME=pft`` from
``pft/<robot>/environment``, ``--contact pft`` from the gripper of ``pft/<robot>/command``).

From the terminal: Enter starts a take, Enter again stops it and writes it as
``DEMOS/<label>/take_NNN.csv`` (atomically; numbered after the takes already there); Ctrl-C
(or SIGTERM, or the end of the input) stops the take in progress, writes it, and quits. On a
terminal a live line shows the take's length and samples; otherwise one plain line per event.
A take that cannot become a demonstration (a source never seen, points in different frames,
too short) is reported in one line naming the source and not written; the command then ends
with status 2.
"""

from __future__ import annotations

import argparse
import queue
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from pft import bus
from pft.recording.demos import add_demo_arguments

TICK = 0.2
"""How often the live line is redrawn [s]."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the recorder's flags."""
    add_demo_arguments(parser)
    parser.add_argument("--ros-domain", type=int, default=0, metavar="N", help="ROS domain id")
    parser.add_argument(
        "--ros-namespace", default="/", metavar="NS", help="namespace of relative topics"
    )
    bus.add_bus_arguments(parser, robot=False)


class _Live:
    """The bus subscriptions feeding the current take (callbacks in Zenoh's threads)."""

    def __init__(self, session: Any, spec: Any, robot: Any, args: argparse.Namespace) -> None:
        from pft.recording.demos import TakeBuilder
        from pft.ros2 import messages, wire

        self.spec = spec
        self.robot = robot
        self.lock = threading.Lock()
        self.builder = TakeBuilder(spec, robot)
        self.recording = False
        self.subs: list[Any] = []
        self.node = wire.Ros2Node(session, "pft_record_demo", args.ros_domain, args.ros_namespace)
        latched = wire.QoS(durability="transient_local", depth=100)

        def feed_pose(name: str) -> Any:
            def on(msg: Any, info: Any) -> None:
                with self.lock:
                    self.builder.pose(name, time.time(), msg)

            return on

        def feed_tf_on(topic: str, name: str) -> Any:
            def on(msg: Any, info: Any) -> None:
                with self.lock:
                    self.builder.tf_on(topic, time.time(), msg, name)

            return on

        def feed_tf(msg: Any, info: Any) -> None:
            with self.lock:
                self.builder.tf(time.time(), msg)

        for p in (spec.tool, *spec.objects):
            if p.topic is not None:
                self.node.subscriber(p.topic, messages.POSE_STAMPED, feed_pose(p.name))
                self.node.subscriber(p.topic, messages.TF_MESSAGE, feed_tf_on(p.topic, p.name))
        if spec.uses_tf:
            for topic in spec.tf_topics:
                qos = latched if topic.endswith("_static") else wire.DEFAULT_QOS
                self.node.subscriber(topic, messages.TF_MESSAGE, feed_tf, qos)
        if spec.contact is not None and spec.contact.topic is not None:
            topic = spec.contact.topic

            def on_bool(msg: Any, info: Any) -> None:
                with self.lock:
                    self.builder.contact(time.time(), bool(msg.data))

            def on_gripper(msg: Any, info: Any) -> None:
                with self.lock:
                    self.builder.gripper_state(time.time(), msg, topic)

            self.node.subscriber(topic, messages.BOOL, on_bool)
            self.node.subscriber(topic, messages.JOINT_STATE, on_gripper)
        if robot is not None:
            self._pft(session, spec, robot)

    def _pft(self, session: Any, spec: Any, robot: Any) -> None:
        """Subscriptions to pft's keys: state (the tool), environment, command (gripper)."""
        from learner.errors import LearnerError
        from learner.io.environment_request import request_from_json
        from pft import codec

        keys = bus.Keys(str(robot.name))
        nq, nv = int(robot.model.nq), int(robot.model.nv)

        def on_state(sample: Any) -> None:
            try:
                state = codec.decode_state(sample.payload.to_bytes(), nq=nq, nv=nv)
            except codec.CodecError:
                return
            with self.lock:
                self.builder.robot_state(time.time(), state)

        def on_environment(sample: Any) -> None:
            try:
                env = request_from_json(sample.payload.to_bytes(), keys.environment).environment
            except LearnerError:
                return
            with self.lock:
                self.builder.environment(time.time(), env)

        def on_command(sample: Any) -> None:
            try:
                command = codec.decode_command(sample.payload.to_bytes())
            except codec.CodecError:
                return
            with self.lock:
                self.builder.contact(time.time(), command.gripper_closed)

        if spec.tool.robot:
            self.subs.append(session.declare_subscriber(keys.state, on_state))
        if any(p.pft for p in spec.objects):
            self.subs.append(session.declare_subscriber(keys.environment, on_environment))
        if spec.contact is not None and spec.contact.pft:
            self.subs.append(session.declare_subscriber(keys.command, on_command))

    def start(self) -> None:
        """Begin a take: a fresh builder that knows what the idle one knew."""
        from pft.recording.demos import TakeBuilder, carry_into

        with self.lock:
            new = TakeBuilder(self.spec, self.robot)
            carry_into(self.builder, new, time.time())
            self.builder = new
            self.recording = True

    def stop(self) -> Any:
        """End the take: the builder of the take (the idle one goes on from it)."""
        from pft.recording.demos import TakeBuilder, carry_into, trim

        with self.lock:
            take = self.builder
            idle = TakeBuilder(self.spec, self.robot)
            carry_into(take, idle, time.time())
            trim(idle)
            self.builder = idle
            self.recording = False
        return take

    def idle_trim(self) -> None:
        """Between takes: keep only the newest values."""
        from pft.recording.demos import trim

        with self.lock:
            if not self.recording:
                trim(self.builder)

    def close(self) -> None:
        """Undeclare every subscription."""
        for sub in self.subs:
            sub.undeclare()
        self.node.close()


def _next_number(out: Path) -> int:
    numbers = [
        int(m.group(1))
        for p in (out.glob("take_*.csv") if out.is_dir() else [])
        if (m := re.fullmatch(r"take_(\d+)\.csv", p.name))
    ]
    return max(numbers, default=0) + 1


def _stdin_events(events: queue.Queue[str]) -> None:
    """Each line of the input is an Enter; the end of the input is the end."""
    for _ in sys.stdin:
        events.put("enter")
    events.put("eof")


def run(args: argparse.Namespace) -> int:
    """Record takes until the input ends or Ctrl-C; 0 when every take was written."""
    from learner.io.demo_files import write_demonstration
    from pft.recording.demos import TakeError, spec_from_args

    spec, robot = spec_from_args(args)
    out: Path = args.out
    label = out.resolve().name
    tty = sys.stdout.isatty()
    events: queue.Queue[str] = queue.Queue()
    threading.Thread(target=_stdin_events, args=(events,), daemon=True).start()
    previous = signal.getsignal(signal.SIGTERM)

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    refused = 0
    number = _next_number(out)
    try:
        with bus.open_session(bus.options_from_args(args)) as session:
            live = _Live(session, spec, robot, args)
            print(
                f"recording takes of {label!r} into {out}/: Enter starts a take, Enter stops "
                "and writes it, Ctrl-C writes the take in progress and quits",
                flush=True,
            )

            def finish() -> None:
                nonlocal refused, number
                take = live.stop()
                name = f"take_{number:03d}"
                if tty:
                    print()
                try:
                    demo = take.demonstration(name, label, "this take")
                except TakeError as exc:
                    refused += 1
                    print(f"{name} not written: {exc}", flush=True)
                    return
                target = out / f"{name}.csv"
                write_demonstration(target, demo)
                number += 1
                print(f"{target}: {demo.n_samples} rows, {demo.t[-1]:.2f} s", flush=True)

            try:
                while True:
                    try:
                        event = events.get(timeout=TICK)
                    except queue.Empty:
                        event = ""
                    if event == "enter":
                        if live.recording:
                            finish()
                        else:
                            live.start()
                            print(f"take_{number:03d}: recording", flush=True)
                    elif event == "eof":
                        break
                    if live.recording and tty:
                        b = live.builder
                        sys.stdout.write(
                            f"\rtake_{number:03d}: {b.duration:6.1f} s, {b.samples} tool samples "
                        )
                        sys.stdout.flush()
                    elif not live.recording:
                        live.idle_trim()
            except KeyboardInterrupt:
                pass
            if live.recording:
                finish()
            live.close()
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 2 if refused else 0
