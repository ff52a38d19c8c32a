"""Figures of scenarios (and, later, plans): Cartesian and road-aligned views.

Colours follow the paper: obstacle red, sweepable yellow, drivable green; the axes background is a
light red because unlabelled space is obstacle too. Regions are drawn in order of precedence
(sweepable, then drivable, then obstacles on top), so overlaps show the label that wins.

Every ``draw_*`` function draws into a given matplotlib ``Axes`` and returns the artists it added;
:func:`figure_scenario` assembles them. Figures are built without pyplot (no global state) and
rendered with the Agg canvas; :func:`save_figure` writes them atomically.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.patches import Polygon as PolygonPatch
from numpy.typing import NDArray

from busplan.core.errors import InputFileError
from busplan.core.geometry import ReferencePath
from busplan.core.vehicle import Vehicle
from busplan.io.files import atomic_write
from busplan.world.scenario import (
    BAND_MARGIN,
    Label,
    Region,
    Scenario,
    body_outlines,
    low_outlines,
    start_articulation,
)

#: Face colours of the labels, and of unlabelled space (the axes background).
COLOURS: dict[Label, str] = {
    Label.DRIVABLE: "#9ed99e",
    Label.SWEEPABLE: "#f5dc6e",
    Label.OBSTACLE: "#d9534f",
}
UNLABELLED = "#f7dede"
BUS_COLOUR = "#1f4e9c"
#: Figure formats :func:`save_figure` writes, by file extension.
FORMATS = ("png", "svg", "pdf")
_ORDER = (Label.SWEEPABLE, Label.DRIVABLE, Label.OBSTACLE)


def _ordered(regions: Iterable[Region]) -> list[Region]:
    return sorted(regions, key=lambda r: _ORDER.index(r.label))


def _densified(xy: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """A closed ring (N×2) [m] with extra vertices so that no edge is longer than ``step`` [m]."""
    ring = shapely.segmentize(shapely.LinearRing(xy), step)
    return np.asarray(ring.coords)


def _bus_styles(style: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Patch keywords of the body (filled) and the wheelbase (hatched); ``color`` sets both colours."""
    style = dict(style)
    colour = style.pop("color", BUS_COLOUR)
    body = {"facecolor": colour, "edgecolor": colour, "alpha": 0.35, "linewidth": 1.2, "zorder": 4}
    wheelbase = {"fill": False, "edgecolor": colour, "hatch": "////", "linewidth": 0.8, "zorder": 5}
    return {**body, **style}, {**wheelbase, **style}


# ---------------------------------------------------------------------- Cartesian frame
def draw_regions(ax: Axes, scenario: Scenario, **style: Any) -> list[Artist]:
    """The labelled polygons in the Cartesian frame [m]; the axes background marks unlabelled space."""
    ax.set_facecolor(UNLABELLED)
    artists: list[Artist] = []
    for r in _ordered(scenario.regions):
        kw = {"facecolor": COLOURS[r.label], "edgecolor": COLOURS[r.label], "linewidth": 0.3, **style}
        artists.append(ax.add_patch(PolygonPatch(np.asarray(r.polygon.exterior.coords), closed=True, **kw)))
    return artists


def draw_reference(ax: Axes, path: ReferencePath, *, step: float = 0.1, **style: Any) -> list[Artist]:
    """The reference path γ(s), s ∈ [0, length], sampled every ``step`` [m]; black dashed by default."""
    s = np.linspace(0.0, path.length, max(int(np.ceil(path.length / step)), 1) + 1)
    xy = path.position(s)
    kw = {"color": "black", "linestyle": "--", "linewidth": 1.0, "label": "reference", **style}
    return list(ax.plot(xy[:, 0], xy[:, 1], **kw))


def draw_bus(
    ax: Axes, bus: Vehicle, x: float, y: float, heading: float, *, wheelbase: bool = True,
    articulation: float = 0.0, **style: Any,
) -> list[Artist]:  # fmt: skip
    """The body rectangle of ``bus`` with its rear axle at (x, y) [m] and ``heading`` [rad], and
    (``wheelbase``) the wheelbase rectangle x ∈ [0, L] inside it, hatched; an articulated bus as
    both sections and the bellows (its middle axle at the pose, ``articulation`` φ [rad]).
    ``style`` goes to all patches (e.g. ``color``, ``alpha``, ``zorder``)."""
    body_kw, wb_kw = _bus_styles(style)
    artists: list[Artist] = [
        ax.add_patch(PolygonPatch(xy, **body_kw)) for _, xy in body_outlines(bus, x, y, heading, articulation)
    ]
    if wheelbase:
        low = low_outlines(bus, x, y, heading, articulation)
        artists += [ax.add_patch(PolygonPatch(xy, **wb_kw)) for name, xy in low if name != "bellows"]
    return artists


# ---------------------------------------------------------------------- road-aligned frame
def to_road_ring(path: ReferencePath, xy: NDArray[np.float64], *, step: float = 0.25) -> NDArray[np.float64]:
    """A Cartesian ring (N×2) [m], densified every ``step`` [m], mapped by T to (s, e_y) [m] (M×2)."""
    s, e_y = path.to_road(_densified(xy, step))
    return np.stack([s, e_y], axis=1)


def draw_regions_road(ax: Axes, scenario: Scenario, *, step: float = 0.25, **style: Any) -> list[Artist]:
    """The labelled polygons in road-aligned coordinates (s horizontal, e_y vertical) [m].

    Outlines are densified every ``step`` [m] and projected with :meth:`ReferencePath.to_road`; parts
    farther from the path than its local radius of curvature have no unique image and may look folded.
    """
    ax.set_facecolor(UNLABELLED)
    artists: list[Artist] = []
    for r in _ordered(scenario.regions):
        se = to_road_ring(scenario.reference, np.asarray(r.polygon.exterior.coords), step=step)
        kw = {"facecolor": COLOURS[r.label], "edgecolor": COLOURS[r.label], "linewidth": 0.3, **style}
        artists.append(ax.add_patch(PolygonPatch(se, closed=True, **kw)))
    return artists


def draw_bus_road(
    ax: Axes, path: ReferencePath, bus: Vehicle, x: float, y: float, heading: float,
    articulation: float = 0.0, **style: Any,
) -> list[Artist]:  # fmt: skip
    """The body (and hatched wheelbase) at a Cartesian pose, drawn in road-aligned coordinates (an
    articulated bus's sections and bellows at ``articulation`` φ [rad])."""
    body_kw, wb_kw = _bus_styles(style)
    parts = [(xy, body_kw) for _, xy in body_outlines(bus, x, y, heading, articulation)]
    parts += [(xy, wb_kw) for name, xy in low_outlines(bus, x, y, heading, articulation) if name != "bellows"]
    return [ax.add_patch(PolygonPatch(to_road_ring(path, xy), **kw)) for xy, kw in parts]


# ---------------------------------------------------------------------- figures
def scene_legend_handles() -> list[Artist]:
    """Legend entries of the scene: the three labels, unlabelled space and the reference."""
    return [
        Patch(facecolor=COLOURS[Label.DRIVABLE], label="drivable"),
        Patch(facecolor=COLOURS[Label.SWEEPABLE], label="sweepable"),
        Patch(facecolor=COLOURS[Label.OBSTACLE], label="obstacle"),
        Patch(facecolor=UNLABELLED, edgecolor="0.6", label="unlabelled (obstacle)"),
        Line2D([], [], color="black", linestyle="--", label="reference"),
    ]


def bus_legend_handles(body_label: str, alpha: float = 0.35) -> list[Artist]:
    """Legend entries of the bus body (filled) and its wheelbase (hatched)."""
    return [
        Patch(facecolor=BUS_COLOUR, alpha=alpha, edgecolor=BUS_COLOUR, label=body_label),
        Patch(fill=False, hatch="////", edgecolor=BUS_COLOUR, label="wheelbase"),
    ]


def _legend(ax: Axes) -> None:
    handles = [*scene_legend_handles(), *bus_legend_handles("bus body at start")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def figure_scenario(scenario: Scenario, *, figsize: tuple[float, float] = (11.0, 9.0)) -> Figure:
    """Two panels: the scenario in the Cartesian frame (top) and in road-aligned coordinates (bottom).

    figsize: figure size in [inch]. The figure has an Agg canvas attached and needs no pyplot.
    """
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    info = scenario.reference_info
    smoothed = info is not None and info.smoothing is not None and info.points is not None
    if smoothed:
        ax_xy, ax_road, ax_dev = fig.subplots(3, 1, height_ratios=[3.0, 1.4, 0.8])
    else:
        ax_xy, ax_road = fig.subplots(2, 1, height_ratios=[3.0, 1.4])
    x, y, heading = scenario.start_pose()
    path, bus = scenario.reference, scenario.bus

    draw_regions(ax_xy, scenario)
    draw_reference(ax_xy, path)
    phi = start_articulation(bus, scenario.start)
    draw_bus(ax_xy, bus, x, y, heading, articulation=phi)
    bounds = np.array([r.polygon.bounds for r in scenario.regions] + [_path_bounds(path)])
    lo, hi = bounds[:, :2].min(axis=0), bounds[:, 2:].max(axis=0)
    pad = 0.03 * float((hi - lo).max()) + 1.0
    ax_xy.set_xlim(lo[0] - pad, hi[0] + pad)
    ax_xy.set_ylim(lo[1] - pad, hi[1] + pad)
    ax_xy.set_aspect("equal", adjustable="box")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    title = scenario.name + (f"\n{scenario.description}" if scenario.description else "")
    ax_xy.set_title(title, fontsize=10, wrap=True)
    _legend(ax_xy)

    draw_regions_road(ax_road, scenario)
    ax_road.axhline(0.0, color="black", linestyle="--", linewidth=1.0)
    draw_bus_road(ax_road, path, bus, x, y, heading, phi)
    ax_road.set_xlim(-BAND_MARGIN / 4, path.length + BAND_MARGIN / 2)
    lat = max(abs(float(v)) for r in scenario.regions for v in _lateral_extent(path, r))
    lat = min(lat, 15.0) + 0.5
    ax_road.set_ylim(-lat, lat)
    ax_road.set_xlabel("s [m] (station along the reference)")
    ax_road.set_ylabel("e_y [m] (left +)")
    ax_road.set_title("road-aligned view", fontsize=9)
    if smoothed:
        assert info is not None  # smoothed
        draw_deviation(ax_dev, scenario)
        ax_dev.set_xlim(ax_road.get_xlim())
    return fig


#: Most given points drawn in the deviation panel (evenly thinned beyond).
DEVIATION_POINTS = 20_000


def draw_deviation(ax: Axes, scenario: Scenario) -> list[Artist]:
    """The given points' signed distance from the smoothed reference (their e_y [m] at their foot
    station) and the ±smoothing band, for a scenario whose reference was smoothed."""
    info = scenario.reference_info
    if info is None or info.smoothing is None or info.points is None:
        return []
    pts = info.points[:: max(len(info.points) // DEVIATION_POINTS, 1)]
    s, e_y = scenario.reference.to_road(pts)
    d = info.smoothing
    artists: list[Artist] = [
        *ax.plot(s, e_y, ".", color="0.35", markersize=1.5, label="given points"),
        ax.axhline(d, color="tab:red", linewidth=0.8, label=f"±smoothing ({d:g} m)"),
        ax.axhline(-d, color="tab:red", linewidth=0.8),
    ]
    ax.set_ylim(-1.6 * d, 1.6 * d)
    ax.set_xlabel("s [m]")
    ax.set_ylabel("e_y [m]")
    ax.set_title(
        f"the given points about the smoothed reference: max deviation {info.max_deviation:.4f} m",
        fontsize=9,
    )
    ax.legend(loc="upper right", fontsize=7)
    return artists


def _path_bounds(path: ReferencePath) -> tuple[float, float, float, float]:
    xy = path.position(np.linspace(0.0, path.length, 200))
    return float(xy[:, 0].min()), float(xy[:, 1].min()), float(xy[:, 0].max()), float(xy[:, 1].max())


def _lateral_extent(path: ReferencePath, region: Region) -> tuple[float, float]:
    """Smallest and largest e_y [m] of a region's outline vertices."""
    _, e_y = path.to_road(np.asarray(region.polygon.exterior.coords))
    return float(e_y.min()), float(e_y.max())


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` to ``path`` (format from the extension: .png, .svg or .pdf) atomically: into a
    temporary file in the same directory, then renamed over the target. Returns the path.

    Raises :class:`InputFileError` for an unknown extension, a missing or unwritable directory, or a
    target that is a directory.
    """
    out = Path(path)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise InputFileError(
            f"{out}: unsupported figure type {out.suffix or '(none)'!r}; use one of "
            + ", ".join(f".{f}" for f in FORMATS)
        )
    return atomic_write(out, lambda fh: fig.savefig(fh, format=fmt))
