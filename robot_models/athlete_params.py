"""The one table of parameters of the 36-joint ATHLETE model, with the provenance of each value.

No public URDF of the first-generation ATHLETE (JPL, 2005) exists. This table holds every number
the model is made of; :mod:`robot_models.athlete_urdf` writes ``urdf/athlete.urdf`` from it and
:mod:`robot_models.athlete` computes the named configurations from it. Values are marked as in
``docs/athlete.md``: **[S]** a fact from a public source, **[E]** an estimate, plus **[D]** a design
choice of this model (a pose, a shape used for drawing and inertia) that is not a property of the
real robot.

Sources (as in ``docs/athlete.md``):

- S1: JPL/Caltech URDFs of the second-generation robot (Apache-2.0), repository
  gkjohnson/urdf-loaders, ``urdf/T12/urdf/T12.URDF`` and ``urdf/TriATHLETE/urdf/TriATHLETE.URDF``.
- S2: Klampt-examples ``data/robots/athlete.rob`` (first-generation joint layout, reduced scale).
- S3: NASA RAPID ``AthleteDefs`` joint names.
- S4: JPL description of the 2005 prototype: six 6-DOF limbs at the corners of a hexagonal ring
  2.75 m wide, maximum standing height just over 2 m, about 850 kg, 300 kg payload (Earth).
- S5: FootFall papers (J. Field Robotics 2012; AIAA 2008): second-generation legs are "twice as
  long as those of SDM-B".

Geometry (chassis frame: origin at the centre of the hexagon in the plane of the hip joints,
z up, x towards the point between limbs 1 and 6). Limb i = 1..6 hangs off the hip-yaw axis at
``hip_radius`` and azimuth ``30 deg + 60 deg (i - 1)`` [S1 angle convention]. Its joints are, in
order [S1, S2], hip yaw HY (axis z), hip pitch HP (axis y, tangential; positive lowers the
thigh [S1]), knee pitch KP (y), knee roll KR (x, the shin's long axis, at KP [S1]), ankle pitch AP
(y), ankle roll AR (x, the foot's long axis, at AP), then the wheel centre / tool adapter frame
``limb{i}_tool``. In the zero pose every limb is straight, horizontal and points radially out.

Changed [E] values (an estimate changes only with its reason written next to it):

- **thigh 0.43 -> 0.59 m, shin 0.40 -> 0.55 m, foot 0.37 -> 0.50 m.** The first estimate took half
  of the second-generation segments (T12 thigh 0.8627 m, shin 0.7982 m; TriATHLETE foot 0.732 m)
  after S5. With those the highest the chassis top can ever be is wheel radius + thigh + shin +
  foot + deck = 0.25 + 1.20 + 0.15 = 1.60 m (every leg vertical), which contradicts the sourced
  S4 "maximum standing height of just over 2 m". We scale the second-generation segments instead
  by the ratio of the hip circles, 1.375 m (S4) / 1.998 m (T12's hip-yaw axes, S1) = 0.688:
  0.594, 0.549, 0.504 m, rounded to 0.59, 0.55, 0.50 m. The maximum standing height is then
  0.25 + 0.59 + 0.55 + 0.50 + 0.15 = 2.04 m: just over 2 m, as S4 says, without being fitted to
  it. Masses are kept (they already are the full T12 masses).
- No other [E] value is changed. Values that the first estimate did not give (chassis deck
  thickness, beam and link radii, wheel width) are new [E]/[D] entries below.

Standing height is defined as the height of the chassis top (the cargo deck) above flat ground.

Inertias: the chassis is six solid box beams along the hexagon's edges (a ring, 50 kg each);
every limb segment is a solid cylinder along the segment (hip, thigh, shin, foot) or, for the
zero-length knee and ankle links, a solid cylinder along the pitch axis (the actuator housing);
the wheel is a solid disc. The same primitives are the URDF's visual and collision geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Final, Literal

JOINT_KINDS: Final = ("hy", "hp", "kp", "kr", "ap", "ar")
"""Joint suffixes of one limb, in chain order: ``limb{i}_{kind}``."""

Axis = Literal["x", "y", "z"]


@dataclass(frozen=True)
class JointKind:
    """Limits and axis of one kind of joint (the same on all six limbs).

    Attributes:
        kind: joint suffix, one of :data:`JOINT_KINDS`.
        axis: rotation axis in the joint's own frame (the limb frames of the zero pose: x along
            the segment radially out, z up).
        lower: lower position limit [rad].
        upper: upper position limit [rad].
        velocity: velocity limit [rad/s].
        acceleration: acceleration limit [rad/s^2].
        effort: torque limit [N m].
    """

    kind: str
    axis: Axis
    lower: float
    upper: float
    velocity: float
    acceleration: float
    effort: float


@dataclass(frozen=True)
class Segment:
    """One link of a limb, modelled as a solid cylinder.

    Attributes:
        name: link suffix: ``limb{i}_{name}``.
        mass: mass [kg].
        radius: cylinder radius [m] (inertia and geometry).
        axis: cylinder axis in the link frame: "x" along the segment (its length is
            :meth:`AthleteParams.segment_length`), "y" along the pitch axis (the knee and ankle
            actuator housings).
        width: cylinder length along ``axis`` when that is "y" [m]; unused for "x".
    """

    name: str
    mass: float
    radius: float
    axis: Literal["x", "y"]
    width: float = 0.0


@dataclass(frozen=True)
class AthleteParams:
    """Every number of the ATHLETE model. Provenance of each field: :data:`SOURCES`.

    Attributes:
        n_limbs: number of limbs.
        hip_radius: distance of each hip-yaw axis from the chassis centre [m].
        first_hip_angle: azimuth of limb 1's hip-yaw axis in the chassis frame [rad].
        hip_angle_step: azimuth step from limb i to limb i + 1 [rad].
        chassis_mass: mass of the hexagonal ring [kg].
        chassis_height: deck thickness; the deck top is half of it above the hip plane [m].
        chassis_beam_width: width of each of the six ring beams [m].
        hip_offset: HY axis to HP axis, radial [m].
        thigh_length: HP to KP [m].
        shin_length: KP (and KR) to AP [m].
        foot_length: AP (and AR) to the wheel centre / tool frame [m].
        wheel_radius: wheel radius [m].
        wheel_width: wheel width along its axle (the tool frame's y axis) [m].
        wheel_mass: mass of the wheel (with the tool adapter), the link ``limb{i}_tool``
            whose frame is the wheel centre [kg].
        segments: the six moving links of a limb, base to tip: hip (moved by HY), thigh (HP),
            knee (KP), shin (KR), ankle (AP), foot (AR).
        joints: the six joint kinds in chain order.
        world_yaw: yaw of the chassis in the world frame in the named configurations [rad];
            -30 deg turns limb 1 towards world +x ("in front").
        stand_deck_height: chassis top above ground in ``stand`` [m].
        stand_wheel_reach: horizontal distance from a HP axis out to its wheel centre in
            ``stand`` [m].
        manipulate_deck_height: chassis top above ground in ``manipulate`` [m].
        manipulate_wheel_reach: as ``stand_wheel_reach`` for the five stance limbs in
            ``manipulate`` [m].
        manipulate_tool_reach: horizontal distance of limb 1's tool frame from the chassis
            centre in ``manipulate``, along world +x [m].
        manipulate_tool_height: height of limb 1's tool frame above ground in ``manipulate`` [m].
        manipulate_tool_pitch: angle of limb 1's foot below the horizontal in ``manipulate``
            [rad]; pi/2: the tool adapter points straight down (see :mod:`robot_models.athlete`
            for its manipulability).
        min_com_margin: the smallest accepted distance of the centre of mass's ground projection
            inside the support polygon of the stance wheels [m].
    """

    n_limbs: int = 6
    hip_radius: float = 1.375
    first_hip_angle: float = math.radians(30.0)
    hip_angle_step: float = math.radians(60.0)
    chassis_mass: float = 300.0
    chassis_height: float = 0.30
    chassis_beam_width: float = 0.20
    hip_offset: float = 0.18
    thigh_length: float = 0.59
    shin_length: float = 0.55
    foot_length: float = 0.50
    wheel_radius: float = 0.25
    wheel_width: float = 0.15
    wheel_mass: float = 14.0
    segments: tuple[Segment, ...] = field(
        default=(
            Segment("hip", mass=10.0, radius=0.12, axis="x"),
            Segment("thigh", mass=14.0, radius=0.08, axis="x"),
            Segment("knee", mass=6.0, radius=0.09, axis="y", width=0.20),
            Segment("shin", mass=10.0, radius=0.07, axis="x"),
            Segment("ankle", mass=5.0, radius=0.08, axis="y", width=0.18),
            Segment("foot", mass=27.0, radius=0.07, axis="x"),
        )
    )
    joints: tuple[JointKind, ...] = field(
        default=(
            JointKind("hy", "z", -math.pi, math.pi, 0.5, 1.0, 2700.0),
            JointKind("hp", "y", -1.920, 1.571, 0.3, 0.6, 7500.0),
            JointKind("kp", "y", -1.920, math.pi, 0.3, 0.6, 2700.0),
            JointKind("kr", "x", -math.pi, math.pi, 0.5, 1.0, 900.0),
            JointKind("ap", "y", -2.094, 2.094, 0.3, 0.6, 1350.0),
            JointKind("ar", "x", -math.pi, math.pi, 0.5, 1.0, 900.0),
        )
    )
    world_yaw: float = math.radians(-30.0)
    stand_deck_height: float = 2.01
    stand_wheel_reach: float = 0.20
    manipulate_deck_height: float = 1.70
    manipulate_wheel_reach: float = 0.45
    manipulate_tool_reach: float = 2.50
    manipulate_tool_height: float = 1.20
    manipulate_tool_pitch: float = math.radians(90.0)
    min_com_margin: float = 0.15

    def hip_angle(self, limb: int) -> float:
        """Azimuth of limb ``limb``'s hip-yaw axis in the chassis frame [rad] (limb = 1..6)."""
        return self.first_hip_angle + self.hip_angle_step * (limb - 1)

    def segment(self, name: str) -> Segment:
        """The segment called ``name`` (hip, thigh, knee, shin, ankle, foot, tool)."""
        for s in self.segments:
            if s.name == name:
                return s
        raise KeyError(name)

    def segment_length(self, name: str) -> float:
        """Distance from segment ``name``'s joint to the next joint (or the tool frame) [m].

        Along the link's x axis; 0 for the knee, ankle and tool links.
        """
        lengths = {
            "hip": self.hip_offset,
            "thigh": self.thigh_length,
            "shin": self.shin_length,
            "foot": self.foot_length,
        }
        self.segment(name)  # KeyError for an unknown name
        return lengths.get(name, 0.0)

    def joint(self, kind: str) -> JointKind:
        """The joint kind ``kind`` (hy, hp, kp, kr, ap, ar)."""
        for j in self.joints:
            if j.kind == kind:
                return j
        raise KeyError(kind)

    @property
    def limb_mass(self) -> float:
        """Mass of one limb including its wheel [kg]."""
        return sum(s.mass for s in self.segments) + self.wheel_mass

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]."""
        return self.chassis_mass + self.n_limbs * self.limb_mass

    @property
    def max_standing_height(self) -> float:
        """Chassis top above ground with every leg vertical and straight [m]."""
        return (
            self.wheel_radius
            + self.thigh_length
            + self.shin_length
            + self.foot_length
            + 0.5 * self.chassis_height
        )


PARAMS: Final = AthleteParams()
"""The parameters the committed URDF and the named configurations are made from."""

SOURCES: Final[dict[str, str]] = {
    "n_limbs": "[S4] six limbs",
    "hip_radius": "[S4] ring 2.75 m wide corner to corner; radius [E] = half of it",
    "first_hip_angle": "[S1] angle convention: 30 deg + 60 deg (i - 1)",
    "hip_angle_step": "[S1] angle convention: 30 deg + 60 deg (i - 1)",
    "chassis_mass": "[E] from S1 T12 body mass 266 kg, total near S4's 850 kg",
    "chassis_height": "[E] new: deck 0.30 m thick, top 0.15 m above the hip plane",
    "chassis_beam_width": "[E] new: ring beams 0.20 m wide (drawing and inertia)",
    "hip_offset": "[E] 0.18 m radial HY -> HP",
    "thigh_length": "[E] changed 0.43 -> 0.59 m: T12 0.8627 m x hip-circle ratio 0.688 (see doc)",
    "shin_length": "[E] changed 0.40 -> 0.55 m: T12 0.7982 m x hip-circle ratio 0.688 (see doc)",
    "foot_length": "[E] changed 0.37 -> 0.50 m: TriATHLETE 0.732 m x ratio 0.688 (see doc)",
    "wheel_radius": "[E] 0.25 m, consistent with S4 height",
    "wheel_width": "[E] new: 0.15 m (drawing and inertia)",
    "wheel_mass": "[E] 14 kg from S1 T12",
    "segments": (
        "masses [E] from S1 T12 (hip 10, thigh 14, knee 6, shin 10, ankle 5, foot 27 kg); "
        "cylinder radii and housing widths [D] (drawing and inertia)"
    ),
    "joints": (
        "axes and order [S1, S2]; position limits [S1]; efforts [S1, second generation]; "
        "velocity 0.3 rad/s pitch, 0.5 rad/s yaw/roll and acceleration 0.6 / 1.0 rad/s^2 [E]"
    ),
    "world_yaw": "[D] limb 1 (the tool arm) points along world +x",
    "stand_deck_height": "[D] 2.01 m: just over 2 m, below the 2.04 m maximum (knees bent)",
    "stand_wheel_reach": "[D] wheels 0.20 m outside the hip-pitch axes",
    "manipulate_deck_height": "[D] chassis lowered for well-bent stance knees",
    "manipulate_wheel_reach": "[D] stance wheels spread for a wide support polygon",
    "manipulate_tool_reach": "[D] limb 1's tool in front of the robot",
    "manipulate_tool_height": "[D] limb 1's tool at a working height (over a box on a table)",
    "manipulate_tool_pitch": "[D] foot vertical: tool points down; near-best manipulability",
    "min_com_margin": "[D] accepted CoM margin inside the support polygon",
}
"""Provenance of every field of :class:`AthleteParams`, by field name."""


def field_names() -> list[str]:
    """Names of the fields of :class:`AthleteParams`, in declaration order."""
    return [f.name for f in fields(AthleteParams)]
