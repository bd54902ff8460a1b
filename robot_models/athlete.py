"""ATHLETE: loading the generated URDF, limb inverse kinematics and the named configurations.

World frame: flat ground z = 0, origin under the chassis centre in the named configurations,
x towards limb 1's hip (the chassis is yawed by ``world_yaw`` = -30 deg), z up.

Named configurations (each computed by the closed-form limb IK of :func:`limb_ik` from the
table in :mod:`robot_models.athlete_params`, and checked to be within the joint limits):

- ``stand``: all six wheels on the ground (wheel centres ``wheel_radius`` above it, wheel axles
  horizontal), feet vertical, chassis level, chassis top ``stand_deck_height`` = 2.01 m above
  the ground: "just over 2 m" (S4). The wheels are 0.20 m outside the hip-pitch axes; HP is
  71.7 deg and the knees are bent by 16.7 deg (the highest the deck can go is 2.04 m, with
  straight vertical legs, a singular pose). The centre of mass is over the chassis centre,
  1.52 m inside the hexagon of the six wheels.
- ``manipulate``: the chassis lowered to a deck height of 1.70 m; limbs 2..6 stand with their
  wheels 0.45 m outside the hip-pitch axes (HP 25.7 deg, knees bent by 72.8 deg); limb 1 is the
  tool arm, its tool frame 2.50 m in front of the chassis centre (world +x) and 1.20 m above the
  ground, its foot vertical so that the tool adapter points straight down, as for grasping a
  box from above (HP -40.7 deg: thigh raised, KP 65.9 deg, AP 64.8 deg). The centre of mass
  projects 0.97 m inside the support polygon of the five stance wheels, against the required
  ``min_com_margin`` = 0.15 m (:func:`robot_models.support.com_margin`).

Manipulability of limb 1 in ``manipulate``: the smallest singular value of the tool frame's
3 x 6 translational Jacobian with respect to limb 1's own joints, i.e. the tool speed in the
worst direction per unit joint speed: 0.566 m/rad. Over all foot pitches that reach the same
tool position (5 deg grid) the best is 0.592 m/rad (foot pitched 105 deg, tucked back under the
ankle); the vertical foot keeps 96 % of it with a plainer pose. ``tests/test_athlete.py``
re-derives both figures' relation.

``fixed_base=True`` locks the free flyer at the ``manipulate`` base pose (Pinocchio's
``buildReducedModel``), so the world frame, and every frame position, is the same as for the
floating robot in ``manipulate``; only ``manipulate`` is offered then (``stand`` has another
base height).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from robot_models.athlete_params import JOINT_KINDS, PARAMS, AthleteParams
from robot_models.athlete_urdf import URDF_PATH
from robot_models.errors import IKError, ModelFileError
from robot_models.robot import FloatArray, JointLimits, Robot, joint_limits_from_model

NAME: Final = "athlete"
TOOL_FRAME: Final = "limb1_tool"
STANCE_FRAMES: Final = tuple(f"limb{i}_tool" for i in range(2, 7))
ALL_WHEELS: Final = tuple(f"limb{i}_tool" for i in range(1, 7))


def joint_names(params: AthleteParams = PARAMS) -> tuple[str, ...]:
    """The 36 joint names in model order: ``limb{i}_{hy,hp,kp,kr,ap,ar}``, i = 1..6."""
    return tuple(f"limb{i}_{k}" for i in range(1, params.n_limbs + 1) for k in JOINT_KINDS)


def limb_ik(
    target: ArrayLike, limb: int, foot_pitch: float, params: AthleteParams = PARAMS
) -> FloatArray:
    """Closed-form inverse kinematics of one limb for a tool-frame position and foot pitch.

    The knee and ankle rolls are 0, so the limb moves in the vertical plane through its hip-yaw
    axis: HY turns that plane towards the target, HP and KP place the ankle as a two-link arm
    (knee bent with KP > 0, i.e. knee above the line hip -> ankle), AP sets the foot's pitch.

    Args:
        target: tool frame (wheel centre) position in the chassis frame [m], shape (3,).
        limb: limb number, 1..6.
        foot_pitch: angle of the foot (AP -> tool) below the horizontal [rad]; pi/2 is a
            vertical foot, as for a wheel standing on the ground.
        params: the parameter table.

    Returns:
        Joint angles (HY, HP, KP, KR, AP, AR) [rad], shape (6,), within the joint limits.

    Raises:
        IKError: when the target is out of reach or needs a joint outside its limits.
    """
    p = np.asarray(target, dtype=np.float64)
    what = f"limb{limb}_tool at {np.round(p, 4).tolist()} (chassis frame)"
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise IKError(what, f"target must be a finite (3,) vector, got shape {p.shape}")
    if not 1 <= limb <= params.n_limbs:
        raise IKError(what, f"limb must be 1..{params.n_limbs}, got {limb}")
    azimuth = params.hip_angle(limb)
    d = p - params.hip_radius * np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    c, s = math.cos(azimuth), math.sin(azimuth)
    dx, dy = c * d[0] + s * d[1], -s * d[0] + c * d[1]  # in the hip-yaw frame at HY = 0
    hy = math.atan2(dy, dx)
    u = math.hypot(dx, dy) - params.hip_offset  # horizontal, from the HP axis outwards
    w = -d[2]  # downwards from the HP axis
    uw = u - params.foot_length * math.cos(foot_pitch)  # ankle (AP) point
    ww = w - params.foot_length * math.sin(foot_pitch)
    a, b = params.thigh_length, params.shin_length
    cos_knee = (uw * uw + ww * ww - a * a - b * b) / (2.0 * a * b)
    if not -1.0 <= cos_knee <= 1.0:
        reach = math.hypot(uw, ww)
        raise IKError(
            what,
            f"ankle point {reach:.4f} m from the hip-pitch axis, reachable {abs(a - b):.4f}.."
            f"{a + b:.4f} m",
        )
    kp = math.acos(cos_knee)
    hp = math.atan2(ww, uw) - math.atan2(b * math.sin(kp), a + b * math.cos(kp))
    ap = foot_pitch - hp - kp
    q = np.array([hy, hp, kp, 0.0, ap, 0.0])
    for kind, value in zip(JOINT_KINDS, q, strict=True):
        joint = params.joint(kind)
        if not joint.lower - 1e-12 <= value <= joint.upper + 1e-12:
            raise IKError(
                what,
                f"needs limb{limb}_{kind} = {value:.4f} rad outside [{joint.lower}, {joint.upper}]",
            )
    return q


def base_pose(deck_height: float, params: AthleteParams = PARAMS) -> FloatArray:
    """Free-flyer part of q for a level chassis whose top is ``deck_height`` above the ground.

    Args:
        deck_height: chassis top above the ground [m].
        params: the parameter table.

    Returns:
        ``[x, y, z, qx, qy, qz, qw]``, shape (7,): the chassis centre above the world origin,
        yawed by ``params.world_yaw``.
    """
    z = deck_height - 0.5 * params.chassis_height
    half = 0.5 * params.world_yaw
    return np.array([0.0, 0.0, z, 0.0, 0.0, math.sin(half), math.cos(half)])


def _stance_target(limb: int, reach: float, base_z: float, params: AthleteParams) -> FloatArray:
    """Wheel-centre position (chassis frame) of a stance limb ``reach`` outside its HP axis."""
    azimuth = params.hip_angle(limb)
    radial = params.hip_radius + params.hip_offset + reach
    return np.array(
        [radial * math.cos(azimuth), radial * math.sin(azimuth), params.wheel_radius - base_z]
    )


def stand_configuration(params: AthleteParams = PARAMS) -> FloatArray:
    """The ``stand`` configuration of the floating-base model, shape (43,).

    Raises:
        IKError: when the table asks for an unreachable stance.
    """
    base = base_pose(params.stand_deck_height, params)
    joints = [
        limb_ik(_stance_target(i, params.stand_wheel_reach, base[2], params), i, 0.5 * math.pi)
        for i in range(1, params.n_limbs + 1)
    ]
    return np.concatenate([base, *joints])


def manipulate_tool_target(params: AthleteParams = PARAMS) -> FloatArray:
    """Limb 1's tool position in ``manipulate``, world frame [m], shape (3,)."""
    return np.array([params.manipulate_tool_reach, 0.0, params.manipulate_tool_height])


def manipulate_configuration(
    params: AthleteParams = PARAMS, tool_pitch: float | None = None
) -> FloatArray:
    """The ``manipulate`` configuration of the floating-base model, shape (43,).

    Args:
        params: the parameter table.
        tool_pitch: limb 1's foot pitch [rad]; default ``params.manipulate_tool_pitch``.

    Raises:
        IKError: when the table asks for an unreachable pose.
    """
    pitch = params.manipulate_tool_pitch if tool_pitch is None else tool_pitch
    base = base_pose(params.manipulate_deck_height, params)
    rot = pin.Quaternion(base[6], base[3], base[4], base[5]).toRotationMatrix()
    tool = rot.T @ (manipulate_tool_target(params) - base[:3])  # chassis frame
    joints = [limb_ik(tool, 1, pitch, params)]
    joints += [
        limb_ik(_stance_target(i, params.manipulate_wheel_reach, base[2], params), i, 0.5 * math.pi)
        for i in range(2, params.n_limbs + 1)
    ]
    return np.concatenate([base, *joints])


def acceleration_limits(params: AthleteParams = PARAMS) -> FloatArray:
    """Acceleration limits of the 36 joints in model order [rad/s^2], shape (36,)."""
    per_limb = [params.joint(k).acceleration for k in JOINT_KINDS]
    return np.tile(per_limb, params.n_limbs)


def _build_model(fixed_base: bool, q_lock: FloatArray) -> pin.Model:
    if not URDF_PATH.is_file():
        raise ModelFileError(str(URDF_PATH), "missing: run python -m robot_models.athlete_urdf")
    try:
        model = pin.buildModelFromUrdf(str(URDF_PATH), pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise ModelFileError(str(URDF_PATH), f"Pinocchio cannot parse it: {exc}") from exc
    model.name = NAME
    if fixed_base:
        model = pin.buildReducedModel(model, [model.getJointId("root_joint")], q_lock)
        model.name = NAME
    return model


def load_athlete(fixed_base: bool = False) -> Robot:
    """The ATHLETE robot (see the module docs for frames and configurations).

    Args:
        fixed_base: False: free-flyer root, nq = 43, nv = 42, configurations ``manipulate``
            and ``stand``. True: chassis locked at the ``manipulate`` base pose, nq = nv = 36,
            configuration ``manipulate``.

    Returns:
        The robot; tool frame ``limb1_tool``, stance frames ``limb2_tool`` .. ``limb6_tool``.
    """
    manipulate = manipulate_configuration()
    stand = stand_configuration()
    model = _build_model(fixed_base, manipulate)
    limits = joint_limits_from_model(model, not fixed_base, acceleration_limits())
    if limits.names != joint_names():
        raise ModelFileError(str(URDF_PATH), f"joint order {limits.names} is not the table's")
    configurations = (
        {"manipulate": manipulate[7:]} if fixed_base else {"manipulate": manipulate, "stand": stand}
    )
    return Robot(
        name=NAME,
        model=model,
        floating_base=not fixed_base,
        tool_frame=TOOL_FRAME,
        stance_frames=STANCE_FRAMES,
        limits=limits,
        configurations=configurations,
        stance_height=PARAMS.wheel_radius,
        urdf=URDF_PATH,
    )


def table_limits(params: AthleteParams = PARAMS) -> JointLimits:
    """The joint limits straight from the table (no URDF), in model order."""
    kinds = [params.joint(k) for k in JOINT_KINDS] * params.n_limbs
    return JointLimits(
        names=joint_names(params),
        q_min=np.array([j.lower for j in kinds]),
        q_max=np.array([j.upper for j in kinds]),
        v_max=np.array([j.velocity for j in kinds]),
        a_max=np.array([j.acceleration for j in kinds]),
        effort=np.array([j.effort for j in kinds]),
    )
