"""Generator of ``robot_models/urdf/athlete.urdf`` from the table in :mod:`athlete_params`.

The committed URDF is this generator's output; ``tests/test_athlete_urdf.py`` fails when they
differ. Regenerate after changing the table::

    python -m robot_models.athlete_urdf           # writes robot_models/urdf/athlete.urdf
    python -m robot_models.athlete_urdf --check   # exit 1 if the committed file is stale

Structure (see :mod:`robot_models.athlete_params` for the conventions): root link ``chassis``;
per limb i the links ``limb{i}_{hip,thigh,knee,shin,ankle,foot}`` moved by the revolute joints
``limb{i}_{hy,hp,kp,kr,ap,ar}``, and the link ``limb{i}_tool`` (the wheel, whose frame is the
wheel centre / tool adapter) on the fixed joint ``limb{i}_tool_joint``. Every link frame sits on
its joint's axis and, in the zero pose, has x radially out along the limb and z up. Inertias and
the visual/collision geometry are the primitives described in :mod:`athlete_params`: box beams
for the chassis ring, cylinders for the limb segments and the wheel.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from robot_models.athlete_params import JOINT_KINDS, PARAMS, SOURCES, AthleteParams, Segment

URDF_PATH: Final = Path(__file__).resolve().parent / "urdf" / "athlete.urdf"
"""The committed URDF (package data of :mod:`robot_models`)."""

_HALF_PI: Final = 0.5 * math.pi

# link suffix of the child of each joint kind, in chain order
_CHILD_OF: Final = dict(
    zip(JOINT_KINDS, ("hip", "thigh", "knee", "shin", "ankle", "foot"), strict=True)
)

_MATERIALS: Final = {
    "deck": "0.55 0.57 0.60 1",
    "limb": "0.80 0.80 0.78 1",
    "housing": "0.30 0.32 0.36 1",
    "wheel": "0.15 0.15 0.15 1",
}


def _f(x: float) -> str:
    """A float in the URDF: the shortest text that reads back as the same double.

    Values within 1e-12 of zero (e.g. ``cos(pi / 2)``, round-off of the inertia sums) are
    written as 0, so the file has no noise digits.
    """
    x = float(x)
    return "0" if abs(x) < 1e-12 else repr(x)


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def cylinder_inertia(mass: float, radius: float, length: float, axis: str) -> np.ndarray:
    """Principal moments of a solid cylinder about its centre.

    Args:
        mass: mass [kg].
        radius: radius [m].
        length: length along its axis [m].
        axis: the cylinder axis, "x", "y" or "z".

    Returns:
        (Ixx, Iyy, Izz) [kg m^2], shape (3,).
    """
    along = 0.5 * mass * radius**2
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    moments = np.full(3, across)
    moments["xyz".index(axis)] = along
    return moments


def box_inertia(mass: float, size: ArrayLike) -> np.ndarray:
    """Principal moments of a solid box about its centre.

    Args:
        mass: mass [kg].
        size: edge lengths (sx, sy, sz) along the box axes [m].

    Returns:
        (Ixx, Iyy, Izz) [kg m^2], shape (3,).
    """
    sx, sy, sz = np.asarray(size, dtype=np.float64)
    return mass / 12.0 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])


def chassis_beams(params: AthleteParams = PARAMS) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """The six box beams of the hexagonal ring, joining neighbouring hip-yaw axes.

    Args:
        params: the parameter table.

    Returns:
        One (centre (3,) [m], yaw [rad], size (3,) [m]) per beam, in the chassis frame; the
        beam's x axis runs along the hexagon edge from limb i's corner to limb i + 1's.
    """
    beams = []
    for i in range(1, params.n_limbs + 1):
        a0, a1 = params.hip_angle(i), params.hip_angle(i + 1)
        p0 = params.hip_radius * np.array([math.cos(a0), math.sin(a0), 0.0])
        p1 = params.hip_radius * np.array([math.cos(a1), math.sin(a1), 0.0])
        edge = p1 - p0
        size = np.array([np.linalg.norm(edge), params.chassis_beam_width, params.chassis_height])
        beams.append((0.5 * (p0 + p1), math.atan2(edge[1], edge[0]), size))
    return beams


def chassis_inertia(params: AthleteParams = PARAMS) -> np.ndarray:
    """Rotational inertia of the ring about the chassis centre.

    The ring is six solid box beams of equal mass (``chassis_mass / 6``) along the hexagon's
    edges; each beam's own inertia is rotated into the chassis frame and moved to the centre
    with the parallel-axis theorem.

    Args:
        params: the parameter table.

    Returns:
        Inertia tensor in the chassis frame [kg m^2], shape (3, 3).
    """
    beams = chassis_beams(params)
    mass = params.chassis_mass / len(beams)
    total = np.zeros((3, 3))
    for centre, yaw, size in beams:
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        own = rot @ np.diag(box_inertia(mass, size)) @ rot.T
        total += own + mass * (centre @ centre * np.eye(3) - np.outer(centre, centre))
    return total


def _segment_shape(params: AthleteParams, seg: Segment) -> tuple[str, str, str, np.ndarray]:
    """Origin xyz, origin rpy, geometry element and principal inertia of one limb segment."""
    if seg.axis == "x":
        length = params.segment_length(seg.name)
        xyz = _v(0.5 * length, 0.0, 0.0)
        rpy = _v(0.0, _HALF_PI, 0.0)  # the URDF cylinder's z axis onto the link's x
        geometry = f'<cylinder radius="{_f(seg.radius)}" length="{_f(length)}"/>'
        moments = np.round(cylinder_inertia(seg.mass, seg.radius, length, "x"), 12)
    else:
        xyz = _v(0.0, 0.0, 0.0)
        rpy = _v(_HALF_PI, 0.0, 0.0)  # the URDF cylinder's z axis onto the link's y
        geometry = f'<cylinder radius="{_f(seg.radius)}" length="{_f(seg.width)}"/>'
        moments = np.round(cylinder_inertia(seg.mass, seg.radius, seg.width, "y"), 12)
    return xyz, rpy, geometry, moments


def _inertial(xyz: str, mass: float, moments: np.ndarray, off: Sequence[float] = (0, 0, 0)) -> str:
    ixy, ixz, iyz = off
    return (
        f'    <inertial>\n      <origin xyz="{xyz}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(moments[0])}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" '
        f'iyy="{_f(moments[1])}" iyz="{_f(iyz)}" izz="{_f(moments[2])}"/>\n'
        "    </inertial>\n"
    )


def _shape(xyz: str, rpy: str, geometry: str, material: str) -> str:
    return (
        f'    <visual>\n      <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>\n'
        f'    <collision>\n      <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        f"      <geometry>{geometry}</geometry>\n    </collision>\n"
    )


def _header(params: AthleteParams) -> str:
    lines = [
        '<?xml version="1.0"?>',
        "<!--",
        "  ATHLETE, first generation (JPL 2005): 6 limbs x 6 revolute joints = 36 joints.",
        "  GENERATED by `python -m robot_models.athlete_urdf` from robot_models/athlete_params.py;",
        "  do not edit by hand (tests/test_athlete_urdf.py fails when this file is stale).",
        "  Parameter table ([S] sourced, [E] estimated, [D] design choice of this model):",
    ]
    for name, source in SOURCES.items():
        value = getattr(params, name)
        shown = _f(value) if isinstance(value, float) else str(value)
        if isinstance(value, tuple):
            shown = "(see athlete_params.py)"
        lines.append(f"    {name} = {shown}: {source}".replace("--", "-"))
    lines.append("-->")
    return "\n".join(lines) + "\n"


def generate_urdf(params: AthleteParams = PARAMS) -> str:
    """The URDF text of ATHLETE made from ``params``.

    Args:
        params: the parameter table (default: :data:`athlete_params.PARAMS`).

    Returns:
        The whole URDF document; deterministic (same table, same bytes).
    """
    out = [_header(params), '<robot name="athlete">\n']
    for name, rgba in _MATERIALS.items():
        out.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>\n')

    inertia = np.round(chassis_inertia(params), 9)  # [kg m^2]; drop round-off of the sums
    out.append('  <link name="chassis">\n')
    out.append(
        _inertial(
            _v(0, 0, 0),
            params.chassis_mass,
            np.diag(inertia),
            (inertia[0, 1], inertia[0, 2], inertia[1, 2]),
        )
    )
    for centre, yaw, size in chassis_beams(params):
        geometry = f'<box size="{_v(*size)}"/>'
        out.append(_shape(_v(*centre), _v(0, 0, yaw), geometry, "deck"))
    out.append("  </link>\n")

    for i in range(1, params.n_limbs + 1):
        parent = "chassis"
        angle = params.hip_angle(i)
        for kind in JOINT_KINDS:
            joint = params.joint(kind)
            seg = params.segment(_CHILD_OF[kind])
            child = f"limb{i}_{seg.name}"
            if kind == "hy":
                radius = params.hip_radius
                xyz = _v(radius * math.cos(angle), radius * math.sin(angle), 0)
                rpy = _v(0, 0, angle)
            else:
                prev = params.segments[JOINT_KINDS.index(kind) - 1]
                xyz, rpy = _v(params.segment_length(prev.name), 0, 0), _v(0, 0, 0)
            axis = _v(*(1.0 if a == joint.axis else 0.0 for a in "xyz"))
            out.append(
                f'  <joint name="limb{i}_{kind}" type="revolute">\n'
                f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
                f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n    <axis xyz="{axis}"/>\n'
                f'    <limit lower="{_f(joint.lower)}" upper="{_f(joint.upper)}" '
                f'effort="{_f(joint.effort)}" velocity="{_f(joint.velocity)}"/>\n'
                "  </joint>\n"
            )
            cxyz, crpy, geometry, moments = _segment_shape(params, seg)
            material = "limb" if seg.axis == "x" else "housing"
            out.append(
                f'  <link name="{child}">\n'
                + _inertial(cxyz, seg.mass, moments)
                + _shape(cxyz, crpy, geometry, material)
                + "  </link>\n"
            )
            parent = child
        wheel = f'<cylinder radius="{_f(params.wheel_radius)}" length="{_f(params.wheel_width)}"/>'
        moments = cylinder_inertia(params.wheel_mass, params.wheel_radius, params.wheel_width, "y")
        moments = np.round(moments, 12)
        out.append(
            f'  <joint name="limb{i}_tool_joint" type="fixed">\n'
            f'    <parent link="{parent}"/>\n    <child link="limb{i}_tool"/>\n'
            f'    <origin xyz="{_v(params.foot_length, 0, 0)}" rpy="0 0 0"/>\n'
            "  </joint>\n"
            f'  <link name="limb{i}_tool">\n'
            + _inertial(_v(0, 0, 0), params.wheel_mass, moments)
            + _shape(_v(0, 0, 0), _v(_HALF_PI, 0, 0), wheel, "wheel")
            + "  </link>\n"
        )
    out.append("</robot>\n")
    return "".join(out)


def write_urdf(path: Path = URDF_PATH, params: AthleteParams = PARAMS) -> Path:
    """Write :func:`generate_urdf` to ``path`` (default: the committed file); return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(generate_urdf(params), encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Regenerate (or with ``--check`` verify) the committed URDF; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m robot_models.athlete_urdf")
    parser.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    parser.add_argument("-o", "--output", type=Path, default=URDF_PATH, help="URDF to write")
    args = parser.parse_args(argv)
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.exists() else ""
        if current != generate_urdf():
            print(f"{args.output} is stale: run python -m robot_models.athlete_urdf")
            return 1
        print(f"{args.output} is up to date")
        return 0
    print(f"wrote {write_urdf(args.output)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
