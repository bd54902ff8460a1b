"""The paper's ATHLETE experiment as a simulated 3D environment, with a scripted teleoperator.

Section V.C of Dong & Williams (ICRA 2011): "pick up a large box and move it to the top of a
platform", demonstrated five times through TRACK (a 1/8-scale passive replica of one limb) with
the box and platform placed differently each time. This module draws such scenes within reach of
any robot and scripts a human operator who demonstrates the task in them.

Positions are in the robot's world frame [m], z up. The box and the platform stand on the task
surface at height :attr:`TaskScene.support_height` (the ground under the robot, or a support
when the ground is out of comfortable reach). The scene has two points of interest: ``box``,
the box's grasp point at its top centre, and ``platform``, the platform's top centre; the
effector at release is at ``platform + (0, 0, box_height)``.

- :func:`scene_for` and :func:`reach_for`: a robot's :class:`TaskScene` (sizes, task surface,
  placement sector, operator speeds), derived from the robot model by scaling ATHLETE's scene
  with the tool's reach, and its :class:`Reach` (inverse kinematics of the tool chain);
  :func:`reach_map` (which of the sector's columns the tool reaches) picks the task surface;
  :func:`plant_config` gives the plant the scene's box tolerances.
- :func:`random_environment`: a scene the tool chain reaches along the operator's nominal path
  (:func:`nominal_path`, :func:`in_reach`).
- :func:`demonstrate`: one demonstration by the scripted teleoperator: reach above the box,
  descend, grasp, lift over the platform's edge, carry, place, release, retreat, with human
  strokes (:mod:`learner.demonstrators.strokes`).
- :func:`generate` and :func:`write_set`: a set of demonstrations, deterministic per seed
  (``numpy.random.default_rng([seed, SEED_SALT])``); :func:`peak_speed` measures one.

A robot is named as :func:`robot_models.load` takes it: a built-in name or a robot file's path
(a string ending in ``.toml``). How the scene scales (the formulas), the placement rules, the
operator's script and speeds, and the tube widths they give: ``docs/simulation.md``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from learner.demonstration import EFFECTOR, Demonstration, Environment, FloatArray
from learner.demonstrators.strokes import Recorder, carried_path, scene_points, tremor
from pft.errors import PftError

if TYPE_CHECKING:
    from pft.sim.plant import PlantConfig
    from robot_models import Robot

LABEL = "box_to_platform"
"""The motion label of the demonstrations (the folder name of the set)."""

MIN_DEMOS = 5
"""The fewest demonstrations :func:`generate` makes (the paper used 5)."""

MAX_DEMOS = 30
"""The most demonstrations :func:`generate` makes."""

IK_TOLERANCE = 2e-3
"""Largest tool-to-point distance at which an inverse-kinematics point counts as reached [m]."""

IK_MARGIN = 0.15
"""Least distance of every joint from its limits in the reach measure and check [rad]."""

AZIMUTH = float(np.deg2rad(65.0))
"""Largest angle between the tool chain's outward direction and a footprint [rad]."""

SAMPLE_PERIOD = 0.1
"""Nominal sample period of the recorded demonstrations [s] (10 Hz, as TRACK was read)."""

SEED_SALT = 3
"""Second entry of the seed sequence of :func:`generate` (distinct from the 2D simulator's)."""

SCALE: Final[dict[str, float]] = {
    "box_height": 0.1649,
    "box_half_size": 0.1100,
    "platform_height": 0.2199,
    "platform_half_size": 0.1649,
    "radial_min": 0.3024,
    "radial_max": 0.6873,
    "separation_min": 0.4124,
    "separation_max": 0.7148,
    "foot_margin": 0.01415,
    "clearance": 0.06598,
    "approach_height": 0.08247,
    "retreat": 0.06598,
    "tremor": 0.001100,
    "start_sigma": 0.005498,
    "grasp_sigma": 0.002199,
    "place_sigma": 0.01100,
    "aim_sigma": 0.01100,
    "correction_sigma": 0.005498,
    "set_down_sigma": 0.001649,
    "reach_margin": 0.05498,
    "path_spacing": 0.02749,
}
"""Every length of a :class:`TaskScene` as a fraction of the tool's reach R (:func:`scene_for`).

They are ATHLETE's hand-tuned scene (box 0.30 m, platform 0.40 m, ...) over its reach,
R = 1.8187 m, so ATHLETE's derived scene is that scene; ``docs/simulation.md`` lists them."""

SPEED_PER_REACH = 0.0635
"""The operator's mean stroke speed is at most this many reaches per second [1/s]."""

SPEED_PER_JOINT = 0.1283
"""... and at most this fraction of ``omega R`` (``omega``: the tool chain's slowest joint
velocity limit [rad/s]) [-]."""

SUPPORT_STEP = 0.1
"""The task surface is tried at the ground and then, in steps of this many reaches, higher (a
fixed base: higher and lower in turn, the nearest first) (:func:`scene_for`) [-]."""

SUPPORT_STEPS = 15
"""Most steps tried each way (up to 1.5 R from the ground) [-]."""

MAP_AZIMUTHS = 7
"""Azimuths of the reach map of a placement sector (:func:`reach_map`)."""

MAP_RADII = 5
"""Radii of the reach map of a placement sector."""

COVERAGE = 0.7
"""The task surface is the nearest at which the tool reaches at least this fraction of the
reach map's columns [-]."""

MAX_MAPS = 8
"""Most reach maps made while looking for the task surface."""

MAP_MARGIN = 0.3
"""Least distance of every joint from its limits in the reach maps of the surface search [rad]:
twice the reach check's (:data:`IK_MARGIN`), room for the executor's own choice of joint motion
and for recovering from pushes."""

_TREMOR_RHO = 0.85  # AR(1) coefficient per sample of the tremor
_JITTER = 0.1  # relative jitter of the sample period
_TIME_WARP = (
    0.2  # amplitude of a stroke's random time warp (learner.demonstrators.strokes.time_warp)
)
_FOOTPRINT_DRAWS = 1000  # most footprint centres drawn for one footprint


class BoxTaskError(PftError):
    """The 3D simulator was asked for something it cannot do."""


class UnknownScene(BoxTaskError):
    """No task scene can be derived for this robot (its tool chain cannot carry the task).

    Attributes:
        robot: the robot asked for.
        reason: what is wrong.
    """

    def __init__(self, robot: str, reason: str) -> None:
        self.robot = robot
        self.reason = reason
        super().__init__(f"no box-to-platform scene for robot {robot!r}: {reason}")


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
            f"no box-to-platform scene within reach of {robot!r} in {attempts} draws "
            "(docs/simulation.md: how the scene scales with the reach)"
        )


@dataclass(frozen=True)
class TaskScene:
    """The geometry and the operator's style of the box-to-platform task for one robot.

    Made by :func:`scene_for` from the robot model; lengths scale with :attr:`reach`.

    Attributes:
        robot: the robot as :func:`robot_models.load` takes it (a name or a robot file's path).
        configuration: the robot's named configuration the task starts from (its default).
        reach: the tool's reach R: its farthest distance from the tool chain's first joint
            within the joint limits (less :data:`IK_MARGIN`) [m].
        chain_length: the tool chain's length: the sum of the joint-to-joint distances along
            it, and on to the tool, in the task configuration [m] (>= :attr:`reach`).
        heading: the tool chain's outward direction: the horizontal angle from its first joint
            to the tool at rest (or from the base to that joint) [rad].
        ground: height of the ground under the robot [m] (0 for a fixed base; a floating
            base's stance frames' mean height less its stance height).
        support_height: height of the surface the box and the platform stand on [m] (the
            ground, or the top of a support when the ground is out of comfortable reach).
        box_height: height of the box [m]; its grasp point is its top centre.
        box_half_size: half the side of the box's square footprint [m].
        platform_height: height of the platform above the task surface [m].
        platform_half_size: half the side of the platform's square top [m].
        radial: range of the horizontal distance of box and platform from the tool chain's
            first joint axis [m].
        azimuth: largest angle between :attr:`heading` and the direction to the box or
            platform, seen from the tool chain's first joint axis [rad].
        separation: range of the horizontal distance between box and platform centres [m]
            (the least keeps their footprints apart, the most keeps a trial short).
        wheel_clearance: least horizontal distance of a footprint centre from a stance frame [m].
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
        aim_sigma: standard deviation of the point above the box the first stroke ends at, per
            horizontal axis [m].
        correction_sigma: standard deviation of the aiming correction while hovering over the
            box, per horizontal axis [m].
        set_down_sigma: standard deviation of how far above the platform the box is let go [m].
        ik_margin: least distance of every joint from its limits in the reach check [rad].
        reach_margin: the reach check also reaches every point moved this far further out,
            away from the tool chain's first joint [m] (room to recover from a push outwards).
        path_spacing: largest distance between checked points along the path [m].
        cells: the sector's :func:`reach_map` when the tool reaches less than
            :data:`COVERAGE` of it (footprints are then drawn only in the cells it reaches),
            else None.
    """

    robot: str
    configuration: str
    reach: float
    chain_length: float
    heading: float
    ground: float
    support_height: float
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
    aim_sigma: float
    correction_sigma: float
    set_down_sigma: float
    ik_margin: float
    reach_margin: float
    path_spacing: float
    cells: tuple[tuple[bool, ...], ...] | None = None

    @property
    def place_offset(self) -> FloatArray:
        """Effector at release relative to the platform's top centre, shape (3,) [m]."""
        return np.array([0.0, 0.0, self.box_height])

    @property
    def box_z(self) -> float:
        """Height of the box's grasp point (its top) as it stands on the task surface [m]."""
        return self.support_height + self.box_height

    @property
    def platform_z(self) -> float:
        """Height of the platform's top [m]."""
        return self.support_height + self.platform_height

    @property
    def grasp_tolerance(self) -> float:
        """Capture range of the gripper: a quarter of the box's half side [m]."""
        return _round(0.25 * self.box_half_size)

    @property
    def place_tolerance(self) -> float:
        """Placement tolerance: a third of the platform's half side [m].

        The largest horizontal miss of the platform's centre that still places the box.
        """
        return _round(self.platform_half_size / 3.0)

    @property
    def place_height_tolerance(self) -> float:
        """How far below the platform top the box's bottom may be let go: 0.1 box height [m]."""
        return _round(0.1 * self.box_height)

    @property
    def max_drop(self) -> float:
        """How far above the platform top the box's bottom may be let go: 0.5 box height [m]."""
        return _round(0.5 * self.box_height)


def plant_config(scene: TaskScene, base: PlantConfig | None = None) -> PlantConfig:
    """``base`` (default :class:`~pft.sim.plant.PlantConfig`) with the scene's box tolerances.

    The gripper's capture range, the placement tolerances and the largest drop of
    :class:`TaskScene` (:attr:`~TaskScene.grasp_tolerance` etc.), which scale with the reach;
    give the plant ``box_height=scene.box_height`` and ``ground=scene.support_height`` too.
    """
    from pft.sim.plant import PlantConfig

    return replace(
        PlantConfig() if base is None else base,
        grasp_tolerance=scene.grasp_tolerance,
        place_tolerance=scene.place_tolerance,
        place_height_tolerance=scene.place_height_tolerance,
        max_drop=scene.max_drop,
    )


def _round(x: float) -> float:
    """``x`` to three significant digits; below 1 micrometre (rounding noise) 0 [m]."""
    return 0.0 if abs(x) < 1e-6 else float(f"{float(x):.3g}")


def _key(robot: str | Path) -> str:
    """The cache key of a robot argument: a name, or a robot file's absolute path."""
    from robot_models.robot_file import is_file_argument

    if is_file_argument(robot):
        return str(Path(robot).resolve())
    return str(robot)


def scene_for(robot: str | Path) -> TaskScene:
    """The task scene of ``robot`` (a built-in name or a robot file's path), cached.

    Every length is :data:`SCALE` times the tool's reach R (:meth:`Reach.stretch`), rounded to
    three significant digits; the operator's speed is the lesser of :data:`SPEED_PER_REACH`
    ``R`` and :data:`SPEED_PER_JOINT` ``omega R``; the box and platform stand on the ground if
    the tool reaches enough of the placement sector there, else on the nearest surface where it
    does (:func:`_surface`). The formulas and why: ``docs/simulation.md``.

    Raises:
        robot_models.RobotModelError: the robot cannot be loaded (unknown name, bad file).
        UnknownScene: its tool chain cannot carry the task (no joints, no reach, no surface
            height at which it reaches the sector's middle).
    """
    return _scene(_key(robot))


@functools.lru_cache(maxsize=32)
def _scene(key: str) -> TaskScene:
    reach = _reach(key)
    robot = reach.robot
    r = reach.stretch()
    if not r > 0.0:
        raise UnknownScene(key, f"its tool {robot.tool_frame!r} does not move (reach {r:.3g} m)")
    s = {name: _round(f * r) for name, f in SCALE.items()}
    chain = reach.chain_points()
    length = float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))
    omega = float(np.min(np.asarray(robot.limits.v_max)[reach.columns]))
    ground = 0.0
    if robot.floating_base and reach.wheels.size:
        ground = float(np.mean(reach.wheels[:, 2])) - float(robot.stance_height)
    stance = float(robot.stance_height) if robot.floating_base else 0.0
    footprint = math.sqrt(2.0) * s["platform_half_size"]  # circumscribed radius, larger one
    scene = TaskScene(
        robot=key,
        configuration=robot.default_configuration,
        reach=_round(r),
        chain_length=_round(length),
        heading=reach.heading,
        ground=_round(ground),
        support_height=_round(ground),
        box_height=s["box_height"],
        box_half_size=s["box_half_size"],
        platform_height=s["platform_height"],
        platform_half_size=s["platform_half_size"],
        radial=(s["radial_min"], s["radial_max"]),
        azimuth=AZIMUTH,
        separation=(s["separation_min"], s["separation_max"]),
        wheel_clearance=_round(footprint + stance + s["foot_margin"]) if reach.wheels.size else 0.0,
        clearance=s["clearance"],
        approach_height=s["approach_height"],
        retreat=s["retreat"],
        speed=_round(min(SPEED_PER_REACH * r, SPEED_PER_JOINT * omega * r)),
        sample_period=SAMPLE_PERIOD,
        tremor=s["tremor"],
        start_sigma=s["start_sigma"],
        grasp_sigma=s["grasp_sigma"],
        place_sigma=s["place_sigma"],
        aim_sigma=s["aim_sigma"],
        correction_sigma=s["correction_sigma"],
        set_down_sigma=s["set_down_sigma"],
        ik_margin=IK_MARGIN,
        reach_margin=s["reach_margin"],
        path_spacing=s["path_spacing"],
    )
    return _surface(scene, reach, ground)


def _surface(scene: TaskScene, reach: Reach, ground: float) -> TaskScene:
    """``scene`` on the nearest task surface where the tool reaches enough of the sector.

    Surfaces are tried at the ground and then :data:`SUPPORT_STEP` ``R`` apart, nearest first
    (a floating base: only above the ground). One whose sector's middle the tool does not reach
    (:func:`_middle_reached`) is passed over; the first whose :func:`reach_map` (the joints
    :data:`MAP_MARGIN` inside their limits) has at least
    :data:`COVERAGE` of the cells reached is taken; failing that (within :data:`MAX_MAPS`
    maps), the one with the most cells reached. Below :data:`COVERAGE`, the scene keeps its map
    and footprints are drawn only in the cells reached (:func:`footprint_allowed`).

    Raises:
        UnknownScene: no surface at which the tool reaches the sector's middle.
    """
    robot = reach.robot
    roomy = Reach(robot, scene.configuration, MAP_MARGIN)
    # a floating base stands on the ground: supports rise from it; a fixed base's plane may
    # also be above the surface (an arm mounted on a wall, a torso, a post)
    steps = [0, *(k * d for k in range(1, SUPPORT_STEPS + 1) for d in (1, -1))]
    if robot.floating_base:
        steps = [k for k in steps if k >= 0]
    best: tuple[int, TaskScene] | None = None
    maps = 0
    for k in steps:
        surface = replace(scene, support_height=_round(ground + k * SUPPORT_STEP * scene.reach))
        if not _middle_reached(surface, roomy):
            continue
        cells = reach_map(surface, roomy)
        reached = sum(sum(row) for row in cells)
        if reached >= COVERAGE * MAP_AZIMUTHS * MAP_RADII:
            return surface
        if best is None or reached > best[0]:
            best = (reached, replace(surface, cells=cells))
        maps += 1
        if maps >= MAX_MAPS:
            break
    if best is not None:
        return best[1]
    below = "" if robot.floating_base else " or below"
    raise UnknownScene(
        scene.robot,
        f"its tool does not reach the middle of the placement sector ({scene.radial[0]:.3g} to "
        f"{scene.radial[1]:.3g} m from its first joint) on any surface up to "
        f"{SUPPORT_STEPS * SUPPORT_STEP:.3g} R above{below} the ground (z = {ground:.3g} m)",
    )


def _column(scene: TaskScene, reach: Reach, azimuth: float, radius: float) -> bool:
    """True when the tool reaches a column of the sector from the grasp up to the carry.

    The column at ``azimuth`` [rad] from :attr:`TaskScene.heading` and ``radius`` [m] from the
    chain's first joint: from home to above a box's grasp point there, then with
    :attr:`TaskScene.reach_margin` down to the grasp point and up to the carrying height over a
    platform there (the reach check of :func:`random_environment` on one column).
    """
    a = scene.heading + azimuth
    xy = reach.shoulder[:2] + radius * np.array([math.cos(a), math.sin(a)])
    grasp = np.array([xy[0], xy[1], scene.box_z])
    carry = scene.platform_z + scene.box_height + scene.clearance
    points = np.array([grasp + _up(scene.approach_height), grasp, [xy[0], xy[1], carry]])
    return reach.reaches_path(points, scene.reach_margin, scene.path_spacing, margin_from=1)


def _middle_reached(scene: TaskScene, reach: Reach) -> bool:
    """True when the tool reaches the column straight ahead, midway out (:func:`_column`)."""
    return _column(scene, reach, 0.0, 0.5 * (scene.radial[0] + scene.radial[1]))


def reach_map(scene: TaskScene, reach: Reach) -> tuple[tuple[bool, ...], ...]:
    """Which columns of the placement sector the tool reaches (:func:`_column`).

    Returns:
        :data:`MAP_AZIMUTHS` rows (azimuths evenly from ``-azimuth`` to ``+azimuth``) of
        :data:`MAP_RADII` flags (radii evenly over :attr:`TaskScene.radial`).
    """
    lo, hi = scene.radial
    return tuple(
        tuple(
            _column(scene, reach, float(az), float(rad)) for rad in np.linspace(lo, hi, MAP_RADII)
        )
        for az in np.linspace(-scene.azimuth, scene.azimuth, MAP_AZIMUTHS)
    )


# --------------------------------------------------------------------------------------------
# reach


class Reach:
    """Position inverse kinematics of a robot's tool chain, the rest of the robot held still.

    Damped least squares on the joints between the base and the tool frame, with the joints kept
    ``ik_margin`` inside their limits; the other joints and a floating base stay at the task
    configuration.

    Args:
        robot: the robot model.
        configuration: the task configuration's name.
        ik_margin: least distance of every joint from its limits [rad].

    Attributes:
        robot: the robot model.
        q_home: the task configuration, shape (nq,).
        columns: joint indices of the tool chain (0..n_joints-1).
        home: the tool's rest position in the task configuration, shape (3,) [m].
        shoulder: the tool chain's first joint axis origin, shape (3,) [m].
        base: the base origin (the world origin for a fixed base), shape (3,) [m].
        wheels: the stance frames' positions, shape (n_stance, 3) [m].
        heading: the chain's outward direction (see :attr:`TaskScene.heading`) [rad].
        hull: the stance frames' horizontal convex hull, shape (m, 2) [m], or None (fewer
            than three stance frames, or collinear ones).
    """

    def __init__(self, robot: Robot, configuration: str, ik_margin: float = IK_MARGIN) -> None:
        from robot_models import Kinematics, RobotModelError, convex_hull

        self.robot = robot
        self.kin = Kinematics(robot)
        self._data = robot.create_data()
        self._tool_id = robot.frame_id(robot.tool_frame)
        self.q_home = robot.configuration(configuration)
        self.columns = robot.chain_joints(robot.tool_frame)
        if not self.columns:
            raise UnknownScene(robot.name, f"no joint moves its tool {robot.tool_frame!r}")
        sq, sv = robot.joint_slice_q, robot.joint_slice_v
        self._q_index = np.arange(sq.start, sq.stop)[self.columns]
        self._v_index = np.arange(sv.start, sv.stop)[self.columns]
        lim = robot.limits
        lower = np.asarray(lim.q_min, dtype=float)[self.columns] + ik_margin
        upper = np.asarray(lim.q_max, dtype=float)[self.columns] - ik_margin
        # a joint whose range is narrower than twice the margin is kept at its middle
        middle = 0.5 * (lower + upper)
        self.lower = np.minimum(lower, middle)
        self.upper = np.maximum(upper, middle)
        self.kin.update(self.q_home)
        self.home = np.array(self.kin.position(robot.tool_frame), dtype=float)
        shoulder_joint = robot.limits.names[self.columns[0]]
        self.shoulder = np.array(self.kin.position(shoulder_joint), dtype=float)
        self.base = np.array(self.q_home[:3] if robot.floating_base else np.zeros(3))
        self.wheels = np.array(
            [self.kin.position(f) for f in robot.stance_frames], dtype=float
        ).reshape(-1, 3)
        self.hull: FloatArray | None = None
        if self.wheels.shape[0] >= 3:
            try:
                self.hull = convex_hull(self.wheels)
            except RobotModelError:
                self.hull = None
        self.heading = self._heading()

    def _heading(self) -> float:
        out = self.home[:2] - self.shoulder[:2]
        if np.linalg.norm(out) < 1e-3:
            out = self.shoulder[:2] - self.base[:2]
        if np.linalg.norm(out) < 1e-3:
            return 0.0
        return float(np.arctan2(out[1], out[0]))

    def chain_points(self) -> FloatArray:
        """The tool chain's joint origins and the tool at home, shape (k + 1, 3) [m]."""
        self.kin.update(self.q_home)
        names = [self.robot.limits.names[c] for c in self.columns]
        pts = [self.kin.position(n) for n in names] + [self.kin.position(self.robot.tool_frame)]
        return np.array(pts, dtype=float)

    def tool(self, q: FloatArray) -> FloatArray:
        """Tool position at configuration ``q``, shape (3,) [m]."""
        return self._tool(q)[0]

    def _tool(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tool position (3,) [m] and its Jacobian on the chain's joints (3, k) at ``q``.

        Pinocchio's ``computeFrameJacobian`` evaluates only the joints between the root and the
        tool: the hot path of :meth:`solve`.
        """
        import pinocchio as pin

        jac = pin.computeFrameJacobian(
            self.robot.model, self._data, q, self._tool_id, pin.LOCAL_WORLD_ALIGNED
        )
        position = np.array(self._data.oMf[self._tool_id].translation)
        return position, jac[:3, self._v_index]

    def stretch(self) -> float:
        """The tool's reach R: how far out it gets from the chain's first joint [m].

        The tool is driven by :meth:`solve` from home towards a point three chain lengths out
        along :attr:`heading`, level with the first joint, the joints kept ``ik_margin``
        inside their limits; R is its distance from the first joint then, at most the chain's
        length (the placement sector lies out along the heading).
        """
        length = float(np.sum(np.linalg.norm(np.diff(self.chain_points(), axis=0), axis=1)))
        u = np.array([math.cos(self.heading), math.sin(self.heading), 0.0])
        q, _ = self.solve(self.shoulder + 3.0 * max(length, 1e-3) * u, iterations=400)
        return min(float(np.linalg.norm(self.tool(q) - self.shoulder)), length)

    def solve(
        self, target: FloatArray, q_start: FloatArray | None = None, iterations: int = 200
    ) -> tuple[FloatArray, float]:
        """Move the tool chain so that the tool reaches ``target``.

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
        for _ in range(iterations):
            position, jac = self._tool(q)
            e = target - position
            if math.sqrt(float(e @ e)) < 0.2 * IK_TOLERANCE:
                break
            joints = q[self._q_index]
            step = self._step(jac, e, joints, damping)
            scale = max(1.0, float(np.max(np.abs(step))) / 0.2)
            q[self._q_index] = np.clip(joints + step / scale, self.lower, self.upper)
        e = target - self._tool(q)[0]
        return q, math.sqrt(float(e @ e))

    def _step(
        self, jac: FloatArray, e: FloatArray, joints: FloatArray, damping: float
    ) -> FloatArray:
        """A damped least-squares step of the chain's joints, shape (k,) [rad].

        Joints at a limit that the step would push further out are taken out of the step and
        it is solved again without them (at most three times), so the other joints make up for
        them instead of the clipped step stalling there.
        """
        step: FloatArray = jac.T @ _solve3(jac @ jac.T, damping, e)
        at_lower = joints <= self.lower + 1e-12
        at_upper = joints >= self.upper - 1e-12
        if not (at_lower.any() or at_upper.any()):
            return step
        free = np.ones(joints.shape[0], dtype=bool)
        for _ in range(3):
            stuck = free & ((at_lower & (step < 0.0)) | (at_upper & (step > 0.0)))
            if not stuck.any() or stuck.sum() == free.sum():
                break
            free &= ~stuck
            j = jac[:, free]
            step = np.zeros(joints.shape[0])
            step[free] = j.T @ _solve3(j @ j.T, damping, e)
        return step

    def reaches_path(
        self,
        points: FloatArray,
        margin: float = 0.0,
        spacing: float = 0.05,
        margin_from: int = 0,
    ) -> bool:
        """True when the tool follows the polyline ``points`` by continuation from home.

        Args:
            points: the polyline's vertices [m], shape (k, 3).
            margin: every checked point is also reached when moved this far further out, away
                from the tool chain's first joint, and this far further in [m].
            spacing: largest distance between checked points along it [m].
            margin_from: the margin is checked from the segment to ``points[margin_from]`` on
                (0: from home on).
        """
        q = self.q_home.copy()
        here = self.home
        for k, p in enumerate(np.asarray(points, dtype=float)):
            n = max(1, int(np.ceil(np.linalg.norm(p - here) / spacing)))
            for s in np.linspace(1.0 / n, 1.0, n):
                point = here + s * (p - here)
                q, err = self.solve(point, q, iterations=60)
                if err > IK_TOLERANCE:
                    return False
                if margin > 0.0 and k >= margin_from:
                    out = point - self.shoulder
                    out *= margin / max(float(np.linalg.norm(out)), 1e-9)
                    for moved in (point + out, point - out):
                        if self.solve(moved, q, iterations=60)[1] > IK_TOLERANCE:
                            return False
            here = p
        return True


def _solve3(a: FloatArray, damping: float, b: FloatArray) -> FloatArray:
    """``(a + damping I)^-1 b`` for a symmetric (3, 3) ``a`` and (3,) ``b`` (adjugate)."""
    a00, a01, a02 = float(a[0, 0]) + damping, float(a[0, 1]), float(a[0, 2])
    a11, a12, a22 = float(a[1, 1]) + damping, float(a[1, 2]), float(a[2, 2]) + damping
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array(
        [
            (c00 * b0 + c01 * b1 + c02 * b2) / det,
            (c01 * b0 + c11 * b1 + c12 * b2) / det,
            (c02 * b0 + c12 * b1 + c22 * b2) / det,
        ]
    )


def reach_for(robot: str | Path) -> Reach:
    """The (cached) inverse kinematics of ``robot``'s tool chain in its task configuration."""
    return _reach(_key(robot))


@functools.lru_cache(maxsize=32)
def _reach(key: str) -> Reach:
    from robot_models import load

    model = load(key)
    return Reach(model, model.default_configuration)


def _scene_reaches(scene: TaskScene, reach: Reach, env: Environment) -> bool:
    path = nominal_path(env, scene, reach.home)[1:]
    return reach.reaches_path(path, scene.reach_margin, scene.path_spacing)


def nominal_path(env: Environment, scene: TaskScene, home: FloatArray) -> FloatArray:
    """The operator's path through a scene without the human variation, shape (7, 3) [m].

    Home, above the box, the grasp point, the carrying height above the box, the carrying
    height above the place point, the place point, the retreat point.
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


def in_reach(env: Environment, robot: str | Path = "athlete") -> bool:
    """True when the tool chain reaches the operator's nominal path through ``env``.

    Args:
        env: a scene with ``box`` and ``platform``, shape (3,) each.
        robot: the robot (a name or a robot file's path).
    """
    return _scene_reaches(scene_for(robot), reach_for(robot), env)


def random_environment(
    rng: np.random.Generator, robot: str | Path = "athlete", max_attempts: int = 200
) -> Environment:
    """Draw a box-to-platform scene within reach of ``robot`` (rules in ``docs/simulation.md``).

    Args:
        rng: the random generator (advanced).
        robot: the robot (a name or a robot file's path).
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
                "box": np.array([box_xy[0], box_xy[1], scene.box_z]),
                "platform": np.array([platform_xy[0], platform_xy[1], scene.platform_z]),
            }
        )
        if _scene_reaches(scene, reach, env):
            return env
    raise NoReachableScene(scene.robot, max_attempts)


def footprint_allowed(p: FloatArray, scene: TaskScene, reach: Reach) -> bool:
    """True when a footprint centre ``p`` (shape (2,) [m]) is clear of the robot's stance.

    It is at least :attr:`TaskScene.wheel_clearance` from every stance frame and, on a robot
    standing on three or more, outside their horizontal hull by the larger footprint's
    circumscribed radius (the chassis stands over the hull). With a reach map
    (:attr:`TaskScene.cells`), its nearest cell is one the tool reaches.
    """
    if scene.cells is not None and not _in_reached_cell(p, scene, reach):
        return False
    if not reach.wheels.size:
        return True
    if np.min(np.linalg.norm(reach.wheels[:, :2] - p, axis=1)) < scene.wheel_clearance:
        return False
    if reach.hull is not None:
        from robot_models import polygon_margin

        footprint = math.sqrt(2.0) * max(scene.box_half_size, scene.platform_half_size)
        if polygon_margin(p, reach.hull) > -footprint:
            return False
    return True


def _in_reached_cell(p: FloatArray, scene: TaskScene, reach: Reach) -> bool:
    """True when the reach-map cell nearest to the footprint centre ``p`` is reached."""
    if scene.cells is None:
        return True
    d = np.asarray(p, dtype=float)[:2] - reach.shoulder[:2]
    azimuth = float(np.angle(np.exp(1j * (math.atan2(d[1], d[0]) - scene.heading))))
    lo, hi = scene.radial
    n_az, n_r = len(scene.cells), len(scene.cells[0])
    i = round((azimuth + scene.azimuth) / (2.0 * scene.azimuth) * (n_az - 1))
    j = round((float(np.linalg.norm(d)) - lo) / max(hi - lo, 1e-9) * (n_r - 1))
    return bool(scene.cells[min(max(i, 0), n_az - 1)][min(max(j, 0), n_r - 1)])


def _draw_footprint(rng: np.random.Generator, scene: TaskScene, reach: Reach) -> FloatArray:
    """A footprint centre in the sector, clear of the stance frames and the chassis."""
    c = reach.shoulder[:2]
    lo, hi = scene.radial
    for _ in range(_FOOTPRINT_DRAWS):
        r = float(np.sqrt(rng.uniform(lo**2, hi**2)))  # uniform over the sector's area
        phi = scene.heading + float(rng.uniform(-scene.azimuth, scene.azimuth))
        p = c + r * np.array([np.cos(phi), np.sin(phi)])
        if footprint_allowed(p, scene, reach):
            return p
    raise NoReachableScene(scene.robot, _FOOTPRINT_DRAWS)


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
    robot: str | Path = "athlete",
    name: str = LABEL,
) -> Demonstration:
    """Script one demonstration of the box-to-platform task in ``env``.

    Args:
        env: the scene (positions ``box`` and ``platform``, shape (3,) each [m]).
        rng: the random generator (advanced).
        robot: whose scene and rest position (a name or a robot file's path).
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
    above_box = box0 + _up(scene.approach_height) + np.r_[rng.normal(0.0, scene.aim_sigma, 2), 0.0]
    stroke(above_box, rng.normal(0.0, 0.12), rng.uniform(0.3, 0.8) * scene.clearance, 0, 1.0)
    # 3: slow descent, hesitation with a small aiming correction, final approach
    grasp = box0 + rng.normal(0.0, scene.grasp_sigma, size=3)
    hover = grasp + _up(rng.uniform(0.2, 0.35) * scene.approach_height)
    stroke(hover + np.r_[rng.normal(0.0, scene.correction_sigma, 2), 0.0], 0.0, 0.0, 0, 0.6)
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
    release[2] += abs(rng.normal(0.0, scene.set_down_sigma))  # the box is set down, not pressed in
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


def generate(n: int, seed: int, robot: str | Path = "athlete") -> list[Demonstration]:
    """Script ``n`` demonstrations of the task, each in a fresh random scene within reach.

    Args:
        n: number of demonstrations, :data:`MIN_DEMOS` to :data:`MAX_DEMOS`.
        seed: random seed; the same (n, seed, robot) gives the same demonstrations.
        robot: the robot (a name or a robot file's path).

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


def write_set(root: Path | str, n: int, seed: int, robot: str | Path = "athlete") -> list[Path]:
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
