"""Recordings of a run and demonstrations from recordings (``--record``, ``pft replay``, ...).

- :mod:`pft.recording.layout`: rosbag2's MCAP layout (definitions, QoS, bag metadata);
- :mod:`pft.recording.writer`: :class:`McapWriter`, one MCAP file written message by message;
- :mod:`pft.recording.recorder`: :class:`Recorder`, the non-blocking, threaded front of it that
  the services feed;
- :mod:`pft.recording.errors`: :class:`RecordingError`, one line naming file, topic, reason.

How a recording is laid out and what a crash loses: ``docs/recording.md``.
"""

from pft.recording.errors import RecordingError
from pft.recording.recorder import Recorder, RecordingSummary, Track
from pft.recording.writer import McapWriter

__all__ = ["McapWriter", "Recorder", "RecordingError", "RecordingSummary", "Track"]
