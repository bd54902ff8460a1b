"""Figures of the paper's experiments, written as PNG files (matplotlib, Agg backend).

- :func:`plot_table1_cases`: like the paper's Fig. 4, one panel per motion: the test
  demonstration in red, the mean of the tube made for its scene in black, covariance ellipses
  in blue, and the scene (box red square, bin green square, the mark x).
- :func:`plot_encircle_case`: like Fig. 6: the PFT tube of an encircling motion on the left,
  the GMM baseline's component ellipses on the right.
- :func:`plot_lasa_case`: a LASA shape's held-out demonstration with its tube.

Ellipses are the ``chi2_2(level)`` contour of each 2D Gaussian (``level`` = 0.95 by
default: the region holding 95 % of the probability; ``chi2_2(p) = -2 ln(1 - p)``). The
backend is set to Agg when this module is imported, so nothing ever opens a window.

Every figure has a legend saying what each colour and symbol is, axis labels with their unit
(the simulator's region units; LASA's millimetres) and a caption line under the panels saying
what is shown.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch, Rectangle

from learner.demonstration import Demonstration, FloatArray
from learner.errors import LearnerError

__all__ = [
    "FigureError",
    "TubeCase",
    "covariance_ellipse",
    "plot_encircle_case",
    "plot_lasa_case",
    "plot_table1_cases",
]

DPI = 100
"""Resolution of the written PNG files [dots per inch]."""

REGION_UNITS = "region units"
"""The unit of the 2D simulator's 10 x 10 region (:mod:`learner.demonstrators.sim2d`)."""
LASA_UNITS = "mm"
"""The unit of the LASA handwriting positions."""
BOX_HALF = 0.25
"""Half the side of the box's square as drawn [region units]."""
BIN_HALF = 0.35
"""Half the side of the bin's square as drawn [region units]."""


class FigureError(LearnerError):
    """A figure cannot be drawn from the given data."""


@dataclass(frozen=True)
class TubeCase:
    """One panel: a demonstration and the tube made for its scene.

    Attributes:
        title: panel title.
        demo: the demonstration drawn in red (its effector path, 2D).
        mean: tube mean, shape (N, 2).
        covariance: tube covariances, shape (N, 2, 2).
    """

    title: str
    demo: Demonstration
    mean: FloatArray
    covariance: FloatArray

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float)
        cov = np.asarray(self.covariance, dtype=float)
        if mean.ndim != 2 or mean.shape[1] != 2:
            raise FigureError(f"{self.title}: tube mean has shape {mean.shape}, expected (N, 2)")
        if cov.shape != (mean.shape[0], 2, 2):
            raise FigureError(
                f"{self.title}: covariance has shape {cov.shape}, expected ({mean.shape[0]}, 2, 2)"
            )
        if self.demo.dim != 2:
            raise FigureError(f"{self.title}: demonstration {self.demo.name!r} is not 2D")


def covariance_ellipse(
    mean: FloatArray, cov: FloatArray, level: float = 0.95
) -> tuple[FloatArray, float, float, float]:
    """Centre, full width, full height [data units] and angle [deg] of a Gaussian's contour.

    Args:
        mean: centre, shape (2,).
        cov: covariance, shape (2, 2), symmetric positive semi-definite.
        level: probability inside the contour, in (0, 1).

    Returns:
        ``(centre, width, height, angle)`` for :class:`matplotlib.patches.Ellipse`; the width
        lies along the eigenvector of the largest eigenvalue.
    """
    if not 0.0 < level < 1.0:
        raise FigureError(f"ellipse level must be in (0, 1), got {level}")
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2):
        raise FigureError(f"covariance has shape {c.shape}, expected (2, 2)")
    vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
    vals = np.clip(vals, 0.0, None)
    k = -2.0 * float(np.log1p(-level))  # chi-square quantile with 2 degrees of freedom
    width = 2.0 * np.sqrt(k * vals[1])
    height = 2.0 * np.sqrt(k * vals[0])
    angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
    return np.asarray(mean, dtype=float), float(width), float(height), angle


def _draw_ellipses(
    ax: Axes,
    means: FloatArray,
    covs: FloatArray,
    color: str,
    n_max: int,
    level: float,
    linewidth: float = 0.7,
) -> None:
    idx = np.unique(np.linspace(0, means.shape[0] - 1, min(n_max, means.shape[0])).astype(int))
    for i in idx:
        centre, w, h, ang = covariance_ellipse(means[i], covs[i], level)
        ax.add_patch(
            Ellipse(
                (float(centre[0]), float(centre[1])), w, h, angle=ang, fill=False,
                edgecolor=color, linewidth=linewidth,
            )
        )  # fmt: skip


def _draw_scene(ax: Axes, demo: Demonstration) -> None:
    """Box (red square), bin (green square) and the mark x at the demonstration's start."""
    pos = demo.positions
    if "bin" in pos:
        b = pos["bin"][0]
        ax.add_patch(Rectangle((b[0] - BIN_HALF, b[1] - BIN_HALF), 2 * BIN_HALF, 2 * BIN_HALF,
                               color="tab:green", alpha=0.6, zorder=1))  # fmt: skip
    if "box" in pos:
        b = pos["box"][0]
        ax.add_patch(Rectangle((b[0] - BOX_HALF, b[1] - BOX_HALF), 2 * BOX_HALF, 2 * BOX_HALF,
                               color="tab:red", alpha=0.6, zorder=1))  # fmt: skip
    if "x" in pos:
        x = pos["x"][0]
        ax.plot([x[0]], [x[1]], marker="x", color="k", markersize=9, zorder=2)


def _legend_handles(
    level: float, scene: bool, tube: bool = True, gmm: bool = False
) -> list[Artist]:
    """Proxy artists naming every colour and symbol of a panel, for its legend."""
    pct = f"{100 * level:.0f} %"
    handles: list[Artist] = [
        Line2D([], [], color="red", lw=1.2, label="test demonstration"),
        Line2D([], [], color="red", marker="o", ls="none", markersize=4, label="its start"),
    ]
    if tube:
        handles += [
            Line2D([], [], color="black", lw=1.5, label="tube mean"),
            Patch(facecolor="none", edgecolor="tab:blue", label=f"tube, {pct} ellipses"),
        ]
    if gmm:
        handles += [
            Line2D(
                [],
                [],
                color="black",
                marker="+",
                ls="none",
                markersize=8,
                label="GMM component mean",
            ),
            Patch(facecolor="none", edgecolor="tab:blue", label=f"GMM component, {pct}"),
        ]
    if scene:
        handles += [
            Patch(color="tab:red", alpha=0.6, label="box (where it starts)"),
            Patch(color="tab:green", alpha=0.6, label="bin"),
            Line2D([], [], color="k", marker="x", ls="none", markersize=8, label="mark x"),
        ]
    return handles


def _caption(fig: Figure, text: str) -> float:
    """Write ``text`` under the panels (wrapped to the figure's width); its height [fraction].

    Pass ``rect=(0, height, 1, top)`` to ``tight_layout`` so that the panels leave it room.
    """
    lines = textwrap.wrap(text, width=max(40, int(fig.get_figwidth() * 16)))
    fig.text(0.01, 0.008, "\n".join(lines), ha="left", va="bottom", fontsize=8)
    return min(0.45, (len(lines) * 8 * 1.35 + 6) / 72.0 / fig.get_figheight())


def _axis_units(ax: Axes, units: str) -> None:
    ax.set_xlabel(f"x [{units}]", fontsize=8)
    ax.set_ylabel(f"y [{units}]", fontsize=8)
    ax.tick_params(labelsize=8)


def _draw_case(
    ax: Axes, case: TubeCase, n_ellipses: int, level: float, scene: bool, limits: bool
) -> None:
    if scene:
        _draw_scene(ax, case.demo)
    _draw_ellipses(ax, case.mean, case.covariance, "tab:blue", n_ellipses, level)
    eff = case.demo.effector
    ax.plot(eff[:, 0], eff[:, 1], color="red", linewidth=1.2, label="demonstration")
    ax.plot([eff[0, 0]], [eff[0, 1]], color="red", marker="o", markersize=4, zorder=3)
    ax.plot(case.mean[:, 0], case.mean[:, 1], color="black", linewidth=1.5, label="tube mean")
    ax.set_title(case.title, fontsize=10)
    ax.set_aspect("equal")
    _axis_units(ax, REGION_UNITS if limits else LASA_UNITS)
    if limits:
        ax.set_xlim(0.0, 10.0)
        ax.set_ylim(0.0, 10.0)
    else:
        ax.autoscale_view()


def _save(fig: Figure, path: Path | str) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, format="png")
    plt.close(fig)
    return out


def plot_table1_cases(
    cases: Sequence[TubeCase], path: Path | str, *, n_ellipses: int = 30, level: float = 0.95
) -> Path:
    """Draw one Fig. 4 panel per case side by side on the 10 x 10 region and save a PNG.

    Args:
        cases: the panels (at least one).
        path: output PNG file (parent folders are created).
        n_ellipses: at most this many covariance ellipses per tube, evenly spaced in steps.
        level: probability inside each ellipse.

    Returns:
        The written path.
    """
    if not cases:
        raise FigureError("no case to draw")
    fig, axes = plt.subplots(1, len(cases), figsize=(4.0 * len(cases), 5.4), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        _draw_case(ax, case, n_ellipses, level, scene=True, limits=True)
    bottom = _caption(
        fig,
        "Fig. 4 after Dong & Williams (ICRA 2011), in the 2D simulator's 10 x 10 region [region "
        "units]: for each motion a held-out test demonstration (red, its start a dot) and the "
        "PFT tube made for the test demonstration's scene: its mean (black) and its "
        f"{100 * level:.0f} % covariance ellipses at up to {n_ellipses} evenly spaced steps "
        "(blue). The scene as the demonstration starts: the box (red square) it moves, the bin "
        "(green square), the mark x at (5, 5).",
    )
    fig.legend(handles=_legend_handles(level, scene=True), loc="lower center", ncol=7,
               fontsize=8, frameon=False, bbox_to_anchor=(0.5, bottom))  # fmt: skip
    fig.tight_layout(rect=(0.0, bottom + 0.06, 1.0, 1.0))
    return _save(fig, path)


def plot_encircle_case(
    case: TubeCase,
    gmm_means: FloatArray,
    gmm_covariances: FloatArray,
    path: Path | str,
    *,
    n_ellipses: int = 30,
    level: float = 0.95,
) -> Path:
    """Fig. 6: the PFT tube (left) and the GMM baseline's components (right) of one case.

    Args:
        case: the test demonstration and its PFT tube.
        gmm_means: GMM component means, shape (K, 2).
        gmm_covariances: GMM component covariances, shape (K, 2, 2).
        path: output PNG file.
        n_ellipses: at most this many tube ellipses.
        level: probability inside each ellipse.

    Returns:
        The written path.
    """
    mu = np.asarray(gmm_means, dtype=float)
    cov = np.asarray(gmm_covariances, dtype=float)
    if mu.ndim != 2 or mu.shape[1] != 2 or cov.shape != (mu.shape[0], 2, 2):
        raise FigureError(
            f"GMM means {mu.shape} and covariances {cov.shape} must be (K, 2) and (K, 2, 2)"
        )
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 6.4))
    _draw_case(axes[0], case, n_ellipses, level, scene=True, limits=True)
    axes[0].set_title("PFT tube", fontsize=10)
    fig.suptitle(case.title)
    ax = axes[1]
    _draw_scene(ax, case.demo)
    _draw_ellipses(ax, mu, cov, "tab:blue", mu.shape[0], level, linewidth=1.2)
    eff = case.demo.effector
    ax.plot(eff[:, 0], eff[:, 1], color="red", linewidth=1.2)
    ax.plot([eff[0, 0]], [eff[0, 1]], color="red", marker="o", markersize=4, zorder=3)
    ax.plot(mu[:, 0], mu[:, 1], "k+", markersize=8)
    ax.set_title(f"GMM, {mu.shape[0]} component{'s' if mu.shape[0] != 1 else ''}", fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlim(0.0, 10.0)
    ax.set_ylim(0.0, 10.0)
    _axis_units(ax, REGION_UNITS)
    pct = f"{100 * level:.0f} %"
    bottom = _caption(
        fig,
        "Fig. 6 after Dong & Williams (ICRA 2011), in the 2D simulator's region [region units]: "
        "a held-out demonstration (red) of encircling the bin before setting the box down under "
        f"it. Left: the PFT tube made for its scene (mean black, {pct} ellipses blue), which "
        "keeps the loop's order in time. Right: the GMM baseline's components fitted to the "
        f"positions of the same normalised demonstrations ({pct} ellipses, + their means): "
        "they hold where the loop goes but not in which order, so a clockwise and a "
        "counter-clockwise loop look alike to it.",
    )
    handles = _legend_handles(level, scene=True)
    handles[4:4] = _legend_handles(level, scene=False, tube=False, gmm=True)[2:]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, bottom))  # fmt: skip
    fig.tight_layout(rect=(0.0, bottom + 0.08, 1.0, 1.0))
    return _save(fig, path)


def plot_lasa_case(
    cases: Sequence[TubeCase], path: Path | str, *, n_ellipses: int = 30, level: float = 0.95
) -> Path:
    """Draw held-out LASA demonstrations with the tubes they were scored against.

    Args:
        cases: the panels (at least one); axes are scaled to each panel's data.
        path: output PNG file.
        n_ellipses: at most this many ellipses per tube.
        level: probability inside each ellipse.

    Returns:
        The written path.
    """
    if not cases:
        raise FigureError("no case to draw")
    cols = min(4, len(cases))
    rows = (len(cases) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows + 1.2), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k < len(cases):
            _draw_case(ax, cases[k], n_ellipses, level, scene=False, limits=False)
        else:
            ax.set_axis_off()
    bottom = _caption(
        fig,
        "LASA handwriting shapes [mm], one panel per shape [index of the held-out "
        "demonstration]: the held-out demonstration (red, its start a dot) and the PFT tube "
        f"learned from the shape's other demonstrations: its mean (black) and its "
        f"{100 * level:.0f} % covariance ellipses at up to {n_ellipses} evenly spaced steps "
        "(blue). Every stroke ends at the origin.",
    )
    fig.legend(handles=_legend_handles(level, scene=False), loc="lower center", ncol=4,
               fontsize=8, frameon=False, bbox_to_anchor=(0.5, bottom))  # fmt: skip
    fig.tight_layout(rect=(0.0, bottom + 0.05, 1.0, 1.0))
    return _save(fig, path)
