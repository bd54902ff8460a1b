"""What ``pft demo`` runs (:class:`DemoSettings`) and how it fails (:class:`DemoError`).

Shared by the demo (:mod:`pft.demo`) and its report (:mod:`pft.demo_report`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from pft.errors import PftError
from pft.ros2.topics import Ros2Settings


class DemoError(PftError):
    """The demo could not run (a process did not start, the bus did not come up, ...)."""


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs.

    Attributes:
        out: output folder (created; the previous report and figures are replaced).
        robot: the robot: a shipped robot's name ("athlete") or a robot file (``FILE.toml``);
            the loaded robot's ``name`` is the chunk of the keys the demo watches.
        seed: seed of the demonstrations and of the scene.
        n_demos: number of demonstrations (5 to 30).
        time_scale: the simulation runs at most this many times faster than real time.
        dt: control period [s] of simulated time.
        push_at: tube progress in [0, 1] after which the push starts.
        push_target: Mahalanobis distance the push drives the tool to (the tube's boundary is
            at sqrt(chi2_3(0.95)) = 2.80).
        push_speed: joint speed of the push, as a fraction of the pushed joints' velocity
            limits (see ``pft.demo._shove``).
        push_slice: duration of one push message [s].
        max_push_time: longest the push lasts [s] of simulated time.
        recover_within: the push counts as recovered when the tool is back inside the tube
            within this long after the push ended [s] of simulated time.
        timeout: wall-clock limit of the run, start-up included [s]; ``math.inf``: none, the
            run ends with the task (``pft demo --external`` without ``--timeout``).
        startup_timeout: wall-clock limit for every process to declare its liveliness [s].
        progress: show a progress bar on stderr.
        external: start nothing; join the bus of ``run_demo``'s options instead.
        ros2: run the learner, the simulated robot and the executor with ``--ros2`` and these
            settings (docs/ros2.md), or None.
    """

    out: Path = Path("demo_out")
    robot: str = "athlete"
    seed: int = 3
    n_demos: int = 5
    time_scale: float = 2.5
    dt: float = 0.02
    push_at: float = 0.4
    push_target: float = 4.0
    push_speed: float = 1.0
    push_slice: float = 0.1
    max_push_time: float = 2.0
    recover_within: float = 5.0
    timeout: float = 58.0
    startup_timeout: float = 25.0
    progress: bool = True
    external: bool = False
    ros2: Ros2Settings | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.push_at <= 1.0:
            raise DemoError(f"push_at must be in [0, 1], got {self.push_at}")
        for name in (
            "time_scale",
            "dt",
            "push_target",
            "push_speed",
            "push_slice",
            "max_push_time",
            "recover_within",
            "timeout",
            "startup_timeout",
        ):
            value = getattr(self, name)
            no_limit = name == "timeout" and value == math.inf  # run until the task ends
            if not ((math.isfinite(value) or no_limit) and value > 0):
                raise DemoError(f"{name} must be a positive number, got {value}")
