"""3D pictures of a robot in a configuration: links, frames, ground, support polygon.

Drawn with matplotlib's object API on an Agg canvas (no pyplot, no display, no global backend
change). What is drawn:

- the skeleton: a line from each joint's origin to its child joints' origins and to the tool
  and stance frames (a free-flyer root draws no spokes);
- the URDF's primitive collision shapes (boxes and cylinders), when the URDF has no meshes
  (ATHLETE); robots with mesh geometry (panda, ur5) are drawn as skeletons;
- the world frame and the tool frame as red/green/blue (x/y/z) axes; stance frames as dots;
- the ground plane z = 0; for a robot with stance frames, the support polygon of the stance
  wheels' contact points, the centre of mass and its ground projection, with the margin;
- a legend of every kind of thing drawn, and a caption under the axes: the robot, the
  configuration, its joint count and base, and what the picture shows.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from numpy.typing import ArrayLike

from robot_models.kinematics import Kinematics
from robot_models.robot import FloatArray, Robot
from robot_models.support import com_margin, contact_points, convex_hull

_SEGMENTS = 20  # facets of a drawn cylinder
_AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
_CAPTION_LINE = 110  # characters per caption line


def _legend(ax: Any, shapes: bool, support: bool) -> None:
    """One legend entry per kind of thing drawn, under the axes."""
    handles: list[Any] = [
        Line2D([], [], color="#202020", linewidth=1.4, marker="o", markersize=2.5,
               label="links (joint to joint)"),
        *(Line2D([], [], color=c, linewidth=2.0, label=f"{a} axis (world and tool frames)")
          for a, c in zip("xyz", _AXIS_COLOURS, strict=True)),
        Patch(facecolor="#d8cfb8", alpha=0.6, label="ground, z = 0"),
    ]  # fmt: skip
    if shapes:
        handles.append(Patch(facecolor="#c8c8c0", edgecolor="#8c9196", label="collision shapes"))
    if support:
        handles += [
            Patch(facecolor="#2ca02c", alpha=0.35, edgecolor="#1d6b1d", label="support polygon"),
            Line2D([], [], color="#1d6b1d", marker="o", linestyle="",
                   label="stance contacts (feet, wheels)"),
            Line2D([], [], color="#9467bd", marker="*", linestyle="--", markersize=9,
                   label="centre of mass, and its ground projection"),
        ]  # fmt: skip
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)


def _box_faces(half: FloatArray, pose: pin.SE3) -> list[FloatArray]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = (pose.rotation @ (signs * half).T).T + pose.translation
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [corners[list(f)] for f in quads]


def _cylinder_faces(radius: float, half_length: float, pose: pin.SE3) -> list[FloatArray]:
    angles = np.linspace(0.0, 2.0 * math.pi, _SEGMENTS + 1)
    ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
    bottom = np.column_stack([ring, np.full(len(ring), -half_length)])
    top = np.column_stack([ring, np.full(len(ring), half_length)])
    bottom = (pose.rotation @ bottom.T).T + pose.translation
    top = (pose.rotation @ top.T).T + pose.translation
    faces = [np.array([bottom[k], bottom[k + 1], top[k + 1], top[k]]) for k in range(_SEGMENTS)]
    faces += [bottom[:-1], top[:-1]]
    return faces


def _geometry_faces(robot: Robot, kin: Kinematics) -> list[tuple[list[FloatArray], str]]:
    """Faces of the URDF's primitive collision shapes, with a colour per link kind."""
    if robot.urdf is None or "<mesh" in robot.urdf.read_text(encoding="utf-8"):
        return []
    geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf), pin.GeometryType.COLLISION)
    out = []
    for obj in geom.geometryObjects:
        pose = kin.joint_placement(obj.parentJoint) * obj.placement
        shape = obj.geometry
        kind = type(shape).__name__
        if kind == "Box":
            faces = _box_faces(np.asarray(shape.halfSide), pose)
        elif kind == "Cylinder":
            faces = _cylinder_faces(float(shape.radius), float(shape.halfLength), pose)
        else:
            continue
        name = obj.name
        colour = "#8c9196"
        if name.startswith("limb1_"):
            colour = "#f0a030"
        elif "_tool" in name:
            colour = "#3a3a3a"
        elif "_knee" in name or "_ankle" in name or "_hip" in name:
            colour = "#5a6270"
        elif name.startswith("limb"):
            colour = "#c8c8c0"
        out.append((faces, colour))
    return out


def _skeleton(robot: Robot, kin: Kinematics, base_spokes: bool) -> list[FloatArray]:
    """Line segments (2, 3) between joint origins, and from joints to tool/stance frames.

    ``base_spokes``: join the joints on the world (an arm's first joint) to the world origin.
    Joints on a free flyer get no spokes.
    """
    model = robot.model
    lines = []
    for j in range(1, model.njoints):
        parent = model.parents[j]
        if model.joints[j].shortname() == "JointModelFreeFlyer":
            continue
        if parent == 0 and not base_spokes:
            continue
        if parent > 0 and model.joints[parent].shortname() == "JointModelFreeFlyer":
            continue
        start = np.zeros(3) if parent == 0 else kin.joint_position(parent)
        lines.append(np.array([start, kin.joint_position(j)]))
    for frame in (robot.tool_frame, *robot.stance_frames):
        joint = model.frames[robot.frame_id(frame)].parentJoint
        lines.append(np.array([kin.joint_position(joint), kin.position(frame)]))
    return lines


def _ground_frames(robot: Robot, kin: Kinematics) -> list[str]:
    """Stance frames, and the tool frame, that touch the ground (within 1 mm)."""
    if not robot.stance_frames:
        return []
    frames = (*robot.stance_frames, robot.tool_frame)
    return [f for f in frames if abs(kin.position(f)[2] - robot.stance_height) < 1e-3]


def _axes(ax: Any, origin: FloatArray, rotation: FloatArray, length: float) -> None:
    for k in range(3):
        tip = origin + length * rotation[:, k]
        ax.plot(*np.stack([origin, tip]).T, color=_AXIS_COLOURS[k], linewidth=2.0)


def draw_robot(
    robot: Robot,
    q: ArrayLike,
    path: Path,
    *,
    title: str = "",
    elev: float = 24.0,
    azim: float = -40.0,
    dpi: int = 150,
) -> Path:
    """Draw ``robot`` at configuration ``q`` to a PNG file.

    Args:
        robot: the robot.
        q: configuration, shape (nq,).
        path: output PNG file; its folder is created.
        title: picture title (default: the robot's name).
        elev: camera elevation [deg].
        azim: camera azimuth [deg].
        dpi: resolution [dots per inch] of the 8 x 6 inch figure.

    Returns:
        ``path``.
    """
    kin = Kinematics(robot)
    kin.update(q)
    fig = Figure(figsize=(8.0, 6.0))
    ax: Any = fig.add_subplot(projection="3d")
    points = [np.zeros(3)]

    shapes = _geometry_faces(robot, kin)
    if shapes:  # one collection, so that matplotlib depth-sorts all faces together
        faces = [face for group, _ in shapes for face in group]
        colours = [colour for group, colour in shapes for _ in group]
        ax.add_collection3d(
            Poly3DCollection(
                faces, facecolors=colours, edgecolors="#00000018", linewidths=0.2, shade=True
            )
        )
        points.extend(p for face in faces for p in face)
    for line in _skeleton(robot, kin, base_spokes=not shapes):
        ax.plot(*line.T, color="#202020", linewidth=1.4, marker="o", markersize=2.5)
        points.extend(line)

    pts = np.array(points)
    size = float(np.max(np.ptp(pts, axis=0)))
    reach = max(size, 0.5)
    _axes(ax, np.zeros(3), np.eye(3), 0.15 * reach)
    _axes(ax, kin.position(robot.tool_frame), kin.rotation(robot.tool_frame), 0.12 * reach)
    label = kin.position(robot.tool_frame) + np.array([0.0, 0.0, 0.12 * reach])
    ax.text(*label, robot.tool_frame, fontsize=8, zorder=10)

    lo = np.min(pts[:, :2], axis=0) - 0.15 * reach
    hi = np.max(pts[:, :2], axis=0) + 0.15 * reach
    mid, span = 0.5 * (lo + hi), float(np.max(hi - lo))  # square ground, equal scales
    lo, hi = mid - 0.5 * span, mid + 0.5 * span
    ground = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
    ax.add_collection3d(Poly3DCollection([ground], facecolor="#d8cfb8", alpha=0.35))

    caption = title or robot.name
    if shapes:
        caption += f"\nhighest point {float(np.max(pts[:, 2])):.2f} m above the ground"
    base = "floating base" if robot.stance_frames else "fixed base"
    notes = [
        f"{robot.name}: {robot.model.nq} configuration variables, {base}.",
        f"The tool frame {robot.tool_frame!r} is labelled; axes are 15 % (world) and 12 % (tool)"
        " of the robot's size.",
        "Links are drawn as lines between joint origins"
        + (", with the URDF's collision boxes and cylinders." if shapes else "."),
    ]
    on_ground = _ground_frames(robot, kin)
    if len(on_ground) >= 3:
        contacts = contact_points(kin, on_ground)
        hull = convex_hull(contacts)
        polygon = np.column_stack([hull, np.full(len(hull), 1e-3)])
        ax.add_collection3d(
            Poly3DCollection([polygon], facecolor="#2ca02c", alpha=0.35, edgecolor="#1d6b1d")
        )
        ax.scatter(*contacts.T, color="#1d6b1d", s=12)
        com = kin.com()
        ax.scatter(*com, color="#9467bd", s=40, marker="*")
        ax.plot([com[0], com[0]], [com[1], com[1]], [com[2], 0.0], "--", color="#9467bd")
        ax.scatter(com[0], com[1], 0.0, color="#9467bd", s=20)
        margin = com_margin(kin, on_ground)
        caption += (
            f"\nCoM {margin:.2f} m inside the support polygon of {len(on_ground)} stance contacts"
        )
        notes.append(
            "Green: the convex hull of the stance contacts on the ground; the star is the centre"
            " of mass, its margin the distance from its ground projection to the hull's edge."
        )

    lo3 = np.append(lo, 0.0)
    hi3 = np.append(hi, max(float(np.max(pts[:, 2])), 0.1 * reach))
    ax.set_xlim(lo3[0], hi3[0])
    ax.set_ylim(lo3[1], hi3[1])
    ax.set_zlim(lo3[2], hi3[2])
    ax.set_box_aspect(tuple(hi3 - lo3), zoom=1.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=elev, azim=azim)
    ax.set_title(caption, fontsize=10)
    _legend(ax, bool(shapes), len(on_ground) >= 3)
    lines = textwrap.wrap(" ".join(notes), width=_CAPTION_LINE)
    fig.text(0.01, 0.01, "\n".join(lines), ha="left", va="bottom", fontsize=7)
    fig.tight_layout(rect=(0.0, 0.03 * len(lines) + 0.01, 1.0, 1.0))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.15)
    return path
