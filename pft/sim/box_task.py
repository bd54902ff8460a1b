"""The paper's ATHLETE experiment as a simulated 3D environment, with a scripted teleoperator.

Section V.C of Dong & Williams (ICRA 2011): "pick up a large box and move it to the top of a
platform", demonstrated five times through TRACK (a 1/8-scale passive replica of one limb) with
the box and platform placed differently each time. This module draws such scenes within reach of
the robot and scripts a human operator who demonstrates the task in them.

Positions are in the robot's world frame [m], z up, the ground at z = 0. The scene has two points
of interest: ``box``, the box's grasp point at its top centre (its z is the box height), and
``platform``, the platform's top centre; the effector at release is at
``platform + (0, 0, box_height)``.

- :func:`scene_for` and :func:`reach_for`: a robot's :class:`TaskScene` (sizes, placement sector,
  operator speeds) and :class:`Reach` (inverse kinematics of the tool limb).
- :func:`random_environment`: a scene the tool limb reaches along the operator's nominal path
  (:func:`nominal_path`, :func:`in_reach`).
- :func:`demonstrate`: one demonstration by the scripted teleoperator: reach above the box,
  descend, grasp, lift over the platform's edge, carry, place, release, retreat, with human
  strokes (:mod:`learner.demonstrators.strokes`).
- :func:`generate` and :func:`write_set`: a set of demonstrations, deterministic per seed
  (``numpy.random.default_rng([seed, SEED_SALT])``); :func:`peak_speed` measures one.

Placement rules, the operator's script and speeds, and the tube widths they give:
``docs/simulation.md``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.demonstrators.strokes import Recorder, carried_path, scene_points, tremor
from pft.errors import PftError

LABEL = "box_to_platform"
"""The motion label of the demonstrations (the folder name of the set)."""

MIN_DEMOS = 5
"""The fewest demonstrations :func:`generate` makes (the paper used 5)."""

MAX_DEMOS = 30
"""The most demonstrations :func:`generate` makes."""

IK_TOLERANCE = 2e-3
"""Largest tool-to-point distance at which an inverse-kinematics point counts as reached [m]."""

SEED_SALT = 3
"""Second entry of the seed sequence of :func:`generate` (distinct from the 2D simulator's)."""

_TREMOR_RHO = 0.85  # AR(1) coefficient per sample of the tremor
_JITTER = 0.1  # relative jitter of the sample period
_TIME_WARP = (
    0.2  # amplitude of a stroke's random time warp (learner.demonstrators.strokes.time_warp)
)


class BoxTaskError(PftError):
    """The 3D simulator was asked for something it cannot do."""


class UnknownScene(BoxTaskError):
    """No task scene is defined for this robot.

    Attributes:
        robot: the name asked for.
        available: robots with a scene.
    """

    def __init__(self, robot: str, available: Sequence[str]) -> None:
        self.robot = robot
        self.available = list(available)
        super().__init__(f"no box-to-platform scene for robot {robot!r}; available: {available}")


class NoReachableScene(BoxTaskError):
    """No scene within the robot's reach was found in the allowed number of draws.

    Attributes:
        robot: the robot.
        attempts: how many scenes were drawn.
    """

    def __init__(self, robot: str, attempts: int) -> None:
        self.robot = robot
        self.attempts = attempts
        super().__init__(
            f"no box-to-platform scene within reach of {robot!r} in {attempts} draws; "
            "widen TaskScene.radial/azimuth or lower ik_margin"
        )


@dataclass(frozen=True)
class TaskScene:
    """The geometry and the operator's style of the box-to-platform task for one robot.

    Attributes:
        robot: robot name for :func:`robot_models.load`.
        configuration: the robot's named configuration the task starts from.
        box_height: height of the box [m]; its grasp point is its top centre.
        box_half_size: half the side of the box's square footprint [m].
        platform_height: height of the platform's top [m].
        platform_half_size: half the side of the platform's square top [m].
        radial: range of the horizontal distance of box and platform from the tool limb's first
            joint axis [m].
        azimuth: largest angle between the limb's outward direction and the direction to the box
            or platform, seen from the limb's first joint axis [rad].
        separation: range of the horizontal distance between box and platform centres [m]
            (the least keeps their footprints apart, the most keeps a trial short).
        wheel_clearance: least horizontal distance of a footprint centre from a stance wheel [m].
        clearance: height of the carrying stroke above the higher of the box top and the place
            point [m].
        approach_height: height above the grasp point at which the descent to the box starts [m].
        retreat: height of the retreat after the release [m].
        speed: mean stroke speed of the operator [m/s].
        sample_period: nominal sample period of the recording [s].
        tremor: standard deviation of the hand tremor on the effector, per axis [m].
        start_sigma: standard deviation of the start about the tool's rest position [m].
        grasp_sigma: standard deviation of the aiming error at the grasp, per axis [m].
        place_sigma: standard deviation of the placement error, per horizontal axis [m].
        ik_margin: least distance of every joint from its limits in the reach check [rad].
        reach_margin: the reach check also reaches every point moved this far further out,
            away from the tool limb's first joint [m] (room to recover from a push outwards).
    """

    robot: str
    configuration: str
    box_height: float
    box_half_size: float
    platform_height: float
    platform_half_size: float
    radial: tuple[float, float]
    azimuth: float
    separation: tuple[float, float]
    wheel_clearance: float
    clearance: float
    approach_height: float
    retreat: float
    speed: float
    sample_period: float
    tremor: float
    start_sigma: float
    grasp_sigma: float
    place_sigma: float
    ik_margin: float
    reach_margin: float

    @property
    def place_offset(self) -> FloatArray:
        """Effector at release relative to the platform's top centre, shape (3,) [m]."""
        return np.array([0.0, 0.0, self.box_height])


SCENES: dict[str, TaskScene] = {
    "athlete": TaskScene(
        robot="athlete",
        configuration="manipulate",
        box_height=0.30,
        box_half_size=0.20,
        platform_height=0.40,
        platform_half_size=0.30,
        radial=(0.55, 1.25),
        azimuth=np.deg2rad(65.0),
        separation=(0.75, 1.3),
        wheel_clearance=0.70,
        clearance=0.12,
        approach_height=0.15,
        retreat=0.12,
        speed=0.07,
        sample_period=0.1,
        tremor=0.002,
        start_sigma=0.01,
        grasp_sigma=0.004,
        place_sigma=0.02,
        ik_margin=0.15,
        reach_margin=0.10,
    ),
    "panda": TaskScene(
        robot="panda",
        configuration="ready",
        box_height=0.06,
        box_half_size=0.03,
        platform_height=0.12,
        platform_half_size=0.06,
        radial=(0.35, 0.65),
        azimuth=np.deg2rad(70.0),
        separation=(0.20, 0.45),
        wheel_clearance=0.0,
        clearance=0.06,
        approach_height=0.06,
        retreat=0.05,
        speed=0.06,
        sample_period=0.1,
        tremor=0.001,
        start_sigma=0.005,
        grasp_sigma=0.002,
        place_sigma=0.008,
        ik_margin=0.15,
        reach_margin=0.04,
    ),
}
"""The task scene of every supported robot."""


def scene_for(robot: str) -> TaskScene:
    """The task scene of ``robot`` ("athlete" or "panda").

    Raises:
        UnknownScene: no scene for that robot.
    """
    if robot not in SCENES:
        raise UnknownScene(robot, sorted(SCENES))
    return SCENES[robot]


# --------------------------------------------------------------------------------------------
# reach


class Reach:
    """Position inverse kinematics of a robot's tool limb, the rest of the robot held still.

    Damped least squares on the joints between the base and the tool frame, with the joints kept
    ``margin`` inside their limits; the other joints and a floating base stay at the robot's
    named configuration.

    Args:
        scene: the task scene (robot and configuration).

    Attributes:
        robot: the robot model.
        q_home: the task configuration, shape (nq,).
        columns: joint indices of the tool limb (0..n_joints-1).
        home: the tool's rest position in the task configuration, shape (3,) [m].
        shoulder: the tool limb's first joint axis origin, shape (3,) [m].
        base: the chassis origin (the world origin for a fixed-base arm), shape (3,) [m].
        wheels: the stance wheels' centres, shape (n_stance, 3) [m].
    """

    def __init__(self, scene: TaskScene) -> None:
        from robot_models import Kinematics, load

        self.scene = scene
        self.robot = load(scene.robot)
        self.kin = Kinematics(self.robot)
        self.q_home = np.array(self.robot.configurations[scene.configuration], dtype=float)
        self.columns = self.robot.chain_joints(self.robot.tool_frame)
        sq, sv = self.robot.joint_slice_q, self.robot.joint_slice_v
        self._q_index = np.arange(sq.start, sq.stop)[self.columns]
        self._v_index = np.arange(sv.start, sv.stop)[self.columns]
        lim = self.robot.limits
        self.lower = np.asarray(lim.q_min, dtype=float)[self.columns] + scene.ik_margin
        self.upper = np.asarray(lim.q_max, dtype=float)[self.columns] - scene.ik_margin
        self.kin.update(self.q_home)
        self.home = np.array(self.kin.position(self.robot.tool_frame), dtype=float)
        shoulder_joint = self.robot.limits.names[self.columns[0]]
        self.shoulder = np.array(self.kin.position(shoulder_joint))
        self.base = np.array(self.q_home[:3] if self.robot.floating_base else np.zeros(3))
        self.wheels = np.array(
            [self.kin.position(f) for f in self.robot.stance_frames], dtype=float
        ).reshape(-1, 3)

    def tool(self, q: FloatArray) -> FloatArray:
        """Tool position at configuration ``q``, shape (3,) [m]."""
        self.kin.update(q)
        return np.array(self.kin.position(self.robot.tool_frame), dtype=float)

    def solve(
        self, target: FloatArray, q_start: FloatArray | None = None, iterations: int = 200
    ) -> tuple[FloatArray, float]:
        """Move the tool limb so that the tool reaches ``target``.

        Args:
            target: tool position [m], shape (3,).
            q_start: configuration to start from, shape (nq,); the home configuration if None.
            iterations: most damped-least-squares iterations.

        Returns:
            The configuration found, shape (nq,), and the remaining tool-to-target distance [m].
        """
        q = np.array(self.q_home if q_start is None else q_start, dtype=float)
        target = np.asarray(target, dtype=float)
        damping = 1e-2
        err = np.inf
        for _ in range(iterations):
            self.kin.update(q)
            e = target - np.asarray(self.kin.position(self.robot.tool_frame), dtype=float)
            err = float(np.linalg.norm(e))
            if err < 0.2 * IK_TOLERANCE:
                break
            jac = np.asarray(self.kin.jacobian(self.robot.tool_frame), dtype=float)
            jac = jac[:, self._v_index]
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(3), e)
            scale = max(1.0, float(np.max(np.abs(step))) / 0.2)
            q[self._q_index] = np.clip(q[self._q_index] + step / scale, self.lower, self.upper)
        self.kin.update(q)
        err = float(np.linalg.norm(target - np.asarray(self.kin.position(self.robot.tool_frame))))
        return q, err

    def reaches_path(self, points: FloatArray, spacing: float = 0.05) -> bool:
        """True when the tool follows the polyline ``points`` by continuation from home.

        Every checked point is also reached when moved :attr:`TaskScene.reach_margin` further
        out (away from the tool limb's first joint).

        Args:
            points: the polyline's vertices [m], shape (k, 3).
            spacing: largest distance between checked points along it [m].
        """
        q = self.q_home.copy()
        here = self.home
        margin = self.scene.reach_margin
        for p in np.asarray(points, dtype=float):
            n = max(1, int(np.ceil(np.linalg.norm(p - here) / spacing)))
            for s in np.linspace(1.0 / n, 1.0, n):
                point = here + s * (p - here)
                q, err = self.solve(point, q, iterations=60)
                if err > IK_TOLERANCE:
                    return False
                if margin > 0.0:
                    out = point - self.shoulder
                    out *= margin / max(float(np.linalg.norm(out)), 1e-9)
                    if self.solve(point + out, q, iterations=60)[1] > IK_TOLERANCE:
                        return False
            here = p
        return True


@functools.lru_cache(maxsize=4)
def reach_for(robot: str) -> Reach:
    """The (cached) inverse kinematics of ``robot``'s tool limb in its task configuration."""
    return Reach(scene_for(robot))


def nominal_path(env: Environment, scene: TaskScene, home: FloatArray) -> FloatArray:
    """The operator's path through a scene without the human variation, shape (8, 3) [m].

    Home, above the box, the grasp point, the carrying height above the box, the carrying
    height above the place point, the place point, the retreat point (and home first).
    """
    box, place = _box_and_place(env, scene)
    carry = max(box[2], place[2]) + scene.clearance
    return np.array(
        [
            home,
            box + _up(scene.approach_height),
            box,
            [box[0], box[1], carry],
            [place[0], place[1], carry],
            place,
            place + _up(scene.retreat),
        ]
    )


def in_reach(env: Environment, robot: str = "athlete") -> bool:
    """True when the tool limb reaches the operator's nominal path through ``env``.

    Args:
        env: a scene with ``box`` and ``platform``, shape (3,) each.
        robot: the robot ("athlete" or "panda").
    """
    reach = reach_for(robot)
    return reach.reaches_path(nominal_path(env, reach.scene, reach.home)[1:])


def random_environment(
    rng: np.random.Generator, robot: str = "athlete", max_attempts: int = 200
) -> Environment:
    """Draw a box-to-platform scene within reach of ``robot`` (rules in the module docstring).

    Args:
        rng: the random generator (advanced).
        robot: the robot ("athlete" or "panda").
        max_attempts: most scenes drawn before giving up.

    Returns:
        An environment with positions ``box`` (grasp point, top centre) and ``platform`` (top
        centre), shape (3,) each [m].

    Raises:
        NoReachableScene: no scene passed the reach check in ``max_attempts`` draws.
    """
    scene = scene_for(robot)
    reach = reach_for(robot)
    for _ in range(max_attempts):
        box_xy = _draw_footprint(rng, scene, reach)
        platform_xy = _draw_footprint(rng, scene, reach)
        apart = float(np.linalg.norm(box_xy - platform_xy))
        if not scene.separation[0] <= apart <= scene.separation[1]:
            continue
        env = Environment(
            positions={
                "box": np.array([box_xy[0], box_xy[1], scene.box_height]),
                "platform": np.array([platform_xy[0], platform_xy[1], scene.platform_height]),
            }
        )
        if reach.reaches_path(nominal_path(env, scene, reach.home)[1:]):
            return env
    raise NoReachableScene(robot, max_attempts)


def _draw_footprint(rng: np.random.Generator, scene: TaskScene, reach: Reach) -> FloatArray:
    """A footprint centre in the sector, clear of the stance wheels and the chassis."""
    c = reach.shoulder[:2]
    out = c - reach.base[:2]
    heading = float(np.arctan2(out[1], out[0])) if np.linalg.norm(out) > 1e-6 else 0.0
    chassis = float(np.linalg.norm(out))
    while True:
        lo, hi = scene.radial
        r = float(np.sqrt(rng.uniform(lo**2, hi**2)))  # uniform over the sector's area
        phi = heading + float(rng.uniform(-scene.azimuth, scene.azimuth))
        p = c + r * np.array([np.cos(phi), np.sin(phi)])
        if chassis > 0.0 and np.linalg.norm(p - reach.base[:2]) < chassis:
            continue
        if (
            reach.wheels.size
            and np.min(np.linalg.norm(reach.wheels[:, :2] - p, axis=1)) < scene.wheel_clearance
        ):
            continue
        return p


def _box_and_place(env: Environment, scene: TaskScene) -> tuple[FloatArray, FloatArray]:
    box, platform = scene_points(env, ("box", "platform"), 3, BoxTaskError)
    return box, platform + scene.place_offset


# --------------------------------------------------------------------------------------------
# the teleoperator


def _up(height: float) -> FloatArray:
    """The vector (0, 0, height), shape (3,) [m]."""
    return np.array([0.0, 0.0, float(height)])


def _lifted_path(
    a: FloatArray, b: FloatArray, bow: float, lift: float
) -> tuple[Callable[[FloatArray], FloatArray], float]:
    """A stroke from a to b, bowed and lifted in its middle.

    Returns the path (progress (k,) -> points (k, 3)) and its approximate length [m]. The bow is
    sideways (horizontal, perpendicular to the stroke) by ``bow`` times the horizontal length;
    the lift is ``lift`` [m] upwards.
    """
    d = b - a
    horizontal = np.array([-d[1], d[0], 0.0])
    side = horizontal if np.linalg.norm(horizontal) > 1e-9 else np.zeros(3)

    def path(s: FloatArray) -> FloatArray:
        hump = np.sin(np.pi * s)
        return a + np.outer(s, d) + np.outer(bow * hump, side) + np.outer(lift * hump, [0, 0, 1])

    pts = path(np.linspace(0.0, 1.0, 33))
    return path, float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def demonstrate(
    env: Environment,
    rng: np.random.Generator,
    robot: str = "athlete",
    name: str = LABEL,
) -> Demonstration:
    """Script one demonstration of the box-to-platform task in ``env``.

    Args:
        env: the scene (positions ``box`` and ``platform``, shape (3,) each [m]).
        rng: the random generator (advanced).
        robot: whose scene and rest position ("athlete" or "panda").
        name: the demonstration's name.

    Returns:
        A demonstration labelled :data:`LABEL` with positions of ``effector``, ``box`` and
        ``platform`` (each shape (n, 3) [m]), times from 0 [s] and contact 0 -> 1 -> 0.
    """
    scene = scene_for(robot)
    home = reach_for(robot).home
    box0, place = _box_and_place(env, scene)
    platform = np.asarray(env.positions["platform"], dtype=float)
    start = home + rng.normal(0.0, scene.start_sigma, size=3)
    rec = Recorder(start, scene.sample_period, _JITTER, _TIME_WARP, rng)

    def stroke(target: FloatArray, bow: float, lift: float, contact: int, slow: float) -> None:
        """A lifted stroke to ``target`` at ``slow`` times the operator's speed."""
        path, length = _lifted_path(rec.here.copy(), np.asarray(target, dtype=float), bow, lift)
        speed = scene.speed * slow * rng.uniform(0.8, 1.2)
        rec.stroke(path, float(rng.uniform(0.3, 0.6) + length / speed), contact)

    # 1-2: from rest, a curved lifted stroke to above the box
    above_box = box0 + _up(scene.approach_height) + np.r_[rng.normal(0, 0.02, 2), 0.0]
    stroke(above_box, rng.normal(0.0, 0.12), rng.uniform(0.3, 0.8) * scene.clearance, 0, 1.0)
    # 3: slow descent, hesitation with a small aiming correction, final approach
    grasp = box0 + rng.normal(0.0, scene.grasp_sigma, size=3)
    hover = grasp + _up(rng.uniform(0.2, 0.35) * scene.approach_height)
    stroke(hover + np.r_[rng.normal(0, 0.01, 2), 0.0], 0.0, 0.0, 0, 0.6)
    rec.dwell_for(float(rng.uniform(0.5, 1.5)), contact=0)
    stroke(hover, 0.0, 0.0, 0, 0.3)
    stroke(grasp, 0.0, 0.0, 0, 0.4)
    # 4: close the gripper and wait for it
    rec.dwell_for(float(rng.uniform(0.3, 0.6)), contact=0)
    i_grasp = len(rec.t)
    rec.dwell_for(float(rng.uniform(0.4, 0.8)), contact=1)
    # 5: lift the box over the platform's edge
    carry = max(box0[2], place[2]) + scene.clearance
    stroke(np.array([grasp[0], grasp[1], carry]), 0.0, 0.0, 1, 0.8)
    # 6: carry, descend onto the platform (imprecise placement)
    release = place + np.r_[rng.normal(0.0, scene.place_sigma, size=2), 0.0]
    release[2] += abs(rng.normal(0.0, 0.003))  # the box is set down, not pressed in
    release += grasp - box0  # the grip offset carries over
    stroke(
        np.array([release[0], release[1], carry]),
        rng.normal(0.0, 0.1),
        rng.uniform(0.2, 0.5) * scene.clearance,
        1,
        1.0,
    )
    stroke(release + _up(0.25 * scene.clearance), 0.0, 0.0, 1, 0.7)
    stroke(release, 0.0, 0.0, 1, 0.4)
    # 7: settle, release, retreat
    rec.dwell_for(float(rng.uniform(0.3, 0.7)), contact=1)
    i_release = len(rec.t)
    rec.dwell_for(float(rng.uniform(0.3, 0.6)), contact=0)
    stroke(release + _up(scene.retreat), 0.0, 0.0, 0, 0.8)
    rec.dwell_for(float(rng.uniform(0.2, 0.4)), contact=0)

    t = np.array(rec.t)
    n = t.shape[0]
    eff = np.array(rec.p) + tremor(n, 3, scene.tremor, _TREMOR_RHO, rng)
    box = carried_path(eff, box0, i_grasp, i_release)
    return Demonstration(
        name=name,
        label=LABEL,
        t=t,
        positions={EFFECTOR: eff, "box": box, "platform": np.tile(platform, (n, 1))},
        contact=np.array(rec.c, dtype=np.int8),
    )


def generate(n: int, seed: int, robot: str = "athlete") -> list[Demonstration]:
    """Script ``n`` demonstrations of the task, each in a fresh random scene within reach.

    Args:
        n: number of demonstrations, :data:`MIN_DEMOS` to :data:`MAX_DEMOS`.
        seed: random seed; the same (n, seed, robot) gives the same demonstrations.
        robot: the robot ("athlete" or "panda").

    Returns:
        Demonstrations named ``box_to_platform_000``, ``box_to_platform_001``, ...

    Raises:
        BoxTaskError: ``n`` out of range.
    """
    if not MIN_DEMOS <= n <= MAX_DEMOS:
        raise BoxTaskError(
            f"number of demonstrations must be in [{MIN_DEMOS}, {MAX_DEMOS}], got {n}"
        )
    scene_for(robot)
    rng = np.random.default_rng([seed, SEED_SALT])
    demos = []
    for k in range(n):
        env = random_environment(rng, robot)
        demos.append(demonstrate(env, rng, robot, name=f"{LABEL}_{k:03d}"))
    return demos


def write_set(root: Path | str, n: int, seed: int, robot: str = "athlete") -> list[Path]:
    """Generate ``n`` demonstrations and write them as ``root/box_to_platform/*.csv``.

    Args:
        root: the demonstration-set root (``DEMOS``); created if missing.
        n: number of demonstrations (see :func:`generate`).
        seed: random seed.
        robot: the robot.

    Returns:
        The written files, in order.
    """
    from learner.io.demo_files import write_demonstration

    folder = Path(root) / LABEL
    paths = []
    for demo in generate(n, seed, robot):
        path = folder / f"{demo.name}.csv"
        write_demonstration(path, demo)
        paths.append(path)
    return paths


def peak_speed(demo: Demonstration) -> float:
    """Largest effector speed between consecutive samples [m/s]."""
    d = np.linalg.norm(np.diff(demo.effector, axis=0), axis=1)
    return float(np.max(d / np.diff(demo.t)))
