"""What goes wrong with a recording or a bag: :class:`RecordingError`, one line a mistake."""

from __future__ import annotations

from pathlib import Path

from pft.errors import PftError


class RecordingError(PftError):
    """A recording or bag cannot be written or read as asked.

    Its text is one line, ``FILE: TOPIC: REASON`` (``FILE: REASON`` when no topic is at
    fault), which the ``pft`` command line prints with exit status 2.

    Attributes:
        path: the file or bag folder.
        topic: the topic at fault, or None.
        reason: what is wrong.
    """

    def __init__(self, path: str | Path, reason: str, topic: str | None = None) -> None:
        self.path = Path(path)
        self.topic = topic
        self.reason = reason
        where = f"{path}: {topic}" if topic else str(path)
        super().__init__(f"{where}: {reason}")
