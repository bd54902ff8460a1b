"""The robot as triangle meshes per joint, for the web view: from its URDF, or a stick model.

:func:`robot_parts` gives the robot as a list of :class:`Part`: triangles fixed to one joint
of the Pinocchio model (all the geometry objects of one joint and colour merged into one
mesh, so that a frame of the view moves one scene node per part, not one per URDF shape).
:func:`part_poses` places the parts for a configuration ``q``.

Which geometry (``geometry``):

- ``"visual"`` / ``"collision"``: the URDF's visual or collision geometry, read by
  Pinocchio (``pin.buildGeomFromUrdf``; meshes are read by Pinocchio's own mesh loader, so
  ``.dae``, ``.stl`` and ``.obj`` files all work and nothing else is needed). Primitive
  shapes (box, cylinder, sphere, capsule) are tessellated here.
- ``"skeleton"``: a stick model of the kinematic tree (capsules from each joint's origin to
  its children's, and to the tool and stance frames), as :mod:`robot_models.drawing` draws it;
  for a robot without geometry, or whose meshes are missing.
- ``"auto"`` (default): visual geometry when it has at most ``max_triangles`` triangles, else
  collision geometry under the same bound, else the stick model. Of the shipped robots the
  Anymal + Kinova and the B1 + Z1 fall back to their collision geometry (0.5 and 1.0 million
  visual triangles), every other one shows its visual geometry; ATHLETE's generated URDF has
  primitive shapes only.

Meshes are found through the robot's ``package_dirs`` (for an ``erd:`` URDF, example-robot-data's
own folders unless the robot file names others).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from robot_models import FloatArray, Robot

Geometry = Literal["auto", "visual", "collision", "skeleton"]
GEOMETRIES: Final = ("auto", "visual", "collision", "skeleton")
"""The values of ``geometry``."""

MAX_TRIANGLES: Final = 500_000
"""Largest number of triangles ``"auto"`` sends to a browser (about 12 MB of mesh)."""

GREY: Final = (165, 170, 180)
"""Colour of a part whose URDF gives none (sRGB, 0-255); Pinocchio reads no colour as 0.9 grey,
which would vanish on the page's white background."""


@dataclass(frozen=True)
class Part:
    """Triangles fixed to one joint of the model.

    Attributes:
        name: a scene-node name, unique within the robot.
        joint: the Pinocchio joint the part moves with (0: the world).
        vertices: vertex positions in the joint's frame [m], shape (V, 3), float32.
        faces: vertex indices of the triangles, shape (F, 3), uint32.
        colour: sRGB colour, three integers 0-255.
        opacity: 1 opaque, 0 invisible.
    """

    name: str
    joint: int
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    colour: tuple[int, int, int]
    opacity: float = 1.0

    @property
    def n_triangles(self) -> int:
        """Number of triangles."""
        return int(self.faces.shape[0])


def _package_dirs(robot: Robot) -> list[str]:
    """The robot file's package directories (example-robot-data's for an ``erd:`` URDF)."""
    return [str(p) for p in robot.package_dirs]


# ---------------------------------------------------------------- primitive tessellation


def _box(half: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    vertices = signs * np.asarray(half, dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for a, b, c, d in quads:
        faces += [(a, b, c), (a, c, d)]
    return vertices, np.array(faces, dtype=np.int64)


def _revolved(profile: FloatArray, segments: int = 24) -> tuple[FloatArray, NDArray[np.int64]]:
    """A surface of revolution about z: ``profile`` rows (radius, z), first and last on the axis."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    rings = []
    for r, z in profile:
        rings.append(
            np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(segments, z)])
        )
    vertices = np.concatenate(rings)
    faces = []
    for i in range(len(profile) - 1):
        for k in range(segments):
            a = i * segments + k
            b = i * segments + (k + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)]
    return vertices, np.array(faces, dtype=np.int64)


def _cylinder(radius: float, half_length: float) -> tuple[FloatArray, NDArray[np.int64]]:
    r, h = radius, half_length
    return _revolved(np.array([[0.0, -h], [r, -h], [r, h], [0.0, h]]))


def _sphere_profile(radius: float, z0: float, sign: float, n: int = 6) -> list[list[float]]:
    out = []
    for k in range(n + 1):
        phi = (math.pi / 2) * k / n  # from the pole to the equator
        out.append([radius * math.sin(phi), z0 + sign * radius * math.cos(phi)])
    return out


def _sphere(radius: float) -> tuple[FloatArray, NDArray[np.int64]]:
    bottom = _sphere_profile(radius, 0.0, -1.0)
    top = _sphere_profile(radius, 0.0, 1.0)[::-1]
    return _revolved(np.array(bottom + top[1:]))


def _capsule(radius: float, half_length: float) -> tuple[FloatArray, NDArray[np.int64]]:
    bottom = _sphere_profile(radius, -half_length, -1.0)
    top = _sphere_profile(radius, half_length, 1.0)[::-1]
    return _revolved(np.array(bottom + top))


def _bvh(geometry: object) -> tuple[FloatArray, NDArray[np.int64]]:
    """The triangles Pinocchio's mesh loader read into a coal BVH model."""
    bvh: Any = geometry
    vertices: FloatArray = np.array(bvh.vertices(), dtype=np.float64)
    n = int(bvh.num_tris)
    faces = np.empty((n, 3), dtype=np.int64)
    tri = bvh.tri_indices
    for i in range(n):
        t = tri(i)
        faces[i] = (t[0], t[1], t[2])
    return vertices, faces


def _shape_mesh(geometry: object) -> tuple[FloatArray, NDArray[np.int64]] | None:
    kind = type(geometry).__name__
    if kind == "Box":
        return _box(np.asarray(geometry.halfSide))  # type: ignore[attr-defined]
    if kind == "Cylinder":
        return _cylinder(float(geometry.radius), float(geometry.halfLength))  # type: ignore[attr-defined]
    if kind == "Sphere":
        return _sphere(float(geometry.radius))  # type: ignore[attr-defined]
    if kind == "Capsule":
        return _capsule(float(geometry.radius), float(geometry.halfLength))  # type: ignore[attr-defined]
    if hasattr(geometry, "num_tris") and hasattr(geometry, "tri_indices"):
        return _bvh(geometry)
    return None


def _triangles(geometry: object) -> int:
    kind = type(geometry).__name__
    if kind in ("Box",):
        return 12
    if kind in ("Cylinder", "Sphere", "Capsule"):
        return 24 * 14
    return int(getattr(geometry, "num_tris", 0))


def _athlete_colour(name: str) -> tuple[int, int, int] | None:
    """ATHLETE's link colours of :mod:`robot_models.drawing` (its URDF names no materials)."""
    if name.startswith("limb1_"):
        return (240, 160, 48)
    if "_tool" in name:
        return (58, 58, 58)
    if "_knee" in name or "_ankle" in name or "_hip" in name:
        return (90, 98, 112)
    if name.startswith("limb"):
        return (200, 200, 192)
    return None


def _rgb(rgba: FloatArray) -> tuple[int, int, int]:
    """An RGBA colour in [0, 1] as sRGB integers 0-255 (Pinocchio's default grey: :data:`GREY`)."""
    if np.allclose(rgba[:3], 0.9):
        return GREY
    r, g, b = (round(255 * min(max(float(c), 0.0), 1.0)) for c in rgba[:3])
    return (r, g, b)


def _geometry_model(robot: Robot, kind: Literal["visual", "collision"]) -> pin.GeometryModel:
    """The URDF's geometry of ``kind``.

    Raises:
        ViewGeometryError: no URDF, or Pinocchio cannot read its geometry (a missing mesh).
    """
    if robot.urdf is None:
        raise ViewGeometryError(f"robot {robot.name!r} has no URDF to read geometry from")
    gtype = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
    try:
        return pin.buildGeomFromUrdf(
            robot.model, str(robot.urdf), gtype, package_dirs=_package_dirs(robot)
        )
    except (RuntimeError, ValueError, OSError) as exc:
        raise ViewGeometryError(f"{robot.urdf}: cannot read its {kind} geometry: {exc}") from exc


class ViewGeometryError(RuntimeError):
    """The robot's geometry cannot be read (the view falls back to the stick model)."""


def count_triangles(geometry_model: pin.GeometryModel) -> int:
    """Triangles the parts of a geometry model would have (primitives as tessellated here)."""
    return sum(_triangles(obj.geometry) for obj in geometry_model.geometryObjects)


def geometry_parts(robot: Robot, geometry_model: pin.GeometryModel) -> list[Part]:
    """The parts of a Pinocchio geometry model: per joint and colour, merged, in joint frames."""
    athlete = robot.urdf is not None and robot.urdf.name == "athlete.urdf"  # generated: no colours
    groups: dict[tuple[int, tuple[int, int, int], float], list[FloatArray]] = {}
    faces_of: dict[tuple[int, tuple[int, int, int], float], list[NDArray[np.int64]]] = {}
    for obj in geometry_model.geometryObjects:
        mesh = _shape_mesh(obj.geometry)
        if mesh is None or len(mesh[1]) == 0:
            continue
        vertices, faces = mesh
        placement = obj.placement
        vertices = vertices @ np.asarray(placement.rotation).T + np.asarray(placement.translation)
        rgba = np.asarray(obj.meshColor, dtype=float)
        colour = _athlete_colour(obj.name) if athlete else None
        if colour is None:
            colour = _rgb(rgba)
        opacity = float(min(max(rgba[3], 0.05), 1.0)) if rgba.shape[0] > 3 else 1.0
        key = (int(obj.parentJoint), colour, opacity)
        offset = sum(len(v) for v in groups.get(key, []))
        groups.setdefault(key, []).append(vertices)
        faces_of.setdefault(key, []).append(faces + offset)
    parts = []
    for k, (key, vs) in enumerate(groups.items()):
        joint, colour, opacity = key
        parts.append(
            Part(
                name=f"part{k}_{robot.model.names[joint]}",
                joint=joint,
                vertices=np.concatenate(vs).astype(np.float32),
                faces=np.concatenate(faces_of[key]).astype(np.uint32),
                colour=colour,
                opacity=opacity,
            )
        )
    return parts


def _segment_mesh(
    a: FloatArray, b: FloatArray, radius: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A capsule from ``a`` to ``b`` (both in one frame) [m]."""
    axis = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    length = float(np.linalg.norm(axis))
    vertices, faces = _capsule(radius, length / 2.0)
    if length > 1e-9:
        z = axis / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rotation = np.column_stack([x, np.cross(z, x), z])
        vertices = vertices @ rotation.T
    return vertices + (np.asarray(a) + np.asarray(b)) / 2.0, faces


def skeleton_parts(robot: Robot, q: FloatArray | None = None) -> list[Part]:
    """The stick model: a capsule from each joint's origin to each child's and to the frames.

    The capsules are fixed to the parent joint (the child's placement in it is constant), so
    they move with the robot; their radius is 2 % of the robot's reach, at least 1 cm.
    """
    model = robot.model
    qq = np.asarray(robot.configuration(robot.default_configuration) if q is None else q)
    data = model.createData()
    pin.forwardKinematics(model, data, qq)
    pin.updateFramePlacements(model, data)
    reach = max(
        (
            float(np.linalg.norm(data.oMi[j].translation - data.oMi[1].translation))
            for j in range(1, model.njoints)
        ),
        default=0.5,
    )
    frames = [robot.frame_id(f) for f in (robot.tool_frame, *robot.stance_frames)]
    radius = max(0.01, 0.02 * max(reach, float(np.linalg.norm(data.oMf[frames[0]].translation))))
    links: dict[int, list[tuple[FloatArray, NDArray[np.int64]]]] = {}
    for j in range(1, model.njoints):
        parent = int(model.parents[j])
        if model.joints[j].shortname() == "JointModelFreeFlyer":
            continue
        child = np.asarray(model.jointPlacements[j].translation)  # in the parent's frame
        links.setdefault(parent, []).append(_segment_mesh(np.zeros(3), child, radius))
    for fid in frames:
        frame = model.frames[fid]
        links.setdefault(int(frame.parentJoint), []).append(
            _segment_mesh(np.zeros(3), np.asarray(frame.placement.translation), radius * 0.8)
        )
    parts = []
    for joint, meshes in links.items():
        offset = 0
        vs, fs = [], []
        for v, f in meshes:
            vs.append(v)
            fs.append(f + offset)
            offset += len(v)
        parts.append(
            Part(
                name=f"stick_{model.names[joint]}",
                joint=joint,
                vertices=np.concatenate(vs).astype(np.float32),
                faces=np.concatenate(fs).astype(np.uint32),
                colour=(150, 160, 175),
            )
        )
    return parts


def robot_parts(
    robot: Robot, geometry: Geometry = "auto", max_triangles: int = MAX_TRIANGLES
) -> tuple[list[Part], str]:
    """The robot's parts and which geometry they are ("visual", "collision" or "skeleton").

    Args:
        robot: the robot.
        geometry: one of :data:`GEOMETRIES` (module docstring).
        max_triangles: the bound of ``"auto"``.

    Raises:
        ViewGeometryError: ``geometry`` is "visual" or "collision" and cannot be read, or is
            not one of :data:`GEOMETRIES`.
    """
    if geometry not in GEOMETRIES:
        raise ViewGeometryError(f"geometry {geometry!r} is not one of {', '.join(GEOMETRIES)}")
    if geometry == "skeleton":
        return skeleton_parts(robot), "skeleton"
    if geometry in ("visual", "collision"):
        parts = geometry_parts(robot, _geometry_model(robot, geometry))
        return (parts, geometry) if parts else (skeleton_parts(robot), "skeleton")
    kinds: Sequence[Literal["visual", "collision"]] = ("visual", "collision")
    for kind in kinds:
        try:
            gm = _geometry_model(robot, kind)
        except ViewGeometryError:
            continue
        if 0 < count_triangles(gm) <= max_triangles:
            parts = geometry_parts(robot, gm)
            if parts:
                return parts, kind
    return skeleton_parts(robot), "skeleton"


def part_poses(
    robot: Robot, data: pin.Data, q: FloatArray, parts: Sequence[Part]
) -> tuple[FloatArray, FloatArray]:
    """Where the parts are at configuration ``q``.

    Args:
        robot: the robot.
        data: a Pinocchio data of ``robot.model`` (overwritten).
        q: the configuration, shape (nq,).
        parts: the parts.

    Returns:
        ``(positions (P, 3) [m], wxyz (P, 4))``: each part's joint frame in the world, the
        orientation as a unit quaternion (w, x, y, z).
    """
    pin.forwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    positions = np.empty((len(parts), 3))
    wxyz = np.empty((len(parts), 4))
    for k, part in enumerate(parts):
        pose = data.oMi[part.joint]
        positions[k] = pose.translation
        xyzw = pin.Quaternion(pose.rotation).coeffs()
        wxyz[k] = (xyzw[3], xyzw[0], xyzw[1], xyzw[2])
    return positions, wxyz


def tool_position(robot: Robot, data: pin.Data) -> FloatArray:
    """The tool frame's position [m], shape (3,), after :func:`part_poses` (same ``data``)."""
    fid = robot.frame_id(robot.tool_frame)
    return np.asarray(pin.updateFramePlacement(robot.model, data, fid).translation, dtype=float)


def bounds(robot: Robot, q: FloatArray, parts: Sequence[Part]) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned bounds of the parts at ``q``: (lower (3,), upper (3,)) [m]."""
    data = robot.model.createData()
    positions, wxyz = part_poses(robot, data, q, parts)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for k, part in enumerate(parts):
        rotation = pin.Quaternion(wxyz[k, 0], wxyz[k, 1], wxyz[k, 2], wxyz[k, 3]).matrix()
        world = part.vertices.astype(float) @ rotation.T + positions[k]
        lo = np.minimum(lo, world.min(axis=0))
        hi = np.maximum(hi, world.max(axis=0))
    if not np.all(np.isfinite(lo)):
        return np.zeros(3) - 0.5, np.zeros(3) + 0.5
    return lo, hi
