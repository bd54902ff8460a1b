"""The key expressions of the bus and the payload cap of each topic.

:class:`Keys` names every key of one robot (``pft/<robot>/<topic>``, the liveliness tokens
``pft/alive/<robot>/<role>``) and rejects names that cannot be a key-expression chunk;
:data:`PAYLOAD_CAPS` bounds each topic's payload, which every receiver checks with
:func:`check_payload_size` before it decodes anything.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

from pft.bus.errors import InvalidName, PayloadTooLarge

PREFIX: Final = "pft"
"""First chunk of every key expression of the project."""

TOPICS: Final = ("tube", "environment", "state", "command", "status", "disturb", "sim", "pause")
"""The data topics under ``pft/<robot>/``."""

ROLES: Final = ("learner", "executor", "robot", "operator", "router", "demo")
"""Roles that declare a liveliness token ``pft/alive/<robot>/<role>``."""

_KiB: Final = 1024
_MiB: Final = 1024 * 1024

PAYLOAD_CAPS: Final[dict[str, int]] = {
    "tube": 16 * _MiB,
    "environment": 256 * _KiB,
    "state": 64 * _KiB,
    "command": 64 * _KiB,
    "status": 64 * _KiB,
    "disturb": 64 * _KiB,
    "sim": 64 * _KiB,
    "pause": 1 * _KiB,
}
"""Largest accepted payload per topic [bytes] (how they were sized: ``docs/bus.md``)."""

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot.

    Attributes:
        robot: robot name, e.g. "athlete".
    """

    robot: str

    def __post_init__(self) -> None:
        if not _NAME.match(self.robot):
            raise InvalidName("robot", self.robot)

    def topic(self, name: str) -> str:
        """Key expression ``pft/<robot>/<name>`` of one of :data:`TOPICS`."""
        if name not in TOPICS:
            raise InvalidName("topic", name, TOPICS)
        return f"{PREFIX}/{self.robot}/{name}"

    @property
    def tube(self) -> str:
        """``pft/<robot>/tube``."""
        return self.topic("tube")

    @property
    def environment(self) -> str:
        """``pft/<robot>/environment``."""
        return self.topic("environment")

    @property
    def state(self) -> str:
        """``pft/<robot>/state``."""
        return self.topic("state")

    @property
    def command(self) -> str:
        """``pft/<robot>/command``."""
        return self.topic("command")

    @property
    def status(self) -> str:
        """``pft/<robot>/status``."""
        return self.topic("status")

    @property
    def disturb(self) -> str:
        """``pft/<robot>/disturb``."""
        return self.topic("disturb")

    @property
    def sim(self) -> str:
        """``pft/<robot>/sim``: facts of the simulated robot (not on a real robot)."""
        return self.topic("sim")

    @property
    def pause(self) -> str:
        """``pft/<robot>/pause``: pause or resume the executor (``pft.pause/1``)."""
        return self.topic("pause")

    def alive(self, role: str) -> str:
        """Liveliness key ``pft/alive/<robot>/<role>`` of one of :data:`ROLES`."""
        if role not in ROLES:
            raise InvalidName("role", role, ROLES)
        return f"{PREFIX}/alive/{self.robot}/{role}"

    @property
    def alive_all(self) -> str:
        """Liveliness key expression matching every role of this robot."""
        return f"{PREFIX}/alive/{self.robot}/*"


def check_payload_size(topic: str, size: int) -> None:
    """Raise :class:`PayloadTooLarge` when ``size`` [bytes] exceeds the cap of ``topic``.

    Raises:
        InvalidName: ``topic`` is not one of :data:`TOPICS`.
        PayloadTooLarge: the payload is over the cap.
    """
    cap = PAYLOAD_CAPS.get(topic)
    if cap is None:
        raise InvalidName("topic", topic, TOPICS)
    if size > cap:
        raise PayloadTooLarge(topic, size, cap)
