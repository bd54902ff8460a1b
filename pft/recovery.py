"""The disturbance-recovery harness: the box-to-platform task, pushed at random, many times.

:func:`run` runs :attr:`RecoveryConfig.trials` trials (:func:`run_trial`, in worker processes
when :attr:`RecoveryConfig.jobs` > 1); :func:`summarize` groups their measures
(:class:`TrialResult`) by push size class or push kind, :func:`check_targets` compares them
with the harness's targets (:data:`TARGETS`) and :func:`report` is the JSON report of a run.
``pft recovery`` and ``benchmarks/bench_recovery.py`` run it.

One trial: a new random scene within the robot's reach; the tube learned for it from the seed's
demonstrations; the simulated plant (:class:`pft.sim.plant.Plant`) at the robot's task
configuration with the scene's box and platform, and the executor
(:class:`executor.controller.Executor`) closing the loop every ``ExecutorConfig.dt``; at most
one push, of a random size class (:data:`SIZE_CLASSES`) and kind (:data:`KINDS`), in a random
direction, starting at a random progress along the tube (:attr:`RecoveryConfig.push_window`).
The trial ends when the executor reports ``done`` with the gripper open, or at
:attr:`RecoveryConfig.timeout_factor` times the tube's duration plus
:attr:`RecoveryConfig.timeout_margin`.

The harness's targets, over all the trials of a run (200 by default):

- recovered within :data:`RECOVERY_HORIZON` (2 s) of the push's end: at least 99 % of the
  trials (a trial without a push counts as recovered);
- joint-limit excess of the plant's joints and of the commands: at most 1e-6 rad;
- stance-wheel drift: at most 5 mm;
- unhandled failures (an exception raised by the executor): none;
- box on the platform at the end: at least 98 % of the trials;
- no tick outside the tube before a push (``undisturbed_inside``).

How pushes are sized, what a trial measures and why: ``docs/recovery.md``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from executor.config import ExecutorConfig
from executor.errors import ExecutorError
from executor.state import Status
from pft.errors import PftError
from pft.sim.disturbance import ChassisPush, Disturbance, JointImpulse, ToolForce, to_dict
from pft.sim.plant import Plant, PlantConfig
from robot_models import FloatArray, Robot

BoolArray = NDArray[np.bool_]

SIZE_CLASSES: Final[dict[str, tuple[float, float]]] = {
    "none": (0.0, 0.0),
    "small": (1.5, 2.5),
    "medium": (3.5, 5.0),
    "large": (5.8, 8.0),
}
"""Target Mahalanobis distance range of each push size class (``none``: no push)."""

PUSH_STRENGTH: Final[dict[str, float]] = {"none": 0.0, "small": 0.3, "medium": 0.6, "large": 1.0}
"""Slice magnitude of each size class, as a fraction of the full slice (:class:`_Pusher`; why
the smaller classes push more weakly: ``docs/recovery.md``)."""

KINDS: Final = ("joint_impulse", "tool_force", "chassis_push")
"""Push kinds drawn by the harness (``chassis_push`` only for a floating base)."""

LARGE_KINDS: Final = ("joint_impulse", "tool_force")
"""Push kinds of the ``large`` class: no chassis push, which is drawn in the ``small`` and
``medium`` classes only (it cannot throw the tool three standard deviations out of the tube:
``docs/recovery.md``)."""

TARGETS: Final[dict[str, float]] = {
    "recovered_within_2s": 0.99,
    "max_limit_excess": 1e-6,
    "max_wheel_drift": 0.005,
    "unhandled_failures": 0,
    "box_on_platform": 0.98,
}
"""The harness's targets for a run (the module docstring), compared with the ``"all"`` row
of :func:`summarize` by :func:`check_targets`: ``recovered_within_2s`` and ``box_on_platform``
are the least fractions of trials, ``max_limit_excess`` [rad], ``max_wheel_drift`` [m] and
``unhandled_failures`` (a count) the most allowed."""

PUSH_STOP_TIME: Final = 0.5
"""A push sets no joint moving faster than its acceleration limit can stop it within this
[s] (:func:`push_speeds`)."""

SIMULATION_DEADLINE_MS = 1000.0
"""The executor's tick deadline in the harness [ms] (it runs in simulated time, see
:func:`default_configs`)."""

SETTLE_TIME = 1.0
"""A tool that leaves the tube within this long after a push ended was thrown out by the push
(the pushed joints are still braking); one that leaves later is counted as
``outside_after_recovery`` [s]."""

RECOVERY_HORIZON = 2.0
"""A push counts as recovered in time when the tool is back inside within this [s]."""


class RecoveryError(PftError):
    """The harness was configured wrongly (trial count, robot, window, ...)."""


@dataclass(frozen=True)
class RecoveryConfig:
    """What the harness runs.

    Attributes:
        robot: the robot: a built-in name (:func:`robot_models.available`) or a robot file's
            path (a string ending in ``.toml``).
        trials: number of trials, >= 1.
        seed: random seed of the demonstrations and of every trial.
        n_demos: demonstrations the tubes are learned from (5 to 30; the paper used 5).
        classes: size classes to draw from, uniformly (names of :data:`SIZE_CLASSES`).
        push_window: range of tube progress [0, 1] at which a push starts.
        push_slice: duration of one push slice [s].
        max_push_time: longest a push lasts [s].
        force_factor: tool-force admittance rate of the most affected joint, in units of its
            velocity limit.
        chassis_factor: stance-leg rate of a chassis push at its most loaded joint, in units of
            that joint's velocity limit (< 1: the legs must still carry it).
        timeout_factor: a trial stops at this times the tube's duration plus
            ``timeout_margin``.
        timeout_margin: extra time for the approach and the end of a trial [s].
        jobs: worker processes (1 runs in this process).
        executor: the executor's configuration; None for the robot's default
            (:func:`default_configs`).
        plant: the plant's configuration; None for the robot's default.
    """

    robot: str = "athlete"
    trials: int = 200
    seed: int = 0
    n_demos: int = 5
    classes: tuple[str, ...] = ("none", "small", "medium", "large")
    push_window: tuple[float, float] = (0.1, 0.85)
    push_slice: float = 0.1
    max_push_time: float = 2.0
    force_factor: float = 2.5
    chassis_factor: float = 0.5
    timeout_factor: float = 2.0
    timeout_margin: float = 30.0
    jobs: int = 1
    executor: ExecutorConfig | None = None
    plant: PlantConfig | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or not self.robot:
            raise RecoveryError(f"robot must be a robot name or a robot file, got {self.robot!r}")
        executor, plant = default_configs(self.robot)
        if self.executor is None:
            object.__setattr__(self, "executor", executor)
        if self.plant is None:
            object.__setattr__(self, "plant", plant)
        if not 5 <= self.n_demos <= 30:
            raise RecoveryError(f"n_demos must be in [5, 30], got {self.n_demos}")
        if self.trials < 1:
            raise RecoveryError(f"trials must be >= 1, got {self.trials}")
        if self.jobs < 1:
            raise RecoveryError(f"jobs must be >= 1, got {self.jobs}")
        unknown = [c for c in self.classes if c not in SIZE_CLASSES]
        if unknown or not self.classes:
            raise RecoveryError(
                f"size classes {list(self.classes)} must be a non-empty subset of "
                f"{sorted(SIZE_CLASSES)}"
            )
        lo, hi = self.push_window
        if not 0.0 <= lo <= hi <= 1.0:
            raise RecoveryError(f"push_window must satisfy 0 <= lo <= hi <= 1, got {lo}, {hi}")
        for name in ("push_slice", "max_push_time", "force_factor", "chassis_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise RecoveryError(f"{name} must be > 0, got {value}")
        if self.chassis_factor >= 1.0:
            raise RecoveryError(f"chassis_factor must be < 1, got {self.chassis_factor}")
        if not (self.timeout_factor >= 1.0 and self.timeout_margin >= 0.0):
            raise RecoveryError(
                f"timeout_factor must be >= 1 and timeout_margin >= 0, got "
                f"{self.timeout_factor}, {self.timeout_margin}"
            )

    @property
    def executor_config(self) -> ExecutorConfig:
        """The executor's configuration in use."""
        if self.executor is None:  # pragma: no cover - set in __post_init__
            raise RecoveryError("executor configuration missing")
        return self.executor

    @property
    def plant_config(self) -> PlantConfig:
        """The plant's configuration in use."""
        if self.plant is None:  # pragma: no cover - set in __post_init__
            raise RecoveryError("plant configuration missing")
        return self.plant


def default_configs(robot: str) -> tuple[ExecutorConfig, PlantConfig]:
    """The executor and plant configurations the harness uses for ``robot`` by default.

    Both follow from the robot's task scene (:func:`pft.sim.box_task.scene_for`), which scales
    with the tool's reach: the gripper's capture range (:attr:`PlantConfig.grasp_tolerance`)
    equals the executor's grasp tolerance, a quarter of the box's half side, so a grasp the
    executor allows always catches the box (5 cm for ATHLETE's 0.4 m box); the box is placed
    when let go within a third of the platform's half side of its centre, at most half the
    box's height above its top and a tenth of it below (:class:`~pft.sim.box_task.TaskScene`).

    The harness runs in simulated time: the plant waits for every command, so a tick that
    takes long on a busy machine changes nothing in the simulation. The executor's real-time
    deadline (:attr:`ExecutorConfig.deadline_ms`) is therefore :data:`SIMULATION_DEADLINE_MS`
    here, and the measured tick times are reported instead (their budget is the benchmark's
    business); everything else is the executor's default.

    Raises:
        robot_models.RobotModelError: the robot cannot be loaded (unknown name, bad file).
    """
    from pft.sim import box_task

    scene = box_task.scene_for(robot)
    executor = ExecutorConfig(
        grasp_tolerance=scene.grasp_tolerance, deadline_ms=SIMULATION_DEADLINE_MS
    )
    return executor, box_task.plant_config(scene)


@dataclass
class TrialResult:
    """What one trial measured (times in seconds of simulated time, distances in metres).

    Attributes:
        index: trial number.
        size: push size class.
        kind: push kind, or None without a push.
        target: the push's target Mahalanobis distance (0 without a push).
        push_start: simulated time the push started, or None.
        push_duration: how long the push acted [s] (0 without a push).
        peak_mahalanobis: the largest Mahalanobis distance from the push's start until the tool
            is back inside (or :data:`SETTLE_TIME` after the push when it never left; NaN
            without a push).
        recovered: the tool was back inside the tube after the push (True without a push).
        recovery_time: from the push's end to the first tick inside the tube [s] (0 when it
            never left; NaN when it never came back).
        undisturbed_outside: ticks outside the tube while tracking before any push (in a trial
            without a push: all of its ticks after the approach).
        outside_after_recovery: ticks outside the tube after the push's excursion was over.
        re_exits: times the tool left the tube again after the push's excursion was over (the
            spells those ticks fall into).
        tracking_ticks: ticks after the approach.
        max_limit_excess: largest joint position excess of the plant and the commands [rad].
        max_command_excess: largest command position excess [rad].
        max_wheel_drift: largest stance-wheel drift [m].
        decelerating_ticks: ticks the executor reported ``decelerating`` (handled failures).
        unreachable: the executor reported the tube unreachable.
        exception: an exception the executor raised (unhandled failure), or None.
        final_mode: the executor's last mode.
        box_state: the box's final state ("platform" when it reached the platform).
        sim_time: simulated duration [s].
        wall_time: wall-clock duration of the trial, learning included [s].
        ticks: control ticks run.
        tick_ms_median: median executor tick time [ms].
        tick_ms_max: largest executor tick time [ms].
        push: the JSON of the first slice of the push, or None.
    """

    index: int
    size: str
    kind: str | None
    target: float
    push_start: float | None = None
    push_duration: float = 0.0
    peak_mahalanobis: float = math.nan
    recovered: bool = True
    recovery_time: float = 0.0
    undisturbed_outside: int = 0
    outside_after_recovery: int = 0
    re_exits: int = 0
    tracking_ticks: int = 0
    max_limit_excess: float = 0.0
    max_command_excess: float = 0.0
    max_wheel_drift: float = 0.0
    decelerating_ticks: int = 0
    unreachable: bool = False
    exception: str | None = None
    final_mode: str = "idle"
    box_state: str = "ground"
    sim_time: float = 0.0
    wall_time: float = 0.0
    ticks: int = 0
    tick_ms_median: float = 0.0
    tick_ms_max: float = 0.0
    push: dict[str, Any] | None = None

    @property
    def box_placed(self) -> bool:
        """True when the box ended on the platform."""
        return self.box_state == "platform"

    @property
    def reached_target(self) -> bool:
        """True when the push threw the tool at least to its target distance.

        A push that the executor absorbs stops short of it after
        :attr:`RecoveryConfig.max_push_time`.
        """
        return self.kind is not None and self.peak_mahalanobis >= self.target

    @property
    def recovered_in_time(self) -> bool:
        """True when recovered within :data:`RECOVERY_HORIZON` of the push's end."""
        return self.recovered and self.recovery_time <= RECOVERY_HORIZON


# --------------------------------------------------------------------------------------------
# one trial


class Context:
    """Everything a worker builds once: the robot, its task scene, the demonstrations.

    Args:
        config: the harness configuration.
    """

    def __init__(self, config: RecoveryConfig) -> None:
        from pft.sim import box_task

        self.config = config
        self.scene = box_task.scene_for(config.robot)
        self.robot = box_task.reach_for(config.robot).robot  # read-only after load: shared
        self.q0 = np.array(self.robot.configurations[self.scene.configuration], dtype=float)
        self.demos = box_task.generate(config.n_demos, config.seed, config.robot)
        self.boundary = math.sqrt(float(chi2.ppf(config.executor_config.alpha, 3)))
        names = list(self.robot.limits.names)
        self.tool_joints = [names[c] for c in self.robot.chain_joints(self.robot.tool_frame)]
        self.kinds = tuple(k for k in KINDS if k != "chassis_push" or self.robot.stance_frames)


_CONTEXT: Context | None = None


def _init_worker(config: RecoveryConfig) -> None:
    global _CONTEXT
    _CONTEXT = Context(config)


def _worker(index: int) -> TrialResult:
    if _CONTEXT is None:  # pragma: no cover - set by the pool initializer
        raise RecoveryError("worker used before its initializer ran")
    return run_trial(_CONTEXT, index)


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    while True:
        u = rng.normal(size=n)
        norm = float(np.linalg.norm(u))
        if norm > 1e-6:
            return u / norm


class _Pusher:
    """Makes the slices of one push, sized at the moment each slice starts.

    Every push has a random direction (3D for a tool force, horizontal for a chassis push). A
    joint impulse pushes one to three random tool-limb joints (all of them in the ``large``
    class, or the other joints would hold the tool), each in the sense that moves the tool
    along the direction, at ``strength`` times its push speed (:func:`push_speeds`); a tool
    force and a chassis push are sized by the push speeds too.

    A slice leaves out a joint that its impulse would carry past a position limit before the
    servo could stop it (:func:`impulse_overruns`): on a real robot that joint meets its hard
    stop, which the plant does not model (why: ``docs/recovery.md``).
    """

    def __init__(
        self,
        ctx: Context,
        kind: str,
        rng: np.random.Generator,
        strength: float = 1.0,
        all_joints: bool = False,
    ) -> None:
        self.ctx = ctx
        self.kind = kind
        self.strength = strength
        self.direction = _unit(rng, 3)
        self.joints: tuple[str, ...] = ()
        if kind == "joint_impulse":
            n = len(ctx.tool_joints)
            k = n if all_joints else int(rng.integers(1, min(3, n) + 1))
            picks = np.arange(n) if all_joints else np.sort(rng.choice(n, size=k, replace=False))
            self.joints = tuple(ctx.tool_joints[int(i)] for i in picks)
        elif kind == "chassis_push":
            d = _unit(rng, 2)
            self.direction = np.array([d[0], d[1], 0.0])

    def slice(self, plant: Plant) -> Disturbance:
        cfg = self.ctx.config
        v_max = push_speeds(self.ctx.robot)
        if self.kind == "joint_impulse":
            names = list(self.ctx.robot.limits.names)
            idx = [names.index(j) for j in self.joints]
            sense = np.sign(plant.tool_force_rates(self.direction)[idx])
            sense[sense == 0.0] = 1.0
            dv = self.strength * sense * v_max[idx]
            dv[impulse_overruns(plant, idx, dv)] = 0.0
            return JointImpulse(joints=self.joints, delta_v=tuple(float(x) for x in dv))
        if self.kind == "tool_force":
            rate = plant.tool_force_rates(self.direction)
            peak = float(np.max(np.abs(rate) / v_max))
            f = self.strength * cfg.force_factor / max(peak, 1e-12) * self.direction
            return ToolForce(force=(float(f[0]), float(f[1]), float(f[2])), duration=cfg.push_slice)
        rate = plant.chassis_push_rates(self.direction, np.zeros(3))
        peak = float(np.max(np.abs(rate) / v_max))
        v = self.strength * cfg.chassis_factor / max(peak, 1e-12) * self.direction
        return ChassisPush(
            linear=(float(v[0]), float(v[1]), 0.0), angular=(0.0, 0.0, 0.0), duration=cfg.push_slice
        )


def push_speeds(robot: Robot) -> FloatArray:
    """The joint speeds a push is sized by: ``min(v_max, a_max * PUSH_STOP_TIME)`` [rad/s], (n,).

    A push sets a joint moving at most as fast as its acceleration limit can stop it within
    :data:`PUSH_STOP_TIME`: ATHLETE's and the Panda's velocity limits (every joint's
    ``v_max / a_max`` is at most 0.5 s), less for joints whose velocity limit is high for
    their acceleration (a UR's 3.15 rad/s at 5 rad/s^2; why: ``docs/recovery.md``).
    """
    lim = robot.limits
    out: FloatArray = np.minimum(np.asarray(lim.v_max), PUSH_STOP_TIME * np.asarray(lim.a_max))
    return out


def impulse_overruns(plant: Plant, joints: Sequence[int], delta_v: FloatArray) -> BoolArray:
    """Which joints an impulse would carry past a position limit before their servos stop them.

    A joint moving at ``v`` (its measured velocity plus the impulse, within the velocity
    limit) travels ``v |v| / (2 a_max) + tau v`` before it stops: braking at its acceleration
    limit behind the servo's lag ``tau`` (:attr:`PlantConfig.tau`).

    Args:
        plant: the plant (its state now).
        joints: indices of the pushed joints into the robot's joints, shape (k,).
        delta_v: their impulses [rad/s], shape (k,).

    Returns:
        Shape (k,): True where that travel ends beyond the limit the joint moves towards.
    """
    robot = plant.robot
    lim = robot.limits
    idx = np.asarray(joints, dtype=np.int64)
    state = plant.state
    q = state.q[robot.joint_slice_q][idx]
    v_max = np.asarray(lim.v_max)[idx]
    v = np.clip(state.v[robot.joint_slice_v][idx] + np.asarray(delta_v), -v_max, v_max)
    travel = v * (np.abs(v) / (2.0 * np.asarray(lim.a_max)[idx]) + plant.config.tau)
    end = q + travel
    up = (v > 0.0) & (end > np.asarray(lim.q_max)[idx])
    down = (v < 0.0) & (end < np.asarray(lim.q_min)[idx])
    out: BoolArray = up | down
    return out


def run_trial(
    ctx: Context, index: int, on_tick: Callable[[Plant, Status, bool], None] | None = None
) -> TrialResult:
    """Run trial ``index`` of the harness (see the module docstring).

    Args:
        ctx: the worker's context (robot, scene, demonstrations, configuration).
        index: the trial number; with the seed it fixes the scene and the push.
        on_tick: called after every executor tick with the plant (before it steps), the
            executor's status and whether a push is acting (for tracing a trial).

    Returns:
        The trial's measures.
    """
    from executor.controller import Executor
    from learner.construction import learn_pft
    from pft.sim import box_task
    from pft.tubes import tube_spec

    wall0 = time.perf_counter()
    cfg = ctx.config
    rng = np.random.default_rng([cfg.seed, 11, index])
    size = str(cfg.classes[int(rng.integers(len(cfg.classes)))])
    kinds = [k for k in ctx.kinds if size != "large" or k in LARGE_KINDS]
    kind = None if size == "none" else str(kinds[int(rng.integers(len(kinds)))])
    lo, hi = SIZE_CLASSES[size]
    target = float(rng.uniform(lo, hi)) if kind else 0.0
    progress_at = float(rng.uniform(*cfg.push_window))
    env = box_task.random_environment(rng, cfg.robot)
    pusher = _Pusher(ctx, kind, rng, PUSH_STRENGTH[size], size == "large") if kind else None

    tube = learn_pft(ctx.demos, env)
    plant = Plant(
        ctx.robot,
        ctx.q0,
        cfg.plant_config,
        box=env.positions["box"],
        platform=env.positions["platform"],
        box_height=ctx.scene.box_height,
        ground=ctx.scene.support_height,
    )
    executor = Executor(ctx.robot, tube_spec(tube), cfg.executor_config)
    dt = cfg.executor_config.dt
    t_end = cfg.timeout_factor * tube.duration + cfg.timeout_margin

    result = TrialResult(index=index, size=size, kind=kind, target=target)
    tick_ms: list[float] = []
    push_started: float | None = None
    push_ended: float | None = None
    back_at: float | None = None
    settled = False  # the push's excursion is over (back inside, or never left)
    next_slice = 0.0
    peak = -math.inf
    left = False
    was_inside = True
    status = None
    state = plant.state
    while plant.time < t_end:
        try:
            command, status = executor.step(state)
        except ExecutorError as exc:
            result.exception = f"{type(exc).__name__}: {exc}"
            break
        now = plant.time
        result.ticks += 1
        tick_ms.append(float(status.tick_time_ms))
        d = float(status.mahalanobis)
        if status.mode == "decelerating":
            result.decelerating_ticks += 1
        elif status.mode == "unreachable":
            result.unreachable = True
        if status.mode in ("tracking", "recovering", "done"):
            result.tracking_ticks += 1
            if push_started is None and not status.inside:
                result.undisturbed_outside += 1
        if pusher is not None:
            if (
                push_started is None
                and status.mode == "tracking"
                and (status.progress >= progress_at)
            ):
                push_started = next_slice = now
                result.push_start = now
            if push_started is not None and not settled and math.isfinite(d):
                peak = max(peak, d)
                left = left or not status.inside
            if push_started is not None and push_ended is None:
                if (math.isfinite(d) and d >= target) or now - push_started >= cfg.max_push_time:
                    push_ended = now
                    result.push_duration = now - push_started
                elif now >= next_slice - 1e-9:
                    push = pusher.slice(plant)
                    result.push = result.push or to_dict(push)
                    plant.apply(push)
                    next_slice = now + cfg.push_slice
            if push_ended is not None and not settled:
                if left and status.inside:
                    back_at, settled = now, True
                elif not left and now - push_ended >= SETTLE_TIME:
                    settled = True
            elif settled and not status.inside:
                result.outside_after_recovery += 1
                result.re_exits += int(was_inside)
            was_inside = status.inside
        if on_tick is not None:
            on_tick(plant, status, push_started is not None and push_ended is None)
        over = pusher is None or push_ended is not None
        if status.mode == "done" and not command.gripper_closed and over:
            break
        state = plant.step(command, dt)

    if pusher is not None:
        result.peak_mahalanobis = peak if math.isfinite(peak) else math.nan
        if push_ended is None:  # never pushed (or the trial ended mid-push)
            result.recovered = False
            result.recovery_time = math.nan
        elif left and back_at is None:
            result.recovered = False
            result.recovery_time = math.nan
        elif back_at is not None:
            result.recovery_time = back_at - push_ended
    m = plant.metrics
    result.max_command_excess = m.max_command_excess
    result.max_limit_excess = max(m.max_position_excess, m.max_command_excess)
    result.max_wheel_drift = m.max_wheel_drift
    result.final_mode = "idle" if status is None else str(status.mode)
    result.box_state = plant.box_state
    result.sim_time = plant.time
    result.wall_time = time.perf_counter() - wall0
    if tick_ms:
        result.tick_ms_median = float(np.median(tick_ms))
        result.tick_ms_max = float(np.max(tick_ms))
    return result


# --------------------------------------------------------------------------------------------
# many trials


def run(
    config: RecoveryConfig, progress: Callable[[int, int], None] | None = None
) -> list[TrialResult]:
    """Run every trial of ``config``, in parallel when ``config.jobs > 1``.

    Args:
        config: the harness configuration.
        progress: called as ``progress(done, total)`` after every trial.

    Returns:
        The trials' results, in trial order.
    """
    results: list[TrialResult] = []
    if config.jobs == 1:
        ctx = Context(config)
        for i in range(config.trials):
            results.append(run_trial(ctx, i))
            if progress is not None:
                progress(len(results), config.trials)
        return results
    with ProcessPoolExecutor(
        max_workers=min(config.jobs, config.trials),
        initializer=_init_worker,
        initargs=(config,),
    ) as pool:
        futures = [pool.submit(_worker, i) for i in range(config.trials)]
        for fut in as_completed(futures):
            results.append(fut.result())
            if progress is not None:
                progress(len(results), config.trials)
    return sorted(results, key=lambda r: r.index)


def _stats(values: Sequence[float]) -> tuple[float, float]:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return math.nan, math.nan
    return float(np.median(finite)), float(np.max(finite))


def summarize(results: Sequence[TrialResult], by: str = "size") -> dict[str, dict[str, Any]]:
    """Group trial results by push size class or push kind (plus ``"all"``).

    Args:
        results: the trials.
        by: ``"size"`` (rows ``none``, ``small``, ``medium``, ``large``) or ``"kind"`` (rows
            ``none`` and the push kinds).

    Returns:
        row -> {trials, recovered, recovered_within_2s (fractions), recovery_time_median,
        recovery_time_max [s], reached_target (fraction of pushes that threw the tool to
        their target distance), peak_mahalanobis_min / median / max, max_limit_excess [rad],
        max_wheel_drift [m], decelerating_ticks, unhandled_failures, box_on_platform
        (fraction), undisturbed_outside and outside_after_recovery (ticks), re_exits (spells
        outside after recovery) and re_exit_trials (trials with one or more)}.
    """
    if by not in ("size", "kind"):
        raise RecoveryError(f"summaries are by 'size' or 'kind', not {by!r}")
    groups: dict[str, list[TrialResult]] = {}
    for r in results:
        groups.setdefault(r.size if by == "size" else (r.kind or "none"), []).append(r)
    names = SIZE_CLASSES if by == "size" else ("none", *KINDS)
    order = [c for c in names if c in groups]
    out: dict[str, dict[str, Any]] = {}
    for name, rs in [(c, groups[c]) for c in order] + [("all", list(results))]:
        n = len(rs)
        pushed = [r for r in rs if r.kind is not None]
        med, mx = _stats([r.recovery_time for r in pushed])
        peaks = [r.peak_mahalanobis for r in pushed if math.isfinite(r.peak_mahalanobis)]
        out[name] = {
            "trials": n,
            "recovered": sum(r.recovered for r in rs) / n if n else math.nan,
            "recovered_within_2s": sum(r.recovered_in_time for r in rs) / n if n else math.nan,
            "recovery_time_median": med,
            "recovery_time_max": mx,
            "reached_target": (
                sum(r.reached_target for r in pushed) / len(pushed) if pushed else math.nan
            ),
            "peak_mahalanobis_min": float(np.min(peaks)) if peaks else math.nan,
            "peak_mahalanobis_median": float(np.median(peaks)) if peaks else math.nan,
            "peak_mahalanobis_max": float(np.max(peaks)) if peaks else math.nan,
            "max_limit_excess": max((r.max_limit_excess for r in rs), default=0.0),
            "max_wheel_drift": max((r.max_wheel_drift for r in rs), default=0.0),
            "decelerating_ticks": sum(r.decelerating_ticks for r in rs),
            "unhandled_failures": sum(r.exception is not None for r in rs),
            "box_on_platform": sum(r.box_placed for r in rs) / n if n else math.nan,
            "undisturbed_outside": sum(r.undisturbed_outside for r in rs),
            "outside_after_recovery": sum(r.outside_after_recovery for r in rs),
            "re_exits": sum(r.re_exits for r in rs),
            "re_exit_trials": sum(r.re_exits > 0 for r in rs),
        }
    return out


def check_targets(summary: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """Compare the ``"all"`` row of :func:`summarize` with :data:`TARGETS`.

    Returns:
        target name -> met, plus ``undisturbed_inside`` (no tick outside the tube before a push).
    """
    a = summary["all"]
    return {
        "recovered_within_2s": a["recovered_within_2s"] >= TARGETS["recovered_within_2s"],
        "max_limit_excess": a["max_limit_excess"] <= TARGETS["max_limit_excess"],
        "max_wheel_drift": a["max_wheel_drift"] <= TARGETS["max_wheel_drift"],
        "unhandled_failures": a["unhandled_failures"] <= TARGETS["unhandled_failures"],
        "box_on_platform": a["box_on_platform"] >= TARGETS["box_on_platform"],
        "undisturbed_inside": a["undisturbed_outside"] == 0,
    }


TABLE_HEADER: Final = (
    "push",
    "trials",
    "recovered",
    "<=2s",
    "t_rec med [s]",
    "t_rec max [s]",
    "reached",
    "peak d min",
    "peak d med",
    "limit excess",
    "wheel drift [mm]",
    "decel ticks",
    "unhandled",
    "box placed",
    "outside undist.",
    "outside after",
    "re-exits (trials)",
)
"""Columns of :func:`table_rows`."""


def table_rows(summary: dict[str, dict[str, Any]]) -> list[list[object]]:
    """One printable row per size class of :func:`summarize` (plus ``all``)."""
    rows: list[list[object]] = []
    for name, s in summary.items():
        rows.append(
            [
                name,
                s["trials"],
                f"{100 * s['recovered']:.1f} %",
                f"{100 * s['recovered_within_2s']:.1f} %",
                _num(s["recovery_time_median"]),
                _num(s["recovery_time_max"]),
                "-"
                if not math.isfinite(s["reached_target"])
                else f"{100 * s['reached_target']:.0f} %",
                _num(s["peak_mahalanobis_min"]),
                _num(s["peak_mahalanobis_median"]),
                f"{s['max_limit_excess']:.2e}",
                f"{1e3 * s['max_wheel_drift']:.3f}",
                s["decelerating_ticks"],
                s["unhandled_failures"],
                f"{100 * s['box_on_platform']:.1f} %",
                s["undisturbed_outside"],
                s["outside_after_recovery"],
                f"{s['re_exits']} ({s['re_exit_trials']})",
            ]
        )
    return rows


def _num(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.2f}"


def report(
    config: RecoveryConfig, results: Sequence[TrialResult], wall_time: float
) -> dict[str, Any]:
    """The JSON report of a run: configuration, summary, targets, every trial."""
    from pft.sim import box_task

    summary = summarize(results)
    scene = box_task.scene_for(config.robot)

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return clean(
        {
            "schema": "pft.recovery/1",
            "config": {
                "robot": config.robot,
                "trials": config.trials,
                "seed": config.seed,
                "n_demos": config.n_demos,
                "classes": list(config.classes),
                "size_classes": {c: list(SIZE_CLASSES[c]) for c in config.classes},
                "push_window": list(config.push_window),
                "push_slice": config.push_slice,
                "max_push_time": config.max_push_time,
                "jobs": config.jobs,
                "executor": asdict(config.executor_config),
                "plant": asdict(config.plant_config),
            },
            "scene": asdict(scene),
            "wall_time_s": wall_time,
            "cpu_count": os.cpu_count(),
            "summary": summary,
            "summary_by_kind": summarize(results, by="kind"),
            "targets": {k: TARGETS.get(k) for k in check_targets(summary)},
            "targets_met": check_targets(summary),
            "trials": [
                asdict(r) | {"box_placed": r.box_placed, "reached_target": r.reached_target}
                for r in results
            ],
        }
    )
