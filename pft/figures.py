"""Drawings of tubes for PNG figures: ``pft show-tube`` and the demo's path figure.

A tube is drawn as its mean (a black dashed line, on top of everything it shares the picture
with) and its boundary: the ``chi2_d(level)`` contour of each step's Gaussian (``level`` =
0.95: the region holding 95 % of the probability; a tool there has Mahalanobis distance
``sqrt(chi2_d(level))``, the executor's "inside"). In 3D the boundary is drawn as the three
principal sections of the ellipsoid at evenly spaced steps; in a top view (x, y) as the shadow
of that ellipsoid, which is the ellipse of the x-y block of the covariance at the same
Mahalanobis radius. A 2-D tube's boundary is its ellipses.

Every figure has a legend, axis units and a caption line under it saying what is shown
(:func:`add_caption`). Matplotlib runs with the Agg backend: nothing opens a window.

- :func:`tube_figure`: a tube alone, or with the demonstrations it came from (``pft show-tube``).
- :func:`draw_tube_3d`, :func:`draw_tube_2d`, :func:`draw_cuboid_3d`, :func:`draw_markers`,
  :func:`set_equal_3d`: the parts, also used by :func:`pft.demo_report.write_figures`.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from pft.errors import PftError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from learner.demonstration import Demonstration
    from learner.tube import Tube

LEVEL: Final = 0.95
"""Probability inside the drawn tube boundary."""
SECTIONS: Final = 14
"""Steps at which the boundary is drawn (evenly spaced, the first and the last included)."""
MEAN_STYLE: Final[dict[str, Any]] = {"color": "black", "ls": (0, (5, 2)), "lw": 1.6}
"""The tube mean's line: black, dashed, so that a path under it still shows between dashes."""
BOUNDARY_COLOR: Final = "tab:blue"
DEMO_COLOR: Final = "0.55"
MARKERS: Final[dict[str, dict[str, Any]]] = {
    "start": {"marker": "o", "color": "tab:green", "s": 150},
    "grasp": {"marker": "v", "color": "tab:purple", "s": 120},
    "release": {"marker": "^", "color": "tab:orange", "s": 120},
    "end": {"marker": "s", "color": "tab:red", "s": 60},
    "push": {"marker": "X", "color": "black", "s": 40},
}
"""Marker shape, colour and size [pt^2] of each event on a path (:func:`draw_markers`), drawn in
this order and smaller as they go: events at one place (a push at the grasp) stay visible."""


class FigureError(PftError):
    """A figure cannot be drawn from what was given (the message says what is wrong)."""


def boundary(dim: int, level: float = LEVEL) -> float:
    """The Mahalanobis radius holding ``level`` of a ``dim``-D Gaussian, sqrt(chi2_dim(level))."""
    from scipy.stats import chi2

    return math.sqrt(float(chi2.ppf(level, dim)))


def section_steps(n_steps: int, count: int = SECTIONS) -> np.ndarray:
    """``count`` evenly spaced step indices of ``n_steps`` (first and last included), unique."""
    if n_steps <= 0:
        return np.zeros(0, dtype=int)
    return np.unique(np.linspace(0, n_steps - 1, min(count, n_steps)).round().astype(int))


def ellipsoid_sections(
    mean: np.ndarray, cov: np.ndarray, radius: float, n: int = 48
) -> list[np.ndarray]:
    """The three principal sections of the ellipsoid ``(p - mean)' cov^-1 (p - mean) = radius^2``.

    Args:
        mean: centre, shape (3,) [m].
        cov: covariance, shape (3, 3) [m^2].
        radius: Mahalanobis radius [-].
        n: points per section.

    Returns:
        Three closed rings, each shape (n, 3) [m].
    """
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.clip(w, 0.0, None)
    u = np.linspace(0.0, 2.0 * np.pi, n)
    rings = []
    for i in range(3):
        a, b = [j for j in range(3) if j != i]
        ring = np.outer(np.cos(u), v[:, a] * math.sqrt(w[a])) + np.outer(
            np.sin(u), v[:, b] * math.sqrt(w[b])
        )
        rings.append(radius * ring + mean)
    return rings


def draw_tube_3d(
    ax: Any,
    mean: np.ndarray,
    cov: np.ndarray,
    *,
    radius: float,
    sections: int = SECTIONS,
    label: str = "tube mean",
) -> None:
    """Draw a 3-D tube on 3-D axes: boundary sections (blue) under its mean (black, dashed).

    Args:
        ax: matplotlib 3-D axes (made with ``computed_zorder=False`` for the mean to stay on top).
        mean: tube mean, shape (N, 3) [m].
        cov: tube covariances, shape (N, 3, 3) [m^2].
        radius: Mahalanobis radius of the boundary (:func:`boundary`).
        sections: steps at which the boundary is drawn.
        label: the mean's legend entry.
    """
    first = True
    for k in section_steps(mean.shape[0], sections):
        for ring in ellipsoid_sections(mean[k], cov[k], radius):
            ax.plot(
                ring[:, 0], ring[:, 1], ring[:, 2], color=BOUNDARY_COLOR, lw=0.5, alpha=0.5,
                zorder=1, label=f"tube boundary, {100 * LEVEL:.0f} % (sections)" if first else None,
            )  # fmt: skip
            first = False
    ax.plot(mean[:, 0], mean[:, 1], mean[:, 2], zorder=6, label=label, **MEAN_STYLE)


def draw_tube_2d(
    ax: Axes,
    mean: np.ndarray,
    cov: np.ndarray,
    *,
    radius: float,
    sections: int = 30,
    label: str = "tube mean",
    boundary_label: str | None = None,
) -> None:
    """Draw a tube's x-y picture on 2-D axes: boundary ellipses (blue) under its mean.

    For a 3-D tube pass ``mean[:, :2]``, ``cov[:, :2, :2]`` and the 3-D radius: the ellipses
    are then the shadows of the 3-D boundary ellipsoids on the x-y plane.

    Args:
        ax: matplotlib axes.
        mean: shape (N, 2).
        cov: shape (N, 2, 2).
        radius: Mahalanobis radius of the boundary.
        sections: steps at which an ellipse is drawn.
        label: the mean's legend entry.
        boundary_label: the ellipses' legend entry (default: "tube boundary, 95 %").
    """
    from matplotlib.patches import Ellipse

    text = boundary_label or f"tube boundary, {100 * LEVEL:.0f} %"
    for i, k in enumerate(section_steps(mean.shape[0], sections)):
        w, v = np.linalg.eigh(0.5 * (cov[k] + cov[k].T))
        w = np.clip(w, 0.0, None)
        angle = math.degrees(math.atan2(v[1, 1], v[0, 1]))
        ax.add_patch(
            Ellipse(
                (float(mean[k, 0]), float(mean[k, 1])), 2 * radius * math.sqrt(w[1]),
                2 * radius * math.sqrt(w[0]), angle=angle, fill=False, edgecolor=BOUNDARY_COLOR,
                lw=0.6, alpha=0.7, zorder=1, label=text if i == 0 else None,
            )
        )  # fmt: skip
    ax.plot(mean[:, 0], mean[:, 1], zorder=6, label=label, **MEAN_STYLE)


def draw_markers(ax: Any, points: dict[str, np.ndarray], three_d: bool) -> None:
    """Mark events on a path: each name of :data:`MARKERS` present in ``points``, in that order.

    Args:
        ax: 2-D or 3-D axes.
        points: event name -> position, shape (2,) or (3,) [m]; names outside
            :data:`MARKERS` get a black dot.
        three_d: draw on 3-D axes (all three coordinates) or 2-D (x, y).
    """
    names = [n for n in MARKERS if n in points] + [n for n in points if n not in MARKERS]
    for name in names:
        style = MARKERS.get(name, {"marker": ".", "color": "black", "s": 40})
        p = np.asarray(points[name], dtype=float)
        kwargs = {"edgecolors": "black", "linewidths": 0.7, "zorder": 10, "label": name}
        if three_d:
            ax.scatter(p[0], p[1], p[2], depthshade=False, **kwargs, **style)
        else:
            ax.scatter(p[0], p[1], **kwargs, **style)


def cuboid_corners(top_centre: np.ndarray, half_size: float, height: float) -> np.ndarray:
    """The 8 corners of an upright square cuboid given its top's centre, shape (8, 3) [m]."""
    x, y, z = (float(c) for c in top_centre)
    h = half_size
    return np.array(
        [[x + sx * h, y + sy * h, z - dz] for dz in (height, 0.0) for sx, sy in _SQUARE]
    )


_SQUARE: Final = ((-1, -1), (1, -1), (1, 1), (-1, 1))


def draw_cuboid_3d(
    ax: Any,
    top_centre: np.ndarray,
    half_size: float,
    height: float,
    *,
    color: str,
    label: str | None,
    alpha: float = 0.25,
    ls: str = "-",
) -> None:
    """Draw an upright square cuboid (a box, a platform) as translucent faces and edges.

    Args:
        ax: 3-D axes.
        top_centre: the centre of its top face, shape (3,) [m].
        half_size: half the side of its square [m].
        height: its height [m].
        color: face and edge colour.
        label: legend entry, or None.
        alpha: face opacity.
        ls: edge line style.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    c = cuboid_corners(top_centre, half_size, height)
    faces = [c[:4], c[4:]] + [
        [c[i], c[(i + 1) % 4], c[4 + (i + 1) % 4], c[4 + i]] for i in range(4)
    ]
    ax.add_collection3d(
        Poly3DCollection(faces, facecolor=color, edgecolor="none", alpha=alpha, zorder=0)
    )
    for i in range(4):
        for a, b in ((i, (i + 1) % 4), (4 + i, 4 + (i + 1) % 4), (i, 4 + i)):
            ax.plot(*zip(c[a], c[b], strict=True), color=color, lw=0.9, ls=ls, zorder=0)
    if label:  # a proxy for the legend
        ax.plot([], [], color=color, lw=6, alpha=0.5, label=label)


def draw_square_2d(
    ax: Axes, centre: np.ndarray, half_size: float, *, color: str, label: str | None, ls: str = "-"
) -> None:
    """Draw a square footprint (a box, a platform seen from above) on 2-D axes."""
    from matplotlib.patches import Rectangle

    ax.add_patch(
        Rectangle(
            (float(centre[0]) - half_size, float(centre[1]) - half_size), 2 * half_size,
            2 * half_size, facecolor=color, edgecolor=color, alpha=0.3, ls=ls, zorder=0,
            label=label,
        )
    )  # fmt: skip


def set_equal_3d(ax: Any, points: np.ndarray, floor: float = 0.05) -> None:
    """Limits and box aspect of 3-D axes so that a metre is as long on every axis.

    Args:
        ax: 3-D axes.
        points: every point drawn, shape (n, 3) [m].
        floor: the least extent of an axis [m] (a flat path stays visible).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), floor)
    lo, hi = lo - pad, hi + pad
    span = np.maximum(hi - lo, floor)
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    ax.set_box_aspect(tuple(float(s) for s in span))
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))


def add_caption(fig: Figure, text: str) -> float:
    """Write ``text`` under the figure's axes as its caption (wrapped); return its height.

    Call it before ``tight_layout(rect=(0, height, 1, 1))`` with the returned height (a
    fraction of the figure's height) so that the axes leave room for it.
    """
    lines = textwrap.wrap(text, width=max(40, int(fig.get_figwidth() * 16)))
    fig.text(0.01, 0.008, "\n".join(lines), ha="left", va="bottom", fontsize=8, wrap=False)
    inches = (len(lines) * 8 * 1.35 + 6) / 72.0
    return min(0.4, inches / fig.get_figheight())


def contact_events(contact: np.ndarray) -> tuple[list[int], list[int]]:
    """Steps where contact begins (0 -> 1, the grasps) and ends (1 -> 0, the releases)."""
    c = np.asarray(contact).astype(int).ravel()
    d = np.diff(c)
    return [int(k) + 1 for k in np.flatnonzero(d > 0)], [int(k) + 1 for k in np.flatnonzero(d < 0)]


def _point_2d(ax: Axes, name: str, p: np.ndarray, first: bool) -> None:
    """A named point of the environment on 2-D axes (a grey diamond and its name)."""
    ax.scatter(
        p[0], p[1], s=40, marker="D", color="0.2", zorder=9,
        label="environment point" if first else None,
    )  # fmt: skip
    ax.annotate(name, (p[0], p[1]), xytext=(4, 4), textcoords="offset points", fontsize=8)


def tube_figure(
    tube: Tube,
    path: Path | str,
    demos: Sequence[Demonstration] = (),
    *,
    units: str = "m",
    title: str | None = None,
    source: str | None = None,
) -> Path:
    """Draw a tube, with the demonstrations it came from, to a PNG (``pft show-tube``).

    :func:`draw_tube_figure` to the file ``path`` (parent folders are made); returns ``path``.

    Raises:
        FigureError: as :func:`draw_tube_figure`.
    """
    import matplotlib.pyplot as plt

    fig = draw_tube_figure(tube, demos, units=units, title=title, source=source)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def draw_tube_figure(
    tube: Tube,
    demos: Sequence[Demonstration] = (),
    *,
    units: str = "m",
    title: str | None = None,
    source: str | None = None,
) -> Figure:
    """The figure of a tube with the demonstrations it came from (:func:`tube_figure`).

    A 3-D tube gets two panels, the 3-D view and the top view (x, y); a 2-D tube one. On each:
    the tube's boundary and mean, its start and end, where contact begins (grasp) and ends
    (release), the points of the environment it was made for (named), and the demonstrations
    as thin grey lines (each was recorded in its own scene, so they need not follow this
    tube's environment). A caption under the panels says what is shown.

    Args:
        tube: the tube (2-D or 3-D).
        demos: demonstrations to draw with it (their effector paths, of the tube's dimension).
        units: the unit of the tube's coordinates, for the axis labels.
        title: the figure's title (default: the tube's label, id, steps and duration).
        source: where the tube was read from, for the caption.

    Returns:
        The matplotlib figure (the caller saves and closes it).

    Raises:
        FigureError: the tube is neither 2-D nor 3-D, or a demonstration is of another
            dimension than the tube.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dim = tube.dim
    if dim not in (2, 3):
        raise FigureError(f"a {dim}-D tube cannot be drawn; pft show-tube draws 2-D and 3-D tubes")
    for demo in demos:
        if demo.dim != dim:
            raise FigureError(
                f"demonstration {demo.path or demo.name}: {demo.dim}-D, but the tube is {dim}-D"
            )
    mean = np.asarray(tube.mean, dtype=float)
    cov = np.asarray(tube.covariance, dtype=float)
    radius = boundary(dim)
    grasps, releases = contact_events(tube.contact)
    events: dict[str, np.ndarray] = {"start": mean[0], "end": mean[-1]}
    if grasps:
        events["grasp"] = mean[grasps[0]]
    if releases:
        events["release"] = mean[releases[-1]]
    env = {k: np.asarray(v, dtype=float) for k, v in tube.environment.positions.items()}
    head = title or (
        f"tube {tube.label!r} ({tube.id()}): {tube.n_steps} steps, {tube.duration:.1f} s, "
        f"from {tube.n_demonstrations} demonstrations"
    )
    u = f"[{units}]"
    if dim == 3:
        fig = plt.figure(figsize=(14, 6.8))
        grid = fig.add_gridspec(1, 2, width_ratios=(1.25, 1.0))
        ax3 = fig.add_subplot(grid[0, 0], projection="3d", computed_zorder=False)
        ax2 = fig.add_subplot(grid[0, 1])
        for k, demo in enumerate(demos):
            e = demo.effector
            ax3.plot(*e.T, color=DEMO_COLOR, lw=0.7, zorder=2)
            ax2.plot(e[:, 0], e[:, 1], color=DEMO_COLOR, lw=0.7, zorder=2,
                     label=f"demonstrations ({len(demos)})" if k == 0 else None)  # fmt: skip
        draw_tube_3d(ax3, mean, cov, radius=radius)
        draw_tube_2d(ax2, mean[:, :2], cov[:, :2, :2], radius=radius,
                     boundary_label="tube boundary, 95 % (shadow)")  # fmt: skip
        draw_markers(ax3, events, True)
        draw_markers(ax2, events, False)
        every = [mean, *(d.effector for d in demos)]
        for k, (name, p) in enumerate(env.items()):
            ax3.scatter(*p, s=40, marker="D", color="0.2", zorder=9)
            ax3.text(*p, f"  {name}", fontsize=8, zorder=11)
            _point_2d(ax2, name, p, first=k == 0)
            every.append(p[None])
        set_equal_3d(ax3, np.vstack(every))
        ax3.set_xlabel(f"x {u}")
        ax3.set_ylabel(f"y {u}")
        ax3.set_zlabel(f"z {u}")
        ax3.set_title("3-D view", fontsize=10)
        ax2.set_title("top view (x, y)", fontsize=10)
        view = (
            "the 3-D view (left; the boundary as the three principal sections of the 95 % "
            "ellipsoid at evenly spaced steps) and the top view (right; the ellipsoids' shadows; "
            "its legend holds for both)"
        )
    else:
        fig, ax2 = plt.subplots(figsize=(7.5, 7.2))
        for k, demo in enumerate(demos):
            e = demo.effector
            ax2.plot(e[:, 0], e[:, 1], color=DEMO_COLOR, lw=0.7, zorder=2,
                     label=f"demonstrations ({len(demos)})" if k == 0 else None)  # fmt: skip
        draw_tube_2d(ax2, mean, cov, radius=radius)
        draw_markers(ax2, events, False)
        for k, (name, p) in enumerate(env.items()):
            _point_2d(ax2, name, p, first=k == 0)
        view = "the plane of the tube (its 95 % ellipses at evenly spaced steps)"
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.autoscale_view()
    ax2.set_xlabel(f"x {u}")
    ax2.set_ylabel(f"y {u}")
    ax2.grid(True, lw=0.3, alpha=0.5)
    ax2.legend(loc="best", fontsize=8)
    fig.suptitle(head, fontsize=11)
    where = f" read from {source}" if source else ""
    demo_text = (
        f"; grey: {len(demos)} demonstration(s), each recorded in its own scene" if demos else ""
    )
    places = f"; diamonds: the points of the environment it was made for ({', '.join(env)})"
    caption = (
        f"The tube{where} in its frame '{tube.frame}' [{units}], in {view}. Black dashed: the "
        f"tube's mean; blue: its boundary, where the Mahalanobis distance is "
        f"sqrt(chi2_{dim}(0.95)) = {radius:.2f} (a tool beyond it is outside the tube). Markers: "
        f"start and end of the tube, grasp and release where its contact begins and ends"
        f"{places if env else ''}{demo_text}."
    )
    bottom = add_caption(fig, caption)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 0.97))
    return fig
