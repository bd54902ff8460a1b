"""A recorded run, read back for its figures and summary, or put back on the bus (``pft replay``).

:func:`load_run` turns a recording's ROS 2 messages back into what ``pft demo``'s subscribers
collect (:class:`pft.demo_report.Recording`): the states from ``/joint_states`` (and ``/odom``
on a floating base), the statuses, tubes and simulator facts from their JSON topics. The
figures and the summary are then made by the demo's own functions
(:func:`pft.demo_report.write_figures`, :func:`pft.demo_report.summary_lines`). A recording
of ``pft demo`` holds its report (``/pft/report``) and so its push timeline; for any other
recording (``pft executor --record``, ``pft sim --record``) the report is rebuilt from the
statuses (:func:`pft.demo_report.build_report`) and the push taken from ``/pft/disturb``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pft.demo_report import PushTimeline, Recording
from pft.recording import topics
from pft.recording.errors import RecordingError
from pft.recording.reader import Bag


@dataclass
class Run:
    """A recorded run, ready to draw.

    Attributes:
        bag: the recording.
        robot_arg: the robot as the recording names it (or as overridden).
        robot: the loaded robot model.
        record: the statuses, states, tubes and facts, as the demo collects them (arrival
            times are the log times [s since the epoch]).
        state_times: log time of each state [ns], the pace of ``--publish``.
        report: the demo's report when the recording holds one, else None.
    """

    bag: Bag
    robot_arg: str
    robot: Any
    record: Recording
    state_times: list[int]
    report: dict[str, Any] | None


def _text(bag: Bag, topic: str) -> list[tuple[int, bytes]]:
    """The ``std_msgs/msg/String`` payloads of ``topic`` as UTF-8 bytes, with log times [ns]."""
    if topic not in bag.topics:
        return []
    bag.require(topic, topics.STRING)
    return [(m.log_time_ns, bag.decode(m).data.encode()) for m in bag.on(topic)]


def load_run(bag: Bag, robot: str | None = None) -> Run:
    """Rebuild a run from a recording.

    Args:
        bag: the recording (:func:`pft.recording.reader.open_bag`).
        robot: the robot (a name or a robot file); None: the one the recording names.

    Raises:
        RecordingError: the recording names no robot and none is given, it holds no
            ``/joint_states`` and no ``/pft/status``, or a message does not decode.
        RobotModelError: the robot cannot be loaded.
    """
    import robot_models
    from pft import codec
    from pft.ros2 import messages

    robot_arg = robot or bag.custom_data.get(topics.ROBOT_KEY)
    if not robot_arg:
        raise RecordingError(bag.path, "names no robot (custom_data pft_robot); give --robot")
    model = robot_models.load(robot_arg)
    if topics.JOINT_STATES not in bag.topics and topics.STATUS not in bag.topics:
        have = ", ".join(sorted(bag.topics)) or "none"
        raise RecordingError(
            bag.path, f"holds neither {topics.JOINT_STATES} nor {topics.STATUS} (it has: {have})"
        )
    record = Recording()
    state_times: list[int] = []
    names = list(model.limits.names)
    odoms: dict[tuple[int, int], Any] = {}
    if model.floating_base and topics.ODOM in bag.topics:
        bag.require(topics.ODOM, messages.ODOMETRY)
        for m in bag.on(topics.ODOM):
            odom = bag.decode(m)
            odoms[(odom.header.stamp.sec, odom.header.stamp.nanosec)] = odom
    if topics.JOINT_STATES in bag.topics:
        bag.require(topics.JOINT_STATES, messages.JOINT_STATE)
        newest = None
        for m in bag.on(topics.JOINT_STATES):
            js = bag.decode(m)
            stamp = (js.header.stamp.sec, js.header.stamp.nanosec)
            newest = odoms.get(stamp, newest)
            try:
                state = messages.robot_state(js, names, model.floating_base, newest)
            except messages.MessageError as exc:
                raise RecordingError(
                    bag.path, f"message at {m.log_time_ns} ns: {exc}", topics.JOINT_STATES
                ) from exc
            record.states.append((m.log_time_ns / 1e9, codec.encode_state(state)))
            state_times.append(m.log_time_ns)
    record.statuses = [(t / 1e9, data) for t, data in _text(bag, topics.STATUS)]
    record.tubes = [data for _, data in _text(bag, topics.TUBE)]
    record.sim = [data for _, data in _text(bag, topics.SIM)]
    reports = _text(bag, topics.REPORT)
    report = json.loads(reports[-1][1]) if reports else None
    return Run(bag, robot_arg, model, record, state_times, report)


def push_timeline(run: Run, recover_within: float = 5.0) -> PushTimeline:
    """The push of a run: from the demo's report, else from ``/pft/disturb`` and the statuses.

    Without a report, the push starts at the stamp of the newest status before the first
    push message and ends at the one before the last; the tool's leaving and re-entering the
    tube are read from the statuses of the ``recover_within`` seconds after it [s].
    """
    push = PushTimeline()
    if run.report is not None:
        p = run.report.get("push", {})
        push.started, push.ended = p.get("start_s"), p.get("end_s")
        push.back_inside = p.get("back_inside_s")
        push.left_tube = bool(p.get("left_tube", False))
        push.peak = float(p.get("peak_mahalanobis") or 0.0)
        push.slices = int(p.get("slices") or 0)
        push.message = p.get("message")
        return push
    from pft import codec

    disturbs = _text(run.bag, topics.DISTURB)
    if not disturbs:
        return push
    statuses = []
    for t, raw in run.record.statuses:
        try:
            statuses.append((t, codec.decode_status(raw).status))
        except codec.CodecError:
            continue

    def stamp_at(t_ns: int) -> float | None:
        before = [s.stamp for t, s in statuses if t <= t_ns / 1e9]
        return before[-1] if before else None

    push.started = stamp_at(disturbs[0][0])
    push.ended = stamp_at(disturbs[-1][0])
    push.slices = len(disturbs)
    push.message = json.loads(disturbs[0][1])
    if push.started is None or push.ended is None:
        return push
    for _, s in statuses:
        if s.stamp < push.started or s.stamp > push.ended + recover_within:
            continue
        if math.isfinite(s.mahalanobis):
            push.peak = max(push.peak, s.mahalanobis)
        push.left_tube = push.left_tube or not s.inside
        if s.stamp > push.ended and push.left_tube and s.inside and push.back_inside is None:
            push.back_inside = s.stamp
    return push


def run_report(run: Run, push: PushTimeline, settings: Any) -> dict[str, Any]:
    """The run's report: the recorded one, or one rebuilt from the statuses."""
    if run.report is not None:
        return run.report
    from pft import codec
    from pft.demo_report import build_report

    facts = json.loads(run.record.sim[-1]) if run.record.sim else None
    last = None
    for _, raw in reversed(run.record.statuses):
        try:
            last = codec.decode_status(raw).status
            break
        except codec.CodecError:
            continue
    finished = last is not None and last.mode == "done" and not last.gripper_closed
    times = [t for t, _ in run.record.states] or [t for t, _ in run.record.statuses]
    wall = times[-1] - times[0] if times else 0.0
    return build_report(settings, run.record, push, facts, {}, finished, False, wall)


def replay_settings(run: Run, out: Path) -> Any:
    """The :class:`pft.demo_settings.DemoSettings` the figures are drawn with."""
    from pft.demo_settings import DemoSettings

    return DemoSettings(out=out, robot=run.robot_arg, progress=False)
