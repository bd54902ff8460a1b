"""Loops about an object: "carry the box once or twice around the bin", clockwise or not.

A scripted demonstrator for motions that are *about* an object without any key time on the
object: the operator grasps the box, carries it to a point at a radius of his choosing from
the bin, goes around the bin one to two times and releases the box somewhere on the loop. It is
written independently of :mod:`learner.demonstrators.sim2d` and shares none of its code or its
model of the human.

Scene (:func:`place_scene`), in region units (a 10 x 10 region): the bin uniform in
:data:`BIN_RANGE` per axis; the box at a distance uniform in :data:`BOX_DISTANCE` from the bin
at a uniform bearing; the effector's start uniform in the region, at least
:data:`START_CLEARANCE` from the box.

What varies from one demonstration to the next (:func:`demonstrate`):

- the loop radius, uniform in :data:`RADIUS_RANGE` (1.3-1.8), with a slow bulge of up to
  :data:`RADIUS_WOBBLE` of it along the loop;
- the entry bearing: the loop is entered at the bin's bearing from the box turned by an angle
  uniform in +-:data:`ENTRY_SPREAD` [rad];
- the number of turns, uniform in :data:`TURNS_RANGE` (1-2), so the box is released anywhere
  on the loop;
- the speed: a per-demonstration factor uniform in :data:`SPEED_RANGE` on the operator's
  nominal speed, and a slow random modulation along each movement;
- the operator: the two :data:`OPERATORS` differ in speed, reaction lag and noise.

The model of the hand (not minimum jerk): the operator's *intended* point runs along the
planned path with a raised-cosine speed profile (a quick start and stop, a cruise modulated at
random); the hand follows it as a critically damped second-order servo with the operator's
reaction time constant, integrated at the sample period, so corners are rounded and the hand
lags the intention; signal-dependent motor noise (Harris & Wolpert 1998) adds velocity noise
proportional to the hand's speed, and a physiological tremor adds a small sinusoid of 8-12 Hz.
The lagging hand cuts a little inside the intended circle at speed (by up to about 0.2 units
on the quicker operator).
Samples come at the operator's nominal rate with a small uniform jitter.

A demonstration, in order: reach the box (a bowed path, contact 0); hover 0.1-0.4 s; press
(contact 1) and hold 2-4 samples; carry to the loop's entry point and loop about the bin
(contact 1); hold 2-4 samples; release (contact 0 from the release sample on) and move the hand
0.3-1 units away in a random direction; rest 2-5 samples. The box keeps its offset to the hand
while held and stays where it was released.

Labels (:data:`MOTIONS`): ``loop_cw`` (clockwise, winding number about the bin between -1
and -2) and ``loop_ccw`` (counter-clockwise, +1 to +2). Everything is deterministic per seed:
:func:`generate` draws from ``numpy.random.default_rng([seed, SALT, motion_index])``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.errors import LearnerError

__all__ = [
    "MOTIONS",
    "OPERATORS",
    "LoopError",
    "Operator",
    "demonstrate",
    "generate",
    "place_scene",
    "winding_about",
    "write_set",
]

MOTIONS = ("loop_cw", "loop_ccw")
"""The motions: loops about the bin, clockwise and counter-clockwise."""

REGION_SIZE = 10.0
"""Side of the square region [units]."""

BIN_RANGE = (3.5, 6.5)
"""Range of either bin coordinate [units]."""

BOX_DISTANCE = (2.4, 3.4)
"""Range of the box's distance from the bin [units]."""

START_CLEARANCE = 1.5
"""Smallest distance of the effector's start from the box [units]."""

RADIUS_RANGE = (1.3, 1.8)
"""Range of the loop radius [units]."""

RADIUS_WOBBLE = 0.06
"""Largest relative bulge of the radius along the loop."""

ENTRY_SPREAD = 0.5
"""Largest turn of the entry bearing away from the box's bearing [rad]."""

TURNS_RANGE = (1.0, 2.0)
"""Range of the number of turns about the bin."""

SPEED_RANGE = (0.7, 1.4)
"""Range of the per-demonstration speed factor."""

SALT = 7103
"""Mixed into the seed so that these draws differ from other generators' for one seed."""


class LoopError(LearnerError):
    """The loop demonstrator was asked for something it cannot do."""


@dataclass(frozen=True)
class Operator:
    """How one simulated operator moves.

    Attributes:
        name: identifier.
        speed: nominal cruise speed of the intended point [units/s].
        lag: time constant of the hand's servo [s].
        noise: signal-dependent velocity noise, standard deviation per unit speed per sample.
        tremor: amplitude of the physiological tremor [units].
        rate: nominal sample rate [Hz].
    """

    name: str
    speed: float
    lag: float
    noise: float
    tremor: float
    rate: float


OPERATORS = (
    Operator("steady", speed=3.2, lag=0.05, noise=0.04, tremor=0.006, rate=50.0),
    Operator("hasty", speed=4.4, lag=0.08, noise=0.07, tremor=0.012, rate=40.0),
)
"""A steady operator and a quicker, noisier one."""


def _check_motion(motion: str) -> None:
    if motion not in MOTIONS:
        raise LoopError(f"unknown motion {motion!r}; available: {', '.join(MOTIONS)}")


def place_scene(rng: np.random.Generator) -> Environment:
    """Draw a scene: ``box`` and ``bin``, each shape (2,) [units] (module docstring)."""
    bin_ = rng.uniform(*BIN_RANGE, size=2)
    dist = rng.uniform(*BOX_DISTANCE)
    bearing = rng.uniform(-np.pi, np.pi)
    box = bin_ + dist * np.array([np.cos(bearing), np.sin(bearing)])
    return Environment(positions={"box": box, "bin": bin_})


def winding_about(points: FloatArray, center: FloatArray) -> float:
    """Signed number of turns of a path about a point (positive counter-clockwise).

    Args:
        points: the path, shape (n, 2).
        center: the point, shape (2,).

    Returns:
        The swept angle over 2 pi (not rounded).
    """
    rel = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    return float((ang[-1] - ang[0]) / (2 * np.pi))


class _Hand:
    """The hand: a critically damped servo on the intended point, with motor noise.

    The state is kept in Python floats: a demonstration has a few hundred samples of four
    servo sub-steps each, where numpy's per-call overhead would dominate.
    """

    _SUB_STEPS = 4

    def __init__(self, start: FloatArray, op: Operator, rng: np.random.Generator) -> None:
        self.op = op
        self.rng = rng
        self.x, self.y = float(start[0]), float(start[1])
        self.vx = self.vy = 0.0
        self.t = 0.0
        self.ts: list[float] = [0.0]
        self.xs: list[tuple[float, float]] = [(self.x, self.y)]
        self.cs: list[int] = [0]
        self.contact = 0

    @property
    def here(self) -> FloatArray:
        """The hand's position, shape (2,)."""
        return np.array([self.x, self.y])

    def _dt(self) -> float:
        return float(self.rng.uniform(0.95, 1.05) / self.op.rate)

    def _step(self, gx: float, gy: float) -> None:
        dt = self._dt()
        w = 1.0 / self.op.lag
        h = dt / self._SUB_STEPS
        x, y, vx, vy = self.x, self.y, self.vx, self.vy
        for _ in range(self._SUB_STEPS):  # semi-implicit Euler of x'' = w^2 (g - x) - 2 w x'
            vx += h * (w * w * (gx - x) - 2.0 * w * vx)
            vy += h * (w * w * (gy - y) - 2.0 * w * vy)
            x += h * vx
            y += h * vy
        sd = self.op.noise * float(np.hypot(vx, vy)) * dt
        nx, ny = self.rng.normal(0.0, 1.0, size=2)
        self.x, self.y, self.vx, self.vy = x + sd * nx, y + sd * ny, vx, vy
        self.t += dt
        self.ts.append(self.t)
        self.xs.append((self.x, self.y))
        self.cs.append(self.contact)

    def follow(self, path: FloatArray, speed: float) -> None:
        """Run the intended point along a polyline (k, 2) with a raised-cosine speed."""
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        length = float(arc[-1])
        if length <= 0.0:
            return
        ramp = min(0.25 * length, 0.18 * speed)  # distance to reach cruise speed
        mod_f = self.rng.uniform(0.3, 0.8)  # cycles per unit length of the speed modulation
        mod_a = self.rng.uniform(0.0, 0.25)
        mod_p = self.rng.uniform(0.0, 2 * np.pi)
        progress = [0.0]
        s = 0.0
        while s < length:
            gain = min(1.0, 0.15 + s / ramp, 0.15 + (length - s) / ramp)
            v = speed * gain * (1.0 + mod_a * np.sin(2 * np.pi * mod_f * s + mod_p))
            s = min(length, s + max(v, 0.05 * speed) / self.op.rate)
            progress.append(s)
        gx = np.interp(progress[1:], arc, path[:, 0])
        gy = np.interp(progress[1:], arc, path[:, 1])
        for a, b in zip(gx.tolist(), gy.tolist(), strict=True):
            self._step(a, b)
        self.settle(path[-1], 0.6 * self.op.lag)

    def settle(self, goal: FloatArray, duration: float) -> None:
        """Keep the intended point at ``goal`` for about ``duration`` [s]."""
        end = self.t + duration
        gx, gy = float(goal[0]), float(goal[1])
        while self.t < end:
            self._step(gx, gy)

    def hold(self, n: int) -> None:
        """Hold still (no servo motion) for ``n`` samples."""
        for _ in range(n):
            self.t += self._dt()
            self.ts.append(self.t)
            self.xs.append((self.x, self.y))
            self.cs.append(self.contact)
        self.vx = self.vy = 0.0


def _bowed(a: FloatArray, b: FloatArray, bow: float, k: int = 40) -> FloatArray:
    s = np.linspace(0.0, 1.0, k)[:, None]
    d = b - a
    normal = np.array([-d[1], d[0]])
    return np.asarray(a + s * d + bow * np.sin(np.pi * s) * normal, dtype=np.float64)


def _loop_path(
    center: FloatArray,
    entry_angle: float,
    radius: float,
    turns: float,
    direction: int,
    rng: np.random.Generator,
) -> FloatArray:
    k = max(int(120 * turns), 60)
    u = np.linspace(0.0, 1.0, k)
    th = entry_angle + direction * 2 * np.pi * turns * u
    wob = RADIUS_WOBBLE * rng.uniform(-1.0, 1.0)
    wob_f = rng.uniform(0.5, 1.5)
    r = radius * (1.0 + wob * np.sin(np.pi * wob_f * u * turns))
    return np.asarray(center + np.column_stack([r * np.cos(th), r * np.sin(th)]))


def _tremor(n: int, dt: float, amp: float, rng: np.random.Generator) -> FloatArray:
    t = np.arange(n) * dt
    f = rng.uniform(8.0, 12.0, size=2)
    ph = rng.uniform(0.0, 2 * np.pi, size=2)
    a = amp * rng.uniform(0.5, 1.0, size=2)
    return np.column_stack([a[i] * np.sin(2 * np.pi * f[i] * t + ph[i]) for i in range(2)])


def demonstrate(
    motion: str,
    env: Environment,
    op: Operator,
    rng: np.random.Generator,
    name: str = "",
    start: FloatArray | None = None,
) -> Demonstration:
    """Script one loop about the bin (module docstring).

    Args:
        motion: ``loop_cw`` or ``loop_ccw``.
        env: the scene (``box`` and ``bin``, shape (2,) each).
        op: the operator.
        rng: the random source (advanced).
        name: the demonstration's name (default ``motion``).
        start: the effector's start, shape (2,); drawn at random when None.

    Returns:
        A demonstration labelled ``motion`` with ``effector``, ``box`` and ``bin`` positions
        (shape (n, 2) each), times from 0 [s] and contact 0 -> 1 -> 0.

    Raises:
        LoopError: an unknown motion or a scene without box or bin.
    """
    _check_motion(motion)
    for key in ("box", "bin"):
        if key not in env.positions or np.asarray(env.positions[key]).shape != (2,):
            raise LoopError(f"the scene needs {key!r} as 2 numbers; it has {sorted(env.positions)}")
    box0 = np.asarray(env.positions["box"], dtype=float)
    bin_ = np.asarray(env.positions["bin"], dtype=float)
    if start is None:
        while True:
            start = rng.uniform(0.5, REGION_SIZE - 0.5, size=2)
            if np.linalg.norm(start - box0) >= START_CLEARANCE:
                break
    hand = _Hand(np.asarray(start, dtype=float), op, rng)
    pace = op.speed * rng.uniform(*SPEED_RANGE)
    # reach the box and press on it
    grasp = box0 + rng.normal(0.0, 0.04, size=2)
    hand.follow(_bowed(hand.here, grasp, rng.normal(0.0, 0.12)), pace)
    hand.settle(grasp, rng.uniform(0.1, 0.4))
    offset = box0 - hand.here
    i_press = len(hand.ts)
    hand.contact = 1
    hand.hold(int(rng.integers(2, 5)))
    # carry to the loop's entry, then go round the bin
    direction = -1 if motion == "loop_cw" else 1
    radius = rng.uniform(*RADIUS_RANGE)
    rel = hand.here - bin_
    entry_angle = float(np.arctan2(rel[1], rel[0])) + rng.uniform(-ENTRY_SPREAD, ENTRY_SPREAD)
    loop = _loop_path(bin_, entry_angle, radius, rng.uniform(*TURNS_RANGE), direction, rng)
    lead = _bowed(hand.here, loop[0], rng.normal(0.0, 0.08), k=20)
    hand.follow(np.vstack([lead, loop[1:]]), 0.8 * pace)
    hand.hold(int(rng.integers(2, 5)))
    i_release = len(hand.ts)
    hand.contact = 0
    away = rng.uniform(-np.pi, np.pi)
    retreat = hand.here + rng.uniform(0.3, 1.0) * np.array([np.cos(away), np.sin(away)])
    hand.follow(_bowed(hand.here, retreat, 0.0, k=10), pace)
    hand.hold(int(rng.integers(2, 6)))

    t = np.array(hand.ts)
    n = t.shape[0]
    eff = np.array(hand.xs) + _tremor(n, 1.0 / op.rate, op.tremor, rng)
    box = np.empty_like(eff)
    box[:i_press] = box0
    box[i_press:i_release] = eff[i_press:i_release] + offset
    box[i_release:] = box[i_release - 1]
    contact = np.zeros(n, dtype=np.int8)
    contact[i_press:i_release] = 1
    return Demonstration(
        name=name or motion,
        label=motion,
        t=t,
        positions={EFFECTOR: eff, "box": box, "bin": np.tile(bin_, (n, 1))},
        contact=contact,
    )


def generate(
    motion: str, n: int, seed: int, operators: Sequence[Operator] = OPERATORS
) -> list[Demonstration]:
    """Script ``n`` loops of ``motion``, each in a fresh random scene.

    Args:
        motion: ``loop_cw`` or ``loop_ccw``.
        n: number of demonstrations (>= 0).
        seed: random seed; the same (motion, n, seed) gives the same demonstrations, and the
            first k of n are the k of a shorter call.
        operators: the operators to choose from at random per demonstration.

    Returns:
        Demonstrations named ``<motion>_000``, ``<motion>_001``, ...

    Raises:
        LoopError: unknown motion, negative n or no operators.
    """
    _check_motion(motion)
    if n < 0:
        raise LoopError(f"number of demonstrations must be >= 0, got {n}")
    if not operators:
        raise LoopError("at least one operator is needed")
    rng = np.random.default_rng([seed, SALT, MOTIONS.index(motion)])
    out = []
    for k in range(n):
        op = operators[int(rng.integers(len(operators)))]
        env = place_scene(rng)
        out.append(demonstrate(motion, env, op, rng, name=f"{motion}_{k:03d}"))
    return out


def write_set(root: Path | str, motion: str, n: int, seed: int) -> list[Path]:
    """Generate ``n`` loops and write them as ``root/<motion>/<motion>_NNN.csv``.

    Returns:
        The written files, in order.
    """
    from learner.io.demo_files import write_demonstration

    folder = Path(root) / motion
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for demo in generate(motion, n, seed):
        path = folder / f"{demo.name}.csv"
        write_demonstration(path, demo)
        paths.append(path)
    return paths
