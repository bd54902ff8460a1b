"""The errors of the Zenoh bus layer, under one root: :class:`BusError`, a ``PftError``."""

from __future__ import annotations

from collections.abc import Sequence

from pft.errors import PftError


class BusError(PftError):
    """Root of the errors of the Zenoh bus layer."""


class BusConfigError(BusError):
    """A Zenoh configuration (file, flag or endpoint) is invalid.

    Attributes:
        where: what was being configured (a file path, a flag, a config key).
        reason: what is wrong.
    """

    def __init__(self, where: str, reason: str) -> None:
        self.where = where
        self.reason = reason
        super().__init__(f"{where}: {reason}")


class InvalidName(BusError):
    """A robot name or role cannot be used as a key-expression chunk.

    Attributes:
        kind: "robot" or "role".
        name: the offending name.
        choices: valid names when the set is closed (roles), else empty.
    """

    def __init__(self, kind: str, name: str, choices: Sequence[str] = ()) -> None:
        self.kind = kind
        self.name = name
        self.choices = list(choices)
        hint = (
            f"; valid: {', '.join(self.choices)}"
            if self.choices
            else ("; use letters, digits, '_' or '-'")
        )
        super().__init__(f"invalid {kind} name {name!r}{hint}")


class PayloadTooLarge(BusError):
    """A received or outgoing payload exceeds its topic's cap.

    Attributes:
        topic: one of :data:`pft.bus.keys.TOPICS`.
        size: payload size [bytes].
        cap: the cap [bytes].
    """

    def __init__(self, topic: str, size: int, cap: int) -> None:
        self.topic = topic
        self.size = size
        self.cap = cap
        super().__init__(f"{topic} payload of {size} bytes exceeds the cap of {cap} bytes")


class Interrupted(BusError):
    """A stop signal arrived inside :meth:`pft.bus.runtime.StopFlag.interrupting`.

    Attributes:
        signum: the signal number (0 when the flag was set without a signal).
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"stopped by signal {signum}")
