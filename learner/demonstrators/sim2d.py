"""The paper's two-dimensional simulated environment and scripted mouse demonstrators.

Section V.A of Dong & Williams (ICRA 2011): a 10 x 10 region holds a box, a bin and a mark ``x``
fixed at (5, 5). A user moves the mouse (the effector), presses the button over the box to grasp
it, drags it and releases it. This module replaces the human with scripted demonstrators that move
the way a person moves a mouse, so that the paper's experiments can be re-run deterministically.

Scene placement (:func:`place_scene`), in region units:

- Table I motions (``to_bin``, ``left_one``, ``to_x``): box and bin centres uniform in
  ``[1.5, 8.5]^2`` (:data:`PLACE_MARGIN` from every edge), at least :data:`MIN_SEPARATION` = 2.5
  apart, and the box at least :data:`X_CLEARANCE` = 1.5 from the mark x (so "move the box to x"
  is a real stroke). The box target of ``left_one`` is then at x >= 0.5, inside the region.
- Encircle motions: the bin uniform in ``[3.5, 6.5]^2`` and the box at a distance uniform in
  [1.5, 2.5] from the bin at a uniform angle, so that the circle around the bin fits inside the
  region, except that the box starts at least :data:`ENCIRCLE_MIN_CHORD` = 2 from its set-down
  point (below the bin, see below): the tube maker scales and rotates the carry by the chord
  from grasp to release, which has no direction when the two nearly coincide.
- The effector starts uniform in ``[0.5, 9.5]^2``, at least 1.5 from the box.

A demonstration, in order (contact is 0 unless stated):

1. a fast curved stroke from the start to a pre-grasp point 0.2-0.5 short of the box;
2. a slow final approach to the grasp point, which is the box centre plus an aiming error of
   standard deviation :data:`GRASP_SIGMA` = 0.05 per axis (clipped to stay on the box);
3. a dwell of 2-6 samples before pressing (the hesitation of a person aiming at a small target);
4. the button is pressed (contact 1 from here) and the hand holds still for 1-3 samples; the
   box keeps its offset to the effector while held;
5. the carrying stroke to the release point; the box is set down at the intended target plus a
   scatter of standard deviation :data:`RELEASE_SIGMA` = 0.1 per axis;
6. a settle of 1-3 samples, the release (contact 0 from the release sample on), and a dwell of
   2-5 samples after it.

Intended box targets (:func:`box_target`): ``to_bin`` the bin centre; ``left_one`` the box's
initial centre plus (-1, 0); ``to_x`` the mark (5, 5); ``encircle_cw`` / ``encircle_ccw``
:data:`ENCIRCLE_RELEASE_OFFSET` = (0, -2) from the bin, i.e. the box is always set down on the
bin's lower side, which makes "effector relative to the bin at release" a consistent, learnable
motion variable. The encircling stroke is a spiral about the bin from the grasp point to the
release point that makes one full turn and then goes on to the release side: its swept angle is
one full turn plus the directed angle from grasp to release in the motion's sense, so the box's
winding number about the bin lies between 1 and 2 (negative clockwise, positive
counter-clockwise); with the chord rule above it lies in about [1.15, 1.85]. The swept angle
is a continuous function of where the box starts, so demonstrations from similar scenes are
similar (a rule such as "the nearest whole turn" would jump by a full turn somewhere).

Mouse-like movement: every stroke follows a minimum-jerk progress profile along a path bowed
sideways by a user-specific random fraction of its length, with a random monotone time warp
(uneven speed) and a stroke duration that grows with length and varies at random; the sample
period jitters around the user's nominal period; an AR(1) tremor is added to the effector. Two
users (the paper had two), :data:`USERS`, differ in speed, bow and tremor; each demonstration is
made by one of them chosen at random. Measured on 200 demonstrations per motion: 85-370
samples (medians 133 ``left_one``, 160 ``to_x``, 181 ``to_bin``, about 215 encircle), 3-5 s.

Everything is deterministic per seed: :func:`generate` draws from
``numpy.random.default_rng([seed, motion_index])``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.demonstrators.strokes import Recorder, carried_path, scene_points, tremor
from learner.errors import LearnerError

REGION_SIZE = 10.0
"""Side of the square region [units]; positions lie in [0, 10]^2."""

X_MARK = (5.0, 5.0)
"""The fixed mark x [units]."""

MOTIONS = ("to_bin", "left_one", "to_x", "encircle_cw", "encircle_ccw")
"""Motions the scripted demonstrators know."""

TABLE1_MOTIONS = ("to_bin", "left_one", "to_x")
"""The three motions of the paper's Table I."""

PLACE_MARGIN = 1.5
"""Minimum distance of box and bin centres from the region's edges (Table I motions) [units]."""

MIN_SEPARATION = 2.5
"""Minimum distance between the box and bin centres (Table I motions) [units]."""

X_CLEARANCE = 1.5
"""Minimum distance of the box from the mark x (Table I motions) [units]."""

START_MARGIN = 0.5
"""Minimum distance of the effector's start from the edges [units]."""

START_CLEARANCE = 1.5
"""Minimum distance of the effector's start from the box [units]."""

BOX_HALF_SIZE = 0.25
"""Half the side of the square box [units]: the press must land on the box."""

GRASP_SIGMA = 0.05
"""Standard deviation of the aiming error at the grasp, per axis [units]."""

RELEASE_SIGMA = 0.1
"""Standard deviation of the box's set-down point about the intended target, per axis [units]."""

LEFT_ONE_DISPLACEMENT = (-1.0, 0.0)
"""Displacement of the box in ``left_one`` [units]."""

ENCIRCLE_RELEASE_OFFSET = (0.0, -2.0)
"""Where the encircle motions set the box down, relative to the bin [units]."""

ENCIRCLE_BIN_RANGE = (3.5, 6.5)
"""Range of either bin coordinate in encircle scenes [units]."""

ENCIRCLE_BOX_DISTANCE = (1.5, 2.5)
"""Range of the box's distance from the bin in encircle scenes [units]."""

ENCIRCLE_MIN_CHORD = 2.0
"""Smallest distance of the box's start from its encircle set-down point [units]."""

PATH_MARGIN = 0.4
"""Strokes are flattened (bow shrunk) until they stay this far inside the region [units]."""


class SimulationError(LearnerError):
    """The 2D simulator was asked for something it cannot do."""


class UnknownMotion(SimulationError):
    """The motion name is not one the scripted demonstrators know.

    Attributes:
        motion: the name asked for.
        available: the known motions.
    """

    def __init__(self, motion: str, available: Sequence[str] = MOTIONS) -> None:
        self.motion = motion
        self.available = list(available)
        super().__init__(f"unknown motion {motion!r}; available: {', '.join(self.available)}")


@dataclass(frozen=True)
class UserStyle:
    """How one simulated user moves the mouse.

    Attributes:
        name: identifier.
        speed: mean stroke speed [units/s].
        bow_mean: mean sideways bow of a stroke, as a fraction of its length (signed: a user
            tends to curve to one side).
        bow_sd: standard deviation of the bow fraction.
        tremor: standard deviation of the AR(1) hand tremor [units].
        sample_period: nominal mouse sample period [s].
        jitter: relative jitter of the sample period (uniform in [-jitter, +jitter]).
    """

    name: str
    speed: float
    bow_mean: float
    bow_sd: float
    tremor: float
    sample_period: float
    jitter: float


USERS = (
    UserStyle("user_a", speed=4.0, bow_mean=0.06, bow_sd=0.06, tremor=0.010,
              sample_period=0.021, jitter=0.35),
    UserStyle("user_b", speed=2.6, bow_mean=-0.08, bow_sd=0.08, tremor=0.022,
              sample_period=0.026, jitter=0.35),
)  # fmt: skip
"""The two simulated users: a quick steady one and a slower, shakier one."""

_TREMOR_RHO = 0.8  # AR(1) coefficient per sample of the tremor
_TIME_WARP = (
    0.25  # amplitude of a stroke's random time warp (learner.demonstrators.strokes.time_warp)
)


def check_motion(motion: str) -> None:
    """Raise :class:`UnknownMotion` unless ``motion`` is one of :data:`MOTIONS`."""
    if motion not in MOTIONS:
        raise UnknownMotion(motion)


def place_scene(motion: str, rng: np.random.Generator) -> Environment:
    """Draw a random scene for ``motion`` (placement rules in the module docstring).

    Args:
        motion: one of :data:`MOTIONS`.
        rng: the random generator (advanced).

    Returns:
        The environment with positions ``box``, ``bin`` and ``x``, each shape (2,).
    """
    check_motion(motion)
    x = np.array(X_MARK)
    if motion.startswith("encircle"):
        lo, hi = ENCIRCLE_BIN_RANGE
        bin_ = rng.uniform(lo, hi, size=2)
        release = bin_ + np.array(ENCIRCLE_RELEASE_OFFSET)
        while True:
            r = rng.uniform(*ENCIRCLE_BOX_DISTANCE)
            phi = rng.uniform(-np.pi, np.pi)
            box = bin_ + r * np.array([np.cos(phi), np.sin(phi)])
            if np.linalg.norm(box - release) >= ENCIRCLE_MIN_CHORD:
                break
    else:
        lo, hi = PLACE_MARGIN, REGION_SIZE - PLACE_MARGIN
        while True:
            box = rng.uniform(lo, hi, size=2)
            bin_ = rng.uniform(lo, hi, size=2)
            if (
                np.linalg.norm(box - bin_) >= MIN_SEPARATION
                and np.linalg.norm(box - x) >= X_CLEARANCE
            ):
                break
    return Environment(positions={"box": box, "bin": bin_, "x": x})


def box_target(motion: str, env: Environment) -> FloatArray:
    """The intended set-down point of the box, shape (2,) [units].

    Args:
        motion: one of :data:`MOTIONS`.
        env: the scene at the start (positions ``box``, ``bin``, ``x``).

    Returns:
        Bin centre (``to_bin``), box + (-1, 0) (``left_one``), x (``to_x``), or bin +
        :data:`ENCIRCLE_RELEASE_OFFSET` (encircle motions).
    """
    check_motion(motion)
    _check_scene(env)
    p = env.positions
    if motion == "to_bin":
        return np.array(p["bin"], dtype=float)
    if motion == "left_one":
        return np.asarray(p["box"], dtype=float) + np.array(LEFT_ONE_DISPLACEMENT)
    if motion == "to_x":
        return np.array(p["x"], dtype=float)
    return np.asarray(p["bin"], dtype=float) + np.array(ENCIRCLE_RELEASE_OFFSET)


def winding_number(points: FloatArray, center: FloatArray) -> float:
    """Signed number of turns a polyline makes about a point (positive counter-clockwise).

    Args:
        points: the path, shape (n, 2).
        center: the point wound about, shape (2,).

    Returns:
        The total swept angle divided by 2 pi (not rounded).
    """
    pts = np.asarray(points, dtype=float)
    c = np.asarray(center, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or c.shape != (2,):
        raise SimulationError(
            f"winding_number needs points (n, 2) and center (2,), got {pts.shape} and {c.shape}"
        )
    rel = pts - c
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    d = np.diff(ang)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return float(d.sum() / (2 * np.pi))


def _check_scene(env: Environment) -> None:
    scene_points(env, ("box", "bin", "x"), 2, SimulationError)


def _duration(length: float, speed: float, rng: np.random.Generator) -> float:
    """Stroke duration [s]: a reaction part plus length over a randomly varied speed."""
    return float(0.3 + length / (speed * rng.uniform(0.75, 1.3)))


def _bowed_path(a: FloatArray, b: FloatArray, bow: float) -> Callable[[FloatArray], FloatArray]:
    """A path from a to b bowed sideways by ``bow`` times its length at its middle."""
    d = b - a
    normal = np.array([-d[1], d[0]])

    def path(s: FloatArray) -> FloatArray:
        return a + np.outer(s, d) + np.outer(bow * np.sin(np.pi * s), normal)

    return path


def _inside(path: Callable[[FloatArray], FloatArray]) -> bool:
    pts = path(np.linspace(0.0, 1.0, 41))
    return bool(np.all(pts >= PATH_MARGIN) and np.all(pts <= REGION_SIZE - PATH_MARGIN))


def _bowed_stroke(
    rec: Recorder,
    user: UserStyle,
    target: FloatArray,
    bow: float,
    contact: int,
    speed_factor: float = 1.0,
) -> None:
    a = rec.here.copy()
    path = _bowed_path(a, target, bow)
    while not _inside(path) and abs(bow) > 1e-3:
        bow *= 0.5
        path = _bowed_path(a, target, bow)
    length = float(np.linalg.norm(target - a)) * (1.0 + 2.0 * bow**2)
    rec.stroke(path, _duration(length, user.speed * speed_factor, rec.rng), contact)


def _spiral_stroke(
    rec: Recorder,
    user: UserStyle,
    center: FloatArray,
    target: FloatArray,
    direction: int,
    contact: int,
) -> None:
    """Carry about ``center`` from here to ``target``, turning in ``direction`` (+1 = CCW)."""
    a = rec.here.copy()
    ra, rb = a - center, target - center
    r0, r1 = float(np.hypot(*ra)), float(np.hypot(*rb))
    th0, th1 = float(np.arctan2(ra[1], ra[0])), float(np.arctan2(rb[1], rb[0]))
    sweep = direction * ((direction * (th1 - th0)) % (2 * np.pi) + 2 * np.pi)
    wobble = rec.rng.uniform(-0.15, 0.15)  # the radius bulges or sags a little mid-way

    def path(s: FloatArray) -> FloatArray:
        r = r0 + (r1 - r0) * s + wobble * np.sin(np.pi * s)
        th = th0 + sweep * s
        return center + np.column_stack([r * np.cos(th), r * np.sin(th)])

    length = abs(sweep) * 0.5 * (r0 + r1)
    rec.stroke(path, _duration(length, user.speed * 2.4, rec.rng), contact)


def _random_start(box: FloatArray, rng: np.random.Generator) -> FloatArray:
    while True:
        p = rng.uniform(START_MARGIN, REGION_SIZE - START_MARGIN, size=2)
        if np.linalg.norm(p - box) >= START_CLEARANCE:
            return p


def demonstrate(
    motion: str,
    env: Environment,
    user: UserStyle,
    rng: np.random.Generator,
    name: str = "",
    start: FloatArray | None = None,
) -> Demonstration:
    """Script one demonstration of ``motion`` in scene ``env`` by ``user``.

    Args:
        motion: one of :data:`MOTIONS`.
        env: the scene (positions ``box``, ``bin``, ``x``, each shape (2,)).
        user: the demonstrator's style.
        rng: the random generator (advanced).
        name: the demonstration's name (default ``motion``).
        start: the effector's start, shape (2,); drawn at random when None.

    Returns:
        A demonstration labelled ``motion`` with positions of ``effector``, ``box``, ``bin``
        and ``x`` (each shape (n, 2)), times from 0 [s] and contact 0 -> 1 -> 0.
    """
    check_motion(motion)
    _check_scene(env)
    box0 = np.asarray(env.positions["box"], dtype=float)
    bin_ = np.asarray(env.positions["bin"], dtype=float)
    xm = np.asarray(env.positions["x"], dtype=float)
    e0 = _random_start(box0, rng) if start is None else np.asarray(start, dtype=float)
    rec = Recorder(e0, user.sample_period, user.jitter, _TIME_WARP, rng)

    def bow() -> float:
        return float(rng.normal(user.bow_mean, user.bow_sd))

    # 1-2: approach with a fast stroke to a pre-grasp point, then a slow final correction
    grasp = box0 + np.clip(rng.normal(0.0, GRASP_SIGMA, size=2), -0.8 * BOX_HALF_SIZE,
                           0.8 * BOX_HALF_SIZE)  # fmt: skip
    toward = grasp - e0
    u = toward / np.linalg.norm(toward)
    pre = grasp - u * rng.uniform(0.2, 0.5) + np.array([-u[1], u[0]]) * rng.normal(0.0, 0.05)
    _bowed_stroke(rec, user, pre, bow(), contact=0)
    final = _bowed_path(rec.here.copy(), grasp, 0.3 * bow())
    rec.stroke(final, float(rng.uniform(0.3, 0.6)), contact=0)
    # 3-4: hesitate, press, hold still for a moment
    rec.dwell(int(rng.integers(2, 7)), contact=0)
    i_press = len(rec.t)
    rec.dwell(int(rng.integers(1, 4)), contact=1)
    # 5: carry to the release point (box target + scatter, shifted by the grasp offset)
    offset = box0 - grasp
    release = box_target(motion, env) + rng.normal(0.0, RELEASE_SIGMA, size=2) - offset
    if motion.startswith("encircle"):
        _spiral_stroke(rec, user, bin_, release, +1 if motion == "encircle_ccw" else -1, contact=1)
    else:
        _bowed_stroke(rec, user, release, bow(), contact=1, speed_factor=0.85)
    # 6: settle, release, rest
    rec.dwell(int(rng.integers(1, 4)), contact=1)
    i_release = len(rec.t)
    rec.dwell(int(rng.integers(2, 6)), contact=0)

    t = np.array(rec.t)
    n = len(t)
    eff = np.array(rec.p) + tremor(n, 2, user.tremor, _TREMOR_RHO, rng)
    box = carried_path(eff, box0, i_press, i_release)  # the box keeps its grip offset
    contact = np.array(rec.c, dtype=np.int8)
    return Demonstration(
        name=name or motion,
        label=motion,
        t=t,
        positions={
            EFFECTOR: eff,
            "box": box,
            "bin": np.tile(bin_, (n, 1)),
            "x": np.tile(xm, (n, 1)),
        },
        contact=contact,
    )


def generate(
    motion: str, n: int, seed: int, users: Sequence[UserStyle] = USERS
) -> list[Demonstration]:
    """Script ``n`` demonstrations of ``motion``, each in a fresh random scene.

    Args:
        motion: one of :data:`MOTIONS`.
        n: number of demonstrations (>= 0).
        seed: random seed; the same (motion, n, seed) gives the same demonstrations, and the
            first k of n are the k of a shorter call.
        users: the user styles to choose from at random per demonstration.

    Returns:
        Demonstrations named ``<motion>_000``, ``<motion>_001``, ...
    """
    check_motion(motion)
    if n < 0:
        raise SimulationError(f"number of demonstrations must be >= 0, got {n}")
    if not users:
        raise SimulationError("at least one user style is needed")
    rng = np.random.default_rng([seed, MOTIONS.index(motion)])
    demos = []
    for k in range(n):
        user = users[int(rng.integers(len(users)))]
        env = place_scene(motion, rng)
        demos.append(demonstrate(motion, env, user, rng, name=f"{motion}_{k:03d}"))
    return demos


def write_set(root: Path | str, motion: str, n: int, seed: int) -> list[Path]:
    """Generate ``n`` demonstrations and write them as ``root/<motion>/<motion>_NNN.csv``.

    Args:
        root: the demonstration-set root (``DEMOS``); created if missing.
        motion: one of :data:`MOTIONS`.
        n: number of demonstrations.
        seed: random seed (see :func:`generate`).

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
